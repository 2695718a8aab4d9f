"""The tactile fingertip's numpy layer (geodex_drake.sensing): contact -> taxel forces, and the
per-taxel error model of paper IV-A, with hand-made contacts and known numbers."""

import dataclasses as dc

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from geodex_drake.models.taxels import TaxelLayout, capsule_distance_and_normal
from geodex_drake.sensing import (
    NUM_DRAWS_PER_TAXEL,
    ErrorModelSettings,
    TaxelErrorParameters,
    TaxelLoad,
    apply_error_model,
    finger_biases,
    integrate_faces_on_taxels,
    load_mismatch,
    map_taxel_parameter_draws,
    nearest_taxels,
    offset_finger_readings,
    point_contact_weights,
    saturate_finger_totals,
    saturated_taxels,
    spread_point_force_on_taxels,
    taxel_summary,
    touching_taxels,
    unresponsive_taxels,
)

LAYOUT = TaxelLayout.load()
N = LAYOUT.num_taxels
APEX = 0  # taxel at (0, 0, r), normal +z
PAD = 21 + 3 + 7  # middle body ring, azimuth 0: the pad centre, normal +x


def _patch_faces_around(taxel, half_angle_deg, rings=6, per_ring=24):
    """Faces tiling a spherical cap / cylinder disc of the skin around ``taxel``: centroids on
    the sensing surface, exact areas, outward normals."""
    r = LAYOUT.radius
    n_t = LAYOUT.normals[taxel]
    # a local tangent basis at the taxel
    u = np.cross(n_t, [0.0, 1.0, 0.0] if abs(n_t[1]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n_t, u)
    edges = np.radians(np.linspace(0.0, half_angle_deg, rings + 1))
    centroids, areas, normals = [], [], []
    for a0, a1 in zip(edges[:-1], edges[1:]):
        a = 0.5 * (a0 + a1)
        ring_area = 2 * np.pi * r**2 * (np.cos(a0) - np.cos(a1))
        for k in range(per_ring):
            phi = 2 * np.pi * (k + 0.5) / per_ring
            n = np.cos(a) * n_t + np.sin(a) * (np.cos(phi) * u + np.sin(phi) * v)
            centroids.append(LAYOUT.positions[taxel] - r * n_t + r * n)  # on a sphere
            areas.append(ring_area / per_ring)
            normals.append(n)
    return np.array(centroids), np.array(areas), np.array(normals)


def _flat_press_faces(depth=0.001, half_width=0.004, cells=16):
    """A flat contact surface z = r - depth pressed on the tip apex: a square grid of cells."""
    x = (np.arange(cells) + 0.5) / cells * 2 * half_width - half_width
    X, Y = np.meshgrid(x, x, indexing="ij")
    centroids = np.stack([X.ravel(), Y.ravel(), np.full(X.size, LAYOUT.radius - depth)], axis=1)
    areas = np.full(X.size, (2 * half_width / cells) ** 2)
    normals = np.tile([0.0, 0.0, 1.0], (X.size, 1))
    return centroids, areas, normals


# ---- hydroelastic faces -> taxels -----------------------------------------------------------

@pytest.mark.parametrize("taxel", [APEX, 9, PAD, 21])
def test_a_taxel_sized_patch_loads_exactly_one_taxel(taxel):
    centroids, areas, normals = _patch_faces_around(taxel, half_angle_deg=10.0)
    pressure = np.full(len(areas), 2.0e5)  # [Pa]
    load = integrate_faces_on_taxels(LAYOUT, centroids, areas, pressure, normals)
    expected = 2.0e5 * areas.sum()  # [N]
    assert np.count_nonzero(load.forces) == 1
    assert load.forces[taxel] == pytest.approx(expected, rel=1e-12)
    assert load.covered_areas[taxel] == pytest.approx(areas.sum(), rel=1e-12)
    # fully inside its patch and aligned with its normal on average: a small mismatch only
    mismatch = load_mismatch(load.forces, load.covered_areas, load.load_normals, LAYOUT)
    assert mismatch[taxel] == pytest.approx(
        1 - areas.sum() / LAYOUT.patch_areas[taxel], abs=0.02)


def test_uniform_and_linear_pressure_integrate_to_the_known_force():
    centroids, areas, normals = _flat_press_faces()
    total_area = (2 * 0.004) ** 2
    uniform = integrate_faces_on_taxels(LAYOUT, centroids, areas, np.full(len(areas), 1e5),
                                        normals)
    assert uniform.forces.sum() == pytest.approx(1e5 * total_area, rel=1e-12)  # 6.4 N
    # p = p0 + g x: the x term integrates to 0 over the symmetric square; the centre of
    # pressure moves to +x by g (a^2 / 3) / p0.
    p0, g = 1e5, 1.5e7  # [Pa], [Pa/m]; p > 0 on the square
    linear = integrate_faces_on_taxels(LAYOUT, centroids, areas, p0 + g * centroids[:, 0],
                                       normals)
    assert linear.forces.sum() == pytest.approx(p0 * total_area, rel=1e-12)
    cop_x = (linear.forces @ LAYOUT.positions)[0] / linear.forces.sum()
    assert cop_x > (uniform.forces @ LAYOUT.positions)[0] / uniform.forces.sum() + 1e-4
    # symmetric in y, so the y-mirrored taxels carry equal loads
    np.testing.assert_allclose(uniform.forces[[2, 3, 4]], uniform.forces[[8, 7, 6]], rtol=1e-9)


def test_scaling_to_a_given_total_keeps_the_pressure_shape():
    centroids, areas, normals = _flat_press_faces()
    pressure = 1e5 + 1.5e7 * centroids[:, 0]
    raw = integrate_faces_on_taxels(LAYOUT, centroids, areas, pressure, normals)
    scaled = integrate_faces_on_taxels(LAYOUT, centroids, areas, pressure, normals,
                                       total_normal_force=9.0)
    assert scaled.forces.sum() == pytest.approx(9.0, rel=1e-12)
    np.testing.assert_allclose(scaled.forces, raw.forces * 9.0 / raw.forces.sum(), rtol=1e-12)
    # no pressure yet (a surface just forming): the force is shared by area
    by_area = integrate_faces_on_taxels(LAYOUT, centroids, areas, np.zeros(len(areas)), normals,
                                        total_normal_force=2.0)
    assert by_area.forces.sum() == pytest.approx(2.0, rel=1e-12)
    nothing = integrate_faces_on_taxels(LAYOUT, centroids, areas, pressure, normals,
                                        total_normal_force=-1.0)  # pulling: no normal force
    assert not nothing.forces.any()


def test_projection_onto_taxel_normals_counts_the_aligned_component():
    centroids, areas, normals = _flat_press_faces(half_width=0.006)
    pressure = np.full(len(areas), 1e5)
    full = integrate_faces_on_taxels(LAYOUT, centroids, areas, pressure, normals)
    projected = integrate_faces_on_taxels(LAYOUT, centroids, areas, pressure, normals,
                                          project_onto_taxel_normals=True)
    assert projected.forces[APEX] == pytest.approx(full.forces[APEX], rel=1e-12)  # aligned
    ring = [1, 2, 3, 4, 5, 6, 7, 8]  # 30 deg from the axis: cos 30
    np.testing.assert_allclose(projected.forces[ring], full.forces[ring] * np.cos(np.pi / 6),
                               rtol=1e-12)
    assert projected.forces.sum() < full.forces.sum()


def test_bad_face_arrays_raise():
    with pytest.raises(ValueError, match="must match"):
        integrate_faces_on_taxels(LAYOUT, np.zeros((3, 3)), np.ones(2), np.ones(3),
                                  np.zeros((3, 3)))
    assert not integrate_faces_on_taxels(LAYOUT, np.zeros((0, 3)), [], [], np.zeros((0, 3))
                                         ).forces.any()


def test_nearest_taxels_matches_the_layout(rng):
    points = rng.normal(size=(500, 3)) * 0.015
    np.testing.assert_array_equal(nearest_taxels(LAYOUT, points), LAYOUT.nearest_taxel(points))


# ---- point contact -> taxels ----------------------------------------------------------------

@given(st.floats(-np.pi, np.pi), st.floats(0.0, np.pi / 2), st.floats(0.002, 0.02),
       st.floats(0.0, 50.0))
def test_point_contact_spread_sums_to_the_force(azimuth, polar, radius, force):
    p = LAYOUT.radius * np.array([np.sin(polar) * np.cos(azimuth),
                                  np.sin(polar) * np.sin(azimuth), np.cos(polar)])
    weights = point_contact_weights(LAYOUT, p * 0.97, radius)  # 0.97: inside the skin
    assert weights.sum() == pytest.approx(1.0, rel=1e-12)
    assert np.all(weights >= 0)
    load = spread_point_force_on_taxels(LAYOUT, p, force, p / np.linalg.norm(p), radius=radius)
    assert load.forces.sum() == pytest.approx(force, rel=1e-12, abs=1e-15)


def test_point_contact_on_a_taxel_loads_it_and_its_near_neighbours():
    p = LAYOUT.positions[APEX] * 0.98  # 0.24 mm into the skin, projected back onto it
    narrow = point_contact_weights(LAYOUT, p, radius=0.005)  # the ring is 6.2 mm away
    assert np.flatnonzero(narrow).tolist() == [APEX]
    wide = point_contact_weights(LAYOUT, p, radius=0.008)
    assert wide.argmax() == APEX
    np.testing.assert_allclose(wide[1:9], wide[1], rtol=1e-9)  # the symmetric first ring
    assert wide[1] > 0 and wide[9:].sum() == 0
    # the dorsal side has no taxel: the nearest ones take it
    far = point_contact_weights(LAYOUT, [-LAYOUT.radius, 0.0, -0.008], radius=0.001)
    assert far.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="radius"):
        point_contact_weights(LAYOUT, p, radius=0.0)
    assert not spread_point_force_on_taxels(LAYOUT, p, -3.0, [0, 0, 1], radius=0.008).forces.any()


