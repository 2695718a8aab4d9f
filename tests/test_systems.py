"""ForceEstimator, ForcePlanner and AdmittanceController alone, with numbers."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from geodex_drake import (AdmittanceController, AdmittanceParams, ContactUncertaintyParams,
                          ForceEstimator, ForceEstimatorParams, ForcePlanner, ForcePlannerParams)
from geodex_drake.geometry import (ContactSet, LinearEstimator, SaturationAwareEstimator,
                                   estimate_forces, plan_forces, plan_trajectory_arrays)
from geodex_drake.geometry.planned import PlannedContacts
from geodex_drake.models import AddGeodexPlant
from geodex_drake.systems.common import ObjectParams, Status

# A 3-finger grasp (thumb, index, middle; the ring finger does not touch), in the
# object frame O, and the object's pose in W.
P_O = np.array([[0.03, 0, 0], [-0.03, 0.02, 0], [-0.03, -0.02, 0], [0, 0, 0.1]])
N_O = np.array([[-1, 0, 0], [0.8, -0.6, 0], [0.8, 0.6, 0], [1, 0, 0]], dtype=float)
X_WO = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.5, 0.1, 0.2])
OBJECT = ObjectParams(mass=0.3, com=[0.0, 0.005, 0.0], finger_friction=0.9)
READINGS = np.array([2.4, 1.1, 1.3, 0.7])
IN_CONTACT = np.array([1.0, 1.0, 1.0, 0.0])


def world(points=P_O, normals=N_O):
    R = X_WO.rotation().matrix()
    return (points @ R.T + X_WO.translation()), normals @ R.T


def grasp_in_world():
    P, N = world()
    return ContactSet(positions=P[:3], normals=N[:3], friction=0.9, sigma=0.5, mass=0.3,
                      com=X_WO @ np.array(OBJECT.com))


def fix_contacts(system, context, with_readings=True):
    P, N = world()
    if with_readings:
        system.get_finger_forces_input_port().FixValue(context, READINGS)
    system.get_contact_points_input_port().FixValue(context, P.ravel())
    system.get_contact_normals_input_port().FixValue(context, N.ravel())
    system.get_in_contact_input_port().FixValue(context, IN_CONTACT)
    system.get_X_WO_input_port().FixValue(context, X_WO)


@pytest.mark.parametrize("method", ["projection", "normal_consistent"])
def test_estimator_equals_the_geometry(method):
    estimator = ForceEstimator(params=ForceEstimatorParams(method=method, prior="none"),
                               object_params=OBJECT)
    context = estimator.CreateDefaultContext()
    fix_contacts(estimator, context)
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context)
    expected = estimate_forces(grasp_in_world(), READINGS[:3], method=method)
    forces = update.get_vector(0).value().reshape(-1, 3)
    np.testing.assert_allclose(forces[:3], expected, atol=1e-12)
    np.testing.assert_array_equal(forces[3], 0.0)  # the ring finger does not touch
    assert update.get_vector(1).value()[0] == Status.OK


def test_estimator_fills_in_the_unmeasured_parts_from_its_prior_input():
    plan = plan_forces(grasp_in_world(), min_force=1.0)
    prior = np.zeros((4, 3))
    prior[:3] = plan.forces
    readings = np.r_[plan.normal_forces, 0.7]  # exact readings of the plan; ring: no contact

    def estimate(params, connect_prior=True, values=readings):
        estimator = ForceEstimator(params=params, object_params=OBJECT)
        context = estimator.CreateDefaultContext()
        fix_contacts(estimator, context, with_readings=False)
        estimator.get_finger_forces_input_port().FixValue(context, values)
        if connect_prior:
            estimator.get_prior_forces_input_port().FixValue(context, prior.ravel())
        update = estimator.EvalUniquePeriodicDiscreteUpdate(context)
        return update.get_vector(0).value().reshape(-1, 3)

    # With the plan as prior, exact readings of the plan give back the plan ...
    np.testing.assert_allclose(estimate(ForceEstimatorParams())[:3], plan.forces, atol=1e-9)
    np.testing.assert_array_equal(estimate(ForceEstimatorParams())[3], 0.0)
    # ... and other readings give the geometry's estimate with that prior.
    np.testing.assert_allclose(
        estimate(ForceEstimatorParams(), values=READINGS)[:3],
        estimate_forces(grasp_in_world(), READINGS[:3], prior=plan.forces), atol=1e-12)
    # prior "none": the paper's eq. 5, which misses the plan.
    paper = estimate_forces(grasp_in_world(), plan.normal_forces)
    assert np.linalg.norm(paper - plan.forces) > 0.05
    np.testing.assert_allclose(estimate(ForceEstimatorParams(prior="none"))[:3], paper,
                               atol=1e-12)
    with pytest.raises(ValueError, match="ForceEstimatorParams.prior must be one of"):
        ForceEstimator(params=ForceEstimatorParams(prior="planned"), object_params=OBJECT)


def test_estimator_builds_its_linear_map_once_per_contact_configuration(monkeypatch):
    moved_P_O = P_O + [[0, 0, 0], [0, 0.002, 0.001], [0, 0, 0], [0, 0, 0]]
    moved_P, N = world(points=moved_P_O)
    moved = ContactSet(positions=moved_P[:3], normals=N[:3], friction=0.9, sigma=0.5, mass=0.3,
                       com=X_WO @ np.array(OBJECT.com))
    expected = {"first": estimate_forces(grasp_in_world(), READINGS[:3]),
                "new readings": estimate_forces(grasp_in_world(), 2 * READINGS[:3]),
                "moved": estimate_forces(moved, 2 * READINGS[:3])}
    builds = []
    build = LinearEstimator.build.__func__

    def counting_build(cls, contacts, *args, **kwargs):
        builds.append(contacts)
        return build(cls, contacts, *args, **kwargs)

    monkeypatch.setattr(LinearEstimator, "build", classmethod(counting_build))
    estimator = ForceEstimator(params=ForceEstimatorParams(prior="none"), object_params=OBJECT)
    context = estimator.CreateDefaultContext()
    fix_contacts(estimator, context)

    def estimate(context):  # (the discrete update is cached by Drake; estimate() is not)
        forces, status = estimator.estimate(context)
        assert status == Status.OK
        return forces.reshape(-1, 3)[:3]

    np.testing.assert_allclose(estimate(context), expected["first"], atol=1e-12)
    np.testing.assert_allclose(estimate(context), expected["first"], atol=1e-12)
    assert len(builds) == 1
    # Other readings, the same contacts: the same map, a different estimate.
    estimator.get_finger_forces_input_port().FixValue(context, 2 * READINGS)
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value()
    np.testing.assert_allclose(update.reshape(-1, 3)[:3], expected["new readings"], atol=1e-12)
    assert len(builds) == 1
    # A contact point moves 2.2 mm: the map is rebuilt.
    estimator.get_contact_points_input_port().FixValue(context, moved_P.ravel())
    np.testing.assert_allclose(estimate(context), expected["moved"], atol=1e-12)
    assert len(builds) == 2
    # Another context with the old contacts gets the estimate of its own inputs (the cache
    # is keyed on values, not on a context), at the price of a rebuild.
    other = estimator.CreateDefaultContext()
    fix_contacts(estimator, other)
    estimator.get_finger_forces_input_port().FixValue(other, 2 * READINGS)
    np.testing.assert_allclose(estimate(other), expected["new readings"], atol=1e-12)
    assert len(builds) == 3


def test_estimator_without_its_planned_prior_says_how_to_fix_it():
    """prior "plan" with prior_forces_W unconnected: an error naming the setting, the port
    and both fixes, at the first update and at the first Eval, instead of a zero prior."""
    estimator = ForceEstimator(params=ForceEstimatorParams(), object_params=OBJECT)
    context = estimator.CreateDefaultContext()
    fix_contacts(estimator, context)
    pattern = (r"prior='plan' needs the prior_forces_W input port .* not connected: connect "
               r"the planner's desired_forces_W .* or set ForceEstimatorParams.prior='none'")
    with pytest.raises(RuntimeError, match=pattern):
        estimator.EvalUniquePeriodicDiscreteUpdate(context)
    with pytest.raises(RuntimeError, match=pattern):
        estimator.get_estimated_forces_output_port().Eval(context)
    # The negative controls: the prior connected, or prior "none", or the raw readings.
    estimator.get_prior_forces_input_port().FixValue(context, np.zeros(12))
    assert estimator.get_status_output_port().Eval(context)[0] == Status.OK
    for params in (ForceEstimatorParams(prior="none"), ForceEstimatorParams(method="raw")):
        system = ForceEstimator(params=params, object_params=OBJECT)
        system_context = system.CreateDefaultContext()
        fix_contacts(system, system_context)
        assert system.get_status_output_port().Eval(system_context)[0] == Status.OK


def test_estimator_raw_baseline_and_too_few_contacts():
    raw = ForceEstimator(params=ForceEstimatorParams(method="raw"), object_params=OBJECT)
    context = raw.CreateDefaultContext()
    fix_contacts(raw, context)
    forces = raw.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value().reshape(-1, 3)
    _, N = world()
    np.testing.assert_allclose(forces[:3], READINGS[:3, None] * N[:3], atol=1e-12)
    raw.get_in_contact_input_port().FixValue(context, [1.0, 0, 0, 0])
    update = raw.EvalUniquePeriodicDiscreteUpdate(context)
    assert update.get_vector(1).value()[0] == Status.TOO_FEW_CONTACTS
    # One finger: its raw reading, the others zero.
    np.testing.assert_allclose(update.get_vector(0).value()[:3], READINGS[0] * N[0], atol=1e-12)
    np.testing.assert_array_equal(update.get_vector(0).value()[3:], 0.0)


def _observable(estimator, context):
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context)
    P = update.get_vector(4).value().reshape(12, 12)
    np.testing.assert_allclose(P, estimator.observable(context), atol=1e-15)
    return P


def test_estimator_observable_is_the_projector_onto_its_map():
    estimator = ForceEstimator(params=ForceEstimatorParams(prior="none"), object_params=OBJECT)
    context = estimator.CreateDefaultContext()
    fix_contacts(estimator, context)
    P = _observable(estimator, context)
    K = LinearEstimator.build(grasp_in_world(), "projection").K  # (9, 3)
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    np.testing.assert_allclose(P[:9, :9] @ K, K, atol=1e-12)  # the estimate's moves pass
    assert round(np.trace(P)) == np.linalg.matrix_rank(K) == 3
    np.testing.assert_array_equal(P[9:], 0.0)  # the ring finger does not touch


def test_two_fingers_on_one_face_hide_their_squeeze_from_the_observable_error():
    """The wrench's grasp: index and middle on one face, the thumb opposite. The squeeze
    between index and middle along the face is an equilibrium force no reading sees: the
    projector removes it, and keeps the normal components."""
    points = np.array([[0, -0.015, 0], [-0.02, 0.015, 0], [0.02, 0.015, 0], [0, 0, 0.1]])
    normals = np.array([[0, 1, 0], [0, -1, 0], [0, -1, 0], [1, 0, 0]], dtype=float)
    estimator = ForceEstimator(params=ForceEstimatorParams(prior="none"),
                               object_params=ObjectParams(mass=0.3, com=[0, 0, 0]))
    context = estimator.CreateDefaultContext()
    estimator.get_finger_forces_input_port().FixValue(context, [3.0, 1.5, 1.5, 0.0])
    estimator.get_contact_points_input_port().FixValue(context, points.ravel())
    estimator.get_contact_normals_input_port().FixValue(context, normals.ravel())
    estimator.get_in_contact_input_port().FixValue(context, IN_CONTACT)
    estimator.get_X_WO_input_port().FixValue(context, RigidTransform())
    P = _observable(estimator, context)
    assert round(np.trace(P)) == 2  # singular values 1, 0.62 and 0 (issue 14)
    squeeze = np.zeros(12)
    squeeze[3:6], squeeze[6:9] = [1, 0, 0], [-1, 0, 0]
    np.testing.assert_allclose(P @ squeeze, 0.0, atol=1e-12)
    press = np.zeros(12)
    press[0:3], press[3:6], press[6:9] = [0, 2, 0], [0, -1, 0], [0, -1, 0]
    np.testing.assert_allclose(P @ press, press, atol=1e-12)


def test_raw_observable_is_the_normal_components():
    raw = ForceEstimator(params=ForceEstimatorParams(method="raw"), object_params=OBJECT)
    context = raw.CreateDefaultContext()
    fix_contacts(raw, context)
    P = _observable(raw, context)
    _, N = world()
    expected = np.zeros((12, 12))
    for k in range(3):
        expected[3 * k:3 * k + 3, 3 * k:3 * k + 3] = np.outer(N[k], N[k])
    np.testing.assert_allclose(P, expected, atol=1e-12)


def test_estimator_reports_degenerate_contacts():
    estimator = ForceEstimator(params=ForceEstimatorParams(prior="none"),
                               fingers=["thumb", "index"],
                               object_params=ObjectParams(mass=0.1, com=[0.0, 0.02, 0.0]))
    context = estimator.CreateDefaultContext()
    points = np.array([[0.04, 0, 0], [-0.04, 0, 0], [0, 0, 0], [0, 0, 0]])
    normals = np.array([[-1, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0]], dtype=float)
    estimator.get_finger_forces_input_port().FixValue(context, [1.0, 1.0, 0, 0])
    estimator.get_contact_points_input_port().FixValue(context, points.ravel())
    estimator.get_contact_normals_input_port().FixValue(context, normals.ravel())
    estimator.get_in_contact_input_port().FixValue(context, [1, 1, 0, 0])
    estimator.get_X_WO_input_port().FixValue(context, RigidTransform())
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context)
    assert update.get_vector(1).value()[0] == Status.DEGENERATE
    assert np.all(np.isfinite(update.get_vector(0).value()))


def test_estimator_reports_a_saturated_finger_and_still_estimates():
    estimator = ForceEstimator(params=ForceEstimatorParams(prior="none"), object_params=OBJECT)
    context = estimator.CreateDefaultContext()
    fix_contacts(estimator, context)
    ok_forces, ok_status = estimator.estimate(context)  # `saturated` unconnected: as before
    assert ok_status == Status.OK
    # The index reads at its saturation level, and so does the ring, which does not touch.
    estimator.get_saturated_input_port().FixValue(context, [0.0, 1.0, 0.0, 1.0])
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context)
    assert update.get_vector(1).value()[0] == Status.SATURATED
    np.testing.assert_allclose(update.get_vector(0).value(), ok_forces, atol=1e-12)
    context.SetDiscreteState(update)
    np.testing.assert_array_equal(estimator.get_saturated_fingers_output_port().Eval(context),
                                  [0, 1, 0, 0])
    assert estimator.get_status_output_port().Eval(context)[0] == Status.SATURATED
    # No finger saturated: OK, no flags.
    estimator.get_saturated_input_port().FixValue(context, [0.0, 0.0, 0.0, 1.0])
    context.SetDiscreteState(estimator.EvalUniquePeriodicDiscreteUpdate(context))
    assert estimator.get_status_output_port().Eval(context)[0] == Status.OK
    np.testing.assert_array_equal(estimator.get_saturated_fingers_output_port().Eval(context), 0)
    # The raw baseline reports it too.
    raw = ForceEstimator(params=ForceEstimatorParams(method="raw"), object_params=OBJECT)
    raw_context = raw.CreateDefaultContext()
    fix_contacts(raw, raw_context)
    raw.get_saturated_input_port().FixValue(raw_context, [1.0, 0.0, 0.0, 0.0])
    assert raw.estimate(raw_context)[1] == Status.SATURATED


def test_estimator_too_few_and_degenerate_come_before_saturated():
    estimator = ForceEstimator(params=ForceEstimatorParams(prior="none"), object_params=OBJECT)
    context = estimator.CreateDefaultContext()
    fix_contacts(estimator, context)
    estimator.get_saturated_input_port().FixValue(context, [0.0, 1.0, 0.0, 0.0])
    estimator.get_in_contact_input_port().FixValue(context, [0.0, 1.0, 0.0, 0.0])
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context)
    assert update.get_vector(1).value()[0] == Status.TOO_FEW_CONTACTS
    context.SetDiscreteState(update)
    np.testing.assert_array_equal(estimator.get_saturated_fingers_output_port().Eval(context),
                                  [0, 1, 0, 0])
    # All on one line (the touching fingers' points on the x axis of W, the COM off it).
    points = np.array([[0.04, 0, 0], [-0.04, 0, 0], [0, 0, 0], [0, 0, 0]])
    normals = np.array([[-1, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0]], dtype=float)
    estimator.get_contact_points_input_port().FixValue(context, points.ravel())
    estimator.get_contact_normals_input_port().FixValue(context, normals.ravel())
    estimator.get_in_contact_input_port().FixValue(context, [1.0, 1.0, 0.0, 0.0])
    estimator.get_X_WO_input_port().FixValue(context, RigidTransform([0.0, 0.02, 0.0]))
    assert estimator.estimate(context)[1] == Status.DEGENERATE


def test_saturation_aware_estimator_takes_saturated_readings_as_lower_bounds():
    """method "saturation_aware": with `saturated` unconnected (none saturated) it is
    "extrinsic_qp"; the index flagged, its reading is a lower bound (without a prior, its
    normal force is pulled toward zero and sits on the bound); with the plan as prior and
    the index reading half its planned load, the estimate gives back the plan, which the
    other methods miss."""
    params = ForceEstimatorParams(method="saturation_aware", prior="none")
    estimator = ForceEstimator(params=params, object_params=OBJECT)
    context = estimator.CreateDefaultContext()
    fix_contacts(estimator, context)
    forces, status = estimator.estimate(context)  # `saturated` unconnected
    assert status == Status.OK
    expected = estimate_forces(grasp_in_world(), READINGS[:3], method="extrinsic_qp")
    np.testing.assert_allclose(forces.reshape(-1, 3)[:3], expected, atol=1e-12)
    # The index and the ring (which does not touch) read saturated.
    estimator.get_saturated_input_port().FixValue(context, [0.0, 1.0, 0.0, 1.0])
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context)
    assert update.get_vector(1).value()[0] == Status.SATURATED
    forces = update.get_vector(0).value().reshape(-1, 3)
    bounded = SaturationAwareEstimator.build(grasp_in_world()).solve(
        READINGS[:3], None, [False, True, False])
    np.testing.assert_allclose(forces[:3], bounded.forces, atol=1e-12)
    np.testing.assert_array_equal(forces[3], 0.0)
    _, N = world()
    normal_forces = np.einsum("ij,ij->i", N[:3], forces[:3])
    assert bounded.active.tolist() == [False, True, False]
    assert normal_forces[1] == pytest.approx(READINGS[1], abs=1e-9)   # on its bound, 1.1 N
    assert np.linalg.norm(forces[:3] - expected) > 0.05               # not extrinsic_qp's
    np.testing.assert_allclose(np.sum(forces, axis=0), [0, 0, 0.3 * 9.81], atol=1e-9)
    context.SetDiscreteState(update)
    np.testing.assert_array_equal(estimator.get_saturated_fingers_output_port().Eval(context),
                                  [0, 1, 0, 0])
    # The observable projector is that of the local map.
    P = _observable(estimator, context)
    np.testing.assert_allclose(P[:9, :9] @ bounded.reading_map, bounded.reading_map, atol=1e-12)

    # With the plan as prior: exact readings of the plan, the index reading half its load.
    plan = plan_forces(grasp_in_world(), min_force=1.0)
    prior = np.zeros((4, 3))
    prior[:3] = plan.forces
    readings = np.r_[plan.normal_forces, 0.7] * [1.0, 0.5, 1.0, 1.0]
    estimates = {}
    for method in ("saturation_aware", "extrinsic_qp"):
        system = ForceEstimator(params=ForceEstimatorParams(method=method), object_params=OBJECT)
        context = system.CreateDefaultContext()
        fix_contacts(system, context, with_readings=False)
        system.get_finger_forces_input_port().FixValue(context, readings)
        system.get_prior_forces_input_port().FixValue(context, prior.ravel())
        system.get_saturated_input_port().FixValue(context, [0.0, 1.0, 0.0, 0.0])
        estimates[method], status = system.estimate(context)
        assert status == Status.SATURATED
    np.testing.assert_allclose(estimates["saturation_aware"].reshape(-1, 3)[:3], plan.forces,
                               atol=1e-9)
    assert np.linalg.norm(estimates["extrinsic_qp"].reshape(-1, 3)[:3] - plan.forces) > 0.2


def test_saturation_aware_estimator_falls_back_to_values_when_no_equilibrium_meets_the_bounds():
    """Three fingers under the object at the COM's height, pushing up: equilibrium fixes
    each finger's normal force (a third of the weight here). The thumb flagged with a
    reading above it: no estimate meets the bound, so the update takes every reading as a
    value ("extrinsic_qp"), and says so (BOUNDS_INFEASIBLE, not SATURATED), never NaN."""
    angles = np.deg2rad([90.0, 210.0, 330.0])
    points = np.c_[0.03 * np.cos(angles), 0.03 * np.sin(angles), np.zeros(3)]
    points = np.vstack([points, [0, 0, 0.1]])
    normals = np.array([[0, 0, 1]] * 3 + [[1, 0, 0]], dtype=float)
    readings = np.array([2.0, 0.9, 0.9, 0.0])
    estimator = ForceEstimator(
        params=ForceEstimatorParams(method="saturation_aware", prior="none"),
        object_params=ObjectParams(mass=0.3, com=[0, 0, 0]))
    context = estimator.CreateDefaultContext()
    estimator.get_finger_forces_input_port().FixValue(context, readings)
    estimator.get_contact_points_input_port().FixValue(context, points.ravel())
    estimator.get_contact_normals_input_port().FixValue(context, normals.ravel())
    estimator.get_in_contact_input_port().FixValue(context, IN_CONTACT)
    estimator.get_X_WO_input_port().FixValue(context, RigidTransform())
    estimator.get_saturated_input_port().FixValue(context, [1.0, 0.0, 0.0, 0.0])
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context)
    assert update.get_vector(1).value()[0] == Status.BOUNDS_INFEASIBLE
    forces = update.get_vector(0).value().reshape(-1, 3)
    # The negative control: a reading the bound can meet (below the fixed share).
    estimator.get_finger_forces_input_port().FixValue(context, [0.5, 0.9, 0.9, 0.0])
    assert estimator.EvalUniquePeriodicDiscreteUpdate(context).get_vector(1).value()[0] == \
        Status.SATURATED
    contacts = ContactSet(positions=points[:3], normals=normals[:3], friction=0.9, mass=0.3)
    np.testing.assert_allclose(forces[:3], estimate_forces(contacts, readings[:3],
                                                           method="extrinsic_qp"), atol=1e-12)
    np.testing.assert_allclose(forces[:3, 2], 0.3 * 9.81 / 3, atol=1e-9)  # the fixed shares


def test_estimator_names_the_grasp_fingers_that_lost_contact():
    estimator = ForceEstimator(params=ForceEstimatorParams(prior="none"),
                               fingers=["thumb", "index", "middle"], object_params=OBJECT)
    context = estimator.CreateDefaultContext()
    missing = estimator.get_missing_fingers_output_port()
    fix_contacts(estimator, context)
    estimator.get_in_contact_input_port().FixValue(context, np.zeros(4))
    np.testing.assert_array_equal(missing.Eval(context), [1, 1, 1, 0])  # nothing touches yet

    def update(in_contact):
        estimator.get_in_contact_input_port().FixValue(context, in_contact)
        context.SetDiscreteState(estimator.EvalUniquePeriodicDiscreteUpdate(context))
        return estimator.get_status_output_port().Eval(context)[0], missing.Eval(context)

    status, lost = update(IN_CONTACT)
    assert status == Status.OK
    np.testing.assert_array_equal(lost, 0)
    # The hand lifts off the object: too few contacts, not degenerate, and which fingers.
    status, lost = update([0.0, 1.0, 0.0, 0.0])
    assert status == Status.TOO_FEW_CONTACTS
    np.testing.assert_array_equal(lost, [1, 0, 1, 0])
    status, lost = update([0.0, 0.0, 0.0, 1.0])  # the ring is not in the grasp
    assert status == Status.TOO_FEW_CONTACTS
    np.testing.assert_array_equal(lost, [1, 1, 1, 0])
    # A 4-finger grasp whose ring finger does not touch: three hold, the ring is named.
    four = ForceEstimator(params=ForceEstimatorParams(prior="none"), object_params=OBJECT)
    four_context = four.CreateDefaultContext()
    fix_contacts(four, four_context)
    four_context.SetDiscreteState(four.EvalUniquePeriodicDiscreteUpdate(four_context))
    assert four.get_status_output_port().Eval(four_context)[0] == Status.OK
    np.testing.assert_array_equal(four.get_missing_fingers_output_port().Eval(four_context),
                                  [0, 0, 0, 1])
    np.testing.assert_array_equal(estimator.get_estimated_forces_output_port().Eval(context), 0)


def test_planner_reports_a_lift_off_as_too_few_contacts_and_holds_its_plan():
    planner = ForcePlanner(params=ForcePlannerParams(), object_params=OBJECT)
    context = planner.CreateDefaultContext()
    fix_contacts(planner, context, with_readings=False)
    context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    assert planner.get_status_output_port().Eval(context)[0] == Status.OK
    plan = planner.get_desired_forces_output_port().Eval(context).copy()
    P, _ = world()
    planner.get_contact_points_input_port().FixValue(context, (P + [0, 0, 0.05]).ravel())
    planner.get_in_contact_input_port().FixValue(context, [1.0, 0.0, 0.0, 0.0])
    context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    assert planner.get_status_output_port().Eval(context)[0] == Status.TOO_FEW_CONTACTS
    np.testing.assert_array_equal(planner.get_desired_forces_output_port().Eval(context), plan)


def test_estimator_with_extrinsic_contacts_equals_the_geometry():
    params = ForceEstimatorParams(method="extrinsic_qp", extrinsic_weight=4.0, prior="none")
    cube = ObjectParams(mass=0.15, finger_friction=0.8, extrinsic_friction=0.6)
    estimator = ForceEstimator(params=params, object_params=cube, num_extrinsic=2,
                               fingers=["thumb", "index"])
    context = estimator.CreateDefaultContext()
    fingers = np.array([[0, -0.04, 0], [0, 0.04, 0], [0, 0, 0], [0, 0, 0]])
    finger_normals = np.array([[0, 1, 0], [0, -1, 0], [1, 0, 0], [1, 0, 0]], dtype=float)
    table = np.array([[-0.005, -0.035, -0.056], [-0.005, 0.035, -0.056]])
    estimator.get_finger_forces_input_port().FixValue(context, [2.0, 1.5, 0, 0])
    estimator.get_contact_points_input_port().FixValue(context, fingers.ravel())
    estimator.get_contact_normals_input_port().FixValue(context, finger_normals.ravel())
    estimator.get_in_contact_input_port().FixValue(context, [1, 1, 0, 0])
    estimator.get_X_WO_input_port().FixValue(context, RigidTransform())
    estimator.get_extrinsic_points_input_port().FixValue(context, table.ravel())
    estimator.get_extrinsic_normals_input_port().FixValue(context, [0, 0, 1, 0, 0, 1])
    forces = estimator.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value()
    contacts = ContactSet(positions=np.vstack([fingers[:2], table]),
                          normals=np.vstack([finger_normals[:2], [[0, 0, 1], [0, 0, 1]]]),
                          friction=[0.8, 0.8, 0.6, 0.6], is_finger=[True, True, False, False],
                          mass=0.15)
    expected = estimate_forces(contacts, [2.0, 1.5], method="extrinsic_qp", extrinsic_weight=4.0)
    forces = forces.reshape(-1, 3)
    np.testing.assert_allclose(forces[:2], expected[:2], atol=1e-12)
    np.testing.assert_allclose(forces[4:], expected[2:], atol=1e-12)


@pytest.mark.parametrize("solver", ["geometric", "socp"])
def test_planner_outputs_are_the_geometry_plan(solver):
    planner = ForcePlanner(params=ForcePlannerParams(solver=solver), object_params=OBJECT)
    context = planner.CreateDefaultContext()
    fix_contacts(planner, context, with_readings=False)
    context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    desired = planner.get_desired_forces_output_port().Eval(context).reshape(-1, 3)
    assert planner.get_status_output_port().Eval(context)[0] == Status.OK
    contacts = grasp_in_world()
    margin = planner.get_margin_output_port().Eval(context)[0]
    assert margin >= -1e-6  # the SOCP's interior-point tolerance
    np.testing.assert_array_equal(desired[3], 0.0)
    residual = contacts.equilibrium_matrix() @ desired[:3].ravel() + contacts.gravity_wrench
    assert np.linalg.norm(residual) < 1e-6
    if solver == "geometric":
        plan = plan_forces(contacts)
        np.testing.assert_allclose(desired[:3], plan.forces, atol=1e-12)
        assert margin == pytest.approx(plan.min_margin)


def test_planner_with_contact_uncertainty_is_the_geometry_s_uncertain_plan():
    uncertainty = ContactUncertaintyParams(position=0.002, normal=np.radians(5), curvature=25.0)
    planner = ForcePlanner(params=ForcePlannerParams(contact_uncertainty=uncertainty),
                           object_params=OBJECT)
    context = planner.CreateDefaultContext()
    fix_contacts(planner, context, with_readings=False)
    context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    assert planner.get_status_output_port().Eval(context)[0] == Status.OK
    desired = planner.get_desired_forces_output_port().Eval(context).reshape(-1, 3)
    contacts = grasp_in_world()
    plan = plan_forces(contacts, contact_uncertainty=dict(position=0.002, normal=np.radians(5),
                                                          curvature=25.0))
    np.testing.assert_allclose(desired[:3], plan.forces, atol=1e-12)
    assert planner.get_margin_output_port().Eval(context)[0] == pytest.approx(plan.min_margin)
    assert plan.total_normal_force > plan_forces(contacts).total_normal_force
    # Too much uncertainty for the fingers' friction, or for the SOCP, is refused.
    with pytest.raises(ValueError, match=r"contact_uncertainty=.* leaves no friction cone: "
                                         r"normal \+ curvature \* position = 0.8 rad"):
        ForcePlanner(params=ForcePlannerParams(contact_uncertainty=ContactUncertaintyParams(
            normal=0.8)), object_params=OBJECT)
    with pytest.raises(ValueError, match=r"contact_uncertainty=.* is not supported with "
                                         r"solver='socp'"):
        ForcePlannerParams(solver="socp", contact_uncertainty=uncertainty).check()
    with pytest.raises(ValueError, match=r"contact_uncertainty.normal must be finite and "
                                         r">= 0, got -0.1"):
        ForcePlannerParams(contact_uncertainty=ContactUncertaintyParams(normal=-0.1)).check()


def test_planner_replans_only_when_contacts_move():
    planner = ForcePlanner(params=ForcePlannerParams(replan_distance=0.002), object_params=OBJECT)
    context = planner.CreateDefaultContext()
    fix_contacts(planner, context, with_readings=False)
    context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    first = planner.get_desired_forces_output_port().Eval(context).copy()
    P, N = world()
    planner.get_contact_points_input_port().FixValue(context, (P + [0.001, 0, 0]).ravel())
    context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    np.testing.assert_array_equal(planner.get_desired_forces_output_port().Eval(context), first)
    planner.get_contact_points_input_port().FixValue(context, (P + [0.003, 0, 0]).ravel())
    context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    assert np.max(np.abs(planner.get_desired_forces_output_port().Eval(context) - first)) > 1e-6


def test_planner_reports_an_infeasible_plan_and_holds_the_last_one():
    planner = ForcePlanner(params=ForcePlannerParams(max_force=20.0), object_params=OBJECT)
    context = planner.CreateDefaultContext()
    fix_contacts(planner, context, with_readings=False)
    context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    good = planner.get_desired_forces_output_port().Eval(context).copy()
    # The object turns slippery: no plan within 20 N.
    slippery = ForcePlanner(params=ForcePlannerParams(max_force=20.0),
                            object_params=ObjectParams(mass=0.3, finger_friction=0.05))
    slippery_context = slippery.CreateDefaultContext()
    fix_contacts(slippery, slippery_context, with_readings=False)
    slippery_context.SetDiscreteState(context.get_discrete_state())  # last good plan
    slippery_context.get_mutable_discrete_state(3).SetFromVector(
        np.zeros(slippery_context.get_discrete_state(3).size()))  # contacts "moved"
    slippery_context.SetDiscreteState(slippery.EvalUniquePeriodicDiscreteUpdate(slippery_context))
    assert slippery.get_status_output_port().Eval(slippery_context)[0] == Status.INFEASIBLE
    assert slippery.get_margin_output_port().Eval(slippery_context)[0] < 0
    np.testing.assert_array_equal(slippery.get_desired_forces_output_port().Eval(slippery_context),
                                  good)


def cube_pivot_contacts() -> PlannedContacts:
    """Three steps of a cube's pivot: two fingers on its sides, two corners on the table."""
    times = np.array([0.0, 1.0, 2.0])
    angle = np.radians([0.0, 10.0, 20.0])
    fingers = np.stack([np.array([[0, -0.04, 0], [0, 0.04, 0]])] * 3)
    normals = np.stack([np.array([[0, 1, 0], [0, -1, 0]], dtype=float)] * 3)
    com = np.stack([[0.005 * np.sin(a), 0, 0] for a in angle])
    table = np.stack([np.array([[-0.005, -0.035, -0.056], [-0.005, 0.035, -0.056]])] * 3)
    return PlannedContacts(times=times, finger_points=fingers, finger_normals=normals,
                           extrinsic_points=table,
                           extrinsic_normals=np.tile([0.0, 0.0, 1.0], (3, 2, 1)), com=com)


