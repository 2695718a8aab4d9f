"""What the GeoDEx LeafSystems share: the object's parameters, the hand's fingers,
status codes, the feedback signals, outputs that answer before the first update, and
turning port values into a geometry ContactSet.

Port conventions (all systems): vectors stacked per finger in the order of the hand's
fingers, `hand_fingers` (default models.taxels.FINGERS: thumb, index, middle, ring), then
the extrinsic contacts; positions and forces in the world frame W [m, N]; a force is the
force applied ON the object; a normal points INTO the object. A system with a grasp
takes its `fingers` too, a subset of hand_fingers (default: all of them).
"""


import dataclasses as dc
import enum

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import ValueProducer

from geodex_drake.geometry import ContactSet
from geodex_drake.geometry.checks import positive, real, vector
from geodex_drake.models.robot import HAND
from geodex_drake.models.taxels import FINGERS, check_fingers

# The force fed back to the admittance controller: the estimator's output, the raw
# readings along the measured normals (a ForceEstimator with method "raw"), or none (the
# control condition: force feedback off, the fingers hold their grasp positions and follow
# their references). COMPARED_FEEDBACK: the two a trial compares by default.
FEEDBACK = ("estimated", "raw", "none")
COMPARED_FEEDBACK = ("estimated", "raw")


class Status(enum.IntEnum):
    """The value of the systems' `status` output ports."""

    OK = 0
    TOO_FEW_CONTACTS = 1   # fewer than two fingers touch
    DEGENERATE = 2         # the contacts cannot balance the weight (e.g. all on one line)
    INFEASIBLE = 3         # no robust plan (ForcePlanner); the last good plan is held
    NOT_PLANNED = 4        # no plan yet
    SATURATED = 5          # a touching grasp finger's reading is saturated (ForceEstimator);
                           # the estimate is produced, from readings below the true load
    BOUNDS_INFEASIBLE = 6  # saturated, and no equilibrium force meets the saturated readings
                           # as lower bounds ("saturation_aware"): they were taken as values


@dc.dataclass
class ObjectParams:
    """The manipulated object, as the estimator and the planner know it.

    mass [kg]; com: p_OCo, the COM in the object frame O [m]; finger_friction and
    extrinsic_friction: Coulomb coefficients at the finger and environment contacts;
    gravity: in W [m/s^2]; torque_tolerance [N*m]: the torque the soft fingertips
    resist beyond point contact (torsional friction), which lets a 2-finger pinch
    whose contact line misses the COM by a little be estimated and planned (see
    geometry.ContactSet).
    """

    mass: float = 0.3
    com: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    finger_friction: float = 0.9
    extrinsic_friction: float = 0.6
    gravity: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, -9.81])
    torque_tolerance: float = 0.005

    def check(self) -> None:
        """Raises ValueError naming a field whose value the systems cannot use."""
        positive("ObjectParams.mass", self.mass)
        vector("ObjectParams.com", self.com)
        vector("ObjectParams.gravity", self.gravity)
        positive("ObjectParams.finger_friction", self.finger_friction)
        positive("ObjectParams.extrinsic_friction", self.extrinsic_friction)
        real("ObjectParams.torque_tolerance", self.torque_tolerance, low=0.0)


class HandJoints:
    """The hand's actuated joints in actuator order: the model instance, the joints'
    joint_indices (JointIndex), q_indices and v_indices in the plant's state, and their
    position limits lower and upper [rad]. hand_model_instance None: the plant's
    models.robot.HAND."""

    def __init__(self, plant, hand_model_instance=None):
        self.instance = (hand_model_instance if hand_model_instance is not None
                         else plant.GetModelInstanceByName(HAND))
        joints = [plant.get_joint_actuator(a).joint()
                  for a in plant.GetJointActuatorIndices(self.instance)]
        self.joint_indices = [j.index() for j in joints]
        self.q_indices = np.array([j.position_start() for j in joints])
        self.v_indices = np.array([j.velocity_start() for j in joints])
        self.lower = np.concatenate([j.position_lower_limits() for j in joints])
        self.upper = np.concatenate([j.position_upper_limits() for j in joints])

    def __len__(self):
        return len(self.q_indices)


def refuse_unused(prefix: str, params, reference, reason: str, names=None) -> None:
    """Raises ValueError "PREFIX NAME=VALUE is not used: REASON; leave it unset (DEFAULT)"
    for the first field of the dataclass `params` (among `names`, or any) whose value
    differs from `reference`'s (the same class, as it would be unset): a setting that
    would be silently ignored."""
    for field in dc.fields(params):
        value, default = getattr(params, field.name), getattr(reference, field.name)
        if (names is None or field.name in names) and value != default:
            raise ValueError(f"{prefix}{field.name}={value!r} is not used: {reason}; leave it "
                             f"unset ({default!r})")


