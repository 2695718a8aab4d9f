"""Flat vectors over LCM: ScopeSender / ScopeReceiver pack named vectors into a
drake.lcmt_scope message and back, and PoseToVector / VectorToPose carry a RigidTransform
as 7 numbers. Also the two pieces every message system of the package shares: a message's
time stamp (utime_of) and keeping the last valid message of an input (LastValidInput).

The systems take and give the message objects as abstract values; the LCM subscriber and
publisher systems that move them over the bus are the station's (station/hardware.py).
"""

import logging
import numbers

import numpy as np
from drake import lcmt_scope
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, ValueProducer

# Where every message system logs what it refuses.
LOGGER = logging.getLogger("geodex_drake.hardware")

# A pose as a vector: the position [m], then the unit quaternion (w, x, y, z).
POSE_VECTOR_SIZE = 7
# A quaternion whose norm is this far from 1 is no rotation (VectorToPose refuses it).
QUATERNION_NORM_TOLERANCE = 1e-6


def utime_of(time: float) -> int:
    """A message's utime: `time` [s] in whole microseconds, rounded to the nearest (a
    context time of 0.003 s, held as 0.0029999..., is 3000 us, not 2999)."""
    return round(1e6 * float(time))


def check_sizes(sizes, reserved=()) -> dict[str, int]:
    """`sizes`, the named slices of a flat vector: a non-empty dict of distinct non-empty
    names (not in `reserved`, the system's other port names) to positive integer sizes, as
    a new dict in the same order; else a ValueError naming the argument and its value."""
    if not isinstance(sizes, dict) or not sizes:
        raise ValueError(f"sizes must be a non-empty dict of port name to size, got {sizes!r}")
    for name, size in sizes.items():
        if not isinstance(name, str) or not name or name in reserved:
            raise ValueError(f"sizes: a port name must be a non-empty string other than "
                             f"{tuple(reserved)}, got {name!r} in {sizes!r}")
        if (isinstance(size, (bool, np.bool_)) or not isinstance(size, numbers.Integral)
                or size < 1):
            raise ValueError(f"sizes[{name!r}] must be a positive integer, got {size!r}")
    return {name: int(size) for name, size in sizes.items()}


MEMORY_PERIOD = 0.005  # [s] how often a receiver examines the message it holds (LastValidInput)


class LastValidInput:
    """A LeafSystem mix-in: one abstract input (a message) whose outputs use its value when
    it is valid and otherwise the last valid one (zeros and `received` 0 before any).

    Why: a message that arrives corrupted (a NaN, the wrong size) must not reach the
    controller, and the bus does not resend; holding the last valid value keeps the outputs
    defined, and the receiver's `received` and `utime` outputs let the caller judge how old
    it is.

    The subclass gives `_examine(value)`: the valid value as a vector of `value_size`
    numbers, None for "nothing yet" (the subscriber's default message, refused silently),
    or a string saying what is wrong (logged); and `_key(value)`: a vector of `key_size`
    numbers that tells messages apart (a message's utime). A periodic (every
    MEMORY_PERIOD) and forced discrete update keeps the last valid value and logs one line
    per refused message (per distinct key), so a refused message held by the subscriber is
    logged once. (Periodic, not per step: a Python callback at every step of a fast
    simulation cost a third of its time; the consumers read every 10 ms.)
    """

    def _declare_last_valid(self, port, key_size: int, value_size: int) -> None:
        """Declares the state (has a valid value, has seen a message, the last key seen,
        the last valid value), the per-step and forced update, and the cache entry of the
        current value. `port` is the examined input."""
        self._examined = port
        self._key_size, self._value_size = key_size, value_size
        self._memory = self.DeclareDiscreteState(2 + key_size + value_size)
        self.DeclarePeriodicDiscreteUpdateEvent(MEMORY_PERIOD, 0.0, self._remember)
        self.DeclareForcedDiscreteUpdateEvent(self._remember)
        self._current_cache = self.DeclareCacheEntry(
            "the current value", ValueProducer(
                allocate=lambda: AbstractValue.Make((np.zeros(value_size), False)),
                calc=lambda context, value: value.set_value(self._current_now(context))),
            prerequisites_of_calc={self.all_sources_ticket()})

    def current(self, context) -> tuple[np.ndarray, bool]:
        """(the input's value if valid, else the last valid one, else zeros; whether there
        is a valid one)."""
        values, received = self._current_cache.Eval(context)
        return values.copy(), received

    def _current_now(self, context):
        examined = self._examine(self._examined.Eval(context))
        if isinstance(examined, np.ndarray):
            return examined, True
        memory = context.get_discrete_state(self._memory).value()
        if memory[0] > 0.5:
            return memory[2 + self._key_size:].copy(), True
        return np.zeros(self._value_size), False

    def _remember(self, context, discrete_state):
        value = self._examined.Eval(context)
        memory = np.array(context.get_discrete_state(self._memory).value())
        key = np.asarray(self._key(value), dtype=float)
        if memory[1] > 0.5 and np.array_equal(key, memory[2:2 + self._key_size],
                                              equal_nan=True):
            return  # this message was examined already
        examined = self._examine(value)
        if examined is None:
            return  # nothing yet
        if isinstance(examined, str):
            LOGGER.warning("%s: refused %s; keeping the last valid one", self.get_name(),
                           examined)
        else:
            memory[0], memory[2 + self._key_size:] = 1.0, examined
        memory[1], memory[2:2 + self._key_size] = 1.0, key
        discrete_state.get_mutable_vector(self._memory).SetFromVector(memory)


