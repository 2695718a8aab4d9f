"""What several subcommands share: argument types that name the flag and its value on bad
input (argparse prints "argument --flag: ..."), the output-path checks made before any
simulation, the scenario file option, and the Meshcat host option."""

import argparse
import logging
import math
import sys
import tempfile
from pathlib import Path

from geodex_drake.station.scenario import check_seed, scenario_file, scenario_names


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def integer_at_least(minimum: int):
    """An argparse type: an integer >= minimum."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}")
        return value
    parse.__name__ = f"integer_at_least_{minimum}"
    return parse


def seed(text: str) -> int:
    """An argparse type: a random seed, an integer in [0, 2**32)."""
    try:
        value = int(text)
        check_seed(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 2**32), "
                                         f"got {text!r}") from None
    return value


def check_output_file(path, flag: str) -> None:
    """Raises ValueError naming `flag` unless a file can be written at `path`: its folder
    exists and we may create the file there (or append to it, if it exists). Tried, not
    guessed from permission bits: nothing that was not there stays."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{flag} {path}: is a folder, not a file")
    if not path.parent.is_dir():
        raise ValueError(f"{flag} {path}: folder {path.parent} does not exist")
    existed = path.exists()
    try:
        with path.open("a"):
            pass
    except OSError as error:
        raise ValueError(f"{flag} {path}: cannot write it ({error.strerror})") from None
    if not existed:
        path.unlink()


def add_scenario_file_argument(parser, *aliases: str) -> None:
    """--scenario-file FILE (and `aliases`): a YAML file of scenarios in the packaged file's
    format (docs/scenarios.md) to take the scenario from."""
    parser.add_argument("--scenario-file", *aliases, dest="scenario_file", metavar="FILE",
                        help=f"a YAML file of scenarios of your own, in the format of the "
                             f"packaged {scenario_file().name} (docs/scenarios.md; default: "
                             f"the packaged one)")


def scenario_file_of(args) -> str | None:
    """args.scenario_file, checked before anything runs: None (the packaged scenarios) or
    the file's absolute path. Raises ValueError naming --scenario-file if it is missing or
    not a mapping of scenarios in YAML."""
    if args.scenario_file is None:
        return None
    path = Path(args.scenario_file)
    if not path.is_file():
        what = "is a folder, not a file" if path.is_dir() else "no such file"
        raise ValueError(f"--scenario-file {args.scenario_file}: {what}")
    try:
        scenario_names(path)
    except ValueError as error:
        raise ValueError(f"--scenario-file {args.scenario_file}: {error}") from None
    return str(path.resolve())


def CheckScenarioModels(scenario) -> None:
    """Parses the models of `scenario`'s directives into a plant of its own, so that a file
    that is missing or does not parse (a file:// URL to a wrong folder, a typo in an SDF)
    is a ValueError naming the scenario and Drake's message, before anything is planned or
    simulated (Drake's parser raises RuntimeError, which would end in a traceback)."""
    from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
    from pydrake.systems.framework import DiagramBuilder

    from geodex_drake.models import AddGeodexPlant

    _, _, parser = AddGeodexPlant(DiagramBuilder(), plant_config=scenario.plant_config)
    try:
        ProcessModelDirectives(ModelDirectives(directives=scenario.directives),
                               parser.plant(), parser)
    except RuntimeError as error:
        raise ValueError(f"scenario {scenario.name!r}: its models do not load: "
                         f"{error}") from None


def check_output_folder(path, flag: str) -> None:
    """Raises ValueError naming `flag` unless files can be written in the folder `path`,
    or in the nearest folder above it that exists (the missing ones are made later)."""
    path = Path(path)
    existing = next(p for p in [path, *path.absolute().parents] if p.exists())
    if not existing.is_dir():
        raise ValueError(f"{flag} {path}: {existing} is not a folder")
    try:
        tempfile.TemporaryFile(dir=existing).close()
    except OSError as error:
        raise ValueError(f"{flag} {path}: cannot write in {existing} ({error.strerror})") from None


def add_meshcat_host_argument(parser) -> None:
    parser.add_argument("--meshcat-host", metavar="HOST",
                        help="the interface Meshcat listens on (default: localhost only); "
                             "another, e.g. '*' for every interface, lets anyone who can reach "
                             "this machine see and change the scene (a warning says so)")


