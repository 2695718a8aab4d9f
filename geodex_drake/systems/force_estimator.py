"""ForceEstimator: contact forces in equilibrium from tactile normal-force readings."""


import dataclasses as dc

import numpy as np
from pydrake.systems.framework import LeafSystem

from geodex_drake.geometry import (METHODS, DegenerateContactsError, EstimatorCache,
                                   InfeasibleBoundsError)
from geodex_drake.geometry.checks import choice, integer, positive
from geodex_drake.systems.common import (ContactInputs, ObjectParams, Status, UpdatedOutputs,
                                         finger_indices, hand_and_grasp_fingers,
                                         make_contact_set, refuse_unused, scatter_forces,
                                         touching_fingers)

ESTIMATOR_METHODS = METHODS + ("raw",)
WEIGHTED_METHODS = ("extrinsic_qp", "saturation_aware")  # the methods extrinsic_weight weighs
PRIORS = ("plan", "none")


@dc.dataclass
class ForceEstimatorParams:
    """method: "projection" (paper eq. 5), "normal_consistent", "extrinsic_qp" (paper
    Problem 2), "saturation_aware" ("extrinsic_qp" that takes a saturated finger's
    reading as a lower bound of its normal force; the `saturated` input says which) or
    "raw" (the readings along the measured normals, f_i = m_i n_i, with no equilibrium:
    the baseline). extrinsic_weight: w of "extrinsic_qp" and "saturation_aware".
    prior: what fills in the parts no reading measures (geometry.estimation): "plan",
    the prior_forces_W input (the planned forces; the station connects them; unconnected,
    the estimator refuses to estimate rather than take zero), or "none", zero (the
    paper's eq. 5: exact readings of a planned force then give back a different force,
    pulled toward the least tangential force). period [s]: the update
    period. extrinsic_weight or prior changed for a method that does not use it is an
    error (docs/design.md, "Unused settings")."""

    method: str = "projection"
    extrinsic_weight: float = 1.0
    prior: str = "plan"
    period: float = 0.01

    def check(self) -> None:
        """Raises ValueError naming a field whose value the estimator cannot use, or that
        its method would not use."""
        choice("ForceEstimatorParams.method", self.method, ESTIMATOR_METHODS)
        choice("ForceEstimatorParams.prior", self.prior, PRIORS)
        positive("ForceEstimatorParams.period", self.period)
        positive("ForceEstimatorParams.extrinsic_weight", self.extrinsic_weight)
        unused = [name for name, used in (("extrinsic_weight", self.method in WEIGHTED_METHODS),
                                          ("prior", self.method != "raw")) if not used]
        refuse_unused("ForceEstimatorParams.", self, ForceEstimatorParams(),
                      f"method {self.method!r} does not use it", names=unused)


