"""The message systems (systems/allegro_lcm.py, systems/scope_messages.py) alone, with
fixed inputs: the Allegro's joint order, the status and command round trips, the driver's
refusals and expiry, and the flat lcmt_scope vectors."""

import logging

import numpy as np
import pytest
from drake import lcmt_allegro_command, lcmt_allegro_status, lcmt_scope
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from geodex_drake.systems.allegro_lcm import (
    ALLEGRO_JOINTS, ALLEGRO_TORQUE_CAPS, AllegroCommandReceiver, AllegroCommandSender,
    AllegroStatusReceiver, AllegroStatusSender, allegro_order)
from geodex_drake.systems.scope_messages import (
    PoseToVector, ScopeReceiver, ScopeSender, VectorToPose, utime_of)

LOGGER = "geodex_drake.hardware"
# A model that lists the thumb first (Drake actuator order): joint_12..15, then joint_0..11.
THUMB_FIRST = tuple(f"joint_{i}" for i in [12, 13, 14, 15, *range(12)])
N = 16


def named(system, name):
    system.set_name(name)
    return system


def drake_index(joint):
    """Where a hardware joint sits in THUMB_FIRST."""
    return THUMB_FIRST.index(joint)


def refusals(caplog, name):
    return [r for r in caplog.records if r.name == LOGGER and r.getMessage().startswith(name)]


# --- the joint order ---------------------------------------------------------------

def test_allegro_order_maps_the_hardware_joints_to_the_models():
    np.testing.assert_array_equal(allegro_order(ALLEGRO_JOINTS), np.arange(N))
    order = allegro_order(THUMB_FIRST)
    # hardware[i] = drake[order[i]]: joint_0 (index base) is the model's 5th, joint_12 its 1st.
    assert order[0] == 4 and order[11] == 15 and order[12] == 0 and order[15] == 3
    drake = np.array([float(name.split("_")[1]) for name in THUMB_FIRST])
    np.testing.assert_array_equal(drake[order], np.arange(N))   # back in hardware order


@pytest.mark.parametrize("names, message", [
    (ALLEGRO_JOINTS[:15], "'joint_15' is missing"),
    (ALLEGRO_JOINTS[:15] + ("joint_3",), "'joint_3' appears 2 times"),
    (ALLEGRO_JOINTS[:15] + ("thumb_0",), "'thumb_0' is not an Allegro joint"),
    ("joint_0", "'joint_0' is missing"),
])
def test_allegro_order_refuses_a_missing_duplicate_or_unknown_joint(names, message):
    with pytest.raises(ValueError, match=f"joint_names: .*{message}"):
        allegro_order(names)


def test_utime_is_the_time_in_whole_microseconds():
    assert utime_of(0.0) == 0
    assert utime_of(0.0029999999999999996) == 3000   # 0.003 s summed in steps
    assert utime_of(1.5e-6) == 2


# --- the status ----------------------------------------------------------------------

def status_message(utime, *, num_joints=N, nan_at=None):
    message = lcmt_allegro_status()
    message.utime, message.num_joints = utime, num_joints
    values = np.arange(num_joints, dtype=float)
    message.joint_position_measured = (0.01 * values).tolist()
    message.joint_velocity_estimated = (-0.1 * values).tolist()
    message.joint_position_commanded = (0.02 * values).tolist()
    message.joint_torque_commanded = (0.001 * values).tolist()
    if nan_at is not None:
        message.joint_velocity_estimated[nan_at] = float("nan")
    return message


