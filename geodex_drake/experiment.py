"""Running a scenario: simulate the station, log the signals, compute the metrics.

    result = RunExperiment(scenario, meshcat=None)
    print(FormatSummary([result]))
"""

import dataclasses as dc
import sys
import time
from typing import NamedTuple

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from geodex_drake.models.taxels import FINGERS
from geodex_drake.motion import HAND
from geodex_drake.scenario import Scenario
from geodex_drake.station import MakeStation

LOG_PERIOD = 0.01  # [s]
# ExperimentResult's signals: the station's output ports they are logged from.
LOGGED_PORTS = {"desired": "force_planner.desired_forces_W",
                "estimated": "force_estimator.estimated_forces_W",
                "raw": "raw_forces.estimated_forces_W",
                "true": "tactile_sensor.true_contact_forces_W",
                "normals": "tactile_sensor.contact_normals_W",
                "in_contact": "tactile_sensor.in_contact",
                "taxel_forces": "tactile_sensor.taxel_forces",
                "planner_status": "force_planner.status",
                "estimator_status": "force_estimator.status",
                "lower_bounds": "force_estimator.saturated_fingers",
                "positions": "plant.state"}
# A pivot with tracking: "desired" is what the controller gets, the plan plus the tracker's
# correction (PivotTracker).
TRACKED_DESIRED = "pivot_tracker.desired_forces_W"
_STILL = 1e-6  # [m] flange offsets closer than this are the same place


class Phase(NamedTuple):
    """A stretch of a run that the scenario's motion makes: its name, start and end [s]."""

    name: str
    start: float
    end: float


def ScenarioPhases(scenario: Scenario) -> list[Phase]:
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


@dc.dataclass
class ExperimentResult:
    """The logged signals of one run and its metrics.

    times: (K,) [s]. desired, estimated, raw, true: (K, 4, 3) forces ON the object per
    finger in W [N] (finger order thumb, index, middle, ring; zero for fingers not in the
    grasp); desired is what the controller gets: the plan, plus for a tracked pivot the
    PivotTracker's correction. object_position: (K, 3) [m] and object_rotation: (K, 3, 3) in W; hand_position,
    hand_rotation: the same for the hand's base (hand_root). object_angle_deg and
    object_angle_reference_deg: (K,) for the pivoting scenarios, else None.
    planner_status, estimator_status: (K,) Status values. in_contact: (K, 4) bool, the
    fingertip reads a force (tactile_sensor.in_contact). taxel_forces: (K, 4, 42) the
    taxel readings [N]. normals: (K, 4, 3) the sensed unit contact normal per fingertip in
    W, into the object (tactile_sensor.contact_normals_W: the pad normal where the
    fingertip reads nothing); None for results built without it. lower_bounds: (K, 4)
    bool, the touching grasp fingers whose reading the estimator was told is a lower
    bound (force_estimator.saturated_fingers: the sensor's saturation flags, or an
    EffortCheck's); None for results built without it. phases: the scenario's
    phases (ScenarioPhases). force_error_window: (start, end) [s], the samples the force
    errors are averaged over (metrics.convergence_time to metrics.lift_end), or None.
    metrics: see `grasp_metrics`.
    """

    scenario: str
    feedback: str
    seed: int
    fingers: list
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
    taxel_forces: np.ndarray = None
    object_angle_deg: np.ndarray = None
    object_angle_reference_deg: np.ndarray = None
    normals: np.ndarray = None
    lower_bounds: np.ndarray = None
    phases: list = dc.field(default_factory=list)
    force_error_window: tuple | None = None
    wall_time_s: float = 0.0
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
        """The run's identity and metrics, for JSON."""
        return {"scenario": self.scenario, "feedback": self.feedback, "seed": self.seed,
                **{key: (v if v is None or isinstance(v, bool) else float(v))
                   for key, v in self.metrics.items()},
                "wall_time_s": self.wall_time_s,
                "real_time_factor": float(self.times[-1] / self.wall_time_s)
                if self.wall_time_s > 0 and len(self.times) else 0.0}