def check_hand_fingers(hand_fingers, *, name: str = "hand_fingers") -> tuple[str, ...]:
    """``hand_fingers``, the hand's sensed fingers in port order: one or more distinct
    non-empty names, as a tuple; else a ValueError naming the argument and its value."""
    try:
        given = () if isinstance(hand_fingers, str) else tuple(hand_fingers)
    except TypeError:  # not iterable
        given = ()
    if (not given or any(not isinstance(f, str) or not f for f in given)
            or len(set(given)) != len(given)):
        raise ValueError(f"{name} must be one or more distinct finger names (the hand's "
                         f"sensed fingers, in port order), got {hand_fingers!r}")
    return given


def hand_and_grasp_fingers(hand_fingers, fingers) -> tuple[tuple, tuple]:
    """(hand_fingers, fingers) checked: the hand's fingers (default FINGERS) and the
    grasp's, a subset of them in their order (None: all of them)."""
    hand_fingers = check_hand_fingers(FINGERS if hand_fingers is None else hand_fingers)
    if fingers is None:
        return hand_fingers, hand_fingers
    return hand_fingers, check_fingers(fingers, name="fingers", known=hand_fingers)


def finger_indices(fingers, hand_fingers) -> np.ndarray:
    """The rows of `fingers` in the hand's ports (indices into hand_fingers)."""
    return np.array([hand_fingers.index(f) for f in fingers], dtype=int)


def touching_fingers(in_contact, fingers, hand_fingers) -> np.ndarray:
    """Indices (into hand_fingers) of the fingers of `fingers` that touch (in_contact,
    one flag per hand finger, > 0.5)."""
    flags = np.asarray(in_contact) > 0.5
    return np.array([i for i in finger_indices(fingers, hand_fingers) if flags[i]], dtype=int)


def make_contact_set(*, finger_indices, points_W, normals_W, extrinsic_points_W,
                     extrinsic_normals_W, object_params: ObjectParams, X_WO,
                     sigma: float = 0.5) -> ContactSet:
    """The ContactSet in W: the touching fingers, then the extrinsic contacts."""
    P = np.reshape(points_W, (-1, 3))[finger_indices]
    N = np.reshape(normals_W, (-1, 3))[finger_indices]
    P_e = np.reshape(extrinsic_points_W, (-1, 3))
    N_e = np.reshape(extrinsic_normals_W, (-1, 3))
    n_f, n_e = len(P), len(P_e)
    return ContactSet(
        positions=np.vstack([P, P_e]), normals=np.vstack([N, N_e]),
        friction=np.r_[np.full(n_f, object_params.finger_friction),
                       np.full(n_e, object_params.extrinsic_friction)],
        is_finger=np.r_[np.ones(n_f, bool), np.zeros(n_e, bool)],
        sigma=np.r_[np.full(n_f, sigma), np.full(n_e, np.inf)],
        mass=object_params.mass, com=X_WO @ np.asarray(object_params.com, dtype=float),
        gravity=object_params.gravity, torque_tolerance=object_params.torque_tolerance)


def scatter_forces(forces, finger_indices, num_extrinsic: int, num_fingers: int) -> np.ndarray:
    """Forces of the touching fingers, then of the extrinsic contacts if given
    ((k, 3) or (k + num_extrinsic, 3)), placed in the full output vector (num_fingers
    hand fingers, then the extrinsic contacts; zero elsewhere)."""
    out = np.zeros((num_fingers + num_extrinsic, 3))
    forces = np.reshape(forces, (-1, 3))
    k = len(finger_indices)
    out[finger_indices] = forces[:k]
    if len(forces) > k:
        out[num_fingers:] = forces[k:]
    return out.ravel()


