"""ForceVisualizer on fixed inputs (a stand-in Meshcat records the calls), the recording's
camera framing the grasp, a recorded pinch exported with WriteStaticHtml that headless
Chromium renders (the forces' colours at the grasp, the colour key, the playback from the
start), and the project's Meshcat listening on localhost only.

The Chromium tests skip without Chromium, except on CI (CI=true), where they fail: .ci/run
installs it."""

import base64
import ipaddress
import math
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import psutil
import pytest
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from geodex_drake.models import AddGeodexPlant
from geodex_drake.models.taxels import TaxelLayout
from geodex_drake.systems.force_visualizer import (ARROW_STYLES, FORCE_KINDS, arrow_pose,
                                                   ForceVisualizer, ForceVisualizerParams,
                                                   taxel_colors, taxel_color_levels)
from geodex_drake.visualization import (KEY_ID, MESHCAT_FOV, TIME_ID, find_chromium,
                                        frame_grasp, ScenarioCamera, screenshot_html,
                                        StartLocalMeshcat, WriteStaticHtml)


def _require_chromium() -> str:
    """Chromium's path; the test skips without it, or fails on CI (CI=true)."""
    chromium = find_chromium()
    if chromium is None:
        message = "needs headless Chromium (/usr/bin/chromium or chromium on PATH)"
        if os.environ.get("CI") == "true":
            pytest.fail(f"{message}: CI=true, and .ci/run installs it")
        pytest.skip(message)
    return chromium


def _listening_addresses(port):
    """The local addresses this process listens on at TCP `port` (from the kernel's socket
    table, as `ss -ltnp` shows it)."""
    return {connection.laddr.ip for connection in psutil.Process().net_connections("tcp")
            if connection.status == psutil.CONN_LISTEN and connection.laddr.port == port}


def test_the_projects_meshcat_listens_on_localhost_only(capsys):
    meshcat = StartLocalMeshcat()
    addresses = _listening_addresses(meshcat.port())
    assert addresses and all(ipaddress.ip_address(a).is_loopback for a in addresses), addresses
    assert meshcat.web_url() == f"http://localhost:{meshcat.port()}"
    assert "warning" not in capsys.readouterr().err
    # The negative control: Drake's default host, "*", listens on every interface (0.0.0.0
    # or ::), which the check above tells apart; and it is said on stderr.
    exposed = StartLocalMeshcat("*")
    assert {ipaddress.ip_address(a).is_unspecified
            for a in _listening_addresses(exposed.port())} == {True}
    assert f"warning: Meshcat listens on '*' port {exposed.port()}" in capsys.readouterr().err


def test_every_meshcat_of_the_project_is_started_by_start_local_meshcat():
    """Drake's Meshcat and StartMeshcat listen on every interface by default: only
    StartLocalMeshcat may start one (in the package, the notebooks and the tests)."""
    root = Path(__file__).resolve().parent.parent
    files = [*(root / "geodex_drake").rglob("*.py"), *(root / "notebooks").glob("*.ipynb"),
             *(root / "tests").glob("*.py")]
    starts = {str(path.relative_to(root)): len(re.findall(r"\b(?:Start)?Meshcat\(",
                                                          path.read_text()))
              for path in files}
    assert {name: count for name, count in starts.items() if count} == {
        "geodex_drake/visualization.py": 1}


def test_a_host_meshcat_cannot_listen_on_is_an_error_naming_it():
    with pytest.raises(ValueError, match=r"Meshcat cannot listen on host '203.0.113.7'"):
        StartLocalMeshcat("203.0.113.7")  # TEST-NET-3: no address of this machine
    with pytest.raises(ValueError, match=r"host must name the interface .* got ''"):
        StartLocalMeshcat("")  # Drake would take "" for "*"


class RecordingMeshcat:
    """Stands in for Meshcat: keeps every call, with the time_in_recording it was given."""

    def __init__(self):
        self.calls = []

    def Delete(self, path=""):
        self.calls.append(("Delete", path))

    def SetObject(self, path, shape, rgba=None, **kwargs):
        self.calls.append(("SetObject", path, shape, rgba))

    def SetTransform(self, path, X, time_in_recording=None):
        self.calls.append(("SetTransform", path, X, time_in_recording))

    def SetProperty(self, path, prop, value, time_in_recording=None):
        self.calls.append(("SetProperty", path, prop, value, time_in_recording))

    def of(self, kind, path, prop=None):
        return [c for c in self.calls if c[0] == kind and c[1] == path
                and (prop is None or c[2] == prop)]


