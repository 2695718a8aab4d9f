"""Typed experiment scenarios, loaded from the YAML files in diagrams/.

    scenario = LoadScenario(scenario_name="wrench_grasp", overrides="{feedback: raw}")

A scenario holds everything one run needs: the plant and its models, the grasp (which
fingers touch the object where), the arm's motion, every system's parameters, the
feedback signal, the duration and the seed. `overrides` is YAML (or a dict) merged
over the file's entry, e.g. from the command line's `--set planner.min_force=1.0`.
"""


import dataclasses as dc
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import MultibodyPlantConfig

from geodex_drake._paths import diagrams_dir
from geodex_drake.models import PLANT_CONFIG
from geodex_drake.models.taxels import check_fingers
from geodex_drake.systems.admittance import AdmittanceParams
from geodex_drake.systems.common import FEEDBACK, ObjectParams
from geodex_drake.systems.force_estimator import ForceEstimatorParams
from geodex_drake.systems.force_planner import ForcePlannerParams
from geodex_drake.systems.tactile_sensor import TactileSensorParams

SCENARIO_FILE = "geodex.scenarios.yaml"
# The Scenario fields whose systems drive the grasp's fingers (their `fingers` is derived).
SYSTEMS_WITH_FINGERS = ("estimator", "planner", "admittance")


@dc.dataclass
class GraspSpec:
    """Where the fingers touch the object at the start, in the object frame O.

    fingers: the fingers of the grasp, in FINGERS order. contact_points: p_OC [m], one
    per finger. contact_normals: into the object, in O. squeeze: how far [m] each
    fingertip skin starts inside the object's surface (the initial light contact).
    pad_alignment: the largest angle [rad] between a fingertip's pad normal (+x of its
    fingertip frame) and the contact normal. nominal_positions: joint name -> position
    [rad] that the inverse kinematics stays close to (the others: the plant's default).
    hand_direction, hand_alignment: the hand (hand_root's +z, toward the fingers) points
    along hand_direction in W within hand_alignment [rad]. link_clearance [m]: the hand's
    links (all but the grasp's fingertip skins) keep this distance from the object and the
    table (None: not checked).
    """

    fingers: list[str] = dc.field(default_factory=lambda: ["thumb", "index", "middle"])
    contact_points: list[list[float]] = dc.field(default_factory=list)
    contact_normals: list[list[float]] = dc.field(default_factory=list)
    squeeze: float = 0.0005
    pad_alignment: float = 0.35
    hand_direction: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, -1.0])
    hand_alignment: float = 0.6
    nominal_positions: dict[str, float] = dc.field(default_factory=dict)
    link_clearance: float | None = 0.002


@dc.dataclass
class ArmMotion:
    """The flange's motion from the grasp pose: translations [m] in W at `times` [s],
    linearly interpolated, orientation kept (e.g. lift 5 cm and put back)."""

    times: list[float] = dc.field(default_factory=lambda: [0.0])
    offsets: list[list[float]] = dc.field(default_factory=lambda: [[0.0, 0.0, 0.0]])


@dc.dataclass
class PivotSpec:
    """A pivot of the object about an axis through a point where it touches the table
    (paper IV-C: the cube about its edge, the screwdriver about its tip).

    axis: the rotation axis in W. point: the pivot p_OP in the object frame O [m].
    start_angle, end_angle [deg]: the object's angle about the axis at the start (as the
    models place it) and at the end; it moves between them over `times` [s] (start, end),
    smoothly (zero speed at both ends). arm_fraction: the hand's base (the arm's flange)
    turns about the axis by this fraction of the motion; the fingers do the rest.
    extrinsic_points: p_OE of the object's contacts with the table, in O [m]; their
    normals are the table's (W +z). steps: samples of the planned force trajectory;
    waypoints: inverse-kinematics waypoints of the arm and the fingers along it;
    pad_alignment [rad]: as the grasp's, for the fingers' waypoints along the turn."""

    axis: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 1.0])
    point: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    start_angle: float = 0.0
    end_angle: float = 0.0
    times: list[float] = dc.field(default_factory=lambda: [0.0, 1.0])
    arm_fraction: float = 1.0
    extrinsic_points: list[list[float]] = dc.field(default_factory=list)
    steps: int = 60
    waypoints: int = 8
    pad_alignment: float = 0.8


