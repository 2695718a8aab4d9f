"""Contact force estimation from tactile normal-force readings (paper III-B).

Every estimator here is affine in the readings m (one per finger, [N]):
f_est = K m + b, with K and b fixed by the contact configuration. `LinearEstimator`
precomputes them; `estimate_forces` is the one-call convenience. Every estimate lies
on the FE-plane, so it balances gravity exactly (A^T f_est = -g).

Methods:
- "projection" (paper eq. 5): the orthogonal projection of the purely normal force
  pattern f_m = N_f m onto the FE-plane, f_est = B B^T (f_m - f0) + f0. Extrinsic
  contacts, which have no reading, enter f_m as zero. Biased even with a perfect
  sensor: the normal components of f_est are not m.
- "normal_consistent": the FE-plane force whose normal components best match m,
  least squares on N_f^T f = m over f = B x + f0; what the normals cannot see (the
  null space of E^T, E = B^T N_f) is set by a vanishing ridge regulariser, i.e. the
  least-norm x. With 3 fingers and no extrinsic contact, E is square and exact
  readings give back the true force.
- "extrinsic_qp" (paper Problem 2 / eq. 7, convex reading): over the FE-plane,
      minimise  sum_fingers ||f_i - m_i n_i||^2 + w * sum_extrinsic ||f_j||^2
      subject to  A^T f = -g,
  solved in closed form, x = (B^T W B)^-1 B^T W (N_f m - f0), W = diag(1 on finger
  blocks, w on extrinsic blocks), w = `extrinsic_weight` > 0. It is exactly
  "projection" when there is no extrinsic contact (or w = 1). The regulariser is
  needed: internal forces between extrinsic contacts are unobservable.
"""

from __future__ import annotations

import dataclasses as dc
import math
import numpy as np

from geodex_drake.geometry.checks import MAX_FORCE_N, real
from geodex_drake.geometry.contacts import ContactSet
from geodex_drake.geometry.fe_plane import FEPlane

METHODS = ("projection", "normal_consistent", "extrinsic_qp")

# Ridge for the normal-consistent least squares: singular directions of E below
# sqrt(_RIDGE) are treated as unseen. When the normals see no direction of the
# FE-plane at all (two fingers on one face of a box: their normal components are the
# same for every equilibrium force), the estimate is the least-norm force f0.
_RIDGE = 1e-12


@dc.dataclass(frozen=True, eq=False)
class LinearEstimator:
    """f_est = K m + b for one contact configuration.

    Attributes:
        K: (3n, n_fingers) [dimensionless]. b: (3n,) [N].
    """

    contacts: ContactSet
    method: str
    K: np.ndarray
    b: np.ndarray

    @classmethod
    def build(cls, contacts: ContactSet, method: str = "projection", *,
              plane: FEPlane | None = None, extrinsic_weight: float = 1.0) -> "LinearEstimator":
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        real("extrinsic_weight", extrinsic_weight, low=0.0, high=1e12, open_low=True)
        plane = plane if plane is not None else FEPlane.from_contacts(contacts)
        B, f0 = plane.B, plane.f0
        N_f = contacts.measurement_matrix()[:, contacts.finger_indices]
        if method == "normal_consistent":
            E_T = N_f.T @ B                       # (n_f, d): normal components per FE-coordinate
            U, s, Vt = np.linalg.svd(E_T, full_matrices=False)
            # E's entries are at most 1 (unit normals, orthonormal B): an absolute ridge.
            seen = np.where(s > np.sqrt(_RIDGE), s / (s ** 2 + _RIDGE), 0.0)
            E_T_pinv = (Vt.T * seen) @ U.T
            K = B @ E_T_pinv
            b = f0 - K @ (N_f.T @ f0)
        else:
            w = extrinsic_weight if method == "extrinsic_qp" else 1.0
            weights = np.repeat(np.where(contacts.is_finger, 1.0, w), 3)
            BtW = B.T * weights                    # B^T W
            H_inv_BtW = np.linalg.solve(BtW @ B, BtW)
            K = B @ (H_inv_BtW @ N_f)
            b = f0 - B @ (H_inv_BtW @ f0)
        return cls(contacts=contacts, method=method, K=K, b=b)

    def estimate(self, measured) -> np.ndarray:
        """Estimated contact forces (n, 3) [N] from the finger readings (n_fingers,) [N]."""
        # The checks of ContactSet.check_measured on Python floats (a few us less per
        # call than numpy's reductions on a tiny array); any doubt goes through it.
        try:
            m = np.asarray(measured)
            values = m.tolist() if m.dtype.kind in "iuf" else None
        except (TypeError, ValueError):
            values = None
        if (values is None or m.shape != self.K.shape[1:] or not min(values, default=0.0) >= 0.0
                or not max(values, default=0.0) <= MAX_FORCE_N or math.isnan(sum(values))):
            m = self.contacts.check_measured(measured)  # raises the ValueError
        return (self.K @ m + self.b).reshape(-1, 3)


