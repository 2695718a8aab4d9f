"""The joint-effort check of the tactile readings: sensing.effort alone, then EffortCheck
with fixed inputs (numbers), then in closed loop against the sensor's flags alone."""

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from geodex_drake.models import AddGeodexPlant
from geodex_drake.sensing import effort_contact_force, understated_readings
from geodex_drake.systems.effort_check import EffortCheck, EffortCheckParams


# --- sensing.effort ------------------------------------------------------------------

def test_effort_force_is_the_force_the_free_joints_balance(rng):
    """J^T f = tau on the free joints gives f back; a joint left out may carry anything
    (a limit's reaction); fewer than three free joints, or joints that cannot tell f
    apart, give None."""
    for _ in range(50):
        J = rng.normal(scale=0.05, size=(3, 4))  # [m/rad], a fingertip 5 cm out
        f = rng.normal(size=3)
        tau = J.T @ f
        np.testing.assert_allclose(effort_contact_force(J, tau, np.ones(4, bool)), f,
                                   atol=1e-10)
        free = np.ones(4, bool)
        free[rng.integers(4)] = False
        corrupted = np.where(free, tau, tau + 10.0)
        np.testing.assert_allclose(effort_contact_force(J, corrupted, free,
                                                        min_singular_value=1e-9), f, atol=1e-8)
        # Negative control: the corrupted joint kept in, the answer is off.
        assert np.linalg.norm(effort_contact_force(J, corrupted, np.ones(4, bool)) - f) > 1e-3
    J = rng.normal(scale=0.05, size=(3, 4))
    assert effort_contact_force(J, J.T @ np.ones(3), np.array([1, 1, 0, 0], bool)) is None
    flat = np.outer([1.0, 0.0, 0.0], [0.05, 0.03, 0.02, 0.01])  # every joint moves along x
    assert effort_contact_force(flat, flat.T @ np.ones(3), np.ones(4, bool)) is None


def test_effort_force_refuses_bad_input():
    with pytest.raises(ValueError, match=r"J must be \(3, k\).*\(2, 4\)"):
        effort_contact_force(np.zeros((2, 4)), np.zeros(4), np.ones(4, bool))
    with pytest.raises(ValueError, match="finite"):
        effort_contact_force(np.full((3, 4), np.nan), np.zeros(4), np.ones(4, bool))


def test_understated_readings_are_more_than_the_margin_below_the_effort():
    readings = np.array([1.0, 2.9, 3.1, 0.0])
    effort = np.array([4.0, 4.5, 4.5, 9.0])
    known = np.array([True, True, True, False])
    np.testing.assert_array_equal(understated_readings(readings, effort, known, 1.5),
                                  [True, True, False, False])
    with pytest.raises(ValueError, match="margin must be a finite number > 0.*-1"):
        understated_readings(readings, effort, known, -1.0)
    with pytest.raises(ValueError, match="one shape"):
        understated_readings(readings[:3], effort, known, 1.5)


# --- EffortCheck ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def hand_plant():
    plant, _, _ = AddGeodexPlant(DiagramBuilder(), "allegro_fixed_table")
    plant.Finalize()
    return plant


def _index_press(plant, q_index=(0.1, 0.4, 0.3, 0.2)):
    """(plant state, the index tip's Jacobian over the hand's actuated joints (3, 16),
    gravity's generalized force on them (16,)) with the index finger posed at q_index."""
    hand = plant.GetModelInstanceByName("allegro_hand")
    context = plant.CreateDefaultContext()
    q = plant.GetPositions(context, hand)
    q[0:4] = q_index
    plant.SetPositions(context, hand, q)
    v = [plant.get_joint_actuator(a).joint().velocity_start()
         for a in plant.GetJointActuatorIndices(hand)]
    J = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, plant.GetFrameByName("index_tip"), np.zeros(3),
        plant.world_frame(), plant.world_frame())[:, v]
    return (plant.GetPositionsAndVelocities(context), J,
            plant.CalcGravityGeneralizedForces(context)[v])


