"""TactileSensorModel: the LeafSystem alone on fixed inputs taken from a small plant (the hand on
a vertical slide with its index fingertip pressed into the table), and short simulations for
seeding and the sample period."""

import dataclasses as dc
import subprocess
import sys

import numpy as np
import pytest
from conftest import add_hand_on_a_slide, set_index_press
from pydrake.common import RandomGenerator
from pydrake.common.value import AbstractValue
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser, ProcessModelDirectives
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    ContactResults,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

import geodex_drake
from geodex_drake import ForceEstimator, ForceEstimatorParams
from geodex_drake.models import PLANT_CONFIG, ConfigurePackageMap, LoadDirectives
from geodex_drake.models.taxels import FINGERS, TaxelLayout, capsule_distance_and_normal
from geodex_drake.sensing import NUM_DRAWS_PER_TAXEL
from geodex_drake.systems.common import ObjectParams, Status
from geodex_drake.systems.tactile_sensor import (
    SENSOR_PRESETS,
    TAXELS_PER_FINGER,
    AddTactileRandomSources,
    TactileSensorModel,
    TactileSensorParams,
)

GRAVITY = 9.81
INDEX = FINGERS.index("index")
N = TAXELS_PER_FINGER
K = len(FINGERS)


def _hand_on_a_slide(contact_model=None, depth=0.001, representation=None, sampled=True):
    """The index-fingertip press of conftest, the apex about ``depth`` into the table
    (negative: above it). Returns the builder, the finalized plant, the slide, the hand
    instance and depth. ``sampled=False``: the plant's contact results are computed from the
    current state rather than sampled at the last step (for the static tests)."""
    builder = DiagramBuilder()
    config = dict(PLANT_CONFIG, use_sampled_output_ports=sampled)
    if contact_model is not None:
        config["contact_model"] = contact_model
    if representation is not None:
        config["contact_surface_representation"] = representation
    plant, slide, hand = add_hand_on_a_slide(builder, MultibodyPlantConfig(**config))
    return builder, plant, slide, hand, depth


_set_pose = set_index_press


class StaticContact:
    """A plant in a pressed configuration (at rest), its contact results and body poses."""

    def __init__(self, contact_model=None, depth=0.001, representation=None):
        builder, plant, slide, hand, depth = _hand_on_a_slide(contact_model, depth,
                                                              representation, sampled=False)
        self.diagram = builder.Build()
        self.plant = plant
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyContextFromRoot(self.context)
        _set_pose(plant, self.plant_context, slide, hand, depth)
        self.results = plant.get_contact_results_output_port().Eval(self.plant_context)
        self.poses = plant.get_body_poses_output_port().Eval(self.plant_context)
        self.inspector = plant.get_geometry_query_input_port().Eval(
            self.plant_context).inspector()
        self.X_WF = plant.GetBodyByName("index_tip").EvalPoseInWorld(self.plant_context)

    def sensor(self, params, **kwargs):
        sensor = TactileSensorModel(self.plant, params=params, **kwargs)
        context = sensor.CreateDefaultContext()
        self.fix(sensor, context, self.results)
        sensor.get_taxel_parameter_draws_input_port().FixValue(
            context, np.full(sensor.get_taxel_parameter_draws_input_port().size(), 0.5))
        sensor.get_noise_draws_input_port().FixValue(
            context, np.zeros(sensor.get_noise_draws_input_port().size()))
        return sensor, context

    def fix(self, sensor, context, results):
        sensor.get_contact_results_input_port().FixValue(context, AbstractValue.Make(results))
        sensor.get_body_poses_input_port().FixValue(context, AbstractValue.Make(self.poses))


def _step(sensor, context):
    """Applies one periodic update to ``context`` and advances its time by one period."""
    update = sensor.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(update.Clone())
    context.SetTime(context.get_time() + sensor.params().period)


def _read(sensor, context):
    return {port: sensor.GetOutputPort(port).Eval(context) for port in (
        "taxel_forces", "finger_forces", "contact_points_W", "contact_normals_W", "in_contact",
        "true_contact_forces_W", "true_finger_forces")}


@pytest.fixture(scope="module")
def hydroelastic():
    return StaticContact()


@pytest.fixture(scope="module")
def point():
    return StaticContact("point")


def _expected_hydroelastic(static):
    """From the contact results, independently: the index skin's net force on the table, the
    pressure-weighted mean normal out of the skin, and the pressure integral."""
    (skin,) = static.plant.GetCollisionGeometriesForBody(static.plant.GetBodyByName("index_tip"))
    results = static.results
    assert results.num_hydroelastic_contacts() == 1 and results.num_point_pair_contacts() == 0
    info = results.hydroelastic_contact_info(0)
    surface = info.contact_surface()
    assert skin in (surface.id_M(), surface.id_N())
    sign = -1.0 if surface.id_M() == skin else 1.0  # normals point into M; F_Ac_W acts on M
    field = surface.tri_e_MN() if surface.is_triangle() else surface.poly_e_MN()
    faces = range(surface.num_faces())
    weights = np.array([surface.area(f) * field.EvaluateCartesian(f, surface.centroid(f))
                        for f in faces])
    normals = sign * np.array([surface.face_normal(f) for f in faces])
    n_mean = weights @ normals / np.linalg.norm(weights @ normals)
    f_on_table = sign * info.F_Ac_W().translational()
    return f_on_table, n_mean, weights.sum(), surface


# ---- physics on fixed inputs ----------------------------------------------------------------

@pytest.mark.parametrize("representation", [None, "triangle"])
def test_hydroelastic_taxels_sum_to_drakes_net_normal_force(hydroelastic, representation):
    static = hydroelastic if representation is None else StaticContact(
        representation=representation)
    sensor, context = static.sensor(TactileSensorParams.ideal())
    _step(sensor, context)
    out = _read(sensor, context)
    f_on_table, n_mean, pressure_integral, surface = _expected_hydroelastic(static)
    net_normal = f_on_table @ n_mean  # F . n_mean, the net normal force on the table
    taxels = out["taxel_forces"].reshape(K, N)
    assert taxels[INDEX].sum() == pytest.approx(net_normal, rel=1e-9)
    assert out["finger_forces"][INDEX] == pytest.approx(net_normal, rel=1e-9)
    assert out["true_finger_forces"][INDEX] == pytest.approx(net_normal, rel=1e-9)
    np.testing.assert_array_equal(np.delete(taxels, INDEX, axis=0), 0.0)
    np.testing.assert_array_equal(out["in_contact"], [0, 1, 0, 0])
    # a flat press: n_mean is the table's downward normal, so this is the vertical force
    assert n_mean @ [0, 0, -1] > 0.999
    assert net_normal == pytest.approx(-f_on_table[2], rel=1e-3)
    np.testing.assert_allclose(out["true_contact_forces_W"].reshape(K, 3)[INDEX], f_on_table,
                               rtol=1e-12)
    # the bare pressure integral instead, when asked
    bare, bare_context = static.sensor(TactileSensorParams.ideal(scale_to_solver_force=False))
    _step(bare, bare_context)
    assert bare.get_finger_forces_output_port().Eval(bare_context)[INDEX] == pytest.approx(
        pressure_integral, rel=1e-9)
    assert surface.num_faces() > 20


