"""ForceVisualizer: draws the GeoDEx contact forces as arrows at the fingertips and the
taxel readings on the fingertips, in Meshcat (geodex_drake.visualization adds it).

Arrows (path ``/geodex/forces/<finger>/<kind>``), one per finger of the grasp and kind:

    desired    green, thick and translucent  force_planner    desired_forces_W
    estimated  blue                          force_estimator  estimated_forces_W
    raw        magenta                       raw_forces       estimated_forces_W (readings
                                                              along the measured normals)
    true       black, thin                   tactile_sensor   true_contact_forces_W

Each is the force ON the object, drawn as an arrow whose tip touches the object at the
fingertip's centre of pressure (tactile_sensor contact_points_W) and which points along the
force, i.e. it comes out of the finger and pushes on the object; its length is
``force_scale`` [m/N] times the force, and it is hidden below ``min_force`` [N]. The arrows
are drawn over everything else (``arrows_on_top``), as the fingertip and the object would
hide most of them, in the order of the table, each thinner than the one before
(ArrowStyle.render_order): where forces coincide they show as concentric stripes, a green
rim round a blue band round a magenta band round a black core.

Taxels (path ``/geodex/taxels/<finger>/...``): every taxel of every fingertip is a grey dot
on the skin (a point cloud per fingertip); a reading > 0 (tactile_sensor taxel_forces) shows a
sphere coloured by the reading, from pale yellow (just above 0) to dark red
(``max_taxel_force`` [N] or more), in ``taxel_levels`` steps, and a little larger the higher.
The taxels that read are the ones pressed against the object, between the skin and the
object's surface, where no camera sees them: the coloured spheres are drawn over the scene
(``taxels_on_top``; under the arrows). The fingertips are posed from the plant's body poses.

Recording: every per-publish change goes through Meshcat.SetTransform / SetProperty with
``time_in_recording``, so it lands in Meshcat's animation when Meshcat is recording and
StaticHtml() replays it. Meshcat animations hold transforms and properties only (no SetObject),
and a recorded "color" does not play back (its track binds to the path's group, which has no
colour), so a taxel's colour is one of ``taxel_levels`` pre-made spheres made visible; an
arrow's length is the "scale" property of its shaft. To keep the page small
only changes are sent (and recorded); an interpolated track (pose, scale) that changes after a
pause first gets its old value again at the previous publish time, so playback does not blend
across the pause.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Cylinder, MeshcatCone, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud
from pydrake.systems.framework import LeafSystem

from geodex_drake.geometry.checks import integer, positive, real
from geodex_drake.models.taxels import TaxelLayout
from geodex_drake.systems.common import hand_and_grasp_fingers

FORCE_KINDS = ("desired", "estimated", "raw", "true")


@dc.dataclass(frozen=True)
class ArrowStyle:
    """rgba: colour and opacity; shaft_radius, head_radius, head_length [m]; render_order:
    with the arrows on top, the higher is drawn over the lower."""

    rgba: tuple
    shaft_radius: float
    head_radius: float
    head_length: float = 0.008
    render_order: int = 1


# From thick to thin, drawn in that order (see the module docstring).
ARROW_STYLES = {
    "desired": ArrowStyle((0.10, 0.75, 0.20, 0.5), 0.0040, 0.0070, render_order=2),
    "estimated": ArrowStyle((0.15, 0.35, 0.95, 1.0), 0.0025, 0.0052, render_order=3),
    "raw": ArrowStyle((0.85, 0.15, 0.85, 1.0), 0.0014, 0.0036, render_order=4),
    "true": ArrowStyle((0.05, 0.05, 0.05, 1.0), 0.0006, 0.0022, render_order=5),
}
TAXEL_RENDER_ORDER = 1  # the lit taxels on top of the scene, under the arrows

# Taxel colours for readings in (0, max_taxel_force]: pale yellow -> orange -> dark red.
_HEAT = np.array([[1.00, 0.95, 0.45], [1.00, 0.75, 0.10], [0.95, 0.45, 0.00],
                  [0.80, 0.12, 0.00], [0.50, 0.00, 0.00]])
TAXEL_IDLE_RGBA = (0.55, 0.55, 0.60, 1.0)  # a taxel that reads nothing


@dc.dataclass
class ForceVisualizerParams:
    """Parameters of ForceVisualizer.

    publish_period: how often it draws [s] (50 Hz or less keeps it cheap).
    force_scale: arrow length per newton [m/N].
    min_force: arrows of smaller forces are hidden [N].
    max_taxel_force: the reading with the darkest taxel colour [N].
    taxel_levels: number of taxel colours above zero.
    taxel_radius: mean radius of a lit taxel's sphere [m]; idle dots are 0.8 times as wide.
    arrows_on_top: draw the arrows over everything else (no depth test), so that the
        fingertip and the object do not hide them.
    taxels_on_top: draw the lit taxels over everything but the arrows, so that the object
        they press on does not hide them.
    prefix: the Meshcat path everything is drawn under.
    """

    publish_period: float = 0.02
    force_scale: float = 0.03
    min_force: float = 0.05
    max_taxel_force: float = 2.0
    taxel_levels: int = 5
    taxel_radius: float = 0.0022
    arrows_on_top: bool = True
    taxels_on_top: bool = True
    prefix: str = "/geodex"

    def check(self) -> None:
        """Raises ValueError naming a field whose value the visualizer cannot use."""
        for name in ("publish_period", "force_scale", "max_taxel_force", "taxel_radius"):
            positive(f"ForceVisualizerParams.{name}", getattr(self, name))
        real("ForceVisualizerParams.min_force", self.min_force, low=0.0)
        integer("ForceVisualizerParams.taxel_levels", self.taxel_levels, low=1, high=16)
        if not self.prefix.startswith("/") or self.prefix.rstrip("/") == "":
            raise ValueError(f"ForceVisualizerParams.prefix must be an absolute Meshcat path "
                             f"other than '/', got {self.prefix!r}")


def taxel_colors(levels: int) -> np.ndarray:
    """(levels, 3) RGB of the taxel colour levels, low to high reading."""
    x = np.linspace(0.0, 1.0, int(levels))
    stops = np.linspace(0.0, 1.0, len(_HEAT))
    return np.stack([np.interp(x, stops, _HEAT[:, c]) for c in range(3)], axis=1)


def taxel_color_levels(readings, *, max_force: float, levels: int) -> np.ndarray:
    """The colour level of each reading [N]: 0 for a reading <= 0 (idle), else 1..levels,
    level l covering ((l - 1) max_force / levels, l max_force / levels]."""
    r = np.asarray(readings, dtype=float)
    lit = np.ceil(r / max_force * levels)
    return np.where(r > 0.0, np.clip(lit, 1, levels), 0).astype(int)


def arrow_pose(p_WC, f_W) -> RigidTransform:
    """X_WA of an arrow frame A: origin at the tip p_WC, +z along f_W (nonzero)."""
    z = np.asarray(f_W, dtype=float) / np.linalg.norm(f_W)
    return RigidTransform(RotationMatrix.MakeFromOneVector(z, 2), np.asarray(p_WC, dtype=float))


class _Mirror:
    """What this visualizer last sent to Meshcat per (path, property), so that only changes
    are sent; see the module docstring (Recording). Meshcat-side state, like the scene version
    Drake's MeshcatVisualizer keeps: it is not part of the Context and is reset by the
    initialization event."""

    def __init__(self, meshcat):
        self._meshcat = meshcat
        self._values = {}       # (path, property) -> (value, time it was sent)
        self.last_time = None   # time of the previous publish [s]
        self.levels = None      # (n, N) the taxel colour levels shown

    def reset(self):
        self._values.clear()
        self.last_time = None
        self.levels = None

    def transform(self, path, X, time, *, tolerance=1e-5):
        value = np.concatenate([X.translation(), X.rotation().ToQuaternion().wxyz()])
        key = (path, "X")
        old = self._values.get(key)
        if old is not None and np.max(np.abs(old[0] - value)) <= tolerance:
            return
        if old is not None and self.last_time is not None and old[1] < self.last_time:
            self._meshcat.SetTransform(path, old[2], time_in_recording=self.last_time)
        self._meshcat.SetTransform(path, X, time_in_recording=time)
        self._values[key] = (value, time, X)

    def vector(self, path, prop, value, time, *, tolerance=1e-5):
        value = [float(v) for v in value]
        key = (path, prop)
        old = self._values.get(key)
        if old is not None and max(abs(a - b) for a, b in zip(old[0], value)) <= tolerance:
            return
        if old is not None and self.last_time is not None and old[1] < self.last_time:
            self._meshcat.SetProperty(path, prop, old[0], time_in_recording=self.last_time)
        self._meshcat.SetProperty(path, prop, value, time_in_recording=time)
        self._values[key] = (value, time)

    def visible(self, path, value, time):
        key = (path, "visible")
        old = self._values.get(key)
        if old is not None and old[0] == value:
            return
        # Boolean tracks are discrete; the old value is re-sent once so a path's first
        # change does not play back as if it had held since the recording's start.
        if old is not None and self.last_time is not None and old[1] < self.last_time:
            self._meshcat.SetProperty(path, "visible", old[0], time_in_recording=self.last_time)
        self._meshcat.SetProperty(path, "visible", bool(value), time_in_recording=time)
        self._values[key] = (bool(value), time)


class ForceVisualizer(LeafSystem):
    """Draws the GeoDEx contact forces and the taxel readings in Meshcat.

    .. pydrake_system::
        name: force_visualizer
        input_ports:
        - desired_forces_W
        - estimated_forces_W
        - raw_forces_W
        - true_contact_forces_W
        - contact_points_W
        - taxel_forces
        - body_poses

    The per-finger ports have one slot per finger of hand_fingers (the hand's sensed fingers
    in port order, n of them; default the layout's, layout.fingers), as the tactile sensor's
    and the GeoDEx systems'; arrows are drawn for `fingers` (the grasp's, default all of
    hand_fingers), taxels on every fingertip. layout: the taxels and the fingertip bodies
    (default TaxelLayout.load()), looked up in hand_model_instance when given.

    desired_forces_W, estimated_forces_W, raw_forces_W: (3 (n + num_extrinsic),) forces ON the
        object per finger, then per extrinsic contact (not drawn), in W [N]: the outputs of
        force_planner, force_estimator and raw_forces.
    true_contact_forces_W: (3 n,) the net force each fingertip applies on other bodies, in W
        [N]; contact_points_W: (3 n,) their centres of pressure in W [m]; taxel_forces:
        (N n,) the taxel readings [N], N = layout.num_taxels (all from tactile_sensor).
    body_poses: X_WB of every body (plant.get_body_poses_output_port()), which places the
        taxels with the fingertip bodies.

    Publishes every ``params.publish_period`` (and at initialization, when it (re)creates
    its Meshcat objects); it has no state and no outputs. The Meshcat calls it made last are
    kept outside the Context (see _Mirror), so one visualizer serves one simulation at a
    time.
    """

    def __init__(self, meshcat, plant, *, params: ForceVisualizerParams | None = None,
                 hand_fingers=None, fingers=None, num_extrinsic: int = 0,
                 layout: TaxelLayout | None = None, hand_model_instance=None):
        super().__init__()
        params = ForceVisualizerParams() if params is None else dc.replace(params)
        params.check()
        self._p = params
        self._meshcat = meshcat
        self._prefix = params.prefix.rstrip("/")
        self._layout = TaxelLayout.load() if layout is None else layout
        if not isinstance(self._layout, TaxelLayout):
            raise ValueError(f"layout must be a TaxelLayout, got {type(self._layout).__name__}")
        hand_fingers, fingers = hand_and_grasp_fingers(
            self._layout.fingers if hand_fingers is None else hand_fingers, fingers)
        self._hand_fingers = hand_fingers
        extra = () if hand_model_instance is None else (hand_model_instance,)
        self._body_indices = [
            int(plant.GetBodyByName(self._layout.frame_name(f), *extra).index())
            for f in hand_fingers]
        # (finger name, its row in the per-finger ports).
        self._arrows = [(f, hand_fingers.index(f)) for f in fingers]
        k = len(hand_fingers)
        size = 3 * (k + int(num_extrinsic))
        self._desired = self.DeclareVectorInputPort("desired_forces_W", size)
        self._estimated = self.DeclareVectorInputPort("estimated_forces_W", size)
        self._raw = self.DeclareVectorInputPort("raw_forces_W", size)
        self._true = self.DeclareVectorInputPort("true_contact_forces_W", 3 * k)
        self._points = self.DeclareVectorInputPort("contact_points_W", 3 * k)
        self._taxels = self.DeclareVectorInputPort("taxel_forces", self._layout.num_taxels * k)
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self._mirror = _Mirror(meshcat)
        self.DeclareInitializationPublishEvent(self._initialize)
        self.DeclarePeriodicPublishEvent(params.publish_period, 0.0, self._draw)
        self.set_name("force_visualizer")

    # Port getters.
    def get_desired_forces_input_port(self): return self._desired
    def get_estimated_forces_input_port(self): return self._estimated
    def get_raw_forces_input_port(self): return self._raw
    def get_true_contact_forces_input_port(self): return self._true
    def get_contact_points_input_port(self): return self._points
    def get_taxel_forces_input_port(self): return self._taxels
    def get_body_poses_input_port(self): return self._body_poses

    @property
    def params(self) -> ForceVisualizerParams:
        return dc.replace(self._p)

    def arrow_path(self, finger: str, kind: str) -> str:
        return f"{self._prefix}/forces/{finger}/{kind}"

    def taxel_path(self, finger: str, taxel: int, level: int) -> str:
        """The path of the taxel's sphere of colour ``level`` (1..taxel_levels)."""
        return f"{self._prefix}/taxels/{finger}/{taxel}/level{level}"

    # ---- drawing ---------------------------------------------------------------------------
    def _initialize(self, context):
        """(Re)creates every Meshcat object, hidden, then draws the first frame."""
        meshcat, p = self._meshcat, self._p
        self._mirror.reset()
        meshcat.Delete(self._prefix)
        time = context.get_time()
        for finger, _ in self._arrows:
            for kind in FORCE_KINDS:
                style, path = ARROW_STYLES[kind], self.arrow_path(finger, kind)
                rgba = Rgba(*style.rgba)
                # A: tip at Ao, +z along the force. The cone's apex is at its origin and it
                # opens along +z, so it is turned over; the shaft is a unit cylinder below the
                # head whose "scale" stretches it.
                meshcat.SetObject(f"{path}/head/cone", MeshcatCone(
                    style.head_length, style.head_radius, style.head_radius), rgba)
                meshcat.SetTransform(f"{path}/head/cone",
                                     RigidTransform(RotationMatrix.MakeXRotation(math.pi),
                                                    [0.0, 0.0, 0.0]))
                meshcat.SetTransform(f"{path}/shaft", RigidTransform([0, 0, -style.head_length]))
                meshcat.SetObject(f"{path}/shaft/cylinder",
                                  Cylinder(style.shaft_radius, 1.0), rgba)
                meshcat.SetTransform(f"{path}/shaft/cylinder", RigidTransform([0, 0, -0.5]))
                if p.arrows_on_top:
                    # All transparent, so that three.js draws them in one pass, sorted by
                    # renderOrder (it draws every opaque object before any transparent one).
                    for part in ("head/cone", "shaft/cylinder"):
                        meshcat.SetProperty(f"{path}/{part}/<object>", "material.depthTest",
                                            False)
                        meshcat.SetProperty(f"{path}/{part}/<object>", "material.transparent",
                                            True)
                        meshcat.SetProperty(f"{path}/{part}/<object>", "renderOrder",
                                            float(style.render_order))
                self._mirror.visible(path, False, time)
        colours = taxel_colors(p.taxel_levels)
        # Taxel centres just outside the skin. Idle taxels are one grey point cloud per
        # fingertip (cheap to load); a lit taxel is a sphere of its level's colour, larger
        # for higher levels.
        p_FT = self._layout.positions + 0.5 * p.taxel_radius * self._layout.normals
        idle = PointCloud(len(p_FT))
        idle.mutable_xyzs()[:] = p_FT.T
        spheres = [Sphere(p.taxel_radius * (0.75 + 0.5 * level / p.taxel_levels))
                   for level in range(1, p.taxel_levels + 1)]
        for finger in self._hand_fingers:
            meshcat.SetObject(f"{self._prefix}/taxels/{finger}/idle", idle,
                              point_size=0.8 * p.taxel_radius, rgba=Rgba(*TAXEL_IDLE_RGBA))
            for j, p_FTj in enumerate(p_FT):
                meshcat.SetTransform(f"{self._prefix}/taxels/{finger}/{j}",
                                     RigidTransform(p_FTj))
                for level in range(1, p.taxel_levels + 1):
                    path = self.taxel_path(finger, j, level)
                    meshcat.SetObject(path, spheres[level - 1], Rgba(*colours[level - 1], 1.0))
                    if p.taxels_on_top:
                        meshcat.SetProperty(f"{path}/<object>", "material.depthTest", False)
                        meshcat.SetProperty(f"{path}/<object>", "renderOrder",
                                            float(TAXEL_RENDER_ORDER))
                    self._mirror.visible(path, False, time)
        self._mirror.levels = np.zeros((len(self._hand_fingers), self._layout.num_taxels),
                                       dtype=int)
        self._draw(context)

    def _draw(self, context):
        p, mirror = self._p, self._mirror
        time = context.get_time()
        points = np.reshape(self._points.Eval(context), (-1, 3))
        forces = {
            "desired": np.reshape(self._desired.Eval(context), (-1, 3)),
            "estimated": np.reshape(self._estimated.Eval(context), (-1, 3)),
            "raw": np.reshape(self._raw.Eval(context), (-1, 3)),
        }
        true = np.reshape(self._true.Eval(context), (-1, 3))
        for finger, row in self._arrows:
            for kind in FORCE_KINDS:
                f = true[row] if kind == "true" else forces[kind][row]
                self._draw_arrow(self.arrow_path(finger, kind), ARROW_STYLES[kind],
                                 points[row], f, time)

        poses = self._body_poses.Eval(context)
        for finger, index in zip(self._hand_fingers, self._body_indices):
            mirror.transform(f"{self._prefix}/taxels/{finger}", poses[index], time,
                             tolerance=5e-5)
        levels = taxel_color_levels(np.reshape(self._taxels.Eval(context), mirror.levels.shape),
                             max_force=p.max_taxel_force, levels=p.taxel_levels)
        for i, j in zip(*np.nonzero(levels != mirror.levels)):
            finger = self._hand_fingers[i]
            old, new = mirror.levels[i, j], levels[i, j]
            if old:
                mirror.visible(self.taxel_path(finger, j, old), False, time)
            if new:
                mirror.visible(self.taxel_path(finger, j, new), True, time)
        mirror.levels = levels
        mirror.last_time = time

    def _draw_arrow(self, path, style, p_WC, f_W, time):
        magnitude = float(np.linalg.norm(f_W))
        show = magnitude > max(self._p.min_force, 1e-9)
        if show:
            length = self._p.force_scale * magnitude
            head = min(1.0, length / style.head_length)
            shaft = max(length - style.head_length, 1e-4)
            self._mirror.transform(path, arrow_pose(p_WC, f_W), time, tolerance=1e-3)
            self._mirror.vector(f"{path}/shaft", "scale", [1.0, 1.0, shaft], time,
                                tolerance=5e-4)
            self._mirror.vector(f"{path}/head", "scale", [head, head, head], time,
                                tolerance=1e-2)
        self._mirror.visible(path, show, time)