def test_taxel_levels_and_colours():
    readings = [-0.1, 0.0, 0.05, 0.4, 0.41, 1.99, 2.0, 7.0]
    np.testing.assert_array_equal(taxel_color_levels(readings, max_force=2.0, levels=5),
                                  [0, 0, 1, 1, 2, 5, 5, 5])
    colours = taxel_colors(5)
    assert colours.shape == (5, 3) and np.all((0 <= colours) & (colours <= 1))
    assert colours[0, 1] > colours[-1, 1] + 0.5  # pale yellow to dark red: green goes away


def test_arrow_pose_points_z_along_the_force():
    X = arrow_pose([0.1, 0.2, 0.3], [0.0, -3.0, 4.0])
    np.testing.assert_allclose(X.translation(), [0.1, 0.2, 0.3])
    np.testing.assert_allclose(X.rotation().matrix()[:, 2], [0.0, -0.6, 0.8], atol=1e-12)


def test_params_are_checked():
    with pytest.raises(ValueError, match="force_scale"):
        ForceVisualizerParams(force_scale=0.0).check()
    with pytest.raises(ValueError, match="taxel_levels"):
        ForceVisualizerParams(taxel_levels=0).check()
    with pytest.raises(ValueError, match="prefix"):
        ForceVisualizerParams(prefix="/").check()


@pytest.fixture(scope="module")
def hand_plant():
    plant, _, _ = AddGeodexPlant(DiagramBuilder(), "allegro_fixed_table")
    plant.Finalize()
    return plant


