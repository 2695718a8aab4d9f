"""StaleInputs: which of the controller's message inputs have stopped arriving."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from geodex_drake.geometry.checks import positive


class StaleInputs(LeafSystem):
    """Watches LCM messages (any type with a `utime` field, e.g. the LcmSubscriberSystem
    outputs of the robot's status, the tactile readings and the object's pose): an input
    is stale when its utime has not changed for longer than `stale_after` [s] of this
    system's time, or before its first message (the subscriber's default, an empty
    message). A message whose utime differs from the last one the state holds is fresh at
    once (the outputs read the inputs), so a message that has come before the first update
    counts at t = 0. `hold` asks the controller to stop commanding force
    (AdmittanceController's hold input) while any input is stale.

    .. pydrake_system::
        name: StaleInputs
        input_ports:
        - <name> (one per entry of `messages`)
        output_ports:
        - stale
        - hold

    messages: {name: a model message} (the type of each input, e.g. lcmt_scope()); an input
    port per name, in order. stale: one flag per input (1.0 stale). hold: 1.0 while any is
    stale. The state (each input's last utime and when it changed) is updated every
    `period` [s].
    """

    def __init__(self, messages: dict, *, stale_after: float = 0.1, period: float = 0.005):
        super().__init__()
        if not messages:
            raise ValueError(f"messages must name one or more inputs, got {messages!r}")
        self._stale_after = positive("stale_after", stale_after)
        positive("period", period)
        self._names = tuple(messages)
        self._empty = [message.encode() for message in messages.values()]
        self._inputs = [self.DeclareAbstractInputPort(name, AbstractValue.Make(message))
                        for name, message in messages.items()]
        n = len(self._inputs)
        # Each input's last utime [us] (-1: none yet) and the time it changed [s].
        self._last = self.DeclareDiscreteState(np.full(n, -1.0))
        self._changed = self.DeclareDiscreteState(np.full(n, -np.inf))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self._stale = self.DeclareVectorOutputPort("stale", n, self._calc_stale,
                                                   {self.all_sources_ticket()})
        self._hold = self.DeclareVectorOutputPort(
            "hold", 1, lambda context, out: out.SetFromVector(
                [float(self._stale_flags(context).any())]), {self.all_sources_ticket()})
        self.set_name("stale_inputs")

    @property
    def names(self) -> tuple:
        """The inputs' names, in the order of the stale flags."""
        return self._names

    def get_stale_output_port(self): return self._stale
    def get_hold_output_port(self): return self._hold

    def _utimes(self, context) -> np.ndarray:
        """Each input's utime [us], -1 while it holds the subscriber's empty message."""
        utimes = []
        for port, empty in zip(self._inputs, self._empty):
            message = port.Eval(context)
            present = message.utime != 0 or message.encode() != empty
            utimes.append(float(message.utime) if present else -1.0)
        return np.array(utimes)

    def _changed_times(self, context) -> np.ndarray:
        """When each input's utime last changed [s] (-inf: never), the inputs now included."""
        utimes = self._utimes(context)
        last = context.get_discrete_state(self._last).value()
        changed = context.get_discrete_state(self._changed).value().copy()
        changed[(utimes != last) & (utimes >= 0)] = context.get_time()
        return utimes, changed

    def _update(self, context, discrete_state):
        utimes, changed = self._changed_times(context)
        discrete_state.get_mutable_vector(self._last).SetFromVector(utimes)
        discrete_state.get_mutable_vector(self._changed).SetFromVector(changed)

    def _stale_flags(self, context) -> np.ndarray:
        _, changed = self._changed_times(context)
        return (context.get_time() - changed > self._stale_after).astype(float)

    def _calc_stale(self, context, output):
        output.SetFromVector(self._stale_flags(context))
