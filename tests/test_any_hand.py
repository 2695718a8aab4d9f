"""The GeoDEx loop on hands other than the four-fingered Allegro: a three-finger and a
five-fingertip test hand (tests/hand_models.py) each hold a ball in the air in closed loop
on the estimated forces, with every system's ports sized by the hand's finger set; the
same hand with its fingers drawn back drops it (the negative control). And the Allegro
with its ring fingertip left out of the layout: every system's ports sized for three."""

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, PortDataType
from pydrake.systems.primitives import VectorLogSink

import hand_models
from geodex_drake import (AdmittanceParams, ForceEstimatorParams, ForcePlannerParams,
                          LoadScenario, TactileSensorParams)
from geodex_drake.models import AddGeodexPlant, TaxelLayout
from geodex_drake.station.control import AddGeodexControl
from geodex_drake.systems.common import ObjectParams, Status
from geodex_drake.systems.tactile_params import TAXELS_PER_FINGER

HANDS = (3, 5)
DURATION = 3.0        # [s] simulated
PRESS = 1.0           # [N] each pad's initial push on the ball
RETRACT = 0.01        # [m] the negative control's fingers, drawn back from the touch
MIN_FORCE = 1.5       # [N] the planner's least normal force (above the initial press)
SETTLED = 1.5         # [s] from when the forces are judged
# K of the admittance law [N/m on the slides]: the pads' stiffness under the PD (the contact
# and the PD in series, about 680 N/m) over K is the share of a force error one 10 ms update
# corrects, 0.14 here (at K = 1500, 0.45, the loop rang and a pad let go).
ADMITTANCE_STIFFNESS = 5000.0
LOG_PERIOD = 0.01     # [s]


def plant_config():
    """The scenarios' fast plant (diagrams/geodex.scenarios.yaml, fast_plant): a 2 ms SAP
    step, point contact where a geometry has no hydroelastic representation (the test
    hand's skin has none)."""
    return LoadScenario(scenario_name="sphere_pinch").plant_config


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    directory = tmp_path_factory.mktemp("hand_models")
    for num_fingers in HANDS:
        hand_models.write_hand_sdf(directory, num_fingers)
    hand_models.write_ball_sdf(directory)
    return directory


def expected_port_sizes(num_fingers: int, plant, hand) -> dict:
    """Every vector port of the loop's systems, by name: its size for a hand (model
    instance `hand` of `plant`) of `num_fingers` sensed fingers, without extrinsic
    contacts. A port missing here fails the check, so a new one must be sized here too."""
    n, taxels = num_fingers, TAXELS_PER_FINGER * num_fingers
    num_hand_joints = len(plant.GetJointActuatorIndices(hand))
    sizes = dict.fromkeys(("contact_points_W", "contact_normals_W", "true_contact_forces_W",
                           "estimated_forces_W", "prior_forces_W", "desired_forces_W",
                           "observed_forces_W"), 3 * n)
    sizes.update(dict.fromkeys(("finger_forces", "in_contact", "saturated",
                                "true_finger_forces", "saturated_fingers", "missing_fingers",
                                "finger_noise_draws"), n))
    sizes.update(dict.fromkeys(("taxel_forces", "noise_draws", "unresponsive_taxel_draws"),
                               taxels))
    sizes.update(taxel_parameter_draws=5 * taxels, finger_bias_draws=2 * n,
                 observable_W=(3 * n) ** 2, status=1, margin=1,
                 plant_state=plant.num_positions() + plant.num_velocities(),
                 hand_reference_state=2 * num_hand_joints,
                 hand_desired_state=2 * num_hand_joints, hand_actuation=num_hand_joints,
                 hand_position_command=num_hand_joints, hold=1,
                 hand_state=plant.num_multibody_states(hand), actuation=plant.num_actuators(),
                 state=plant.num_positions() + plant.num_velocities())
    return sizes


def port_size_mismatches(systems, expected: dict) -> list:
    """(system, port, size, expected size) of every vector port whose size is not the
    expected one (None: a port `expected` does not know)."""
    wrong = []
    for name, system in systems.named().items():
        ports = ([system.get_input_port(i) for i in range(system.num_input_ports())]
                 + [system.get_output_port(i) for i in range(system.num_output_ports())])
        for port in ports:
            if port.get_data_type() != PortDataType.kVectorValued:
                continue
            if port.size() != expected.get(port.get_name()):
                wrong.append((name, port.get_name(), port.size(),
                              expected.get(port.get_name())))
    return wrong


