"""Force traces and object angles of an experiment as a PNG, like the GeoDEx paper's figures.

PlotForceTraces draws, for each finger of the grasp, the desired force, the force that was fed
back to the admittance controller (the estimate or the raw readings, whichever the run used)
and the true contact force over time (paper Fig. 8 and 12), and for the pivoting scenarios the
object's angle with its reference (Fig. 9, 16, 17).

What a force trace shows: the component of each force along the planned force direction,
f(t) . d(t), with d(t) = f_des(t) / |f_des(t)| the unit direction of the finger's plan at t,
held from the last plan while there is none (and taken from the first plan before it). The
desired trace is then |f_des|, and the fed-back and true traces say how much of the planned
squeeze each one puts on the object. A finger that is never planned gets magnitudes |f|
instead (and says so in its label). Forces are those ON the object, in W [N].

matplotlib draws off-screen (a Figure on the Agg canvas; pyplot and its global state are not
used), so no display is needed.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from geodex_drake.models.taxels import FINGERS, check_fingers
from geodex_drake.systems.common import FEEDBACK

# The same colours as the Meshcat arrows (systems.force_visualizer.ARROW_STYLES).
COLORS = {"desired": (0.10, 0.60, 0.20), "estimated": (0.15, 0.35, 0.95),
          "raw": (0.80, 0.10, 0.80), "true": (0.05, 0.05, 0.05)}
_PLANNED = 1e-6  # [N] a desired force above this is a plan


def PlannedDirections(desired) -> tuple[np.ndarray, bool]:
    """The unit planned-force direction of one finger at each time and whether it was ever
    planned: desired (K, 3) [N] -> ((K, 3), bool). Where there is no plan the last plan's
    direction is held (the first plan's before it); zeros if there was never a plan."""
    desired = np.asarray(desired, dtype=float)
    norms = np.linalg.norm(desired, axis=1)
    planned = norms > _PLANNED
    if not planned.any():
        return np.zeros_like(desired), False
    index = np.where(planned, np.arange(len(desired)), -1)
    index = np.maximum.accumulate(index)          # the last plan at or before k
    index[index < 0] = np.argmax(planned)         # before the first plan: the first plan
    return desired[index] / norms[index, None], True


def ForceAlongPlan(forces, directions) -> np.ndarray:
    """f(t) . d(t) for (K, 3) forces and (K, 3) directions [N]."""
    return np.einsum("ki,ki->k", np.asarray(forces, dtype=float), directions)


def _check_result(result, fingers):
    times = np.asarray(result.times, dtype=float)
    if times.ndim != 1 or len(times) < 1:
        raise ValueError(f"result.times must be a (K,) array with K >= 1, got shape "
                         f"{times.shape}")
    arrays = {}
    for name in ("desired", "estimated", "raw", "true"):
        value = np.asarray(getattr(result, name), dtype=float)
        if value.shape != (len(times), len(FINGERS), 3):
            raise ValueError(f"result.{name} must have shape ({len(times)}, {len(FINGERS)}, 3) "
                             f"(time, finger, xyz), got {value.shape}")
        arrays[name] = value
    if result.feedback not in FEEDBACK:
        raise ValueError(f"result.feedback must be one of {FEEDBACK}, got {result.feedback!r}")
    fingers = (check_fingers(result.fingers, name="result.fingers") if fingers is None
               else check_fingers(fingers))
    angles = {}
    for name in ("object_angle_deg", "object_angle_reference_deg"):
        value = getattr(result, name, None)
        if value is not None:
            value = np.asarray(value, dtype=float)
            if value.shape != times.shape:
                raise ValueError(f"result.{name} must have shape {times.shape}, got "
                                 f"{value.shape}")
        angles[name] = value
    return times, arrays, fingers, angles


def _format_metric(name, value) -> str:
    if isinstance(value, (bool, np.bool_)):
        return f"{name} {'yes' if value else 'no'}"
    if isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value):
        return f"{name} {value:.3g}"
    return f"{name} {value}"


def PlotForceTraces(result, filename, *, fingers=None, dpi: int = 110) -> Path:
    """Writes the force traces (and the object angle, when the result has one) as a PNG.

    Args:
        result: an ExperimentResult, or any object with its attributes: scenario (str),
            feedback ("estimated" or "raw"), seed (int), fingers (list of finger names),
            success (bool), times (K,) [s]; desired, estimated, raw, true: (K, 4, 3) forces ON
            the object per finger (thumb, index, middle, ring) in W [N]; object_angle_deg and
            object_angle_reference_deg: (K,) [deg] or None; metrics: dict of numbers/bools.
        filename: the PNG to write (its folder must exist).
        fingers: the fingers to plot (default: result.fingers), drawn in finger order.

    Returns the path written. One subplot per finger: desired, fed back (labelled "estimated
    (fed back)" or "raw (fed back)") and true, as components along the planned direction
    (module docstring); then the object angle and its reference [deg] if present. The title
    names the scenario, the feedback, the seed and the outcome; the metrics are listed below.
    """
    from matplotlib.figure import Figure

    path = Path(filename)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"plot: folder {path.parent} does not exist")
    times, arrays, fingers, angles = _check_result(result, fingers)
    angle = angles["object_angle_deg"]
    reference = angles["object_angle_reference_deg"]
    rows = len(fingers) + (angle is not None)
    metrics = getattr(result, "metrics", None) or {}
    footer = "; ".join(_format_metric(k, v) for k, v in metrics.items())
    footer_lines = textwrap.wrap(footer, 110) if footer else []

    figure = Figure(figsize=(8.0, 1.9 * rows + 1.0 + 0.18 * len(footer_lines)), dpi=dpi,
                    layout="constrained")
    axes = figure.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    feedback = result.feedback
    for axis, finger in zip(axes, fingers):
        row = FINGERS.index(finger)
        directions, planned = PlannedDirections(arrays["desired"][:, row])
        if planned:
            def value(name):
                return ForceAlongPlan(arrays[name][:, row], directions)
            ylabel = f"{finger}\nalong plan [N]"
        else:
            def value(name):
                return np.linalg.norm(arrays[name][:, row], axis=1)
            ylabel = f"{finger}\n|f| [N] (no plan)"
        axis.plot(times, value("desired"), color=COLORS["desired"], linestyle="--",
                  linewidth=1.8, label="desired")
        shown = feedback if feedback != "none" else "estimated"
        axis.plot(times, value(shown), color=COLORS[shown], linewidth=1.4,
                  label=f"{shown} ({'fed back' if feedback != 'none' else 'not fed back'})")
        axis.plot(times, value("true"), color=COLORS["true"], linewidth=1.0, alpha=0.8,
                  label="true")
        axis.set_ylabel(ylabel)
        axis.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize="small", ncols=3)
    if angle is not None:
        axis = axes[-1]
        axis.plot(times, angle, color=(0.85, 0.35, 0.0), linewidth=1.4, label="object angle")
        if reference is not None:
            axis.plot(times, reference, color="0.3", linestyle="--", linewidth=1.2,
                      label="reference")
        axis.set_ylabel("object angle\n[deg]")
        axis.grid(True, alpha=0.3)
        axis.legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("time [s]")
    outcome = "success" if result.success else "failure"
    figure.suptitle(f"{result.scenario}: feedback {feedback}, seed {result.seed}, {outcome}")
    if footer_lines:
        figure.supxlabel("\n".join(footer_lines), fontsize="small", color="0.3")
    figure.savefig(path, format="png")
    return path
