"""The station builds for every scenario (with an arm or none), a short run logs and
scores it, and the grasp's inverse kinematics meets its constraints from any start."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator

from geodex_drake.experiments.run import RunExperiment
from geodex_drake.experiments.trials import trial_overrides
from geodex_drake.models.taxels import FINGERS
from geodex_drake.station.grasping import InverseKinematicsError, SolveGrasp
from geodex_drake.station.motion import PlanStationMotion, StationMotion
from geodex_drake.station.scenario import LoadScenario, scenario_names
from geodex_drake.station.station import MakeStation

SUBSYSTEMS = {"plant", "scene_graph", "tactile_sensor", "force_estimator", "force_planner",
              "admittance_controller", "raw_forces", "object_pose", "gravity_compensation",
              "robot_model", "tactile_contacts"}
OUTPUT_PORTS = {
    "plant.state", "plant.body_poses", "plant.contact_results", "scene_graph.query",
    "tactile_sensor.taxel_forces", "tactile_sensor.finger_forces",
    "tactile_sensor.contact_points_W", "tactile_sensor.contact_normals_W",
    "tactile_sensor.in_contact", "tactile_sensor.saturated",
    "tactile_sensor.true_contact_forces_W",
    "tactile_sensor.true_finger_forces", "object_pose.X_WB",
    "force_estimator.estimated_forces_W", "force_estimator.status",
    "force_estimator.saturated_fingers", "force_estimator.missing_fingers",
    "force_estimator.observable_W", "raw_forces.observable_W",
    "raw_forces.estimated_forces_W", "raw_forces.status",
    "force_planner.desired_forces_W", "force_planner.margin", "force_planner.status",
    "admittance_controller.hand_desired_state", "admittance_controller.hand_actuation"}


def skin_errors(plant, context, scenario) -> np.ndarray:
    """Per grasp finger, how far [m] its skin point (the fingertip's centre plus the tip
    radius along the contact normal) is from where the grasp puts it (the contact point,
    `squeeze` deep), at the context's positions."""
    layout = scenario.robot.layout()
    hand = plant.GetModelInstanceByName(scenario.robot.hand)
    X_WO = plant.GetBodyByName(scenario.object).EvalPoseInWorld(context)
    errors = []
    for finger, p_OC, n_O in zip(scenario.grasp.fingers, scenario.grasp.contact_points,
                                 scenario.grasp.contact_normals):
        p_WF = plant.GetFrameByName(layout.frame_name(finger), hand).CalcPoseInWorld(
            context).translation()
        n_O = np.asarray(n_O) / np.linalg.norm(n_O)
        skin_point = X_WO.inverse() @ p_WF + layout.radius * n_O
        errors.append(np.linalg.norm(skin_point - (np.asarray(p_OC)
                                                   + scenario.grasp.squeeze * n_O)))
    return np.array(errors)


def pad_angles(plant, context, scenario) -> np.ndarray:
    """Per grasp finger, the angle [rad] between its pad normal (+x of the fingertip
    frame) and the contact normal."""
    layout = scenario.robot.layout()
    hand = plant.GetModelInstanceByName(scenario.robot.hand)
    R_WO = plant.GetBodyByName(scenario.object).EvalPoseInWorld(context).rotation()
    angles = []
    for finger, n_O in zip(scenario.grasp.fingers, scenario.grasp.contact_normals):
        pad_W = plant.GetFrameByName(layout.frame_name(finger), hand).CalcPoseInWorld(
            context).rotation().matrix()[:, 0]
        n_W = R_WO @ (np.asarray(n_O) / np.linalg.norm(n_O))
        angles.append(np.arccos(np.clip(pad_W @ n_W, -1.0, 1.0)))
    return np.array(angles)


def actuated_positions(plant, context, instance_name):
    """The instance's actuated joint positions in actuator order (its desired-state order)."""
    instance = plant.GetModelInstanceByName(instance_name)
    q = plant.GetPositions(context)
    return q[[plant.get_joint_actuator(a).joint().position_start()
              for a in plant.GetJointActuatorIndices(instance)]]