def test_force_visualizer_draws_the_fixed_inputs(hand_plant):
    plant = hand_plant
    meshcat = RecordingMeshcat()
    params = ForceVisualizerParams(publish_period=0.02, force_scale=0.02)
    dut = ForceVisualizer(meshcat, plant, params=params, fingers=["thumb", "index"])
    context = dut.CreateDefaultContext()
    layout = TaxelLayout.load()
    points = np.zeros((4, 3))
    points[0] = [0.6, 0.0, 0.2]
    points[1] = [0.6, 0.0, 0.1]
    desired = np.zeros((4, 3))
    desired[0] = [0.0, 0.0, -2.0]   # thumb pushes down with 2 N; index planned nothing
    estimated = desired * 1.1
    raw = desired * 0.5
    true = desired * 0.9
    taxels = np.zeros((4, layout.num_taxels))
    taxels[0, 7] = 1.0               # level ceil(1.0 / 2.0 * 5) = 3
    dut.get_desired_forces_input_port().FixValue(context, desired.ravel())
    dut.get_estimated_forces_input_port().FixValue(context, estimated.ravel())
    dut.get_raw_forces_input_port().FixValue(context, raw.ravel())
    dut.get_true_contact_forces_input_port().FixValue(context, true.ravel())
    dut.get_contact_points_input_port().FixValue(context, points.ravel())
    taxel_port = dut.get_taxel_forces_input_port().FixValue(context, taxels.ravel())
    plant_context = plant.CreateDefaultContext()
    poses = [plant.EvalBodyPoseInWorld(plant_context, plant.get_body(BodyIndex(i)))
             for i in range(plant.num_bodies())]
    dut.get_body_poses_input_port().FixValue(context, poses)

    simulator = Simulator(dut, context)
    simulator.Initialize()   # the initialization and the t = 0 publish

    # Every arrow of the grasp and every taxel level is created once.
    created = [c[1] for c in meshcat.calls if c[0] == "SetObject"]
    assert len(created) == len(set(created))
    assert len([p for p in created if "/forces/" in p]) == 2 * 4 * 2   # head + shaft
    assert len([p for p in created if "/taxels/" in p]) == 4 * (1 + 42 * 5)

    # The thumb's arrows: tip at the contact point, z along the force, length 0.02 m/N.
    for kind, force in (("desired", desired), ("estimated", estimated), ("raw", raw),
                        ("true", true)):
        path = dut.arrow_path("thumb", kind)
        (_, _, X, time), = meshcat.of("SetTransform", path)
        assert time == 0.0
        np.testing.assert_allclose(X.translation(), points[0])
        np.testing.assert_allclose(X.rotation().matrix()[:, 2], [0, 0, -1], atol=1e-12)
        (*_, scale, _), = meshcat.of("SetProperty", f"{path}/shaft", "scale")
        length = 0.02 * np.linalg.norm(force[0])
        np.testing.assert_allclose(scale, [1, 1, length - ARROW_STYLES[kind].head_length])
        assert meshcat.of("SetProperty", path, "visible")[-1][3] is True
        # The index planned nothing: its arrows stay hidden.
        assert [c[3] for c in meshcat.of("SetProperty", dut.arrow_path("index", kind),
                                         "visible")] == [False]
    # The arrows are drawn over everything, thick to thin; the lit taxels over the scene.
    for kind in FORCE_KINDS:
        for part in ("head/cone", "shaft/cylinder"):
            target = f"{dut.arrow_path('thumb', kind)}/{part}/<object>"
            assert [c[3] for c in meshcat.of("SetProperty", target, "material.depthTest")] == [
                False]
            assert [c[3] for c in meshcat.of("SetProperty", target, "renderOrder")] == [
                ARROW_STYLES[kind].render_order]
    orders = [ARROW_STYLES[kind].render_order for kind in FORCE_KINDS]
    radii = [ARROW_STYLES[kind].shaft_radius for kind in FORCE_KINDS]
    assert orders == sorted(set(orders)) and radii == sorted(set(radii), reverse=True)
    lit = f"{dut.taxel_path('thumb', 7, 3)}/<object>"
    assert [c[3] for c in meshcat.of("SetProperty", lit, "material.depthTest")] == [False]
    assert max(orders) > [c[3] for c in meshcat.of("SetProperty", lit, "renderOrder")][0] > 0
    # The thumb's taxel 7 shows colour level 3, and only it.
    shown = [c[1] for c in meshcat.calls
             if c[0] == "SetProperty" and c[2] == "visible" and c[3] is True
             and "/taxels/" in c[1]]
    assert shown == [dut.taxel_path("thumb", 7, 3)]
    # The fingertip groups follow the fingertip bodies.
    (_, _, X_WF, _), = meshcat.of("SetTransform", "/geodex/taxels/thumb")
    thumb_tip = plant.GetBodyByName("thumb_tip")
    np.testing.assert_allclose(X_WF.GetAsMatrix4(),
                               plant.EvalBodyPoseInWorld(plant_context, thumb_tip)
                               .GetAsMatrix4())

    # Nothing changes for 0.1 s: nothing is sent again.
    count = len(meshcat.calls)
    simulator.AdvanceTo(0.1)
    assert len(meshcat.calls) == count
    # Then taxel 7 is released: its level-3 sphere hides at 0.12, after its old value is
    # recorded again at the previous publish (0.1), so playback does not start early.
    taxels[0, 7] = 0.0
    taxel_port.GetMutableData().set_value(taxels.ravel())
    simulator.AdvanceTo(0.12)
    assert [(c[3], c[4]) for c in meshcat.of("SetProperty", dut.taxel_path("thumb", 7, 3),
                                             "visible")] == [
        (False, 0.0), (True, 0.0), (True, pytest.approx(0.1)), (False, pytest.approx(0.12))]


def test_taxels_under_the_depth_test_when_asked(hand_plant):
    """The negative control of the lit taxels drawn on top: with taxels_on_top False the
    spheres are drawn as any other geometry (hidden where they press on the object)."""
    meshcat = RecordingMeshcat()
    dut = ForceVisualizer(meshcat, hand_plant, fingers=["thumb"],
                          params=ForceVisualizerParams(taxels_on_top=False))
    context = dut.CreateDefaultContext()
    for port in (dut.get_desired_forces_input_port(), dut.get_estimated_forces_input_port(),
                 dut.get_raw_forces_input_port(), dut.get_true_contact_forces_input_port(),
                 dut.get_contact_points_input_port(), dut.get_taxel_forces_input_port()):
        port.FixValue(context, np.zeros(port.size()))
    plant_context = hand_plant.CreateDefaultContext()
    dut.get_body_poses_input_port().FixValue(context, [
        hand_plant.EvalBodyPoseInWorld(plant_context, hand_plant.get_body(BodyIndex(i)))
        for i in range(hand_plant.num_bodies())])
    Simulator(dut, context).Initialize()
    assert not [c for c in meshcat.calls if c[0] == "SetProperty" and "/taxels/" in c[1]
                and c[2] == "material.depthTest"]
    assert meshcat.of("SetProperty", f"{dut.arrow_path('thumb', 'raw')}/head/cone/<object>",
                      "material.depthTest")


