"""Wires the GeoDEx systems around a MultibodyPlant (docs/design.md, "One control tick").

    plant --contact results, body poses--> tactile_sensor --readings--> force_estimator
    tactile_sensor --contacts--> force_planner --f_des--> admittance_controller
    force_estimator (or raw_forces, the baseline) --f_obs--> admittance_controller
    admittance_controller --desired hand state--> plant (the hand's joint PD)

AddGeodexControl is a recipe of steps, each adding one part: the sensor and the object's
pose, the optional effort check, the two estimators, the planner, the optional pivot
tracker, the controller and the optional gravity compensation. Every system gets the same
hand_fingers (the hand's sensed fingers, in port order), so that their ports agree.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from geodex_drake.geometry.checks import choice
from geodex_drake.geometry.pivot import PivotReference
from geodex_drake.geometry.planned import PlannedContacts
from geodex_drake.models.robot import HAND
from geodex_drake.models.taxels import TaxelLayout
from geodex_drake.systems.admittance import AdmittanceController, AdmittanceParams
from geodex_drake.systems.body_pose import BodyPoseSelector
from geodex_drake.systems.common import FEEDBACK, ObjectParams, hand_and_grasp_fingers
from geodex_drake.systems.effort_check import EffortCheck, EffortCheckParams
from geodex_drake.systems.force_estimator import ForceEstimator, ForceEstimatorParams
from geodex_drake.systems.force_planner import ForcePlanner, ForcePlannerParams
from geodex_drake.systems.gravity_compensation import GravityCompensation
from geodex_drake.systems.pivot_tracker import PivotTracker, PivotTrackingParams
from geodex_drake.systems.tactile_sensor import (AddTactileRandomSources, TactileSensorModel,
                                                 TactileSensorParams)


@dc.dataclass
class GeodexSystems:
    """The systems AddGeodexControl added, by their names in the diagram."""

    tactile_sensor: TactileSensorModel
    object_pose: BodyPoseSelector
    force_estimator: ForceEstimator
    raw_forces: ForceEstimator
    force_planner: ForcePlanner
    admittance_controller: AdmittanceController
    pivot_tracker: PivotTracker | None = None  # a pivot with tracking only
    effort_check: EffortCheck | None = None    # with effort_check.enabled only
    gravity_compensation: GravityCompensation | None = None  # gravity_compensation only

    def named(self) -> dict:
        """name -> system, for the systems that were added."""
        return {field.name: getattr(self, field.name) for field in dc.fields(self)
                if getattr(self, field.name) is not None}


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
    """What the estimators, the planner and the controller read: the sensor, the object's
    pose, which fingers touch (in_contact) and which readings are lower bounds."""

    sensor: TactileSensorModel
    pose: BodyPoseSelector
    in_contact: object
    lower_bounds: object
    check: EffortCheck | None = None


def AddGeodexControl(builder, plant, *, object_body, object_params: ObjectParams,
                     tactile: TactileSensorParams, estimator: ForceEstimatorParams,
                     planner: ForcePlannerParams, admittance: AdmittanceParams,
                     fingers=None, feedback: str = "estimated", extrinsic_points_W=(),
                     extrinsic_normals_W=(), planned_contacts: PlannedContacts | None = None,
                     hand_model_instance=None, scene_graph=None,
                     pivot: PivotReference | None = None,
                     pivot_tracking: PivotTrackingParams | None = None, X_WO0=None,
                     effort_check: EffortCheckParams | None = None,
                     layout: TaxelLayout | None = None, hand_fingers=None,
                     gravity_compensation: bool = False) -> GeodexSystems:
    """Adds and connects the tactile sensor, the estimator (and the raw-reading
    baseline, always computed so both can be logged), the planner and the
    admittance controller; the controller drives the hand's PD through
    plant.get_desired_state_input_port(hand) and feeds the planned forces forward on
    plant.get_actuation_input_port(hand). Gravity compensation is added only when asked
    (gravity_compensation); else it is the caller's.

    Args:
        object_body: the manipulated body; its pose places the COM.
        layout: the TaxelLayout of the fingertips (their frames, the taxels; default
            TaxelLayout.load()), for the sensor, the effort check and the controller.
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
            models.robot.HAND); the sensor, the effort check and the controller look up
            the hand's bodies and joints in it.
        scene_graph: the plant's SceneGraph; given, the sensor reads the shapes a point
            contact presses the skin on from its query (TactileSensorModel's
            geometry_query), else it spreads a point contact's force.
        pivot, pivot_tracking, X_WO0: the pivot's reference turn, its tracking parameters
            and the object's pose at its start; with pivot_tracking.enabled a PivotTracker
            (named pivot_tracker) adds to the planned forces the fingers' forces that turn
            the object toward its reference angle, and the controller gets their sum.
        effort_check: EffortCheckParams; enabled, an EffortCheck (named effort_check) reads
            the hand's joint effort: the estimators' `saturated` input gets its
            lower_bound_fingers (the sensor's flags, and the readings the effort shows to
            be low) in place of the sensor's flags, and every system's in_contact its
            in_contact (the sensor's, and the blind fingertips that push).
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
    extrinsic = _extrinsic_contacts(extrinsic_points_W, extrinsic_normals_W, planned_contacts)
    sensing = _add_sensing(builder, plant, object_body, tactile, scene_graph, effort_check,
                           hand)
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
                                 len(extrinsic))
    gravity = _add_gravity_compensation(builder, plant) if gravity_compensation else None
    return GeodexSystems(tactile_sensor=sensing.sensor, object_pose=sensing.pose,
                         force_estimator=estimated, raw_forces=raw,
                         force_planner=planner_system, admittance_controller=controller,
                         pivot_tracker=tracker, effort_check=sensing.check,
                         gravity_compensation=gravity)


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


