"""The hardware split: the simulated robot and the controller over LCM (station.hardware,
experiments.hardware, the `hardware-sim` and `controller` commands).

The two-process tests run `geodex-drake hardware-sim` and `geodex-drake controller` as
subprocesses on a bus of their own (udpm, a free port, ttl=0) and compare with the
one-process station; the others run in this process over memq://."""

import argparse
import json
import logging
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from drake import lcmt_allegro_command, lcmt_scope
from pydrake.lcm import DrakeLcm

from geodex_drake.commands.options import lcm_url_of
from geodex_drake.experiments.hardware import (ChannelMonitor, feedback_of_code,
                                               hand_driver_figures)
from geodex_drake.experiments.run import LOG_PERIOD
from geodex_drake.station.hardware import (ARM_PERIOD, CHANNELS, DEFAULT_LCM_URL,
                                           check_local_lcm_url)
from geodex_drake.systems.allegro_lcm import ALLEGRO_PERIOD, ALLEGRO_TORQUE_CAPS

PROCESS_TIMEOUT = 240  # [s] of wall clock for any one subprocess
# The robot runs at this real-time rate: slow enough that this machine keeps up with it
# while other work runs, so that the kill lands in the hold; the controller follows the
# robot's clock (its default).
SPLIT_RATE = "0.5"


# -- the bus's URL ----------------------------------------------------------------------

def test_the_default_url_keeps_the_messages_on_this_machine():
    assert "ttl=0" in DEFAULT_LCM_URL
    assert check_local_lcm_url(DEFAULT_LCM_URL) == DEFAULT_LCM_URL
    remote = "udpm://239.241.129.92:20185?ttl=1"
    with pytest.raises(ValueError, match="ttl=1"):
        check_local_lcm_url(remote)
    assert check_local_lcm_url(remote, allow_remote=True) == remote


def test_the_commands_refuse_a_remote_url_unless_allowed(capsys):
    remote = "udpm://239.241.129.92:20185?ttl=1"
    with pytest.raises(ValueError, match=r"--lcm-url .*ttl=1.*--allow-remote"):
        lcm_url_of(argparse.Namespace(lcm_url=remote, allow_remote=False))
    assert capsys.readouterr().err == ""
    assert lcm_url_of(argparse.Namespace(lcm_url=remote, allow_remote=True)) == remote
    assert "may leave this machine" in capsys.readouterr().err
    with pytest.raises(ValueError, match="--lcm-url 'tcp://x'"):  # not an LCM URL at all
        lcm_url_of(argparse.Namespace(lcm_url="tcp://x", allow_remote=True))
    result = subprocess.run([sys.executable, "-m", "geodex_drake.cli", "controller",
                             "wrench_grasp", "--lcm-url", remote], capture_output=True,
                            text=True, timeout=PROCESS_TIMEOUT)
    assert result.returncode == 2 and "--lcm-url" in result.stderr, result.stderr


# -- the measurements -------------------------------------------------------------------

def _scope(utime, values):
    message = lcmt_scope()
    message.utime, message.size, message.value = int(utime), len(values), list(values)
    return message.encode()


def test_the_channel_monitor_measures_rates_and_the_tactile_to_command_delay():
    lcm = DrakeLcm("memq://")
    now = [0.0]
    keys = ("tactile", "controller_status", "hand_command")
    monitor = ChannelMonitor(lcm, {key: CHANNELS[key] for key in keys}, clock=lambda: now[0])

    def deliver(channel, data, at):
        now[0] = at
        lcm.Publish(channel, data)
        lcm.HandleSubscriptions(0)

    deliver(CHANNELS["tactile"], _scope(0, [1.0]), -1.0)  # before start(): not counted
    monitor.start()
    for i in range(11):  # tactile every 10 ms; its status (1 + i) ms later
        deliver(CHANNELS["tactile"], _scope(10_000 * i, [1.0]), 0.01 * i)
        deliver(CHANNELS["controller_status"], _scope(0, [0.0, 0.01 * i]),
                0.01 * i + 0.001 * (1 + i))
    # A second status echoing the last tactile message, later: not a new command's delay.
    deliver(CHANNELS["controller_status"], _scope(0, [0.0, 0.1]), 0.2)
    deliver(CHANNELS["controller_status"], _scope(0, [0.0, 0.5]), 0.3)  # unknown echo
    rates = monitor.rates_hz()
    assert rates[CHANNELS["tactile"]] == pytest.approx(100.0)
    assert rates[CHANNELS["controller_status"]] == pytest.approx(12 / (0.3 - 0.001))
    assert rates[CHANNELS["hand_command"]] is None  # nothing arrived
    assert monitor.count("tactile") == 11
    delay = monitor.tactile_to_command_ms()
    assert delay["count"] == 11
    assert delay["median"] == pytest.approx(6.0)
    assert delay["p99"] == pytest.approx(np.percentile(np.arange(1, 12), 99))
    monitor.start()
    assert monitor.tactile_to_command_ms() == {"median": None, "p99": None, "count": 0}


