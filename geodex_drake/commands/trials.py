"""``geodex-drake trials SCENARIO --n N``: N trials per feedback signal, each with its own
seed (sensor errors and a perturbed grasp), in parallel processes or on dask; prints the
success rates with 95% Wilson intervals and the force errors (the paper's Table III) and
streams the records to --json, resuming from it. See geodex_drake.experiments.trials."""

import sys
from pathlib import Path

from geodex_drake.commands.options import (CheckScenarioModels, add_scenario_file_argument,
                                           add_sensor_argument,
                                           check_output_file, check_output_folder,
                                           integer_at_least, positive_float,
                                           scenario_file_of, seed)
from geodex_drake.station.scenario import LoadScenario, overrides_from_assignments
from geodex_drake.systems.common import COMPARED_FEEDBACK, FEEDBACK
from geodex_drake.experiments.trials import BACKENDS, format_trials_summary, run_trials


def add_arguments(parser) -> None:
    parser.add_argument("scenario", help="a scenario name (see `geodex-drake scenarios`, "
                                         "with --scenario-file for a file's)")
    add_scenario_file_argument(parser)
    parser.add_argument("--n", type=integer_at_least(1), required=True,
                        help="trials per feedback signal")
    parser.add_argument("--feedback", nargs="+", choices=FEEDBACK, default=list(COMPARED_FEEDBACK),
                        help="the feedback signals compared (default: estimated raw)")
    parser.add_argument("--workers", type=integer_at_least(1),
                        help="parallel processes (default: the number of cores); 1 runs the "
                             "trials in this process")
    parser.add_argument("--seed", type=seed, default=0,
                        help="trial i uses random seed SEED + i, in [0, 2**32) (default 0)")
    parser.add_argument("--json", metavar="FILE",
                        help="stream the records here; an existing file's trials are not "
                             "run again")
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="local processes, or dask.distributed (pip install "
                             "'geodex-drake[dask]')")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="with --backend dask: a running dask scheduler's address "
                             "(default: a LocalCluster of --workers processes)")
    parser.add_argument("--duration", type=positive_float,
                        help="simulated time per trial [s]")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario field, e.g. planner.min_force=1.0")
    add_sensor_argument(parser)
    parser.add_argument("--report", metavar="DIR",
                        help="write the tables (Markdown, CSV) and figures (PNG) here: Table "
                             "III of every trials run reported into DIR, force traces, pivot "
                             "angles, Table II, the estimator comparison; and DIR/index.html, "
                             "all of them in one page (figures inline, opens offline)")
    parser.add_argument("--quiet", action="store_true", help="no progress line")


def run(args) -> int:
    filename = scenario_file_of(args)
    overrides = overrides_from_assignments(args.set)
    if args.duration is not None:
        overrides["duration"] = args.duration
    if args.sensor is not None:
        overrides["sensor"] = args.sensor
    if args.json:
        check_output_file(args.json, "--json")
    if args.report:
        check_output_folder(args.report, "--report")
    CheckScenarioModels(LoadScenario(scenario_name=args.scenario, filename=filename,
                                     overrides=overrides))
    try:
        document = run_trials(args.scenario, n=args.n, feedbacks=args.feedback,
                              seed=args.seed, overrides=overrides, backend=args.backend,
                              workers=args.workers, scheduler=args.scheduler,
                              json_path=args.json, progress=not args.quiet,
                              command=getattr(args, "command_line", None),
                              scenario_file=filename)
    except KeyboardInterrupt:
        kept = (f"the finished trials are in {args.json}; the same command resumes"
                if args.json else "nothing kept (no --json)")
        sys.stderr.write(f"geodex-drake trials: interrupted; {kept}\n")
        return 130
    print(format_trials_summary(document))
    if args.report:
        from geodex_drake.experiments.report import write_report
        paths = write_report(document, args.report, progress=not args.quiet)
        print(f"report: wrote {len(paths)} files to {args.report}; all of it in one page: "
              f"{Path(args.report) / 'index.html'}")
    return 0