def _has_nan(values) -> bool:
    return not np.all(np.isfinite(np.asarray(values, dtype=float)))


class ScopeSender(LeafSystem):
    """Packs named vectors into one drake.lcmt_scope message.

    .. pydrake_system::
        name: ScopeSender
        input_ports:
        - <one per entry of sizes>
        output_ports:
        - lcmt_scope

    sizes: {input port name: size}, in the order of the message's value. The inputs'
    units are theirs (the message carries numbers). lcmt_scope: value = the inputs
    concatenated in that order, size = sum(sizes), utime = the context time [us]
    (utime_of). name: the system's name (optional; the builder's AddNamedSystem also
    names it).
    """

    def __init__(self, sizes: dict[str, int], *, name: str | None = None):
        super().__init__()
        self._sizes = check_sizes(sizes, reserved=("lcmt_scope",))
        if name is not None:
            if not isinstance(name, str) or not name:
                raise ValueError(f"name must be a non-empty string or None, got {name!r}")
            self.set_name(name)
        self._inputs = {key: self.DeclareVectorInputPort(key, size)
                        for key, size in self._sizes.items()}
        self._output = self.DeclareAbstractOutputPort(
            "lcmt_scope", lambda: AbstractValue.Make(lcmt_scope()), self._calc)

    def sizes(self) -> dict[str, int]:
        return dict(self._sizes)

    def get_message_output_port(self): return self._output

    def _calc(self, context, output):
        message = lcmt_scope()
        values = np.concatenate([np.asarray(port.Eval(context), dtype=float)
                                 for port in self._inputs.values()])
        message.utime = utime_of(context.get_time())
        message.size = len(values)
        message.value = values.tolist()
        output.set_value(message)


class ScopeReceiver(LastValidInput, LeafSystem):
    """Unpacks a drake.lcmt_scope message into named vectors (ScopeSender's inverse).

    .. pydrake_system::
        name: ScopeReceiver
        input_ports:
        - lcmt_scope
        output_ports:
        - <one per entry of sizes>
        - received
        - utime

    sizes: {output port name: size}, in the order of the message's value. Each output is
    its slice of the value (the sender's units). received: 1.0 once a valid message has
    come, else 0.0. utime: the valid message's utime in seconds [s].

    A message with size 0 and utime 0 (the subscriber's default: nothing received yet)
    is ignored; one whose size (or number of values) differs from sum(sizes), or with a
    NaN or an infinity, is refused: one warning on the "geodex_drake.hardware" logger per
    distinct utime, and the outputs keep the last valid message (zeros before any).
    """

    def __init__(self, sizes: dict[str, int]):
        super().__init__()
        self._sizes = check_sizes(sizes, reserved=("lcmt_scope", "received", "utime"))
        self._total = sum(self._sizes.values())
        self._input = self.DeclareAbstractInputPort(
            "lcmt_scope", AbstractValue.Make(lcmt_scope()))
        self._declare_last_valid(self._input, key_size=1, value_size=self._total + 1)
        start = 0
        for key, size in self._sizes.items():
            self.DeclareVectorOutputPort(
                key, size, lambda context, output, s=slice(start, start + size):
                output.SetFromVector(self.current(context)[0][s]),
                prerequisites_of_calc={self.all_sources_ticket()})
            start += size
        self.DeclareVectorOutputPort(
            "received", 1, lambda context, output: output.SetFromVector(
                [float(self.current(context)[1])]),
            prerequisites_of_calc={self.all_sources_ticket()})
        self.DeclareVectorOutputPort(
            "utime", 1, lambda context, output: output.SetFromVector(
                self.current(context)[0][-1:]),
            prerequisites_of_calc={self.all_sources_ticket()})

    def sizes(self) -> dict[str, int]:
        return dict(self._sizes)

    def get_message_input_port(self): return self._input
    def get_received_output_port(self): return self.GetOutputPort("received")
    def get_utime_output_port(self): return self.GetOutputPort("utime")

    def _key(self, message):
        return [message.utime]

    def _examine(self, message):
        values = list(message.value)
        if message.size == 0 and message.utime == 0 and not values:
            return None
        what = f"an lcmt_scope message (utime {message.utime})"
        if message.size != self._total or len(values) != self._total:
            return (f"{what} of size {message.size} with {len(values)} values (expected "
                    f"{self._total})")
        if _has_nan(values):
            return f"{what} with a NaN or infinity: value={np.asarray(values).tolist()}"
        return np.r_[np.asarray(values, dtype=float), message.utime / 1e6]


