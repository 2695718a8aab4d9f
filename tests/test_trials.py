"""geodex-drake trials: seeds and perturbations, the Wilson interval, the summary, resuming
from the JSON file, and the dask backend giving the local backend's metrics."""

import json
import re
import shlex
import signal
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest

from geodex_drake import cli
from geodex_drake.experiments import trials
from geodex_drake.experiments.result import positions_sha256
from geodex_drake.station.scenario import LoadScenario

# 0.3 s trials, judged from 0.1 s on so that every metric has a value to compare.
SHORT = ["--duration", "0.3", "--set", "metrics.convergence_time=0.1",
         "--set", "metrics.hold_start=0.1"]
SHORT_OVERRIDES = {"metrics": {"convergence_time": 0.1, "hold_start": 0.1}, "duration": 0.3}
TIMING = ("wall_time_s", "real_time_factor")


def _metrics(record):
    return {key: value for key, value in record.items() if key not in TIMING}


def _records(document):
    return {(r["feedback"], r["trial"]): r for group in document["feedback"].values()
            for r in group["records"]}


def test_wilson_interval_known_values():
    assert trials.wilson_interval(8, 10) == pytest.approx((0.4902, 0.9433), abs=5e-5)
    assert trials.wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=5e-5)
    assert trials.wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=5e-5)
    assert trials.wilson_interval(1, 2, z=0) == (0.5, 0.5)
    with pytest.raises(ValueError, match="n must be"):
        trials.wilson_interval(0, 0)
    with pytest.raises(ValueError, match="successes must be"):
        trials.wilson_interval(3, 2)


def test_summarize_counts_and_splits_the_force_errors():
    records = [{"feedback": "raw", "success": False, "force_error_N": 1.5},
               {"feedback": "estimated", "success": True, "force_error_N": 0.1},
               {"feedback": "estimated", "success": True, "force_error_N": 0.3},
               {"feedback": "estimated", "success": False, "force_error_N": 2.0},
               {"feedback": "estimated", "success": False, "force_error_N": None},
               {"feedback": "raw", "success": False, "force_error_N": 1.7}]
    summary = trials.summarize(records)
    assert list(summary) == ["estimated", "raw"]  # FEEDBACK order
    estimated, raw = summary["estimated"], summary["raw"]
    assert (estimated["n"], estimated["successes"], estimated["success_rate"]) == (4, 2, 0.5)
    assert (estimated["ci_low"], estimated["ci_high"]) == trials.wilson_interval(2, 4)
    assert estimated["force_error_N"]["success"] == pytest.approx(
        {"n": 2, "mean": 0.2, "std": np.std([0.1, 0.3], ddof=1)})
    assert estimated["force_error_N"]["failure"] == {"n": 1, "mean": 2.0, "std": None}
    assert (raw["n"], raw["successes"], raw["ci_low"]) == (2, 0, 0.0)
    assert raw["force_error_N"]["success"] == {"n": 0, "mean": None, "std": None}
    assert raw["force_error_N"]["failure"]["mean"] == pytest.approx(1.6)


def test_perturbations_move_the_contacts_along_their_faces_from_the_seed_only():
    scenario = LoadScenario(scenario_name="cylinder_grasp")  # normals not along the axes too
    state = np.random.get_state()
    offsets = trials.contact_offsets(scenario, 7)
    assert np.array_equal(offsets, trials.contact_offsets(scenario, 7))
    assert not np.allclose(offsets, trials.contact_offsets(scenario, 8))
    assert np.array_equal(np.random.get_state()[1], state[1])  # no global RNG
    normals = np.asarray(scenario.grasp.contact_normals, dtype=float)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    assert np.allclose(np.sum(offsets * normals, axis=1), 0, atol=1e-15)  # tangential
    assert 0 < np.max(np.linalg.norm(offsets, axis=1)) <= np.sqrt(2) * trials.CONTACT_SHIFT
    overrides = trials.trial_overrides(scenario, 7)
    assert overrides["random_seed"] == 7
    assert np.allclose(np.asarray(overrides["grasp"]["contact_points"]),
                       np.asarray(scenario.grasp.contact_points) + offsets)

    specs = trials.make_specs("wrench_grasp", n=3, seed=5, overrides={"duration": 0.3})
    assert [(s.feedback, s.index, s.seed) for s in specs] == [
        (f, i, 5 + i) for i in range(3) for f in ("estimated", "raw")]
    for estimated, raw in zip(specs[::2], specs[1::2]):  # paired: the same draws
        assert estimated.overrides == {**raw.overrides, "feedback": "estimated"}
        assert estimated.perturbation == raw.perturbation
        assert estimated.overrides["random_seed"] == estimated.seed
        assert estimated.overrides["duration"] == 0.3


