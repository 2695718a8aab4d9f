"""``geodex-drake run SCENARIO``: simulate a scenario, print its summary, and write
the recording, the plot and the metrics on request."""

import json
from pathlib import Path

from geodex_drake.commands.options import (CheckScenarioModels, add_meshcat_host_argument,
                                           add_scenario_file_argument, add_sensor_argument,
                                           check_output_file, positive_float,
                                           scenario_file_of, seed, start_meshcat)
from geodex_drake.experiments.run import RunExperiment
from geodex_drake.experiments.summary import format_summary
from geodex_drake.station.scenario import LoadScenario, overrides_from_assignments
from geodex_drake.systems.common import FEEDBACK

_SEVERAL = ("with several --feedback, one file per run, named FILE with _FEEDBACK before its "
            "suffix")


def add_arguments(parser) -> None:
    parser.add_argument("scenario", help="a scenario name (see `geodex-drake scenarios`, "
                                         "with --scenario-file for a file's)")
    add_scenario_file_argument(parser)
    parser.add_argument("--feedback", nargs="+", choices=FEEDBACK,
                        help="the force fed back to the controller; several run one after "
                             "the other and are summarised side by side")
    parser.add_argument("--duration", type=positive_float, help="simulated time [s]")
    parser.add_argument("--seed", type=seed, help="the random seed (sensor errors), in "
                                                  "[0, 2**32)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario field, e.g. planner.min_force=1.0")
    add_sensor_argument(parser)
    parser.add_argument("--meshcat", action="store_true",
                        help="show the run live in Meshcat: a page on this machine whose "
                             "address is printed on stderr (the server ends with the command)")
    add_meshcat_host_argument(parser)
    parser.add_argument("--html", metavar="FILE",
                        help="write the Meshcat recording as a self-contained page (a few MB); "
                             f"{_SEVERAL}, e.g. run.html: run_estimated.html, run_raw.html")
    parser.add_argument("--plot", metavar="FILE",
                        help=f"write the force traces as a PNG; {_SEVERAL}, e.g. run.png: "
                             f"run_estimated.png, run_raw.png")
    parser.add_argument("--json", metavar="FILE",
                        help="write the metrics as JSON; with several --feedback, one file "
                             "(no _FEEDBACK in its name) that holds a list, a record per run")
    parser.add_argument("--quiet", action="store_true", help="no progress line")


def _per_run(path, feedback, several):
    """FILE, or FILE with the feedback before its suffix when several runs write it."""
    if path is None or not several:
        return path
    path = Path(path)
    return str(path.with_name(f"{path.stem}_{feedback}{path.suffix}"))


def run(args) -> int:
    if args.meshcat_host is not None and not (args.meshcat or args.html):
        raise ValueError(f"--meshcat-host {args.meshcat_host!r} needs --meshcat or --html")
    filename = scenario_file_of(args)
    overrides = overrides_from_assignments(args.set)
    if args.duration is not None:
        overrides["duration"] = args.duration
    if args.sensor is not None:
        overrides["sensor"] = args.sensor
    if args.seed is not None:
        overrides["random_seed"] = args.seed
    feedbacks = args.feedback or [None]
    several = len(feedbacks) > 1
    # Everything is checked before the first run: the output files (first: they need no
    # scenario), then the scenarios.
    outputs = [("--json", args.json)] + [
        (flag, _per_run(path, feedback, several))
        for flag, path in (("--html", args.html), ("--plot", args.plot)) for feedback in feedbacks]
    for flag, path in outputs:
        if path is not None:
            check_output_file(path, flag)
    scenarios = [LoadScenario(scenario_name=args.scenario, filename=filename, overrides={
        **overrides, **({"feedback": feedback} if feedback else {})}) for feedback in feedbacks]
    CheckScenarioModels(scenarios[0])  # the runs differ in their feedback only
    results, written = [], []
    for feedback, scenario in zip(feedbacks, scenarios):
        html = _per_run(args.html, feedback, several)
        meshcat = start_meshcat(args, show=args.meshcat) if args.meshcat or html else None
        result = RunExperiment(scenario, meshcat=meshcat, progress=not args.quiet, html=html)
        if html:
            written.append(html)
        if args.plot:
            from geodex_drake.experiments.plotting import plot_force_traces
            written.append(plot_force_traces(result, _per_run(args.plot, feedback, several)))
        results.append(result)
    print(format_summary(results))
    if args.json:
        records = [result.record() for result in results]
        Path(args.json).write_text(json.dumps(records[0] if len(records) == 1 else records,
                                              indent=2))
        written.append(args.json)
    for path in written:
        print(f"wrote {path}")
    return 0
