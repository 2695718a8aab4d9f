"""docs/your_own_setup.md runs as written: its file blocks (a fence with file=NAME, or
file=NAME append) are written and its commands (the bash blocks) run, in document order, in
a temporary folder that stands for the page's /tmp/my_box. The box grasp it designs is a
success held by the fingertips alone; the summary it shows has the rows the command prints;
the mesh of the same box is read without a warning (its convex hull: the box)."""

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "your_own_setup.md"
FOLDER = "/tmp/my_box"  # the page's folder, replaced by the test's
BLOCK = re.compile(r"^```(\S*)([^\n]*)\n(.*?)^```", re.S | re.M)
# The page's shell lines that are not geodex-drake commands: the folder, which the test makes.
SETUP = {f"mkdir -p {FOLDER}", f"cd {FOLDER}"}


def blocks():
    """(language, info, text) of the page's fenced blocks, in order."""
    return [(language, info.strip(), text) for language, info, text in
            BLOCK.findall(DOC.read_text())]


def walk(folder: Path, *, run=lambda arguments: True, extra=lambda arguments: []):
    """Writes the page's files into `folder` and runs its commands there, in order: those
    for which run(arguments) holds, with extra(arguments) appended (arguments: the
    command's words after geodex-drake). Returns {the command as written: its
    CompletedProcess}."""
    done = {}
    for language, info, text in blocks():
        text = text.replace(FOLDER, str(folder))
        file = re.fullmatch(r"file=(\S+)( append)?", info)
        if file:
            path = folder / file.group(1)
            if file.group(2):
                assert path.exists(), f"{path.name} is appended to before it is written"
                path.write_text(path.read_text() + "\n" + text)
            else:
                path.write_text(text)
            continue
        if language != "bash":
            continue
        for line in text.replace(str(folder), FOLDER).splitlines():
            if not line.strip() or line in SETUP:
                continue
            words = shlex.split(line)
            assert words[0] == "geodex-drake", f"the page runs {line!r}, which this test cannot"
            arguments = words[1:]
            if run(arguments):
                done[line] = subprocess.run(
                    [sys.executable, "-m", "geodex_drake", *arguments, *extra(arguments)],
                    capture_output=True, text=True, timeout=600, cwd=folder)
    return done


def _labels(text: str) -> list[str]:
    """The first column of a summary: each line's text before a run of 2+ spaces."""
    return [re.split(r"\s{2,}", line.strip())[0] for line in text.strip().splitlines()]


def _shown_output(name: str) -> str:
    (text,) = [text for _, info, text in blocks() if info == f"output={name}"]
    return text


def test_the_page_holds_files_and_commands():
    files = [info for _, info, _ in blocks() if info.startswith("file=")]
    assert {"file=box.sdf", "file=box_on_table.dmd.yaml", "file=my_scenarios.yaml",
            "file=box.obj", "file=box_mesh.sdf", "file=my_scenarios.yaml append"} <= set(files)
    commands = [line for language, _, text in blocks() if language == "bash"
                for line in text.splitlines() if line.startswith("geodex-drake")]
    assert ("geodex-drake run box_grasp --scenario-file my_scenarios.yaml --json box.json"
            in commands)


def mesh_run(arguments) -> bool:
    return arguments[:2] == ["run", "box_mesh_grasp"]


def test_the_first_run_of_the_page_is_a_success_held_by_the_fingertips(tmp_path):
    """The page in full, the mesh's run shortened to 0.5 s (its full run: the slow test)."""
    done = walk(tmp_path, extra=lambda arguments: ["--duration", "0.5"] * mesh_run(arguments))
    listed = done["geodex-drake scenarios --scenario-file my_scenarios.yaml"]
    assert listed.returncode == 0, listed.stderr
    assert listed.stdout.split()[0] == "box_grasp"
    first = done["geodex-drake run box_grasp --scenario-file my_scenarios.yaml --json box.json"]
    assert first.returncode == 0, first.stderr
    record = json.loads((tmp_path / "box.json").read_text())
    assert record["scenario"] == "box_grasp" and record["judged"] is True
    assert record["success"] is True, record
    assert record["non_fingertip_contact_N"] is not None
    assert record["non_fingertip_contact_N"] <= 0.05  # metrics.max_non_fingertip_contact
    # The summary the page shows has the rows the command prints, and its verdict.
    shown = _shown_output("box_grasp")
    assert _labels(shown) == _labels(first.stdout.replace(str(tmp_path), FOLDER))
    assert re.search(r"^success\s+yes\s*$", shown, re.M)
    assert re.search(r"^non-fingertip contact \[N\]\s+\d", first.stdout, re.M)
    # The mesh: it runs, and its box is read without a warning (its convex hull is the box).
    (mesh,) = [result for line, result in done.items() if "box_mesh_grasp" in line]
    assert mesh.returncode == 0, mesh.stderr
    assert "TactileSensorModel" not in mesh.stderr, mesh.stderr
    assert json.loads((tmp_path / "box_mesh.json").read_text())["judged"] is False  # 0.5 s


@pytest.mark.slow
def test_the_mesh_of_the_box_is_held_like_the_box(tmp_path):
    done = walk(tmp_path, run=mesh_run)
    (mesh,) = done.values()
    assert mesh.returncode == 0, mesh.stderr
    assert "TactileSensorModel" not in mesh.stderr, mesh.stderr
    record = json.loads((tmp_path / "box_mesh.json").read_text())
    assert record["success"] is True and record["non_fingertip_contact_N"] <= 0.05, record


def test_a_wrong_folder_in_a_file_url_is_a_clear_error(tmp_path):
    """The negative control of the page's paths: the scenario file with its directives'
    folder left at one that does not exist fails with one line naming the file, not a
    traceback; so does a model that does not parse."""
    walk(tmp_path, run=lambda arguments: False)
    scenarios = tmp_path / "my_scenarios.yaml"
    scenarios.write_text(scenarios.read_text().replace(str(tmp_path), "/nonexistent/my_box"))
    result = subprocess.run([sys.executable, "-m", "geodex_drake", "run", "box_grasp",
                             "--scenario-file", str(scenarios), "--duration", "0.1"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert result.stderr.startswith("geodex-drake run: error: scenario 'box_grasp': its models "
                                    "do not load: ")
    assert "/nonexistent/my_box/box_on_table.dmd.yaml" in result.stderr
    assert result.stderr.count("\n") == 1  # one line
    # A typo inside a model the directives load (the box's SDF) is caught alike.
    scenarios.write_text(scenarios.read_text().replace("/nonexistent/my_box", str(tmp_path)))
    (tmp_path / "box.sdf").write_text((tmp_path / "box.sdf").read_text().replace(
        "</inertial>", "</inertia>"))
    result = subprocess.run([sys.executable, "-m", "geodex_drake", "trials", "box_grasp",
                             "--n", "1", "--scenario-file", str(scenarios)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "geodex-drake trials: error: scenario 'box_grasp': its models do not load" in \
        result.stderr