# ---- mismatch (partial / off-axis contact) --------------------------------------------------

def test_mismatch_measures_partial_and_off_axis_contact():
    area = LAYOUT.patch_areas[APEX]
    forces = np.zeros(N)
    forces[APEX] = 1.0
    normal = np.zeros((N, 3))
    covered = np.zeros(N)

    def mismatch(coverage, direction):
        covered[APEX] = coverage * area
        normal[APEX] = direction
        return load_mismatch(forces, covered, normal, LAYOUT)[APEX]

    assert mismatch(1.0, [0, 0, 1]) == pytest.approx(0.0)  # the calibration condition
    assert mismatch(0.5, [0, 0, 1]) == pytest.approx(0.5)  # half the patch
    assert mismatch(1.0, [np.sin(np.pi / 3), 0, np.cos(np.pi / 3)]) == pytest.approx(0.5)
    assert mismatch(3.0, [0, 0, 2]) == pytest.approx(0.0)  # coverage saturates at 1
    assert load_mismatch(np.zeros(N), covered, normal, LAYOUT)[APEX] == 0.0  # unloaded


# ---- the per-fingertip summary --------------------------------------------------------------

def test_summary_centre_of_pressure_and_normal_in_world():
    R_WF = np.array([[[0, -1, 0], [1, 0, 0], [0, 0, 1]], np.eye(3)], dtype=float)  # 90 deg z
    p_WF = np.array([[0.1, 0.2, 0.3], [0.0, 0.0, 1.0]])
    readings = np.zeros((2, N))
    readings[0, PAD] = 2.0
    readings[0, APEX] = 2.0
    total, p_WC, n_W = taxel_summary(readings, R_WF, p_WF, LAYOUT)
    np.testing.assert_allclose(total, [4.0, 0.0])
    p_FC = 0.5 * (LAYOUT.positions[PAD] + LAYOUT.positions[APEX])
    np.testing.assert_allclose(p_WC[0], p_WF[0] + R_WF[0] @ p_FC, atol=1e-15)
    n_F = LAYOUT.normals[PAD] + LAYOUT.normals[APEX]
    np.testing.assert_allclose(n_W[0], R_WF[0] @ n_F / np.linalg.norm(n_F), atol=1e-15)
    np.testing.assert_allclose(p_WC[1], p_WF[1])  # reads nothing: Fo
    np.testing.assert_allclose(n_W[1], [1.0, 0.0, 0.0])  # and the pad normal +x of F
    assert np.all(np.isfinite(p_WC)) and np.all(np.isfinite(n_W))


