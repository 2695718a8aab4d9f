"""What a person sees in Meshcat: the plant's illustration geometry (arm, hand, object, table),
the contact forces of the GeoDEx loop as arrows at the fingertips and the taxel readings drawn
on the fingertips.

    meshcat = StartLocalMeshcat()   # listens on localhost only
    builder ... AddGeodexControl(...) -> systems
    visualizer = AddGeodexVisualization(builder, meshcat, plant, scene_graph, systems)
    meshcat.StartRecording(frames_per_second=50)   # optional; 1 / publish_period
    simulator.AdvanceTo(T)
    meshcat.StopRecording(); meshcat.PublishRecording()
    camera_position, camera_target = ScenarioCamera(scenario, station)  # or frame_grasp
    WriteStaticHtml(meshcat, "run.html", camera_position=camera_position,
                    camera_target=camera_target)

The arrows and the taxels are drawn by geodex_drake.systems.force_visualizer.ForceVisualizer
(its module docstring says what is drawn where, and how it is recorded). The page that
WriteStaticHtml writes looks at the grasp from its contact side (frame_grasp), plays the
recording once from its start, and shows a colour key of the arrows and the taxels.
"""

from __future__ import annotations

import dataclasses as dc
import html as html_text
import ipaddress
import math
import sys
from pathlib import Path

import numpy as np
from pydrake.geometry import (Meshcat, MeshcatParams, MeshcatVisualizer, MeshcatVisualizerParams,
                              Role)

from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from geodex_drake.models.catalog import ConfigurePackageMap, LoadDirectives
from geodex_drake.models.robot import HAND, HAND_ROOT
from geodex_drake.systems.force_visualizer import (ARROW_STYLES, FORCE_KINDS, TAXEL_IDLE_RGBA,
                                                   ForceVisualizer, ForceVisualizerParams,
                                                   taxel_colors)


def StartLocalMeshcat(host: str = "localhost") -> Meshcat:
    """Starts a Meshcat server that listens on `host` only, and returns it; the project starts
    every Meshcat with this (the command line, the notebooks).

    Drake's Meshcat and StartMeshcat listen on every interface by default (MeshcatParams().host
    is "*"): anyone who can reach the machine could watch and change the scene. The default,
    "localhost", serves this machine only (its browser, or an ssh tunnel to it). Any other
    host (an address of this machine, or "*" for every interface) exposes the server, and a
    warning on stderr says so. Raises ValueError naming `host` if Meshcat cannot listen there.
    """
    if not isinstance(host, str) or not host.strip():
        raise ValueError(f"host must name the interface to listen on ('localhost', an address, "
                         f"or '*' for every interface), got {host!r}")
    try:
        meshcat = Meshcat(MeshcatParams(host=host))
    except RuntimeError as error:
        raise ValueError(f"Meshcat cannot listen on host {host!r}: {error}") from None
    if not _is_loopback(host):
        sys.stderr.write(f"warning: Meshcat listens on {host!r} port {meshcat.port()}, not on "
                         f"localhost only: anyone who can reach this machine there can see and "
                         f"change the scene\n")
    return meshcat


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a name
        return host == "localhost"


