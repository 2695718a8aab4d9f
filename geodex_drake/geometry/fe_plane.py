"""The force-equilibrium plane (paper Definition 2, Proposition 1).

Every contact force vector f in R^{3n} that balances gravity satisfies A^T f = -g.
These forces form an affine subspace, the FE-plane, f = B x + f0, where the
columns of B (3n x d) are an orthonormal basis of null(A^T) and
f0 = pinv(A^T)(-g) is the particular solution of least norm. x in R^d are the
FE-coordinates. Because f0 lies in range(A), B^T f0 = 0 and
||f||^2 = ||x||^2 + ||f0||^2.

B is unique only up to a rotation of R^d: FE-coordinates from two different
FEPlane objects are not comparable. Compare forces, or constraint rows. There is
one construction, `fe_plane_groups`, so every planner sees the same B:

- a configuration of n >= 3 contacts that is certified full rank gets its plane in
  closed form, from one 3-column QR per step (batched; see `_closed_form`);
- the others (two contacts, contacts on or near one line) get it from the SVD of
  A^T, which is rank-aware and reports the configurations that cannot balance the
  weight (`DegenerateContactsError`).
"""

from __future__ import annotations

import dataclasses as dc
import functools

import numpy as np
from scipy.linalg import lapack

from geodex_drake.geometry.contacts import skew

# Singular values below this fraction of the largest one count as zero.
RANK_TOLERANCE = 1e-9
# The SVD weighs the force rows of A^T this much more than the torque rows [1/m], so
# that a least-squares f0 balances the weight's force exactly and leaves any residual
# in the torque that point contacts cannot carry. null(A^T) does not change.
FORCE_ROW_WEIGHT = 1e4
_GEQRF, _ORGQR = lapack.dgeqrf, lapack.dorgqr
# A step is built in closed form only if it is full rank for the SVD with this
# margin (the SVD's singular values are good to about 1e-16 of the largest).
_CERTIFY_MARGIN = 10.0


class DegenerateContactsError(ValueError):
    """No contact forces at these contacts can balance the object's weight."""


@dc.dataclass(frozen=True, eq=False)
class FEPlane:
    """The FE-plane of a contact set: f = B x + f0.

    Attributes:
        B: (3n, d) orthonormal basis of the plane's directions (P_fe = B^T).
        f0: (3n,) the least-norm equilibrium force [N].
        rank: rank of A^T (6 for a generic grasp of 3 or more contacts, 5 for 2).
    """

    B: np.ndarray
    f0: np.ndarray
    rank: int

    @classmethod
    def from_contacts(cls, contacts) -> "FEPlane":
        """The FE-plane of a ContactSet; raises DegenerateContactsError if no
        contact forces balance the weight."""
        if contacts.num_contacts >= 3:  # fe_plane_groups' closed form, without its grouping
            B, f0, certified = _closed_form(contacts.positions[None], contacts.com[None],
                                            contacts.gravity[None], contacts.mass)
            if certified[0]:
                return cls(B=B[:, :, 0], f0=f0[:, 0], rank=6)
        groups, errors = fe_plane_groups(contacts)
        if errors:
            raise errors[0]
        (_, B, f0), = groups.values()
        return cls(B=B[:, :, 0], f0=f0[:, 0], rank=B.shape[0] - B.shape[1])

    @property
    def dimension(self) -> int:
        """d_fe = 3n - rank(A^T)."""
        return self.B.shape[1]

    def project(self, f) -> np.ndarray:
        """FE-coordinates of the point of the plane nearest to f: x = B^T (f - f0)."""
        return self.B.T @ (np.ravel(f) - self.f0)

    def nearest(self, f) -> np.ndarray:
        """The point of the plane nearest to f, B B^T (f - f0) + f0 (eq. 5's map)."""
        return self.lift(self.project(f))

    def lift(self, x) -> np.ndarray:
        """The stacked force f = B x + f0 in R^{3n} [N]."""
        return self.B @ x + self.f0