# The recording's camera. A pinch along y, the hand's base above it at -x.
PINCH_POINTS = [[0.55, -0.03, 0.03], [0.55, 0.03, 0.03]]
PINCH_NORMALS = [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]


def test_the_camera_looks_at_the_contacts_side_on_away_from_the_hand():
    position, target = frame_grasp(PINCH_POINTS, PINCH_NORMALS, [0.45, 0.0, 0.15])
    np.testing.assert_allclose(target, [0.55, 0.0, 0.03])
    view = (position - target) / np.linalg.norm(position - target)
    elevation = math.radians(25.0)
    np.testing.assert_allclose(view[2], math.sin(elevation), atol=1e-12)
    assert view[0] > 0.95 * math.cos(elevation)   # from +x: side on, away from the hand
    # The contacts' sphere (radius 0.03 m + the 0.04 m margin) spans 60% of the view.
    np.testing.assert_allclose(np.linalg.norm(position - target),
                               0.07 / math.tan(0.3 * MESHCAT_FOV))
    # The negative control: the hand on the other side sends the camera to -x.
    position, _ = frame_grasp(PINCH_POINTS, PINCH_NORMALS, [0.65, 0.0, 0.15])
    assert position[0] < target[0] - 0.1
    # What the lift sweeps is framed too: the target rises to the middle of it.
    position, target = frame_grasp(PINCH_POINTS, PINCH_NORMALS, [0.45, 0.0, 0.15],
                                  swept_points_W=np.add(PINCH_POINTS, [0.0, 0.0, 0.05]))
    np.testing.assert_allclose(target, [0.55, 0.0, 0.055])


def test_the_camera_goes_round_what_hides_the_contacts():
    # A wall in front of the contacts at x > 0.6 hides them from +x: the camera goes to -x,
    # though the hand is there.
    def wall(p_W):
        return 0.6 < p_W[0] < 0.62

    position, target = frame_grasp(PINCH_POINTS, PINCH_NORMALS, [0.45, 0.0, 0.15],
                                  blocked=wall)
    assert position[0] < target[0] - 0.1
    with pytest.raises(ValueError, match="one normal per contact point"):
        frame_grasp(PINCH_POINTS, PINCH_NORMALS[:1], [0.45, 0.0, 0.15])


@pytest.fixture(scope="module")
def wrench_station():
    from geodex_drake.station.scenario import LoadScenario
    from geodex_drake.station.station import MakeStation
    scenario = LoadScenario(scenario_name="wrench_grasp")
    return scenario, MakeStation(scenario)


def test_the_wrench_grasp_is_looked_at_from_its_contact_side(wrench_station):
    """The report's scene: the camera now looks at the handle's side faces side on (the
    pinch is along the object's y), from above the table, near enough that the grasp fills
    the view, and at the middle of the lift."""
    import dataclasses as dc
    scenario, station = wrench_station
    assert scenario.camera_position is None and scenario.camera_target is None
    position, target = ScenarioCamera(scenario, station)
    contacts = np.add(scenario.grasp.contact_points, [0.55, 0.0, 0.0175])  # X_WO: a shift
    np.testing.assert_allclose(target, contacts.mean(axis=0) + [0, 0, 0.025], atol=0.012)
    view = (position - target) / np.linalg.norm(position - target)
    assert abs(view[1]) < math.sin(math.radians(25.0))   # across the pinch axis (y)
    assert view[2] > 0.3 and 0.1 < np.linalg.norm(position - target) < 0.3
    # A scenario's keys override it: the target alone keeps the view, the position is taken.
    moved = ScenarioCamera(dc.replace(scenario, camera_target=[0.5, 0.1, 0.0]), station)
    np.testing.assert_allclose(moved[0] - moved[1], position - target)
    np.testing.assert_allclose(moved[1], [0.5, 0.1, 0.0])
    given = ScenarioCamera(dc.replace(scenario, camera_position=[1.0, 0.6, 0.5]), station)
    np.testing.assert_allclose(given[0], [1.0, 0.6, 0.5])
    np.testing.assert_allclose(given[1], target)