CUBE = ObjectParams(mass=0.15, finger_friction=0.8, extrinsic_friction=0.6)


def test_planner_trajectory_mode_follows_the_planned_steps():
    params = ForcePlannerParams(sigma=0.5, period=0.1)
    planner = ForcePlanner(params=params, object_params=CUBE, num_extrinsic=2,
                           trajectory=cube_pivot_contacts(), fingers=["thumb", "index"])
    assert planner.num_input_ports() == 0 and planner.get_contact_points_input_port() is None
    _, desired, margins, status = planner.schedule
    assert np.all(status == Status.OK) and np.all(margins > -1e-9)
    context = planner.CreateDefaultContext()
    context.SetTime(1.5)
    context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    np.testing.assert_array_equal(planner.get_desired_forces_output_port().Eval(context),
                                  desired[1])


def test_planner_trajectory_mode_plans_the_contact_uncertainty_at_the_fingers_only():
    uncertainty = ContactUncertaintyParams(normal=0.05)
    params = ForcePlannerParams(contact_uncertainty=uncertainty)
    planner = ForcePlanner(params=params, object_params=CUBE, num_extrinsic=2,
                           trajectory=cube_pivot_contacts(), fingers=["thumb", "index"])
    _, desired, _, status = planner.schedule
    assert np.all(status == Status.OK)
    steps = cube_pivot_contacts().contact_trajectory(
        finger_friction=0.8, extrinsic_friction=0.6, sigma=0.5, mass=0.15,
        torque_tolerance=CUBE.torque_tolerance)
    expected = plan_trajectory_arrays(steps, contact_uncertainty=dict(normal=[0.05, 0.05, 0, 0]))
    np.testing.assert_allclose(desired.reshape(3, -1, 3)[:, [0, 1, 4, 5]], expected.forces,
                               atol=1e-12)


