"""The experiment station: the plant of the scenario (FR3 + Allegro + table + object),
the GeoDEx systems, the arm's motion and gravity compensation, in one Diagram.

    diagram = MakeStation(scenario, meshcat=None)

Subsystems by name: plant, scene_graph, tactile_sensor, object_pose, force_estimator,
raw_forces, force_planner, admittance_controller, arm_trajectory, gravity_compensation
(and, with Meshcat, the visualizers).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
from pydrake.multibody.tree import JointActuatorIndex, PdControllerGains
from pydrake.solvers import Solve
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from geodex_drake.control import AddGeodexControl, GeodexSystems
from geodex_drake.grasping import InverseKinematicsError, SolveGrasp
from geodex_drake.models import AddGeodexPlant
from geodex_drake.scenario import Scenario
from geodex_drake.systems.gravity_compensation import GravityCompensation

ARM, HAND, FLANGE = "fr3", "allegro_hand", "fr3_link8"


@dc.dataclass
class Station:
    """What _BuildStation made, before the builder is built."""

    builder: DiagramBuilder
    plant: object
    scene_graph: object
    systems: GeodexSystems
    grasp_positions: np.ndarray   # the plant's initial positions q0
    arm_trajectory: PiecewisePolynomial


def MakeStation(scenario: Scenario, *, meshcat=None):
    """The station Diagram of `scenario`, its default context at the grasp."""
    station = _BuildStation(scenario, meshcat=meshcat)
    diagram = station.builder.Build()
    diagram.set_name(f"geodex_station_{scenario.name or scenario.object}")
    return diagram


def _BuildStation(scenario: Scenario, *, meshcat=None) -> Station:
    scenario.check()
    builder = DiagramBuilder()
    plant, scene_graph, parser = AddGeodexPlant(builder, plant_config=scenario.plant_config)
    ProcessModelDirectives(ModelDirectives(directives=scenario.directives), plant, parser)
    _set_hand_gains(plant, scenario.hand_gains)
    plant.Finalize()
    if not plant.HasBodyNamed(scenario.object):
        raise ValueError(f"object {scenario.object!r} is not a body of the scenario's models")
    object_body = plant.GetBodyByName(scenario.object)

    ik = _IkPlant.build(scenario)
    q0 = _grasp_positions(plant, ik, scenario)
    plant.SetDefaultPositions(q0)
    hand_reference = planned_contacts = None
    if scenario.pivot is None:
        arm_trajectory = _arm_trajectory(plant, q0, scenario)
    else:
        arm_trajectory, hand_reference, planned_contacts = _pivot_motion(
            plant, object_body, q0, scenario, ik)

    fingers = list(scenario.grasp.fingers)  # (Scenario.check: the systems' are unset or these)
    systems = AddGeodexControl(
        builder, plant, object_body=object_body, object_params=scenario.object_params,
        tactile=scenario.tactile, estimator=dc.replace(scenario.estimator, fingers=fingers),
        planner=dc.replace(scenario.planner, fingers=fingers),
        admittance=dc.replace(scenario.admittance, fingers=fingers), feedback=scenario.feedback,
        planned_contacts=planned_contacts)
    if hand_reference is not None:
        reference = builder.AddNamedSystem(
            "hand_reference", TrajectorySource(hand_reference, output_derivative_order=1))
        builder.Connect(reference.get_output_port(),
                        systems.admittance_controller.get_hand_reference_state_input_port())
    arm = plant.GetModelInstanceByName(ARM)
    source = builder.AddNamedSystem("arm_trajectory",
                                    TrajectorySource(arm_trajectory, output_derivative_order=1))
    builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(arm))
    gravity = builder.AddNamedSystem("gravity_compensation", GravityCompensation(plant))
    builder.Connect(plant.get_state_output_port(), gravity.get_plant_state_input_port())
    builder.Connect(gravity.get_actuation_output_port(), plant.get_actuation_input_port())
    if meshcat is not None:
        from geodex_drake.visualization import AddGeodexVisualization
        AddGeodexVisualization(builder, meshcat, plant, scene_graph, systems,
                               fingers=scenario.grasp.fingers)
    return Station(builder=builder, plant=plant, scene_graph=scene_graph, systems=systems,
                   grasp_positions=q0, arm_trajectory=arm_trajectory)


def _set_hand_gains(plant, gains) -> None:
    """Overrides the hand's joint PD gains where `gains` (HandGains) says so."""
    hand = plant.GetModelInstanceByName(HAND)
    for index in range(plant.num_actuators()):  # (GetJointActuatorIndices needs Finalize)
        actuator = plant.get_joint_actuator(JointActuatorIndex(index))
        if actuator.model_instance() != hand:
            continue
        model = actuator.get_controller_gains()
        actuator.set_controller_gains(PdControllerGains(
            p=model.p if gains.p is None else gains.p,
            d=model.d if gains.d is None else gains.d))