def test_point_contact_taxels_sum_to_drakes_normal_force(point):
    sensor, context = point.sensor(TactileSensorParams.ideal())
    _step(sensor, context)
    out = _read(sensor, context)
    results = point.results
    assert results.num_point_pair_contacts() == 1 and results.num_hydroelastic_contacts() == 0
    info = results.point_pair_contact_info(0)
    tip = point.plant.GetBodyByName("index_tip").index()
    nhat_BA_W = info.point_pair().nhat_BA_W
    if info.bodyA_index() == tip:
        f_on_table, n_out = info.contact_force(), -nhat_BA_W
    else:
        f_on_table, n_out = -info.contact_force(), nhat_BA_W
    np.testing.assert_allclose(n_out, [0, 0, -1], atol=1e-9)  # into the table
    assert out["finger_forces"][INDEX] == pytest.approx(f_on_table @ n_out, rel=1e-12)
    assert out["finger_forces"][INDEX] > 1.0
    assert out["taxel_forces"].reshape(K, N)[INDEX].sum() == pytest.approx(
        f_on_table @ n_out, rel=1e-12)
    np.testing.assert_allclose(out["true_contact_forces_W"].reshape(K, 3)[INDEX], f_on_table)
    np.testing.assert_array_equal(out["in_contact"], [0, 1, 0, 0])


@pytest.mark.parametrize("which", ["hydroelastic", "point"])
def test_centre_of_pressure_on_the_skin_and_normal_into_the_table(which, request):
    static = request.getfixturevalue(which)
    sensor, context = static.sensor(TactileSensorParams.ideal())
    _step(sensor, context)
    out = _read(sensor, context)
    p_WC = out["contact_points_W"].reshape(K, 3)[INDEX]
    n_W = out["contact_normals_W"].reshape(K, 3)[INDEX]
    layout = sensor.layout()
    p_FC = static.X_WF.inverse() @ p_WC
    distance, _ = capsule_distance_and_normal(p_FC, layout.radius, layout.body_length)
    assert abs(distance[0]) < 1.5e-3  # on the skin (a weighted mean of taxels on it)
    apex_W = static.X_WF @ np.array([0.0, 0.0, layout.radius])
    assert np.linalg.norm(p_WC[:2] - apex_W[:2]) < 2e-3  # under the pressed apex
    assert np.linalg.norm(n_W) == pytest.approx(1.0, rel=1e-12)
    assert n_W @ [0, 0, -1] > 0.98  # out of the skin, into the table
    # fingers that read nothing: the fingertip origin and the pad normal, in W
    for finger in ("thumb", "ring"):
        k = FINGERS.index(finger)
        X_WF = static.plant.GetBodyByName(f"{finger}_tip").EvalPoseInWorld(static.plant_context)
        np.testing.assert_allclose(out["contact_points_W"].reshape(K, 3)[k], X_WF.translation(),
                                   atol=1e-12)
        np.testing.assert_allclose(out["contact_normals_W"].reshape(K, 3)[k],
                                   X_WF.rotation().matrix()[:, 0], atol=1e-12)


def test_a_shallow_press_activates_only_the_apex_taxel():
    # 0.1 mm: a patch of ~1.6 mm radius (50 faces), 1 mm off the apex (the index finger is
    # splayed 5 deg), inside the apex taxel's patch (radius ~3.1 mm)
    static = StaticContact(depth=0.0001)
    sensor, context = static.sensor(TactileSensorParams.ideal())
    _step(sensor, context)
    taxels = sensor.get_taxel_forces_output_port().Eval(context).reshape(K, N)
    f_on_table, n_mean, _, _ = _expected_hydroelastic(static)
    assert np.flatnonzero(taxels[INDEX]).tolist() == [0]  # the apex
    assert taxels[INDEX, 0] == pytest.approx(f_on_table @ n_mean, rel=1e-9)


# ---- the error model in the system ----------------------------------------------------------

def test_threshold_hysteresis_and_saturation_are_visible(hydroelastic):
    """Draws fixed at 0.5: threshold 0.3 N, hysteresis 0.1 N for every taxel."""
    ideal, ideal_context = hydroelastic.sensor(TactileSensorParams.ideal())
    params = TactileSensorParams.ideal(enable_threshold=True, enable_hysteresis=True,
                                       hysteresis_decay_time=0.05)
    sensor, context = hydroelastic.sensor(params)
    _step(ideal, ideal_context)
    _step(sensor, context)
    f = ideal.get_taxel_forces_output_port().Eval(ideal_context)
    y = sensor.get_taxel_forces_output_port().Eval(context)
    np.testing.assert_allclose(sensor.taxel_parameters(context).threshold, 0.3)
    small = (f > 0) & (f < 0.3)
    assert small.any() and (f >= 0.3).any()
    np.testing.assert_array_equal(y[small], 0.0)  # below threshold: nothing
    np.testing.assert_array_equal(y[f >= 0.3], f[f >= 0.3])  # above: the force (a jump)
    # release: the contact disappears, the active taxels keep 0.1 N less 0.1 dt / T per update
    hydroelastic.fix(sensor, context, ContactResults())
    _step(sensor, context)
    y_released = sensor.get_taxel_forces_output_port().Eval(context)
    np.testing.assert_allclose(y_released[f >= 0.3], 0.1 * (1 - 0.01 / 0.05), rtol=1e-12)
    np.testing.assert_array_equal(y_released[f < 0.3], 0.0)
    # a phantom reading (0.08 N a taxel) below the threshold (0.3 N) is no contact
    phantom = sensor.get_finger_forces_output_port().Eval(context)[INDEX]
    assert phantom == pytest.approx(0.08 * np.count_nonzero(f >= 0.3), rel=1e-12)
    assert phantom > 0.3
    assert sensor.get_in_contact_output_port().Eval(context)[INDEX] == 0.0
    assert sensor.get_true_finger_forces_output_port().Eval(context)[INDEX] == 0.0
    for _ in range(4):
        _step(sensor, context)
    assert not sensor.get_taxel_forces_output_port().Eval(context).any()  # decayed after T
    assert sensor.get_in_contact_output_port().Eval(context)[INDEX] == 0.0
    # saturation: a 0.5 N limit clips the loaded taxels
    clipped, clipped_context = hydroelastic.sensor(
        TactileSensorParams.ideal(enable_saturation=True, saturation=0.5))
    _step(clipped, clipped_context)
    y = clipped.get_taxel_forces_output_port().Eval(clipped_context)
    np.testing.assert_array_equal(y, np.minimum(f, 0.5))
    assert (f > 0.5).any()


@pytest.mark.parametrize("magnitude_draw, sign_draw, expected_bias", [
    (1.0, 0.9, 0.5), (0.5, 0.1, -0.25), (0.0, 0.9, 0.0)])
def test_a_fingertip_bias_moves_its_reading_by_the_drawn_amount(
        hydroelastic, magnitude_draw, sign_draw, expected_bias):
    """finger_bias_range [0, 0.5]: the index's readings are scaled so that their sum moves
    by the drawn bias (magnitude 0.5 u, sign by the second draw), its centre of pressure
    and normal unchanged; the unloaded fingertips read nothing still."""
    ideal, ideal_context = hydroelastic.sensor(TactileSensorParams.ideal())
    sensor, context = hydroelastic.sensor(TactileSensorParams.ideal(
        finger_bias_range=[0.0, 0.5]))
    draws = np.zeros((2, K))
    draws[:, INDEX] = [magnitude_draw, sign_draw]
    sensor.get_finger_bias_draws_input_port().FixValue(context, draws.ravel())
    _step(ideal, ideal_context)
    _step(sensor, context)
    truth, read = _read(ideal, ideal_context), _read(sensor, context)
    assert truth["finger_forces"][INDEX] > 1.0
    np.testing.assert_allclose(read["finger_forces"][INDEX],
                               truth["finger_forces"][INDEX] + expected_bias, rtol=1e-12)
    np.testing.assert_array_equal(np.delete(read["finger_forces"], INDEX), 0.0)
    for port in ("contact_points_W", "contact_normals_W", "in_contact"):
        np.testing.assert_allclose(read[port], truth[port], atol=1e-12)
    # A later draw is not used: the bias is latched at the first update.
    sensor.get_finger_bias_draws_input_port().FixValue(context, np.zeros(2 * K))
    _step(sensor, context)
    np.testing.assert_allclose(_read(sensor, context)["finger_forces"][INDEX],
                               truth["finger_forces"][INDEX] + expected_bias, rtol=1e-12)