def RunExperiment(scenario: Scenario, *, meshcat=None, progress: bool = True,
                  html: str | None = None) -> ExperimentResult:
    """Simulates `scenario` for its duration and returns the logged result. With
    `progress`, prints the simulated time on one line; with `meshcat`, records the
    run (and writes it to `html` as a self-contained page, if given)."""
    station = MakeStation(scenario, meshcat=meshcat)
    builder = DiagramBuilder()
    builder.AddSystem(station)
    ports = dict(LOGGED_PORTS)
    if station.HasOutputPort(TRACKED_DESIRED):  # the controller gets the tracked forces
        ports["desired"] = TRACKED_DESIRED
    logs = {name: LogVectorOutput(station.GetOutputPort(port), builder, LOG_PERIOD)
            for name, port in ports.items()}
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(scenario.random_seed))
    simulator.Initialize()
    if meshcat is not None:
        meshcat.StartRecording(frames_per_second=50.0)
    start = time.perf_counter()
    _advance(simulator, scenario, progress, start)
    wall = time.perf_counter() - start
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        if html:
            from geodex_drake.visualization import ScenarioCamera, WriteStaticHtml
            camera_position, camera_target = ScenarioCamera(scenario, station)
            WriteStaticHtml(meshcat, html, camera_position=camera_position,
                            camera_target=camera_target)
    data = {name: log.FindLog(context) for name, log in logs.items()}
    result = _make_result(scenario, station.GetSubsystemByName("plant"), data, wall)
    result.metrics = grasp_metrics(result, scenario)
    return result


def _advance(simulator, scenario, progress, start):
    """Advances to the end; the progress line is redrawn on a terminal, and printed
    every tenth of the run otherwise (logs, CI)."""
    interactive = progress and sys.stderr.isatty()
    chunk = 0.1 if interactive else scenario.duration / 10
    steps = max(1, int(np.ceil(scenario.duration / chunk)))
    for k in range(1, steps + 1):
        t = min(scenario.duration, k * chunk)
        simulator.AdvanceTo(t)
        if progress:
            rate = t / max(time.perf_counter() - start, 1e-9)
            line = (f"[{scenario.name} {scenario.feedback} seed {scenario.random_seed}] "
                    f"t = {t:5.2f} / {scenario.duration:.2f} s ({rate:.2f}x real time)")
            sys.stderr.write(f"\r{line}" if interactive else f"{line}\n")
            sys.stderr.flush()
    if interactive:
        sys.stderr.write("\n")


def _make_result(scenario, plant, data, wall) -> ExperimentResult:
    times = data["desired"].sample_times()
    k = len(times)

    def forces(name):
        return data[name].data().T[:, :3 * len(FINGERS)].reshape(k, len(FINGERS), 3)

    positions = data["positions"].data().T[:, :plant.num_positions()]
    context = plant.CreateDefaultContext()
    body = plant.GetBodyByName(scenario.object)
    hand_root = plant.GetFrameByName("hand_root", plant.GetModelInstanceByName(HAND))
    object_X, hand_X = [], []
    for q in positions:
        plant.SetPositions(context, q)
        object_X.append(body.EvalPoseInWorld(context))
        hand_X.append(hand_root.CalcPoseInWorld(context))
    object_R = np.array([X.rotation().matrix() for X in object_X])
    angle = reference = None
    if scenario.pivot is not None:
        from geodex_drake.pivot import ObjectAngle, ReferenceAngle
        angle = ObjectAngle(scenario.pivot, object_R[0], object_R)
        reference = ReferenceAngle(scenario.pivot, times)
    return ExperimentResult(
        scenario=scenario.name, feedback=scenario.feedback, seed=scenario.random_seed,
        fingers=list(scenario.grasp.fingers), times=times, desired=forces("desired"),
        estimated=forces("estimated"), raw=forces("raw"), true=forces("true"),
        object_position=np.array([X.translation() for X in object_X]),
        object_rotation=object_R, object_angle_deg=angle, object_angle_reference_deg=reference,
        hand_position=np.array([X.translation() for X in hand_X]),
        hand_rotation=np.array([X.rotation().matrix() for X in hand_X]),
        planner_status=data["planner_status"].data()[0],
        estimator_status=data["estimator_status"].data()[0],
        in_contact=data["in_contact"].data().T > 0.5,
        taxel_forces=data["taxel_forces"].data().T.reshape(k, len(FINGERS), -1),
        normals=forces("normals"), lower_bounds=data["lower_bounds"].data().T > 0.5,
        phases=ScenarioPhases(scenario),
        force_error_window=(scenario.metrics.convergence_time, scenario.metrics.lift_end),
        wall_time_s=wall)


