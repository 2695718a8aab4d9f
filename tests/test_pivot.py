"""The pivot's reference: angles, the turn about the pivot, the planned contacts."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from geodex_drake.geometry.pivot import PivotReference, turning_forces
from geodex_drake.station.motion import planned_pivot_contacts, turn_about_pivot
from geodex_drake.station.scenario import LoadScenario

SPEC = LoadScenario(scenario_name="cube_pivot").pivot
REF = SPEC.reference()
X_WO0 = RigidTransform(RotationMatrix.MakeZRotation(np.radians(58.0)), [0.55, 0.0, 0.04])


def test_reference_angle_holds_then_turns_smoothly():
    t0, t1 = SPEC.times
    angles = REF.angle([0.0, t0, (t0 + t1) / 2, t1, t1 + 1.0])
    np.testing.assert_allclose(angles, [58.0, 58.0, 44.0, 30.0, 30.0])
    # Zero speed at both ends of the turn.
    eps = 1e-4
    for t in (t0, t1):
        assert abs(REF.angle(t + eps) - REF.angle(t - eps)) < 1e-5


def test_turn_keeps_the_pivot_and_object_angle_reads_it_back():
    X = turn_about_pivot(REF, X_WO0, -20.0)
    p_OP = np.asarray(SPEC.point)
    np.testing.assert_allclose(X @ (X_WO0 @ p_OP), X_WO0 @ p_OP, atol=1e-15)
    R = [(X @ X_WO0).rotation().matrix(), X_WO0.rotation().matrix()]
    np.testing.assert_allclose(REF.object_angle(X_WO0.rotation().matrix(), R), [38.0, 58.0])
    # A tilt about another axis is not counted as a turn about the pivot axis.
    tilt = RotationMatrix.MakeXRotation(0.1).matrix() @ X_WO0.rotation().matrix()
    assert REF.object_angle(X_WO0.rotation().matrix(), [tilt])[0] == pytest.approx(58.0,
                                                                                  abs=1e-9)


def test_planned_contacts_follow_the_turn():
    scenario = LoadScenario(scenario_name="cube_pivot")
    planned = planned_pivot_contacts(scenario.pivot, scenario.grasp, X_WO0,
                                   com_O=scenario.object_params.com)
    T = len(planned.times)
    assert T == SPEC.steps + 1 and planned.times[0] == 0.0
    assert planned.finger_points.shape == (T, 2, 3)
    assert planned.extrinsic_points.shape == (T, 4, 3)
    # The corner on the pivot edge stays put, the bottom stays on the table, and the
    # finger contacts stay 8 cm apart.
    np.testing.assert_allclose(planned.extrinsic_points[:, 0] - planned.extrinsic_points[0, 0], 0.0,
                               atol=1e-12)
    np.testing.assert_allclose(planned.extrinsic_points[..., 2], 0.0, atol=1e-12)
    gaps = np.linalg.norm(planned.finger_points[:, 0] - planned.finger_points[:, 1], axis=1)
    np.testing.assert_allclose(gaps, 0.08, atol=1e-12)
    # The COM turns with the object about the pivot point, which stays put.
    com_O, p_WP = np.asarray(scenario.object_params.com), X_WO0 @ np.asarray(SPEC.point)
    np.testing.assert_allclose(planned.com[0], X_WO0 @ com_O, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(planned.com - p_WP, axis=1),
                               np.linalg.norm(X_WO0 @ com_O - p_WP), atol=1e-12)
    final_x_axis = planned.finger_normals[-1, 1] * -1  # index normal is -y_O
    assert np.degrees(np.arctan2(-final_x_axis[0], final_x_axis[1])) == pytest.approx(30.0)


@pytest.mark.parametrize("overrides, pattern", [
    ({"pivot": {"times": [3.0, 2.0]}}, r"pivot.times must be \[start, end\]"),
    ({"pivot": {"arm_fraction": 1.5}}, r"pivot.arm_fraction must be in \[0, 1\], got 1.5"),
    ({"pivot": {"axis": [0, 0, 0]}}, r"pivot.axis must be 3 finite numbers not all zero"),
    ({"arm_motion": {"times": [0.0, 1.0], "offsets": [[0, 0, 0], [0, 0, 0.05]]}},
     r"arm_motion=ArmMotion\(times=\[0.0, 1.0\].* is not used with a pivot"),
])
def test_bad_pivots_name_what_is_wrong(overrides, pattern):
    with pytest.raises(ValueError, match=pattern):
        LoadScenario(scenario_name="cube_pivot", overrides=overrides)


def test_turning_forces_give_the_torque_with_the_least_force():
    """At two contacts across the cube, the forces' torque about the pivot axis is the one
    asked for; they push along each contact's arc; any other set with that torque (the
    turning set plus a torque-free change) has more force; on the axis there is none."""
    rng = np.random.default_rng(3)
    p_WP, axis = np.array([0.1, 0.2, 0.0]), np.array([0.0, 0.0, 2.0])
    points = p_WP + np.array([[-0.04, -0.08, 0.05], [-0.04, 0.0, 0.05]])
    forces = turning_forces(points, p_WP, axis, -0.06)
    arms = points - p_WP
    torque = np.sum(np.cross(arms, forces), axis=0)
    np.testing.assert_allclose(torque, [torque[0], torque[1], -0.06], atol=1e-15)
    # |a x r| = (0.0894, 0.04) m: c = -0.06 / 0.0096 = -6.25 N/m.
    np.testing.assert_allclose(forces, -6.25 * np.array([[0.08, -0.04, 0], [0.0, -0.04, 0]]),
                               atol=1e-12)
    rows = np.cross([0, 0, 1.0], arms).reshape(1, -1)  # d torque_z / d f
    null = np.linalg.svd(rows)[2][1:]                  # force changes without torque_z
    for _ in range(20):
        other = forces.ravel() + null.T @ rng.normal(size=len(null)) * 0.1
        assert np.isclose(rows @ other, -0.06) and np.linalg.norm(other) > np.linalg.norm(forces)
    with pytest.raises(ValueError, match="on the axis"):
        turning_forces([[0.1, 0.2, 0.3], [0.1, 0.2, -1.0]], p_WP, axis, 1.0)


def _tracker(min_force=0.0, **params):
    """The tracker on the cube's pinch at its start pose: thumb and index on the -y and +y
    faces, each planned to push 2 N along its normal; the table's entries 0..11 N."""
    from geodex_drake.systems.pivot_tracker import PivotTracker, PivotTrackingParams
    tracker = PivotTracker(pivot=REF, X_WO0=X_WO0, fingers=["thumb", "index"],
                           params=PivotTrackingParams(**{"gain": 5.0, "damping": 0.0,
                                                         **params}), num_extrinsic=4,
                           min_force=min_force)
    context = tracker.CreateDefaultContext()
    R = X_WO0.rotation().matrix()
    points, normals, desired = np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((8, 3))
    points[:2] = (R @ np.array([[0, -0.04, 0.01], [0, 0.04, 0.01]]).T).T + X_WO0.translation()
    normals[:2] = (R @ np.array([[0, 1.0, 0], [0, -1.0, 0]]).T).T
    desired[:2], desired[4:] = 2.0 * normals[:2], np.arange(12.0).reshape(4, 3)
    tracker.get_desired_forces_input_port().FixValue(context, desired.ravel())
    tracker.get_contact_points_input_port().FixValue(context, points.ravel())
    tracker.get_contact_normals_input_port().FixValue(context, normals.ravel())
    tracker.get_in_contact_input_port().FixValue(context, [1.0, 1.0, 0.0, 0.0])
    return tracker, context, points, normals, desired.ravel()


