import numpy as np
import pytest
from hypothesis import settings

# Property tests are seeded and derandomised: the same examples run everywhere.
settings.register_profile("geodex", derandomize=True, deadline=None, max_examples=60,
                          print_blob=True)
settings.load_profile("geodex")


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


# The fixed index-fingertip press that the model and the tactile tests share: the hand
# pointing down on a frictionless vertical slide over the table, index finger straight,
# middle and ring curled, so the hand's whole weight can rest on the index fingertip.
TIP_TO_ROOT = 0.2284 + 0.012  # [m] hand_root to the index fingertip's apex, fingers straight


def add_hand_on_a_slide(builder, plant_config, fingertip_contact=None):
    """Adds the hand on its slide over the table, its fingertips' contact set by
    `fingertip_contact` (a FingertipContact; None: the model's); returns (plant, slide,
    hand), finalized."""
    from pydrake.math import RigidTransform, RollPitchYaw
    from pydrake.multibody.tree import FixedOffsetFrame, PrismaticJoint

    from geodex_drake.models import AddGeodexPlant, model_url

    from geodex_drake.models.fingertip_contact import SetFingertipContact

    plant, scene_graph, parser = AddGeodexPlant(builder, "table", plant_config=plant_config)
    (hand,) = parser.AddModels(url=model_url("allegro_hand"))
    if fingertip_contact is not None:
        SetFingertipContact(plant, scene_graph, fingertip_contact)
    down = plant.AddFrame(FixedOffsetFrame(
        "slide_top", plant.world_frame(), RigidTransform(RollPitchYaw(np.pi, 0, 0), [0.6, 0, 0])))
    slide = plant.AddJoint(PrismaticJoint(
        "slide", down, plant.GetFrameByName("hand_root", hand), [0, 0, 1]))
    plant.Finalize()
    return plant, slide, hand


def set_index_press(plant, plant_context, slide, hand, depth):
    """Poses the hand (index straight, middle and ring curled, held by the PD) with the
    index fingertip apex `depth` [m] into the table (negative: above it)."""
    q = np.zeros(16)
    q[[5, 6, 9, 10]] = 1.5
    q[12] = 0.263
    for k in range(16):
        plant.GetJointByName(f"joint_{k}").set_angle(plant_context, q[k])
    plant.get_desired_state_input_port(hand).FixValue(plant_context, np.r_[q, np.zeros(16)])
    slide.set_translation(plant_context, -(TIP_TO_ROOT - depth))


def pytest_addoption(parser):
    parser.addoption(
        "--ik-start-seed", type=int, default=None, metavar="N",
        help="SolveGrasp's default start_seed for the whole run (other perturbed starts of "
             "the grasp's inverse kinematics; default 0): the tests must pass on any")


def pytest_configure(config):
    seed = config.getoption("--ik-start-seed")
    if seed is not None and seed < 0:
        raise pytest.UsageError(f"--ik-start-seed must be an integer >= 0, got {seed}")


@pytest.fixture(scope="session", autouse=True)
def ik_start_seed(request):
    """With --ik-start-seed N, SolveGrasp's default start_seed is N for the session (in
    this process: trials run in worker processes keep 0)."""
    seed = request.config.getoption("--ik-start-seed")
    if seed is None:
        yield None
        return
    from geodex_drake.station.grasping import SolveGrasp
    defaults = SolveGrasp.__kwdefaults__
    saved, defaults["start_seed"] = defaults["start_seed"], seed
    yield seed
    defaults["start_seed"] = saved


# The scenario fields a station's motion is planned from (PlanStationMotion reads only these).
MOTION_FIELDS = ("object", "directives", "plant_config", "grasp", "arm_motion", "robot", "pivot",
                 "object_params")


@pytest.fixture(scope="session", autouse=True)
def plan_each_motion_once():
    """MakeStation (and RunExperiment through it) plans each scenario's motion once per test
    session: the grasp's inverse kinematics solves from every start and costs seconds, and
    its answer is a function of the motion fields (MOTION_FIELDS) and SolveGrasp's start
    seed alone; each station gets its own copy. Tests of PlanStationMotion itself call it
    directly and are not affected."""
    import copy

    import yaml
    from pydrake.common.yaml import yaml_dump_typed

    from geodex_drake.station import station
    from geodex_drake.station.grasping import SolveGrasp

    plan, planned = station.PlanStationMotion, {}

    def plan_once(scenario, *, checked=False):
        if not checked:
            scenario.check()
        fields = yaml.safe_load(yaml_dump_typed(scenario))
        key = (yaml.safe_dump({name: fields.get(name) for name in MOTION_FIELDS}),
               SolveGrasp.__kwdefaults__["start_seed"])
        if key not in planned:
            planned[key] = plan(scenario, checked=True)
        return copy.deepcopy(planned[key])

    station.PlanStationMotion = plan_once
    yield
    station.PlanStationMotion = plan