def _rotation_deg(R_a, R_b) -> float:
    return float(np.degrees(RotationMatrix(R_a.T @ R_b).ToAngleAxis().angle()))


def grasp_metrics(result: ExperimentResult, scenario: Scenario) -> dict:
    """The run's figures (None where there is nothing to judge them by):
    force_error_N / force_error_true_N: the mean of |f_des - f_obs| (the fed-back signal;
        with admittance.error "normal", of its component along the sensed normal, the
        error the controller acts on, so that the estimate and the normal-only raw
        readings are compared alike) and of |f_des - f_true| [N] over the touching pairs
        (sample, finger): the samples
        from metrics.convergence_time to lift_end and the grasp's fingers, where that
        finger touches the object (a nonzero true contact force) and its fingertip reads a
        force (in_contact). A finger that does not touch has no error to measure (the
        desired and observed forces of a finger the sensor does not see are zero), and a
        reading without contact (a taxel's hysteresis after a release) is not one the grasp
        makes, so both are left out rather than counted; None if no pair is left (the
        object was dropped, or never grasped): missing, not 0 N;
    object_rotation_deg: the largest rotation of the object relative to the hand between
        metrics.hold_start and metrics.lift_end [deg];
    object_displacement_m: the largest displacement of the object relative to the hand
        in the same window [m];
    lift_m: how far the object rose with the flange (its highest point in the window
        minus its height at hold_start) [m];
    judged: the run lasts to the end of the windows (scenario.duration >=
        metrics.lift_end); a shorter run has only part of them to go by, and is not judged;
    success: judged, and every grasp finger touches the object at the end of that window
        (still grasped; a grasp that never touched, or let go, fails), rotation <=
        max_rotation (if judged), displacement <= max_displacement, and the object
        followed at least min_lift_fraction of the lift (not dropped); for a pivot, judged
        and pivot_metrics' success. A run that is not judged is no success (False; the
        summary shows it as n/a, MetricText)."""
    spec = scenario.metrics
    t = result.times
    fingers = [FINGERS.index(f) for f in result.fingers]
    late = (t >= spec.convergence_time) & (t <= spec.lift_end)
    touching = (late[:, None] & result.in_contact[:, fingers]
                & (np.linalg.norm(result.true[:, fingers], axis=2) > 0))  # (K, grasp fingers)

    def error(observed, along_normals=False):
        difference = result.desired[:, fingers] - observed[:, fingers]
        if along_normals:  # the sensed normal: the raw force's direction
            raw = result.raw[:, fingers]
            length = np.linalg.norm(raw, axis=2, keepdims=True)
            normals = np.divide(raw, length, out=np.zeros_like(raw), where=length > 0)
            e = np.abs(np.sum(difference * normals, axis=2))
        else:
            e = np.linalg.norm(difference, axis=2)
        return float(np.mean(e[touching])) if touching.any() else None

    window = (t >= spec.hold_start) & (t <= spec.lift_end)
    relative = [R_h.T @ R_o for R_h, R_o in zip(result.hand_rotation[window],
                                                 result.object_rotation[window])]
    rotation = max((_rotation_deg(relative[0], R) for R in relative), default=None)
    p_HO = np.einsum("kji,kj->ki", result.hand_rotation[window],
                     result.object_position[window] - result.hand_position[window])
    displacement = float(np.max(np.linalg.norm(p_HO - p_HO[0], axis=1))) if window.any() else None
    heights = result.object_position[window, 2]
    lift = float(heights.max() - heights[0]) if window.any() else None
    lifted = spec.lift_height <= 0 or (lift is not None
                                       and lift >= spec.min_lift_fraction * spec.lift_height)
    # Still grasped at the end of the window: every grasp finger touches the object.
    end = np.flatnonzero(window)[-1] if window.any() else None
    grasped = end is not None and bool(np.all(
        result.in_contact[end, fingers] & (np.linalg.norm(result.true[end, fingers], axis=1) > 0)))
    still = (grasped and displacement is not None and displacement <= spec.max_displacement
             and (spec.max_rotation is None or rotation <= spec.max_rotation))
    fed_back = (None if result.observed is None
                else error(result.observed, along_normals=scenario.admittance.error == "normal"))
    metrics = {"force_error_N": fed_back,
               "force_error_true_N": error(result.true),
               "object_rotation_deg": rotation, "object_displacement_m": displacement,
               "lift_m": lift, "success": bool(still and lifted)}
    if scenario.pivot is not None:
        metrics.update(pivot_metrics(result, scenario))
    judged = scenario.duration >= spec.lift_end
    metrics.update(judged=judged, success=judged and metrics["success"])
    return metrics


