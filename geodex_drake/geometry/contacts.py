"""Contact sets: where the object is touched, how, and by what.

Conventions (docs/design.md, "Conventions"): positions and normals are expressed in one frame (the
object's or the world's; the geometry does not care which, as long as the COM and
gravity are in the same one). A normal points INTO the object; a force is the
force applied ON the object. The stacked force vector f in R^{3n} follows the
order of the contacts (by convention fingers first: thumb, index, middle, ring,
then extrinsic contacts).

`ContactSet` is one configuration; `ContactTrajectory` is a sequence of them with
the same contacts (same fingers, friction and sensors) at moving places, which the
planner processes in one vectorised pass.
"""

from __future__ import annotations

import numpy as np

from geodex_drake.geometry.checks import (MAX_ACCELERATION, MAX_FORCE_N, MAX_FRICTION,
                                          MAX_LENGTH_M, MAX_MASS_KG, real, real_array)


def _finite(name, value, shape=None, *, bound=MAX_LENGTH_M) -> np.ndarray:
    array = real_array(name, value, low=-bound, high=bound)
    if shape is not None and array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {array.shape}: {value!r}")
    return array


def _per_contact(name, value, n, **limits) -> np.ndarray:
    """A scalar or an (n,) array in range, returned as a float (n,) array."""
    array = real_array(name, value, **limits)
    if array.ndim == 0:
        return np.full(n, float(array))
    if array.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got shape "
                         f"{array.shape}: {value!r}")
    return array


def _per_step(name, value, steps, *, bound) -> np.ndarray:
    """A (3,) vector, or one per step (steps, 3) when `steps` is not None."""
    array = real_array(name, value, low=-bound, high=bound)
    if array.shape != (3,) and (steps is None or array.shape != (steps, 3)):
        expected = "(3,)" if steps is None else f"(3,) or ({steps}, 3)"
        raise ValueError(f"{name} must have shape {expected}, got shape {array.shape}: {value!r}")
    return array


def _validated(positions, normals, friction, is_finger, sigma, mass, com, gravity,
               torque_tolerance, *, batched):
    """Checks and normalises the contact data; positions are (n, 3), or (T, n, 3)
    when `batched`. Raises ValueError naming the argument and its value."""
    positions = _finite("positions", positions)
    expected_ndim = 3 if batched else 2
    if positions.ndim != expected_ndim or positions.shape[-1] != 3:
        expected = "(steps, n, 3)" if batched else "(n, 3)"
        raise ValueError(f"positions must have shape {expected}, got shape {positions.shape}")
    n = positions.shape[-2]
    steps = positions.shape[0] if batched else None
    normals = _finite("normals", normals, shape=positions.shape, bound=1e100)
    lengths = np.linalg.norm(normals, axis=-1)
    if np.any(lengths < 1e-9):
        index = np.unravel_index(np.argmin(lengths), lengths.shape)
        raise ValueError(f"normals[{', '.join(map(str, index))}] must be non-zero, got "
                         f"{normals[index].tolist()}")
    normals = normals / lengths[..., None]

    if is_finger is None:
        is_finger = np.ones(n, dtype=bool)
    else:
        flags = np.array(is_finger)
        if flags.shape != (n,) or flags.dtype.kind not in "bi":
            raise ValueError(f"is_finger must be {n} booleans, got {is_finger!r}")
        is_finger = flags.astype(bool)
    n_fingers = int(is_finger.sum())
    if n_fingers < 2:
        raise ValueError(f"at least 2 finger contacts are needed, got {n_fingers} "
                         f"(is_finger={is_finger.tolist()})")
    friction_array = _per_contact("friction", friction, n, low=0.0, high=MAX_FRICTION,
                                  open_low=True)
    sigma_array = _per_contact("sigma", sigma, n, low=0.0, open_low=True, finite=False)
    if np.any(sigma_array[is_finger] > MAX_FORCE_N):  # extrinsic contacts' sigma is ignored
        raise ValueError(f"sigma must be in (0, {MAX_FORCE_N:g}] N for the fingers (inf is "
                         f"allowed for extrinsic contacts, which have no sensor), got {sigma!r}")
    mass_value = real("mass", mass, low=0.0, high=MAX_MASS_KG, open_low=True)
    tolerance = real("torque_tolerance", torque_tolerance, low=0.0, high=MAX_FORCE_N)
    fields = dict(positions=positions, normals=normals, friction=friction_array,
                  is_finger=is_finger, sigma=sigma_array,
                  com=_per_step("com", com, steps, bound=MAX_LENGTH_M),
                  gravity=_per_step("gravity", gravity, steps, bound=MAX_ACCELERATION))
    for value in fields.values():
        value.setflags(write=False)
    fields["mass"] = mass_value
    fields["torque_tolerance"] = tolerance
    return fields


