"""The Planner object and the pieces that make one plan cheap: the rows kept per kind of
contact set, one configuration's problem built directly, the rows applied by their
pattern, the vectorised basis completion, the lazily computed cold start and its pivot
limit. Each is checked against the plain computation it replaces."""

import numpy as np
import pytest

from geodex_drake.geometry import ContactSet, ContactTrajectory, PlanningError, plan_forces
from geodex_drake.geometry import lp as lp_module
from geodex_drake.geometry.constraints import RowLayout
from geodex_drake.geometry.examples import SHAPES, moving_ring_grasp_arrays, random_grasp
from geodex_drake.geometry.planning import Planner
from geodex_drake.geometry.problems import ProblemRows, RobustProblems

OBJECT = dict(mass=0.3, friction=0.9, sigma=0.5)


def grasps(count, seed=0):
    rng = np.random.default_rng(seed)
    return [random_grasp(rng, num_fingers=3 + k % 3, shape=SHAPES[k % 3], com_offset=0.3,
                         gravity_tilt=0.6, **OBJECT) for k in range(count)]


def test_a_planner_keeps_one_row_set_per_kind_of_contacts():
    planner = Planner(min_force=0.5, edges=12)
    a, b = grasps(2)  # 3 and 4 fingers
    moved = ContactSet(positions=a.positions + 0.001, normals=a.normals, **OBJECT)
    slippery = ContactSet(positions=a.positions, normals=a.normals, mass=0.3, friction=0.5,
                          sigma=0.5)
    assert planner.rows(a) is planner.rows(moved)      # the same kind at another place
    assert planner.rows(a) is not planner.rows(b)      # another number of contacts
    assert planner.rows(a) is not planner.rows(slippery)  # another friction


@pytest.mark.parametrize("options, named", [
    (dict(min_force=-1.0), "min_force"), (dict(edges=2), "edges"),
    (dict(max_force=0.1), "max_force"), (dict(confidence=1.5), "confidence"),
    (dict(objective="fast"), "objective"), (dict(extrinsic_min_force=-1), "extrinsic_min_force"),
    (dict(contact_uncertainty={"normals": 0.1}), "contact_uncertainty")])
def test_a_planner_refuses_bad_options_by_name(options, named):
    with pytest.raises(ValueError, match=named):
        Planner(**options)


def test_plan_forces_keeps_a_planner_per_set_of_options_shapes_included():
    """A scalar contact uncertainty and a one-element array are other options: a 3-contact
    set takes the scalar and refuses the array (ValueError naming the field), whatever was
    planned before."""
    contacts = grasps(1)[0]
    plan_forces(contacts, contact_uncertainty=dict(position=0.001))
    with pytest.raises(ValueError, match="contact_uncertainty.position"):
        plan_forces(contacts, contact_uncertainty=dict(position=[0.001]))


def test_plan_forces_and_the_planner_give_the_same_plans():
    planner = Planner(min_force=0.5, edges=12)
    for contacts in grasps(12):
        try:
            expected = plan_forces(contacts, min_force=0.5, edges=12)
        except PlanningError:
            with pytest.raises(PlanningError):
                planner.plan(contacts)
            continue
        plan = planner.plan(contacts)
        np.testing.assert_allclose(plan.forces, expected.forces, atol=1e-9)
        assert plan.active_rows == expected.active_rows


def test_one_configuration_s_problem_is_the_trajectory_s_first_step():
    """ProblemRows.problem (Planner.plan's path) and RobustProblems (the trajectories')
    build the same LP: the same rows and bounds in the same FE-plane, to rounding."""
    for contacts in grasps(9):
        rows = ProblemRows(contacts, min_force=0.5, edges=12, max_force=20.0)
        one = rows.problem(contacts)
        step = RobustProblems(ContactTrajectory.from_contact_sets([contacts]),
                              rows=rows).problem(0)
        for name in ("C_fe", "h", "cost", "row_norms", "normals"):
            np.testing.assert_allclose(getattr(one, name), getattr(step, name), atol=1e-12,
                                       err_msg=name)
        np.testing.assert_allclose(one.plane.B, step.plane.B, atol=1e-12)
        np.testing.assert_allclose(one.ellipsoid.E, step.ellipsoid.E, atol=1e-12)
        np.testing.assert_allclose(one.constraints.directions, step.constraints.directions,
                                   atol=1e-15)


