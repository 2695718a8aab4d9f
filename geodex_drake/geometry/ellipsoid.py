"""The M-cone and the trusted-measurement ellipsoid (paper Definitions 4, 5 and
Proposition 3), in the flat form that works for any number of fingers.

A finger's reading m_j measures the normal component of its force. Forces on the
M-cone are f = N m (N: the extended normals, `ContactSet.measurement_matrix`).
The trusted readings are the errors u with u^T D u <= r^2, D = diag(1/sigma_j^2)
over the fingers, r the scale (r = 1 is the paper's 1 sigma). Projected onto the
FE-plane by E = B^T N_f (d x n_fingers), they form the flat ellipsoid

    {c + E u : u^T D u <= r^2},   shape S = r^2 E D^-1 E^T  (d x d, rank <= n_f),

which is bounded for any number of fingers (the paper's M = (E^+)^T D E^+ is an
unbounded cylinder once d_fe > n_fingers, i.e. for 4 or more fingers). Extrinsic
contacts have no sensor and add no independent error: they have no column in E.

A row a^T x >= b holds on the whole ellipsoid iff a^T c - sqrt(a^T S a) >= b
(eq. 13 read with S), so the robust planning problem is linear in c.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from scipy import special

from geodex_drake.geometry.checks import integer, real
from geodex_drake.geometry.fe_plane import FEPlane


def confidence_scale(confidence: float | None, num_fingers: int) -> float:
    """The ellipsoid scale r for a confidence level.

    None is the paper's 1 sigma ellipsoid, m^T D m <= 1 (r = 1), which holds only
    chi2.cdf(1, n_fingers) of Gaussian errors (about 20% for 3 fingers).
    A probability p in (0, 1) gives the ellipsoid that holds a fraction p of
    Gaussian reading errors: r^2 = chi2.ppf(p, n_fingers), which is 0 without fingers
    (no reading, no reading error).
    (chi2 by scipy.special, as scipy.stats computes it: importing scipy.stats would add
    about half a second to importing the geometry.)
    """
    num_fingers = integer("num_fingers", num_fingers, low=0, high=10 ** 6)
    if confidence is None:
        return 1.0
    p = real("confidence (None: the paper's 1 sigma, or a probability)", confidence,
             low=0.0, high=1.0, open_low=True, open_high=True)
    return float(np.sqrt(2.0 * special.gammaincinv(num_fingers / 2, p))) if num_fingers else 0.0


def coverage(scale: float, num_fingers: int) -> float:
    """The fraction of Gaussian reading errors inside the ellipsoid of this scale
    (chi2.cdf(scale^2, n_fingers); 1 without fingers)."""
    scale = real("scale", scale, low=0.0)
    num_fingers = integer("num_fingers", num_fingers, low=0, high=10 ** 6)
    return float(special.chdtr(num_fingers, scale ** 2)) if num_fingers else 1.0


def finger_projection(normals, fingers, B) -> np.ndarray:
    """E = B^T N_f, batched: normals (T, n, 3), B (T, 3n, d) -> (T, d, n_fingers)."""
    T, n3, d = B.shape
    B3 = B.reshape(T, n3 // 3, 3, d)[:, fingers]
    return np.einsum("tjk,tjkd->tdj", normals[:, fingers], B3)


@dc.dataclass(frozen=True, eq=False)
class TrustEllipsoid:
    """The trusted-measurement ellipsoid's shape on one FE-plane (its centre is
    what the planner chooses).

    Attributes:
        E: (d, n_fingers) the readings' projection onto the FE-plane, E = B^T N_f.
        sigma: (n_fingers,) the fingers' reading standard deviations [N].
        scale: r, in units of sigma.
    """

    E: np.ndarray
    sigma: np.ndarray
    scale: float

    @classmethod
    def build(cls, contacts, plane: FEPlane, *,
              confidence: float | None = None) -> "TrustEllipsoid":
        """The ellipsoid of a ContactSet on its FE-plane."""
        E = finger_projection(contacts.normals[None], contacts.finger_indices, plane.B[None])[0]
        return cls(E=E, sigma=contacts.sigma[contacts.finger_indices].copy(),
                   scale=confidence_scale(confidence, contacts.num_fingers))

    @property
    def shape_matrix(self) -> np.ndarray:
        """S = r^2 E D^-1 E^T."""
        ES = self.E * (self.scale * self.sigma)
        return ES @ ES.T

    @property
    def coverage(self) -> float:
        return coverage(self.scale, len(self.sigma))

    def extents(self, rows: np.ndarray) -> np.ndarray:
        """sqrt(a^T S a) for each row a of `rows` (k x d): how far the ellipsoid
        reaches against each row."""
        return np.linalg.norm((rows @ self.E) * (self.scale * self.sigma), axis=-1)

    def worst_points(self, center, rows: np.ndarray) -> np.ndarray:
        """For each row a, the point of the ellipsoid that minimises a^T x (k x d)."""
        S = self.shape_matrix
        Sa = rows @ S
        reach = np.sqrt(np.maximum(np.einsum("kd,kd->k", Sa, rows), 0.0))
        safe = np.where(reach > 0, reach, 1.0)
        return np.asarray(center)[None, :] - Sa / safe[:, None]

    def sample(self, center, count: int, rng: np.random.Generator) -> np.ndarray:
        """`count` points of the ellipsoid (k x d): surface and interior."""
        n = len(self.sigma)
        u = rng.normal(size=(count, n))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        radius = rng.uniform(size=(count, 1)) ** (1.0 / n)
        radius[: count // 2] = 1.0  # half on the surface, where violations happen first
        u *= radius * self.scale * self.sigma
        return np.asarray(center)[None, :] + u @ self.E.T
