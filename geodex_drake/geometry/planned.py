"""A planned contact trajectory: where the fingers and the environment will touch the
object over time (e.g. along a pivot), before the physical parameters (friction, sensor
noise, mass) that make it a ContactTrajectory for the planner.

    planned = PlannedContacts(times=..., finger_points=..., finger_normals=...,
                              extrinsic_points=..., extrinsic_normals=..., com=...)
    steps = planned.contact_trajectory(finger_friction=0.8, extrinsic_friction=0.6,
                                       sigma=0.5, mass=0.15)
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from geodex_drake.geometry.contacts import ContactTrajectory


def _array(name, value, shape) -> np.ndarray:
    """value as a read-only float array of `shape` (None: any size there), finite."""
    array = np.array(value, dtype=float)
    if array.ndim != len(shape) or any(want is not None and have != want
                                       for have, want in zip(array.shape, shape)):
        expected = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name} must have shape {expected}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    array.setflags(write=False)
    return array


@dc.dataclass(frozen=True, eq=False)
class PlannedContacts:
    """The contacts along a planned motion, in one frame (W for the station).

    times: (T,) [s], increasing. finger_points, finger_normals: (T, k, 3) for the k
    fingers of the grasp, in FINGERS order [m]. extrinsic_points, extrinsic_normals:
    (T, num_extrinsic, 3) [m] (num_extrinsic may be 0). com: (T, 3), the object's COM [m].
    Normals point into the object. The arrays are copied and read-only; a bad shape or a
    non-finite value raises ValueError naming the field.
    """

    times: np.ndarray
    finger_points: np.ndarray
    finger_normals: np.ndarray
    extrinsic_points: np.ndarray
    extrinsic_normals: np.ndarray
    com: np.ndarray

    def __post_init__(self):
        times = _array("times", self.times, (None,))
        if len(times) < 1 or np.any(np.diff(times) <= 0):
            raise ValueError(f"times must be increasing, got {self.times!r}")
        steps = len(times)
        fingers = _array("finger_points", self.finger_points, (steps, None, 3))
        extrinsic = _array("extrinsic_points", self.extrinsic_points, (steps, None, 3))
        fields = {"times": times, "finger_points": fingers, "extrinsic_points": extrinsic,
                  "finger_normals": _array("finger_normals", self.finger_normals, fingers.shape),
                  "extrinsic_normals": _array("extrinsic_normals", self.extrinsic_normals,
                                              extrinsic.shape),
                  "com": _array("com", self.com, (steps, 3))}
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    @property
    def num_steps(self) -> int:
        return len(self.times)

    @property
    def num_fingers(self) -> int:
        return self.finger_points.shape[1]

    @property
    def num_extrinsic(self) -> int:
        return self.extrinsic_points.shape[1]

    def contact_trajectory(self, *, finger_friction: float, extrinsic_friction: float,
                           sigma: float, mass: float, gravity=(0.0, 0.0, -9.81),
                           torque_tolerance: float = 0.0) -> ContactTrajectory:
        """The ContactTrajectory of these contacts, fingers first: the fingers with
        finger_friction and a sensor of standard deviation sigma [N], the extrinsic
        contacts with extrinsic_friction and no sensor; mass [kg], gravity [m/s^2] and
        torque_tolerance [N*m] as for ContactSet."""
        k, n_e = self.num_fingers, self.num_extrinsic
        return ContactTrajectory(
            positions=np.concatenate([self.finger_points, self.extrinsic_points], axis=1),
            normals=np.concatenate([self.finger_normals, self.extrinsic_normals], axis=1),
            friction=np.r_[np.full(k, finger_friction), np.full(n_e, extrinsic_friction)],
            is_finger=np.r_[np.ones(k, bool), np.zeros(n_e, bool)],
            sigma=np.r_[np.full(k, sigma), np.full(n_e, np.inf)],
            mass=mass, com=self.com, gravity=gravity, torque_tolerance=torque_tolerance)
