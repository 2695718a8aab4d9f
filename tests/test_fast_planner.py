"""The batched trajectory planner (plan_trajectory_arrays, plan_trajectory) against
the per-step planner (plan_forces warm-started from the previous step's rows) on
seeded random trajectories, and its kernels against their one-step references."""

import numpy as np
import pytest

from geodex_drake.geometry import (ContactSet, ContactTrajectory, DegenerateContactsError,
                                   PlanningError, TrajectoryPlan, plan_forces, plan_trajectory,
                                   plan_trajectory_arrays)
from geodex_drake.geometry.fe_plane import fe_plane_groups
from geodex_drake.geometry.constraints import MIN_FORCE
from geodex_drake.geometry.problems import RobustProblem
from geodex_drake.geometry.examples import (SHAPES, moving_grasp_arrays,
                                            moving_ring_grasp_arrays, surface_point)


def random_trajectory(rng, *, fingers, steps, shape, bunch=False):
    """Fingers sliding over a shape while gravity tilts: the optimal rows change along
    the way. With `bunch`, the fingers gather on one side half-way (infeasible steps)."""
    start = 2 * np.pi * (np.arange(fingers) + rng.uniform(-0.15, 0.15, fingers)) / fingers
    turn = rng.uniform(-0.6, 0.6, fingers)
    heights0, heights1 = rng.uniform(-0.5, 0.5, (2, fingers))
    phase = np.linspace(0.0, 1.0, steps)
    positions = np.empty((steps, fingers, 3))
    normals = np.empty((steps, fingers, 3))
    for k, s in enumerate(phase):
        azimuths = start + turn * s
        if bunch:  # squeeze every azimuth towards 0 and back
            azimuths = azimuths * (1.0 - 0.97 * np.sin(np.pi * s))
        heights = (1 - s) * heights0 + s * heights1
        for j in range(fingers):
            positions[k, j], normals[k, j] = surface_point(shape, 0.04, azimuths[j], heights[j])
    tilt = 0.5 * np.sin(2 * np.pi * phase)
    gravity = 9.81 * np.stack([np.sin(tilt), 0.3 * np.sin(tilt), -np.cos(tilt)], axis=1)
    com = rng.uniform(-0.2, 0.2, 3) * 0.04
    return ContactTrajectory(positions=positions, normals=normals, friction=0.7, sigma=0.4,
                             mass=0.3, com=com, gravity=gravity)


def per_step(trajectory, **options):
    """The reference: plan_forces step by step, each warm-started from the rows of the
    last step that had a plan; errors in place, with their step."""
    results, warm = [], None
    for k in range(len(trajectory)):
        try:
            plan = plan_forces(trajectory.step(k), warm_start=warm, **options)
        except (PlanningError, DegenerateContactsError) as error:
            error.step = k
            results.append(error)
            continue
        warm = plan.active_rows
        results.append(plan)
    return results


def assert_same(results, expected):
    assert len(results) == len(expected)
    for k, (got, want) in enumerate(zip(results, expected)):
        if isinstance(want, Exception):
            assert type(got) is type(want), (k, got, want)
            assert got.step == k
            if isinstance(want, PlanningError):
                assert got.binding == want.binding
                assert got.description == want.description
                assert got.best_margin == pytest.approx(want.best_margin, abs=1e-9)
            continue
        assert not isinstance(got, Exception), (k, got)
        np.testing.assert_allclose(got.forces, want.forces, atol=1e-6)
        np.testing.assert_allclose(got.margins, want.margins, atol=1e-6)
        # The same vertex; where it is degenerate (more than d rows tight), either
        # planner may name another d of its tight rows.
        for plan in (got, want):
            assert np.all(np.abs(plan.margins[list(plan.active_rows)]) <= 1e-9), k
        assert got.min_margin >= -1e-9  # every plan is feasible
        np.testing.assert_allclose(got.plane.lift(got.center), got.forces.ravel(), atol=1e-9)


def changes(expected):
    rows = [set(r.active_rows) for r in expected if not isinstance(r, Exception)]
    return sum(a != b for a, b in zip(rows, rows[1:]))


@pytest.mark.parametrize("seed", range(12))
def test_agrees_with_the_per_step_planner_on_random_trajectories(seed):
    rng = np.random.default_rng(seed)
    fingers = 3 + seed % 3
    trajectory = random_trajectory(rng, fingers=fingers, steps=40, shape=SHAPES[seed % 3])
    expected = per_step(trajectory)
    assert_same(plan_trajectory(trajectory, errors="return"), expected)
    assert_same(list(plan_trajectory_arrays(trajectory, errors="return")), expected)