@pytest.mark.parametrize("name", list(scenario_names()))
def test_station_builds_with_named_subsystems_and_ports(name, plan_motion):
    scenario = LoadScenario(scenario_name=name)
    motion = plan_motion(scenario)
    diagram = MakeStation(scenario, meshcat=None, motion=motion)
    names = {system.get_name() for system in diagram.GetSystems()}
    assert SUBSYSTEMS <= names and (scenario.pivot is None) == ("hand_reference" not in names)
    arm = scenario.robot.arm
    assert ("arm_trajectory" in names) == (arm is not None) == (motion.arm_trajectory
                                                                is not None)
    tracked = scenario.pivot is not None and scenario.pivot.tracking.enabled
    assert tracked == ("pivot_tracker" in names) == (name == "cube_pivot")
    tracker_ports = {"pivot_tracker.desired_forces_W", "pivot_tracker.correction_W"}
    exported = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    # Every output port of every subsystem the station adds by name, and nothing else.
    added = SUBSYSTEMS | ({"hand_reference"} if scenario.pivot is not None else set()) | (
        {"pivot_tracker"} if tracked else set()) | ({"arm_trajectory"} if arm else set())
    assert exported == {f"{system.get_name()}.{system.get_output_port(i).get_name()}"
                        for system in diagram.GetSystems() if system.get_name() in added
                        for i in range(system.num_output_ports())}
    assert OUTPUT_PORTS | {"raw_forces.saturated_fingers", "raw_forces.missing_fingers"} | (
        tracker_ports if tracked else set()) <= exported
    assert diagram.num_input_ports() == 0
    plant = diagram.GetSubsystemByName("plant")
    extrinsic = 0 if scenario.pivot is None else len(scenario.pivot.extrinsic_points)
    for port, size in [("plant.state", plant.num_multibody_states()),
                       ("tactile_sensor.true_contact_forces_W", 12),
                       ("force_estimator.estimated_forces_W", 3 * (4 + extrinsic)),
                       ("force_planner.desired_forces_W", 3 * (4 + extrinsic)),
                       ("force_planner.margin", 1), ("admittance_controller.hand_desired_state", 32),
                       ("admittance_controller.hand_actuation", 16)]:
        assert diagram.GetOutputPort(port).size() == size, port
    # The estimate's prior is the plan.
    estimator = diagram.GetSubsystemByName("force_estimator")
    planner = diagram.GetSubsystemByName("force_planner")
    prior = (estimator, estimator.get_prior_forces_input_port().get_index())
    plan = (planner, planner.get_desired_forces_output_port().get_index())
    assert diagram.connection_map()[prior] == plan
    # Both estimators know which fingertips the sensor reports saturated: its flags pass
    # through the robot interface to the tactile contacts.
    sensor = diagram.GetSubsystemByName("tactile_sensor")
    contacts = diagram.GetSubsystemByName("tactile_contacts")
    assert diagram.connection_map()[(contacts, contacts.get_saturated_input_port().get_index())] \
        == (sensor, sensor.get_saturated_output_port().get_index())
    for name in ("force_estimator", "raw_forces"):
        system = diagram.GetSubsystemByName(name)
        assert diagram.connection_map()[(system, system.get_saturated_input_port().get_index())] \
            == (contacts, contacts.get_saturated_output_port().get_index()), name
    # The default context, and a random one, start at the grasp: each finger's skin on its
    # contact point; the hand's desired positions there too, the arm's reference at q0.
    diagram_context = diagram.CreateDefaultContext()
    diagram.SetRandomContext(diagram_context, RandomGenerator(7))
    context = plant.GetMyContextFromRoot(diagram_context)
    np.testing.assert_array_equal(plant.GetPositions(context), motion.q0)
    controller = diagram.GetSubsystemByName("admittance_controller")
    np.testing.assert_array_equal(  # (its output is the first update's: it may have moved)
        controller.desired_positions(controller.GetMyContextFromRoot(diagram_context)),
        actuated_positions(plant, context, scenario.robot.hand))
    if arm is not None:
        np.testing.assert_allclose(motion.arm_trajectory.value(0.0).ravel(),
                                   actuated_positions(plant, context, arm), atol=1e-12)
    X_WO = plant.GetBodyByName(scenario.object).EvalPoseInWorld(context)
    assert np.all(skin_errors(plant, context, scenario) < 2e-4)  # IK: 1e-4 a side
    assert np.all(pad_angles(plant, context, scenario) <= scenario.grasp.pad_alignment + 1e-4)
    if scenario.pivot is None:
        assert motion.hand_reference is None and motion.planned_contacts is None
    else:  # the fingers' reference starts at the grasp, the planned contacts where they touch
        np.testing.assert_allclose(motion.hand_reference.value(0.0).ravel(),
                                   actuated_positions(plant, context, "allegro_hand"),
                                   atol=1e-12)
        planned = motion.planned_contacts
        assert planned.num_steps == scenario.pivot.steps + 1 and planned.num_extrinsic == extrinsic
        np.testing.assert_allclose(planned.finger_points[0],
                                   [X_WO @ np.asarray(p) for p in scenario.grasp.contact_points],
                                   atol=1e-12)


