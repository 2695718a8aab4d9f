"""The hardware split over Drake's LCM: a simulated robot that speaks only the robot's messages,
and the GeoDEx controller as a Diagram that reads and writes only those messages.

    lcm = DrakeLcm(DEFAULT_LCM_URL)
    builder = DiagramBuilder()
    builder.AddSystem(LcmInterfaceSystem(lcm))     # one, for everything on `lcm`
    sim = AddHardwareSim(builder, scenario, lcm)       # the `hardware-sim` process's
    controller = AddLcmController(builder, scenario, lcm)  # the `controller` process's

The channels (CHANNELS) and their messages:

    ALLEGRO_STATUS   lcmt_allegro_status  robot -> controller, every 3 ms (the Allegro's CAN loop)
    ALLEGRO_COMMAND  lcmt_allegro_command controller -> robot, every admittance update
    PANDA_STATUS     lcmt_panda_status    robot -> controller, every 2 ms (ARM_PERIOD)
    PANDA_COMMAND    lcmt_panda_command   controller -> robot, position mode, every 2 ms
    GEODEX_TACTILE   lcmt_scope           robot -> controller, every tactile period
    GEODEX_OBJECT_POSE lcmt_scope         motion capture -> controller, every frame
    GEODEX_CONTROLLER_STATUS lcmt_scope   controller -> anyone (the simulator logs it)

Nothing of the plant's state is on the bus: the simulator keeps its ground truth (the plant's
state, the true contact forces) for judging the run. The layouts of the lcmt_scope messages are
TACTILE_FIELDS, POSE_FIELDS and controller_status_sizes().
"""

from __future__ import annotations

import dataclasses as dc
import urllib.parse

import numpy as np
from drake import (lcmt_allegro_command, lcmt_allegro_status, lcmt_panda_command,
                   lcmt_panda_status, lcmt_scope)
from pydrake.manipulation import (PandaCommandReceiver, PandaCommandSender, PandaControlMode,
                                  PandaStatusReceiver, PandaStatusSender)
from pydrake.multibody.parsing import ModelDirectives, Parser, ProcessModelDirectives
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import OutputPort
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import (ConstantVectorSource, MatrixGain, Multiplexer,
                                        StateInterpolatorWithDiscreteDerivative,
                                        TrajectorySource)

from geodex_drake.models.catalog import ConfigurePackageMap
from geodex_drake.station.control import (AddGeodexController, AddSimulatedRobot,
                                          GeodexSystems, RobotOutputs)
from geodex_drake.station.motion import (GetModelInstance, GetObjectBody, PlanStationMotion,
                                         StationMotion)
from geodex_drake.station.scenario import Scenario
from geodex_drake.station.station import AddStationPlant, controller_arguments
from geodex_drake.geometry.checks import choice, positive
from geodex_drake.systems.allegro_lcm import (ALLEGRO_PERIOD, ALLEGRO_TORQUE_CAPS,
                                              AllegroCommandReceiver, AllegroCommandSender,
                                              AllegroStatusReceiver, AllegroStatusSender,
                                              allegro_order)
from geodex_drake.systems.common import FEEDBACK
from geodex_drake.systems.gravity_compensation import GravityCompensation
from geodex_drake.systems.motion_capture import (AddMotionCaptureNoise, MotionCapture,
                                                 MotionCaptureParams)
from geodex_drake.systems.scope_messages import (PoseToVector, ScopeReceiver, ScopeSender,
                                                 VectorToPose)
from geodex_drake.systems.stale_inputs import StaleInputs

CHANNELS = {"hand_status": "ALLEGRO_STATUS", "hand_command": "ALLEGRO_COMMAND",
            "arm_status": "PANDA_STATUS", "arm_command": "PANDA_COMMAND",
            "tactile": "GEODEX_TACTILE", "object_pose": "GEODEX_OBJECT_POSE",
            "controller_status": "GEODEX_CONTROLLER_STATUS"}
