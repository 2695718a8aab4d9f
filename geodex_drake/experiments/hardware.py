"""Running the robot and the controller apart, over LCM: the simulated robot
(RunHardwareSim, `geodex-drake hardware-sim`) and the controller (RunController,
`geodex-drake controller`) as two processes, or both in one (RunSplitInOneProcess, for
tests), judged as RunExperiment judges the one-process station.

    # shell 1                                  # shell 2
    geodex-drake hardware-sim wrench_grasp     geodex-drake controller wrench_grasp

The clocks. The simulated robot starts at t = 0 and waits there (wall clock), publishing
its status (hand, arm, tactile readings, object pose) every WAIT_PUBLISH_PERIOD, until the
controller's first hand command arrives; only then does its simulated time run, paced to
the wall clock at its realtime_rate. The controller waits for the robot's first hand
status, tactile reading and object pose (and arm status) before it starts its own clock at
0, paced at its realtime_rate (give both sides the same), and sends that first command. So
both clocks start together, the robot's later by one message's latency and the robot's
reaction to it, and the controller's trajectories (the arm's motion, a pivot's reference)
line up with the scenario's windows (metrics.convergence_time, hold_start, lift_end) on
the robot's clock, which the run is judged on, as in RunExperiment. The clocks stay
together only while both processes keep up with their rate (on a slow machine, a rate
below 1 for both): RunHardwareSim measures its own real-time rate and says so on stderr
when it falls behind. The waiting robot's status (stamped t = 0) is fresh for the
controller's stale-input check (StaleInputs) at its start, and the running robot's follows
within a status period.

The bus's figures (result.metrics["hardware"], HARDWARE_KEYS): the rate of every channel,
from the arrival times of the messages (the robot's own come back to it, on udpm and memq
alike), and the delay from a tactile reading to the hand command it causes: the
controller's status echoes the utime of the tactile message its update used, and the delay
is the time that status arrived less the time that tactile message arrived. An arrival is
a message handled, and on udpm DrakeLcm keeps one waiting message per subscription (the
oldest; Drake issue 15234), so that a channel published faster than a process handles its
messages (once per simulator step) loses the others: the rates are those the systems
receive, and the 1 kHz arm channels (PANDA_STATUS, PANDA_COMMAND) come out below their
publishers' rate on a busy machine.
"""

from __future__ import annotations

import dataclasses as dc
import math
import sys
import time

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem
from pydrake.systems.primitives import LogVectorOutput

from drake import lcmt_allegro_status, lcmt_scope

from geodex_drake.experiments.metrics import grasp_metrics
from geodex_drake.experiments.result import ExperimentResult
from geodex_drake.experiments.run import LOG_PERIOD, AddPlantContactMonitor, result_from_logs
from geodex_drake.station.hardware import (CHANNELS, DEFAULT_LCM_URL, AddHardwareSim,
                                           AddLcmController, check_local_lcm_url)
from geodex_drake.station.motion import PlanStationMotion
from geodex_drake.station.scenario import Scenario
from geodex_drake.systems.common import FEEDBACK

WAIT_PUBLISH_PERIOD = 0.05  # [s] (wall clock) the waiting robot's status period
SLOW_FRACTION = 0.95        # a real-time rate below this fraction of the target is reported
# The channels each side publishes, by CHANNELS key (the others it subscribes to).
ROBOT_CHANNELS = ("hand_status", "arm_status", "tactile", "object_pose")
CONTROLLER_CHANNELS = ("hand_command", "arm_command", "controller_status")
HARDWARE_KEYS = ("realtime_rate", "rates_hz", "tactile_to_command_ms", "hand_driver",
                 "controller_feedback")
# The last entry of the controller's status (GEODEX_CONTROLLER_STATUS,
# controller_status_sizes' "tactile_utime"): the utime of the tactile message its update
# read [s].
_ECHO = -1


class NoAnswerError(RuntimeError):
    """The other side of the bus did not answer in time (RunHardwareSim, RunController)."""