def test_the_station_starts_where_its_motion_says(plan_motion):
    """A negative control: the station takes q0 from the motion it is given, not from the
    scenario; a motion of another plant is refused."""
    scenario = LoadScenario(scenario_name="sphere_pinch")
    motion = plan_motion(scenario)
    q0 = motion.q0.copy()
    plant = MakeStation(scenario, motion=motion).GetSubsystemByName("plant")
    q0[plant.GetJointByName("joint_1").position_start()] += 0.1
    moved = MakeStation(scenario, motion=dc.replace(motion, q0=q0))
    plant = moved.GetSubsystemByName("plant")
    q = plant.GetPositions(plant.GetMyContextFromRoot(moved.CreateDefaultContext()))
    np.testing.assert_array_equal(q, q0)
    assert np.max(np.abs(q - motion.q0)) == pytest.approx(0.1)
    with pytest.raises(ValueError, match=rf"motion must be a StationMotion with q0 of size "
                                         rf"{len(q0)}"):
        MakeStation(scenario, motion=dc.replace(motion, q0=q0[:-1]))
    with pytest.raises(ValueError, match=r"q0 must be a finite vector"):
        StationMotion(q0=np.full(3, np.nan), arm_trajectory=motion.arm_trajectory)
    with pytest.raises(ValueError, match=r"motion.arm_trajectory must be given with "
                                         r"robot.arm='fr3', got None"):
        MakeStation(scenario, motion=dc.replace(motion, arm_trajectory=None))


@pytest.mark.parametrize("feedback", ["estimated", "raw"])
@pytest.mark.parametrize("name", list(scenario_names()))
def test_a_short_run_logs_every_signal(name, feedback):
    scenario = LoadScenario(scenario_name=name, overrides={"duration": 0.3, "feedback": feedback})
    result = RunExperiment(scenario, progress=False)
    k = len(result.times)
    assert k >= 30 and result.times[-1] == pytest.approx(0.3, abs=0.011)
    for signal in (result.desired, result.estimated, result.raw, result.true):
        assert signal.shape == (k, len(FINGERS), 3) and np.all(np.isfinite(signal))
    assert result.feedback == feedback and result.fingers == scenario.grasp.fingers
    # The grasp starts in contact: at least two fingers push on the object.
    grasp = [FINGERS.index(f) for f in scenario.grasp.fingers]
    assert np.sum(np.linalg.norm(result.true[-1], axis=1)[grasp] > 0.1) >= 2
    assert set(result.metrics) >= {"force_error_N", "force_error_true_N",
                                   "object_rotation_deg", "success"}


def test_hand_gains_override_the_models_joint_pd():
    def gains(overrides):
        diagram = MakeStation(LoadScenario(scenario_name="sphere_pinch", overrides=overrides))
        plant = diagram.GetSubsystemByName("plant")
        hand, arm = (plant.GetModelInstanceByName(name) for name in ("allegro_hand", "fr3"))
        return [[(g.p, g.d) for g in (plant.get_joint_actuator(i).get_controller_gains()
                                      for i in plant.GetJointActuatorIndices(instance))]
                for instance in (hand, arm)]

    (hand, arm) = gains({"hand_gains": {"p": 7.0, "d": 0.2}})
    (model_d, same_arm) = gains({"hand_gains": {"p": 50.0, "d": None}})  # None: the model's
    assert set(hand) == {(7.0, 0.2)} and set(model_d) == {(50.0, 0.1)}
    assert same_arm == arm and (5000.0, 200.0) in arm