def test_taxel_load_accumulates():
    a = spread_point_force_on_taxels(LAYOUT, LAYOUT.positions[APEX], 1.0, [0, 0, 1],
                                     radius=0.004)
    b = TaxelLoad.zeros(N)
    b += a
    b += a
    assert b.forces[APEX] == pytest.approx(2.0)


def test_every_point_of_the_skin_is_on_the_surface_the_layout_uses():
    # the helper faces lie on the sensing capsule, as contact surfaces nearly do
    centroids, _, _ = _patch_faces_around(PAD, 10.0)
    distance, _ = capsule_distance_and_normal(centroids, LAYOUT.radius, LAYOUT.body_length)
    assert np.abs(distance).max() < 1e-3  # a sphere through the taxel, tangent to the skin


# ---- the error model ------------------------------------------------------------------------

def _parameters(shape=(N,), threshold=0.3, hysteresis=0.2, force_error=0.3, noise_std=0.02):
    return TaxelErrorParameters(threshold=np.full(shape, threshold),
                                hysteresis=np.full(shape, hysteresis),
                                force_error=np.full(shape, force_error),
                                noise_std=np.full(shape, noise_std))


ALL_OFF = ErrorModelSettings(threshold=False, hysteresis=False, force_error=False, noise=False,
                             saturation=False)


