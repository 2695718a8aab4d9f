"""Typed experiment scenarios, loaded from the YAML files in diagrams/.

    scenario = LoadScenario(scenario_name="wrench_grasp", overrides="{feedback: raw}")

A scenario holds everything one run needs: the plant and its models, the grasp (which
fingers touch the object where), the arm's motion, every system's parameters, the
feedback signal, the duration and the seed. `overrides` is YAML (or a dict) merged
over the file's entry, e.g. from the command line's `--set planner.min_force=1.0`.
"""


import copy
import dataclasses as dc
import difflib
import math
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import MultibodyPlantConfig

from geodex_drake._paths import diagrams_dir
from geodex_drake.geometry.checks import choice, real, vector
from geodex_drake.geometry.pivot import PivotReference
from geodex_drake.models import PLANT_CONFIG
from geodex_drake.models.fingertip_contact import FingertipContact
from geodex_drake.models.robot import ARM, FLANGE, HAND, HAND_ROOT
from geodex_drake.models.taxels import FINGERS, TaxelLayout, check_fingers
from geodex_drake.systems.admittance import AdmittanceParams
from geodex_drake.systems.common import FEEDBACK, ObjectParams, refuse_unused
from geodex_drake.systems.effort_check import EffortCheckParams
from geodex_drake.systems.force_estimator import ForceEstimatorParams
from geodex_drake.systems.force_planner import ForcePlannerParams
from geodex_drake.systems.pivot_tracker import PivotTrackingParams
from geodex_drake.systems.tactile_params import SENSOR_PRESETS, TactileSensorParams

SCENARIO_FILE = "geodex.scenarios.yaml"
# The tactile fields that only a hydroelastic fingertip contact reads (the pressure
# field's integration): with point contact nothing reads them.
HYDROELASTIC_TACTILE_FIELDS = ("scale_to_solver_force", "project_onto_taxel_normals")
# The tactile fields that some sensor preset sets, in TactileSensorParams' order: a
# scenario's `sensor` decides each of them (Scenario.check), unless the scenario sets it.
SENSOR_PRESET_FIELDS = tuple(field.name for field in dc.fields(TactileSensorParams)
                             if any(field.name in preset for preset in SENSOR_PRESETS.values()))
SEED_LIMIT = 2 ** 32  # seeds are in [0, SEED_LIMIT): Drake's RandomGenerator takes 32 bits


def check_seed(seed, name: str = "random_seed") -> None:
    """Raises ValueError naming `name` unless `seed` is an integer in [0, 2**32)."""
    if (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
            or not 0 <= seed < SEED_LIMIT):
        raise ValueError(f"{name} must be an integer in [0, 2**32), got {seed!r}")


def _check_number(name, value, *, low=0.0, high=math.inf, above=False, none=False) -> None:
    """real() of the validation module, or None where `none` allows it."""
    if not (value is None and none):
        real(f"{name}{' (or null)' if none else ''}", value, low=low, high=high, open_low=above)


def _check_name(name, value) -> None:
    """Raises ValueError naming `name` unless `value` is a non-empty string."""
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{name} must be a non-empty name, got {value!r}")


