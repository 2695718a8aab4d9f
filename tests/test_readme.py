"""The README's set-up commands are the ones CI runs."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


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


def test_readme_has_no_unfilled_placeholder():
    readme = (ROOT / "README.md").read_text()
    assert not re.search(r"\b[A-Z]+_(TABLE|SECTION)\b", readme)


def test_readme_python_examples_run():
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, re.S)
    assert len(blocks) >= 2
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})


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
