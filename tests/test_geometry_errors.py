"""Bad input gets a ValueError naming the argument and the value; infeasible
grasps raise PlanningError naming what binds."""

import numpy as np
import pytest

from geodex_drake.geometry import (ContactSet, ContactTrajectory, DegenerateContactsError, FEPlane,
                                   LinearEstimator, PlanningError, estimate_forces, plan_forces,
                                   plan_trajectory, plan_trajectory_arrays)

THREE = dict(positions=[[0.03, 0, 0], [-0.03, 0.02, 0], [-0.03, -0.02, 0]],
             normals=[[-1, 0, 0], [0.8, -0.6, 0], [0.8, 0.6, 0]],
             friction=0.9, sigma=0.5, mass=0.3)


def contacts(**changes):
    return ContactSet(**{**THREE, **changes})


@pytest.mark.parametrize("changes, pattern", [
    (dict(is_finger=[True, False, False]), r"at least 2 finger contacts.*got 1"),
    (dict(positions=[[0.03, 0, 0], [-0.03, 0.02, 0]]), r"normals must have shape \(2, 3\)"),
    (dict(normals=[[-1, 0, 0], [0, 0, 0], [0.8, 0.6, 0]]), r"normals\[1\] must be non-zero"),
    (dict(normals=[[-1, 0, 0], [np.nan, 0, 0], [0.8, 0.6, 0]]), r"normals must be in .*got nan"),
    (dict(positions=[[0.03, 0, 0], [np.inf, 0.02, 0], [-0.03, -0.02, 0]]),
     r"positions must be in \[-1000, 1000\] everywhere, got inf"),
    (dict(positions=[[0.03, 0], [0.03, 0], [0.03, 0]]), r"positions must have shape \(n, 3\)"),
    (dict(positions=[[0.03, 0, 0], [-0.03, 0.02], [-0.03, -0.02, 0]]),
     r"positions must be numbers"),                                   # ragged
    (dict(friction=0.0), r"friction must be in \(0, 1000\] everywhere, got 0.0"),
    (dict(friction=[0.9, -0.1, 0.9]), r"friction must be in \(0, 1000\] everywhere, got -0.1"),
    (dict(friction=1e300), r"friction must be in \(0, 1000\]"),       # once NaN margins
    (dict(friction="0.9"), r"friction must be numbers.*'0.9'"),
    (dict(friction=[0.9, 0.9]), r"friction must be a scalar or have shape \(3,\)"),
    (dict(sigma=0.0), r"sigma must be finite and > 0 everywhere, got 0.0"),
    (dict(sigma=[0.5, -1.0, 0.5]), r"sigma must be .*> 0 everywhere, got -1.0"),
    (dict(sigma=[0.5, np.inf, 0.5]), r"sigma must be in \(0, 1e\+09\] N for the fingers"),
    (dict(sigma=1e200), r"sigma must be in \(0, 1e\+09\] N for the fingers"),  # once NaN
    (dict(sigma=1e300), r"sigma must be in \(0, 1e\+09\] N for the fingers"),
    (dict(sigma=None), r"sigma must be numbers.*None"),
    (dict(mass=0.0), r"mass must be in \(0, 1e\+06\], got 0.0"),
    (dict(mass=None), r"mass must be a number, got None"),
    (dict(mass="0.3"), r"mass must be a number, got '0.3'"),
    (dict(com=[0, 0]), r"com must have shape \(3,\)"),
    (dict(gravity=[0, 0, np.nan]), r"gravity must be in .*got nan"),
    (dict(torque_tolerance=-1.0), r"torque_tolerance must be in \[0, "),
])
def test_bad_contact_set(changes, pattern):
    with pytest.raises(ValueError, match=pattern):
        contacts(**changes)


def test_extrinsic_sigma_may_be_infinite():
    c = contacts(is_finger=[True, True, False], sigma=[0.5, 0.5, np.inf])
    assert c.num_fingers == 2


