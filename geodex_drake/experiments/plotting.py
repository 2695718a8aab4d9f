"""The force traces of a run as one figure, in the style of the GeoDEx paper's Fig. 8 and 12.

    figure = force_traces_figure(result)          # a matplotlib Figure, to inspect or show
    plot_force_traces(result, "wrench.png")       # the same, written as a PNG

One row per finger of the grasp and two columns: the normal force f . n [N] and the
tangential force |f - (f . n) n| [N] of the desired, estimated, raw and true forces (all four,
forces ON the object in W). n is the finger's sensed contact normal, into the object
(ExperimentResult.normals, tactile_sensor.contact_normals_W), held from the last sample at
which the fingertip sensed a contact (in_contact; the first such sample's before it); a result
without normals (or a finger that never sensed one) takes the planned direction
f_des / |f_des| instead, held likewise, and its axis label says so. The raw force is the
reading along the sensed normal, so its tangential part is zero by construction ("raw
(normal only)"): the tangential column shows what the raw baseline cannot see. The signal
fed back to the admittance controller is drawn thicker and labelled "fed back".

The scenario's phases (ExperimentResult.phases, experiment.scenario_phases) are shaded, with
their names at the top, and the force error's window (ExperimentResult.force_error_window) is
a dotted box. Where the estimator took a finger's reading as a lower bound
(ExperimentResult.lower_bounds: saturated, or doubted by an EffortCheck), that finger's
normal-force panel has an amber band. The pivots add the object's angle and its reference
below (paper Fig. 9, 16, 17). The title names the scenario, the feedback, the seed and the outcome; the box below
lists the metrics as `geodex-drake run` prints them (experiment.metric_rows).

What the traces show, as read from wrench_grasp and cube_pivot runs (seed 0). A grasp's plan
is made when its fingers first touch (0.06 s in wrench_grasp) and made again only when the
sensed contacts move by more than planner.replan_distance (2 cm there) or turn by more than
replan_angle: the lift moves them that far, so the desired forces step once partway through it
(3.4 s; with raw feedback also at 6.6 and 7.0 s, in the put down). The step is the plan for
the contacts as they are then, in both columns (up to 0.35 N normal and 0.45 N tangential);
the lift does not change the load a grasp is planned for (its planner does not model the
table). The true forces do feel the table, which carries part of the weight before the lift:
with the estimate fed back, the index and middle fingers' true tangential forces average 0.2
and 0.6 N there against a plan of 1.1 and 0.95 N, and 1.2 and 1.3 N against 1.3 and 1.4 N
while lifted (so a grasp's force errors are judged once lifted); after the put down the middle
finger's falls to 0.2 N again. The normal forces' spike at 7 s is the wrench landing. A
pivot's plan is precomputed along the turn and changes smoothly. A step in both columns with
no change of the force itself is the sensed normal's: in wrench_grasp the index finger's
normal turns by 6 deg at 0.72 s and its planned force, unchanged, moves from the tangential
into the normal column. The raw force's tangential part is zero up to the estimator's
one-update lag behind the sensor (10 ms: the raw force is the reading along the previous sample's
normal), which shows as spikes where the sensed normal jumps.

matplotlib draws off-screen (a Figure on the Agg canvas; pyplot and its global state are not
used), so no display is needed.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from geodex_drake.models.taxels import check_fingers
from geodex_drake.systems.common import FEEDBACK

# The same colours as the Meshcat arrows (systems.force_visualizer.ARROW_STYLES).
COLORS = {"desired": (0.10, 0.60, 0.20), "estimated": (0.15, 0.35, 0.95),
          "raw": (0.80, 0.10, 0.80), "true": (0.05, 0.05, 0.05)}
SIGNALS = ("desired", "estimated", "raw", "true")  # the traces, in drawing order
_PLANNED = 1e-6  # [N] a desired force above this is a plan
_SENSED = 0.5  # a sensed normal shorter than this is none (a unit normal, or zero)
_PHASE_SHADES = (0.06, 0.16)  # the phases' grey, alternating [alpha]
_ANGLE_COLOR = (0.85, 0.35, 0.0)
_BOUND_COLOR = (0.95, 0.65, 0.0)  # where a finger's reading was taken as a lower bound
_ROW = 1.6  # [in] the height of a finger's row


def held_directions(vectors, valid) -> np.ndarray | None:
    """Unit directions of (K, 3) `vectors` where `valid` (K,) holds, carried over the
    samples where it does not: the last valid one's, and the first valid one's before it.
    None if no sample is valid."""
    vectors = np.asarray(vectors, dtype=float)
    valid = np.asarray(valid, dtype=bool) & (np.linalg.norm(vectors, axis=1) > 0)
    if not valid.any():
        return None
    index = np.where(valid, np.arange(len(vectors)), -1)
    index = np.maximum.accumulate(index)          # the last valid sample at or before k
    index[index < 0] = np.argmax(valid)           # before the first: the first
    held = vectors[index]
    return held / np.linalg.norm(held, axis=1, keepdims=True)


def finger_normal_series(result, finger: str) -> tuple[np.ndarray | None, str | None]:
    """The direction n (K, 3) that `finger`'s forces are split along and where it comes
    from: ("sensed") result.normals held where the fingertip senses no contact (not
    result.in_contact, when the result has it, or a normal of length < 0.5); ("planned")
    else result.desired's direction, held where there is no plan; (None, None) if the
    finger has neither."""
    row = _row(result, finger)
    normals = getattr(result, "normals", None)
    if normals is not None:
        normals = np.asarray(normals, dtype=float)[:, row]
        sensed = np.linalg.norm(normals, axis=1) > _SENSED
        in_contact = getattr(result, "in_contact", None)
        if in_contact is not None:
            sensed &= np.asarray(in_contact, dtype=bool)[:, row]
        held = held_directions(normals, sensed)
        if held is not None:
            return held, "sensed"
    desired = np.asarray(result.desired, dtype=float)[:, row]
    held = held_directions(desired, np.linalg.norm(desired, axis=1) > _PLANNED)
    return (held, "planned") if held is not None else (None, None)


def normal_tangential(forces, normals) -> tuple[np.ndarray, np.ndarray]:
    """(f . n, |f - (f . n) n|) [N] of (K, 3) forces along (K, 3) unit normals."""
    forces = np.asarray(forces, dtype=float)
    normals = np.asarray(normals, dtype=float)
    normal = np.einsum("ki,ki->k", forces, normals)
    return normal, np.linalg.norm(forces - normal[:, None] * normals, axis=1)


def _row(result, finger: str) -> int:
    """The index of `finger` in the result's per-finger arrays (result.hand_fingers)."""
    return tuple(result.hand_fingers).index(finger)