def test_rows_applied_by_their_pattern_equal_the_dense_product():
    rng = np.random.default_rng(3)
    contacts = ContactSet(positions=rng.normal(size=(5, 3)), normals=rng.normal(size=(5, 3)),
                          friction=[0.9, 0.8, 0.7, 0.6, 0.5],
                          is_finger=[True, True, True, False, False], sigma=0.5)
    for options in (dict(), dict(max_force=10.0), dict(extrinsic_min_force=0.2)):
        layout = RowLayout.build(contacts, min_force=0.5, edges=7, **options)
        dense = np.zeros((layout.num_rows, 15))
        dense[np.arange(layout.num_rows)[:, None], 3 * layout.contact[:, None] + np.arange(3)] \
            = layout.K
        X = rng.normal(size=(5, 3, 4, 2))
        np.testing.assert_allclose(layout.apply(X), (dense @ X.reshape(15, -1)).reshape(-1, 4, 2),
                                   atol=1e-14)


def sequential_completion(G, rows, candidates):
    """The completion one candidate at a time, in order (the reference)."""
    rows = list(rows)
    for r in candidates:
        if len(rows) == G.shape[1]:
            break
        if np.linalg.matrix_rank(G[rows + [r]], tol=1e-9) == len(rows) + 1:
            rows.append(int(r))
    return rows if len(rows) == G.shape[1] else None


@pytest.mark.parametrize("d", [3, 6, 9])
def test_basis_completion_takes_the_first_rows_that_add_to_the_span(d):
    rng = np.random.default_rng(d)
    for _ in range(10):
        G = rng.normal(size=(4 * d, d))
        G[1] = 2.0 * G[0]                     # dependent rows must be skipped
        G[d + 2] = G[2] + G[3]
        candidates = rng.permutation(np.arange(1, 4 * d))
        expected = sequential_completion(G, [0], candidates)
        assert lp_module.complete_basis(G, [0], candidates) == expected
    flat = np.zeros((6, 3))
    flat[:, 0] = 1.0
    assert lp_module.complete_basis(flat, [], range(6)) is None  # rank 1: no basis


def test_the_cold_start_is_made_only_when_the_warm_start_fails():
    contacts = grasps(1)[0]
    problem = ProblemRows(contacts, min_force=0.5).problem(contacts)
    optimum = lp_module.solve_lp(problem.cost, problem.C_fe, problem.h)
    calls = []

    def cold_start():
        calls.append(1)
        return ProblemRows(contacts, min_force=0.5).default_start(problem.C_fe)

    warm = lp_module.solve_lp(problem.cost, problem.C_fe, problem.h, basis=optimum.basis,
                              fallback_basis=cold_start)
    assert warm.solver == "basis" and calls == []
    cold = lp_module.solve_lp(problem.cost, problem.C_fe, problem.h, fallback_basis=cold_start)
    assert calls == [1] and cold.solver == "simplex"
    np.testing.assert_allclose(cold.x, optimum.x, atol=1e-9)


def test_a_cold_start_over_its_pivot_limit_goes_to_highs(monkeypatch):
    contacts = grasps(1)[0]
    rows = ProblemRows(contacts, min_force=0.5)
    problem = rows.problem(contacts)
    start = rows.default_start(problem.C_fe)
    free = lp_module.solve_lp(problem.cost, problem.C_fe, problem.h, fallback_basis=start)
    assert free.solver == "simplex" and free.pivots > 0
    monkeypatch.setattr(lp_module, "cold_pivot_limit", lambda dimension: free.pivots - 1)
    capped = lp_module.solve_lp(problem.cost, problem.C_fe, problem.h, fallback_basis=start)
    assert capped.solver == "highs"
    np.testing.assert_allclose(capped.x, free.x, atol=1e-7)


def test_many_contacts_plan_as_the_highs_optimum():
    """The 16-contact ring (42 variables, where the cold simplex once stalled): every
    step's plan is optimal, its total normal force HiGHS's to within 1e-7 N."""
    positions, normals = moving_ring_grasp_arrays(12, 16)
    trajectory = ContactTrajectory(positions=positions, normals=normals, **OBJECT)
    planner = Planner(min_force=0.5, edges=12)
    plans = planner.plan_trajectory_arrays(trajectory)
    problems = planner.problems(trajectory)
    assert plans.ok.all()
    for t in range(len(trajectory)):
        cost, C_fe, h = problems.lp(t)
        reference = lp_module._highs(cost, C_fe, h, 1e-7)
        assert cost @ plans[t].center == pytest.approx(cost @ reference.x, abs=1e-7)
        assert plans.min_margin[t] >= -1e-9
