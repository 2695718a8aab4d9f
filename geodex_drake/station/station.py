"""The experiment station: the plant of the scenario (an arm, or none, + the hand + table +
object), the GeoDEx systems, the arm's motion and gravity compensation, in one Diagram
that exports its signals as named output ports.

    station = MakeStation(scenario, meshcat=None)
    builder = DiagramBuilder()
    builder.AddSystem(station)
    log = LogVectorOutput(station.GetOutputPort("force_planner.desired_forces_W"), builder, 0.01)

Subsystems by name: plant, scene_graph, tactile_sensor, object_pose (the simulated robot's
side), robot_model, tactile_contacts, force_estimator, raw_forces, force_planner,
admittance_controller (the controller's, station.control), gravity_compensation, arm_trajectory
(with an arm), for a pivot hand_reference, and pivot_tracker when it tracks (and, with
Meshcat, the visualizers).
"""

from __future__ import annotations

from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
from pydrake.multibody.tree import JointActuatorIndex, PdControllerGains
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import TrajectorySource

from geodex_drake.station.control import AddGeodexControl
from geodex_drake.models import AddGeodexPlant
from geodex_drake.models.fingertip_contact import SetFingertipContact
from geodex_drake.models.robot import HAND
from geodex_drake.station.motion import (GetModelInstance, GetObjectBody, PlanStationMotion,
                                         StationMotion)
from geodex_drake.station.scenario import Scenario


def MakeStation(scenario: Scenario, *, meshcat=None,
                motion: StationMotion | None = None) -> Diagram:
    """The station Diagram of `scenario`, named geodex_station_<scenario name>.

    motion: what the arm and the hand follow (default: PlanStationMotion(scenario)). The
    plant's default positions are motion.q0, so the Diagram's default context (and a
    random one: nothing in the plant is random) starts at the grasp; the admittance
    controller's desired hand positions start there too. The robot's parts are
    scenario.robot's: with an arm its joints follow motion.arm_trajectory (an
    "arm_trajectory" source on its desired state); with none (robot.arm null, the hand
    welded in place) the motion has no arm trajectory and the Diagram no arm source. The
    systems' per-finger ports have one slot per finger of the robot's layout (its sensed
    fingers), and drive and judge the grasp's. With `meshcat`, Drake's MeshcatVisualizer
    and the ForceVisualizer (AddGeodexVisualization) are added inside.
    Raises ValueError naming a scenario field that cannot run (Scenario.check, once).

    Every output port of every subsystem the station adds by name (the plant, the scene
    graph, the GeoDEx systems, the arm's and the hand's references, the gravity
    compensation) is exported as "<subsystem>.<port>", e.g.
    "force_planner.desired_forces_W" or "tactile_sensor.taxel_forces"; each port's units
    and frames are in its system's docstring (docs/systems.md, "Station ports"). Which of
    force_estimator.estimated_forces_W and raw_forces.estimated_forces_W is fed back is
    scenario.feedback.
    """
    scenario.check()
    if motion is None:
        motion = PlanStationMotion(scenario, checked=True)
    builder = DiagramBuilder()
    plant, scene_graph = AddStationPlant(builder, scenario, motion)
    systems = AddGeodexControl(builder, plant, **controller_arguments(plant, scenario, motion),
                               tactile=scenario.tactile, scene_graph=scene_graph,
                               gravity_compensation=True)
    added = [plant, scene_graph, *systems.named().values(),
             *_add_references(builder, plant, systems, scenario.robot, motion)]
    if meshcat is not None:
        from geodex_drake.visualization import AddGeodexVisualization
        AddGeodexVisualization(builder, meshcat, plant, scene_graph, systems,
                               fingers=list(scenario.grasp.fingers))
    for system in added:
        for index in range(system.num_output_ports()):
            port = system.get_output_port(index)
            builder.ExportOutput(port, f"{system.get_name()}.{port.get_name()}")
    diagram = builder.Build()
    diagram.set_name(f"geodex_station_{scenario.name or scenario.object}")
    return diagram


