"""The benchmark command runs and writes its JSON (its figures are not asserted:
speed goals live in the benchmark, not in tests), and the time split finds every system."""

import json
import subprocess
import sys

import pytest

from geodex_drake.bench import system_callbacks
from geodex_drake.scenario import LoadScenario
from geodex_drake.station import MakeStation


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
        assert row["socp_s"] > 0 and row["geometric_s"] > 0 and row["geometric_per_step_s"] > 0
    assert report["estimator_us"] > 0


def test_bench_rejects_bad_arguments():
    result = subprocess.run([sys.executable, "-m", "geodex_drake", "bench", "planning",
                             "--steps", "0"], capture_output=True, text=True, timeout=120)
    assert result.returncode != 0
    assert "argument --steps: must be an integer >= 1, got '0'" in result.stderr


def test_bench_sim_reports_the_real_time_factor_and_the_split(tmp_path):
    out = tmp_path / "sim.json"
    result = subprocess.run(
        [sys.executable, "-m", "geodex_drake", "bench", "sim", "sphere_pinch", "--duration", "1.0",
         "--set", "tactile.enable_noise=false", "--json", str(out)],
        capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    report = json.loads(out.read_text())
    assert report["real_time_factor"] > 0 and report["duration_s"] == 1.0
    assert report["overrides"] == {"tactile": {"enable_noise": False}, "duration": 1.0}
    # the pinch touches by 1 s: some of the 168 taxels read, never more than there are
    assert report["taxels"] == 168
    assert 0 < report["taxels_read_at_once"] <= report["taxels_read"] <= 168
    assert "taxels that read:" in result.stdout
    assert set(report["share"]) == {*system_callbacks(), "plant_and_rest"}
    for name in system_callbacks():
        assert report["share"][name] > 0, name  # its callback was found in the profile


@pytest.fixture(scope="module")
def sphere_station():
    return MakeStation(LoadScenario(scenario_name="sphere_pinch"))


@pytest.mark.parametrize("name", list(system_callbacks()))
def test_each_systems_callback_is_the_one_its_station_subsystem_runs(name, sphere_station):
    """The time split's table names, per station subsystem, its class and a method of that
    class (a renamed callback, or a subsystem renamed or of another class, fails here)."""
    system_class, method = system_callbacks()[name]
    assert callable(getattr(system_class, method, None)), f"{system_class.__name__}.{method}"
    assert type(sphere_station.GetSubsystemByName(name)) is system_class
