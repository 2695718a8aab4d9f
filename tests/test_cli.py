"""The geodex-drake command line: scenarios, run, and its errors."""

import argparse
import json
import subprocess
import sys
import time

import pytest

from geodex_drake import cli
from geodex_drake.commands import run as run_command
from geodex_drake.station.scenario import scenario_names


def geodex(*arguments, timeout=300):
    return subprocess.run([sys.executable, "-m", "geodex_drake", *arguments],
                          capture_output=True, text=True, timeout=timeout)


def geodex_all(*commands, timeout=300):
    """geodex(*arguments) of each of `commands` (independent ones), run at the same time
    (each process starts with seconds of imports): their CompletedProcess, in order."""
    started = [(arguments, subprocess.Popen(
        [sys.executable, "-m", "geodex_drake", *arguments], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)) for arguments in commands]
    done = []
    try:
        for arguments, process in started:
            stdout, stderr = process.communicate(timeout=timeout)
            done.append(subprocess.CompletedProcess(process.args, process.returncode,
                                                    stdout, stderr))
    finally:
        for _, process in started:
            process.kill()
    return done


def test_scenarios_lists_each_with_a_line():
    result = geodex("scenarios")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    names = [line.split()[0] for line in lines]
    assert names == list(scenario_names())  # the packaged file's, in its order
    assert names[:5] == ["wrench_grasp", "sphere_pinch", "cylinder_grasp", "cube_pivot",
                         "screwdriver_pivot"]  # the paper's experiments first
    assert lines[0].split(None, 1)[1].startswith("3-finger grasp of a 0.3 kg wrench")


def test_run_prints_the_summary_side_by_side_and_writes_json(tmp_path):
    out = tmp_path / "run.json"
    result = geodex("run", "wrench_grasp", "--duration", "0.2", "--seed", "3", "--feedback",
                    "estimated", "raw", "--set", "planner.min_force=0.8", "--json", str(out),
                    "--plot", str(tmp_path / "forces.png"))
    assert result.returncode == 0, result.stderr
    # every file written, one line each, at the end; a plot per run, named by its feedback
    assert result.stdout.endswith("".join(
        f"wrote {tmp_path / name}\n"
        for name in ("forces_estimated.png", "forces_raw.png", "run.json"))), result.stdout
    assert sorted(path.name for path in tmp_path.iterdir()) == [
        "forces_estimated.png", "forces_raw.png", "run.json"]
    assert "estimated (seed 3)" in result.stdout and "raw (seed 3)" in result.stdout
    assert "real time factor" in result.stdout
    assert "t =  0.20 / 0.20 s" in result.stderr  # the progress lines
    records = json.loads(out.read_text())
    assert [r["feedback"] for r in records] == ["estimated", "raw"]
    for record in records:
        assert {"scenario", "feedback", "seed", "success", "force_error_N",
                "force_error_true_N", "object_rotation_deg", "non_fingertip_contact_N",
                "q0_sha256"} <= set(record)
        assert record["seed"] == 3 and record["success"] is False  # too short to lift


def test_bad_input_is_a_clear_error_without_a_traceback():
    cases = [(("run", "hammer_grasp"), "unknown scenario 'hammer_grasp'"),
             (("run", "wrench_grasp", "--set", "planner.min_forse=1"), "planner.min_forse"),
             (("run", "wrench_grasp", "--set", "planner.min_force=abc"),
              "cannot set planner.min_force = 'abc'"),
             (("run", "wrench_grasp", "--set", "oops"), "--set expects KEY=VALUE")]
    for (_, message), result in zip(cases, geodex_all(*(arguments for arguments, _ in cases))):
        assert result.returncode == 2, result.stderr
        assert message in result.stderr and "Traceback" not in result.stderr


def test_run_writes_the_recording_and_the_plot(tmp_path):
    html, png = tmp_path / "run.html", tmp_path / "run.png"
    result = geodex("run", "wrench_grasp", "--duration", "0.3", "--quiet", "--html", str(html),
                    "--plot", str(png))
    assert result.returncode == 0, result.stderr
    assert html.stat().st_size > 100_000 and b"<html" in html.read_bytes()[:2000].lower()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert result.stdout.endswith(f"wrote {html}\nwrote {png}\n"), result.stdout
    # --html records through a Meshcat server, but does not show it: no address, no word of it
    assert "Meshcat" not in result.stderr and "http" not in result.stderr, result.stderr