def test_the_hand_driver_figures_find_the_last_command_and_when_the_torque_stopped():
    times = np.round(np.arange(0.0, 1.0, LOG_PERIOD), 6)
    accepted = np.minimum(np.arange(len(times)), 50).astype(float)  # the last at t = 0.50
    torque = np.ones((16, len(times)))
    torque[:, times >= 0.61] = 0.0
    status = np.vstack([accepted, np.full(len(times), 2.0), (times >= 0.61).astype(float)])
    figures = hand_driver_figures(times, torque, status)
    assert figures["accepted"] == 50 and figures["refused"] == 2
    assert figures["expired_at_end"] is True
    assert figures["last_command_s"] == pytest.approx(0.50)
    assert figures["torque_off_after_s"] == pytest.approx(0.11)
    assert figures["final_torque_Nm"] == 0.0
    torque[:, -1] = 0.2  # the torque never stops: no time it went off
    figures = hand_driver_figures(times, torque, status)
    assert figures["torque_off_after_s"] is None
    assert figures["final_torque_Nm"] == pytest.approx(0.2)


def test_the_feedback_codes():
    assert [feedback_of_code(c) for c in (0, 1.0, 2)] == ["estimated", "raw", "none"]
    assert [feedback_of_code(c) for c in (-1, 0.5, 3, float("nan"))] == ["unknown"] * 4


# -- one process over memq: the robot's refusals, the controller's hold -----------------

@pytest.fixture(scope="module")
def wrench(plan_motion):
    """The wrench grasp with the paper's sensor, seed 0, and its planned motion."""
    from geodex_drake.station.scenario import LoadScenario

    scenario = LoadScenario(scenario_name="wrench_grasp",
                            overrides={"sensor": "paper", "random_seed": 0})
    return scenario, plan_motion(scenario)


def _simulator(builder, initialize=True):
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator

    diagram = builder.Build()
    simulator = Simulator(diagram)
    diagram.SetRandomContext(simulator.get_mutable_context(), RandomGenerator(0))
    if initialize:
        simulator.Initialize()
    return simulator


def _value(port, simulator):
    context = port.get_system().GetMyContextFromRoot(simulator.get_context())
    return np.array(port.Eval(context))


def _hand_command(utime, positions, torques=None, num_joints=None):
    message = lcmt_allegro_command()
    message.utime = int(utime)
    message.num_joints = len(positions) if num_joints is None else num_joints
    message.joint_position = list(positions)
    torques = [] if torques is None else list(torques)
    message.num_torques, message.joint_torque = len(torques), torques
    return message.encode()


def test_bad_hand_commands_on_the_bus_are_refused_and_logged(wrench, caplog):
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.lcm import LcmInterfaceSystem

    from geodex_drake.station.hardware import AddHardwareSim, hand_joint_names
    from geodex_drake.station.motion import GetModelInstance
    from geodex_drake.systems.allegro_lcm import allegro_order

    scenario, motion = wrench
    lcm = DrakeLcm("memq://")
    builder = DiagramBuilder()
    builder.AddSystem(LcmInterfaceSystem(lcm))
    hardware = AddHardwareSim(builder, scenario, lcm, motion=motion)
    simulator = _simulator(builder)
    driver = hardware.hand_driver
    order = allegro_order(hand_joint_names(hardware.plant, GetModelInstance(
        hardware.plant, scenario.robot.hand, "robot.hand")))
    simulator.AdvanceTo(0.01)
    held = _value(driver.get_position_output_port(), simulator)  # latched: the grasp
    target = held + 0.01
    channel = CHANNELS["hand_command"]

    def send(data, until):
        lcm.Publish(channel, data)
        simulator.AdvanceTo(until)
        return _value(driver.get_status_output_port(), simulator)

    status = send(_hand_command(10_000, target[order], np.zeros(16)), 0.02)
    assert status[:2].tolist() == [1, 0]  # the good one: accepted, and followed
    np.testing.assert_allclose(_value(driver.get_position_output_port(), simulator), target)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="geodex_drake.hardware"):
        bad = target[order].copy()
        bad[3] = np.nan
        status = send(_hand_command(20_000, bad, np.zeros(16)), 0.03)
        assert status[:2].tolist() == [1, 1]
        status = send(_hand_command(30_000, target[order][:15], np.zeros(16)), 0.04)
        assert status[:2].tolist() == [1, 2]
    lines = [record.getMessage() for record in caplog.records
             if record.name == "geodex_drake.hardware"]
    assert len(lines) == 2, lines
    assert "NaN" in lines[0] and "utime 20000" in lines[0]
    assert "num_joints=15" in lines[1] and "utime 30000" in lines[1]
    assert all(driver.get_name() in line for line in lines)
    # The refused commands changed nothing: the good one is still held.
    np.testing.assert_allclose(_value(driver.get_position_output_port(), simulator), target)


