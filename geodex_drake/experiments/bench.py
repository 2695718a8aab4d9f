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
factor and the split of its wall time between the systems. `compare_estimators` is not a
timing: the estimators' errors on random grasps with the paper's reading errors, nominal
and with a saturated finger (issue 16); nor is `compare_contact_uncertainty`, what a plan
robust to contact uncertainty costs in normal force.

Geometric columns: "geometric" is `plan_trajectory_arrays` (the plans as stacked
arrays, a step's Plan made on demand), "list" is `plan_trajectory` (a list of
Plan objects), "per-step" is `plan_forces` in a loop, warm-started. All three
return the same plans (tests/test_fast_planner.py). "uncertain" is "geometric" robust to
contact uncertainty too (BENCH_CONTACT_UNCERTAINTY: other plans, more normal force).

With `progress`, both say on stderr what they are timing (`ProgressLine`), in the style of
the simulation's progress line: redrawn in place on a terminal; otherwise a line per stage
(a trajectory length, a scaling case, a run) and at most one every HEARTBEAT_S within one.
"""

from __future__ import annotations

import dataclasses as dc
import math
import platform
import statistics
import sys
import time
from importlib.metadata import version

import numpy as np

from geodex_drake.geometry import (ContactSet, ContactTrajectory, ContactUncertainty,
                                   DegenerateContactsError, FEPlane, LinearEstimator, PlanningError,
                                   SaturationAwareEstimator, estimate_forces, plan_forces,
                                   plan_trajectory, plan_trajectory_arrays)
from geodex_drake.geometry.examples import (SHAPES, TABLE2_OBJECT, TABLE2_PLANNER,
                                            moving_grasp_arrays, moving_ring_grasp_arrays,
                                            random_grasp)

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

    from geodex_drake.experiments.run import RunExperiment
    from geodex_drake.station.scenario import LoadScenario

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


# The contact uncertainty of the benchmark's "uncertain" column (issue 16): +-2 mm and +-5 deg
# on moving_grasp_arrays' cylinder (radius 3 cm, so the 2 mm also turns the normal).
BENCH_CONTACT_UNCERTAINTY = dict(position=0.002, normal=math.radians(5.0), curvature=1 / 0.03)


def time_geometric_uncertain(positions, normals) -> float:
    """The trajectory planner (arrays) robust to BENCH_CONTACT_UNCERTAINTY as well."""
    start = time.perf_counter()
    trajectory = ContactTrajectory(positions=positions, normals=normals, **TABLE2_OBJECT)
    plan_trajectory_arrays(trajectory, contact_uncertainty=ContactUncertainty(
        **BENCH_CONTACT_UNCERTAINTY), **TABLE2_PLANNER)
    return time.perf_counter() - start


def time_geometric_per_step(positions, normals) -> float:
    """plan_forces called step by step, warm-started from the previous step's rows."""
    start = time.perf_counter()
    warm_start = None
    for contacts in _contact_sets(positions, normals):
        warm_start = plan_forces(contacts, warm_start=warm_start, **TABLE2_PLANNER).active_rows
    return time.perf_counter() - start


# The single-plan figure's configuration: step SINGLE_PLAN_STEP of the benchmark
# trajectory of SINGLE_PLAN_OF steps (the middle of the slide), and the calls a repeat.
SINGLE_PLAN_STEP, SINGLE_PLAN_OF = 50, 100
SINGLE_PLAN_CALLS = {"socp": 40, "geometric": 200, "geometric_warm_start": 200}


