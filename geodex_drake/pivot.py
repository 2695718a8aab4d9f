"""Pivoting (paper IV-C): the object turns about an axis through a point where it touches
the table, e.g. the cube about its edge, the screwdriver about its tip.

The reference is the object's angle about the axis over time (PivotSpec); from it come
the object's planned poses, the contacts the force planner plans along (PlannedContacts),
and the rigid motion the hand's base follows for part of the turn.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix

from geodex_drake.geometry.planned import PlannedContacts

if TYPE_CHECKING:  # scenario.py imports the systems, one of which uses this module
    from geodex_drake.scenario import GraspSpec, PivotSpec

TABLE_NORMAL_W = np.array([0.0, 0.0, 1.0])


def _unit_axis(spec: PivotSpec) -> np.ndarray:
    axis = np.asarray(spec.axis, dtype=float)
    return axis / np.linalg.norm(axis)


def ReferenceAngle(spec: PivotSpec, t) -> np.ndarray:
    """The planned angle [deg] at times t [s]: start_angle until times[0], end_angle from
    times[1], a smoothstep (zero speed at both ends) between."""
    t0, t1 = spec.times
    u = np.clip((np.asarray(t, dtype=float) - t0) / (t1 - t0), 0.0, 1.0)
    return spec.start_angle + (spec.end_angle - spec.start_angle) * u * u * (3 - 2 * u)


def TurnAboutPivot(spec: PivotSpec, X_WO0: RigidTransform, angle_deg: float) -> RigidTransform:
    """The rigid motion X (in W) that turns by angle_deg about the pivot axis through the
    pivot point of the object at X_WO0: a pose X_WA becomes X @ X_WA."""
    p_WP = X_WO0 @ np.asarray(spec.point, dtype=float)
    R = RotationMatrix(AngleAxis(np.radians(angle_deg), _unit_axis(spec)))
    return RigidTransform(R, p_WP - R @ p_WP)


def ObjectAngle(spec: PivotSpec, R_WO0, R_WO) -> np.ndarray:
    """The object's angle about the pivot axis [deg]: start_angle plus the twist about
    the axis of each R_WO (K, 3, 3) relative to R_WO0 (swing-twist decomposition)."""
    axis = _unit_axis(spec)
    angles = []
    for R in np.reshape(R_WO, (-1, 3, 3)):
        q = RotationMatrix(R @ np.asarray(R_WO0).T).ToQuaternion()
        angles.append(2 * np.arctan2(np.dot(q.xyz(), axis), q.w()))
    angles = np.unwrap(np.array(angles))
    return spec.start_angle + np.degrees(angles)


def TurningForces(points_W, p_WP, axis_W, torque: float) -> np.ndarray:
    """The smallest finger forces (k, 3) [N], in W, whose torque about the axis axis_W
    through p_WP is `torque` [N*m]: at contact points_W (k, 3) [m], f_i = c (a x r_i) with
    r_i = p_i - p_WP and c = torque / sum_i |a x r_i|^2 (minimising sum |f_i|^2 subject to
    sum a . (r_i x f_i) = torque, whose Lagrange condition makes each f_i parallel to
    a x r_i). Each finger pushes along its arc about the axis, the farther from it the
    harder; the net force they leave is the pivot's (the table's) to carry. Raises
    ValueError when every point is on the axis (no force turns the object)."""
    axis = np.asarray(axis_W, dtype=float)
    axis = axis / np.linalg.norm(axis)
    arms = np.cross(axis, np.reshape(np.asarray(points_W, dtype=float), (-1, 3))
                    - np.asarray(p_WP, dtype=float))
    lever = float(np.sum(arms * arms))
    if not lever > 1e-12:
        raise ValueError(f"points_W {np.asarray(points_W).tolist()} are on the axis through "
                         f"p_WP {np.asarray(p_WP).tolist()}: no force about it")
    return (float(torque) / lever) * arms


def PlannedPivotContacts(pivot: PivotSpec, grasp: GraspSpec, X_WO0: RigidTransform, *,
                         com_O) -> PlannedContacts:
    """The contacts along the reference, in W: the fingers where the grasp puts them on the
    object, the table contacts at pivot.extrinsic_points, and the COM (com_O, in the
    object frame [m]), at pivot.steps times from the start of the turn to its end,
    preceded by the start at t = 0; X_WO0 is the object's pose at the start."""
    times = np.r_[0.0, np.linspace(pivot.times[0], pivot.times[1], pivot.steps)]
    p_OC = np.asarray(grasp.contact_points, dtype=float)
    n_O = np.asarray(grasp.contact_normals, dtype=float)
    n_O = n_O / np.linalg.norm(n_O, axis=1, keepdims=True)
    p_OE = np.reshape(np.asarray(pivot.extrinsic_points, dtype=float), (-1, 3))
    com_O = np.asarray(com_O, dtype=float)
    poses = [TurnAboutPivot(pivot, X_WO0, a - pivot.start_angle) @ X_WO0
             for a in ReferenceAngle(pivot, times)]
    return PlannedContacts(
        times=times,
        finger_points=np.array([(X @ p_OC.T).T for X in poses]),
        finger_normals=np.array([(X.rotation() @ n_O.T).T for X in poses]),
        extrinsic_points=np.array([(X @ p_OE.T).T.reshape(-1, 3) for X in poses]),
        extrinsic_normals=np.tile(TABLE_NORMAL_W, (len(times), len(p_OE), 1)),
        com=np.array([X @ com_O for X in poses]))