def test_the_controller_holds_when_the_tactile_readings_stop(wrench):
    """The robot and the controller in two diagrams, stepped together, their buses
    bridged by this test, which stops passing the tactile messages at CUT and passes them
    again at END: the controller holds while they are stale, and commands force again."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.lcm import LcmInterfaceSystem

    from geodex_drake.experiments.hardware import (CONTROLLER_CHANNELS, ROBOT_CHANNELS,
                                                   robot_publishers)
    from geodex_drake.station.hardware import AddHardwareSim, AddLcmController

    scenario, motion = wrench
    robot_lcm, controller_lcm = DrakeLcm("memq://"), DrakeLcm("memq://")
    builder = DiagramBuilder()
    builder.AddSystem(LcmInterfaceSystem(robot_lcm))
    AddHardwareSim(builder, scenario, robot_lcm, motion=motion)
    robot = _simulator(builder, initialize=False)
    builder = DiagramBuilder()
    builder.AddSystem(LcmInterfaceSystem(controller_lcm))
    controller = AddLcmController(builder, scenario, controller_lcm, motion=motion)
    brain = _simulator(builder, initialize=False)
    cut = [False]
    for key in ROBOT_CHANNELS:
        robot_lcm.Subscribe(CHANNELS[key], lambda data, key=key: None if (
            cut[0] and key == "tactile") else controller_lcm.Publish(CHANNELS[key], data))
    for key in CONTROLLER_CHANNELS:
        controller_lcm.Subscribe(CHANNELS[key], lambda data, key=key: robot_lcm.Publish(
            CHANNELS[key], data))
    commands = []
    controller_lcm.Subscribe(CHANNELS["hand_command"], lambda data: commands.append(
        lcmt_allegro_command.decode(data)))
    CUT, END, step = 1.0, 1.3, 0.001
    # As in two processes: the robot's status at t = 0 is there when the controller starts
    # (it latches the hand's measured positions).
    for publisher in robot_publishers(robot.get_system()):
        publisher.ForcedPublish(publisher.GetMyContextFromRoot(robot.get_context()))
    robot_lcm.HandleSubscriptions(0)  # forwarded to the controller's bus
    controller_lcm.HandleSubscriptions(0)
    robot.Initialize()
    brain.Initialize()

    def run_to(end):
        for t in np.arange(robot.get_context().get_time() + step, end + step / 2, step):
            robot.AdvanceTo(t)
            brain.AdvanceTo(t)

    run_to(CUT)
    names = controller.stale_names
    tactile = names.index("tactile")
    before = [c for c in commands if c.utime >= 1e6 * (CUT - 0.2)]
    assert _value(controller.stale, brain).tolist() == [0.0] * len(names)
    assert _value(controller.hold, brain)[0] == 0.0
    assert max(np.max(np.abs(c.joint_torque)) for c in before) > 0.01  # force fed forward
    # The wrench's thumb is fed forward beyond the real hand's cap: clipped, and flagged.
    assert all(np.all(np.abs(c.joint_torque) <= ALLEGRO_TORQUE_CAPS + 1e-9) for c in before)
    assert _value(controller.torque_clipped, brain).max() == 1.0
    cut[0] = True
    run_to(END)
    stale = _value(controller.stale, brain)
    assert stale[tactile] == 1.0
    assert np.delete(stale, tactile).tolist() == [0.0] * (len(names) - 1)
    assert _value(controller.hold, brain)[0] == 1.0
    # Held: from a command period after the hold rose (the tactile input is stale_after
    # old), no torque, and the same positions in every command.
    start = CUT + 0.1 + 2 * scenario.admittance.period  # 0.1: AddLcmController's stale_after
    held = [c for c in commands if c.utime >= 1e6 * start]
    assert len(held) >= 10
    assert all(np.all(np.asarray(c.joint_torque) == 0.0) for c in held)
    for command in held[1:]:
        np.testing.assert_array_equal(command.joint_position, held[0].joint_position)
    # The readings come back: it commands force again.
    cut[0] = False
    run_to(END + 0.1)
    assert _value(controller.stale, brain).tolist() == [0.0] * len(names)
    assert _value(controller.hold, brain)[0] == 0.0
    back = [c for c in commands if c.utime >= 1e6 * (END + 0.05)]
    assert back and max(np.max(np.abs(c.joint_torque)) for c in back) > 0.01


# -- two processes over udpm -------------------------------------------------------------

def _free_bus() -> str:
    """A udpm URL (ttl=0) on a port no other socket uses now: a bus of the test's own."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("", 0))
        port = probe.getsockname()[1]
    return f"udpm://239.241.129.92:{port}?ttl=0"


