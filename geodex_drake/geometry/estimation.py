"""Contact force estimation from tactile normal-force readings (paper III-B).

The affine estimators ("projection", "normal_consistent", "extrinsic_qp") are affine in
the readings m (one per finger, [N]) and in an optional prior force p (n, 3) [N]:
f_est = K m + b + G p, with K, b and G fixed by the contact configuration.
`LinearEstimator` precomputes them; "saturation_aware", which takes saturated fingers'
readings as lower bounds, is piecewise affine and solved per call
(`SaturationAwareEstimator`); `estimate_forces` is the one-call convenience. Every
estimate lies on the FE-plane, so it balances gravity exactly (A^T f_est = -g).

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
- "saturation_aware" (issue 16; the paper's failures, V: a tactile reading "saturated at
  a certain level despite the torque applied by the finger joint"): "extrinsic_qp" in
  which a finger flagged saturated has a lower bound, not a value. Its reading term is
  dropped; the prior fills its normal part as it fills the unmeasured parts; its
  reading m_i bounds its normal force from below:
      minimise  sum_{fingers not flagged} ||f_i - m_i n_i - Q_i p_i||^2
                + sum_{flagged} ||f_i - p_i||^2 + w * sum_extrinsic ||f_j - p_j||^2
      subject to  A^T f = -g  and  n_i . f_i >= m_i  for each flagged finger i.
  With no finger flagged it is "extrinsic_qp" (the same arithmetic). It is not affine
  in m once a bound is active: `SaturationAwareEstimator` solves it per call. With no
  prior (p = 0) a flagged finger's normal force is pulled toward zero and so mostly
  sits on its bound, the clipped reading: the method needs a prior (the plan) to
  estimate a saturated finger's load; see geodex-drake bench estimators.

Derivation of "saturation_aware" (S: the flagged fingers, k = |S| <= 4):
1. The weights W are those of "extrinsic_qp"; only a flagged finger's target moves,
   from m_i n_i + Q_i p_i to p_i = (n_i . p_i) n_i + Q_i p_i: its reading is replaced by
   the prior's normal component. So, without the bounds, the minimiser is the
   "extrinsic_qp" estimate of the readings m~ (m~_i = n_i . p_i on S, m_i elsewhere):
       f_u = K m~ + b + G p.
2. On the plane, f = f_u + B d, the cost is J(f_u) + d^T H d with H = B^T W B (positive
   definite; no linear term, f_u being the minimiser), and each bound reads
       c_i^T d >= h_i,  c_i = B^T N_f e_i (a row of E^T = N_f^T B),  h_i = m_i - n_i . f_u,i.
   If h <= 0, every bound holds at f_u and d = 0. Otherwise, with H = L L^T and
   z = L^T d, it is a least-distance programme: minimise ||z||^2 subject to
   G z >= h, G = C L^-T (rows c_i^T L^-T).
3. The least-distance programme is a non-negative least squares (Lawson and Hanson,
   Solving Least Squares Problems, 1974, ch. 23; SLSQP solves its sub-problems the same
   way): u = argmin_{u >= 0} ||E u - e||, E = [G^T; h^T] ((d + 1) x k), e = (0, ..., 0, 1),
   r = E u - e. At the optimum r^T (E u) = 0, so r_last = -||r||^2, and then
   z = G^T u / ||r||^2, with lambda = u / ||r||^2 >= 0 the bounds' multipliers
   (H d = C^T lambda), and ||z|| = sqrt(1 / ||r||^2 - 1) for h scaled to max(h) = 1, as
   it is for the NNLS (z and lambda scale back by max(h)). r = 0 means incompatible
   bounds (Farkas: u >= 0 with G^T u = 0, h^T u = 1; e.g. a finger whose normal force
   equilibrium fixes below its reading); ||r||^2 <= 1e-13, a step ||z|| beyond
   3e6 max(h), is taken as incompatible too: `InfeasibleBoundsError`.
4. The answer is checked, and returned only if it holds, else `InfeasibleBoundsError`
   (no unverified or NaN estimate): the KKT conditions, which for this convex QP are
   sufficient, primal (n_i . f_i >= m_i - tol on S), dual (lambda >= 0),
   complementarity (lambda_i (n_i . f_i - m_i) = 0), stationarity (H d = C^T lambda),
   and equilibrium, A^T (f - f0) = 0 (f balances gravity as well as the FE-plane's f0
   does: exactly, save a ContactSet's torque_tolerance), all to tol = 1e-9 of the
   problem's force scale.
Solver: scipy.optimize.nnls (Lawson-Hanson, an exact active-set method) on the
least-distance form: exact where a general solver (SLSQP, trust-constr) is approximate, and
cheaper per solve than either, which matters at the estimator's 100 Hz (docs/results.md,
"Saturation: the estimators compared", has the timings).
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import scipy.optimize

from geodex_drake.geometry.checks import MAX_FORCE_N, real
from geodex_drake.geometry.contacts import ContactSet
from geodex_drake.geometry.fe_plane import FEPlane

# The affine estimators (LinearEstimator), and all of them.
LINEAR_METHODS = ("projection", "normal_consistent", "extrinsic_qp")
METHODS = LINEAR_METHODS + ("saturation_aware",)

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
        if method == "saturation_aware":
            raise ValueError("method 'saturation_aware' is not affine in the readings: build "
                             "a SaturationAwareEstimator")
        if method not in LINEAR_METHODS:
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
            if w == 1.0 or contacts.is_finger.all():
                # W = I on the contacts there are: H = B^T B = I (B is orthonormal), so
                # H^-1 B^T W = B^T (the projection), and B^T f0 = 0.
                H_inv_BtW = B.T
                b = f0.copy()
            else:
                weights = np.repeat(np.where(contacts.is_finger, 1.0, w), 3)
                BtW = B.T * weights                    # B^T W
                H_inv_BtW = np.linalg.solve(BtW @ B, BtW)
                b = f0 - B @ (H_inv_BtW @ f0)
            K = B @ (H_inv_BtW @ N_f)
            G = B @ _times_unmeasured(H_inv_BtW, contacts)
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
            forces = forces + self.G @ _checked_prior(self.contacts, prior)
        return forces.reshape(-1, 3)


def _checked_prior(contacts: ContactSet, prior) -> np.ndarray:
    """The prior forces (n, 3) [N], stacked (3n,), or a ValueError."""
    p = np.asarray(prior, dtype=float)
    if p.shape != (contacts.num_contacts, 3) or not np.all(np.isfinite(p)):
        raise ValueError(f"prior must be finite forces of shape "
                         f"({contacts.num_contacts}, 3) [N], got {prior!r}")
    return p.reshape(-1)


def check_saturated(contacts: ContactSet, saturated) -> np.ndarray:
    """The saturation flags as a (num_fingers,) bool array (None: none flagged), else a
    ValueError naming `saturated` and its value. Bool-like: booleans, or numbers that
    are each 0 or 1."""
    n_f = contacts.num_fingers
    if saturated is None:
        return np.zeros(n_f, dtype=bool)
    try:
        flags = np.asarray(saturated)
    except (TypeError, ValueError):  # e.g. a ragged list
        flags = None
    if not (flags is not None and flags.shape == (n_f,)
            and (flags.dtype.kind == "b" or (flags.dtype.kind in "iuf"
                                             and np.all((flags == 0) | (flags == 1))))):
        raise ValueError(f"saturated must be {n_f} booleans, one per finger contact (True "
                         f"where its reading is a lower bound), got {saturated!r}")
    return flags.astype(bool)


class InfeasibleBoundsError(ValueError):
    """The saturated fingers' readings cannot all be lower bounds of an equilibrium force,
    or the solve failed its check: `SaturationAwareEstimator` returns no estimate."""


@dc.dataclass(frozen=True, eq=False)
class SaturationAwareEstimate:
    """One solve of "saturation_aware".

    Attributes:
        forces: (n, 3) the estimated contact forces [N].
        bounded: (n_fingers,) bool, the fingers whose reading was taken as a lower bound.
        active: (n_fingers,) bool, the bounds the estimate meets with equality
            (n_i . f_i = m_i, a positive multiplier).
        multipliers: (n_fingers,) the bounds' KKT multipliers lambda >= 0, zero off the
            bounds [N]: the cost drops by about 2 lambda_i [N^2] per newton the bound
            m_i is lowered.
        reading_map: (3n, n_fingers) d forces / d readings here [dimensionless]: the
            piecewise-affine estimate's local K. With no bound active, `linear.K` with
            the bounded fingers' columns zero (their readings do not move the estimate).
    """

    forces: np.ndarray
    bounded: np.ndarray
    active: np.ndarray
    multipliers: np.ndarray
    reading_map: np.ndarray


@dc.dataclass(frozen=True, eq=False)
class SaturationAwareEstimator:
    """"saturation_aware" for one contact configuration (the module docstring): the
    "extrinsic_qp" LinearEstimator `linear`, and what the bounds need, precomputed.
    The saturation flags are given per call; with none flagged the estimate is
    `linear`'s (the same arithmetic).

    Attributes:
        linear: the "extrinsic_qp" estimator (K, b, G) of these contacts.
        B, f0: the FE-plane, (3n, d) and (3n,) [N].
        H: (d, d) B^T W B, the cost's Hessian on the plane.
        C: (n_fingers, d) c_i^T = n_i^T B_i, the fingers' normal components per
            FE-coordinate (E^T).
        G: (n_fingers, d) C L^-T, H = L L^T: the bounds in z = L^T d.
        L_inv_T: (d, d) L^-T.
        normals_T: (n_fingers, 3n) N_f^T: the fingers' normal components of a force.
        A_T: (6, 3n) the equilibrium matrix.
    """

    linear: LinearEstimator
    B: np.ndarray
    f0: np.ndarray
    H: np.ndarray
    C: np.ndarray
    G: np.ndarray
    L_inv_T: np.ndarray
    normals_T: np.ndarray
    A_T: np.ndarray

    method = "saturation_aware"

    @classmethod
    def build(cls, contacts: ContactSet, *, plane: FEPlane | None = None,
              extrinsic_weight: float = 1.0) -> "SaturationAwareEstimator":
        plane = plane if plane is not None else FEPlane.from_contacts(contacts)
        linear = LinearEstimator.build(contacts, "extrinsic_qp", plane=plane,
                                       extrinsic_weight=extrinsic_weight)
        B = plane.B
        weights = np.repeat(np.where(contacts.is_finger, 1.0, extrinsic_weight), 3)
        H = (B.T * weights) @ B
        # (numpy's inverse, not scipy.linalg.solve_triangular: with 2 OpenBLAS threads on
        # busy cores that took 8 ms on a 3 x 3 matrix, against 5 us here; L is well
        # conditioned, the eigenvalues of H lying between min(1, w) and max(1, w).)
        L_inv_T = np.linalg.inv(np.linalg.cholesky(H)).T if len(H) else H
        normals_T = np.ascontiguousarray(
            contacts.measurement_matrix()[:, contacts.finger_indices].T)
        C = normals_T @ B
        G = C @ L_inv_T
        A_T = contacts.equilibrium_matrix()
        for array in (H, C, G, L_inv_T, normals_T, A_T):
            array.setflags(write=False)
        return cls(linear=linear, B=B, f0=plane.f0, H=H, C=C, G=G, L_inv_T=L_inv_T,
                   normals_T=normals_T, A_T=A_T)

    @property
    def contacts(self) -> ContactSet:
        return self.linear.contacts

    @property
    def _lever(self) -> float:
        """The scale of A^T's torque rows [m] (at least 1), for the equilibrium check."""
        return max(1.0, float(np.abs(self.A_T).max()))

    @property
    def K(self) -> np.ndarray:
        """The reading map (3n, n_fingers) with no finger flagged: `linear.K`."""
        return self.linear.K

    def estimate(self, measured, prior=None, saturated=None) -> np.ndarray:
        """Estimated contact forces (n, 3) [N] from the finger readings (n_fingers,) [N],
        a prior force at each contact (n, 3) [N] (None: zero) and the saturation flags
        (n_fingers,) bool (None: none). Raises ValueError on bad arguments, and
        InfeasibleBoundsError when no equilibrium force meets the bounds."""
        if saturated is None:
            return self.linear.estimate(measured, prior)
        return self.solve(measured, prior, saturated).forces

    def solve(self, measured, prior=None, saturated=None) -> SaturationAwareEstimate:
        """The estimate and its bounds (SaturationAwareEstimate); raises as `estimate`."""
        contacts, linear = self.contacts, self.linear
        flags = check_saturated(contacts, saturated)
        m = contacts.check_measured(measured)
        multipliers = np.zeros(contacts.num_fingers)
        if not flags.any():
            return SaturationAwareEstimate(
                forces=linear.estimate(m, prior), bounded=flags, active=flags.copy(),
                multipliers=multipliers, reading_map=linear.K)
        p = (np.zeros(3 * contacts.num_contacts) if prior is None
             else _checked_prior(contacts, prior))
        normals_T = self.normals_T
        # 1. The minimiser without the bounds: flagged readings replaced by the prior's
        # normal components (these may be negative: K is applied directly).
        f_u = linear.K @ np.where(flags, normals_T @ p, m) + linear.b + linear.G @ p
        bounded = np.flatnonzero(flags)
        h = m[bounded] - normals_T[bounded] @ f_u
        step = np.zeros(self.B.shape[1])
        if np.any(h > 0.0):  # 2.-3. The least-distance programme, as an NNLS.
            scale = float(np.max(h))
            G = self.G[bounded]
            E = np.vstack([G.T, h[None, :] / scale])
            e = np.zeros(len(E))
            e[-1] = 1.0
            try:
                u, _ = scipy.optimize.nnls(E, e)
            except RuntimeError as error:  # its iteration limit
                raise InfeasibleBoundsError(
                    f"{self._describe(m, flags)}: the bounds' NNLS failed ({error})") from None
            r = E @ u - e
            rr = float(r @ r)
            if not rr > _INFEASIBLE_RESIDUAL:  # ||z|| would exceed 3e6 max(h)
                raise InfeasibleBoundsError(
                    f"{self._describe(m, flags)}: no equilibrium force at these contacts has "
                    f"normal forces at least those readings (none below some 3e6 times the "
                    f"{scale:.3g} N by which the estimate without the bounds misses them), so "
                    f"they cannot be lower bounds (the contacts, mass or COM, or the readings, "
                    f"are wrong)")
            multipliers[bounded] = u * (scale / rr)
            step = self.L_inv_T @ (G.T @ multipliers[bounded])   # d = L^-T z
        forces = f_u + self.B @ step
        active = self._verify(forces, step, m, flags, multipliers)
        return SaturationAwareEstimate(
            forces=forces.reshape(-1, 3), bounded=flags, active=active,
            multipliers=multipliers, reading_map=self._reading_map(flags, active))

    def _describe(self, m, flags) -> str:
        return (f"the saturated fingers {np.flatnonzero(flags).tolist()} (of the ContactSet's "
                f"fingers) read {m[flags].tolist()} N")

    def _verify(self, forces, step, m, flags, multipliers) -> np.ndarray:
        """4. The KKT conditions and equilibrium (module docstring), else
        InfeasibleBoundsError. Returns the active bounds."""
        lam = multipliers
        scale = max(1.0, float(np.abs(forces).max()), float(m.max()))
        lam_scale = max(1.0, float(lam.max()))
        if not (scale <= MAX_FORCE_N and math.isfinite(lam_scale)):  # (NaN fails both)
            raise InfeasibleBoundsError(
                f"{self._describe(m, flags)}: the bounds need forces beyond "
                f"{MAX_FORCE_N:g} N (they are all but incompatible with equilibrium)")
        tol = _KKT_TOLERANCE * scale
        slack = (self.normals_T @ forces - m)[flags].tolist()   # n_i . f_i - m_i
        lam_bounded = lam[flags].tolist()
        stationarity = self.H @ step - self.C.T @ lam
        off_plane = self.A_T @ (forces - self.f0)
        failures = []
        if not min(slack) >= -tol:
            failures.append(f"primal: a bound is missed by {-min(slack):.3g} N")
        if not min(lam_bounded) >= 0.0:
            failures.append("dual: a multiplier is negative")
        if not max(abs(a * b) for a, b in zip(lam_bounded, slack)) <= tol * lam_scale:
            failures.append("complementarity: a bound with a multiplier is not met exactly")
        if not math.sqrt(stationarity @ stationarity) <= tol * lam_scale:
            failures.append("stationarity: H d != C^T lambda")
        if not math.sqrt(off_plane @ off_plane) <= tol * self._lever:
            failures.append("equilibrium: the estimate is off the FE-plane")
        if failures:
            raise InfeasibleBoundsError(f"{self._describe(m, flags)}: the solve failed its "
                                        f"check ({'; '.join(failures)})")
        return flags & (lam > 0.0)

    def _reading_map(self, flags, active) -> np.ndarray:
        """d f / d m with the active set S: f = (I - D N_S^T) f_u + D m_S, with
        D = B H^-1 C_S^T M^-1, M = C_S H^-1 C_S^T = G_S G_S^T, and d f_u / d m = K
        with the flagged columns zero."""
        K = self.linear.K * ~flags
        if not active.any():
            return K
        G_S = self.G[active]
        BH_invC = self.B @ (self.L_inv_T @ G_S.T)               # B H^-1 C_S^T
        D = np.linalg.lstsq(G_S @ G_S.T, BH_invC.T, rcond=None)[0].T
        J = K - D @ (self.normals_T[active] @ K)
        J[:, active] += D
        return J