def test_planner_honours_edges():
    """edges reaches the geometric planner: 4-sided pyramids plan other forces than 12."""
    desired = {}
    for edges in (4, None):
        planner = ForcePlanner(params=ForcePlannerParams(edges=edges), object_params=OBJECT)
        context = planner.CreateDefaultContext()
        fix_contacts(planner, context, with_readings=False)
        context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
        desired[edges] = planner.get_desired_forces_output_port().Eval(context).reshape(-1, 3)
    np.testing.assert_allclose(desired[4][:3], plan_forces(grasp_in_world(), edges=4).forces,
                               atol=1e-12)
    np.testing.assert_allclose(desired[None][:3], plan_forces(grasp_in_world(), edges=12).forces,
                               atol=1e-12)
    assert np.max(np.abs(desired[4] - desired[None])) > 0.01


def test_planner_margin_is_zero_before_the_first_plan_then_held():
    params = ForcePlannerParams(objective="max_margin", max_force=20.0)  # a margin > 0
    planner = ForcePlanner(params=params, object_params=OBJECT)
    context = planner.CreateDefaultContext()
    fix_contacts(planner, context, with_readings=False)
    planner.get_in_contact_input_port().FixValue(context, [1.0, 0, 0, 0])  # no plan yet
    assert planner.get_margin_output_port().Eval(context)[0] == 0.0
    assert planner.get_status_output_port().Eval(context)[0] == Status.TOO_FEW_CONTACTS
    planner.get_in_contact_input_port().FixValue(context, IN_CONTACT)
    context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    margin = planner.get_margin_output_port().Eval(context)[0]
    expected = plan_forces(grasp_in_world(), objective="max_margin", max_force=20.0).min_margin
    assert margin == pytest.approx(expected) and margin > 1.0
    planner.get_in_contact_input_port().FixValue(context, [1.0, 0, 0, 0])  # one finger left
    context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    assert planner.get_status_output_port().Eval(context)[0] == Status.TOO_FEW_CONTACTS
    assert planner.get_margin_output_port().Eval(context)[0] == margin


