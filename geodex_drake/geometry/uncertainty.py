"""Contact-uncertain planning (issue 16; the paper's future work, section VI): plans that
stay robust when the contacts' normals and positions are known only to within bounds,
e.g. the spread of the tactile contact estimate, +-2 mm and +-5 deg.

The bounds, per contact i (`ContactUncertainty`):
- normal delta_n,i [rad]: the normal estimate's own error, the largest angle between the
  given normal n_i and the surface's normal at the given point p_i;
- position rho_i [m]: the true contact point is within this distance of the given p_i,
  measured along the object's surface;
- curvature kappa_i [1/m]: the surface's principal curvatures are at most this in
  magnitude within rho_i of p_i (0, the default: a flat patch).

What position changes. For a fixed force vector f_i, the friction cone and the normal-
force bounds depend on the normal alone, not on where the force acts. A position error
enters them only through the normal there: along a surface path of length s the normal
turns by at most kappa s (|dn/ds| is at most the largest principal curvature), so the
true normal (the surface's at the true point) is within kappa_i rho_i of the surface's
normal at p_i, and by the triangle inequality for angles within

    delta_i = delta_n,i + kappa_i rho_i        (`ContactUncertainty.normal_bounds`)

of n_i. The plan is made robust to every normal within delta_i; that is all a position
error does to the constraints, and only as far as the curvature given is a true bound
(a box's edge within rho_i of the contact turns the normal by 90 deg: it is not smooth).
A position error also moves the equilibrium: forces planned on the FE-plane of the
given positions leave, at positions moved by dp_i, the net torque sum_i dp_i x f_i,
at most sum_i rho_i |f_i| (`ContactUncertainty.torque_bound`). That torque is NOT
planned away: the quasi-static object settles under it (the fingers' admittance takes
it), and how the forces then redistribute is not modelled here.

The tightening (alpha_i = atan(mu_i), 0 < delta_i < alpha_i required):
- Friction. Angles between unit vectors obey the triangle inequality, so a force within
  alpha_i - delta_i of n_i is within alpha_i of every n' with angle(n', n_i) <= delta_i:
  the cone of half-angle alpha_i - delta_i about n_i lies inside every possible cone.
  Its pyramid is the usual inscribed one with the tightened coefficient
  mu'_i = tan(alpha_i - delta_i).
- Minimum force. For f with a = n_i . f and angle phi <= alpha'_i = alpha_i - delta_i
  from n_i (the tightened pyramid holds), the smallest n' . f over the cap is
  |f| cos(phi + delta_i) = a (cos delta_i - tan(phi) sin delta_i)
                         >= a (cos delta_i - mu'_i sin delta_i) = a cos(alpha_i) / cos(alpha'_i),
  positive, so n_i . f >= f_min cos(alpha'_i) / cos(alpha_i) gives n' . f >= f_min for every n'.
- Maximum force (when given). The largest n' . f is |f| cos(max(phi - delta_i, 0)) <=
  a cos(max(alpha'_i - delta_i, 0)) / cos(alpha'_i) (the ratio grows with phi), so the upper
  bound becomes n_i . f <= f_max cos(alpha'_i) / cos(max(alpha'_i - delta_i, 0)).
These are rows of the same LP (`constraints.RowLayout`, with the tightened friction and
bounds), each kept on the whole trusted ellipsoid as before, so:

Guaranteed: every force in the plan's trusted ellipsoid (every reading error the plain
plan is robust to) is inside the circular friction cone of half-angle atan(mu_i) and has
normal force >= min_force (<= max_force) for EVERY normal n'_i within delta_i of n_i,
contact by contact and independently. The plan is in equilibrium at the given positions.
Not guaranteed: equilibrium at the true positions (see above); the reading errors a
wrong geometry causes in the estimator (the ellipsoid is the given geometry's, as is the
estimator's FE-plane); a curvature bound that the surface does not honour. The margins
of such a plan are those of the tightened rows. The tightened circular cone is exactly
the intersection of the possible cones (the pyramid inscribed in it is conservative, as
in the plain plan); the normal bounds are conservative (they assume the largest
tangential force the tightened cone allows). With no uncertainty (None, or every normal
bound 0) nothing is tightened and the plan is bit for bit the plain one.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Mapping

import numpy as np

from geodex_drake.geometry.checks import MAX_LENGTH_M, real_array

MAX_CURVATURE = 1e9  # [1/m]
FIELDS = ("position", "normal", "curvature")


@dc.dataclass(frozen=True, eq=False)
class ContactUncertainty:
    """How far each contact's true geometry may be from the ContactSet's (the module
    docstring says what a plan robust to it guarantees).

    Attributes (each a scalar, for every contact, or one per contact (n,)):
        position: rho, the largest distance along the surface between the true contact
            point and the given one [m] (>= 0).
        normal: the largest angle between the given normal and the surface's normal at
            the given point, the normal estimate's own error [rad] (>= 0); with curvature
            0, the largest angle between the true normal and the given one.
        curvature: kappa, the largest principal curvature (in magnitude) of the surface
            within `position` of the contact [1/m] (>= 0; 0, the default, a flat patch,
            on which a position error does not turn the normal).
    A scalar applies to extrinsic contacts too; give an array with zeros to exempt them.
    """

    position: float | np.ndarray = 0.0
    normal: float | np.ndarray = 0.0
    curvature: float | np.ndarray = 0.0

    def __post_init__(self):
        limits = {"position": MAX_LENGTH_M, "normal": np.pi / 2, "curvature": MAX_CURVATURE}
        for name in FIELDS:
            value = real_array(f"contact_uncertainty.{name}", getattr(self, name), low=0.0,
                               high=limits[name])
            if value.ndim > 1:
                raise ValueError(f"contact_uncertainty.{name} must be a scalar or one value per "
                                 f"contact, got shape {value.shape}: {getattr(self, name)!r}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def of(cls, value) -> "ContactUncertainty | None":
        """`value` as a ContactUncertainty: None, a ContactUncertainty, or a mapping with
        some of the keys position, normal, curvature (ValueError otherwise)."""
        if value is None or isinstance(value, cls):
            return value
        if not isinstance(value, Mapping):
            raise ValueError(f"contact_uncertainty must be None, a ContactUncertainty or a "
                             f"mapping with keys {list(FIELDS)}, got {value!r}")
        unknown = sorted(set(value) - set(FIELDS), key=str)
        if unknown:
            raise ValueError(f"contact_uncertainty has unknown keys {unknown} (known: "
                             f"{list(FIELDS)}), got {dict(value)!r}")
        return cls(**value)

    def per_contact(self, name: str, num_contacts: int) -> np.ndarray:
        """The field `name` as an (n,) array; ValueError if its shape is not () or (n,)."""
        value = getattr(self, name)
        if value.ndim == 0:
            return np.full(num_contacts, float(value))
        if value.shape != (num_contacts,):
            raise ValueError(f"contact_uncertainty.{name} must be a scalar or have shape "
                             f"({num_contacts},) (one per contact), got shape {value.shape}: "
                             f"{value.tolist()!r}")
        return value

    def normal_bounds(self, contacts) -> np.ndarray:
        """(n,) delta_i = normal_i + curvature_i position_i [rad], the largest angle of a
        true normal from the given one; ValueError unless delta_i < atan(friction_i)."""
        n = contacts.num_contacts
        position, normal, curvature = (self.per_contact(name, n) for name in FIELDS)
        delta = normal + curvature * position
        alpha = np.arctan(contacts.friction)
        bad = np.flatnonzero(~(delta < alpha))
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"contact_uncertainty leaves contact {i} no friction cone: its normal bound "
                f"normal + curvature * position = {normal[i]:g} + {curvature[i]:g} * "
                f"{position[i]:g} = {delta[i]:.6g} rad must be < atan(friction "
                f"{contacts.friction[i]:g}) = {alpha[i]:.6g} rad")
        return delta

    def torque_bound(self, contacts, forces) -> np.ndarray:
        """The largest net torque forces (n, 3), or (T, n, 3), leave when each contact
        point is `position` from the given one (sum_i rho_i |f_i|) [N*m]."""
        rho = self.per_contact("position", contacts.num_contacts)
        return np.linalg.norm(np.asarray(forces, dtype=float), axis=-1) @ rho


def tightened(friction, delta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mu', lower, upper) per contact for normal bounds delta (n,) (the module
    docstring): the tightened friction coefficient tan(atan(mu) - delta), and the
    factors cos(alpha)/cos(alpha') and cos(max(alpha' - delta, 0))/cos(alpha') such that
    n . f >= f_min / lower and n . f <= f_max / upper hold the bounds for every normal
    within delta. Exactly (mu, 1, 1) where delta is 0."""
    mu, delta = np.asarray(friction, dtype=float), np.asarray(delta, dtype=float)
    alpha = np.arctan(mu)
    alpha_t = alpha - delta
    exact = delta == 0
    mu_t = np.where(exact, mu, np.tan(alpha_t))
    lower = np.where(exact, 1.0, np.cos(alpha) / np.cos(alpha_t))
    upper = np.where(exact, 1.0, np.cos(np.maximum(alpha_t - delta, 0.0)) / np.cos(alpha_t))
    return mu_t, lower, upper
