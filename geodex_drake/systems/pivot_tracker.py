"""PivotTracker: the object's angle about its pivot, tracked through the fingers' forces."""

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from geodex_drake.geometry.pivot import PivotReference, turning_forces
from geodex_drake.geometry.checks import positive, real
from geodex_drake.systems.common import (UpdatedOutputs, hand_and_grasp_fingers, refuse_unused,
                                         touching_fingers)


@dc.dataclass
class PivotTrackingParams:
    """gain [N*m/rad] and damping [N*m*s/rad]: the torque about the pivot axis asked of
    the fingers, gain (theta_ref - theta) + damping (omega_ref - omega); both 0 (the
    default) is off (`enabled` False), and the station adds no tracker. max_force [N]: the
    largest force a finger is asked for on top of the plan (the torque is scaled down to
    keep to it). period [s]: the update period; omega is the angle's change over one
    period. With the tracker off, max_force and period must keep their defaults (check():
    nothing would use them)."""

    gain: float = 0.0
    damping: float = 0.0
    max_force: float = 1.0
    period: float = 0.01

    @property
    def enabled(self) -> bool:
        """True when the tracker acts: gain or damping > 0."""
        return self.gain > 0 or self.damping > 0

    def check(self) -> None:
        """Raises ValueError naming a field whose value the tracker cannot use, or that it
        would ignore (max_force or period changed while gain and damping are 0)."""
        for name in ("gain", "damping"):
            real(f"PivotTrackingParams.{name}", getattr(self, name), low=0.0)
        for name in ("max_force", "period"):
            positive(f"PivotTrackingParams.{name}", getattr(self, name))
        if not self.enabled:
            refuse_unused("PivotTrackingParams.", self, PivotTrackingParams(),
                          "the tracker is off (gain and damping 0)")


