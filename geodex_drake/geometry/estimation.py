"""Contact force estimation from tactile normal-force readings (paper III-B).

Every estimator here is affine in the readings m (one per finger, [N]) and in an
optional prior force p (n, 3) [N]: f_est = K m + b + G p, with K, b and G fixed by the
contact configuration. `LinearEstimator` precomputes them; `estimate_forces` is the
one-call convenience. Every estimate lies on the FE-plane, so it balances gravity
exactly (A^T f_est = -g).

The prior fills in what the readings do not measure. A reading measures a finger's
normal component only; eq. 5 takes the unmeasured parts (the fingers' tangential
forces, the extrinsic contacts' whole forces) to be zero, which pulls the estimate
toward the equilibrium with the least tangential force: exact readings of a planned
force give back a different force, and a controller that drives that estimate to the
plan settles away from it. With the plan as the prior, those parts are the plan's, so
exact readings of the plan give back the plan. p = 0 is the paper's estimator.

Methods:
- "projection" (paper eq. 5): the orthogonal projection of the force pattern
  f_m = N_f m + Q p onto the FE-plane, f_est = B B^T (f_m - f0) + f0, where Q p keeps
  the prior's unmeasured parts (its tangential part at each finger, Q_i = I - n_i n_i^T,
  and its whole force at each extrinsic contact). With p = 0 (the paper), extrinsic
  contacts enter f_m as zero, and the estimate is biased even with a perfect sensor:
  the normal components of f_est are not m.
- "normal_consistent": the FE-plane force whose normal components best match m,
  least squares on N_f^T f = m over f = B x + f0; what the normals cannot see (the
  null space of E^T, E = B^T N_f) is set by a vanishing ridge regulariser, i.e. the
  least-norm x (with a prior, the prior's x there). With 3 fingers and no extrinsic
  contact, E is square and exact readings give back the true force.
- "extrinsic_qp" (paper Problem 2 / eq. 7, convex reading): over the FE-plane,
      minimise  sum_fingers ||f_i - m_i n_i - Q_i p_i||^2 + w * sum_extrinsic ||f_j - p_j||^2
      subject to  A^T f = -g,
  solved in closed form, x = (B^T W B)^-1 B^T W (f_m - f0), W = diag(1 on finger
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
    """f_est = K m + b + G p for one contact configuration.

    Attributes:
        K: (3n, n_fingers) [dimensionless]. b: (3n,) [N]. G: (3n, 3n) [dimensionless],
        the map of the prior p (the module docstring).
    """

    contacts: ContactSet
    method: str
    K: np.ndarray
    b: np.ndarray
    G: np.ndarray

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
            # The unseen FE-coordinates from the prior: x_p = B^T (p - f0), and B^T f0 = 0
            # (f0, the least-norm equilibrium, is orthogonal to the FE-plane's directions).
            G = B @ (np.eye(B.shape[1]) - E_T_pinv @ E_T) @ B.T
        else:
            w = extrinsic_weight if method == "extrinsic_qp" else 1.0
            weights = np.repeat(np.where(contacts.is_finger, 1.0, w), 3)
            BtW = B.T * weights                    # B^T W
            H_inv_BtW = np.linalg.solve(BtW @ B, BtW)
            K = B @ (H_inv_BtW @ N_f)
            b = f0 - B @ (H_inv_BtW @ f0)
            G = B @ H_inv_BtW @ _unmeasured(contacts)
        return cls(contacts=contacts, method=method, K=K, b=b, G=G)

    def estimate(self, measured, prior=None) -> np.ndarray:
        """Estimated contact forces (n, 3) [N] from the finger readings (n_fingers,) [N]
        and, optionally, a prior force at each contact (n, 3) [N] (e.g. the plan; None is
        zero, the paper's estimator)."""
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
        forces = self.K @ m + self.b
        if prior is not None:
            p = np.asarray(prior, dtype=float)
            if p.shape != (self.contacts.num_contacts, 3) or not np.all(np.isfinite(p)):
                raise ValueError(f"prior must be finite forces of shape "
                                 f"({self.contacts.num_contacts}, 3) [N], got {prior!r}")
            forces = forces + self.G @ p.reshape(-1)
        return forces.reshape(-1, 3)


def _unmeasured(contacts: ContactSet) -> np.ndarray:
    """Q (3n, 3n): the parts of a force pattern no reading measures, I - n_i n_i^T at
    each finger (its tangential part) and I at each extrinsic contact."""
    Q = np.eye(3 * contacts.num_contacts)
    for i in contacts.finger_indices:
        n_i = contacts.normals[i] / np.linalg.norm(contacts.normals[i])
        Q[3 * i:3 * i + 3, 3 * i:3 * i + 3] -= np.outer(n_i, n_i)
    return Q


def estimate_forces(contacts: ContactSet, measured, method: str = "projection", *,
                    extrinsic_weight: float = 1.0, prior=None) -> np.ndarray:
    """Estimated contact forces (n, 3) [N] on the object, in the contacts' frame.

    Args:
        contacts: the contact configuration and the object's mass properties.
        measured: (n_fingers,) normal-force readings [N], in the order the finger
            contacts appear in `contacts`.
        method: "projection" (paper eq. 5), "normal_consistent" or "extrinsic_qp";
            see the module docstring.
        extrinsic_weight: w of "extrinsic_qp".
        prior: (n, 3) forces [N] for what the readings do not measure (the module
            docstring); None: zero (the paper's).
    """
    contacts.check_measured(measured)
    return LinearEstimator.build(contacts, method, extrinsic_weight=extrinsic_weight).estimate(
        measured, prior)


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