def test_a_fingertip_noise_is_drawn_every_update_and_never_reads_below_zero(hydroelastic):
    ideal, ideal_context = hydroelastic.sensor(TactileSensorParams.ideal())
    _step(ideal, ideal_context)
    truth = ideal.get_finger_forces_output_port().Eval(ideal_context)[INDEX]
    sensor, context = hydroelastic.sensor(TactileSensorParams.ideal(finger_noise_std=0.5))
    port = sensor.get_finger_noise_draws_input_port()
    for z, expected in ((1.0, truth + 0.5), (-2.0, truth - 1.0), (-1e3, 0.0)):
        draws = np.zeros(K)
        draws[INDEX] = z
        port.FixValue(context, draws)
        _step(sensor, context)
        assert sensor.get_finger_forces_output_port().Eval(context)[INDEX] == pytest.approx(
            expected, rel=1e-12, abs=1e-12)


def test_the_fingertip_errors_random_inputs_are_connected_only_when_used():
    optional = ["tactile_sensor_finger_bias_draws", "tactile_sensor_finger_noise_draws",
                "tactile_sensor_unresponsive_taxel_draws"]
    for params, names in (
            (TactileSensorParams(), []),
            (TactileSensorParams(finger_saturation={"thumb": 2.0},
                                 finger_taxel_saturation={"thumb": 1.0},
                                 unresponsive_taxel_fraction={"thumb": 0.01}), []),  # 0 taxels
            (TactileSensorParams(finger_bias_range=[0.1, 0.5], finger_noise_std=0.2),
             optional[:2]),
            (TactileSensorParams(finger_bias_range=[0.1, 0.5], finger_noise_std=0.2,
                                 unresponsive_taxel_fraction={"thumb": 0.1}), optional)):
        builder, plant, *_ = _hand_on_a_slide()
        sensor = builder.AddSystem(TactileSensorModel(plant, params=params))
        AddTactileRandomSources(builder, sensor)
        added = [system.get_name() for system in builder.GetSystems()]
        assert [name for name in added if name in optional] == names
        if names:  # after every other source, so that a seed's other draws stay
            assert added[-1] == names[-1]


def test_after_a_release_the_phantom_is_no_contact_and_is_gone_after_T(hydroelastic):
    """Default parameters (T = 1 s), random draws: released from the press, the index reads
    its hysteresis offsets, decaying; in_contact is 1 exactly where a taxel reads at least its
    threshold (for these draws: never), and from T on every reading is exactly 0."""
    sensor, context = hydroelastic.sensor(TactileSensorParams())
    rng = np.random.default_rng(0)
    sensor.get_taxel_parameter_draws_input_port().FixValue(
        context, rng.uniform(size=NUM_DRAWS_PER_TAXEL * K * N))

    def step():
        sensor.get_noise_draws_input_port().FixValue(context, rng.normal(size=K * N))
        _step(sensor, context)
        return (sensor.get_taxel_forces_output_port().Eval(context).reshape(K, N),
                sensor.get_in_contact_output_port().Eval(context))

    for _ in range(30):
        _, in_contact = step()
    np.testing.assert_array_equal(in_contact, [0, 1, 0, 0])
    hydroelastic.fix(sensor, context, ContactResults())
    threshold = sensor.taxel_parameters(context).threshold
    phantom = []
    for _ in range(100):  # T / period
        taxels, in_contact = step()
        np.testing.assert_array_equal(in_contact, (taxels >= threshold).any(axis=1) & (
            taxels > 0).any(axis=1))
        assert in_contact[INDEX] == 0.0
        phantom.append(taxels[INDEX].sum())
    assert phantom[0] > 0.25 and phantom[49] > 0.15  # 10 ms and 0.5 s after the release
    assert not step()[0].any()  # gone after T
    assert sensor.get_true_finger_forces_output_port().Eval(context)[INDEX] == 0.0


@pytest.mark.parametrize("saturation, saturated", [(0.02, True), (20.0, False)])
def test_a_saturated_fingertip_is_flagged_and_the_estimator_says_so(hydroelastic, saturation,
                                                                    saturated):
    """The press (about 4 N on the index fingertip), default error model: with a 0.02 N
    saturation every loaded taxel reads 0.02 N, the sensor flags the index, and an estimator
    fed the index's reading in a thumb-index pinch reports SATURATED with the index; with the
    default 20 N saturation (the negative control), no flag and OK."""
    sensor, context = hydroelastic.sensor(TactileSensorParams(saturation=saturation))
    _step(sensor, context)
    out = _read(sensor, context)
    flags = sensor.get_saturated_output_port().Eval(context)
    truth = out["true_finger_forces"][INDEX]
    reading = out["finger_forces"][INDEX]
    assert truth > 3.5
    taxels = out["taxel_forces"].reshape(K, N)[INDEX]
    np.testing.assert_array_equal(out["in_contact"], [0, 1, 0, 0])  # 0.02 N is a load here
    if saturated:
        np.testing.assert_array_equal(flags, [0, 1, 0, 0])
        np.testing.assert_array_equal(taxels[taxels > 0], 0.02)
        assert reading < 0.05 * truth
    else:
        np.testing.assert_array_equal(flags, 0.0)
        assert reading == pytest.approx(truth, rel=0.25)
    # A pinch of a sphere across y (thumb at -y, index at +y), the index reading this one.
    estimator = ForceEstimator(params=ForceEstimatorParams(prior="none"),
                               fingers=["thumb", "index"],
                               object_params=ObjectParams(mass=0.082, finger_friction=0.8))
    estimator_context = estimator.CreateDefaultContext()
    points = np.zeros((K, 3))
    points[:2] = [[0, -0.03, 0], [0, 0.03, 0]]
    normals = np.tile([1.0, 0, 0], (K, 1))
    normals[:2] = [[0, 1, 0], [0, -1, 0]]
    estimator.get_finger_forces_input_port().FixValue(estimator_context, [truth, reading, 0, 0])
    estimator.get_contact_points_input_port().FixValue(estimator_context, points.ravel())
    estimator.get_contact_normals_input_port().FixValue(estimator_context, normals.ravel())
    estimator.get_in_contact_input_port().FixValue(estimator_context, [1.0, 1.0, 0, 0])
    estimator.get_X_WO_input_port().FixValue(estimator_context, RigidTransform())
    estimator.get_saturated_input_port().FixValue(estimator_context, flags)
    estimator_context.SetDiscreteState(
        estimator.EvalUniquePeriodicDiscreteUpdate(estimator_context))
    status = estimator.get_status_output_port().Eval(estimator_context)[0]
    assert status == (Status.SATURATED if saturated else Status.OK)
    np.testing.assert_array_equal(
        estimator.get_saturated_fingers_output_port().Eval(estimator_context),
        [0, 1, 0, 0] if saturated else 0.0)
    forces = estimator.get_estimated_forces_output_port().Eval(estimator_context)
    assert np.all(np.isfinite(forces)) and np.linalg.norm(forces) > 0  # still estimated