class ChannelMonitor:
    """The arrival times of the messages on LCM channels, for the rates and the delay
    from a tactile reading to the command it causes.

    lcm: the DrakeLcm whose messages are watched (subscribed here; the handlers run
    wherever that LCM's subscriptions are handled: the simulator's LcmInterfaceSystem,
    or a wait's HandleSubscriptions). channels: {CHANNELS key: channel name}. clock: the
    time of an arrival [s] (default the wall clock, time.perf_counter; the one-process
    split gives the simulated time). Nothing is recorded before start()."""

    def __init__(self, lcm, channels: dict, *, clock=time.perf_counter):
        self._clock = clock
        self._channels = dict(channels)
        self._clear()
        self._recording = False
        for key, channel in self._channels.items():
            lcm.Subscribe(channel, lambda data, key=key: self._arrived(key, data))

    def start(self) -> None:
        """Forgets what arrived so far and records from now on."""
        self._clear()
        self._recording = True

    def _clear(self) -> None:
        self._arrivals = {key: [] for key in self._channels}
        self._tactile = {}   # utime [us] -> arrival [s]
        self._delays = {}    # echoed tactile utime [us] -> delay [s]

    def _arrived(self, key, data) -> None:
        # An LCM handler must not raise: a message that does not decode is only counted.
        if not self._recording:
            return
        now = self._clock()
        self._arrivals[key].append(now)
        if key not in ("tactile", "controller_status"):
            return
        try:
            message = lcmt_scope.decode(data)
        except ValueError:
            return
        if key == "tactile":
            self._tactile.setdefault(int(message.utime), now)
        elif message.size > 0 and math.isfinite(message.value[_ECHO]):
            echo = round(1e6 * message.value[_ECHO])
            if echo in self._tactile and echo not in self._delays:
                self._delays[echo] = now - self._tactile[echo]

    def count(self, key: str) -> int:
        """How many messages arrived on the channel of `key` since start()."""
        return len(self._arrivals[key])

    def rates_hz(self) -> dict:
        """{channel name: (count - 1) / (last - first arrival) [Hz]}, None for a channel
        with fewer than two messages."""
        rates = {}
        for key, times in self._arrivals.items():
            span = times[-1] - times[0] if len(times) >= 2 else 0.0
            rates[self._channels[key]] = (len(times) - 1) / span if span > 0 else None
        return rates

    def tactile_to_command_ms(self) -> dict:
        """The delays from a tactile message's arrival to that of the first controller
        status that echoes its utime: median and p99 [ms] (None without one), count."""
        delays = 1000.0 * np.array(list(self._delays.values()))
        if not len(delays):
            return {"median": None, "p99": None, "count": 0}
        return {"median": float(np.median(delays)), "p99": float(np.percentile(delays, 99)),
                "count": len(delays)}


@dc.dataclass
class _LoggedSim:
    """The robot's side of a diagram with its loggers: AddHardwareSim's parts, the VectorLogs
    result_from_logs reads (by LOGGED_PORTS key, and non_fingertip_contact), and the hand
    driver's torque and status and the controller's feedback code."""

    hardware: object
    logs: dict
    driver_torque: object
    driver_status: object


def _AddLoggedHardwareSim(builder, scenario, lcm, *, motion=None, hand_timeout=0.1,
                          torque_caps="allegro"):
    hardware = AddHardwareSim(builder, scenario, lcm, motion=motion, hand_timeout=hand_timeout,
                              torque_caps=torque_caps)
    logs = {name: LogVectorOutput(port, builder, LOG_PERIOD)
            for name, port in hardware.logged.items()}
    monitor = AddPlantContactMonitor(builder, hardware.plant, hardware.contact_results,
                                     scenario)
    logs["non_fingertip_contact"] = LogVectorOutput(
        monitor.get_max_contact_force_output_port(), builder, LOG_PERIOD)
    driver = hardware.hand_driver
    return _LoggedSim(
        hardware=hardware, logs=logs,
        driver_torque=LogVectorOutput(driver.GetOutputPort("torque"), builder, LOG_PERIOD),
        driver_status=LogVectorOutput(driver.GetOutputPort("status"), builder, LOG_PERIOD))


def hand_driver_figures(times, torque, status) -> dict:
    """What the hand's driver did, from its logs at `times` (K,) [s]: torque (n, K) its
    torque output [N*m] and status (3, K) [accepted count, refused count, expired flag].

    accepted, refused: the counts at the end; expired_at_end: the flag at the end;
    last_command_s: the first sample at which the accepted count reached its final value
    (the last accepted command, to the log's period; None if none was accepted);
    torque_off_after_s: how long after last_command_s the torque output was 0 at every
    later sample (None if it was not 0 at the end); final_torque_Nm: the largest |torque|
    at the end."""
    torque, status = np.atleast_2d(torque), np.atleast_2d(status)
    accepted = status[0]
    final = float(np.max(np.abs(torque[:, -1]))) if torque.size else 0.0
    last = None
    if len(times) and accepted[-1] > 0:
        last = float(times[np.flatnonzero(accepted == accepted[-1])[0]])
    off = None
    if last is not None and final == 0.0:
        moving = np.flatnonzero(np.max(np.abs(torque), axis=0) > 0)
        zero_from = times[moving[-1] + 1] if len(moving) else times[0]
        off = max(0.0, float(zero_from) - last)
    return {"accepted": int(accepted[-1]) if len(times) else 0,
            "refused": int(status[1, -1]) if len(times) else 0,
            "expired_at_end": bool(status[2, -1] > 0.5) if len(times) else True,
            "last_command_s": last, "torque_off_after_s": off, "final_torque_Nm": final}


