"""The four systems in closed loop on a fixed contact configuration: the thumb and
the index fingertip of the fixed hand pinch a welded sphere. With the estimator in
the loop the force error converges; with a wrong sign or (in effect) zero gain it
does not (negative controls)."""

import functools

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.multibody.parsing import LoadModelDirectivesFromString, ProcessModelDirectives
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from geodex_drake import (AdmittanceParams, ForceEstimatorParams, ForcePlannerParams,
                          TactileSensorParams)
from geodex_drake.station.control import AddGeodexControl
from geodex_drake.station.grasping import SolveGrasp
from geodex_drake.models import AddGeodexPlant, model_url
from geodex_drake.systems.common import ObjectParams, Status
from geodex_drake.systems.gravity_compensation import GravityCompensation

FINGERS = ["thumb", "index"]
SPHERE_RADIUS = 0.03  # models/objects/sphere.sdf
# Where the fixed hand's thumb and index fingertips pinch the sphere, along PINCH_AXIS_W
# (from the thumb's contact to the index's, through the centre), in W.
SPHERE_CENTER = (0.7207, -0.0532, 0.1874)  # [m]
PINCH_AXIS_W = np.array([-0.1388, -0.0268, -0.9900]) / np.linalg.norm([-0.1388, -0.0268, -0.99])
NOMINAL = {"joint_12": 1.2, "joint_13": 0.5, "joint_14": 0.5, "joint_15": 0.5,
           "joint_1": 0.6, "joint_2": 0.6, "joint_3": 0.3}


def make_plant(builder, sphere_center=None, *, weld=True):
    """The fixed hand over the table, with the sphere at sphere_center: welded there, or a
    free body there by default; finalized."""
    plant, _, parser = AddGeodexPlant(builder, "allegro_fixed_table")
    if sphere_center is not None:
        at = "{translation: [%s, %s, %s]}" % tuple(sphere_center)
        placement = (f"- add_weld: {{parent: world, child: sphere::sphere, X_PC: {at}}}" if weld
                     else f"    default_free_body_pose: {{sphere: {at}}}")
        ProcessModelDirectives(LoadModelDirectivesFromString(f"""
directives:
- add_model:
    name: sphere
    file: "{model_url('sphere')}"
{placement}
"""), plant, parser)
    plant.Finalize()
    return plant


def pinch_positions():
    """The hand's positions of the pinch by IK (SolveGrasp): the thumb and the index
    fingertip skins 0.25 mm deep in the sphere at the ends of its diameter along
    PINCH_AXIS_W, their pads within 5 deg of the contact normals. Solved once per session
    (tests/test_visualization.py's recording uses them too); a copy each call."""
    return _pinch_positions().copy()


@functools.lru_cache(maxsize=1)
def _pinch_positions():
    plant = make_plant(DiagramBuilder(), SPHERE_CENTER, weld=False)
    context = plant.CreateDefaultContext()
    nominal = plant.GetPositions(context)
    for name, value in NOMINAL.items():
        nominal[plant.GetJointByName(name).position_start()] = value
    R_WO = plant.GetBodyByName("sphere").EvalPoseInWorld(context).rotation()
    axis_O = R_WO.inverse() @ PINCH_AXIS_W
    q = SolveGrasp(plant, context, object_body=plant.GetBodyByName("sphere"), fingers=FINGERS,
                   contact_points_O=[-SPHERE_RADIUS * axis_O, SPHERE_RADIUS * axis_O],
                   contact_normals_O=[axis_O, -axis_O], squeeze=2.5e-4,
                   pad_alignment=np.radians(5.0), hand_alignment=np.pi, nominal=nominal)
    plant.SetPositions(context, q)
    return plant.GetPositions(context, plant.GetModelInstanceByName("allegro_hand"))


@pytest.fixture(scope="module")
def pinch():
    return pinch_positions()


# The runs last 2 s and are judged over their last second. Measured (seed 1, 0.25 s
# windows): the loop's force error is under 0.03 N from 0.5 s on and stays there to 3 s;
# with the wrong sign it is 1.0-1.25 N, and with no gain 1.48 N from the planned
# squeeze, from 0.25 s on to 3 s. (The runs were 3 s, judged from 2 s.)
DURATION, JUDGED_FROM = 2.0, 1.0  # [s]


