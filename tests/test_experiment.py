"""A run's metrics from synthetic logs (no simulation): the force error is measured where the
grasp touches, and is missing (None, n/a), not 0 N, when it never does."""

import json

import numpy as np
import pytest

from geodex_drake import trials
from geodex_drake.experiment import ExperimentResult, FormatSummary, grasp_metrics
from geodex_drake.models.taxels import FINGERS
from geodex_drake.report import table_iii_rows
from geodex_drake.scenario import LoadScenario

# The force error's window is [1, 2] s; the object stays put in the hand.
SCENARIO = LoadScenario(scenario_name="wrench_grasp", overrides={"metrics": {
    "convergence_time": 1.0, "hold_start": 0.5, "lift_end": 2.0, "lift_height": 0.0}})
GRASP = [FINGERS.index(f) for f in SCENARIO.grasp.fingers]  # thumb, index, middle
TIMES = np.round(np.arange(0.0, 3.0 + 1e-9, 0.01), 10)


def result(*, touching, sensed=None):
    """Every finger of the grasp is asked for 2 N along y, the estimate (fed back) reads
    1.5 N and the truth is 2.25 N where it touches (touching: (K, 4) bool); where a finger
    does not touch, all three are 0, as the planner's and the estimator's outputs are.
    sensed: where the fingertips read a force (in_contact; default: where they touch)."""
    k = len(TIMES)
    sensed = touching if sensed is None else sensed
    forces = {}
    for name, value, where in (("desired", 2.0, sensed), ("estimated", 1.5, sensed),
                               ("true", 2.25, touching)):
        f = np.zeros((k, len(FINGERS), 3))
        f[:, GRASP, 1] = value
        f[~where] = 0.0
        forces[name] = f
    return ExperimentResult(
        scenario=SCENARIO.name, feedback="estimated", seed=0, fingers=SCENARIO.grasp.fingers,
        times=TIMES, raw=forces["estimated"].copy(), object_position=np.zeros((k, 3)),
        object_rotation=np.tile(np.eye(3), (k, 1, 1)), hand_position=np.zeros((k, 3)),
        hand_rotation=np.tile(np.eye(3), (k, 1, 1)), planner_status=np.zeros(k),
        estimator_status=np.zeros(k), in_contact=sensed, **forces)


def contact(*, until=np.inf, fingers=GRASP):
    touching = np.zeros((len(TIMES), len(FINGERS)), dtype=bool)
    touching[np.ix_(TIMES < until, fingers)] = True
    return touching


def test_the_force_error_is_the_mean_over_the_touching_fingers_in_the_window():
    held = grasp_metrics(result(touching=contact()), SCENARIO)
    assert held["force_error_N"] == pytest.approx(0.5)       # |2 - 1.5|
    assert held["force_error_true_N"] == pytest.approx(0.25)  # |2 - 2.25|
    # Dropped at 1.5 s, halfway through the window: the error while it was held, not
    # diluted by the zeros after the drop (that would read 0.5 * 50 / 101 = 0.25 N).
    dropped = grasp_metrics(result(touching=contact(until=1.5)), SCENARIO)
    assert dropped["force_error_N"] == pytest.approx(0.5)
    # The middle finger never touches: it has no error to count (it would read 0.33 N).
    two = grasp_metrics(result(touching=contact(fingers=GRASP[:2])), SCENARIO)
    assert two["force_error_N"] == pytest.approx(0.5)


def test_without_contact_in_the_window_the_force_error_is_missing_not_zero():
    # Dropped before the window opens, though a fingertip reads a force (its hysteresis)
    # until 1.05 s: a reading without contact is no error of the grasp's (it would read
    # 0.5 N from those 5 samples).
    sensed = contact(until=0.8)
    sensed[TIMES < 1.05, GRASP[1]] = True
    run = result(touching=contact(until=0.8), sensed=sensed)
    run.metrics = grasp_metrics(run, SCENARIO)
    assert run.metrics["force_error_N"] is None and run.metrics["force_error_true_N"] is None
    record = run.record()
    assert '"force_error_N": null' in json.dumps(record)
    summary = FormatSummary([run]).splitlines()
    assert [line.split()[-1] for line in summary if line.startswith("force error")] == [
        "n/a", "n/a"]
    # Table III (trials and report): the trial counts as a failure without a force error.
    held = {**record, "success": True, "force_error_N": 0.5, "trial": 1}
    document = {"scenario": SCENARIO.name, "seed": 0, "overrides": {}, "feedback": {
        feedback: {**stats, "records": [record, held]}
        for feedback, stats in trials.summarize([{**record, "trial": 0}, held]).items()}}
    stats = document["feedback"]["estimated"]
    assert stats["force_error_N"]["failure"] == {"n": 0, "mean": None, "std": None}
    assert stats["force_error_N"]["success"]["mean"] == 0.5
    row_text = trials.format_summary(document).splitlines()[-1]
    assert row_text.split()[-3:] == ["0.500", "(1)", "n/a"], row_text
    (row,) = table_iii_rows([document])
    assert (row["force error, successes [N]"], row["force error, failures [N]"]) == (
        "0.500 (1)", "n/a")