def test_random_trajectories_change_their_active_rows():
    """The agreement test above is not vacuous: the optimal rows change along most
    of these trajectories, and every finger count is covered."""
    counted = {3: 0, 4: 0, 5: 0}
    for seed in range(12):
        rng = np.random.default_rng(seed)
        fingers = 3 + seed % 3
        trajectory = random_trajectory(rng, fingers=fingers, steps=40, shape=SHAPES[seed % 3])
        counted[fingers] += changes(per_step(trajectory))
    assert all(count >= 3 for count in counted.values()), counted


@pytest.mark.parametrize("fingers", [3, 4, 5])
def test_infeasible_steps_raise_or_are_reported_as_by_the_per_step_planner(fingers):
    rng = np.random.default_rng(100 + fingers)
    trajectory = random_trajectory(rng, fingers=fingers, steps=30, shape="cylinder", bunch=True)
    expected = per_step(trajectory, max_force=15.0)
    failing = [k for k, r in enumerate(expected) if isinstance(r, Exception)]
    assert failing and len(failing) < len(expected)  # some steps fail, some do not
    assert failing[0] > 0 and failing[-1] < len(expected) - 1
    for results in (plan_trajectory(trajectory, max_force=15.0, errors="return"),
                    plan_trajectory_arrays(trajectory, max_force=15.0, errors="return")):
        assert_same(list(results), expected)
    for planner in (plan_trajectory, plan_trajectory_arrays):
        with pytest.raises(PlanningError) as raised:
            planner(trajectory, max_force=15.0)
        assert raised.value.step == failing[0]
        assert raised.value.best_margin == pytest.approx(expected[failing[0]].best_margin)


def test_degenerate_steps_are_reported_in_place():
    positions, normals = moving_grasp_arrays(8)
    positions, normals = positions.copy(), normals.copy()
    positions[3] = [[0.03, -0.01, 0.0], [0.03, 0.01, 0.0], [0.03, 0.0, 0.0]]  # on a line
    normals[3] = [[-1, 0, 0], [-0.8, 0.6, 0], [-0.8, -0.6, 0]]
    trajectory = ContactTrajectory(positions=positions, normals=normals, friction=0.9,
                                   sigma=0.5, mass=0.3)
    expected = per_step(trajectory)
    assert isinstance(expected[3], DegenerateContactsError)
    result = plan_trajectory_arrays(trajectory, errors="return")
    assert_same(list(result), expected)
    assert not result.ok[3] and result.ok.sum() == 7
    with pytest.raises(DegenerateContactsError) as raised:
        plan_trajectory_arrays(trajectory)
    assert raised.value.step == 3


def test_table2_trajectory_equals_the_per_step_planner():
    positions, normals = moving_grasp_arrays(300)
    trajectory = ContactTrajectory(positions=positions, normals=normals, friction=0.9,
                                   sigma=0.5, mass=0.3)
    expected = per_step(trajectory)
    assert changes(expected) >= 1
    assert_same(list(plan_trajectory_arrays(trajectory)), expected)


@pytest.mark.parametrize("contacts", [2, 3, 4, 6])
def test_scaling_grasps_equal_the_per_step_planner(contacts):
    positions, normals = moving_ring_grasp_arrays(60, contacts)
    trajectory = ContactTrajectory(positions=positions, normals=normals, friction=0.9,
                                   sigma=0.5, mass=0.3)
    assert_same(list(plan_trajectory_arrays(trajectory)), per_step(trajectory))