def AddGeodexVisualization(builder, meshcat, plant, scene_graph, systems, *,
                           publish_period: float = 0.02, fingers=None,
                           params: ForceVisualizerParams | None = None) -> ForceVisualizer:
    """Adds Drake's MeshcatVisualizer (illustration geometry) and a ForceVisualizer named
    "force_visualizer" wired to the GeoDEx systems of AddGeodexControl.

    Args:
        systems: the GeodexSystems returned by AddGeodexControl.
        publish_period: both visualizers' period [s] (overrides params.publish_period).
        fingers: the fingers of the grasp, whose force arrows are drawn (default: all the
            tactile sensor's hand_fingers; arrows of zero forces are hidden anyway). Taxels
            are drawn on every fingertip of the sensor.
        params: the rest of ForceVisualizerParams.
    """
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams(
        role=Role.kIllustration, publish_period=publish_period))
    params = dc.replace(ForceVisualizerParams() if params is None else params,
                        publish_period=publish_period)
    sensor = systems.tactile_sensor
    hand_fingers = sensor.hand_fingers()
    desired_port = systems.force_planner.get_desired_forces_output_port()
    num_extrinsic = desired_port.size() // 3 - len(hand_fingers)
    visualizer = builder.AddNamedSystem("force_visualizer", ForceVisualizer(
        meshcat, plant, params=params, hand_fingers=hand_fingers, fingers=fingers,
        num_extrinsic=num_extrinsic, layout=sensor.layout(),
        hand_model_instance=sensor.model_instance()))
    builder.Connect(desired_port, visualizer.get_desired_forces_input_port())
    builder.Connect(systems.force_estimator.get_estimated_forces_output_port(),
                    visualizer.get_estimated_forces_input_port())
    builder.Connect(systems.raw_forces.get_estimated_forces_output_port(),
                    visualizer.get_raw_forces_input_port())
    builder.Connect(sensor.get_true_contact_forces_output_port(),
                    visualizer.get_true_contact_forces_input_port())
    builder.Connect(sensor.get_contact_points_output_port(),
                    visualizer.get_contact_points_input_port())
    builder.Connect(sensor.get_taxel_forces_output_port(),
                    visualizer.get_taxel_forces_input_port())
    builder.Connect(plant.get_body_poses_output_port(), visualizer.get_body_poses_input_port())
    return visualizer


MESHCAT_FOV = math.radians(75.0)  # the vertical field of view of Meshcat's default camera


def frame_grasp(contact_points_W, contact_normals_W, hand_position_W, *, swept_points_W=(),
               blocked=None, elevation: float = math.radians(25.0), fill: float = 0.6,
               margin: float = 0.04, fov: float = MESHCAT_FOV) -> tuple[np.ndarray, np.ndarray]:
    """A camera that frames a grasp from its contact side: (camera_position, camera_target),
    both in W [m], for WriteStaticHtml.

    contact_points_W, contact_normals_W: (k, 3) the contacts and their normals into the
        object. hand_position_W: (3,) a point of the hand's base, e.g. hand_root's origin.
    swept_points_W: (m, 3) where the contacts go during the run (e.g. lifted), framed too.
    blocked: None, or a function of a point p_W (3,) that is True where something hides
        what is behind it (inside the object, the hand's links; not the fingertips).

    target: the centre of the box round the contacts and the swept points. The camera looks
    at it from `elevation` [rad] above the horizontal (W's z is up), from the azimuth chosen,
    in 1 deg steps, by: the arrows show (the mean |n x u| over the normals n, for the view
    direction u) at least 80% as long as from the best azimuth; of those, the fewest
    contacts are hidden (the line of sight from 4 mm outside the contact to the camera
    passes a point that `blocked`); of those, the arrows show within 5% of the longest; of
    those, the one farthest from the hand (the least u . the direction to hand_position_W).
    So it looks at the contact faces side on, not through the object, the palm or the
    fingers. Distance: the sphere round the target through the farthest point, `margin`
    [m] wider (the fingertips, the arrows), spans `fill` of the camera's vertical field of
    view `fov` [rad].
    """
    points = np.reshape(np.asarray(contact_points_W, dtype=float), (-1, 3))
    normals = np.reshape(np.asarray(contact_normals_W, dtype=float), (-1, 3))
    swept = np.reshape(np.asarray(swept_points_W, dtype=float), (-1, 3))
    if len(points) == 0 or len(normals) != len(points):
        raise ValueError(f"frame_grasp needs one normal per contact point, got {len(points)} "
                         f"points and {len(normals)} normals")
    lengths = np.linalg.norm(normals, axis=1)
    if not np.all(np.isfinite(points)) or not np.all(lengths > 0):
        raise ValueError("frame_grasp: the contact points must be finite and the normals "
                         "nonzero")
    if not (0 < fill <= 1 and 0 < fov < math.pi and abs(elevation) < math.pi / 2
            and margin >= 0):
        raise ValueError(f"frame_grasp: need 0 < fill <= 1, 0 < fov < pi, |elevation| < pi/2 "
                         f"and margin >= 0, got {fill!r}, {fov!r}, {elevation!r}, {margin!r}")
    normals = normals / lengths[:, None]
    region = np.vstack([points, swept])
    target = 0.5 * (region.min(axis=0) + region.max(axis=0))
    radius = float(np.max(np.linalg.norm(region - target, axis=1))) + margin
    distance = radius / math.tan(0.5 * fill * fov)

    azimuths = np.radians(np.arange(360.0))
    views = np.stack([math.cos(elevation) * np.cos(azimuths),
                      math.cos(elevation) * np.sin(azimuths),
                      np.full_like(azimuths, math.sin(elevation))], axis=1)  # (360, 3) unit
    shown = np.mean(np.sqrt(np.clip(1.0 - (views @ normals.T) ** 2, 0.0, 1.0)), axis=1)
    candidates = np.flatnonzero(shown >= 0.8 * shown.max())
    if blocked is not None:
        hidden = np.array([_hidden_contacts(points, normals, target + distance * views[i],
                                            blocked) for i in candidates])
        candidates = candidates[hidden == hidden.min()]
    candidates = candidates[shown[candidates] >= 0.95 * shown[candidates].max()]
    to_hand = np.asarray(hand_position_W, dtype=float) - target
    to_hand = to_hand / max(np.linalg.norm(to_hand), 1e-9)
    view = views[candidates[np.argmin(views[candidates] @ to_hand)]]
    return target + distance * view, target