# UDP multicast with ttl=0: the messages never leave this machine.
DEFAULT_LCM_URL = "udpm://239.241.129.92:20185?ttl=0"
# [s] the arm's status and position commands: the simulated plant's step (2 ms), not the
# real FR3's 1 kHz loop, since a message between two plant steps changes nothing in the
# simulation and every message costs the receiving simulation a state update (a real FR3
# wants 1 kHz commands: AddLcmController's arm_period).
ARM_PERIOD = 0.002
POSE_FIELDS = {"pose": 7}  # [x, y, z, qw, qx, qy, qz] of X_WO [m]
FEEDBACK_CODES = {name: float(code) for code, name in enumerate(FEEDBACK)}
# The hand's feed-forward torque caps: "allegro", the real hand's (ALLEGRO_TORQUE_CAPS, the
# ROS v4 driver's PWM caps); "model", the simulated model's effort limits (those the
# one-process station's hand has).
TORQUE_CAPS = ("allegro", "model")


def hand_torque_caps(plant, hand, which: str = "allegro") -> np.ndarray:
    """The hand's torque caps in the hardware's joint order [N*m] (TORQUE_CAPS)."""
    choice("hand_torque_caps", which, TORQUE_CAPS)
    if which == "allegro":
        return ALLEGRO_TORQUE_CAPS.copy()
    limits = np.array([plant.get_joint_actuator(index).effort_limit()
                       for index in plant.GetJointActuatorIndices(hand)])
    return limits[allegro_order(hand_joint_names(plant, hand))]


def check_local_lcm_url(url: str, *, allow_remote: bool = False) -> str:
    """`url` if it keeps every message on this machine: memq:// (one process), or udpm://
    with ttl=0 (a missing ttl is LCM's default, 0); else a ValueError naming it, unless
    allow_remote."""
    if not isinstance(url, str) or not url:
        raise ValueError(f"lcm_url must be an LCM URL (memq:// or udpm://...), got {url!r}")
    parsed = urllib.parse.urlparse(url)
    if parsed.scheme == "memq":
        return url
    if parsed.scheme != "udpm":
        raise ValueError(f"lcm_url must be memq:// or udpm://HOST:PORT?ttl=0, got {url!r}")
    ttl = urllib.parse.parse_qs(parsed.query).get("ttl", ["0"])[-1]
    if ttl != "0" and not allow_remote:
        raise ValueError(f"lcm_url {url!r} has ttl={ttl}: its messages would leave this "
                         f"machine; use ttl=0, or allow it explicitly (allow_remote)")
    return url


def tactile_fields(scenario: Scenario) -> dict:
    """GEODEX_TACTILE's layout: {name: size}, in order (k fingertips of N taxels each, in the
    robot layout's finger order; readings finger-major [N], then the flags)."""
    layout = scenario.robot.layout()
    k = len(layout.fingers)
    return {"taxel_forces": k * layout.num_taxels, "in_contact": k, "saturated": k}


def controller_status_sizes(scenario: Scenario, motion: StationMotion) -> dict:
    """GEODEX_CONTROLLER_STATUS's layout: {name: size}, in order. The forces (ON the object
    in W [N], the k hand fingers then the e extrinsic contacts) are what the controller acts
    on: desired (the plan, or with a pivot's tracking the tracked forces), estimated (the
    estimator's), raw (the raw readings'); then the planner's and the estimator's status
    codes, the estimator's lower-bound flags (k), hold, the feedback code (FEEDBACK_CODES)
    and the utime of the tactile message the update read [s]."""
    k = len(scenario.robot.layout().fingers)
    planned = motion.planned_contacts
    e = 0 if planned is None else int(np.shape(planned.extrinsic_points)[1])
    forces = 3 * (k + e)
    return {"desired": forces, "estimated": forces, "raw": forces, "planner_status": 1,
            "estimator_status": 1, "lower_bounds": k, "hold": 1, "feedback": 1,
            "tactile_utime": 1}