def _hand_command_motion(feedback):
    """How far the admittance controller moved the hand's commanded positions in 0.5 s of
    the sphere pinch [rad], and its largest feed-forward torque over that time [N*m] (at
    every 10 ms: a single instant can fall where one fingertip's contact flickers off, and
    the feed-forward waits for two)."""
    scenario = LoadScenario(scenario_name="sphere_pinch",
                            overrides={"duration": 0.5, "feedback": feedback})
    station = MakeStation(scenario)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    # A seeded sensor: a default context's random sources take Drake's per-instance default
    # seeds, which depend on how many sources the process made before (test order).
    station.SetRandomContext(context, RandomGenerator(0))
    controller = station.GetSubsystemByName("admittance_controller")
    q0 = controller.desired_positions(controller.GetMyContextFromRoot(context))
    torque = 0.0
    for t in np.arange(1, 51) * 0.01:
        simulator.AdvanceTo(t)
        tau = station.GetOutputPort("admittance_controller.hand_actuation").Eval(context)
        torque = max(torque, float(np.max(np.abs(tau))))
    q = controller.desired_positions(controller.GetMyContextFromRoot(context))
    return float(np.max(np.abs(q - q0))), torque


def test_an_enabled_effort_check_feeds_every_system_its_contacts_and_bounds():
    """effort_check.enabled: the check's four outputs are exported; both estimators take
    its lower_bound_fingers, and the estimators, the planner and the controller its
    in_contact, in place of the sensor's."""
    scenario = LoadScenario(scenario_name="wrench_grasp",
                            overrides={"effort_check": {"enabled": True}})
    diagram = MakeStation(scenario)
    ports = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert OUTPUT_PORTS | {f"effort_check.{name}" for name in (
        "lower_bound_fingers", "understated", "effort_normal_forces", "in_contact")} <= ports
    check = diagram.GetSubsystemByName("effort_check")
    source = diagram.connection_map()
    for name in ("force_estimator", "raw_forces"):
        system = diagram.GetSubsystemByName(name)
        assert source[(system, system.get_saturated_input_port().get_index())] == (
            check, check.get_lower_bound_fingers_output_port().get_index())
    for name in ("force_estimator", "raw_forces", "force_planner", "admittance_controller"):
        system = diagram.GetSubsystemByName(name)
        assert source[(system, system.get_in_contact_input_port().get_index())] == (
            check, check.get_in_contact_output_port().get_index()), name
    off = MakeStation(LoadScenario(scenario_name="wrench_grasp"))  # the default: none
    assert "effort_check" not in {system.get_name() for system in off.GetSystems()}


def test_feedback_none_holds_the_grasp_positions_and_reports_no_fed_back_error():
    """The control condition: no force error reaches the controller, no finger closes, so
    the commanded hand positions stay where the grasp put them and no planned force is fed
    forward; the estimated feedback moves them and feeds the plan forward (the negative
    control). Its run has no fed-back force error."""
    assert _hand_command_motion("none") == (0.0, 0.0)
    motion, torque = _hand_command_motion("estimated")
    assert motion > 1e-3 and torque > 0.01
    result = RunExperiment(LoadScenario(scenario_name="sphere_pinch",
                                        overrides={"duration": 2.0, "feedback": "none"}),
                           progress=False)
    assert result.observed is None and result.metrics["force_error_N"] is None
    assert result.metrics["force_error_true_N"] > 0  # the true forces are still judged


def _scenario_plant(scenario):
    """The scenario's plant, finalized, in a Diagram with its SceneGraph: (plant, context)."""
    from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
    from pydrake.systems.framework import DiagramBuilder

    from geodex_drake.models import AddGeodexPlant
    builder = DiagramBuilder()
    plant, _, parser = AddGeodexPlant(builder, plant_config=scenario.plant_config)
    ProcessModelDirectives(ModelDirectives(directives=scenario.directives), plant, parser)
    plant.Finalize()
    diagram = builder.Build()
    return plant, plant.GetMyMutableContextFromRoot(diagram.CreateDefaultContext())


def _arm_overlaps(scenario, q) -> bool:
    """Whether two of the FR3's collision shapes overlap at plant positions q."""
    plant, context = _scenario_plant(scenario)
    plant.SetPositions(context, q)
    return _arm_overlap_depth(plant, context) > 0