def fe_plane_groups(contacts) -> tuple[dict, dict]:
    """The FE-planes of every step of a ContactTrajectory (a ContactSet is one step).

    Returns ({d: (steps (L,), B (3n, d, L), f0 (3n, L))}, {step: DegenerateContactsError}):
    the steps grouped by their plane's dimension d, in order, with the step axis last
    (so that numpy's loops run along it), and the steps whose contacts cannot balance
    the weight.
    """
    positions = np.asarray(contacts.positions)
    batched = positions.ndim == 3
    positions = positions if batched else positions[None]
    T, n, _ = positions.shape
    com, gravity = np.atleast_2d(contacts.com), np.atleast_2d(contacts.gravity)  # (T or 1, 3)
    groups, errors = {}, {}
    if n >= 3:
        B, f0, certified = _closed_form(positions, com, gravity, contacts.mass)
        rest = np.flatnonzero(~certified)
    else:
        B = f0 = None
        certified = np.zeros(T, dtype=bool)
        rest = np.arange(T)
    extra = {}
    if rest.size:
        A_T = contacts.equilibrium_matrix()
        A_T = A_T[rest] if batched else A_T[None]
        g = np.broadcast_to(contacts.gravity_wrench, (T, 6))[rest]
        for step, plane in zip(rest, _svd_planes(A_T, g, contacts.torque_tolerance)):
            if isinstance(plane, DegenerateContactsError):
                errors[int(step)] = plane
            elif B is not None and plane.dimension == B.shape[1]:
                B[:, :, step], f0[:, step] = plane.B, plane.f0
                certified[step] = True
            else:
                extra.setdefault(plane.dimension, []).append((int(step), plane))
    if B is not None and certified.any():
        steps = np.flatnonzero(certified)
        groups[B.shape[1]] = (steps, B, f0) if steps.size == T else \
            (steps, B[:, :, steps], f0[:, steps])
    for dimension, items in extra.items():
        groups[dimension] = (np.array([s for s, _ in items]),
                             np.stack([p.B for _, p in items], axis=-1),
                             np.stack([p.f0 for _, p in items], axis=-1))
    return dict(sorted(groups.items())), errors


def _svd_planes(A_T: np.ndarray, g: np.ndarray, torque_tolerance: float) -> list:
    """The FE-planes of T configurations (A_T (T, 6, 3n), g (T, 6)) by one batched SVD:
    one FEPlane per step, or a DegenerateContactsError in the place of a step whose
    least-squares force leaves a net force, or a net torque above `torque_tolerance`
    [N*m] (ContactSet.torque_tolerance). Within the tolerance, f0 is the least-squares
    force, which balances the weight up to a torque the point contacts cannot carry."""
    weights = np.r_[np.full(3, FORCE_ROW_WEIGHT), np.ones(3)]
    U, s, Vt = np.linalg.svd(A_T * weights[:, None])
    ranks = np.sum(s > RANK_TOLERANCE * s[:, :1], axis=1)
    planes = [None] * len(A_T)
    for rank in np.unique(ranks):  # almost always one group
        steps = np.flatnonzero(ranks == rank)
        U_r, s_r, V_r = U[steps, :, :rank], s[steps, :rank], Vt[steps, :rank]
        coefficients = np.einsum("tij,ti->tj", U_r, -g[steps] * weights) / s_r
        f0 = np.einsum("tjk,tj->tk", V_r, coefficients)
        wrench = np.einsum("tij,tj->ti", A_T[steps], f0) + g[steps]
        force_residual = np.linalg.norm(wrench[:, :3], axis=1)
        torque_residual = np.linalg.norm(wrench[:, 3:], axis=1)
        bases = np.swapaxes(Vt[steps, rank:], 1, 2)
        for k, step in enumerate(steps):
            exact = 1e-9 * max(1.0, float(np.linalg.norm(g[step])))
            if force_residual[k] > exact or torque_residual[k] > exact + torque_tolerance:
                residual = np.hypot(force_residual[k], torque_residual[k])
                planes[step] = DegenerateContactsError(
                    f"no contact forces at these {A_T.shape[2] // 3} contacts balance the "
                    f"object's weight (rank of A^T is {rank}; the best least-squares force "
                    f"leaves a net wrench of {residual:.3g}): point contacts on one line "
                    f"cannot resist a torque about that line, so with two contacts the COM "
                    f"must lie in the plane through both contact points along gravity")
            else:
                planes[step] = FEPlane(B=bases[k], f0=f0[k], rank=int(rank))
    return planes


