"""``geodex-drake hardware-sim SCENARIO``: simulate the robot of a scenario on an LCM bus,
for a controller in another process (``geodex-drake controller``), then print the run's
summary as ``run`` does and write its metrics, with the bus's figures, on request."""

import json
import sys
from pathlib import Path

from geodex_drake.commands.options import (CheckScenarioModels, add_lcm_url_arguments,
                                           add_scenario_file_argument, add_sensor_argument,
                                           add_torque_caps_argument, check_output_file,
                                           lcm_url_of, positive_float, scenario_file_of, seed)
from geodex_drake.experiments.hardware import NoAnswerError, RunHardwareSim
from geodex_drake.experiments.summary import format_summary
from geodex_drake.station.scenario import LoadScenario, overrides_from_assignments


def timeout_or_none(text: str) -> float | None:
    """An argparse type: a finite number > 0 [s], or "none" (never)."""
    return None if text.strip().lower() == "none" else positive_float(text)


def add_arguments(parser) -> None:
    parser.add_argument("scenario", help="a scenario name (see `geodex-drake scenarios`, "
                                         "with --scenario-file for a file's)")
    add_scenario_file_argument(parser)
    parser.add_argument("--duration", type=positive_float, help="simulated time [s]")
    parser.add_argument("--seed", type=seed, help="the random seed (sensor errors), in "
                                                  "[0, 2**32)")
    add_sensor_argument(parser)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario field, e.g. planner.min_force=1.0 (the "
                             "controller's own settings are the controller's)")
    parser.add_argument("--json", metavar="FILE",
                        help="write the metrics as JSON, as `run --json` does, with the "
                             "bus's figures under \"hardware\"")
    add_lcm_url_arguments(parser)
    parser.add_argument("--wait", type=positive_float, default=120.0, metavar="SECONDS",
                        help="how long to wait for the controller's first command "
                             "(wall clock; default 120)")
    parser.add_argument("--realtime-rate", type=positive_float, default=1.0, metavar="R",
                        help="simulated seconds per wall-clock second (default 1)")
    parser.add_argument("--hand-timeout", type=timeout_or_none, default=0.1, metavar="S|none",
                        help="the hand driver drops its feed-forward torque and holds its "
                             "position when no command came for S seconds (default 0.1; "
                             "none: never)")
    add_torque_caps_argument(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress line")


def run(args) -> int:
    filename = scenario_file_of(args)
    url = lcm_url_of(args)
    if args.json is not None:
        check_output_file(args.json, "--json")
    overrides = overrides_from_assignments(args.set)
    for key, value in (("duration", args.duration), ("sensor", args.sensor),
                       ("random_seed", args.seed)):
        if value is not None:
            overrides[key] = value
    scenario = LoadScenario(scenario_name=args.scenario, filename=filename, overrides=overrides)
    CheckScenarioModels(scenario)
    try:
        result = RunHardwareSim(scenario, lcm_url=url, wait_timeout=args.wait,
                                realtime_rate=args.realtime_rate, progress=not args.quiet,
                                hand_timeout=args.hand_timeout, allow_remote=args.allow_remote,
                                torque_caps=args.torque_caps)
    except NoAnswerError as error:  # nobody on the bus: say so, no traceback
        sys.stderr.write(f"{args.parser.prog}: error: {error}\n")
        return 1
    print(format_summary([result]))
    if args.json:
        Path(args.json).write_text(json.dumps(result.record(), indent=2))
        print(f"wrote {args.json}")
    return 0