@dc.dataclass
class HardwareSim:
    """AddHardwareSim's parts. logged: the ports a run is judged from, by the keys of
    experiments.run.LOGGED_PORTS (the plant's and the sensor's ground truth, and the
    controller's status as received); contact_results: the plant's; hand_driver: the
    simulated Allegro driver (its status: accepted, refused, expired); the command
    subscribers (to wait for a controller); controller_feedback: the feedback code the
    controller reports (FEEDBACK_CODES; status zeros until it does); arm_command_stale: 1.0
    while the arm's commands are older than the arm's timeout; publishers: the robot's
    status publishers (hand, arm, tactile, pose), whose ForcedPublish lets a controller see
    the robot before the simulation starts (PublishRobotStatus)."""

    plant: object
    scene_graph: object
    logged: dict
    contact_results: OutputPort
    hand_driver: AllegroCommandReceiver
    hand_command_subscriber: LcmSubscriberSystem
    arm_command_subscriber: LcmSubscriberSystem | None
    controller_status_subscriber: LcmSubscriberSystem
    controller_feedback: OutputPort
    controller_status_received: OutputPort
    arm_command_stale: OutputPort | None
    publishers: list


def AddHardwareSim(builder, scenario: Scenario, lcm, *, motion: StationMotion | None = None,
                   hand_timeout: float | None = 0.1, arm_timeout: float = 0.05,
                   motion_capture: MotionCaptureParams | None = None,
                   torque_caps: str = "allegro") -> HardwareSim:
    """The simulated robot on `lcm`: the scenario's plant (the robot at motion.q0), the
    tactile sensor model, a motion capture of the object (MotionCapture, the paper's
    accuracy by default) and the drivers: the Allegro's (AllegroCommandReceiver: holds its
    last command, and drops the feed-forward torque when commands stop for hand_timeout
    [s], None never; it refuses a torque above hand_torque_caps(torque_caps)), the FR3's (pydrake's Panda systems, position mode; the arm holds its
    last command, and arm_command_stale reports commands older than arm_timeout [s], as
    drake-franka-driver's expiry), and both robots' gravity compensation (the FR3's
    controller does its own; the Allegro's ROS PD does not, docs/hardware.md). It publishes
    only the robot's messages (CHANNELS), and keeps its ground truth for judging. Add one
    LcmInterfaceSystem(lcm) to `builder` for it."""
    scenario.check()
    motion = PlanStationMotion(scenario, checked=True) if motion is None else motion
    motion_capture = MotionCaptureParams() if motion_capture is None else motion_capture
    plant, scene_graph = AddStationPlant(builder, scenario, motion)
    robot = scenario.robot
    hand = GetModelInstance(plant, robot.hand, "robot.hand")
    arm = None if robot.arm is None else GetModelInstance(plant, robot.arm, "robot.arm")
    object_body = GetObjectBody(plant, scenario.object)
    gravity = builder.AddNamedSystem("gravity_compensation", GravityCompensation(plant))
    builder.Connect(plant.get_state_output_port(), gravity.get_plant_state_input_port())
    builder.Connect(gravity.get_actuation_output_port(), plant.get_actuation_input_port())
    mocap = builder.AddNamedSystem("motion_capture",
                                   MotionCapture(plant, object_body, motion_capture))
    builder.Connect(plant.get_body_poses_output_port(), mocap.get_body_poses_input_port())
    layout = robot.layout()
    simulated = AddSimulatedRobot(
        builder, plant, object_body=object_body, tactile=scenario.tactile,
        hand_model_instance=hand, arm_model_instance=arm, layout=layout,
        hand_fingers=layout.fingers, scene_graph=scene_graph,
        object_pose=mocap.get_pose_output_port())
    # After the sensor's random sources, so that a seed draws the sensor's errors as the
    # one-process station does (Diagram.SetRandomContext seeds them in order).
    AddMotionCaptureNoise(builder, mocap)
    driver, hand_subscriber, hand_publisher = _add_hand_driver(
        builder, plant, hand, lcm, hand_timeout, hand_torque_caps(plant, hand, torque_caps))
    publishers = [hand_publisher]
    arm_subscriber = arm_stale = None
    if arm is not None:
        arm_subscriber, arm_stale, arm_publisher = _add_arm_driver(builder, plant, arm, lcm,
                                                                   arm_timeout)
        publishers.append(arm_publisher)
    sensor = simulated.sensor
    publishers.append(_publish(
        builder, lcm, "tactile", lcmt_scope, ScopeSender(tactile_fields(scenario)),
        [sensor.get_taxel_forces_output_port(), sensor.get_in_contact_output_port(),
         sensor.get_saturated_output_port()], scenario.tactile.period))
    to_vector = builder.AddSystem(PoseToVector())
    builder.Connect(mocap.get_pose_output_port(), to_vector.get_input_port())
    publishers.append(_publish(builder, lcm, "object_pose", lcmt_scope,
                               ScopeSender(POSE_FIELDS), [to_vector.get_output_port()],
                               motion_capture.period))
    status_subscriber, status = _subscribe(
        builder, lcm, "controller_status", lcmt_scope,
        ScopeReceiver(controller_status_sizes(scenario, motion)))
    logged = {"desired": status.GetOutputPort("desired"),
              "estimated": status.GetOutputPort("estimated"),
              "raw": status.GetOutputPort("raw"),
              "true": sensor.get_true_contact_forces_output_port(),
              "normals": sensor.get_contact_normals_output_port(),
              "in_contact": sensor.get_in_contact_output_port(),
              "taxel_forces": sensor.get_taxel_forces_output_port(),
              "planner_status": status.GetOutputPort("planner_status"),
              "estimator_status": status.GetOutputPort("estimator_status"),
              "lower_bounds": status.GetOutputPort("lower_bounds"),
              "positions": plant.get_state_output_port()}
    return HardwareSim(plant=plant, scene_graph=scene_graph, logged=logged,
                       contact_results=plant.get_contact_results_output_port(),
                       hand_driver=driver, hand_command_subscriber=hand_subscriber,
                       arm_command_subscriber=arm_subscriber,
                       controller_status_subscriber=status_subscriber,
                       controller_feedback=status.GetOutputPort("feedback"),
                       controller_status_received=status.GetOutputPort("received"),
                       arm_command_stale=arm_stale, publishers=publishers)