# The NNLS residual ||r||^2 (of at most 1) at or below which the bounds are incompatible
# (the step would be ||z|| = max(h) sqrt(1 / ||r||^2 - 1) > 3e6 max(h): all but
# incompatible with equilibrium), and the KKT check's tolerance relative to the force scale.
_INFEASIBLE_RESIDUAL = 1e-13
_KKT_TOLERANCE = 1e-9


def _times_unmeasured(M, contacts: ContactSet) -> np.ndarray:
    """M Q for M (r, 3n), without forming Q (3n, 3n): the parts of a force pattern no
    reading measures, I - n_i n_i^T at each finger (its tangential part) and I at each
    extrinsic contact. M Q = M less, in each finger's columns, (M_i n_i) n_i^T."""
    fingers = contacts.finger_indices
    normals = contacts.normals[fingers]
    unit = normals / np.linalg.norm(normals, axis=1, keepdims=True)       # (k, 3)
    MQ = np.array(M, dtype=float)
    blocks = MQ.reshape(len(MQ), -1, 3)                                     # (r, n, 3) view
    along = np.einsum("rkj,kj->rk", blocks[:, fingers], unit)               # M_i n_i
    blocks[:, fingers] -= along[:, :, None] * unit[None]
    return MQ


def estimate_forces(contacts: ContactSet, measured, method: str = "projection", *,
                    extrinsic_weight: float = 1.0, prior=None, saturated=None) -> np.ndarray:
    """Estimated contact forces (n, 3) [N] on the object, in the contacts' frame.

    Args:
        contacts: the contact configuration and the object's mass properties.
        measured: (n_fingers,) normal-force readings [N], in the order the finger
            contacts appear in `contacts`.
        method: "projection" (paper eq. 5), "normal_consistent", "extrinsic_qp" or
            "saturation_aware"; see the module docstring.
        extrinsic_weight: w of "extrinsic_qp" and "saturation_aware".
        prior: (n, 3) forces [N] for what the readings do not measure (the module
            docstring); None: zero (the paper's).
        saturated: (n_fingers,) bool, the fingers whose reading is a lower bound of
            their normal force ("saturation_aware" only); None: none.
    Raises ValueError on a bad argument, and InfeasibleBoundsError (a ValueError) when
    no equilibrium force meets the saturated fingers' bounds.
    """
    contacts.check_measured(measured)
    if method == "saturation_aware":
        return SaturationAwareEstimator.build(
            contacts, extrinsic_weight=extrinsic_weight).estimate(measured, prior, saturated)
    if saturated is not None:
        raise ValueError(f"saturated is used by method 'saturation_aware' only, got "
                         f"saturated={saturated!r} with method {method!r}")
    return LinearEstimator.build(contacts, method, extrinsic_weight=extrinsic_weight).estimate(
        measured, prior)


class EstimatorCache:
    """Keeps the last estimator (a LinearEstimator; for "saturation_aware", a
    SaturationAwareEstimator) and rebuilds it only when the contacts change:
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

    def estimator(self, contacts: ContactSet) -> LinearEstimator | SaturationAwareEstimator:
        """The estimator of these contacts (the cached one if they have not changed);
        raises as LinearEstimator.build does."""
        if self._estimator is None or not self._same(contacts):
            if self.method == "saturation_aware":
                self._estimator = SaturationAwareEstimator.build(
                    contacts, extrinsic_weight=self.extrinsic_weight)
            else:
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
    fingers = np.arange(len(n))
    P_N.reshape(len(n), 3, len(n), 3)[fingers, :, fingers, :] = unit[:, :, None] * unit[:, None, :]
    U, s, _ = np.linalg.svd(P_N @ P)
    basis = U[:, s > tolerance * max(1.0, s[0] if len(s) else 0.0)]
    return basis @ basis.T