def AddStationPlant(builder, scenario: Scenario, motion: StationMotion):
    """Adds the scenario's plant and SceneGraph to `builder`: its directives, the fingertips'
    contact model and the hand's PD gains, finalized, with motion.q0 as its default
    positions (ValueError unless `motion` fits the plant). Returns (plant, scene_graph)."""
    plant, scene_graph, parser = AddGeodexPlant(builder, plant_config=scenario.plant_config)
    ProcessModelDirectives(ModelDirectives(directives=scenario.directives), plant, parser)
    SetFingertipContact(plant, scene_graph, scenario.fingertip_contact)
    SetHandGains(plant, scenario.hand_gains, hand=scenario.robot.hand)
    plant.Finalize()
    _check_motion(motion, plant, scenario.robot.arm)
    plant.SetDefaultPositions(motion.q0)
    return plant, scene_graph


def controller_arguments(plant, scenario: Scenario, motion: StationMotion) -> dict:
    """AddGeodexController's keyword arguments for the scenario's robot, object, grasp and
    systems, on `plant` (the simulated plant, or the controller's model of it: the same
    directives)."""
    object_body = GetObjectBody(plant, scenario.object)
    layout, pivot, robot = scenario.robot.layout(), scenario.pivot, scenario.robot
    X_WO0 = None if pivot is None else object_body.EvalPoseInWorld(plant.CreateDefaultContext())
    return dict(
        object_body=object_body, object_params=scenario.object_params,
        estimator=scenario.estimator, planner=scenario.planner,
        admittance=scenario.admittance, layout=layout, hand_fingers=layout.fingers,
        fingers=list(scenario.grasp.fingers),
        hand_model_instance=GetModelInstance(plant, robot.hand, "robot.hand"),
        arm_model_instance=(None if robot.arm is None
                            else GetModelInstance(plant, robot.arm, "robot.arm")),
        feedback=scenario.feedback, effort_check=scenario.effort_check,
        planned_contacts=motion.planned_contacts,
        pivot=None if pivot is None else pivot.reference(),
        pivot_tracking=None if pivot is None else pivot.tracking, X_WO0=X_WO0)


def _add_references(builder, plant, systems, robot, motion: StationMotion) -> list:
    """The motion's sources: the hand's reference for a pivot (to the controller) and,
    with an arm, the arm's trajectory (to its desired state)."""
    added = []
    if motion.hand_reference is not None:
        reference = builder.AddNamedSystem(
            "hand_reference", TrajectorySource(motion.hand_reference, output_derivative_order=1))
        builder.Connect(reference.get_output_port(),
                        systems.admittance_controller.get_hand_reference_state_input_port())
        added.append(reference)
    if robot.arm is not None:
        source = builder.AddNamedSystem("arm_trajectory", TrajectorySource(
            motion.arm_trajectory, output_derivative_order=1))
        builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(
            GetModelInstance(plant, robot.arm, "robot.arm")))
        added.append(source)
    return added


def _check_motion(motion, plant, arm) -> None:
    """ValueError unless `motion` is a StationMotion of this plant: q0 of its size, and
    an arm trajectory exactly when the robot has an arm (`arm`, its name, or None)."""
    if not isinstance(motion, StationMotion) or motion.q0.shape != (plant.num_positions(),):
        raise ValueError(f"motion must be a StationMotion with q0 of size "
                         f"{plant.num_positions()}, got {motion!r}")
    if (arm is None) != (motion.arm_trajectory is None):
        raise ValueError(f"motion.arm_trajectory must be {'None' if arm is None else 'given'} "
                         f"with robot.arm={arm!r}, got {motion.arm_trajectory!r}")


def SetHandGains(plant, gains, *, hand: str = HAND) -> None:
    """Sets the hand's joint PD gains where `gains` (a HandGains: p [N*m/rad], d
    [N*m*s/rad], None keeps the model's) says so, on every actuator of the model
    instance named `hand`; call it before plant.Finalize()."""
    hand = GetModelInstance(plant, hand, "robot.hand")
    for index in range(plant.num_actuators()):  # (GetJointActuatorIndices needs Finalize)
        actuator = plant.get_joint_actuator(JointActuatorIndex(index))
        if actuator.model_instance() != hand:
            continue
        model = actuator.get_controller_gains()
        actuator.set_controller_gains(PdControllerGains(
            p=model.p if gains.p is None else gains.p,
            d=model.d if gains.d is None else gains.d))