def start_meshcat(args, *, show: bool = False):
    """A Meshcat on --meshcat-host (default localhost): StartLocalMeshcat.

    show: the user is to open it (--meshcat): its address is printed on stderr. Otherwise
    the server only records (--html; Drake records through a server) and nothing is said
    about it: Drake's own "Meshcat listening for connections at URL" line (an INFO
    message of the "drake" logger) is held back while it starts. The warning that an
    exposed host (--meshcat-host) is reachable by others is printed either way."""
    from geodex_drake.visualization import StartLocalMeshcat

    host = "localhost" if args.meshcat_host is None else args.meshcat_host
    drake_logger = logging.getLogger("drake")
    level = drake_logger.level
    drake_logger.setLevel(max(logging.WARNING, drake_logger.getEffectiveLevel()))
    try:
        meshcat = StartLocalMeshcat(host)
    except ValueError as error:
        raise ValueError(f"--meshcat-host {host!r}: {error}") from None
    finally:
        drake_logger.setLevel(level)
    if show:
        sys.stderr.write(f"Meshcat: {meshcat.web_url()} (open it to watch the run; the "
                         f"server ends with the command)\n")
        sys.stderr.flush()
    return meshcat


def add_sensor_argument(parser) -> None:
    """--sensor NAME: the scenario field `sensor`, a named error level of the tactile
    sensor (geodex_drake.systems.tactile_params.SENSOR_PRESETS)."""
    from geodex_drake.systems.tactile_params import SENSOR_PRESETS
    parser.add_argument("--sensor", choices=tuple(SENSOR_PRESETS),
                        help="the sensor's error level: ideal (none), hardware (the "
                             "characterisation of paper IV-A), paper (its simulation: a "
                             "per-fingertip bias of up to 0.5 N on top), saturating (paper, "
                             "and the thumb's total reading saturates at 2 N with 4 of its "
                             "42 taxels dead: the paper's failures); default: the "
                             "scenario's (hardware)")


def add_lcm_url_arguments(parser) -> None:
    """--lcm-url URL and --allow-remote: the LCM bus of `hardware-sim` and `controller`."""
    from geodex_drake.station.hardware import DEFAULT_LCM_URL
    parser.add_argument("--lcm-url", default=DEFAULT_LCM_URL, metavar="URL",
                        help=f"the LCM bus (default {DEFAULT_LCM_URL}: multicast with ttl 0, "
                             f"nothing leaves this machine; memq:// or udpm:// with ttl=0)")
    parser.add_argument("--allow-remote", action="store_true",
                        help="accept an --lcm-url whose messages may leave this machine "
                             "(udpm with ttl > 0): anyone on the network can then read and "
                             "send the robot's messages (a warning says so)")


def add_torque_caps_argument(parser) -> None:
    """--torque-caps allegro|model: the hand's feed-forward torque caps of `hardware-sim` and
    `controller` (station.hardware.TORQUE_CAPS), which both must be given alike."""
    from geodex_drake.station.hardware import TORQUE_CAPS
    parser.add_argument("--torque-caps", choices=TORQUE_CAPS, default="allegro",
                        help="the hand's feed-forward torque caps, the same on both sides: "
                             "allegro (the real hand's, the default) or model (the simulated "
                             "model's effort limits, those of `run`'s hand)")


def lcm_url_of(args) -> str:
    """args.lcm_url, checked (station.hardware.check_local_lcm_url): a ValueError naming
    --lcm-url unless it keeps the messages on this machine or --allow-remote is given;
    with --allow-remote, a URL that does not is accepted with a warning on stderr."""
    from geodex_drake.station.hardware import check_local_lcm_url
    try:
        return check_local_lcm_url(args.lcm_url)
    except ValueError as error:
        if not args.allow_remote:
            raise ValueError(f"--lcm-url {args.lcm_url!r}: {error} (--allow-remote accepts "
                             f"a URL whose messages leave this machine)") from None
    try:
        url = check_local_lcm_url(args.lcm_url, allow_remote=True)
    except ValueError as error:
        raise ValueError(f"--lcm-url {args.lcm_url!r}: {error}") from None
    sys.stderr.write(f"warning: --lcm-url {url}: its messages may leave this machine; anyone "
                     f"who receives them can read and command the robot\n")
    sys.stderr.flush()
    return url
