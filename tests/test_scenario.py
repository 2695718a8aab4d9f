"""Scenarios: loading, overrides, and clear errors."""

import copy
import dataclasses as dc
import re

import pytest

from geodex_drake.station.scenario import (LoadScenario, overrides_from_assignments, Scenario,
                                           scenario_names,
                                   scenario_file)


def test_every_scenario_loads_with_its_grasp():
    names = scenario_names()
    assert "wrench_grasp" in names and all(names.values())
    for name in names:
        scenario = LoadScenario(scenario_name=name)
        assert scenario.name == name and scenario.duration > 0
        assert len(scenario.grasp.contact_points) == len(scenario.grasp.fingers)


def test_overrides_from_yaml_dict_and_assignments():
    scenario = LoadScenario(scenario_name="wrench_grasp",
                            overrides="{feedback: raw, planner: {min_force: 1.5}}")
    assert scenario.feedback == "raw" and scenario.planner.min_force == 1.5
    assert scenario.planner.sigma == 0.5  # the file's value stays
    overrides = overrides_from_assignments(["planner.max_force=12", "random_seed=3",
                                          "tactile.enable_noise=false"])
    assert overrides == {"planner": {"max_force": 12}, "random_seed": 3,
                         "tactile": {"enable_noise": False}}
    scenario = LoadScenario(scenario_name="wrench_grasp", overrides=overrides)
    assert (scenario.planner.max_force, scenario.random_seed) == (12.0, 3)
    assert scenario.tactile.enable_noise is False


def test_contact_uncertainty_is_set_with_nested_assignments():
    overrides = overrides_from_assignments(["planner.contact_uncertainty.position=0.002",
                                          "planner.contact_uncertainty.normal=0.087"])
    scenario = LoadScenario(scenario_name="wrench_grasp", overrides=overrides)
    uncertainty = scenario.planner.contact_uncertainty
    assert (uncertainty.position, uncertainty.normal, uncertainty.curvature) == (0.002, 0.087, 0.0)
    plain = LoadScenario(scenario_name="wrench_grasp").planner.contact_uncertainty
    assert (plain.position, plain.normal, plain.curvature) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("name, overrides, pattern", [
    ("hammer_grasp", "{}", r"unknown scenario 'hammer_grasp'; known: .*wrench_grasp"),
    ("wrench_grasp", "{planner: {min_forse: 1.0}}", r"cannot set planner.min_forse.*unknown"),
    ("wrench_grasp", "{planner: {min_force: strong}}",
     r"cannot set planner.min_force = 'strong'"),
    ("wrench_grasp", "{feedback: telepathy}", r"feedback must be one of .* got 'telepathy'"),
    ("wrench_grasp", "{duration: -1}", r"duration must be finite and > 0, got -1"),
    ("wrench_grasp", "{hand_gains: {p: -5.0}}", r"hand_gains.p \(or null\) must be finite and >= 0, got -5.0"),
    ("wrench_grasp", "{planner: {solver: socp, objective: min_norm}}",
     r"ForcePlannerParams.objective='min_norm' is not supported with solver='socp'"),
    ("wrench_grasp", "{planner: {solver: socp, edges: 8}}",
     r"ForcePlannerParams.edges=8 is not supported with solver='socp'"),
    ("cube_pivot", "{planner: {solver: socp}}",
     r"ForcePlannerParams.solver='socp' is not supported with a trajectory"),
    ("wrench_grasp", "{planner: {contact_uncertainty: {normal: -0.1}}}",
     r"ForcePlannerParams.contact_uncertainty.normal must be finite and >= 0, got -0.1"),
    ("wrench_grasp", "{planner: {contact_uncertainty: {spread: 0.1}}}",
     r"cannot set planner.contact_uncertainty.spread"),
    ("wrench_grasp", "{metrics: {max_angle_rms: 1.0}}",
     r"metrics.max_angle_rms=1.0 is not used: it judges pivots, and this scenario is a grasp"),
    ("cube_pivot", "{metrics: {max_rotation: null}}",
     r"metrics.max_rotation=None is not used: it judges grasps, and this scenario is a pivot "
     r"\(judged by metrics.max_angle_rms, max_pivot_slip, max_non_fingertip_contact\)"),
    ("wrench_grasp", "{metrics: {max_non_fingertip_contact: -0.1}}",
     r"metrics.max_non_fingertip_contact \(or null\) must be finite and >= 0, got -0.1"),
    ("screwdriver_pivot", "{metrics: {lift_height: 0.0}}",
     r"metrics.lift_height=0.0 is not used: .*; leave it unset \(0.05\)"),
    ("cube_pivot", "{planner: {replan_distance: 0.01}}",
     r"planner: ForcePlannerParams.replan_distance=0.01 is not used: a trajectory \(pivoting\)"
     r" is planned along its own contacts"),
    ("wrench_grasp", "{estimator: {extrinsic_weight: 2.0}}",
     r"estimator: ForceEstimatorParams.extrinsic_weight=2.0 is not used: method 'projection' "
     r"does not use it"),
    ("wrench_grasp", "{estimator: {method: raw, prior: none}}",
     r"ForceEstimatorParams.prior='none' is not used: method 'raw' does not use it"),
])
def test_bad_scenarios_name_what_is_wrong(name, overrides, pattern):
    with pytest.raises(ValueError, match=pattern):
        LoadScenario(scenario_name=name, overrides=overrides)


