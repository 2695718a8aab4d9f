"""The saturation-aware estimator (issue 16): a saturated finger's reading is a lower bound
of its normal force. Property tests on seeded random grasps, with the bounds feasible and
not."""

import numpy as np
import pytest
import scipy.optimize
from hypothesis import given, strategies as st

from geodex_drake.geometry import (ContactSet, EstimatorCache, FEPlane, InfeasibleBoundsError,
                                   LinearEstimator, PlanningError, SaturationAwareEstimator,
                                   estimate_forces, plan_forces)
from geodex_drake.geometry.examples import SHAPES, random_grasp

grasps = st.builds(
    lambda seed, fingers, shape: random_grasp(np.random.default_rng(seed), num_fingers=fingers,
                                              shape=shape, com_offset=0.3, gravity_tilt=0.6),
    seed=st.integers(0, 2**32 - 1), fingers=st.integers(3, 5), shape=st.sampled_from(SHAPES))


def tripod_from_below(rng):
    """Three fingers under the object pushing up (+z), in one horizontal plane: equilibrium
    fixes each normal force (their horizontal forces sum to zero, so at one height they
    have no torque about a horizontal axis), so a bound above it cannot be met."""
    angles = 2 * np.pi * (np.arange(3) + rng.uniform(-0.1, 0.1, 3)) / 3
    points = np.c_[0.03 * np.cos(angles), 0.03 * np.sin(angles), np.zeros(3)]
    com = np.r_[rng.uniform(-0.005, 0.005, 2), rng.uniform(-0.02, 0.02)]
    return ContactSet(positions=points, normals=[[0, 0, 1]] * 3, friction=0.9, mass=0.3,
                      com=com)


def cube_on_its_edge():
    """Two fingers and two table contacts (as in test_geometry)."""
    return ContactSet(
        positions=[[0, -0.04, 0], [0, 0.04, 0], [-0.005, -0.035, -0.056], [-0.005, 0.035, -0.056]],
        normals=[[0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, 1]],
        friction=[0.8, 0.8, 0.6, 0.6], is_finger=[True, True, False, False],
        sigma=[0.5, 0.5, np.inf, np.inf], mass=0.15)


def normal_components(contacts, forces):
    return np.einsum("ij,ij->i", contacts.normals, np.reshape(forces, (-1, 3)))[
        contacts.finger_indices]


def objective(contacts, forces, measured, prior, flags, weight=1.0):
    """The stated cost (module docstring) of forces (n, 3)."""
    prior = np.zeros((contacts.num_contacts, 3)) if prior is None else prior
    target = prior.copy()
    for k, i in enumerate(contacts.finger_indices):
        n = contacts.normals[i]
        if not flags[k]:
            target[i] = measured[k] * n + prior[i] - (n @ prior[i]) * n
    weights = np.where(contacts.is_finger, 1.0, weight)[:, None]
    return float(np.sum(weights * (np.reshape(forces, (-1, 3)) - target) ** 2))


def net_wrench(contacts, forces):
    return np.linalg.norm(contacts.net_wrench(np.reshape(forces, (-1, 3))))


@given(contacts=grasps, seed=st.integers(0, 1000), with_prior=st.booleans())
def test_estimate_balances_gravity_and_meets_the_bounds(contacts, seed, with_prior):
    rng = np.random.default_rng(seed)
    measured = rng.uniform(0.0, 8.0, contacts.num_fingers)
    flags = rng.uniform(size=contacts.num_fingers) < 0.5
    flags[rng.integers(contacts.num_fingers)] = True
    prior = rng.normal(scale=2.0, size=(contacts.num_contacts, 3)) if with_prior else None
    solved = SaturationAwareEstimator.build(contacts).solve(measured, prior, flags)
    assert np.all(np.isfinite(solved.forces))
    assert net_wrench(contacts, solved.forces) < 1e-9
    assert np.all(normal_components(contacts, solved.forces)[flags] >= measured[flags] - 1e-9)
    np.testing.assert_array_equal(solved.bounded, flags)
    assert not np.any(solved.active & ~flags) and np.all(solved.multipliers >= 0)
    # An active bound is met with equality; an inactive one has no multiplier.
    normals = normal_components(contacts, solved.forces)
    np.testing.assert_allclose(normals[solved.active], measured[solved.active], atol=1e-9)
    assert np.all(solved.multipliers[~solved.active] == 0)


