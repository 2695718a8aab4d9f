"""The 42-taxel layout of the tactile fingertip (paper IV-A), as data in the fingertip frame.

Fingertip frame F (bodies ``thumb_tip``, ``index_tip``, ``middle_tip``, ``ring_tip`` of the
allegro_hand model): origin at the centre of the tip's hemispherical cap (where the standard
Allegro tip sphere is centred), +z along the finger toward the tip, +x toward the palmar side
(the side the finger curls to), +y = z x x. The same layout holds in every finger's F.

Sensing surface S: a capsule of radius ``radius`` whose cap is centred at Fo, i.e. the
hemisphere |p_F| = r, z >= 0 ("tip") and the cylinder x^2 + y^2 = r^2, -L <= z <= 0 (the
pad, "body", facing +x, and the "side"s), L = ``body_length``. It is the surface of the
fingertip's collision capsule in allegro_hand_right.sdf.

Taxel patches: the Voronoi cells of the taxels on S, with Euclidean distance in F. Every point of
S belongs to exactly one taxel, the nearest one (``nearest_taxel``); ``patch_areas`` are the
cells' areas and sum to the area of S. To read a taxel's normal force from a hydroelastic contact
surface, sum pressure x area x (n_F . normal) over the surface's faces whose centroids (in F) are
nearest to that taxel.

The file models/allegro/tactile_fingertip_taxels.yaml is written by ``generate_taxel_layout``;
regenerate it with ``python -m geodex_drake.models.write_taxels``.
"""

import dataclasses as dc
import math
from pathlib import Path

import numpy as np
import yaml

from geodex_drake._paths import models_dir

FINGERS = ("thumb", "index", "middle", "ring")
FINGERTIP_FRAMES = {finger: f"{finger}_tip" for finger in FINGERS}


def check_fingers(fingers, *, name: str = "fingers", known=FINGERS) -> tuple[str, ...]:
    """``fingers``, one or more distinct names from ``known`` (the hand's fingers, default
    the Allegro's FINGERS), as a tuple in ``known``'s order; else a ValueError naming the
    argument (``name``) and its value."""
    known = tuple(known)
    try:
        given = () if isinstance(fingers, str) else tuple(fingers)
    except TypeError:  # not iterable
        given = ()
    if (not given or any(not isinstance(f, str) or f not in known for f in given)
            or len(set(given)) != len(given)):
        raise ValueError(f"{name} must be distinct names from {known}, got {fingers!r}")
    return tuple(f for f in known if f in given)


TAXEL_FILE = "allegro/tactile_fingertip_taxels.yaml"

TIP_RADIUS = 0.012  # [m] the standard Allegro V4 tip-sphere radius
BODY_LENGTH = 0.016  # [m] straight part of the fingertip capsule

# Layout: the tip (cap) has an apex taxel and two rings (polar angle from +z, taxel count);
# the body has three rings of seven taxels at azimuths -135..135 deg (none on the dorsal side).
_CAP_RINGS = ((30.0, 8), (60.0, 12))
_BODY_RING_FRACTIONS = (1 / 6, 1 / 2, 5 / 6)
_BODY_AZIMUTHS_DEG = (-135.0, -90.0, -45.0, 0.0, 45.0, 90.0, 135.0)

_TOLERANCE = 1e-6  # [m] and [-]: on-surface and unit-normal checks on load


