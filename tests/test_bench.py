"""The benchmark command runs and writes its JSON (its figures are not asserted:
speed goals live in the benchmark, not in tests), says what it is timing on stderr (not
with --quiet), and the time split finds every system."""

import io
import json
import subprocess
import sys

import pytest

from geodex_drake import cli
from geodex_drake.experiments import bench
from geodex_drake.experiments.bench import ProgressLine, system_callbacks
from geodex_drake.station.scenario import LoadScenario
from geodex_drake.station.station import MakeStation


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
        assert row["ratio_uncertain"] == row["socp_s"] / row["geometric_uncertain_s"] > 0
    assert report["estimator_us"] > 0
    single = report["single_plan"]
    assert single["ratio"] == single["socp_us"] / single["geometric_us"] > 0
    assert single["ratio_warm_start"] == single["socp_us"] / single["geometric_warm_start_us"] > 0
    assert "one plan" in result.stdout


def test_bench_planning_says_each_case_on_stderr_and_quiet_silences_it(tmp_path, capsys):
    """A line per case on stderr (off a terminal), the table on stdout, the same JSON keys
    either way; --quiet: nothing on stderr."""
    arguments = ["bench", "planning", "--steps", "3", "--repeats", "1", "--scaling-contacts",
                 "2", "--scaling-steps"]  # none: a case of the scaling table, and no other
    figures = {}
    for quiet in (False, True):
        out = tmp_path / f"bench_{quiet}.json"
        assert cli.main(arguments + ["--json", str(out)] + (["--quiet"] if quiet else [])) == 0
        captured = capsys.readouterr()
        assert "Table II" in captured.out and f"wrote {out}" in captured.out
        figures[quiet] = json.loads(out.read_text())
        if quiet:
            assert captured.err == ""
            continue
        lines = captured.err.splitlines()
        assert [line.split(";")[0] for line in lines] == [
            "[bench planning] case 1/4: Table II, 3 steps: 5 methods x 1 runs",
            "[bench planning] case 2/4: one plan: 3 methods x 1 runs",
            "[bench planning] case 3/4: scaling, 2 contacts, 300 steps: 2 methods x 1 runs",
            "[bench planning] case 4/4: the estimator: timing eq. 5"], captured.err
        assert all(line.endswith(" s") for line in lines)

    def keys(tree):
        return {k: keys(v) for k, v in tree.items()} if isinstance(tree, dict) else None

    assert keys(figures[False]) == keys(figures[True])


def test_bench_estimators_writes_the_table_and_the_json_keys(tmp_path, capsys):
    """A tiny case: the JSON has exactly the cases x methods x figures, the nominal figures
    of saturation_aware are projection's (nothing flagged), a line per stage on stderr,
    none with --quiet."""
    out = tmp_path / "estimators.json"
    arguments = ["bench", "estimators", "--grasps", "4", "--seed", "3", "--json", str(out)]
    for quiet in (False, True):
        assert cli.main(arguments + (["--quiet"] if quiet else [])) == 0
        captured = capsys.readouterr()
        assert "saturation_aware" in captured.out and f"wrote {out}" in captured.out
        if quiet:
            assert captured.err == ""
        else:
            assert [line.split(";")[0] for line in captured.err.splitlines()] == [
                "[bench estimators] stage 1/3: drawing 4 grasps: 0/4",
                "[bench estimators] stage 2/3: case nominal: grasp 1/4",
                "[bench estimators] stage 3/3: case saturated: grasp 1/4"], captured.err
    report = json.loads(out.read_text())
    methods = {"projection", "normal_consistent", "saturation_aware"}
    assert set(report["cases"]) == {"nominal", "saturated"}
    for case in report["cases"].values():
        assert set(case) == methods
        for figures in case.values():
            assert set(figures) == {"median_N", "p95_N"}
            assert 0 <= figures["median_N"] <= figures["p95_N"] < 100
    nominal = report["cases"]["nominal"]
    assert nominal["saturation_aware"] == nominal["projection"]
    assert report["seed"] == 3 and report["grasps"] == 4 and report["prior"] == "plan"
    assert report["finger_errors_per_case"] >= 12  # 3-5 fingers a grasp
    with pytest.raises(SystemExit):
        cli.main(["bench", "estimators", "--spread", "-1"])
    assert "argument --spread: must be a finite number >= 0, got '-1'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["bench", "estimators", "--clip-fraction", "0.2", "1"])
    assert "argument --clip-fraction: must be a number in [0, 1), got '1'" in \
        capsys.readouterr().err


def test_a_lower_clip_costs_projection_and_not_saturation_aware():
    """The saturated case's fault is `clip_fraction`: the same grasps and readings with the
    flagged finger dead (0, 0) instead of read at 40-70% of its load. Projection takes the
    reading as a value, so its flagged finger's error grows; saturation_aware takes it as a
    lower bound, 0 or a little more, so its error stays near (the negative control of the
    comparison, the nominal case, is identical in both)."""
    reports = {clip: bench.compare_estimators(grasps=60, seed=5, clip_fraction=clip)
               for clip in ((0.4, 0.7), (0.0, 0.0))}
    default, dead = reports[(0.4, 0.7)], reports[(0.0, 0.0)]
    assert default["clip_fraction"] == [0.4, 0.7] and dead["clip_fraction"] == [0.0, 0.0]
    assert dead["cases"]["nominal"] == default["cases"]["nominal"]
    flagged = {name: report["flagged_finger"] for name, report in reports.items()}
    assert flagged[(0.0, 0.0)]["projection"]["p95_N"] > \
        1.3 * flagged[(0.4, 0.7)]["projection"]["p95_N"]
    assert flagged[(0.0, 0.0)]["saturation_aware"]["p95_N"] < \
        1.2 * flagged[(0.4, 0.7)]["saturation_aware"]["p95_N"]
    for bad in ((0.5, 0.2), (0.0, 1.0), (-0.1, 0.3), "0.2", (0.1,)):
        with pytest.raises(ValueError, match="clip_fraction must be"):
            bench.compare_estimators(grasps=1, clip_fraction=bad)


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_line_on_a_terminal_and_in_a_log(monkeypatch):
    """On a terminal one line redrawn in place (padded over a longer one); in a log a line
    per stage, and within a stage one per HEARTBEAT_S at most; disabled, nothing."""
    for stream, expected in ((_Terminal(), "\r[b] one: 1; 0 s\r[b] one: 22; 0 s"
                                           "\r[b] two; 0 s    \n"),
                             (io.StringIO(), "[b] one: 1; 0 s\n[b] two; 0 s\n")):
        monkeypatch.setattr(sys, "stderr", stream)
        say = ProgressLine("b")
        say("one", "1")
        say("one", "22")
        say("two")
        say.close()
        assert stream.getvalue() == expected
    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    monkeypatch.setattr(bench, "HEARTBEAT_S", 0.0)
    say = ProgressLine("b")
    say("one", "1")
    say("one", "2")
    assert log.getvalue() == "[b] one: 1; 0 s\n[b] one: 2; 0 s\n"
    say = ProgressLine("b", enabled=False)
    say("three")
    say.close()
    assert log.getvalue().count("\n") == 2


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
    stages = [line for line in result.stderr.splitlines() if line.startswith("[bench sim")]
    assert [line.split(";")[0] for line in stages] == [
        "[bench sim sphere_pinch] run 1 of 2: timed",
        "[bench sim sphere_pinch] run 2 of 2: profiled (slower)"], result.stderr
    assert "t =  1.00 / 1.00 s" in result.stderr  # and the simulation's progress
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