def _check(plant, x, actuation, readings, *, in_contact=(0, 1, 1, 0), saturated=None,
           params=None):
    system = EffortCheck(plant, params=params or EffortCheckParams(enabled=True),
                         fingers=["thumb", "index", "middle"])
    context = system.CreateDefaultContext()
    system.get_plant_state_input_port().FixValue(context, x)
    system.get_hand_actuation_input_port().FixValue(context, actuation)
    system.get_finger_forces_input_port().FixValue(context, readings)
    normals = np.tile([0.0, 0.0, -1.0], 4)
    system.get_contact_normals_input_port().FixValue(context, normals)
    system.get_in_contact_input_port().FixValue(context, list(in_contact))
    if saturated is not None:
        system.get_saturated_input_port().FixValue(context, saturated)
    names = ("lower_bound_fingers", "understated", "effort_normal_forces", "in_contact")
    first = [system.GetOutputPort(name).Eval(context).copy() for name in names]
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    outputs = [system.GetOutputPort(name).Eval(context) for name in names]
    for output, checked, before in zip(outputs, system.check(context), first):
        np.testing.assert_array_equal(output, checked)
        np.testing.assert_array_equal(before, output)  # the first Eval: as after one update
    return outputs  # lower bound, understated, effort normal force, in contact


def test_effort_check_flags_a_reading_far_below_the_index_finger_s_effort(hand_plant):
    """The index presses f (normal 4 N along -z, into the object below, and 1 N
    sideways); its actuators apply J^T f less gravity's torque. Its normal force from the
    effort is 4 N; a reading of 2 N (2 N below, more than the 1.5 N margin) is flagged,
    3 N is not; the middle finger, touching with no effort, reads nothing and is not
    flagged; the sensor's saturation flag passes through for touching grasp fingers."""
    x, J, tau_g = _index_press(hand_plant)
    f = np.array([1.0, 0.0, -4.0])  # ON the object; n = (0, 0, -1) into it
    actuation = J.T @ f - tau_g
    lower, understated, effort, touching = _check(hand_plant, x, actuation,
                                                  [0.0, 2.0, 0.0, 0.0])
    np.testing.assert_allclose(effort[1], 4.0, atol=1e-9)
    np.testing.assert_array_equal(understated, [0, 1, 0, 0])
    np.testing.assert_array_equal(lower, [0, 1, 0, 0])
    np.testing.assert_array_equal(touching, [0, 1, 1, 0])  # the sensor's
    assert abs(effort[2]) < 0.1  # the middle finger: only its links' gravity, compensated
    lower, understated, _, _ = _check(hand_plant, x, actuation, [0.0, 3.0, 0.0, 0.0])
    np.testing.assert_array_equal(understated, 0.0)
    lower, _, _, _ = _check(hand_plant, x, actuation, [0.0, 3.0, 0.0, 0.0],
                            saturated=[1, 0, 1, 1])  # thumb: not touching; ring: not in grasp
    np.testing.assert_array_equal(lower, [0, 0, 1, 0])


def test_effort_check_finds_a_blind_fingertip_that_pushes(hand_plant):
    """The index reads nothing (its loaded taxels dead) while its effort says 4 N: it
    touches, and its reading, 0, is a lower bound. The thumb, not touching and with no
    effort, stays out (the negative control)."""
    x, J, tau_g = _index_press(hand_plant)
    actuation = J.T @ np.array([1.0, 0.0, -4.0]) - tau_g
    lower, understated, effort, touching = _check(hand_plant, x, actuation, np.zeros(4),
                                                  in_contact=(0, 0, 1, 0))
    np.testing.assert_allclose(effort[1], 4.0, atol=1e-9)
    np.testing.assert_array_equal(touching, [0, 1, 1, 0])
    np.testing.assert_array_equal(lower, [0, 1, 0, 0])
    np.testing.assert_array_equal(understated, [0, 1, 0, 0])


def test_effort_check_leaves_out_a_joint_at_its_limit(hand_plant):
    """The index's last joint 1 mrad from its limit carries the limit's reaction (here 0.3 N*m
    more than the contact needs): left out, the other three (its sideways joint and two
    flexion joints) still give f; with no clearance it is kept, and the effort is wrong
    (the negative control). Its sideways joint at a limit instead leaves three parallel
    flexion joints, which cannot tell a sideways force: no effort, no flag."""
    lower_limit = float(hand_plant.GetJointByName("joint_3").position_lower_limits()[0])
    x, J, tau_g = _index_press(hand_plant, (0.1, 0.4, 0.3, lower_limit + 0.001))
    f = np.array([0.0, 0.5, -3.0])
    actuation = J.T @ f - tau_g
    actuation[3] += 0.3
    _, _, effort, _ = _check(hand_plant, x, actuation, [0.0, 3.0, 0.0, 0.0],
                             params=EffortCheckParams(enabled=True))
    np.testing.assert_allclose(effort[1], 3.0, atol=1e-9)
    _, _, effort, _ = _check(hand_plant, x, actuation, [0.0, 3.0, 0.0, 0.0],
                             params=EffortCheckParams(enabled=True,
                                                      joint_limit_clearance=0.0))
    assert abs(effort[1] - 3.0) > 0.1
    lower_limit = float(hand_plant.GetJointByName("joint_0").position_lower_limits()[0])
    x, J, tau_g = _index_press(hand_plant, (lower_limit, 0.4, 0.3, 0.2))
    lower, understated, effort, _ = _check(hand_plant, x, J.T @ f - tau_g,
                                           [0.0, 0.5, 0.0, 0.0])
    assert effort[1] == 0.0 and understated[1] == 0.0 and lower[1] == 0.0


