"""ForceEstimator: contact forces in equilibrium from tactile normal-force readings."""


import dataclasses as dc

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from geodex_drake.geometry import DegenerateContactsError, EstimatorCache
from geodex_drake.geometry.estimation import METHODS
from geodex_drake.models.taxels import FINGERS
from geodex_drake.systems.common import (ContactInputs, ObjectParams, Status, check_fingers,
                                         check_positive, make_contact_set, scatter_forces)

ESTIMATOR_METHODS = METHODS + ("raw",)


@dc.dataclass
class ForceEstimatorParams:
    """method: "projection" (paper eq. 5), "normal_consistent", "extrinsic_qp" (paper
    Problem 2) or "raw" (the readings along the measured normals, f_i = m_i n_i, with
    no equilibrium: the baseline). extrinsic_weight: w of "extrinsic_qp".
    period [s]: the update period. fingers: the fingers of the grasp."""

    method: str = "projection"
    extrinsic_weight: float = 1.0
    period: float = 0.01
    fingers: list[str] = dc.field(default_factory=lambda: list(FINGERS))


class ForceEstimator(ContactInputs, LeafSystem):
    """Estimates the contact forces on the object from the tactile readings.

    .. pydrake_system::
        name: ForceEstimator
        input_ports:
        - finger_forces
        - contact_points_W
        - contact_normals_W
        - in_contact
        - X_WO
        - extrinsic_points_W (when num_extrinsic > 0)
        - extrinsic_normals_W (when num_extrinsic > 0)
        output_ports:
        - estimated_forces_W
        - status

    finger_forces: (4,) each fingertip's raw normal force reading [N].
    contact_points_W: (4*3,) each fingertip's centre of pressure in W [m].
    contact_normals_W: (4*3,) each fingertip's contact normal in W, unit, into the object.
    in_contact: (4,) 1 where the finger touches, else 0.
    X_WO: the object's pose in W (RigidTransform; motion capture on hardware, the plant
        in simulation), which places its COM.
    extrinsic_points_W, extrinsic_normals_W: (3 num_extrinsic,) contacts with the
        environment (no sensor), e.g. the pivot on the table [m], normals into the object.
    estimated_forces_W: (3 (4 + num_extrinsic),) the estimated force ON the object at each
        finger (zero for a finger that does not touch or is not in the grasp), then at
        each extrinsic contact, in W [N]. It balances the object's weight exactly.
    status: (1,) a `Status`: OK; TOO_FEW_CONTACTS (fewer than two fingers touch) or
        DEGENERATE (the contacts cannot balance the weight): then the output is the raw
        readings along the normals, so that a controller does not push a lone finger
        ever harder against a zero estimate.

    The estimate is recomputed every `period` from the inputs and held in discrete state.
    Its affine map (a LinearEstimator, K and b of f = K m + b) is precomputed per contact
    configuration: an EstimatorCache rebuilds it only when the ContactSet made from the
    inputs (positions, normals, COM, ...; not the readings) differs in value from the
    last one. The cache is a memo keyed on those values, not state: the output is a
    function of the inputs alone, whatever the context and the order of evaluation.
    """

    def __init__(self, *, params: ForceEstimatorParams, object_params: ObjectParams,
                 num_extrinsic: int = 0):
        super().__init__()
        if params.method not in ESTIMATOR_METHODS:
            raise ValueError(f"ForceEstimatorParams.method must be one of {ESTIMATOR_METHODS}, "
                             f"got {params.method!r}")
        check_positive("ForceEstimatorParams", period=params.period,
                       extrinsic_weight=params.extrinsic_weight)
        object_params.check()
        if int(num_extrinsic) != num_extrinsic or num_extrinsic < 0:
            raise ValueError(f"num_extrinsic must be an integer >= 0, got {num_extrinsic!r}")
        self._params = dc.replace(params, fingers=check_fingers(
            params.fingers, name="ForceEstimatorParams.fingers"))
        self._object = dc.replace(object_params)
        self._estimators = (None if self._params.method == "raw" else EstimatorCache(
            self._params.method, extrinsic_weight=self._params.extrinsic_weight))
        n = len(FINGERS)
        self._finger_forces = self.DeclareVectorInputPort("finger_forces", n)
        self._declare_contact_inputs(int(num_extrinsic))

        forces = self.DeclareDiscreteState(3 * (n + self._num_extrinsic))
        status = self.DeclareDiscreteState(BasicVector([float(Status.TOO_FEW_CONTACTS)]))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._params.period, offset_sec=0.0,
                                                update=self._update)
        self._forces_output = self.DeclareStateOutputPort("estimated_forces_W", forces)
        self._status_output = self.DeclareStateOutputPort("status", status)

    # Port getters (and the contact inputs' from ContactInputs).
    def get_finger_forces_input_port(self): return self._finger_forces
    def get_estimated_forces_output_port(self): return self._forces_output
    def get_status_output_port(self): return self._status_output

    def estimate(self, context) -> tuple[np.ndarray, Status]:
        """The estimate from the inputs now: (estimated_forces_W, status)."""
        touching, inputs = self._read_contacts(context, self._params.fingers)
        readings = np.asarray(self._finger_forces.Eval(context))
        normals = np.reshape(inputs["normals_W"], (-1, 3))
        raw = scatter_forces(readings[touching, None] * normals[touching], touching,
                             self._num_extrinsic)
        if len(touching) < 2:
            return raw, Status.TOO_FEW_CONTACTS
        if self._params.method == "raw":
            return raw, Status.OK
        contacts = make_contact_set(finger_indices=touching, object_params=self._object,
                                    **inputs)
        try:
            estimator = self._estimators.estimator(contacts)
        except DegenerateContactsError:
            return raw, Status.DEGENERATE
        forces = estimator.estimate(readings[touching])
        return scatter_forces(forces, touching, self._num_extrinsic), Status.OK

    def _update(self, context, discrete_state):
        forces, status = self.estimate(context)
        discrete_state.get_mutable_vector(0).SetFromVector(forces)
        discrete_state.get_mutable_vector(1).SetFromVector([float(status)])