@pytest.mark.parametrize("params, trajectory, pattern", [
    (dict(solver="socp", objective="max_margin", max_force=20.0), False,
     r"ForcePlannerParams.objective='max_margin' is not supported with solver='socp'"),
    (dict(solver="socp", objective="min_norm"), False,
     r"ForcePlannerParams.objective='min_norm' is not supported with solver='socp'"),
    (dict(solver="socp", edges=8), False,
     r"ForcePlannerParams.edges=8 is not supported with solver='socp'"),
    (dict(solver="socp"), True,
     r"ForcePlannerParams.solver='socp' is not supported with a trajectory"),
    (dict(objective="max_margin"), False,
     r"ForcePlannerParams.objective='max_margin' needs ForcePlannerParams.max_force, got None"),
    (dict(edges=2), False, r"ForcePlannerParams.edges must be an integer >= 3 or None, got 2"),
])
def test_planner_refuses_settings_it_would_ignore(params, trajectory, pattern):
    params = ForcePlannerParams(**params)
    with pytest.raises(ValueError, match=pattern):
        params.check(trajectory=trajectory)
    with pytest.raises(ValueError, match=pattern):
        ForcePlanner(params=params, object_params=CUBE, num_extrinsic=2,
                     trajectory=cube_pivot_contacts() if trajectory else None,
                     fingers=["thumb", "index"])


def test_planner_accepts_the_socp_and_max_margin_where_they_apply():
    ForcePlannerParams(solver="socp").check()
    ForcePlannerParams(objective="max_margin", max_force=20.0).check(trajectory=True)


@pytest.mark.parametrize("make, pattern", [
    (lambda: ForceEstimator(params=ForceEstimatorParams(method="eq6"), object_params=OBJECT),
     r"ForceEstimatorParams.method must be one of .* got 'eq6'"),
    (lambda: ForceEstimator(params=ForceEstimatorParams(period=0), object_params=OBJECT),
     r"ForceEstimatorParams.period must be finite and > 0, got 0"),
    (lambda: ForceEstimator(params=ForceEstimatorParams(), fingers=["pinky"], object_params=OBJECT),
     r"fingers must be distinct names from .* got \['pinky'\]"),
    (lambda: ForceEstimator(params=ForceEstimatorParams(), object_params=ObjectParams(mass=-1)),
     r"ObjectParams.mass must be finite and > 0, got -1"),
    (lambda: ForcePlanner(params=ForcePlannerParams(solver="gurobi"), object_params=OBJECT),
     r"ForcePlannerParams.solver must be one of .* got 'gurobi'"),
    (lambda: ForcePlanner(params=ForcePlannerParams(sigma=-0.5), object_params=OBJECT),
     r"ForcePlannerParams.sigma must be finite and > 0, got -0.5"),
])
def test_bad_parameters_name_the_field(make, pattern):
    with pytest.raises(ValueError, match=pattern):
        make()