@given(seed=st.integers(0, 2**32 - 1), tripod=st.booleans())
def test_it_returns_a_verified_estimate_or_raises_and_never_nan(seed, tripod):
    """Random grasps and tripods from below (whose bounds equilibrium often cannot meet),
    random readings up to 8 N and flags: a verified estimate, or InfeasibleBoundsError
    exactly when the bounds exceed what equilibrium allows."""
    rng = np.random.default_rng(seed)
    contacts = (tripod_from_below(rng) if tripod else
                random_grasp(rng, num_fingers=int(rng.integers(3, 6)),
                             shape=SHAPES[rng.integers(3)], com_offset=0.3, gravity_tilt=0.6))
    measured = rng.uniform(0.0, 8.0, contacts.num_fingers)
    flags = rng.uniform(size=contacts.num_fingers) < 0.5
    estimator = SaturationAwareEstimator.build(contacts)
    if tripod:  # each normal force fixed: feasible iff every bound is at most it
        fixed = normal_components(contacts, FEPlane.from_contacts(contacts).f0)
        feasible = bool(np.all(measured[flags] <= fixed[flags] + 1e-9))
    else:
        feasible = True
    if not feasible:
        with pytest.raises(InfeasibleBoundsError, match="cannot be lower bounds"):
            estimator.solve(measured, None, flags)
        return
    solved = estimator.solve(measured, None, flags)
    assert np.all(np.isfinite(solved.forces)) and np.all(np.isfinite(solved.reading_map))
    assert net_wrench(contacts, solved.forces) < 1e-9
    assert np.all(normal_components(contacts, solved.forces)[flags] >= measured[flags] - 1e-9)


@given(contacts=grasps, seed=st.integers(0, 1000))
def test_with_nothing_flagged_it_is_extrinsic_qp(contacts, seed):
    rng = np.random.default_rng(seed)
    measured = rng.uniform(0.0, 5.0, contacts.num_fingers)
    prior = rng.normal(scale=2.0, size=(contacts.num_contacts, 3))
    estimator = SaturationAwareEstimator.build(contacts)
    for p in (None, prior):
        expected = estimate_forces(contacts, measured, method="extrinsic_qp", prior=p)
        np.testing.assert_allclose(
            estimate_forces(contacts, measured, method="projection", prior=p), expected,
            atol=1e-12)  # no extrinsic contacts
        for flags in (None, np.zeros(contacts.num_fingers, dtype=bool),
                      np.zeros(contacts.num_fingers, dtype=int)):
            np.testing.assert_allclose(
                estimate_forces(contacts, measured, method="saturation_aware", prior=p,
                                saturated=flags), expected, atol=1e-12)
            np.testing.assert_allclose(estimator.estimate(measured, p, flags), expected,
                                       atol=1e-12)
        solved = estimator.solve(measured, p)
        np.testing.assert_allclose(solved.forces, expected, atol=1e-12)
        np.testing.assert_array_equal(solved.reading_map, estimator.linear.K)


def test_with_nothing_flagged_it_is_extrinsic_qp_with_extrinsic_contacts():
    contacts, measured = cube_on_its_edge(), np.array([2.0, 1.5])
    for weight in (1.0, 3.0):
        np.testing.assert_allclose(
            estimate_forces(contacts, measured, method="saturation_aware",
                            extrinsic_weight=weight, saturated=[False, False]),
            estimate_forces(contacts, measured, method="extrinsic_qp", extrinsic_weight=weight),
            atol=1e-12)