def time_single_plan(repeats: int, *, before_run=None) -> dict:
    """One plan of one configuration of the benchmark's grasp (`SINGLE_PLAN_STEP`), the
    call a closed loop makes when its contacts change: the SOCP solve, `plan_forces`
    from a cold start, and `plan_forces` warm-started from the rows of its own plan of
    the same configuration (what a replan with the previous plan's rows costs when they
    still certify). Each is the mean of SINGLE_PLAN_CALLS calls, `repeats` interleaved
    runs, the median reported [us]."""
    from geodex_drake.socp import SocpPlanner  # imports pydrake

    positions, normals = moving_grasp_arrays(SINGLE_PLAN_OF)
    contacts = next(_contact_sets(positions[SINGLE_PLAN_STEP:], normals[SINGLE_PLAN_STEP:]))
    planner = SocpPlanner("clarabel")
    rows = plan_forces(contacts, **TABLE2_PLANNER).active_rows
    calls = {"socp": lambda: planner.solve(contacts, min_force=TABLE2_PLANNER["min_force"]),
             "geometric": lambda: plan_forces(contacts, **TABLE2_PLANNER),
             "geometric_warm_start": lambda: plan_forces(contacts, warm_start=rows,
                                                         **TABLE2_PLANNER)}

    def per_call(name):
        def run():
            count = SINGLE_PLAN_CALLS[name]
            start = time.perf_counter()
            for _ in range(count):
                calls[name]()
            return (time.perf_counter() - start) / count
        return run

    for call in calls.values():  # warm caches and imports
        call()
    median, _ = interleaved({name: per_call(name) for name in calls}, repeats,
                            before_run=before_run)
    us = {name: 1e6 * seconds for name, seconds in median.items()}
    return {"socp_us": us["socp"], "geometric_us": us["geometric"],
            "ratio": us["socp"] / us["geometric"],
            "geometric_warm_start_us": us["geometric_warm_start"],
            "ratio_warm_start": us["socp"] / us["geometric_warm_start"],
            "configuration": f"step {SINGLE_PLAN_STEP} of moving_grasp_arrays({SINGLE_PLAN_OF})",
            "calls_per_run": dict(SINGLE_PLAN_CALLS)}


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
    one plan of one configuration (`time_single_plan`, as "single_plan"); the scaling
    tables (the SOCP and the arrays planner on `scaling_contacts` contacts at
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
    cases = len(steps) + len(scaling_contacts) + len(scaling_steps) + 2  # + single, estimator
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
                   "geometric_per_step": lambda: time_geometric_per_step(positions, normals),
                   "geometric_uncertain": lambda: time_geometric_uncertain(positions, normals)}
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
            "geometric_uncertain_s": median["geometric_uncertain"],
            "ratio_uncertain": median["socp"] / median["geometric_uncertain"],
            "runs_s": times}
    stage = f"case {len(steps) + 1}/{cases}: one plan"
    say(stage, f"3 methods x {repeats} runs")
    report["single_plan"] = time_single_plan(repeats,
                                             before_run=_run_reporter(say, stage, repeats))
    report["scaling"] = _scaling(planner, repeats, scaling_contacts, scaling_steps,
                                 say=say, first_case=len(steps) + 2, cases=cases)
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


# The estimators `compare_estimators` compares, its cases, and its fault: the flagged
# finger's reading clipped at a fraction of its true normal force, drawn from this range.
COMPARED_ESTIMATORS = ("projection", "normal_consistent", "saturation_aware")
ESTIMATOR_CASES = ("nominal", "saturated")
CLIP_FRACTION = (0.4, 0.7)
TAXELS_PER_CONTACT = 3  # taxels sharing a fingertip's load (an 8 mm point contact)