@dc.dataclass
class _IkPlant:
    """A copy of the scenario's plant in its own Diagram with a SceneGraph, so that the
    grasp's inverse kinematics can keep the hand's links clear of the object and table."""

    diagram: object
    plant: object
    context: object  # the diagram's; plant_context is the plant's in it
    plant_context: object

    @staticmethod
    def build(scenario: Scenario) -> "_IkPlant":
        builder = DiagramBuilder()
        plant, _, parser = AddGeodexPlant(builder, plant_config=scenario.plant_config)
        ProcessModelDirectives(ModelDirectives(directives=scenario.directives), plant, parser)
        plant.Finalize()
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        return _IkPlant(diagram, plant, context, plant.GetMyMutableContextFromRoot(context))

    def solve_grasp(self, scenario: Scenario, q, **options) -> np.ndarray:
        """SolveGrasp for the scenario's grasp from positions q (the object where q has it)."""
        plant, grasp = self.plant, scenario.grasp
        plant.SetPositions(self.plant_context, q)
        table = [plant.GetBodyByName("table")] if plant.HasBodyNamed("table") else []
        options = {"pad_alignment": grasp.pad_alignment,
                   "hand_alignment": grasp.hand_alignment, **options}
        return SolveGrasp(plant, self.plant_context,
                          object_body=plant.GetBodyByName(scenario.object),
                          fingers=grasp.fingers, contact_points_O=grasp.contact_points,
                          contact_normals_O=grasp.contact_normals, squeeze=grasp.squeeze,
                          hand_direction_W=grasp.hand_direction,
                          link_clearance=grasp.link_clearance, avoid_bodies=table, **options)


def _grasp_positions(plant, ik: _IkPlant, scenario: Scenario) -> np.ndarray:
    """The plant's positions at the start: the object where the models put it, the arm
    and hand at the grasp (inverse kinematics)."""
    context = plant.CreateDefaultContext()
    nominal = plant.GetPositions(context)
    for name, value in scenario.grasp.nominal_positions.items():
        if not plant.HasJointNamed(name):
            raise ValueError(f"grasp.nominal_positions: no joint named {name!r}")
        nominal[plant.GetJointByName(name).position_start()] = value
    return ik.solve_grasp(scenario, plant.GetPositions(context), nominal=nominal)


def _arm_trajectory(plant, q0, scenario: Scenario) -> PiecewisePolynomial:
    """The arm's joint positions over time: the flange passes through scenario.arm_motion's
    offsets from its grasp pose, orientation kept, by IK at each waypoint."""
    X_WF0 = _flange_pose(plant, q0)
    poses = [RigidTransform(X_WF0.rotation(), X_WF0.translation() + np.asarray(offset, float))
             for offset in scenario.arm_motion.offsets]
    return _smooth(scenario.arm_motion.times, _arm_positions(plant, q0, poses))


def _flange_pose(plant, q) -> RigidTransform:
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return plant.GetFrameByName(FLANGE, plant.GetModelInstanceByName(ARM)).CalcPoseInWorld(
        context)


def _arm_positions(plant, q0, flange_poses) -> list[np.ndarray]:
    """The arm's joint positions (actuator order) that put the flange at each pose, by IK
    from one pose to the next; q0's where the pose is q0's."""
    arm = plant.GetModelInstanceByName(ARM)
    context = plant.CreateDefaultContext()
    flange = plant.GetFrameByName(FLANGE, arm)
    X_WF0 = _flange_pose(plant, q0)
    arm_q = _actuated_position_indices(plant, arm)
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
            raise InverseKinematicsError(f"the flange cannot reach {np.round(offset, 4).tolist()} from its "
                               f"grasp pose (turned {_turn_deg(X_WF0, X_WF):.1f} deg) by IK")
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


def _pivot_motion(plant, object_body, q0, scenario: Scenario, ik: _IkPlant):
    """The pivot's arm trajectory (the flange turns by pivot.arm_fraction of the angle),
    the fingers' reference (the grasp's contacts kept on the turning object, by IK with
    the arm on its path) and the planned contacts."""
    from geodex_drake.pivot import PlannedPivotContacts, ReferenceAngle, TurnAboutPivot
    spec = scenario.pivot
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q0)
    X_WO0 = object_body.EvalPoseInWorld(context)
    X_WF0 = _flange_pose(plant, q0)
    times = np.r_[0.0, np.linspace(spec.times[0], spec.times[1], spec.waypoints)]
    turns = ReferenceAngle(spec, times) - spec.start_angle
    arm_columns = _arm_positions(plant, q0, [
        TurnAboutPivot(spec, X_WO0, spec.arm_fraction * turn) @ X_WF0 for turn in turns])
    arm_q = _actuated_position_indices(plant, plant.GetModelInstanceByName(ARM))
    hand_q = _actuated_position_indices(plant, plant.GetModelInstanceByName(HAND))
    hand_columns, q = [], q0.copy()
    for turn, arm_column in zip(turns, arm_columns):
        if spec.arm_fraction == 1.0:  # the hand's base does it all; the fingers hold
            hand_columns.append(q0[hand_q])
            continue
        q = q.copy()
        q[arm_q] = arm_column
        plant.SetPositions(context, q)
        plant.SetFreeBodyPose(context, object_body, TurnAboutPivot(spec, X_WO0, turn) @ X_WO0)
        q = ik.solve_grasp(scenario, plant.GetPositions(context), nominal=q,
                           pad_alignment=spec.pad_alignment, hand_alignment=np.pi,
                           fixed_position_indices=arm_q, clearance=0.0)
        hand_columns.append(q[hand_q])
    return (_smooth(times, arm_columns), _smooth(times, hand_columns),
            PlannedPivotContacts(scenario, X_WO0))


def _actuated_position_indices(plant, instance) -> np.ndarray:
    """The instance's actuated joints' position indices, in actuator order (the order
    of its desired-state input port)."""
    return np.array([plant.get_joint_actuator(a).joint().position_start()
                     for a in plant.GetJointActuatorIndices(instance)])