@given(contacts=grasps, seed=st.integers(0, 1000), with_prior=st.booleans())
def test_it_minimises_its_stated_objective(contacts, seed, with_prior):
    """No feasible equilibrium force costs less: against SLSQP from the estimate's own
    neighbourhood and from the plane's origin."""
    rng = np.random.default_rng(seed)
    measured = rng.uniform(0.0, 6.0, contacts.num_fingers)
    flags = rng.uniform(size=contacts.num_fingers) < 0.6
    flags[0] = True
    prior = rng.normal(scale=2.0, size=(contacts.num_contacts, 3)) if with_prior else None
    forces = estimate_forces(contacts, measured, method="saturation_aware", prior=prior,
                             saturated=flags)
    cost = objective(contacts, forces, measured, prior, flags)
    plane = FEPlane.from_contacts(contacts)
    normals = contacts.measurement_matrix()[:, contacts.finger_indices]

    def cost_at(x):
        return objective(contacts, plane.lift(x), measured, prior, flags)

    bounds = [{"type": "ineq", "fun": lambda x, k=k: normals[:, k] @ plane.lift(x) - measured[k]}
              for k in np.flatnonzero(flags)]
    result = scipy.optimize.minimize(cost_at, np.zeros(plane.dimension), method="SLSQP",
                                     constraints=bounds, options=dict(ftol=1e-14, maxiter=500))
    feasible = all(b["fun"](result.x) >= -1e-7 for b in bounds)
    if feasible:
        assert cost <= result.fun * (1 + 1e-6) + 1e-9
    # Any feasible step along the plane costs more.
    for _ in range(10):
        other = forces.ravel() + plane.B @ rng.normal(scale=0.05, size=plane.dimension)
        if np.all(normal_components(contacts, other)[flags] >= measured[flags]):
            assert objective(contacts, other, measured, prior, flags) >= cost - 1e-12


@given(seed=st.integers(0, 1000), excess=st.floats(1e-3, 20.0))
def test_a_bound_equilibrium_cannot_meet_is_a_clear_error(seed, excess):
    """The tripod from below: each finger's normal force is fixed by equilibrium. A bound
    above it raises, naming the finger and its reading, never NaN; a bound below it is
    met by the fixed force itself."""
    rng = np.random.default_rng(seed)
    contacts = tripod_from_below(rng)
    estimator = SaturationAwareEstimator.build(contacts)
    fixed = normal_components(contacts, FEPlane.from_contacts(contacts).f0)
    flags = np.array([True, False, False])
    measured = fixed.copy()
    measured[0] += excess
    with pytest.raises(InfeasibleBoundsError, match=r"saturated fingers \[0\] .* read "
                                                    r"\[[0-9.e+-]+\] N.*cannot be lower bounds"):
        estimator.solve(measured, None, flags)
    with pytest.raises(ValueError):  # an InfeasibleBoundsError is a ValueError
        estimate_forces(contacts, measured, method="saturation_aware", saturated=flags)
    measured[0] = fixed[0] - excess / 100 if fixed[0] > excess / 100 else 0.0
    forces = estimator.estimate(measured, None, flags)
    np.testing.assert_allclose(normal_components(contacts, forces), fixed, atol=1e-9)


def test_a_bound_met_only_by_friction_is_met_and_verified():
    """A finger under the object and a pinch across it: the lower finger carries more than
    the weight only if the pinch fingers pull down by friction. A bound of 5 N there is
    met exactly (active), in equilibrium."""
    contacts = ContactSet(positions=[[0, 0, -0.03], [0.03, 0, 0], [-0.03, 0, 0]],
                          normals=[[0, 0, 1], [-1, 0, 0], [1, 0, 0]], friction=0.9, mass=0.3)
    solved = SaturationAwareEstimator.build(contacts).solve([5.0, 1.0, 1.0], None,
                                                            [True, False, False])
    assert solved.active.tolist() == [True, False, False] and solved.multipliers[0] > 0
    np.testing.assert_allclose(solved.forces[0], [0.0, 0.0, 5.0], atol=1e-9)
    assert solved.forces[1, 2] < -1.0 and solved.forces[2, 2] < -1.0  # pulled down
    assert net_wrench(contacts, solved.forces) < 1e-9