def test_force_visualizer_rejects_fingers_outside_the_sensor(hand_plant):
    with pytest.raises(ValueError, match=r"fingers must be distinct names from \('thumb', "
                                         r"'index'\), got \['ring'\]"):
        ForceVisualizer(RecordingMeshcat(), hand_plant, hand_fingers=["thumb", "index"],
                        fingers=["ring"])


@pytest.mark.parametrize("hand_fingers", [("thumb", "index", "middle"),
                                          ("thumb", "index", "middle", "ring", "palm")])
def test_force_visualizer_ports_are_sized_by_the_hand_fingers(hand_plant, hand_fingers):
    """Three fingers (the Allegro's without the ring) and five fingertips (a fifth body of
    the Allegro, its palm, standing in for one): every per-finger port has one slot each."""
    layout = TaxelLayout.load()
    frames = {f: layout.fingertip_frames.get(f, "palm_link") for f in hand_fingers}
    dut = ForceVisualizer(RecordingMeshcat(), hand_plant, layout=layout.with_fingertips(frames),
                          num_extrinsic=2)
    n = len(hand_fingers)
    for port, size in ((dut.get_desired_forces_input_port(), 3 * (n + 2)),
                       (dut.get_estimated_forces_input_port(), 3 * (n + 2)),
                       (dut.get_raw_forces_input_port(), 3 * (n + 2)),
                       (dut.get_true_contact_forces_input_port(), 3 * n),
                       (dut.get_contact_points_input_port(), 3 * n),
                       (dut.get_taxel_forces_input_port(), layout.num_taxels * n)):
        assert port.size() == size


def _paths_in(html):
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return b"".join(base64.b64decode(b) for b in blobs)


@pytest.fixture(scope="module")
def recorded_pinch(tmp_path_factory):
    """0.6 s of the closed-loop pinch (tests/test_closed_loop.py's rig) recorded in a local
    Meshcat and written with WriteStaticHtml, the camera from frame_grasp."""
    import test_closed_loop as rig
    from pydrake.common import RandomGenerator

    from geodex_drake import (AdmittanceParams, ForceEstimatorParams, ForcePlannerParams,
                              TactileSensorParams)
    from geodex_drake.station.control import AddGeodexControl
    from geodex_drake.systems.common import ObjectParams
    from geodex_drake.systems.gravity_compensation import GravityCompensation
    from geodex_drake.visualization import AddGeodexVisualization

    q = rig.pinch_positions()
    center = np.asarray(rig.SPHERE_CENTER, dtype=float)

    meshcat = StartLocalMeshcat()
    builder = DiagramBuilder()
    plant = rig.make_plant(builder, rig.SPHERE_CENTER)
    systems = AddGeodexControl(
        builder, plant, object_body=plant.GetBodyByName("sphere"),
        object_params=ObjectParams(mass=0.082, finger_friction=0.8),
        tactile=TactileSensorParams(), estimator=ForceEstimatorParams(),
        planner=ForcePlannerParams(sigma=0.1, min_force=1.0),
        admittance=AdmittanceParams(stiffness=30.0, closing_force=0.5), fingers=rig.FINGERS)
    gravity = builder.AddSystem(GravityCompensation(plant))
    builder.Connect(plant.get_state_output_port(), gravity.get_plant_state_input_port())
    builder.Connect(gravity.get_actuation_output_port(), plant.get_actuation_input_port())
    visualizer = AddGeodexVisualization(builder, meshcat, plant,
                                        builder.GetSubsystemByName("scene_graph"), systems,
                                        fingers=rig.FINGERS)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(1))
    hand = plant.GetModelInstanceByName("allegro_hand")
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), hand, q)
    systems.admittance_controller.SetDesiredPositions(
        systems.admittance_controller.GetMyMutableContextFromRoot(context), q)
    meshcat.StartRecording(frames_per_second=50)
    simulator.AdvanceTo(0.6)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    # The contacts at the ends of the sphere's diameter along the pinch axis.
    axis = rig.PINCH_AXIS_W
    X_WH = plant.GetFrameByName("hand_root", hand).CalcPoseInWorld(
        plant.GetMyContextFromRoot(context))
    camera_position, camera_target = frame_grasp(
        [center - rig.SPHERE_RADIUS * axis, center + rig.SPHERE_RADIUS * axis], [axis, -axis],
        X_WH.translation())
    html = WriteStaticHtml(meshcat, tmp_path_factory.mktemp("html") / "pinch.html",
                           camera_position=camera_position, camera_target=camera_target)
    return html, visualizer


