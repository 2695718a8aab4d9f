"""Repeated trials of a scenario: success rates with confidence intervals (paper Table III).

    document = run_trials("wrench_grasp", n=20, workers=2, json_path="trials.json")
    print(format_trials_summary(document))

Each trial i of a run with base seed S is one simulation with `random_seed = S + i`, for
each feedback signal with the same seed (estimated and raw see the same draws: a paired
comparison). The seed decides everything random in a trial:

- the sensor errors: the TactileSensorModel draws each taxel's threshold, hysteresis, bias
  and noise level from the Context's random source, seeded with the scenario's random_seed
  (RunExperiment's SetRandomContext; randomness only from the seed), so another seed is
  another sensor; nothing more is drawn here for them;
- the grasp: every contact point of `grasp.contact_points` moves along its face
  (tangentially to its contact normal) by a draw uniform in +-CONTACT_SHIFT on each of two
  tangent directions, from `numpy.random.default_rng(seed)` (never a global RNG). On a
  curved surface (the sphere, the cylinder) the shifted point leaves the surface by
  d^2 / (2 R): at most 33 um (d = sqrt(2) mm) on the 30 mm sphere, well inside the
  grasp's squeeze (0.5 mm).

The object's start pose is not perturbed: it comes from the model directives (the
`default_free_body_pose` of models/directives/objects/*.dmd.yaml, included by the scenario's
`directives`), and a scenario has no field for it; perturbing it would mean rewriting the
directives, which we do not do. Shifting the contact points moves the grasp relative to the
object, which is the same relative perturbation for the fingers.

Backends. "local": a concurrent.futures.ProcessPoolExecutor with the "spawn" start method
(Drake and fork do not mix); one worker runs the trials in this process. On Ctrl-C (SIGINT)
the pending trials are cancelled and the running ones' workers are ended at once (the
finished records are in the JSON file already); the workers ignore SIGINT themselves (a
terminal sends it to the whole process group), and end within a second if the parent is
killed (SIGTERM). "dask": the same
trials on dask.distributed (the optional extra `geodex-drake[dask]`), on a scheduler's
cluster (`scheduler=ADDRESS`) or on a LocalCluster of worker processes started here. Why
dask: it installs from pip alone (no cluster manager, no services), it runs a LocalCluster
inside the calling process (so a test can start one), and its Client has the futures API of
concurrent.futures (submit, as_completed), so both backends share one loop. A trial is a
plain function of its TrialSpec, so the metrics are the same on both (the simulation is
deterministic); only the wall times differ.

Results stream to the JSON file: it is rewritten atomically (FILE.tmp, then os.replace)
after each finished trial, and a run on an existing file skips the trials it holds, so an
interrupted run loses only the trials under way.

A trial's grasp is identified in its record by `q0_sha256`: the SHA-256 of the station's
initial positions q0 (the grasp and arm pose the inverse kinematics found for the trial's
perturbed contacts), rounded to 1e-6 first (experiments.result.positions_sha256), so that
last-bit float noise does not change it. Two machines' tables can be compared seed by seed:
equal digests are the same grasp, and a different success from the same grasp is the
simulation's, not the IK's; format_trials_summary prints one digest of them all.

Scenarios from a file of one's own (`scenario_file`, the command line's --scenario-file):
the trials load the scenario from it, in every worker; the document records its absolute
path and its SHA-256, and a rerun on the JSON file refuses another file or a changed one.
"""

import concurrent.futures
import copy
import dataclasses as dc
import hashlib
import json
import math
import multiprocessing
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from geodex_drake.systems.common import COMPARED_FEEDBACK, FEEDBACK

CONTACT_SHIFT = 0.001  # [m] the largest shift of a contact point along each tangent
ANGLE_PERIOD = 0.1  # [s] a pivot's angle is recorded this often
BACKENDS = ("local", "dask")
FORMAT = "geodex-drake trials 1"