def test_status_round_trip_puts_each_value_on_its_joint():
    """A thumb-first model: the sender writes joint_k's values at k of the message, the
    receiver gives the model's order back, in the same units."""
    sender, receiver = AllegroStatusSender(THUMB_FIRST), AllegroStatusReceiver(THUMB_FIRST)
    q = np.linspace(-0.2, 1.3, N)            # [rad]
    v = np.linspace(2.0, -1.0, N)            # [rad/s]
    q_cmd, tau = q + 0.05, np.linspace(-0.3, 0.3, N)
    context = sender.CreateDefaultContext()
    context.SetTime(0.0029999999999999996)
    sender.get_state_input_port().FixValue(context, np.r_[q, v])
    sender.get_position_commanded_input_port().FixValue(context, q_cmd)
    sender.get_torque_commanded_input_port().FixValue(context, tau)
    message = sender.get_message_output_port().Eval(context)
    assert message.utime == 3000 and message.num_joints == N
    j12 = drake_index("joint_12")   # the thumb's first joint: the model's first
    assert message.joint_position_measured[12] == q[j12] == q[0]
    assert message.joint_position_measured[0] == q[drake_index("joint_0")] == q[4]
    assert message.joint_velocity_estimated[7] == v[drake_index("joint_7")]
    assert message.joint_position_commanded[15] == q_cmd[3]
    assert message.joint_torque_commanded[8] == tau[drake_index("joint_8")]

    received = receiver.CreateDefaultContext()
    receiver.get_message_input_port().FixValue(received, message)
    np.testing.assert_array_equal(receiver.get_state_output_port().Eval(received), np.r_[q, v])
    np.testing.assert_array_equal(
        receiver.get_position_commanded_output_port().Eval(received), q_cmd)
    np.testing.assert_array_equal(receiver.get_torque_commanded_output_port().Eval(received), tau)
    assert receiver.get_received_output_port().Eval(received)[0] == 1.0
    assert receiver.get_utime_output_port().Eval(received)[0] == pytest.approx(0.003)


def test_status_receiver_gives_zeros_until_a_message_and_keeps_the_last_valid(caplog):
    receiver = named(AllegroStatusReceiver(ALLEGRO_JOINTS), "hand_status_receiver")
    simulator = Simulator(receiver)
    context = simulator.get_mutable_context()
    port = receiver.get_message_input_port()
    state = receiver.get_state_output_port()
    port.FixValue(context, lcmt_allegro_status())   # the subscriber's default: nothing yet
    simulator.AdvanceTo(0.01)
    np.testing.assert_array_equal(state.Eval(context), np.zeros(2 * N))
    assert receiver.get_received_output_port().Eval(context)[0] == 0.0
    assert not refusals(caplog, "hand_status_receiver")

    good = status_message(10_000)
    port.FixValue(context, good)
    simulator.AdvanceTo(0.02)
    np.testing.assert_allclose(state.Eval(context)[:N], 0.01 * np.arange(N))

    with caplog.at_level(logging.WARNING, logger=LOGGER):
        port.FixValue(context, status_message(20_000, nan_at=5))
        simulator.AdvanceTo(0.03)
        simulator.AdvanceTo(0.04)    # the same message, held: logged once
        np.testing.assert_allclose(state.Eval(context)[N:], -0.1 * np.arange(N))   # kept
        assert receiver.get_utime_output_port().Eval(context)[0] == pytest.approx(0.01)
        port.FixValue(context, status_message(30_000, num_joints=12))
        simulator.AdvanceTo(0.05)
    lines = refusals(caplog, "hand_status_receiver")
    assert len(lines) == 2
    assert "utime 20000" in lines[0].getMessage() and "nan" in lines[0].getMessage()
    assert "num_joints=12 (expected 16)" in lines[1].getMessage()
    np.testing.assert_allclose(state.Eval(context)[:N], 0.01 * np.arange(N))
    assert receiver.get_received_output_port().Eval(context)[0] == 1.0


# --- the command ---------------------------------------------------------------------

def command_message(utime, position, torque):
    message = lcmt_allegro_command()
    message.utime, message.num_joints = utime, len(position)
    message.joint_position = list(position)
    message.num_torques, message.joint_torque = len(torque), list(torque)
    return message


def test_command_sender_clips_each_torque_to_its_cap_and_flags_it():
    sender = AllegroCommandSender(THUMB_FIRST)
    context = sender.CreateDefaultContext()
    context.SetTime(0.25)
    position = np.linspace(0.0, 1.5, N)
    torque = np.full(N, 0.1)
    torque[drake_index("joint_1")] = 0.7          # cap 0.5625
    torque[drake_index("joint_14")] = -0.3        # cap 0.225
    sender.get_position_input_port().FixValue(context, position)
    sender.get_torque_input_port().FixValue(context, torque)
    message = sender.get_message_output_port().Eval(context)
    assert message.utime == 250_000 and message.num_joints == message.num_torques == N
    assert message.joint_position[12] == position[0]
    assert message.joint_torque[1] == 0.5625 and message.joint_torque[14] == -0.225
    assert message.joint_torque[0] == 0.1
    clipped = sender.get_torque_clipped_output_port().Eval(context)
    expected = np.zeros(N)
    expected[[drake_index("joint_1"), drake_index("joint_14")]] = 1.0
    np.testing.assert_array_equal(clipped, expected)