def _hidden_contacts(points, normals, camera, blocked, *, step: float = 0.005) -> int:
    """How many contacts the camera does not see: a point of the line of sight from 4 mm
    outside the contact (against its normal) to the camera, `step` [m] apart, is blocked."""
    count = 0
    for p, n in zip(points, normals):
        start = p - 0.004 * n
        length = float(np.linalg.norm(camera - start))
        samples = np.arange(step, length, step)[:, None] / length
        if any(blocked(q) for q in start + samples * (camera - start)):
            count += 1
    return count


def ScenarioCamera(scenario, station, context=None) -> tuple[np.ndarray, np.ndarray]:
    """The recording's camera for `scenario` (camera_position, camera_target in W [m]).

    scenario.camera_position and scenario.camera_target, where set, are used as given; the
    rest comes from frame_grasp: the grasp's contacts (grasp.contact_points and
    contact_normals on the object), the hand's base (hand_root), where the contacts go
    (shifted by each arm_motion offset, or turned from pivot.start_angle to end_angle) and
    what hides them (the plant's proximity geometry but the grasp's fingertips). A pivot is
    looked at halfway through its turn (the object turned by half of it, the hand as at
    the start), so that neither end turns a contact away. A target given alone keeps the
    derived view's offset from it.

    station: the Diagram of MakeStation(scenario) (its subsystems "plant" and
    "scene_graph"); context: its context at the grasp (default: a default context, which
    MakeStation puts at the grasp; it is not changed).
    """
    plant = station.GetSubsystemByName("plant")
    scene_graph = station.GetSubsystemByName("scene_graph")
    context = station.CreateDefaultContext() if context is None else context.Clone()
    plant_context = station.GetMutableSubsystemContext(plant, context)
    body = plant.GetBodyByName(scenario.object)
    X_WO = body.EvalPoseInWorld(plant_context)
    p_OC = np.asarray(scenario.grasp.contact_points, dtype=float).reshape(-1, 3)
    n_O = np.asarray(scenario.grasp.contact_normals, dtype=float).reshape(-1, 3)
    hand = plant.GetFrameByName(HAND_ROOT, plant.GetModelInstanceByName(HAND))
    p_WH = hand.CalcPoseInWorld(plant_context).translation()
    if scenario.pivot is None:
        p_WC = (X_WO @ p_OC.T).T
        swept = [p_WC + offset for offset in np.asarray(scenario.arm_motion.offsets, dtype=float)]
    else:
        turn = scenario.pivot.end_angle - scenario.pivot.start_angle
        pivot = scenario.pivot.reference()
        swept = [(RigidTransform(pivot.turn(X_WO.GetAsMatrix4(), turn)) @ X_WO @ p_OC.T).T,
                 (X_WO @ p_OC.T).T]
        X_WO = RigidTransform(pivot.turn(X_WO.GetAsMatrix4(), 0.5 * turn)) @ X_WO
        plant.SetFreeBodyPose(plant_context, body, X_WO)
        p_WC = (X_WO @ p_OC.T).T
    n_W = (X_WO.rotation().matrix() @ n_O.T).T
    query = scene_graph.get_query_output_port().Eval(
        station.GetSubsystemContext(scene_graph, context))
    fingertips = {geometry for finger in scenario.grasp.fingers
                  for geometry in plant.GetCollisionGeometriesForBody(
                      plant.GetBodyByName(f"{finger}_tip"))}

    def blocked(p_W) -> bool:
        return any(d.id_G not in fingertips for d in query.ComputeSignedDistanceToPoint(p_W, 0.0))

    position, target = frame_grasp(p_WC, n_W, p_WH, swept_points_W=np.vstack(swept),
                                  blocked=blocked)
    if scenario.camera_target is not None:
        position, target = position - target + scenario.camera_target, scenario.camera_target
    if scenario.camera_position is not None:
        position = scenario.camera_position
    return np.asarray(position, dtype=float), np.asarray(target, dtype=float)


