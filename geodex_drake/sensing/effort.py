"""What a finger's joint effort says of its contact force, as plain numpy (no Drake).

The paper's failures (section V): a fingertip "saturated at a certain level despite the
torque applied by the finger joint". The joint torques are that evidence. A finger held
still against the object balances its contact force through its joints,

    J^T f = tau,   tau = the actuator torques (the PD, the feed-forward, gravity's
                   compensation) + gravity's generalized force on the joints,

with J the translational Jacobian (3 x joints) of a point on the fingertip and f the
force ON the object [N]. A finger has four joints and f three components, so f follows
by least squares from the joints that are free: a joint at (or within a clearance of) a
limit also carries the limit's reaction, which the equation leaves out. The answer is
quasi-static: it ignores the finger's inertia, its joints' friction and any contact off
the fingertip, which is why `understated_readings` asks for a margin before it doubts a
reading.
"""

from __future__ import annotations

import numpy as np


def effort_contact_force(J, tau, free, *, min_singular_value: float = 1e-3):
    """The force ON the object (3,) [N] that the finger's joint torques balance, or None.

    Args:
        J: (3, k) the translational Jacobian of the fingertip point over the finger's
            k joints [m/rad], in W.
        tau: (k,) the torques the joints apply to balance the contact [N*m]: the
            actuator torques plus gravity's generalized force.
        free: (k,) bool, the joints whose equation holds (away from their limits).
        min_singular_value: the smallest singular value of the free joints' J^T [m] for
            a determined answer (a finger stretched out along the force cannot tell it).
    Returns None when fewer than three joints are free or they do not determine f.
    """
    J, tau = np.asarray(J, dtype=float), np.asarray(tau, dtype=float)
    free = np.asarray(free, dtype=bool)
    if J.ndim != 2 or J.shape[0] != 3 or tau.shape != J.shape[1:] or free.shape != tau.shape:
        raise ValueError(f"J must be (3, k) with tau and free (k,), got shapes {J.shape}, "
                         f"{tau.shape} and {free.shape}")
    if not (np.all(np.isfinite(J)) and np.all(np.isfinite(tau))):
        raise ValueError("J and tau must be finite")
    A = J[:, free].T                                   # (free joints, 3)
    if A.shape[0] < 3:
        return None
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    if s[-1] < min_singular_value:
        return None
    return Vt.T @ ((U.T @ tau[free]) / s)


def understated_readings(readings, effort_normal_forces, known, margin: float) -> np.ndarray:
    """(k,) bool: where a reading [N] is more than `margin` [N] below the normal force its
    finger's joint effort implies, and so is a lower bound of that force rather than a
    value (a saturated or partly dead fingertip; the paper's failures). Only where `known`
    ((k,) bool: the effort determined the force)."""
    readings = np.asarray(readings, dtype=float)
    effort = np.asarray(effort_normal_forces, dtype=float)
    known = np.asarray(known, dtype=bool)
    if not (readings.shape == effort.shape == known.shape):
        raise ValueError(f"readings, effort_normal_forces and known must have one shape, got "
                         f"{readings.shape}, {effort.shape} and {known.shape}")
    if not (np.isfinite(margin) and margin > 0):
        raise ValueError(f"margin must be a finite number > 0 [N], got {margin!r}")
    return known & (readings < np.where(known, effort, 0.0) - margin)
