"""The Allegro hand's messages (drake.lcmt_allegro_status, drake.lcmt_allegro_command) and
the hand's driver.

The hardware numbers its 16 joints joint_0 .. joint_15: index 0-3, middle 4-7, ring 8-11,
thumb 12-15 (ALLEGRO_JOINTS); a Drake model orders them by its actuators, which may differ
(allegro_order maps one to the other). Every port here is in Drake's actuator order; only
the messages are in the hardware's. The senders stamp a message with the context time
(scope_messages.utime_of); the receivers refuse a corrupted message and keep the last
valid one, logging each refusal once on the "geodex_drake.hardware" logger.

The systems take and give the message objects as abstract values; the LCM subscriber and
publisher systems are the station's (station/hardware.py).
"""

import numpy as np
from drake import lcmt_allegro_command, lcmt_allegro_status
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from geodex_drake.geometry.checks import positive, real_array
from geodex_drake.systems.scope_messages import LOGGER, LastValidInput, utime_of

ALLEGRO_JOINTS = tuple(f"joint_{i}" for i in range(16))   # the hardware's order
# The largest joint torque the hardware takes, per joint in the hardware's order [N*m]:
# the ROS Allegro v4 driver's PWM limits expressed as torque.
ALLEGRO_TORQUE_CAPS = np.array([0.3125, 0.5625, 0.375, 0.2375] * 3
                               + [0.4375, 0.3375, 0.225, 0.225])
ALLEGRO_PERIOD = 0.003   # s, the hand's CAN loop (333 Hz)
# A torque this far above its cap still counts as at the cap (rounding) [N*m].
TORQUE_CAP_TOLERANCE = 1e-9


def allegro_order(joint_names) -> np.ndarray:
    """The hardware order as indices into `joint_names` (the hand's joints in Drake's
    actuator order): an int array `order` with hardware[i] = drake[order[i]], so
    `drake_values[order]` is in the hardware's order and `drake[order] = hardware` goes
    back. Every name of ALLEGRO_JOINTS must appear exactly once and no other; else a
    ValueError naming the joint."""
    try:
        names = [] if isinstance(joint_names, str) else list(joint_names)
    except TypeError:  # not iterable
        names = []
    for name in names:
        if name not in ALLEGRO_JOINTS:
            raise ValueError(f"joint_names: {name!r} is not an Allegro joint (one of "
                             f"joint_0 .. joint_15), in {joint_names!r}")
        if names.count(name) > 1:
            raise ValueError(f"joint_names: {name!r} appears {names.count(name)} times in "
                             f"{joint_names!r}")
    for name in ALLEGRO_JOINTS:
        if name not in names:
            raise ValueError(f"joint_names: the Allegro joint {name!r} is missing from "
                             f"{joint_names!r}")
    return np.array([names.index(name) for name in ALLEGRO_JOINTS], dtype=int)


def check_torque_caps(torque_caps, n: int) -> np.ndarray:
    """torque_caps as n positive finite numbers (the hardware's order) [N*m], else a
    ValueError naming the argument."""
    caps = real_array("torque_caps", torque_caps, low=0.0, open_low=True)
    if caps.shape != (n,):
        raise ValueError(f"torque_caps must be {n} positive numbers (one per joint, hardware "
                         f"order) [N*m], got shape {caps.shape}: {torque_caps!r}")
    return caps


def to_drake(order, hardware) -> np.ndarray:
    """Values in the hardware's order, put in Drake's actuator order."""
    drake = np.empty(len(order))
    drake[order] = hardware
    return drake