@dc.dataclass(frozen=True)
class TrialSpec:
    """One trial: the scenario's name, the feedback signal, the trial's index and seed, the
    overrides LoadScenario gets (the run's, the trial's perturbation, its seed and
    feedback), the perturbation as recorded (contact_offsets_m: the shift of each
    contact point, in the object frame O [m]), and the scenario file it is loaded from
    (an absolute path; None: the packaged scenarios)."""

    scenario: str
    feedback: str
    index: int
    seed: int
    overrides: dict
    perturbation: dict = dc.field(default_factory=dict)
    scenario_file: str | None = None

    @property
    def key(self) -> tuple:
        return (self.scenario, self.feedback, self.index, self.seed)


def _tangents(normal) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors orthogonal to `normal` and to each other (a fixed construction)."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    axis = np.zeros(3)
    axis[int(np.argmin(np.abs(n)))] = 1.0
    t1 = np.cross(n, axis)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def contact_offsets(scenario, seed: int) -> np.ndarray:
    """(k, 3) shifts [m] of the grasp's k contact points, in O: per point, two draws uniform
    in +-CONTACT_SHIFT along two tangents of its normal, from default_rng(seed)."""
    rng = np.random.default_rng(seed)
    normals = scenario.grasp.contact_normals
    draws = rng.uniform(-CONTACT_SHIFT, CONTACT_SHIFT, size=(len(normals), 2))
    offsets = []
    for normal, (a, b) in zip(normals, draws):
        t1, t2 = _tangents(normal)
        offsets.append(a * t1 + b * t2)
    return np.reshape(offsets, (-1, 3))


def trial_overrides(scenario, seed: int) -> dict:
    """The overrides of trial `seed` over `scenario` (a loaded Scenario): its random_seed
    (the sensor errors) and its grasp's contact points, shifted by contact_offsets."""
    points = np.asarray(scenario.grasp.contact_points, dtype=float).reshape(-1, 3)
    shifted = points + contact_offsets(scenario, seed)
    return {"random_seed": int(seed),
            "grasp": {"contact_points": [[float(v) for v in p] for p in shifted]}}


def _merge(base: dict, extra: dict) -> dict:
    """`extra` merged over a copy of `base`, mapping by mapping."""
    merged = copy.deepcopy(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def make_specs(scenario_name: str, *, n: int, feedbacks=COMPARED_FEEDBACK, seed: int = 0,
               overrides=None, scenario_file=None) -> list[TrialSpec]:
    """The n trials per feedback signal of a run: trial i has seed `seed + i` and the same
    perturbation for every feedback. scenario_file: the YAML file of scenarios the trials
    load `scenario_name` from (default: the packaged one; kept as an absolute path).
    Raises ValueError on a bad n, feedback or scenario, FileNotFoundError on a missing
    scenario file."""
    from geodex_drake.station.scenario import LoadScenario, check_seed

    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"n (--n) must be an integer >= 1, got {n!r}")
    check_seed(seed, name="seed (--seed)")
    check_seed(seed + n - 1, name=f"the last trial's seed, seed + n - 1 (--seed {seed}, --n {n})")
    feedbacks = list(feedbacks)
    if not feedbacks or any(f not in FEEDBACK for f in feedbacks):
        raise ValueError(f"feedbacks must be among {FEEDBACK}, got {feedbacks!r}")
    if len(set(feedbacks)) != len(feedbacks):
        raise ValueError(f"feedbacks repeated: {feedbacks!r}")
    overrides = dict(overrides or {})
    scenario_file = _absolute(scenario_file)
    base = LoadScenario(scenario_name=scenario_name, filename=scenario_file, overrides=overrides)
    specs = []
    for index in range(n):
        trial_seed = int(seed) + index
        perturbation = {"contact_offsets_m": contact_offsets(base, trial_seed).tolist()}
        trial = _merge(overrides, trial_overrides(base, trial_seed))
        for feedback in feedbacks:
            specs.append(TrialSpec(scenario=scenario_name, feedback=feedback, index=index,
                                   seed=trial_seed, overrides={**trial, "feedback": feedback},
                                   perturbation=perturbation, scenario_file=scenario_file))
    return specs


def _absolute(scenario_file) -> str | None:
    """The scenario file as an absolute path (None stays None): the workers and a later
    report find it from any folder."""
    return None if scenario_file is None else str(Path(scenario_file).resolve())