def _add_sensing(builder, plant, object_body, tactile, scene_graph, effort_check,
                 hand: _Hand) -> _Sensing:
    """The tactile sensor with its random sources, the object's pose and, enabled, the
    effort check, whose flags and contacts then replace the sensor's."""
    sensor = builder.AddNamedSystem("tactile_sensor", TactileSensorModel(
        plant, params=tactile, layout=hand.layout, hand_fingers=hand.hand_fingers,
        model_instance=hand.instance))
    builder.Connect(plant.get_contact_results_output_port(),
                    sensor.get_contact_results_input_port())
    builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
    if scene_graph is not None:
        builder.Connect(scene_graph.get_query_output_port(),
                        sensor.get_geometry_query_input_port())
    AddTactileRandomSources(builder, sensor)
    pose = builder.AddNamedSystem("object_pose", BodyPoseSelector(plant, object_body))
    builder.Connect(plant.get_body_poses_output_port(), pose.get_body_poses_input_port())
    sensing = _Sensing(sensor, pose, sensor.get_in_contact_output_port(),
                       sensor.get_saturated_output_port())
    if effort_check is None or not effort_check.enabled:
        return sensing
    check = builder.AddNamedSystem("effort_check", EffortCheck(
        plant, params=effort_check, fingers=hand.fingers, hand_fingers=hand.hand_fingers,
        layout=hand.layout, hand_model_instance=hand.instance))
    for output, input_port in (
            (plant.get_state_output_port(), check.get_plant_state_input_port()),
            (plant.get_net_actuation_output_port(hand.instance),
             check.get_hand_actuation_input_port()),
            (sensor.get_finger_forces_output_port(), check.get_finger_forces_input_port()),
            (sensor.get_contact_normals_output_port(), check.get_contact_normals_input_port()),
            (sensor.get_in_contact_output_port(), check.get_in_contact_input_port()),
            (sensor.get_saturated_output_port(), check.get_saturated_input_port())):
        builder.Connect(output, input_port)
    return dc.replace(sensing, in_contact=check.get_in_contact_output_port(),
                      lower_bounds=check.get_lower_bound_fingers_output_port(), check=check)


def _add_estimator(builder, name, params, object_params, hand: _Hand, sensing: _Sensing,
                   extrinsic: _Extrinsic) -> ForceEstimator:
    system = builder.AddNamedSystem(name, ForceEstimator(
        params=params, object_params=object_params, num_extrinsic=len(extrinsic),
        fingers=hand.fingers, hand_fingers=hand.hand_fingers))
    builder.Connect(sensing.sensor.get_finger_forces_output_port(),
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
    sensor = sensing.sensor
    for output, input_port in (
            (desired, tracker.get_desired_forces_input_port()),
            (sensing.pose.get_pose_output_port(), tracker.get_X_WO_input_port()),
            (sensor.get_contact_points_output_port(), tracker.get_contact_points_input_port()),
            (sensor.get_contact_normals_output_port(),
             tracker.get_contact_normals_input_port()),
            (sensing.in_contact, tracker.get_in_contact_input_port())):
        builder.Connect(output, input_port)
    return tracker


def _add_controller(builder, plant, hand: _Hand, params, feedback, desired,
                    fed_back: ForceEstimator, sensing: _Sensing,
                    num_extrinsic: int) -> AdmittanceController:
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
            (sensing.sensor.get_contact_normals_output_port(),
             controller.get_contact_normals_input_port()),
            (sensing.in_contact, controller.get_in_contact_input_port()),
            (plant.get_state_output_port(), controller.get_plant_state_input_port()),
            (controller.get_hand_desired_state_output_port(),
             plant.get_desired_state_input_port(hand.instance)),
            (controller.get_hand_actuation_output_port(),
             plant.get_actuation_input_port(hand.instance))):
        builder.Connect(output, input_port)
    return controller


def _connect_contacts(builder, sensing: _Sensing, system, extrinsic: _Extrinsic):
    """Connects the sensed contacts (which fingers touch: sensing.in_contact), the object's
    pose and the extrinsic contacts: constant, or following the planned contacts in time."""
    sensor = sensing.sensor
    builder.Connect(sensor.get_contact_points_output_port(),
                    system.get_contact_points_input_port())
    builder.Connect(sensor.get_contact_normals_output_port(),
                    system.get_contact_normals_input_port())
    builder.Connect(sensing.in_contact, system.get_in_contact_input_port())
    builder.Connect(sensing.pose.get_pose_output_port(), system.get_X_WO_input_port())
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
