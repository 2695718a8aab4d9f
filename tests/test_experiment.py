"""A run's metrics from synthetic logs (no simulation): the force error is measured where the
grasp touches, and is missing (None, n/a), not 0 N, when it never does; a run too short for
its windows is not judged; a contact of the robot outside the grasp's fingertips fails it.
And the phases of the scenarios, and the wrench grasp simulated with and without a phalanx
pressing the wrench."""

import dataclasses as dc
import json

import numpy as np
import pytest

from geodex_drake.experiments import trials
from geodex_drake.experiments.metrics import grasp_metrics
from geodex_drake.experiments.result import ExperimentResult, Phase, scenario_phases
from geodex_drake.experiments.summary import NOT_JUDGED, format_summary, metric_rows, metric_text
from geodex_drake.experiments.report import table_iii_rows
from geodex_drake.experiments.run import RunExperiment
from geodex_drake.models.catalog import directives_file, model_file
from geodex_drake.station.motion import GetObjectBody
from geodex_drake.station.scenario import LoadScenario
from geodex_drake.station.station import MakeStation

# The force error's window is [1, 2] s; the object stays put in the hand.
SCENARIO = LoadScenario(scenario_name="wrench_grasp", overrides={"metrics": {
    "convergence_time": 1.0, "hold_start": 0.5, "lift_end": 2.0, "lift_height": 0.0}})
HAND = SCENARIO.robot.layout().fingers  # the hand's fingers: thumb, index, middle, ring
GRASP = [HAND.index(f) for f in SCENARIO.grasp.fingers]  # thumb, index, middle
TIMES = np.round(np.arange(0.0, 3.0 + 1e-9, 0.01), 10)


def result(*, touching, sensed=None, non_fingertip=None):
    """Every finger of the grasp is asked for 2 N along y, the estimate (fed back) reads
    1.5 N and the truth is 2.25 N where it touches (touching: (K, 4) bool); where a finger
    does not touch, all three are 0, as the planner's and the estimator's outputs are.
    sensed: where the fingertips read a force (in_contact; default: where they touch).
    non_fingertip: (K,) the robot's contact force outside the grasp's fingertips [N]
    (default: none)."""
    k = len(TIMES)
    sensed = touching if sensed is None else sensed
    forces = {}
    for name, value, where in (("desired", 2.0, sensed), ("estimated", 1.5, sensed),
                               ("true", 2.25, touching)):
        f = np.zeros((k, len(HAND), 3))
        f[:, GRASP, 1] = value
        f[~where] = 0.0
        forces[name] = f
    return ExperimentResult(
        scenario=SCENARIO.name, feedback="estimated", seed=0, fingers=SCENARIO.grasp.fingers,
        hand_fingers=HAND, times=TIMES,
        non_fingertip_contact=np.zeros(k) if non_fingertip is None else non_fingertip,
        raw=forces["estimated"].copy(), object_position=np.zeros((k, 3)),
        object_rotation=np.tile(np.eye(3), (k, 1, 1)), hand_position=np.zeros((k, 3)),
        hand_rotation=np.tile(np.eye(3), (k, 1, 1)), planner_status=np.zeros(k),
        estimator_status=np.zeros(k), in_contact=sensed, **forces)


def contact(*, until=np.inf, fingers=GRASP):
    touching = np.zeros((len(TIMES), len(HAND)), dtype=bool)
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
    summary = format_summary([run]).splitlines()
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
    row_text = trials.format_trials_summary(document).splitlines()[-1]
    assert row_text.split()[-3:] == ["0.500", "(1)", "n/a"], row_text
    (row,) = table_iii_rows([document])
    assert (row["force error, successes [N]"], row["force error, failures [N]"]) == (
        "0.500 (1)", "n/a")


def test_a_run_that_ends_before_its_windows_is_not_judged():
    held = result(touching=contact())
    judged = grasp_metrics(held, SCENARIO)
    assert judged["judged"] and judged["success"]
    # A run whose duration (1.5 s) ends before lift_end (2 s; judged by the scenario's
    # duration, so the same logs serve): the figures are measured over what there is, but
    # the run is no success, shown as n/a.
    short = dc.replace(SCENARIO, duration=1.5)
    held.metrics = grasp_metrics(held, short)
    assert held.metrics["judged"] is False and held.metrics["success"] is False
    assert held.metrics["force_error_N"] == pytest.approx(0.5)
    assert held.record()["judged"] is False and held.record()["success"] is False
    assert metric_text(held.metrics, "success") == NOT_JUDGED
    (line,) = [line for line in format_summary([held]).splitlines() if line.startswith("success")]
    assert line.split(None, 1)[1].strip() == NOT_JUDGED
    # A judged failure still reads "no".
    dropped = grasp_metrics(result(touching=contact(until=1.5)), SCENARIO)
    assert metric_text(dropped, "success") == "no" and not dropped["success"]