def test_pivot_tracker_turns_the_object_toward_its_reference():
    """The cube at rest 1 degree off its reference at t = 5 s, either way (no damping): the
    correction is turning_forces of 5 N*m/rad x the error at the touching fingers, added to
    the plan at the fingers only; 1 degree past it, the opposite; a large error is clipped
    to max_force at the farthest finger; with one finger touching, none."""
    tracker, context, points, _, desired = _tracker()
    context.SetTime(5.0)
    reference = float(REF.angle(5.0))
    for offset in (1.0, -1.0):
        turned = turn_about_pivot(REF, X_WO0, reference + offset - SPEC.start_angle) @ X_WO0
        tracker.get_X_WO_input_port().FixValue(context, turned)
        state = tracker.EvalUniquePeriodicDiscreteUpdate(context)
        correction = state.get_vector(0).value().reshape(4, 3)
        expected = turning_forces(points[:2], turned @ np.asarray(SPEC.point), SPEC.axis,
                                 5.0 * np.radians(-offset))
        np.testing.assert_allclose(correction[:2], expected, atol=1e-12)
        assert np.all(correction[2:] == 0) and 0.3 < np.linalg.norm(correction[0]) < 1.0
        context.get_mutable_discrete_state(0).SetFromVector(correction.ravel())
        out = tracker.get_desired_forces_output_port().Eval(context)
        np.testing.assert_allclose(out[:12], desired[:12] + correction.ravel())
        np.testing.assert_array_equal(out[12:], np.arange(12.0))  # the table's
    far = turn_about_pivot(REF, X_WO0, reference + 20.0 - SPEC.start_angle) @ X_WO0
    tracker.get_X_WO_input_port().FixValue(context, far)
    clipped = tracker.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value()
    assert np.isclose(np.linalg.norm(clipped.reshape(4, 3), axis=1).max(), 1.0)
    tracker.get_in_contact_input_port().FixValue(context, [1.0, 0.0, 0.0, 0.0])
    assert not np.any(tracker.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value())