def test_run_help_says_how_several_runs_name_their_files():
    parser = argparse.ArgumentParser()
    run_command.add_arguments(parser)
    helps = {action.dest: action.help for action in parser._actions}
    for flag in ("html", "plot"):
        assert "with several --feedback, one file per run, named FILE with _FEEDBACK before " \
               "its suffix" in helps[flag], helps[flag]
    assert "with several --feedback, one file (no _FEEDBACK in its name)" in helps["json"]
    assert "address is printed" in helps["meshcat"]


def test_the_meshcat_address_is_printed_only_when_it_is_to_be_shown(capfd, caplog):
    """start_meshcat: silent for a server that only records (--html, show-model); its
    address on stderr with show=True (--meshcat). Drake's own INFO message (the "drake"
    logger) says the address: the negative control, what the silent start holds back."""
    from geodex_drake.commands.options import start_meshcat
    from geodex_drake.visualization import StartLocalMeshcat

    def said():
        messages = [r.getMessage() for r in caplog.records if r.name == "drake"]
        caplog.clear()
        return messages, capfd.readouterr().err

    args = argparse.Namespace(meshcat_host=None)
    drakes = StartLocalMeshcat()
    assert said() == ([f"Meshcat listening for connections at {drakes.web_url()}"], "")
    start_meshcat(args)
    assert said() == ([], "")
    shown = start_meshcat(args, show=True)
    assert said() == ([], f"Meshcat: {shown.web_url()} (open it to watch the run; the "
                          f"server ends with the command)\n")
    later = StartLocalMeshcat()  # Drake's logging is as it was
    assert said() == ([f"Meshcat listening for connections at {later.web_url()}"], "")


def _error(capsys, arguments):
    """The exit status and stderr of the command line run in this process on bad input."""
    with pytest.raises(SystemExit) as exit_info:
        cli.main(arguments)
    captured = capsys.readouterr()
    assert captured.out == "", captured.out  # nothing ran
    return exit_info.value.code, captured.err