def file_sha256(path) -> str:
    """The SHA-256 (hex) of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run_trial(spec: TrialSpec) -> dict:
    """Runs one trial (in whichever process) and returns its record: the
    ExperimentResult.record() (its q0_sha256 identifies the trial's grasp) with the trial's
    index ("trial") and perturbation, and for a pivot its angle and reference every
    ANGLE_PERIOD (angle_times_s [s], angle_deg, angle_reference_deg [deg]). A trial whose
    station cannot be built (an InverseKinematicsError: no grasp or arm motion for its
    perturbed contacts) is recorded with its "error", q0_sha256 None and no metrics; the
    summary counts it apart, as not run."""
    from geodex_drake.experiments.run import LOG_PERIOD, RunExperiment
    from geodex_drake.station.grasping import InverseKinematicsError
    from geodex_drake.station.scenario import LoadScenario

    scenario = LoadScenario(scenario_name=spec.scenario, filename=spec.scenario_file,
                            overrides=spec.overrides)
    try:
        result = RunExperiment(scenario, meshcat=None, progress=False)
    except InverseKinematicsError as error:
        return {"scenario": spec.scenario, "feedback": spec.feedback, "seed": spec.seed,
                "trial": spec.index, "perturbation": spec.perturbation, "q0_sha256": None,
                "success": False, "error": str(error)}
    record = result.record()
    record.update(trial=spec.index, seed=spec.seed, perturbation=spec.perturbation)
    if result.object_angle_deg is not None:  # a pivot: its angle every ANGLE_PERIOD
        every = max(1, round(ANGLE_PERIOD / LOG_PERIOD))
        record.update(angle_times_s=result.times[::every].tolist(),
                      angle_deg=result.object_angle_deg[::every].tolist(),
                      angle_reference_deg=result.object_angle_reference_deg[::every].tolist())
    return record


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a success rate (95% for z = 1.96), clipped to [0, 1]."""
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, n = {n}], got {successes!r}")
    p = successes / n
    denominator = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def _mean_std(values) -> dict:
    """mean and sample standard deviation (ddof 1; None for fewer than 2 values)."""
    values = [float(v) for v in values if v is not None]
    return {"n": len(values),
            "mean": float(np.mean(values)) if values else None,
            "std": float(np.std(values, ddof=1)) if len(values) > 1 else None}


def summarize(records) -> dict:
    """Per feedback signal (FEEDBACK order): n, successes, success_rate, ci_low, ci_high
    (95% Wilson) and force_error_N, {"success": ..., "failure": ...}, each the n, mean and
    std of force_error_N over the successful / failed trials that have one (not None: a
    trial whose grasp never touched in its window has none, see experiment.grasp_metrics)."""
    by_feedback: dict = {}
    for record in records:
        by_feedback.setdefault(record["feedback"], []).append(record)
    order = sorted(by_feedback, key=lambda f: (FEEDBACK.index(f) if f in FEEDBACK
                                               else len(FEEDBACK), f))
    summary = {}
    for feedback in order:
        not_run = sum(1 for r in by_feedback[feedback] if r.get("error"))
        group = [r for r in by_feedback[feedback] if not r.get("error")]
        n = len(group)
        if n == 0:
            summary[feedback] = {"n": 0, "not_run": not_run, "successes": 0,
                                 "success_rate": None, "ci_low": None, "ci_high": None,
                                 "force_error_N": {"success": _mean_std([]),
                                                   "failure": _mean_std([])}}
            continue
        successes = sum(bool(r.get("success")) for r in group)
        low, high = wilson_interval(successes, n)
        summary[feedback] = {
            "n": n, "not_run": not_run, "successes": successes, "success_rate": successes / n,
            "ci_low": low, "ci_high": high,
            "force_error_N": {
                "success": _mean_std(r.get("force_error_N") for r in group if r.get("success")),
                "failure": _mean_std(r.get("force_error_N") for r in group
                                     if not r.get("success"))}}
    return summary


def _key(record) -> tuple:
    return (record["scenario"], record["feedback"], int(record["trial"]), int(record["seed"]))