def test_pivot_tracker_keeps_every_finger_at_its_minimum_force():
    """Turning the cube toward a smaller angle pulls the index (+y face) off its face: with
    the plan's 2 N and a min_force of 1.8 N, the index's correction is raised along its
    normal to leave exactly 1.8 N; the thumb's, which pushes, is untouched; at min_force 0
    nothing is raised (the negative control)."""
    for min_force in (1.8, 0.0):
        tracker, context, points, normals, desired = _tracker(min_force=min_force)
        context.SetTime(5.0)
        reference = float(REF.angle(5.0))
        turned = turn_about_pivot(REF, X_WO0, reference + 1.0 - SPEC.start_angle) @ X_WO0
        tracker.get_X_WO_input_port().FixValue(context, turned)
        correction = tracker.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value()
        correction = correction.reshape(4, 3)
        turning = turning_forces(points[:2], turned @ np.asarray(SPEC.point), SPEC.axis,
                                5.0 * np.radians(-1.0))
        np.testing.assert_allclose(correction[0], turning[0], atol=1e-12)
        index_normal = normals[1] @ (desired.reshape(-1, 3)[1] + correction[1])
        assert normals[1] @ turning[1] < -0.2  # the turn pulls the index off
        if min_force:
            assert np.isclose(index_normal, 1.8)
        else:
            np.testing.assert_allclose(correction[1], turning[1], atol=1e-12)


@pytest.mark.parametrize("field, value", [("gain", -1.0), ("damping", np.nan),
                                          ("max_force", 0.0), ("period", -0.01)])
def test_bad_tracking_params_are_named(field, value):
    from geodex_drake.systems.pivot_tracker import PivotTrackingParams
    with pytest.raises(ValueError, match=rf"PivotTrackingParams\.{field} must be"):
        PivotTrackingParams(**{field: value}).check()
    with pytest.raises(ValueError, match=rf"PivotTrackingParams\.{field}"):
        LoadScenario(scenario_name="cube_pivot",
                     overrides={"pivot": {"tracking": {field: float(value)}}})


