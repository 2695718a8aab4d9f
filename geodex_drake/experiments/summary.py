"""The summary text of runs: each metric with its unit, "n/a" where it is not judged."""


METRIC_ROWS = [("success", "success", lambda v: "yes" if v else "no"),
               ("force error, fed back [N]", "force_error_N", lambda v: f"{v:.3f}"),
               ("force error, true [N]", "force_error_true_N", lambda v: f"{v:.3f}"),
               ("object rotation [deg]", "object_rotation_deg", lambda v: f"{v:.2f}"),
               ("object displacement [mm]", "object_displacement_m",
                lambda v: f"{1000 * v:.1f}"),
               ("lift [cm]", "lift_m", lambda v: f"{100 * v:.1f}"),
               ("non-fingertip contact [N]", "non_fingertip_contact_N", lambda v: f"{v:.3f}"),
               ("angle RMS error [deg]", "angle_rms_deg", lambda v: f"{v:.2f}"),
               ("final angle error [deg]", "final_angle_error_deg", lambda v: f"{v:.2f}"),
               ("pivot slip [mm]", "pivot_slip_m", lambda v: f"{1000 * v:.1f}")]
_FORMATS = {key: fmt for _, key, fmt in METRIC_ROWS}
NOT_JUDGED = "n/a (run ends before the judged window)"


def metric_text(metrics: dict, key: str) -> str:
    """How the summaries show metrics[key] (METRIC_ROWS): "n/a" where it was not judged
    (None, e.g. the force error without contact), and the success of a run that is not
    judged (metrics["judged"] False: too short) as NOT_JUDGED rather than "no"."""
    value = metrics[key]
    if key == "success" and metrics.get("judged", True) is False:
        return NOT_JUDGED
    if value is None:
        return "n/a"
    return _FORMATS[key](value)


def metric_rows(metrics: dict) -> list[tuple[str, str]]:
    """(label, metric_text) of each metric in `metrics` that METRIC_ROWS shows, in its order."""
    return [(label, metric_text(metrics, key)) for label, key, _ in METRIC_ROWS if key in metrics]


def format_summary(results) -> str:
    """A table with one column per run (e.g. estimated and raw feedback side by side), the
    metrics as metric_text shows them (n/a where not judged)."""
    header = ["", *[f"{r.feedback} (seed {r.seed})" for r in results]]
    rows = [[label, *[metric_text(r.metrics, key) for r in results]]
            for label, key, _ in METRIC_ROWS if all(key in r.metrics for r in results)]
    rows.append(["real time factor", *[f"{r.record()['real_time_factor']:.2f}" for r in results]])
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    lines = [f"{results[0].scenario}:"]
    for row in [header, *rows]:
        lines.append("  ".join(cell.ljust(width) for cell, width in zip(row, widths)))
    return "\n".join(lines)