class Driver:
    """An AllegroCommandReceiver on a Simulator, its command input fixed at will."""

    def __init__(self, joint_names=ALLEGRO_JOINTS, **kwargs):
        self.system = named(AllegroCommandReceiver(joint_names, **kwargs), "hand_driver")
        self.simulator = Simulator(self.system)
        self.context = self.simulator.get_mutable_context()
        self.measured = np.linspace(0.1, 0.4, N)
        self.system.get_position_measured_input_port().FixValue(self.context, self.measured)
        self.send(lcmt_allegro_command())
        self.simulator.Initialize()

    def send(self, message):
        self.system.get_message_input_port().FixValue(self.context, message)

    def advance(self, t):
        self.simulator.AdvanceTo(t)

    def out(self, name):
        return np.asarray(self.system.GetOutputPort(name).Eval(self.context))


def test_command_receiver_accepts_a_valid_command_in_the_models_order():
    driver = Driver(THUMB_FIRST)
    np.testing.assert_array_equal(driver.out("position"), driver.measured)  # latched
    np.testing.assert_array_equal(driver.out("status"), [0, 0, 1])          # nothing yet
    hardware_position = 0.05 * np.arange(N)
    hardware_torque = 0.5 * ALLEGRO_TORQUE_CAPS
    driver.send(command_message(3000, hardware_position, hardware_torque))
    driver.advance(0.004)
    position, torque = driver.out("position"), driver.out("torque")
    assert position[drake_index("joint_13")] == hardware_position[13]
    assert torque[drake_index("joint_2")] == hardware_torque[2]
    np.testing.assert_array_equal(driver.out("desired_state"), np.r_[position, np.zeros(N)])
    np.testing.assert_array_equal(driver.out("status"), [1, 0, 0])


def test_command_receiver_refuses_bad_commands_and_keeps_the_previous(caplog):
    driver = Driver()
    good_position, good_torque = np.full(N, 0.3), np.full(N, 0.1)
    driver.send(command_message(3000, good_position, good_torque))
    driver.advance(0.004)
    bad_position = good_position.copy()
    bad_position[6] = float("nan")
    over = good_torque.copy()
    over[3] = ALLEGRO_TORQUE_CAPS[3] + 0.01            # joint_3: cap 0.2375 N*m
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        for k, (position, torque) in enumerate([(bad_position, good_torque),
                                                 (good_position[:12], good_torque[:12]),
                                                 (good_position, over)]):
            driver.send(command_message(6000 + 3000 * k, position + 0.1, torque))
            driver.advance(0.007 + 0.003 * k + 0.0005)
            driver.advance(0.007 + 0.003 * k + 0.002)   # held: not counted again
            np.testing.assert_array_equal(driver.out("position"), good_position)
            np.testing.assert_array_equal(driver.out("torque"), good_torque)
            np.testing.assert_array_equal(driver.out("status"), [1, k + 1, 0])
    lines = [r.getMessage() for r in refusals(caplog, "hand_driver")]
    assert len(lines) == 3
    assert "utime 6000" in lines[0] and "NaN" in lines[0]
    assert "num_joints=12" in lines[1]
    assert "joint_torque[3] (joint_3) = 0.2475" in lines[2] and "cap 0.2375" in lines[2]
    # The same torque at its cap is taken (the sender clips to exactly the cap).
    at_cap = good_torque.copy()
    at_cap[3] = ALLEGRO_TORQUE_CAPS[3]
    driver.send(command_message(20_000, good_position, at_cap))
    driver.advance(0.025)
    np.testing.assert_array_equal(driver.out("status"), [2, 3, 0])
    assert driver.out("torque")[3] == ALLEGRO_TORQUE_CAPS[3]