def _file_fields(scenario_file) -> dict:
    """The document's record of a scenario file: its path and SHA-256 (none for the
    packaged scenarios)."""
    if scenario_file is None:
        return {}
    return {"scenario_file": scenario_file, "scenario_file_sha256": file_sha256(scenario_file)}


def _document(scenario_name, seed, overrides, records, command=None, files=None) -> dict:
    records = sorted(records, key=lambda r: (r["feedback"], r["trial"]))
    summary = summarize(records)
    return {"format": FORMAT, "scenario": scenario_name, "seed": seed, "overrides": overrides,
            **(files or {}), **({"command": command} if command is not None else {}),
            "feedback": {feedback: {**stats, "records": [r for r in records
                                                         if r["feedback"] == feedback]}
                         for feedback, stats in summary.items()}}


def load_records(path, *, scenario_name, seed, overrides, files=None) -> list[dict]:
    """The records of an earlier run's JSON file (none if it does not exist). Raises
    ValueError if it is not such a file or holds another run (scenario, seed, overrides,
    and the scenario file's path and SHA-256, `files`: _file_fields)."""
    path = Path(path)
    if not path.exists():
        return []
    try:
        document = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{path} is not a trials JSON file: {error}") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise ValueError(f"{path} is not a trials JSON file (no \"format\": {FORMAT!r})")
    theirs = (document.get("scenario"), document.get("seed"), document.get("overrides"))
    ours = (scenario_name, seed, json.loads(json.dumps(overrides)))
    if theirs != ours:
        raise ValueError(f"{path} holds trials of another run (scenario, seed, overrides "
                         f"{theirs!r}, this run {ours!r}); give another --json file")
    files = files or {}
    for key, what in (("scenario_file", "from another scenario file"),
                      ("scenario_file_sha256", "of the scenario file as it was before a change")):
        if document.get(key) != files.get(key):
            raise ValueError(f"{path} holds trials {what} ({key} {document.get(key)!r}, this "
                             f"run {files.get(key)!r}); give another --json file")
    return [r for group in document.get("feedback", {}).values() for r in group["records"]]


def _write_atomic(path, document) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(document, indent=2))
    os.replace(tmp, path)


class _Progress:
    """One line on stderr: trials done / total, successes so far per feedback. Redrawn on a
    terminal; one line per finished trial otherwise (logs, CI)."""

    def __init__(self, scenario_name, specs, records, enabled):
        self.name, self.enabled = scenario_name, enabled
        self.feedbacks = list(dict.fromkeys(s.feedback for s in specs))
        self.keys = {s.key for s in specs}
        self.records = [r for r in records if _key(r) in self.keys]
        self.interactive = enabled and sys.stderr.isatty()
        self.start = time.perf_counter()

    def add(self, record):
        self.records.append(record)
        self.show()

    def show(self):
        if not self.enabled:
            return
        counts = []
        for feedback in self.feedbacks:
            group = [r for r in self.records if r["feedback"] == feedback]
            counts.append(f"{feedback} {sum(bool(r.get('success')) for r in group)}/{len(group)}")
        line = (f"[trials {self.name}] {len(self.records)}/{len(self.keys)} done; successes "
                f"{', '.join(counts)}; {time.perf_counter() - self.start:.0f} s")
        sys.stderr.write(f"\r{line}" if self.interactive else f"{line}\n")
        sys.stderr.flush()

    def close(self):
        if self.interactive:
            sys.stderr.write("\n")


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _dask_client(workers, scheduler):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as error:
        raise ValueError(f"--backend dask needs dask.distributed ({error}): "
                         f"pip install 'geodex-drake[dask]'") from None
    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    return Client(cluster), cluster