class _Command:
    """A `geodex-drake` subprocess; its stderr is read as it comes, and `marked` is set
    when a line contains `marker`."""

    def __init__(self, *arguments, marker=None):
        self.popen = subprocess.Popen([sys.executable, "-m", "geodex_drake.cli", *arguments],
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      text=True)
        self.lines, self.marked = [], threading.Event()
        self._reader = threading.Thread(target=self._read, args=(marker,), daemon=True)
        self._reader.start()

    def _read(self, marker):
        for line in self.popen.stderr:
            self.lines.append(line)
            if marker is not None and marker in line:
                self.marked.set()

    def finish(self, timeout=PROCESS_TIMEOUT) -> int:
        """Its exit status, once it has ended (killed after `timeout` [s])."""
        try:
            self.popen.wait(timeout)
        finally:
            self.stop()
        return self.popen.returncode

    def stop(self) -> None:
        """Kills it if it runs, and closes its pipes (once its stderr is read)."""
        if self.popen.poll() is None:
            self.popen.kill()
            self.popen.wait()
        self._reader.join(10)
        for pipe in (self.popen.stdout, self.popen.stderr):
            if not pipe.closed:
                pipe.close()

    @property
    def stderr(self) -> str:
        return "".join(self.lines)


def _split(tmp_path, sim_arguments=(), controller_arguments=(), *, kill_after=None):
    """Runs hardware-sim (at SPLIT_RATE) and controller (on the robot's clock)
    (wrench_grasp, the paper's sensor, seed 0, estimated feedback) on a bus of their own;
    kill_after: kill the
    controller when the robot's clock is about this far [s] (wall clock since the robot
    started, times SPLIT_RATE). Returns the robot's JSON record."""
    url, out = _free_bus(), tmp_path / "hardware.json"
    sim = _Command("hardware-sim", "wrench_grasp", "--sensor", "paper", "--seed", "0",
                   "--lcm-url", url, "--json", str(out), "--quiet", "--realtime-rate",
                   SPLIT_RATE, *sim_arguments, marker="first hand command arrived")
    controller = _Command("controller", "wrench_grasp", "--feedback", "estimated",
                          "--lcm-url", url, "--quiet", *controller_arguments)
    try:
        if kill_after is not None:
            assert sim.marked.wait(PROCESS_TIMEOUT), sim.stderr
            time.sleep(kill_after / float(SPLIT_RATE))
            controller.stop()
        assert sim.finish() == 0, sim.stderr
        if kill_after is None:
            assert controller.finish() == 0, controller.stderr
    finally:
        sim.stop()
        controller.stop()
    return json.loads(out.read_text())


NOMINAL_HZ = {"ALLEGRO_STATUS": 1 / ALLEGRO_PERIOD, "ALLEGRO_COMMAND": 100.0,
              "PANDA_STATUS": 1 / ARM_PERIOD, "PANDA_COMMAND": 1 / ARM_PERIOD,
              "GEODEX_TACTILE": 100.0, "GEODEX_OBJECT_POSE": 120.0,
              "GEODEX_CONTROLLER_STATUS": 100.0}