def object_params() -> ObjectParams:
    return ObjectParams(mass=hand_models.BALL_MASS, com=[0.0, 0.0, 0.0],
                        finger_friction=hand_models.FRICTION)


def BuildHeldBall(model_dir, num_fingers: int):
    """The test hand welded upright at the world's origin, the free ball and the GeoDEx
    loop on all of its fingers, feedback "estimated", with gravity compensation; returns
    (builder, plant, hand, ball, systems), not built."""
    builder = DiagramBuilder()
    plant, scene_graph, parser = AddGeodexPlant(builder, plant_config=plant_config())
    (hand,) = parser.AddModels(str(model_dir / f"tactile_hand_{num_fingers}.sdf"))
    parser.AddModels(str(model_dir / "test_ball.sdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("palm", hand))
    plant.Finalize()
    fingers = hand_models.finger_names(num_fingers)
    systems = AddGeodexControl(
        builder, plant, object_body=plant.GetBodyByName("ball"), object_params=object_params(),
        tactile=TactileSensorParams(), estimator=ForceEstimatorParams(),
        planner=ForcePlannerParams(sigma=0.5, min_force=MIN_FORCE, max_force=10.0),
        admittance=AdmittanceParams(stiffness=ADMITTANCE_STIFFNESS, closing_force=1.0),
        layout=hand_models.hand_layout(num_fingers), hand_fingers=fingers, fingers=fingers,
        hand_model_instance=hand, scene_graph=scene_graph, feedback="estimated",
        gravity_compensation=True)
    return builder, plant, hand, plant.GetBodyByName("ball"), systems


def run_hold(model_dir, num_fingers: int, *, retracted: bool = False, seed: int = 1) -> dict:
    """Simulates the hand holding the ball from its pads pressing it with PRESS (or, with
    `retracted`, drawn back RETRACT from it); returns the ball's displacement [m] and turn
    [rad], the logs (time rows) and the systems."""
    builder, plant, hand, ball, systems = BuildHeldBall(model_dir, num_fingers)
    ports = {"estimator_status": systems.force_estimator.get_status_output_port(),
             "planner_status": systems.force_planner.get_status_output_port(),
             "desired": systems.force_planner.get_desired_forces_output_port(),
             "estimated": systems.force_estimator.get_estimated_forces_output_port(),
             "normals": systems.tactile_sensor.get_contact_normals_output_port(),
             "true": systems.tactile_sensor.get_true_finger_forces_output_port()}
    sinks = {}
    for name, port in ports.items():
        sinks[name] = builder.AddSystem(VectorLogSink(port.size(), publish_period=LOG_PERIOD))
        builder.Connect(port, sinks[name].get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q, q_d = hand_models.press_state(num_fingers, PRESS)
    if retracted:
        q = q_d = np.full(num_fingers, -RETRACT)
    plant.SetPositions(plant_context, hand, q)
    controller = systems.admittance_controller
    controller.SetDesiredPositions(controller.GetMyMutableContextFromRoot(context), q_d)
    X_WB0 = RigidTransform([0.0, 0.0, hand_models.BALL_HEIGHT])
    plant.SetFreeBodyPose(plant_context, ball, X_WB0)
    simulator.AdvanceTo(DURATION)
    X_WB = ball.EvalPoseInWorld(plant_context)
    logs = {name: sink.FindLog(context).data().T for name, sink in sinks.items()}
    logs["times"] = sinks["desired"].FindLog(context).sample_times()
    return dict(displacement=X_WB.translation() - X_WB0.translation(),
                turn=X_WB.rotation().ToAngleAxis().angle(), logs=logs, systems=systems,
                plant=plant, hand=hand)


@pytest.fixture(scope="module", params=HANDS, ids=lambda n: f"{n}_fingers")
def held(request, model_dir):
    return request.param, run_hold(model_dir, request.param)


def test_the_test_hands_pads_are_the_layouts_skin(model_dir):
    """Each fingertip's one collision shape is the layout's sensing capsule in F, and at
    q = 0 the ball's centre lies on the pad's normal through the pad's middle, r + R away."""
    from pydrake.geometry import Capsule

    for num_fingers in HANDS:
        builder = DiagramBuilder()
        plant, scene_graph, parser = AddGeodexPlant(builder, plant_config=plant_config())
        (hand,) = parser.AddModels(str(model_dir / f"tactile_hand_{num_fingers}.sdf"))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("palm", hand))
        plant.Finalize()
        layout = hand_models.hand_layout(num_fingers)
        assert layout.fingers == hand_models.finger_names(num_fingers)
        inspector = scene_graph.model_inspector()
        context = plant.CreateDefaultContext()
        centre_W = np.array([0.0, 0.0, hand_models.BALL_HEIGHT])
        for finger in layout.fingers:
            body = plant.GetBodyByName(layout.frame_name(finger), hand)
            (geometry,) = plant.GetCollisionGeometriesForBody(body)
            shape = inspector.GetShape(geometry)
            assert isinstance(shape, Capsule)
            assert shape.radius() == pytest.approx(layout.radius)
            assert shape.length() == pytest.approx(layout.body_length)
            X_FG = inspector.GetPoseInFrame(geometry)
            np.testing.assert_allclose(X_FG.translation(), [0, 0, -layout.body_length / 2],
                                       atol=1e-12)
            np.testing.assert_allclose(X_FG.rotation().matrix(), np.eye(3), atol=1e-12)
            centre_F = body.EvalPoseInWorld(context).inverse() @ centre_W
            np.testing.assert_allclose(
                centre_F, [layout.radius + hand_models.BALL_RADIUS, 0, -layout.body_length / 2],
                atol=1e-8)


def test_press_state_holds_the_closed_form_push():
    """press_state's depth and PD offset: the contact and the PD stiffness in series."""
    q, q_d = hand_models.press_state(5, 2.0)
    assert q.shape == q_d.shape == (5,)
    np.testing.assert_allclose(q * hand_models.CONTACT_STIFFNESS, 2.0)
    np.testing.assert_allclose((q_d - q) * hand_models.PD_GAINS[0], 2.0)
    with pytest.raises(ValueError, match="force"):
        hand_models.press_state(3, -1.0)
    with pytest.raises(ValueError, match="num_fingers"):
        hand_models.finger_names(1)


def test_every_system_is_sized_by_the_hands_fingers(model_dir):
    for num_fingers in HANDS:
        _, plant, hand, _, systems = BuildHeldBall(model_dir, num_fingers)
        assert len(plant.GetJointActuatorIndices(hand)) == num_fingers
        assert systems.gravity_compensation is not None
        assert port_size_mismatches(systems, expected_port_sizes(num_fingers, plant, hand)) == []


def test_the_hand_holds_the_ball_in_closed_loop(held):
    """The ball stays within 3 mm and 2 deg of where it started, the estimator and the
    planner report OK once the sensor has read the pads, and the loop has taken the pads
    from the initial PRESS to the plan (at least MIN_FORCE each): the estimate's normal
    forces to within 0.1 N of the planned ones, the true ones (which the sensor's errors
    keep from the readings) to within 0.5 N."""
    num_fingers, run = held
    assert np.linalg.norm(run["displacement"]) < 3e-3
    assert run["turn"] < np.radians(2.0)
    logs = run["logs"]
    after = logs["times"] > 0.1
    assert np.all(logs["estimator_status"][after] == Status.OK)
    assert np.all(logs["planner_status"][after] == Status.OK)
    settled = logs["times"] >= SETTLED
    desired = logs["desired"][settled].reshape(settled.sum(), num_fingers, 3)
    normals = logs["normals"][settled].reshape(settled.sum(), num_fingers, 3)
    estimated = logs["estimated"][settled].reshape(settled.sum(), num_fingers, 3)
    planned_normal = np.einsum("tki,tki->tk", desired, normals).mean(axis=0)
    estimated_normal = np.einsum("tki,tki->tk", estimated, normals).mean(axis=0)
    true_normal = logs["true"][settled].mean(axis=0)
    assert np.all(planned_normal > MIN_FORCE - 0.05)
    np.testing.assert_allclose(estimated_normal, planned_normal, atol=0.1)
    assert np.all(true_normal > PRESS + 0.3)  # squeezed beyond the initial press
    np.testing.assert_allclose(true_normal, planned_normal, atol=0.5)


@pytest.mark.parametrize("num_fingers", HANDS)
def test_the_hand_with_its_fingers_drawn_back_drops_the_ball(model_dir, num_fingers):
    """The negative control: the same hand and loop, the pads RETRACT back from the ball:
    it falls (more than 2 cm) before the closing fingers reach it, and the estimator
    says so (too few contacts), where the held ball's reports OK."""
    run = run_hold(model_dir, num_fingers, retracted=True)
    assert run["displacement"][2] < -0.02
    logs = run["logs"]
    assert np.all(logs["estimator_status"][logs["times"] > 0.1] == Status.TOO_FEW_CONTACTS)


def test_the_allegro_without_its_ring_fingertip_is_sized_for_three():
    """The Allegro's layout without the ring fingertip: the loop's systems are all sized
    for its three sensed fingers (the grasp: thumb and index)."""
    builder = DiagramBuilder()
    plant, scene_graph = hand_models.AddAllegroAndSphere(builder)
    sensed = ("thumb", "index", "middle")
    layout = TaxelLayout.load().with_fingertips({f: f"{f}_tip" for f in sensed})
    systems = AddGeodexControl(
        builder, plant, object_body=plant.GetBodyByName("sphere"),
        object_params=ObjectParams(mass=0.082, finger_friction=0.8),
        tactile=TactileSensorParams(), estimator=ForceEstimatorParams(),
        planner=ForcePlannerParams(), admittance=AdmittanceParams(), layout=layout,
        hand_fingers=sensed, fingers=("thumb", "index"), scene_graph=scene_graph,
        gravity_compensation=True)
    hand = plant.GetModelInstanceByName("allegro_hand")
    assert port_size_mismatches(systems, expected_port_sizes(3, plant, hand)) == []
    # The negative control of the check itself: the four-finger sizes are wrong.
    four = expected_port_sizes(4, plant, hand)
    wrong = {port for _, port, _, _ in port_size_mismatches(systems, four)}
    assert {"in_contact", "desired_forces_W", "observable_W", "taxel_forces"} <= wrong
    builder.Build()


@pytest.mark.parametrize("chosen", [0, 1])
def test_the_loop_reads_the_given_hand_among_two_alike(model_dir, chosen):
    """Two copies of the three-finger hand (the same body names), 0.5 m apart along x:
    the loop reads and drives the one given as hand_model_instance. The sensor, before its
    first update, reports the chosen hand's fingertip origins as the contact points, and
    the controller drives the chosen hand's PD, the other's left unconnected."""
    from pydrake.multibody.parsing import Parser

    builder = DiagramBuilder()
    plant, scene_graph, _ = AddGeodexPlant(builder, plant_config=plant_config())
    hands = [Parser(plant, prefix).AddModels(str(model_dir / "tactile_hand_3.sdf"))[0]
             for prefix in ("first", "second")]
    (ball_instance,) = Parser(plant).AddModels(str(model_dir / "test_ball.sdf"))
    for hand, x in zip(hands, (0.0, 0.5)):
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("palm", hand),
                         RigidTransform([x, 0.0, 0.0]))
    plant.Finalize()
    fingers = hand_models.finger_names(3)
    layout = hand_models.hand_layout(3)
    systems = AddGeodexControl(
        builder, plant, object_body=plant.GetBodyByName("ball", ball_instance),
        object_params=object_params(), tactile=TactileSensorParams(),
        estimator=ForceEstimatorParams(), planner=ForcePlannerParams(),
        admittance=AdmittanceParams(), layout=layout, hand_fingers=fingers,
        hand_model_instance=hands[chosen], scene_graph=scene_graph, gravity_compensation=True)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    sensor = systems.tactile_sensor
    points = sensor.get_contact_points_output_port().Eval(
        sensor.GetMyContextFromRoot(context)).reshape(3, 3)
    for hand in hands:
        tips = [plant.GetBodyByName(layout.frame_name(f), hand).EvalPoseInWorld(plant_context)
                .translation() for f in fingers]
        assert np.allclose(points, tips, atol=1e-12) == (hand == hands[chosen])
        assert plant.get_desired_state_input_port(hand).HasValue(plant_context) == (
            hand == hands[chosen])