def test_each_kind_sets_its_own_success_criteria():
    """A grasp may set the grasp criteria and a pivot the pivot's (the negative control of
    the errors above: the same fields are accepted on the kind they judge)."""
    assert LoadScenario(scenario_name="wrench_grasp",
                        overrides="{metrics: {max_rotation: 2.0, lift_height: 0.0}}").metrics \
        .max_rotation == 2.0
    assert LoadScenario(scenario_name="cube_pivot",
                        overrides="{metrics: {max_angle_rms: 1.0}}").metrics.max_angle_rms == 1.0
    assert LoadScenario(scenario_name="wrench_grasp",  # replanned from the sensed contacts
                        overrides="{planner: {replan_angle: 0.1}}").planner.replan_angle == 0.1
    for name in ("wrench_grasp", "cube_pivot"):  # a criterion of both kinds
        for value in (0.2, None):
            assert LoadScenario(scenario_name=name, overrides={"metrics": {
                "max_non_fingertip_contact": value}}).metrics.max_non_fingertip_contact == value
    assert LoadScenario(scenario_name="cube_pivot",  # extrinsic_qp: the weight is used
                        overrides="{estimator: {extrinsic_weight: 2.0}}").estimator \
        .extrinsic_weight == 2.0


def test_check_changes_nothing():
    scenario = LoadScenario(scenario_name="sphere_pinch",
                            overrides={"admittance": {"stiffness": 40.0}})
    before = copy.deepcopy(scenario)
    scenario.check()
    for key in ("grasp", "estimator", "planner", "admittance", "pivot", "arm_motion"):
        assert getattr(scenario, key) == getattr(before, key)


@pytest.mark.parametrize("key", ["estimator", "planner", "admittance", "effort_check"])
def test_the_systems_fingers_are_the_grasps_not_a_setting(key):
    """The station builds every system with grasp.fingers: no Params has a fingers field,
    so setting one is an unknown field, named."""
    assert "fingers" not in {field.name for field in dc.fields(getattr(Scenario(), key))}
    with pytest.raises(ValueError, match=re.escape(f"cannot set {key}.fingers")):
        LoadScenario(scenario_name="wrench_grasp", overrides={key: {"fingers": ["thumb"]}})


def test_no_params_dataclass_has_a_fingers_field():
    import importlib
    import pkgutil

    import geodex_drake
    found = {}
    for info in pkgutil.walk_packages(geodex_drake.__path__, "geodex_drake."):
        if info.name.endswith("__main__"):
            continue
        for name, value in vars(importlib.import_module(info.name)).items():
            if name.endswith("Params") and dc.is_dataclass(value):
                found[name] = {field.name for field in dc.fields(value)}
    assert {"ForceEstimatorParams", "ForcePlannerParams", "AdmittanceParams",
            "EffortCheckParams", "TactileSensorParams", "PivotTrackingParams"} <= set(found)
    assert [name for name, fields in found.items() if "fingers" in fields] == []


