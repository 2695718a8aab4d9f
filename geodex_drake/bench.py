"""Benchmarks: timing functions that return their figures (seconds, dicts ready for JSON);
``geodex-drake bench`` (geodex_drake.commands.bench) prints them and writes the JSON.

`time_planning` reproduces the paper's Table II (`PAPER_TABLE2`): a 3-finger grasp of a 0.3 kg
object (mu 0.9, sensor sigma 0.5 N, 12-sided pyramids, minimum force 0.5 N)
replanned at every step of a slowly moving contact configuration, by the SOCP
(Drake MathematicalProgram + Clarabel) and by the geometric planner, each
rebuilding everything from the contact arrays at every step. Repeats are
interleaved (SOCP, geometric, geometric, SOCP, ...) and the median is reported,
so that both see the same machine load (`interleaved`). It also times the eq. 5 estimator, and
the geometric planner's cost as the contacts (2 to 16, at 300 steps) and the
steps (100 to 3000, 3 contacts) grow. `time_simulation` is a scenario's real-time
factor and the split of its wall time between the systems.

Geometric columns: "geometric" is `plan_trajectory_arrays` (the plans as stacked
arrays, a step's Plan made on demand), "list" is `plan_trajectory` (a list of
Plan objects), "per-step" is `plan_forces` in a loop, warm-started. All three
return the same plans (tests/test_fast_planner.py).

With `progress`, both say on stderr what they are timing (`ProgressLine`), in the style of
the simulation's progress line: redrawn in place on a terminal; otherwise a line per stage
(a trajectory length, a scaling case, a run) and at most one every HEARTBEAT_S within one.
"""

from __future__ import annotations

import math
import platform
import statistics
import sys
import time
from importlib.metadata import version

import numpy as np

from geodex_drake.geometry import (ContactSet, ContactTrajectory, LinearEstimator,
                                   estimate_forces, plan_forces, plan_trajectory,
                                   plan_trajectory_arrays)
from geodex_drake.geometry.examples import (TABLE2_OBJECT, TABLE2_PLANNER, moving_grasp_arrays,
                                            moving_ring_grasp_arrays)

# The paper's Table II: steps -> (SOCP, geometric) planning times [s].
PAPER_TABLE2 = {100: (4.81, 0.31), 300: (13.36, 0.97)}
HEARTBEAT_S = 10.0  # [s] off a terminal, the longest silence within a stage


class ProgressLine:
    """What a benchmark is doing, on stderr: "[NAME] STAGE: DETAIL; ELAPSED s". On a
    terminal the line is redrawn in place at every call; otherwise (a log, CI) a line is
    printed when the stage changes, and within a stage at most one every HEARTBEAT_S, so a
    log gets a line per stage and no flood. Disabled, it prints nothing."""

    def __init__(self, name: str, *, enabled: bool = True):
        self._name, self._enabled = name, enabled
        self._interactive = enabled and sys.stderr.isatty()
        self._start = time.perf_counter()
        self._stage, self._last, self._width = None, -math.inf, 0

    def __call__(self, stage: str, detail: str = "") -> None:
        if not self._enabled:
            return
        now = time.perf_counter()
        new_stage, self._stage = stage != self._stage, stage
        if not (self._interactive or new_stage or now - self._last >= HEARTBEAT_S):
            return
        self._last = now
        line = (f"[{self._name}] {stage}{': ' + detail if detail else ''}; "
                f"{now - self._start:.0f} s")
        if self._interactive:
            sys.stderr.write(f"\r{line:<{self._width}}")  # pads over a longer line
            self._width = len(line)
        else:
            sys.stderr.write(f"{line}\n")
        sys.stderr.flush()

    def close(self) -> None:
        """Ends the redrawn line (on a terminal)."""
        if self._interactive and self._width:
            sys.stderr.write("\n")
            sys.stderr.flush()
            self._width = 0



def system_callbacks() -> dict:
    """Each of our systems' per-tick entry point, for the time split: the station's
    subsystem name -> (its class, the callback's method name). time_simulation finds the
    callback's profile entry from the method's code, so a renamed one is an error here.
    (The gravity compensation is Drake's C++ InverseDynamics: in "plant_and_rest".)"""
    from geodex_drake.systems.admittance import AdmittanceController
    from geodex_drake.systems.force_estimator import ForceEstimator
    from geodex_drake.systems.force_planner import ForcePlanner
    from geodex_drake.systems.tactile_sensor import TactileSensorModel

    return {"tactile_sensor": (TactileSensorModel, "_update"),
            "force_estimator": (ForceEstimator, "_update"),
            "force_planner": (ForcePlanner, "_replan"),
            "admittance_controller": (AdmittanceController, "_update")}


def _profile_key(system, method) -> tuple:
    """The cProfile/pstats key (file, first line, name) of system.method."""
    code = getattr(system, method).__code__
    return code.co_filename, code.co_firstlineno, code.co_name