def test_wrong_size_input_is_refused():
    estimator = ForceEstimator(params=ForceEstimatorParams(), object_params=OBJECT)
    context = estimator.CreateDefaultContext()
    with pytest.raises(RuntimeError, match=r"size=4 for input port 'finger_forces'.*size=2"):
        estimator.get_finger_forces_input_port().FixValue(context, [1.0, 2.0])


# --- AdmittanceController ---------------------------------------------------------

@pytest.fixture(scope="module")
def hand_plant():
    plant, _, _ = AddGeodexPlant(DiagramBuilder(), "allegro_fixed_table")
    plant.Finalize()
    return plant


def test_one_admittance_update_is_K_inverse_J_transpose_e(hand_plant):
    params = AdmittanceParams(error="full", stiffness=25.0, max_joint_speed=100.0, period=0.01)
    controller = AdmittanceController(hand_plant, params=params)
    context = controller.CreateDefaultContext()
    plant_context = hand_plant.CreateDefaultContext()
    hand = hand_plant.GetModelInstanceByName("allegro_hand")
    q = hand_plant.GetPositions(plant_context, hand)
    q[1:4] = [0.4, 0.3, 0.2]  # index flexed
    hand_plant.SetPositions(plant_context, hand, q)
    x = hand_plant.GetPositionsAndVelocities(plant_context)
    desired = np.zeros(12)
    observed = np.zeros(12)
    desired[3:6] = [1.0, 0.2, -0.3]   # index
    observed[3:6] = [0.4, 0.0, 0.1]
    desired[0:3] = [5.0, 5.0, 5.0]    # thumb: not in contact, so ignored
    controller.get_desired_forces_input_port().FixValue(context, desired)
    controller.get_observed_forces_input_port().FixValue(context, observed)
    controller.get_in_contact_input_port().FixValue(context, [0, 1, 1, 0])  # middle: e = 0
    controller.get_plant_state_input_port().FixValue(context, x)
    frame = hand_plant.GetFrameByName("index_tip")
    J = hand_plant.CalcJacobianTranslationalVelocity(
        plant_context, JacobianWrtVariable.kV, frame, np.zeros(3), hand_plant.world_frame(),
        hand_plant.world_frame())
    J_hand = np.stack([hand_plant.GetVelocitiesFromArray(hand, row) for row in J])  # (3, 16)
    expected_step = J_hand.T @ (desired[3:6] - observed[3:6]) / 25.0
    update = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value()
    q_d0 = controller.desired_positions(context)
    np.testing.assert_allclose(update[:16] - q_d0, expected_step, atol=1e-12)
    np.testing.assert_array_equal(update[16:], 0.0)
    assert np.max(np.abs(expected_step)) > 1e-4
    assert np.all(expected_step[4:] == 0.0)  # only the index finger's joints 0-3 move


def test_admittance_rate_limit_and_joint_limits(hand_plant):
    params = AdmittanceParams(error="full", stiffness=0.01, max_joint_speed=2.0, period=0.01)
    controller = AdmittanceController(hand_plant, params=params)
    context = controller.CreateDefaultContext()
    x = hand_plant.GetPositionsAndVelocities(hand_plant.CreateDefaultContext())
    desired = np.zeros(12)
    desired[3:6] = [50.0, 0, 0]
    controller.get_desired_forces_input_port().FixValue(context, desired)
    controller.get_observed_forces_input_port().FixValue(context, np.zeros(12))
    controller.get_in_contact_input_port().FixValue(context, [0, 1, 1, 0])
    controller.get_plant_state_input_port().FixValue(context, x)
    q0 = controller.desired_positions(context)
    step = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value()[:16] - q0
    assert np.max(np.abs(step)) == pytest.approx(0.02)  # 2 rad/s for 10 ms
    q_near_limit = q0.copy()
    q_near_limit[1] = 1.60  # joint_1's upper limit is 1.61
    controller.SetDesiredPositions(context, q_near_limit)
    after = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value()[:16]
    assert after[1] == pytest.approx(1.61)


def test_admittance_follows_a_hand_reference(hand_plant):
    controller = AdmittanceController(hand_plant, params=AdmittanceParams(error="full", period=0.01))
    context = controller.CreateDefaultContext()
    x = hand_plant.GetPositionsAndVelocities(hand_plant.CreateDefaultContext())
    for port, value in ((controller.get_desired_forces_input_port(), np.zeros(12)),
                        (controller.get_observed_forces_input_port(), np.zeros(12)),
                        (controller.get_in_contact_input_port(), [1, 1, 1, 1]),
                        (controller.get_plant_state_input_port(), x)):
        port.FixValue(context, value)
    q0 = controller.desired_positions(context)
    unreferenced = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value()
    np.testing.assert_array_equal(unreferenced, np.r_[q0, np.zeros(16)])
    v_ref = np.linspace(-0.5, 0.5, 16)
    controller.get_hand_reference_state_input_port().FixValue(context, np.r_[q0, v_ref])
    after = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value()
    np.testing.assert_allclose(after, np.r_[q0 + 0.01 * v_ref, v_ref], atol=1e-15)


def test_admittance_closes_a_finger_that_does_not_touch(hand_plant):
    params = AdmittanceParams(error="full", closing_force=1.0)
    controller = AdmittanceController(hand_plant, params=params, fingers=["index"])
    context = controller.CreateDefaultContext()
    x = hand_plant.GetPositionsAndVelocities(hand_plant.CreateDefaultContext())
    controller.get_desired_forces_input_port().FixValue(context, np.zeros(12))
    controller.get_observed_forces_input_port().FixValue(context, np.zeros(12))
    controller.get_in_contact_input_port().FixValue(context, np.zeros(4))
    controller.get_plant_state_input_port().FixValue(context, x)
    step = controller.joint_step(context)
    assert step[1] > 0 and step[2] > 0  # index flexes toward its pad side
    assert np.count_nonzero(step) == np.count_nonzero(step[:4])


def test_a_lone_touching_finger_holds_while_the_other_closes(hand_plant):
    params = AdmittanceParams(error="full", closing_force=1.0)
    controller = AdmittanceController(hand_plant, params=params, fingers=["thumb", "index"])
    context = controller.CreateDefaultContext()
    desired = np.zeros(12)
    desired[3:6] = [2.0, 0.0, 0.0]  # the index should push, but touches alone
    controller.get_desired_forces_input_port().FixValue(context, desired)
    controller.get_observed_forces_input_port().FixValue(context, np.zeros(12))
    controller.get_in_contact_input_port().FixValue(context, [0, 1, 0, 0])
    controller.get_plant_state_input_port().FixValue(
        context, hand_plant.GetPositionsAndVelocities(hand_plant.CreateDefaultContext()))
    step = controller.joint_step(context)
    assert np.all(step[:4] == 0.0)       # the index (joints 0-3) holds
    assert np.max(np.abs(step[12:])) > 0  # the thumb (joints 12-15) closes
    controller.get_in_contact_input_port().FixValue(context, [1, 1, 0, 0])
    assert np.max(np.abs(controller.joint_step(context)[:4])) > 0  # both touch: it pushes


@pytest.mark.parametrize("params, pattern", [
    (AdmittanceParams(stiffness=0.0), r"AdmittanceParams.stiffness must be finite and > 0, got 0"),
    (AdmittanceParams(max_joint_speed=-1.0), r"AdmittanceParams.max_joint_speed must be"),
    (AdmittanceParams(closing_force=-1.0), r"AdmittanceParams.closing_force must be finite and >= 0"),
    (AdmittanceParams(error="normals"), r"AdmittanceParams.error must be one of"),
    (AdmittanceParams(deadband=-0.1), r"AdmittanceParams.deadband must be finite and >= 0, got -0.1"),
])
def test_admittance_bad_parameters(hand_plant, params, pattern):
    with pytest.raises(ValueError, match=pattern):
        AdmittanceController(hand_plant, params=params)


def test_observable_error_acts_only_on_what_the_observed_force_shows(hand_plant):
    """error "observable": the step is K^-1 J^T (P e) per finger; an error that P removes
    moves nothing, where the paper's full error moves the finger."""
    plant_context = hand_plant.CreateDefaultContext()
    hand = hand_plant.GetModelInstanceByName("allegro_hand")
    q = hand_plant.GetPositions(plant_context, hand)
    q[1:4] = [0.4, 0.3, 0.2]
    hand_plant.SetPositions(plant_context, hand, q)
    x = hand_plant.GetPositionsAndVelocities(plant_context)
    n = np.array([0.0, 0.6, 0.8])
    P = np.zeros((12, 12))
    P[3:6, 3:6] = np.outer(n, n)  # the index finger's normal only
    desired, observed = np.zeros(12), np.zeros(12)
    desired[3:6] = [1.0, 0.2, -0.3]
    steps = {}
    for error in ("full", "observable"):
        params = AdmittanceParams(stiffness=25.0, max_joint_speed=100.0, error=error)
        controller = AdmittanceController(hand_plant, params=params)
        context = controller.CreateDefaultContext()
        controller.get_desired_forces_input_port().FixValue(context, desired)
        controller.get_observed_forces_input_port().FixValue(context, observed)
        controller.get_in_contact_input_port().FixValue(context, [0, 1, 1, 0])
        controller.get_plant_state_input_port().FixValue(context, x)
        controller.get_observable_input_port().FixValue(context, P.ravel())
        steps[error] = controller.joint_step(context)
        if error == "observable":
            tangent = np.zeros(12)
            tangent[3:6] = [1.0, 0.0, 0.0]  # orthogonal to n: invisible
            controller.get_desired_forces_input_port().FixValue(context, tangent)
            np.testing.assert_array_equal(controller.joint_step(context), 0.0)
    J = hand_plant.CalcJacobianTranslationalVelocity(
        plant_context, JacobianWrtVariable.kV, hand_plant.GetFrameByName("index_tip"),
        np.zeros(3), hand_plant.world_frame(), hand_plant.world_frame())
    J_hand = np.stack([hand_plant.GetVelocitiesFromArray(hand, row) for row in J])
    e = desired[3:6]
    np.testing.assert_allclose(steps["full"], J_hand.T @ e / 25.0, atol=1e-12)
    np.testing.assert_allclose(steps["observable"], J_hand.T @ (np.outer(n, n) @ e) / 25.0,
                               atol=1e-12)
    assert np.max(np.abs(steps["full"] - steps["observable"])) > 1e-4