def WriteStaticHtml(meshcat, filename, *, camera_position, camera_target, key: bool = True,
                    params: ForceVisualizerParams | None = None) -> Path:
    """Writes meshcat.StaticHtml() (self-contained: the scene and any published recording)
    to filename and returns its path. Call meshcat.PublishRecording() first to include a
    recording.

    The camera looks from camera_position at camera_target (both in W [m]; e.g. from
    ScenarioCamera or frame_grasp; None for both keeps Meshcat's). The page plays the
    recording once from its start, after its first frame is drawn (not looping; a frame
    that takes long to draw advances the playback by at most 0.1 s, so a slow renderer plays
    it slowly rather than skipping to the end), and then stays at its end (Meshcat's
    Animations controls replay it). With `key`, a colour key of the ForceVisualizer's
    arrows and taxels (as drawn with `params`, default ForceVisualizerParams()) and the
    recording's time are shown at the top left, over the scene.
    """
    path = Path(filename)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"html: folder {path.parent} does not exist")
    if (camera_position is None) != (camera_target is None):
        raise ValueError("WriteStaticHtml: give both camera_position and camera_target, or "
                         "neither")
    if camera_position is not None:
        meshcat.SetCameraPose(np.asarray(camera_position, dtype=float),
                              np.asarray(camera_target, dtype=float))
    text = _insert_after_viewer(meshcat.StaticHtml(), _PLAYBACK_SCRIPT, path)
    if key:
        at = text.index("<body>") + len("<body>")
        text = text[:at] + color_key_html(params) + text[at:]
    path.write_text(text)
    return path


KEY_ID = "geodex-key"  # the colour key's element in the page
TIME_ID = "geodex-time"  # its line with the recording's time: "t = 1.00 / 8.00 s"
_KEY_LABELS = {"desired": "desired (planner)", "estimated": "estimated (estimator)",
               "raw": "raw (readings on the normals)", "true": "true (simulation)"}


def _css_rgba(rgba) -> str:
    r, g, b, *a = rgba
    return f"rgba({round(255 * r)}, {round(255 * g)}, {round(255 * b)}, {a[0] if a else 1.0:g})"


