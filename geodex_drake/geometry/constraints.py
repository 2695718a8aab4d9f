"""Friction and normal-force constraints, C f >= d (paper Definition 3).

Every row acts on one contact: row r reads  u_r . f_{c(r)} >= d_r  with u_r a
3-vector (`directions`) and c(r) the contact (`contact`). So C is block sparse
and is stored by rows; `dense()` builds the full (m x 3n) matrix.

Families of rows, in this order:
- friction: the inscribed k-sided friction pyramid of each contact,
  (mu cos(pi/k) n - t_j) . f >= 0 for tangents t_j at angles 2 pi j / k;
- min_force: n . f >= f_min for fingers, then, with an extrinsic minimum force
  (`extrinsic_min_force` > 0), for the extrinsic contacts (else they have f_min = 0,
  which the pyramid already implies: e.g. the table carries the object's weight in a
  pivot, not the fingers' friction);
- max_force: -n . f >= -f_max for fingers, if a maximum normal force is given (the
  sensor's calibrated range, or what the finger can push).
With contact-normal uncertainty the friction coefficient and the bounds are tightened
(`uncertainty`); the rows keep their meaning and order.
Row r means the same constraint for every configuration of the same contacts,
which is what lets a trajectory warm-start each step from the previous one's rows.
"""

from __future__ import annotations

import dataclasses as dc
import functools

import numpy as np

from geodex_drake.geometry.checks import MAX_EDGES, MAX_FORCE_N, integer, real
from geodex_drake.geometry.contacts import cross, skew
from geodex_drake.geometry.uncertainty import tightened

FAMILIES = ("friction", "min_force", "max_force")
FRICTION, MIN_FORCE, MAX_FORCE = range(3)


@dc.dataclass(frozen=True, eq=False)
class RowLayout:
    """The rows of C f >= d of one kind of contact set, the same at every step.

    Row r reads  K[r] . (F_c f_c) >= bounds[r], c = contact[r], with F_c the contact's
    frame (rows n, t1, t2; `contact_frames`): its direction is u_r = K[r] F_c.
    Friction rows have K = (mu cos(pi/k), -cos theta_j, -sin theta_j), min-force rows
    (1, 0, 0), max-force rows (-1, 0, 0).
    """

    contact: np.ndarray     # (m,) the contact each row acts on
    family: np.ndarray      # (m,) index into FAMILIES
    bounds: np.ndarray      # (m,) d_r [N]
    K: np.ndarray           # (m, 3) the row in its contact's frame
    edges: int = 0          # friction rows per contact (the first n * edges rows)

    @classmethod
    def build(cls, contacts, *, min_force: float, edges: int = 12,
              max_force: float | None = None, normal_bounds=None,
              extrinsic_min_force: float = 0.0) -> "RowLayout":
        """The rows of contacts of these kinds and friction (the same for every step).

        normal_bounds: None, or (n,) the largest angle of each contact's true normal from
        its given one [rad] (`uncertainty.ContactUncertainty.normal_bounds`): the friction
        and normal-force rows are then tightened so that they hold for every such normal
        (`uncertainty.tightened`). extrinsic_min_force [N]: > 0 adds a minimum-force row
        n . f >= extrinsic_min_force for each extrinsic contact."""
        min_force, edges, max_force = check_planner_arguments(min_force, edges, max_force)
        extrinsic_min_force = real("extrinsic_min_force", extrinsic_min_force, low=0.0,
                                   high=MAX_FORCE_N)
        is_finger = contacts.is_finger
        bounded = is_finger | (extrinsic_min_force > 0)   # the contacts with a min-force row
        minimum = np.where(is_finger, min_force, extrinsic_min_force)
        friction, lower, upper = (contacts.friction, 1.0, 1.0) \
            if normal_bounds is None or not np.any(normal_bounds > 0) \
            else tightened(contacts.friction, normal_bounds)
        lower, upper = np.broadcast_to(lower, is_finger.shape), np.broadcast_to(upper,
                                                                                 is_finger.shape)
        return _layout(tuple(is_finger.tolist()), tuple(np.asarray(friction).tolist()),
                       tuple(np.flatnonzero(bounded).tolist()),
                       tuple((minimum / lower)[bounded].tolist()), edges,
                       None if max_force is None else
                       tuple((-max_force / upper[is_finger]).tolist()))

    @property
    def num_rows(self) -> int:
        return len(self.bounds)

    @property
    def row_norms(self) -> np.ndarray:
        """(m,) ||u_r|| (frames are orthonormal), to express slacks in N."""
        return np.linalg.norm(self.K, axis=1)

    def apply(self, X) -> np.ndarray:
        """K[r] . X[c(r)] for every row, for X (n, 3, ...) given in the contacts' frame
        coordinates: (m, ...). It uses the rows' pattern (per contact, `edges` friction
        rows then the normal-force rows, which read X[c, 0] or -X[c, 0]) rather than a
        dense (m x 3n) product, so it costs O(m) per column."""
        n, k = X.shape[0], self.edges
        friction_K, normal_sign, normal_contact = self._pattern
        columns = X.reshape(n, 3, -1)
        out = np.empty((self.num_rows, columns.shape[2]))
        np.matmul(friction_K, columns, out=out[:n * k].reshape(n, k, -1))
        np.multiply(normal_sign, columns[normal_contact, 0], out=out[n * k:])
        return out.reshape((self.num_rows,) + X.shape[2:])

    @functools.cached_property
    def _pattern(self):
        """apply's pieces: the friction rows by contact (n, edges, 3), and the normal-force
        rows' signs (m_n, 1) and contacts (m_n,)."""
        k = self.edges
        n = int(np.count_nonzero(self.family == FRICTION)) // k
        return (self.K[:n * k].reshape(n, k, 3), self.K[n * k:, :1].copy(),
                self.contact[n * k:].copy())

    def directions(self, frames) -> np.ndarray:
        """u_r = K[r] F_c for frames (..., n, 3, 3): (..., m, 3)."""
        F = frames[..., self.contact, :, :]
        K = self.K
        return K[:, 0, None] * F[..., 0, :] + K[:, 1, None] * F[..., 1, :] \
            + K[:, 2, None] * F[..., 2, :]


