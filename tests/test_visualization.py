"""ForceVisualizer on fixed inputs (a stand-in Meshcat records the calls), a recorded
pinch exported with WriteStaticHtml that headless Chromium renders, and the project's
Meshcat listening on localhost only."""

import base64
import ipaddress
import re
from pathlib import Path

import numpy as np
import psutil
import pytest
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from geodex_drake.models import AddGeodexPlant
from geodex_drake.models.taxels import TaxelLayout
from geodex_drake.systems.force_visualizer import (ARROW_STYLES, ArrowPose, ForceVisualizer,
                                                   ForceVisualizerParams, TaxelColors, TaxelLevels)
from geodex_drake.visualization import (FindChromium, ScreenshotHtml, StartLocalMeshcat,
                                        WriteStaticHtml)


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
    np.testing.assert_array_equal(TaxelLevels(readings, max_force=2.0, levels=5),
                                  [0, 0, 1, 1, 2, 5, 5, 5])
    colours = TaxelColors(5)
    assert colours.shape == (5, 3) and np.all((0 <= colours) & (colours <= 1))
    assert colours[0, 1] > colours[-1, 1] + 0.5  # pale yellow to dark red: green goes away


def test_arrow_pose_points_z_along_the_force():
    X = ArrowPose([0.1, 0.2, 0.3], [0.0, -3.0, 4.0])
    np.testing.assert_allclose(X.translation(), [0.1, 0.2, 0.3])
    np.testing.assert_allclose(X.rotation().matrix()[:, 2], [0.0, -0.6, 0.8], atol=1e-12)


def test_params_are_checked():
    with pytest.raises(ValueError, match="force_scale"):
        ForceVisualizerParams(force_scale=0.0).validate()
    with pytest.raises(ValueError, match="taxel_levels"):
        ForceVisualizerParams(taxel_levels=0).validate()
    with pytest.raises(ValueError, match="prefix"):
        ForceVisualizerParams(prefix="/").validate()


@pytest.fixture(scope="module")
def hand_plant():
    plant, _, _ = AddGeodexPlant(DiagramBuilder(), "allegro_fixed_table")
    plant.Finalize()
    return plant


def test_force_visualizer_draws_the_fixed_inputs(hand_plant):
    plant = hand_plant
    meshcat = RecordingMeshcat()
    params = ForceVisualizerParams(publish_period=0.02, force_scale=0.02)
    dut = ForceVisualizer(meshcat, plant, params=params, grasp_fingers=["thumb", "index"])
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


def test_force_visualizer_rejects_fingers_outside_the_sensor(hand_plant):
    with pytest.raises(ValueError, match="grasp_fingers"):
        ForceVisualizer(RecordingMeshcat(), hand_plant, sensor_fingers=["thumb", "index"],
                        grasp_fingers=["ring"])


def _paths_in(html):
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return b"".join(base64.b64decode(b) for b in blobs)


@pytest.fixture(scope="module")
def recorded_pinch(tmp_path_factory):
    """0.6 s of the closed-loop pinch (tests/test_closed_loop.py's rig) recorded in a local
    Meshcat and written with WriteStaticHtml."""
    import test_closed_loop as rig
    from pydrake.common import RandomGenerator

    from geodex_drake import (AdmittanceParams, ForceEstimatorParams, ForcePlannerParams,
                              TactileSensorParams)
    from geodex_drake.control import AddGeodexControl
    from geodex_drake.systems.common import ObjectParams
    from geodex_drake.systems.gravity_compensation import GravityCompensation
    from geodex_drake.visualization import AddGeodexVisualization

    q = rig.pinch_positions()
    center = np.asarray(rig.SPHERE_CENTER)

    meshcat = StartLocalMeshcat()
    builder = DiagramBuilder()
    plant = rig.make_plant(builder, rig.SPHERE_CENTER)
    systems = AddGeodexControl(
        builder, plant, object_body=plant.GetBodyByName("sphere"),
        object_params=ObjectParams(mass=0.082, finger_friction=0.8),
        tactile=TactileSensorParams(), estimator=ForceEstimatorParams(fingers=rig.FINGERS),
        planner=ForcePlannerParams(fingers=rig.FINGERS, sigma=0.1, min_force=1.0),
        admittance=AdmittanceParams(fingers=rig.FINGERS, stiffness=30.0, closing_force=0.5))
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
    html = WriteStaticHtml(meshcat, tmp_path_factory.mktemp("html") / "pinch.html",
                           camera_position=np.add(center, [0.03, -0.17, 0.04]),
                           camera_target=center)
    return html, visualizer


def test_static_html_holds_the_scene_the_forces_and_the_animation(recorded_pinch):
    html, visualizer = recorded_pinch
    text = html.read_text()
    assert "<html" in text and len(text) < 6_000_000   # about 3.9 MB for 0.6 s
    data = _paths_in(text)
    for finger in ("thumb", "index"):
        for kind in ("desired", "estimated", "raw", "true"):
            assert visualizer.arrow_path(finger, kind).encode() in data
    assert b"/geodex/taxels/middle/41/level5" in data
    assert b"/drake/" in data and b"set_animation" in data


def _magenta_pixels(png):
    import matplotlib.image
    image = matplotlib.image.imread(png)[..., :3]
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return int(np.sum((r > 0.6) & (b > 0.6) & (g < 0.35))), image


@pytest.mark.skipif(FindChromium() is None,
                    reason="needs headless Chromium (/usr/bin/chromium or chromium on PATH)")
def test_static_html_renders_the_recorded_forces(recorded_pinch, tmp_path):
    html, _ = recorded_pinch
    start, start_image = _magenta_pixels(ScreenshotHtml(html, tmp_path / "start.png", time=0.0))
    end, end_image = _magenta_pixels(ScreenshotHtml(html, tmp_path / "end.png", time=0.6))
    for image in (start_image, end_image):   # not blank: a scene with many colours
        assert image.std() > 0.05
        assert len(np.unique((image * 15).astype(int).reshape(-1, 3), axis=0)) > 50
    # The raw-force arrows (magenta) appear once the fingers squeeze: the animation plays
    # back what the ForceVisualizer drew during the recording.
    assert start < 20 and end > 200, (start, end)