def _flexed_index(hand_plant):
    """(the plant state with the index finger flexed, the index tip's Jacobian (3, 16)
    with respect to the hand's velocities)."""
    plant_context = hand_plant.CreateDefaultContext()
    hand = hand_plant.GetModelInstanceByName("allegro_hand")
    q = hand_plant.GetPositions(plant_context, hand)
    q[1:4] = [0.4, 0.3, 0.2]
    hand_plant.SetPositions(plant_context, hand, q)
    J = hand_plant.CalcJacobianTranslationalVelocity(
        plant_context, JacobianWrtVariable.kV, hand_plant.GetFrameByName("index_tip"),
        np.zeros(3), hand_plant.world_frame(), hand_plant.world_frame())
    J_hand = np.stack([hand_plant.GetVelocitiesFromArray(hand, row) for row in J])
    return hand_plant.GetPositionsAndVelocities(plant_context), J_hand



def _press_index(controller, context, x) -> np.ndarray:
    """Fixes the controller's inputs for the index finger's planned force alone (index and
    middle touching, nothing observed, the plant at x); returns the desired forces."""
    desired = np.zeros(12)
    desired[3:6] = [1.0, 0.2, -0.3]
    controller.get_desired_forces_input_port().FixValue(context, desired)
    controller.get_observed_forces_input_port().FixValue(context, np.zeros(12))
    controller.get_in_contact_input_port().FixValue(context, [0, 1, 1, 0])
    controller.get_plant_state_input_port().FixValue(context, x)
    return desired

def test_feedforward_is_J_transpose_f_des_of_the_grasping_fingers(hand_plant):
    """hand_actuation = sum over the touching fingers of J_i^T f_des,i [N*m], once two
    fingers of the grasp touch; zero for a finger that does not touch, zero while only
    one touches, and zero with feedforward off."""
    x, J_index = _flexed_index(hand_plant)
    desired = np.zeros(12)
    desired[0:3] = [5.0, 5.0, 5.0]  # thumb: not in contact, so no torque
    desired[3:6] = [1.0, 0.2, -0.3]  # index
    desired[6:9] = [0.0, 0.0, 0.0]  # middle touches with no planned force

    def actuation(feedforward, in_contact):
        params = AdmittanceParams(feedforward=feedforward, closing_force=1.0)
        controller = AdmittanceController(hand_plant, params=params)
        context = controller.CreateDefaultContext()
        controller.get_desired_forces_input_port().FixValue(context, desired)
        controller.get_observed_forces_input_port().FixValue(context, np.zeros(12))
        controller.get_in_contact_input_port().FixValue(context, in_contact)
        controller.get_plant_state_input_port().FixValue(context, x)
        controller.get_observable_input_port().FixValue(context, np.eye(12).ravel())
        controller.get_contact_normals_input_port().FixValue(context, np.tile([1.0, 0, 0], 4))
        update = controller.EvalUniquePeriodicDiscreteUpdate(context)
        np.testing.assert_array_equal(controller.get_hand_actuation_output_port().Eval(
            context), update.get_vector(1).value())  # before the update: what it gives
        return update.get_vector(1).value()

    tau = actuation(True, [0, 1, 1, 0])
    np.testing.assert_allclose(tau, J_index.T @ desired[3:6], atol=1e-12)
    assert np.max(np.abs(tau)) > 0.01 and np.all(tau[4:] == 0.0)
    np.testing.assert_array_equal(actuation(True, [0, 1, 0, 0]), 0.0)  # a lone finger
    np.testing.assert_array_equal(actuation(False, [0, 1, 1, 0]), 0.0)


def test_normal_error_acts_along_the_sensed_normals_on_what_can_change(hand_plant):
    """error "normal": e = P (f_des - f_obs), P = sensed_normal_projector(observable_W,
    contact_normals_W): with the raw readings' observable (each normal), the index's
    normal part of the error, K^-1 J^T (n n^T e), and a tangential error moves nothing;
    with an observed force that cannot change the index's force at all, nothing."""
    x, J = _flexed_index(hand_plant)
    n = np.array([0.0, 0.6, 0.8])
    normals = np.tile([1.0, 0.0, 0.0], 4)
    normals[3:6] = n
    P = np.zeros((12, 12))
    P[3:6, 3:6] = np.outer(n, n)
    controller = AdmittanceController(hand_plant, params=AdmittanceParams(
        error="normal", stiffness=25.0))
    context = controller.CreateDefaultContext()
    desired = _press_index(controller, context, x)
    controller.get_observable_input_port().FixValue(context, P.ravel())
    with pytest.raises(RuntimeError, match="needs the contact_normals_W input"):
        controller.joint_step(context)
    controller.get_contact_normals_input_port().FixValue(context, normals)
    np.testing.assert_allclose(controller.joint_step(context),
                               J.T @ (np.outer(n, n) @ desired[3:6]) / 25.0, atol=1e-12)
    controller.get_observable_input_port().FixValue(context, np.zeros(144))
    np.testing.assert_allclose(controller.joint_step(context), 0.0, atol=1e-15)
    controller.get_observable_input_port().FixValue(context, P.ravel())
    desired[3:6] = np.cross(n, [1.0, 0.0, 0.0])  # tangential
    controller.get_desired_forces_input_port().FixValue(context, desired)
    np.testing.assert_allclose(controller.joint_step(context), 0.0, atol=1e-15)


def test_the_deadband_shrinks_each_fingers_error(hand_plant):
    """deadband d: a finger's error e acts as e (1 - d / |e|), and not at all below d."""
    x, J = _flexed_index(hand_plant)
    desired = np.zeros(12)
    desired[3:6] = [0.3, 0.0, 0.4]  # |e| = 0.5 N

    def step(deadband):
        controller = AdmittanceController(hand_plant, params=AdmittanceParams(
            error="full", stiffness=25.0, deadband=deadband))
        context = controller.CreateDefaultContext()
        controller.get_desired_forces_input_port().FixValue(context, desired)
        controller.get_observed_forces_input_port().FixValue(context, np.zeros(12))
        controller.get_in_contact_input_port().FixValue(context, [0, 1, 1, 0])
        controller.get_plant_state_input_port().FixValue(context, x)
        return controller.joint_step(context)

    np.testing.assert_allclose(step(0.2), J.T @ (desired[3:6] * 0.6) / 25.0, atol=1e-12)
    np.testing.assert_array_equal(step(0.6), 0.0)
    np.testing.assert_allclose(step(0.0), J.T @ desired[3:6] / 25.0, atol=1e-12)


def test_observable_error_needs_its_input(hand_plant):
    controller = AdmittanceController(hand_plant, params=AdmittanceParams(error="observable"))
    context = controller.CreateDefaultContext()
    x = hand_plant.GetPositionsAndVelocities(hand_plant.CreateDefaultContext())
    controller.get_desired_forces_input_port().FixValue(context, np.zeros(12))
    controller.get_observed_forces_input_port().FixValue(context, np.zeros(12))
    controller.get_in_contact_input_port().FixValue(context, [0, 1, 1, 0])
    controller.get_plant_state_input_port().FixValue(context, x)
    with pytest.raises(RuntimeError, match="needs the observable_W input"):
        controller.joint_step(context)


def test_damped_least_squares_moves_the_fingertip_along_its_force_error(hand_plant):
    params = AdmittanceParams(error="full", law="damped_least_squares", compliance=0.001, damping=1e-6,
                              max_joint_speed=100.0)
    controller = AdmittanceController(hand_plant, params=params)
    context = controller.CreateDefaultContext()
    plant_context = hand_plant.CreateDefaultContext()
    hand = hand_plant.GetModelInstanceByName("allegro_hand")
    q = hand_plant.GetPositions(plant_context, hand)
    q[1:4] = [0.4, 0.3, 0.2]
    hand_plant.SetPositions(plant_context, hand, q)
    controller.get_plant_state_input_port().FixValue(
        context, hand_plant.GetPositionsAndVelocities(plant_context))
    desired = np.zeros(12)
    desired[3:6] = [1.0, 0.5, -0.5]
    controller.get_desired_forces_input_port().FixValue(context, desired)
    controller.get_observed_forces_input_port().FixValue(context, np.zeros(12))
    controller.get_in_contact_input_port().FixValue(context, [0, 1, 1, 0])
    step = controller.joint_step(context)
    J = hand_plant.CalcJacobianTranslationalVelocity(
        plant_context, JacobianWrtVariable.kV, hand_plant.GetFrameByName("index_tip"),
        np.zeros(3), hand_plant.world_frame(), hand_plant.world_frame())
    J_hand = np.stack([hand_plant.GetVelocitiesFromArray(hand, row) for row in J])
    np.testing.assert_allclose(J_hand @ step, 0.001 * desired[3:6], atol=1e-8)
    # The transpose law, by contrast, moves it across the error too.
    transpose = AdmittanceController(hand_plant, params=AdmittanceParams(error="full", max_joint_speed=100.0))
    t_context = transpose.CreateDefaultContext()
    for port in ("plant_state", "desired_forces_W", "observed_forces_W", "in_contact"):
        transpose.GetInputPort(port).FixValue(t_context, controller.GetInputPort(port).Eval(context))
    motion = J_hand @ transpose.joint_step(t_context)
    cosine = motion @ desired[3:6] / np.linalg.norm(motion) / np.linalg.norm(desired[3:6])
    assert cosine < 0.99


@pytest.mark.parametrize("params, pattern", [
    (AdmittanceParams(compliance=0.001),
     r"AdmittanceParams.compliance=0.001 is not used: law 'jacobian_transpose' does not use it"),
    (AdmittanceParams(damping=0.02), r"AdmittanceParams.damping=0.02 is not used"),
    (AdmittanceParams(law="damped_least_squares", stiffness=40.0),
     r"AdmittanceParams.stiffness=40.0 is not used: law 'damped_least_squares'"),
])
def test_admittance_refuses_the_gains_of_the_law_it_does_not_use(params, pattern):
    with pytest.raises(ValueError, match=pattern):
        params.check()
    # Negative control: each law takes its own gains.
    AdmittanceParams(stiffness=40.0).check()
    AdmittanceParams(law="damped_least_squares", compliance=0.001, damping=0.02).check()


