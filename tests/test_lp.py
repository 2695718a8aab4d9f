"""The planner's LP layer against HiGHS: the warm-started simplex, the certificate that
every answer passes, and HiGHS deciding whatever the simplex cannot."""

import numpy as np
import pytest
from scipy.optimize import linprog

from geodex_drake.geometry import LPError, solve_lp
from geodex_drake.geometry import lp as lp_module
from geodex_drake.geometry.lp import check_basis


def random_lp(rng, d, m, feasible=True):
    G = rng.normal(size=(m, d))
    x_inside = rng.normal(size=d)
    h = G @ x_inside - rng.uniform(0.0, 1.0, m)  # x_inside is feasible
    if not feasible:  # add two contradicting rows
        a = rng.normal(size=d)
        G = np.vstack([G, a, -a])
        h = np.concatenate([h, [1.0, 0.0]])  # a.x >= 1 and a.x <= 0
    w = G.T @ rng.uniform(0.0, 1.0, len(h))  # a positive combination of rows: bounded
    return w, G, h


def highs(w, G, h):
    return linprog(w, A_ub=-G, b_ub=-h, bounds=[(None, None)] * len(w), method="highs")


def dual_feasible_start(rng, w, G, h):
    """The optimal basis of the same LP with other bounds: dual feasible for any h."""
    return solve_lp(w, G, h - rng.uniform(0, 1, len(h))).basis


def assert_optimal(result, w, G, h):
    reference = highs(w, G, h)
    assert result.status == "optimal" and reference.status == 0
    assert w @ result.x == pytest.approx(reference.fun, abs=1e-7)
    assert np.all(G @ result.x >= h - 1e-8)
    assert np.all(result.duals >= -1e-9)
    np.testing.assert_allclose(G[list(result.basis)] @ result.x, h[list(result.basis)], atol=1e-9)


@pytest.mark.parametrize("d", [1, 3, 6, 9])
def test_cold_and_warm_solves_match_highs_on_random_feasible_lps(d):
    rng = np.random.default_rng(d)
    solvers = set()
    for _ in range(30):
        w, G, h = random_lp(rng, d, 5 * d + 10)
        assert_optimal(solve_lp(w, G, h), w, G, h)
        warm = solve_lp(w, G, h, basis=dual_feasible_start(rng, w, G, h))
        assert_optimal(warm, w, G, h)
        solvers.add(warm.solver)
    assert "simplex" in solvers  # the warm starts did pivot


def test_reports_infeasible_and_unbounded():
    rng = np.random.default_rng(7)
    for _ in range(10):
        w, G, h = random_lp(rng, 3, 20, feasible=False)
        start = dual_feasible_start(rng, *random_lp(rng, 3, 22))
        assert solve_lp(w, G, h).status == "infeasible"
        assert solve_lp(w, G, h, basis=start).status == "infeasible"
        assert highs(w, G, h).status == 2
    G = np.eye(2)
    assert solve_lp(np.array([-1.0, 0.0]), G, np.zeros(2)).status == "unbounded"


def test_warm_start_from_the_optimal_basis_needs_no_pivot():
    rng = np.random.default_rng(3)
    w, G, h = random_lp(rng, 4, 40)
    cold = solve_lp(w, G, h)
    warm = solve_lp(w, G, h, basis=cold.basis)
    assert warm.pivots == 0 and warm.solver == "basis"
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-9)


@pytest.mark.parametrize("basis", [(0, 1, 2, 3), (5, 5, 6, 7), (-1, 2, 3, 4), (0, 1, 2), None])
def test_any_warm_start_gives_the_optimum(basis):
    rng = np.random.default_rng(11)
    w, G, h = random_lp(rng, 4, 40)
    result = solve_lp(w, G, h, basis=basis)
    assert w @ result.x == pytest.approx(highs(w, G, h).fun, abs=1e-8)


def test_a_warm_start_that_is_not_dual_feasible_pivots_from_the_fallback():
    """min x1 + 2 x2 s.t. x1 >= 0, x2 >= 0, x1 + x2 >= 1: optimum (1, 0). The basis
    {x1 >= 0, x1 + x2 >= 1} has a negative dual; the fallback {x1 >= 0, x2 >= 0} is dual
    feasible (not primal), and the dual simplex reaches the optimum from it. Without a
    fallback, HiGHS decides (the negative control)."""
    w, G, h = np.array([1.0, 2.0]), np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]), \
        np.array([0.0, 0.0, 1.0])
    result = solve_lp(w, G, h, basis=(0, 2), fallback_basis=(0, 1))
    assert result.solver == "simplex" and set(result.basis) == {1, 2}
    np.testing.assert_allclose(result.x, [1.0, 0.0], atol=1e-12)
    assert solve_lp(w, G, h, basis=(0, 2)).solver == "highs"


def test_degenerate_vertex():
    """Many rows through one vertex (a pyramid apex) must not cycle."""
    k = 12
    angles = 2 * np.pi * np.arange(k) / k
    G = np.column_stack([np.cos(angles), np.sin(angles), np.ones(k)])  # z >= -(cos, sin).xy
    h = np.zeros(k)
    for basis in (None, (0, 4, 8), (0, 1, 2)):
        result = solve_lp(np.array([0.0, 0.0, 1.0]), G, h, basis=basis)
        assert result.status == "optimal"
        assert result.x[2] == pytest.approx(0.0, abs=1e-12)