def test_metric_rows_label_the_metrics_with_units_and_n_a():
    metrics = {"success": True, "judged": True, "force_error_N": 0.0312,
               "force_error_true_N": None, "object_displacement_m": 0.0025, "lift_m": 0.0499,
               "angle_rms_deg": 0.397}
    assert metric_rows(metrics) == [
        ("success", "yes"), ("force error, fed back [N]", "0.031"),
        ("force error, true [N]", "n/a"), ("object displacement [mm]", "2.5"),
        ("lift [cm]", "5.0"), ("angle RMS error [deg]", "0.40")]


def test_the_phases_of_a_lift_and_of_a_pivot():
    wrench = LoadScenario(scenario_name="wrench_grasp")   # arm_motion times [0, 3, 4, 6, 7]
    assert scenario_phases(wrench) == [Phase("grasp", 0.0, 3.0), Phase("lift", 3.0, 4.0),
                                      Phase("hold lifted", 4.0, 6.0), Phase("put down", 6.0, 7.0),
                                      Phase("on table", 7.0, 8.0)]
    assert scenario_phases(dc.replace(wrench, duration=3.5)) == [Phase("grasp", 0.0, 3.0),
                                                                Phase("lift", 3.0, 3.5)]
    cube = LoadScenario(scenario_name="cube_pivot")       # pivot.times [2, 8], duration 10
    assert scenario_phases(cube) == [Phase("grasp", 0.0, 2.0), Phase("turn", 2.0, 8.0),
                                    Phase("hold", 8.0, 10.0)]
    assert scenario_phases(LoadScenario(scenario_name="sphere_pinch")) == [
        Phase("grasp", 0.0, 5.0)]                          # no arm motion
    sideways = LoadScenario(scenario_name="wrench_grasp", overrides={"arm_motion": {
        "times": [1.0, 2.0, 2.5], "offsets": [[0, 0, 0], [0.03, 0, 0.01], [0.03, 0, 0.01]]}})
    assert scenario_phases(sideways) == [Phase("grasp", 0.0, 1.0), Phase("move", 1.0, 2.0),
                                        Phase("hold lifted", 2.0, 8.0)]


def test_a_contact_outside_the_grasps_fingertips_in_the_window_is_no_success():
    # The window is hold_start 0.5 s to lift_end 2 s; the limit
    # metrics.max_non_fingertip_contact 0.05 N.
    def trace(*pieces):
        force = np.zeros(len(TIMES))
        for start, end, value in pieces:
            force[(TIMES >= start) & (TIMES < end)] = value
        return force

    pressed = result(touching=contact(), non_fingertip=trace((1.0, 1.2, 0.2)))
    pressed.metrics = grasp_metrics(pressed, SCENARIO)
    assert pressed.metrics["non_fingertip_contact_N"] == pytest.approx(0.2)
    assert pressed.metrics["success"] is False and pressed.metrics["judged"] is True
    # Nothing else tells it from a success: the same run without the contact succeeds.
    clean = grasp_metrics(result(touching=contact()), SCENARIO)
    assert clean["success"] is True and clean["non_fingertip_contact_N"] == 0.0
    assert {k: v for k, v in clean.items() if k not in ("success", "non_fingertip_contact_N")} \
        == {k: v for k, v in pressed.metrics.items()
            if k not in ("success", "non_fingertip_contact_N")}
    # Outside the window (the fingers closing, before hold_start) it is not judged; at the
    # limit it passes.
    early = grasp_metrics(result(touching=contact(), non_fingertip=trace(
        (0.1, 0.4, 3.0), (1.0, 1.2, 0.05))), SCENARIO)
    assert early["non_fingertip_contact_N"] == pytest.approx(0.05) and early["success"]
    # max_non_fingertip_contact None: measured, not judged.
    unjudged = dc.replace(SCENARIO, metrics=dc.replace(SCENARIO.metrics,
                                                       max_non_fingertip_contact=None))
    measured = grasp_metrics(pressed, unjudged)
    assert measured["non_fingertip_contact_N"] == pytest.approx(0.2) and measured["success"]
    # The summary and the JSON record show it.
    (line,) = [line for line in format_summary([pressed]).splitlines()
               if line.startswith("non-fingertip contact [N]")]
    assert line.split()[-1] == "0.200"
    assert json.loads(json.dumps(pressed.record()))["non_fingertip_contact_N"] == \
        pytest.approx(0.2)


# The wrench grasp with a phalanx pressing the wrench: a soft bump (a sphere of point-contact
# stiffness BUMP_STIFFNESS) added to the wrench's body where the hand's non-fingertip body
# nearest to it is, BUMP_OVERLAP inside that body at the start. Built from the grasp the IK
# found, so that the phalanx touches on any machine; soft, so that the grasp holds as well
# as without it (the run's other figures pass) and only the contact tells them apart.
BUMP_STIFFNESS = 300.0  # [N/m]
BUMP_OVERLAP = 0.001    # [m]