def _only(effect, **settings):
    flags = dict(threshold=False, hysteresis=False, force_error=False, noise=False,
                 saturation=False)
    flags[effect] = True
    flags.update(settings)
    return ErrorModelSettings(**flags)


def test_with_every_effect_off_readings_equal_the_ideal_forces(rng):
    ideal = rng.uniform(0, 30, size=(4, N)) * (rng.uniform(size=(4, N)) > 0.5)
    readings, residual = apply_error_model(ideal, rng.uniform(size=(4, N)), np.zeros((4, N)),
                                           _parameters((4, N)), rng.normal(size=(4, N)), 0.01,
                                           ALL_OFF)
    np.testing.assert_array_equal(readings, ideal)
    assert not residual.any()


def test_activation_threshold_makes_a_jump():
    forces = np.array([0.0, 0.1, 0.299, 0.3, 0.301, 2.0])
    params = _parameters(forces.shape, threshold=0.3)
    readings, _ = apply_error_model(forces, np.zeros_like(forces), np.zeros_like(forces), params,
                                    np.zeros_like(forces), 0.01, _only("threshold"))
    np.testing.assert_array_equal(readings, [0.0, 0.0, 0.0, 0.3, 0.301, 2.0])
    off, _ = apply_error_model(forces, 0 * forces, 0 * forces, params, 0 * forces, 0.01, ALL_OFF)
    np.testing.assert_array_equal(off, forces)


def test_hysteresis_leaves_an_offset_on_release_that_decays():
    settings = _only("hysteresis", hysteresis_decay_time=0.5)
    params = _parameters((1,), hysteresis=0.2)
    residual, dt = np.zeros(1), 0.01
    history = []
    for force in [5.0] * 5 + [3.0] + [0.0] * 60:
        reading, residual = apply_error_model(np.array([force]), np.zeros(1), residual, params,
                                              np.zeros(1), dt, settings)
        history.append(reading[0])
    history = np.array(history)
    np.testing.assert_allclose(history[:5], 5.0)
    assert history[5] == 3.0  # a partial release reads the force
    # released: 0.2 N less 0.2 N * dt / T per update, gone after T = 0.5 s (50 updates)
    np.testing.assert_allclose(history[6:11], 0.2 - 0.004 * np.arange(1, 6), rtol=1e-12)
    assert history[6 + 48] == pytest.approx(0.004)
    np.testing.assert_array_equal(history[6 + 50:], 0.0)
    off, _ = apply_error_model(np.zeros(1), np.zeros(1), np.full(1, 0.2), params, np.zeros(1),
                               dt, ALL_OFF)
    assert off[0] == 0.0  # switched off: no memory