def _check_result(result, fingers):
    times = np.asarray(result.times, dtype=float)
    if times.ndim != 1 or len(times) < 1:
        raise ValueError(f"result.times must be a (K,) array with K >= 1, got shape "
                         f"{times.shape}")
    hand = result.hand_fingers
    if (isinstance(hand, str) or not isinstance(hand, (tuple, list)) or not hand
            or len(set(hand)) != len(hand)):
        raise ValueError(f"result.hand_fingers must be a tuple of distinct finger names, got "
                         f"{hand!r}")
    shape = (len(times), len(hand), 3)
    for name in (*SIGNALS, "normals"):
        value = getattr(result, name, None)
        if value is None and name == "normals":
            continue
        value = np.asarray(value, dtype=float)
        if value.shape != shape:
            raise ValueError(f"result.{name} must have shape {shape} (time, finger, xyz), "
                             f"got {value.shape}")
    for name in ("in_contact", "lower_bounds"):
        flags = getattr(result, name, None)
        if flags is not None and np.shape(flags) != shape[:2]:
            raise ValueError(f"result.{name} must have shape {shape[:2]} (time, finger), got "
                             f"{np.shape(flags)}")
    if result.feedback not in FEEDBACK:
        raise ValueError(f"result.feedback must be one of {FEEDBACK}, got {result.feedback!r}")
    fingers = (check_fingers(result.fingers, name="result.fingers", known=hand)
               if fingers is None else check_fingers(fingers, known=hand))
    for name in ("object_angle_deg", "object_angle_reference_deg"):
        value = getattr(result, name, None)
        if value is not None and np.shape(value) != times.shape:
            raise ValueError(f"result.{name} must have shape {times.shape}, got "
                             f"{np.shape(value)}")
    phases = list(getattr(result, "phases", None) or [])
    for i, phase in enumerate(phases):
        if not (len(phase) == 3 and isinstance(phase[0], str) and phase[1] <= phase[2]):
            raise ValueError(f"result.phases[{i}] must be (name, start, end) with start <= "
                             f"end [s], got {phase!r}")
    window = getattr(result, "force_error_window", None)
    if window is not None and not (len(window) == 2 and window[0] <= window[1]):
        raise ValueError(f"result.force_error_window must be (start, end) with start <= end "
                         f"[s], got {window!r}")
    return times, fingers, phases, window


def _label(signal, feedback) -> str:
    text = "raw (normal only)" if signal == "raw" else signal
    return f"{text}, fed back" if signal == feedback else text


def _shade_phases(axis, phases):
    for i, (name, start, end) in enumerate(phases):
        span = axis.axvspan(start, end, color="0.5", alpha=_PHASE_SHADES[i % 2], linewidth=0,
                            zorder=0)
        span.set_gid(f"phase:{name}")


