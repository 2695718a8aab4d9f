"""The robot interface's own systems, each alone with numbers: TactileContacts (the readings
summarised in W from the measured state), RobotModelState (the model's state from the joint
states and the object's pose), StaleInputs (which messages stopped) and the admittance
controller's hold; and, in the one-process station, the controller's contacts equal the
sensor model's (the interface loses nothing)."""

import numpy as np
import pytest
from drake import lcmt_scope
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

import hand_models
from geodex_drake import AdmittanceParams
from geodex_drake.models import TaxelLayout
from geodex_drake.station.scenario import LoadScenario
from geodex_drake.station.station import MakeStation
from geodex_drake.systems.admittance import AdmittanceController
from geodex_drake.systems.robot_model import RobotModelState
from geodex_drake.systems.stale_inputs import StaleInputs
from geodex_drake.systems.tactile_contacts import TactileContacts

LAYOUT = TaxelLayout.load()
K, N = len(LAYOUT.fingers), LAYOUT.num_taxels


@pytest.fixture(scope="module")
def hand_and_sphere():
    """The Allegro fixed over the table and a free sphere: (plant, hand, sphere body)."""
    plant, _ = hand_models.AddAllegroAndSphere(DiagramBuilder())
    return plant, plant.GetModelInstanceByName("allegro_hand"), plant.GetBodyByName("sphere")


def _hand_state(plant, hand, seed=0):
    rng = np.random.default_rng(seed)
    n = plant.num_positions(hand)
    return np.r_[rng.uniform(0.0, 0.5, n), rng.uniform(-0.1, 0.1, plant.num_velocities(hand))]


def test_robot_model_state_places_the_measured_joints_and_pose(hand_and_sphere):
    plant, hand, sphere = hand_and_sphere
    model = RobotModelState(plant, hand_model_instance=hand, object_body=sphere)
    context = model.CreateDefaultContext()
    x_hand = _hand_state(plant, hand)
    X_WO = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.05, -0.02, 0.3])
    model.get_hand_state_input_port().FixValue(context, x_hand)
    model.get_object_pose_input_port().FixValue(context, X_WO)
    state = model.get_state_output_port().Eval(context)
    expected = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(expected, hand, x_hand)
    plant.SetFreeBodyPose(expected, sphere, X_WO)
    assert np.allclose(state[:plant.num_positions()], plant.GetPositions(expected))
    check = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(check, state)
    assert sphere.EvalPoseInWorld(check).IsNearlyEqualTo(X_WO, 1e-12)
    assert np.allclose(plant.GetVelocities(check, hand), x_hand[plant.num_positions(hand):])
    assert np.allclose(sphere.EvalSpatialVelocityInWorld(check).get_coeffs(), 0.0)
    # Negative control: another measured hand gives another state.
    model.get_hand_state_input_port().FixValue(context, _hand_state(plant, hand, seed=1))
    assert not np.allclose(model.get_state_output_port().Eval(context), state)


def test_tactile_contacts_summarise_the_readings_at_the_measured_fingertips(hand_and_sphere):
    plant, hand, sphere = hand_and_sphere
    contacts = TactileContacts(plant, layout=LAYOUT, hand_model_instance=hand)
    context = contacts.CreateDefaultContext()
    plant_context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant_context, hand, _hand_state(plant, hand))
    readings = np.zeros((K, N))
    readings[1, 5] = 2.0                   # the index finger: one taxel, 2 N
    readings[2, [3, 7]] = [1.0, 3.0]       # the middle: two taxels, 1 N and 3 N
    flags = np.array([0.0, 1.0, 1.0, 0.0])
    saturated = np.array([0.0, 0.0, 1.0, 0.0])
    contacts.get_taxel_forces_input_port().FixValue(context, readings.ravel())
    contacts.get_in_contact_input_port().FixValue(context, flags)
    contacts.get_saturated_input_port().FixValue(context, saturated)
    contacts.get_plant_state_input_port().FixValue(
        context, plant.GetPositionsAndVelocities(plant_context))
    points = contacts.get_contact_points_output_port().Eval(context).reshape(K, 3)
    normals = contacts.get_contact_normals_output_port().Eval(context).reshape(K, 3)
    assert np.allclose(contacts.get_finger_forces_output_port().Eval(context), [0, 2, 4, 0])
    X = [plant.GetFrameByName(LAYOUT.frame_name(f), hand).CalcPoseInWorld(plant_context)
         for f in LAYOUT.fingers]
    assert np.allclose(points[1], X[1] @ LAYOUT.positions[5], atol=1e-12)
    assert np.allclose(points[2], X[2] @ ((LAYOUT.positions[3] + 3 * LAYOUT.positions[7]) / 4),
                       atol=1e-12)
    assert np.allclose(normals[1], X[1].rotation() @ LAYOUT.normals[5], atol=1e-12)
    # A finger that reads nothing: its fingertip origin and pad normal (+x of F).
    assert np.allclose(points[0], X[0].translation())
    assert np.allclose(normals[3], X[3].rotation().col(0))
    assert np.array_equal(contacts.get_in_contact_output_port().Eval(context), flags)
    assert np.array_equal(contacts.get_saturated_output_port().Eval(context), saturated)
    # Negative control: the same readings at another measured state land elsewhere.
    plant.SetPositionsAndVelocities(plant_context, hand, _hand_state(plant, hand, seed=2))
    contacts.get_plant_state_input_port().FixValue(
        context, plant.GetPositionsAndVelocities(plant_context))
    moved = contacts.get_contact_points_output_port().Eval(context).reshape(K, 3)
    assert np.linalg.norm(moved[1] - points[1]) > 1e-3