def PublishRobotStatus(sim: HardwareSim, root_context) -> None:
    """Publishes the robot's status messages now (hand, arm, tactile, pose), from the
    simulation's `root_context`: what a robot's drivers send before any command, so that a
    controller can start from the measured state."""
    for publisher in sim.publishers:
        publisher.ForcedPublish(publisher.GetMyContextFromRoot(root_context))


def _add_hand_driver(builder, plant, hand, lcm, timeout, caps):
    """The simulated Allegro: commands in, the PD's desired state and the feed-forward
    torque to the plant, the status out every ALLEGRO_PERIOD."""
    joints = hand_joint_names(plant, hand)
    subscriber, driver = _subscribe(builder, lcm, "hand_command", lcmt_allegro_command,
                                    AllegroCommandReceiver(joints, timeout=timeout,
                                                           torque_caps=caps),
                                    name="allegro_driver")
    positions = builder.AddSystem(_position_selector(plant, hand))
    builder.Connect(plant.get_state_output_port(hand), positions.get_input_port())
    builder.Connect(positions.get_output_port(), driver.GetInputPort("position_measured"))
    builder.Connect(driver.GetOutputPort("desired_state"), plant.get_desired_state_input_port(hand))
    builder.Connect(driver.GetOutputPort("torque"), plant.get_actuation_input_port(hand))
    publisher = _publish(builder, lcm, "hand_status", lcmt_allegro_status,
                         AllegroStatusSender(joints),
                         [plant.get_state_output_port(hand), driver.GetOutputPort("position"),
                          plant.get_net_actuation_output_port(hand)], ALLEGRO_PERIOD)
    return driver, subscriber, publisher