def feedback_of_code(code) -> str:
    """The feedback a controller reports by its code (FEEDBACK's index: 0 estimated, 1
    raw, 2 none); "unknown" for any other (-1: nothing received)."""
    code = float(code)
    index = round(code) if math.isfinite(code) else -1
    return FEEDBACK[index] if 0 <= index < len(FEEDBACK) and index == code else "unknown"


def _judge(scenario, sim: _LoggedSim, context, wall, monitor: ChannelMonitor,
           realtime_rate) -> ExperimentResult:
    """The run's ExperimentResult, as RunExperiment's, with the controller's feedback and
    the bus's figures (metrics["hardware"])."""
    data = {name: log.FindLog(context) for name, log in sim.logs.items()}
    result = result_from_logs(scenario, sim.hardware.plant, data, wall)
    hardware = sim.hardware
    received = _value(hardware.controller_status_received, context)[0] > 0.5
    code = _value(hardware.controller_feedback, context)[0] if received else -1.0
    result = dc.replace(result, feedback=feedback_of_code(code))
    result.metrics = grasp_metrics(result, scenario)
    torque, status = sim.driver_torque.FindLog(context), sim.driver_status.FindLog(context)
    result.metrics["hardware"] = {
        "realtime_rate": realtime_rate, "rates_hz": monitor.rates_hz(),
        "tactile_to_command_ms": monitor.tactile_to_command_ms(),
        "hand_driver": hand_driver_figures(torque.sample_times(), torque.data(),
                                           status.data()),
        "controller_feedback": result.feedback}
    return result


def RunHardwareSim(scenario: Scenario, *, lcm_url: str = DEFAULT_LCM_URL,
                   wait_timeout: float = 120.0, realtime_rate: float = 1.0,
                   progress: bool = True, hand_timeout: float | None = 0.1,
                   allow_remote: bool = False, torque_caps: str = "allegro") -> ExperimentResult:
    """Simulates the robot of `scenario` (AddHardwareSim: the plant, the tactile sensor, the
    hand's driver, the motion capture) on the LCM bus `lcm_url` for the scenario's duration,
    for a controller in another process (RunController), and judges the run as
    RunExperiment does. The robot waits at t = 0 for the controller's first hand command
    (the module's docstring: the clocks), at most wait_timeout [s] of wall clock, then runs
    paced at realtime_rate (the simulated seconds per wall-clock second).

    hand_timeout: the hand driver's command expiry [s] (None: never expires, the negative
    control of the tests). allow_remote: accept a URL whose messages may leave the machine
    (check_local_lcm_url). Prints the channels it publishes and subscribes to on stderr,
    one line each, and, with `progress`, the simulated time as it goes.

    The result's feedback is the one the controller reports ("unknown" if it never did);
    result.metrics["hardware"]: realtime_rate (achieved), rates_hz ({channel: Hz}, wall
    clock), tactile_to_command_ms ({median, p99, count}, wall clock), hand_driver
    (hand_driver_figures), controller_feedback. Raises NoAnswerError (a RuntimeError)
    naming the channel and the URL if no hand command arrives within wait_timeout;
    ValueError for bad arguments."""
    url = check_local_lcm_url(lcm_url, allow_remote=allow_remote)
    wait_timeout = _positive("wait_timeout", wait_timeout)
    realtime_rate = _positive("realtime_rate", realtime_rate)
    scenario.check()
    lcm = DrakeLcm(url)
    builder = DiagramBuilder()
    builder.AddSystem(LcmInterfaceSystem(lcm))
    sim = _AddLoggedHardwareSim(builder, scenario, lcm, hand_timeout=hand_timeout,
                                torque_caps=torque_caps)
    monitor = ChannelMonitor(lcm, CHANNELS)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(scenario.random_seed))
    simulator.Initialize()
    _print_channels("hardware-sim", url, sim.hardware.arm_command_subscriber is not None,
                    ROBOT_CHANNELS)
    publishers = robot_publishers(diagram)
    channel = CHANNELS["hand_command"]
    _wait(lcm, lambda: _count(sim.hardware.hand_command_subscriber) > 0, wait_timeout,
          publish=lambda: [p.ForcedPublish(p.GetMyContextFromRoot(context))
                           for p in publishers],
          failure=f"no hand command on {channel} at {url} within {wait_timeout:g} s: is the "
                  f"controller running (geodex-drake controller {scenario.name} --lcm-url "
                  f"'{url}')?")
    sys.stderr.write(f"hardware-sim: the controller's first hand command arrived on "
                     f"{channel}: running\n")
    sys.stderr.flush()
    monitor.start()
    wall, achieved = _run_paced(simulator, scenario.duration, realtime_rate, progress,
                                f"[{scenario.name} hardware-sim seed {scenario.random_seed}]")
    return _judge(scenario, sim, context, wall, monitor, achieved)