def test_the_socp_loads_where_it_plans_everything_set():
    scenario = LoadScenario(scenario_name="wrench_grasp", overrides={"planner": {"solver": "socp"}})
    assert (scenario.planner.solver, scenario.planner.edges) == ("socp", None)
    scenario = LoadScenario(scenario_name="cube_pivot", overrides={"planner": {"edges": 8}})
    assert scenario.planner.planner_options()["edges"] == 8


def test_bad_assignment():
    with pytest.raises(ValueError, match=r"--set expects KEY=VALUE, got 'planner.min_force'"):
        overrides_from_assignments(["planner.min_force"])


def test_missing_scenario_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="scenario file not found"):
        LoadScenario(scenario_name="wrench_grasp", filename=tmp_path / "none.yaml")
    assert scenario_file().name == "geodex.scenarios.yaml"


@pytest.mark.parametrize("fingers", [["thumb", "pinky"], ["index", "index"], []])
def test_bad_grasp_fingers_are_refused_naming_the_key(fingers):
    scenario = LoadScenario(scenario_name="wrench_grasp")
    scenario.grasp.fingers = fingers
    with pytest.raises(ValueError, match="grasp.fingers"):
        scenario.check()


def test_a_sensor_preset_sets_its_fields_below_the_scenarios_own(tmp_path):
    hardware = LoadScenario(scenario_name="wrench_grasp")
    assert hardware.sensor == "hardware" and hardware.tactile.finger_bias_range == [0.0, 0.0]
    paper = LoadScenario(scenario_name="wrench_grasp", overrides={"sensor": "paper"})
    assert paper.tactile.finger_bias_range == [0.0, 0.5]
    assert paper.tactile.enable_force_error and paper.tactile.enable_noise  # on top
    ideal = LoadScenario(scenario_name="wrench_grasp", overrides={"sensor": "ideal"})
    assert not any((ideal.tactile.enable_threshold, ideal.tactile.enable_hysteresis,
                    ideal.tactile.enable_force_error, ideal.tactile.enable_noise,
                    ideal.tactile.enable_saturation))
    # An override of a preset's field wins; so does the scenario file's tactile section.
    noisy = LoadScenario(scenario_name="wrench_grasp", overrides={
        "sensor": "ideal", "tactile": {"enable_noise": True}})
    assert noisy.tactile.enable_noise and not noisy.tactile.enable_threshold
    path = tmp_path / "scenarios.yaml"
    path.write_text(scenario_file().read_text().replace(
        "  object: wrench\n", "  object: wrench\n  sensor: paper\n"
        "  tactile: {finger_bias_range: [0.2, 0.3]}\n", 1))
    mine = LoadScenario(scenario_name="wrench_grasp", filename=path)
    assert mine.sensor == "paper" and mine.tactile.finger_bias_range == [0.2, 0.3]
    with pytest.raises(ValueError, match=r"sensor must be one of \('ideal', 'hardware', "
                                         r"'paper', 'saturating'\), got 'perfect'"):
        LoadScenario(scenario_name="wrench_grasp", overrides={"sensor": "perfect"})


def test_a_scenario_built_in_code_gets_its_preset_or_a_clear_error():
    """Scenario(sensor=...) in code: the preset is LoadScenario's to apply, so a scenario
    whose tactile has none of its preset's fields is refused, naming the fix (it used to run
    the hardware sensor under the preset's name); sensor_preset_params applies it."""
    import dataclasses as dc

    from geodex_drake.station.scenario import sensor_preset_params
    loaded = LoadScenario(scenario_name="wrench_grasp")
    for sensor in ("paper", "ideal", "saturating"):
        with pytest.raises(ValueError, match=rf"sensor='{sensor}' is not applied: .*"
                                             rf"sensor_preset_params\('{sensor}', tactile\)"):
            dc.replace(loaded, sensor=sensor).check()
    paper = dc.replace(loaded, sensor="paper", tactile=sensor_preset_params("paper"))
    paper.check()
    assert paper.tactile.finger_bias_range == [0.0, 0.5] and paper.tactile.enable_noise
    dc.replace(loaded, sensor="hardware").check()  # the defaults are hardware's
    kept = sensor_preset_params("ideal", sensor_preset_params("paper"),
                                keep=["enable_noise", "finger_bias_range"])
    assert kept.enable_noise and not kept.enable_threshold
    assert kept.finger_bias_range == [0.0, 0.5]
    # Every field a preset sets is decided by the preset named: "ideal" has no bias.
    assert sensor_preset_params("ideal", sensor_preset_params("paper")).finger_bias_range \
        == [0.0, 0.0]
    with pytest.raises(ValueError, match=r"keep must name TactileSensorParams fields, got "
                                         r"\['enable_nois'\]"):
        sensor_preset_params("ideal", keep=["enable_nois"])
    with pytest.raises(ValueError, match="sensor must be one of .* got 'perfect'"):
        sensor_preset_params("perfect")


