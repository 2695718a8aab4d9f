"""The paper's tables and figures from trial runs: `geodex-drake trials ... --report DIR`.

    paths = write_report(document, "report/")   # document: a trials.run_trials result

keeps a copy of the document as trials_LABEL.json (`_label`) and writes, for the trials given:
- table_iii.md / .csv: success rate with its 95% Wilson interval and the force error
  (mean +- std over the successful and the failed trials) per scenario, sensor preset
  (`--sensor`; the file names carry it when it is not hardware), other settings (the
  run's other overrides, e.g. `--set estimator.method=...`; the file names carry their
  hash) and feedback, next
  to the paper's hardware success rates (Table III), for every trials_*.json in the folder
  (so reports of the wrench and the cylinder into one folder make one table);
- traces_SCENARIO_FEEDBACK.png: the force traces of one representative trial per cell
  (the one whose force error is the median of its cell), simulated again from its seed,
  and traces_SCENARIO_FEEDBACK_failure.png, the median failure's;
- angles_SCENARIO.png for the pivots: the object's angle, mean +- std over the trials per
  feedback signal, with the reference (Fig. 16, 17);
and, with `planning` and `estimators`, two figures that need no trials:
- table_ii.md / .csv: the planning benchmark (SOCP vs geometric) next to Table II;
- estimators.png / .md / .csv: eq. 5 projection against the normal-consistent estimate,
  the error against the true force on random grasps, by sensor noise;
and last index.html, the folder in one page that opens offline (write_index): the
commands that ran the trials (their documents' "command"), Table III, Table II and the
estimator comparison when the folder has them, and every PNG of the folder inline.
"""

import base64
import csv
import hashlib
import html
import json
from pathlib import Path

import numpy as np

from geodex_drake.systems.common import FEEDBACK

# Table III (hardware): success rates. Table II is geodex_drake.experiments.bench.PAPER_TABLE2.
PAPER_SUCCESS = {("wrench_grasp", "estimated"): "80%", ("wrench_grasp", "raw"): "20%",
                 ("cylinder_grasp", "estimated"): "60%", ("cylinder_grasp", "raw"): "0%"}
NOISE_LEVELS = (0.0, 0.1, 0.25, 0.5)  # [N] the sensor's standard deviation, estimators


def _mean_std_text(stats) -> str:
    """mean +- std (count) of the trials that have a value; n/a if none has (a force error
    is None without contact: missing, not 0 N)."""
    if not stats or stats.get("mean") is None:
        return "n/a"
    std = stats.get("std")
    text = f"{stats['mean']:.3f} +- {std:.3f}" if std is not None else f"{stats['mean']:.3f}"
    return f"{text} ({stats['n']})"


def _median_text(values) -> str:
    values = [float(v) for v in values if v is not None]
    return f"{np.median(values):.2f}" if values else "n/a"


def sensor_of(document) -> str:
    """The sensor preset a trials document ran with (its overrides' `sensor`, else the
    scenarios' hardware)."""
    return (document.get("overrides") or {}).get("sensor", "hardware")


def settings_of(document) -> str:
    """The run's scenario file, if it has one ("scenario_file=PATH"), then its overrides
    other than the sensor preset, as "key=value, ..." with dotted keys in sorted order (""
    for none): what else tells two trial runs apart."""
    overrides = {k: v for k, v in (document.get("overrides") or {}).items() if k != "sensor"}
    settings = [f"{key}={json.dumps(value)}" for key, value in sorted(_flattened(overrides))]
    if document.get("scenario_file"):
        settings.insert(0, f"scenario_file={document['scenario_file']}")
    return ", ".join(settings)