def test_tracking_is_off_only_with_gain_and_damping_zero():
    """Damping alone is a rate loop, not off; with the tracker off, a changed max_force or
    period would be ignored, so it is an error naming the field (the defaults pass)."""
    from geodex_drake.systems.pivot_tracker import PivotTrackingParams
    assert not PivotTrackingParams().enabled
    assert PivotTrackingParams(damping=0.5).enabled and PivotTrackingParams(gain=1.0).enabled
    PivotTrackingParams(max_force=1.0, period=0.01).check()
    for field, value in (("max_force", 2.0), ("period", 0.02)):
        with pytest.raises(ValueError, match=rf"PivotTrackingParams\.{field}={value!r} is not "
                                             r"used: the tracker is off"):
            PivotTrackingParams(**{field: value}).check()
        PivotTrackingParams(damping=0.5, **{field: value}).check()
    with pytest.raises(ValueError, match=r"PivotTrackingParams\.max_force=3.0 is not used"):
        LoadScenario(scenario_name="cube_pivot", overrides={"pivot": {"tracking": {
            "gain": 0.0, "damping": 0.0, "max_force": 3.0}}})


def test_damping_alone_resists_the_object_turning_faster_than_its_reference():
    """gain 0, damping 0.5: the cube measured at rest, then 0.05 degree further 10 ms later
    at t = 1 s (before the turn, the reference at rest) turns at 5 deg/s: the correction
    is turning_forces of -0.5 N*m*s/rad x that rate (under max_force); at rest it is zero."""
    tracker, context, points, _, _ = _tracker(gain=0.0, damping=0.5)
    context.SetTime(1.0)
    tracker.get_X_WO_input_port().FixValue(context, X_WO0)
    at_start = [np.radians(SPEC.start_angle), 1.0]  # measured at rest, at the start pose
    context.get_mutable_discrete_state(1).SetFromVector(at_start)
    at_rest = tracker.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value()
    assert not np.any(at_rest)
    turned = turn_about_pivot(REF, X_WO0, 0.05) @ X_WO0
    tracker.get_X_WO_input_port().FixValue(context, turned)
    correction = tracker.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value()
    expected = turning_forces(points[:2], turned @ np.asarray(SPEC.point), SPEC.axis,
                             -0.5 * np.radians(0.05) / 0.01)
    assert 0.1 < np.linalg.norm(expected, axis=1).max() < 1.0
    np.testing.assert_allclose(correction.reshape(4, 3)[:2], expected, atol=1e-12)


def _cube_run(duration, **overrides):
    """The cube pivot for `duration` [s]: the angle error [deg] from the turn's start."""
    from geodex_drake.experiments.run import RunExperiment
    scenario = LoadScenario(scenario_name="cube_pivot",
                            overrides={"duration": duration, **overrides})
    result = RunExperiment(scenario, progress=False)
    turning = result.times >= SPEC.times[0]
    return result.object_angle_deg[turning] - result.object_angle_reference_deg[turning]


def test_force_control_turns_the_cube_where_the_position_reference_lags():
    """The cube's first 1.5 s of turning with the real hand's gains (p 0.5): with the
    estimate fed back, the tracker and the plan turn it with its reference (measured: RMS
    0.16 deg, 0.27 deg ahead at 3.5 s); with force feedback off (the control condition) the
    fingers' position reference alone lags under the table's friction (RMS 2.0 deg, 4.4 deg
    behind)."""
    tracked = _cube_run(3.5)
    assert np.sqrt(np.mean(tracked ** 2)) < 0.5 and abs(tracked[-1]) < 0.6, tracked[-1]
    lagging = _cube_run(3.5, feedback="none")
    assert np.sqrt(np.mean(lagging ** 2)) > 1.2 and lagging[-1] > 2.5, lagging[-1]