def test_default_error_model_stays_near_the_truth(hydroelastic):
    sensor, context = hydroelastic.sensor(TactileSensorParams())
    draws = np.random.default_rng(5).uniform(size=NUM_DRAWS_PER_TAXEL * K * N)
    sensor.get_taxel_parameter_draws_input_port().FixValue(context, draws)
    sensor.get_noise_draws_input_port().FixValue(context, np.random.default_rng(6).normal(
        size=K * N))
    _step(sensor, context)
    out = _read(sensor, context)
    y = out["taxel_forces"].reshape(K, N)[INDEX]
    truth = out["true_finger_forces"][INDEX]
    loaded = np.count_nonzero(y)
    assert 0 < loaded <= N
    assert abs(y.sum() - truth) < 0.5 * loaded  # each taxel off by at most ~0.5 N
    assert y.sum() != truth
    p = sensor.taxel_parameters(context)
    for values, (low, high) in ((p.threshold, (0.1, 0.5)), (p.hysteresis, (0.0, 0.2)),
                                (np.abs(p.force_error), (0.1, 0.5)), (p.noise_std, (0.01, 0.03))):
        assert values.shape == (K, N)
        assert values.min() >= low and values.max() <= high
    assert (p.force_error > 0).any() and (p.force_error < 0).any()


def test_missing_random_inputs_are_named(hydroelastic):
    sensor = TactileSensorModel(hydroelastic.plant, params=TactileSensorParams())
    context = sensor.CreateDefaultContext()
    hydroelastic.fix(sensor, context, hydroelastic.results)
    with pytest.raises(RuntimeError, match="taxel_parameter_draws"):
        sensor.EvalUniquePeriodicDiscreteUpdate(context)
    ideal = TactileSensorModel(hydroelastic.plant, params=TactileSensorParams.ideal())
    ideal_context = ideal.CreateDefaultContext()
    hydroelastic.fix(ideal, ideal_context, hydroelastic.results)
    _step(ideal, ideal_context)  # ideal: no random inputs needed


# ---- faulty fingertips: a saturated total, a lower taxel level, dead taxels -----------------

def test_a_fingertip_total_saturates_at_its_level_and_is_flagged(hydroelastic):
    """The press (about 4 N on the index): finger_saturation 2 N on the index clips its total
    reading at 2 N, its taxels in proportion (centre of pressure and normal kept), and
    flags it; it still touches. With the default error model too. Negative controls: a 10 N
    level (above the load), a level on the unloaded thumb."""
    ideal, ideal_context = hydroelastic.sensor(TactileSensorParams.ideal())
    _step(ideal, ideal_context)
    truth = _read(ideal, ideal_context)
    assert truth["finger_forces"][INDEX] > 3.5
    sensor, context = hydroelastic.sensor(TactileSensorParams.ideal(
        finger_saturation={"index": 2.0, "thumb": 2.0}))
    _step(sensor, context)
    read = _read(sensor, context)
    assert read["finger_forces"][INDEX] == pytest.approx(2.0, rel=1e-12)
    np.testing.assert_allclose(read["taxel_forces"], truth["taxel_forces"] * (
        2.0 / truth["finger_forces"][INDEX]), rtol=1e-12, atol=0)
    for port in ("contact_points_W", "contact_normals_W", "in_contact", "true_finger_forces"):
        np.testing.assert_allclose(read[port], truth[port], atol=1e-12)
    np.testing.assert_array_equal(sensor.get_saturated_output_port().Eval(context), [0, 1, 0, 0])
    # The default error model: the same clip of what it reads.
    noisy, noisy_context = hydroelastic.sensor(TactileSensorParams(
        finger_saturation={"index": 2.0}))
    _step(noisy, noisy_context)
    assert noisy.get_finger_forces_output_port().Eval(noisy_context)[INDEX] == pytest.approx(
        2.0, rel=1e-12)
    np.testing.assert_array_equal(noisy.get_saturated_output_port().Eval(noisy_context),
                                  [0, 1, 0, 0])
    np.testing.assert_array_equal(noisy.get_in_contact_output_port().Eval(noisy_context),
                                  [0, 1, 0, 0])
    # Above the load: the reading is the load's, no flag.
    high, high_context = hydroelastic.sensor(TactileSensorParams.ideal(
        finger_saturation={"index": 10.0}))
    _step(high, high_context)
    np.testing.assert_array_equal(high.get_taxel_forces_output_port().Eval(high_context),
                                  truth["taxel_forces"])
    assert not high.get_saturated_output_port().Eval(high_context).any()


def test_a_released_fingertip_is_not_saturated_by_its_phantom(hydroelastic):
    """Hysteresis on (0.1 N a taxel at draws 0.5), a 0.2 N total level on the index: pressed,
    it reads 0.2 N, flagged; released, its phantom (more than 0.2 N summed over its taxels) is
    clipped too but is no contact, so it is not flagged."""
    params = TactileSensorParams.ideal(enable_threshold=True, enable_hysteresis=True,
                                       finger_saturation={"index": 0.2})
    sensor, context = hydroelastic.sensor(params)
    _step(sensor, context)
    assert sensor.get_finger_forces_output_port().Eval(context)[INDEX] == pytest.approx(0.2)
    assert sensor.get_saturated_output_port().Eval(context)[INDEX] == 1.0
    hydroelastic.fix(sensor, context, ContactResults())
    _step(sensor, context)
    assert sensor.get_finger_forces_output_port().Eval(context)[INDEX] == pytest.approx(0.2)
    assert sensor.get_in_contact_output_port().Eval(context)[INDEX] == 0.0
    assert sensor.get_saturated_output_port().Eval(context)[INDEX] == 0.0


@pytest.mark.parametrize("enable_saturation", [True, False])
def test_a_fingertip_taxel_level_clips_and_flags_that_fingertip_only(hydroelastic,
                                                                     enable_saturation):
    """finger_taxel_saturation 0.5 N on the index: each of its taxels reads at most 0.5 N and
    the index is flagged, with the calibrated 20 N level on or off; on the thumb alone it
    changes nothing of the index (the negative control)."""
    ideal, ideal_context = hydroelastic.sensor(TactileSensorParams.ideal())
    _step(ideal, ideal_context)
    f = ideal.get_taxel_forces_output_port().Eval(ideal_context)
    assert (f > 0.5).any()
    sensor, context = hydroelastic.sensor(TactileSensorParams.ideal(
        enable_saturation=enable_saturation, finger_taxel_saturation={"index": 0.5}))
    _step(sensor, context)
    np.testing.assert_array_equal(sensor.get_taxel_forces_output_port().Eval(context),
                                  np.minimum(f, 0.5))
    np.testing.assert_array_equal(sensor.get_saturated_output_port().Eval(context), [0, 1, 0, 0])
    thumb, thumb_context = hydroelastic.sensor(TactileSensorParams.ideal(
        enable_saturation=enable_saturation, finger_taxel_saturation={"thumb": 0.5}))
    _step(thumb, thumb_context)
    np.testing.assert_array_equal(thumb.get_taxel_forces_output_port().Eval(thumb_context), f)
    assert not thumb.get_saturated_output_port().Eval(thumb_context).any()