@dc.dataclass(frozen=True, eq=False)
class TaxelLayout:
    """Taxel positions and outward normals in the fingertip frame F.

    positions: p_FT, (N, 3) [m].  normals: n_F, (N, 3), unit, pointing out of the skin.
    patch_areas: (N,) [m^2], the taxels' Voronoi cells on the sensing surface.
    regions: "tip", "body" or "side" for each taxel.
    radius, body_length: the sensing capsule [m] (see the module docstring).
    fingertip_frames: finger -> body/frame name of the hand's sensed fingertips, in port
        order (the packaged layout: thumb, index, middle, ring); every fingertip carries
        the same skin.
    source: the file it was loaded from, if any.
    """

    positions: np.ndarray
    normals: np.ndarray
    patch_areas: np.ndarray
    regions: tuple
    radius: float = TIP_RADIUS
    body_length: float = BODY_LENGTH
    fingertip_frames: dict = dc.field(default_factory=lambda: dict(FINGERTIP_FRAMES))
    source: str | None = None

    @classmethod
    def load(cls, path=None) -> "TaxelLayout":
        """Reads and validates the layout file (default: the packaged one)."""
        path = Path(path) if path is not None else models_dir() / TAXEL_FILE
        if not path.is_file():
            raise FileNotFoundError(f"taxel layout file not found: {path}")
        try:
            data = yaml.safe_load(path.read_text())
            taxels = data["taxels"]
            layout = cls(
                positions=np.array([t["position"] for t in taxels], dtype=float),
                normals=np.array([t["normal"] for t in taxels], dtype=float),
                patch_areas=np.array([t["patch_area"] for t in taxels], dtype=float),
                regions=tuple(str(t["region"]) for t in taxels),
                radius=float(data["surface"]["radius"]),
                body_length=float(data["surface"]["body_length"]),
                fingertip_frames={str(k): str(v) for k, v in data["fingertip_frames"].items()},
                source=str(path))
            if int(data.get("num_taxels", len(taxels))) != len(taxels):
                raise ValueError(f"num_taxels is {data['num_taxels']} but {len(taxels)} are listed")
        except (yaml.YAMLError, KeyError, TypeError, ValueError) as e:
            raise ValueError(f"malformed taxel layout file {path}: {e!r}") from e
        layout.check()
        return layout

    @property
    def num_taxels(self) -> int:
        return len(self.positions)

    @property
    def fingers(self) -> tuple[str, ...]:
        """The hand's sensed fingers, in port order (fingertip_frames' keys)."""
        return tuple(self.fingertip_frames)

    def with_fingertips(self, fingertip_frames) -> "TaxelLayout":
        """This skin on another hand's fingertips: finger -> body/frame name, in port
        order (e.g. the Allegro's without the ring finger, or a five-fingered hand's)."""
        layout = dc.replace(self, fingertip_frames=dict(fingertip_frames))
        layout.check()
        return layout

    def frame_name(self, finger: str) -> str:
        """The fingertip body (and frame) name of ``finger``, e.g. "index" -> "index_tip"."""
        try:
            return self.fingertip_frames[finger]
        except (KeyError, TypeError):
            raise ValueError(f"unknown finger {finger!r}; known: "
                             f"{', '.join(self.fingers)}") from None

    def nearest_taxel(self, p_FQ) -> np.ndarray:
        """Index of the taxel whose patch holds each point Q, p_FQ (..., 3) [m] in F."""
        p = np.asarray(p_FQ, dtype=float)
        d2 = ((p[..., None, :] - self.positions) ** 2).sum(axis=-1)
        return d2.argmin(axis=-1)

    def check(self) -> None:
        """Raises ValueError, naming the source, unless shapes, unit normals, positions on
        the sensing surface, normals along its outward normal and patch areas are sane."""
        where = self.source or "taxel layout"
        n = len(self.positions)
        if self.positions.ndim != 2 or self.positions.shape[1:] != (3,) or n == 0:
            raise ValueError(f"{where}: positions must be (N, 3), got {self.positions.shape}")
        if self.normals.shape != (n, 3):
            raise ValueError(f"{where}: normals must be ({n}, 3), got {self.normals.shape}")
        if self.patch_areas.shape != (n,) or not np.all(self.patch_areas > 0):
            raise ValueError(f"{where}: patch_areas must be {n} positive numbers")
        if len(self.regions) != n or not set(self.regions) <= {"tip", "body", "side"}:
            raise ValueError(f"{where}: regions must be {n} of 'tip', 'body', 'side'")
        frames = self.fingertip_frames
        if (not isinstance(frames, dict) or not frames
                or not all(isinstance(k, str) and k and isinstance(v, str) and v
                           for k, v in frames.items())
                or len(set(frames.values())) != len(frames)):
            raise ValueError(f"{where}: fingertip_frames must map one or more finger names to "
                             f"distinct body names, got {frames!r}")
        bad = np.flatnonzero(np.abs(np.linalg.norm(self.normals, axis=1) - 1) > _TOLERANCE)
        if bad.size:
            raise ValueError(f"{where}: normals of taxels {bad.tolist()} are not unit vectors")
        distance, outward = capsule_distance_and_normal(
            self.positions, self.radius, self.body_length)
        bad = np.flatnonzero(np.abs(distance) > _TOLERANCE)
        if bad.size:
            raise ValueError(f"{where}: taxels {bad.tolist()} are off the sensing surface "
                             f"(distances {distance[bad].tolist()} m)")
        bad = np.flatnonzero(np.linalg.norm(self.normals - outward, axis=1) > _TOLERANCE)
        if bad.size:
            raise ValueError(f"{where}: normals of taxels {bad.tolist()} are not the outward "
                             "surface normal")


def capsule_distance_and_normal(p_FQ, radius: float, body_length: float):
    """Signed distance [m] from the capsule (segment z in [-L, 0] on the z axis of F, radius r)
    and its outward unit normal at the closest surface point, for points p_FQ (N, 3)."""
    p = np.atleast_2d(np.asarray(p_FQ, dtype=float))
    closest = np.zeros_like(p)
    closest[:, 2] = np.clip(p[:, 2], -body_length, 0.0)
    offset = p - closest
    length = np.linalg.norm(offset, axis=1)
    normal = offset / np.where(length > 0, length, 1.0)[:, None]
    return length - radius, normal


