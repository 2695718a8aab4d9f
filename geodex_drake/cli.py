"""The ``geodex-drake`` command line.

Each subcommand is a module of geodex_drake.commands that defines
``add_arguments(parser)`` and ``run(args) -> int``; this file only dispatches.
"""

import argparse
import importlib
import shlex
import sys

_SUBCOMMANDS = {
    "run": ("geodex_drake.commands.run", "simulate a scenario (an experiment of the paper)"),
    "scenarios": ("geodex_drake.commands.scenarios", "list the scenarios"),
    "trials": ("geodex_drake.commands.trials", "repeated trials: success rates (Table III)"),
    "bench": ("geodex_drake.commands.bench", "benchmarks with JSON output"),
    "show-model": ("geodex_drake.commands.show_model",
                   "write a Meshcat picture of the hand on the arm over the table"),
    "hardware-sim": ("geodex_drake.commands.hardware_sim",
                     "simulate the robot on an LCM bus, for a `controller` process"),
    "controller": ("geodex_drake.commands.controller",
                   "run the controller against a robot on an LCM bus (`hardware-sim`'s)"),
}


class _Parser(argparse.ArgumentParser):
    """Errors are one line, "geodex-drake COMMAND: error: ...", exit status 2 (argparse's
    own, without the usage text: --help shows it). The subcommands' parsers are of this
    class too (add_subparsers makes them of the parent's class)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())}\n")


def main(argv=None) -> int:
    """Runs the command line; bad input exits with status 2 and one line naming the
    argument or the scenario key, and its value."""
    parser = _Parser(
        prog="geodex-drake",
        description="GeoDEx tactile force estimation, planning and control in Drake.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module_name, help_text) in _SUBCOMMANDS.items():
        module = importlib.import_module(module_name)
        sub_parser = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(sub_parser)
        sub_parser.set_defaults(run=module.run, parser=sub_parser)
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    args.command_line = shlex.join(["geodex-drake", *argv])  # recorded by `trials`
    try:
        return int(args.run(args) or 0)
    except (ValueError, FileNotFoundError) as error:  # bad input: say what, no traceback
        args.parser.error(error)


if __name__ == "__main__":
    sys.exit(main())