def time_simulation(scenario_name: str, *, duration: float | None = None,
                    overrides: dict | None = None, progress: bool = False) -> dict:
    """Times a full run of the scenario (no profiler), then a profiled run for the split
    between our systems' callbacks (cumulative, geometry included) and the rest (the
    plant, the solver, the logging): the profiler slows Python more than C++, so the
    split is an estimate and its shares, not its seconds, are what to read.

    duration: simulated time [s] (default: the scenario's). overrides: scenario fields
    (as for LoadScenario), e.g. {"fingertip_contact.model": "point"}. Returns the
    figures: scenario, overrides, duration_s, wall_s, real_time_factor, share (system
    name -> fraction of the profiled run, with "plant_and_rest"), taxels (all the
    fingertips' taxels), taxels_read (how many of them read a force at some logged sample), taxels_read_at_once
    (the most at one sample), python, drake. progress: a line on stderr per run, and the
    simulation's own progress line (as RunExperiment's).
    """
    import cProfile
    import pstats

    from geodex_drake.experiment import RunExperiment
    from geodex_drake.scenario import LoadScenario

    overrides = dict(overrides or {})
    if duration is not None:
        overrides["duration"] = duration
    scenario = LoadScenario(scenario_name=scenario_name, overrides=overrides)
    say = ProgressLine(f"bench sim {scenario.name}", enabled=progress)
    say("run 1 of 2", "timed")
    say.close()
    result = RunExperiment(scenario, progress=progress)
    say("run 2 of 2", "profiled (slower)")
    say.close()
    profiler = cProfile.Profile()
    profiler.enable()
    RunExperiment(scenario, progress=progress)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    total_profiled = sum(entry[2] for entry in stats.values())  # all functions' own time
    shares = {}
    for name, (system, method) in system_callbacks().items():
        entry = stats.get(_profile_key(system, method))  # None: never called
        shares[name] = 0.0 if entry is None else entry[3] / total_profiled  # cumulative
    shares["plant_and_rest"] = max(0.0, 1.0 - sum(shares.values()))
    reading = result.taxel_forces.reshape(len(result.times), -1) > 0
    return {"benchmark": "sim", "scenario": scenario.name, "overrides": overrides,
            "duration_s": scenario.duration,
            "wall_s": result.wall_time_s,
            "real_time_factor": scenario.duration / result.wall_time_s,
            "share": shares, "taxels": int(reading.shape[1]),
            "taxels_read": int(reading.any(axis=0).sum()),
            "taxels_read_at_once": int(reading.sum(axis=1).max(initial=0)),
            "python": platform.python_version(), "drake": version("drake")}


def _contact_sets(positions, normals):
    return (ContactSet(positions=p, normals=n, **TABLE2_OBJECT) for p, n in zip(positions, normals))


def time_socp(positions, normals, planner) -> float:
    start = time.perf_counter()
    for contacts in _contact_sets(positions, normals):
        plan = planner.solve(contacts, min_force=TABLE2_PLANNER["min_force"])
        if not plan.success:
            raise RuntimeError(f"the SOCP failed on the benchmark: {plan.status}")
    return time.perf_counter() - start


def time_geometric(positions, normals) -> float:
    """The trajectory planner, plans as arrays (`plan_trajectory_arrays`)."""
    start = time.perf_counter()
    trajectory = ContactTrajectory(positions=positions, normals=normals, **TABLE2_OBJECT)
    plan_trajectory_arrays(trajectory, **TABLE2_PLANNER)
    return time.perf_counter() - start


def time_geometric_list(positions, normals) -> float:
    """The trajectory planner, a list of Plan objects (`plan_trajectory`)."""
    start = time.perf_counter()
    trajectory = ContactTrajectory(positions=positions, normals=normals, **TABLE2_OBJECT)
    plan_trajectory(trajectory, **TABLE2_PLANNER)
    return time.perf_counter() - start


def time_geometric_per_step(positions, normals) -> float:
    """plan_forces called step by step, warm-started from the previous step's rows."""
    start = time.perf_counter()
    warm_start = None
    for contacts in _contact_sets(positions, normals):
        warm_start = plan_forces(contacts, warm_start=warm_start, **TABLE2_PLANNER).active_rows
    return time.perf_counter() - start


def interleaved(methods, repeats: int, *, before_run=None):
    """Times each of `methods` (name -> a function returning seconds) `repeats` times,
    interleaved (forwards, backwards, ...) so that all see the same machine load.
    Returns (name -> median seconds, name -> the list of seconds). before_run, if given,
    is called as before_run(name, repeat) before each run (repeat counts from 1)."""
    times = {name: [] for name in methods}
    for repeat in range(repeats):
        order = list(methods) if repeat % 2 == 0 else list(methods)[::-1]
        for name in order:
            if before_run is not None:
                before_run(name, repeat + 1)
            times[name].append(methods[name]())
    return {name: statistics.median(runs) for name, runs in times.items()}, times