def _nearest_phalanx(station, scenario):
    """(distance [m], the point p_WL of the hand's non-fingertip body nearest the object,
    the unit direction from it into the object in W) at the station's start."""
    plant = station.GetSubsystemByName("plant")
    context = plant.GetMyContextFromRoot(station.CreateDefaultContext())
    query = plant.get_geometry_query_input_port().Eval(context)
    inspector = query.inspector()
    hand = plant.GetModelInstanceByName(scenario.robot.hand)
    layout = scenario.robot.layout()
    tips = {plant.GetFrameByName(layout.frame_name(f), hand).body().index()
            for f in layout.fingers}
    wrench = set(plant.GetCollisionGeometriesForBody(GetObjectBody(plant, scenario.object)))
    best = None
    for pair in query.ComputeSignedDistancePairwiseClosestPoints(0.05):
        # nhat_BA_W points out of B into A.
        for link, p_LC, other, into in ((pair.id_A, pair.p_ACa, pair.id_B, -pair.nhat_BA_W),
                                        (pair.id_B, pair.p_BCb, pair.id_A, pair.nhat_BA_W)):
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(link))
            if (other in wrench and body.model_instance() == hand
                    and body.index() not in tips and (best is None or pair.distance < best[0])):
                p_WL = query.GetPoseInWorld(link).multiply(p_LC)
                best = (pair.distance, p_WL, into)
    X_WO = GetObjectBody(plant, scenario.object).EvalPoseInWorld(context)
    return best, X_WO


def _bumped_wrench(folder, scenario, station):
    """`scenario` with the wrench's model given a bump that reaches BUMP_OVERLAP into the
    hand's non-fingertip body nearest the wrench (written to `folder`)."""
    (distance, p_WL, into), X_WO = _nearest_phalanx(station, scenario)
    assert distance < 0.02  # a phalanx near the wrench, for the bump to stay small
    radius = max(0.003, (distance + BUMP_OVERLAP) / 2)
    p_OB = X_WO.inverse().multiply(p_WL + into * (radius - BUMP_OVERLAP))
    bump = f"""      <collision name="bump">
        <pose>{p_OB[0]:.9f} {p_OB[1]:.9f} {p_OB[2]:.9f} 0 0 0</pose>
        <geometry><sphere><radius>{radius:.9f}</radius></sphere></geometry>
        <drake:proximity_properties>
          <drake:point_contact_stiffness>{BUMP_STIFFNESS}</drake:point_contact_stiffness>
          <drake:hunt_crossley_dissipation>5.0</drake:hunt_crossley_dissipation>
        </drake:proximity_properties>
      </collision>
    </link>"""
    model = folder / "wrench.sdf"
    model.write_text(model_file("wrench").read_text().replace("    </link>", bump, 1))
    directives = folder / "wrench.dmd.yaml"
    directives.write_text(directives_file("wrench").read_text().replace(
        "package://geodex_models/objects/wrench.sdf", model.as_uri()))
    return LoadScenario(scenario_name=scenario.name, overrides={"directives": [
        {"add_directives": {"file": "package://geodex_models/directives/"
                                    "fr3_allegro_table.dmd.yaml"}},
        {"add_directives": {"file": directives.as_uri()}}]})


@pytest.fixture(scope="module")
def wrench_grasp(plan_motion):
    """The packaged wrench grasp and the motion planned for it (one IK for both runs)."""
    scenario = LoadScenario(scenario_name="wrench_grasp")
    return scenario, plan_motion(scenario)


def test_the_wrench_grasp_is_held_by_its_fingertips_alone(wrench_grasp):
    scenario, motion = wrench_grasp
    result = RunExperiment(scenario, motion=motion, progress=False)
    assert result.metrics["success"] is True
    assert result.metrics["non_fingertip_contact_N"] <= \
        scenario.metrics.max_non_fingertip_contact


def test_a_phalanx_pressing_the_wrench_makes_the_grasp_a_failure(wrench_grasp, tmp_path):
    scenario, motion = wrench_grasp
    bumped = _bumped_wrench(tmp_path, scenario, MakeStation(scenario, motion=motion))
    result = RunExperiment(bumped, motion=motion, progress=False)
    limit = bumped.metrics.max_non_fingertip_contact
    assert result.metrics["non_fingertip_contact_N"] > 2 * limit
    assert result.metrics["success"] is False
    # Only the contact fails it: not judging it, the grasp is a success (what the run
    # said before the contact was measured).
    unjudged = dc.replace(bumped, metrics=dc.replace(bumped.metrics,
                                                     max_non_fingertip_contact=None))
    assert grasp_metrics(result, unjudged)["success"] is True