class FieldsOnly:
    """A dataclass mix-in that refuses to set an attribute that is not one of the class's
    fields: a misspelt field (scenario.sensr = "paper") would otherwise become a new
    attribute that nothing reads, and the setting would be silently lost.

    It raises AttributeError, Python's error for an attribute that does not exist (as a
    class with __slots__ does), naming the attribute, the closest field and the fields.
    Construction, dataclasses.replace, copy.deepcopy, pickling and yaml_load_typed set
    only fields, and keep working."""

    __slots__ = ()

    def __setattr__(self, name, value):
        fields = self.__dataclass_fields__
        if name not in fields:
            known = [field for field in fields if not field.startswith("_")]
            close = difflib.get_close_matches(name, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise AttributeError(f"{type(self).__name__} has no field {name!r}{hint}; its "
                                 f"fields: {', '.join(known)}")
        super().__setattr__(name, value)


@dc.dataclass
class GraspSpec(FieldsOnly):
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

    def check(self, hand_fingers=FINGERS) -> None:
        """Raises ValueError naming a bad field (grasp.fingers: by models.taxels.check_fingers,
        against `hand_fingers`, the hand's sensed fingers; Scenario.check passes the robot's)."""
        check_fingers(self.fingers, name="grasp.fingers", known=hand_fingers)  # the order stays
        if not (len(self.fingers) == len(self.contact_points) == len(self.contact_normals)):
            raise ValueError(f"grasp.fingers, grasp.contact_points and grasp.contact_normals "
                             f"must have one entry per finger, got {len(self.fingers)}, "
                             f"{len(self.contact_points)} and {len(self.contact_normals)}")
        for i, value in enumerate(self.contact_points):
            vector(f"grasp.contact_points[{i}]", value)
        for i, value in enumerate(self.contact_normals):
            vector(f"grasp.contact_normals[{i}]", value, nonzero=True)
        vector("grasp.hand_direction", self.hand_direction, nonzero=True)
        _check_number("grasp.squeeze", self.squeeze)
        _check_number("grasp.pad_alignment", self.pad_alignment, high=math.pi)
        _check_number("grasp.hand_alignment", self.hand_alignment, high=math.pi)
        _check_number("grasp.link_clearance", self.link_clearance, none=True)
        for joint, position in self.nominal_positions.items():
            _check_number(f"grasp.nominal_positions.{joint}", position, low=-math.inf)


@dc.dataclass
class ArmMotion(FieldsOnly):
    """The flange's motion from the grasp pose: translations [m] in W at `times` [s],
    linearly interpolated, orientation kept (e.g. lift 5 cm and put back)."""

    times: list[float] = dc.field(default_factory=lambda: [0.0])
    offsets: list[list[float]] = dc.field(default_factory=lambda: [[0.0, 0.0, 0.0]])

    def check(self) -> None:
        if not self.times or len(self.times) != len(self.offsets):
            raise ValueError(f"arm_motion.times and arm_motion.offsets must have the same "
                             f"length (at least 1), got {len(self.times)} and "
                             f"{len(self.offsets)}")
        for i, time in enumerate(self.times):
            _check_number(f"arm_motion.times[{i}]", time)
        if any(b <= a for a, b in zip(self.times, self.times[1:])):
            raise ValueError(f"arm_motion.times must increase, got {self.times!r}")
        for i, value in enumerate(self.offsets):
            vector(f"arm_motion.offsets[{i}]", value)


@dc.dataclass
class PivotSpec(FieldsOnly):
    """A pivot of the object about an axis through a point where it touches the table
    (paper IV-C: the cube about its edge, the screwdriver about its tip).

    axis: the rotation axis in W. point: the pivot p_OP in the object frame O [m].
    start_angle, end_angle [deg]: the object's angle about the axis at the start (as the
    models place it) and at the end; it moves between them over `times` [s] (start, end),
    smoothly (zero speed at both ends). arm_fraction: the hand's base (the arm's flange)
    turns by this fraction of the angle, about the grasp's centre (the contact points'
    mean), which follows the object; the fingers turn the object in the hand by the rest
    (at 1 the base follows the object rigidly).
    extrinsic_points: p_OE of the object's contacts with the table, in O [m]; their
    normals are the table's (W +z). steps: samples of the planned force trajectory;
    waypoints: inverse-kinematics waypoints of the arm and the fingers along it;
    pad_alignment [rad]: as the grasp's, for the fingers' waypoints along the turn.
    tracking: the object-angle loop through the fingers' forces (PivotTrackingParams;
    gain and damping 0, the default: none)."""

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
    tracking: PivotTrackingParams = dc.field(default_factory=PivotTrackingParams)

    def check(self) -> None:
        self.tracking.check()
        vector("pivot.axis", self.axis, nonzero=True)
        vector("pivot.point", self.point)
        for i, value in enumerate(self.extrinsic_points):
            vector(f"pivot.extrinsic_points[{i}]", value)
        _check_number("pivot.start_angle", self.start_angle, low=-math.inf)
        _check_number("pivot.end_angle", self.end_angle, low=-math.inf)
        if not (len(self.times) == 2 and 0 <= self.times[0] < self.times[1] < math.inf):
            raise ValueError(f"pivot.times must be [start, end] with 0 <= start < end, got "
                             f"{self.times!r}")
        _check_number("pivot.arm_fraction", self.arm_fraction, high=1.0)
        if self.steps < 2 or self.waypoints < 2:
            raise ValueError(f"pivot.steps and pivot.waypoints must be >= 2, got "
                             f"{self.steps!r} and {self.waypoints!r}")
        _check_number("pivot.pad_alignment", self.pad_alignment, high=math.pi)

    def reference(self) -> PivotReference:
        """The turn alone (axis, point, angles, times), for the systems and the metrics."""
        return PivotReference(axis_W=tuple(self.axis), point_O=tuple(self.point),
                              start_angle=self.start_angle, end_angle=self.end_angle,
                              times=tuple(self.times))


@dc.dataclass
class HandGains(FieldsOnly):
    """The hand's joint PD gains, for every Allegro joint: p [N*m/rad], d [N*m*s/rad].
    None keeps the model's (models/allegro: p 3.0, d 0.1)."""

    p: float | None = None
    d: float | None = None

    def check(self) -> None:
        for name in ("p", "d"):
            _check_number(f"hand_gains.{name}", getattr(self, name), none=True)


@dc.dataclass
class RobotSpec(FieldsOnly):
    """The robot's names in the plant the directives build, and its tactile skin.

    arm: the arm's model instance, whose joints follow the arm's motion (None: no arm;
    the hand is welded in place, as in allegro_fixed_table, and nothing moves its base).
    flange: the arm's frame the hand is mounted on. hand: the hand's model instance.
    hand_root: the hand's base frame, +z toward the fingers. taxel_layout: a taxel
    layout file (models/taxels.py's format; None: the packaged Allegro fingertip's).
    fingertips: finger -> fingertip body name of the hand's sensed fingertips, in port
    order (None: the layout's); every system's ports are sized by these fingers."""

    arm: str | None = ARM
    flange: str = FLANGE
    hand: str = HAND
    hand_root: str = HAND_ROOT
    taxel_layout: str | None = None
    fingertips: dict[str, str] | None = None

    def check(self) -> TaxelLayout:
        """Raises ValueError naming a bad field: a name that is empty (or not a string),
        fingertips that are not a non-empty mapping of finger names to distinct body names,
        a taxel_layout that is not a file (with the path it resolves to), a layout file
        that does not load, or a flange set with no arm (nothing reads it). Returns the
        layout it loaded (layout()), so that a caller loads it once. Changes nothing."""
        if self.arm is None:
            refuse_unused("robot.", self, RobotSpec(), "robot.arm is null (no arm)",
                          names=("flange",))
        else:
            _check_name("robot.arm (or null)", self.arm)
        for name in ("flange", "hand", "hand_root"):
            _check_name(f"robot.{name}", getattr(self, name))
        tips = self.fingertips
        if tips is not None and (
                not isinstance(tips, dict) or not tips
                or not all(isinstance(k, str) and k.strip() and isinstance(v, str) and v.strip()
                           for k, v in tips.items())
                or len(set(tips.values())) != len(tips)):
            raise ValueError(f"robot.fingertips (or null) must map one or more finger names to "
                             f"distinct fingertip body names, got {tips!r}")
        if self.taxel_layout is not None:
            _check_name("robot.taxel_layout (or null)", self.taxel_layout)
            path = Path(self.taxel_layout)
            if not path.is_file():
                raise ValueError(f"robot.taxel_layout={self.taxel_layout!r} is not a file "
                                 f"(looked for {path.resolve()})")
        try:
            return self.layout()
        except ValueError as error:
            raise ValueError(f"robot.taxel_layout: {error}") from None

    def layout(self) -> TaxelLayout:
        """The skin's taxel layout on this hand's fingertips."""
        layout = TaxelLayout.load(self.taxel_layout)
        return layout if self.fingertips is None else layout.with_fingertips(self.fingertips)


# The metrics fields that judge a grasp's success, and a pivot's (MetricsSpec); a field in
# both judges either kind.
GRASP_CRITERIA = ("max_rotation", "max_displacement", "lift_height", "min_lift_fraction",
                  "max_non_fingertip_contact")
PIVOT_CRITERIA = ("max_angle_rms", "max_pivot_slip", "max_non_fingertip_contact")


@dc.dataclass
class MetricsSpec(FieldsOnly):
    """convergence_time [s]: force errors are averaged from then on. hold_start,
    lift_end [s]: the window in which the object must not turn relative to the hand by
    more than max_rotation [deg] (None: not judged, e.g. a sphere, which may roll about
    a pinch axis) nor move relative to it by more than max_displacement [m].
    lift_height [m]: how far the object must follow the flange up (at least
    min_lift_fraction of it) for a grasp to succeed (0: no lift).
    Pivots: the angle's RMS error from convergence_time on must stay under
    max_angle_rms [deg], and the pivot point within max_pivot_slip [m] of its start
    (None: not judged).
    Both kinds: max_non_fingertip_contact [N] is the largest force the object may take, in
    the window hold_start to lift_end, from any body of the robot (the arm's and the
    hand's model instances) other than the grasp's fingertip bodies (None: not judged).
    The sensors are on the fingertips only: a phalanx or the palm pressing the object is
    a force that no reading sees, and the sensed forces are then a wrong account of the
    grasp (the estimate, the plan and the controller's error all leave it out).
    A grasp is judged by the grasp criteria, a pivot by the pivot's (GRASP_CRITERIA,
    PIVOT_CRITERIA): setting one that only the other kind reads is an error."""

    convergence_time: float = 2.0
    hold_start: float = 1.0
    lift_end: float = 6.0
    max_rotation: float | None = 1.0
    max_displacement: float = 0.01
    lift_height: float = 0.05
    min_lift_fraction: float = 0.8
    max_angle_rms: float = 2.0
    max_pivot_slip: float | None = 0.01
    max_non_fingertip_contact: float | None = 0.05

    def check(self) -> None:
        for name in ("convergence_time", "hold_start", "lift_end", "max_displacement",
                     "lift_height", "max_angle_rms"):
            _check_number(f"metrics.{name}", getattr(self, name))
        for name in ("max_rotation", "max_pivot_slip", "max_non_fingertip_contact"):
            _check_number(f"metrics.{name}", getattr(self, name), none=True)
        _check_number("metrics.min_lift_fraction", self.min_lift_fraction, above=True, high=1.0)
        for name in ("convergence_time", "hold_start"):
            if getattr(self, name) > self.lift_end:
                raise ValueError(f"metrics.{name} ({getattr(self, name)!r}) must be <= "
                                 f"metrics.lift_end ({self.lift_end!r}): its window would be "
                                 f"empty")


@dc.dataclass
class Scenario(FieldsOnly):
    """One experiment (see the module docstring); fields are filled from YAML. The systems
    of the station drive and judge grasp.fingers."""

    description: str = ""
    object: str = "wrench"
    directives: list[ModelDirective] = dc.field(default_factory=list)
    plant_config: MultibodyPlantConfig = dc.field(
        default_factory=lambda: MultibodyPlantConfig(**PLANT_CONFIG))
    # The fast model by default; {model: hydroelastic} is the fine one (docs/scenarios.md,
    # "Fingertip contact models": the same readings, a fraction of the time).
    fingertip_contact: FingertipContact = dc.field(
        default_factory=lambda: FingertipContact(model="point"))
    duration: float = 8.0
    random_seed: int = 0
    feedback: str = "estimated"
    grasp: GraspSpec = dc.field(default_factory=GraspSpec)
    arm_motion: ArmMotion = dc.field(default_factory=ArmMotion)
    metrics: MetricsSpec = dc.field(default_factory=MetricsSpec)
    object_params: ObjectParams = dc.field(default_factory=ObjectParams)
    # A named error level of the sensor (SENSOR_PRESETS): LoadScenario sets its fields
    # over `tactile`, except those that the scenario's tactile section or an override sets;
    # check() refuses a tactile that disagrees with it (assigning `sensor` changes nothing
    # else: apply a preset in code with sensor_preset_params).
    sensor: str = "hardware"
    tactile: TactileSensorParams = dc.field(default_factory=TactileSensorParams)
    estimator: ForceEstimatorParams = dc.field(default_factory=ForceEstimatorParams)
    planner: ForcePlannerParams = dc.field(default_factory=ForcePlannerParams)
    admittance: AdmittanceParams = dc.field(default_factory=AdmittanceParams)
    # The joint-effort check of the readings (EffortCheck); off by default.
    effort_check: EffortCheckParams = dc.field(default_factory=EffortCheckParams)
    hand_gains: HandGains = dc.field(default_factory=HandGains)
    robot: RobotSpec = dc.field(default_factory=RobotSpec)
    pivot: PivotSpec | None = None
    # The recording's camera in W [m]; unset (null), visualization.ScenarioCamera derives it
    # from the grasp: it looks at the contacts from their side, away from the hand.
    camera_position: list[float] | None = None
    camera_target: list[float] | None = None
    name: str = ""
    # The tactile fields the scenario set itself (its file's tactile section and the
    # overrides; LoadScenario fills it): the sensor preset is not applied over them, and
    # check() does not hold them to it. A field (not a plain attribute) so that
    # dataclasses.replace keeps it; compare=False: it changes no run, only what check()
    # accepts. Not settable from YAML (LoadScenario refuses the key).
    _tactile_given: list[str] = dc.field(default_factory=list, repr=False, compare=False)

    def check(self) -> None:
        """Raises ValueError naming a field whose value cannot run, or two fields that
        contradict each other: every field is checked, each system's parameters by the
        system's own check. Changes nothing."""
        choice("feedback", self.feedback, FEEDBACK)
        self._check_sensor()
        _check_number("duration", self.duration, above=True)
        check_seed(self.random_seed)
        _check_number("plant_config.time_step", self.plant_config.time_step)
        self.fingertip_contact.check()
        layout = self.robot.check()
        self.grasp.check(hand_fingers=layout.fingers)
        self.arm_motion.check()
        if self.robot.arm is None and self.arm_motion != ArmMotion():
            raise ValueError(f"arm_motion={self.arm_motion!r} is not used: robot.arm is null "
                             f"(no arm); leave arm_motion unset")
        if self.pivot is not None:
            self.pivot.check()
            if self.robot.arm is None and self.pivot.arm_fraction != 0.0:
                raise ValueError(f"pivot.arm_fraction={self.pivot.arm_fraction!r} needs an arm "
                                 f"to turn the hand's base, and robot.arm is null; set "
                                 f"pivot.arm_fraction to 0")
            if self.arm_motion != ArmMotion():
                raise ValueError(f"arm_motion={self.arm_motion!r} is not used with a pivot (the "
                                 f"arm follows pivot.arm_fraction of the turn); leave arm_motion "
                                 f"unset")
        self.metrics.check()
        kind, other, judged, unused = ("pivot", "grasps", PIVOT_CRITERIA, GRASP_CRITERIA) \
            if self.pivot is not None else ("grasp", "pivots", GRASP_CRITERIA, PIVOT_CRITERIA)
        refuse_unused("metrics.", self.metrics, MetricsSpec(),
                      f"it judges {other}, and this scenario is a {kind} (judged by "
                      f"metrics.{', '.join(judged)})",
                      names=[name for name in unused if name not in judged])
        self.hand_gains.check()
        for name in ("camera_position", "camera_target"):
            if getattr(self, name) is not None:
                vector(f"{name} (or null)", getattr(self, name))
        if not self.effort_check.enabled:
            refuse_unused("effort_check.", self.effort_check, EffortCheckParams(),
                          "effort_check.enabled is false")
        if self.fingertip_contact.is_point_contact:
            refuse_unused("tactile.", self.tactile, TactileSensorParams(),
                          f"they shape the hydroelastic pressure field, and "
                          f"fingertip_contact.model is {self.fingertip_contact.model!r}",
                          names=HYDROELASTIC_TACTILE_FIELDS)
        for key, check in self._system_checks():
            try:
                check()
            except ValueError as error:
                raise ValueError(f"{key}: {error}") from None

    def _check_sensor(self) -> None:
        """Raises ValueError unless `sensor` and `tactile` agree: every field that a preset
        sets (SENSOR_PRESET_FIELDS) has the value this sensor's preset gives it over the
        defaults (for "hardware": the defaults), except the fields the scenario set itself
        (its tactile section and the overrides, which LoadScenario records). The label
        would otherwise name one sensor while another runs (e.g. sensor = "hardware"
        assigned after loading the "ideal" one). The check changes nothing: a value is
        never rewritten to agree."""
        choice("sensor", self.sensor, SENSOR_PRESETS)
        given = set(self._tactile_given)
        expected, default = sensor_preset_params(self.sensor), TactileSensorParams()
        fix = (f"tactile=sensor_preset_params({self.sensor!r}, tactile"
               f"{f', keep={sorted(given)!r}' if given else ''})")
        applied = [key for key in SENSOR_PRESETS[self.sensor]
                   if key not in given and getattr(expected, key) != getattr(default, key)]
        if applied and all(getattr(self.tactile, key) == getattr(default, key)
                           for key in applied):
            raise ValueError(f"sensor={self.sensor!r} is not applied: tactile has the defaults "
                             f"of every field the preset sets ({', '.join(sorted(applied))}); "
                             f"load the scenario with LoadScenario, or set {fix}")
        for key in SENSOR_PRESET_FIELDS:
            value, preset = getattr(self.tactile, key), getattr(expected, key)
            if key not in given and value != preset:
                raise ValueError(f"tactile.{key}={value!r} disagrees with sensor="
                                 f"{self.sensor!r}, whose preset gives {preset!r}: set {fix} "
                                 f"to apply the preset, or give tactile.{key} in the "
                                 f"scenario's tactile section or an override (LoadScenario) "
                                 f"to keep {value!r}")

    def _system_checks(self):
        """(scenario field, its parameters' check) per system."""
        yield "object_params", self.object_params.check
        yield "tactile", self.tactile.check
        yield "estimator", self.estimator.check
        yield "planner", lambda: self.planner.check(trajectory=self.pivot is not None)
        yield "admittance", self.admittance.check
        yield "effort_check", self.effort_check.check


def scenario_file() -> Path:
    return diagrams_dir() / SCENARIO_FILE


class _UniqueKeyLoader(yaml.SafeLoader):
    """safe_load that refuses a key given twice in one mapping (YAML keeps the last one
    silently, and so drops a setting); keys merged in with << may be overridden."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first given on line {seen[key] + 1})",
                    key_node.start_mark)
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep)


def _load_yaml(text):
    return yaml.load(text, Loader=_UniqueKeyLoader)


def _scenario_entries(path: Path) -> dict:
    """The scenario file's mapping of name: scenario (plain YAML data). Raises ValueError if
    the file is not YAML with a mapping of scenarios, or gives a key twice in a mapping."""
    try:
        data = _load_yaml(path.read_text())
    except yaml.YAMLError as error:
        raise ValueError(f"{path} is not a scenario file: {error}") from None
    if not isinstance(data, dict) or not all(isinstance(e, dict) for e in data.values()):
        raise ValueError(f"{path} is not a scenario file (a mapping of name: scenario)")
    return data


def scenario_names(filename=None) -> dict[str, str]:
    """Scenario name -> its one-line description, in file order. Raises ValueError if the
    file is not YAML with a mapping of scenarios, or gives a key twice in a mapping."""
    return _descriptions(_scenario_entries(Path(filename or scenario_file())))


def _descriptions(entries: dict) -> dict[str, str]:
    return {name: (str(entry.get("description", "")).strip().splitlines() or [""])[0]
            for name, entry in entries.items() if not name.startswith("_")}


def LoadScenario(*, scenario_name: str, filename=None, overrides="{}") -> Scenario:
    """The named scenario from `filename` (default: diagrams/geodex.scenarios.yaml),
    with `overrides` (YAML text or a dict) merged over it.

    Raises ValueError naming an unknown scenario, an unknown field or a bad value.
    """
    path = Path(filename or scenario_file())
    if not path.is_file():
        raise FileNotFoundError(f"scenario file not found: {path}")
    entries = _scenario_entries(path)
    names = _descriptions(entries)
    if scenario_name not in names:
        raise ValueError(f"unknown scenario {scenario_name!r}; known: {', '.join(names)}")
    if isinstance(overrides, str):
        try:
            overrides = _load_yaml(overrides) or {}
        except yaml.YAMLError as error:
            raise ValueError(f"overrides are not YAML: {error}") from None
    assignments = list(_flatten(overrides))
    for key in [*entries[scenario_name], *(key for key, _ in assignments)]:
        if key.startswith("_"):  # Scenario's private fields (LoadScenario's to fill)
            raise ValueError(f"scenario {scenario_name!r}: {key!r} is not a scenario field")
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path),
                                   child_name=scenario_name, defaults=Scenario())
    except (RuntimeError, ValueError) as error:
        raise ValueError(f"{path}: scenario {scenario_name!r}: {error}") from None
    for key, value in assignments:  # one by one, so that an error names its key
        try:
            scenario = yaml_load_typed(schema=Scenario, data=yaml.safe_dump(_nest(key, value)),
                                       defaults=scenario)
        except (RuntimeError, ValueError, TypeError) as error:
            raise ValueError(f"scenario {scenario_name!r}: cannot set {key} = {value!r}: "
                             f"{error}") from None
    scenario.name = scenario_name
    try:  # (checked in full below)
        choice("sensor", scenario.sensor, SENSOR_PRESETS)
    except ValueError as error:
        raise ValueError(f"scenario {scenario_name!r}: {error}") from None
    # The preset, below what the scenario's tactile section and the overrides set (an
    # override's key may be nested or dotted: tactile.finger_saturation.index).
    given = set(entries[scenario_name].get("tactile") or {})
    given |= {key.split(".")[1] for key, _ in assignments
              if key.startswith("tactile.")}
    scenario.tactile = sensor_preset_params(scenario.sensor, scenario.tactile, keep=given)
    scenario._tactile_given = sorted(given)
    try:
        scenario.check()
    except ValueError as error:
        raise ValueError(f"scenario {scenario_name!r}: {error}") from None
    return scenario


def sensor_preset_params(sensor: str, tactile: TactileSensorParams | None = None, *,
                       keep=()) -> TactileSensorParams:
    """`tactile` (default: TactileSensorParams()) with every field that a preset decides
    (SENSOR_PRESET_FIELDS) set to the value of the sensor preset `sensor` (SENSOR_PRESETS;
    a field it does not name: the default, so "hardware" gives the defaults), except the
    fields named in `keep`: for a Scenario built in code,
    Scenario(sensor="paper", tactile=sensor_preset_params("paper")). LoadScenario does
    this, keeping what the scenario's tactile section and the overrides set. Raises
    ValueError for an unknown preset or a `keep` name that is not a tactile field."""
    choice("sensor", sensor, SENSOR_PRESETS)
    names = {field.name for field in dc.fields(TactileSensorParams)}
    keep = set([keep] if isinstance(keep, str) else keep)
    if not keep <= names:
        raise ValueError(f"keep must name TactileSensorParams fields, got "
                         f"{sorted(keep - names)!r}")
    default = TactileSensorParams()
    values = {**{key: getattr(default, key) for key in SENSOR_PRESET_FIELDS},
              **SENSOR_PRESETS[sensor]}
    preset = {key: copy.deepcopy(value)  # the presets' lists and mappings stay unshared
              for key, value in values.items() if key not in keep}
    return dc.replace(tactile if tactile is not None else TactileSensorParams(), **preset)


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


def overrides_from_assignments(assignments) -> dict:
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
