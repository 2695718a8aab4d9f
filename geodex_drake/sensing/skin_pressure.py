"""The skin's pressure field over a point contact (plain numpy): what the taxels read when
the plant models a fingertip's contact as a point.

A point contact gives one force and one point; the taxels need the pressure patch. The
hydroelastic skin of the fine model has the pressure p = E d / r at depth d inside the
skin (E its hydroelastic modulus, r its radius: Drake's linear field of a compliant
capsule). To second order in d / r, the same pressure acts where the undeformed skin
overlaps the object, p = (E / r) d_j at a skin point j lying d_j inside it (an elastic
foundation). So, with the skin sampled by small patches j (point, outward normal, area
A_j, taxel; ``SkinSamples``) and the object's signed distance giving d_j:

    F(s) = (E / r) * sum_j A_j max(0, d_j + s) = F_n,

where s shifts the object along the contact normal: the point contact's own penetration
is set by its stiffness, not by the skin's, so s is solved (exactly: F is piecewise linear
and increasing in s) for the overlap that carries the plant's normal force F_n. Taxel i
then reads f_i = (E / r) sum_{j in i} A_j max(0, d_j + s), and sum_i f_i = F_n.

Frames: the samples are in the fingertip frame F (geodex_drake/models/taxels.py); a shape's
signed distance is in its own frame G (Drake's canonical frames: a box centred at Go, a
cylinder and a capsule along z, a half space z <= 0; a convex polytope, e.g. a mesh's convex
hull, by its face planes in G). Lengths [m], forces [N], pressure [Pa].
"""

import dataclasses as dc

import numpy as np

from geodex_drake.models.taxels import TaxelLayout
from geodex_drake.sensing.taxel_forces import TaxelLoad, nearest_taxels

SHAPES = ("box", "sphere", "cylinder", "capsule", "half_space", "convex")


@dc.dataclass(frozen=True)
class SkinSamples:
    """The sensing surface cut in small patches: points_F (M, 3) [m], outward normals_F
    (M, 3), areas (M,) [m^2] (summing to the surface's area), taxel (M,) the taxel whose
    Voronoi patch holds each point. The points are grouped in blocks of neighbours, so
    that a press tests only the blocks near the object: block (M,) each point's block,
    block_centres (B, 3) [m], block_reach (B,) [m] how far a block's points lie from its
    centre at most, block_starts (B + 1,) where each block's points start: they are
    stored block by block, block b's at block_starts[b]:block_starts[b + 1]."""

    points_F: np.ndarray
    normals_F: np.ndarray
    areas: np.ndarray
    taxel: np.ndarray
    block: np.ndarray
    block_centres: np.ndarray
    block_reach: np.ndarray
    block_starts: np.ndarray

    BLOCK = 6  # points per block side
    @classmethod
    def of(cls, layout: TaxelLayout, spacing: float = 5e-4) -> "SkinSamples":
        """Exact-area cells of about `spacing` [m] on the whole skin capsule of `layout`:
        rings of equal polar angle on the tip's cap and on the cap at the far end of the
        body (z <= -L: skin without taxels, whose load goes to the nearest taxel, as the
        hydroelastic model's faces there do), rings of equal z on the body."""
        if not 0 < spacing <= layout.radius:
            raise ValueError(f"spacing must be in (0, {layout.radius}] m, got {spacing!r}")
        r, length = layout.radius, layout.body_length
        n_azimuth = max(8, int(np.ceil(2 * np.pi * r / spacing)))
        azimuth = (np.arange(n_azimuth) + 0.5) * 2 * np.pi / n_azimuth
        n_polar = max(2, int(np.ceil(0.5 * np.pi * r / spacing)))
        polar_edges = np.linspace(0.0, np.pi / 2, n_polar + 1)
        polar = 0.5 * (polar_edges[:-1] + polar_edges[1:])
        ring_area = r**2 * (np.cos(polar_edges[:-1]) - np.cos(polar_edges[1:])) * 2 * np.pi
        P, A = np.meshgrid(polar, azimuth, indexing="ij")
        cap_n = np.stack([np.sin(P) * np.cos(A), np.sin(P) * np.sin(A), np.cos(P)],
                         axis=-1).reshape(-1, 3)
        cap_areas = np.repeat(ring_area / n_azimuth, n_azimuth)
        n_z = max(1, int(np.ceil(length / spacing)))
        z = -(np.arange(n_z) + 0.5) * length / n_z
        Z, A = np.meshgrid(z, azimuth, indexing="ij")
        body_n = np.stack([np.cos(A), np.sin(A), np.zeros_like(A)], axis=-1).reshape(-1, 3)
        body_points = body_n * r
        body_points[:, 2] = Z.reshape(-1)
        body_areas = np.full(len(body_n), r * (length / n_z) * (2 * np.pi / n_azimuth))
        base_n = cap_n * [1.0, 1.0, -1.0]
        points = np.concatenate([cap_n * r, body_points, base_n * r - [0.0, 0.0, length]])
        normals = np.concatenate([cap_n, body_n, base_n])
        areas = np.concatenate([cap_areas, body_areas, cap_areas])
        blocks = [_grid_blocks(rows, n_azimuth, cls.BLOCK) for rows in (n_polar, n_z, n_polar)]
        block = np.concatenate([b + sum(int(c.max()) + 1 for c in blocks[:k])
                                for k, b in enumerate(blocks)])
        order = np.argsort(block, kind="stable")  # block by block
        points, normals, areas, block = points[order], normals[order], areas[order], block[order]
        weight = np.bincount(block, areas)
        centres = np.stack([np.bincount(block, areas * points[:, k]) for k in range(3)],
                           axis=1) / weight[:, None]
        reach = np.zeros(len(weight))
        np.maximum.at(reach, block, np.sqrt(((points - centres[block]) ** 2).sum(axis=1)))
        return cls(points_F=points, normals_F=normals, areas=areas,
                   taxel=nearest_taxels(layout, points), block=block, block_centres=centres,
                   block_reach=reach,
                   block_starts=np.searchsorted(block, np.arange(len(weight) + 1)))