def estimate_forces(contacts: ContactSet, measured, method: str = "projection", *,
                    extrinsic_weight: float = 1.0) -> np.ndarray:
    """Estimated contact forces (n, 3) [N] on the object, in the contacts' frame.

    Args:
        contacts: the contact configuration and the object's mass properties.
        measured: (n_fingers,) normal-force readings [N], in the order the finger
            contacts appear in `contacts`.
        method: "projection" (paper eq. 5), "normal_consistent" or "extrinsic_qp";
            see the module docstring.
        extrinsic_weight: w of "extrinsic_qp".
    """
    contacts.check_measured(measured)
    return LinearEstimator.build(contacts, method, extrinsic_weight=extrinsic_weight).estimate(
        measured)


class EstimatorCache:
    """Keeps the last LinearEstimator and rebuilds it only when the contacts change:
    a closed loop that estimates at every tick pays the build (an SVD, some 100 us)
    only when the contacts move, and about 2 us a call otherwise.

        cache = EstimatorCache("projection")
        forces = cache.estimator(contacts).estimate(readings)

    Contacts are the same when every field of the ContactSet is equal (positions,
    normals, kinds, friction, sigma, mass, COM, gravity), or, with `tolerance` > 0,
    when positions [m] and normals differ by at most that much (the estimate then is
    the one of the earlier configuration).
    """

    _FIELDS = ("positions", "normals", "is_finger", "friction", "sigma", "com", "gravity")

    def __init__(self, method: str = "projection", *, extrinsic_weight: float = 1.0,
                 tolerance: float = 0.0):
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        if not np.isfinite(tolerance) or tolerance < 0:
            raise ValueError(f"tolerance must be finite and >= 0, got {tolerance!r}")
        self.method, self.extrinsic_weight, self.tolerance = method, extrinsic_weight, tolerance
        self._estimator = None
        self.builds = 0

    def _same(self, contacts) -> bool:
        last = self._estimator.contacts
        if last is contacts:
            return True
        if (last.num_contacts != contacts.num_contacts or last.mass != contacts.mass
                or getattr(last, "torque_tolerance", 0.0)
                != getattr(contacts, "torque_tolerance", 0.0)):
            return False
        for name in self._FIELDS:
            a, b = getattr(last, name), getattr(contacts, name)
            if name in ("positions", "normals") and self.tolerance > 0:
                if not np.max(np.abs(a - b)) <= self.tolerance:
                    return False
            elif not np.array_equal(a, b):
                return False
        return True

    def estimator(self, contacts: ContactSet) -> LinearEstimator:
        """The estimator of these contacts (the cached one if they have not changed);
        raises as LinearEstimator.build does."""
        if self._estimator is None or not self._same(contacts):
            self._estimator = LinearEstimator.build(contacts, self.method,
                                                    extrinsic_weight=self.extrinsic_weight)
            self.builds += 1
        return self._estimator


def sensed_normal_projector(observable, normals, touching=None, *, tolerance=1e-9):
    """The orthogonal projector onto the normal components that an observed force can
    change: range(P_N P), with P (3k, 3k) the projector onto what the observed force can
    show (its map from the readings; `observable`) and P_N = blockdiag(n_i n_i^T) the
    sensed unit normals' (normals (k, 3); a finger not `touching` (k,) bool gets 0).

    The normal part of an error outside this range never changes, whatever the fingers
    do to the readings: for the raw readings (P = P_N) it is every normal component;
    for the FE-plane estimate of three fingers on two parallel faces (the wrench), the
    one normal combination fixed by equilibrium across the faces is left out."""
    P = np.asarray(observable, dtype=float)
    n = np.asarray(normals, dtype=float).reshape(-1, 3)
    if P.shape != (3 * len(n), 3 * len(n)):
        raise ValueError(f"observable must be ({3 * len(n)}, {3 * len(n)}) for {len(n)} "
                         f"normals, got shape {P.shape}")
    keep = np.ones(len(n), dtype=bool) if touching is None else np.asarray(touching, bool)
    lengths = np.linalg.norm(n, axis=1, keepdims=True)
    unit = np.divide(n, lengths, out=np.zeros_like(n), where=lengths > 0) * keep[:, None]
    P_N = np.zeros_like(P)
    for i, u in enumerate(unit):
        P_N[3 * i:3 * i + 3, 3 * i:3 * i + 3] = np.outer(u, u)
    U, s, _ = np.linalg.svd(P_N @ P)
    basis = U[:, s > tolerance * max(1.0, s[0] if len(s) else 0.0)]
    return basis @ basis.T