def test_trajectory_plan_is_a_sequence_of_plans_backed_by_arrays():
    positions, normals = moving_grasp_arrays(20)
    trajectory = ContactTrajectory(positions=positions, normals=normals, friction=0.9,
                                   sigma=0.5, mass=0.3)
    result = plan_trajectory_arrays(trajectory)
    assert isinstance(result, TrajectoryPlan) and len(result) == 20
    plans = list(result)
    assert len(plans) == 20 and result[-1].forces.tolist() == plans[19].forces.tolist()
    assert [p.forces.tolist() for p in result[2:5]] == [p.forces.tolist() for p in plans[2:5]]
    with pytest.raises(IndexError):
        result[20]
    assert result.forces.shape == (20, 3, 3) and result.margins.shape == (20, 39)
    assert result.active_rows.shape == (20, 3) and result.ok.all()
    for k, plan in enumerate(plans):
        np.testing.assert_array_equal(result.forces[k], plan.forces)
        np.testing.assert_array_equal(result.margins[k], plan.margins)
        assert tuple(result.active_rows[k]) == plan.active_rows
        assert result.total_normal_force[k] == pytest.approx(plan.total_normal_force)
        assert result.min_margin[k] == pytest.approx(plan.min_margin)
    assert not result.forces.flags.writeable
    plans[0].forces[0, 0] = 1e3  # a Plan's arrays are its own
    assert result.forces[0, 0, 0] != 1e3
    # A sequence of ContactSets works too; sets of different kinds do not stack.
    sets = [trajectory.step(k) for k in range(20)]
    np.testing.assert_allclose(plan_trajectory_arrays(sets).forces, result.forces, atol=1e-9)
    other = ContactSet(positions=positions[0], normals=normals[0], friction=0.5, mass=0.3)
    with pytest.raises(ValueError, match="does not share"):
        plan_trajectory_arrays(sets + [other])
    with pytest.raises(ValueError, match="errors must be"):
        plan_trajectory_arrays(trajectory, errors="ignore")


def test_no_nan_in_the_arrays_of_failed_steps():
    rng = np.random.default_rng(104)
    trajectory = random_trajectory(rng, fingers=4, steps=30, shape="cylinder", bunch=True)
    result = plan_trajectory_arrays(trajectory, max_force=15.0, errors="return")
    assert not result.ok.all()
    for array in (result.forces, result.margins, result.total_normal_force):
        assert np.all(np.isfinite(array))
    assert np.all(result.forces[~result.ok] == 0) and np.all(result.active_rows[~result.ok] == -1)


def svd_reference(contacts):
    """The FE-plane's projector B B^T and f0 of one ContactSet, from numpy's SVD."""
    A_T, g = contacts.equilibrium_matrix(), contacts.gravity_wrench
    _, s, Vt = np.linalg.svd(A_T)
    rank = int(np.sum(s > 1e-9 * s[0]))
    B = Vt[rank:].T
    return B @ B.T, np.linalg.pinv(A_T) @ -g


@pytest.mark.parametrize("fingers", [2, 3, 4, 5, 8, 16])
def test_fe_planes_equal_the_svd(fingers):
    """The one FE-plane construction (closed form where certified, the SVD elsewhere)
    against numpy's SVD, per step."""
    rng = np.random.default_rng(fingers)
    if fingers == 2:
        positions, normals = moving_ring_grasp_arrays(6, 2)
        trajectory = ContactTrajectory(positions=positions, normals=normals, mass=0.3)
    else:
        trajectory = random_trajectory(rng, fingers=fingers, steps=6, shape="sphere")
    groups, errors = fe_plane_groups(trajectory)
    (d, (steps, B, f0)), = groups.items()
    assert not errors and steps.tolist() == list(range(6))
    assert d == (1 if fingers == 2 else 3 * fingers - 6)
    for k in range(6):
        projector, f0_svd = svd_reference(trajectory.step(k))
        b = B[:, :, k]
        np.testing.assert_allclose(b.T @ b, np.eye(d), atol=1e-12)
        np.testing.assert_allclose(b @ b.T, projector, atol=1e-8)
        np.testing.assert_allclose(f0[:, k], f0_svd, atol=1e-8)
        A_T = trajectory.step(k).equilibrium_matrix()
        np.testing.assert_allclose(A_T @ f0[:, k], -trajectory.step(k).gravity_wrench,
                                   atol=1e-10)
        np.testing.assert_allclose(A_T @ b, 0.0, atol=1e-12)


def test_contacts_on_a_line_get_the_svd_s_rank_deficient_plane():
    """Three contacts on one line are not certified for the closed form: the SVD finds
    their rank 5 plane (d = 4) when gravity has no torque about the line (a vertical
    line), and reports that they cannot hold the weight when it has (a level one)."""
    positions = np.array([[[0.03, 0, 0.01], [0.03, 0, -0.01], [0.03, 0, 0.0]],
                          [[0.03, 0, 0.01], [0.03, 1e-12, -0.01], [0.03, 0, 0.0]],
                          [[0.03, 0, 0.01], [-0.03, 0.02, 0], [-0.03, -0.02, 0]],
                          [[0.01, 0, 0.0], [-0.01, 0, 0.0], [0.0, 0, 0.0]]])
    normals = np.tile([[-1.0, 0, 0]], (4, 3, 1))
    trajectory = ContactTrajectory(positions=positions, normals=normals, mass=0.3,
                                   com=[0.03, 0.0, 0.02], gravity=[[0, 0, -9.81]] * 3
                                   + [[0, -9.81, 0]])
    groups, errors = fe_plane_groups(trajectory)
    assert groups[4][0].tolist() == [0, 1] and groups[3][0].tolist() == [2]
    assert list(errors) == [3] and isinstance(errors[3], DegenerateContactsError)