class AllegroStatusSender(LeafSystem):
    """The hand's status message, on the simulated robot's side.

    .. pydrake_system::
        name: AllegroStatusSender
        input_ports:
        - state
        - position_commanded
        - torque_commanded
        output_ports:
        - lcmt_allegro_status

    joint_names: the hand's joints in Drake's actuator order (n = 16; allegro_order).
    state: (2 n,) [q; v] [rad, rad/s]. position_commanded: (n,) the driver's held position
    [rad]. torque_commanded: (n,) the joint torque the hand applies (PD + feed-forward)
    [N*m]. lcmt_allegro_status: the same in the hardware's order (position_measured,
    velocity_estimated, position_commanded, torque_commanded), utime = the context time
    [us].
    """

    def __init__(self, joint_names):
        super().__init__()
        self._order = allegro_order(joint_names)
        n = len(self._order)
        self._state = self.DeclareVectorInputPort("state", 2 * n)
        self._position = self.DeclareVectorInputPort("position_commanded", n)
        self._torque = self.DeclareVectorInputPort("torque_commanded", n)
        self._output = self.DeclareAbstractOutputPort(
            "lcmt_allegro_status", lambda: AbstractValue.Make(lcmt_allegro_status()),
            self._calc)

    def get_state_input_port(self): return self._state
    def get_position_commanded_input_port(self): return self._position
    def get_torque_commanded_input_port(self): return self._torque
    def get_message_output_port(self): return self._output

    def _calc(self, context, output):
        n, order = len(self._order), self._order
        state = np.asarray(self._state.Eval(context), dtype=float)
        message = lcmt_allegro_status()
        message.utime = utime_of(context.get_time())
        message.num_joints = n
        message.joint_position_measured = state[:n][order].tolist()
        message.joint_velocity_estimated = state[n:][order].tolist()
        message.joint_position_commanded = np.asarray(
            self._position.Eval(context), dtype=float)[order].tolist()
        message.joint_torque_commanded = np.asarray(
            self._torque.Eval(context), dtype=float)[order].tolist()
        output.set_value(message)


class AllegroStatusReceiver(LastValidInput, LeafSystem):
    """The hand's status message, on the controller's side.

    .. pydrake_system::
        name: AllegroStatusReceiver
        input_ports:
        - lcmt_allegro_status
        output_ports:
        - state
        - position_commanded
        - torque_commanded
        - received
        - utime

    joint_names: the hand's joints in Drake's actuator order (n = 16; allegro_order).
    The outputs, in that order, from the last valid message: state (2 n,) [q; v]
    [rad, rad/s]; position_commanded (n,) [rad]; torque_commanded (n,) [N*m]; received
    (1,) 1.0 once a valid message has come; utime (1,) its utime in seconds [s] (how old
    the state is). Before any valid message: zeros, received 0.

    A message with num_joints 0 and utime 0 (the subscriber's default: nothing yet) is
    ignored. One with num_joints != n, an array of another length, or a NaN or infinity
    is refused: one warning on the "geodex_drake.hardware" logger per distinct utime,
    and the outputs keep the last valid message.
    """

    def __init__(self, joint_names):
        super().__init__()
        self._order = allegro_order(joint_names)
        n = len(self._order)
        self._input = self.DeclareAbstractInputPort(
            "lcmt_allegro_status", AbstractValue.Make(lcmt_allegro_status()))
        self._declare_last_valid(self._input, key_size=1, value_size=4 * n + 1)
        for name, part in (("state", slice(0, 2 * n)),
                           ("position_commanded", slice(2 * n, 3 * n)),
                           ("torque_commanded", slice(3 * n, 4 * n)),
                           ("utime", slice(4 * n, 4 * n + 1))):
            self.DeclareVectorOutputPort(
                name, part.stop - part.start, lambda context, output, part=part:
                output.SetFromVector(self.current(context)[0][part]),
                prerequisites_of_calc={self.all_sources_ticket()})
        self.DeclareVectorOutputPort(
            "received", 1, lambda context, output: output.SetFromVector(
                [float(self.current(context)[1])]),
            prerequisites_of_calc={self.all_sources_ticket()})

    def get_message_input_port(self): return self._input
    def get_state_output_port(self): return self.GetOutputPort("state")
    def get_position_commanded_output_port(self): return self.GetOutputPort("position_commanded")
    def get_torque_commanded_output_port(self): return self.GetOutputPort("torque_commanded")
    def get_received_output_port(self): return self.GetOutputPort("received")
    def get_utime_output_port(self): return self.GetOutputPort("utime")

    def _key(self, message):
        return [message.utime]

    def _examine(self, message):
        n, order = len(self._order), self._order
        if message.num_joints == 0 and message.utime == 0:
            return None
        what = f"an lcmt_allegro_status message (utime {message.utime})"
        arrays = {name: list(getattr(message, name)) for name in (
            "joint_position_measured", "joint_velocity_estimated",
            "joint_position_commanded", "joint_torque_commanded")}
        if message.num_joints != n:
            return f"{what} with num_joints={message.num_joints} (expected {n})"
        for name, values in arrays.items():
            if len(values) != n:
                return f"{what} whose {name} has {len(values)} values (expected {n})"
            if not np.all(np.isfinite(values)):
                return f"{what} with a NaN or infinity in {name}: {np.asarray(values).tolist()}"
        return np.concatenate([to_drake(order, values) for values in arrays.values()]
                              + [[message.utime / 1e6]])


