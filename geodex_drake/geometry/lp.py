"""The planner's linear programs, solved fast where that is safe and by HiGHS elsewhere.

    minimise w^T x  subject to  G x >= h,   x in R^d (free), d small.

Every answer is certified against its own problem before it is returned:

- a basis (d rows of G) is optimal when its vertex x (G_B x = h_B) satisfies every
  row and its duals y (G_B^T y = w) are >= 0: then w^T x = y^T h_B <= w^T x' for every
  feasible x' (weak duality). `check_basis` tests this on a run of problems at once;
  it is how a trajectory carries the previous step's rows over, and usually no
  solve is needed at all;
- from a basis that is dual feasible (y >= 0) but not primal feasible, which is what
  the previous step's rows are after a small change, a few dual-simplex pivots
  (`_simplex`, on the dual max h^T y s.t. G^T y = w, y >= 0) reach the optimum; the
  final basis is certified again. Where the previous rows are not dual feasible either
  (the problem moved further), the pivots start from a fallback basis that is dual
  feasible (the planner's minimum-force rows), for at most `cold_pivot_limit` pivots;
- everything else (no dual-feasible start, a stalled or singular pivot, a cold start
  over its pivot limit, a claim of infeasibility, a basis that fails its certificate)
  is decided by HiGHS (scipy.optimize.linprog), whose optimum is certified by its own
  duals.

The hand-written simplex keeps its place for speed: HiGHS through scipy costs about
1.5 ms a call, several times a few pivots' cost here (docs/notes/planner_speed.md has
the measurements).
It never decides infeasibility and never returns an answer that is not certified.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from scipy.optimize import linprog

OPTIMAL, INFEASIBLE, UNBOUNDED = "optimal", "infeasible", "unbounded"

# Reduced costs within this (relative) of the steepest count as equal in Dantzig's rule.
_TIE = 1e-9
# The simplex rebuilds its tableau from a fresh basis inverse every this many pivots.
_REFACTOR = 16
# After this many degenerate pivots in a row per variable, the simplex switches to
# Bland's rule (which cannot cycle, but from a degenerate start takes 3-10 times the
# pivots at d = 30-42 when it starts after d of them).
_BLAND_AFTER = 10
# The tolerance (relative to the problem's scale) that HiGHS's answers are certified
# to: its own primal and dual feasibility tolerances are 1e-7.
_HIGHS_TOLERANCE = 1e-7


class LPError(ArithmeticError):
    """HiGHS could not decide the LP, or its answer failed its certificate."""


@dc.dataclass(frozen=True)
class LPResult:
    status: str              # OPTIMAL, INFEASIBLE (no x satisfies G x >= h) or UNBOUNDED
    x: np.ndarray | None     # the optimum (d,), when OPTIMAL
    basis: tuple | None      # d row indices of G active at x, with duals y >= 0
    duals: np.ndarray | None  # y_B >= 0 for the basis rows
    pivots: int              # dual-simplex pivots made (0: the start was optimal)
    solver: str = "basis"    # "basis" (certified start), "simplex" or "highs"


def lp_tolerance(w, h, tolerance: float = 1e-9):
    """The absolute tolerance of an LP's certificate: `tolerance` times its scale,
    max(1, |h|, |w|) (batched over a last axis when w is (d, L) and h (m, L))."""
    if np.ndim(h) == 1:  # one LP: Python floats (this is on every solve's path)
        return tolerance * max(float(abs(h).max()), float(abs(w).max()), 1.0)
    scale = np.maximum(np.maximum(abs(h).max(axis=0), abs(w).max(axis=0)), 1.0)
    return tolerance * scale


def solve_lp(w, G, h, *, basis=None, fallback_basis=None,
             tolerance: float = 1e-9) -> LPResult:
    """Solves min w^T x s.t. G x >= h; `basis` (d row indices) warm-starts it. Where
    `basis` is not dual feasible (a warm start after the problem moved too far), the dual
    simplex starts from `fallback_basis` instead (rows, or a function of no arguments
    that returns them or None, called only then), if dual feasible (e.g. the planner's
    minimum-force rows), before HiGHS is asked. From the fallback, a cold start whose
    duals are 0 on most of its rows, the simplex stalls on large problems, so it gets
    at most `cold_pivot_limit(d)` pivots before HiGHS decides.

    Returns a certified LPResult; raises LPError if HiGHS cannot decide."""
    w, G, h = (np.asarray(a, dtype=float) for a in (w, G, h))
    tol = float(lp_tolerance(w, h, tolerance))
    for start, max_pivots in ((basis, None), (fallback_basis, cold_pivot_limit(G.shape[1]))):
        if callable(start):
            start = start()
        if not _is_basis(start, G.shape):
            continue
        start = [int(i) for i in start]
        G_B_inv = _basis_inverse(G, start)
        if G_B_inv is None:
            continue
        x, y = G_B_inv @ h[start], w @ G_B_inv
        if _certificate_holds(G, h, x, y, start, tol):
            return LPResult(OPTIMAL, x, tuple(start), y, 0)
        if y.min() >= -tol:  # dual feasible: pivot from it
            result = _dual_simplex(w, G, h, start, tol, max_pivots, G_B_inv)
            if result is not None:
                return result
            break  # a stall, or a claim of infeasibility: HiGHS decides
    return _highs(w, G, h, tol / tolerance * _HIGHS_TOLERANCE)


def cold_pivot_limit(dimension: int) -> int:
    """The most pivots the simplex makes from a cold start in `dimension` variables
    before HiGHS decides: a few per variable (from the minimum-force rows the scaling
    benchmark's grasps take 12-136 pivots at d = 12-42; docs/notes/planner_speed.md)."""
    return 4 * dimension + 20


def _dual_simplex(w, G, h, start, tol, max_pivots=None, G_B_inv=None) -> LPResult | None:
    """The certified optimum reached by the simplex on the dual from a dual-feasible
    basis (G_B_inv: its inverse, if known), or None where HiGHS must decide (stalled,
    singular, no optimum, or not reached within max_pivots). The final basis's x and y
    come from the simplex's updated inverse, with their residuals in the certificate;
    where that fails, from a fresh inverse."""
    try:
        status, final, pivots, G_B_inv = _simplex(G, w, h, start, tol, max_pivots, G_B_inv)
    except np.linalg.LinAlgError:
        return None
    if status != OPTIMAL:  # the dual looks unbounded (primal infeasible), or stalled
        return None
    x, y = G_B_inv @ h[final], w @ G_B_inv
    if not _certificate_holds(G, h, x, y, final, tol, w):
        G_B_inv = _basis_inverse(G, final)
        if G_B_inv is None:
            return None
        x, y = G_B_inv @ h[final], w @ G_B_inv
        if not _certificate_holds(G, h, x, y, final, tol):
            return None
    return LPResult(OPTIMAL, x, tuple(int(i) for i in final), y, pivots, "simplex")


def _basis_inverse(G, rows):
    """G_B^-1 of basis `rows`, or None if G_B is exactly singular."""
    try:
        return _inv(G[rows])
    except np.linalg.LinAlgError:
        return None


def _certificate_holds(G, h, x, y, rows, tol, w=None) -> bool:
    """The optimality certificate of a basis (the module docstring): x satisfies every
    row, the basis rows with equality, and y >= 0, to within tol (False for NaN); with
    w given (x and y not from a fresh inverse), also G_B^T y = w to within tol."""
    slack = G @ x - h  # min and max of NaN are NaN, which fails every comparison
    holds = slack.min() >= -tol and abs(slack[rows]).max() <= tol and y.min() >= -tol
    if holds and w is not None:
        holds = abs(y @ G[rows] - w).max() <= tol
    return bool(holds)


def check_basis(G_B, h_B, w, tol, slacks, rows):
    """`_certificate_holds` for one LP basis on a run of L problems at once.

    G_B (d, d, L) the basis rows of each problem, h_B (d, L) their bounds, w (d, L),
    tol (L,), step axis last; slacks: a function of the vertices x (d, L) that returns
    every row's slack G x - h (m, L) (so G itself need not be stored); rows: the basis
    row indices. The basis is optimal where its vertex x (G_B x = h_B) satisfies every
    row (the basis rows with equality) and its duals y (G_B^T y = w) are >= 0, all to
    within tol, with every value finite.
    Returns (good (L,) bool, x (d, L), slack (m, L) = G x - h).
    Raises LinAlgError if a basis matrix is exactly singular.
    """
    if len(G_B) == 3:
        cof, det = _inverse_parts(G_B)
        if not np.all(det):
            raise np.linalg.LinAlgError("Singular matrix")
        inverse_det = 1.0 / det
        x = np.einsum("jil,jl->il", cof, h_B) * inverse_det
        y = np.einsum("ijl,jl->il", cof, w) * inverse_det
    else:
        inverse = np.linalg.inv(np.moveaxis(G_B, -1, 0))        # (L, d, d)
        x = np.einsum("lij,jl->il", inverse, h_B)
        y = np.einsum("lji,jl->il", inverse, w)
    slack = slacks(x)
    # Comparisons with NaN are False, so a non-finite x or y is never good.
    good = (y >= -tol).all(axis=0) & (slack >= -tol).all(axis=0) & \
        (np.abs(slack[np.asarray(rows)]) <= tol).all(axis=0)
    return good, x, slack


def _is_basis(basis, shape) -> bool:
    """True for d distinct row indices of an (m x d) matrix."""
    m, d = shape
    return (basis is not None and len(basis) == d and len(set(basis)) == d
            and all(0 <= int(i) < m for i in basis))


def _simplex(G, w, h, basis, tol, max_pivots=None, G_B_inv=None):
    """The revised simplex on the dual, max h^T y s.t. G^T y = w, y >= 0, from a dual
    feasible basis (d rows of G), worked in G's rows: at basis B the primal vertex is
    x = G_B^-1 h_B, the duals are y_B = w G_B^-1, and the dual's reduced costs are the
    primal slacks G x - h. A negative slack enters; the ratio test on y_B picks the row
    that leaves.

    It keeps the tableau T = G G_B^-1 (each row in terms of the basis rows), the slacks,
    G_B^-1 and x in one array [[T, slack], [G_B^-1, x]], which one rank-one update per
    pivot keeps current (O(m d)); it is rebuilt every _REFACTOR pivots, and its caller
    certifies the final basis with the residuals of its x and y. The entering row is
    the one most violated per unit length of its tableau row (dual steepest edge:
    from the minimum-force rows it takes 99 pivots at d = 42 where the most negative
    slack takes 1588, docs/notes/planner_speed.md), the first of those equal to
    rounding (so that two computations of the same problem in rotated coordinates,
    whose tableaus are the same, pivot alike); Bland's rule after _BLAND_AFTER * d
    degenerate pivots in a row prevents cycling.
    G_B_inv: the start's inverse, if known. Returns (status, basis, pivots, the final
    basis's inverse, updated); status None if it did not finish.
    """
    m, d = G.shape
    basis = list(basis)
    max_pivots = max_pivots or 50 * (m + d)
    degenerate_run = 0
    for pivot in range(max_pivots):
        if pivot % _REFACTOR == 0:
            if pivot or G_B_inv is None:
                G_B_inv = _inv(G[basis])
            x = G_B_inv @ h[basis]
            tableau = np.empty((m + d, d + 1))
            np.matmul(G, G_B_inv, out=tableau[:m, :d])
            np.subtract(G @ x, h, out=tableau[:m, d])
            tableau[m:, :d], tableau[m:, d] = G_B_inv, x
            T, slack = tableau[:m, :d], tableau[:m, d]
            y = (w @ G_B_inv).tolist()
        lowest = int(slack.argmin())
        if not slack[lowest] < -tol:  # basis rows' slacks are 0 to rounding
            return OPTIMAL, basis, pivot, tableau[m:, :d]
        if degenerate_run > _BLAND_AFTER * d:  # Bland's rule: lowest index enters
            entering = int((slack < -tol).argmax())
        else:
            score = slack / np.sqrt(np.einsum("ij,ij->i", T, T))
            best = float(score.min())
            entering = int((score <= best + _TIE * max(1.0, -best)).argmax())
        # The ratio test, on Python floats (d is small).
        row = tableau[entering].copy()      # [r, slack_e]: r = G[entering] G_B^-1
        direction = row[:d].tolist()
        threshold = 1e-12 * max(1.0, max(map(abs, direction)))
        ratios = [max(yi, 0.0) / v if v > threshold else np.inf for yi, v in zip(y, direction)]
        step = min(ratios)
        if step == np.inf:
            return UNBOUNDED, basis, pivot, tableau[m:, :d]
        ties = [i for i, ratio in enumerate(ratios) if ratio <= step + 1e-12]
        leaving = min(ties, key=basis.__getitem__)  # Bland's tie-break
        degenerate_run = degenerate_run + 1 if step <= tol else 0
        # Row l of G_B becomes G[entering]: G_B'^-1 = G_B^-1 - G_B^-1[:, l] (r - e_l) / r_l
        # (and T' the same with T), and the vertex moves along the edge that frees row l
        # until row e is tight: x' = x - slack_e G_B^-1[:, l] / r_l (and the slacks alike).
        basis[leaving] = entering
        r_l = direction[leaving]
        row[leaving] -= 1.0
        tableau -= np.multiply.outer(tableau[:, leaving] / r_l, row)
        ratio = y[leaving] / r_l
        y = [yi - ratio * v for yi, v in zip(y, direction)]
        y[leaving] = ratio
    return None, basis, max_pivots, tableau[m:, :d]


def _inv(M) -> np.ndarray:
    """The inverse of a small square matrix; LinAlgError if it is exactly singular.
    Closed form up to 3 x 3 (numpy's inv costs about 10 us a call in overhead)."""
    d = M.shape[0]
    if d > 3:
        return np.linalg.inv(M)
    if d == 1:
        a = float(M[0, 0])
        if a == 0.0:
            raise np.linalg.LinAlgError("Singular matrix")
        return np.array([[1.0 / a]])
    if d == 2:
        (a, b), (c, e) = M.tolist()
        det = a * e - b * c
        if det == 0.0:
            raise np.linalg.LinAlgError("Singular matrix")
        return np.array([[e / det, -b / det], [-c / det, a / det]])
    (a, b, c), (e, f, g), (p, q, r) = M.tolist()
    m00, m01, m02 = f * r - g * q, g * p - e * r, e * q - f * p
    det = a * m00 + b * m01 + c * m02
    if det == 0.0 or det != det:
        raise np.linalg.LinAlgError("Singular matrix")
    s = 1.0 / det
    return np.array([m00 * s, (c * q - b * r) * s, (b * g - c * f) * s,
                     m01 * s, (a * r - c * p) * s, (c * e - a * g) * s,
                     m02 * s, (b * p - a * q) * s, (a * f - b * e) * s]).reshape(3, 3)


def _inverse_parts(A):
    """(cofactors, det) of stacked 3 x 3 matrices A (3, 3, L): inv = cof^T / det."""
    i1, i2 = [1, 2, 0], [2, 0, 1]
    A1, A2 = A[i1], A[i2]
    cof = A1[:, i1] * A2[:, i2] - A1[:, i2] * A2[:, i1]
    det = np.einsum("jl,jl->l", A[0], cof[0])
    return cof, det


def _highs(w, G, h, tol) -> LPResult:
    """HiGHS's answer, its optimum certified by its duals (primal and dual feasibility
    and the duality gap, to `tol`); LPError if it cannot decide or fails that."""
    result = linprog(w, A_ub=-G, b_ub=-h, bounds=[(None, None)] * len(w), method="highs")
    if result.status == 2:
        return LPResult(INFEASIBLE, None, None, None, 0, "highs")
    if result.status == 3:
        return LPResult(UNBOUNDED, None, None, None, 0, "highs")
    if result.status != 0:
        raise LPError(f"HiGHS could not solve the LP: {result.message}")
    x, y = result.x, -result.ineqlin.marginals
    slack = G @ x - h
    gap = abs(w @ x - h @ y)
    if not (np.all(slack >= -tol) and np.all(y >= -tol)
            and np.max(np.abs(G.T @ y - w)) <= tol and gap <= tol * max(1.0, abs(w @ x))):
        raise LPError(f"HiGHS's optimum fails its certificate (worst slack {slack.min():.3g}, "
                      f"duality gap {gap:.3g})")
    tight = np.flatnonzero(np.abs(slack) <= tol)
    rows = complete_basis(G, [], tight[np.argsort(-y[tight], kind="stable")])
    G_B_inv = None if rows is None else _basis_inverse(G, rows)
    if G_B_inv is not None:
        x_B, y_B = G_B_inv @ h[rows], w @ G_B_inv
        if _certificate_holds(G, h, x_B, y_B, rows, tol):
            return LPResult(OPTIMAL, x_B, tuple(rows), y_B, 0, "highs")
    return LPResult(OPTIMAL, x, None, None, 0, "highs")  # not at a vertex


def complete_basis(G, rows, candidates) -> list | None:
    """`rows` of G (assumed independent) completed to a basis, d independent rows, by
    the first of `candidates` that add to their span; None if they do not reach d.
    (Gram-Schmidt on every candidate at once: a candidate's residual against the span
    only shrinks as the span grows, so the first candidate whose residual is still
    significant is the one a pass through them in order would take next.)"""
    d = G.shape[1]
    rows = [int(r) for r in rows]
    if len(rows) == d:
        return rows
    candidates = np.asarray(candidates, dtype=int)
    residuals = G[candidates]
    significant = 1e-6 * np.linalg.norm(residuals, axis=1)
    if rows:
        Q = np.linalg.qr(G[rows].T)[0]
        residuals = residuals - (residuals @ Q) @ Q.T
    while len(rows) < d:
        norms = np.sqrt(np.einsum("ij,ij->i", residuals, residuals))
        added = norms > significant
        first = int(added.argmax())
        if not added[first]:
            return None
        rows.append(int(candidates[first]))
        q = residuals[first] / norms[first]
        residuals = residuals - np.multiply.outer(residuals @ q, q)
    return rows
