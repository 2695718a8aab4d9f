"""The station's motion, planned once from the scenario by inverse kinematics: the grasp
positions, the arm's trajectory (none without an arm) and, for a pivot, the fingers'
reference and the planned contacts.

    motion = PlanStationMotion(scenario)
    diagram = MakeStation(scenario, motion=motion)   # (MakeStation plans it if not given)

Each step gets the part of the scenario it needs (GraspSpec, ArmMotion, PivotSpec, and
the robot's names, RobotSpec); the inverse kinematics runs on a copy of the scenario's
plant with its SceneGraph, so that the grasp can keep the hand's links clear of the object
and the table. With no arm (robot.arm null: the hand welded in place) only the hand's
joints move in the grasp's IK and there is no arm trajectory.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
from pydrake.solvers import Solve
from pydrake.systems.framework import DiagramBuilder
from pydrake.trajectories import PiecewisePolynomial

from geodex_drake.geometry.pivot import TABLE_NORMAL_W, PivotReference
from geodex_drake.geometry.planned import PlannedContacts
from geodex_drake.models import AddGeodexPlant
from geodex_drake.models.taxels import TaxelLayout
from geodex_drake.station.grasping import InverseKinematicsError, SolveGrasp
from geodex_drake.station.scenario import ArmMotion, GraspSpec, PivotSpec, RobotSpec, Scenario


@dc.dataclass(frozen=True, eq=False)
class StationMotion:
    """What the station follows, planned before it is built.

    q0: (nq,) the plant's positions at the start: the object where the models put it,
        the arm and the hand at the grasp [m, rad; quaternions for free bodies].
    arm_trajectory: the arm's joint positions over time [rad, s], in the arm's actuator
        order (its desired-state input port), starting at q0's; None without an arm.
    hand_reference: for a pivot, the hand's joint positions over time [rad, s] in the
        hand's actuator order, which keep the grasp's contacts on the turning object (the
        admittance controller's reference); None otherwise.
    planned_contacts: for a pivot, the contacts along the reference turn, in W (the force
        planner's trajectory); None otherwise.
    """

    q0: np.ndarray
    arm_trajectory: PiecewisePolynomial | None
    hand_reference: PiecewisePolynomial | None = None
    planned_contacts: PlannedContacts | None = None

    def __post_init__(self):
        q0 = np.array(self.q0, dtype=float)
        if q0.ndim != 1 or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be a finite vector, got {self.q0!r}")
        q0.setflags(write=False)
        object.__setattr__(self, "q0", q0)


def PlanStationMotion(scenario: Scenario, *, checked: bool = False) -> StationMotion:
    """The motion of `scenario`: the grasp (grasp), then the arm's trajectory (arm_motion;
    none without an arm, scenario.robot.arm null), or for a pivot the turn (pivot) with
    the fingers' reference and the planned contacts. The robot's parts are looked up by
    scenario.robot's names, its fingertips by its layout. Raises InverseKinematicsError
    when no grasp or arm motion is found, and ValueError for a scenario that cannot run
    (Scenario.check; skipped when `checked`: the caller, e.g. MakeStation, has just
    checked it)."""
    if not checked:
        scenario.check()
    robot, pivot = scenario.robot, scenario.pivot
    ik = _IkPlant.build(scenario.plant_config, scenario.directives, scenario.object, robot)
    q0 = _grasp_positions(ik, scenario.grasp)
    if pivot is None:
        arm = None if robot.arm is None else _arm_trajectory(ik, q0, scenario.arm_motion)
        return StationMotion(q0=q0, arm_trajectory=arm)
    arm, hand, planned = _pivot_motion(ik, q0, scenario.grasp, pivot,
                                       com_O=scenario.object_params.com)
    return StationMotion(q0=q0, arm_trajectory=arm, hand_reference=hand,
                         planned_contacts=planned)


def GetObjectBody(plant, name: str):
    """The body `name` of plant; ValueError if the scenario's models have none."""
    if not plant.HasBodyNamed(name):
        raise ValueError(f"object {name!r} is not a body of the scenario's models")
    return plant.GetBodyByName(name)


def _actuated_position_indices(plant, instance) -> np.ndarray:
    """The instance's actuated joints' position indices, in actuator order (the order
    of its desired-state input port)."""
    return np.array([plant.get_joint_actuator(a).joint().position_start()
                     for a in plant.GetJointActuatorIndices(instance)])


@dc.dataclass
class _IkPlant:
    """A copy of the scenario's plant in its own Diagram with a SceneGraph, and the
    robot's parts in it: the hand, the arm (None: no arm) and the skin's layout."""

    diagram: object
    plant: object
    plant_context: object  # the plant's, in the diagram's context
    context: object        # the diagram's (it owns plant_context)
    object_body: object
    robot: RobotSpec
    layout: TaxelLayout
    hand: object
    arm: object | None

    @staticmethod
    def build(plant_config, directives, object_name: str, robot: RobotSpec) -> "_IkPlant":
        builder = DiagramBuilder()
        plant, _, parser = AddGeodexPlant(builder, plant_config=plant_config)
        ProcessModelDirectives(ModelDirectives(directives=directives), plant, parser)
        plant.Finalize()
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        return _IkPlant(diagram, plant, plant.GetMyMutableContextFromRoot(context), context,
                        GetObjectBody(plant, object_name), robot, robot.layout(),
                        GetModelInstance(plant, robot.hand, "robot.hand"),
                        None if robot.arm is None
                        else GetModelInstance(plant, robot.arm, "robot.arm"))

    def solve_grasp(self, grasp: GraspSpec, q, **options) -> np.ndarray:
        """SolveGrasp for `grasp` from positions q (the object where q has it)."""
        plant = self.plant
        plant.SetPositions(self.plant_context, q)
        table = [plant.GetBodyByName("table")] if plant.HasBodyNamed("table") else []
        options = {"pad_alignment": grasp.pad_alignment,
                   "hand_alignment": grasp.hand_alignment, **options}
        return SolveGrasp(plant, self.plant_context, object_body=self.object_body,
                          fingers=grasp.fingers, contact_points_O=grasp.contact_points,
                          contact_normals_O=grasp.contact_normals, squeeze=grasp.squeeze,
                          hand_direction_W=grasp.hand_direction,
                          link_clearance=grasp.link_clearance, avoid_bodies=table,
                          layout=self.layout, hand_root=self.robot.hand_root,
                          hand_model_instance=self.hand,
                          self_collision_instances=[] if self.arm is None else [self.arm],
                          **options)

    def flange(self):
        """The arm's flange frame (an arm is needed)."""
        return self.plant.GetFrameByName(self.robot.flange, self.arm)


def GetModelInstance(plant, name: str, field: str = "model"):
    """The model instance `name` of plant; ValueError naming `field` if the scenario's
    models have none."""
    if not plant.HasModelInstanceNamed(name):
        raise ValueError(f"{field}={name!r} is not a model instance of the scenario's models")
    return plant.GetModelInstanceByName(name)


def _grasp_positions(ik: _IkPlant, grasp: GraspSpec) -> np.ndarray:
    """The plant's positions at the start: the object where the models put it, the arm
    and hand at the grasp, near grasp.nominal_positions."""
    plant = ik.plant
    context = plant.CreateDefaultContext()
    nominal = plant.GetPositions(context)
    for name, value in grasp.nominal_positions.items():
        if not plant.HasJointNamed(name):
            raise ValueError(f"grasp.nominal_positions: no joint named {name!r}")
        nominal[plant.GetJointByName(name).position_start()] = value
    return ik.solve_grasp(grasp, plant.GetPositions(context), nominal=nominal)


def _arm_trajectory(ik: _IkPlant, q0, arm_motion: ArmMotion) -> PiecewisePolynomial:
    """The arm's joint positions over time: the flange passes through arm_motion's
    offsets from its grasp pose, orientation kept, by IK at each waypoint."""
    X_WF0 = _flange_pose(ik, q0)
    poses = [RigidTransform(X_WF0.rotation(), X_WF0.translation() + np.asarray(offset, float))
             for offset in arm_motion.offsets]
    return _smooth(arm_motion.times, _arm_positions(ik, q0, poses))


def _flange_pose(ik: _IkPlant, q) -> RigidTransform:
    context = ik.plant.CreateDefaultContext()
    ik.plant.SetPositions(context, q)
    return ik.flange().CalcPoseInWorld(context)


def _arm_positions(ik: _IkPlant, q0, flange_poses) -> list[np.ndarray]:
    """The arm's joint positions (actuator order) that put the flange at each pose, by IK
    from one pose to the next; q0's where the pose is q0's."""
    plant = ik.plant
    context = plant.CreateDefaultContext()
    flange = ik.flange()
    X_WF0 = _flange_pose(ik, q0)
    arm_q = _actuated_position_indices(plant, ik.arm)
    others = np.setdiff1d(np.arange(plant.num_positions()), arm_q)
    columns, previous = [], q0
    for X_WF in flange_poses:
        if X_WF.IsNearlyEqualTo(X_WF0, 1e-12):
            columns.append(q0[arm_q])
            continue
        ik = InverseKinematics(plant, context, with_joint_limits=True)
        q = ik.q()
        p = X_WF.translation()
        ik.AddPositionConstraint(flange, np.zeros(3), plant.world_frame(), p - 1e-5, p + 1e-5)
        ik.AddOrientationConstraint(flange, RotationMatrix(), plant.world_frame(),
                                    X_WF.rotation(), 1e-4)
        prog = ik.get_mutable_prog()
        prog.AddBoundingBoxConstraint(q0[others], q0[others], q[others])
        prog.AddQuadraticErrorCost(np.eye(len(q)), previous, q)
        prog.SetInitialGuess(q, previous)
        result = Solve(prog)
        if not result.is_success():
            offset = X_WF.translation() - X_WF0.translation()
            raise InverseKinematicsError(
                f"the flange cannot reach {np.round(offset, 4).tolist()} from its grasp pose "
                f"(turned {_turn_deg(X_WF0, X_WF):.1f} deg) by IK")
        previous = result.GetSolution(q)
        columns.append(previous[arm_q])
    return columns


def _turn_deg(X_a, X_b) -> float:
    return float(np.degrees(X_a.rotation().InvertAndCompose(X_b.rotation())
                            .ToAngleAxis().angle()))


def _smooth(times, columns) -> PiecewisePolynomial:
    """A shape-preserving cubic through the columns: no overshoot, and zero velocity
    wherever the motion pauses, so it starts and stops smoothly."""
    times = np.asarray(times, dtype=float)
    if len(times) == 1:  # hold still
        times, columns = np.array([0.0, 1.0]), [columns[0], columns[0]]
    return PiecewisePolynomial.CubicShapePreserving(times, np.column_stack(columns),
                                                    zero_end_point_derivatives=True)


def _hand_base_motion(pivot: PivotSpec, X_WO0, centre_W, turn) -> RigidTransform:
    """The hand base's rigid motion (in W) when the object has turned by `turn` [deg]
    about the pivot: it turns by pivot.arm_fraction of it about the grasp's centre
    (centre_W, the contact points' mean at the start), and the centre follows the
    object. So the fingers turn the object in the hand by the rest about that centre,
    each contact moving by (its distance from the centre) x (the rest's angle), rather
    than carrying it along the pivot's arc. With arm_fraction 1 it is the object's own
    motion."""
    reference = pivot.reference()
    centre_after = turn_about_pivot(reference, X_WO0, turn) @ centre_W
    turning = turn_about_pivot(reference, X_WO0, pivot.arm_fraction * turn).rotation()
    return RigidTransform(turning, centre_after - turning @ centre_W)


def _pivot_motion(ik: _IkPlant, q0, grasp: GraspSpec, pivot: PivotSpec, *, com_O):
    """The pivot's arm trajectory (the flange turns by pivot.arm_fraction of the angle;
    None without an arm, whose pivot has arm_fraction 0), the fingers' reference (the
    grasp's contacts kept on the turning object, by IK with the arm on its path) and the
    planned contacts."""
    plant, object_body = ik.plant, ik.object_body
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q0)
    X_WO0 = object_body.EvalPoseInWorld(context)
    times = np.r_[0.0, np.linspace(pivot.times[0], pivot.times[1], pivot.waypoints)]
    reference = pivot.reference()
    turns = reference.angle(times) - pivot.start_angle
    centre_W = X_WO0 @ np.mean(np.asarray(grasp.contact_points, dtype=float), axis=0)
    if ik.arm is None:
        arm_q, arm_columns = np.zeros(0, dtype=int), [np.zeros(0)] * len(turns)
    else:
        X_WF0 = _flange_pose(ik, q0)
        arm_q = _actuated_position_indices(plant, ik.arm)
        arm_columns = _arm_positions(ik, q0, [
            _hand_base_motion(pivot, X_WO0, centre_W, turn) @ X_WF0 for turn in turns])
    hand_q = _actuated_position_indices(plant, ik.hand)
    hand_columns, q = [], q0.copy()
    for turn, arm_column in zip(turns, arm_columns):
        if pivot.arm_fraction == 1.0:  # the hand's base does it all; the fingers hold
            hand_columns.append(q0[hand_q])
            continue
        q = q.copy()
        q[arm_q] = arm_column
        plant.SetPositions(context, q)
        plant.SetFreeBodyPose(context, object_body, turn_about_pivot(reference, X_WO0, turn) @ X_WO0)
        q = _waypoint_grasp(ik, grasp, plant.GetPositions(context), nominal=q,
                            pad_alignment=pivot.pad_alignment, hand_alignment=np.pi,
                            fixed_position_indices=arm_q, clearance=0.0)
        hand_columns.append(q[hand_q])
    return (None if ik.arm is None else _smooth(times, arm_columns), _smooth(times, hand_columns),
            planned_pivot_contacts(pivot, grasp, X_WO0, com_O=com_O))