def test_unresponsive_taxels_read_zero_under_load(hydroelastic):
    """unresponsive_taxel_fraction 0.1 on the index: round(4.2) = 4 dead taxels, those of the
    lowest draws, here drawn to be the 4 most loaded ones of the press. They read 0, the
    others their load; the dead set is latched at the first update."""
    ideal, ideal_context = hydroelastic.sensor(TactileSensorParams.ideal())
    _step(ideal, ideal_context)
    f = ideal.get_taxel_forces_output_port().Eval(ideal_context).reshape(K, N)
    most = np.argsort(-f[INDEX], kind="stable")[:4]
    assert np.all(f[INDEX, most] > 0) and np.count_nonzero(f[INDEX]) > 4
    sensor, context = hydroelastic.sensor(TactileSensorParams.ideal(
        unresponsive_taxel_fraction={"index": 0.1}))
    draws = np.ones((K, N))
    draws[INDEX, most] = 0.0
    sensor.get_unresponsive_taxel_draws_input_port().FixValue(context, draws.ravel())
    assert not sensor.unresponsive_taxels(context).any()  # before the first update: none
    _step(sensor, context)
    dead = np.zeros((K, N), dtype=bool)
    dead[INDEX, most] = True
    np.testing.assert_array_equal(sensor.unresponsive_taxels(context), dead)
    y = sensor.get_taxel_forces_output_port().Eval(context).reshape(K, N)
    np.testing.assert_array_equal(y[dead], 0.0)
    np.testing.assert_array_equal(y[~dead], f[~dead])
    assert sensor.get_finger_forces_output_port().Eval(context)[INDEX] == pytest.approx(
        f[INDEX].sum() - f[INDEX, most].sum(), rel=1e-12)
    assert sensor.get_true_finger_forces_output_port().Eval(context)[INDEX] == pytest.approx(
        f[INDEX].sum(), rel=1e-12)  # the truth is the load
    sensor.get_unresponsive_taxel_draws_input_port().FixValue(context, np.zeros(K * N))
    _step(sensor, context)  # a later draw is not used
    np.testing.assert_array_equal(sensor.unresponsive_taxels(context), dead)
    unconnected = TactileSensorModel(hydroelastic.plant, params=TactileSensorParams.ideal(
        unresponsive_taxel_fraction={"index": 0.1}))
    unconnected_context = unconnected.CreateDefaultContext()
    hydroelastic.fix(unconnected, unconnected_context, hydroelastic.results)
    with pytest.raises(RuntimeError, match="unresponsive_taxel_draws"):
        unconnected.EvalUniquePeriodicDiscreteUpdate(unconnected_context)


@pytest.mark.parametrize("preset", ["hardware", "paper"])
def test_dead_taxels_leave_a_seeds_other_draws_as_they_were(preset):
    """Seeded simulations of the press: dead taxels on the unloaded thumb (a new random
    source, added last) leave every reading and parameter of the preset as it was; on the
    pressed index, its live taxels read as without them (the hardware preset: no
    per-fingertip bias rescales them), its dead ones 0."""
    base = dc.replace(TactileSensorParams(), **SENSOR_PRESETS[preset])
    times = (0.01, 0.02, 0.03)
    before = _simulate(1, params=base, times=times)
    thumb = _simulate(1, params=dc.replace(base, unresponsive_taxel_fraction={"thumb": 0.5}),
                      times=times)
    for a, b in zip(before[4], thumb[4]):
        np.testing.assert_array_equal(a, b)
    assert before[4][-1].any()
    np.testing.assert_array_equal(before[0].taxel_parameters(before[1]).threshold,
                                  thumb[0].taxel_parameters(thumb[1]).threshold)
    assert thumb[0].unresponsive_taxels(thumb[1]).sum(axis=1).tolist() == [21, 0, 0, 0]
    if preset != "hardware":
        return
    index = _simulate(1, params=dc.replace(base, unresponsive_taxel_fraction={"index": 0.5}),
                      times=times)
    dead = index[0].unresponsive_taxels(index[1]).reshape(-1)
    assert dead.sum() == 21
    for a, b in zip(before[4], index[4]):
        np.testing.assert_array_equal(b[dead], 0.0)
        np.testing.assert_array_equal(b[~dead], a[~dead])
    assert (before[4][-1][dead] > 0).any()  # a dead taxel that the press loads


@pytest.mark.parametrize("field, value, message", [
    ("finger_saturation", {"thumb": 0.0}, r"finger_saturation\.thumb .* got 0\.0"),
    ("finger_saturation", {"thumb": float("inf")}, r"finger_saturation\.thumb .* got inf"),
    ("finger_saturation", {"pinky": 2.0}, r"finger_saturation names 'pinky'"),
    ("finger_saturation", [2.0], r"finger_saturation must be a mapping .* got \[2\.0\]"),
    ("finger_taxel_saturation", {"index": -1.0},
     r"finger_taxel_saturation\.index .* got -1\.0"),
    ("finger_taxel_saturation", {"index": True}, r"finger_taxel_saturation\.index .* got True"),
    ("unresponsive_taxel_fraction", {"index": 1.5},
     r"unresponsive_taxel_fraction\.index must be in \[0, 1\], got 1\.5"),
    ("unresponsive_taxel_fraction", {"index": -0.1}, r"unresponsive_taxel_fraction\.index"),
    ("unresponsive_taxel_fraction", {"index": "a few"},
     r"unresponsive_taxel_fraction\.index .* got 'a few'")])
def test_bad_faulty_fingertip_params_raise_naming_the_field(hydroelastic, field, value,
                                                            message):
    params = dc.replace(TactileSensorParams(), **{field: value})
    with pytest.raises(ValueError, match=rf"TactileSensorParams\.{message}"):
        TactileSensorModel(hydroelastic.plant, params=params)


def test_the_params_take_any_hand_s_finger_names_and_the_sensor_checks_them(hydroelastic):
    """check() takes a finger name of any hand (a five-fingered hand's "pinky"); the sensor,
    which knows its hand_fingers, refuses it when its hand has no such finger."""
    params = TactileSensorParams(unresponsive_taxel_fraction={"pinky": 0.5},
                                 finger_saturation={"pinky": 2.0})
    params.check()
    assert params.unresponsive_count("pinky", 42) == 21
    assert params.unresponsive_count("pinky", 10) == 5
    with pytest.raises(ValueError, match=r"num_taxels must be an integer in \[1, "):
        params.unresponsive_count("pinky", 0)
    with pytest.raises(ValueError, match=r"finger_saturation names 'pinky', not a finger of "
                                         r"this sensor"):
        TactileSensorModel(hydroelastic.plant, params=params)


def test_a_faulty_fingertip_must_be_one_of_the_sensors(hydroelastic):
    with pytest.raises(ValueError, match=r"finger_saturation names 'thumb', not a finger of "
                                         r"this sensor \('index',\)"):
        TactileSensorModel(hydroelastic.plant, params=TactileSensorParams(
            finger_saturation={"thumb": 2.0}), hand_fingers=("index",))


def test_the_saturating_preset_saturates_the_thumb_below_its_wrench_plan():
    """The preset: "paper", and the thumb's total at most 2 N with 4 dead taxels."""
    params = dc.replace(TactileSensorParams(), **SENSOR_PRESETS["saturating"])
    params.check()
    assert params.finger_bias_range == SENSOR_PRESETS["paper"]["finger_bias_range"]
    assert params.finger_saturation == {"thumb": 2.0}
    assert params.unresponsive_count("thumb", N) == 4
    assert params.unresponsive_count("index", N) == 0
    assert params.finger_saturation["thumb"] > 1.5  # above the wrench plan's minimum force


