"""The station builds for every scenario, and a short run logs and scores it."""

import numpy as np
import pytest

from geodex_drake.experiment import RunExperiment
from geodex_drake.models.taxels import FINGERS
from geodex_drake.scenario import LoadScenario, ScenarioNames
from geodex_drake.station import MakeStation

SUBSYSTEMS = {"plant", "scene_graph", "tactile_sensor", "force_estimator", "force_planner",
              "admittance_controller", "raw_forces", "object_pose", "arm_trajectory",
              "gravity_compensation"}


@pytest.mark.parametrize("name", list(ScenarioNames()))
def test_station_builds_with_named_subsystems(name):
    diagram = MakeStation(LoadScenario(scenario_name=name), meshcat=None)
    names = {system.get_name() for system in diagram.GetSystems()}
    assert SUBSYSTEMS <= names
    plant = diagram.GetSubsystemByName("plant")
    context = plant.GetMyContextFromRoot(diagram.CreateDefaultContext())
    # The default context is the grasp: each finger's skin on its contact point.
    scenario = LoadScenario(scenario_name=name)
    body = plant.GetBodyByName(scenario.object)
    X_WO = body.EvalPoseInWorld(context)
    for finger, p_OC, n_O in zip(scenario.grasp.fingers, scenario.grasp.contact_points,
                                 scenario.grasp.contact_normals):
        p_WF = plant.GetFrameByName(f"{finger}_tip").CalcPoseInWorld(context).translation()
        n_O = np.asarray(n_O) / np.linalg.norm(n_O)
        skin_point = X_WO.inverse() @ p_WF + 0.012 * n_O  # `squeeze` deep in the object
        assert np.linalg.norm(skin_point - (p_OC + scenario.grasp.squeeze * n_O)) < 2e-4  # IK: 1e-4 a side


@pytest.mark.parametrize("feedback", ["estimated", "raw"])
@pytest.mark.parametrize("name", list(ScenarioNames()))
def test_a_short_run_logs_every_signal(name, feedback):
    scenario = LoadScenario(scenario_name=name, overrides={"duration": 0.3, "feedback": feedback})
    result = RunExperiment(scenario, progress=False)
    k = len(result.times)
    assert k >= 30 and result.times[-1] == pytest.approx(0.3, abs=0.011)
    for signal in (result.desired, result.estimated, result.raw, result.true):
        assert signal.shape == (k, len(FINGERS), 3) and np.all(np.isfinite(signal))
    assert result.feedback == feedback and result.fingers == scenario.grasp.fingers
    # The grasp starts in contact: at least two fingers push on the object.
    grasp = [FINGERS.index(f) for f in scenario.grasp.fingers]
    assert np.sum(np.linalg.norm(result.true[-1], axis=1)[grasp] > 0.1) >= 2
    assert set(result.metrics) >= {"force_error_N", "force_error_true_N",
                                   "object_rotation_deg", "success"}


def test_hand_gains_override_the_models_joint_pd():
    def gains(overrides):
        diagram = MakeStation(LoadScenario(scenario_name="sphere_pinch", overrides=overrides))
        plant = diagram.GetSubsystemByName("plant")
        hand, arm = (plant.GetModelInstanceByName(name) for name in ("allegro_hand", "fr3"))
        return [[(g.p, g.d) for g in (plant.get_joint_actuator(i).get_controller_gains()
                                      for i in plant.GetJointActuatorIndices(instance))]
                for instance in (hand, arm)]

    (hand, arm) = gains({"hand_gains": {"p": 7.0, "d": 0.2}})
    (model_d, same_arm) = gains({"hand_gains": {"p": 50.0, "d": None}})  # None: the model's
    assert set(hand) == {(7.0, 0.2)} and set(model_d) == {(50.0, 0.1)}
    assert same_arm == arm and (5000.0, 200.0) in arm
