"""Wires the GeoDEx systems to a robot (docs/design.md, "One control tick").

The controller side reads and writes only the robot interface (RobotOutputs, and the hand's
position and torque commands), so the same systems run against the simulated plant in one
process (AddGeodexControl) and against a robot over LCM (station.hardware):

    robot --taxel readings, flags--> tactile_contacts --contacts--> estimators, planner
    robot --joint states, object pose--> robot_model --plant_state--> the systems' kinematics
    force_planner --f_des--> admittance_controller <--f_obs-- force_estimator (or raw_forces)
    admittance_controller --hand position command, feed-forward torque--> robot (the hand's PD)

AddGeodexController is a recipe of steps, each adding one part: the robot model and the
tactile contacts, the optional effort check, the two estimators, the planner, the optional
pivot tracker and the controller. AddGeodexControl adds the simulated robot's side around a
plant (the sensor model, the object's pose, the optional gravity compensation) and connects
the commands to the plant. Every system gets the same hand_fingers (the hand's sensed
fingers, in port order), so that their ports agree.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.systems.framework import OutputPort
from pydrake.systems.primitives import (ConstantVectorSource, Demultiplexer, MatrixGain,
                                        TrajectorySource)
from pydrake.trajectories import PiecewisePolynomial

from geodex_drake.geometry.checks import choice
from geodex_drake.geometry.pivot import PivotReference
from geodex_drake.geometry.planned import PlannedContacts
from geodex_drake.models.robot import ARM, HAND
from geodex_drake.models.taxels import TaxelLayout
from geodex_drake.systems.admittance import AdmittanceController, AdmittanceParams
from geodex_drake.systems.body_pose import BodyPoseSelector
from geodex_drake.systems.common import FEEDBACK, ObjectParams, hand_and_grasp_fingers
from geodex_drake.systems.effort_check import EffortCheck, EffortCheckParams
from geodex_drake.systems.force_estimator import ForceEstimator, ForceEstimatorParams
from geodex_drake.systems.force_planner import ForcePlanner, ForcePlannerParams
from geodex_drake.systems.gravity_compensation import GravityCompensation
from geodex_drake.systems.pivot_tracker import PivotTracker, PivotTrackingParams
from geodex_drake.systems.robot_model import RobotModelState
from geodex_drake.systems.tactile_contacts import TactileContacts
from geodex_drake.systems.tactile_sensor import (AddTactileRandomSources, TactileSensorModel,
                                                 TactileSensorParams)


@dc.dataclass
class GeodexSystems:
    """The systems AddGeodexController (and AddGeodexControl) added, by their names in the
    diagram."""

    robot_model: RobotModelState
    tactile_contacts: TactileContacts
    force_estimator: ForceEstimator
    raw_forces: ForceEstimator
    force_planner: ForcePlanner
    admittance_controller: AdmittanceController
    pivot_tracker: PivotTracker | None = None  # a pivot with tracking only
    effort_check: EffortCheck | None = None    # with effort_check.enabled only
    gravity_compensation: GravityCompensation | None = None  # gravity_compensation only
    tactile_sensor: TactileSensorModel | None = None   # the simulated robot's (AddGeodexControl)
    object_pose: BodyPoseSelector | None = None        # the simulated robot's (AddGeodexControl)

    def named(self) -> dict:
        """name -> system, for the systems that were added."""
        return {field.name: getattr(self, field.name) for field in dc.fields(self)
                if getattr(self, field.name) is not None}


@dc.dataclass
class RobotOutputs:
    """The robot interface, what the robot gives the controller: output ports of the
    simulated plant and sensor (AddGeodexControl), or of the LCM receivers of a robot's
    messages (station.hardware). k = len(hand_fingers).

    hand_state: [q; v] of the hand's model instance, in the plant's order of that instance
        [rad, rad/s]. hand_torque: the hand's commanded joint torques (PD + feed-forward), in
        actuator order [N*m], for the effort check. arm_state: [q; v] of the arm's instance
        (None without an arm). taxel_forces: k N taxel readings, finger-major [N]. in_contact,
        saturated: k flags of the fingertips (TactileSensorModel's). object_pose: abstract
        RigidTransform X_WO (motion capture). hold: optional (1,), > 0.5 while an input is
        stale (StaleInputs): the controller then holds its positions and commands no force.
    """

    hand_state: OutputPort
    hand_torque: OutputPort
    taxel_forces: OutputPort
    in_contact: OutputPort
    saturated: OutputPort
    object_pose: OutputPort
    arm_state: OutputPort | None = None
    hold: OutputPort | None = None


@dc.dataclass
class _Extrinsic:
    """The extrinsic contacts in W: fixed points and normals, or (planned) following a
    planned trajectory's in time."""

    points: np.ndarray
    normals: np.ndarray
    planned: PlannedContacts | None = None

    def __len__(self):
        return len(self.points)


@dc.dataclass(frozen=True)
class _Hand:
    """The hand the systems serve: its model instance, the taxel layout (fingertip frames),
    its sensed fingers in port order, and the grasp's fingers among them."""

    instance: object
    layout: TaxelLayout
    hand_fingers: tuple
    fingers: tuple


@dc.dataclass
class _Sensing:
    """What the estimators, the planner and the controller read: the tactile contacts, the
    object's pose (an output port), which fingers touch (in_contact), which readings are
    lower bounds, and the robot model's state."""

    contacts: TactileContacts
    pose: OutputPort
    state: OutputPort
    in_contact: object
    lower_bounds: object
    model: RobotModelState | None = None
    check: EffortCheck | None = None


def AddGeodexControl(builder, plant, *, object_body, object_params: ObjectParams,
                     tactile: TactileSensorParams, estimator: ForceEstimatorParams,
                     planner: ForcePlannerParams, admittance: AdmittanceParams,
                     fingers=None, feedback: str = "estimated", extrinsic_points_W=(),
                     extrinsic_normals_W=(), planned_contacts: PlannedContacts | None = None,
                     hand_model_instance=None, arm_model_instance=None, scene_graph=None,
                     pivot: PivotReference | None = None,
                     pivot_tracking: PivotTrackingParams | None = None, X_WO0=None,
                     effort_check: EffortCheckParams | None = None,
                     layout: TaxelLayout | None = None, hand_fingers=None,
                     gravity_compensation: bool = False) -> GeodexSystems:
    """The GeoDEx loop around a simulated plant, in one process: the simulated robot's side
    (AddSimulatedRobot: the tactile sensor model with its random sources and the object's
    pose from the plant), AddGeodexController on its RobotOutputs, and the controller's
    commands to the hand: the position command on plant.get_desired_state_input_port(hand)
    (desired velocity 0, as the Allegro's PD has it), the feed-forward torques on
    plant.get_actuation_input_port(hand). Gravity compensation is added only when asked
    (gravity_compensation); else it is the caller's.

    Args: as AddGeodexController's, and
        tactile: the TactileSensorParams of the sensor model.
        arm_model_instance: the arm whose joint state the controller's kinematics read
            (default: the model instance named models.robot.ARM, if the plant has one).
        scene_graph: the plant's SceneGraph; given, the sensor reads the shapes a point
            contact presses the skin on from its query (TactileSensorModel's
            geometry_query), else it spreads a point contact's force.
        gravity_compensation: also add a GravityCompensation named "gravity_compensation"
            (u = -B^T tau_g(q)) on plant.get_actuation_input_port(), returned in
            GeodexSystems.gravity_compensation.
    """
    choice("feedback", feedback, FEEDBACK)
    if not isinstance(gravity_compensation, bool):
        raise ValueError(f"gravity_compensation must be True or False, got "
                         f"{gravity_compensation!r}")
    hand = _hand(plant, layout, hand_fingers, fingers, hand_model_instance)
    _check_no_algebraic_loop(plant, hand.instance)
    if arm_model_instance is None and plant.HasModelInstanceNamed(ARM):
        arm_model_instance = plant.GetModelInstanceByName(ARM)
    robot = AddSimulatedRobot(builder, plant, object_body=object_body, tactile=tactile,
                              hand_model_instance=hand.instance,
                              arm_model_instance=arm_model_instance, layout=hand.layout,
                              hand_fingers=hand.hand_fingers, scene_graph=scene_graph)
    systems = AddGeodexController(
        builder, plant, robot.outputs, object_body=object_body, object_params=object_params,
        estimator=estimator, planner=planner, admittance=admittance, fingers=hand.fingers,
        feedback=feedback, extrinsic_points_W=extrinsic_points_W,
        extrinsic_normals_W=extrinsic_normals_W, planned_contacts=planned_contacts,
        hand_model_instance=hand.instance, arm_model_instance=arm_model_instance,
        pivot=pivot, pivot_tracking=pivot_tracking, X_WO0=X_WO0, effort_check=effort_check,
        layout=hand.layout, hand_fingers=hand.hand_fingers)
    _connect_hand_commands(builder, plant, hand.instance, systems.admittance_controller)
    gravity = _add_gravity_compensation(builder, plant) if gravity_compensation else None
    return dc.replace(systems, tactile_sensor=robot.sensor, object_pose=robot.object_pose,
                      gravity_compensation=gravity)


def AddGeodexController(builder, plant, robot: RobotOutputs, *, object_body,
                        object_params: ObjectParams, estimator: ForceEstimatorParams,
                        planner: ForcePlannerParams, admittance: AdmittanceParams,
                        fingers=None, feedback: str = "estimated", extrinsic_points_W=(),
                        extrinsic_normals_W=(),
                        planned_contacts: PlannedContacts | None = None,
                        hand_model_instance=None, arm_model_instance=None,
                        pivot: PivotReference | None = None,
                        pivot_tracking: PivotTrackingParams | None = None, X_WO0=None,
                        effort_check: EffortCheckParams | None = None,
                        layout: TaxelLayout | None = None,
                        hand_fingers=None) -> GeodexSystems:
    """Adds the controller's side, reading only the robot interface `robot`: the robot
    model's state (RobotModelState "robot_model", from the joint states and the object's
    pose), the tactile contacts (TactileContacts "tactile_contacts", from the readings and
    that state), the estimator (and the raw-reading baseline, always computed so both can be
    logged), the planner and the admittance controller. `plant` is the controller's model of
    the robot and the object (the simulated plant itself in one process): the systems read
    its kinematics, never its state. The commands are the admittance controller's
    hand_position_command and hand_actuation outputs (the caller connects them to the robot).

    Args:
        object_body: the manipulated body; its pose places the COM.
        layout: the TaxelLayout of the fingertips (their frames, the taxels; default
            TaxelLayout.load()), for the tactile contacts, the effort check and the
            controller.
        hand_fingers: the hand's sensed fingers, in port order (default layout.fingers);
            every system gets these, so each per-finger port has one slot per finger.
        fingers: the fingers of the grasp, among hand_fingers (default: all of them);
            every system of the loop drives or judges these.
        feedback: "estimated" closes the loop on the estimator, "raw" on the raw readings,
            "none" opens it (the control condition): the controller runs without force
            feedback (AdmittanceController's force_feedback), so the hand holds its grasp
            positions (and follows hand_reference_state); the estimator and the raw
            baseline still run, and `admittance` is used as given.
        extrinsic_points_W, extrinsic_normals_W: fixed environment contacts (e.g. the
            pivot on the table), (num_extrinsic, 3) in W, normals into the object.
        planned_contacts: plan the force trajectory along these contacts (pivoting)
            instead of from the sensed contacts; without extrinsic_points_W, the
            estimator takes its extrinsic contacts from the plan too (in time).
        hand_model_instance: the hand's model instance (default: the one named
            models.robot.HAND); the tactile contacts, the effort check and the controller
            look up the hand's bodies and joints in it.
        arm_model_instance: the arm's model instance, whose joint state robot.arm_state
            gives (None: no arm; every moving part of `plant` but the hand, the arm and the
            object is taken at its default position).
        pivot, pivot_tracking, X_WO0: the pivot's reference turn, its tracking parameters
            and the object's pose at its start; with pivot_tracking.enabled a PivotTracker
            (named pivot_tracker) adds to the planned forces the fingers' forces that turn
            the object toward its reference angle, and the controller gets their sum.
        effort_check: EffortCheckParams; enabled, an EffortCheck (named effort_check) reads
            the hand's joint effort: the estimators' `saturated` input gets its
            lower_bound_fingers (the sensor's flags, and the readings the effort shows to
            be low) in place of the sensor's flags, and every system's in_contact its
            in_contact (the sensor's, and the blind fingertips that push).
    """
    choice("feedback", feedback, FEEDBACK)
    hand = _hand(plant, layout, hand_fingers, fingers, hand_model_instance)
    if (arm_model_instance is None) != (robot.arm_state is None):
        raise ValueError(f"robot.arm_state must be given exactly when arm_model_instance is "
                         f"(got arm_model_instance={arm_model_instance!r}, arm_state="
                         f"{robot.arm_state!r})")
    extrinsic = _extrinsic_contacts(extrinsic_points_W, extrinsic_normals_W, planned_contacts)
    sensing = _add_sensing(builder, plant, object_body, robot, effort_check, hand,
                           arm_model_instance)
    estimated = _add_estimator(builder, "force_estimator", estimator, object_params, hand,
                               sensing, extrinsic)
    raw = _add_estimator(builder, "raw_forces", ForceEstimatorParams(
        method="raw", period=estimator.period), object_params, hand, sensing, extrinsic)
    planner_system = _add_planner(builder, planner, object_params, hand, sensing,
                                  extrinsic, planned_contacts)
    builder.Connect(planner_system.get_desired_forces_output_port(),
                    estimated.get_prior_forces_input_port())
    desired, tracker = planner_system.get_desired_forces_output_port(), None
    if pivot_tracking is not None and pivot_tracking.enabled:
        tracker = _add_pivot_tracker(builder, pivot, pivot_tracking, X_WO0, hand,
                                     planner.min_force, len(extrinsic), desired, sensing)
        desired = tracker.get_desired_forces_output_port()
    controller = _add_controller(builder, plant, hand, admittance, feedback, desired,
                                 raw if feedback == "raw" else estimated, sensing,
                                 len(extrinsic), robot.hold)
    return GeodexSystems(robot_model=sensing.model, tactile_contacts=sensing.contacts,
                         force_estimator=estimated, raw_forces=raw,
                         force_planner=planner_system, admittance_controller=controller,
                         pivot_tracker=tracker, effort_check=sensing.check)


@dc.dataclass
class SimulatedRobot:
    """AddSimulatedRobot's parts: the interface it gives (outputs), the tactile sensor
    model, and the object's pose selector (None when a pose port was given)."""

    outputs: RobotOutputs
    sensor: TactileSensorModel
    object_pose: BodyPoseSelector | None


def AddSimulatedRobot(builder, plant, *, object_body, tactile: TactileSensorParams,
                      hand_model_instance, arm_model_instance=None,
                      layout: TaxelLayout | None = None, hand_fingers=None, scene_graph=None,
                      object_pose: OutputPort | None = None) -> SimulatedRobot:
    """The simulated robot's side of the interface: a TactileSensorModel "tactile_sensor"
    (with AddTactileRandomSources) on the plant's contact results, and the hand's and the
    arm's joint states and commanded torques from the plant. The object's pose is
    `object_pose` (e.g. a MotionCapture's) if given, else the plant's exact pose (a
    BodyPoseSelector "object_pose")."""
    layout = TaxelLayout.load() if layout is None else layout
    sensor = builder.AddNamedSystem("tactile_sensor", TactileSensorModel(
        plant, params=tactile, layout=layout, hand_fingers=hand_fingers,
        model_instance=hand_model_instance))
    builder.Connect(plant.get_contact_results_output_port(),
                    sensor.get_contact_results_input_port())
    builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
    if scene_graph is not None:
        builder.Connect(scene_graph.get_query_output_port(),
                        sensor.get_geometry_query_input_port())
    AddTactileRandomSources(builder, sensor)
    selector = None
    if object_pose is None:
        selector = builder.AddNamedSystem("object_pose", BodyPoseSelector(plant, object_body))
        builder.Connect(plant.get_body_poses_output_port(),
                        selector.get_body_poses_input_port())
        object_pose = selector.get_pose_output_port()
    outputs = RobotOutputs(
        hand_state=plant.get_state_output_port(hand_model_instance),
        hand_torque=plant.get_net_actuation_output_port(hand_model_instance),
        taxel_forces=sensor.get_taxel_forces_output_port(),
        in_contact=sensor.get_in_contact_output_port(),
        saturated=sensor.get_saturated_output_port(), object_pose=object_pose,
        arm_state=(None if arm_model_instance is None
                   else plant.get_state_output_port(arm_model_instance)))
    return SimulatedRobot(outputs, sensor, selector)


def _hand(plant, layout, hand_fingers, fingers, hand_model_instance) -> _Hand:
    """The hand's instance, layout and fingers, checked (a ValueError names the argument)."""
    layout = TaxelLayout.load() if layout is None else layout
    if not isinstance(layout, TaxelLayout):
        raise ValueError(f"layout must be a TaxelLayout, got {type(layout).__name__}")
    hand_fingers, fingers = hand_and_grasp_fingers(
        layout.fingers if hand_fingers is None else hand_fingers, fingers)
    instance = (hand_model_instance if hand_model_instance is not None
                else plant.GetModelInstanceByName(HAND))
    return _Hand(instance, layout, hand_fingers, fingers)


def _check_no_algebraic_loop(plant, hand) -> None:
    """Refuses a plant whose outputs the systems read depend directly on the inputs the
    controller drives: the systems' outputs depend on their inputs before their first
    update (systems.common.UpdatedOutputs), so the loop would be algebraic."""
    for driven in (plant.get_desired_state_input_port(hand), plant.get_actuation_input_port(hand)):
        for read in (plant.get_contact_results_output_port(), plant.get_body_poses_output_port(),
                     plant.get_state_output_port()):
            if plant.HasDirectFeedthrough(driven.get_index(), read.get_index()):
                raise ValueError(
                    f"plant: its {read.get_name()} output depends directly on its "
                    f"{driven.get_name()} input (use_sampled_output_ports="
                    f"{plant.has_sampled_output_ports()}): the GeoDEx systems answer from their "
                    f"inputs before their first update, so the loop plant -> tactile_sensor -> "
                    f"admittance_controller -> plant would be algebraic; build the plant with "
                    f"MultibodyPlantConfig.use_sampled_output_ports=True (the default)")


def _add_gravity_compensation(builder, plant) -> GravityCompensation:
    gravity = builder.AddNamedSystem("gravity_compensation", GravityCompensation(plant))
    builder.Connect(plant.get_state_output_port(), gravity.get_plant_state_input_port())
    builder.Connect(gravity.get_actuation_output_port(), plant.get_actuation_input_port())
    return gravity


def _extrinsic_contacts(points_W, normals_W, planned: PlannedContacts | None) -> _Extrinsic:
    points = np.reshape(np.asarray(points_W, dtype=float), (-1, 3))
    normals = np.reshape(np.asarray(normals_W, dtype=float), (-1, 3))
    if normals.shape != points.shape:
        raise ValueError(f"extrinsic_normals_W must match extrinsic_points_W's shape "
                         f"{points.shape}, got {normals.shape}")
    if planned is not None and not len(points):
        return _Extrinsic(planned.extrinsic_points[0], planned.extrinsic_normals[0], planned)
    return _Extrinsic(points, normals)


def _add_sensing(builder, plant, object_body, robot: RobotOutputs, effort_check,
                 hand: _Hand, arm) -> _Sensing:
    """The robot model's state and the tactile contacts from the robot's outputs and, enabled,
    the effort check, whose flags and contacts then replace the tactile ones."""
    model = builder.AddNamedSystem("robot_model", RobotModelState(
        plant, hand_model_instance=hand.instance, object_body=object_body,
        arm_model_instance=arm))
    builder.Connect(robot.hand_state, model.get_hand_state_input_port())
    if arm is not None:
        builder.Connect(robot.arm_state, model.get_arm_state_input_port())
    builder.Connect(robot.object_pose, model.get_object_pose_input_port())
    contacts = builder.AddNamedSystem("tactile_contacts", TactileContacts(
        plant, layout=hand.layout, hand_fingers=hand.hand_fingers,
        hand_model_instance=hand.instance))
    for output, input_port in (
            (robot.taxel_forces, contacts.get_taxel_forces_input_port()),
            (robot.in_contact, contacts.get_in_contact_input_port()),
            (robot.saturated, contacts.get_saturated_input_port()),
            (model.get_state_output_port(), contacts.get_plant_state_input_port())):
        builder.Connect(output, input_port)
    sensing = _Sensing(contacts, robot.object_pose, model.get_state_output_port(),
                       contacts.get_in_contact_output_port(),
                       contacts.get_saturated_output_port(), model=model)
    if effort_check is None or not effort_check.enabled:
        return sensing
    check = builder.AddNamedSystem("effort_check", EffortCheck(
        plant, params=effort_check, fingers=hand.fingers, hand_fingers=hand.hand_fingers,
        layout=hand.layout, hand_model_instance=hand.instance))
    for output, input_port in (
            (sensing.state, check.get_plant_state_input_port()),
            (robot.hand_torque, check.get_hand_actuation_input_port()),
            (contacts.get_finger_forces_output_port(), check.get_finger_forces_input_port()),
            (contacts.get_contact_normals_output_port(),
             check.get_contact_normals_input_port()),
            (contacts.get_in_contact_output_port(), check.get_in_contact_input_port()),
            (contacts.get_saturated_output_port(), check.get_saturated_input_port())):
        builder.Connect(output, input_port)
    return dc.replace(sensing, in_contact=check.get_in_contact_output_port(),
                      lower_bounds=check.get_lower_bound_fingers_output_port(), check=check)


def _connect_hand_commands(builder, plant, hand, controller: AdmittanceController) -> None:
    """The hand's position command as its PD's desired state [q_cmd; 0], and the
    feed-forward torques on its actuation input."""
    n = controller.get_hand_position_command_output_port().size()
    to_state = builder.AddSystem(MatrixGain(np.vstack([np.eye(n), np.zeros((n, n))])))
    builder.Connect(controller.get_hand_position_command_output_port(),
                    to_state.get_input_port())
    builder.Connect(to_state.get_output_port(), plant.get_desired_state_input_port(hand))
    builder.Connect(controller.get_hand_actuation_output_port(),
                    plant.get_actuation_input_port(hand))


def _add_estimator(builder, name, params, object_params, hand: _Hand, sensing: _Sensing,
                   extrinsic: _Extrinsic) -> ForceEstimator:
    system = builder.AddNamedSystem(name, ForceEstimator(
        params=params, object_params=object_params, num_extrinsic=len(extrinsic),
        fingers=hand.fingers, hand_fingers=hand.hand_fingers))
    builder.Connect(sensing.contacts.get_finger_forces_output_port(),
                    system.get_finger_forces_input_port())
    builder.Connect(sensing.lower_bounds, system.get_saturated_input_port())
    _connect_contacts(builder, sensing, system, extrinsic)
    return system


def _add_planner(builder, params, object_params, hand: _Hand, sensing: _Sensing,
                 extrinsic: _Extrinsic, planned_contacts) -> ForcePlanner:
    system = builder.AddNamedSystem("force_planner", ForcePlanner(
        params=params, object_params=object_params, num_extrinsic=len(extrinsic),
        trajectory=planned_contacts, fingers=hand.fingers, hand_fingers=hand.hand_fingers))
    if planned_contacts is None:
        _connect_contacts(builder, sensing, system, extrinsic)
    return system


def _add_pivot_tracker(builder, pivot, params, X_WO0, hand: _Hand, min_force, num_extrinsic,
                       desired, sensing: _Sensing) -> PivotTracker:
    if pivot is None or X_WO0 is None:
        raise ValueError("pivot (a PivotReference) and X_WO0 (the object's pose at the "
                         "pivot's start) must be given with pivot_tracking enabled "
                         "(gain or damping > 0)")
    tracker = builder.AddNamedSystem("pivot_tracker", PivotTracker(
        pivot=pivot, X_WO0=X_WO0, params=params, fingers=hand.fingers,
        hand_fingers=hand.hand_fingers, num_extrinsic=num_extrinsic, min_force=min_force))
    sensor = sensing.contacts
    for output, input_port in (
            (desired, tracker.get_desired_forces_input_port()),
            (sensing.pose, tracker.get_X_WO_input_port()),
            (sensor.get_contact_points_output_port(), tracker.get_contact_points_input_port()),
            (sensor.get_contact_normals_output_port(),
             tracker.get_contact_normals_input_port()),
            (sensing.in_contact, tracker.get_in_contact_input_port())):
        builder.Connect(output, input_port)
    return tracker


def _add_controller(builder, plant, hand: _Hand, params, feedback, desired,
                    fed_back: ForceEstimator, sensing: _Sensing, num_extrinsic: int,
                    hold: OutputPort | None) -> AdmittanceController:
    controller = builder.AddNamedSystem("admittance_controller", AdmittanceController(
        plant, params=params, fingers=hand.fingers, hand_fingers=hand.hand_fingers,
        layout=hand.layout, hand_model_instance=hand.instance,
        force_feedback=feedback != "none"))
    _connect_finger_part(builder, desired, controller.get_desired_forces_input_port(),
                         num_extrinsic)
    _connect_finger_part(builder, fed_back.get_estimated_forces_output_port(),
                         controller.get_observed_forces_input_port(), num_extrinsic)
    for output, input_port in (
            (fed_back.get_observable_output_port(), controller.get_observable_input_port()),
            (sensing.contacts.get_contact_normals_output_port(),
             controller.get_contact_normals_input_port()),
            (sensing.in_contact, controller.get_in_contact_input_port()),
            (sensing.state, controller.get_plant_state_input_port())):
        builder.Connect(output, input_port)
    if hold is not None:
        builder.Connect(hold, controller.get_hold_input_port())
    return controller


def _connect_contacts(builder, sensing: _Sensing, system, extrinsic: _Extrinsic):
    """Connects the sensed contacts (which fingers touch: sensing.in_contact), the object's
    pose and the extrinsic contacts: constant, or following the planned contacts in time."""
    sensor = sensing.contacts
    builder.Connect(sensor.get_contact_points_output_port(),
                    system.get_contact_points_input_port())
    builder.Connect(sensor.get_contact_normals_output_port(),
                    system.get_contact_normals_input_port())
    builder.Connect(sensing.in_contact, system.get_in_contact_input_port())
    builder.Connect(sensing.pose, system.get_X_WO_input_port())
    if not len(extrinsic):
        return
    ports = (system.get_extrinsic_points_input_port(),
             system.get_extrinsic_normals_input_port())
    planned = extrinsic.planned
    if planned is None:
        for values, port in zip((extrinsic.points, extrinsic.normals), ports):
            builder.Connect(builder.AddSystem(ConstantVectorSource(values.ravel()))
                            .get_output_port(), port)
        return
    for values, port in zip((planned.extrinsic_points, planned.extrinsic_normals), ports):
        samples = np.reshape(values, (len(planned.times), -1)).T
        trajectory = PiecewisePolynomial.FirstOrderHold(planned.times, samples)
        builder.Connect(builder.AddSystem(TrajectorySource(trajectory)).get_output_port(), port)


def _connect_finger_part(builder, output, input_port, num_extrinsic):
    """Connects the finger part (the first 3 n entries, n hand fingers) of a force output."""
    if num_extrinsic == 0:
        builder.Connect(output, input_port)
        return
    split = builder.AddSystem(Demultiplexer([input_port.size(), 3 * num_extrinsic]))
    builder.Connect(output, split.get_input_port())
    builder.Connect(split.get_output_port(0), input_port)
