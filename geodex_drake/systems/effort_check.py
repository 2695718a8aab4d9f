"""EffortCheck: flags the tactile readings that the fingers' joint effort shows to be low."""

import dataclasses as dc

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from geodex_drake.models.taxels import TaxelLayout
from geodex_drake.sensing import effort_contact_force, understated_readings
from geodex_drake.geometry.checks import boolean, positive, real
from geodex_drake.systems.common import (HandJoints, UpdatedOutputs, finger_indices,
                                         hand_and_grasp_fingers)


@dc.dataclass
class EffortCheckParams:
    """enabled: the station adds the check, feeds its lower_bound_fingers to the
    estimators' `saturated` input and its in_contact to every system (default off: the
    sensor's flags alone). margin [N]: how far below the effort's normal force a reading
    must be to be doubted; 1.5 N is three times the planner's sigma (0.5 N), a reading
    error the sensor model does not allow for. joint_limit_clearance [rad]: a joint this
    close to a limit is left out (the limit carries part of its torque; Drake's limits
    act at the limit, and the wrench's thumb rests 1.5 mrad from its first joint's upper
    limit while its last joint sits 10 mrad from its lower one, free).
    min_singular_value [m]: the free joints' J^T must have
    singular values of at least this for the effort to determine the force. period [s]:
    the update period."""

    enabled: bool = False
    margin: float = 1.5
    joint_limit_clearance: float = 0.005
    min_singular_value: float = 1e-3
    period: float = 0.01

    def check(self) -> None:
        """Raises ValueError naming a field whose value the check cannot use."""
        boolean("EffortCheckParams.enabled", self.enabled)
        real("EffortCheckParams.joint_limit_clearance", self.joint_limit_clearance, low=0.0)
        for name in ("margin", "min_singular_value", "period"):
            positive(f"EffortCheckParams.{name}", getattr(self, name))


