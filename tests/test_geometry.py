"""Property tests of the GeoDEx geometry on seeded random grasps."""

import numpy as np
import pytest
from hypothesis import assume, given, strategies as st

from geodex_drake.geometry import (ContactSet, ContactTrajectory, DegenerateContactsError,
                                   FEPlane, LinearEstimator, PlanningError, RobustProblem,
                                   TrustEllipsoid, confidence_scale, coverage, estimate_forces,
                                   plan_forces, plan_trajectory)
from geodex_drake.geometry.examples import (SHAPES, moving_grasp, moving_grasp_arrays,
                                            random_grasp)

grasps = st.builds(
    lambda seed, fingers, shape: random_grasp(np.random.default_rng(seed), num_fingers=fingers,
                                              shape=shape, com_offset=0.3, gravity_tilt=0.6),
    seed=st.integers(0, 2**32 - 1), fingers=st.integers(3, 5), shape=st.sampled_from(SHAPES))


def equilibrium_residual(contacts, forces):
    return np.linalg.norm(contacts.equilibrium_matrix() @ np.ravel(forces)
                          + contacts.gravity_wrench)


def true_equilibrium_force(contacts, rng):
    """A random force on the FE-plane whose normal components are all positive."""
    plane = FEPlane.from_contacts(contacts)
    return plane.lift(rng.normal(scale=3.0, size=plane.dimension))


@given(contacts=grasps, seed=st.integers(0, 1000))
def test_every_estimate_balances_gravity(contacts, seed):
    measured = np.random.default_rng(seed).uniform(0.0, 5.0, contacts.num_fingers)
    for method in ("projection", "normal_consistent", "extrinsic_qp"):
        f_est = estimate_forces(contacts, measured, method=method)
        assert f_est.shape == (contacts.num_contacts, 3)
        assert equilibrium_residual(contacts, f_est) < 1e-9


@given(contacts=grasps, seed=st.integers(0, 1000))
def test_eq5_projection_is_idempotent(contacts, seed):
    rng = np.random.default_rng(seed)
    plane = FEPlane.from_contacts(contacts)
    f = rng.normal(scale=2.0, size=3 * contacts.num_contacts)
    once = plane.nearest(f)
    np.testing.assert_allclose(plane.nearest(once), once, atol=1e-12)
    f_eq = true_equilibrium_force(contacts, rng)
    np.testing.assert_allclose(plane.nearest(f_eq), f_eq, atol=1e-12)
    # The estimator is the same map applied to the normal force pattern N m.
    m = rng.uniform(0, 4, contacts.num_fingers)
    N_f = contacts.measurement_matrix()[:, contacts.finger_indices]
    np.testing.assert_allclose(estimate_forces(contacts, m).ravel(), plane.nearest(N_f @ m),
                               atol=1e-12)


@given(contacts=grasps, seed=st.integers(0, 1000))
def test_normal_consistent_estimator_matches_exact_normals(contacts, seed):
    try:
        plan = plan_forces(contacts)
    except PlanningError:
        return
    plane = FEPlane.from_contacts(contacts)
    perturbation = np.random.default_rng(seed).normal(scale=0.2, size=plane.dimension)
    f_true = plan.forces.ravel() + plane.B @ perturbation  # pushes, in equilibrium
    m = np.einsum("ik,ik->i", contacts.normals, f_true.reshape(-1, 3))[contacts.finger_indices]
    assume(np.all(m >= 0))
    f_est = estimate_forces(contacts, m, method="normal_consistent")
    # Its normal components reproduce exact readings, for any number of fingers ...
    np.testing.assert_allclose(np.einsum("ik,ik->i", contacts.normals, f_est), m, atol=1e-8)
    if contacts.num_fingers == 3:  # ... and with 3 fingers the normals fix the force.
        np.testing.assert_allclose(f_est.ravel(), f_true, atol=1e-8)
    else:  # with more, it is the least-norm force with these normal components
        assert np.linalg.norm(f_est) <= np.linalg.norm(f_true) + 1e-9