def generate_taxel_layout() -> TaxelLayout:
    """The 42-taxel layout: 21 on the tip (apex, 8 at 30 deg, 12 at 60 deg from the axis), and
    21 on the body and sides (3 rings x 7 azimuths, -135..135 deg from the palmar +x)."""
    r, length = TIP_RADIUS, BODY_LENGTH
    normals, positions, regions = [[0.0, 0.0, 1.0]], [[0.0, 0.0, r]], ["tip"]
    for polar_deg, count in _CAP_RINGS:
        polar = math.radians(polar_deg)
        for k in range(count):
            azimuth = 2 * math.pi * k / count
            n = [math.sin(polar) * math.cos(azimuth), math.sin(polar) * math.sin(azimuth),
                 math.cos(polar)]
            normals.append(n)
            positions.append([r * c for c in n])
            regions.append("tip")
    for fraction in _BODY_RING_FRACTIONS:
        for azimuth_deg in _BODY_AZIMUTHS_DEG:
            azimuth = math.radians(azimuth_deg)
            n = [math.cos(azimuth), math.sin(azimuth), 0.0]
            normals.append(n)
            positions.append([r * n[0], r * n[1], -fraction * length])
            regions.append("body" if abs(azimuth_deg) < 90 else "side")
    positions = _clean(np.array(positions))
    normals = _clean(np.array(normals))
    layout = TaxelLayout(positions=positions, normals=normals,
                         patch_areas=np.ones(len(positions)), regions=tuple(regions))
    areas = _voronoi_patch_areas(layout)
    return dc.replace(layout, patch_areas=areas)


def _clean(values: np.ndarray) -> np.ndarray:
    values = np.round(values, 12) + 0.0  # drops -0.0 and last-bit noise from cos/sin
    return values


def _voronoi_patch_areas(layout: TaxelLayout, cells_per_degree: int = 1,
                         body_cells: int = 96) -> np.ndarray:
    """Areas [m^2] of the taxels' Voronoi cells on the sensing surface, by assigning exact-area
    grid cells (1 deg on the cap, L/96 x 1 deg on the body: the body rings' boundaries at
    L/3 and 2L/3 fall on cell edges) to the taxel nearest their
    centre (shared on ties). The areas sum exactly to 2 pi r^2 + 2 pi r L."""
    r, length = layout.radius, layout.body_length
    n_azimuth = 360 * cells_per_degree
    azimuth = (np.arange(n_azimuth) + 0.5) * 2 * np.pi / n_azimuth
    polar_edges = np.linspace(0.0, np.pi / 2, 90 * cells_per_degree + 1)
    polar = 0.5 * (polar_edges[:-1] + polar_edges[1:])
    cap_area = r**2 * (np.cos(polar_edges[:-1]) - np.cos(polar_edges[1:])) * 2 * np.pi / n_azimuth
    P, A = np.meshgrid(polar, azimuth, indexing="ij")
    cap_points = r * np.stack(
        [np.sin(P) * np.cos(A), np.sin(P) * np.sin(A), np.cos(P)], axis=-1).reshape(-1, 3)
    cap_weights = np.repeat(cap_area, n_azimuth)
    n_z = body_cells
    z = -(np.arange(n_z) + 0.5) * length / n_z
    Z, A = np.meshgrid(z, azimuth, indexing="ij")
    body_points = np.stack([r * np.cos(A), r * np.sin(A), Z], axis=-1).reshape(-1, 3)
    body_weights = np.full(len(body_points), r * (length / n_z) * (2 * np.pi / n_azimuth))
    points = np.concatenate([cap_points, body_points])
    weights = np.concatenate([cap_weights, body_weights])
    # A cell centre equidistant from several taxels (it happens on the symmetric boundaries)
    # is shared equally between them.
    d2 = ((points[:, None, :] - layout.positions) ** 2).sum(axis=-1)
    nearest = d2 <= d2.min(axis=1, keepdims=True) + 1e-15
    share = nearest * (weights / nearest.sum(axis=1))[:, None]
    return share.sum(axis=0)


def taxel_layout_yaml(layout: TaxelLayout) -> str:
    """The layout as the text of the YAML data file."""
    lines = [
        "# Tactile fingertip taxel layout (geodex-drake). GENERATED by",
        "# geodex_drake.models.taxels.generate_taxel_layout(); regenerate, do not edit:",
        "#   python -m geodex_drake.models.write_taxels",
        "# Frame F: origin at the centre of the fingertip cap, +z along the finger toward the tip,",
        "# +x palmar. Units: m and m^2. Normals are unit and point out of the skin. patch_area is",
        "# the taxel's Voronoi cell on the sensing surface (nearest taxel, Euclidean distance",
        "# in F).",
        f"num_taxels: {layout.num_taxels}",
        "fingertip_frames: {" + ", ".join(
            f"{k}: {v}" for k, v in layout.fingertip_frames.items()) + "}",
        "surface:",
        "  # hemisphere |p| = radius, z >= 0; cylinder of radius, -body_length <= z <= 0",
        "  shape: capsule",
        f"  radius: {layout.radius!r}",
        f"  body_length: {layout.body_length!r}",
        "taxels:",
    ]
    for region, p, n, a in zip(layout.regions, layout.positions, layout.normals,
                               layout.patch_areas):
        lines.append(f"- {{region: {region}, position: [{_f(p[0])}, {_f(p[1])}, {_f(p[2])}], "
                     f"normal: [{_f(n[0])}, {_f(n[1])}, {_f(n[2])}], patch_area: {a:.6e}}}")
    return "\n".join(lines) + "\n"


def _f(value: float) -> str:
    return f"{value:.12f}"