def _flattened(tree, prefix=""):
    for key, value in tree.items():
        if isinstance(value, dict) and value:
            yield from _flattened(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def _label(document) -> str:
    """The file names' label: SCENARIO, then _SENSOR for a sensor preset other than
    hardware, then _ and 8 hex digits of the other settings' hash when there are any (so
    that runs of one scenario with different settings keep their own files)."""
    sensor, settings = sensor_of(document), settings_of(document)
    label = document["scenario"] + ("" if sensor == "hardware" else f"_{sensor}")
    if settings:
        label += "_" + hashlib.sha1(settings.encode()).hexdigest()[:8]
    return label


def table_iii_rows(documents) -> list[dict]:
    """One row per scenario, sensor preset and feedback signal of the trial documents."""
    rows = []
    for document in documents:
        for feedback, stats in document["feedback"].items():
            errors = stats["force_error_N"]
            judged = stats["n"] > 0
            rows.append({
                "scenario": document["scenario"], "sensor": sensor_of(document),
                "settings": settings_of(document) or "-",
                "feedback": feedback, "n": stats["n"],
                "not run": stats.get("not_run", 0), "successes": stats["successes"],
                "success rate": f"{100 * stats['success_rate']:.0f}%" if judged else "-",
                "95% CI": (f"{100 * stats['ci_low']:.0f}-{100 * stats['ci_high']:.0f}%"
                           if judged else "-"),
                "force error, successes [N]": _mean_std_text(errors["success"]),
                "force error, failures [N]": _mean_std_text(errors["failure"]),
                "rotation in the hand, median [deg]": _median_text(
                    r.get("object_rotation_deg") for r in stats["records"]),
                "paper (hardware)": PAPER_SUCCESS.get((document["scenario"], feedback), "-")})
    return rows


def write_table(rows, out_dir, name) -> list[Path]:
    """rows (a list of dicts with the same keys) as name.md (a Markdown table) and name.csv."""
    out_dir = Path(out_dir)
    columns = list(rows[0]) if rows else []
    md = out_dir / f"{name}.md"
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(str(row[c]) for c in columns) + " |" for row in rows]
    md.write_text("\n".join(lines) + "\n")
    path = out_dir / f"{name}.csv"
    with path.open("w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    return [md, path]


def representative_record(records) -> dict | None:
    """The record whose force_error_N is the median of `records` (the lower middle one)."""
    scored = sorted((r for r in records if r.get("force_error_N") is not None),
                    key=lambda r: r["force_error_N"])
    return scored[(len(scored) - 1) // 2] if scored else None


def rerun_trial(document, record):
    """Simulates a recorded trial again (it is a function of its seed): an ExperimentResult.
    A document of a scenario file's trials loads the scenario from that file again; it must
    be unchanged (its SHA-256 is the recorded one), else ValueError."""
    from geodex_drake.experiments.run import RunExperiment
    from geodex_drake.station.scenario import LoadScenario
    from geodex_drake.experiments.trials import file_sha256, make_specs

    scenario_file = document.get("scenario_file")
    if scenario_file is not None and Path(scenario_file).is_file() and (
            file_sha256(scenario_file) != document.get("scenario_file_sha256")):
        raise ValueError(f"scenario file {scenario_file} changed since its trials ran (its "
                         f"SHA-256 is not the recorded {document.get('scenario_file_sha256')})")
    specs = make_specs(document["scenario"], n=int(record["trial"]) + 1,
                       feedbacks=[record["feedback"]], seed=int(document["seed"]),
                       overrides=document.get("overrides") or {}, scenario_file=scenario_file)
    spec = specs[int(record["trial"])]
    scenario = LoadScenario(scenario_name=spec.scenario, filename=spec.scenario_file,
                            overrides=spec.overrides)
    return RunExperiment(scenario, progress=False)


def plot_angles(document, filename) -> Path | None:
    """The pivot's angle, mean +- std over the trials per feedback signal, with the
    reference; None when the records carry no angles (not a pivot)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"estimated": "tab:blue", "raw": "tab:red"}
    figure, axes = plt.subplots(figsize=(7, 4))
    drawn = False
    for feedback, stats in document["feedback"].items():
        traces = [r for r in stats["records"] if r.get("angle_deg")]
        if not traces:
            continue
        times = np.asarray(traces[0]["angle_times_s"])
        length = min(len(r["angle_deg"]) for r in traces)
        angles = np.array([r["angle_deg"][:length] for r in traces])
        mean, std = angles.mean(axis=0), angles.std(axis=0)
        colour = colours.get(feedback, None)
        axes.plot(times[:length], mean, color=colour, label=f"{feedback} (n = {len(traces)})")
        axes.fill_between(times[:length], mean - std, mean + std, color=colour, alpha=0.25)
        if not drawn:
            axes.plot(times[:length], traces[0]["angle_reference_deg"][:length], "k--",
                      label="reference")
        drawn = True
    if not drawn:
        plt.close(figure)
        return None
    axes.set(xlabel="time [s]", ylabel="object angle [deg]",
             title=f"{document['scenario']}: mean +- std over the trials")
    axes.grid(alpha=0.3)
    axes.legend()
    figure.tight_layout()
    figure.savefig(filename, dpi=110)
    plt.close(figure)
    return Path(filename)


def table_ii_rows(steps=(100, 300), repeats: int = 3) -> list[dict]:
    """The planning benchmark's medians for each trajectory length, next to Table II."""
    from geodex_drake.experiments import bench
    from geodex_drake.geometry.examples import moving_grasp_arrays
    from geodex_drake.socp import SocpPlanner

    planner = SocpPlanner("clarabel")
    rows = []
    for count in steps:
        positions, normals = moving_grasp_arrays(count)
        medians, _ = bench.interleaved(
            {"socp": lambda: bench.time_socp(positions, normals, planner),
             "geometric": lambda: bench.time_geometric(positions, normals)}, repeats)
        socp, geometric = medians["socp"], medians["geometric"]
        paper = bench.PAPER_TABLE2.get(count, (None, None))
        rows.append({"steps": count, "SOCP [s]": f"{socp:.4f}",
                     "geometric [s]": f"{geometric:.5f}", "speed-up": f"{socp / geometric:.0f}x",
                     "paper SOCP [s]": paper[0] if paper[0] is not None else "-",
                     "paper geometric [s]": paper[1] if paper[1] is not None else "-",
                     "paper speed-up": (f"{paper[0] / paper[1]:.0f}x" if paper[0] else "-")})
    return rows


def estimator_errors(*, grasps: int = 200, fingers=(3, 4), noise_levels=NOISE_LEVELS,
                     seed: int = 0) -> list[dict]:
    """Mean per-finger |f_est - f_true| [N] of eq. 5 projection and the normal-consistent
    estimate on random grasps whose true force is their robust plan, read by a sensor
    with gaussian error of each standard deviation."""
    from geodex_drake.geometry import PlanningError, estimate_forces, plan_forces
    from geodex_drake.geometry.examples import random_grasp

    rng = np.random.default_rng(seed)
    rows = []
    for count in fingers:
        cases = []
        while len(cases) < grasps:
            contacts = random_grasp(rng, num_fingers=count)
            try:
                cases.append((contacts, plan_forces(contacts, min_force=0.5).forces))
            except PlanningError:
                continue
        for sigma in noise_levels:
            errors = {"projection": [], "normal_consistent": []}
            for contacts, truth in cases:
                normals = np.asarray(contacts.normals)[:count]
                readings = np.maximum(0.0, np.sum(truth[:count] * normals, axis=1)
                                      + rng.normal(0, sigma, count))  # a sensor reads >= 0
                for method in errors:
                    estimate = estimate_forces(contacts, readings, method=method)
                    errors[method].append(np.mean(np.linalg.norm(estimate - truth, axis=1)))
            rows.append({"fingers": count, "sensor sigma [N]": sigma,
                         **{f"{method} error [N]": f"{np.median(values):.3f}"
                            for method, values in errors.items()}})
    return rows


def plot_estimators(rows, filename) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(7, 4))
    for count, style in zip(sorted({r["fingers"] for r in rows}), ("-", "--", ":")):
        mine = [r for r in rows if r["fingers"] == count]
        sigma = [r["sensor sigma [N]"] for r in mine]
        for method, colour in (("projection", "tab:orange"), ("normal_consistent", "tab:green")):
            axes.plot(sigma, [float(r[f"{method} error [N]"]) for r in mine], style,
                      color=colour, marker="o", label=f"{method}, {count} fingers")
    axes.set(xlabel="sensor error, standard deviation [N]",
             ylabel="median per-finger |f_est - f_true| [N]",
             title="estimators against the true force (random grasps)")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(filename, dpi=110)
    plt.close(figure)
    return Path(filename)


def write_report(document, out_dir, *, traces: bool = True, planning: bool = True,
                estimators: bool = True, progress: bool = True) -> list[Path]:
    """Writes the report of `document` (a trials.run_trials result, or None for the
    figures that need no trials) into out_dir (made if needed); returns the paths written."""
    from geodex_drake.experiments.plotting import plot_force_traces

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []

    def say(text):
        if progress:
            print(f"report: {text}", flush=True)

    documents = [] if document is None else [document]
    if document is not None:
        copy = out_dir / f"trials_{_label(document)}.json"
        copy.write_text(json.dumps(document, indent=2))
        written.append(copy)
        everything = [json.loads(path.read_text())
                      for path in sorted(out_dir.glob("trials_*.json"))]
        order = {"wrench_grasp": 0, "cylinder_grasp": 1}
        sensors = {"ideal": 0, "hardware": 1, "paper": 2}
        everything.sort(key=lambda d: (order.get(d["scenario"], 2), d["scenario"],
                                       sensors.get(sensor_of(d), 3)))
        written += write_table(table_iii_rows(everything), out_dir, "table_iii")
    for document in documents:
        if traces:
            for feedback in FEEDBACK:
                stats = document["feedback"].get(feedback)
                records = stats["records"] if stats else []
                failures = [r for r in records if not r.get("success")]
                # The median trial, and the median failure (which mechanism failed it).
                results = {}
                for suffix, record in (("", representative_record(records)),
                                       ("_failure", representative_record(failures))):
                    if record is None:
                        continue
                    if record["trial"] not in results:
                        say(f"{document['scenario']} {feedback}: simulating trial "
                            f"{record['trial']} (seed {record['seed']}) again for its force "
                            f"traces")
                        results[record["trial"]] = rerun_trial(document, record)
                    written.append(plot_force_traces(results[record["trial"]], out_dir / (
                        f"traces_{_label(document)}_{feedback}{suffix}.png")))
        angles = plot_angles(document, out_dir / f"angles_{_label(document)}.png")
        if angles is not None:
            written.append(angles)
    if planning:
        say("timing the planners (Table II)")
        written += write_table(table_ii_rows(), out_dir, "table_ii")
    if estimators:
        say("comparing the estimators on random grasps")
        rows = estimator_errors()
        written += write_table(rows, out_dir, "estimators")
        written.append(plot_estimators(rows, out_dir / "estimators.png"))
    if written:
        written.append(write_index(out_dir))
    return written


NOT_RECORDED = "command not recorded"
_STYLE = """
body { font-family: sans-serif; color: #222; max-width: 72em; margin: 2em auto; padding: 0 1em; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; }
th { background: #eee; }
td { font-variant-numeric: tabular-nums; }
code { background: #f3f3f3; padding: 0.1em 0.3em; word-break: break-all; }
figure { margin: 1em 0 2em; }
img { max-width: 100%; border: 1px solid #ddd; }
figcaption { color: #555; font-size: 0.9em; }
"""


def _caption(name: str, labels) -> str:
    """What a report PNG shows, from its file name (see the module docstring)."""
    stem = Path(name).stem
    if stem == "estimators":
        return "the estimators against the true force on random grasps, by sensor noise"
    if stem.startswith("angles_"):
        return f"{stem[len('angles_'):]}: the object's angle, mean +- std over the trials"
    if stem.startswith("traces_"):
        rest = stem[len("traces_"):]
        failure = rest.endswith("_failure")
        rest = rest.removesuffix("_failure")
        label = max((label for label in labels if rest.startswith(label + "_")),
                    key=len, default=None)
        if label is not None:
            which = "the median failure" if failure else "the median trial"
            return f"{label}, {rest[len(label) + 1:]} feedback: force traces of {which}"
    return stem


def _html_table(path) -> str:
    with Path(path).open(newline="") as stream:
        rows = list(csv.reader(stream))
    if not rows:
        return "<p>(empty)</p>"
    head = "".join(f"<th>{html.escape(cell)}</th>" for cell in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(cell)}</td>" for cell in row) + "</tr>"
                   for row in rows[1:])
    return f"<table>\n<tr>{head}</tr>\n{body}\n</table>"