def _name_phases(axis, phases):
    """The phases' names above `axis`, centred on each (a tick-less top axis); the names of
    phases shorter than a fifth of the run on one line per word."""
    top = axis.secondary_xaxis("top")
    span = phases[-1][2] - phases[0][1]
    top.set_xticks([(start + end) / 2 for _, start, end in phases],
                   [name.replace(" ", "\n") if end - start < 0.2 * span else name
                    for name, start, end in phases])
    top.tick_params(length=0, labelsize="small", pad=2)
    top.set_gid("phase names")
    return top


def _summary_text(rows, window, width: int = 24) -> str:
    """The metrics box: a heading, then "label  value" per row, a long value wrapped."""
    indent = max(len(label) for label, _ in rows) + 2
    heading = ("metrics" if window is None
               else f"metrics (force errors over {window[0]:g}-{window[1]:g} s)")
    lines = [heading]
    for label, value in rows:
        parts = textwrap.wrap(value, width) or [""]
        lines.append(f"{label.ljust(indent)}{parts[0]}")
        lines += [" " * indent + part for part in parts[1:]]
    return "\n".join(lines)


def force_traces_figure(result, *, fingers=None, dpi: int = 100):
    """The figure of the module docstring, a matplotlib Figure (Agg, no pyplot).

    Args:
        result: an ExperimentResult, or any object with its attributes: scenario (str),
            feedback (FEEDBACK), seed (int), fingers (list of finger names), success
            (bool), times (K,) [s]; desired, estimated, raw, true: (K, 4, 3) forces ON the
            object per finger (thumb, index, middle, ring) in W [N]; optionally normals
            (K, 4, 3), in_contact (K, 4) and lower_bounds (K, 4), phases
            [(name, start, end)] [s],
            force_error_window (start, end) [s], object_angle_deg and
            object_angle_reference_deg (K,) [deg] (a pivot) and metrics (a dict, see
            experiment.grasp_metrics); missing or None ones are left out.
        fingers: the fingers to draw (default: result.fingers), in finger order.

    Raises ValueError naming a field of the wrong shape or value.
    """
    from matplotlib.figure import Figure

    from geodex_drake.experiments.summary import metric_rows

    times, fingers, phases, window = _check_result(result, fingers)
    angle = getattr(result, "object_angle_deg", None)
    metrics = getattr(result, "metrics", None) or {}
    summary = metric_rows(metrics)
    text = _summary_text(summary, window) if summary else ""
    info = 0.25 + 0.16 * max(4, text.count("\n") + 1)  # [in] the legend's and metrics' row
    heights = [_ROW] * len(fingers) + ([1.15 * _ROW] if angle is not None else []) + [info]
    figure = Figure(figsize=(9.0, sum(heights) + 0.5), dpi=dpi, layout="constrained")
    grid = figure.add_gridspec(len(heights), 2, height_ratios=heights)
    rows, sources = [], set()
    for i, finger in enumerate(fingers):
        left = figure.add_subplot(grid[i, 0], sharex=rows[0][0] if rows else None)
        pair = (left, figure.add_subplot(grid[i, 1], sharex=left))
        sources.add(_draw_finger(pair, result, finger, times, phases, window))
        rows.append(pair)
    split = ("n: the sensed contact normal" if sources == {"sensed"}
             else "n: the sensed contact normal, else the plan's direction")
    rows[0][0].set_title(f"normal force f·n ({split})", fontsize="medium")
    rows[0][1].set_title("tangential force |f − (f·n) n|", fontsize="medium")
    if phases:
        for axis in rows[0]:
            _name_phases(axis, phases)
    bottom = list(rows[-1])  # the last finger's row and the angle keep their time axes
    if angle is not None:
        bottom.append(figure.add_subplot(grid[len(fingers), :], sharex=rows[0][0]))
        _draw_angle(bottom[-1], result, times, phases)
    for pair in rows:
        for axis in pair:
            axis.tick_params(labelbottom=axis in bottom)
    for axis in bottom:
        axis.set_xlabel("time [s]")
    rows[0][0].set_xlim(times[0], times[-1])
    _draw_key(figure.add_subplot(grid[-1, 0]), [left for left, _ in rows], phases)
    summary_axis = figure.add_subplot(grid[-1, 1])
    summary_axis.axis("off")
    if text:
        summary_axis.text(0.0, 1.0, text, transform=summary_axis.transAxes, va="top",
                          ha="left", family="monospace", fontsize="small", gid="summary",
                          bbox={"boxstyle": "round,pad=0.4", "facecolor": "0.97",
                                "edgecolor": "0.7"})
    if metrics.get("judged", True) is False:
        outcome = ("not judged (too short)" if window is None
                   else f"not judged (ends before {window[1]:g} s)")
    else:
        outcome = "success" if result.success else "failure"
    figure.suptitle(f"{result.scenario}: feedback {result.feedback}, seed {result.seed}, "
                    f"{outcome}")
    return figure