def _add_arm_driver(builder, plant, arm, lcm, timeout):
    """The simulated FR3 in position mode: the command's positions, differentiated, to the
    arm's PD; the status out every ARM_PERIOD; the commands' staleness reported."""
    n = plant.num_positions(arm)
    _, receiver = _subscribe(builder, lcm, "arm_command", lcmt_panda_command,
                             PandaCommandReceiver(n, PandaControlMode.kPosition), cpp=True,
                             name="panda_driver")
    positions = builder.AddSystem(_position_selector(plant, arm))
    builder.Connect(plant.get_state_output_port(arm), positions.get_input_port())
    builder.Connect(positions.get_output_port(), receiver.GetInputPort("position_measured"))
    interpolator = builder.AddSystem(StateInterpolatorWithDiscreteDerivative(
        n, plant.time_step(), suppress_initial_transient=True))
    builder.Connect(receiver.GetOutputPort("position"), interpolator.get_input_port())
    builder.Connect(interpolator.get_output_port(), plant.get_desired_state_input_port(arm))
    velocities = builder.AddSystem(MatrixGain(np.hstack([np.zeros((n, n)), np.eye(n)])))
    builder.Connect(plant.get_state_output_port(arm), velocities.get_input_port())
    sender = PandaStatusSender(n)
    torque = plant.get_net_actuation_output_port(arm)
    inputs = {"position_commanded": receiver.GetOutputPort("position"),
              "position_measured": positions.get_output_port(),
              "velocity_measured": velocities.get_output_port(),
              "torque_commanded": torque, "torque_measured": torque}
    publisher = _publish(builder, lcm, "arm_status", lcmt_panda_status, sender, [],
                         ARM_PERIOD, cpp=True)
    for name, output in inputs.items():
        builder.Connect(output, sender.GetInputPort(name))
    # The commands' age, read from a Python decoding of the same channel.
    subscriber, _ = _subscribe(builder, lcm, "arm_command", lcmt_panda_command)
    watch = builder.AddNamedSystem("panda_command_watch", StaleInputs(
        {"arm_command": lcmt_panda_command()}, stale_after=timeout))
    builder.Connect(subscriber.get_output_port(), watch.get_input_port(0))
    return subscriber, watch.get_hold_output_port(), publisher


@dc.dataclass
class LcmController:
    """AddLcmController's parts: the GeoDEx systems, hold (1: an input is stale) and stale
    (a flag per watched input, in the order of stale_names), the status subscribers by
    CHANNELS key (to wait for the robot), the controller's model plant, and torque_clipped
    (a flag per hand joint, actuator order: its feed-forward was clipped to its cap)."""

    systems: GeodexSystems
    hold: OutputPort
    stale: OutputPort
    stale_names: tuple
    status_subscribers: dict
    model_plant: MultibodyPlant
    torque_clipped: OutputPort