def test_estimator_fast_path_and_cache_give_the_built_estimate():
    from geodex_drake.geometry import EstimatorCache, LinearEstimator

    sets = [ContactSet(positions=p, normals=n, friction=0.9, sigma=0.5, mass=0.3)
            for p, n in zip(*moving_grasp_arrays(3))]
    m = np.array([2.0, 1.5, 1.2])
    estimator = LinearEstimator.build(sets[0])
    np.testing.assert_array_equal(estimator.estimate(m), (estimator.K @ m + estimator.b)
                                  .reshape(-1, 3))
    np.testing.assert_array_equal(estimator.estimate([2.0, 1.5, 1.2]), estimator.estimate(m))
    for bad, pattern in (([1.0, 2.0], "one normal force per finger"),
                         ([1.0, np.nan, 2.0], r"must be in \[0, 1e\+09\]"),
                         ([1.0, -1e-9, 2.0], r"must be in \[0, 1e\+09\]"),
                         ([1.0, np.inf, 2.0], r"must be in \[0, 1e\+09\]"),
                         (5.0, "one normal force per finger")):
        with pytest.raises(ValueError, match=pattern):
            estimator.estimate(bad)
    cache = EstimatorCache("projection")
    equal = ContactSet(positions=sets[0].positions, normals=sets[0].normals, friction=0.9,
                       sigma=0.5, mass=0.3)
    np.testing.assert_array_equal(cache.estimator(sets[0]).estimate(m), estimator.estimate(m))
    assert cache.estimator(equal) is cache.estimator(sets[0]) and cache.builds == 1
    moved = cache.estimator(sets[2]).estimate(m)
    assert cache.builds == 2
    np.testing.assert_allclose(moved, LinearEstimator.build(sets[2]).estimate(m), atol=1e-12)
    loose = EstimatorCache("projection", tolerance=1.0)
    loose.estimator(sets[0]), loose.estimator(sets[2])
    assert loose.builds == 1


@pytest.mark.parametrize("options", [{}, {"max_force": 20.0}, {"confidence": 0.99},
                                     {"min_force": 0.0, "edges": 8},
                                     {"extrinsic_min_force": 1.0}])
def test_extrinsic_contacts_and_planner_options(options):
    """A grasp pressed onto a table (two extrinsic contacts, no sensor) and the
    planner's options: the same plans as step by step."""
    positions, normals = moving_grasp_arrays(30)
    table_p = np.tile([[0.02, 0.0, -0.03], [-0.02, 0.01, -0.03]], (30, 1, 1))
    table_n = np.tile([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]], (30, 1, 1))
    trajectory = ContactTrajectory(positions=np.concatenate([positions, table_p], axis=1),
                                   normals=np.concatenate([normals, table_n], axis=1),
                                   friction=0.6, is_finger=[True, True, True, False, False],
                                   sigma=[0.5, 0.5, 0.5, np.inf, np.inf], mass=0.3)
    expected = per_step(trajectory, **options)
    assert_same(list(plan_trajectory_arrays(trajectory, errors="return", **options)), expected)
    assert_same(plan_trajectory(trajectory, errors="return", **options), expected)


def _on_a_table(rng, fingers):
    """A random grasp of a box resting on a table at its four bottom corners (the cube
    pivot's contacts): fingers on the box's sides, then the corners, gravity tilted."""
    positions, normals = [], []
    for azimuth in 2 * np.pi * (np.arange(fingers) + rng.uniform(-0.3, 0.3, fingers)) / fingers:
        p, n = surface_point("box", 0.04, azimuth, rng.uniform(-0.3, 0.6))
        positions.append(p)
        normals.append(n)
    corners = [[x, y, -0.04] for x in (-0.04, 0.04) for y in (-0.04, 0.04)]
    tilt = rng.uniform(-0.3, 0.3, 2)
    return ContactSet(positions=np.r_[positions, corners], normals=np.r_[normals,
                      [[0, 0, 1.0]] * 4], friction=[0.8] * fingers + [0.6] * 4,
                      is_finger=[True] * fingers + [False] * 4,
                      sigma=[0.5] * fingers + [np.inf] * 4, mass=0.15,
                      com=rng.uniform(-0.01, 0.01, 3),
                      gravity=9.81 * np.array([tilt[0], tilt[1], -1.0]) / np.sqrt(1 + tilt @ tilt))


