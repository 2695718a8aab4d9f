"""The benchmark command runs and writes its JSON (its figures are not asserted:
speed goals live in the benchmark, not in tests)."""

import json
import subprocess
import sys


def test_bench_planning_writes_the_table_and_json(tmp_path):
    out = tmp_path / "bench.json"
    result = subprocess.run(
        [sys.executable, "-m", "geodex_drake", "bench", "planning", "--steps", "4", "7",
         "--repeats", "1", "--json", str(out)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "Table II" in result.stdout and "speed-up" in result.stdout
    report = json.loads(out.read_text())
    for steps in ("4", "7"):
        row = report["steps"][steps]
        assert row["socp_s"] > 0 and row["geometric_s"] > 0
        assert row["ratio"] == row["socp_s"] / row["geometric_s"]
    assert report["estimator_us"] > 0


def test_bench_rejects_bad_arguments():
    result = subprocess.run([sys.executable, "-m", "geodex_drake", "bench", "planning",
                             "--steps", "0"], capture_output=True, text=True, timeout=120)
    assert result.returncode != 0
    assert "argument --steps: must be an integer >= 1, got '0'" in result.stderr


def test_bench_sim_reports_the_real_time_factor_and_the_split(tmp_path):
    out = tmp_path / "sim.json"
    result = subprocess.run(
        [sys.executable, "-m", "geodex_drake", "bench", "sim", "sphere_pinch", "--duration", "0.2",
         "--json", str(out)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    report = json.loads(out.read_text())
    assert report["real_time_factor"] > 0 and report["duration_s"] == 0.2
    assert set(report["share"]) >= {"tactile_sensor", "force_estimator", "force_planner",
                                    "admittance_controller", "plant_and_rest"}
    assert abs(sum(report["share"].values()) - 1.0) < 1e-9
    assert report["share"]["tactile_sensor"] > 0  # its callback was found and timed