@functools.lru_cache(maxsize=64)
def _helmert(n: int) -> np.ndarray:
    """An orthogonal n x n matrix whose first row is 1/sqrt(n) (read-only)."""
    H = np.zeros((n, n))
    H[0] = 1.0 / np.sqrt(n)
    for j in range(1, n):
        H[j, :j] = 1.0 / np.sqrt(j * (j + 1))
        H[j, j] = -j / np.sqrt(j * (j + 1))
    H.setflags(write=False)
    return H


def _closed_form(positions, com, gravity, mass):
    """Closed-form FE-planes of L configurations of n >= 3 contacts.

    - Shift the torque equation to the contacts' centroid pbar: with p'_i = p_i - pbar
      and c' = pbar - com, A^T f = -g reads  sum f_i = -m gravity  and
      sum p'_i x f_i = m c' x gravity.
    - In an orthonormal basis of R^n whose first vector is 1/sqrt(n) (a Helmert
      matrix H), g_0 = sum f_i / sqrt(n) takes the first equation alone, and the
      torque equation acts on the rest, g_1..g_{n-1}, through
      W^T = [skew(q_1) ... skew(q_{n-1})] with q_j = sum_i H[j, i] p'_i
      (W^T W = J, the contacts' second-moment tensor about pbar).
    - One 3-column Householder QR of W (M x 3, M = 3(n-1); LAPACK, batched over the
      steps) gives both the orthonormal complement of range(W), which is the basis B
      (lifted back through H), and f0 = H^T [-m gravity / sqrt(n); Q_W R^-T (m c' x
      gravity)], the least-norm force.

    A step is certified when it is full rank for the SVD of `_svd_planes` with
    _CERTIFY_MARGIN to spare: with J = R^T R, lambda_min(J) >= det(J) / c2(J) (c2 the
    sum of the principal 2 x 2 minors) bounds A^T's smallest singular value from below.

    Args: positions (L, n, 3), com and gravity (L, 3) or (1, 3), mass.
    Returns (B (3n, d, L), f0 (3n, L), certified (L,) bool), d = 3n - 6; B and f0 are
    meaningful only where `certified`.
    """
    L, n, _ = positions.shape
    H = _helmert(n)
    q = H[1:] @ positions                                 # (L, n - 1, 3), centred
    M, d = 3 * (n - 1), 3 * n - 6
    # The blocks -skew(q_j), as skew(-q) (not -skew(q)): its zeros are +0, and the sign
    # of W's first entry decides LAPACK's Householder reflector, so B's signs.
    W = skew(-q)
    Q, R = _complete_qr(W.reshape(L, M, 3))               # (L, M, M), (L, 3, 3)
    offset = positions.sum(axis=1) / n - com              # (L, 3)
    force = mass * gravity                                # (L, 3) or (1, 3)
    if L == 1:  # the per-step arithmetic on Python floats
        certified, z = _certified_torque_solve(R[0].tolist(), n, offset[0].tolist(),
                                               force[0].tolist())
        certified, z = np.array([certified]), np.array([z])
    else:
        certified, z = _certified_torque_solve(R.transpose(1, 2, 0), n, offset.T,
                                               np.broadcast_to(force, offset.shape).T)
        z = z.T
    X = np.empty((L, M, d + 1))                           # Q [E_rest | (R^-T torque; 0)]
    X[:, :, :d] = Q[:, :, 3:]
    X[:, :, d] = np.einsum("lmk,lk->lm", Q[:, :, :3], z)
    # Lift through H: f_i = H[0, i] g_0 + sum_j H[j, i] g_j.
    lifted = (H[1:].T @ X.reshape(L, n - 1, 3 * (d + 1))).reshape(L, 3 * n, d + 1)
    lifted = np.ascontiguousarray(lifted.transpose(1, 2, 0))  # (3n, d + 1, L)
    B = np.ascontiguousarray(lifted[:, :d])
    f0 = (lifted[:, d].reshape(n, 3, L) - force.T[None] / n).reshape(3 * n, L)
    return B, f0, certified