@dc.dataclass
class HandGains:
    """The hand's joint PD gains, for every Allegro joint: p [N*m/rad], d [N*m*s/rad].
    None keeps the model's (models/allegro: p 3.0, d 0.1)."""

    p: float | None = None
    d: float | None = None


@dc.dataclass
class MetricsSpec:
    """convergence_time [s]: force errors are averaged from then on. hold_start,
    lift_end [s]: the window in which the object must not turn relative to the hand by
    more than max_rotation [deg] (None: not judged, e.g. a sphere, which may roll about
    a pinch axis) nor move relative to it by more than max_displacement [m].
    lift_height [m]: how far the object must follow the flange up (at least
    min_lift_fraction of it) for a grasp to succeed (0: no lift).
    Pivots: the angle's RMS error from convergence_time on must stay under
    max_angle_rms [deg], and the pivot point within max_pivot_slip [m] of its start
    (None: not judged)."""

    convergence_time: float = 2.0
    hold_start: float = 1.0
    lift_end: float = 6.0
    max_rotation: float | None = 1.0
    max_displacement: float = 0.01
    lift_height: float = 0.05
    min_lift_fraction: float = 0.8
    max_angle_rms: float = 2.0
    max_pivot_slip: float | None = 0.01


@dc.dataclass
class Scenario:
    """One experiment (see the module docstring); fields are filled from YAML.

    estimator.fingers, planner.fingers and admittance.fingers are left unset ([]): the
    station builds those systems with grasp.fingers. Set, they must name the grasp's
    fingers (in any order); check() rejects any other value.
    """

    description: str = ""
    object: str = "wrench"
    directives: list[ModelDirective] = dc.field(default_factory=list)
    plant_config: MultibodyPlantConfig = dc.field(
        default_factory=lambda: MultibodyPlantConfig(**PLANT_CONFIG))
    duration: float = 8.0
    random_seed: int = 0
    feedback: str = "estimated"
    grasp: GraspSpec = dc.field(default_factory=GraspSpec)
    arm_motion: ArmMotion = dc.field(default_factory=ArmMotion)
    metrics: MetricsSpec = dc.field(default_factory=MetricsSpec)
    object_params: ObjectParams = dc.field(default_factory=ObjectParams)
    tactile: TactileSensorParams = dc.field(default_factory=TactileSensorParams)
    # The fingers of these three are unset ([]): the station gives them grasp.fingers.
    estimator: ForceEstimatorParams = dc.field(
        default_factory=lambda: ForceEstimatorParams(fingers=[]))
    planner: ForcePlannerParams = dc.field(default_factory=lambda: ForcePlannerParams(fingers=[]))
    admittance: AdmittanceParams = dc.field(default_factory=lambda: AdmittanceParams(fingers=[]))
    hand_gains: HandGains = dc.field(default_factory=HandGains)
    pivot: PivotSpec | None = None
    camera_position: list[float] = dc.field(default_factory=lambda: [1.0, 0.6, 0.5])
    camera_target: list[float] = dc.field(default_factory=lambda: [0.55, 0.0, 0.05])
    name: str = ""

    def check(self) -> None:
        """Raises ValueError naming a field whose value cannot run, or two fields that
        contradict each other. Changes nothing."""
        if self.feedback not in FEEDBACK:
            raise ValueError(f"feedback must be one of {FEEDBACK}, got {self.feedback!r}")
        if not self.duration > 0:
            raise ValueError(f"duration must be > 0, got {self.duration!r}")
        grasp = self.grasp
        check_fingers(grasp.fingers, name="grasp.fingers")  # validates; the order stays
        if not (len(grasp.fingers) == len(grasp.contact_points) == len(grasp.contact_normals)):
            raise ValueError(f"grasp.fingers, grasp.contact_points and grasp.contact_normals "
                             f"must have one entry per finger, got {len(grasp.fingers)}, "
                             f"{len(grasp.contact_points)} and {len(grasp.contact_normals)}")
        if self.pivot is not None:
            pivot = self.pivot
            if not (len(pivot.times) == 2 and pivot.times[0] < pivot.times[1]):
                raise ValueError(f"pivot.times must be [start, end] with start < end, got "
                                 f"{pivot.times!r}")
            if not np.linalg.norm(pivot.axis) > 0:
                raise ValueError(f"pivot.axis must be nonzero, got {pivot.axis!r}")
            if not 0 <= pivot.arm_fraction <= 1:
                raise ValueError(f"pivot.arm_fraction must be in [0, 1], got "
                                 f"{pivot.arm_fraction!r}")
            if pivot.steps < 2 or pivot.waypoints < 2:
                raise ValueError(f"pivot.steps and pivot.waypoints must be >= 2, got "
                                 f"{pivot.steps!r} and {pivot.waypoints!r}")
        if len(self.arm_motion.times) != len(self.arm_motion.offsets):
            raise ValueError("arm_motion.times and arm_motion.offsets must have the same length")
        if self.pivot is not None and self.arm_motion != ArmMotion():
            raise ValueError(f"arm_motion={self.arm_motion!r} is not used with a pivot (the "
                             f"arm follows pivot.arm_fraction of the turn); leave arm_motion "
                             f"unset")
        for name, gain in (("p", self.hand_gains.p), ("d", self.hand_gains.d)):
            if gain is not None and not gain >= 0:
                raise ValueError(f"hand_gains.{name} must be >= 0, got {gain!r}")
        self.planner.check(trajectory=self.pivot is not None)
        for key in SYSTEMS_WITH_FINGERS:
            fingers = getattr(self, key).fingers
            if fingers and (len(fingers) != len(grasp.fingers)
                            or set(fingers) != set(grasp.fingers)):
                raise ValueError(f"{key}.fingers={list(fingers)!r} differs from "
                                 f"grasp.fingers={list(grasp.fingers)!r}; leave {key}.fingers "
                                 f"unset: the station uses the grasp's fingers")