def test_sender_to_receiver_the_clipped_command_is_accepted():
    """What the sender makes of a torque beyond its cap the driver accepts; the raw
    message it would have been, the driver refuses."""
    sender = AllegroCommandSender(ALLEGRO_JOINTS)
    context = sender.CreateDefaultContext()
    torque = 2.0 * ALLEGRO_TORQUE_CAPS
    sender.get_position_input_port().FixValue(context, np.zeros(N))
    sender.get_torque_input_port().FixValue(context, torque)
    message = sender.get_message_output_port().Eval(context)
    driver = Driver()
    driver.send(message)
    driver.advance(0.001)
    np.testing.assert_array_equal(driver.out("torque"), ALLEGRO_TORQUE_CAPS)
    np.testing.assert_array_equal(driver.out("status"), [1, 0, 0])
    driver.send(command_message(3000, np.zeros(N), torque))   # unclipped
    driver.advance(0.004)
    np.testing.assert_array_equal(driver.out("status"), [1, 1, 0])


def test_command_receiver_expires_without_commands():
    driver = Driver(timeout=0.05)
    position, torque = np.full(N, 0.2), np.full(N, 0.15)
    driver.send(command_message(0, position, torque))
    driver.advance(0.049)
    np.testing.assert_array_equal(driver.out("torque"), torque)
    assert driver.out("status")[2] == 0.0
    driver.advance(0.06)   # the same message held: accepted at 0, now 0.06 s old
    np.testing.assert_array_equal(driver.out("torque"), np.zeros(N))
    np.testing.assert_array_equal(driver.out("position"), position)   # held
    np.testing.assert_array_equal(driver.out("status"), [1, 0, 1])
    driver.send(command_message(60_000, position + 0.1, torque))       # commands resume
    driver.advance(0.07)
    np.testing.assert_array_equal(driver.out("torque"), torque)
    assert driver.out("status")[2] == 0.0
    # Negative control: without a timeout the same silence does not expire.
    never = Driver(timeout=None)
    never.send(command_message(0, position, torque))
    never.advance(0.5)
    np.testing.assert_array_equal(never.out("torque"), torque)
    np.testing.assert_array_equal(never.out("status"), [1, 0, 0])


def test_command_receiver_answers_before_initialization():
    """Alone on a fresh context, the driver holds the measured position, with no torque."""
    driver = AllegroCommandReceiver(ALLEGRO_JOINTS)
    context = driver.CreateDefaultContext()
    measured = np.linspace(-0.1, 0.2, N)
    driver.get_position_measured_input_port().FixValue(context, measured)
    driver.get_message_input_port().FixValue(context, lcmt_allegro_command())
    np.testing.assert_array_equal(driver.get_position_output_port().Eval(context), measured)
    np.testing.assert_array_equal(driver.get_torque_output_port().Eval(context), np.zeros(N))
    np.testing.assert_array_equal(driver.get_status_output_port().Eval(context), [0, 0, 1])


@pytest.mark.parametrize("kwargs, message", [
    (dict(timeout=0.0), r"timeout must be a finite number > 0 \[s\], or None .*got 0.0"),
    (dict(timeout=float("nan")), r"timeout must be .*got nan"),
    (dict(period=0.0), "period must be finite and > 0, got 0.0"),
    (dict(torque_caps=np.ones(15)), r"torque_caps must be 16 positive numbers"),
    (dict(torque_caps=np.r_[np.ones(15), 0.0]), r"torque_caps must be finite and > 0 everywhere, got 0.0"),
])
def test_command_receiver_checks_its_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        AllegroCommandReceiver(ALLEGRO_JOINTS, **kwargs)


# --- lcmt_scope ----------------------------------------------------------------------

SIZES = {"taxel_forces": 4, "in_contact": 2, "saturated": 2}