def color_key_html(params: ForceVisualizerParams | None = None) -> str:
    """The colour key of WriteStaticHtml's page: an HTML element (id KEY_ID) fixed at the
    top left, naming each arrow colour (ARROW_STYLES) with the arrows' scale, the taxels'
    heat scale (taxel_colors, 0 to max_taxel_force) and the idle grey, and the recording's
    time (element TIME_ID, which the page's playback updates)."""
    p = ForceVisualizerParams() if params is None else params
    p.check()
    rows = []
    for kind in FORCE_KINDS:
        style = ARROW_STYLES[kind]
        height = max(3, round(2000 * style.shaft_radius))  # [px] thick to thin, as drawn
        rows.append(f'<div><span style="display:inline-block;width:34px;height:{height}px;'
                    f'vertical-align:middle;margin-right:6px;background:'
                    f'{_css_rgba((*style.rgba[:3], max(style.rgba[3], 0.6)))}"></span>'
                    f'{html_text.escape(_KEY_LABELS[kind])}</div>')
    colours = taxel_colors(p.taxel_levels)
    stops = ", ".join(f"{_css_rgba(c)} {100 * i / len(colours):.1f}% "
                      f"{100 * (i + 1) / len(colours):.1f}%" for i, c in enumerate(colours))
    idle = (f'<span style="display:inline-block;width:9px;height:9px;border-radius:50%;'
            f'vertical-align:middle;margin-right:6px;background:{_css_rgba(TAXEL_IDLE_RGBA)}">'
            f'</span>')
    return (
        f'\n<div id="{KEY_ID}" style="position:fixed;left:8px;top:8px;z-index:100;'
        f'padding:6px 9px;background:rgba(255,255,255,0.85);border-radius:4px;'
        f'font:13px/1.45 sans-serif;color:#111;pointer-events:none">'
        f'<div><b>Contact forces on the object</b> (1 N = {100 * p.force_scale:g} cm)</div>'
        + "".join(rows) +
        f'<div style="margin-top:4px"><b>Taxel reading</b></div>'
        f'<div>0 <span style="display:inline-block;width:110px;height:10px;'
        f'vertical-align:middle;background:linear-gradient(to right, {stops})"></span> '
        f'{p.max_taxel_force:g} N</div>'
        f'<div>{idle}no reading</div>'
        f'<div id="{TIME_ID}" style="margin-top:4px">no recording</div></div>\n')


_VIEWER_LINE = "var viewer = new MeshCat.Viewer("
_PLAYBACK_END = "// geodex-drake: end of the playback script.\n"
_PLAYBACK_SCRIPT = """
  // geodex-drake: play the recording once from its start, once its first frame is drawn.
  (function() {
    const animator = viewer.animator;
    const load = animator.load.bind(animator);
    animator.load = function(animations, options) {
      options = Object.assign({}, options || {});
      const play = options.play !== false;
      load(animations, Object.assign(options, {play: false, loopMode: 2200 /* LoopOnce */,
                                               repetitions: 1, clampWhenFinished: true}));
      // The scene at t = 0 (an action that was never played does not pose its object).
      for (const action of this.actions) { action.play(); action.paused = true; }
      this.seek(0);
      this.display_progress(0);
      if (play) {
        requestAnimationFrame(() => requestAnimationFrame(() => {
          for (const action of this.actions) { action.paused = false; }
          this.play();
        }));
      }
    };
    // A frame that takes long to draw advances the playback by at most 0.1 s.
    const clock = animator.clock;
    const getDelta = clock.getDelta.bind(clock);
    clock.getDelta = () => Math.min(getDelta(), 0.1);
    // The key's time line follows the playback and the Animations controls.
    function show(time) {
      const label = document.getElementById("%s");
      if (label) {
        label.textContent = ("t = " + time.toFixed(2) + " / " + animator.duration.toFixed(2)
                             + " s");
      }
    }
    const display = animator.display_progress.bind(animator);
    animator.display_progress = function(time) { display(time); show(time); };
    const seek = animator.seek.bind(animator);
    animator.seek = function(time) {
      seek(time);
      show(Math.max(0, Math.min(time, this.duration)));
    };
  })();
  """ % TIME_ID + _PLAYBACK_END


def _insert_after_viewer(text: str, script: str, name) -> str:
    """text with script inserted where the Meshcat page's viewer exists and no recorded
    command has played yet: after the playback script if the page has one, else right
    after the line that creates the viewer."""
    at = text.find(_PLAYBACK_END)
    if at >= 0:
        end = at + len(_PLAYBACK_END)
    else:
        at = text.find(_VIEWER_LINE)
        if at < 0:
            raise RuntimeError(f"{name} is not a Meshcat page (no MeshCat.Viewer)")
        end = text.index("\n", at) + 1
    return text[:end] + script + text[end:]


_SEEK_SCRIPT = """
  // geodex-drake: show the recording paused at a fixed time (for a screenshot).
  (function() {
    const animator = viewer.animator;
    const load = animator.load.bind(animator);
    animator.load = function(animations, options) {
      options = Object.assign({}, options || {}, {play: false});
      load(animations, options);
      for (const action of this.actions) { action.play(); action.paused = true; }
      const time = Math.min(%(time)r, this.duration);
      this.seek(time);
      this.display_progress(time);  // (the time controls, and the key's time line if any)
    };
  })();
"""