def AddLcmController(builder, scenario: Scenario, lcm, *, motion: StationMotion | None = None,
                     stale_after: float = 0.1, torque_caps: str = "allegro",
                     arm_period: float = ARM_PERIOD) -> LcmController:
    """The GeoDEx controller on `lcm`, as the `controller` process runs it: the receivers of
    the robot's messages as the robot interface (RobotOutputs), AddGeodexController on a
    model of the scenario's plant (MakeModelPlant: it knows the models and the plan, never
    the plant's state), the arm's planned motion as FR3 position commands, and the hand's
    commands and the controller's status out. While an input has not changed for
    stale_after [s] (or has not come yet), `hold` is 1: the hand holds its positions and
    commands no force (AdmittanceController's hold). The feed-forward torques are clipped
    to hand_torque_caps(torque_caps), and flagged (AllegroCommandSender's torque_clipped).
    scenario.feedback is the force fed back. arm_period [s]: how often the arm's position
    is commanded (ARM_PERIOD; 0.001 for a real FR3's 1 kHz loop). Add one
    LcmInterfaceSystem(lcm) to `builder` for it."""
    scenario.check()
    motion = PlanStationMotion(scenario, checked=True) if motion is None else motion
    plant = MakeModelPlant(scenario, motion)
    robot = scenario.robot
    hand = GetModelInstance(plant, robot.hand, "robot.hand")
    arm = None if robot.arm is None else GetModelInstance(plant, robot.arm, "robot.arm")
    joints = hand_joint_names(plant, hand)
    subscribers = {}
    subscribers["hand_status"], hand_status = _subscribe(
        builder, lcm, "hand_status", lcmt_allegro_status, AllegroStatusReceiver(joints))
    subscribers["tactile"], tactile = _subscribe(builder, lcm, "tactile", lcmt_scope,
                                                 ScopeReceiver(tactile_fields(scenario)))
    subscribers["object_pose"], pose = _subscribe(builder, lcm, "object_pose", lcmt_scope,
                                                  ScopeReceiver(POSE_FIELDS))
    to_pose = builder.AddSystem(VectorToPose())
    builder.Connect(pose.GetOutputPort("pose"), to_pose.get_input_port())
    arm_state = None
    if arm is not None:
        n = plant.num_positions(arm)
        _, arm_status = _subscribe(builder, lcm, "arm_status", lcmt_panda_status,
                                   PandaStatusReceiver(n), cpp=True)
        subscribers["arm_status"], _ = _subscribe(builder, lcm, "arm_status",
                                                  lcmt_panda_status)  # for its age
        state = builder.AddSystem(Multiplexer([n, n]))
        builder.Connect(arm_status.GetOutputPort("position_measured"), state.get_input_port(0))
        builder.Connect(arm_status.GetOutputPort("velocity_measured"), state.get_input_port(1))
        arm_state = state.get_output_port()
    models = {"hand_status": lcmt_allegro_status(), "arm_status": lcmt_panda_status(),
              "tactile": lcmt_scope(), "object_pose": lcmt_scope()}
    watched = {key: models[key] for key in subscribers}
    stale = builder.AddNamedSystem("stale_inputs", StaleInputs(watched,
                                                               stale_after=stale_after))
    for index, key in enumerate(watched):
        builder.Connect(subscribers[key].get_output_port(), stale.get_input_port(index))
    outputs = RobotOutputs(
        hand_state=hand_status.GetOutputPort("state"),
        hand_torque=hand_status.GetOutputPort("torque_commanded"),
        taxel_forces=tactile.GetOutputPort("taxel_forces"),
        in_contact=tactile.GetOutputPort("in_contact"),
        saturated=tactile.GetOutputPort("saturated"),
        object_pose=to_pose.get_output_port(), arm_state=arm_state,
        hold=stale.get_hold_output_port())
    systems = AddGeodexController(builder, plant, outputs,
                                  **controller_arguments(plant, scenario, motion))
    controller = systems.admittance_controller
    period = scenario.admittance.period
    sender = AllegroCommandSender(joints, torque_caps=hand_torque_caps(plant, hand, torque_caps))
    _publish(builder, lcm, "hand_command", lcmt_allegro_command, sender,
             [controller.get_hand_position_command_output_port(),
              controller.get_hand_actuation_output_port()], period)
    if motion.hand_reference is not None:
        reference = builder.AddNamedSystem("hand_reference", TrajectorySource(
            motion.hand_reference, output_derivative_order=1))
        builder.Connect(reference.get_output_port(),
                        controller.get_hand_reference_state_input_port())
    if arm is not None:
        source = builder.AddNamedSystem("arm_trajectory",
                                        TrajectorySource(motion.arm_trajectory))
        _publish(builder, lcm, "arm_command", lcmt_panda_command, PandaCommandSender(
            plant.num_positions(arm), PandaControlMode.kPosition),
            [source.get_output_port()], positive("arm_period", arm_period), cpp=True)
    _publish_status(builder, lcm, scenario, motion, systems, stale, tactile, period)
    return LcmController(systems=systems, hold=stale.get_hold_output_port(),
                         stale=stale.get_stale_output_port(), stale_names=stale.names,
                         status_subscribers=subscribers, model_plant=plant,
                         torque_clipped=sender.get_torque_clipped_output_port())