@pytest.mark.parametrize("measured, pattern", [
    ([1.0, 2.0], r"measured must hold one normal force per finger contact, shape \(3,\), got "
                 r"shape \(2,\)"),
    ([1.0, -0.1, 2.0], r"measured must be in \[0, 1e\+09\] everywhere, got -0.1"),
    ([1.0, np.nan, 2.0], r"measured must be in .*got nan"),
    ([1.0, np.inf, 2.0], r"measured must be in .*got inf"),
    ([1.0, 1.7e308, 2.0], r"measured must be in \[0, 1e\+09\]"),    # once an inf estimate
    (["1.0", "2.0", "1.0"], r"measured must be numbers"),
    ([1.0, [2.0, 3.0], 1.0], r"measured must be numbers"),            # ragged
    (None, r"measured must be numbers"),
])
@pytest.mark.parametrize("method", ["projection", "normal_consistent", "extrinsic_qp"])
def test_bad_measured_forces(measured, pattern, method):
    with pytest.raises(ValueError, match=pattern):
        estimate_forces(contacts(), measured, method=method)
    estimator = LinearEstimator.build(contacts(), method)
    with pytest.raises(ValueError, match=pattern):
        estimator.estimate(measured)


def test_unknown_method_and_weight():
    with pytest.raises(ValueError, match=r"method must be one of .* got 'eq6'"):
        estimate_forces(contacts(), [1, 1, 1], method="eq6")
    for weight in (0, np.nan, None, "1"):
        with pytest.raises(ValueError, match=r"extrinsic_weight must be"):
            estimate_forces(contacts(), [1, 1, 1], method="extrinsic_qp", extrinsic_weight=weight)


