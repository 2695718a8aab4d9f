"""The force-trace figure on hand-built experiment results (a 3-finger grasp, a 2-finger
pivot): its artists, checked without pixels, and the normal/tangential split it draws."""

import dataclasses as dc

import numpy as np
import pytest

pytest.importorskip("matplotlib", reason="plotting needs matplotlib")

from geodex_drake.experiments.result import ExperimentResult, Phase  # noqa: E402
from geodex_drake.experiments.plotting import (COLORS, finger_normal_series, force_traces_figure,  # noqa: E402
                                   held_directions, normal_tangential, plot_force_traces)

# Every finger of the grasp is asked for 2 N into the object along its normal plus 0.5 N
# along z; the truth is 1.5 N along the normal and 0.3 N along z; the estimate is the plan;
# the raw force is 1.8 N along the sensed normal. Normals into the object, in W.
NORMALS = {"thumb": [0, 1.0, 0], "index": [0, -1.0, 0], "middle": [0, -0.6, -0.8],
           "ring": [1.0, 0, 0]}
HAND = tuple(NORMALS)  # the hand's fingers: the per-finger arrays' rows
PHASES = [Phase("grasp", 0.0, 1.0), Phase("lift", 1.0, 1.5), Phase("hold lifted", 1.5, 2.5),
          Phase("put down", 2.5, 3.0)]
METRICS = {"force_error_N": 0.0312, "force_error_true_N": None, "object_rotation_deg": 0.4,
           "object_displacement_m": 0.0003, "lift_m": 0.05, "success": True, "judged": True}


def synthetic_result(*, fingers=("thumb", "index", "middle"), feedback="estimated",
                     pivot=False, normals=True, metrics=METRICS, seed=3, hand=HAND):
    """hand: the hand's fingers (hand_fingers), each with a normal of NORMALS (by name, or
    in its order for other names)."""
    times = np.round(np.arange(0.0, 3.0, 0.01), 10)
    k = len(times)
    rows = [hand.index(f) for f in fingers]
    n = np.zeros((k, len(hand), 3))
    desired, true, raw = (np.zeros((k, len(hand), 3)) for _ in range(3))
    up = np.array([0, 0, 1.0])
    for row in rows:
        n[:, row] = NORMALS.get(hand[row], list(NORMALS.values())[row % len(NORMALS)])
        desired[:, row] = 2.0 * n[:, row] + 0.5 * up
        true[:, row] = 1.5 * n[:, row] + 0.3 * up
        raw[:, row] = 1.8 * n[:, row]
    in_contact = np.zeros((k, len(hand)), dtype=bool)
    in_contact[:, rows] = True
    angle = reference = None
    if pivot:
        reference = 58.0 - 28.0 * np.clip(times / 2.0, 0, 1)
        angle = reference + 2.0 * np.exp(-times) * np.sin(5 * times)
    return ExperimentResult(
        scenario="cube_pivot" if pivot else "wrench_grasp", feedback=feedback, seed=seed,
        fingers=list(fingers), hand_fingers=tuple(hand), times=times, desired=desired,
        estimated=desired.copy(),
        raw=raw, true=true, object_position=np.zeros((k, 3)),
        object_rotation=np.tile(np.eye(3), (k, 1, 1)), hand_position=np.zeros((k, 3)),
        hand_rotation=np.tile(np.eye(3), (k, 1, 1)), planner_status=np.zeros(k),
        estimator_status=np.zeros(k), in_contact=in_contact,
        non_fingertip_contact=np.zeros(k), object_angle_deg=angle,
        object_angle_reference_deg=reference, normals=n if normals else None,
        phases=list(PHASES), force_error_window=(1.5, 3.0), metrics=dict(metrics))


# The forces of synthetic_result as (along the normal, along z) [N], by their traces' labels
# with raw feedback.
SPLIT = {"desired": (2.0, 0.5), "estimated": (2.0, 0.5), "raw (normal only), fed back": (1.8, 0),
         "true": (1.5, 0.3)}