def scenario_file() -> Path:
    return diagrams_dir() / SCENARIO_FILE


def ScenarioNames(filename=None) -> dict[str, str]:
    """Scenario name -> its one-line description, in file order."""
    data = yaml.safe_load(Path(filename or scenario_file()).read_text())
    return {name: str(entry.get("description", "")).strip().splitlines()[0]
            for name, entry in data.items() if not name.startswith("_")}


def LoadScenario(*, scenario_name: str, filename=None, overrides="{}") -> Scenario:
    """The named scenario from `filename` (default: diagrams/geodex.scenarios.yaml),
    with `overrides` (YAML text or a dict) merged over it.

    Raises ValueError naming an unknown scenario, an unknown field or a bad value.
    """
    path = Path(filename or scenario_file())
    if not path.is_file():
        raise FileNotFoundError(f"scenario file not found: {path}")
    names = ScenarioNames(path)
    if scenario_name not in names:
        raise ValueError(f"unknown scenario {scenario_name!r}; known: {', '.join(names)}")
    if isinstance(overrides, str):
        overrides = yaml.safe_load(overrides) or {}
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path),
                                   child_name=scenario_name, defaults=Scenario())
    except (RuntimeError, ValueError) as error:
        raise ValueError(f"{path}: scenario {scenario_name!r}: {error}") from None
    for key, value in _flatten(overrides):  # one by one, so that an error names its key
        try:
            scenario = yaml_load_typed(schema=Scenario, data=yaml.safe_dump(_nest(key, value)),
                                       defaults=scenario)
        except (RuntimeError, ValueError, TypeError) as error:
            raise ValueError(f"scenario {scenario_name!r}: cannot set {key} = {value!r}: "
                             f"{error}") from None
    scenario.name = scenario_name
    scenario.check()
    return scenario


def _flatten(tree, prefix=""):
    """{"a": {"b": 1}} -> [("a.b", 1)]; lists and scalars are leaves."""
    if not isinstance(tree, dict):
        raise ValueError(f"overrides must be a mapping, got {tree!r}")
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            yield from _flatten(value, f"{name}.")
        else:
            yield name, value


def _nest(key, value) -> dict:
    for part in reversed(key.split(".")):
        value = {part: value}
    return value


def OverridesFromAssignments(assignments) -> dict:
    """["planner.min_force=1.0", "feedback=raw"] -> {"planner": {"min_force": 1.0}, ...}.
    Values are parsed as YAML scalars or lists."""
    overrides: dict = {}
    for assignment in assignments:
        key, separator, text = assignment.partition("=")
        if not separator or not key.strip():
            raise ValueError(f"--set expects KEY=VALUE, got {assignment!r}")
        node = overrides
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"--set {key}: {part!r} is set twice")
        node[parts[-1]] = yaml.safe_load(text)
    return overrides