# ---- ports, parameters, construction errors -------------------------------------------------

def test_ports_by_name_sizes_and_no_feedthrough(hydroelastic):
    sensor, context = hydroelastic.sensor(TactileSensorParams())
    inputs = {"contact_results": sensor.get_contact_results_input_port(),
              "body_poses": sensor.get_body_poses_input_port(),
              "taxel_parameter_draws": sensor.get_taxel_parameter_draws_input_port(),
              "noise_draws": sensor.get_noise_draws_input_port(),
              "finger_bias_draws": sensor.get_finger_bias_draws_input_port(),
              "finger_noise_draws": sensor.get_finger_noise_draws_input_port(),
              "unresponsive_taxel_draws": sensor.get_unresponsive_taxel_draws_input_port(),
              "geometry_query": sensor.get_geometry_query_input_port()}
    outputs = {"taxel_forces": (sensor.get_taxel_forces_output_port(), K * N),
               "finger_forces": (sensor.get_finger_forces_output_port(), K),
               "contact_points_W": (sensor.get_contact_points_output_port(), 3 * K),
               "contact_normals_W": (sensor.get_contact_normals_output_port(), 3 * K),
               "in_contact": (sensor.get_in_contact_output_port(), K),
               "saturated": (sensor.get_saturated_output_port(), K),
               "true_contact_forces_W": (sensor.get_true_contact_forces_output_port(), 3 * K),
               "true_finger_forces": (sensor.get_true_finger_forces_output_port(), K)}
    assert sensor.num_input_ports() == len(inputs)
    assert sensor.num_output_ports() == len(outputs)
    for name, port in inputs.items():
        assert sensor.GetInputPort(name).get_index() == port.get_index()
    assert inputs["taxel_parameter_draws"].size() == NUM_DRAWS_PER_TAXEL * K * N
    assert inputs["noise_draws"].size() == K * N
    assert (inputs["finger_bias_draws"].size(), inputs["finger_noise_draws"].size()) == (2 * K, K)
    assert inputs["unresponsive_taxel_draws"].size() == K * N
    for name, (port, size) in outputs.items():
        assert sensor.GetOutputPort(name).get_index() == port.get_index()
        assert port.size() == size
    # Before the first update the outputs give what it would (UpdatedOutputs): they depend
    # on the inputs.
    assert sensor.HasAnyDirectFeedthrough()
    event = sensor.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (event.period_sec(), event.offset_sec()) == (0.01, 0.0)
    assert geodex_drake.TactileSensorModel is TactileSensorModel
    assert geodex_drake.TactileSensorParams is TactileSensorParams


def test_the_first_eval_answers_as_after_one_update(hydroelastic):
    """A fresh context, the inputs fixed: every output's first Eval is what one update
    gives (the pressed index reads its load), not the state's placeholder (zero forces);
    after the update the outputs read the state."""
    sensor, context = hydroelastic.sensor(TactileSensorParams())
    first = {name: np.array(sensor.GetOutputPort(name).Eval(context)) for name in (
        "taxel_forces", "finger_forces", "contact_points_W", "contact_normals_W",
        "in_contact", "saturated", "true_contact_forces_W", "true_finger_forces")}
    assert first["finger_forces"][INDEX] > 1.0 and first["in_contact"][INDEX] == 1.0
    forced = context.Clone()
    sensor.ExecuteForcedEvents(forced)  # one update, as the periodic one
    context.SetDiscreteState(sensor.EvalUniquePeriodicDiscreteUpdate(context))
    assert sensor.updated(forced) and sensor.updated(context)
    for name, value in first.items():
        np.testing.assert_array_equal(value, sensor.GetOutputPort(name).Eval(forced))
        np.testing.assert_array_equal(value, sensor.GetOutputPort(name).Eval(context))


def test_a_subset_of_fingers(hydroelastic):
    sensor, context = hydroelastic.sensor(TactileSensorParams.ideal(), hand_fingers=("index",))
    assert sensor.get_taxel_forces_output_port().size() == N
    _step(sensor, context)
    assert sensor.get_finger_forces_output_port().Eval(context)[0] > 1.0


def test_params_fill_from_yaml_and_ideal_switches_everything_off():
    params = yaml_load_typed(schema=TactileSensorParams, data="""
        period: 0.002
        activation_threshold_range: [0.2, 0.3]
        noise_std_range: [0.5, 0.5]
        enable_hysteresis: false
        """, defaults=TactileSensorParams())
    assert params.period == 0.002
    assert params.activation_threshold_range == [0.2, 0.3]
    assert params.noise_std_range == [0.5, 0.5]
    assert params.enable_hysteresis is False and params.enable_noise is True
    assert params.saturation == 20.0 and params.hysteresis_range == [0.0, 0.2]
    params.check()
    ideal = TactileSensorParams.ideal()
    assert not any((ideal.enable_threshold, ideal.enable_hysteresis, ideal.enable_force_error,
                    ideal.enable_noise, ideal.enable_saturation))


@pytest.mark.parametrize("field, value", [
    ("period", -0.01), ("period", 0.0), ("saturation", float("nan")),
    ("hysteresis_decay_time", 0.0), ("point_contact_radius", -1.0),
    ("activation_threshold_range", [0.5, 0.1]), ("noise_std_range", [-0.01, 0.03]),
    ("force_error_range", [0.1]), ("hysteresis_range", "0.1"), ("enable_noise", 1),
    ("finger_bias_range", [0.5, 0.0]), ("finger_noise_std", -0.1)])
def test_bad_params_raise_naming_the_field(hydroelastic, field, value):
    params = dc.replace(TactileSensorParams(), **{field: value})
    with pytest.raises(ValueError, match=field) as error:
        TactileSensorModel(hydroelastic.plant, params=params)
    assert repr(value) in str(error.value)


@pytest.mark.parametrize("field, value, message", [
    ("skin_sample_spacing", 0, r"skin_sample_spacing \[m\] must be finite and > 0, got 0$"),
    ("period", "fast", r"period \[s\] must be a number, got 'fast'$"),
    ("noise_std_range", [0.03, 0.01],
     r"noise_std_range must be \[low, high\] with 0 <= low <= high \[N\], got \[0\.03, 0\.01\]$"),
    ("finger_noise_std", float("nan"), r"finger_noise_std \[N\] must be finite and >= 0, got nan$"),
    ("project_onto_taxel_normals", "yes",
     r"project_onto_taxel_normals must be true or false, got 'yes'$"),
    ("scale_to_solver_force", 0, r"scale_to_solver_force must be true or false, got 0$"),
    ("finger_taxel_saturation", {"ring": 0.0},
     r"finger_taxel_saturation\.ring \[N\] must be finite and > 0, got 0\.0$"),
    ("unresponsive_taxel_fraction", {"": 0.1},
     r"unresponsive_taxel_fraction names '', not a finger name \(a non-empty string\)$")])
def test_params_check_says_the_field_its_unit_and_what_is_supported(field, value, message):
    """check() alone, no plant: each helper of geodex_drake.geometry.checks it uses, on
    fields the model's tests above leave out, the message with the field's unit."""
    params = dc.replace(TactileSensorParams(), **{field: value})
    with pytest.raises(ValueError, match=rf"^TactileSensorParams\.{message}"):
        params.check()