def test_eq5_is_biased_and_normal_consistent_is_not(rng):
    """With exact readings of a 3-finger grasp, eq. 5 misses the true force."""
    errors = {"projection": [], "normal_consistent": []}
    for _ in range(50):
        contacts = random_grasp(rng, num_fingers=3, shape="sphere", com_offset=0.2)
        plan = plan_forces(contacts)  # a realistic, pushing force
        m = plan.normal_forces
        for method in errors:
            f_est = estimate_forces(contacts, m, method=method)
            errors[method].append(np.linalg.norm(f_est - plan.forces)
                                  / np.linalg.norm(plan.forces))
    assert np.max(errors["normal_consistent"]) < 1e-9
    assert np.median(errors["projection"]) > 0.05


@given(contacts=grasps, seed=st.integers(0, 1000))
def test_with_the_plan_as_prior_exact_readings_of_the_plan_give_back_the_plan(contacts, seed):
    try:
        plan = plan_forces(contacts)
    except PlanningError:
        return
    m = plan.normal_forces
    rng = np.random.default_rng(seed)
    for method in ("projection", "normal_consistent", "extrinsic_qp"):
        estimator = LinearEstimator.build(contacts, method)
        np.testing.assert_allclose(estimator.estimate(m, plan.forces), plan.forces, atol=1e-8)
        # Any prior: still in equilibrium, and the readings' part is unchanged.
        prior = rng.normal(scale=2.0, size=(contacts.num_contacts, 3))
        readings = rng.uniform(0.0, 5.0, contacts.num_fingers)
        f = estimator.estimate(readings, prior)
        assert equilibrium_residual(contacts, f) < 1e-9
        np.testing.assert_allclose(f - estimator.estimate(readings, np.zeros_like(prior)),
                                   estimator.estimate(m, prior) - estimator.estimate(m),
                                   atol=1e-9)
        np.testing.assert_array_equal(estimator.estimate(readings, None),
                                      estimator.estimate(readings))


def test_the_plan_prior_removes_eq5s_bias_and_the_normals_still_count(rng):
    """Eq. 5 misses an exactly read plan (the test above it); with the plan as prior
    it does not, and a reading error still moves the estimate."""
    for _ in range(20):
        contacts = random_grasp(rng, num_fingers=3, shape="sphere", com_offset=0.2)
        plan = plan_forces(contacts)
        plain = estimate_forces(contacts, plan.normal_forces)
        assert np.linalg.norm(plain - plan.forces) > 1e-3
        with_prior = estimate_forces(contacts, plan.normal_forces, prior=plan.forces)
        np.testing.assert_allclose(with_prior, plan.forces, atol=1e-9)
        moved = estimate_forces(contacts, plan.normal_forces + [0.5, 0.0, 0.0],
                                prior=plan.forces)
        assert np.linalg.norm(moved - plan.forces) > 0.05


def test_a_prior_of_the_wrong_shape_is_refused(rng):
    contacts = random_grasp(rng, num_fingers=3, shape="sphere")
    estimator = LinearEstimator.build(contacts)
    with pytest.raises(ValueError, match=r"prior must be finite forces of shape \(3, 3\)"):
        estimator.estimate(np.ones(3), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="prior must be finite"):
        estimator.estimate(np.ones(3), np.full((3, 3), np.nan))


@given(contacts=grasps)
def test_whole_planned_ellipsoid_satisfies_the_constraints(contacts):
    try:
        plan = plan_forces(contacts, min_force=0.5)
    except PlanningError:
        return  # counted by test_random_grasps_are_mostly_feasible
    problem = RobustProblem.build(contacts, min_force=0.5)
    constraints, plane, ellipsoid = plan.constraints, plan.plane, plan.ellipsoid
    points = np.vstack([ellipsoid.sample(plan.center, 400, np.random.default_rng(1)),
                        ellipsoid.worst_points(plan.center, problem.C_fe)])
    forces = points @ plane.B.T + plane.f0
    slack = np.array([constraints.slack(f) for f in forces])
    assert slack.min() > -1e-9
    # The analytic worst case touches the active rows: the margin is tight there.
    assert plan.min_margin == pytest.approx(0.0, abs=1e-9)
    assert plan.margins.min() > -1e-9
    assert equilibrium_residual(contacts, plan.forces) < 1e-9


def test_random_grasps_are_mostly_feasible(rng):
    """Guards the property tests above against passing on no plan at all."""
    feasible = 0
    for shape in SHAPES:
        for fingers in (3, 4, 5):
            for _ in range(10):
                try:
                    plan_forces(random_grasp(rng, num_fingers=fingers, shape=shape,
                                             com_offset=0.3, gravity_tilt=0.6))
                    feasible += 1
                except PlanningError:
                    pass
    assert feasible >= 80  # of 90