class PoseToVector(LeafSystem):
    """A pose as 7 numbers, for a ScopeSender.

    .. pydrake_system::
        name: PoseToVector
        input_ports:
        - pose
        output_ports:
        - pose_vector

    pose: an abstract RigidTransform, e.g. X_WO. pose_vector: [x, y, z, qw, qx, qy, qz],
    the position [m] and the rotation's unit quaternion.
    """

    def __init__(self):
        super().__init__()
        self._input = self.DeclareAbstractInputPort("pose", AbstractValue.Make(RigidTransform()))
        self._output = self.DeclareVectorOutputPort(
            "pose_vector", POSE_VECTOR_SIZE,
            lambda context, output: output.SetFromVector(pose_vector(self._input.Eval(context))))

    def get_pose_input_port(self): return self._input
    def get_pose_vector_output_port(self): return self._output


def pose_vector(X: RigidTransform) -> np.ndarray:
    """[x, y, z, qw, qx, qy, qz] of X: its translation [m] and its rotation's quaternion."""
    q = X.rotation().ToQuaternion()
    return np.r_[X.translation(), q.w(), q.x(), q.y(), q.z()]


class VectorToPose(LastValidInput, LeafSystem):
    """PoseToVector's inverse, for a ScopeReceiver's slice.

    .. pydrake_system::
        name: VectorToPose
        input_ports:
        - pose_vector
        output_ports:
        - pose

    pose_vector: [x, y, z, qw, qx, qy, qz] [m]. pose: the abstract RigidTransform, its
    quaternion normalised (it is a unit quaternion to within QUATERNION_NORM_TOLERANCE).

    An all-zero quaternion (a ScopeReceiver before any message: no pose yet) gives the
    last valid pose, the identity before any. A vector with a NaN or an infinity, or whose
    quaternion's norm is more than QUATERNION_NORM_TOLERANCE from 1 (no rotation), is
    refused: one warning on the "geodex_drake.hardware" logger per distinct vector, and
    the last valid pose (the identity before any) is given.
    """

    def __init__(self):
        super().__init__()
        self._input = self.DeclareVectorInputPort("pose_vector", POSE_VECTOR_SIZE)
        self._declare_last_valid(self._input, key_size=POSE_VECTOR_SIZE,
                                 value_size=POSE_VECTOR_SIZE)
        self._output = self.DeclareAbstractOutputPort(
            "pose", lambda: AbstractValue.Make(RigidTransform()), self._calc,
            prerequisites_of_calc={self.all_sources_ticket()})

    def get_pose_vector_input_port(self): return self._input
    def get_pose_output_port(self): return self._output

    def _key(self, vector):
        return np.asarray(vector, dtype=float)

    def _examine(self, vector):
        vector = np.asarray(vector, dtype=float)
        if _has_nan(vector):
            return f"a pose vector with a NaN or infinity: {vector.tolist()}"
        norm = np.linalg.norm(vector[3:])
        if norm == 0.0:
            return None
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            return (f"a pose vector whose quaternion has norm {float(norm)!r}, not 1: "
                    f"{vector.tolist()}")
        return np.r_[vector[:3], vector[3:] / norm]

    def _calc(self, context, output):
        vector, received = self.current(context)
        if not received:
            output.set_value(RigidTransform())
            return
        output.set_value(RigidTransform(Quaternion(vector[3:]), vector[:3]))