def test_scope_round_trip_and_refusals(caplog):
    sender = ScopeSender(SIZES, name="tactile_sender")
    assert sender.get_name() == "tactile_sender"
    context = sender.CreateDefaultContext()
    context.SetTime(0.07)
    sender.GetInputPort("taxel_forces").FixValue(context, [0.5, 1.0, 0.0, 20.0])
    sender.GetInputPort("in_contact").FixValue(context, [1.0, 0.0])
    sender.GetInputPort("saturated").FixValue(context, [0.0, 1.0])
    message = sender.get_message_output_port().Eval(context)
    assert message.utime == 70_000 and message.size == 8
    assert list(message.value) == [0.5, 1.0, 0.0, 20.0, 1.0, 0.0, 0.0, 1.0]

    receiver = named(ScopeReceiver(SIZES), "tactile_receiver")
    simulator = Simulator(receiver)
    received = simulator.get_mutable_context()
    port = receiver.get_message_input_port()
    port.FixValue(received, lcmt_scope())
    simulator.AdvanceTo(0.01)
    np.testing.assert_array_equal(receiver.GetOutputPort("taxel_forces").Eval(received),
                                  np.zeros(4))
    assert receiver.get_received_output_port().Eval(received)[0] == 0.0
    port.FixValue(received, message)
    simulator.AdvanceTo(0.08)
    np.testing.assert_array_equal(receiver.GetOutputPort("taxel_forces").Eval(received),
                                  [0.5, 1.0, 0.0, 20.0])
    np.testing.assert_array_equal(receiver.GetOutputPort("saturated").Eval(received), [0, 1])
    assert receiver.get_utime_output_port().Eval(received)[0] == pytest.approx(0.07)
    assert receiver.get_received_output_port().Eval(received)[0] == 1.0

    short, corrupt = lcmt_scope(), lcmt_scope()
    short.utime, short.size, short.value = 80_000, 7, list(message.value)[:7]
    corrupt.utime, corrupt.size = 90_000, 8
    corrupt.value = [float("nan")] + list(message.value)[1:]
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        for k, bad in enumerate([short, corrupt]):
            port.FixValue(received, bad)
            simulator.AdvanceTo(0.09 + 0.01 * k)
            simulator.AdvanceTo(0.095 + 0.01 * k)   # held: logged once
            np.testing.assert_array_equal(
                receiver.GetOutputPort("taxel_forces").Eval(received), [0.5, 1.0, 0.0, 20.0])
            assert receiver.get_utime_output_port().Eval(received)[0] == pytest.approx(0.07)
    lines = [r.getMessage() for r in refusals(caplog, "tactile_receiver")]
    assert len(lines) == 2
    assert "utime 80000" in lines[0] and "size 7" in lines[0] and "expected 8" in lines[0]
    assert "utime 90000" in lines[1] and "nan" in lines[1]


@pytest.mark.parametrize("sizes, message", [
    ({}, "sizes must be a non-empty dict"),
    ({"a": 0}, r"sizes\['a'\] must be a positive integer, got 0"),
    ({"a": 2.0}, r"sizes\['a'\] must be a positive integer, got 2.0"),
    ({"received": 1}, "other than"),
    ({"": 1}, "non-empty string"),
])
def test_scope_systems_check_their_sizes(sizes, message):
    with pytest.raises(ValueError, match=message):
        ScopeReceiver(sizes)


def test_pose_vector_round_trip_and_refusals(caplog):
    X = RigidTransform(RollPitchYaw(0.3, -1.1, 2.5), [0.4, -0.2, 0.75])
    to_vector = PoseToVector()
    context = to_vector.CreateDefaultContext()
    to_vector.get_pose_input_port().FixValue(context, X)
    vector = np.asarray(to_vector.get_pose_vector_output_port().Eval(context))
    np.testing.assert_array_equal(vector[:3], [0.4, -0.2, 0.75])
    assert np.linalg.norm(vector[3:]) == pytest.approx(1.0, abs=1e-15)

    to_pose = named(VectorToPose(), "object_pose")
    simulator = Simulator(to_pose)
    pose_context = simulator.get_mutable_context()
    port, pose = to_pose.get_pose_vector_input_port(), to_pose.get_pose_output_port()
    port.FixValue(pose_context, np.zeros(7))            # nothing received yet
    simulator.AdvanceTo(0.01)
    assert pose.Eval(pose_context).IsExactlyIdentity()
    port.FixValue(pose_context, vector)
    simulator.AdvanceTo(0.02)
    assert pose.Eval(pose_context).IsNearlyEqualTo(X, 1e-14)
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        port.FixValue(pose_context, np.r_[vector[:3], 0.5 * vector[3:]])
        simulator.AdvanceTo(0.03)
        simulator.AdvanceTo(0.04)
        assert pose.Eval(pose_context).IsNearlyEqualTo(X, 1e-14)     # the last valid pose
        port.FixValue(pose_context, np.zeros(7))
        simulator.AdvanceTo(0.05)
        assert pose.Eval(pose_context).IsNearlyEqualTo(X, 1e-14)
    lines = [r.getMessage() for r in refusals(caplog, "object_pose")]
    assert len(lines) == 1 and "norm 0.5" in lines[0]