def pivot_metrics(result: ExperimentResult, scenario: Scenario) -> dict:
    """A pivot's figures: angle_rms_deg, the RMS of the angle's error from the reference
    from metrics.convergence_time on [deg]; final_angle_error_deg, its error at the end;
    pivot_slip_m, how far the pivot point moved from its start at most [m]; success, both
    within the scenario's bounds (metrics.max_angle_rms, max_pivot_slip if judged)."""
    spec = scenario.metrics
    error = result.object_angle_deg - result.object_angle_reference_deg
    late = result.times >= spec.convergence_time
    rms = float(np.sqrt(np.mean(error[late] ** 2))) if late.any() else None
    p_WP = result.object_position + np.einsum("kij,j->ki", result.object_rotation,
                                              np.asarray(scenario.pivot.point, dtype=float))
    slip = float(np.max(np.linalg.norm(p_WP - p_WP[0], axis=1)))
    return {"angle_rms_deg": rms, "final_angle_error_deg": float(abs(error[-1])),
            "pivot_slip_m": slip,
            "success": bool(rms is not None and rms <= spec.max_angle_rms
                            and (spec.max_pivot_slip is None or slip <= spec.max_pivot_slip))}


# The metrics as the summaries show them: (label with its unit, key, how a value reads).
METRIC_ROWS = [("success", "success", lambda v: "yes" if v else "no"),
               ("force error, fed back [N]", "force_error_N", lambda v: f"{v:.3f}"),
               ("force error, true [N]", "force_error_true_N", lambda v: f"{v:.3f}"),
               ("object rotation [deg]", "object_rotation_deg", lambda v: f"{v:.2f}"),
               ("object displacement [mm]", "object_displacement_m",
                lambda v: f"{1000 * v:.1f}"),
               ("lift [cm]", "lift_m", lambda v: f"{100 * v:.1f}"),
               ("angle RMS error [deg]", "angle_rms_deg", lambda v: f"{v:.2f}"),
               ("final angle error [deg]", "final_angle_error_deg", lambda v: f"{v:.2f}"),
               ("pivot slip [mm]", "pivot_slip_m", lambda v: f"{1000 * v:.1f}")]
_FORMATS = {key: fmt for _, key, fmt in METRIC_ROWS}
NOT_JUDGED = "n/a (run ends before the judged window)"


def MetricText(metrics: dict, key: str) -> str:
    """How the summaries show metrics[key] (METRIC_ROWS): "n/a" where it was not judged
    (None, e.g. the force error without contact), and the success of a run that is not
    judged (metrics["judged"] False: too short) as NOT_JUDGED rather than "no"."""
    value = metrics[key]
    if key == "success" and metrics.get("judged", True) is False:
        return NOT_JUDGED
    if value is None:
        return "n/a"
    return _FORMATS[key](value)


def MetricRows(metrics: dict) -> list[tuple[str, str]]:
    """(label, MetricText) of each metric in `metrics` that METRIC_ROWS shows, in its order."""
    return [(label, MetricText(metrics, key)) for label, key, _ in METRIC_ROWS if key in metrics]


def FormatSummary(results) -> str:
    """A table with one column per run (e.g. estimated and raw feedback side by side), the
    metrics as MetricText shows them (n/a where not judged)."""
    header = ["", *[f"{r.feedback} (seed {r.seed})" for r in results]]
    rows = [[label, *[MetricText(r.metrics, key) for r in results]]
            for label, key, _ in METRIC_ROWS if all(key in r.metrics for r in results)]
    rows.append(["real time factor", *[f"{r.record()['real_time_factor']:.2f}" for r in results]])
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    lines = [f"{results[0].scenario}:"]
    for row in [header, *rows]:
        lines.append("  ".join(cell.ljust(width) for cell, width in zip(row, widths)))
    return "\n".join(lines)