class EffortCheck(UpdatedOutputs, LeafSystem):
    """Which fingertip readings are lower bounds of their normal force: those the sensor
    flags as saturated, and those more than params.margin below the normal force the
    finger's joint effort implies (sensing.effort: J^T f = tau by least squares over the
    joints away from their limits, quasi-static). The paper's failures were readings that
    stayed at a level "despite the torque applied by the finger joint"; a fingertip whose
    loaded taxels are dead stalls below its saturation level, where the sensor cannot tell,
    or reads nothing at all while it pushes: such a grasp finger touches (`in_contact`),
    and its reading, zero, is a lower bound too.

    .. pydrake_system::
        name: EffortCheck
        input_ports:
        - plant_state
        - hand_actuation
        - finger_forces
        - contact_normals_W
        - in_contact
        - saturated (optional)
        output_ports:
        - lower_bound_fingers
        - understated
        - effort_normal_forces
        - in_contact

    The per-finger ports have one slot per finger of hand_fingers (the hand's sensed
    fingers in port order, n of them; default the layout's, layout.fingers: the packaged
    layout's are models.taxels.FINGERS); `fingers` (default: all of hand_fingers) are the
    grasp's, the ones checked. The fingertip frames are the layout's fingertip_frames
    (default TaxelLayout.load()), in hand_model_instance (default the plant's
    models.robot.HAND).

    plant_state: the plant's [q; v] (plant.get_state_output_port()), for the Jacobians
        and gravity.
    hand_actuation: (n_hand,) the torques the hand's actuators apply, PD included
        (plant.get_net_actuation_output_port(hand)), in actuator order [N*m]; on hardware,
        the commanded torques.
    finger_forces: (n,) the fingertips' normal-force readings [N].
    contact_normals_W: (3 n,) the sensed unit normals, into the object (the pad normal
        where the fingertip reads nothing: TactileSensorModel.contact_normals_W).
    in_contact: (n,) 1 where the fingertip reads a contact (the sensor's).
    saturated: (n,) the sensor's saturation flags (TactileSensorModel.saturated);
        optional, unconnected none.
    lower_bound_fingers: (n,) 1 for a grasp finger that touches (`in_contact` below) and is
        saturated or understated, else 0: the ForceEstimator's `saturated` input.
    understated: (n,) 1 for a grasp finger whose reading is more than margin below its
        effort's normal force.
    effort_normal_forces: (n,) n_i . f_i of the effort's force along the sensed normal [N];
        0 where it is not determined (not in the grasp, fewer than three free joints).
    in_contact: (n,) the sensor's in_contact, and 1 for an understated grasp finger (a
        blind contact): the station gives it to the estimators, the planner and the
        controller in place of the sensor's. A blind fingertip's contact point is the
        sensor's, its frame's origin (the skin's radius, 12 mm, inside the true contact).

    The fingertip point is the fingertip frame's origin (the feed-forward's, at most the
    skin's radius from the contact). The effort's part (understated, effort_normal_forces)
    is held in discrete state, updated every period (before the first update, what that
    update would give: UpdatedOutputs); lower_bound_fingers and in_contact combine it with
    the sensor's in_contact and saturated inputs as they are, so the sensor's own flags
    pass without delay. This system keeps a scratch plant context, so
    it supports one context at a time.
    """

    def __init__(self, plant, *, params: EffortCheckParams, fingers=None, hand_fingers=None,
                 layout: TaxelLayout | None = None, hand_model_instance=None):
        super().__init__()
        params.check()
        self._params = dc.replace(params)
        layout = TaxelLayout.load() if layout is None else layout
        if not isinstance(layout, TaxelLayout):
            raise ValueError(f"layout must be a TaxelLayout, got {type(layout).__name__}")
        self._hand_fingers, self._fingers = hand_and_grasp_fingers(
            layout.fingers if hand_fingers is None else hand_fingers, fingers)
        self._plant = plant
        joints = self._joints = HandJoints(plant, hand_model_instance)
        self._frames = {f: plant.GetFrameByName(layout.frame_name(f), joints.instance)
                        for f in self._fingers}
        # Each finger's own joints (their place in actuator order): those that move its
        # fingertip, from the kinematic tree.
        self._finger_joints = {}
        for f, frame in self._frames.items():
            tip = frame.body().index()
            self._finger_joints[f] = np.array([
                k for k, index in enumerate(joints.joint_indices)
                if tip in plant.GetBodiesKinematicallyAffectedBy([index])])
        self._context = plant.CreateDefaultContext()
        n = len(self._hand_fingers)
        self._plant_state = self.DeclareVectorInputPort(
            "plant_state", plant.num_positions() + plant.num_velocities())
        self._actuation = self.DeclareVectorInputPort("hand_actuation", len(joints))
        self._readings = self.DeclareVectorInputPort("finger_forces", n)
        self._normals = self.DeclareVectorInputPort("contact_normals_W", 3 * n)
        self._in_contact = self.DeclareVectorInputPort("in_contact", n)
        self._saturated = self.DeclareVectorInputPort("saturated", n)
        # The state: [understated; effort normal forces], what the effort says.
        self._state = self.DeclareDiscreteState(2 * n)
        self._declare_update(self._params.period, self._update)
        self._grasp = np.isin(np.arange(n), finger_indices(self._fingers, self._hand_fingers))
        for name, calc in (
                ("lower_bound_fingers", lambda c: self._flags(c, self._effort_part(c))[0]),
                ("understated", lambda c: self._effort_part(c)),
                ("effort_normal_forces", lambda c: self._effort_part(c, effort=True)),
                ("in_contact", lambda c: self._flags(c, self._effort_part(c))[1])):
            self.DeclareVectorOutputPort(
                name, n, lambda context, output, calc=calc: output.SetFromVector(calc(context)),
                prerequisites_of_calc={self.all_sources_ticket()})

    def get_plant_state_input_port(self): return self._plant_state
    def get_hand_actuation_input_port(self): return self._actuation
    def get_finger_forces_input_port(self): return self._readings
    def get_contact_normals_input_port(self): return self._normals
    def get_in_contact_input_port(self): return self._in_contact
    def get_saturated_input_port(self): return self._saturated
    def get_lower_bound_fingers_output_port(self): return self.GetOutputPort("lower_bound_fingers")
    def get_understated_output_port(self): return self.GetOutputPort("understated")
    def get_effort_normal_forces_output_port(self):
        return self.GetOutputPort("effort_normal_forces")
    def get_in_contact_output_port(self): return self.GetOutputPort("in_contact")

    def check(self, context) -> tuple:
        """The outputs (lower_bound_fingers, understated, effort_normal_forces, in_contact),
        (n,) each, from the inputs now (the outputs hold the effort's part from the last
        update, and combine it with the sensor's inputs as they are)."""
        understated, effort = self._effort(context)
        lower, touching = self._flags(context, understated)
        return lower, understated, effort, touching

    def _effort(self, context):
        """(understated, effort normal forces) (n,) each from the inputs now."""
        n = len(self._hand_fingers)
        plant, scratch = self._plant, self._context
        plant.SetPositionsAndVelocities(scratch, self._plant_state.Eval(context))
        tau = (np.asarray(self._actuation.Eval(context))
               + plant.CalcGravityGeneralizedForces(scratch)[self._joints.v_indices])
        q = plant.GetPositions(scratch)[self._joints.q_indices]
        clearance = self._params.joint_limit_clearance
        free = (q - self._joints.lower > clearance) & (self._joints.upper - q > clearance)
        normals = np.reshape(self._normals.Eval(context), (n, 3))
        readings = np.asarray(self._readings.Eval(context), dtype=float)
        effort, known = np.zeros(n), np.zeros(n, dtype=bool)
        world = plant.world_frame()
        for i in np.flatnonzero(self._grasp):
            J = plant.CalcJacobianTranslationalVelocity(
                scratch, JacobianWrtVariable.kV, self._frames[self._hand_fingers[i]],
                np.zeros(3), world, world)[:, self._joints.v_indices]
            joints = self._finger_joints[self._hand_fingers[i]]
            force = effort_contact_force(J[:, joints], tau[joints], free[joints],
                                         min_singular_value=self._params.min_singular_value)
            if force is not None:
                effort[i], known[i] = normals[i] @ force, True
        understated = understated_readings(readings, effort, known, self._params.margin)
        return understated.astype(float), effort

    def _effort_part(self, context, effort=False) -> np.ndarray:
        """The state's understated flags (or, with effort, normal forces), as held or as
        the first update gives them."""
        n = len(self._hand_fingers)
        value = self._held(context, self._state)
        return value[n:].copy() if effort else value[:n].copy()

    def _flags(self, context, understated) -> tuple[np.ndarray, np.ndarray]:
        """(lower_bound_fingers, in_contact) (n,) each: the sensor's flags now and these
        understated ones (n,)."""
        doubted = np.asarray(understated) > 0.5
        touching = (np.asarray(self._in_contact.Eval(context)) > 0.5) | doubted
        lower = doubted.copy()
        if self._saturated.HasValue(context):
            lower |= touching & (np.asarray(self._saturated.Eval(context)) > 0.5)
        return (lower & self._grasp).astype(float), touching.astype(float)

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate(self._effort(context)))