def test_the_saturating_preset_puts_the_thumb_of_every_grasp_in_saturation():
    """`--sensor saturating`: the paper level, and the thumb (the first finger of every grasp)
    saturates at 2 N in total with a tenth of its taxels dead; an override of one of its
    fields wins, and the presets' mappings are not shared between scenarios."""
    for name in scenario_names():
        scenario = LoadScenario(scenario_name=name, overrides={"sensor": "saturating"})
        assert scenario.grasp.fingers[0] == "thumb"
        assert scenario.tactile.finger_saturation == {"thumb": 2.0}
        assert scenario.tactile.unresponsive_taxel_fraction == {"thumb": 0.1}
        assert scenario.tactile.finger_bias_range == [0.0, 0.5]
    first = LoadScenario(scenario_name="wrench_grasp", overrides={"sensor": "saturating"})
    first.tactile.finger_saturation["index"] = 1.0
    second = LoadScenario(scenario_name="wrench_grasp", overrides={"sensor": "saturating"})
    assert second.tactile.finger_saturation == {"thumb": 2.0}
    mine = LoadScenario(scenario_name="wrench_grasp", overrides=overrides_from_assignments(
        ["sensor=saturating", "tactile.finger_saturation.index=1.5"]))
    assert mine.tactile.finger_saturation == {"index": 1.5}  # the override, not the preset's
    assert mine.tactile.unresponsive_taxel_fraction == {"thumb": 0.1}
    off = LoadScenario(scenario_name="wrench_grasp", overrides=overrides_from_assignments(
        ["sensor=saturating", "tactile.unresponsive_taxel_fraction={}"]))
    assert off.tactile.unresponsive_taxel_fraction == {}
    for sensor in ("ideal", "hardware", "paper"):
        tactile = LoadScenario(scenario_name="wrench_grasp", overrides={"sensor": sensor}).tactile
        assert (tactile.finger_saturation, tactile.finger_taxel_saturation,
                tactile.unresponsive_taxel_fraction) == ({}, {}, {})
    with pytest.raises(ValueError, match=r"tactile: TactileSensorParams\.unresponsive_taxel_"
                                         r"fraction\.thumb must be in \[0, 1\], "
                                         r"got 2\.0"):
        LoadScenario(scenario_name="wrench_grasp",
                     overrides={"tactile": {"unresponsive_taxel_fraction": {"thumb": 2.0}}})


def test_a_key_given_twice_is_an_error_not_a_silent_override(tmp_path):
    """YAML keeps the last of two equal keys: the cube's scenario once set its admittance
    twice, and the second line silently undid the first. Now the file is refused, naming
    the key and both lines; a key merged in with << may still be overridden."""
    text = scenario_file().read_text()
    assert "{<<: *grasp_nominal, fr3_joint1: -0.3}" in text  # a merge, then an override
    path = tmp_path / "scenarios.yaml"
    path.write_text(text.replace("  object: wrench\n",
                                 "  object: wrench\n  duration: 3.0\n  duration: 4.0\n", 1))
    with pytest.raises(ValueError, match=r"(?s)duplicate key 'duration' \(first given on "
                                         r"line \d+\).*line \d+"):
        LoadScenario(scenario_name="wrench_grasp", filename=path)
    with pytest.raises(ValueError, match="duplicate key 'duration'"):
        LoadScenario(scenario_name="wrench_grasp", overrides="{duration: 3.0, duration: 4.0}")
    assert LoadScenario(scenario_name="wrench_grasp", overrides="{duration: 3.0}").duration == 3.0