def test_a_pivot_trial_records_its_angle():
    (spec,) = trials.make_specs("cube_pivot", n=1, feedbacks=["raw"], seed=2,
                                overrides={"duration": 0.3})
    record = trials.run_trial(spec)
    assert (record["scenario"], record["feedback"], record["trial"], record["seed"]) == (
        "cube_pivot", "raw", 0, 2)
    assert record["angle_times_s"] == pytest.approx([0.0, 0.1, 0.2, 0.3])
    assert record["angle_reference_deg"] == pytest.approx([58.0] * 4)
    assert len(record["angle_deg"]) == 4 and record["angle_deg"][0] == pytest.approx(58.0)


def _cli_error(capsys, *arguments):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["trials", *arguments])
    return exit_info.value.code, capsys.readouterr().err


def test_bad_arguments_are_clear_errors(capsys, tmp_path):
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"format": trials.FORMAT, "scenario": "wrench_grasp",
                                 "seed": 0, "overrides": {"duration": 1.0}, "feedback": {}}))
    for arguments, message in [
            (("wrench_grasp", "--n", "0"), "argument --n: must be an integer >= 1, got '0'"),
            (("hammer_grasp", "--n", "2"), "unknown scenario 'hammer_grasp'"),
            (("wrench_grasp", "--n", "2", "--workers", "0"), "argument --workers: must be an"),
            (("wrench_grasp", "--n", "2", "--backend", "ray"), "invalid choice: 'ray'"),
            (("wrench_grasp", "--n", "2", "--scheduler", "tcp://x:1"), "needs backend 'dask'"),
            (("wrench_grasp", "--n", "2", "--json", str(other)), "holds trials of another run")]:
        code, err = _cli_error(capsys, *arguments)
        assert code == 2, err
        assert message in err and "Traceback" not in err
    with pytest.raises(ValueError, match="backend must be one of"):
        trials.run_trials("wrench_grasp", n=1, backend="ray")


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """2 trials per feedback in 2 spawned processes, through the command line."""
    path = tmp_path_factory.mktemp("trials") / "trials.json"
    result = subprocess.run([sys.executable, "-m", "geodex_drake", "trials", "wrench_grasp",
                             "--n", "2", "--workers", "2", "--seed", "3", *SHORT,
                             "--json", str(path)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return result, path, json.loads(path.read_text())


def test_the_command_prints_table_iii_and_writes_the_records(local_run):
    result, path, document = local_run
    assert "[trials wrench_grasp] 4/4 done; successes estimated" in result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == "wrench_grasp (seeds 3-4):"
    assert lines[1].split()[:3] == ["feedback", "success", "95%"]
    assert [line.split()[0] for line in lines[2:4]] == ["estimated", "raw"]
    # 0.3 s runs end before the wrench's judged window (lift_end 6 s): said, not hidden.
    assert lines[4] == ("note: 4 trial(s) ended before the judged window (metrics.lift_end) "
                        "and count as failures: their success is not judged")
    # The grasps' identity: one digest of every trial's q0_sha256.
    assert lines[5:] == [f"grasps: {trials.grasps_digest(document)[:12]} (the digest of every "
                         f"trial's q0_sha256, by seed; each trial's is in its JSON record)"]
    assert (document["scenario"], document["seed"]) == ("wrench_grasp", 3)
    assert document["overrides"] == SHORT_OVERRIDES
    assert document["command"] == shlex.join([  # for the report
        "geodex-drake", "trials", "wrench_grasp", "--n", "2", "--workers", "2", "--seed", "3",
        *SHORT, "--json", str(path)])
    assert not path.with_name(path.name + ".tmp").exists()
    for feedback, group in document["feedback"].items():
        assert group["n"] == 2 and group["successes"] == sum(r["success"]
                                                             for r in group["records"])
        assert (group["ci_low"], group["ci_high"]) == trials.wilson_interval(
            group["successes"], 2)
        assert [(r["trial"], r["seed"], r["feedback"]) for r in group["records"]] == [
            (0, 3, feedback), (1, 4, feedback)]
        for record in group["records"]:
            assert record["force_error_N"] is not None and record["lift_m"] is not None
            assert len(record["perturbation"]["contact_offsets_m"]) == 3
            assert "angle_deg" not in record  # not a pivot
    records = _records(document)
    for trial in (0, 1):  # paired: the same perturbation and grasp for both feedback signals
        assert (records["estimated", trial]["perturbation"]
                == records["raw", trial]["perturbation"])
        assert records["estimated", trial]["q0_sha256"] == records["raw", trial]["q0_sha256"]
        assert re.fullmatch("[0-9a-f]{64}", records["raw", trial]["q0_sha256"])
    assert records["estimated", 0]["perturbation"] != records["estimated", 1]["perturbation"]
    # Another perturbation, another grasp.
    assert records["estimated", 0]["q0_sha256"] != records["estimated", 1]["q0_sha256"]


def test_a_rerun_runs_only_the_missing_trials(local_run, tmp_path, monkeypatch, request):
    _, original, document = local_run
    path = tmp_path / "resumed.json"
    deleted = document["feedback"]["raw"]["records"].pop(1)  # as if killed before it ended
    path.write_text(json.dumps(document))
    ran = []

    def counting_run_trial(spec):
        ran.append(spec.key)
        return real_run_trial(spec)

    real_run_trial = trials.run_trial
    monkeypatch.setattr(trials, "run_trial", counting_run_trial)
    resumed = trials.run_trials("wrench_grasp", n=2, seed=3, overrides=SHORT_OVERRIDES,
                                workers=1, json_path=path, progress=False)
    assert ran == [("wrench_grasp", "raw", 1, 4)]
    before, after = _records(json.loads(original.read_text())), _records(resumed)
    assert set(after) == set(before)
    for key in before:
        if key != ("raw", 1):
            assert after[key] == before[key]  # kept as they were, wall time included
    # run again in this process, the trial gives the spawned worker's metrics (with
    # --ik-start-seed this process's IK has other starts than the worker's, and may find
    # another grasp: then only the record's form is compared)
    if request.config.getoption("--ik-start-seed") in (None, 0):
        assert _metrics(after["raw", 1]) == _metrics(deleted)
    else:
        assert set(after["raw", 1]) == set(deleted)
    assert json.loads(path.read_text()) == resumed
    trials.run_trials("wrench_grasp", n=2, seed=3, overrides=SHORT_OVERRIDES, workers=1,
                      json_path=path, progress=False)
    assert len(ran) == 1  # nothing left to run


def test_dask_gives_the_local_backends_metrics(local_run, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    _, _, document = local_run
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        on_dask = trials.run_trials("wrench_grasp", n=2, feedbacks=["estimated"], seed=3,
                                    overrides=SHORT_OVERRIDES, backend="dask",
                                    scheduler=cluster.scheduler_address,
                                    json_path=tmp_path / "dask.json", progress=False)
    local = _records(document)
    records = _records(on_dask)
    assert set(records) == {("estimated", 0), ("estimated", 1)}
    for key, record in records.items():
        assert _metrics(record) == _metrics(local[key])  # exactly: deterministic


@pytest.mark.alone  # the trials' wall time and the stop are timed
@pytest.mark.parametrize("signal_number", [signal.SIGINT, signal.SIGTERM])
def test_an_interruption_stops_the_running_trials_at_once(signal_number, tmp_path):
    """The signal comes once the first record is written, while the next trials run (the
    full 8 s wrench, about 7 s of wall time each, alone on this 2-core machine): the command
    and its workers end within 4 s, well before those trials would finish. (With 1 s trials
    the bound was 3 s, about one trial's time, and a loaded CI run once took 3.04 s.) Ctrl-C (SIGINT): status 130, the finished records kept in the JSON file
    and the hint to resume; SIGTERM ends the command at once (no handler)."""
    path = tmp_path / "trials.json"
    process = subprocess.Popen(
        [sys.executable, "-m", "geodex_drake", "trials", "wrench_grasp", "--n", "3", "--workers",
         "2", "--quiet", "--json", str(path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while not path.exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert path.exists(), process.communicate(timeout=60)
        workers = psutil.Process(process.pid).children(recursive=True)
        process.send_signal(signal_number)
        interrupted = time.monotonic()
        stdout, stderr = process.communicate(timeout=60)
        _, alive = psutil.wait_procs(workers, timeout=max(0.1, 4.0 - (time.monotonic()
                                                                        - interrupted)))
        took = time.monotonic() - interrupted
    finally:
        process.kill()
    assert len(workers) >= 2 and not alive, f"workers still running: {alive}"
    assert took < 4.0, f"took {took:.1f} s to stop"
    records = [r for group in json.loads(path.read_text())["feedback"].values()
               for r in group["records"]]
    assert 1 <= len(records) < 6
    if signal_number == signal.SIGTERM:
        assert process.returncode == -signal.SIGTERM
        return
    assert process.returncode == 130, stderr
    assert stderr.endswith(f"geodex-drake trials: interrupted; the finished trials are in "
                           f"{path}; the same command resumes\n"), stderr
    assert "Traceback" not in stderr and stdout == ""


def test_a_trial_without_a_grasp_is_counted_as_not_run(monkeypatch):
    import geodex_drake.experiments.run
    from geodex_drake.station.grasping import InverseKinematicsError

    def no_grasp(scenario, **_):
        raise InverseKinematicsError("no grasp with ['thumb', 'index'] found in 10 attempts")

    monkeypatch.setattr(geodex_drake.experiments.run, "RunExperiment", no_grasp)
    spec = trials.make_specs("sphere_pinch", n=1, feedbacks=["estimated"])[0]
    record = trials.run_trial(spec)
    assert record["error"].startswith("no grasp") and record["success"] is False
    ran = {"scenario": "sphere_pinch", "feedback": "estimated", "trial": 1, "seed": 1,
           "success": True, "force_error_N": 0.1}
    summary = trials.summarize([record, ran])["estimated"]
    assert (summary["n"], summary["not_run"], summary["successes"]) == (1, 1, 1)
    only_errors = trials.summarize([record])["estimated"]
    assert only_errors["n"] == 0 and only_errors["success_rate"] is None
    document = {"scenario": "sphere_pinch", "feedback": {"estimated": {**only_errors,
                                                                     "records": [record]}}}
    assert "0/0 (1 not run)" in trials.format_trials_summary(document)

    def other_failure(scenario, **_):  # a RuntimeError that is not the IK's, even if it says so
        raise RuntimeError("something else broke by IK")

    monkeypatch.setattr(geodex_drake.experiments.run, "RunExperiment", other_failure)
    with pytest.raises(RuntimeError, match="something else broke"):
        trials.run_trial(spec)


# The sphere pinch in 1.5 s, its windows moved into the run: forces judged from 1 s, the
# sphere's place in the hand from 0.5 s.
PINCH = {"duration": 1.5, "metrics": {"convergence_time": 1.0, "hold_start": 0.5,
                                      "lift_end": 1.5}}


def test_shortened_trials_judge_the_grasps():
    """Three trials per feedback of the shortened sphere pinch, in two processes: each
    holds the sphere and has a force error. The negative control: one trial with the
    fingers placed 1 cm off the sphere and not closing is a failure without a force
    error (nothing touched: missing, not 0 N). (Which feedback's error is smaller is not
    judged here: compared alike, along the sensed normals, the two are 0.01-0.1 N in
    1.5 s; the full trials compare them, docs/results.md.)"""
    document = trials.run_trials("sphere_pinch", n=3, seed=0, overrides=PINCH, workers=2,
                                 progress=False)
    records = _records(document)
    estimated = document["feedback"]["estimated"]
    assert (estimated["n"], estimated["successes"]) == (3, 3)
    for (feedback, trial), record in records.items():
        assert record["success"] and record["object_displacement_m"] < 0.002
        assert 0 < record["force_error_N"] < 0.2 and 0 < record["force_error_true_N"] < 0.5
    apart = trials.run_trials("sphere_pinch", n=1, seed=0, feedbacks=["estimated"],
                              overrides={**PINCH, "grasp": {"contact_points": [
                                  [0, -0.04, 0], [0, 0.04, 0]]},  # the sphere's radius is 3 cm
                                  "admittance": {"closing_force": 0.0}},
                              workers=1, progress=False)
    (lost,) = apart["feedback"]["estimated"]["records"]
    assert not lost["success"]
    assert lost["force_error_N"] is None and lost["force_error_true_N"] is None
    assert apart["feedback"]["estimated"]["force_error_N"]["failure"]["n"] == 0

def test_the_summary_says_when_trials_ended_before_the_judged_window():
    judged = {"scenario": "sphere_pinch", "feedback": "estimated", "trial": 0, "seed": 0,
              "success": True, "judged": True, "force_error_N": 0.1}
    short = {**judged, "trial": 1, "seed": 1, "success": False, "judged": False}

    def document(records):
        return {"scenario": "sphere_pinch", "feedback": {
            feedback: {**stats, "records": records}
            for feedback, stats in trials.summarize(records).items()}}

    summary = trials.format_trials_summary(document([judged, short]))
    assert "1/2 (50%)" in summary
    assert "note: 1 trial(s) ended before the judged window" in summary
    assert "note:" not in trials.format_trials_summary(document([judged]))   # all judged: no note


def test_the_grasp_identity_ignores_float_noise_and_tells_grasps_apart():
    q0 = np.array([0.5, -1.9, 2.4, 0.0, 1.2345674999])
    digest = positions_sha256(q0)
    assert re.fullmatch("[0-9a-f]{64}", digest)
    assert positions_sha256(q0 + 1e-12) == digest            # last-bit noise
    assert positions_sha256(q0 * (1 + 1e-15)) == digest
    assert positions_sha256(np.where(q0 == 0, -1e-13, q0)) == digest  # -0 is 0
    assert positions_sha256(q0 + [0, 0, 0, 0, 2e-6]) != digest       # two micro-units
    assert positions_sha256(q0[::-1]) != digest
    with pytest.raises(ValueError, match="q must be finite"):
        positions_sha256([0.0, np.nan])
    # The summary's digest: by seed, whatever the records' order; a trial not run counts.
    records = [{"feedback": "estimated", "trial": 0, "seed": 4, "q0_sha256": "a" * 64},
               {"feedback": "raw", "trial": 0, "seed": 4, "q0_sha256": "a" * 64},
               {"feedback": "estimated", "trial": 1, "seed": 5, "q0_sha256": None}]

    def document(records):
        return {"scenario": "wrench_grasp", "feedback": {
            feedback: {**stats, "records": [r for r in records if r["feedback"] == feedback]}
            for feedback, stats in trials.summarize(records).items()}}

    assert trials.grasp_identities(document(records)) == {4: ["a" * 64], 5: [None]}
    digest = trials.grasps_digest(document(records))
    assert trials.grasps_digest(document(records[::-1])) == digest
    other = [*records[:2], {**records[2], "q0_sha256": "b" * 64}]
    assert trials.grasps_digest(document(other)) != digest
    mixed = [records[0], {**records[1], "q0_sha256": "c" * 64}]
    summary = trials.format_trials_summary(document(mixed))
    assert summary.splitlines()[-1] == ("note: seed(s) 4 started from different grasps under "
                                        "different feedback signals")
    # Records from before q0_sha256 existed: no grasps line.
    old = [{k: v for k, v in r.items() if k != "q0_sha256"} for r in records]
    assert trials.grasps_digest(document(old)) is None
    assert "grasps:" not in trials.format_trials_summary(document(old))
    # Nor for trials none of which ran (no grasp found).
    assert trials.grasps_digest(document([records[2]])) is None


def _my_scenarios(folder, name="my_pinch"):
    """A scenario file of one's own: the packaged sphere pinch under another name, as
    plain YAML (the packaged file's anchors resolved)."""
    import yaml

    from geodex_drake.station.scenario import scenario_file
    entry = yaml.safe_load(scenario_file().read_text())["sphere_pinch"]
    path = folder / "my_scenarios.yaml"
    path.write_text(yaml.safe_dump({name: entry}))
    return path


def test_trials_of_a_scenario_file_run_in_every_worker_and_resume_only_on_it(tmp_path):
    path = _my_scenarios(tmp_path)
    out = tmp_path / "trials.json"
    short = ["--duration", "1.5", "--set", "metrics.convergence_time=1.0",
             "--set", "metrics.hold_start=0.5", "--set", "metrics.lift_end=1.5"]
    # A relative path: the document keeps it absolute, for the report and a resumed run.
    command = [sys.executable, "-m", "geodex_drake", "trials", "my_pinch", "--scenario-file",
               path.name, "--n", "2", "--feedback", "estimated", "--workers", "2", *short,
               "--json", str(out), "--quiet"]
    # A missing one is an error naming the option (run meanwhile: independent of the rest).
    missing = subprocess.Popen([*command[:6], str(tmp_path / "none.yaml"), *command[7:]],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=300,
                              cwd=tmp_path)
        _, missing_err = missing.communicate(timeout=120)
    finally:
        missing.kill()
    assert missing.returncode == 2
    assert f"--scenario-file {tmp_path / 'none.yaml'}: no such file" in missing_err
    assert done.returncode == 0, done.stderr
    document = json.loads(out.read_text())
    assert document["scenario"] == "my_pinch"
    assert document["scenario_file"] == str(path.resolve())
    assert document["scenario_file_sha256"] == trials.file_sha256(path)
    records = document["feedback"]["estimated"]["records"]
    assert [r["seed"] for r in records] == [0, 1]
    assert all(r["success"] and r["q0_sha256"] for r in records), records
    # A changed file is another run: the JSON file refuses it.
    path.write_text(path.read_text().replace("mass: 0.082", "mass: 0.09"))
    again = subprocess.run(command, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert again.returncode == 2
    assert "holds trials of the scenario file as it was before a change" in again.stderr
    assert "Traceback" not in again.stderr