@pytest.mark.parametrize("field, value, pattern", [
    ("margin", 0.0, r"EffortCheckParams.margin must be finite and > 0, got 0.0"),
    ("joint_limit_clearance", -0.1, r"joint_limit_clearance must be finite and >= 0"),
    ("enabled", "yes", r"enabled must be true or false, got 'yes'"),
    ("period", float("nan"), r"period must be finite and > 0"),
])
def test_effort_check_bad_parameters_name_the_field(hand_plant, field, value, pattern):
    with pytest.raises(ValueError, match=pattern):
        EffortCheck(hand_plant, params=EffortCheckParams(**{field: value}))


# --- in closed loop ------------------------------------------------------------------

def _dead_thumb_run(check_enabled):
    """3 s of the wrench grasp with the paper's sensor and half the thumb's taxels dead (no
    finger-level saturation, so the sensor flags nothing), planned at 3 N so that the
    thumb's reading falls well below its load; the saturation-aware estimator."""
    from geodex_drake.experiments.run import RunExperiment
    from geodex_drake.station.scenario import LoadScenario

    overrides = {"sensor": "saturating", "duration": 3.0, "planner": {"min_force": 3.0},
                 "tactile": {"unresponsive_taxel_fraction": {"thumb": 0.5},
                             "finger_saturation": {"thumb": 20.0}},
                 "estimator": {"method": "saturation_aware"},
                 "effort_check": {"enabled": check_enabled}}
    result = RunExperiment(LoadScenario(scenario_name="wrench_grasp", overrides=overrides),
                           progress=False)
    late = result.times > 1.0
    normal = np.einsum("kij,kij->ki", result.true, result.normals)[late]
    reading = np.linalg.norm(result.raw, axis=2)[late]
    touching = result.in_contact[late]
    low = touching[:, 0] & (normal[:, 0] - reading[:, 0] > 2.0)  # the thumb, 2 N under
    error = np.linalg.norm(result.estimated - result.true, axis=2)[late]
    return (low, result.lower_bounds[late], float(np.median(error[touching[:, 0], 0])))


def test_the_effort_check_takes_a_dead_thumb_s_reading_as_a_lower_bound():
    """With the check, the thumb's reading is a lower bound wherever it is 2 N under the
    thumb's load, and the estimate of the thumb's force is better; the index and middle
    fingers, read well, are not doubted. Without it (the negative control) the sensor
    flags nothing: the estimator takes the low reading as a value."""
    low, flagged, error = _dead_thumb_run(True)
    assert low.sum() > 100                        # of 200 samples after 1 s
    assert flagged[low, 0].mean() > 0.95
    assert flagged[:, 1:3].mean() < 0.01
    low_off, flagged_off, error_off = _dead_thumb_run(False)
    assert low_off.sum() > 100 and flagged_off[low_off, 0].mean() < 0.05
    assert error < 0.7 * error_off, (error, error_off)


def test_a_scenario_names_a_bad_effort_check_field():
    from geodex_drake.station.scenario import LoadScenario

    with pytest.raises(ValueError, match=r"effort_check: EffortCheckParams.margin must be "
                                         r"finite and > 0, got -1"):
        LoadScenario(scenario_name="wrench_grasp",
                     overrides={"effort_check": {"enabled": True, "margin": -1.0}})
    with pytest.raises(ValueError, match=r"effort_check.margin=2.0 is not used: "
                                         r"effort_check.enabled is false"):
        LoadScenario(scenario_name="wrench_grasp", overrides={"effort_check": {"margin": 2.0}})
    with pytest.raises(ValueError, match=r"cannot set effort_check.fingers"):
        LoadScenario(scenario_name="wrench_grasp",  # the station gives it grasp.fingers
                     overrides={"effort_check": {"enabled": True, "fingers": ["ring"]}})