def _certified_torque_solve(R, n, offset, force):
    """(certified, z) of `_closed_form` from W's R factor (3 x 3, with the step axis
    last or Python floats), the centroid's offset from the COM and the weight's force:
    whether the step is certified full rank (the bound in `_closed_form`'s docstring)
    and z = R^-T (m c' x gravity) (zero where not certified), as a (3, ...) array or a
    list of floats."""
    (r0, a01, a02), (_, r1, a12), (_, _, r2) = R
    det = (r0 * r1 * r2) ** 2
    j00, j11, j22 = r0 * r0, a01 ** 2 + r1 * r1, a02 ** 2 + a12 ** 2 + r2 * r2
    j01, j02, j12 = r0 * a01, r0 * a02, a01 * a02 + r1 * a12
    c2 = j00 * j11 - j01 * j01 + j00 * j22 - j02 * j02 + j11 * j22 - j12 * j12
    trace = j00 + j11 + j22                               # >= lambda_max(J)
    # The SVD sees diag(w I, I) A^T = [[I, 0], [skew(c') / w, I]] [[w 1^T x I], [S']]:
    # the right factor's row blocks are orthogonal, with singular values w sqrt(n)
    # and sqrt(eig J); the left one's condition number is at most (1 + |c'| / w)^2.
    # (c2 = 0 only where det = 0: the ratio is then 0.)
    w = FORCE_ROW_WEIGHT
    low = np.minimum(w * n ** 0.5, (det / (c2 + (c2 == 0))) ** 0.5)
    high = np.maximum(w * n ** 0.5, trace ** 0.5)
    (ox, oy, oz), (fx, fy, fz) = offset, force
    spread = (1.0 + (ox * ox + oy * oy + oz * oz) ** 0.5 / w) ** 2
    certified = (trace > 0) & (low >= _CERTIFY_MARGIN * RANK_TOLERANCE * high * spread)
    t0, t1, t2 = oy * fz - oz * fy, oz * fx - ox * fz, ox * fy - oy * fx  # m c' x gravity
    if isinstance(certified, np.ndarray):
        r0, r1, r2 = (np.where(certified, r, 1.0) for r in (r0, r1, r2))
    elif not certified:
        return False, [0.0, 0.0, 0.0]
    z0 = t0 / r0                                          # R^-T torque
    z1 = (t1 - a01 * z0) / r1
    z2 = (t2 - a02 * z0 - a12 * z1) / r2
    if isinstance(certified, np.ndarray):
        return certified, np.stack([z0, z1, z2])
    return bool(certified), [z0, z1, z2]


def _complete_qr(A):
    """(Q (L, M, M), R (L, 3, 3), only its upper triangle meaningful) of stacked M x 3
    matrices A (L, M, 3): LAPACK's
    Householder QR (dgeqrf), directly for one matrix, where numpy's wrapper costs
    several times the factorisation, and through numpy's batched one otherwise."""
    if len(A) == 1:
        factors, tau, _, _ = _GEQRF(A[0])
        Q = np.zeros((A.shape[1], A.shape[1]))
        Q[:, :3] = factors
        Q, _, info = _ORGQR(Q, tau)
        if info != 0:
            raise np.linalg.LinAlgError(f"LAPACK dorgqr failed (info {info})")
        return Q[None], factors[None, :3]  # (below the diagonal: the reflectors)
    Q, R = np.linalg.qr(A, mode="complete")
    return Q, R[:, :3]