def test_the_params_module_imports_no_pydrake():
    """A scenario file or the command line reads the params and presets without Drake."""
    code = ("import sys; import geodex_drake.systems.tactile_params; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'pydrake'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]", out


def test_bad_layout_fingers_or_plant_raise(hydroelastic):
    layout = TaxelLayout.load()
    short = dc.replace(layout, positions=layout.positions[:41], normals=layout.normals[:41],
                       patch_areas=layout.patch_areas[:41], regions=layout.regions[:41])
    with pytest.raises(ValueError, match=r"normals must be \(41, 3\)"):
        TactileSensorModel(hydroelastic.plant, params=TactileSensorParams(),
                           layout=dc.replace(short, normals=layout.normals))
    with pytest.raises(ValueError, match="pinky"):
        TactileSensorModel(hydroelastic.plant, params=TactileSensorParams(),
                           hand_fingers=("index", "pinky"))
    with pytest.raises(ValueError, match="finalized"):
        TactileSensorModel(MultibodyPlant(0.001), params=TactileSensorParams())
    empty = MultibodyPlant(0.001)
    empty.Finalize()
    with pytest.raises(ValueError, match="thumb_tip"):
        TactileSensorModel(empty, params=TactileSensorParams())


# ---- simulations ----------------------------------------------------------------------------

def _simulate(seed, *, depth=0.0005, duration=0.05, params=None, times=()):
    builder, plant, slide, hand, depth = _hand_on_a_slide(depth=depth)
    sensor = builder.AddSystem(TactileSensorModel(
        plant, params=params if params is not None else TactileSensorParams()))
    builder.Connect(plant.get_contact_results_output_port(),
                    sensor.get_contact_results_input_port())
    builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
    AddTactileRandomSources(builder, sensor)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    if seed is not None:
        diagram.SetRandomContext(context, RandomGenerator(seed))
    _set_pose(plant, plant.GetMyContextFromRoot(context), slide, hand, depth)
    sensor_context = sensor.GetMyContextFromRoot(context)
    readings = []
    for t in (*times, duration):
        simulator.AdvanceTo(t)
        readings.append(sensor.get_taxel_forces_output_port().Eval(sensor_context).copy())
    return sensor, sensor_context, plant, plant.GetMyContextFromRoot(context), readings


def test_same_seed_same_readings_different_seed_different_readings():
    times = (0.01, 0.02, 0.03, 0.04)
    a = _simulate(1, times=times)
    b = _simulate(1, times=times)
    c = _simulate(2, times=times)
    for ra, rb in zip(a[4], b[4]):
        np.testing.assert_array_equal(ra, rb)
    assert a[4][-1].any()
    assert any(not np.array_equal(ra, rc) for ra, rc in zip(a[4], c[4]))
    pa, pc = a[0].taxel_parameters(a[1]), c[0].taxel_parameters(c[1])
    np.testing.assert_array_equal(pa.threshold, b[0].taxel_parameters(b[1]).threshold)
    assert not np.array_equal(pa.threshold, pc.threshold)


def test_one_sensor_maps_each_contexts_own_draws():
    """The parameters are a memo of the last draws mapped: two contexts of one sensor, with
    other seeds, read alternately, each get the mapping of their own latched draws."""
    builder, plant, slide, hand, depth = _hand_on_a_slide(depth=0.0005)
    sensor = builder.AddSystem(TactileSensorModel(plant, params=TactileSensorParams()))
    builder.Connect(plant.get_contact_results_output_port(),
                    sensor.get_contact_results_input_port())
    builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
    AddTactileRandomSources(builder, sensor)
    diagram = builder.Build()
    contexts = []
    for seed in (1, 2):
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        diagram.SetRandomContext(context, RandomGenerator(seed))
        _set_pose(plant, plant.GetMyContextFromRoot(context), slide, hand, depth)
        simulator.AdvanceTo(0.02)
        contexts.append((simulator, sensor.GetMyContextFromRoot(context)))
    thresholds = [sensor.taxel_parameters(c).threshold.copy() for _, c in contexts]
    assert not np.array_equal(thresholds[0], thresholds[1])
    for _ in range(2):
        for (simulator, context), threshold in zip(contexts, thresholds):
            simulator.AdvanceTo(simulator.get_context().get_time() + 0.01)
            np.testing.assert_array_equal(sensor.taxel_parameters(context).threshold, threshold)


def test_readings_update_at_the_sensor_period_only():
    sensor, _, _, _, readings = _simulate(3, times=(0.031, 0.039), duration=0.041)
    np.testing.assert_array_equal(readings[0], readings[1])  # held between samples (30 ms)
    assert not np.array_equal(readings[1], readings[2])  # a new sample (noise) at 40 ms
    fast = TactileSensorParams(period=0.001)
    _, _, _, _, fast_readings = _simulate(3, times=(0.031,), duration=0.032, params=fast)
    assert not np.array_equal(fast_readings[0], fast_readings[1])  # every plant step


def test_settled_press_reads_the_hand_weight():
    """Simulated: the hand rests on its index fingertip; the ideal reading carries its weight."""
    sensor, sensor_context, plant, plant_context, _ = _simulate(
        None, depth=-0.001, duration=0.4, params=TactileSensorParams.ideal())
    weight = plant.CalcTotalMass(plant_context,
                                 [plant.GetModelInstanceByName("allegro_hand")]) * GRAVITY
    forces = sensor.get_finger_forces_output_port().Eval(sensor_context)
    assert forces[INDEX] == pytest.approx(weight, rel=0.01)
    true_W = sensor.get_true_contact_forces_output_port().Eval(sensor_context).reshape(K, 3)
    np.testing.assert_allclose(true_W[INDEX], [0, 0, -weight], rtol=0, atol=0.01 * weight)
    n_W = sensor.get_contact_normals_output_port().Eval(sensor_context).reshape(K, 3)[INDEX]
    assert n_W @ [0, 0, -1] > 0.98


@pytest.mark.parametrize("contact_model", ["hydroelastic_with_fallback", "point"])
def test_sphere_on_the_pad_reads_on_the_pad_with_the_normal_into_the_sphere(contact_model):
    """allegro_fixed_table with the sphere lifted and pushed 1 mm into the index pad (+x of F,
    mid body): the reading lands on pad taxels, sums to the net normal force, and the normal
    points from the skin into the sphere."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        **dict(PLANT_CONFIG, contact_model=contact_model, use_sampled_output_ports=False)),
        builder)
    parser = Parser(plant)
    ConfigurePackageMap(parser.package_map())
    ProcessModelDirectives(LoadDirectives("allegro_fixed_table", "sphere"), plant, parser)
    plant.Finalize()
    diagram = builder.Build()
    plant_context = plant.GetMyContextFromRoot(diagram.CreateDefaultContext())
    X_WF = plant.GetBodyByName("index_tip").EvalPoseInWorld(plant_context)
    layout = TaxelLayout.load()
    radius = 0.03
    p_FS = np.array([layout.radius + radius - 0.001, 0.0, -0.008])  # 1 mm into the pad
    p_WS = X_WF @ p_FS
    plant.SetFreeBodyPose(plant_context, plant.GetBodyByName("sphere"), RigidTransform(p_WS))
    sensor = TactileSensorModel(plant, params=TactileSensorParams.ideal())
    context = sensor.CreateDefaultContext()
    results = plant.get_contact_results_output_port().Eval(plant_context)
    sensor.get_contact_results_input_port().FixValue(context, AbstractValue.Make(results))
    sensor.get_body_poses_input_port().FixValue(context, AbstractValue.Make(
        plant.get_body_poses_output_port().Eval(plant_context)))
    _step(sensor, context)
    out = _read(sensor, context)
    taxels = out["taxel_forces"].reshape(K, N)[INDEX]
    assert taxels.argmax() == 21 + 7 + 3  # the pad centre (middle body ring, azimuth 0)
    assert set(np.asarray(layout.regions)[taxels > 0]) <= {"body", "tip"}
    n_W = out["contact_normals_W"].reshape(K, 3)[INDEX]
    p_WC = out["contact_points_W"].reshape(K, 3)[INDEX]
    towards_centre = (p_WS - p_WC) / np.linalg.norm(p_WS - p_WC)
    assert n_W @ towards_centre > 0.99  # into the sphere
    true_W = out["true_contact_forces_W"].reshape(K, 3)[INDEX]
    # the fingertip pushes the sphere away (a light free body, in one step from rest: a small
    # force), and the taxels sum to that force's normal component
    assert true_W @ towards_centre > 0.05
    assert taxels.sum() == pytest.approx(true_W @ n_W, rel=0.02)


def test_another_system_s_initialization_reads_the_sensor_as_after_its_first_update():
    """Inside a Diagram: a system whose initialization event reads the sensor's
    finger_forces (before any periodic update, which comes at t = 0 after
    Simulator.Initialize) sees the pressed index's reading, the one the sensor's first
    update then holds, not the state's placeholder zeros."""
    from pydrake.systems.framework import LeafSystem

    class InitializationProbe(LeafSystem):
        def __init__(self, size):
            super().__init__()
            self.input = self.DeclareVectorInputPort("u", size)
            self.seen = []
            self.DeclareInitializationPublishEvent(
                lambda context: self.seen.append(np.array(self.input.Eval(context))))

    # Unsampled contact results: the plant's sampled ones hold no contact before its
    # first step.
    builder, plant, slide, hand, depth = _hand_on_a_slide(depth=0.001, sampled=False)
    sensor = builder.AddSystem(TactileSensorModel(plant, params=TactileSensorParams.ideal()))
    builder.Connect(plant.get_contact_results_output_port(),
                    sensor.get_contact_results_input_port())
    builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
    probe = builder.AddSystem(InitializationProbe(K))
    builder.Connect(sensor.get_finger_forces_output_port(), probe.input)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    _set_pose(plant, plant.GetMyMutableContextFromRoot(context), slide, hand, depth)
    simulator.Initialize()
    (seen,) = probe.seen
    assert seen[INDEX] > 1.0
    sensor_context = sensor.GetMyContextFromRoot(context)
    assert not sensor.updated(sensor_context)
    simulator.AdvanceTo(0.5 * sensor.params().period)  # the update at t = 0
    assert sensor.updated(sensor_context)
    np.testing.assert_array_equal(seen, sensor.get_finger_forces_output_port().Eval(
        sensor_context))


BLOCK_SIZE = np.array([0.04, 0.03, 0.03])  # [m]


def _block_obj(path):
    """An OBJ file of the block (BLOCK_SIZE, centred at its origin): 8 vertices, 6 quads."""
    h = BLOCK_SIZE / 2
    vertices = [(sx * h[0], sy * h[1], sz * h[2]) for sz in (-1, 1) for sy in (-1, 1)
                for sx in (-1, 1)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in vertices)
                    + "".join("f " + " ".join(map(str, f)) + "\n" for f in faces))
    return path