def test_tactile_fields_of_the_hydroelastic_skin_are_refused_with_point_contact():
    """scale_to_solver_force and project_onto_taxel_normals shape the hydroelastic pressure
    field; with point contact on the fingertips (the scenarios' fast model) nothing reads
    them. The fine model takes them (the negative control)."""
    for field, value in (("scale_to_solver_force", False), ("project_onto_taxel_normals", True)):
        with pytest.raises(ValueError, match=re.escape(
                f"tactile.{field}={value!r} is not used: they shape the hydroelastic pressure "
                f"field, and fingertip_contact.model is 'point'")):
            LoadScenario(scenario_name="wrench_grasp", overrides={"tactile": {field: value}})
        scenario = LoadScenario(scenario_name="wrench_grasp", overrides={
            "tactile": {field: value}, "fingertip_contact": {"model": "hydroelastic"}})
        assert getattr(scenario.tactile, field) == value


def test_feedback_none_leaves_the_admittance_params_as_given():
    """The control condition is a mode of the controller: the station's controller has the
    scenario's AdmittanceParams unchanged (closing force and feed-forward included) and
    runs without force feedback; with feedback estimated it runs with it."""
    from geodex_drake.station.station import MakeStation
    for feedback in ("none", "estimated"):
        scenario = LoadScenario(scenario_name="sphere_pinch", overrides={
            "feedback": feedback, "admittance": {"closing_force": 0.7}})
        before = copy.deepcopy(scenario.admittance)
        controller = MakeStation(scenario).GetSubsystemByName("admittance_controller")
        assert scenario.admittance == before
        assert controller.params == before and controller.params.closing_force == 0.7
        assert controller.params.feedforward and controller.force_feedback == (feedback != "none")


SPEC_CLASSES = ("GraspSpec", "ArmMotion", "PivotSpec", "HandGains", "MetricsSpec", "RobotSpec")


def spec_instances():
    """(owner name, instance) of the Scenario and each of its spec classes, as loaded."""
    scenario = LoadScenario(scenario_name="cube_pivot")
    return [("Scenario", scenario), ("GraspSpec", scenario.grasp),
            ("ArmMotion", scenario.arm_motion), ("PivotSpec", scenario.pivot),
            ("HandGains", scenario.hand_gains), ("MetricsSpec", scenario.metrics),
            ("RobotSpec", scenario.robot)]


def test_a_misspelt_attribute_is_refused_naming_the_fields():
    """scenario.sensr = "paper" used to add an attribute that nothing reads (the sensor
    stayed "hardware", silently); now it raises AttributeError naming the attribute, the
    closest field and the fields, on the Scenario and each of its spec classes."""
    scenario = LoadScenario(scenario_name="wrench_grasp")
    with pytest.raises(AttributeError, match=r"Scenario has no field 'sensr' \(did you mean "
                                             r"'sensor'\?\); its fields: description, .*sensor"):
        scenario.sensr = "paper"
    assert scenario.sensor == "hardware" and not hasattr(scenario, "sensr")
    for owner, instance in spec_instances():
        first = dc.fields(instance)[0].name
        with pytest.raises(AttributeError, match=rf"{owner} has no field '{first}x'.*"
                                                 rf"its fields: {first}, "):
            setattr(instance, f"{first}x", 1.0)
    scenario.sensor = "paper"  # a field is set as before (the negative control)
    assert scenario.sensor == "paper"