def run_pinch(q, *, swap_sign=False, stiffness=30.0, duration=DURATION, seed=1, tactile=None):
    """Simulates the pinch from the hand's positions q; returns the logged times and data."""
    builder = DiagramBuilder()
    plant = make_plant(builder, SPHERE_CENTER)
    object_params = ObjectParams(mass=0.082, finger_friction=0.8)
    systems = AddGeodexControl(
        builder, plant, object_body=plant.GetBodyByName("sphere"), object_params=object_params,
        tactile=TactileSensorParams() if tactile is None else tactile, estimator=ForceEstimatorParams(),
        planner=ForcePlannerParams(sigma=0.1, min_force=1.0),
        admittance=AdmittanceParams(stiffness=stiffness, closing_force=0.5), fingers=FINGERS)
    gravity = builder.AddSystem(GravityCompensation(plant))
    builder.Connect(plant.get_state_output_port(), gravity.get_plant_state_input_port())
    builder.Connect(gravity.get_actuation_output_port(), plant.get_actuation_input_port())
    if swap_sign:  # the negative control: e = f_obs - f_des
        controller = systems.admittance_controller
        builder.Disconnect(systems.force_planner.get_desired_forces_output_port(),
                           controller.get_desired_forces_input_port())
        builder.Disconnect(systems.force_estimator.get_estimated_forces_output_port(),
                           controller.get_observed_forces_input_port())
        builder.Connect(systems.force_planner.get_desired_forces_output_port(),
                        controller.get_observed_forces_input_port())
        builder.Connect(systems.force_estimator.get_estimated_forces_output_port(),
                        controller.get_desired_forces_input_port())
    logs = {}
    for name, port in [("desired", systems.force_planner.get_desired_forces_output_port()),
                       ("planner_status", systems.force_planner.get_status_output_port()),
                       ("estimated", systems.force_estimator.get_estimated_forces_output_port()),
                       ("status", systems.force_estimator.get_status_output_port()),
                       ("saturated_fingers",
                        systems.force_estimator.get_saturated_fingers_output_port()),
                       ("true", systems.tactile_sensor.get_true_finger_forces_output_port()),
                       ("readings", systems.tactile_sensor.get_finger_forces_output_port())]:
        logs[name] = builder.AddSystem(VectorLogSink(port.size(), publish_period=0.01))
        builder.Connect(port, logs[name].get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    hand = plant.GetModelInstanceByName("allegro_hand")
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), hand, q)
    systems.admittance_controller.SetDesiredPositions(
        systems.admittance_controller.GetMyMutableContextFromRoot(context), q)
    simulator.AdvanceTo(duration)
    data = {name: log.FindLog(context).data().T for name, log in logs.items()}
    times = logs["desired"].FindLog(context).sample_times()
    return times, data


def force_error(times, data, after, desired=None):
    """Mean |f_des - f_est| over the pinching fingers after `after` [s] [N]; f_des is
    the run's own plan, or `desired` (one planned force vector)."""
    late = times >= after
    target = data["desired"][late] if desired is None else desired
    error = (target - data["estimated"][late]).reshape(late.sum(), -1, 3)[:, :2]
    return float(np.mean(np.linalg.norm(error, axis=2)))


@pytest.fixture(scope="module")
def converged(pinch):
    return run_pinch(pinch)


def test_force_error_converges_with_the_estimator_in_the_loop(converged):
    times, data = converged
    assert np.all(data["status"][times > 1.0] == Status.OK)
    assert np.all(data["planner_status"][times > 1.0] == Status.OK)
    desired = data["desired"][-1].reshape(-1, 3)
    assert np.linalg.norm(desired[:2], axis=1).min() > 1.0  # a real squeeze was planned
    assert force_error(times, data, after=JUDGED_FROM) < 0.1


def test_wrong_sign_does_not_converge(pinch):
    times, data = run_pinch(pinch, swap_sign=True)
    assert force_error(times, data, after=JUDGED_FROM) > 0.3


def test_zero_gain_does_not_converge(pinch, converged):
    """With (in effect) no gain the fingers stay in the light contact they start in,
    which the sensor's thresholds do not even register: the squeeze the converged run
    planned is never reached."""
    planned = converged[1]["desired"][-1]
    times, data = run_pinch(pinch, stiffness=1e9)
    assert force_error(times, data, after=JUDGED_FROM, desired=planned) > 0.3


def test_a_saturated_pinch_is_reported_and_the_simulation_goes_on(pinch):
    """A 0.02 N taxel saturation: the fingers squeeze on readings of a few hundredths of a
    newton; the estimator reports SATURATED, naming both pinching fingers, and estimates."""
    times, data = run_pinch(pinch, duration=1.0, tactile=TactileSensorParams(saturation=0.02))
    assert times[-1] == pytest.approx(1.0)
    late = times >= 0.5
    touching = data["true"][late][:, :2].min(axis=1) > 1.0
    assert touching.sum() > 20
    readings = data["readings"][late][touching][:, :2]
    assert readings.max() < 0.2  # a handful of taxels at 0.02 N
    assert np.all(data["status"][late][touching] == Status.SATURATED)
    np.testing.assert_array_equal(data["saturated_fingers"][late][touching],
                                  np.tile([1, 1, 0, 0], (touching.sum(), 1)))
    assert np.all(np.isfinite(data["estimated"]))