class PivotTracker(UpdatedOutputs, LeafSystem):
    """Adds to the planned forces the finger forces that turn the object toward its
    reference angle: the plan holds the object in equilibrium at the reference, and says
    nothing of where the object is; this closes the loop on the angle (the object's pose,
    motion capture on hardware) through the force controller. With force feedback off
    the controller uses no desired force, so a station without force control has no
    tracking either.

    Each update: theta, the object's angle about the pivot axis (pivot.object_angle);
    torque tau = gain (theta_ref - theta) + damping (omega_ref - omega), theta_ref and
    omega_ref from pivot.angle; the correction, geometry.pivot.turning_forces of tau at the
    touching fingers' contact points about the axis through the pivot point (on the
    object, where X_WO puts it), scaled so that no finger's exceeds max_force, then
    raised along a finger's sensed normal where it would take that finger's desired normal
    force below `min_force` [N] (the planner's, which the turn would otherwise take from
    the finger opposite the push, which can then lose contact); zero while fewer than two grasp
    fingers touch. The correction is not planned robustly: the plan's friction margin is
    what it uses up (max_force bounds it).

    .. pydrake_system::
        name: PivotTracker
        input_ports:
        - desired_forces_W
        - X_WO
        - contact_points_W
        - contact_normals_W
        - in_contact
        output_ports:
        - desired_forces_W
        - correction_W

    The per-finger ports have one slot per finger of hand_fingers (the hand's sensed
    fingers in port order, n of them; default models.taxels.FINGERS); `fingers` (the
    grasp's, default all of hand_fingers) are the ones that turn the object.

    desired_forces_W (input): (3 (n + E),) the planned forces ON the object in W [N],
        fingers first (ForcePlanner.desired_forces_W).
    X_WO: abstract RigidTransform, the object's pose (BodyPoseSelector).
    contact_points_W: (3 n,) the fingers' contact points in W [m] (the tactile sensor's).
    contact_normals_W: (3 n,) the fingers' unit contact normals in W, into the object.
    in_contact: (n,) 1 where a finger touches.
    desired_forces_W (output): the input with the correction added at the fingers [N].
    correction_W: (3 n,) the correction at each finger in W [N], held between updates
        (before the first update, what that update would give: UpdatedOutputs).
    """

    def __init__(self, *, pivot: PivotReference, X_WO0: RigidTransform, params: PivotTrackingParams,
                 fingers=None, num_extrinsic: int = 0, min_force: float = 0.0,
                 hand_fingers=None):
        super().__init__()
        params.check()
        self._min_force = real("min_force", min_force, low=0.0)
        self._pivot, self._params = pivot, dc.replace(params)
        self._R_WO0 = X_WO0.rotation().matrix()
        self._p_OP = np.asarray(pivot.point_O, dtype=float)
        self._axis = pivot.unit_axis_W
        self._hand_fingers, self._fingers = hand_and_grasp_fingers(hand_fingers, fingers)
        n = len(self._hand_fingers)
        size = 3 * (n + int(num_extrinsic))
        self._desired = self.DeclareVectorInputPort("desired_forces_W", size)
        self._pose = self.DeclareAbstractInputPort("X_WO", AbstractValue.Make(RigidTransform()))
        self._points = self.DeclareVectorInputPort("contact_points_W", 3 * n)
        self._normals = self.DeclareVectorInputPort("contact_normals_W", 3 * n)
        self._in_contact = self.DeclareVectorInputPort("in_contact", n)
        correction = self._correction = self.DeclareDiscreteState(3 * n)
        self._angle = self.DeclareDiscreteState(2)  # [theta (rad), 1 once measured]
        self._declare_update(params.period, self._update)
        self._output = self.DeclareVectorOutputPort("desired_forces_W", size, self._calc,
                                                    prerequisites_of_calc={
                                                        self.all_sources_ticket()})
        self._correction_output = self._declare_state_output("correction_W", correction)

    def get_desired_forces_input_port(self): return self._desired
    def get_X_WO_input_port(self): return self._pose
    def get_contact_points_input_port(self): return self._points
    def get_contact_normals_input_port(self): return self._normals
    def get_in_contact_input_port(self): return self._in_contact
    def get_desired_forces_output_port(self): return self._output
    def get_correction_output_port(self): return self._correction_output

    def _update(self, context, state):
        X_WO = self._pose.Eval(context)
        theta = float(np.radians(self._pivot.object_angle(self._R_WO0,
                                                          X_WO.rotation().matrix())[0]))
        last, measured = context.get_discrete_state(self._angle).value()
        period, t = self._params.period, context.get_time()
        omega = (theta - last) / period if measured else 0.0
        reference = np.radians(self._pivot.angle([t, t + period]))
        torque = (self._params.gain * (reference[0] - theta)
                  + self._params.damping * ((reference[1] - reference[0]) / period - omega))
        correction = np.zeros((len(self._hand_fingers), 3))
        touching = touching_fingers(self._in_contact.Eval(context), self._fingers,
                                    self._hand_fingers)
        if len(touching) >= 2 and torque != 0.0:
            points = np.reshape(self._points.Eval(context), (-1, 3))[touching]
            try:
                forces = turning_forces(points, X_WO @ self._p_OP, self._axis, torque)
            except ValueError:  # the contacts on the axis: nothing turns the object
                forces = np.zeros_like(points)
            largest = float(np.max(np.linalg.norm(forces, axis=1)))
            if largest > 0:
                correction[touching] = forces * min(1.0, self._params.max_force / largest)
            normals = np.reshape(self._normals.Eval(context), (-1, 3))[touching]
            planned = np.reshape(self._desired.Eval(context), (-1, 3))[touching]
            shortfall = self._min_force - np.einsum(
                "ij,ij->i", normals, planned + correction[touching])
            correction[touching] += np.maximum(shortfall, 0.0)[:, None] * normals
        state.get_mutable_vector(self._correction).SetFromVector(correction.ravel())
        state.get_mutable_vector(self._angle).SetFromVector([theta, 1.0])

    def _calc(self, context, output):
        forces = np.array(self._desired.Eval(context))
        forces[:3 * len(self._hand_fingers)] += self._held(context, self._correction)
        output.SetFromVector(forces)