def test_hysteresis_shows_below_the_activation_threshold():
    settings = ErrorModelSettings(force_error=False, noise=False, saturation=False)
    params = _parameters((1,), threshold=0.4, hysteresis=0.15)
    _, residual = apply_error_model(np.array([2.0]), np.zeros(1), np.zeros(1), params,
                                    np.zeros(1), 0.01, settings)
    reading, _ = apply_error_model(np.zeros(1), np.zeros(1), residual, params, np.zeros(1), 0.01,
                                   settings)
    assert reading[0] == pytest.approx(0.15 * (1 - 0.01))  # below theta, yet reads


def test_saturation_clips_at_the_calibrated_limit():
    forces = np.array([5.0, 19.99, 20.0, 25.0, 400.0])
    noise = np.full(forces.shape, 3.0)  # +3 sigma
    settings = ErrorModelSettings(threshold=False, hysteresis=False, force_error=False)
    readings, _ = apply_error_model(forces, 0 * forces, 0 * forces, _parameters(forces.shape),
                                    noise, 0.01, settings)
    np.testing.assert_allclose(readings, [5.06, 20.0, 20.0, 20.0, 20.0])
    off, _ = apply_error_model(forces, 0 * forces, 0 * forces, _parameters(forces.shape),
                               noise, 0.01, _only("noise"))
    np.testing.assert_allclose(off, forces + 0.06)


def test_a_reading_touches_from_its_threshold_and_saturates_at_the_limit():
    readings = np.array([0.0, 0.15, 0.2999, 0.3, 2.0, 20.0])
    params = _parameters(readings.shape, threshold=0.3)
    np.testing.assert_array_equal(
        touching_taxels(readings, params, ErrorModelSettings()),
        [False, False, False, True, True, True])  # 0.15: a hysteresis residual, no contact
    np.testing.assert_array_equal(
        touching_taxels(readings, params, ErrorModelSettings(threshold=False)),
        [False, True, True, True, True, True])
    np.testing.assert_array_equal(  # a load clipped below its threshold reads S, and touches
        touching_taxels(readings, params, ErrorModelSettings(saturation_level=0.02)),
        [False, True, True, True, True, True])
    assert not touching_taxels(readings, params, ErrorModelSettings(
        saturation=False, saturation_level=0.02))[1]
    zero = _parameters(readings.shape, threshold=0.0)  # theta 0: any reading > 0, not 0 itself
    assert touching_taxels(readings, zero, ErrorModelSettings()).tolist() == [False] + [True] * 5
    np.testing.assert_array_equal(saturated_taxels(readings, ErrorModelSettings()),
                                  [False] * 5 + [True])
    np.testing.assert_array_equal(
        saturated_taxels(readings, ErrorModelSettings(saturation_level=0.3)),
        [False, False, False, True, True, True])
    assert not saturated_taxels(readings, ErrorModelSettings(saturation=False)).any()


@pytest.mark.parametrize("error, mismatch, expected", [
    (0.3, 1.0, 2.3), (-0.3, 1.0, 1.7), (0.3, 0.5, 2.15), (0.3, 0.0, 2.0)])
def test_force_error_is_a_signed_bias_scaled_by_the_mismatch(error, mismatch, expected):
    params = _parameters((1,), force_error=error)
    reading, _ = apply_error_model(np.array([2.0]), np.array([mismatch]), np.zeros(1), params,
                                   np.zeros(1), 0.01, _only("force_error"))
    assert reading[0] == pytest.approx(expected, rel=1e-12)
    off, _ = apply_error_model(np.array([2.0]), np.array([mismatch]), np.zeros(1), params,
                               np.zeros(1), 0.01, ALL_OFF)
    assert off[0] == 2.0