def _publish_status(builder, lcm, scenario, motion, systems: GeodexSystems, stale, tactile,
                    period) -> None:
    desired = (systems.pivot_tracker if systems.pivot_tracker is not None
               else systems.force_planner).get_desired_forces_output_port()
    feedback = builder.AddSystem(ConstantVectorSource([FEEDBACK_CODES[scenario.feedback]]))
    _publish(builder, lcm, "controller_status", lcmt_scope, ScopeSender(
        controller_status_sizes(scenario, motion)),
        [desired, systems.force_estimator.get_estimated_forces_output_port(),
         systems.raw_forces.get_estimated_forces_output_port(),
         systems.force_planner.get_status_output_port(),
         systems.force_estimator.get_status_output_port(),
         systems.force_estimator.get_saturated_fingers_output_port(),
         stale.get_hold_output_port(), feedback.get_output_port(),
         tactile.GetOutputPort("utime")], period)


def MakeModelPlant(scenario: Scenario, motion: StationMotion) -> MultibodyPlant:
    """The controller's model of the robot and the object: a MultibodyPlant of the scenario's
    directives, finalized, with motion.q0 as its default positions, in no Diagram (its
    state is never simulated; the controller's systems read its kinematics)."""
    plant = MultibodyPlant(time_step=scenario.plant_config.time_step)
    parser = Parser(plant)
    ConfigurePackageMap(parser.package_map())
    ProcessModelDirectives(ModelDirectives(directives=scenario.directives), plant, parser)
    plant.Finalize()
    plant.SetDefaultPositions(motion.q0)
    return plant


def hand_joint_names(plant, hand) -> list:
    """The hand's actuated joints' names, in actuator order; a ValueError unless that is
    also the order of the hand's positions (the status carries the instance's state)."""
    joints = [plant.get_joint_actuator(index).joint()
              for index in plant.GetJointActuatorIndices(hand)]
    starts = [joint.position_start() for joint in joints]
    if starts != sorted(starts) or len(joints) != plant.num_positions(hand):
        raise ValueError(f"robot.hand: its actuated joints must be all its joints, declared "
                         f"in actuator order, for the Allegro messages; got "
                         f"{[joint.name() for joint in joints]}")
    return [joint.name() for joint in joints]


def _position_selector(plant, instance) -> MatrixGain:
    """[q; v] of `instance` -> q."""
    n, m = plant.num_positions(instance), plant.num_velocities(instance)
    return MatrixGain(np.hstack([np.eye(n), np.zeros((n, m))]))


def _subscribe(builder, lcm, key, lcm_type, decoder=None, *, cpp=False, name=None):
    """An LcmSubscriberSystem of CHANNELS[key] (messages of `lcm_type`; C++ values with
    `cpp`, for pydrake's C++ decoders) into `decoder`'s first input, if given; returns
    (subscriber, decoder)."""
    subscriber = builder.AddNamedSystem(
        f"{key}{'_cpp' if cpp else ''}_subscriber",
        LcmSubscriberSystem.Make(CHANNELS[key], lcm_type, lcm, use_cpp_serializer=cpp))
    if decoder is not None:
        decoder = builder.AddNamedSystem(name or f"{key}_receiver", decoder)
        builder.Connect(subscriber.get_output_port(), decoder.get_input_port(0))
    return subscriber, decoder


def _publish(builder, lcm, key, lcm_type, encoder, inputs, period, *, cpp=False):
    """`encoder` (its inputs fed by `inputs`, in order) published on CHANNELS[key] as
    `lcm_type` (a C++ value with `cpp`) every `period` [s]; returns the publisher."""
    encoder = builder.AddNamedSystem(f"{key}_sender", encoder)
    for index, output in enumerate(inputs):
        builder.Connect(output, encoder.get_input_port(index))
    publisher = builder.AddNamedSystem(f"{key}_publisher", LcmPublisherSystem.Make(
        CHANNELS[key], lcm_type, lcm, publish_period=period, use_cpp_serializer=cpp))
    builder.Connect(encoder.get_output_port(0), publisher.get_input_port())
    return publisher
