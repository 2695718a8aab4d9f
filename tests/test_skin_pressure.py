"""The skin's pressure field over a point contact (sensing/skin_pressure.py), in numbers:
the skin cells, the shapes' signed distances, the exact shift, and a press on a flat
against the closed form of the elastic foundation."""

import numpy as np
import pytest

from geodex_drake.models.taxels import TaxelLayout
from geodex_drake.sensing.skin_pressure import (SkinPress, SkinSamples, contact_shift,
                                                contact_shifts, convex_planes,
                                                signed_distance, skin_on_shape_load,
                                                skin_on_shapes_load)

LAYOUT = TaxelLayout.load()
STIFFNESS = 5e5 / LAYOUT.radius  # E / r [Pa/m], the hand model's skin


@pytest.fixture(scope="module")
def samples():
    return SkinSamples.of(LAYOUT, 5e-4)


def test_the_cells_cover_the_whole_skin_capsule_once(samples):
    r, length = LAYOUT.radius, LAYOUT.body_length
    np.testing.assert_allclose(samples.areas.sum(), 4 * np.pi * r**2 + 2 * np.pi * r * length,
                               rtol=1e-12)
    distance = np.linalg.norm(samples.points_F - np.c_[
        np.zeros((len(samples.areas), 2)), np.clip(samples.points_F[:, 2], -length, 0)], axis=1)
    np.testing.assert_allclose(distance, r, atol=1e-12)  # every point on the capsule
    np.testing.assert_allclose(np.linalg.norm(samples.normals_F, axis=1), 1.0, atol=1e-12)
    # the taxels' patches: the sensing surface's cells sum to its area, and per taxel to the
    # layout's patch areas (up to the 0.5 mm cells that straddle a patch's boundary)
    sensed = samples.points_F[:, 2] >= -length - 1e-12
    np.testing.assert_allclose(samples.areas[sensed].sum(), LAYOUT.patch_areas.sum(), rtol=1e-6)
    areas = np.bincount(samples.taxel[sensed], samples.areas[sensed], LAYOUT.num_taxels)
    np.testing.assert_allclose(areas, LAYOUT.patch_areas, rtol=0.12)
    # each block's reach bounds its points' distance from its centre, and blocks are small
    spread = np.linalg.norm(samples.points_F - samples.block_centres[samples.block], axis=1)
    assert np.all(spread <= samples.block_reach[samples.block] + 1e-15)
    assert samples.block_reach.max() < SkinSamples.BLOCK * 5e-4 * 1.5
    # stored block by block: block b's points are block_starts[b]:block_starts[b + 1]
    starts = samples.block_starts
    assert starts[0] == 0 and starts[-1] == len(samples.areas)
    np.testing.assert_array_equal(samples.block, np.repeat(np.arange(len(starts) - 1),
                                                           np.diff(starts)))


@pytest.mark.parametrize("shape, size, point, distance, normal", [
    ("box", (0.2, 0.1, 0.06), [0.0, 0.0, 0.04], 0.01, [0, 0, 1]),
    ("box", (0.2, 0.1, 0.06), [0.0, 0.04, 0.0], -0.01, [0, 1, 0]),
    ("box", (0.2, 0.1, 0.06), [0.13, 0.09, 0.0], 0.05, [0.6, 0.8, 0]),  # off an edge
    ("sphere", (0.03,), [0.0, 0.04, 0.0], 0.01, [0, 1, 0]),
    ("sphere", (0.03,), [0.0, 0.0, -0.01], -0.02, [0, 0, -1]),
    ("cylinder", (0.05, 0.2), [0.03, 0.0, 0.05], -0.02, [1, 0, 0]),
    ("cylinder", (0.05, 0.2), [0.0, 0.0, 0.12], 0.02, [0, 0, 1]),
    ("cylinder", (0.05, 0.2), [0.0, 0.09, 0.13], 0.05, [0, 0.8, 0.6]),  # off the rim
    ("capsule", (0.01, 0.1), [0.0, 0.0, 0.07], 0.01, [0, 0, 1]),
    ("capsule", (0.01, 0.1), [0.004, 0.0, 0.02], -0.006, [1, 0, 0]),
    ("half_space", (), [0.3, -0.2, -0.005], -0.005, [0, 0, 1]),
])
def test_signed_distance_and_normal(shape, size, point, distance, normal):
    d, n = signed_distance(shape, size, [point])
    np.testing.assert_allclose(d, [distance], atol=1e-12)
    np.testing.assert_allclose(n, [normal], atol=1e-12)
    d_only, none = signed_distance(shape, size, [point], with_normals=False)
    np.testing.assert_allclose(d_only, [distance], atol=1e-12)