@pytest.mark.parametrize("kwargs, pattern", [
    (dict(min_force=-1.0), r"min_force must be in \[0, 1e\+09\], got -1.0"),
    (dict(min_force=None), r"min_force must be a number, got None"),
    (dict(min_force=np.nan), r"min_force must be in \[0, 1e\+09\], got nan"),
    (dict(edges=2), r"edges must be an integer in \[3, 1000\], got 2"),
    (dict(edges=12.5), r"edges must be an integer in \[3, 1000\], got 12.5"),
    (dict(edges=np.nan), r"edges must be an integer in \[3, 1000\], got nan"),
    (dict(edges=np.inf), r"edges must be an integer in \[3, 1000\], got inf"),
    (dict(edges=None), r"edges must be an integer, got None"),
    (dict(edges="12"), r"edges must be an integer, got '12'"),
    (dict(max_force=0.2), r"max_force \(> min_force 0.5\) must be in \(0.5, 1e\+09\], got 0.2"),
    (dict(objective="fastest"), r"objective must be one of .* got 'fastest'"),
    (dict(confidence=1.5), r"confidence \(None: the paper's 1 sigma, or a probability\) must be "
                           r"in \(0, 1\), got 1.5"),
    (dict(confidence=1.0), r"confidence .* must be in \(0, 1\), got 1.0"),
    (dict(objective="max_margin"), r"objective 'max_margin' needs max_force"),
])
def test_bad_planner_arguments(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        plan_forces(contacts(), **kwargs)
    trajectory = ContactTrajectory.from_contact_sets([contacts()] * 2)
    if "objective" not in kwargs:
        with pytest.raises(ValueError, match=pattern):
            plan_trajectory_arrays(trajectory, **kwargs)


@pytest.mark.parametrize("steps", [[], ["not a contact set"], [None]])
def test_bad_trajectories(steps):
    with pytest.raises(ValueError, match=r"steps\[0\] must be a ContactSet|at least one"):
        plan_trajectory_arrays(steps)
    if not steps:
        assert plan_trajectory(steps) == []  # no steps, no plans
    else:
        with pytest.raises(ValueError, match=r"steps\[0\] must be a ContactSet"):
            plan_trajectory(steps)
    with pytest.raises(ValueError, match="contacts must be a ContactSet"):
        plan_forces(steps)


def test_two_contacts_that_cannot_balance_the_weight():
    """A 2-finger pinch whose COM is off the vertical plane through the contacts."""
    off_axis = ContactSet(positions=[[0.04, 0, 0], [-0.04, 0, 0]],
                          normals=[[-1, 0, 0], [1, 0, 0]], friction=0.8, mass=0.1,
                          com=[0, 0.02, 0])
    with pytest.raises(DegenerateContactsError, match="balance the object's weight"):
        estimate_forces(off_axis, [1.0, 1.0])
    with pytest.raises(DegenerateContactsError, match="balance the object's weight"):
        plan_forces(off_axis)


def test_every_finger_pushing_from_one_side_is_infeasible():
    one_side = contacts(normals=[[-1, 0, 0], [-1, 0.1, 0], [-1, -0.1, 0]],
                        positions=[[0.03, 0, 0.02], [0.03, 0.02, -0.01], [0.03, -0.02, -0.01]])
    with pytest.raises(PlanningError, match=r"best reachable worst-case margin is -") as raised:
        plan_forces(one_side)
    assert raised.value.best_margin < 0
    # Pushing all from +x, the fingers would have to pull: a finger's minimum force binds.
    assert raised.value.binding == ("min_force",)


def test_friction_too_low_for_the_maximum_finger_force():
    slippery = contacts(friction=0.05)
    plan_forces(slippery)  # feasible by squeezing very hard ...
    with pytest.raises(PlanningError, match=r"friction .*max_force") as raised:
        plan_forces(slippery, max_force=20.0)  # ... but not within the sensor's 20 N
    assert set(raised.value.binding) == {"friction", "max_force"}
    assert raised.value.best_margin < 0


def test_no_function_returns_nan_on_extreme_but_valid_input():
    tiny = contacts(mass=1e-9, sigma=1e-6)
    assert np.all(np.isfinite(plan_forces(tiny, min_force=0.0).forces))
    assert np.all(np.isfinite(estimate_forces(tiny, [0.0, 0.0, 0.0])))


@pytest.mark.parametrize("positions, normals, com", [
    ([[0.03, -0.01, 0.0], [0.03, 0.01, 0.0]], [[-1, 0, 0], [-1, 0, 0]], [0.03, 0, 0]),  # one face
    ([[-0.02, 0, 0.0], [0.02, 0, 0.0]], [[0, 0, 1], [0, 0, 1]], [0, 0, 0.01]),  # up from below
])
def test_normals_that_see_no_direction_of_the_fe_plane_give_the_least_norm_force(
        positions, normals, com):
    """Two fingers whose normals are perpendicular to the line between them: their
    normal components are the same for every equilibrium force, so no reading can move
    the estimate. normal_consistent (once NaN there) gives the least-norm equilibrium
    force, whatever the readings."""
    pair = ContactSet(positions=positions, normals=normals, friction=0.9, sigma=0.5, mass=0.3,
                      com=com)
    f0 = FEPlane.from_contacts(pair).f0.reshape(-1, 3)
    for readings in ([0.0, 0.0], [1.0, 2.0], [50.0, 0.1]):
        f_est = estimate_forces(pair, readings, method="normal_consistent")
        np.testing.assert_allclose(f_est, f0, atol=1e-9)
        assert np.linalg.norm(pair.net_wrench(f_est)) < 1e-12
        assert np.all(np.isfinite(estimate_forces(pair, readings, method="projection")))


@pytest.mark.parametrize("changes, pattern", [
    (dict(sigma=1e300), r"sigma must be in \(0, 1e\+09\] N for the fingers"),
    (dict(friction=1e300), r"friction must be in \(0, 1000\]"),
    (dict(mass=None), r"mass must be a number, got None"),
])
def test_a_trajectory_checks_its_contacts_as_a_contact_set_does(changes, pattern):
    """plan_trajectory_arrays' input: the same checks (sigma 1e300 once gave NaN plans)."""
    positions = np.array([THREE["positions"]] * 2, dtype=float)
    normals = np.array([THREE["normals"]] * 2, dtype=float)
    with pytest.raises(ValueError, match=pattern):
        ContactTrajectory(positions=positions, normals=normals, **{**dict(friction=0.9, sigma=0.5,
                                                                          mass=0.3), **changes})