def test_an_extrinsic_minimum_force_holds_at_every_trusted_error():
    """On random grasps of a box on a table: with extrinsic_min_force b, every table
    contact's normal force is at least b in the plan and at the ellipsoid's worst case (the
    minimum-force rows' margins), and the fingers' friction no longer carries the weight;
    without it the plans leave a corner below b on most grasps (the negative control). A
    bound that the fingers' max_force cannot meet raises PlanningError."""
    rng = np.random.default_rng(11)
    low, lifted, bounded_lift, drawn = 0, [], [], 0
    while len(lifted) < 40:
        drawn += 1
        contacts = _on_a_table(rng, int(rng.integers(2, 4)))
        try:  # a grasp may hold with no bound, or with it, or not at all
            free = plan_forces(contacts, min_force=1.5)
            plan = plan_forces(contacts, min_force=1.5, extrinsic_min_force=0.3)
        except PlanningError:
            continue
        table = np.einsum("ij,ij->i", plan.forces[-4:], contacts.normals[-4:])
        assert np.all(table >= 0.3 - 1e-9), table
        problem = RobustProblem.build(contacts, min_force=1.5, extrinsic_min_force=0.3)
        rows = (problem.constraints.family == MIN_FORCE) & ~contacts.is_finger[
            problem.constraints.contact]
        assert rows.sum() == 4 and np.all(problem.margins(plan.center)[rows] >= -1e-9)
        low += np.any(np.einsum("ij,ij->i", free.forces[-4:], contacts.normals[-4:]) < 0.3)
        lifted.append(free.forces[:-4, 2].sum())
        bounded_lift.append(plan.forces[:-4, 2].sum())
    assert low >= 30 and drawn < 200
    assert np.median(lifted) > 0.5 and np.median(bounded_lift) < 0.3 * np.median(lifted)
    with pytest.raises(PlanningError):
        plan_forces(_on_a_table(rng, 2), min_force=1.5, max_force=2.0, extrinsic_min_force=5.0)
    with pytest.raises(ValueError, match="extrinsic_min_force must be"):
        plan_forces(_on_a_table(rng, 2), extrinsic_min_force=-1.0)


def test_every_contact_set_field_survives_every_conversion():
    """ContactSet -> ContactTrajectory -> step, the planner's own conversion, and the
    batching of a list of sets keep every field (torque_tolerance included)."""
    positions, normals = moving_grasp_arrays(2)
    contacts = ContactSet(positions=positions[0], normals=normals[0], friction=[0.7, 0.8, 0.9],
                          is_finger=[True, True, True], sigma=[0.3, 0.4, 0.5], mass=0.25,
                          com=[0.001, -0.002, 0.003], gravity=[0.1, -0.2, -9.7],
                          torque_tolerance=0.005)
    fields = [name for cls in ContactSet.__mro__ for name in getattr(cls, "__slots__", ())]
    assert "torque_tolerance" in fields and len(fields) == 9
    trajectory = ContactTrajectory.from_contact_sets([contacts, contacts])
    for again in (trajectory.step(0), trajectory.step(1)):
        for name in fields:
            np.testing.assert_array_equal(getattr(again, name), getattr(contacts, name), name)
    assert trajectory.torque_tolerance == 0.005
    other = ContactSet(positions=positions[0], normals=normals[0], friction=[0.7, 0.8, 0.9],
                       sigma=[0.3, 0.4, 0.5], mass=0.25, torque_tolerance=0.0)
    with pytest.raises(ValueError, match="torque_tolerance"):
        ContactTrajectory.from_contact_sets([contacts, other])
    with pytest.raises(ValueError, match="at least one"):
        ContactTrajectory.from_contact_sets([])
    # A list of sets that differ only in torque_tolerance is planned as two runs, each
    # with its own tolerance.
    plans = plan_trajectory([contacts, other], errors="return")
    assert len(plans) == 2
    alone = [plan_forces(contacts), plan_forces(other)]
    for plan, want in zip(plans, alone):
        np.testing.assert_allclose(plan.forces, want.forces, atol=1e-12)