def compare_estimators(*, grasps: int = 500, seed: int = 0, prior: str = "plan",
                       spread: float = 0.5, min_force: float = TABLE2_PLANNER["min_force"],
                       clip_fraction: tuple = CLIP_FRACTION, progress: bool = False) -> dict:
    """The estimators' per-finger errors on seeded random grasps with the paper's
    reading errors, nominal and with one finger saturated (issue 16). Returns the figures
    (JSON-ready): cases.{nominal,saturated}.{projection,normal_consistent,
    saturation_aware}.{median_N,p95_N}, the median and 95th percentile over every finger
    of every grasp of |f_est,i - f_true,i| [N], and what they were drawn from.

    Each grasp, from one numpy Generator seeded with `seed`:
    - contacts: `random_grasp` of 3, 4 or 5 fingers (evenly) on a sphere, cylinder or box
      (evenly), COM offset up to 0.3 of the size, gravity tilted up to 0.6 rad, with the
      Table II object (0.3 kg, mu 0.9, sigma 0.5 N); a grasp the planner cannot hold
      robustly is drawn again (counted in skipped_grasps);
    - true forces: an equilibrium force inside the friction cones, the robust plan
      (`plan_forces`, Table II settings: 12-sided pyramids and a minimum normal force
      `min_force`, 0.5 N) moved along a random direction of the FE-plane by a distance
      uniform in [0, t_max], t_max = `spread` * ||plan|| or less, where the force would
      leave a Coulomb cone or a normal force drop below min_force / 2 (so every finger
      still touches); spread 0: the plan itself;
    - readings: the tactile error model of geodex_drake.sensing at the levels of the
      sensor preset "paper" (TactileSensorParams with SENSOR_PRESETS["paper"]: taxel
      threshold 0.1-0.5 N, hysteresis 0-0.2 N, force error 0.1-0.5 N, noise 0.01-0.03 N,
      saturation at 20 N, then a per-fingertip bias of up to 0.5 N), one fresh sample:
      each finger's true normal force shared by TAXELS_PER_CONTACT taxels (Dirichlet(2)
      shares), each with a calibration mismatch uniform in [0, 1];
    - the saturated case: the same readings, one finger (uniform) clipped to at most
      `clip_fraction` (default CLIP_FRACTION, 0.4-0.7; uniform in it) of its true normal
      force and flagged saturated for "saturation_aware" (the others take the clipped
      reading as a value); (0, 0): a dead finger, reading 0. Its bound is always feasible:
      the true force meets it.
    Every method gets the same prior: `prior` "plan", the plan (as the closed loop's
    ForceEstimator, whose default prior is the planner's desired forces), or "none", zero
    (the paper's eq. 5). With no finger flagged "saturation_aware" is "extrinsic_qp", so
    "projection" here (no extrinsic contacts): the nominal figures match.

    Also returned: flagged_finger (the errors at the flagged finger alone, saturated
    case), estimate_us (each method's mean time a call, prebuilt per grasp), acceptance
    (issue 16: saturated p95 of saturation_aware / projection <= 0.5, nominal <= 1.05).
    progress: say on stderr which stage and grasp is being done (ProgressLine).
    """
    from geodex_drake.systems.tactile_sensor import SENSOR_PRESETS, TactileSensorParams  # pydrake

    if int(grasps) != grasps or grasps < 1:
        raise ValueError(f"grasps must be an integer >= 1, got {grasps!r}")
    if prior not in ("plan", "none"):
        raise ValueError(f"prior must be 'plan' or 'none', got {prior!r}")
    for name, value in (("spread", spread), ("min_force", min_force)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    try:
        low, high = (float(f) for f in clip_fraction)
    except (TypeError, ValueError):
        low = high = math.nan
    if not 0.0 <= low <= high < 1.0:
        raise ValueError(f"clip_fraction must be (low, high) with 0 <= low <= high < 1, got "
                         f"{clip_fraction!r}")
    sensor = dc.replace(TactileSensorParams(), **SENSOR_PRESETS["paper"])
    say = ProgressLine("bench estimators", enabled=progress)
    rng = np.random.default_rng(seed)
    draws, skipped = [], 0
    stage = f"stage 1/3: drawing {grasps} grasps"
    while len(draws) < grasps:
        say(stage, f"{len(draws)}/{grasps}")
        contacts = random_grasp(rng, num_fingers=int(rng.integers(3, 6)),
                                shape=SHAPES[int(rng.integers(len(SHAPES)))], com_offset=0.3,
                                gravity_tilt=0.6, **TABLE2_OBJECT)
        try:
            plan = plan_forces(contacts, min_force=min_force, edges=TABLE2_PLANNER["edges"])
        except (PlanningError, DegenerateContactsError):
            skipped += 1
            continue
        true_forces = _true_forces(rng, contacts, FEPlane.from_contacts(contacts).B,
                                   plan.forces, spread, min_normal=min_force / 2)
        normal_forces = np.einsum("ij,ij->i", contacts.normals, true_forces)
        readings = _finger_readings(rng, normal_forces, sensor)
        flagged = int(rng.integers(contacts.num_fingers))
        clipped = readings.copy()
        clipped[flagged] = min(readings[flagged],
                               rng.uniform(low, high) * normal_forces[flagged])
        draws.append(dict(contacts=contacts, plan=plan, true_forces=true_forces,
                          readings=readings, clipped=clipped, flagged=flagged))

    errors = {case: {method: [] for method in COMPARED_ESTIMATORS} for case in ESTIMATOR_CASES}
    flagged_errors = {method: [] for method in COMPARED_ESTIMATORS}
    seconds = {case: dict.fromkeys(COMPARED_ESTIMATORS, 0.0) for case in ESTIMATOR_CASES}
    for number, case in enumerate(ESTIMATOR_CASES, start=2):
        stage = f"stage {number}/3: case {case}"
        for k, draw in enumerate(draws):
            say(stage, f"grasp {k + 1}/{grasps}")
            contacts = draw["contacts"]
            estimators = {"projection": LinearEstimator.build(contacts, "projection"),
                          "normal_consistent": LinearEstimator.build(contacts,
                                                                     "normal_consistent"),
                          "saturation_aware": SaturationAwareEstimator.build(contacts)}
            flags = np.zeros(contacts.num_fingers, dtype=bool)
            if case == "saturated":
                flags[draw["flagged"]] = True
            readings = draw["clipped"] if case == "saturated" else draw["readings"]
            p = draw["plan"].forces if prior == "plan" else None
            for method, estimator in estimators.items():
                start = time.perf_counter()
                if method == "saturation_aware":
                    forces = estimator.estimate(readings, p, flags)
                else:
                    forces = estimator.estimate(readings, p)
                seconds[case][method] += time.perf_counter() - start
                finger_errors = np.linalg.norm(forces - draw["true_forces"], axis=1)[
                    contacts.finger_indices]
                errors[case][method].extend(finger_errors.tolist())
                if case == "saturated":
                    flagged_errors[method].append(float(finger_errors[draw["flagged"]]))
    say.close()

    def figures(values):
        return {"median_N": float(np.median(values)), "p95_N": float(np.percentile(values, 95))}

    cases = {case: {method: figures(values) for method, values in errors[case].items()}
             for case in ESTIMATOR_CASES}
    ratios = {case: cases[case]["saturation_aware"]["p95_N"] / cases[case]["projection"]["p95_N"]
              for case in ESTIMATOR_CASES}
    return {"benchmark": "estimators", "seed": seed, "grasps": grasps,
            "skipped_grasps": skipped, "fingers_per_grasp": [3, 4, 5], "shapes": list(SHAPES),
            "finger_errors_per_case": len(errors["nominal"]["projection"]),
            "prior": prior, "spread": spread, "min_force_N": min_force,
            "clip_fraction": [low, high],
            "taxels_per_contact": TAXELS_PER_CONTACT,
            "sensor": {name: getattr(sensor, name) for name in (
                "activation_threshold_range", "hysteresis_range", "force_error_range",
                "noise_std_range", "saturation", "finger_bias_range", "finger_noise_std")},
            "cases": cases,
            "flagged_finger": {method: figures(values)
                               for method, values in flagged_errors.items()},
            "estimate_us": {case: {method: 1e6 * total / grasps
                                   for method, total in seconds[case].items()}
                            for case in ESTIMATOR_CASES},
            "acceptance": {"saturated_p95_ratio": ratios["saturated"],
                           "saturated_goal": "<= 0.5",
                           "saturated_met": ratios["saturated"] <= 0.5,
                           "nominal_p95_ratio": ratios["nominal"],
                           "nominal_goal": "<= 1.05",
                           "nominal_met": ratios["nominal"] <= 1.05},
            "python": platform.python_version(), "numpy": np.__version__}


def _true_forces(rng, contacts, B, plan_forces_, spread, *, min_normal) -> np.ndarray:
    """compare_estimators' true forces (n, 3) [N]: the plan moved along a random unit
    direction of the FE-plane (columns of B) by a distance uniform in [0, t_max], t_max the
    largest in [0, spread ||plan||] that keeps every force in its Coulomb cone with a
    normal force of at least min_normal [N] (by bisection: the set is convex, the plan
    in it)."""
    direction = B @ rng.standard_normal(B.shape[1])
    direction = (direction / np.linalg.norm(direction)).reshape(-1, 3)
    normals, friction = contacts.normals, contacts.friction

    def inside(t):
        forces = plan_forces_ + t * direction
        normal = np.einsum("ij,ij->i", normals, forces)
        tangential = np.linalg.norm(forces - normal[:, None] * normals, axis=1)
        return bool(np.all(normal >= min_normal) and np.all(tangential <= friction * normal))

    low, high = 0.0, spread * float(np.linalg.norm(plan_forces_))
    if not inside(high):
        for _ in range(50):
            middle = 0.5 * (low + high)
            low, high = (middle, high) if inside(middle) else (low, middle)
        high = low
    return plan_forces_ + rng.uniform(0.0, high) * direction


def _finger_readings(rng, normal_forces, sensor) -> np.ndarray:
    """compare_estimators' readings (k,) [N] of fingers whose true normal forces are
    normal_forces (k,) [N], one fresh sample of the error model at the levels of `sensor`
    (TactileSensorParams): each load shared by TAXELS_PER_CONTACT taxels."""
    from geodex_drake.sensing import (NUM_DRAWS_PER_TAXEL, ErrorModelSettings,
                                      apply_error_model, finger_biases,
                                      map_taxel_parameter_draws, offset_finger_readings,
                                      touching_taxels)

    k = len(normal_forces)
    shares = rng.dirichlet(np.full(TAXELS_PER_CONTACT, 2.0), size=k)
    ideal = np.maximum(normal_forces, 0.0)[:, None] * shares
    settings = ErrorModelSettings(
        threshold=sensor.enable_threshold, hysteresis=sensor.enable_hysteresis,
        force_error=sensor.enable_force_error, noise=sensor.enable_noise,
        saturation=sensor.enable_saturation, saturation_level=sensor.saturation,
        hysteresis_decay_time=sensor.hysteresis_decay_time)
    parameters = map_taxel_parameter_draws(
        rng.uniform(size=(NUM_DRAWS_PER_TAXEL,) + ideal.shape),
        threshold_range=sensor.activation_threshold_range,
        hysteresis_range=sensor.hysteresis_range, force_error_range=sensor.force_error_range,
        noise_std_range=sensor.noise_std_range)
    taxels, _ = apply_error_model(ideal, rng.uniform(size=ideal.shape), np.zeros_like(ideal),
                                  parameters, rng.standard_normal(ideal.shape), sensor.period,
                                  settings)
    offsets = finger_biases(rng.uniform(size=(2, k)), sensor.finger_bias_range)
    offsets = offsets + sensor.finger_noise_std * rng.standard_normal(k)
    loaded = touching_taxels(taxels, parameters, settings).any(axis=1)
    taxels = offset_finger_readings(taxels, offsets, loaded,
                                    sensor.saturation if sensor.enable_saturation else None)
    return taxels.sum(axis=1)


def compare_contact_uncertainty(*, grasps: int = 500, seed: int = 0, position: float = 0.002,
                                normal: float = math.radians(5.0), size: float = 0.04) -> dict:
    """What planning for contact uncertainty (issue 16) costs: the total normal force of
    the plan robust to `position` [m] and `normal` [rad] against the plain plan, on seeded
    random grasps (3-5 fingers on spheres, cylinders and boxes of half-size `size` [m], the
    Table II object and planner, COM offset up to 0.3 of the size, gravity tilted up to
    0.6 rad). On the sphere and the cylinder a position error turns the normal by up to
    position / size (their curvature); on a box's face it does not.

    Returns (JSON-ready): the ratio's median, p95, p99 and max over the grasps both plan
    (the largest come from grasps near the edge of feasibility);
    counts of grasps both plan (planned), that only the plain plan holds (uncertain_only
    _infeasible) and that neither holds or whose contacts are degenerate (skipped); the
    median largest torque a position error leaves (`ContactUncertainty.torque_bound`)
    [N*m] against the weight times the size; and the median time a plan [us], each way.
    """
    if int(grasps) != grasps or grasps < 1:
        raise ValueError(f"grasps must be an integer >= 1, got {grasps!r}")
    rng = np.random.default_rng(seed)
    ratios, torques, counts = [], [], dict(planned=0, uncertain_only_infeasible=0, skipped=0)
    seconds = {"plain": [], "uncertain": []}
    for _ in range(int(grasps)):
        shape = SHAPES[int(rng.integers(len(SHAPES)))]
        contacts = random_grasp(rng, num_fingers=int(rng.integers(3, 6)), shape=shape,
                                size=size, com_offset=0.3, gravity_tilt=0.6, **TABLE2_OBJECT)
        uncertainty = ContactUncertainty(position=position, normal=normal,
                                         curvature=0.0 if shape == "box" else 1.0 / size)
        plans = {}
        for name, value in (("plain", None), ("uncertain", uncertainty)):
            start = time.perf_counter()
            try:
                plans[name] = plan_forces(contacts, contact_uncertainty=value, **TABLE2_PLANNER)
            except (PlanningError, DegenerateContactsError):
                plans[name] = None
            seconds[name].append(time.perf_counter() - start)
        if plans["plain"] is None:
            counts["skipped"] += 1
        elif plans["uncertain"] is None:
            counts["uncertain_only_infeasible"] += 1
        else:
            counts["planned"] += 1
            ratios.append(plans["uncertain"].total_normal_force
                          / plans["plain"].total_normal_force)
            torques.append(float(uncertainty.torque_bound(contacts, plans["uncertain"].forces)))
    weight_size = TABLE2_OBJECT["mass"] * 9.81 * size
    ratios = np.array(ratios) if ratios else np.full(1, np.nan)
    return {"benchmark": "contact_uncertainty", "grasps": int(grasps), "seed": seed,
            "position_m": position, "normal_rad": normal, "size_m": size, **counts,
            "cost_ratio_median": float(np.median(ratios)),
            "cost_ratio_p95": float(np.percentile(ratios, 95)),
            "cost_ratio_p99": float(np.percentile(ratios, 99)),
            "cost_ratio_max": float(np.max(ratios)),
            "torque_bound_median_Nm": float(np.median(torques)) if torques else math.nan,
            "weight_times_size_Nm": weight_size,
            "plan_us_median": {name: 1e6 * statistics.median(s) for name, s in seconds.items()}}