def test_static_html_holds_the_scene_the_forces_and_the_animation(recorded_pinch):
    html, visualizer = recorded_pinch
    text = html.read_text()
    assert "<html" in text and len(text) < 6_000_000   # about 4 MB for 0.6 s
    data = _paths_in(text)
    for finger in ("thumb", "index"):
        for kind in ("desired", "estimated", "raw", "true"):
            assert visualizer.arrow_path(finger, kind).encode() in data
    assert b"/geodex/taxels/middle/41/level5" in data
    assert b"/drake/" in data and b"set_animation" in data


def test_static_html_has_the_colour_key_and_plays_once_from_the_start(recorded_pinch):
    text = recorded_pinch[0].read_text()
    body = text[text.index("<body>"):text.index("<script")]
    key = body[body.index(f'<div id="{KEY_ID}"'):]
    assert "position:fixed" in key
    for label in ("desired", "estimated", "raw", "true", "Taxel reading", "no reading",
                  "1 N = 3 cm", "2 N"):
        assert label in key
    for kind in FORCE_KINDS:   # each arrow's colour, as in ARROW_STYLES
        r, g, b, _ = ARROW_STYLES[kind].rgba
        assert f"rgba({round(255 * r)}, {round(255 * g)}, {round(255 * b)}," in key
    for r, g, b in taxel_colors(5):   # the heat scale, low to high
        assert f"rgba({round(255 * r)}, {round(255 * g)}, {round(255 * b)}, 1)" in key
    # The playback script, before the recorded commands: LoopOnce (2200), one repetition,
    # from t = 0; Drake's recording asks for autoplay, which it keeps.
    viewer = text.index("var viewer = new MeshCat.Viewer(")
    script = text[viewer:text.index('fetch("data:', viewer)]
    assert "loopMode: 2200" in script and "repetitions: 1" in script
    assert "this.seek(0)" in script and "clampWhenFinished: true" in script
    no_key = WriteStaticHtml(_tiny_recording(), recorded_pinch[0].with_name("no_key.html"),
                             camera_position=None, camera_target=None, key=False)
    assert KEY_ID not in no_key.read_text()


def _tiny_recording(duration=1.0):
    """A Meshcat with a box that moves 0.1 m along x over `duration` [s], recorded."""
    from pydrake.geometry import Box, Rgba
    from pydrake.math import RigidTransform
    meshcat = StartLocalMeshcat()
    meshcat.SetObject("/box", Box(0.05, 0.05, 0.05), Rgba(0.2, 0.4, 0.9, 1.0))
    meshcat.StartRecording(frames_per_second=50, set_visualizations_while_recording=False)
    for k in range(round(50 * duration) + 1):
        meshcat.SetTransform("/box", RigidTransform([0.1 * k / (50 * duration), 0, 0]),
                             time_in_recording=k / 50)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    return meshcat


def _shown_time(chromium, html, budget_ms, scratch) -> str:
    """The key's time line of the page in headless Chromium after budget_ms of virtual time
    (its DOM then)."""
    result = subprocess.run(
        [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         "--disable-background-networking", f"--user-data-dir={scratch}/profile",
         f"--virtual-time-budget={budget_ms}", "--dump-dom", html.resolve().as_uri()],
        capture_output=True, text=True, timeout=120)
    match = re.search(rf'id="{TIME_ID}"[^>]*>([^<]*)<', result.stdout)
    assert match, result.stderr[-2000:]
    return match.group(1)


