"""AdmittanceController: fingertip force errors to desired hand joint positions."""


import dataclasses as dc

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from geodex_drake.geometry.checks import boolean, choice, positive, real
from geodex_drake.geometry.estimation import sensed_normal_projector
from geodex_drake.models.taxels import TaxelLayout
from geodex_drake.systems.common import (HandJoints, UpdatedOutputs, finger_indices,
                                         hand_and_grasp_fingers, refuse_unused)


LAWS = ("jacobian_transpose", "damped_least_squares")
ERRORS = ("full", "observable", "normal")


@dc.dataclass
class AdmittanceParams:
    """period [s]: the update period. stiffness: K of dq = K^-1 J^T e, a joint-space
    gain K = stiffness * I [N*m/rad]: one update moves the joints by J^T e / stiffness
    (law "jacobian_transpose" only).
    max_joint_speed [rad/s]: the rate limit, |dq| <= max_joint_speed * period.
    closing_force [N]: a finger of the grasp that does not touch is driven as if by this
    force error along its pad normal (+x of its fingertip frame), closing toward
    contact; 0 holds it. While fewer than two fingers of the grasp touch, the touching
    ones hold.
    law: "jacobian_transpose" (the paper's dq = K^-1 J^T e) or "damped_least_squares":
    dq = J^T (J J^T + damping^2 I)^-1 (compliance e), which moves each fingertip along
    its force error [compliance: m/N per update; damping: m] (law "damped_least_squares"
    only), where J^T e also moves it across (J J^T is not isotropic), loading friction
    that a normal-force sensor cannot see.
    error: which part of f_des - f_obs is acted on (see the controller): "normal" (the
    default), each finger's component along its sensed normal; "full", the paper's
    whole error; "observable", the part the observed force can show (ForceEstimator's
    observable_W of the force fed back).
    feedforward: also output the planned forces as joint torques, tau = J^T f_des, for
    the plant's actuation input (added to the joint PD), so that the PD does not have
    to be deflected to carry them.
    deadband [N]: each finger's error (after the projection) is shrunk by this much, to
    zero below it, so that errors the sensor cannot resolve are not integrated; 0 (the
    default) is off.
    A gain of the law not in use (stiffness under "damped_least_squares", compliance and
    damping under "jacobian_transpose") changed from its default is an error."""

    period: float = 0.01
    stiffness: float = 30.0
    max_joint_speed: float = 1.0
    closing_force: float = 0.0
    law: str = "jacobian_transpose"
    compliance: float = 0.0005
    damping: float = 0.01
    error: str = "normal"
    feedforward: bool = True
    deadband: float = 0.0

    def check(self) -> None:
        """Raises ValueError naming a field whose value the controller cannot use, or that
        its law would not use."""
        for name in ("period", "stiffness", "max_joint_speed", "compliance", "damping"):
            positive(f"AdmittanceParams.{name}", getattr(self, name))
        choice("AdmittanceParams.law", self.law, LAWS)
        choice("AdmittanceParams.error", self.error, ERRORS)
        boolean("AdmittanceParams.feedforward", self.feedforward)
        real("AdmittanceParams.deadband", self.deadband, low=0.0)
        real("AdmittanceParams.closing_force", self.closing_force, low=0.0)
        unused = ("compliance", "damping") if self.law == "jacobian_transpose" else ("stiffness",)
        refuse_unused("AdmittanceParams.", self, AdmittanceParams(),
                      f"law {self.law!r} does not use it", names=unused)