def test_plan_is_optimal_against_highs(rng):
    from scipy.optimize import linprog
    for _ in range(30):
        contacts = random_grasp(rng, num_fingers=int(rng.integers(3, 6)), shape="box")
        problem = RobustProblem.build(contacts)
        w = problem.cost
        reference = linprog(w, A_ub=-problem.C_fe, b_ub=-problem.h,
                            bounds=[(None, None)] * len(w), method="highs")
        plan = plan_forces(contacts)
        assert reference.status == 0
        assert w @ plan.center == pytest.approx(reference.fun, abs=1e-8)


def test_objectives(rng):
    contacts = random_grasp(rng, num_fingers=4, shape="cylinder", com_offset=0.2)
    cheapest = plan_forces(contacts)
    least_norm = plan_forces(contacts, objective="min_norm")
    widest = plan_forces(contacts, objective="max_margin", max_force=8.0)
    assert np.linalg.norm(least_norm.forces) <= np.linalg.norm(cheapest.forces) + 1e-9
    assert cheapest.total_normal_force <= least_norm.total_normal_force + 1e-9
    assert widest.min_margin > 0.1
    assert np.all(widest.normal_forces[contacts.finger_indices] <= 8.0)
    for plan in (least_norm, widest):
        assert plan.min_margin > -1e-9
        assert equilibrium_residual(contacts, plan.forces) < 1e-9
    # min_norm is the least-distance point: compare with a general solver.
    from scipy.optimize import minimize
    problem = RobustProblem.build(contacts)
    result = minimize(lambda c: c @ c, cheapest.center, jac=lambda c: 2 * c,
                      constraints=[{"type": "ineq", "fun": lambda c: problem.C_fe @ c - problem.h,
                                    "jac": lambda c: problem.C_fe}], method="SLSQP",
                      options={"ftol": 1e-12, "maxiter": 500})
    assert least_norm.center @ least_norm.center == pytest.approx(result.fun, rel=1e-6)


def test_confidence_level_scales_the_ellipsoid(rng):
    contacts = random_grasp(rng, num_fingers=3)
    assert confidence_scale(None, 3) == 1.0
    assert coverage(1.0, 3) == pytest.approx(0.198748, abs=1e-6)  # the paper's 1 sigma
    assert confidence_scale(coverage(1.0, 3), 3) == pytest.approx(1.0)
    one_sigma = plan_forces(contacts)
    safe = plan_forces(contacts, confidence=0.99)
    assert safe.ellipsoid.scale == pytest.approx(np.sqrt(11.344866730144373))
    assert safe.total_normal_force > 1.3 * one_sigma.total_normal_force


def test_confidence_scale_is_the_chi2_quantile_and_is_never_nan():
    """The scale is scipy.stats' chi2 quantile (computed without importing scipy.stats);
    without fingers there is no reading error (scale 0, coverage 1), not NaN."""
    from scipy import stats

    for fingers in (1, 2, 3, 4, 7, 16):
        for p in (0.01, 0.2, 0.5, 0.9, 0.99):
            scale = confidence_scale(p, fingers)
            assert scale == pytest.approx(np.sqrt(stats.chi2.ppf(p, fingers)), rel=1e-14)
            assert coverage(scale, fingers) == pytest.approx(p, abs=1e-12)
    assert confidence_scale(0.9, 0) == 0.0 and coverage(2.0, 0) == 1.0
    for bad in (-1, 2.5, "3", None):
        with pytest.raises(ValueError, match="num_fingers"):
            confidence_scale(0.9, bad)
    with pytest.raises(ValueError, match="scale"):
        coverage(-1.0, 3)


def test_two_finger_pinch(rng):
    """The sphere pinch: a 1-D FE-plane (the squeeze), through the COM."""
    contacts = ContactSet(positions=[[0.04, 0, 0], [-0.04, 0, 0]],
                          normals=[[-1, 0, 0], [1, 0, 0]], friction=0.8, sigma=0.1,
                          mass=0.082)
    plane = FEPlane.from_contacts(contacts)
    assert (plane.rank, plane.dimension) == (5, 1)
    plan = plan_forces(contacts, min_force=0.5)
    # Each finger carries half the weight by friction: mu_eff * n >= m g / 2.
    mu_inscribed = 0.8 * np.cos(np.pi / 12)
    weight_share = 0.082 * 9.81 / 2
    assert plan.normal_forces[0] == pytest.approx(plan.normal_forces[1])
    assert plan.normal_forces[0] >= weight_share / mu_inscribed
    f_est = estimate_forces(contacts, [1.0, 0.6])  # the paper's thumb/index imbalance
    assert np.einsum("ik,ik->i", contacts.normals, f_est) == pytest.approx([0.8, 0.8])