def RunController(scenario: Scenario, *, lcm_url: str = DEFAULT_LCM_URL,
                  wait_timeout: float = 120.0, duration: float | None = None,
                  realtime_rate: float | None = None, progress: bool = True,
                  allow_remote: bool = False, torque_caps: str = "allegro") -> dict:
    """Runs the controller of `scenario` (AddLcmController, with scenario.feedback) against
    a robot on the LCM bus `lcm_url` (RunHardwareSim's, or a robot's). Waits, at most
    wait_timeout [s] of wall clock, for the robot's first hand status, tactile reading and
    object pose (and arm status, with an arm), then starts its clock at 0 and runs for
    `duration` [s] (default scenario.duration + 1 s, to outlast the robot, whose clock
    starts a message later). Its clock follows the robot's (realtime_rate None, the
    default): it advances to the time stamped on the robot's newest hand status (less that
    of the first one), as Drake's LcmDrivenLoop does, so that the two clocks keep together
    whatever either machine's speed; while no hand status comes for longer than the stale
    inputs' limit (0.1 s), it runs on the wall clock, so that the silence is seen as stale
    inputs (it holds). With realtime_rate R it is paced at R instead (the robot must then
    keep R too: give the robot's).
    Prints the channels it publishes and subscribes to on stderr, one line each, and, with
    `progress`, its time as it goes.

    Returns a summary: feedback, duration_s, realtime_rate (achieved), hand_commands and
    arm_commands (the messages it sent, counted as they came back on the bus, which loses
    some of the arm commands: the module's docstring; arm None without an arm), held_s
    (how long it held, commanding no force, because an input was stale [s], to LOG_PERIOD:
    the time after the robot stopped included), torque_clipped_s (how long a hand joint's
    feed-forward was clipped to its cap [s], to LOG_PERIOD), stale_s ({input: how long it
    was stale [s]}), rates_hz ({channel: Hz} of every channel, as
    ChannelMonitor.rates_hz). Raises NoAnswerError (a
    RuntimeError) naming the missing channels and the URL if the robot does not answer
    within wait_timeout; ValueError for bad arguments."""
    url = check_local_lcm_url(lcm_url, allow_remote=allow_remote)
    wait_timeout = _positive("wait_timeout", wait_timeout)
    if realtime_rate is not None:
        realtime_rate = _positive("realtime_rate", realtime_rate)
    duration = scenario.duration + 1.0 if duration is None else _positive("duration", duration)
    scenario.check()
    lcm = DrakeLcm(url)
    builder = DiagramBuilder()
    builder.AddSystem(LcmInterfaceSystem(lcm))
    controller = AddLcmController(builder, scenario, lcm, torque_caps=torque_caps)
    hold = LogVectorOutput(controller.hold, builder, LOG_PERIOD)
    stale = LogVectorOutput(controller.stale, builder, LOG_PERIOD)
    clipped = LogVectorOutput(controller.torque_clipped, builder, LOG_PERIOD)
    monitor = ChannelMonitor(lcm, CHANNELS)
    clock = RobotClock(lcm)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(scenario.random_seed))
    subscribers = controller.status_subscribers
    _print_channels("controller", url, "arm_status" in subscribers, CONTROLLER_CHANNELS)

    def missing():
        return [CHANNELS[key] for key, subscriber in subscribers.items()
                if _count(subscriber) == 0]

    _wait(lcm, lambda: not missing(), wait_timeout, publish=None,
          failure=lambda: f"nothing on {', '.join(missing())} at {url} within "
                          f"{wait_timeout:g} s: is the robot running (geodex-drake "
                          f"hardware-sim {scenario.name} --lcm-url '{url}')?")
    simulator.Initialize()
    sys.stderr.write("controller: the robot answered on every channel: running\n")
    sys.stderr.flush()
    monitor.start()
    label = f"[{scenario.name} controller {scenario.feedback}]"
    if realtime_rate is None:
        achieved = _run_on_robot_clock(simulator, lcm, clock, duration, progress, label)
    else:
        _, achieved = _run_paced(simulator, duration, realtime_rate, progress, label)
    held = hold.FindLog(context).data()
    stale_flags = stale.FindLog(context).data()
    has_arm = "arm_status" in subscribers
    return {"feedback": scenario.feedback, "duration_s": duration, "realtime_rate": achieved,
            "hand_commands": monitor.count("hand_command"),
            "arm_commands": monitor.count("arm_command") if has_arm else None,
            "held_s": LOG_PERIOD * int(np.sum(held[0] > 0.5)),
            "torque_clipped_s": LOG_PERIOD * int(np.sum(
                clipped.FindLog(context).data().max(axis=0) > 0.5)),
            "stale_s": {name: LOG_PERIOD * int(np.sum(flags > 0.5))
                        for name, flags in zip(controller.stale_names, stale_flags)},
            "rates_hz": monitor.rates_hz()}