def force_axes(figure):
    """{(finger, "normal" | "tangential"): axes} of a force_traces_figure."""
    axes, finger = {}, None
    for axis in figure.axes:
        label = axis.get_ylabel()
        if label.endswith("normal force [N]"):
            finger = label.split()[0]
            axes[finger, "normal"] = axis
        elif label == "tangential force [N]":
            axes[finger, "tangential"] = axis
    return axes


def traces(axis):
    """{label: Line2D} of the axes' force traces."""
    return {line.get_label(): line for line in axis.get_lines()}


def test_held_directions_carry_the_last_valid_direction():
    vectors = np.array([[0, 0, 0], [0, 0, 2.0], [0, 5.0, 0], [3.0, 0, 0], [0, 0, 0]])
    valid = np.array([True, True, False, True, True])   # the first and last are zero
    np.testing.assert_allclose(held_directions(vectors, valid),
                               [[0, 0, 1], [0, 0, 1], [0, 0, 1], [1, 0, 0], [1, 0, 0]])
    assert held_directions(vectors, np.zeros(5, dtype=bool)) is None
    assert held_directions(np.zeros((3, 3)), np.ones(3, dtype=bool)) is None


def test_normal_tangential_splits_each_force_along_its_normal():
    forces = np.array([[3.0, 4.0, 0.0], [1.0, 1.0, 1.0], [0.0, 0.0, -2.0]])
    normals = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 0.6, 0.8]])
    normal, tangential = normal_tangential(forces, normals)
    np.testing.assert_allclose(normal, [3.0, 1.0, -1.6], atol=1e-12)
    np.testing.assert_allclose(tangential, [4.0, np.sqrt(2.0), 1.2], atol=1e-12)


def test_finger_normals_prefer_the_sensed_normal_then_the_plan():
    result = synthetic_result()
    thumb = HAND.index("thumb")
    result.normals[:50, thumb] = [1.0, 0, 0]     # a pad normal while the thumb reads nothing
    result.in_contact[:50, thumb] = False
    normals, source = finger_normal_series(result, "thumb")
    assert source == "sensed"
    np.testing.assert_allclose(normals, np.tile([0, 1.0, 0], (len(result.times), 1)))
    # Without sensed normals: the plan's direction, 2 n + 0.5 z normalised.
    planned, source = finger_normal_series(dc.replace(result, normals=None), "middle")
    assert source == "planned"
    np.testing.assert_allclose(planned[0], np.array([0, -1.2, -1.1]) / np.hypot(1.2, 1.1))
    assert finger_normal_series(result, "ring") == (None, None)   # not in the grasp


def test_the_figure_draws_four_traces_per_finger_with_the_fed_back_one_thick():
    figure = force_traces_figure(synthetic_result(feedback="raw"))
    axes = force_axes(figure)
    assert sorted(axes) == sorted((f, c) for f in ("thumb", "index", "middle")
                                  for c in ("normal", "tangential"))
    for (finger, column), axis in axes.items():
        lines = traces(axis)
        assert list(lines) == ["desired", "estimated", "raw (normal only), fed back", "true"]
        widths = {label: line.get_linewidth() for label, line in lines.items()}
        assert widths["raw (normal only), fed back"] > max(
            w for label, w in widths.items() if "fed back" not in label)
        assert lines["true"].get_color() == COLORS["true"]
        for label, (along, up) in SPLIT.items():  # the force along * n + up * z
            c = NORMALS[finger][2]                     # n . z
            expected = along + up * c if column == "normal" else up * np.sqrt(1 - c * c)
            np.testing.assert_allclose(lines[label].get_ydata(), expected, atol=1e-9,
                                       err_msg=f"{finger} {column} {label}")
        assert axis.get_xlim() == (0.0, pytest.approx(2.99))
    assert axes["thumb", "normal"].get_title().startswith("normal force f·n (n: the sensed")
    assert axes["thumb", "tangential"].get_title().startswith("tangential force")
    assert figure.get_suptitle() == "wrench_grasp: feedback raw, seed 3, success"
    (key,) = [a.get_legend() for a in figure.axes if a.get_legend() and not a.has_data()]
    assert [t.get_text() for t in key.get_texts()] == [
        "desired", "estimated", "raw (normal only), fed back", "true", "force error window",
        "phases"]
    # With the estimate fed back, the estimate is the thick one.
    lines = traces(force_axes(force_traces_figure(synthetic_result()))["index", "tangential"])
    assert list(lines) == ["desired", "estimated, fed back", "raw (normal only)", "true"]
    assert lines["estimated, fed back"].get_linewidth() > lines["raw (normal only)"].get_linewidth()