def test_a_wrong_simplex_answer_is_caught_and_highs_decides(monkeypatch):
    """The certificate, not the simplex, decides what is returned: a simplex that ends
    at a wrong basis, or claims infeasibility, leaves the answer to HiGHS."""
    rng = np.random.default_rng(21)
    w, G, h = random_lp(rng, 3, 30)
    start = dual_feasible_start(rng, w, G, h)
    right = solve_lp(w, G, h, basis=start)
    assert right.solver == "simplex"
    wrong_basis = next(b for b in ((0, 1, 2), (3, 4, 5), (6, 7, 8)) if set(b) != set(right.basis))
    garbage = np.eye(3)  # not the inverse of any of these bases
    for lie in [("optimal", list(wrong_basis), 1, garbage), ("unbounded", list(start), 1, garbage),
                (None, [], 9, garbage)]:
        monkeypatch.setattr(lp_module, "_simplex", lambda *args, lie=lie: lie)
        result = solve_lp(w, G, h, basis=start)
        assert result.solver == "highs"
        assert_optimal(result, w, G, h)
        np.testing.assert_allclose(result.x, right.x, atol=1e-7)
    # The right basis with a wrong inverse: the certificate's residuals refuse its x and
    # y, and a fresh inverse gives the certified optimum.
    monkeypatch.setattr(lp_module, "_simplex",
                        lambda *args: ("optimal", list(right.basis), 1, garbage))
    result = solve_lp(w, G, h, basis=start)
    assert result.solver == "simplex"
    np.testing.assert_allclose(result.x, right.x, atol=1e-9)


def test_highs_failures_raise_lp_error(monkeypatch):
    rng = np.random.default_rng(2)
    w, G, h = random_lp(rng, 3, 20)

    class Failed:
        status, message = 4, "numerical difficulties"

    monkeypatch.setattr(lp_module, "linprog", lambda *args, **kwargs: Failed())
    with pytest.raises(LPError, match="numerical difficulties"):
        solve_lp(w, G, h)
    reference = highs(w, G, h)

    class Wrong:  # an "optimum" that violates a row
        status, message = 0, ""
        x = reference.x - 10.0
        ineqlin = reference.ineqlin

    monkeypatch.setattr(lp_module, "linprog", lambda *args, **kwargs: Wrong())
    with pytest.raises(LPError, match="certificate"):
        solve_lp(w, G, h)


@pytest.mark.parametrize("d", [1, 2, 3, 4, 6])
def test_batched_check_equals_the_single_certificate(d):
    rng = np.random.default_rng(d)
    L = 25
    problems = [random_lp(rng, d, 4 * d + 6) for _ in range(L)]
    w = np.stack([p[0] for p in problems], axis=-1)
    G = np.stack([p[1] for p in problems], axis=-1)
    h = np.stack([p[2] for p in problems], axis=-1)
    basis = solve_lp(*problems[0]).basis
    tol = np.full(L, 1e-9 * 10)
    rows = list(basis)

    def slacks(x):
        return np.einsum("mdl,dl->ml", G, x) - h

    good, x, slack = check_basis(G[rows], h[rows], w, tol, slacks, basis)
    assert good[0] and not good.all()
    for k, (wk, Gk, hk) in enumerate(problems):
        warm = solve_lp(wk, Gk, hk, basis=basis, tolerance=1e-8)
        assert good[k] == (warm.solver == "basis"), k
        if good[k]:
            np.testing.assert_allclose(x[:, k], warm.x, atol=1e-10)
            np.testing.assert_allclose(slack[:, k], Gk @ warm.x - hk, atol=1e-10)
    singular = G.copy()
    singular[list(basis), :, 3] = 0.0
    with pytest.raises(np.linalg.LinAlgError):
        check_basis(singular[rows], h[rows], w, tol, slacks, basis)


@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_small_inverse_matches_numpy_and_raises_on_singular(d):
    rng = np.random.default_rng(d)
    for _ in range(20):
        M = rng.normal(size=(d, d))
        np.testing.assert_allclose(lp_module._inv(M), np.linalg.inv(M), rtol=1e-9, atol=1e-9)
    with pytest.raises(np.linalg.LinAlgError):
        lp_module._inv(np.zeros((d, d)))


@pytest.mark.parametrize("d", [3, 6])
def test_warm_started_simplex_does_not_depend_on_the_coordinates(d):
    """From a dual-feasible basis the simplex pivots alike in rotated coordinates:
    the same basis and point."""
    rng = np.random.default_rng(40 + d)
    for _ in range(20):
        w, G, h = random_lp(rng, d, 8 * d)
        Q, _ = np.linalg.qr(rng.normal(size=(d, d)))
        start = dual_feasible_start(rng, w, G, h)
        a = solve_lp(w, G, h, basis=start)
        b = solve_lp(Q.T @ w, G @ Q, h, basis=start)
        assert set(a.basis) == set(b.basis) and a.solver == b.solver
        np.testing.assert_allclose(Q @ b.x, a.x, atol=1e-9)