def _grid_blocks(rows: int, columns: int, size: int) -> np.ndarray:
    """Block ids of a rows x columns grid (row-major) cut in size x size blocks."""
    i, k = np.meshgrid(np.arange(rows), np.arange(columns), indexing="ij")
    return ((i // size) * -(-columns // size) + k // size).reshape(-1)


def signed_distance(shape: str, size, p_GQ, *, with_normals: bool = True):
    """Signed distance [m] (negative inside) of points p_GQ (M, 3) in G from a shape, and
    the shape's outward unit normal at the nearest surface point (M, 3) (None unless
    with_normals).

    shape / size: "box" (the full sizes along x, y, z), "sphere" (radius,),
    "cylinder" (radius, length; along z), "capsule" (radius, length of its axis segment;
    along z), "half_space" (no size: the half space z <= 0), "convex" ((normals (P, 3),
    offsets (P,)): the polytope n_k . p <= offset_k of its P face planes, unit outward
    normals; `convex_planes`). For "convex" the distance is the largest over the planes,
    exact inside and off a face, and less than the true distance off an edge or a corner
    (where the normal is the farthest plane's): a lower bound that still changes no faster
    than the distance, which is all skin_on_shape_load needs of points outside."""
    p = np.atleast_2d(np.asarray(p_GQ, dtype=float))
    if shape == "box":
        return _box(p, 0.5 * np.asarray(size, dtype=float), with_normals)
    if shape == "sphere":
        return _radial(p, size[0])
    if shape == "capsule":
        closest = np.zeros_like(p)
        closest[:, 2] = np.clip(p[:, 2], -size[1] / 2, size[1] / 2)
        return _radial(p - closest, size[0])
    if shape == "half_space":
        return p[:, 2].copy(), np.tile([0.0, 0.0, 1.0], (len(p), 1))
    if shape == "cylinder":
        return _cylinder(p, float(size[0]), 0.5 * float(size[1]))
    if shape == "convex":
        normals, offsets = size
        heights = p @ np.asarray(normals).T - np.asarray(offsets)
        farthest = heights.argmax(axis=1)
        distance = heights[np.arange(len(p)), farthest]
        return distance, (np.asarray(normals)[farthest] if with_normals else None)
    raise ValueError(f"shape must be one of {SHAPES}, got {shape!r}")


def convex_planes(normals, points) -> tuple[np.ndarray, np.ndarray]:
    """The "convex" size of a convex polytope from its faces: normals (P, 3) outward (made
    unit), and a point of each face (P, 3) [m]; returns (normals (P, 3), offsets (P,) [m]).
    Raises ValueError unless there are at least 4 faces with nonzero, finite normals."""
    normals = np.asarray(normals, dtype=float).reshape(-1, 3)
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    lengths = np.linalg.norm(normals, axis=1)
    if (len(normals) < 4 or points.shape != normals.shape or not np.all(np.isfinite(points))
            or not np.all(np.isfinite(lengths) & (lengths > 0))):
        raise ValueError(f"a convex polytope needs 4 or more faces with a nonzero outward "
                         f"normal and a point each, got normals of shape {normals.shape} and "
                         f"points of shape {points.shape}")
    normals = normals / lengths[:, None]
    return normals, np.einsum("ij,ij->i", normals, points)


def _radial(offset, radius):
    length = np.sqrt(_row_sum_of_squares(offset))
    safe = np.where(length > 0, length, 1.0)
    normal = np.where((length > 0)[:, None], offset / safe[:, None], [0.0, 0.0, 1.0])
    return length - radius, normal


def _box(p, half, with_normals=True):
    q = np.abs(p) - half
    outside = np.maximum(q, 0.0)
    out_length = np.sqrt(_row_sum_of_squares(outside))
    largest = _row_max(q)
    distance = out_length + np.minimum(largest, 0.0)
    if not with_normals:  # the hot path: most points only need the distance
        return distance, None
    sign = np.where(p < 0, -1.0, 1.0)
    # outside: along the offset from the box; inside: the nearest face's normal
    face = q == largest[:, None]
    face &= np.cumsum(face, axis=1) == 1  # one face where two are equally near
    normal = sign * np.where((out_length > 0)[:, None],
                             outside / np.where(out_length > 0, out_length, 1.0)[:, None], face)
    return distance, normal


def _row_sum_of_squares(v):
    """sum_k v[:, k]^2 of an (M, 3) array, as (v.^2).sum(axis=1) sums them (in order),
    by columns: numpy reduces a short last axis slowly."""
    return v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2]


def _row_max(v):
    """v.max(axis=1) of an (M, 3) array, by columns (as _row_sum_of_squares)."""
    return np.maximum(np.maximum(v[:, 0], v[:, 1]), v[:, 2])


def _cylinder(p, radius, half_length):
    rho = np.sqrt(p[:, 0] ** 2 + p[:, 1] ** 2)
    radial = np.where((rho > 0)[:, None], p[:, :2] / np.where(rho > 0, rho, 1.0)[:, None],
                      [1.0, 0.0])
    q = np.stack([rho - radius, np.abs(p[:, 2]) - half_length], axis=1)
    outside = np.maximum(q, 0.0)
    out_length = np.sqrt((outside**2).sum(axis=1))
    inside = np.minimum(q.max(axis=1), 0.0)
    z_sign = np.where(p[:, 2] < 0, -1.0, 1.0)
    # the normal in the (radial, axial) plane, then in 3-D
    w = np.where((out_length > 0)[:, None], outside / np.where(out_length > 0, out_length,
                                                                1.0)[:, None],
                 np.where((q[:, 0] >= q[:, 1])[:, None], [1.0, 0.0], [0.0, 1.0]))
    normal = np.concatenate([radial * w[:, :1], (z_sign * w[:, 1])[:, None]], axis=1)
    return out_length + inside, normal


@dc.dataclass(frozen=True)
class SkinPress:
    """One fingertip's skin pressed onto one shape (`skin_on_shape_load`'s arguments):
    shape, size (`signed_distance`), the fingertip's pose in G, R_GF (3, 3) and p_GF (3,)
    [m], normal_force [N], stiffness E / r [Pa/m]."""

    shape: str
    size: object
    R_GF: np.ndarray
    p_GF: np.ndarray
    normal_force: float
    stiffness: float


def skin_on_shape_load(layout: TaxelLayout, samples: SkinSamples, shape: str, size,
                       R_GF, p_GF, normal_force: float, stiffness: float, *,
                       max_shift: float = 0.001) -> TaxelLoad:
    """The taxel loads of the skin pressed with `normal_force` [N] onto a shape (see the
    module docstring): the shape (`signed_distance`) is in G, the fingertip's pose in G is
    R_GF (3, 3), p_GF (3,) [m]. stiffness: E / r [Pa/m]. No force: no load.

    Only the blocks of points that can touch are pressed: a signed distance changes no
    faster than the distance, so a block whose centre is D from the shape has no point
    nearer than D - block_reach; those with D - block_reach < max_shift [m] are taken, and
    if the solved shift is larger than that, the whole skin is. (One press of
    `skin_on_shapes_load`.)"""
    return skin_on_shapes_load(layout, samples, [SkinPress(
        shape, size, R_GF, p_GF, normal_force, stiffness)], max_shift=max_shift)[0]


def skin_on_shapes_load(layout: TaxelLayout, samples: SkinSamples, presses, *,
                        max_shift: float = 0.001) -> list[TaxelLoad]:
    """`skin_on_shape_load` of each SkinPress in `presses` (one TaxelLoad each, in order),
    in one pass over the presses of one shape: the same numbers, to rounding (the sums
    are taken over all the presses' points at once, so they may round differently),
    with a few numpy calls per shape instead of per press."""
    presses = list(presses)
    loads = [TaxelLoad.zeros(layout.num_taxels) for _ in presses]
    groups = {}  # the presses on one shape (equal sizes): one signed distance call
    for index, press in enumerate(presses):
        if float(press.normal_force) > 0:
            size_key = tuple(np.asarray(part, dtype=float).tobytes() for part in press.size)
            groups.setdefault((press.shape, size_key), []).append(index)
    for indices in groups.values():
        retry = _press_shape(layout, samples, [presses[i] for i in indices],
                             [loads[i] for i in indices], max_shift, whole=False)
        if retry:  # shifts beyond max_shift: the whole skin
            _press_shape(layout, samples, [presses[indices[j]] for j in retry],
                         [loads[indices[j]] for j in retry], max_shift, whole=True)
    return loads


def _press_shape(layout, samples, presses, loads, max_shift, *, whole) -> list[int]:
    """Adds each press's load (all on one shape) to `loads`; with `whole`, over the whole
    skin, otherwise over the blocks near the shape, returning the presses (indices into
    `presses`) whose shift exceeds max_shift or has no touching point there: those need
    the whole skin."""
    shape, size = presses[0].shape, presses[0].size
    K, num_points = len(presses), len(samples.areas)
    R = np.array([np.asarray(press.R_GF, dtype=float) for press in presses])   # (K, 3, 3)
    p = np.array([np.asarray(press.p_GF, dtype=float) for press in presses])   # (K, 3)
    if whole:
        press, chosen = np.repeat(np.arange(K), num_points), np.tile(np.arange(num_points), K)
    else:
        centres_G = samples.block_centres @ R.transpose(0, 2, 1) + p[:, None, :]
        centre_distance, _ = signed_distance(shape, size, centres_G.reshape(-1, 3),
                                             with_normals=False)
        near = (centre_distance.reshape(K, -1) - samples.block_reach) < max_shift
        near_press, near_block = np.nonzero(near)             # press by press
        first = samples.block_starts[near_block]
        counts = samples.block_starts[near_block + 1] - first
        press = np.repeat(near_press, counts)
        # each near block's points, first[b], first[b] + 1, ...: a running count, shifted
        chosen = np.arange(len(press)) + np.repeat(first - (np.cumsum(counts) - counts), counts)
    ends = np.cumsum(np.bincount(press, minlength=K))
    points_G = np.concatenate([samples.points_F[c] @ R[k].T + p[k] for k, c in
                               enumerate(np.split(chosen, ends[:-1]))])
    distance, _ = signed_distance(shape, size, points_G, with_normals=False)
    if not whole:  # a point farther than max_shift cannot touch if the shift is less
        close = distance < max_shift
        press, chosen, points_G, distance = press[close], chosen[close], points_G[close], \
            distance[close]
    areas = samples.areas[chosen]
    volumes = np.array([float(q.normal_force) / float(q.stiffness) for q in presses])
    shifts = contact_shifts(-distance, areas, volumes, press)
    if whole:
        retry = []
    else:
        retry = np.flatnonzero(~(shifts < max_shift)).tolist()  # NaN (none) included
        shifts[retry] = np.nan
    done = np.isfinite(shifts)
    touching = done[press] & (-distance + np.where(done, shifts, 0.0)[press] > 0)
    press, chosen = press[touching], chosen[touching]
    _, outward_G = signed_distance(shape, size, points_G[touching])
    normals_F = np.empty_like(outward_G)
    for k in np.flatnonzero(done):
        rows = press == k
        normals_F[rows] = -outward_G[rows] @ R[k]
    stiffness = np.array([float(q.stiffness) for q in presses])
    pressures = stiffness[press] * (-distance[touching] + shifts[press])
    normal_forces = np.array([float(q.normal_force) for q in presses])
    for k, load in zip(np.flatnonzero(done), _taxel_loads(
            layout, areas[touching], samples.taxel[chosen], pressures, normals_F,
            normal_forces, press, K)[done]):
        loads[k] += load
    return retry


def taxel_load(layout: TaxelLayout, areas, taxel, pressures, normals_F,
               normal_force: float) -> TaxelLoad:
    """The TaxelLoad of touching skin samples: areas (M,) [m^2], taxel (M,), pressures
    (M,) [Pa] > 0, normals_F (M, 3) the load's direction out of the skin (the object's
    inward normal); the forces are scaled to sum to `normal_force` [N] exactly (they do
    to round-off when the pressures come from `contact_shift`)."""
    return _taxel_loads(layout, areas, taxel, pressures, normals_F, [normal_force],
                        np.zeros(len(np.atleast_1d(areas)), dtype=int), 1)[0]


def _taxel_loads(layout, areas, taxel, pressures, normals_F, normal_forces, press, K):
    """`taxel_load` of K presses at once, each sample in press[j]: an array of K
    TaxelLoads (objects)."""
    n = layout.num_taxels
    areas = np.asarray(areas, dtype=float)
    forces = np.asarray(pressures, dtype=float) * areas
    totals = np.bincount(press, weights=forces, minlength=K)
    with np.errstate(divide="ignore", invalid="ignore"):  # a press with no sample: unused
        forces *= (np.asarray(normal_forces, dtype=float) / totals)[press]
    weighted = forces[:, None] * np.asarray(normals_F, dtype=float)
    bins = press * n + np.asarray(taxel)

    def per_press(weights):
        return np.bincount(bins, weights=weights, minlength=K * n).reshape(K, n)

    forces_, covered = per_press(forces), per_press(areas)
    normals_ = np.stack([per_press(weighted[:, k]) for k in range(3)], axis=2)
    out = np.empty(K, dtype=object)
    for k in range(K):
        out[k] = TaxelLoad(forces=forces_[k], covered_areas=covered[k],
                           load_normals=normals_[k])
    return out


def contact_shift(depths, areas, volume: float):
    """The shift s with sum_j areas_j max(0, depths_j + s) = volume [m^3] (> 0), exactly
    (the sum is piecewise linear and increasing in s); None if nothing can carry it (no
    finite depth)."""
    shift = contact_shifts(depths, areas, [volume], np.zeros(len(np.atleast_1d(depths)),
                                                             dtype=int))[0]
    return None if np.isnan(shift) else float(shift)


def contact_shifts(depths, areas, volumes, group) -> np.ndarray:
    """`contact_shift` of several sets of samples at once: sample j belongs to set
    group[j] (0 .. G - 1, G = len(volumes)); returns the G shifts [m], NaN for a set
    that nothing can carry (no finite depth, or a volume not > 0)."""
    depths = np.asarray(depths, dtype=float)
    volumes = np.asarray(volumes, dtype=float)
    group = np.asarray(group)
    shifts = np.full(len(volumes), np.nan)
    finite = np.isfinite(depths) & (volumes > 0)[group]
    if not finite.any():
        return shifts
    g, d = group[finite], depths[finite]
    # By set, then deepest first: one sort of the keys set - (depth - least) / span, in
    # [set - 1/2, set] (span is twice the depths' range and more), so that the sets stay
    # apart; depths closer than about 1e-16 span tie.
    least = float(d.min())
    span = 2.0 * (float(d.max()) - least + 1.0)
    order = np.argsort(g - (d - least) / span)
    g, d = g[order], d[order]
    a = np.asarray(areas, dtype=float)[finite][order]
    last = np.empty(len(g), dtype=bool)      # the last (shallowest) sample of its set
    np.not_equal(g[1:], g[:-1], out=last[:-1])
    last[-1] = True
    ends = np.flatnonzero(last)
    starts = np.concatenate(([0], ends[:-1] + 1))
    area_sum, moment_sum = np.cumsum(a), np.cumsum(a * d)
    if len(starts) > 1:  # each set's sums from its first sample
        before = np.repeat(np.arange(len(starts)), ends - starts + 1)
        area_sum -= np.concatenate(([0.0], area_sum[ends[:-1]]))[before]
        moment_sum -= np.concatenate(([0.0], moment_sum[ends[:-1]]))[before]
    # With the k deepest samples of a set in contact: s_k = (volume - moment_k) / area_k,
    # valid when d_k + s_k >= 0 (the k-th is in) and d_{k+1} + s_k <= 0 (the next is out).
    shift = (volumes[g] - moment_sum) / area_sum
    next_depth = np.empty(len(d))
    next_depth[:-1] = d[1:]
    next_depth[last] = -np.inf
    valid = (d + shift >= 0) & (next_depth + shift <= 0)
    # each set's first valid sample (none valid: its last, all in)
    chosen = np.minimum.reduceat(np.where(valid, np.arange(len(d)), ends[np.cumsum(last) - last]),
                                 starts)
    shifts[g[starts]] = shift[chosen]
    return shifts