# The fast channels lose messages on udpm: DrakeLcm keeps one queued message per
# subscription (Drake issue 15234), so at most one per channel is handled per step.
FAST = ("PANDA_STATUS", "PANDA_COMMAND")


# The largest change of a seed's true force error [N] that holding the hand's commands for
# the Allegro's 3 ms period alone made in one process (seeds 0-9, docs/results.md, "The
# hardware split"): the split's latencies move a seed's figure this much.
LATENCY_SPREAD = 0.35


@pytest.mark.slow  # about 80 s: the two processes, then the two references
@pytest.mark.alone  # the robot is paced on the wall clock
def test_two_processes_judge_as_the_one_process_run(tmp_path):
    """The split in two processes succeeds where the one-process station does (the same
    seed, whose sensor errors it draws alike), with a true force error as far from the
    station's as the hardware's latencies move it (LATENCY_SPREAD), and as the split in one
    process (the same diagrams, on one clock)."""
    from geodex_drake.experiments.hardware import HARDWARE_KEYS, RunSplitInOneProcess
    from geodex_drake.experiments.run import RunExperiment
    from geodex_drake.station.scenario import LoadScenario

    record = _split(tmp_path)
    scenario = LoadScenario(scenario_name="wrench_grasp", overrides={
        "sensor": "paper", "random_seed": 0, "feedback": "estimated"})
    station = RunExperiment(scenario, progress=False)
    one_process = RunSplitInOneProcess(scenario)
    assert record["feedback"] == "estimated" and record["judged"] is True
    assert record["success"] == station.success == one_process.success
    error = record["force_error_true_N"]
    assert abs(error - one_process.metrics["force_error_true_N"]) <= LATENCY_SPREAD
    assert abs(error - station.metrics["force_error_true_N"]) <= LATENCY_SPREAD
    hardware = record["hardware"]
    assert set(HARDWARE_KEYS) <= set(hardware)
    assert hardware["realtime_rate"] == pytest.approx(float(SPLIT_RATE), rel=0.05)
    assert set(hardware["rates_hz"]) == set(CHANNELS.values())
    for channel, rate in hardware["rates_hz"].items():  # on the wall clock
        expected = NOMINAL_HZ[channel] * hardware["realtime_rate"]
        if channel in FAST:
            assert 0.2 * expected < rate < 1.05 * expected, channel
        else:
            assert rate == pytest.approx(expected, rel=0.1), channel
    delay = hardware["tactile_to_command_ms"]
    assert delay["count"] >= 400 and 0 < delay["median"] <= delay["p99"] < 100
    driver = hardware["hand_driver"]
    assert driver["refused"] == 0 and driver["accepted"] >= 700  # 100 Hz for 8 s
    assert driver["expired_at_end"] is False  # the controller outlasts the robot


def test_the_robot_without_a_controller_fails_clearly():
    url = _free_bus()
    sim = _Command("hardware-sim", "wrench_grasp", "--lcm-url", url, "--wait", "2", "--quiet")
    assert sim.finish() == 1
    assert f"no hand command on ALLEGRO_COMMAND at {url} within 2 s" in sim.stderr
    assert "Traceback" not in sim.stderr


@pytest.mark.alone  # the robot is paced on the wall clock, the kill timed on it
@pytest.mark.parametrize("hand_timeout", ["0.1", "none"])
def test_killing_the_controller_mid_hold(tmp_path, hand_timeout):
    """The controller dies 3 s into the grasp (before the lift): the hand's driver drops
    the feed-forward torque hand_timeout after the last command and holds the grasp's
    positions; with no timeout (the negative control) the torque stays."""
    record = _split(tmp_path, ["--duration", "5", "--hand-timeout", hand_timeout],
                    kill_after=3.0)
    driver = record["hardware"]["hand_driver"]
    assert 2.0 <= driver["last_command_s"] <= 4.0
    if hand_timeout == "none":
        assert driver["expired_at_end"] is False and driver["torque_off_after_s"] is None
        assert driver["final_torque_Nm"] > 0.01  # the planned forces still fed forward
    else:
        assert driver["expired_at_end"] is True and driver["final_torque_Nm"] == 0.0
        assert 0.1 - LOG_PERIOD <= driver["torque_off_after_s"] \
            <= 0.1 + 2 * LOG_PERIOD + ALLEGRO_PERIOD
    assert record["object_displacement_m"] < 0.003  # the grasp holds the wrench still