def _box_column(png) -> float:
    """The mean column [px] of the box's blue in a picture of _tiny_recording."""
    import matplotlib.image
    image = matplotlib.image.imread(png)[..., :3]
    blue = (image[..., 2] > 0.45) & (image[..., 2] - image[..., 0] > 0.3)
    assert blue.sum() > 100, "no box in the picture"
    return float(np.mean(np.nonzero(blue)[1]))


def test_the_page_opens_at_the_start_and_plays(tmp_path):
    """In Chromium, the page as it opens: the recording at its start, playing. Headless
    Chromium draws a frame only now and then, seconds of (virtual) time apart; Drake's page
    as it is jumps to the recording's end on such a frame (the negative control: the user's
    report), the page of WriteStaticHtml advances by at most 0.1 s a frame."""
    chromium = _require_chromium()
    meshcat = _tiny_recording(3.0)
    camera = {"camera_position": [0.05, -0.25, 0.08], "camera_target": [0.05, 0.0, 0.0]}
    shown = _shown_time(chromium, WriteStaticHtml(meshcat, tmp_path / "key.html", **camera),
                        4000, tmp_path)
    started = re.fullmatch(r"t = (\d+\.\d\d) / 3\.00 s", shown)
    assert started and float(started.group(1)) <= 1.0, shown
    html = WriteStaticHtml(meshcat, tmp_path / "box.html", **camera, key=False)  # box unhidden
    plain = tmp_path / "plain.html"
    plain.write_text(meshcat.StaticHtml())   # the same scene and camera, as Drake writes it

    def column(page, name, time=None):
        return _box_column(screenshot_html(page, tmp_path / f"{name}.png", time=time,
                                          size=(400, 300)))
    start, end = column(html, "start", 0.0), column(html, "end", 3.0)
    assert end - start > 40   # the box moves 0.1 m to the right
    assert abs(column(html, "opened") - start) < 0.3 * (end - start)
    assert abs(column(plain, "drake") - end) < 0.1 * (end - start)


def _colour_pixels(png):
    """Pixels of the arrows' and the taxels' colours in the middle half of the picture, where
    the camera's target (the grasp's centre) is."""
    import matplotlib.image
    image = matplotlib.image.imread(png)[..., :3]
    height, width = image.shape[:2]
    middle = image[height // 4:3 * height // 4, width // 4:3 * width // 4]
    r, g, b = middle[..., 0], middle[..., 1], middle[..., 2]
    return image, {
        "estimated": int(np.sum((b > 0.55) & (b - r > 0.35) & (b - g > 0.25))),
        "raw": int(np.sum((r > 0.55) & (b > 0.55) & (g < 0.35))),
        "desired": int(np.sum((g > 0.4) & (g - r > 0.15) & (g - b > 0.15))),
        # Pale yellow (the lowest level) and deep red (the highest): not the sphere's orange.
        "taxels": int(np.sum((r > 0.85) & (g > 0.78) & (b < 0.62) & (b > 0.15))
                      + np.sum((r > 0.3) & (g < 0.3 * r) & (b < 0.3 * r))),
    }


def test_static_html_renders_the_recorded_forces(recorded_pinch, tmp_path):
    """The acceptance test of the page: at the grasp, mid-grasp, the estimated (blue), raw
    (magenta) and desired (green) arrows and lit taxels show; at the start, before the
    fingers squeeze, none does (the negative control). With the colour key over the scene."""
    _require_chromium()
    html, _ = recorded_pinch
    start_image, start = _colour_pixels(screenshot_html(html, tmp_path / "start.png", time=0.0))
    mid_image, mid = _colour_pixels(screenshot_html(html, tmp_path / "mid.png", time=0.3))
    for image in (start_image, mid_image):   # not blank: a scene with many colours
        assert image.std() > 0.05
        assert len(np.unique((image * 15).astype(int).reshape(-1, 3), axis=0)) > 50
    assert all(count < 5 for count in start.values()), start
    assert all(count > 300 for kind, count in mid.items() if kind != "taxels"), mid
    assert mid["taxels"] > 30, mid
    # The key (white, top left) is drawn over the scene; beside it, no white.
    def white(region):
        return np.mean(np.all(region > 0.85, axis=2))
    assert white(mid_image[10:190, 10:270]) > 0.6 and white(mid_image[10:190, 400:660]) < 0.1
