"""Running a scenario: simulate the station, log the signals, judge the run.

    result = RunExperiment(scenario, meshcat=None)
    print(format_summary([result]))   # geodex_drake.experiments.summary
"""

import sys
import time

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from geodex_drake.experiments.metrics import grasp_metrics
from geodex_drake.experiments.result import ExperimentResult, scenario_phases
from geodex_drake.station.motion import GetObjectBody, StationMotion
from geodex_drake.station.scenario import Scenario
from geodex_drake.station.station import MakeStation
from geodex_drake.systems.contact_monitor import RobotContactMonitor

LOG_PERIOD = 0.01  # [s]
# ExperimentResult's signals: the station's output ports they are logged from.
LOGGED_PORTS = {"desired": "force_planner.desired_forces_W",
                "estimated": "force_estimator.estimated_forces_W",
                "raw": "raw_forces.estimated_forces_W",
                "true": "tactile_sensor.true_contact_forces_W",
                "normals": "tactile_sensor.contact_normals_W",
                "in_contact": "tactile_sensor.in_contact",
                "taxel_forces": "tactile_sensor.taxel_forces",
                "planner_status": "force_planner.status",
                "estimator_status": "force_estimator.status",
                "lower_bounds": "force_estimator.saturated_fingers",
                "positions": "plant.state"}
# A pivot with tracking: "desired" is what the controller gets, the plan plus the tracker's
# correction (PivotTracker).
TRACKED_DESIRED = "pivot_tracker.desired_forces_W"
CONTACT_MONITOR = "robot_contact_monitor"  # RunExperiment's RobotContactMonitor, beside the station


def RunExperiment(scenario: Scenario, *, meshcat=None, progress: bool = True,
                  html: str | None = None, motion: StationMotion | None = None) -> ExperimentResult:
    """Simulates `scenario` for its duration and returns the logged result. With
    `progress`, prints the simulated time on one line; with `meshcat`, records the
    run (and writes it to `html` as a self-contained page, if given). motion: what the
    station follows (MakeStation's; default: PlanStationMotion(scenario)).

    Beside the station, a RobotContactMonitor (AddRobotContactMonitor) on the station's
    plant.contact_results logs the object's contacts with the robot's bodies other than
    the grasp's fingertips (ExperimentResult.non_fingertip_contact)."""
    station = MakeStation(scenario, meshcat=meshcat, motion=motion)
    builder = DiagramBuilder()
    builder.AddSystem(station)
    ports = dict(LOGGED_PORTS)
    if station.HasOutputPort(TRACKED_DESIRED):  # the controller gets the tracked forces
        ports["desired"] = TRACKED_DESIRED
    logs = {name: LogVectorOutput(station.GetOutputPort(port), builder, LOG_PERIOD)
            for name, port in ports.items()}
    monitor = AddRobotContactMonitor(builder, station, scenario)
    logs["non_fingertip_contact"] = LogVectorOutput(
        monitor.get_max_contact_force_output_port(), builder, LOG_PERIOD)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(scenario.random_seed))
    simulator.Initialize()
    if meshcat is not None:
        meshcat.StartRecording(frames_per_second=50.0)
    start = time.perf_counter()
    _advance(simulator, scenario, progress, start)
    wall = time.perf_counter() - start
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        if html:
            from geodex_drake.visualization import ScenarioCamera, WriteStaticHtml
            camera_position, camera_target = ScenarioCamera(scenario, station)
            WriteStaticHtml(meshcat, html, camera_position=camera_position,
                            camera_target=camera_target)
    data = {name: log.FindLog(context) for name, log in logs.items()}
    result = result_from_logs(scenario, station.GetSubsystemByName("plant"), data, wall)
    result.metrics = grasp_metrics(result, scenario)
    return result


def AddRobotContactMonitor(builder, station, scenario: Scenario) -> RobotContactMonitor:
    """Adds a RobotContactMonitor named CONTACT_MONITOR to `builder` (which holds the
    MakeStation diagram `station` of `scenario`), fed by the station's
    plant.contact_results: the robot is scenario.robot's arm (if any) and hand, and every
    model instance welded to them that is not welded to the world (the arm's adapter
    plate, say; not the table), the allowed bodies the fingertips of the grasp's fingers
    (the bodies of the robot layout's fingertip frames)."""
    return AddPlantContactMonitor(builder, station.GetSubsystemByName("plant"),
                                  station.GetOutputPort("plant.contact_results"), scenario)