@functools.lru_cache(maxsize=64)
def _layout(is_finger: tuple, friction: tuple, min_contacts: tuple, min_bounds: tuple,
            edges: int, max_bounds: tuple | None) -> RowLayout:
    """The rows; min_contacts are the contacts with a min-force row (the fingers, then any
    extrinsic ones, in contact order) and min_bounds their bounds d_r (f_min, or tightened);
    max_bounds (or None) the fingers' bounds of the max-force rows (-f_max)."""
    n = len(is_finger)
    fingers = np.flatnonzero(is_finger)
    theta = 2.0 * np.pi * np.arange(edges) / edges
    inset = np.cos(np.pi / edges) * np.array(friction)
    friction_rows = np.stack([np.repeat(inset, edges), np.tile(-np.cos(theta), n),
                              np.tile(-np.sin(theta), n)], axis=1)
    normal = np.zeros((len(min_contacts), 3))
    normal[:, 0] = 1.0
    K, contact, family = [friction_rows, normal], \
        [np.repeat(np.arange(n), edges), np.array(min_contacts, dtype=int)], \
        [np.full(n * edges, FRICTION), np.full(len(min_contacts), MIN_FORCE)]
    bounds = [np.zeros(n * edges), np.array(min_bounds)]
    if max_bounds is not None:
        K.append(-normal[:len(fingers)])
        contact.append(fingers)
        family.append(np.full(len(fingers), MAX_FORCE))
        bounds.append(np.array(max_bounds))
    arrays = [np.concatenate(a) for a in (contact, family, bounds, K)]
    for array in arrays:
        array.setflags(write=False)
    return RowLayout(*arrays, edges=edges)