def _waypoint_grasp(ik: _IkPlant, grasp: GraspSpec, q, **options) -> np.ndarray:
    """A waypoint's grasp along a turn: from the previous waypoint's answer (the nominal)
    alone first, so that the fingers move continuously along the path and a waypoint
    costs a few solves; from every start (SolveGrasp's default attempts) only if that
    finds no answer."""
    try:
        return ik.solve_grasp(grasp, q, attempts=1, **options)
    except InverseKinematicsError:
        return ik.solve_grasp(grasp, q, **options)


def turn_about_pivot(reference: PivotReference, X_WO0: RigidTransform,
                   angle_deg: float) -> RigidTransform:
    """reference.turn as a RigidTransform: the motion in W that turns by angle_deg about
    the pivot axis through the pivot point of the object at X_WO0."""
    return RigidTransform(reference.turn(X_WO0.GetAsMatrix4(), angle_deg))


def planned_pivot_contacts(pivot: PivotSpec, grasp: GraspSpec, X_WO0: RigidTransform, *,
                         com_O) -> PlannedContacts:
    """The contacts along the reference, in W: the fingers where the grasp puts them on the
    object, the table contacts at pivot.extrinsic_points, and the COM (com_O, in the
    object frame [m]), at pivot.steps times from the start of the turn to its end,
    preceded by the start at t = 0; X_WO0 is the object's pose at the start."""
    reference = pivot.reference()
    times = np.r_[0.0, np.linspace(pivot.times[0], pivot.times[1], pivot.steps)]
    p_OC = np.asarray(grasp.contact_points, dtype=float)
    n_O = np.asarray(grasp.contact_normals, dtype=float)
    n_O = n_O / np.linalg.norm(n_O, axis=1, keepdims=True)
    p_OE = np.reshape(np.asarray(pivot.extrinsic_points, dtype=float), (-1, 3))
    com_O = np.asarray(com_O, dtype=float)
    poses = [turn_about_pivot(reference, X_WO0, a - pivot.start_angle) @ X_WO0
             for a in reference.angle(times)]
    return PlannedContacts(
        times=times,
        finger_points=np.array([(X @ p_OC.T).T for X in poses]),
        finger_normals=np.array([(X.rotation() @ n_O.T).T for X in poses]),
        extrinsic_points=np.array([(X @ p_OE.T).T.reshape(-1, 3) for X in poses]),
        extrinsic_normals=np.tile(TABLE_NORMAL_W, (len(times), len(p_OE), 1)),
        com=np.array([X @ com_O for X in poses]))