class AllegroCommandSender(LeafSystem):
    """The hand's command message, on the controller's side.

    .. pydrake_system::
        name: AllegroCommandSender
        input_ports:
        - position
        - torque
        output_ports:
        - lcmt_allegro_command
        - torque_clipped

    joint_names: the hand's joints in Drake's actuator order (n = 16; allegro_order).
    torque_caps: (n,) the largest |torque| per joint, in the hardware's order [N*m]
    (default ALLEGRO_TORQUE_CAPS). position: (n,) the commanded joint positions [rad].
    torque: (n,) the feed-forward joint torques [N*m]. lcmt_allegro_command: both in the
    hardware's order (num_joints = num_torques = n), each torque clipped to +-its cap
    (the driver refuses a whole message with a torque beyond it), utime = the context
    time [us]. torque_clipped: (n,) 1.0 where the torque was clipped, in Drake's order.
    """

    def __init__(self, joint_names, torque_caps=ALLEGRO_TORQUE_CAPS):
        super().__init__()
        self._order = allegro_order(joint_names)
        n = len(self._order)
        self._caps = check_torque_caps(torque_caps, n)
        self._position = self.DeclareVectorInputPort("position", n)
        self._torque = self.DeclareVectorInputPort("torque", n)
        self._message = self.DeclareAbstractOutputPort(
            "lcmt_allegro_command", lambda: AbstractValue.Make(lcmt_allegro_command()),
            self._calc_message)
        self._clipped = self.DeclareVectorOutputPort(
            "torque_clipped", n, lambda context, output: output.SetFromVector(
                to_drake(self._order, self._clip(context)[1].astype(float))))

    def get_position_input_port(self): return self._position
    def get_torque_input_port(self): return self._torque
    def get_message_output_port(self): return self._message
    def get_torque_clipped_output_port(self): return self._clipped

    def _clip(self, context) -> tuple[np.ndarray, np.ndarray]:
        """(the torques in the hardware's order, clipped to their caps; where clipped)."""
        torque = np.asarray(self._torque.Eval(context), dtype=float)[self._order]
        clipped = np.abs(torque) > self._caps
        return np.clip(torque, -self._caps, self._caps), clipped

    def _calc_message(self, context, output):
        n = len(self._order)
        message = lcmt_allegro_command()
        message.utime = utime_of(context.get_time())
        message.num_joints = message.num_torques = n
        message.joint_position = np.asarray(
            self._position.Eval(context), dtype=float)[self._order].tolist()
        message.joint_torque = self._clip(context)[0].tolist()
        output.set_value(message)