def write_index(out_dir) -> Path:
    """Writes out_dir/index.html, the report folder in one self-contained page: the command
    of every trials document (trials_*.json; NOT_RECORDED for documents without one), the
    tables from their CSV files (Table III, Table II, the estimators) when there, and every
    PNG of the folder inline as a base64 data URI. Plain HTML and CSS: no script, no
    reference to anything outside the file. Returns its path."""
    out_dir = Path(out_dir)
    documents = [json.loads(path.read_text()) for path in sorted(out_dir.glob("trials_*.json"))]
    labels = [_label(document) for document in documents]
    parts = ["<h1>geodex-drake report</h1>",
             "<p>Made by <code>geodex-drake trials SCENARIO ... --report DIR</code> (every "
             "trials run reported into this folder adds its rows to Table III); the tables "
             "are also in the folder as Markdown and CSV, the figures as PNG.</p>",
             "<h2>Commands</h2>"]
    if documents:
        parts.append("<ul>")
        for document, label in zip(documents, labels):
            command = document.get("command")
            text = (f"<code>{html.escape(command)}</code>" if command
                    else f"<em>{NOT_RECORDED}</em>")
            parts.append(f"<li>{html.escape(label)} (trials_{html.escape(label)}.json, "
                         f"seed {html.escape(str(document.get('seed')))}): {text}</li>")
        parts.append("</ul>")
    else:
        parts.append("<p>No trials in this folder.</p>")
    for name, title in (("table_iii", "Table III: success rates and force errors"),
                        ("table_ii", "Table II: planning times, SOCP against geometric"),
                        ("estimators", "Estimators: eq. 5 projection against the "
                                       "normal-consistent estimate")):
        path = out_dir / f"{name}.csv"
        if path.is_file():
            parts += [f"<h2>{html.escape(title)}</h2>", _html_table(path)]
    figures = sorted(out_dir.glob("*.png"), key=lambda p: (p.name == "estimators.png", p.name))
    if figures:
        parts.append("<h2>Figures</h2>")
    for path in figures:
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        caption = html.escape(_caption(path.name, labels))
        parts.append(f'<figure><img src="data:image/png;base64,{data}" '
                     f'alt="{html.escape(path.name)}"><figcaption>{html.escape(path.name)}: '
                     f'{caption}</figcaption></figure>')
    page = ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>geodex-drake report</title>\n<style>{_STYLE}</style>\n</head>\n<body>\n"
            + "\n".join(parts) + "\n</body>\n</html>\n")
    index = out_dir / "index.html"
    index.write_text(page, encoding="utf-8")
    return index