def cube_on_its_edge(sigma=0.5):
    """An 8 cm cube pinched by two fingers through its COM, tilted 45 degrees onto
    one edge on the table (the pivot): two table contacts near the edge's ends."""
    return ContactSet(
        positions=[[0, -0.04, 0], [0, 0.04, 0], [-0.005, -0.035, -0.056], [-0.005, 0.035, -0.056]],
        normals=[[0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, 1]],
        friction=[0.8, 0.8, 0.6, 0.6], is_finger=[True, True, False, False],
        sigma=[sigma, sigma, np.inf, np.inf], mass=0.15)


def test_extrinsic_contacts_problem4():
    contacts = cube_on_its_edge()
    plan = plan_forces(contacts, min_force=0.5)
    assert plan.min_margin > -1e-9
    assert plan.normal_forces[2:].sum() > 0.1  # the table carries part of the weight
    assert equilibrium_residual(contacts, plan.forces) < 1e-9
    assert plan.ellipsoid.E.shape[1] == 2  # only the fingers have sensor error
    m = plan.normal_forces[:2]
    qp = estimate_forces(contacts, m, method="extrinsic_qp", extrinsic_weight=1.0)
    np.testing.assert_allclose(qp, estimate_forces(contacts, m, method="projection"), atol=1e-12)
    heavy = estimate_forces(contacts, m, method="extrinsic_qp", extrinsic_weight=10.0)
    assert equilibrium_residual(contacts, heavy) < 1e-9
    assert np.linalg.norm(heavy[2:]) < np.linalg.norm(qp[2:])


def test_extrinsic_qp_minimises_its_stated_objective(rng):
    contacts = cube_on_its_edge()
    m, weight = np.array([2.0, 1.5]), 3.0
    f_est = estimate_forces(contacts, m, method="extrinsic_qp", extrinsic_weight=weight)
    target = np.zeros((4, 3))
    target[:2] = m[:, None] * contacts.normals[:2]
    weights = np.array([1, 1, weight, weight])[:, None]

    def objective(f):
        return float(np.sum(weights * (f - target) ** 2))

    plane = FEPlane.from_contacts(contacts)
    for _ in range(20):  # any other equilibrium force costs more
        other = f_est.ravel() + plane.B @ rng.normal(scale=0.1, size=plane.dimension)
        assert objective(other.reshape(-1, 3)) > objective(f_est)


def test_estimator_without_extrinsic_contacts_equals_projection(rng):
    contacts = random_grasp(rng, num_fingers=4)
    m = rng.uniform(0, 3, 4)
    np.testing.assert_allclose(estimate_forces(contacts, m, method="extrinsic_qp",
                                               extrinsic_weight=7.0),
                               estimate_forces(contacts, m), atol=1e-12)


def test_linear_estimator_is_the_precomputed_estimate(rng):
    contacts = random_grasp(rng, num_fingers=3)
    estimator = LinearEstimator.build(contacts, "normal_consistent")
    m = rng.uniform(0, 3, 3)
    np.testing.assert_allclose(estimator.estimate(m),
                               estimate_forces(contacts, m, method="normal_consistent"))
    np.testing.assert_allclose(estimator.estimate(m).ravel(), estimator.K @ m + estimator.b)


def test_trajectory_plans_equal_per_step_plans():
    steps = moving_grasp(60)
    trajectory = plan_trajectory(steps)
    for contacts, plan in zip(steps, trajectory):
        alone = plan_forces(contacts)
        np.testing.assert_allclose(plan.forces, alone.forces, atol=1e-9)
        assert set(plan.active_rows) == set(alone.active_rows)


def test_trajectory_reports_infeasible_steps():
    steps = moving_grasp(5)
    slippery = ContactSet(positions=steps[2].positions, normals=steps[2].normals,
                          friction=0.05, sigma=0.5, mass=0.3)
    steps[2] = slippery
    with pytest.raises(PlanningError) as raised:
        plan_trajectory(steps, max_force=20.0)
    assert raised.value.step == 2
    results = plan_trajectory(steps, max_force=20.0, errors="return")
    assert isinstance(results[2], PlanningError)
    assert all(not isinstance(r, PlanningError) for i, r in enumerate(results) if i != 2)


