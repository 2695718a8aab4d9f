"""``geodex-drake scenarios``: the scenarios, one line each."""

from geodex_drake.commands.options import add_scenario_file_argument, scenario_file_of
from geodex_drake.station.scenario import scenario_names


def add_arguments(parser) -> None:
    add_scenario_file_argument(parser, "--file")


def run(args) -> int:
    names = scenario_names(scenario_file_of(args))
    if not names:
        raise ValueError(f"--scenario-file {args.scenario_file}: holds no scenario (names "
                         f"starting with _ are not scenarios)")
    width = max(map(len, names))
    for name, description in names.items():
        print(f"{name:<{width}}  {description}")
    return 0