def test_the_scenario_still_copies_replaces_pickles_and_loads():
    """The refusal of unknown attributes leaves construction, dataclasses.replace,
    copy.deepcopy, pickling (of the spec classes: a Scenario holds pydrake's ModelDirective
    and MultibodyPlantConfig, which do not pickle) and yaml_load_typed working."""
    import pickle

    from pydrake.common.yaml import yaml_load_typed

    from geodex_drake.station import scenario as module
    for owner, instance in spec_instances():
        copied = copy.deepcopy(instance)
        assert type(copied) is getattr(module, owner) and copied is not instance
        replaced = dc.replace(instance)
        for field in dc.fields(instance):
            if field.name not in ("directives", "plant_config"):  # pydrake: no __eq__
                assert getattr(copied, field.name) == getattr(instance, field.name)
                assert getattr(replaced, field.name) == getattr(instance, field.name)
        if owner != "Scenario":
            assert pickle.loads(pickle.dumps(instance)) == instance
    grasp = yaml_load_typed(schema=module.GraspSpec, data="{fingers: [thumb, index]}")
    assert grasp.fingers == ["thumb", "index"] and grasp.squeeze == 0.0005
    scenario = yaml_load_typed(schema=Scenario, data="{sensor: paper, metrics: {lift_end: 5}}",
                               defaults=Scenario())
    assert (scenario.sensor, scenario.metrics.lift_end) == ("paper", 5.0)
    with pytest.raises(RuntimeError, match=r"\['sensr'\] were unknown"):
        yaml_load_typed(schema=Scenario, data="{sensr: paper}")


@pytest.mark.parametrize("loaded, assigned, field, value, preset", [
    ("ideal", "hardware", "enable_threshold", False, True),
    ("saturating", "paper", "finger_saturation", {"thumb": 2.0}, {}),
    ("paper", "hardware", "finger_bias_range", [0.0, 0.5], [0.0, 0.0]),
])
def test_a_sensor_assigned_after_loading_must_agree_with_the_tactile(loaded, assigned, field,
                                                                     value, preset):
    """scenario.sensor = X after LoadScenario used to leave the loaded preset's values in
    tactile, and the run used one sensor under another's name. Now check() refuses it,
    naming the field, its value, the preset's value and the fix, and rewrites nothing; the
    fix gives what LoadScenario gives for that sensor (the negative control)."""
    from geodex_drake.station.scenario import sensor_preset_params
    scenario = LoadScenario(scenario_name="wrench_grasp", overrides={"sensor": loaded})
    scenario.sensor = assigned
    before = copy.deepcopy(scenario.tactile)
    with pytest.raises(ValueError, match=re.escape(
            f"tactile.{field}={value!r} disagrees with sensor={assigned!r}, whose preset gives "
            f"{preset!r}: set tactile=sensor_preset_params({assigned!r}, tactile) to apply "
            f"the preset")):
        scenario.check()
    assert scenario.tactile == before
    scenario.tactile = sensor_preset_params(assigned, scenario.tactile)
    scenario.check()
    assert scenario.tactile == LoadScenario(scenario_name="wrench_grasp",
                                            overrides={"sensor": assigned}).tactile


def test_the_tactile_fields_a_scenario_sets_are_kept_and_not_held_to_its_preset():
    """A tactile field set by an override (nested or dotted) stays over the preset, and
    check() accepts it, also after dataclasses.replace and copy.deepcopy; a field set to
    the default is not taken for a preset that was never applied. On assigning another
    sensor, the fix that check() names keeps the explicit fields."""
    from geodex_drake.station.scenario import sensor_preset_params
    noisy = LoadScenario(scenario_name="wrench_grasp",
                         overrides={"sensor": "ideal", "tactile.enable_noise": True})
    assert noisy.tactile.enable_noise and not noisy.tactile.enable_threshold
    for scenario in (dc.replace(noisy, duration=2.0), copy.deepcopy(noisy)):
        scenario.check()
        assert scenario.tactile.enable_noise
    unbiased = LoadScenario(scenario_name="wrench_grasp", overrides={
        "sensor": "paper", "tactile": {"finger_bias_range": [0.0, 0.0]}})
    assert unbiased.tactile.finger_bias_range == [0.0, 0.0]
    noisy.sensor = "paper"
    with pytest.raises(ValueError, match=re.escape(
            "sensor='paper' is not applied: tactile has the defaults of every field the preset "
            "sets (finger_bias_range); load the scenario with LoadScenario, or set tactile="
            "sensor_preset_params('paper', tactile, keep=['enable_noise'])")):
        noisy.check()
    noisy.tactile = sensor_preset_params("paper", noisy.tactile, keep=["enable_noise"])
    noisy.check()
    assert noisy.tactile.enable_noise and noisy.tactile.enable_threshold
    with pytest.raises(ValueError, match=r"'_tactile_given' is not a scenario field"):
        LoadScenario(scenario_name="wrench_grasp", overrides={"_tactile_given": ["sensor"]})