def test_trust_ellipsoid_is_flat_for_many_fingers(rng):
    """With 5 fingers d_fe = 9 > 5: the flat shape has rank 5, and is bounded."""
    contacts = random_grasp(rng, num_fingers=5)
    plane = FEPlane.from_contacts(contacts)
    ellipsoid = TrustEllipsoid.build(contacts, plane)
    assert plane.dimension == 9
    assert np.linalg.matrix_rank(ellipsoid.shape_matrix) == 5
    assert np.all(np.isfinite(ellipsoid.extents(np.eye(9))))


def test_contact_trajectory_batches_steps_of_different_rank():
    """Steps whose contacts lie on one line have a rank-5 A^T (a 4-D FE-plane);
    they are planned in their own group, and a step that cannot balance the
    weight is reported in its place."""
    positions, normals = moving_grasp_arrays(6)
    positions, normals = positions.copy(), normals.copy()
    # Step 2: three contacts on a vertical line: gravity has no torque about it.
    positions[2] = [[0.03, 0, 0.01], [0.03, 0, -0.01], [0.03, 0, 0.0]]
    normals[2] = [[-1, 0, 0], [-0.8, 0.6, 0], [-0.8, -0.6, 0]]
    # Step 4: three contacts on a horizontal line beside the COM: gravity's torque
    # about that line cannot be balanced.
    positions[4] = [[0.03, -0.01, 0.0], [0.03, 0.01, 0.0], [0.03, 0.0, 0.0]]
    normals[4] = normals[2]
    trajectory = ContactTrajectory(positions=positions, normals=normals, friction=0.9, sigma=0.5,
                                   mass=0.3)
    results = plan_trajectory(trajectory, errors="return")
    assert isinstance(results[4], DegenerateContactsError) and results[4].step == 4
    for k in (0, 1, 2, 3, 5):
        alone = trajectory.step(k)
        if k == 2:
            assert FEPlane.from_contacts(alone).dimension == 4
        try:
            expected = plan_forces(alone)
        except PlanningError as error:
            assert isinstance(results[k], PlanningError)
            assert results[k].best_margin == pytest.approx(error.best_margin)
            continue
        np.testing.assert_allclose(results[k].forces, expected.forces, atol=1e-9)
    with pytest.raises(PlanningError) as raised:  # the first failing step is 2
        plan_trajectory(trajectory)
    assert raised.value.step == 2


def test_contact_trajectory_validates_in_batch():
    positions, normals = moving_grasp_arrays(4)
    bad = normals.copy()
    bad[3, 1] = 0.0
    with pytest.raises(ValueError, match=r"normals\[3, 1\] must be non-zero"):
        ContactTrajectory(positions=positions, normals=bad, friction=0.9, mass=0.3)
    with pytest.raises(ValueError, match=r"positions must have shape \(steps, n, 3\)"):
        ContactTrajectory(positions=positions[0], normals=normals[0], mass=0.3)
    with pytest.raises(ValueError, match=r"gravity must have shape \(3,\) or \(4, 3\)"):
        ContactTrajectory(positions=positions, normals=normals, gravity=np.zeros((3, 3)))
    per_step_gravity = np.tile([0.0, 0.0, -9.81], (4, 1))
    trajectory = ContactTrajectory(positions=positions, normals=normals, friction=0.9,
                                   mass=0.3, gravity=per_step_gravity)
    assert len(trajectory) == 4
    np.testing.assert_allclose(trajectory.step(3).positions, positions[3])