@pytest.mark.slow
def test_the_cube_tracks_with_the_estimate_and_fails_without_force_control():
    """The acceptance run, full length, seed 0: estimated RMS < 1 deg after convergence
    (2 s; measured 0.28), none > 2 deg (4.53); tracking off, the estimate alone > 1 deg
    (2.21): the tracker is what turns it."""
    for overrides, low, high in (({}, 0.0, 1.0), ({"feedback": "none"}, 2.0, 90.0),
                                 ({"pivot": {"tracking": {"gain": 0.0, "damping": 0.0}}},
                                  1.0, 90.0)):
        error = _cube_run(10.0, **overrides)
        assert low < np.sqrt(np.mean(error ** 2)) < high, overrides


def test_without_force_feedback_the_tracker_reaches_no_finger():
    """feedback none in the tracked cube, at 2.5 s, into the turn: the controller runs
    without force feedback (no step, whatever the tracker asks and the estimate says) and
    feeds nothing forward, so the fingers follow their position reference; with the soft
    PD that reference (the skin 0.5 mm into the faces) presses with a few hundredths of a
    newton, below every taxel's threshold (measured: 0.025 and 0.018 N at 2 s)."""
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator

    from geodex_drake.station.station import MakeStation
    station = MakeStation(LoadScenario(scenario_name="cube_pivot",
                                       overrides={"duration": 2.5, "feedback": "none"}))
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.SetRandomContext(context, RandomGenerator(0))
    simulator.AdvanceTo(2.0)
    pressing = station.GetOutputPort("tactile_sensor.true_finger_forces").Eval(context)[:2]
    assert np.all(pressing < 0.1) and not np.any(
        station.GetOutputPort("tactile_sensor.in_contact").Eval(context))
    simulator.AdvanceTo(2.5)
    controller = station.GetSubsystemByName("admittance_controller")
    local = controller.GetMyContextFromRoot(context)
    error = (controller.get_desired_forces_input_port().Eval(local)
             - controller.get_observed_forces_input_port().Eval(local))
    assert np.any(error) and not np.any(controller.joint_step(local))
    assert not np.any(station.GetOutputPort("admittance_controller.hand_actuation").Eval(context))


def test_the_pivot_reference_knows_nothing_of_the_scenario_and_names_bad_input():
    """PivotReference is plain numpy (geometry layer); PivotSpec.reference() builds it."""
    assert REF == PivotReference(axis_W=tuple(SPEC.axis), point_O=tuple(SPEC.point),
                                 start_angle=SPEC.start_angle, end_angle=SPEC.end_angle,
                                 times=tuple(SPEC.times))
    good = dict(axis_W=(0, 0, 1), point_O=(0, 0, 0), start_angle=0.0, end_angle=10.0,
                times=(0.0, 1.0))
    for field, value, pattern in (("axis_W", (0, 0, 0), "axis_W must not be zero"),
                                  ("axis_W", (0, 1), "axis_W must be 3 numbers"),
                                  ("point_O", (0, 0, float("nan")), "point_O must be finite"),
                                  ("start_angle", float("inf"), "start_angle must be finite"),
                                  ("times", (1.0, 0.5), "times must be .start, end. with")):
        with pytest.raises(ValueError, match=pattern):
            PivotReference(**{**good, field: value})


def test_object_angle_reads_back_turns_beyond_a_half_turn_and_from_any_start():
    """The twist about the axis is unwrapped along the samples: a turn of 270 deg in steps
    reads back as 270 deg, whatever the quaternion's sign along the way."""
    ref = PivotReference(axis_W=(0.0, 0.0, 2.0), point_O=(0, 0, 0), start_angle=10.0,
                         end_angle=280.0, times=(0.0, 1.0))
    R0 = RotationMatrix.MakeXRotation(0.3).matrix()
    angles = np.linspace(0.0, 270.0, 28)
    R = [ref.rotation(a) @ R0 for a in angles]
    np.testing.assert_allclose(ref.object_angle(R0, R), 10.0 + angles, atol=1e-9)