def _pressed_block(geometry, *, query=True):
    """The fixed hand's index pad pressed 1 mm into a free block whose collision geometry
    is `geometry` (SDF), point contact: the index's ideal taxel readings [N] after two
    updates of the sensor, and the warnings they raised."""
    import warnings
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(**dict(
        PLANT_CONFIG, contact_model="point", use_sampled_output_ports=False)), builder)
    parser = Parser(plant)
    ConfigurePackageMap(parser.package_map())
    ProcessModelDirectives(LoadDirectives("allegro_fixed_table"), plant, parser)
    parser.AddModelsFromString(f"""<?xml version="1.0"?>
<sdf version="1.9" xmlns:drake="http://drake.mit.edu"><model name="block"><link name="block">
<inertial><mass>0.1</mass><inertia><ixx>1e-4</ixx><iyy>1e-4</iyy><izz>1e-4</izz>
<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
<collision name="skin_side"><geometry>{geometry}</geometry></collision>
</link></model></sdf>""", "sdf")
    plant.Finalize()
    diagram = builder.Build()
    diagram_context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(diagram_context)
    X_WF = plant.GetBodyByName("index_tip").EvalPoseInWorld(plant_context)
    p_FB = [TaxelLayout.load().radius - 0.001 + BLOCK_SIZE[0] / 2, 0.0, -0.008]
    plant.SetFreeBodyPose(plant_context, plant.GetBodyByName("block"),
                          X_WF @ RigidTransform(p_FB))
    sensor = TactileSensorModel(plant, params=TactileSensorParams.ideal())
    context = sensor.CreateDefaultContext()
    sensor.get_contact_results_input_port().FixValue(context, AbstractValue.Make(
        plant.get_contact_results_output_port().Eval(plant_context)))
    sensor.get_body_poses_input_port().FixValue(context, AbstractValue.Make(
        plant.get_body_poses_output_port().Eval(plant_context)))
    if query:
        sensor.get_geometry_query_input_port().FixValue(context, AbstractValue.Make(
            scene_graph.get_query_output_port().Eval(
                scene_graph.GetMyContextFromRoot(diagram_context))))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _step(sensor, context)
        _step(sensor, context)
        readings = sensor.get_taxel_forces_output_port().Eval(context).reshape(K, N)[INDEX]
    return readings.copy(), [str(w.message) for w in caught]


def test_a_mesh_or_convex_object_presses_the_skin_as_its_primitive_does(tmp_path):
    """The geometry query's skin pressure on a Mesh and on a Convex of a block (their
    convex hull) is the Box primitive's: the same share of the reading on each taxel
    (the plant's point contact force itself differs a little between a Box and a mesh),
    with no warning. The negative control: the spread model (no geometry query) puts the
    reading elsewhere by far more."""
    path = _block_obj(tmp_path / "block.obj")
    box, warned = _pressed_block(f"<box><size>{' '.join(map(str, BLOCK_SIZE))}</size></box>")
    assert box.sum() > 0.1 and (box > 0).sum() >= 2 and not warned
    share = box / box.sum()
    for geometry in (f"<mesh><uri>file://{path}</uri></mesh>",
                     f"<mesh><uri>file://{path}</uri><drake:declare_convex/></mesh>"):
        readings, warned = _pressed_block(geometry)
        assert not warned
        assert readings.sum() > 0.1
        np.testing.assert_allclose(readings / readings.sum(), share, atol=0.01)
    spread, _ = _pressed_block(f"<mesh><uri>file://{path}</uri></mesh>", query=False)
    assert np.abs(spread / spread.sum() - share).max() > 0.1


def test_a_shape_the_skin_model_does_not_know_is_warned_once():
    """An Ellipsoid: one warning naming the geometry, its shape and the model used (the
    spread readings), over two updates; its readings are the spread ones."""
    geometry = "<drake:ellipsoid><a>0.02</a><b>0.015</b><c>0.015</c></drake:ellipsoid>"
    readings, warned = _pressed_block(geometry)
    (message,) = warned
    assert "Ellipsoid" in message and "'block::skin_side'" in message
    assert "spread over the taxels within point_contact_radius" in message
    spread, warned = _pressed_block(geometry, query=False)
    assert not warned
    np.testing.assert_array_equal(readings, spread)
