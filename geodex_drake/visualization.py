"""What a person sees in Meshcat: the plant's illustration geometry (arm, hand, object, table),
the contact forces of the GeoDEx loop as arrows at the fingertips and the taxel readings drawn
on the fingertips.

    meshcat = StartLocalMeshcat()   # listens on localhost only
    builder ... AddGeodexControl(...) -> systems
    visualizer = AddGeodexVisualization(builder, meshcat, plant, scene_graph, systems)
    meshcat.StartRecording(frames_per_second=50)   # optional; 1 / publish_period
    simulator.AdvanceTo(T)
    meshcat.StopRecording(); meshcat.PublishRecording()
    WriteStaticHtml(meshcat, "run.html", camera_position=..., camera_target=...)

The arrows and the taxels are drawn by geodex_drake.systems.force_visualizer.ForceVisualizer
(its module docstring says what is drawn where, and how it is recorded).
"""

from __future__ import annotations

import dataclasses as dc
import ipaddress
import sys
from pathlib import Path

import numpy as np
from pydrake.geometry import (Meshcat, MeshcatParams, MeshcatVisualizer, MeshcatVisualizerParams,
                              Role)

from geodex_drake.models.taxels import FINGERS
from geodex_drake.systems.force_visualizer import ForceVisualizer, ForceVisualizerParams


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
            tactile sensor's fingers; arrows of zero forces are hidden anyway). Taxels are
            drawn on every fingertip of the sensor.
        params: the rest of ForceVisualizerParams.
    """
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams(
        role=Role.kIllustration, publish_period=publish_period))
    params = dc.replace(ForceVisualizerParams() if params is None else params,
                        publish_period=publish_period)
    sensor = systems.tactile_sensor
    desired_port = systems.force_planner.get_desired_forces_output_port()
    num_extrinsic = desired_port.size() // 3 - len(FINGERS)
    visualizer = builder.AddNamedSystem("force_visualizer", ForceVisualizer(
        meshcat, plant, params=params, sensor_fingers=sensor.fingers(), grasp_fingers=fingers,
        num_extrinsic=num_extrinsic, layout=sensor.layout()))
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


def WriteStaticHtml(meshcat, filename, *, camera_position, camera_target) -> Path:
    """Points the camera from camera_position at camera_target (both in W [m]), writes
    meshcat.StaticHtml() (self-contained: the scene and any published recording) to filename
    and returns its path. Call meshcat.PublishRecording() first to include a recording."""
    path = Path(filename)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"html: folder {path.parent} does not exist")
    meshcat.SetCameraPose(np.asarray(camera_position, dtype=float),
                          np.asarray(camera_target, dtype=float))
    path.write_text(meshcat.StaticHtml())
    return path


_SEEK_SCRIPT = """
  // geodex-drake: show the recording paused at a fixed time (for a screenshot).
  (function() {
    const animator = viewer.animator;
    const load = animator.load.bind(animator);
    animator.load = function(animations, options) {
      options = Object.assign({}, options || {}, {play: false});
      load(animations, options);
      for (const action of this.actions) { action.play(); action.paused = true; }
      this.seek(Math.min(%(time)r, this.duration));
    };
  })();
"""


def FindChromium() -> str | None:
    """The path of a Chromium (or Chrome) executable: /usr/bin/chromium, else one on PATH."""
    import shutil
    if Path("/usr/bin/chromium").is_file():
        return "/usr/bin/chromium"
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def ScreenshotHtml(html_file, png_file, *, time: float | None = None, size=(1200, 800),
                   chromium: str | None = None, timeout: float = 120.0) -> Path:
    """Renders a Meshcat StaticHtml page with headless Chromium into png_file.

    time: show the page's recording paused at this time [s] (clamped to its end); None shows
        the page as it opens (a recording autoplays: software rendering then draws every
        frame, slowly). The page is copied with a small script for this; html_file is kept.
    Raises FileNotFoundError without Chromium and RuntimeError when it fails.
    """
    import subprocess
    import tempfile
    chromium = chromium or FindChromium()
    if chromium is None:
        raise FileNotFoundError("no Chromium found (/usr/bin/chromium or chromium on PATH)")
    html_file, png_file = Path(html_file), Path(png_file)
    png_file.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory() as scratch:
        page = html_file.resolve()
        if time is not None:
            text = html_file.read_text()
            # Right after the viewer is created, before the recorded commands play back.
            at = text.find("var viewer = new MeshCat.Viewer(")
            if at < 0:
                raise RuntimeError(f"{html_file} is not a Meshcat page (no MeshCat.Viewer)")
            end = text.index("\n", at) + 1
            text = text[:end] + _SEEK_SCRIPT % {"time": float(time)} + text[end:]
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