def RunSplitInOneProcess(scenario: Scenario, *, lcm_url: str = "memq://",
                         hand_timeout: float | None = 0.1,
                         torque_caps: str = "allegro") -> ExperimentResult:
    """The split run in one process, for tests: AddHardwareSim and AddLcmController in one
    Diagram on one LCM (`lcm_url`, memq:// by default: nothing leaves the process), one
    Simulator, not paced (the clocks are one), judged as RunHardwareSim judges. As in two
    processes, the robot's status at t = 0 is on the bus before the controller starts: the
    robot's publishers publish (its systems answer before their initialization as after
    it) before the diagram is initialized, since the controller latches the hand's
    measured positions at its initialization.
    The bus's rates and delays are on the simulated clock here (metrics["hardware"];
    realtime_rate is the achieved rate, unpaced)."""
    url = check_local_lcm_url(lcm_url)
    scenario.check()
    motion = PlanStationMotion(scenario, checked=True)
    lcm = DrakeLcm(url)
    builder = DiagramBuilder()
    builder.AddSystem(LcmInterfaceSystem(lcm))
    sim = _AddLoggedHardwareSim(builder, scenario, lcm, motion=motion,
                                hand_timeout=hand_timeout, torque_caps=torque_caps)
    AddLcmController(builder, scenario, lcm, motion=motion, torque_caps=torque_caps)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    monitor = ChannelMonitor(lcm, CHANNELS, clock=context.get_time)
    diagram.SetRandomContext(context, RandomGenerator(scenario.random_seed))
    for publisher in robot_publishers(diagram):  # the robot at t = 0, before initializing
        publisher.ForcedPublish(publisher.GetMyContextFromRoot(context))
    lcm.HandleSubscriptions(0)
    simulator.Initialize()
    monitor.start()
    start = time.perf_counter()
    simulator.AdvanceTo(scenario.duration)
    wall = time.perf_counter() - start
    return _judge(scenario, sim, context, wall, monitor, simulator.get_actual_realtime_rate())


def _value(port, root_context) -> np.ndarray:
    """The value of the vector output `port` in the diagram context `root_context`."""
    return np.asarray(port.Eval(port.get_system().GetMyContextFromRoot(root_context)))