def check_planner_arguments(min_force, edges, max_force) -> tuple:
    """(min_force, edges, max_force) checked (ValueError naming the argument) and as
    float, int and float or None."""
    min_force = real("min_force", min_force, low=0.0, high=MAX_FORCE_N)
    edges = integer("edges", edges, low=3, high=MAX_EDGES)
    if max_force is not None:
        max_force = real(f"max_force (> min_force {min_force:g})", max_force, low=min_force,
                         high=MAX_FORCE_N, open_low=True)
    return min_force, edges, max_force


def tangent_bases(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (t1, t2) per normal (..., 3), with (t1, t2, n) right-handed."""
    n = np.asarray(normals, dtype=float)
    # t1: the cross product with the coordinate axis least aligned with n, e_k x n.
    t1 = np.einsum("...ij,...j->...i", _AXIS_CROSS[np.abs(n).argmin(axis=-1)], n)
    t1 /= np.sqrt(np.einsum("...i,...i->...", t1, t1))[..., None]
    return t1, cross(n, t1)


def contact_frames(normals: np.ndarray) -> np.ndarray:
    """The frame F = (n; t1; t2) of each normal (..., 3) as rows: (..., 3, 3)."""
    t1, t2 = tangent_bases(normals)
    return np.stack([np.asarray(normals), t1, t2], axis=-2)


# _AXIS_CROSS[k] @ v = e_k x v.
_AXIS_CROSS = skew(np.eye(3))
_AXIS_CROSS.setflags(write=False)


@dc.dataclass(frozen=True, eq=False)
class ConstraintSet:
    """C f >= d for one contact configuration, stored by rows (see the module docstring)."""

    directions: np.ndarray  # (m, 3) u_r
    contact: np.ndarray     # (m,) index of the contact each row acts on
    bounds: np.ndarray      # (m,) d_r [N]
    family: np.ndarray      # (m,) index into FAMILIES
    num_contacts: int

    @classmethod
    def build(cls, contacts, *, min_force: float, edges: int = 12,
              max_force: float | None = None) -> "ConstraintSet":
        """The rows of a ContactSet."""
        layout = RowLayout.build(contacts, min_force=min_force, edges=edges, max_force=max_force)
        return cls(layout.directions(contact_frames(contacts.normals)), layout.contact,
                   layout.bounds, layout.family, contacts.num_contacts)

    @property
    def num_rows(self) -> int:
        return len(self.bounds)

    def dense(self) -> np.ndarray:
        """C as a dense (m x 3n) matrix."""
        C = np.zeros((self.num_rows, 3 * self.num_contacts))
        columns = 3 * self.contact[:, None] + np.arange(3)
        np.put_along_axis(C, columns, self.directions, axis=1)
        return C

    def apply(self, forces) -> np.ndarray:
        """C f for forces given as (n, 3) or stacked (3n,)."""
        F = np.reshape(forces, (self.num_contacts, 3))
        return np.einsum("mk,mk->m", self.directions, F[self.contact])

    def slack(self, forces) -> np.ndarray:
        """C f - d [N]: non-negative where the constraint holds."""
        return self.apply(forces) - self.bounds

    def in_fe_coordinates(self, plane) -> tuple[np.ndarray, np.ndarray]:
        """(C_fe, d_fe) with C_fe x >= d_fe  <=>  C (B x + f0) >= d on one FE-plane:
        C_fe = C B and d_fe = d - C f0 (the paper's eq. 3 leaves out the f0 shift)."""
        C = self.dense()
        return C @ plane.B, self.bounds - C @ plane.f0

    def describe_rows(self, rows) -> str:
        """'friction (contacts 0, 2); min_force (contact 1)' for the given rows."""
        parts = []
        for family_index, family_name in enumerate(FAMILIES):
            selected = [r for r in rows if self.family[r] == family_index]
            if selected:
                touched = sorted({int(self.contact[r]) for r in selected})
                label = "contact" if len(touched) == 1 else "contacts"
                parts.append(f"{family_name} ({label} {', '.join(map(str, touched))})")
        return "; ".join(parts) if parts else "no constraint"