def test_pivot_tracker_answers_its_first_eval_as_after_one_update():
    """A fresh context, inputs fixed, the cube 1 degree off its reference: the first Eval
    of both outputs is what one update gives (the correction), not the plan alone."""
    tracker, context, _, _, desired = _tracker()
    context.SetTime(5.0)
    turned = turn_about_pivot(REF, X_WO0, float(REF.angle(5.0)) + 1.0 - SPEC.start_angle)
    tracker.get_X_WO_input_port().FixValue(context, turned @ X_WO0)
    first = tracker.get_desired_forces_output_port().Eval(context).copy()
    correction = tracker.get_correction_output_port().Eval(context).copy()
    assert np.linalg.norm(correction) > 0.3
    np.testing.assert_allclose(first[:12], desired[:12] + correction, atol=1e-15)
    tracker.ExecuteForcedEvents(context)  # one update
    assert tracker.updated(context)
    np.testing.assert_array_equal(tracker.get_correction_output_port().Eval(context),
                                  correction)
    np.testing.assert_array_equal(tracker.get_desired_forces_output_port().Eval(context), first)


@pytest.mark.parametrize("hand_fingers", [("thumb", "index", "middle"),
                                          ("f0", "thumb", "f2", "index", "f4")])
def test_pivot_tracker_ports_are_sized_by_the_hand_fingers(hand_fingers):
    """Three and five hand fingers: 3 n (+ the table's) and n slots; the grasp's thumb and
    index get the same correction wherever their rows are."""
    from geodex_drake.systems.pivot_tracker import PivotTracker, PivotTrackingParams
    reference, context4, points4, normals4, desired4 = _tracker()
    tracker = PivotTracker(pivot=REF, X_WO0=X_WO0, fingers=["thumb", "index"],
                           hand_fingers=hand_fingers, num_extrinsic=4,
                           params=PivotTrackingParams(gain=5.0))
    n = len(hand_fingers)
    for port, size in ((tracker.get_desired_forces_input_port(), 3 * (n + 4)),
                       (tracker.get_contact_points_input_port(), 3 * n),
                       (tracker.get_contact_normals_input_port(), 3 * n),
                       (tracker.get_in_contact_input_port(), n),
                       (tracker.get_desired_forces_output_port(), 3 * (n + 4)),
                       (tracker.get_correction_output_port(), 3 * n)):
        assert port.size() == size
    rows = [hand_fingers.index("thumb"), hand_fingers.index("index")]
    context = tracker.CreateDefaultContext()
    points, normals, desired = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n + 4, 3))
    points[rows], normals[rows] = points4[:2], normals4[:2]
    desired[rows], desired[n:] = desired4.reshape(-1, 3)[:2], desired4.reshape(-1, 3)[4:]
    in_contact = np.zeros(n)
    in_contact[rows] = 1.0
    turned = turn_about_pivot(REF, X_WO0, float(REF.angle(5.0)) + 1.0 - SPEC.start_angle)
    for system, ctx, values in ((tracker, context, (desired, points, normals, in_contact)),
                                (reference, context4, None)):
        ctx.SetTime(5.0)
        system.get_X_WO_input_port().FixValue(ctx, turned @ X_WO0)
        if values is not None:
            for port, value in zip((system.get_desired_forces_input_port(),
                                    system.get_contact_points_input_port(),
                                    system.get_contact_normals_input_port(),
                                    system.get_in_contact_input_port()), values):
                port.FixValue(ctx, np.ravel(value))
    expected = reference.get_correction_output_port().Eval(context4).reshape(4, 3)
    correction = tracker.get_correction_output_port().Eval(context).reshape(n, 3)
    np.testing.assert_allclose(correction[rows], expected[:2], atol=1e-15)
    assert np.linalg.norm(correction[rows]) > 0.3
    np.testing.assert_array_equal(np.delete(correction, rows, axis=0), 0.0)