def _positive(name, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _count(subscriber) -> int:
    """The subscriber's received message count (LcmSubscriberSystem's internal count;
    WaitForMessage with a short timeout answers it without blocking)."""
    return subscriber.WaitForMessage(0, timeout=1e-6)


def robot_publishers(system) -> list:
    """The LcmPublisherSystems of the robot's channels (ROBOT_CHANNELS) in `system`, a
    Diagram (its sub-diagrams included): AddHardwareSim names each "<CHANNELS key>_publisher"
    (pydrake gives no publisher's channel)."""
    names = {f"{key}_publisher" for key in ROBOT_CHANNELS}
    found = []
    for child in system.GetSystems():
        if isinstance(child, LcmPublisherSystem):
            found += [child] if child.get_name() in names else []
        elif hasattr(child, "GetSystems"):
            found += robot_publishers(child)
    return found


def _wait(lcm, done, timeout, *, publish, failure) -> None:
    """Handles `lcm`'s messages (wall clock) until done() or `timeout` [s]; publish(), if
    given, every WAIT_PUBLISH_PERIOD meanwhile. failure: the NoAnswerError's message (or a
    callable giving it) on timeout."""
    deadline = time.perf_counter() + timeout
    while not done():
        now = time.perf_counter()
        if now >= deadline:
            raise NoAnswerError(failure() if callable(failure) else failure)
        if publish is not None:
            publish()
        until = min(deadline, now + WAIT_PUBLISH_PERIOD)
        while not done() and time.perf_counter() < until:
            lcm.HandleSubscriptions(max(1, int(1000 * (until - time.perf_counter()))))


class RobotClock:
    """The robot's clock as its hand status messages (ALLEGRO_STATUS) stamp it: the newest
    utime received, less the first one after start() [s], and the wall time of its arrival.
    Fed wherever `lcm`'s subscriptions are handled."""

    def __init__(self, lcm):
        self._first = self._newest = None
        self._arrived = time.perf_counter()
        lcm.Subscribe(CHANNELS["hand_status"], self._handle)

    def _handle(self, data) -> None:
        try:
            utime = lcmt_allegro_status.decode(data).utime
        except ValueError:
            return  # an undecodable message stamps nothing
        if self._first is None:
            self._first = utime
        if self._newest is None or utime >= self._newest:  # (a waiting robot repeats 0)
            self._newest, self._arrived = utime, time.perf_counter()

    def now(self) -> tuple[float, float]:
        """(the robot's time since its first status [s], wall seconds since it was stamped)."""
        if self._newest is None:
            return 0.0, time.perf_counter() - self._arrived
        return 1e-6 * (self._newest - self._first), time.perf_counter() - self._arrived


def _run_on_robot_clock(simulator, lcm, clock: RobotClock, duration, progress, label,
                        silence: float = 0.1) -> float:
    """Advances `simulator` to `duration` [s] following the robot's clock (RunController);
    after `silence` [s] of wall clock without a newer status, on the wall clock. Returns
    the achieved real-time rate."""
    start = time.perf_counter()
    t, reported = simulator.get_context().get_time(), 0
    while t < duration:
        lcm.HandleSubscriptions(1)
        robot, since = clock.now()
        target = robot if since < silence else robot + since
        if target > t:
            t = min(duration, target)
            simulator.AdvanceTo(t)
        if progress and int(10 * t / duration) > reported:
            reported = int(10 * t / duration)
            sys.stderr.write(f"{label} t = {t:5.2f} / {duration:.2f} s (on the robot's clock)\n")
            sys.stderr.flush()
    return t / max(time.perf_counter() - start, 1e-9)


def _run_paced(simulator, duration, rate, progress, label) -> tuple[float, float]:
    """Advances `simulator` from its time to `duration` [s] paced at `rate` (the pacing
    starts now: ResetStatistics), printing the time every tenth of the run with
    `progress`; returns the wall time [s] and the achieved real-time rate, and says on
    stderr when that is below SLOW_FRACTION of `rate`."""
    simulator.set_target_realtime_rate(rate)
    simulator.ResetStatistics()
    start = time.perf_counter()
    t0 = simulator.get_context().get_time()
    steps = 10
    for k in range(1, steps + 1):
        t = t0 + (duration - t0) * k / steps
        simulator.AdvanceTo(t)
        if progress:
            sys.stderr.write(f"{label} t = {t:5.2f} / {duration:.2f} s "
                             f"({simulator.get_actual_realtime_rate():.2f}x real time)\n")
            sys.stderr.flush()
    wall = time.perf_counter() - start
    achieved = float(simulator.get_actual_realtime_rate())
    if achieved < SLOW_FRACTION * rate:
        sys.stderr.write(f"{label} this machine did not keep up: {achieved:.2f}x real time "
                         f"for a target of {rate:.2f}x (a controller on the robot's clock "
                         f"follows; one paced on the wall clock drifts apart)\n")
        sys.stderr.flush()
    return wall, achieved


def _print_channels(who, url, has_arm, published) -> None:
    """One line per channel on stderr: what `who` publishes and subscribes to, on `url`."""
    for key, channel in CHANNELS.items():
        if not has_arm and key.startswith("arm_"):
            continue
        verb = "publishes" if key in published else "subscribes to"
        sys.stderr.write(f"{who}: {verb} {channel} ({key}) on {url}\n")
    sys.stderr.flush()
