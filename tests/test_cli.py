"""The geodex-drake command line: scenarios, run, and its errors."""

import json
import subprocess
import sys


def geodex(*arguments, timeout=300):
    return subprocess.run([sys.executable, "-m", "geodex_drake", *arguments],
                          capture_output=True, text=True, timeout=timeout)


def test_scenarios_lists_each_with_a_line():
    result = geodex("scenarios")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert [line.split()[0] for line in lines] == ["wrench_grasp", "sphere_pinch",
                                                   "cylinder_grasp", "cube_pivot",
                                                   "screwdriver_pivot"]
    assert lines[0].split(None, 1)[1].startswith("3-finger grasp of a 0.3 kg wrench")


def test_run_prints_the_summary_side_by_side_and_writes_json(tmp_path):
    out = tmp_path / "run.json"
    result = geodex("run", "wrench_grasp", "--duration", "0.2", "--seed", "3", "--feedback",
                    "estimated", "raw", "--set", "planner.min_force=0.8", "--json", str(out))
    assert result.returncode == 0, result.stderr
    assert "estimated (seed 3)" in result.stdout and "raw (seed 3)" in result.stdout
    assert "real time factor" in result.stdout
    assert "t =  0.20 / 0.20 s" in result.stderr  # the progress lines
    records = json.loads(out.read_text())
    assert [r["feedback"] for r in records] == ["estimated", "raw"]
    for record in records:
        assert {"scenario", "feedback", "seed", "success", "force_error_N",
                "force_error_true_N", "object_rotation_deg"} <= set(record)
        assert record["seed"] == 3 and record["success"] is False  # too short to lift


def test_bad_input_is_a_clear_error_without_a_traceback():
    for arguments, message in [
            (("run", "hammer_grasp"), "unknown scenario 'hammer_grasp'"),
            (("run", "wrench_grasp", "--set", "planner.min_forse=1"), "planner.min_forse"),
            (("run", "wrench_grasp", "--set", "planner.min_force=abc"),
             "cannot set planner.min_force = 'abc'"),
            (("run", "wrench_grasp", "--set", "oops"), "--set expects KEY=VALUE")]:
        result = geodex(*arguments)
        assert result.returncode == 2, result.stderr
        assert message in result.stderr and "Traceback" not in result.stderr


def test_run_writes_the_recording_and_the_plot(tmp_path):
    html, png = tmp_path / "run.html", tmp_path / "run.png"
    result = geodex("run", "wrench_grasp", "--duration", "0.3", "--quiet", "--html", str(html),
                    "--plot", str(png))
    assert result.returncode == 0, result.stderr
    assert html.stat().st_size > 100_000 and b"<html" in html.read_bytes()[:2000].lower()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