def test_the_rows_are_the_hand_fingers_of_the_result_not_the_allegros():
    # A three-finger hand: its arrays have three rows, its names are its own.
    hand = ("f0", "f1", "f2")
    result = synthetic_result(fingers=("f0", "f2"), hand=hand)
    assert result.true.shape[1] == 3
    axes = force_axes(force_traces_figure(result))
    assert sorted({finger for finger, _ in axes}) == ["f0", "f2"]
    # f2's row carries NORMALS' third direction (middle's, z component -0.8): its true
    # normal force is 1.5 + 0.3 * (-0.8).
    np.testing.assert_allclose(traces(axes["f2", "normal"])["true"].get_ydata(), 1.26)
    with pytest.raises(ValueError, match="result.fingers must be distinct names from"):
        force_traces_figure(dc.replace(result, fingers=["thumb"]))
    with pytest.raises(ValueError, match=r"result.desired must have shape \(300, 4, 3\)"):
        force_traces_figure(dc.replace(result, hand_fingers=(*hand, "f3")))


def test_the_figure_shades_the_phases_and_names_them_once_at_the_top():
    figure = force_traces_figure(synthetic_result())
    axes = force_axes(figure)
    for axis in axes.values():
        spans = [p for p in axis.patches if (p.get_gid() or "").startswith("phase:")]
        assert [p.get_gid() for p in spans] == [f"phase:{p.name}" for p in PHASES]
        assert [(p.get_x(), p.get_x() + p.get_width()) for p in spans] == [
            (0.0, 1.0), (1.0, 1.5), (1.5, 2.5), (2.5, 3.0)]
        (window,) = [p for p in axis.patches if p.get_gid() == "force error window"]
        assert (window.get_x(), window.get_x() + window.get_width()) == (1.5, 3.0)
        assert not window.get_fill()
    names = [child for axis in figure.axes for child in axis.get_children()
             if child.get_gid() == "phase names"]
    assert len(names) == 2  # above the top row's two axes only
    for top in names:
        # A phase shorter than a fifth of the run has a word per line.
        assert [t.get_text() for t in top.get_xticklabels()] == ["grasp", "lift",
                                                                 "hold lifted", "put\ndown"]
        np.testing.assert_allclose(top.get_xticks(), [0.5, 1.25, 2.0, 2.75])


def test_the_summary_box_reads_like_the_run_summary():
    figure = force_traces_figure(synthetic_result())
    (box,) = [t for axis in figure.axes for t in axis.texts if t.get_gid() == "summary"]
    lines = box.get_text().splitlines()
    assert lines[0] == "metrics (force errors over 1.5-3 s)"
    rows = {line[:27].strip(): line[27:] for line in lines[1:]}  # label, 2 spaces, value
    assert rows == {"success": "yes", "force error, fed back [N]": "0.031",
                    "force error, true [N]": "n/a", "object rotation [deg]": "0.40",
                    "object displacement [mm]": "0.3", "lift [cm]": "5.0"}
    # A run too short to be judged: its success is n/a, wrapped, and the title says so.
    short = force_traces_figure(synthetic_result(metrics={**METRICS, "success": False,
                                                        "judged": False}))
    (box,) = [t for axis in short.axes for t in axis.texts if t.get_gid() == "summary"]
    assert box.get_text().splitlines()[1:3] == [
        "success".ljust(27) + "n/a (run ends before the", " " * 27 + "judged window)"]
    assert short.get_suptitle().endswith("not judged (ends before 3 s)")