def test_a_flagged_finger_above_its_clipped_reading_is_estimated_better(rng):
    """True forces: the plan moved along the FE-plane; the readings exact but one, clipped
    at 40-70% of its load and flagged. With the plan as prior (the closed loop's), the
    saturation-aware error is smaller than eq. 5's on average, at the flagged finger and
    over all the fingers."""
    errors = {"projection": [], "saturation_aware": []}
    flagged_errors = {"projection": [], "saturation_aware": []}
    for _ in range(60):
        contacts = random_grasp(rng, num_fingers=int(rng.integers(3, 6)),
                                shape=SHAPES[rng.integers(3)], com_offset=0.2)
        try:
            plan = plan_forces(contacts, min_force=1.0)
        except PlanningError:
            continue
        plane = FEPlane.from_contacts(contacts)
        true = plan.forces + 0.2 * (plane.B @ rng.normal(size=plane.dimension)).reshape(-1, 3)
        load = normal_components(contacts, true)
        if np.any(load <= 0):
            continue
        k = rng.integers(contacts.num_fingers)
        readings = load + rng.normal(scale=0.1, size=load.shape).clip(-0.2, 0.2)
        readings[k] = rng.uniform(0.4, 0.7) * load[k]
        readings = readings.clip(0.0)
        flags = np.arange(contacts.num_fingers) == k
        for method in errors:
            forces = estimate_forces(contacts, readings, method=method, prior=plan.forces,
                                     saturated=flags if method == "saturation_aware" else None)
            error = np.linalg.norm(forces - true, axis=1)
            errors[method].append(error.mean())
            flagged_errors[method].append(error[k])
    assert len(errors["projection"]) > 40
    assert np.mean(flagged_errors["saturation_aware"]) < 0.6 * np.mean(flagged_errors["projection"])
    assert np.mean(errors["saturation_aware"]) < np.mean(errors["projection"])


@given(contacts=grasps, seed=st.integers(0, 1000))
def test_the_reading_map_is_the_local_derivative(contacts, seed):
    rng = np.random.default_rng(seed)
    measured = rng.uniform(0.5, 6.0, contacts.num_fingers)
    flags = rng.uniform(size=contacts.num_fingers) < 0.5
    estimator = SaturationAwareEstimator.build(contacts)
    solved = estimator.solve(measured, None, flags)
    step = 1e-6
    for k in range(contacts.num_fingers):
        moved = estimator.solve(measured + step * np.eye(contacts.num_fingers)[k], None, flags)
        if not np.array_equal(moved.active, solved.active):
            continue  # across a kink of the piecewise-affine estimate
        np.testing.assert_allclose((moved.forces - solved.forces).ravel() / step,
                                   solved.reading_map[:, k], atol=1e-5)


@pytest.mark.parametrize("saturated", [
    [True, False], [True, False, False, False], [[True, False, False]], "abc", [0.5, 0, 0],
    [np.nan, 0, 0], [None, True, False], [2, 0, 0], [True, [False], False], 1.0,
])
def test_bad_saturated_is_refused_naming_it(saturated):
    contacts = random_grasp(np.random.default_rng(0), num_fingers=3)
    message = r"saturated must be 3 booleans, one per finger contact .* got "
    with pytest.raises(ValueError, match=message):
        estimate_forces(contacts, [1.0, 1.0, 1.0], method="saturation_aware", saturated=saturated)
    with pytest.raises(ValueError, match=message):
        SaturationAwareEstimator.build(contacts).estimate([1.0, 1.0, 1.0], None, saturated)


def test_saturated_with_an_affine_method_and_bad_readings_are_refused():
    contacts = random_grasp(np.random.default_rng(0), num_fingers=3)
    with pytest.raises(ValueError, match=r"saturated is used by method 'saturation_aware' only"):
        estimate_forces(contacts, [1.0, 1.0, 1.0], method="projection", saturated=[1, 0, 0])
    with pytest.raises(ValueError, match=r"not affine in the readings"):
        LinearEstimator.build(contacts, "saturation_aware")
    estimator = SaturationAwareEstimator.build(contacts)
    for measured, pattern in (([1.0, np.nan, 1.0], r"measured must be in"),
                              ([1.0, 1.0], r"measured must hold one normal force per finger")):
        with pytest.raises(ValueError, match=pattern):
            estimator.estimate(measured, None, [True, False, False])
    with pytest.raises(ValueError, match=r"prior must be finite forces of shape \(3, 3\)"):
        estimator.estimate([1.0, 1.0, 1.0], np.zeros((2, 3)), [True, False, False])


def test_the_cache_keeps_one_saturation_aware_estimator_per_configuration(rng):
    contacts = random_grasp(rng, num_fingers=4)
    cache = EstimatorCache("saturation_aware")
    estimator = cache.estimator(contacts)
    assert isinstance(estimator, SaturationAwareEstimator) and cache.builds == 1
    assert cache.estimator(contacts) is estimator and cache.builds == 1
    measured, flags = rng.uniform(0, 3, 4), np.array([False, True, False, False])
    np.testing.assert_allclose(estimator.estimate(measured, None, flags),
                               estimate_forces(contacts, measured, method="saturation_aware",
                                               saturated=flags), atol=1e-12)