def test_force_error_vanishes_with_the_load_and_never_reads_negative():
    forces = np.array([0.0, 0.05, 0.2, 1.0])
    down = _parameters(forces.shape, force_error=-0.5)
    readings, _ = apply_error_model(forces, np.ones(4), np.zeros(4), down, np.zeros(4), 0.01,
                                    _only("force_error"))
    np.testing.assert_allclose(readings, [0.0, 0.0, 0.0, 0.5])
    up, _ = apply_error_model(forces, np.ones(4), np.zeros(4), _parameters((4,), force_error=0.5),
                              np.zeros(4), 0.01, _only("force_error"))
    np.testing.assert_allclose(up, [0.0, 0.1, 0.4, 1.5])


def test_noise_is_gaussian_on_loaded_taxels_only(rng):
    forces = np.zeros((2, 20000))
    forces[0] = 3.0
    params = _parameters(forces.shape, noise_std=0.02)
    readings, _ = apply_error_model(forces, 0 * forces, 0 * forces, params,
                                    rng.normal(size=forces.shape), 0.01, _only("noise"))
    assert np.std(readings[0]) == pytest.approx(0.02, rel=0.03)
    assert np.mean(readings[0]) == pytest.approx(3.0, abs=0.001)
    assert not readings[1].any()  # unloaded taxels read exactly 0


def test_parameter_draws_map_onto_the_paper_ranges():
    u = np.array([[0.0, 0.5, 1.0]] * NUM_DRAWS_PER_TAXEL)
    u[3] = [0.2, 0.7, 0.4]  # signs: -, +, -
    p = map_taxel_parameter_draws(u, threshold_range=[0.1, 0.5], hysteresis_range=[0.0, 0.2],
                                  force_error_range=[0.1, 0.5], noise_std_range=[0.01, 0.03])
    np.testing.assert_allclose(p.threshold, [0.1, 0.3, 0.5])
    np.testing.assert_allclose(p.hysteresis, [0.0, 0.1, 0.2])
    np.testing.assert_allclose(p.force_error, [-0.1, 0.3, -0.5])
    np.testing.assert_allclose(p.noise_std, [0.01, 0.02, 0.03])
    with pytest.raises(ValueError, match="rows"):
        map_taxel_parameter_draws(np.zeros((3, 2)), threshold_range=[0, 1],
                                  hysteresis_range=[0, 1], force_error_range=[0, 1],
                                  noise_std_range=[0, 1])


def test_finger_biases_map_magnitude_and_sign_draws():
    draws = np.array([[0.0, 1.0, 0.5, 0.2], [0.9, 0.1, 0.4, 0.5]])
    np.testing.assert_allclose(finger_biases(draws, [0.1, 0.5]), [0.1, -0.5, -0.3, 0.18])


@given(st.lists(st.floats(0.0, 5.0), min_size=4, max_size=4),
       st.lists(st.floats(-3.0, 3.0), min_size=2, max_size=2))
def test_finger_offsets_move_each_loaded_sum_and_never_read_below_zero(loads, offsets):
    """Two fingertips of two taxels: a loaded one's sum moves by its offset (0 at least,
    its taxels in proportion); an unloaded one (a phantom) is kept; saturation clips."""
    y = np.reshape(loads, (2, 2))
    loaded = np.array([True, False])
    out = offset_finger_readings(y, offsets, loaded)
    if y[0].sum() > 0:
        assert out[0].sum() == pytest.approx(max(0.0, y[0].sum() + offsets[0]), abs=1e-9)
        np.testing.assert_allclose(out[0] * y[0].sum(), y[0] * out[0].sum(), atol=1e-9)
    np.testing.assert_array_equal(out[1], y[1])
    assert np.all(out >= 0)
    assert np.all(offset_finger_readings(y, offsets, loaded, saturation_level=1.0) <= 1.0)