class AllegroCommandReceiver(LeafSystem):
    """The hand's driver, on the simulated robot's side: it turns command messages into
    the hand's position and feed-forward torque, refuses bad ones and stops feeding torque
    forward when the commands stop.

    .. pydrake_system::
        name: AllegroCommandReceiver
        input_ports:
        - lcmt_allegro_command
        - position_measured
        output_ports:
        - position
        - torque
        - desired_state
        - status

    joint_names: the hand's joints in Drake's actuator order (n = 16; allegro_order).
    lcmt_allegro_command: the controller's message (hardware order). position_measured:
    (n,) the hand's joint positions [rad]. position: (n,) the held position command [rad].
    torque: (n,) the feed-forward torque [N*m], 0 while expired. desired_state: (2 n,)
    [position; 0], for the hand's PD (desired velocity 0) [rad, rad/s]. status: (3,)
    [accepted message count, refused message count, expired (1.0 / 0.0)].

    Every `period` [s] (the CAN loop, default ALLEGRO_PERIOD), a message whose utime
    differs from the last one examined is checked: num_joints == n, num_torques 0 (no
    feed-forward: zero torques) or n, arrays of those lengths, all finite, and
    |torque| <= torque_caps (hardware order, [N*m]) + TORQUE_CAP_TOLERANCE. Accepted: the
    position and torque are held from then on. Refused: one warning on the
    "geodex_drake.hardware" logger, the previous command kept, the refused count + 1.
    A message with num_joints 0 and utime 0 is the subscriber's default (nothing yet).
    Expired, when no command has been accepted yet or the last was accepted more than
    `timeout` [s] ago: torque 0 (the feed-forward dropped), the position held at the last
    accepted command or, before any, at position_measured as latched by the
    initialization event (the hand stays where it is). timeout None: never expires once a
    command is accepted. The outputs read the discrete state; before the initialization
    event has run they give what it and one update would give from the inputs now.
    """

    def __init__(self, joint_names, *, timeout: float | None = 0.1,
                 period: float = ALLEGRO_PERIOD, torque_caps=ALLEGRO_TORQUE_CAPS):
        super().__init__()
        self._order = allegro_order(joint_names)
        n = len(self._order)
        if timeout is not None:
            try:
                positive("timeout", timeout)
            except ValueError:
                raise ValueError(f"timeout must be a finite number > 0 [s], or None (never "
                                 f"expires), got {timeout!r}") from None
        self._timeout = None if timeout is None else float(timeout)
        self._period = positive("period", period)
        self._caps = check_torque_caps(torque_caps, n)
        self._command = self.DeclareAbstractInputPort(
            "lcmt_allegro_command", AbstractValue.Make(lcmt_allegro_command()))
        self._measured = self.DeclareVectorInputPort("position_measured", n)
        # The state: [position (n); torque (n); accept time; accepted; refused; expired;
        # last utime examined; examined any; latched].
        self._layout = dict(position=slice(0, n), torque=slice(n, 2 * n), accept_time=2 * n,
                            accepted=2 * n + 1, refused=2 * n + 2, expired=2 * n + 3,
                            utime=2 * n + 4, examined=2 * n + 5, latched=2 * n + 6)
        initial = np.zeros(2 * n + 7)
        initial[self._layout["expired"]] = 1.0
        self._state = self.DeclareDiscreteState(initial)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self._before_initialization = self.DeclareCacheEntry(
            "the state after initialization and one update", ValueProducer(
                allocate=lambda: AbstractValue.Make(np.zeros(2 * n + 7)),
                calc=lambda context, value: value.set_value(
                    self._step(context, self._latched(context, self._stored(context)),
                               log=False))),
            prerequisites_of_calc={self.all_sources_ticket()})
        layout = self._layout
        for name, size, calc in (
                ("position", n, lambda s: s[layout["position"]]),
                ("torque", n, lambda s: s[layout["torque"]]),
                ("desired_state", 2 * n, lambda s: np.r_[s[layout["position"]], np.zeros(n)]),
                ("status", 3, lambda s: s[[layout["accepted"], layout["refused"],
                                           layout["expired"]]])):
            self.DeclareVectorOutputPort(
                name, size, lambda context, output, calc=calc:
                output.SetFromVector(calc(self._held(context))),
                prerequisites_of_calc={self.all_sources_ticket()})

    def get_message_input_port(self): return self._command
    def get_position_measured_input_port(self): return self._measured
    def get_position_output_port(self): return self.GetOutputPort("position")
    def get_torque_output_port(self): return self.GetOutputPort("torque")
    def get_desired_state_output_port(self): return self.GetOutputPort("desired_state")
    def get_status_output_port(self): return self.GetOutputPort("status")

    def timeout(self) -> float | None: return self._timeout
    def period(self) -> float: return self._period

    def _stored(self, context) -> np.ndarray:
        return np.array(context.get_discrete_state(self._state).value())

    def _held(self, context) -> np.ndarray:
        """The state as held, or before initialization as it and one update make it."""
        state = self._stored(context)
        if state[self._layout["latched"]] > 0.5:
            return state
        return self._before_initialization.Eval(context)

    def _latched(self, context, state) -> np.ndarray:
        """`state` with position_measured held as the position (the hand stays put)."""
        state = state.copy()
        state[self._layout["position"]] = np.asarray(self._measured.Eval(context), dtype=float)
        state[self._layout["latched"]] = 1.0
        return state

    def _initialize(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            self._latched(context, self._stored(context)))

    def _update(self, context, discrete_state):
        state = self._stored(context)
        if state[self._layout["latched"]] < 0.5:  # no initialization event (no Simulator)
            state = self._latched(context, state)
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            self._step(context, state, log=True))

    def _step(self, context, state, *, log: bool) -> np.ndarray:
        """The state after one update from `state` at the context's time (logging a
        refusal if `log`)."""
        layout, t = self._layout, context.get_time()
        state = state.copy()
        message = self._command.Eval(context)
        fresh = not (message.num_joints == 0 and message.utime == 0) and not (
            state[layout["examined"]] > 0.5 and message.utime == state[layout["utime"]])
        if fresh:
            state[layout["examined"]], state[layout["utime"]] = 1.0, message.utime
            problem, torque = self._check(message)
            if problem is None:
                state[layout["position"]] = to_drake(self._order, message.joint_position)
                state[layout["torque"]] = to_drake(self._order, torque)
                state[layout["accept_time"]] = t
                state[layout["accepted"]] += 1
            else:
                state[layout["refused"]] += 1
                if log:
                    LOGGER.warning("%s: refused an lcmt_allegro_command message (utime %d): "
                                   "%s; keeping the previous command", self.get_name(),
                                   message.utime, problem)
        expired = state[layout["accepted"]] < 1 or (
            self._timeout is not None and t - state[layout["accept_time"]] > self._timeout)
        state[layout["expired"]] = float(expired)
        if expired:
            state[layout["torque"]] = 0.0
        return state

    def _check(self, message) -> tuple[str | None, np.ndarray | None]:
        """(what is wrong with the command message, or None; its torques in the hardware's
        order, zeros for num_torques 0)."""
        n = len(self._order)
        position, torque = list(message.joint_position), list(message.joint_torque)
        if message.num_joints != n or len(position) != n:
            return (f"num_joints={message.num_joints} with {len(position)} positions "
                    f"(expected {n})"), None
        if message.num_torques not in (0, n) or len(torque) != message.num_torques:
            return (f"num_torques={message.num_torques} with {len(torque)} torques (expected "
                    f"0 or {n})"), None
        torque = np.zeros(n) if message.num_torques == 0 else np.asarray(torque, dtype=float)
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite(torque))):
            return (f"a NaN or infinity: joint_position={np.asarray(position).tolist()}, "
                    f"joint_torque={torque.tolist()}"), None
        over = np.abs(torque) > self._caps + TORQUE_CAP_TOLERANCE
        if np.any(over):
            i = int(np.flatnonzero(over)[0])
            return (f"joint_torque[{i}] ({ALLEGRO_JOINTS[i]}) = {float(torque[i])!r} N*m is "
                    f"beyond its cap {float(self._caps[i])!r} N*m"), None
        return None, torque
