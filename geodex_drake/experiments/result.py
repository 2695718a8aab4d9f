"""What a run returns: the logged signals of one experiment (ExperimentResult) and the
phases of the scenario's motion (scenario_phases), in the units and frames of the station's
ports."""

import dataclasses as dc
import hashlib
import json
from typing import NamedTuple

import numpy as np

from geodex_drake.station.scenario import Scenario

_STILL = 1e-6  # [m] flange offsets closer than this are the same place
Q0_RESOLUTION = 1e-6  # [rad or m] q0 is rounded to this before it is hashed (positions_sha256)

class Phase(NamedTuple):
    """A stretch of a run that the scenario's motion makes: its name, start and end [s]."""

    name: str
    start: float
    end: float


def scenario_phases(scenario: Scenario) -> list[Phase]:
    """The phases of a run of `scenario`, in time order, from 0 to scenario.duration (a
    phase past the duration is cut off or left out).

    A pivot: "grasp" until pivot.times[0], "turn" until pivot.times[1], then "hold".
    Otherwise each interval of arm_motion.times is named by how the flange moves in it:
    "lift" (up), "put down" (down), "move" (any other motion); still, "grasp" at the
    start's height before any lift, "hold lifted" above it, "on table" at it after a lift
    (the hand keeps its grasp: nothing releases the object). Before the first time and
    after the last one the flange is still. Neighbours with the same name are merged, so
    a scenario without arm motion is one "grasp" phase.
    """
    end = float(scenario.duration)
    if scenario.pivot is not None:
        start, stop = scenario.pivot.times
        marks = [("grasp", 0.0), ("turn", start), ("hold", stop)]
    else:
        times = [float(t) for t in scenario.arm_motion.times]
        offsets = np.asarray(scenario.arm_motion.offsets, dtype=float)
        marks, lifted = [], False

        def still(offset):
            height = offset[2] - offsets[0][2]
            if height > _STILL:
                return "hold lifted"
            return "on table" if lifted else "grasp"

        marks.append((still(offsets[0]), 0.0))
        for t, a, b in zip(times, offsets, offsets[1:]):
            rise = b[2] - a[2]
            if np.linalg.norm(b - a) <= _STILL:
                name = still(a)
            elif abs(rise) > _STILL and abs(rise) >= np.linalg.norm((b - a)[:2]):
                name = "lift" if rise > 0 else "put down"
                lifted = lifted or rise > 0
            else:
                name = "move"
            marks.append((name, t))
        marks.append((still(offsets[-1]), times[-1]))
    phases = []
    for (name, start), (_, stop) in zip(marks, [*marks[1:], ("", end)]):
        start, stop = min(start, end), min(stop, end)
        if stop <= start:
            continue
        if phases and phases[-1].name == name:
            phases[-1] = phases[-1]._replace(end=stop)
        else:
            phases.append(Phase(name, start, stop))
    return phases


def positions_sha256(q) -> str:
    """The identity of a configuration: the SHA-256 (64 hex digits) of the JSON list of the
    positions `q` (a plant's generalized positions [rad, m]) as integer multiples of
    Q0_RESOLUTION (1e-6), rounded to the nearest. Rounding first makes it blind to last-bit
    float noise, so that two machines that found the same grasp give the same digest (a
    position within noise of a rounding boundary can still tell them apart); any
    difference of a micro-unit or more changes it. Raises ValueError on a non-finite q."""
    q = np.asarray(q, dtype=float).reshape(-1)
    if not np.all(np.isfinite(q)):
        raise ValueError(f"q must be finite, got {q!r}")
    steps = [int(v) for v in np.rint(q / Q0_RESOLUTION)]
    return hashlib.sha256(json.dumps(steps).encode()).hexdigest()


@dc.dataclass
class ExperimentResult:
    """The logged signals of one run and its metrics.

    fingers: the grasp's fingers; hand_fingers: the hand's sensed fingers (a tuple, the
    robot's layout's fingers, in port order), which index every per-finger array below
    (F = len(hand_fingers)). times: (K,) [s]. desired, estimated, raw, true: (K, F, 3)
    forces ON the object per finger in W [N] (zero for fingers not in the grasp); desired
    is what the controller gets: the plan, plus for a tracked pivot the PivotTracker's
    correction. object_position: (K, 3) [m] and object_rotation: (K, 3, 3) in W;
    hand_position, hand_rotation: the same for the hand's base (hand_root).
    object_angle_deg and object_angle_reference_deg: (K,) for the pivoting scenarios, else
    None. planner_status, estimator_status: (K,) Status values. in_contact: (K, F) bool,
    the fingertip reads a force (tactile_sensor.in_contact). non_fingertip_contact: (K,)
    [N], the largest contact force between the object and a body of the robot other than
    the grasp's fingertips (RobotContactMonitor's max_contact_force): what no sensor of
    the grasp sees. taxel_forces: (K, F, taxels) the taxel readings [N]. normals: (K, F, 3)
    the sensed unit contact normal per fingertip in W, into the object
    (tactile_sensor.contact_normals_W: the pad normal where the fingertip reads nothing);
    None for results built without it. lower_bounds: (K, F) bool, the touching grasp
    fingers whose reading the estimator was told is a lower bound
    (force_estimator.saturated_fingers: the sensor's saturation flags, or an
    EffortCheck's); None for results built without it. phases: the scenario's phases
    (scenario_phases). force_error_window: (start, end) [s], the samples the force errors
    are averaged over (metrics.convergence_time to metrics.lift_end), or None. q0: the
    station's initial positions (the plant's default positions: the planned grasp) [rad,
    m], or None for results built without it; record() identifies it by positions_sha256.
    metrics: see `grasp_metrics`.
    """

    scenario: str
    feedback: str
    seed: int
    fingers: list
    hand_fingers: tuple
    times: np.ndarray
    desired: np.ndarray
    estimated: np.ndarray
    raw: np.ndarray
    true: np.ndarray
    object_position: np.ndarray
    object_rotation: np.ndarray
    hand_position: np.ndarray
    hand_rotation: np.ndarray
    planner_status: np.ndarray
    estimator_status: np.ndarray
    in_contact: np.ndarray
    non_fingertip_contact: np.ndarray
    taxel_forces: np.ndarray = None
    object_angle_deg: np.ndarray = None
    object_angle_reference_deg: np.ndarray = None
    normals: np.ndarray = None
    lower_bounds: np.ndarray = None
    phases: list = dc.field(default_factory=list)
    force_error_window: tuple | None = None
    wall_time_s: float = 0.0
    q0: np.ndarray = None
    metrics: dict = dc.field(default_factory=dict)

    @property
    def observed(self) -> np.ndarray | None:
        """The force that was fed back: the estimate or the raw readings; None with
        feedback "none"."""
        return {"estimated": self.estimated, "raw": self.raw}.get(self.feedback)

    @property
    def success(self) -> bool:
        return bool(self.metrics.get("success", False))

    def record(self) -> dict:
        """The run's identity and metrics, for JSON: q0_sha256 is positions_sha256(q0),
        the grasp the run started from (None without q0). A metric that is a dict (a
        hardware run's "hardware" figures) is kept as it is."""
        return {"scenario": self.scenario, "feedback": self.feedback, "seed": self.seed,
                "q0_sha256": None if self.q0 is None else positions_sha256(self.q0),
                **{key: (v if v is None or isinstance(v, (bool, dict)) else float(v))
                   for key, v in self.metrics.items()},
                "wall_time_s": self.wall_time_s,
                "real_time_factor": float(self.times[-1] / self.wall_time_s)
                if self.wall_time_s > 0 and len(self.times) else 0.0}