RUN = ["run", "wrench_grasp"]
TRIALS = ["trials", "wrench_grasp", "--n", "2"]
BAD_INPUT = [  # (arguments, what the one error line must name: the flag or key, its value)
    (RUN + ["--seed", "-1"], ["--seed", "'-1'"]),
    (RUN + ["--seed", "4294967296"], ["--seed", "'4294967296'"]),
    (RUN + ["--seed", "three"], ["--seed", "'three'"]),
    (RUN + ["--duration", "inf"], ["--duration", "'inf'"]),
    (RUN + ["--duration", "nan"], ["--duration", "'nan'"]),
    (RUN + ["--duration", "0"], ["--duration", "'0'"]),
    (RUN + ["--feedback", "telepathy"], ["--feedback", "'telepathy'"]),
    (RUN + ["--set", "random_seed=-1"], ["random_seed", "-1"]),
    (RUN + ["--set", "duration=.inf"], ["duration", "inf"]),
    (RUN + ["--set", "planner.edges=2"], ["planner", "edges", "2"]),
    (RUN + ["--set", "planner.min_force=.nan"], ["planner", "min_force", "nan"]),
    (RUN + ["--set", "planner.max_force=0.1"], ["planner", "max_force", "0.1"]),
    (RUN + ["--set", "planner.confidence=1.5"], ["planner", "confidence", "1.5"]),
    (RUN + ["--set", "estimator.period=0"], ["estimator", "period", "0"]),
    (RUN + ["--set", "estimator.method=psychic"], ["estimator", "method", "'psychic'"]),
    (RUN + ["--set", "admittance.stiffness=-1"], ["admittance", "stiffness", "-1"]),
    (RUN + ["--set", "tactile.period=0"], ["tactile", "period", "0"]),
    (RUN + ["--set", "tactile.finger_saturation.thumb=0"],
     ["tactile", "finger_saturation.thumb", "0.0"]),
    (RUN + ["--sensor", "broken"], ["--sensor", "'broken'", "'paper', 'saturating'"]),
    (TRIALS + ["--sensor", "broken"], ["--sensor", "'broken'", "'paper', 'saturating'"]),
    (RUN + ["--set", "object_params.mass=0"], ["object_params", "mass", "0"]),
    (RUN + ["--set", "metrics.hold_start=-1"], ["metrics.hold_start", "-1"]),
    (RUN + ["--set", "metrics.lift_end=.nan"], ["metrics.lift_end", "nan"]),
    (RUN + ["--set", "metrics.convergence_time=7"], ["metrics.convergence_time", "7"]),
    (RUN + ["--set", "metrics.min_lift_fraction=2"], ["metrics.min_lift_fraction", "2"]),
    (RUN + ["--set", "grasp.squeeze=-0.001"], ["grasp.squeeze", "-0.001"]),
    (RUN + ["--set", "grasp.contact_normals=[[0,0,0],[0,-1,0],[0,-1,0]]"],
     ["grasp.contact_normals[0]", "[0.0, 0.0, 0.0]"]),
    (RUN + ["--set", "arm_motion.times=[0,3,2,6,7]"], ["arm_motion.times", "[0.0, 3.0, 2.0"]),
    (RUN + ["--set", "plant_config.time_step=-0.001"], ["plant_config.time_step", "-0.001"]),
    (RUN + ["--plot", "{tmp}/missing/forces.png"], ["--plot", "{tmp}/missing does not exist"]),
    (RUN + ["--html", "/sys/geodex.html"], ["--html", "/sys/geodex.html", "cannot write"]),
    (RUN + ["--json", "{tmp}"], ["--json", "{tmp}", "is a folder"]),
    (RUN + ["--feedback", "estimated", "raw", "--plot", "{tmp}/missing/forces.png"],
     ["--plot", "{tmp}/missing/forces_estimated.png"]),
    (RUN + ["--meshcat-host", "*"], ["--meshcat-host", "'*'", "needs --meshcat or --html"]),
    (RUN + ["--meshcat", "--meshcat-host", "203.0.113.7"], ["--meshcat-host", "'203.0.113.7'"]),
    (TRIALS[:-1] + ["0"], ["--n", "'0'"]),
    (TRIALS + ["--workers", "0"], ["--workers", "'0'"]),
    (TRIALS + ["--seed", "-1"], ["--seed", "'-1'"]),
    (TRIALS + ["--seed", "4294967295"], ["--seed 4294967295", "--n 2", "4294967296"]),
    (TRIALS + ["--duration=-inf"], ["--duration", "'-inf'"]),
    (TRIALS + ["--set", "planner.edges=2.5"], ["planner", "edges", "2.5"]),
    (TRIALS + ["--json", "{tmp}/missing/trials.json"], ["--json", "{tmp}/missing"]),
    (TRIALS + ["--report", "/sys/geodex_report"], ["--report", "/sys/geodex_report"]),
    (["bench", "planning", "--steps", "0"], ["--steps", "'0'"]),
    (["bench", "planning", "--repeats", "0"], ["--repeats", "'0'"]),
    (["bench", "planning", "--scaling-contacts", "1"], ["--scaling-contacts", "'1'"]),
    (["bench", "planning", "--json", "{tmp}/missing/bench.json"], ["--json", "{tmp}/missing"]),
    (["bench", "sim", "wrench_grasp", "--duration", "inf"], ["--duration", "'inf'"]),
    (["show-model", "--html", "{tmp}/missing/scene.html"], ["--html", "{tmp}/missing"]),
    (["show-model", "--object", "hammer"], ["--object", "'hammer'"]),
    (["scenarios", "--file", "{tmp}/none.yaml"], ["--scenario-file {tmp}/none.yaml: no such"]),
    (["scenarios", "--scenario-file", __file__], [f"--scenario-file {__file__}",
                                                 "is not a scenario file"]),
    (["scenarios", "--scenario-file", "{tmp}"], ["--scenario-file {tmp}: is a folder"]),
    (RUN + ["--scenario-file", "{tmp}/none.yaml"], ["--scenario-file {tmp}/none.yaml: no such"]),
    (TRIALS + ["--scenario-file", __file__], [f"--scenario-file {__file__}",
                                              "is not a scenario file"]),
]


@pytest.mark.parametrize("arguments, names", BAD_INPUT,
                         ids=[" ".join(arguments[1:]) for arguments, _ in BAD_INPUT])