def test_without_feedback_no_trace_is_emphasised_and_without_normals_the_plan_splits():
    figure = force_traces_figure(synthetic_result(feedback="none", normals=False))
    axes = force_axes(figure)
    assert set(axes) >= {("thumb", "normal"), ("thumb", "tangential")}
    lines = traces(axes["index", "normal"])
    assert list(lines) == ["desired", "estimated", "raw (normal only)", "true"]
    assert max(line.get_linewidth() for line in lines.values()) < 2
    assert axes["index", "normal"].get_ylabel() == "index (n: plan)\nnormal force [N]"
    assert "else the plan's direction" in axes["thumb", "normal"].get_title()
    # Along its own direction the plan has no tangential part.
    np.testing.assert_allclose(traces(axes["index", "tangential"])["desired"].get_ydata(), 0,
                               atol=1e-12)


def test_a_pivot_adds_its_angle_across_both_columns():
    figure = force_traces_figure(synthetic_result(fingers=("thumb", "index"), pivot=True))
    (angle,) = [a for a in figure.axes if a.get_ylabel() == "object angle [deg]"]
    spec = angle.get_subplotspec()
    assert (spec.colspan.start, spec.colspan.stop) == (0, 2)
    assert [line.get_label() for line in angle.get_lines()] == ["object angle", "reference"]
    assert [p.get_gid() for p in angle.patches] == [f"phase:{p.name}" for p in PHASES]
    axes = force_axes(figure)
    assert len(axes) == 4 and angle.get_xlabel() == "time [s]"
    assert [axes["thumb", c].get_xlabel() for c in ("normal", "tangential")] == ["", ""]
    assert [axes["index", c].get_xlabel() for c in ("normal", "tangential")] == ["time [s]"] * 2


def test_a_reading_taken_as_a_lower_bound_is_banded_on_its_finger_only():
    result = synthetic_result()
    bounds = np.zeros(result.in_contact.shape, dtype=bool)
    bounds[100:200, HAND.index("index")] = True
    axes = force_axes(force_traces_figure(dc.replace(result, lower_bounds=bounds)))
    (band,) = [c for c in axes["index", "normal"].collections if c.get_gid() == "lower bound"]
    x = band.get_paths()[0].vertices[:, 0]
    assert x.min() == pytest.approx(1.0) and x.max() == pytest.approx(1.99)  # the samples
    for finger in ("thumb", "middle"):
        assert not [c for c in axes[finger, "normal"].collections
                    if c.get_gid() == "lower bound"]
    figure = force_traces_figure(dc.replace(result, lower_bounds=bounds))
    (key,) = [axis.get_legend() for axis in figure.axes if axis.get_legend() is not None]
    assert "reading taken as a lower bound" in [t.get_text() for t in key.get_texts()]
    unbanded = force_traces_figure(result)  # no flags: no band, no legend entry
    assert not [c for axis in unbanded.axes for c in axis.collections
                if c.get_gid() == "lower bound"]


def test_plot_force_traces_writes_a_small_png(tmp_path):
    path = plot_force_traces(synthetic_result(), tmp_path / "grasp.png")
    assert path == tmp_path / "grasp.png"
    import matplotlib.image
    image = matplotlib.image.imread(path)
    assert image.shape[1] == 900 and image.shape[0] > 600   # 9 in at 100 dpi; 3 rows
    assert image[..., :3].std() > 0.05                         # not blank
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size < 200_000


def test_plot_force_traces_checks_its_input(tmp_path):
    result = synthetic_result()
    for changed, message in [({"true": result.true[:, :3]}, "result.true must have shape"),
                             ({"normals": result.normals[:10]}, "result.normals must have"),
                             ({"in_contact": result.in_contact[:, :2]}, "result.in_contact"),
                             ({"lower_bounds": result.in_contact[:5]}, "result.lower_bounds"),
                             ({"feedback": "ideal"}, "result.feedback"),
                             ({"phases": [("grasp", 2.0, 1.0)]}, r"result.phases\[0\]"),
                             ({"force_error_window": (3.0, 1.0)}, "force_error_window")]:
        with pytest.raises(ValueError, match=message):
            plot_force_traces(dc.replace(result, **changed), tmp_path / "x.png")
    with pytest.raises(ValueError, match="fingers"):
        plot_force_traces(result, tmp_path / "x.png", fingers=["pinky"])
    with pytest.raises(FileNotFoundError, match="folder"):
        plot_force_traces(result, tmp_path / "missing" / "x.png")
    assert not (tmp_path / "x.png").exists()