def test_unknown_shape_is_refused():
    with pytest.raises(ValueError, match="shape must be one of"):
        signed_distance("cone", (1.0,), [[0.0, 0.0, 0.0]])


def test_contact_shift_is_exact():
    rng = np.random.default_rng(3)
    depths = rng.uniform(-3e-3, 1e-3, 500)
    areas = rng.uniform(1e-7, 3e-7, 500)
    for volume in (1e-12, 1e-10, 3e-9):
        shift = contact_shift(depths, areas, volume)
        np.testing.assert_allclose((areas * np.maximum(depths + shift, 0)).sum(), volume,
                                   rtol=1e-12)
    assert contact_shift(np.full(3, np.nan), np.ones(3), 1.0) is None


def _pad_on_a_flat(depth):
    """The fingertip's apex `depth` [m] into the top face of a box (G: z up, face at 0),
    the fingertip pointing down."""
    R_GF = np.diag([1.0, -1.0, -1.0])
    return R_GF, np.array([0.0, 0.0, 0.05 + LAYOUT.radius - depth])  # the box: 0.1 m tall


def test_apex_on_a_flat_matches_the_elastic_foundation(samples):
    """A sphere of radius r pressed d into a flat: F = (E / r) pi r d^2 (first order), so
    the patch, of radius sqrt(2 r d), is found from the load alone, whatever the depth the
    pose gives: the shift makes up the difference."""
    load = 3.0
    depth = np.sqrt(load / (STIFFNESS * np.pi * LAYOUT.radius))
    box = ("box", (0.2, 0.2, 0.1))
    for pose_depth in (0.2 * depth, depth, 2.0 * depth):  # a point contact's own depth
        R_GF, p_GF = _pad_on_a_flat(pose_depth)
        load_ = skin_on_shape_load(LAYOUT, samples, *box, R_GF, p_GF, load, STIFFNESS)
        np.testing.assert_allclose(load_.forces.sum(), load, rtol=1e-12)
        # covered area: the cap inside the overlap, 2 pi r d (to the cells on its rim)
        np.testing.assert_allclose(load_.covered_areas.sum(), 2 * np.pi * LAYOUT.radius * depth,
                                   rtol=0.08)
        # the load is along the flat's inward normal, -z of G = +z of F
        direction = load_.load_normals.sum(axis=0) / load
        np.testing.assert_allclose(direction, [0, 0, 1], atol=1e-9)
    # and no force: no load
    assert skin_on_shape_load(LAYOUT, samples, *box, R_GF, p_GF, 0.0, STIFFNESS).forces.sum() == 0


def test_a_line_contact_beyond_the_near_taxels_is_still_whole(samples):
    """A small max_shift leaves out taxels that do touch: the whole skin is then pressed,
    and the result is the same."""
    R_GF = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # pad down
    p_GF = np.array([0.0, 0.0, 0.05 + LAYOUT.radius - 0.0005])
    box = ("box", (0.2, 0.2, 0.1))
    wide = skin_on_shape_load(LAYOUT, samples, *box, R_GF, p_GF, 4.0, STIFFNESS)
    narrow = skin_on_shape_load(LAYOUT, samples, *box, R_GF, p_GF, 4.0, STIFFNESS,
                                max_shift=-0.004)
    np.testing.assert_allclose(narrow.forces, wide.forces, atol=1e-12)
    assert (wide.forces > 0.05 * 4.0).sum() >= 3  # several taxels along the pad


def _box_planes(size):
    """A box of full sizes `size` as the "convex" planes (its six faces)."""
    half = 0.5 * np.asarray(size, dtype=float)
    normals = np.vstack([np.eye(3), -np.eye(3)])
    return convex_planes(2.0 * normals, normals * np.r_[half, half][:, None])  # made unit


@pytest.mark.parametrize("point, distance, normal", [
    ([0.0, 0.0, 0.04], 0.01, [0, 0, 1]),     # off a face: exact
    ([0.0, 0.04, 0.0], -0.01, [0, 1, 0]),    # inside: the nearest face, exact
    ([0.13, 0.09, 0.0], 0.04, [0, 1, 0]),    # off an edge: the farthest plane (0.05 exact)
])
def test_a_convex_polytope_s_distance_is_its_farthest_plane_s(point, distance, normal):
    planes = _box_planes((0.2, 0.1, 0.06))
    d, n = signed_distance("convex", planes, [point])
    np.testing.assert_allclose(d, [distance], atol=1e-12)
    np.testing.assert_allclose(n, [normal], atol=1e-12)
    box, _ = signed_distance("box", (0.2, 0.1, 0.06), [point])
    assert d[0] <= box[0] + 1e-12  # never more than the distance


