"""``geodex-drake bench planning|sim|estimators``: the benchmarks of geodex_drake.experiments.bench, as a
table for people and, with --json, the figures for machines; what is being done is said on
stderr as it goes (--quiet: not)."""

import argparse
import json
import math

from geodex_drake.experiments.bench import (CLIP_FRACTION, PAPER_TABLE2, compare_estimators, time_planning,
                                time_simulation)
from geodex_drake.commands.options import (check_output_file, integer_at_least, positive_float,
                                           seed)
from geodex_drake.station.scenario import overrides_from_assignments


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="benchmark", required=True, metavar="BENCHMARK")
    planning = sub.add_parser("planning", help="SOCP vs geometric planning (paper Table II)")
    planning.add_argument("--steps", type=integer_at_least(1), nargs="+", default=[100, 300],
                          help="trajectory lengths to time (default: 100 300)")
    planning.add_argument("--repeats", type=integer_at_least(1), default=5,
                          help="interleaved repeats per method; the median is reported")
    planning.add_argument("--json", metavar="FILE", help="write the figures to FILE as JSON")
    planning.add_argument("--scaling-contacts", type=integer_at_least(2), nargs="*",
                          default=[2, 3, 4, 5, 6, 8, 12, 16],
                          help="contact counts of the scaling table, at 300 steps "
                               "(default: 2 3 4 5 6 8 12 16; none to skip)")
    planning.add_argument("--scaling-steps", type=integer_at_least(1), nargs="*",
                          default=[100, 300, 1000, 3000],
                          help="step counts of the scaling table, 3 contacts "
                               "(default: 100 300 1000 3000; none to skip)")
    _add_quiet_argument(planning)
    sim = sub.add_parser("sim", help="simulation speed of a scenario, split by system")
    sim.add_argument("scenario", help="a scenario name (see `geodex-drake scenarios`)")
    sim.add_argument("--duration", type=positive_float,
                     help="simulated time [s] (default: the scenario's)")
    sim.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scenario field, e.g. fingertip_contact.model=point")
    sim.add_argument("--json", metavar="FILE", help="write the figures to FILE as JSON")
    _add_quiet_argument(sim)
    estimators = sub.add_parser(
        "estimators", help="estimation errors, nominal and with a saturated finger (issue 16)")
    estimators.add_argument("--grasps", type=integer_at_least(1), default=500,
                            help="seeded random 3-5 finger grasps (default: 500)")
    estimators.add_argument("--seed", type=seed, default=0, help="random seed (default: 0)")
    estimators.add_argument("--prior", choices=("plan", "none"), default="plan",
                            help="every method's prior: the plan (the closed loop's, default) "
                                 "or none (the paper's eq. 5)")
    estimators.add_argument("--spread", type=_non_negative_float, default=0.5,
                            help="how far the true forces stray from the plan, a fraction of "
                                 "its norm (default: 0.5; 0: the plan)")
    estimators.add_argument("--min-force", type=_non_negative_float, default=0.5,
                            help="the planner's minimum normal force [N] (default: 0.5, "
                                 "Table II)")
    estimators.add_argument("--clip-fraction", type=_fraction, nargs=2, metavar=("LOW", "HIGH"),
                            default=list(CLIP_FRACTION),
                            help="the saturated case's flagged finger reads at most a fraction "
                                 "of its load drawn uniformly in [LOW, HIGH] (default: "
                                 f"{CLIP_FRACTION[0]:g} {CLIP_FRACTION[1]:g}; 0 0: a dead "
                                 "finger)")
    estimators.add_argument("--json", metavar="FILE", help="write the figures to FILE as JSON")
    _add_quiet_argument(estimators)


def _non_negative_float(text: str) -> float:
    """An argparse type: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def _fraction(text: str) -> float:
    """An argparse type: a number in [0, 1)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must be a number in [0, 1), got {text!r}")
    return value


def _add_quiet_argument(parser) -> None:
    parser.add_argument("--quiet", action="store_true",
                        help="no progress lines on stderr (the table and --json are the same)")


def run(args) -> int:
    if args.json:
        check_output_file(args.json, "--json")
    if args.benchmark == "planning":
        report = time_planning(steps=args.steps, repeats=args.repeats,
                               scaling_contacts=args.scaling_contacts,
                               scaling_steps=args.scaling_steps, progress=not args.quiet)
        _print_planning(report)
    elif args.benchmark == "estimators":
        report = compare_estimators(grasps=args.grasps, seed=args.seed, prior=args.prior,
                                    spread=args.spread, min_force=args.min_force,
                                    clip_fraction=tuple(args.clip_fraction),
                                    progress=not args.quiet)
        _print_estimators(report)
    else:
        report = time_simulation(args.scenario, duration=args.duration,
                                 overrides=overrides_from_assignments(args.set),
                                 progress=not args.quiet)
        _print_simulation(report)
    if args.json:
        with open(args.json, "w") as file:
            json.dump(report, file, indent=2)
        print(f"wrote {args.json}")
    return 0