def time_estimator(calls: int = 20000) -> dict[str, float]:
    positions, normals = moving_grasp_arrays(1)
    contacts = next(_contact_sets(positions, normals))
    measured = np.array([2.0, 1.5, 1.2])
    estimator = LinearEstimator.build(contacts, "projection")
    start = time.perf_counter()
    for _ in range(calls):
        estimator.estimate(measured)
    per_call = (time.perf_counter() - start) / calls
    start = time.perf_counter()
    for _ in range(calls // 10):
        estimate_forces(contacts, measured)
    with_setup = (time.perf_counter() - start) / (calls // 10)
    return {"estimator_us": per_call * 1e6, "estimator_with_setup_us": with_setup * 1e6}


def time_planning(*, steps=(100, 300), repeats: int = 5,
                  scaling_contacts=(2, 3, 4, 5, 6, 8, 12, 16),
                  scaling_steps=(100, 300, 1000, 3000), progress: bool = False) -> dict:
    """Table II: the SOCP and the geometric planners along the benchmark trajectory of
    each length in `steps`, `repeats` interleaved runs each (the median is reported);
    the scaling tables (the SOCP and the arrays planner on `scaling_contacts` contacts at
    300 steps, and on `scaling_steps` steps with 3 contacts; empty to skip); and the
    estimator's cost (time_estimator). Returns the figures as a dict (JSON-ready).
    progress: say on stderr which case and run is being timed (ProgressLine)."""
    from geodex_drake.socp import SocpPlanner  # imports pydrake

    steps = list(steps)
    if int(repeats) != repeats or repeats < 1:
        raise ValueError(f"repeats must be an integer >= 1, got {repeats!r}")
    if not steps or any(int(s) != s or s < 1 for s in steps):
        raise ValueError(f"steps must be integers >= 1, got {steps!r}")
    scaling_contacts, scaling_steps = list(scaling_contacts), list(scaling_steps)
    cases = len(steps) + len(scaling_contacts) + len(scaling_steps) + 1  # + the estimator
    say = ProgressLine("bench planning", enabled=progress)
    planner = SocpPlanner("clarabel")
    report = {"benchmark": "planning", "repeats": repeats, "steps": {},
              "python": platform.python_version(), "drake": version("drake"),
              "machine": platform.machine()}
    for case, count in enumerate(steps, start=1):
        positions, normals = moving_grasp_arrays(count)
        methods = {"socp": lambda: time_socp(positions, normals, planner),
                   "geometric": lambda: time_geometric(positions, normals),
                   "geometric_list": lambda: time_geometric_list(positions, normals),
                   "geometric_per_step": lambda: time_geometric_per_step(positions, normals)}
        stage = f"case {case}/{cases}: Table II, {count} steps"
        say(stage, f"{len(methods)} methods x {repeats} runs")
        methods["geometric"]()  # warm caches and imports
        median, times = interleaved(methods, repeats,
                                    before_run=_run_reporter(say, stage, repeats))
        report["steps"][str(count)] = {
            "socp_s": median["socp"], "geometric_s": median["geometric"],
            "ratio": median["socp"] / median["geometric"],
            "geometric_list_s": median["geometric_list"],
            "ratio_list": median["socp"] / median["geometric_list"],
            "geometric_per_step_s": median["geometric_per_step"],
            "ratio_per_step": median["socp"] / median["geometric_per_step"],
            "runs_s": times}
    report["scaling"] = _scaling(planner, repeats, scaling_contacts, scaling_steps,
                                 say=say, first_case=len(steps) + 1, cases=cases)
    say(f"case {cases}/{cases}: the estimator", "timing eq. 5")
    report.update(time_estimator())
    say.close()
    return report


def _run_reporter(say, stage, repeats):
    """interleaved's before_run: says which method and repeat of the stage is timed."""
    def before_run(name, repeat):
        say(stage, f"{name}, run {repeat}/{repeats}")
    return before_run


def _scaling(planner, repeats, contact_counts, step_counts, *, say, first_case,
             cases) -> dict:
    """The geometric planner (arrays) and the SOCP as the contacts and the steps grow."""
    case = iter(range(first_case, cases))

    def row(positions, normals):
        steps, contacts = positions.shape[:2]
        stage = (f"case {next(case)}/{cases}: scaling, {contacts} contacts, "
                 f"{steps} steps")
        methods = {"socp": lambda: time_socp(positions, normals, planner),
                   "geometric": lambda: time_geometric(positions, normals)}
        say(stage, f"{len(methods)} methods x {repeats} runs")
        methods["geometric"]()
        median, _ = interleaved(methods, repeats, before_run=_run_reporter(say, stage, repeats))
        return {"steps": steps, "contacts": contacts, "socp_s": median["socp"],
                "geometric_s": median["geometric"],
                "geometric_us_per_step": median["geometric"] / steps * 1e6,
                "ratio": median["socp"] / median["geometric"]}

    contacts = {str(n): row(*moving_ring_grasp_arrays(300, n)) for n in contact_counts}
    steps = {str(t): row(*moving_grasp_arrays(t)) for t in step_counts}
    return {"contacts_at_300_steps": contacts, "steps_with_3_contacts": steps}
