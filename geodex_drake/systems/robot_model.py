"""RobotModelState: the state of the controller's plant model, from what the robot measures
(its joint states) and motion capture (the object's pose)."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import LeafSystem


class RobotModelState(LeafSystem):
    """[q; v] of the controller's MultibodyPlant model, assembled from the hand's and the
    arm's measured joint states and the object's measured pose: what the controller's
    systems read as "plant_state" (the fingertips' kinematics and Jacobians), in place of
    the simulated plant's true state, which a controller on hardware never has.

    .. pydrake_system::
        name: RobotModelState
        input_ports:
        - hand_state
        - arm_state (with an arm)
        - object_pose
        output_ports:
        - state

    hand_state: 2 n_hand [q; v] of hand_model_instance, in the plant's order of that
    instance (plant.GetPositionsAndVelocities(context, hand_model_instance)) [rad, rad/s].
    arm_state: 2 n_arm [q; v] of arm_model_instance, declared only when it is given.
    object_pose: abstract RigidTransform X_WO of object_body: a free body's pose, its
    velocity taken as zero (motion capture measures poses); an object welded or jointed to
    something else keeps its default positions (the systems read X_WO from the pose itself).
    Every other position is the plant's default (welded or fixed parts). state: the plant's
    [q; v].
    """

    def __init__(self, plant, *, hand_model_instance, object_body, arm_model_instance=None):
        super().__init__()
        self._free_object = object_body.is_floating_base_body()
        self._plant = plant
        self._hand = hand_model_instance
        self._arm = arm_model_instance
        self._object = object_body
        self._scratch = plant.CreateDefaultContext()
        self._hand_state = self.DeclareVectorInputPort(
            "hand_state", plant.num_multibody_states(self._hand))
        self._arm_state = (None if self._arm is None else self.DeclareVectorInputPort(
            "arm_state", plant.num_multibody_states(self._arm)))
        self._pose = self.DeclareAbstractInputPort("object_pose",
                                                   AbstractValue.Make(RigidTransform()))
        self._state = self.DeclareVectorOutputPort(
            "state", plant.num_positions() + plant.num_velocities(), self._calc)

    def get_hand_state_input_port(self): return self._hand_state
    def get_arm_state_input_port(self): return self._arm_state
    def get_object_pose_input_port(self): return self._pose
    def get_state_output_port(self): return self._state

    def _calc(self, context, output):
        plant, scratch = self._plant, self._scratch
        plant.SetPositionsAndVelocities(scratch, self._hand, self._hand_state.Eval(context))
        if self._arm is not None:
            plant.SetPositionsAndVelocities(scratch, self._arm, self._arm_state.Eval(context))
        if self._free_object:
            plant.SetFreeBodyPose(scratch, self._object, self._pose.Eval(context))
            plant.SetFreeBodySpatialVelocity(scratch, self._object,
                                             SpatialVelocity(w=np.zeros(3), v=np.zeros(3)))
        output.SetFromVector(plant.GetPositionsAndVelocities(scratch))