class AdmittanceController(UpdatedOutputs, LeafSystem):
    """dq = K^-1 J(q)^T e, e = P (f_des - f_obs), integrated in discrete state into the
    hand's desired joint positions, for the hand's low-level PD; with feedforward, the
    joint torques J(q)^T f_des too.

    The error acted on (params.error). A tactile fingertip reads its normal force only,
    so every observed force, the estimate as well as the raw readings, changes with the
    fingers' motion only through the normal readings. The paper's law integrates the
    whole error, P = I: a tangential error (friction the sensor cannot see) and, where
    two fingers' normals are parallel (the wrench's index and middle on one face), their
    squeeze along the face never decrease, so they wind up, moving the fingertips across
    the faces, which loads friction that nothing senses. "normal" (the default) keeps
    each finger's component along its sensed normal, P = blockdiag(n_i n_i^T), for the
    estimate and the raw readings alike: both are then compared with the desired normal
    forces, and the planned tangential forces are carried by the feed-forward torques.
    "normal" also leaves out the normal patterns the observed force cannot change
    (geometry.estimation.sensed_normal_projector of observable_W and the sensed normals:
    for the wrench's estimate, the net push across its faces, which equilibrium fixes).
    "observable" keeps the whole range of the observed force's map from the readings (for
    the estimate, the tangential parts the FE-plane couples to the readings too). Acting
    on the estimate's tangential parts turns the object in the hand as the full error
    does, so those two are kept for comparison only (docs/notes/closed_loop.md).

    hand_fingers: the hand's sensed fingers, in port order (default: the layout's,
    layout.fingers; the packaged layout's are models.taxels.FINGERS), n of them; every
    per-finger port has one slot per hand finger. fingers: the fingers of the grasp,
    driven by force error (default: all of hand_fingers). layout: the TaxelLayout whose
    fingertip_frames name each finger's fingertip frame (default TaxelLayout.load()),
    looked up in hand_model_instance (default the plant's models.robot.HAND).
    force_feedback False is the
    control condition (feedback "none"): the controller acts on no force error, closes
    no finger and outputs no feed-forward torque, so the hand holds its desired
    positions and follows hand_reference_state; the params are kept as given (the same
    scenario runs with force feedback on).

    .. pydrake_system::
        name: AdmittanceController
        input_ports:
        - desired_forces_W
        - observed_forces_W
        - in_contact
        - plant_state
        - hand_reference_state (optional)
        - observable_W (for error "normal" and "observable")
        - contact_normals_W (for error "normal")
        - hold (optional)
        output_ports:
        - hand_desired_state
        - hand_position_command
        - hand_actuation

    desired_forces_W, observed_forces_W: (3 n,) forces ON the object at each finger in W
        [N] (the finger part of the planner's and the estimator's outputs, without the
        extrinsic contacts). The observed force is the estimate, or the raw readings for
        the baseline.
    in_contact: (n,) 1 where the finger touches.
    plant_state: the plant's full state [q; v] (plant.get_state_output_port()); the
        Jacobians need the arm's configuration as well as the hand's.
    hand_reference_state: (2 n_hand,) [q_ref; v_ref], a planned motion of the hand's
        joints (e.g. the fingers' part of a pivot) [rad, rad/s]; optional. When
        connected, each update also moves q_d by v_ref * period, and v_d = v_ref.
    observable_W: (3 n * 3 n,) row-major, the projector onto what the fed-back force can
        show (ForceEstimator.observable_W of the estimator fed back; for the raw readings,
        each normal's): P itself for "observable", its sensed-normal part for "normal".
        Not used with "full".
    contact_normals_W: (3 n,) the sensed unit normals (tactile_sensor.contact_normals_W),
        for "normal".
    hold: (1,) optional; > 0.5 (an input went stale, StaleInputs): the update keeps q_d
        and the feed-forward torques are zero, so the hand holds its positions and commands
        no force until it is 0.5 or less again.
    hand_desired_state: (2 n_hand,) [q_d; v_d] in the hand's actuator order, for
        plant.get_desired_state_input_port(hand) [rad, rad/s]; v_d = 0 without a
        reference.
    hand_position_command: (n_hand,) q_d alone [rad]: the robot interface's hand command
        (the Allegro's PD has no velocity reference).
    hand_actuation: (n_hand,) the feed-forward joint torques sum_i J_i^T f_des,i over
        the touching fingers of the grasp once two touch (zero before, and with
        params.feedforward off), in the hand's actuator order, for
        plant.get_actuation_input_port(hand) [N*m]; held between updates.

    J is the translational Jacobian of each fingertip frame origin, in W, with respect to
    the hand's joint velocities; the feed-forward applies f_des there, at most the skin's
    radius (12 mm) from the contact, and the moment it leaves out is the PD's and the
    force loop's to carry. A force error e (the finger should push harder along e) moves
    the fingertip along J J^T e / K. Each update is rate limited, then q_d is
    clamped to the joint limits.

    q_d starts at the plant's measured hand positions (plant_state): at the Simulator's
    initialization (an initialization event), or at the first update of a context that
    was not initialized, so the grasp may be set in the plant's context, in its default
    positions or after SetRandomContext, in any order; SetDesiredPositions sets another
    start (kept by the initialization). Before the first update the outputs give what
    that update would (UpdatedOutputs). This system keeps a scratch plant context for the
    Jacobians, so it supports only one context at a time.
    """

    def __init__(self, plant, *, params: AdmittanceParams, fingers=None, hand_fingers=None,
                 layout: TaxelLayout | None = None, hand_model_instance=None,
                 force_feedback: bool = True):
        super().__init__()
        params.check()
        self._params = dc.replace(params)
        layout = TaxelLayout.load() if layout is None else layout
        if not isinstance(layout, TaxelLayout):
            raise ValueError(f"layout must be a TaxelLayout, got {type(layout).__name__}")
        hand_fingers, self._fingers = hand_and_grasp_fingers(
            layout.fingers if hand_fingers is None else hand_fingers, fingers)
        self._force_feedback = boolean("force_feedback", force_feedback)
        self._plant = plant
        joints = HandJoints(plant, hand_model_instance)
        self._finger_indices = finger_indices(self._fingers, hand_fingers)
        self._frames = [plant.GetFrameByName(layout.frame_name(f), joints.instance)
                        for f in self._fingers]
        self._q_indices, self._v_indices = joints.q_indices, joints.v_indices
        self._lower, self._upper = joints.lower, joints.upper
        self._scratch_plant_context = plant.CreateDefaultContext()
        default_q = plant.GetPositions(self._scratch_plant_context)[self._q_indices]
        n_hand = len(joints)
        n = self._num_fingers = len(hand_fingers)

        self._desired_forces = self.DeclareVectorInputPort("desired_forces_W", 3 * n)
        self._observed_forces = self.DeclareVectorInputPort("observed_forces_W", 3 * n)
        self._in_contact = self.DeclareVectorInputPort("in_contact", n)
        self._plant_state = self.DeclareVectorInputPort(
            "plant_state", plant.num_positions() + plant.num_velocities())
        self._reference = self.DeclareVectorInputPort("hand_reference_state", 2 * n_hand)
        self._observable = self.DeclareVectorInputPort("observable_W", (3 * n) ** 2)
        self._normals = self.DeclareVectorInputPort("contact_normals_W", 3 * n)
        self._hold = self.DeclareVectorInputPort("hold", 1)
        self._n_hand = n_hand
        # The state is the desired state [q_d; v_d] (v_d = 0 without a reference); q_d
        # holds the plant's default positions until it starts (_started 1: the measured
        # positions, or SetDesiredPositions').
        self._desired_state = self.DeclareDiscreteState(np.r_[default_q, np.zeros(n_hand)])
        self._actuation_state = self.DeclareDiscreteState(n_hand)
        self._started = self.DeclareDiscreteState(1)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self._declare_update(self._params.period, self._update)
        self._output = self._declare_state_output("hand_desired_state", self._desired_state)
        self._position_command = self.DeclareVectorOutputPort(
            "hand_position_command", n_hand, lambda context, output: output.SetFromVector(
                self._held(context, self._desired_state)[:n_hand]),
            prerequisites_of_calc={self.all_sources_ticket()})
        self._actuation = self._declare_state_output("hand_actuation", self._actuation_state)

    # Port getters.
    def get_desired_forces_input_port(self): return self._desired_forces
    def get_observed_forces_input_port(self): return self._observed_forces
    def get_in_contact_input_port(self): return self._in_contact
    def get_plant_state_input_port(self): return self._plant_state
    def get_hand_reference_state_input_port(self): return self._reference
    def get_observable_input_port(self): return self._observable
    def get_contact_normals_input_port(self): return self._normals
    def get_hold_input_port(self): return self._hold
    def get_hand_desired_state_output_port(self): return self._output
    def get_hand_position_command_output_port(self): return self._position_command
    def get_hand_actuation_output_port(self): return self._actuation

    @property
    def params(self) -> AdmittanceParams:
        """A copy of the parameters it was built with."""
        return dc.replace(self._params)

    @property
    def force_feedback(self) -> bool:
        """False for the control condition (feedback "none"): no force error is acted on."""
        return self._force_feedback

    def SetDesiredPositions(self, context, q_d) -> None:
        """Sets the state q_d (the hand's joint positions in actuator order) [rad], the
        start the next update integrates from (the initialization keeps it)."""
        q_d = np.asarray(q_d, dtype=float)
        if q_d.shape != self._lower.shape:
            raise ValueError(f"q_d must have {len(self._lower)} entries, got shape {q_d.shape}")
        context.get_mutable_discrete_state(self._desired_state).SetFromVector(
            np.r_[q_d, np.zeros(self._n_hand)])
        context.get_mutable_discrete_state(self._started).SetFromVector([1.0])

    def desired_positions(self, context) -> np.ndarray:
        """The q_d the next update integrates from [rad], in actuator order: the state once
        the controller has started (initialized, updated or SetDesiredPositions), before
        that the plant's measured hand positions (plant_state)."""
        if context.get_discrete_state(self._started).GetAtIndex(0) > 0.5:
            return context.get_discrete_state(self._desired_state).value()[:self._n_hand].copy()
        return np.asarray(self._plant_state.Eval(context))[self._q_indices]

    def _initialize(self, context, discrete_state):
        """q_d from the measured hand positions, unless SetDesiredPositions set it."""
        discrete_state.get_mutable_vector(self._desired_state).SetFromVector(
            np.r_[self.desired_positions(context), np.zeros(self._n_hand)])
        discrete_state.get_mutable_vector(self._started).SetFromVector([1.0])

    def joint_step(self, context) -> np.ndarray:
        """The joint step of the control law (K^-1 J^T e by default) for the inputs now,
        before rate limiting and clamping [rad]."""
        return self._control(context)[0]

    def _control(self, context):
        """(the joint step [rad], the feed-forward torques J^T f_des [N*m]) for the inputs
        now, in actuator order; zero without force feedback."""
        if not self._force_feedback:
            return np.zeros(len(self._v_indices)), np.zeros(len(self._v_indices))
        x = self._plant_state.Eval(context)
        self._plant.SetPositionsAndVelocities(self._scratch_plant_context, x)
        desired = np.reshape(self._desired_forces.Eval(context), (-1, 3))
        error = desired - np.reshape(self._observed_forces.Eval(context), (-1, 3))
        touching = np.asarray(self._in_contact.Eval(context)) > 0.5
        if self._params.error != "full":
            if not self._observable.HasValue(context):
                raise RuntimeError(f"AdmittanceController: error {self._params.error!r} needs "
                                   f"the observable_W input (ForceEstimator.observable_W; "
                                   f"error 'full' does not)")
            n = self._num_fingers
            P = np.reshape(self._observable.Eval(context), (3 * n, 3 * n))
            if self._params.error == "normal":
                if not self._normals.HasValue(context):
                    raise RuntimeError("AdmittanceController: error 'normal' needs the "
                                       "contact_normals_W input (the sensed normals)")
                P = sensed_normal_projector(P, self._normals.Eval(context), touching)
            error = (P @ error[:n].reshape(-1)).reshape(n, 3)
        if self._params.deadband > 0:  # shrink each finger's error by the deadband [N]
            size = np.linalg.norm(error, axis=1, keepdims=True)
            error = error * np.maximum(0.0, 1.0 - self._params.deadband
                                       / np.maximum(size, 1e-12))
        world = self._plant.world_frame()
        step = np.zeros(len(self._v_indices))
        tau = np.zeros(len(self._v_indices))
        # Force control starts when two fingers of the grasp touch; until then a lone
        # touching finger holds (pushing alone, it would shove the object away).
        grasping = np.count_nonzero(touching[self._finger_indices]) >= 2
        for finger, frame in zip(self._finger_indices, self._frames):
            if touching[finger]:
                if not grasping:
                    continue
                e = error[finger]
                feed = desired[finger]
            elif self._params.closing_force > 0:
                R_WF = frame.CalcRotationMatrixInWorld(self._scratch_plant_context)
                e = self._params.closing_force * R_WF.col(0)
                feed = np.zeros(3)
            else:
                continue
            J = self._plant.CalcJacobianTranslationalVelocity(
                self._scratch_plant_context, JacobianWrtVariable.kV, frame, np.zeros(3),
                world, world)[:, self._v_indices]
            step += self._finger_step(J, e)
            tau += J.T @ feed
        return step, tau

    def _finger_step(self, J, e) -> np.ndarray:
        """One finger's joint step for force error e [N] with its Jacobian J (3 x n_hand)."""
        p = self._params
        if p.law == "jacobian_transpose":
            return J.T @ e / p.stiffness
        JJ = J @ J.T + p.damping ** 2 * np.eye(3)
        return J.T @ np.linalg.solve(JJ, p.compliance * e)

    def holding(self, context) -> bool:
        """True while the hold input (connected) is above 0.5."""
        return self._hold.HasValue(context) and self._hold.Eval(context)[0] > 0.5

    def _update(self, context, discrete_state):
        if self.holding(context):
            discrete_state.get_mutable_vector(self._desired_state).SetFromVector(
                np.r_[self.desired_positions(context), np.zeros(self._n_hand)])
            discrete_state.get_mutable_vector(self._actuation_state).SetFromVector(
                np.zeros(self._n_hand))
            discrete_state.get_mutable_vector(self._started).SetFromVector([1.0])
            return
        step_limit = self._params.max_joint_speed * self._params.period
        step, tau = self._control(context)
        dq = np.clip(step, -step_limit, step_limit)
        v_d = np.zeros(self._n_hand)
        if self._reference.HasValue(context):
            v_d = np.asarray(self._reference.Eval(context))[self._n_hand:]
            dq = dq + v_d * self._params.period
        q_d = np.clip(self.desired_positions(context) + dq, self._lower, self._upper)
        discrete_state.get_mutable_vector(self._desired_state).SetFromVector(np.r_[q_d, v_d])
        discrete_state.get_mutable_vector(self._actuation_state).SetFromVector(
            tau if self._params.feedforward else np.zeros_like(tau))
        discrete_state.get_mutable_vector(self._started).SetFromVector([1.0])