def test_bad_input_is_one_error_line_naming_it(arguments, names, capsys, tmp_path):
    """Exit status 2 and one line, "geodex-drake COMMAND: error: ...", that names the flag
    or the scenario key and its value, before anything runs; no traceback."""
    fill = [text.replace("{tmp}", str(tmp_path)) for text in arguments]
    code, err = _error(capsys, fill)
    assert code == 2, err
    assert err.endswith("\n") and err.count("\n") == 1, err  # one line
    assert err.startswith(f"geodex-drake {fill[0]}") and ": error: " in err, err
    for name in names:
        assert name.replace("{tmp}", str(tmp_path)) in err, err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # the output checks leave nothing behind


@pytest.mark.parametrize("command", ["run", "trials"])
def test_run_and_trials_take_every_sensor_preset(command):
    from geodex_drake.commands import trials as trials_command
    from geodex_drake.systems.tactile_sensor import SENSOR_PRESETS
    module = {"run": run_command, "trials": trials_command}[command]
    parser = argparse.ArgumentParser()
    module.add_arguments(parser)
    extra = ["--n", "2"] if command == "trials" else []
    for preset in ("ideal", "hardware", "paper", "saturating"):
        assert preset in SENSOR_PRESETS
        assert parser.parse_args(["wrench_grasp", *extra, "--sensor", preset]).sensor == preset
    assert "saturating" in parser.format_help()


@pytest.mark.alone  # the command's wall time is bounded
def test_a_missing_output_folder_fails_at_once():
    """The output paths are checked before the scenario is loaded and anything simulated:
    the command (a process, imports included) ends in seconds, naming the path."""
    start = time.perf_counter()
    result = geodex("run", "wrench_grasp", "--plot", "MISSING_DIR/x.png", timeout=60)
    elapsed = time.perf_counter() - start
    assert result.returncode == 2, result.stderr
    assert result.stderr == ("geodex-drake run: error: --plot MISSING_DIR/x.png: folder "
                             "MISSING_DIR does not exist\n")
    assert elapsed < 10, elapsed


def test_a_negative_seed_is_an_error_line_not_a_traceback():
    """The command itself (a process), for the case that used to end in Drake's traceback."""
    result = geodex("run", "wrench_grasp", "--seed", "-1", timeout=120)
    assert result.returncode == 2
    assert result.stderr == ("geodex-drake run: error: argument --seed: must be an integer in "
                             "[0, 2**32), got '-1'\n")


def test_an_exposed_meshcat_is_said_on_stderr(capsys, tmp_path):
    html = tmp_path / "scene.html"
    assert cli.main(["show-model", "--html", str(html), "--meshcat-host", "*"]) == 0
    assert "warning: Meshcat listens on '*' port" in capsys.readouterr().err
    assert html.stat().st_size > 10_000


def test_run_and_scenarios_take_a_scenario_file_of_ones_own(tmp_path):
    import yaml

    from geodex_drake.station.scenario import scenario_file
    entry = yaml.safe_load(scenario_file().read_text())["sphere_pinch"]
    mine = tmp_path / "mine.yaml"
    mine.write_text(yaml.safe_dump({"my_pinch": {**entry, "description": "my own pinch"}}))
    empty = tmp_path / "empty.yaml"
    empty.write_text("{}\n")
    out = tmp_path / "run.json"
    listed, ran, other, none = geodex_all(
        ("scenarios", "--scenario-file", str(mine)),
        ("run", "my_pinch", "--scenario-file", str(mine), "--duration", "0.2", "--quiet",
         "--json", str(out)),
        ("run", "sphere_pinch", "--scenario-file", str(mine), "--duration", "0.2"),
        ("scenarios", "--scenario-file", str(empty)))
    assert listed.returncode == 0 and listed.stdout == "my_pinch  my own pinch\n"
    assert ran.returncode == 0, ran.stderr
    assert ran.stdout.startswith("my_pinch:\n")
    assert "non-fingertip contact [N]" in ran.stdout
    record = json.loads(out.read_text())
    assert record["scenario"] == "my_pinch" and record["q0_sha256"]
    # 0.2 s end before the judged window (hold_start 1 s): measured over nothing, missing.
    assert record["non_fingertip_contact_N"] is None and record["judged"] is False
    # The file's scenarios only: the packaged ones are not in it.
    assert other.returncode == 2
    assert "unknown scenario 'sphere_pinch'; known: my_pinch" in other.stderr
    assert none.returncode == 2 and "holds no scenario" in none.stderr