def test_admittance_without_force_feedback_steps_nothing_and_feeds_nothing(hand_plant):
    """force_feedback False (feedback "none"): the same params, no joint step whatever the
    error, no closing, no feed-forward; with it on, the same inputs step the finger."""
    params = AdmittanceParams(error="full", closing_force=1.0)
    steps = {}
    for feedback in (True, False):
        controller = AdmittanceController(hand_plant, params=params, fingers=["thumb", "index"],
                                          force_feedback=feedback)
        assert controller.params == params and controller.force_feedback == feedback
        context = controller.CreateDefaultContext()
        x = hand_plant.GetPositionsAndVelocities(hand_plant.CreateDefaultContext())
        controller.get_plant_state_input_port().FixValue(context, x)
        desired = np.zeros(12)
        desired[:6] = [1.0, 0.0, 0.0, -1.0, 0.0, 0.0]
        controller.get_desired_forces_input_port().FixValue(context, desired)
        controller.get_observed_forces_input_port().FixValue(context, np.zeros(12))
        controller.get_in_contact_input_port().FixValue(context, [1, 1, 0, 0])
        steps[feedback] = controller.joint_step(context)
        update = controller.EvalUniquePeriodicDiscreteUpdate(context)
        tau = update.get_vector(1).value()
        assert np.any(tau) == feedback
    assert np.linalg.norm(steps[True]) > 1e-4 and not np.any(steps[False])


# --- the hand's fingers: ports sized by hand_fingers -------------------------------------

THREE = ("thumb", "index", "middle")        # the Allegro's without the ring finger
FIVE = ("f0", "thumb", "index", "f3", "middle")  # five names; the grasp's rows move


def _moved_rows(values, hand_fingers, width=3):
    """The 4-finger fixture's rows of thumb, index and middle (the grasp's; the ring does
    not touch) placed at those fingers' rows of hand_fingers, zero elsewhere."""
    out = np.zeros((len(hand_fingers), width))
    values = np.reshape(values, (4, width))
    for k, finger in enumerate(("thumb", "index", "middle")):
        out[hand_fingers.index(finger)] = values[k]
    return out.ravel() if width > 1 else out[:, 0]


@pytest.mark.parametrize("hand_fingers", [THREE, FIVE])
def test_estimator_and_planner_ports_are_sized_by_the_hand_fingers(hand_fingers):
    """n = 3 or 5 hand fingers: every per-finger port has 3 n or n entries (and the
    extrinsic contacts after); with the 4-finger fixture's grasp placed at the hand's rows,
    the estimate and the plan are the 4-finger ones at those rows, zero elsewhere."""
    n, rows = len(hand_fingers), [hand_fingers.index(f) for f in THREE]
    estimator = ForceEstimator(params=ForceEstimatorParams(prior="none"), object_params=OBJECT,
                               hand_fingers=hand_fingers, fingers=THREE)
    planner = ForcePlanner(params=ForcePlannerParams(), object_params=OBJECT,
                           hand_fingers=hand_fingers, fingers=THREE)
    for port, size in ((estimator.get_finger_forces_input_port(), n),
                       (estimator.get_contact_points_input_port(), 3 * n),
                       (estimator.get_contact_normals_input_port(), 3 * n),
                       (estimator.get_in_contact_input_port(), n),
                       (estimator.get_saturated_input_port(), n),
                       (estimator.get_prior_forces_input_port(), 3 * n),
                       (estimator.get_estimated_forces_output_port(), 3 * n),
                       (estimator.get_saturated_fingers_output_port(), n),
                       (estimator.get_missing_fingers_output_port(), n),
                       (estimator.get_observable_output_port(), 9 * n * n),
                       (planner.get_contact_points_input_port(), 3 * n),
                       (planner.get_in_contact_input_port(), n),
                       (planner.get_desired_forces_output_port(), 3 * n)):
        assert port.size() == size, port.get_name()
    with_table = ForceEstimator(params=ForceEstimatorParams(prior="none"),
                                object_params=OBJECT, hand_fingers=hand_fingers,
                                num_extrinsic=2)
    assert with_table.get_estimated_forces_output_port().size() == 3 * (n + 2)
    P, N = world()
    expected = {}
    for system, hand in ((estimator, hand_fingers), (planner, hand_fingers),
                         (ForceEstimator(params=ForceEstimatorParams(prior="none"),
                                         object_params=OBJECT), None),
                         (ForcePlanner(params=ForcePlannerParams(), object_params=OBJECT), None)):
        context = system.CreateDefaultContext()
        move = (lambda v, width=3: np.ravel(v)) if hand is None else (
            lambda v, width=3: _moved_rows(v, hand, width))
        system.get_contact_points_input_port().FixValue(context, move(P))
        system.get_contact_normals_input_port().FixValue(context, move(N))
        system.get_in_contact_input_port().FixValue(context, move(IN_CONTACT, 1))
        system.get_X_WO_input_port().FixValue(context, X_WO)
        if isinstance(system, ForceEstimator):
            system.get_finger_forces_input_port().FixValue(context, move(READINGS, 1))
            port, kind = system.get_estimated_forces_output_port(), "estimated"
        else:
            port, kind = system.get_desired_forces_output_port(), "desired"
        expected.setdefault(kind, []).append(np.reshape(port.Eval(context), (-1, 3)))
    for kind, (forces, four) in expected.items():
        np.testing.assert_allclose(forces[rows], four[:3], atol=1e-12)
        assert np.linalg.norm(four[:3]) > 1.0
        np.testing.assert_array_equal(np.delete(forces, rows, axis=0), 0.0)


def test_the_grasp_must_be_among_the_hand_fingers_and_the_hand_s_names_distinct():
    with pytest.raises(ValueError, match=r"fingers must be distinct names from \('thumb', "
                                         r"'index', 'middle'\), got \['ring'\]"):
        ForceEstimator(params=ForceEstimatorParams(), object_params=OBJECT,
                       hand_fingers=THREE, fingers=["ring"])
    for bad in (("thumb", "thumb"), (), "thumb", ("thumb", 3)):
        with pytest.raises(ValueError, match=r"hand_fingers must be one or more distinct "
                                             r"finger names .* got"):
            ForcePlanner(params=ForcePlannerParams(), object_params=OBJECT, hand_fingers=bad)


def _hand_layout(hand_fingers):
    """The packaged skin on the Allegro's fingertips of hand_fingers; a fifth name's
    "fingertip" is the palm (a body with a collision geometry and a frame)."""
    from geodex_drake.models.taxels import TaxelLayout
    layout = TaxelLayout.load()
    return layout.with_fingertips({f: layout.fingertip_frames.get(f, "palm_link")
                                   for f in hand_fingers})


@pytest.mark.parametrize("hand_fingers", [THREE, ("thumb", "index", "middle", "ring", "palm")])
def test_the_plant_systems_ports_are_sized_by_the_hand_fingers(hand_plant, hand_fingers):
    """The sensor, the controller and the effort check on the Allegro plant with 3 sensed
    fingertips (no ring) and 5 (the palm as a fifth): n and 3 n slots; the hand's joints
    keep their 16."""
    from geodex_drake.systems.effort_check import EffortCheck, EffortCheckParams
    from geodex_drake.systems.tactile_sensor import TactileSensorModel, TactileSensorParams
    layout = _hand_layout(hand_fingers)
    n, N = len(hand_fingers), layout.num_taxels
    sensor = TactileSensorModel(hand_plant, params=TactileSensorParams(), layout=layout)
    controller = AdmittanceController(hand_plant, params=AdmittanceParams(), layout=layout,
                                      fingers=["thumb", "index"])
    check = EffortCheck(hand_plant, params=EffortCheckParams(enabled=True), layout=layout)
    assert sensor.hand_fingers() == hand_fingers
    for port, size in ((sensor.get_taxel_forces_output_port(), N * n),
                       (sensor.get_finger_forces_output_port(), n),
                       (sensor.get_contact_points_output_port(), 3 * n),
                       (sensor.get_contact_normals_output_port(), 3 * n),
                       (sensor.get_in_contact_output_port(), n),
                       (sensor.get_saturated_output_port(), n),
                       (sensor.get_true_contact_forces_output_port(), 3 * n),
                       (sensor.get_true_finger_forces_output_port(), n),
                       (sensor.get_noise_draws_input_port(), N * n),
                       (sensor.get_finger_bias_draws_input_port(), 2 * n),
                       (controller.get_desired_forces_input_port(), 3 * n),
                       (controller.get_observed_forces_input_port(), 3 * n),
                       (controller.get_in_contact_input_port(), n),
                       (controller.get_observable_input_port(), 9 * n * n),
                       (controller.get_contact_normals_input_port(), 3 * n),
                       (controller.get_hand_desired_state_output_port(), 32),
                       (controller.get_hand_actuation_output_port(), 16),
                       (check.get_finger_forces_input_port(), n),
                       (check.get_contact_normals_input_port(), 3 * n),
                       (check.get_in_contact_input_port(), n),
                       (check.get_saturated_input_port(), n),
                       (check.get_lower_bound_fingers_output_port(), n),
                       (check.get_understated_output_port(), n),
                       (check.get_effort_normal_forces_output_port(), n),
                       (check.get_in_contact_output_port(), n)):
        assert port.size() == size, port.get_name()


def test_the_controller_drives_the_index_wherever_its_row_is(hand_plant):
    """The index's force error at its row of three hand fingers (no thumb) moves the joints
    as the 4-finger controller's does at row 1."""
    x, _ = _flexed_index(hand_plant)
    steps = []
    for hand_fingers in (None, ("index", "middle", "ring")):
        n = 4 if hand_fingers is None else 3
        row = 1 if hand_fingers is None else 0
        controller = AdmittanceController(
            hand_plant, params=AdmittanceParams(error="full"), hand_fingers=hand_fingers,
            layout=None if hand_fingers is None else _hand_layout(hand_fingers))
        context = controller.CreateDefaultContext()
        desired, in_contact = np.zeros((n, 3)), np.zeros(n)
        desired[row], in_contact[[row, row + 1]] = [1.0, 0.2, -0.3], 1.0
        controller.get_desired_forces_input_port().FixValue(context, desired.ravel())
        controller.get_observed_forces_input_port().FixValue(context, np.zeros(3 * n))
        controller.get_in_contact_input_port().FixValue(context, in_contact)
        controller.get_plant_state_input_port().FixValue(context, x)
        steps.append(controller.joint_step(context))
    assert np.max(np.abs(steps[0])) > 1e-3
    np.testing.assert_allclose(steps[1], steps[0], atol=1e-15)


