"""Test helper: checking a plan against the robust problem it claims to solve, by sampling.

Used (tests/test_socp.py) to hold the geometric planner and the SOCP baseline to the same standard:
every force of the trusted-measurement ellipsoid around the planned forces must
lie in the circular friction cones (which contain the inscribed pyramids) and
respect the minimum finger force.
"""

from __future__ import annotations

import numpy as np

from geodex_drake.geometry.contacts import ContactSet
from geodex_drake.geometry.ellipsoid import TrustEllipsoid
from geodex_drake.geometry.fe_plane import FEPlane


def sampled_worst_margins(contacts: ContactSet, forces, *, min_force: float,
                          confidence: float | None = None, samples: int = 2000,
                          rng: np.random.Generator | None = None) -> dict[str, float]:
    """The worst margins over `samples` forces of the ellipsoid around `forces` [N].

    Returns:
        friction: min over samples and contacts of mu n.f - ||f - (n.f) n||;
        min_force: min over samples and fingers of n.f - min_force;
        equilibrium: the largest net-wrench residual of the samples.
        Each constraint holds where its margin is >= 0.
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    plane = FEPlane.from_contacts(contacts)
    ellipsoid = TrustEllipsoid.build(contacts, plane, confidence=confidence)
    center = plane.project(np.ravel(forces))
    if np.linalg.norm(plane.lift(center) - np.ravel(forces)) > 1e-6:
        raise ValueError("forces are not on the FE-plane: they do not balance the weight")
    points = ellipsoid.sample(center, samples, rng)
    F = (points @ plane.B.T + plane.f0).reshape(samples, contacts.num_contacts, 3)
    normal = np.einsum("sik,ik->si", F, contacts.normals)
    tangential = np.linalg.norm(F - normal[..., None] * contacts.normals, axis=2)
    residual = contacts.equilibrium_matrix() @ F.reshape(samples, -1).T \
        + contacts.gravity_wrench[:, None]
    return {"friction": float(np.min(contacts.friction * normal - tangential)),
            "min_force": float(np.min(normal[:, contacts.finger_indices]) - min_force),
            "equilibrium": float(np.max(np.linalg.norm(residual, axis=0)))}