def _start_worker(parent_pid: int, started, stopping) -> None:
    """A pool worker's initializer. It leaves Ctrl-C to the parent (which ends the workers),
    tells the parent its pid (`started`, a queue), ends at once if the parent is stopping
    already, and starts a thread that ends the worker once its parent is gone (killed),
    instead of leaving it waiting for work forever."""
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    started.put(os.getpid())
    if stopping.is_set():  # after the put: a parent that stops sees the pid or is seen here
        os._exit(1)

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _stop_workers(executor, started, stopping) -> None:
    """Cancels the pending trials and ends the workers of the running ones (SIGTERM), on an
    interruption. concurrent.futures has no public way to end the workers before Python 3.14
    (terminate_workers); the workers gave their pids to `started` when they started."""
    stopping.set()  # first: a worker that starts from now on ends by itself
    executor.shutdown(wait=False, cancel_futures=True)
    while not started.empty():
        try:
            os.kill(started.get(), signal.SIGTERM)
        except ProcessLookupError:  # ended already
            pass


def _execute(pending, *, backend, workers, scheduler, on_record):
    """Runs the pending specs and calls on_record(record) as each finishes."""
    if backend == "local" and workers == 1:
        for spec in pending:
            on_record(run_trial(spec))
        return
    if backend == "local":
        context = multiprocessing.get_context("spawn")
        started, stopping = context.SimpleQueue(), context.Event()
        with concurrent.futures.ProcessPoolExecutor(
                max_workers=workers, mp_context=context, initializer=_start_worker,
                initargs=(os.getpid(), started, stopping)) as executor:
            futures = [executor.submit(run_trial, spec) for spec in pending]
            try:
                for future in concurrent.futures.as_completed(futures):
                    on_record(future.result())
            except BaseException:
                _stop_workers(executor, started, stopping)
                raise
        return
    from dask.distributed import as_completed

    client, cluster = _dask_client(workers, scheduler)
    try:
        futures = [client.submit(run_trial, spec, pure=False) for spec in pending]
        try:
            for future in as_completed(futures):
                on_record(future.result())
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_trials(scenario_name: str, *, n: int, feedbacks=COMPARED_FEEDBACK, seed: int = 0,
               overrides=None, backend: str = "local", workers: int | None = None,
               scheduler: str | None = None, json_path=None, progress: bool = True,
               command: str | None = None, scenario_file=None) -> dict:
    """Runs n trials per feedback signal of `scenario_name` (see the module docstring) and
    returns the JSON document: {"format", "scenario", "seed", "overrides",
    "scenario_file" and "scenario_file_sha256" (with a scenario_file), "command" (if
    given), "feedback": {feedback: {n, successes, success_rate, ci_low, ci_high,
    force_error_N, records}}}; each record has its trial's q0_sha256.

    scenario_file: the YAML file of scenarios to load `scenario_name` from (default: the
    packaged one), in every worker.

    overrides: the run's scenario overrides (e.g. {"duration": 2.0}). backend: "local" or
    "dask"; workers: processes (default: the cores; for dask, the LocalCluster's workers,
    unused with `scheduler`, a dask scheduler's address). json_path: written after each
    trial; if it exists, its trials are kept and not run again. command: the command line
    that ran the trials (e.g. "geodex-drake trials wrench_grasp --n 10"), kept in the
    document as "command" (the latest one, when a run resumes; the report shows it).
    Raises ValueError on bad arguments."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if scheduler and backend != "dask":
        raise ValueError("a scheduler address needs backend 'dask'")
    workers = default_workers() if workers is None else workers
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers (--workers) must be an integer >= 1, got {workers!r}")
    overrides = dict(overrides or {})
    specs = make_specs(scenario_name, n=n, feedbacks=feedbacks, seed=seed, overrides=overrides,
                       scenario_file=scenario_file)
    files = _file_fields(specs[0].scenario_file)
    records = []
    if json_path is not None:
        records = load_records(json_path, scenario_name=scenario_name, seed=seed,
                               overrides=overrides, files=files)
    done = {_key(r) for r in records}
    pending = [spec for spec in specs if spec.key not in done]
    bar = _Progress(scenario_name, specs, records, progress)
    bar.show()

    def on_record(record):
        records.append(record)
        if json_path is not None:
            _write_atomic(json_path, _document(scenario_name, seed, overrides, records, command,
                                               files))
        bar.add(record)

    try:
        if pending:
            _execute(pending, backend=backend, workers=min(workers, len(pending)),
                     scheduler=scheduler, on_record=on_record)
    finally:
        bar.close()
    document = _document(scenario_name, seed, overrides, records, command, files)
    if json_path is not None:
        _write_atomic(json_path, document)
    return document


def _interval_text(stats) -> str:
    if stats["mean"] is None:
        return "n/a"
    if stats["std"] is None:  # one trial
        return f"{stats['mean']:.3f} ({stats['n']})"
    return f"{stats['mean']:.3f} +- {stats['std']:.3f} ({stats['n']})"


GRASPS_DIGEST_HEX = 12  # hex digits of grasps_digest that the summary prints


def grasp_identities(document) -> dict[int, list]:
    """Seed -> the distinct q0_sha256 of its records, in record order (None for a trial
    not run); only the records that carry the key (older documents do not)."""
    identities: dict = {}
    for group in document["feedback"].values():
        for record in group["records"]:
            if "q0_sha256" in record:
                found = identities.setdefault(int(record["seed"]), [])
                if record["q0_sha256"] not in found:
                    found.append(record["q0_sha256"])
    return dict(sorted(identities.items()))


def grasps_digest(document) -> str | None:
    """One identity of all the trials' grasps: the SHA-256 (hex) of the JSON list of
    [seed, q0_sha256] pairs of grasp_identities, by seed; None if no record has a
    q0_sha256 other than None (no trial ran, or records from before it was recorded). Two
    tables with the same digest started every seed from the same grasp."""
    identities = grasp_identities(document)
    if not any(q0 for found in identities.values() for q0 in found):
        return None
    pairs = [[seed, q0] for seed, found in identities.items() for q0 in found]
    return hashlib.sha256(json.dumps(pairs).encode()).hexdigest()


def format_trials_summary(document) -> str:
    """The paper's Table III for one scenario: per feedback signal, the success rate with
    its 95% Wilson interval, and the force error fed back (mean +- std (count), over the
    trials that have one: a trial without contact has none) of the successful and of the
    failed trials; n/a if none has one. Then the grasps' identity: the first
    GRASPS_DIGEST_HEX hex digits of grasps_digest (each trial's q0_sha256 is in its
    record), and a note for a seed whose feedback signals started from different grasps."""
    header = ["feedback", "success", "95% CI", "force error, success [N]",
              "force error, failure [N]"]
    rows = []
    seeds = set()
    for feedback, group in document["feedback"].items():
        seeds.update(r["seed"] for r in group["records"])
        if group["n"] == 0:
            rows.append([feedback, f"0/0 ({group['not_run']} not run)", "-", "-", "-"])
            continue
        not_run = f", {group['not_run']} not run" if group.get("not_run") else ""
        rows.append([feedback, f"{group['successes']}/{group['n']} "
                               f"({100 * group['success_rate']:.0f}%{not_run})",
                     f"[{group['ci_low']:.2f}, {group['ci_high']:.2f}]",
                     _interval_text(group["force_error_N"]["success"]),
                     _interval_text(group["force_error_N"]["failure"])])
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    seed_text = (f"seeds {min(seeds)}-{max(seeds)}" if len(seeds) > 1
                 else f"seed {next(iter(seeds))}" if seeds else "no trials")
    lines = [f"{document['scenario']} ({seed_text}):"]
    for row in [header, *rows]:
        lines.append("  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip())
    unjudged = sum(1 for group in document["feedback"].values() for r in group["records"]
                   if r.get("judged") is False)
    if unjudged:
        lines.append(f"note: {unjudged} trial(s) ended before the judged window (metrics."
                     f"lift_end) and count as failures: their success is not judged")
    digest = grasps_digest(document)
    if digest is not None:
        lines.append(f"grasps: {digest[:GRASPS_DIGEST_HEX]} (the digest of every trial's "
                     f"q0_sha256, by seed; each trial's is in its JSON record)")
        mixed = [str(seed) for seed, found in grasp_identities(document).items()
                 if len(found) > 1]
        if mixed:
            lines.append(f"note: seed(s) {', '.join(mixed)} started from different grasps "
                         f"under different feedback signals")
    return "\n".join(lines)