def test_a_grasp_with_the_arm_through_itself_is_refused(plan_motion):
    """SolveGrasp rejects every answer in which the arm's links overlap, and says so. The
    case collides by construction, on any machine: the arm is held (fixed_position_indices)
    at seeded positions where two of its links overlap by more than 5 mm, and the grasp asks
    the index fingertip to stay where it is, so the IK succeeds and every answer has the arm
    through itself. Without the self-collision check the same grasp is returned, arm
    overlapping (the negative control). And every grasp the scenarios use keeps the arm
    clear of itself."""
    from geodex_drake.models.robot import ARM, HAND, HAND_ROOT
    from geodex_drake.models.taxels import FINGERTIP_FRAMES, TIP_RADIUS

    scenario = LoadScenario(scenario_name="cylinder_grasp")
    plant, context = _scenario_plant(scenario)
    arm, hand = plant.GetModelInstanceByName(ARM), plant.GetModelInstanceByName(HAND)
    arm_q = np.array([plant.get_joint_actuator(a).joint().position_start()
                      for a in plant.GetJointActuatorIndices(arm)])
    q = plant.GetPositions(context)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    tips = [plant.GetFrameByName(FINGERTIP_FRAMES[f], hand) for f in FINGERS]
    rng = np.random.default_rng(0)
    for _ in range(5000):
        q[arm_q] = rng.uniform(lower[arm_q], upper[arm_q])
        plant.SetPositions(context, q)
        above = min(frame.CalcPoseInWorld(context).translation()[2]
                    for frame in [plant.GetFrameByName(HAND_ROOT, hand), *tips])
        if above > 0.1 and _arm_overlap_depth(plant, context) > 0.005:
            break
    else:
        pytest.fail("no arm positions with two links overlapping found")
    X_WF = tips[FINGERS.index("index")].CalcPoseInWorld(context)
    n_W = X_WF.rotation().matrix()[:, 0]   # the pad normal, as the contact normal
    squeeze = 0.0005
    p_WC = X_WF.translation() + (TIP_RADIUS - squeeze) * n_W
    body = plant.GetBodyByName(scenario.object)
    X_OW = body.EvalPoseInWorld(context).inverse()
    grasp = dict(object_body=body, fingers=["index"], contact_points_O=[X_OW @ p_WC],
                 contact_normals_O=[X_OW.rotation() @ n_W], squeeze=squeeze,
                 hand_alignment=np.pi, nominal=q, fixed_position_indices=arm_q, attempts=2)
    with pytest.raises(InverseKinematicsError,
                       match=r"[1-9]\d* answers rejected for self-collision"):
        SolveGrasp(plant, context, self_collision_instances=[arm], **grasp)
    answer = SolveGrasp(plant, context, **grasp)
    plant.SetPositions(context, answer)
    assert _arm_overlap_depth(plant, context) > 0.005
    for name in scenario_names():
        scenario = LoadScenario(scenario_name=name)
        if scenario.robot.arm is not None:
            assert not _arm_overlaps(scenario, plan_motion(scenario).q0), name


def _arm_overlap_depth(plant, context) -> float:
    """The deepest overlap of two of the FR3's collision shapes at the context's positions
    [m] (0 if none)."""
    from geodex_drake.models.robot import ARM
    shapes = {g for index in plant.GetBodyIndices(plant.GetModelInstanceByName(ARM))
              for g in plant.GetCollisionGeometriesForBody(plant.get_body(index))}
    query = plant.get_geometry_query_input_port().Eval(context)
    return max([p.depth for p in query.ComputePointPairPenetration()
                if p.id_A in shapes and p.id_B in shapes], default=0.0)


def _hold(scenario, motion, seconds=0.5, seed=7):
    """The object's positions in W [m] over `seconds` of the station of `scenario`, from a
    context after SetRandomContext(RandomGenerator(seed)), every 10 ms; and whether that
    context started at motion.q0."""
    station = MakeStation(scenario, motion=motion)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.SetRandomContext(context, RandomGenerator(seed))
    plant = station.GetSubsystemByName("plant")
    plant_context = plant.GetMyContextFromRoot(context)
    at_grasp = bool(np.array_equal(plant.GetPositions(plant_context), motion.q0))
    body = plant.GetBodyByName(scenario.object)
    positions = [body.EvalPoseInWorld(plant_context).translation()]
    for t in np.arange(1, round(seconds / 0.01) + 1) * 0.01:
        simulator.AdvanceTo(t)
        positions.append(body.EvalPoseInWorld(plant_context).translation())
    return np.array(positions), at_grasp