class ContactInputs:
    """A LeafSystem mix-in: the input ports of the sensed contacts (ForceEstimator's
    docstring says what each holds) and reading them. Until declared, the getters
    return None."""

    _points = _normals = _in_contact = _X_WO = None
    _extrinsic_points = _extrinsic_normals = None

    def _declare_contact_inputs(self, num_extrinsic: int, hand_fingers) -> None:
        """Declares the contact inputs, sized by hand_fingers (a checked tuple)."""
        self._hand_fingers = hand_fingers
        n = len(hand_fingers)
        self._num_extrinsic = num_extrinsic
        self._points = self.DeclareVectorInputPort("contact_points_W", 3 * n)
        self._normals = self.DeclareVectorInputPort("contact_normals_W", 3 * n)
        self._in_contact = self.DeclareVectorInputPort("in_contact", n)
        self._X_WO = self.DeclareAbstractInputPort("X_WO", AbstractValue.Make(RigidTransform()))
        self._extrinsic_points = self._extrinsic_normals = None
        if num_extrinsic:
            self._extrinsic_points = self.DeclareVectorInputPort(
                "extrinsic_points_W", 3 * num_extrinsic)
            self._extrinsic_normals = self.DeclareVectorInputPort(
                "extrinsic_normals_W", 3 * num_extrinsic)

    def get_contact_points_input_port(self): return self._points
    def get_contact_normals_input_port(self): return self._normals
    def get_in_contact_input_port(self): return self._in_contact
    def get_X_WO_input_port(self): return self._X_WO
    def get_extrinsic_points_input_port(self): return self._extrinsic_points
    def get_extrinsic_normals_input_port(self): return self._extrinsic_normals

    def _read_contacts(self, context, fingers) -> tuple[np.ndarray, dict]:
        """(the touching fingers' indices, make_contact_set's contact arguments)."""
        touching = touching_fingers(self._in_contact.Eval(context), fingers, self._hand_fingers)
        extrinsic = self._num_extrinsic > 0
        return touching, dict(
            points_W=np.asarray(self._points.Eval(context)),
            normals_W=np.asarray(self._normals.Eval(context)),
            extrinsic_points_W=self._extrinsic_points.Eval(context) if extrinsic else np.zeros(0),
            extrinsic_normals_W=(self._extrinsic_normals.Eval(context) if extrinsic
                                 else np.zeros(0)),
            X_WO=self._X_WO.Eval(context))


class UpdatedOutputs:
    """A LeafSystem mix-in: outputs that read the discrete state its periodic update
    writes and, before that update has run, the state one update would give from the
    inputs now.

    Why: a sampled system's state holds placeholders until its first update (zero forces,
    a TOO_FEW_CONTACTS status, the default context's poses). A system used alone on a
    fresh context (inputs fixed, then Eval), or read inside a Diagram during
    Simulator.Initialize by another system's initialization (before any periodic update
    at t = 0), would answer with them. So its first Eval answers as after one update;
    once it has updated, an output copies the state (the update is not recomputed per
    Eval). The outputs therefore depend on the inputs: Drake sees direct feedthrough
    (a loop of such systems through the plant needs the plant's sampled output ports,
    MultibodyPlantConfig.use_sampled_output_ports, the default).

    The update is a forced event too: system.ExecuteForcedEvents(context) performs one.
    """

    def _declare_update(self, period: float, update) -> None:
        """Declares `update(context, discrete_state)` as the periodic (every `period` [s],
        from t = 0) and forced discrete update, the state flag that it has run, and the
        cache of the first update. Call it after declaring the state groups, before the
        outputs."""
        self._updated_flag = self.DeclareDiscreteState(1)

        def run(context, discrete_state):
            update(context, discrete_state)
            discrete_state.get_mutable_vector(self._updated_flag).SetAtIndex(0, 1.0)

        def first(context, value):
            discrete_state = context.get_discrete_state().Clone()
            run(context, discrete_state)
            value.set_value(discrete_state)

        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=period, offset_sec=0.0, update=run)
        self.DeclareForcedDiscreteUpdateEvent(run)
        self._first_update = self.DeclareCacheEntry(
            "the first update", ValueProducer(allocate=lambda: AbstractValue.Make(object()),
                                              calc=first),
            prerequisites_of_calc={self.all_sources_ticket()})

    def updated(self, context) -> bool:
        """True once the periodic (or a forced) update has run in this context."""
        return context.get_discrete_state(self._updated_flag).GetAtIndex(0) > 0.5

    def _held(self, context, index) -> np.ndarray:
        """The discrete state group `index`: as held, or, before the first update, as one
        update would make it from the inputs now."""
        if self.updated(context):
            return context.get_discrete_state(index).value()
        return self._first_update.Eval(context).get_vector(index).value()

    def _declare_state_output(self, name: str, index):
        """An output port that reads the state group `index` (see the class)."""
        size = self.AllocateDiscreteVariables().get_vector(index).size()
        return self.DeclareVectorOutputPort(
            name, size, lambda context, output: output.SetFromVector(self._held(context, index)),
            prerequisites_of_calc={self.all_sources_ticket()})