class _Contacts:
    """What ContactSet and ContactTrajectory share: validated, read-only fields."""

    __slots__ = ("positions", "normals", "friction", "is_finger", "sigma", "mass", "com",
                 "gravity", "torque_tolerance")
    _batched = False

    def __init__(self, positions, normals, friction=0.5, is_finger=None, sigma=0.5, mass=1.0,
                 com=(0.0, 0.0, 0.0), gravity=(0.0, 0.0, -9.81), torque_tolerance=0.0):
        fields = _validated(positions, normals, friction, is_finger, sigma, mass, com, gravity,
                            torque_tolerance, batched=self._batched)
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    def __setattr__(self, name, value):
        raise AttributeError(f"{type(self).__name__} is immutable")

    @property
    def num_contacts(self) -> int:
        return self.positions.shape[-2]

    @property
    def num_fingers(self) -> int:
        return int(self.is_finger.sum())

    @property
    def finger_indices(self) -> np.ndarray:
        return np.flatnonzero(self.is_finger)

    @property
    def gravity_wrench(self) -> np.ndarray:
        """g in R^6 (or (T, 6)): gravity's force m*gravity and its torque about the
        COM (zero) [N, N*m]."""
        force = self.mass * self.gravity
        return np.concatenate([force, np.zeros_like(force)], axis=-1)

    def equilibrium_matrix(self) -> np.ndarray:
        """A^T (6 x 3n, or T x 6 x 3n): A^T f is the net wrench of the contact forces
        about the COM."""
        p = self.positions - np.asarray(self.com)[..., None, :]
        n = self.num_contacts
        A_T = np.empty(p.shape[:-2] + (6, 3 * n))
        A_T[..., :3, :] = np.tile(np.eye(3), n)
        skews = skew(p)  # (..., n, 3, 3)
        A_T[..., 3:, :] = np.swapaxes(skews, -3, -2).reshape(p.shape[:-2] + (3, 3 * n))
        return A_T

    def net_wrench(self, forces) -> np.ndarray:
        """A^T f + g (6,), or (T, 6): the net force and the net torque about the COM
        on the object of contact forces (n, 3) or (T, n, 3) and gravity [N, N*m]."""
        f = np.asarray(forces, dtype=float)
        a = self.positions - np.asarray(self.com)[..., None, :]
        wrench = np.empty(np.broadcast_shapes(a.shape, f.shape)[:-2] + (6,))
        np.add(f.sum(axis=-2), self.mass * self.gravity, out=wrench[..., :3])
        wrench[..., 3:] = cross(a, f).sum(axis=-2)
        return wrench

    def measurement_matrix(self) -> np.ndarray:
        """N (3n x n, or T x 3n x n): column j is Extend(n_j), the unit normal of
        contact j in its block of the stacked force vector."""
        n = self.num_contacts
        N = np.zeros(self.normals.shape[:-2] + (n, 3, n))
        N[..., np.arange(n), :, np.arange(n)] = np.moveaxis(self.normals, -2, 0)
        return N.reshape(self.normals.shape[:-2] + (3 * n, n))

    def check_measured(self, measured) -> np.ndarray:
        """The finger normal-force readings m [N] as an array, or a ValueError."""
        m = real_array("measured", measured, low=0.0, high=MAX_FORCE_N)
        if m.shape != (self.num_fingers,):
            raise ValueError(f"measured must hold one normal force per finger contact, "
                             f"shape ({self.num_fingers},), got shape {m.shape}: {measured!r}")
        return m