class ForceEstimator(ContactInputs, UpdatedOutputs, LeafSystem):
    """Estimates the contact forces on the object from the tactile readings.

    .. pydrake_system::
        name: ForceEstimator
        input_ports:
        - finger_forces
        - contact_points_W
        - contact_normals_W
        - in_contact
        - X_WO
        - saturated (optional)
        - prior_forces_W (optional)
        - extrinsic_points_W (when num_extrinsic > 0)
        - extrinsic_normals_W (when num_extrinsic > 0)
        output_ports:
        - estimated_forces_W
        - status
        - saturated_fingers
        - missing_fingers
        - observable_W

    The ports carry one slot per finger of hand_fingers (the hand's sensed fingers, in
    port order; default models.taxels.FINGERS), n = len(hand_fingers); `fingers` (default:
    all of hand_fingers) are the grasp's, the ones estimated.

    finger_forces: (n,) each fingertip's raw normal force reading [N].
    contact_points_W: (3 n,) each fingertip's centre of pressure in W [m].
    contact_normals_W: (3 n,) each fingertip's contact normal in W, unit, into the object.
    in_contact: (n,) 1 where the finger touches, else 0.
    X_WO: the object's pose in W (RigidTransform; motion capture on hardware, the plant
        in simulation), which places its COM.
    saturated: (n,) 1 where a fingertip's reading is saturated (TactileSensorModel's
        `saturated`), else 0; with method "saturation_aware", that reading is a lower
        bound of the finger's normal force [N], not a value. Optional: unconnected, no
        finger is saturated.
    prior_forces_W: (3 (n + num_extrinsic),) forces ON the object in W [N], laid out as
        estimated_forces_W (the planner's desired_forces_W), for what the readings do not
        measure: needed with params.prior "plan" (unconnected, the update raises a
        RuntimeError naming both fixes); not read with prior "none" or method "raw".
    extrinsic_points_W, extrinsic_normals_W: (3 num_extrinsic,) contacts with the
        environment (no sensor), e.g. the pivot on the table [m], normals into the object.
    estimated_forces_W: (3 (n + num_extrinsic),) the estimated force ON the object at each
        finger (zero for a finger that does not touch or is not in the grasp), then at
        each extrinsic contact, in W [N]. It balances the object's weight exactly.
    status: (1,) a `Status`, the first of these that holds:
        TOO_FEW_CONTACTS: fewer than two grasp fingers touch (e.g. the hand lifted off
            the object; missing_fingers says which);
        DEGENERATE: the touching fingers' contacts cannot balance the weight;
            for both, the output is the raw readings along the normals, so that a
            controller does not push a lone finger ever harder against a zero estimate;
        SATURATED: a touching grasp finger's reading is saturated (saturated_fingers says
            which). With method "saturation_aware" the estimate takes each such reading
            as a lower bound (n_i . f_i >= m_i; geometry.SaturationAwareEstimator), the
            prior filling that finger's normal force as it fills the unmeasured parts;
            with the other methods it takes the reading as a value, below that finger's
            load by an unknown amount, so the estimate is not to be trusted;
        BOUNDS_INFEASIBLE: "saturation_aware" only, saturated as above, but no
            equilibrium force meets the saturated readings as lower bounds
            (InfeasibleBoundsError: the contacts, COM or readings are wrong), so this
            update took every reading as a value, as "extrinsic_qp" does;
        OK.
        TOO_FEW_CONTACTS and DEGENERATE come first: there is no estimate to qualify.
    saturated_fingers: (n,) 1 for each touching grasp finger whose `saturated` input is 1,
        else 0 (whatever the status). With method "saturation_aware" these are the fingers
        whose readings the estimate took as lower bounds, save in an update whose status
        is BOUNDS_INFEASIBLE, where the flags still name the saturated fingers.
    missing_fingers: (n,) 1 for each grasp finger that does not touch (in_contact 0: a
        contact lost, or not yet made), else 0 (touching, or not in the grasp).
    observable_W: (3 n * 3 n,) row-major, the orthogonal projector P onto the finger forces
        this output can tell apart: the range of its map from the readings, restricted
        to the n fingers' stacked forces in W. estimated_forces_W = K m + b moves only
        in range(K) as the readings m change, so a force error outside it (e.g. the
        squeeze between two fingers on one face, along the face) never shows in the
        estimate; a controller that acts on P (f_des - f_est) does not wind up on it. For
        the raw readings (and the TOO_FEW_CONTACTS / DEGENERATE fallback) K is the
        touching fingers' normals, so P is n n^T per finger: the normal components. With
        "saturation_aware", K is the local map at these readings (piecewise affine:
        SaturationAwareEstimate.reading_map). Zero for the fingers that do not touch.

    The estimate is recomputed every `period` from the inputs and held in discrete state;
    before the first update the outputs give what that update would (UpdatedOutputs).
    Its affine map (a LinearEstimator, K and b of f = K m + b; for "saturation_aware", a
    SaturationAwareEstimator, which also solves the bounds' small QP at each update) is
    precomputed per contact configuration: an EstimatorCache rebuilds it only when the
    ContactSet made from the inputs (positions, normals, COM, ...; not the readings)
    differs in value from the last one. The cache is a memo keyed on those values, not
    state: the output is a function of the inputs alone, whatever the context and the
    order of evaluation.
    """

    def __init__(self, *, params: ForceEstimatorParams, object_params: ObjectParams,
                 num_extrinsic: int = 0, fingers=None, hand_fingers=None):
        super().__init__()
        params.check()
        object_params.check()
        num_extrinsic = integer("num_extrinsic", num_extrinsic, low=0, high=10 ** 6)
        self._params = dc.replace(params)
        hand_fingers, self._fingers = hand_and_grasp_fingers(hand_fingers, fingers)
        self._object = dc.replace(object_params)
        self._estimators = (None if self._params.method == "raw" else EstimatorCache(
            self._params.method, extrinsic_weight=self._params.extrinsic_weight))
        n = len(hand_fingers)
        self._finger_forces = self.DeclareVectorInputPort("finger_forces", n)
        self._declare_contact_inputs(int(num_extrinsic), hand_fingers)

        self._saturated = self.DeclareVectorInputPort("saturated", n)
        self._prior = self.DeclareVectorInputPort("prior_forces_W", 3 * (n + self._num_extrinsic))

        self._forces_state = self.DeclareDiscreteState(3 * (n + self._num_extrinsic))
        self._status_state = self.DeclareDiscreteState([float(Status.TOO_FEW_CONTACTS)])
        self._saturated_state = self.DeclareDiscreteState(n)
        self._missing_state = self.DeclareDiscreteState(self._missing(np.zeros(0, dtype=int)))
        self._observable_state = self.DeclareDiscreteState((3 * n) ** 2)
        self._declare_update(self._params.period, self._update)
        self._forces_output = self._declare_state_output("estimated_forces_W",
                                                         self._forces_state)
        self._status_output = self._declare_state_output("status", self._status_state)
        self._saturated_output = self._declare_state_output("saturated_fingers",
                                                            self._saturated_state)
        self._missing_output = self._declare_state_output("missing_fingers",
                                                          self._missing_state)
        self._observable_output = self._declare_state_output("observable_W",
                                                             self._observable_state)

    # Port getters (and the contact inputs' from ContactInputs).
    def get_finger_forces_input_port(self): return self._finger_forces
    def get_saturated_input_port(self): return self._saturated
    def get_prior_forces_input_port(self): return self._prior
    def get_estimated_forces_output_port(self): return self._forces_output
    def get_status_output_port(self): return self._status_output
    def get_saturated_fingers_output_port(self): return self._saturated_output
    def get_missing_fingers_output_port(self): return self._missing_output
    def get_observable_output_port(self): return self._observable_output

    def estimate(self, context) -> tuple[np.ndarray, Status]:
        """The estimate from the inputs now: (estimated_forces_W, status)."""
        forces, status = self._estimate(context)[:2]
        return forces, status

    def observable(self, context) -> np.ndarray:
        """The projector of observable_W from the inputs now, (3 n, 3 n)."""
        return self._estimate(context)[2]

    def _estimate(self, context):
        """(estimated_forces_W, status, observable projector (3 n, 3 n), the touching grasp
        fingers' indices, saturated_fingers (n,))."""
        self._check_prior_connected(context)
        n = len(self._hand_fingers)
        touching, inputs = self._read_contacts(context, self._fingers)
        readings = np.asarray(self._finger_forces.Eval(context))
        normals = np.reshape(inputs["normals_W"], (-1, 3))
        raw = scatter_forces(readings[touching, None] * normals[touching], touching,
                             self._num_extrinsic, n)
        raw_observable = np.zeros((3 * n, 3 * n))
        # The map m -> m_i n_i: its range is each normal, n_i n_i^T in finger i's block.
        unit = normals[touching] / np.linalg.norm(normals[touching], axis=1, keepdims=True)
        raw_observable.reshape(n, 3, n, 3)[touching, :, touching, :] = (
            unit[:, :, None] * unit[:, None, :])
        flags = self._saturated_fingers(context, touching)
        if len(touching) < 2:
            return raw, Status.TOO_FEW_CONTACTS, raw_observable, touching, flags
        saturated = flags[touching] > 0.5
        ok = Status.SATURATED if saturated.any() else Status.OK
        if self._params.method == "raw":
            return raw, ok, raw_observable, touching, flags
        contacts = make_contact_set(finger_indices=touching, object_params=self._object,
                                    **inputs)
        try:
            estimator = self._estimators.estimator(contacts)
        except DegenerateContactsError:
            return raw, Status.DEGENERATE, raw_observable, touching, flags
        prior = self._prior_forces(context, touching)
        if self._params.method == "saturation_aware":
            try:
                solved = estimator.solve(readings[touching], prior, saturated)
                forces, K = solved.forces, solved.reading_map
            except InfeasibleBoundsError:  # the readings as values (saturated_fingers)
                forces, K = estimator.linear.estimate(readings[touching], prior), estimator.K
                ok = Status.BOUNDS_INFEASIBLE
        else:
            forces, K = estimator.estimate(readings[touching], prior), estimator.K
        return (scatter_forces(forces, touching, self._num_extrinsic, n), ok,
                _finger_projector(K[:3 * len(touching)], touching, n), touching, flags)

    def _check_prior_connected(self, context) -> None:
        """Refuses to estimate with prior "plan" and nothing on prior_forces_W (it would
        silently take a zero prior)."""
        if (self._params.method != "raw" and self._params.prior == "plan"
                and not self._prior.HasValue(context)):
            raise RuntimeError(
                f"ForceEstimator {self.get_name()!r}: ForceEstimatorParams.prior='plan' needs "
                f"the prior_forces_W input port (the planned forces), which is not connected: "
                f"connect the planner's desired_forces_W to it (or fix its value), or set "
                f"ForceEstimatorParams.prior='none' (a zero prior, the paper's eq. 5)")

    def _prior_forces(self, context, touching):
        """The prior at the touching fingers, then the extrinsic contacts, (k + E, 3) [N];
        None with prior "none"."""
        if self._params.prior == "none":
            return None
        prior = np.reshape(self._prior.Eval(context), (-1, 3))
        return np.concatenate([prior[touching], prior[len(self._hand_fingers):]])

    def finger_flags(self, context) -> tuple[np.ndarray, np.ndarray]:
        """The flags from the inputs now: (saturated_fingers, missing_fingers), (n,) each."""
        touching = touching_fingers(self.get_in_contact_input_port().Eval(context),
                                    self._fingers, self._hand_fingers)
        return self._saturated_fingers(context, touching), self._missing(touching)

    def _saturated_fingers(self, context, touching) -> np.ndarray:
        flags = np.zeros(len(self._hand_fingers))
        if self._saturated.HasValue(context):
            flags[touching] = np.asarray(self._saturated.Eval(context))[touching] > 0.5
        return flags

    def _missing(self, touching) -> np.ndarray:
        flags = np.zeros(len(self._hand_fingers))
        flags[finger_indices(self._fingers, self._hand_fingers)] = 1.0
        flags[touching] = 0.0
        return flags

    def _update(self, context, discrete_state):
        forces, status, observable, touching, saturated = self._estimate(context)
        discrete_state.get_mutable_vector(self._observable_state).SetFromVector(
            observable.reshape(-1))
        missing = self._missing(touching)  # (finger_flags', from the same inputs)
        discrete_state.get_mutable_vector(self._forces_state).SetFromVector(forces)
        discrete_state.get_mutable_vector(self._status_state).SetFromVector([float(status)])
        discrete_state.get_mutable_vector(self._saturated_state).SetFromVector(saturated)
        discrete_state.get_mutable_vector(self._missing_state).SetFromVector(missing)


def _finger_projector(K_fingers, touching, num_fingers: int,
                      rank_tolerance: float = 1e-9) -> np.ndarray:
    """The orthogonal projector (3 n, 3 n), n = num_fingers, onto the range of K_fingers
    (3 k, k): the map from the k touching fingers' readings to their forces, placed at the
    blocks of `touching` (finger indices). Directions with a singular value below
    rank_tolerance times the largest are not in the range."""
    projector = np.zeros((3 * num_fingers, 3 * num_fingers))
    if not len(touching):
        return projector
    U, S, _ = np.linalg.svd(np.asarray(K_fingers, dtype=float), full_matrices=False)
    U = U[:, S > rank_tolerance * max(S.max(initial=0.0), np.finfo(float).tiny)]
    rows = (3 * np.asarray(touching)[:, None] + np.arange(3)).ravel()
    projector[np.ix_(rows, rows)] = U @ U.T
    return projector