def _draw_finger(pair, result, finger, times, phases, window) -> str | None:
    """One finger's row: its normal and tangential forces on the axes `pair`; returns where
    its normal came from (finger_normal_series)."""
    row = _row(result, finger)
    normals, source = finger_normal_series(result, finger)
    for signal in SIGNALS:
        forces = np.asarray(getattr(result, signal), dtype=float)[:, row]
        if normals is None:  # no direction to split along: all of it is "tangential"
            parts = (np.zeros(len(times)), np.linalg.norm(forces, axis=1))
        else:
            parts = normal_tangential(forces, normals)
        # The fed-back signal thick; the plan dashed on top of it (they overlap where the
        # loop tracks the plan).
        style = ({"linewidth": 2.4, "zorder": 3} if signal == result.feedback
                 else {"linewidth": 1.3, "linestyle": "--", "zorder": 4}
                 if signal == "desired" else {"linewidth": 0.9, "zorder": 2})
        for axis, values in zip(pair, parts):
            axis.plot(times, values, color=COLORS[signal],
                      label=_label(signal, result.feedback), **style)
    bounds = getattr(result, "lower_bounds", None)
    if bounds is not None and np.any(bounds[:, row]):
        band = pair[0].fill_between(times, 0, 1, where=np.asarray(bounds)[:, row],
                                    transform=pair[0].get_xaxis_transform(), step="post",
                                    color=_BOUND_COLOR, alpha=0.25, linewidth=0, zorder=1,
                                    label="reading taken as a lower bound")
        band.set_gid("lower bound")
    along = {"sensed": "", "planned": " (n: plan)", None: " (no normal)"}[source]
    pair[0].set_ylabel(f"{finger}{along}\nnormal force [N]")
    pair[1].set_ylabel("tangential force [N]")
    pair[1].yaxis.tick_right()  # the columns' scales on the outer sides
    pair[1].yaxis.set_label_position("right")
    for axis in pair:
        _shade_phases(axis, phases)
        if window is not None and window[0] < times[-1]:
            box = axis.axvspan(*window, fill=False, edgecolor="0.25", linestyle=":",
                               linewidth=1.2, zorder=1, label="force error window")
            box.set_gid("force error window")
        axis.grid(True, alpha=0.3)
        axis.set_ylim(bottom=min(0.0, axis.get_ylim()[0]))
    return source


def _draw_angle(axis, result, times, phases):
    """A pivot's object angle and its reference [deg]."""
    _shade_phases(axis, phases)
    axis.plot(times, result.object_angle_deg, color=_ANGLE_COLOR, linewidth=1.6,
              label="object angle")
    reference = getattr(result, "object_angle_reference_deg", None)
    if reference is not None:
        axis.plot(times, reference, color="0.3", linestyle="--", linewidth=1.2,
                  label="reference")
    axis.set_ylabel("object angle [deg]")
    axis.grid(True, alpha=0.3)
    axis.legend(loc="best", fontsize="small")


def _draw_key(axis, traced, phases):
    """The traces' legend (those of the axes in `traced`, each label once) on the empty
    axes `axis`."""
    from matplotlib.patches import Patch

    axis.axis("off")
    handles, labels = [], []
    for traced_axis in traced:
        for handle, label in zip(*traced_axis.get_legend_handles_labels()):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    if phases:
        handles.append(Patch(color="0.5", alpha=_PHASE_SHADES[1], linewidth=0))
        labels.append("phases")
    axis.legend(handles, labels, loc="upper left", ncols=2, fontsize="small", frameon=False,
                borderaxespad=0.0)


def plot_force_traces(result, filename, *, fingers=None, dpi: int = 100) -> Path:
    """Writes force_traces_figure(result, fingers=fingers) as a PNG at `dpi` (in 128 colours:
    about 60 KB for wrench_grasp); returns the path written. Raises FileNotFoundError if the
    file's folder does not exist, and ValueError naming a bad field of `result`."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image  # matplotlib's own dependency

    path = Path(filename)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"plot: folder {path.parent} does not exist")
    canvas = FigureCanvasAgg(force_traces_figure(result, fingers=fingers, dpi=dpi))
    canvas.draw()
    image = Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba())
    # A palette of 128 colours draws these lines alike at a third of the file size.
    image.convert("RGB").quantize(colors=128, dither=Image.Dither.NONE).save(
        path, format="png", optimize=True)
    return path