def test_tactile_contacts_refuse_a_layout_finger_the_plant_lacks(hand_and_sphere):
    plant, hand, _ = hand_and_sphere
    layout = LAYOUT.with_fingertips({"thumb": "thumb_tip", "pinky": "no_such_tip"})
    with pytest.raises(ValueError, match=r"no fingertip frame 'no_such_tip' \(finger 'pinky'\)"):
        TactileContacts(plant, layout=layout, hand_model_instance=hand)


def _scope(utime):
    message = lcmt_scope()
    message.utime, message.size, message.value = utime, 1, [0.0]
    return message


def test_stale_inputs_flag_a_message_that_stops_changing():
    watch = StaleInputs({"tactile": lcmt_scope(), "pose": lcmt_scope()}, stale_after=0.05,
                        period=0.01)
    context = watch.CreateDefaultContext()
    state = context.get_mutable_discrete_state()

    def step(t, tactile, pose):
        """Inputs at time t (a message, or a utime for one), the outputs, then an update."""
        context.SetTime(t)
        for port, value in zip((0, 1), (tactile, pose)):
            message = value if isinstance(value, lcmt_scope) else _scope(value)
            watch.get_input_port(port).FixValue(context, AbstractValue.Make(message))
        outputs = (watch.get_stale_output_port().Eval(context).tolist(),
                   watch.get_hold_output_port().Eval(context)[0])
        state.SetFrom(watch.EvalUniquePeriodicDiscreteUpdate(context))
        return outputs

    assert watch.names == ("tactile", "pose")
    # Nothing has come (the subscribers' empty messages): stale, hold.
    assert step(0.0, lcmt_scope(), lcmt_scope()) == ([1.0, 1.0], 1.0)
    assert step(0.01, lcmt_scope(), lcmt_scope()) == ([1.0, 1.0], 1.0)
    # The robot's first messages, stamped t = 0: fresh at once.
    assert step(0.02, 0, 0) == ([0.0, 0.0], 0.0)
    for k in range(3, 7):                                 # the pose keeps coming
        assert step(0.01 * k, 0, 10_000 * k)[1] == 0.0
    assert step(0.08, 0, 80_000) == ([1.0, 0.0], 1.0)     # tactile silent for 0.06 s
    assert step(0.09, 90_000, 90_000) == ([0.0, 0.0], 0.0)  # it is back
    with pytest.raises(ValueError, match="stale_after"):
        StaleInputs({"tactile": lcmt_scope()}, stale_after=0.0)


@pytest.mark.parametrize("hold", [0.0, 1.0])
def test_the_admittance_controller_holds_and_commands_no_force_on_hold(hand_and_sphere, hold):
    """A force error on the index finger moves q_d and feeds the plan forward; on hold
    neither happens (the negative control is hold 0)."""
    plant, hand, _ = hand_and_sphere
    controller = AdmittanceController(plant, params=AdmittanceParams(error="full"),
                                      hand_model_instance=hand)
    context = controller.CreateDefaultContext()
    plant_context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant_context, hand, _hand_state(plant, hand))
    desired = np.zeros((K, 3))
    desired[1] = desired[0] = [0.0, 0.0, -2.0]
    controller.get_desired_forces_input_port().FixValue(context, desired.ravel())
    controller.get_observed_forces_input_port().FixValue(context, np.zeros(3 * K))
    controller.get_in_contact_input_port().FixValue(context, [1.0, 1.0, 0.0, 0.0])
    controller.get_plant_state_input_port().FixValue(
        context, plant.GetPositionsAndVelocities(plant_context))
    controller.get_hold_input_port().FixValue(context, [hold])
    start = plant.GetPositions(plant_context, hand)
    controller.SetDesiredPositions(context, start)
    context.get_mutable_discrete_state().SetFrom(
        controller.EvalUniquePeriodicDiscreteUpdate(context))
    q_cmd = controller.get_hand_position_command_output_port().Eval(context)
    torque = controller.get_hand_actuation_output_port().Eval(context)
    assert controller.holding(context) == (hold > 0.5)
    if hold:
        assert np.array_equal(q_cmd, start) and np.array_equal(torque, np.zeros_like(torque))
    else:
        assert np.abs(q_cmd - start).max() > 1e-4 and np.abs(torque).max() > 1e-3
    assert np.array_equal(
        q_cmd, controller.get_hand_desired_state_output_port().Eval(context)[:len(start)])


def test_the_station_s_controller_sees_what_the_sensor_model_reports(plan_motion):
    """In one process the interface loses nothing: in the grasp, the tactile contacts (the
    readings at the robot model's fingertip poses) equal the sensor model's own summary
    (at the poses of its update: the same within 0.1 mm of fingertip motion at rest), and
    the robot model's positions are the plant's."""
    scenario = LoadScenario(scenario_name="wrench_grasp")
    station = MakeStation(scenario, motion=plan_motion(scenario))
    simulator = Simulator(station)
    simulator.AdvanceTo(0.1)
    context = simulator.get_context()

    def read(port):
        return station.GetOutputPort(port).Eval(context)

    forces = read("tactile_contacts.finger_forces")
    assert np.count_nonzero(forces > 0.1) >= 2  # the grasp reads
    assert np.array_equal(forces, read("tactile_sensor.finger_forces"))
    assert np.array_equal(read("tactile_contacts.in_contact"), read("tactile_sensor.in_contact"))
    for name, tolerance in (("contact_points_W", 1e-4), ("contact_normals_W", 1e-3)):
        difference = read(f"tactile_contacts.{name}") - read(f"tactile_sensor.{name}")
        assert np.abs(difference).max() < tolerance, name
    plant = station.GetSubsystemByName("plant")
    q = plant.num_positions()
    assert np.allclose(read("robot_model.state")[:q], read("plant.state")[:q], atol=1e-12)