def find_chromium() -> str | None:
    """The path of a Chromium (or Chrome) executable: /usr/bin/chromium, else one on PATH."""
    import shutil
    if Path("/usr/bin/chromium").is_file():
        return "/usr/bin/chromium"
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def screenshot_html(html_file, png_file, *, time: float | None = None, size=(1200, 800),
                   chromium: str | None = None, timeout: float = 120.0) -> Path:
    """Renders a Meshcat StaticHtml page with headless Chromium into png_file.

    time: show the page's recording paused at this time [s] (clamped to its end), with
        WriteStaticHtml's colour key showing that time; None shows the page as it opens (a
        page of WriteStaticHtml: its recording near the start, playing, as headless
        Chromium draws only a few frames). The page is copied with a small script for
        this; html_file is kept.
    Raises FileNotFoundError without Chromium and RuntimeError when it fails.
    """
    import subprocess
    import tempfile
    chromium = chromium or find_chromium()
    if chromium is None:
        raise FileNotFoundError("no Chromium found (/usr/bin/chromium or chromium on PATH)")
    html_file, png_file = Path(html_file), Path(png_file)
    png_file.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory() as scratch:
        page = html_file.resolve()
        if time is not None:
            # Before the recorded commands play back, and over WriteStaticHtml's playback.
            text = _insert_after_viewer(html_file.read_text(),
                                        _SEEK_SCRIPT % {"time": float(time)}, html_file)
            page = Path(scratch) / "page.html"
            page.write_text(text)
        command = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                   "--no-first-run", "--disable-background-networking",
                   "--disable-component-update", "--disable-sync",
                   f"--user-data-dir={scratch}/profile", f"--window-size={size[0]},{size[1]}",
                   "--virtual-time-budget=8000", f"--screenshot={png_file.resolve()}",
                   page.as_uri()]
        result = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
        if result.returncode != 0 or not png_file.is_file():
            raise RuntimeError(f"chromium failed ({result.returncode}): {result.stderr[-2000:]}")
    return png_file


# The model picture (geodex-drake show-model): the FR3 + Allegro + table scene, one frame.
MODEL_SCENE = "fr3_allegro_table"
# p_WC and p_WT: in front of the table, to the +y side (the palm faces +y at the home pose).
MODEL_SCENE_CAMERA_POSITION = (1.55, 1.15, 0.85)
MODEL_SCENE_CAMERA_TARGET = (0.45, 0.0, 0.3)


def MakeModelScene(*, object_name: str = "wrench", meshcat: Meshcat | None = None):
    """The FR3 + Allegro + table scene with ``object_name`` on the table, in its default pose.
    Returns (diagram, plant); visualizes illustration geometry in ``meshcat`` if given."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=1e-3)
    parser = Parser(plant)
    ConfigurePackageMap(parser.package_map())
    # LoadDirectives raises a ValueError naming an unknown object.
    ProcessModelDirectives(LoadDirectives(MODEL_SCENE, object_name), plant, parser)
    plant.Finalize()
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration))
    diagram = builder.Build()
    diagram.set_name(f"{MODEL_SCENE}_{object_name}")
    return diagram, plant


def WriteSceneHtml(filename, *, object_name: str = "wrench",
                   meshcat: Meshcat | None = None) -> Path:
    """Publishes one frame of the scene to `meshcat` (default: StartLocalMeshcat(), on
    localhost) and writes its StaticHtml."""
    path = Path(filename)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"html: folder {path.parent} does not exist")
    if meshcat is None:
        meshcat = StartLocalMeshcat()
    diagram, _ = MakeModelScene(object_name=object_name, meshcat=meshcat)
    diagram.ForcedPublish(diagram.CreateDefaultContext())
    meshcat.SetCameraPose(MODEL_SCENE_CAMERA_POSITION, MODEL_SCENE_CAMERA_TARGET)
    path.write_text(meshcat.StaticHtml())
    return path