def test_a_saturation_level_per_taxel_clips_and_flags_each_at_its_own():
    """S per taxel (a faulty fingertip's lower level, inf where none): each reading is clipped
    at its own level, saturated_taxels flags it there, and a load clipped below its threshold
    still touches."""
    forces = np.array([[0.5, 1.5, 3.0], [0.5, 1.5, 30.0]])
    levels = np.array([[1.0, 1.0, 1.0], [np.inf, np.inf, 20.0]])
    settings = ErrorModelSettings(threshold=False, hysteresis=False, force_error=False,
                                  noise=False, saturation_level=levels)
    readings, _ = apply_error_model(forces, 0 * forces, 0 * forces, _parameters(forces.shape),
                                    0 * forces, 0.01, settings)
    np.testing.assert_array_equal(readings, [[0.5, 1.0, 1.0], [0.5, 1.5, 20.0]])
    np.testing.assert_array_equal(saturated_taxels(readings, settings),
                                  [[False, True, True], [False, False, True]])
    high = _parameters(forces.shape, threshold=1.2)
    touching = touching_taxels(readings, high, dc.replace(settings, threshold=True))
    np.testing.assert_array_equal(touching, [[False, True, True], [False, True, True]])


def test_an_unresponsive_taxel_reads_zero_under_any_load_and_keeps_no_residual():
    forces = np.array([2.0, 2.0, 0.0])
    dead = np.array([True, False, False])
    params = _parameters(forces.shape, threshold=0.1, hysteresis=0.2, noise_std=0.02)
    readings, residual = apply_error_model(forces, np.zeros(3), np.full(3, 0.2), params,
                                           np.full(3, 3.0), 0.01, ErrorModelSettings(),
                                           unresponsive=dead)
    np.testing.assert_allclose(readings, [0.0, 2.06, 0.198 + 0.06])  # the third: hysteresis
    np.testing.assert_array_equal(residual[0], 0.0)
    live, _ = apply_error_model(forces, np.zeros(3), np.full(3, 0.2), params, np.full(3, 3.0),
                                0.01, ErrorModelSettings())
    np.testing.assert_array_equal(live[1:], readings[1:])  # the others as without the mask
    assert live[0] == pytest.approx(2.06)


def test_unresponsive_taxels_are_the_lowest_draws_of_each_fingertip():
    draws = np.array([[0.9, 0.1, 0.5, 0.3], [0.2, 0.2, 0.7, 0.0]])
    np.testing.assert_array_equal(unresponsive_taxels(draws, [2, 1]),
                                  [[False, True, False, True], [False, False, False, True]])
    np.testing.assert_array_equal(unresponsive_taxels(np.zeros((1, 4)), [2]),
                                  [[True, True, False, False]])  # ties: by index
    assert not unresponsive_taxels(draws, [0, 0]).any()
    assert unresponsive_taxels(draws, [4, 4]).all()
    with pytest.raises(ValueError, match="counts"):
        unresponsive_taxels(draws, [5, 0])
    with pytest.raises(ValueError, match="shapes"):
        unresponsive_taxels(draws, [1])


def test_a_fingertip_total_saturates_at_its_level_keeping_its_proportions():
    """Level 2 N on fingertip 0 (3 N read) and 5 N on fingertip 1 (1.5 N read), none on 2:
    fingertip 0 reads 2 N in the same proportions and is saturated; a total exactly at its
    level is saturated too; below it nothing changes."""
    y = np.array([[1.0, 2.0, 0.0], [0.5, 1.0, 0.0], [30.0, 0.0, 0.0]])
    out, saturated = saturate_finger_totals(y, [2.0, 5.0, np.inf])
    np.testing.assert_allclose(out[0], [2 / 3, 4 / 3, 0.0], rtol=1e-15)
    assert out[0].sum() == pytest.approx(2.0, rel=1e-15)
    np.testing.assert_array_equal(out[1:], y[1:])
    np.testing.assert_array_equal(saturated, [True, False, False])
    _, at_level = saturate_finger_totals(y, [3.0, 1.5, 30.0])
    np.testing.assert_array_equal(at_level, [True, True, True])
    _, unloaded = saturate_finger_totals(np.zeros((1, 3)), [2.0])
    assert not unloaded.any()