# --- the first Eval answers as after one update ---------------------------------------

def _first_eval_then_update(system, context, ports):
    """The ports' values at the first Eval, then after one periodic update (the context)
    and after one forced update (a clone of the context before it): all three are the
    same."""
    first = [np.array(port.Eval(context)) for port in ports]
    forced = context.Clone()
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    for port, value in zip(ports, first):
        np.testing.assert_array_equal(value, port.Eval(context))
    system.ExecuteForcedEvents(forced)
    assert system.updated(forced) and system.updated(context)
    for port, value in zip(ports, first):
        np.testing.assert_array_equal(value, port.Eval(forced))
    return first


def test_the_estimator_and_planner_answer_their_first_eval_as_after_one_update():
    """A fresh context, the inputs fixed, no update yet: the estimate (not zero), OK (not
    TOO_FEW_CONTACTS), the plan (not NOT_PLANNED); then the state, the same."""
    estimator = ForceEstimator(params=ForceEstimatorParams(prior="none"),
                               object_params=OBJECT)
    context = estimator.CreateDefaultContext()
    fix_contacts(estimator, context)
    forces, status, saturated, missing, observable = _first_eval_then_update(
        estimator, context, [estimator.GetOutputPort(name) for name in (
            "estimated_forces_W", "status", "saturated_fingers", "missing_fingers",
            "observable_W")])
    np.testing.assert_allclose(forces.reshape(-1, 3)[:3],
                               estimate_forces(grasp_in_world(), READINGS[:3]), atol=1e-12)
    assert status[0] == Status.OK
    np.testing.assert_array_equal(missing, [0, 0, 0, 1])  # the ring does not touch
    np.testing.assert_array_equal(saturated, 0.0)
    assert round(np.trace(observable.reshape(12, 12))) == 3
    planner = ForcePlanner(params=ForcePlannerParams(), object_params=OBJECT)
    context = planner.CreateDefaultContext()
    fix_contacts(planner, context, with_readings=False)
    desired, margin, status = _first_eval_then_update(planner, context, [
        planner.get_desired_forces_output_port(), planner.get_margin_output_port(),
        planner.get_status_output_port()])
    plan = plan_forces(grasp_in_world())
    np.testing.assert_allclose(desired.reshape(-1, 3)[:3], plan.forces, atol=1e-12)
    assert status[0] == Status.OK and margin[0] == pytest.approx(plan.min_margin)
    # Once updated, the outputs read the state: a changed input shows at the next update.
    planner.get_in_contact_input_port().FixValue(context, [1.0, 0, 0, 0])
    assert planner.get_status_output_port().Eval(context)[0] == Status.OK
    context.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(context))
    assert planner.get_status_output_port().Eval(context)[0] == Status.TOO_FEW_CONTACTS


def test_the_controller_answers_its_first_eval_as_after_one_update(hand_plant):
    """The index's force error, no update yet: hand_desired_state is the measured hand
    positions plus the step, hand_actuation the feed-forward, as one update gives them."""
    x, J = _flexed_index(hand_plant)
    controller = AdmittanceController(hand_plant, params=AdmittanceParams(error="full"))
    context = controller.CreateDefaultContext()
    desired = _press_index(controller, context, x)
    state, actuation = _first_eval_then_update(controller, context, [
        controller.get_hand_desired_state_output_port(),
        controller.get_hand_actuation_output_port()])
    hand = hand_plant.GetModelInstanceByName("allegro_hand")
    q = hand_plant.GetPositionsFromArray(hand, x[:hand_plant.num_positions()])
    step = J.T @ desired[3:6] / AdmittanceParams().stiffness
    np.testing.assert_allclose(state[:16], q + step, atol=1e-12)
    np.testing.assert_allclose(actuation, J.T @ desired[3:6], atol=1e-12)
    assert np.max(np.abs(step)) > 1e-3


# --- AddGeodexControl -----------------------------------------------------------------

def _control_diagram(**kwargs):
    """AddGeodexControl around the fixed hand over the table with a free sphere far from
    it (tests/test_closed_loop.py's plant): (builder, plant, systems), not built."""
    import test_closed_loop as rig
    from geodex_drake.station.control import AddGeodexControl
    from geodex_drake.systems.tactile_sensor import TactileSensorParams
    builder = DiagramBuilder()
    plant = rig.make_plant(builder, (0.7, 0.5, 0.5), weld=False)
    systems = AddGeodexControl(
        builder, plant, object_body=plant.GetBodyByName("sphere"),
        object_params=ObjectParams(mass=0.082), tactile=TactileSensorParams(),
        estimator=ForceEstimatorParams(), planner=ForcePlannerParams(),
        admittance=AdmittanceParams(), scene_graph=builder.GetSubsystemByName("scene_graph"),
        **kwargs)
    return builder, plant, systems


def test_add_geodex_control_gives_every_system_the_hand_s_fingers():
    """The Allegro's layout without the ring finger: every system's ports are sized 3, the
    grasp (thumb, index) among them; gravity compensation is added only when asked."""
    layout = _hand_layout(THREE)
    builder, plant, systems = _control_diagram(layout=layout, fingers=["index", "thumb"],
                                               gravity_compensation=True)
    sizes = {(name, port.get_name()): port.size()
             for name, system in systems.named().items() if name != "gravity_compensation"
             for port in [system.get_input_port(i) for i in range(system.num_input_ports())]
             + [system.get_output_port(i) for i in range(system.num_output_ports())]}
    per_finger = {"finger_forces": 3, "in_contact": 3, "saturated": 3, "missing_fingers": 3,
                  "saturated_fingers": 3, "contact_points_W": 9, "contact_normals_W": 9,
                  "estimated_forces_W": 9, "desired_forces_W": 9, "observed_forces_W": 9,
                  "prior_forces_W": 9, "taxel_forces": 3 * layout.num_taxels,
                  "observable_W": 81, "true_contact_forces_W": 9, "true_finger_forces": 3}
    checked = {key: size for key, size in sizes.items() if key[1] in per_finger}
    # the sensor, the tactile contacts, 2 estimators, the planner, the controller
    assert len({name for name, _ in checked}) == 6
    assert checked == {key: per_finger[key[1]] for key in checked}
    gravity = systems.gravity_compensation
    assert gravity is not None and gravity.get_name() == "gravity_compensation"
    assert builder.IsConnectedOrExported(plant.get_actuation_input_port())
    builder.Build()  # every connection's sizes agree
    builder, plant, systems = _control_diagram()
    assert systems.gravity_compensation is None
    assert not builder.IsConnectedOrExported(plant.get_actuation_input_port())
    assert systems.force_planner.get_desired_forces_output_port().size() == 12
    with pytest.raises(ValueError, match=r"fingers must be distinct names from .* got "
                                         r"\['ring'\]"):
        _control_diagram(layout=layout, fingers=["ring"])
    with pytest.raises(ValueError, match="gravity_compensation must be True or False"):
        _control_diagram(gravity_compensation="yes")



def test_add_geodex_control_refuses_a_plant_that_would_close_an_algebraic_loop():
    """Without sampled output ports the plant's contact results depend on the hand's
    inputs, and the systems' outputs on theirs before their first update: refused, naming
    the setting (Drake's own error at Build would name only ports)."""
    from pydrake.multibody.plant import MultibodyPlantConfig
    from geodex_drake.models import PLANT_CONFIG
    from geodex_drake.station.control import AddGeodexControl
    from geodex_drake.systems.tactile_sensor import TactileSensorParams
    for sampled in (False, True):
        builder = DiagramBuilder()
        plant, _, _ = AddGeodexPlant(builder, "allegro_fixed_table", plant_config=(
            MultibodyPlantConfig(**dict(PLANT_CONFIG, use_sampled_output_ports=sampled))))
        plant.Finalize()

        def add():
            AddGeodexControl(builder, plant, object_body=plant.GetBodyByName("palm_link"),
                             object_params=ObjectParams(), tactile=TactileSensorParams(),
                             estimator=ForceEstimatorParams(), planner=ForcePlannerParams(),
                             admittance=AdmittanceParams())
        if sampled:
            add()
            builder.Build()
            continue
        with pytest.raises(ValueError, match=r"use_sampled_output_ports=False.* would be "
                                             r"algebraic.*use_sampled_output_ports=True"):
            add()


def test_the_controller_starts_at_the_hand_positions_set_after_the_build():
    """The grasp set after the diagram is built, and after SetRandomContext (which resets
    every state to its default): at Simulator.Initialize the controller's q_d is the
    plant's measured hand positions, not the default positions of the plant at its
    construction. The negative control: a start set with SetDesiredPositions is kept."""
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator
    builder, plant, systems = _control_diagram()
    diagram = builder.Build()
    controller = systems.admittance_controller
    hand = plant.GetModelInstanceByName("allegro_hand")
    default = plant.GetPositions(plant.CreateDefaultContext(), hand)
    grasp = default + np.linspace(0.1, 0.4, 16)
    for explicit in (None, grasp - 0.05):
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        diagram.SetRandomContext(context, RandomGenerator(0))
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), hand, grasp)
        controller_context = controller.GetMyMutableContextFromRoot(context)
        if explicit is not None:
            controller.SetDesiredPositions(controller_context, explicit)
        simulator.Initialize()
        expected = grasp if explicit is None else explicit
        state = controller.get_hand_desired_state_output_port().Eval(controller_context)
        np.testing.assert_allclose(state, np.r_[expected, np.zeros(16)], atol=1e-12)
        np.testing.assert_allclose(controller.desired_positions(controller_context), expected,
                                   atol=1e-12)
        assert np.max(np.abs(expected - default)) >= 0.05  # not the stale default