def _print_simulation(report) -> None:
    print(f"{report['scenario']}: {report['duration_s']:.1f} s simulated in "
          f"{report['wall_s']:.1f} s = {report['real_time_factor']:.2f}x real time "
          f"(drake {report['drake']})")
    if report["overrides"]:
        print("with " + ", ".join(f"{key}={value}" for key, value in report["overrides"].items()))
    print(f"taxels that read: {report['taxels_read']} of the fingertips' {report['taxels']} "
          f"(at most {report['taxels_read_at_once']} at once)")
    print("share of the wall time (profiled run):")
    for name, share in sorted(report["share"].items(), key=lambda item: -item[1]):
        print(f"  {name:<24} {100 * share:5.1f} %")


def _print_planning(report) -> None:
    print(f"Table II: replanning a 3-finger grasp along a moving contact configuration "
          f"(median of {report['repeats']}, drake {report['drake']})")
    print(f"{'steps':>6} {'SOCP':>10} {'geometric':>10} {'speed-up':>9} {'list':>10} "
          f"{'speed-up':>9} {'per-step':>10} {'speed-up':>9} {'uncertain':>10} {'speed-up':>9}"
          f"   {'paper: SOCP / geometric':>24}")
    for steps, row in report["steps"].items():
        paper = PAPER_TABLE2.get(int(steps))
        paper_text = f"{paper[0]:.2f} s / {paper[1]:.2f} s" if paper else "-"
        print(f"{steps:>6} {row['socp_s']:>8.4f} s {row['geometric_s']:>8.5f} s "
              f"{row['ratio']:>8.1f}x {row['geometric_list_s']:>8.4f} s {row['ratio_list']:>8.1f}x "
              f"{row['geometric_per_step_s']:>8.4f} s "
              f"{row['ratio_per_step']:>8.1f}x {row['geometric_uncertain_s']:>8.5f} s "
              f"{row['ratio_uncertain']:>8.1f}x   {paper_text:>24}")
    print("SOCP: Drake MathematicalProgram + Clarabel, rebuilt every step. geometric: the "
          "trajectory planner\n(plan_trajectory_arrays: all steps at once, warm starts checked "
          "in batch, plans as arrays);\nlist: plan_trajectory (a list of Plans); per-step: "
          "plan_forces in a loop; uncertain: geometric, robust to contact uncertainty\n"
          "(+-2 mm, +-5 deg on the 3 cm cylinder) as well.")
    single = report.get("single_plan")
    if single:
        print(f"one plan ({single['configuration']}): SOCP {single['socp_us']:.0f} us, "
              f"plan_forces {single['geometric_us']:.0f} us ({single['ratio']:.1f}x), "
              f"warm-started from its own rows {single['geometric_warm_start_us']:.0f} us "
              f"({single['ratio_warm_start']:.1f}x)")
    print(f"estimator (eq. 5, precomputed per contact configuration): "
          f"{report['estimator_us']:.2f} us a call; "
          f"{report['estimator_with_setup_us']:.1f} us with the set-up")
    scaling = report.get("scaling", {})
    for title, key in (("contacts (300 steps)", "contacts_at_300_steps"),
                       ("steps (3 contacts)", "steps_with_3_contacts")):
        rows = scaling.get(key)
        if not rows:
            continue
        print(f"scaling in {title}:")
        print(f"{'contacts':>9} {'steps':>6} {'SOCP':>10} {'geometric':>10} {'us/step':>8} "
              f"{'speed-up':>9}")
        for row in rows.values():
            print(f"{row['contacts']:>9} {row['steps']:>6} {row['socp_s']:>8.4f} s "
                  f"{row['geometric_s']:>8.5f} s {row['geometric_us_per_step']:>8.2f} "
                  f"{row['ratio']:>8.1f}x")


def _print_estimators(report) -> None:
    low, high = (round(100 * f) for f in report["clip_fraction"])
    print(f"Estimators on {report['grasps']} seeded random 3-5 finger grasps (seed "
          f"{report['seed']}), the paper's reading errors, prior: {report['prior']}, true "
          f"forces up to {report['spread']:g} x ||plan|| from the plan "
          f"(min force {report['min_force_N']:g} N)")
    print(f"per-finger error |f_est,i - f_true,i| [N]   {'median':>8} {'p95':>8}")
    titles = {"nominal": "nominal",
              "saturated": f"saturated (one finger read at most {low}-{high}% of its load, "
                           f"flagged)"}
    for case, rows in report["cases"].items():
        print(f"  {titles.get(case, case)}:")
        for method, row in rows.items():
            print(f"    {method:<38} {row['median_N']:>8.3f} {row['p95_N']:>8.3f}")
    print("  the flagged finger alone (saturated):")
    for method, row in report["flagged_finger"].items():
        print(f"    {method:<38} {row['median_N']:>8.3f} {row['p95_N']:>8.3f}")
    acceptance = report["acceptance"]
    print(f"saturation_aware / projection, p95: saturated "
          f"{acceptance['saturated_p95_ratio']:.3f} (goal {acceptance['saturated_goal']}: "
          f"{'met' if acceptance['saturated_met'] else 'NOT met'}), nominal "
          f"{acceptance['nominal_p95_ratio']:.3f} (goal {acceptance['nominal_goal']}: "
          f"{'met' if acceptance['nominal_met'] else 'NOT met'})")
    timing = report["estimate_us"]["saturated"]
    print("time a call, saturated case: " + ", ".join(
        f"{method} {us:.0f} us" for method, us in timing.items()))
