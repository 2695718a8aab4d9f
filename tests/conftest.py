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
    config.addinivalue_line(
        "markers", "alone: runs while no other test does (with pytest-xdist's workers, "
                   "`-n 2`): it paces or times processes on the wall clock")


# With pytest-xdist (`pytest -n 2`, the suite's command) the tests run in two worker
# processes at once. A test marked `alone` paces or times processes on the wall clock, and
# another worker's test on the same cores could starve them; so every test takes a turn
# lock (two files shared by the workers): a shared turn for the others, an exclusive turn
# for an `alone` test, which also closes the gate to the tests that come after it, so that
# it waits only for the test running in the other worker to end. Without workers nothing
# is locked.
_TURN_FILES = {}


def _turn_files(config):
    workerinput = getattr(config, "workerinput", None)
    if workerinput is None:
        return None
    if not _TURN_FILES:
        import tempfile
        from pathlib import Path

        folder = Path(tempfile.gettempdir()) / f"geodex-pytest-{workerinput['testrunuid']}"
        folder.mkdir(exist_ok=True)
        # Kept open for the session: a file removed after this worker's end is no matter.
        _TURN_FILES.update({name: open(folder / name, "a+") for name in ("gate", "turn")})
    return _TURN_FILES


def pytest_unconfigure(config):
    import shutil

    if _TURN_FILES:
        folder = _TURN_FILES["turn"].name.rsplit("/", 1)[0]
        for file in _TURN_FILES.values():
            file.close()
        _TURN_FILES.clear()
        shutil.rmtree(folder, ignore_errors=True)  # the other worker's open files stay valid


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    files = _turn_files(item.config)
    if files is None:
        return (yield)
    import fcntl  # (POSIX; only with workers)

    gate, turn = files["gate"].fileno(), files["turn"].fileno()
    alone = item.get_closest_marker("alone") is not None
    fcntl.flock(gate, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
    fcntl.flock(turn, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
    if not alone:
        fcntl.flock(gate, fcntl.LOCK_UN)
    try:  # set-up, call and teardown, module and session fixtures included
        return (yield)
    finally:
        fcntl.flock(turn, fcntl.LOCK_UN)
        if alone:
            fcntl.flock(gate, fcntl.LOCK_UN)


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


_PLANNED = {}  # the session's planned motions, by motion fields and start seed


def _cached(cache, key, make):
    """A deep copy of cache[key], made by make() on first use (an error is raised each
    time, not kept)."""
    import copy

    if key not in cache:
        cache[key] = make()
    return copy.deepcopy(cache[key])


def planned_motion(scenario, *, checked=False):
    """PlanStationMotion(scenario), planned once per test session: the grasp's inverse
    kinematics solves from every start and costs seconds, and its answer is a function of
    the motion fields (MOTION_FIELDS) and SolveGrasp's start seed alone; each caller gets
    its own copy. Errors (an infeasible grasp) are raised each time, not kept."""
    import yaml
    from pydrake.common.yaml import yaml_dump_typed

    from geodex_drake.station.grasping import SolveGrasp
    from geodex_drake.station.motion import PlanStationMotion

    if not checked:
        scenario.check()
    fields = yaml.safe_load(yaml_dump_typed(scenario))
    key = (yaml.safe_dump({name: fields.get(name) for name in MOTION_FIELDS}),
           SolveGrasp.__kwdefaults__["start_seed"])
    return _cached(_PLANNED, key, lambda: PlanStationMotion(scenario, checked=True))


@pytest.fixture(scope="session", autouse=True)
def plan_each_motion_once():
    """MakeStation (and RunExperiment through it) plans each scenario's motion once per test
    session (planned_motion). Tests that need a scenario's motion but do not test its
    planning take it from the `plan_motion` fixture, the same cache; tests of
    PlanStationMotion itself call it directly and are not affected."""
    from geodex_drake.station import station

    plan = station.PlanStationMotion
    station.PlanStationMotion = planned_motion
    yield
    station.PlanStationMotion = plan


@pytest.fixture(scope="session")
def plan_motion():
    """planned_motion: a scenario's motion from the session's cache."""
    return planned_motion


@pytest.fixture(scope="session", autouse=True)
def parse_each_data_file_once():
    """The packaged taxel layout and scenario file are parsed once per test session, not at
    every TaxelLayout.load() and LoadScenario (pure-Python YAML: 25 ms and 35 ms a parse, and
    the suite does it about a thousand times). The cache is keyed on the file's path and
    text, so a file a test writes or changes is parsed anew, and its errors are raised
    each time; each caller gets its own copy."""
    from pathlib import Path

    from geodex_drake._paths import models_dir
    from geodex_drake.models import taxels
    from geodex_drake.station import scenario

    load_layout, entries = taxels.TaxelLayout.__dict__["load"], scenario._scenario_entries
    layouts, files = {}, {}

    def load_once(cls, path=None):
        resolved = Path(path) if path is not None else models_dir() / taxels.TAXEL_FILE
        try:
            text = resolved.read_text()
        except (OSError, UnicodeDecodeError):
            return load_layout.__func__(cls, path)  # its own error
        return _cached(layouts, (cls, str(resolved), text),
                      lambda: load_layout.__func__(cls, path))

    def entries_once(path):
        try:
            text = Path(path).read_text()
        except (OSError, UnicodeDecodeError):
            return entries(path)
        return _cached(files, (str(path), text), lambda: entries(path))

    taxels.TaxelLayout.load = classmethod(load_once)
    scenario._scenario_entries = entries_once
    yield
    taxels.TaxelLayout.load = load_layout
    scenario._scenario_entries = entries