class ContactSet(_Contacts):
    """The contacts on one object, and the object's mass properties.

    Args:
        positions: (n, 3) contact points p_C [m].
        normals: (n, 3) contact normals, pointing into the object; normalised here.
        friction: Coulomb friction coefficient, a scalar or one per contact (> 0).
        is_finger: (n,) True for an intrinsic contact (a tactile fingertip, which
            measures its normal force), False for an extrinsic one (e.g. the table).
            Default: every contact is a finger.
        sigma: standard deviation of a finger's normal-force reading [N], a scalar
            or one per contact (> 0). Entries of extrinsic contacts are ignored
            (they have no sensor; the paper's "infinite sigma") and may be inf.
        mass: object mass [kg] (> 0).
        com: (3,) the object's centre of mass [m].
        gravity: (3,) gravitational acceleration [m/s^2].
        torque_tolerance: the torque the contacts resist beyond point contacts, e.g.
            soft fingertips' torsional friction [N*m] (>= 0, default 0). Point contacts
            on one line (every 2-finger pinch) cannot resist gravity's torque about that
            line; when the least-squares equilibrium leaves at most this torque, the
            contacts are accepted and the FE-plane balances the rest of the weight.
    All arrays are copied and read-only.
    """

    __slots__ = ()

    def __repr__(self):
        return (f"ContactSet(num_contacts={self.num_contacts}, num_fingers={self.num_fingers}, "
                f"mass={self.mass})")


class ContactTrajectory(_Contacts):
    """A sequence of T configurations of the same contacts.

    positions and normals are (T, n, 3); com and gravity are (3,) or one per step
    (T, 3); friction, is_finger, sigma and mass are shared by every step, as for
    ContactSet.
    """

    __slots__ = ()
    _batched = True

    @classmethod
    def from_contact_sets(cls, contact_sets) -> "ContactTrajectory":
        """Stacks ContactSets that share their contacts (`same_contacts`); every field
        of the sets survives."""
        contact_sets = list(contact_sets)
        if not contact_sets:
            raise ValueError("contact_sets must hold at least one ContactSet, got []")
        first = contact_sets[0]
        for k, c in enumerate(contact_sets):
            if not same_contacts(c, first):
                raise ValueError(f"contact_sets[{k}] does not share the first set's contacts "
                                 f"(number, is_finger, friction, sigma, mass, torque_tolerance)")
        return cls(positions=[c.positions for c in contact_sets],
                   normals=[c.normals for c in contact_sets], friction=first.friction,
                   is_finger=first.is_finger, sigma=first.sigma, mass=first.mass,
                   com=[c.com for c in contact_sets], gravity=[c.gravity for c in contact_sets],
                   torque_tolerance=first.torque_tolerance)

    @property
    def num_steps(self) -> int:
        return self.positions.shape[0]

    def __len__(self):
        return self.num_steps

    def step(self, k: int) -> ContactSet:
        """The configuration at step k."""
        return ContactSet(positions=self.positions[k], normals=self.normals[k],
                          friction=self.friction, is_finger=self.is_finger, sigma=self.sigma,
                          mass=self.mass, com=_at(self.com, k), gravity=_at(self.gravity, k),
                          torque_tolerance=self.torque_tolerance)

    def __repr__(self):
        return (f"ContactTrajectory(num_steps={self.num_steps}, num_contacts={self.num_contacts}, "
                f"num_fingers={self.num_fingers}, mass={self.mass})")


def same_contacts(a: _Contacts, b: _Contacts) -> bool:
    """True when a and b have the same contacts at possibly other places: the same
    number and kinds, friction, sensors, mass and torque tolerance (what a
    ContactTrajectory shares between its steps)."""
    return (a.num_contacts == b.num_contacts and np.array_equal(a.is_finger, b.is_finger)
            and np.array_equal(a.friction, b.friction) and np.array_equal(a.sigma, b.sigma)
            and a.mass == b.mass and a.torque_tolerance == b.torque_tolerance)


def _at(vector, k):
    return vector if vector.ndim == 1 else vector[k]


# _LEVI_CIVITA[i, j, k] = eps_ijk: (a x b)_i = sum_jk eps_ijk a_j b_k.
_LEVI_CIVITA = np.zeros((3, 3, 3))
_LEVI_CIVITA[[0, 1, 2], [1, 2, 0], [2, 0, 1]] = 1.0
_LEVI_CIVITA[[0, 1, 2], [2, 0, 1], [1, 2, 0]] = -1.0
_LEVI_CIVITA.setflags(write=False)


def cross(a, b) -> np.ndarray:
    """a x b over the last axis, broadcast (np.cross costs several times more on small
    arrays)."""
    return a[..., _NEXT] * b[..., _AFTER] - a[..., _AFTER] * b[..., _NEXT]


_NEXT, _AFTER = [1, 2, 0], [2, 0, 1]


def skew(v) -> np.ndarray:
    """The matrix [v]x with [v]x u = v x u; for (..., 3) input, one per vector."""
    return np.einsum("...b,abc->...ac", np.asarray(v, dtype=float), _LEVI_CIVITA)
