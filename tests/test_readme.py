"""The README and the docs: the set-up commands are the ones CI runs, every python example
in README.md and docs/**/*.md runs, the README stays a short front door, and every measured
section of docs/results.md says which command produced it."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PYTHON_BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)
README_MAX_LINES = 200
# Words that belong to a lab notebook, not to the front door.
FORBIDDEN_IN_README = ("this machine", "this session", "while developing", "at the final code",
                       "on the way", "for whoever")
REQUIRED_DOCS = ("design.md", "systems.md", "scenarios.md", "results.md")


def setup_commands():
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Set-up", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    return [line for line in block.splitlines() if line.strip()]


def test_readme_has_exactly_two_setup_commands():
    install_and_run, install_and_test = setup_commands()
    assert "pip install ." in install_and_run and "geodex-drake" in install_and_run
    assert "pip install '.[test]'" in install_and_test and "pytest" in install_and_test


def test_ci_runs_the_readme_test_command_in_a_fresh_venv():
    ci = (ROOT / ".ci" / "run").read_text()
    _, install_and_test = setup_commands()
    assert install_and_test in ci.splitlines()
    assert "rm -rf .venv" in ci and "set -euo pipefail" in ci


def test_the_test_command_runs_two_workers_that_the_test_extras_install():
    """The suite runs in two pytest-xdist workers, one file's tests in one worker (its
    module fixtures set up once); the wall-clock tests, marked `alone`, run while no other
    test does (tests/conftest.py)."""
    import tomllib
    _, install_and_test = setup_commands()
    words = shlex.split(install_and_test.split("&&")[-1])
    assert words == [".venv/bin/pytest", "-n", "2", "--dist", "loadfile"], words
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert any(re.match(r"pytest-xdist\b", requirement)
               for requirement in project["optional-dependencies"]["test"])


def test_readme_has_no_unfilled_placeholder():
    readme = (ROOT / "README.md").read_text()
    assert not re.search(r"\b[A-Z]+_(TABLE|SECTION)\b", readme)


def doc_files():
    """README.md and every Markdown file under docs/, as paths relative to the root."""
    return [Path("README.md")] + sorted(p.relative_to(ROOT) for p in DOCS.rglob("*.md"))


def python_blocks(path: Path) -> list[str]:
    return PYTHON_BLOCK.findall((ROOT / path).read_text())


def run_blocks(path: Path) -> None:
    """Runs the file's python blocks in order in one namespace; a failure names the file
    and the block."""
    namespace = {"__name__": f"docs:{path}"}
    for number, block in enumerate(python_blocks(path), start=1):
        where = f"{path}, python block {number}"
        try:
            exec(compile(block, where, "exec"), namespace)
        except Exception as error:
            pytest.fail(f"{where} fails: {type(error).__name__}: {error}\n--- the block ---\n"
                        f"{block}", pytrace=False)


def test_readme_python_examples_run():
    blocks = python_blocks(Path("README.md"))
    assert len(blocks) >= 2
    run_blocks(Path("README.md"))


@pytest.mark.parametrize("path", [p for p in doc_files()
                                  if p != Path("README.md") and python_blocks(p)], ids=str)
def test_docs_python_examples_run(path):
    run_blocks(path)


def test_docs_have_python_examples():
    """The blocks above are collected by their fence: a typo in it would skip a file."""
    with_examples = {str(p) for p in doc_files() if python_blocks(p)}
    assert {"docs/design.md", "docs/geometry.md", "docs/systems.md", "docs/models.md",
            "docs/scenarios.md"} <= with_examples
    for path in doc_files():
        for fence in re.findall(r"^```(\S*)", (ROOT / path).read_text(), re.M):
            assert fence.lower() not in ("py", "python3", "pycon"), (
                f"{path}: a ```{fence} block would not run; use ```python or ```text")


def test_readme_is_a_short_front_door():
    readme = (ROOT / "README.md").read_text()
    lines = readme.splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"
    lower = readme.lower()
    found = [phrase for phrase in FORBIDDEN_IN_README if phrase in lower]
    assert not found, f"README.md contains {found}"
    hashes = [word for word in re.findall(r"\b[0-9a-f]{7,40}\b", readme)
              if re.search(r"[0-9]", word) and re.search(r"[a-f]", word)]
    assert not hashes, f"README.md contains commit hashes {hashes} (they belong in docs/)"


def test_readme_sections_in_order():
    headings = re.findall(r"^## (.+)$", (ROOT / "README.md").read_text(), re.M)
    assert headings == ["Set-up", "Quickstart", "Results", "Documentation", "Layout",
                        "Attribution", "How to cite"]


def test_the_docs_exist():
    for name in REQUIRED_DOCS:
        assert (DOCS / name).is_file(), f"docs/{name} is missing"


def test_every_result_says_its_command():
    text = (DOCS / "results.md").read_text()
    sections = re.split(r"^(?=## )", text, flags=re.M)[1:]
    assert len(sections) >= 10
    for section in sections:
        heading = section.splitlines()[0]
        assert re.search(r"^(Command\b|\$ geodex-drake|```bash)", section, re.M), (
            f"docs/results.md: '{heading}' has no Command line")
        assert re.search(r"^Recorded: \d{4}-\d\d-\d\d", section, re.M), (
            f"docs/results.md: '{heading}' has no 'Recorded: DATE' line")


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", path.read_text(), flags=re.S | re.M)
    return {_anchor(h) for h in re.findall(r"^#+ (.+)$", text, re.M)}


def test_links_resolve():
    """Every relative link of README.md and docs/ names a file of the repository, and an
    anchor that its headings make; none leaves the repository."""
    for path in doc_files():
        text = re.sub(r"^```.*?^```", "", (ROOT / path).read_text(), flags=re.S | re.M)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+:", target):
                continue
            name, _, anchor = target.partition("#")
            linked = ((ROOT / path).parent / name).resolve() if name else ROOT / path
            assert linked.is_relative_to(ROOT), f"{path}: {target} leaves the repository"
            assert linked.exists(), f"{path}: {target} does not exist"
            if anchor:
                assert anchor in _anchors(linked), f"{path}: {target}: no heading #{anchor}"


def test_docs_stand_alone():
    for path in doc_files():
        text = (ROOT / path).read_text()
        assert "DESIGN" + ".md" not in text and "../" + "shared" not in text, (
            f"{path} refers to a file outside the repository")


def test_readme_main_command_runs_in_short(tmp_path):
    """The first set-up command's job, shortened to 0.3 s of simulated time."""
    install_and_run, _ = setup_commands()
    job = shlex.split(install_and_run.split("&&")[-1])
    assert Path(job[0]).name == "geodex-drake" and job[1] == "run"
    result = subprocess.run([sys.executable, "-m", "geodex_drake", *job[1:], "--duration", "0.3",
                             "--quiet"], cwd=tmp_path, capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stderr
    assert "estimated (seed 0)" in result.stdout and "raw (seed 0)" in result.stdout
    for feedback in ("estimated", "raw"):
        assert (tmp_path / f"wrench_{feedback}.png").stat().st_size > 10_000
        assert (tmp_path / f"wrench_{feedback}.html").stat().st_size > 100_000
