"""MotionCapture (systems/motion_capture.py): the exact pose without noise, the noise's
spread against its parameters, and the sampling."""

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from geodex_drake.systems.motion_capture import (
    AddMotionCaptureNoise, MotionCapture, MotionCaptureParams)

X_WO = RigidTransform(RollPitchYaw(0.4, -0.3, 1.2), [0.5, -0.1, 0.2])


def station(params, *, noise=True):
    """A plant with one body welded at X_WO and its motion capture."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(0.0))
    body = plant.AddRigidBody("object", SpatialInertia.SolidSphereWithMass(0.1, 0.03))
    plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WO)
    plant.Finalize()
    mocap = builder.AddNamedSystem("mocap", MotionCapture(plant, body, params))
    builder.Connect(plant.get_body_poses_output_port(), mocap.get_body_poses_input_port())
    if noise:
        AddMotionCaptureNoise(builder, mocap)
    builder.ExportOutput(mocap.get_pose_output_port(), "pose")
    return builder.Build()


def errors(X):
    """(position error [m], rotation vector of R R_WO^T [rad])."""
    R_err = X.rotation() @ X_WO.rotation().inverse()
    angle_axis = R_err.ToAngleAxis()
    return X.translation() - X_WO.translation(), angle_axis.angle() * angle_axis.axis()


def test_zero_std_gives_the_exact_pose_without_the_noise_input():
    diagram = station(MotionCaptureParams(position_std=0.0, angle_std_deg=0.0), noise=False)
    context = diagram.CreateDefaultContext()
    assert diagram.GetOutputPort("pose").Eval(context).IsExactlyEqualTo(X_WO)  # before a sample
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(0.05)
    assert diagram.GetOutputPort("pose").Eval(context).IsExactlyEqualTo(X_WO)


def test_noise_needs_its_input():
    diagram = station(MotionCaptureParams(), noise=False)
    with pytest.raises(RuntimeError, match="'noise_draws' is not connected.*AddMotionCaptureNoise"):
        diagram.GetOutputPort("pose").Eval(diagram.CreateDefaultContext())


def test_noise_spread_matches_the_parameters():
    """Over 600 samples the per-axis standard deviations of the position and rotation
    errors are those asked for (a 20% band: the estimate's own spread is under 3%), and
    larger parameters give a larger spread (the negative control)."""
    spreads = {}
    for scale in (1.0, 4.0):
        params = MotionCaptureParams(position_std=0.0004 * scale, angle_std_deg=0.05 * scale)
        diagram = station(params)
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        diagram.SetRandomContext(context, RandomGenerator(7))
        pose = diagram.GetOutputPort("pose")
        samples = []
        for k in range(600):
            simulator.AdvanceTo((k + 0.5) * params.period)
            samples.append(np.r_[errors(pose.Eval(context))])
        samples = np.array(samples)
        position_std = np.sqrt(np.mean(samples[:, :3] ** 2))
        angle_std = np.sqrt(np.mean(samples[:, 3:] ** 2))
        assert position_std == pytest.approx(params.position_std, rel=0.2)
        assert angle_std == pytest.approx(np.radians(params.angle_std_deg), rel=0.2)
        assert np.all(np.abs(samples.mean(axis=0)) < 0.3 * np.r_[
            [params.position_std] * 3, [np.radians(params.angle_std_deg)] * 3])
        spreads[scale] = position_std, angle_std
    assert spreads[4.0][0] > 2 * spreads[1.0][0] and spreads[4.0][1] > 2 * spreads[1.0][1]


def test_the_pose_is_sampled_and_held_between_samples():
    params = MotionCaptureParams()
    diagram = station(params)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(3))
    pose = diagram.GetOutputPort("pose")
    simulator.AdvanceTo(0.1 * params.period)
    first = RigidTransform(pose.Eval(context))   # a copy: Eval gives the cache's value
    assert not first.IsExactlyEqualTo(X_WO)              # noisy
    simulator.AdvanceTo(0.9 * params.period)
    assert pose.Eval(context).IsExactlyEqualTo(first)    # held
    simulator.AdvanceTo(1.1 * params.period)
    second = RigidTransform(pose.Eval(context))
    assert not second.IsExactlyEqualTo(first)            # the next sample
    assert second.IsNearlyEqualTo(X_WO, 0.01)


def test_measure_applies_the_draws_in_their_units():
    """One draw of 1 along x moves the position by position_std [m]; one along the
    rotation's z turns it by angle_std_deg about W's z."""
    params = MotionCaptureParams(position_std=0.002, angle_std_deg=2.0)
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(0.0))
    body = plant.AddRigidBody("object", SpatialInertia.SolidSphereWithMass(0.1, 0.03))
    plant.Finalize()
    mocap = MotionCapture(plant, body, params)
    X = mocap.measure(X_WO, [1.0, 0.0, 0.0, 0.0, 0.0, -1.0])
    np.testing.assert_allclose(X.translation(), X_WO.translation() + [0.002, 0, 0], atol=1e-15)
    expected = RotationMatrix.MakeZRotation(np.radians(-2.0)) @ X_WO.rotation()
    np.testing.assert_allclose(X.rotation().matrix(), expected.matrix(), atol=1e-14)


@pytest.mark.parametrize("field, value, message", [
    ("period", 0.0, "MotionCaptureParams.period must be finite and > 0"),
    ("position_std", -0.001, "MotionCaptureParams.position_std must be"),
    ("angle_std_deg", float("nan"), "MotionCaptureParams.angle_std_deg must be"),
])
def test_params_are_checked(field, value, message):
    with pytest.raises(ValueError, match=message):
        MotionCaptureParams(**{field: value}).check()
