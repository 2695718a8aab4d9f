"""The pivot's reference: angles, the turn about the pivot, the planned contacts."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from geodex_drake.pivot import (ObjectAngle, PlannedPivotContacts, ReferenceAngle,
                                TurnAboutPivot)
from geodex_drake.scenario import LoadScenario

SPEC = LoadScenario(scenario_name="cube_pivot").pivot
X_WO0 = RigidTransform(RotationMatrix.MakeZRotation(np.radians(58.0)), [0.55, 0.0, 0.04])


def test_reference_angle_holds_then_turns_smoothly():
    t0, t1 = SPEC.times
    angles = ReferenceAngle(SPEC, [0.0, t0, (t0 + t1) / 2, t1, t1 + 1.0])
    np.testing.assert_allclose(angles, [58.0, 58.0, 44.0, 30.0, 30.0])
    # Zero speed at both ends of the turn.
    eps = 1e-4
    for t in (t0, t1):
        assert abs(ReferenceAngle(SPEC, t + eps) - ReferenceAngle(SPEC, t - eps)) < 1e-5


def test_turn_keeps_the_pivot_and_object_angle_reads_it_back():
    X = TurnAboutPivot(SPEC, X_WO0, -20.0)
    p_OP = np.asarray(SPEC.point)
    np.testing.assert_allclose(X @ (X_WO0 @ p_OP), X_WO0 @ p_OP, atol=1e-15)
    R = [(X @ X_WO0).rotation().matrix(), X_WO0.rotation().matrix()]
    np.testing.assert_allclose(ObjectAngle(SPEC, X_WO0.rotation().matrix(), R), [38.0, 58.0])
    # A tilt about another axis is not counted as a turn about the pivot axis.
    tilt = RotationMatrix.MakeXRotation(0.1).matrix() @ X_WO0.rotation().matrix()
    assert ObjectAngle(SPEC, X_WO0.rotation().matrix(), [tilt])[0] == pytest.approx(58.0,
                                                                                  abs=1e-9)


def test_planned_contacts_follow_the_turn():
    scenario = LoadScenario(scenario_name="cube_pivot")
    planned = PlannedPivotContacts(scenario.pivot, scenario.grasp, X_WO0,
                                   com_O=scenario.object_params.com)
    T = len(planned.times)
    assert T == SPEC.steps + 1 and planned.times[0] == 0.0
    assert planned.finger_points.shape == (T, 2, 3)
    assert planned.extrinsic_points.shape == (T, 4, 3)
    # The corner on the pivot edge stays put, the bottom stays on the table, and the
    # finger contacts stay 8 cm apart.
    np.testing.assert_allclose(planned.extrinsic_points[:, 0] - planned.extrinsic_points[0, 0], 0.0,
                               atol=1e-12)
    np.testing.assert_allclose(planned.extrinsic_points[..., 2], 0.0, atol=1e-12)
    gaps = np.linalg.norm(planned.finger_points[:, 0] - planned.finger_points[:, 1], axis=1)
    np.testing.assert_allclose(gaps, 0.08, atol=1e-12)
    # The COM turns with the object about the pivot point, which stays put.
    com_O, p_WP = np.asarray(scenario.object_params.com), X_WO0 @ np.asarray(SPEC.point)
    np.testing.assert_allclose(planned.com[0], X_WO0 @ com_O, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(planned.com - p_WP, axis=1),
                               np.linalg.norm(X_WO0 @ com_O - p_WP), atol=1e-12)
    final_x_axis = planned.finger_normals[-1, 1] * -1  # index normal is -y_O
    assert np.degrees(np.arctan2(-final_x_axis[0], final_x_axis[1])) == pytest.approx(30.0)


@pytest.mark.parametrize("overrides, pattern", [
    ({"pivot": {"times": [3.0, 2.0]}}, r"pivot.times must be \[start, end\]"),
    ({"pivot": {"arm_fraction": 1.5}}, r"pivot.arm_fraction must be in \[0, 1\], got 1.5"),
    ({"pivot": {"axis": [0, 0, 0]}}, r"pivot.axis must be 3 finite numbers not all zero"),
    ({"arm_motion": {"times": [0.0, 1.0], "offsets": [[0, 0, 0], [0, 0, 0.05]]}},
     r"arm_motion=ArmMotion\(times=\[0.0, 1.0\].* is not used with a pivot"),
])
def test_bad_pivots_name_what_is_wrong(overrides, pattern):
    with pytest.raises(ValueError, match=pattern):
        LoadScenario(scenario_name="cube_pivot", overrides=overrides)