def AddPlantContactMonitor(builder, plant, contact_results, scenario: Scenario
                           ) -> RobotContactMonitor:
    """AddRobotContactMonitor's monitor on `plant` (finalized, of `scenario`) fed by the
    output port `contact_results` (its contact results), for a diagram whose plant is not
    inside a station (the hardware simulation's)."""
    robot = scenario.robot
    hand = plant.GetModelInstanceByName(robot.hand)
    instances = [hand] + ([] if robot.arm is None else [plant.GetModelInstanceByName(robot.arm)])
    layout = robot.layout()
    fingertips = [plant.GetFrameByName(layout.frame_name(finger), hand).body()
                  for finger in scenario.grasp.fingers]
    monitor = builder.AddNamedSystem(CONTACT_MONITOR, RobotContactMonitor(
        plant, GetObjectBody(plant, scenario.object), robot_instances(plant, instances),
        fingertips))
    builder.Connect(contact_results, monitor.get_contact_results_input_port())
    return monitor


def robot_instances(plant, instances) -> list:
    """`instances` and the model instances of every body welded to one of their bodies,
    but those welded to the world (the table): what touches the object as the robot."""
    world = {int(body.index()) for body in plant.GetBodiesWeldedTo(plant.world_body())}
    found = {int(instance): instance for instance in instances}
    for instance in instances:
        for index in plant.GetBodyIndices(instance):
            for body in plant.GetBodiesWeldedTo(plant.get_body(index)):
                if int(body.index()) not in world:
                    found.setdefault(int(body.model_instance()), body.model_instance())
    return list(found.values())


def _advance(simulator, scenario, progress, start):
    """Advances to the end; the progress line is redrawn on a terminal, and printed
    every tenth of the run otherwise (logs, CI)."""
    interactive = progress and sys.stderr.isatty()
    chunk = 0.1 if interactive else scenario.duration / 10
    steps = max(1, int(np.ceil(scenario.duration / chunk)))
    for k in range(1, steps + 1):
        t = min(scenario.duration, k * chunk)
        simulator.AdvanceTo(t)
        if progress:
            rate = t / max(time.perf_counter() - start, 1e-9)
            line = (f"[{scenario.name} {scenario.feedback} seed {scenario.random_seed}] "
                    f"t = {t:5.2f} / {scenario.duration:.2f} s ({rate:.2f}x real time)")
            sys.stderr.write(f"\r{line}" if interactive else f"{line}\n")
            sys.stderr.flush()
    if interactive:
        sys.stderr.write("\n")


def result_from_logs(scenario, plant, data, wall) -> ExperimentResult:
    """The ExperimentResult of a run of `scenario` on `plant` (the finalized plant whose
    state was logged) from `data`, the VectorLogs by LOGGED_PORTS key (their "desired" is
    what the controller got) and "non_fingertip_contact" (the RobotContactMonitor's
    max_contact_force); wall: the run's wall-clock time [s]. Its metrics are left to the
    caller (grasp_metrics)."""
    times = data["desired"].sample_times()
    k = len(times)
    hand_fingers = scenario.robot.layout().fingers
    slots = len(hand_fingers)

    def forces(name):
        return data[name].data().T[:, :3 * slots].reshape(k, slots, 3)

    positions = data["positions"].data().T[:, :plant.num_positions()]
    context = plant.CreateDefaultContext()
    q0 = plant.GetPositions(context)  # the plant's default positions: the planned grasp
    body = GetObjectBody(plant, scenario.object)
    hand_root = plant.GetFrameByName(scenario.robot.hand_root,
                                     plant.GetModelInstanceByName(scenario.robot.hand))
    object_X, hand_X = [], []
    for q in positions:
        plant.SetPositions(context, q)
        object_X.append(body.EvalPoseInWorld(context))
        hand_X.append(hand_root.CalcPoseInWorld(context))
    object_R = np.array([X.rotation().matrix() for X in object_X])
    angle = reference = None
    if scenario.pivot is not None:
        pivot = scenario.pivot.reference()
        angle = pivot.object_angle(object_R[0], object_R)
        reference = pivot.angle(times)
    return ExperimentResult(
        scenario=scenario.name, feedback=scenario.feedback, seed=scenario.random_seed,
        fingers=list(scenario.grasp.fingers), hand_fingers=hand_fingers, times=times,
        desired=forces("desired"),
        estimated=forces("estimated"), raw=forces("raw"), true=forces("true"),
        object_position=np.array([X.translation() for X in object_X]),
        object_rotation=object_R, object_angle_deg=angle, object_angle_reference_deg=reference,
        hand_position=np.array([X.translation() for X in hand_X]),
        hand_rotation=np.array([X.rotation().matrix() for X in hand_X]),
        planner_status=data["planner_status"].data()[0],
        estimator_status=data["estimator_status"].data()[0],
        in_contact=data["in_contact"].data().T > 0.5,
        non_fingertip_contact=data["non_fingertip_contact"].data()[0],
        taxel_forces=data["taxel_forces"].data().T.reshape(k, slots, -1),
        normals=forces("normals"), lower_bounds=data["lower_bounds"].data().T > 0.5,
        phases=scenario_phases(scenario),
        force_error_window=(scenario.metrics.convergence_time, scenario.metrics.lift_end),
        wall_time_s=wall, q0=q0)