@pytest.mark.parametrize("robot, pattern", [
    ({"hand": ""}, "robot.hand must be a non-empty name, got ''"),
    ({"hand_root": " "}, "robot.hand_root must be a non-empty name, got ' '"),
    ({"arm": ""}, "robot.arm (or null) must be a non-empty name, got ''"),
    ({"fingertips": {}}, "robot.fingertips (or null) must map one or more finger names to "
                         "distinct fingertip body names, got {}"),
    ({"fingertips": {"thumb": "thumb_tip", "index": "thumb_tip"}},
     "distinct fingertip body names, got {'thumb': 'thumb_tip', 'index': 'thumb_tip'}"),
    ({"taxel_layout": "no/such_layout.yaml"}, "robot.taxel_layout='no/such_layout.yaml' is "
                                              "not a file (looked for /"),
    ({"arm": None, "flange": "fr3_link7"}, "robot.flange='fr3_link7' is not used: robot.arm "
                                           "is null (no arm); leave it unset ('fr3_link8')"),
    ({"arm": None}, "]]) is not used: robot.arm is null (no arm); leave arm_motion unset"),
    ({"fingertips": {"thumb": "thumb_tip", "index": "index_tip"}},
     "grasp.fingers must be distinct names from ('thumb', 'index'), got ['thumb', 'index', "
     "'middle']"),
])
def test_a_bad_robot_is_refused_naming_the_field(robot, pattern):
    """RobotSpec.check, from Scenario.check: names, the fingertips, the layout file, the
    settings an armless robot does not read, and the grasp's fingers against the hand's."""
    with pytest.raises(ValueError, match=re.escape(pattern)):
        LoadScenario(scenario_name="wrench_grasp", overrides={"robot": robot})


def test_a_robot_of_other_fingers_or_no_arm_loads(tmp_path):
    """The negative controls of the refusals above: a hand whose fingers have other names
    carries a grasp of those names (GraspSpec.check used to hold grasp.fingers to the
    Allegro's); an armless robot with the arm's motion unset, a layout file given by path."""
    from geodex_drake._paths import models_dir
    from geodex_drake.models.taxels import TAXEL_FILE
    hand = {"thumb": "thumb_tip", "first": "index_tip"}
    scenario = LoadScenario(scenario_name="sphere_pinch", overrides={
        "robot": {"fingertips": hand}, "grasp": {"fingers": ["thumb", "first"]}})
    assert scenario.robot.layout().fingers == ("thumb", "first")
    assert scenario.grasp.fingers == ["thumb", "first"]
    with pytest.raises(ValueError, match=re.escape(
            "grasp.fingers must be distinct names from ('thumb', 'index', 'middle', 'ring'), "
            "got ['thumb', 'first']")):
        LoadScenario(scenario_name="sphere_pinch", overrides={"grasp": {"fingers": ["thumb",
                                                                                 "first"]}})
    layout = tmp_path / "taxels.yaml"
    layout.write_text((models_dir() / TAXEL_FILE).read_text())
    armless = LoadScenario(scenario_name="wrench_grasp", overrides={
        "robot": {"arm": None, "taxel_layout": str(layout)},
        "arm_motion": {"times": [0.0], "offsets": [[0.0, 0.0, 0.0]]}})
    assert armless.robot.arm is None and armless.robot.layout().source == str(layout)
    layout.write_text("taxels: []\n")
    with pytest.raises(ValueError, match=r"robot.taxel_layout: malformed taxel layout file"):
        LoadScenario(scenario_name="wrench_grasp", overrides={"robot": {"taxel_layout":
                                                                        str(layout)}})


def test_a_scenario_without_a_description_loads(tmp_path):
    from geodex_drake.station.scenario import scenario_names
    path = tmp_path / "mine.yaml"
    path.write_text("mine: {object: wrench, directives: []}\n")
    assert scenario_names(path) == {"mine": ""}