def test_a_press_on_a_box_as_a_convex_polytope_is_the_box_s(samples):
    """The pad pressed on a box's face: its planes as a "convex" shape give the same taxel
    loads as the box primitive (the skin near the face sees the same distances)."""
    R_GF = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # pad down
    p_GF = np.array([0.0, 0.0, 0.05 + LAYOUT.radius - 0.0005])
    size = (0.2, 0.2, 0.1)
    box = skin_on_shape_load(LAYOUT, samples, "box", size, R_GF, p_GF, 4.0, STIFFNESS)
    convex = skin_on_shape_load(LAYOUT, samples, "convex", _box_planes(size), R_GF, p_GF, 4.0,
                                STIFFNESS)
    np.testing.assert_allclose(convex.forces, box.forces, atol=1e-12)
    np.testing.assert_allclose(convex.load_normals, box.load_normals, atol=1e-12)
    assert (box.forces > 0.05 * 4.0).sum() >= 3


def test_convex_planes_need_a_polytope():
    with pytest.raises(ValueError, match="4 or more faces"):
        convex_planes(np.eye(3), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="nonzero outward normal"):
        convex_planes(np.zeros((4, 3)), np.zeros((4, 3)))


def test_contact_shifts_of_several_sets_are_each_sets_shift():
    """The sets' shifts at once are each set's contact_shift (to rounding: each set's sums
    are taken from running sums over all the sets); an empty or unloadable set is NaN."""
    rng = np.random.default_rng(5)
    depths = rng.uniform(-3e-3, 1e-3, 900)
    areas = rng.uniform(1e-7, 3e-7, 900)
    group = rng.integers(0, 3, 900)             # sets 0-2 mixed; set 3 empty
    depths[group == 2] = np.nan                  # set 2: no finite depth
    volumes = np.array([1e-10, 3e-9, 1e-10, 1e-10])
    shifts = contact_shifts(depths, areas, volumes, group)
    for k in (0, 1):
        in_k = group == k
        alone = contact_shift(depths[in_k], areas[in_k], volumes[k])
        np.testing.assert_allclose(shifts[k], alone, rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose((areas[in_k] * np.maximum(depths[in_k] + shifts[k], 0)).sum(),
                                   volumes[k], rtol=1e-12)
    assert np.isnan(shifts[2]) and np.isnan(shifts[3])
    # the sets stay apart whatever the depths' offset: 3 m deeper, each shift 3 m less
    np.testing.assert_allclose(contact_shifts(depths + 3.0, areas, volumes, group)[:2],
                               shifts[:2] - 3.0, rtol=0, atol=1e-12)


def test_presses_at_once_are_each_press_alone(samples):
    """skin_on_shapes_load of presses on two shapes, one with no force and one whose shift
    needs the whole skin (max_shift below it), gives each press's skin_on_shape_load."""
    box = ("box", (0.2, 0.2, 0.1))
    down = np.diag([1.0, -1.0, -1.0])
    side = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # pad down
    top = 0.05 + LAYOUT.radius
    presses = [SkinPress(*box, down, np.array([0.0, 0.0, top - 5e-4]), 3.0, STIFFNESS),
               SkinPress(*box, side, np.array([0.01, 0.02, top - 2e-4]), 2.0, STIFFNESS),
               SkinPress(*box, side, np.array([0.01, 0.02, top - 2e-4]), 0.0, STIFFNESS),
               SkinPress("sphere", (0.03,), down, np.array([0.0, 0.0, 0.03 + LAYOUT.radius
                                                            - 3e-4]), 1.5, STIFFNESS),
               SkinPress(*box, side, np.array([-0.02, 0.0, top - 1e-4]), 6.0, STIFFNESS)]
    for max_shift in (0.001, 0.0002):            # 0.2 mm: some presses need the whole skin
        together = skin_on_shapes_load(LAYOUT, samples, presses, max_shift=max_shift)
        for press, load in zip(presses, together):
            alone = skin_on_shape_load(LAYOUT, samples, press.shape, press.size, press.R_GF,
                                       press.p_GF, press.normal_force, press.stiffness,
                                       max_shift=max_shift)
            for field in ("forces", "covered_areas", "load_normals"):
                np.testing.assert_allclose(getattr(load, field), getattr(alone, field),
                                           rtol=1e-10, atol=1e-14)
            np.testing.assert_allclose(load.forces.sum(), press.normal_force, rtol=1e-12)
    assert together[2].forces.sum() == 0.0