def test_torque_tolerance_accepts_a_pinch_slightly_off_the_com():
    """Two point contacts cannot resist gravity's torque about their line; a soft
    fingertip's torsional friction can, up to ContactSet.torque_tolerance."""
    pinch = dict(positions=[[0.04, 0, 0], [-0.04, 0, 0]], normals=[[-1, 0, 0], [1, 0, 0]],
                 friction=0.8, sigma=0.1, mass=0.082, com=[0, 0.001, 0])  # 1 mm off
    unbalanced = 0.082 * 9.81 * 0.001  # [N m], about the contact line
    with pytest.raises(DegenerateContactsError):
        estimate_forces(ContactSet(**pinch), [1.0, 1.0])
    with pytest.raises(DegenerateContactsError):
        ContactSet(**pinch, torque_tolerance=0.9 * unbalanced) and plan_forces(
            ContactSet(**pinch, torque_tolerance=0.9 * unbalanced))
    soft = ContactSet(**pinch, torque_tolerance=1.1 * unbalanced)
    f_est = estimate_forces(soft, [1.0, 1.0])
    wrench = soft.equilibrium_matrix() @ f_est.ravel() + soft.gravity_wrench
    np.testing.assert_allclose(wrench[:3], 0.0, atol=1e-12)  # the weight is carried
    assert np.linalg.norm(wrench[3:]) == pytest.approx(unbalanced)  # but not its torque
    assert plan_forces(soft).min_margin > -1e-9
    with pytest.raises(ValueError, match=r"torque_tolerance must be in \[0, "):
        ContactSet(**pinch, torque_tolerance=-1.0)


@given(contacts=grasps, seed=st.integers(0, 1000))
def test_the_sensed_normal_projector_keeps_the_normal_parts_the_estimate_can_change(
        contacts, seed):
    """P = sensed_normal_projector(range(K), normals) is an orthogonal projector onto
    normal-only forces; every estimate change K dm has its normal part in range(P), and a
    normal pattern orthogonal to all of them (one the readings cannot move) is removed.
    With the readings' own range (raw: each normal) it is each normal's projector."""
    from geodex_drake.geometry.estimation import sensed_normal_projector
    assume(contacts.num_contacts == contacts.num_fingers)
    k = contacts.num_fingers
    normals = contacts.normals[:k]
    K = LinearEstimator.build(contacts).K
    U, s, _ = np.linalg.svd(K, full_matrices=False)
    observable = U[:, s > 1e-9] @ U[:, s > 1e-9].T
    P = sensed_normal_projector(observable, normals)
    np.testing.assert_allclose(P @ P, P, atol=1e-9)
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    P_N = sensed_normal_projector(np.eye(3 * k), normals)  # every normal
    np.testing.assert_allclose(P_N @ P, P, atol=1e-9)  # normal-only
    dm = np.random.default_rng(seed).normal(size=k)
    change = P_N @ (K @ dm)
    np.testing.assert_allclose(P @ change, change, atol=1e-9)
    unseen = P_N - P  # the normal patterns no reading change can move
    np.testing.assert_allclose(unseen @ (K @ dm), 0.0, atol=1e-9)
    blocks = np.zeros((3 * k, 3 * k))
    for i, n in enumerate(normals):
        blocks[3 * i:3 * i + 3, 3 * i:3 * i + 3] = np.outer(n, n) / (n @ n)
    np.testing.assert_allclose(P_N, blocks, atol=1e-12)


def test_two_fingers_on_one_face_and_a_thumb_leave_one_normal_pattern_unseen():
    """The wrench: thumb on -y, index and middle on +y. The estimate cannot change the
    one normal pattern that equilibrium across the faces fixes (a net push along y); it
    is left out, and the squeezes are kept."""
    from geodex_drake.geometry.estimation import sensed_normal_projector
    contacts = ContactSet(positions=[[0.0, -0.015, 0.0], [-0.022, 0.015, 0.0],
                                     [0.022, 0.015, 0.0]],
                          normals=[[0, 1, 0], [0, -1, 0], [0, -1, 0]], friction=0.9,
                          sigma=0.5, mass=0.3, com=[0.0, 0.0, 0.0], gravity=[0, 0, -9.81])
    K = LinearEstimator.build(contacts).K
    U, s, _ = np.linalg.svd(K, full_matrices=False)
    P = sensed_normal_projector(U[:, s > 1e-9] @ U[:, s > 1e-9].T, contacts.normals)
    assert round(np.trace(P)) == 2  # of 3 normal components
    net_push = np.zeros(9)
    net_push[[1, 4, 7]] = 1.0  # every finger's y-force +1: a net force, never in equilibrium
    np.testing.assert_allclose(P @ net_push, 0.0, atol=1e-12)
    squeeze = np.zeros(9)
    squeeze[[1, 4, 7]] = [1.0, -0.5, -0.5]  # the thumb against both: balanced
    np.testing.assert_allclose(P @ squeeze, squeeze, atol=1e-12)