def test_the_fixed_hand_holds_the_sphere_in_the_air_and_a_missed_grasp_drops_it(plan_motion):
    """fixed_hand_grasp: no arm (no arm trajectory, no arm source), only the hand's joints
    move in the IK, and the sphere, a free body 15 cm up, stays in the air: over 1 cm above
    the table and within 5 mm of its start for 0.5 s. The negative control: the index and
    middle contact points 13 mm further out along their normals, so that the fingertips
    stop short of the sphere; it drops."""
    scenario = LoadScenario(scenario_name="fixed_hand_grasp")
    assert scenario.robot.arm is None
    motion = plan_motion(scenario)
    assert motion.arm_trajectory is None and motion.hand_reference is None
    plant, context = _scenario_plant(scenario)
    hand = plant.GetModelInstanceByName(scenario.robot.hand)
    moved = set(np.flatnonzero(np.abs(motion.q0 - plant.GetPositions(context)) > 0))
    hand_q = {plant.get_joint(j).position_start() + k for j in plant.GetJointIndices(hand)
              for k in range(plant.get_joint(j).num_positions())}
    assert moved and moved <= hand_q  # only the hand's joints moved
    positions, at_grasp = _hold(scenario, motion)
    assert at_grasp
    assert np.min(positions[:, 2]) - 0.03 > 0.01  # the sphere's bottom over the table top
    assert np.max(np.linalg.norm(positions - positions[0], axis=1)) < 0.005
    points = np.asarray(scenario.grasp.contact_points, dtype=float)
    points[1:] *= 1.5  # the index and middle: 13 mm off the sphere's surface
    missed = LoadScenario(scenario_name="fixed_hand_grasp", overrides={
        "grasp": {"contact_points": points.tolist()}})
    dropped, _ = _hold(missed, plan_motion(missed))
    assert np.max(np.linalg.norm(dropped - dropped[0], axis=1)) > 0.005


def test_a_random_context_starts_at_the_grasp_and_the_object_stays(plan_motion):
    """diagram.SetRandomContext(context, RandomGenerator(7)) draws the sensor's errors and
    puts the plant at the motion's q0: the cylinder, grasped where it stands, neither
    falls over nor moves by 5 mm in 0.5 s; and a context moved off q0 (every position by
    0.01) is back at q0 after it: the random context is the grasp, not whatever the
    context held."""
    scenario = LoadScenario(scenario_name="cylinder_grasp")
    motion = plan_motion(scenario)
    positions, at_grasp = _hold(scenario, motion)
    assert at_grasp
    assert np.max(np.linalg.norm(positions - positions[0], axis=1)) < 0.005
    station = MakeStation(scenario, motion=motion)
    plant = station.GetSubsystemByName("plant")
    context = station.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, motion.q0 + 0.01)
    assert not np.array_equal(plant.GetPositions(plant_context), motion.q0)
    station.SetRandomContext(context, RandomGenerator(7))  # back at the default: q0
    np.testing.assert_array_equal(plant.GetPositions(plant_context), motion.q0)


def _grasp_problem(name, seed=None):
    """(scenario, plant, context, arguments of SolveGrasp) for the scenario's grasp (its
    trial `seed`'s perturbed one if given), as PlanStationMotion poses it."""
    scenario = LoadScenario(scenario_name=name)
    if seed is not None:
        scenario = LoadScenario(scenario_name=name, overrides=trial_overrides(scenario, seed))
    plant, context = _scenario_plant(scenario)
    grasp, robot = scenario.grasp, scenario.robot
    nominal = plant.GetPositions(context)
    for joint, value in grasp.nominal_positions.items():
        nominal[plant.GetJointByName(joint).position_start()] = value
    arguments = dict(
        object_body=plant.GetBodyByName(scenario.object), fingers=grasp.fingers,
        contact_points_O=grasp.contact_points, contact_normals_O=grasp.contact_normals,
        squeeze=grasp.squeeze, pad_alignment=grasp.pad_alignment,
        hand_direction_W=grasp.hand_direction, hand_alignment=grasp.hand_alignment,
        link_clearance=grasp.link_clearance, avoid_bodies=[plant.GetBodyByName("table")],
        nominal=nominal, layout=robot.layout(), hand_root=robot.hand_root,
        hand_model_instance=plant.GetModelInstanceByName(robot.hand))
    return scenario, plant, context, arguments


