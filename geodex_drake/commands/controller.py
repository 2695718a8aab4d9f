"""``geodex-drake controller SCENARIO``: run the controller of a scenario against a robot
on an LCM bus (``geodex-drake hardware-sim``'s, or a robot's), and print what it did."""

import json
import sys

from geodex_drake.commands.options import (CheckScenarioModels, add_lcm_url_arguments,
                                           add_scenario_file_argument, add_torque_caps_argument,
                                           lcm_url_of, positive_float, scenario_file_of)
from geodex_drake.experiments.hardware import NoAnswerError, RunController
from geodex_drake.station.scenario import LoadScenario, overrides_from_assignments
from geodex_drake.systems.common import FEEDBACK


def add_arguments(parser) -> None:
    parser.add_argument("scenario", help="a scenario name (see `geodex-drake scenarios`, "
                                         "with --scenario-file for a file's)")
    add_scenario_file_argument(parser)
    parser.add_argument("--feedback", choices=FEEDBACK,
                        help="the force fed back (default: the scenario's)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario field, e.g. planner.min_force=1.0")
    add_lcm_url_arguments(parser)
    parser.add_argument("--duration", type=positive_float,
                        help="how long the controller runs once the robot answered [s] "
                             "(default: the scenario's duration + 1 s, to outlast the robot)")
    parser.add_argument("--wait", type=positive_float, default=120.0, metavar="SECONDS",
                        help="how long to wait for the robot's first messages (wall clock; "
                             "default 120)")
    parser.add_argument("--realtime-rate", type=positive_float, default=None, metavar="R",
                        help="pace its clock at R seconds per wall-clock second (the robot "
                             "must keep R too); default: follow the robot's clock, the time "
                             "stamped on its hand status, so that the clocks keep together "
                             "whatever either machine's speed")
    add_torque_caps_argument(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress line")


def run(args) -> int:
    filename = scenario_file_of(args)
    url = lcm_url_of(args)
    overrides = overrides_from_assignments(args.set)
    if args.feedback is not None:
        overrides["feedback"] = args.feedback
    scenario = LoadScenario(scenario_name=args.scenario, filename=filename, overrides=overrides)
    CheckScenarioModels(scenario)
    try:
        summary = RunController(scenario, lcm_url=url, wait_timeout=args.wait,
                                duration=args.duration, realtime_rate=args.realtime_rate,
                                progress=not args.quiet,
                                allow_remote=args.allow_remote, torque_caps=args.torque_caps)
    except NoAnswerError as error:  # nobody on the bus: say so, no traceback
        sys.stderr.write(f"{args.parser.prog}: error: {error}\n")
        return 1
    print(f"{scenario.name} controller:")
    for key, value in summary.items():
        print(f"  {key}: {json.dumps(value)}")
    return 0