def test_the_grasp_ik_returns_the_best_checked_answer_of_all_its_starts():
    """From more starts (the same first ones, then more perturbed ones) the answer is at
    least as close to the nominal: the best of all, not the first that converged. Every
    answer, from any start_seed, meets the grasp's constraints (skin on the contact point,
    pad aligned); start_seed and attempts are checked."""
    scenario, plant, context, arguments = _grasp_problem("cylinder_grasp", seed=1)
    nominal = arguments["nominal"]

    def cost(q):
        return float(np.sum((q - nominal) ** 2))

    one = SolveGrasp(plant, context, attempts=1, **arguments)
    many = SolveGrasp(plant, context, attempts=4, **arguments)
    assert cost(many) <= cost(one) + 1e-9
    for seed in (0, 1):
        q = SolveGrasp(plant, context, attempts=3, start_seed=seed, **arguments)
        plant.SetPositions(context, q)
        assert np.all(skin_errors(plant, context, scenario) < 2e-4), seed
        assert np.all(pad_angles(plant, context, scenario)
                      <= scenario.grasp.pad_alignment + 1e-4), seed
    for name, value in (("start_seed", -1), ("start_seed", 1.5), ("attempts", 0)):
        with pytest.raises(ValueError, match=rf"{name} must be an integer >= \d, got "
                                             rf"{value!r}"):
            SolveGrasp(plant, context, **{**arguments, name: value})


def test_an_unreachable_contact_point_is_named_with_the_fingers_miss():
    """The fixed hand's thumb cannot reach 1 cm above its grasp's contact point (it reaches
    no lower than that from the palm, but this is above the sphere): the error names the
    thumb, the point in W and how far its fingertip stayed, and no other finger. The
    negative control: the grasp itself is found (test above)."""
    scenario, plant, context, arguments = _grasp_problem("fixed_hand_grasp")
    points = np.asarray(arguments["contact_points_O"], dtype=float)
    points[0, 2] += 0.01
    X_WO = arguments["object_body"].EvalPoseInWorld(context)
    p_WC = np.round(X_WO @ points[0], 4).tolist()
    with pytest.raises(InverseKinematicsError) as error:
        SolveGrasp(plant, context, **{**arguments, "contact_points_O": points, "attempts": 3})
    message = str(error.value)
    assert f"thumb cannot reach its contact point p_WC = {p_WC} m (its fingertip stays " \
        in message, message
    assert "index cannot" not in message and "middle cannot" not in message, message


def test_the_ik_start_seed_option_sets_solve_grasps_default(request):
    """pytest --ik-start-seed N (tests/conftest.py) makes N SolveGrasp's default
    start_seed for the run; without it the default is 0."""
    option = request.config.getoption("--ik-start-seed")
    assert SolveGrasp.__kwdefaults__["start_seed"] == (0 if option is None else option)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cylinder_grasp", "wrench_grasp"])
def test_every_perturbed_grasp_of_the_trials_plans(name):
    """The trials' perturbed grasps (trial_overrides: each contact point shifted up to 1 mm
    along its face) on seeds 0-29 and the held-out 1000-1029: every one plans, and each
    plan's answer meets its grasp's constraints."""
    base = LoadScenario(scenario_name=name)
    failed = []
    for seed in [*range(30), *range(1000, 1030)]:
        scenario = LoadScenario(scenario_name=name, overrides=trial_overrides(base, seed))
        try:
            q0 = PlanStationMotion(scenario).q0
        except InverseKinematicsError as error:
            failed.append((seed, str(error)))
            continue
        plant, context = _scenario_plant(scenario)
        plant.SetPositions(context, q0)
        assert np.all(skin_errors(plant, context, scenario) < 2e-4), seed
    assert not failed, failed


def test_a_pivot_without_an_arm_must_leave_the_turn_to_the_fingers():
    """With no arm nothing turns the hand's base: a pivot's arm_fraction other than 0 is
    an error naming it (before any IK)."""
    from geodex_drake.station.scenario import RobotSpec
    scenario = dc.replace(LoadScenario(scenario_name="cube_pivot"), robot=RobotSpec(arm=None))
    with pytest.raises(ValueError, match=r"pivot.arm_fraction=0.67 needs an arm to turn the "
                                         r"hand's base, and robot.arm is null"):
        PlanStationMotion(scenario)
