"""The fast fingertip contact (point contact, the taxels reading the skin's pressure field
rebuilt from the geometry; at the fast scenarios' 2 ms step) against the fine one (the
compliant hydroelastic skin, 1 ms): the index fingertip pressed by a constant force on a flat and on curved objects, at several loads,
offsets and angles, each settled in simulation with each model and read by the ideal
tactile sensor.

Per press: the fast model's taxels sum to its plant's contact force (2%), its reading's
centroid is within 1 mm of the fine model's, and its pattern is the fine one's: the same
taxels carry at least 5% of the load, in the same order (no pair of them swapped whose fine
readings differ by more than 10% of the largest).

The multipoint skin (point contacts spread over the skin, 2 ms) on the same presses, by the
same checks; and pressed on a flat that a torque turns about the normal, it holds the flat
where point contact (no torsional friction) lets it spin."""

import dataclasses
import functools
import math

import numpy as np
import pytest
from pydrake.geometry import (AddRigidHydroelasticProperties, Box, CollisionFilterDeclaration,
                              Cylinder, GeometrySet, ProximityProperties, Sphere)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import (CoulombFriction, ExternallyAppliedSpatialForce,
                                     MultibodyPlantConfig)
from pydrake.multibody.tree import (FixedOffsetFrame, PrismaticJoint, RevoluteJoint,
                                    SpatialInertia, UnitInertia)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from geodex_drake.models import PLANT_CONFIG, AddGeodexPlant, TaxelLayout, model_url
from geodex_drake.models.fingertip_contact import (SKIN_HYDROELASTIC_MODULUS, FingertipContact,
                                                   SetFingertipContact)
from geodex_drake.station.scenario import LoadScenario
from geodex_drake.systems.tactile_sensor import TactileSensorModel, TactileSensorParams

FINE = FingertipContact()
FAST = FingertipContact(model="point")
MULTIPOINT = FingertipContact(model="multipoint")
# Each model at its plant step: the model files' for the fine skin, the fast scenarios' for
# point contact (diagrams/geodex.scenarios.yaml), and theirs for the multipoint skin.
FAST_STEP = LoadScenario(scenario_name="wrench_grasp").plant_config.time_step
TIME_STEP = {"hydroelastic": PLANT_CONFIG["time_step"], "point": FAST_STEP,
             "multipoint": FAST_STEP}
INDEX = 1  # the sensor's finger order: thumb, index, middle, ring
HAND_Q = np.zeros(16)
HAND_Q[[5, 6, 9, 10]] = 1.5  # middle and ring curled out of the way, index straight
HAND_Q[12] = 0.263
SETTLE_S = 0.4


def _skin_point(angle_deg):
    """The skin point (in F) pressed at `angle_deg` from the fingertip's axis (0: the apex,
    90: the middle of the pad), and its outward normal."""
    layout = TaxelLayout.load()
    angle = np.radians(angle_deg)
    normal = np.array([np.sin(angle), 0.0, np.cos(angle)])
    if angle_deg < 90:
        return layout.radius * normal, normal
    return np.array([layout.radius, 0.0, -0.5 * layout.body_length]), normal


def _object(kind):
    if kind == "flat":
        return Box(0.06, 0.06, 0.06), 0.03
    if kind == "sphere":
        return Sphere(0.03), 0.03
    return Cylinder(0.055, 0.12), 0.055  # its axis along the fingertip's y


def _press(contact, kind, load, angle_deg, offset, *, skin_pressure=True):
    """Settles the index fingertip pressed by `load` [N] on object `kind` (no gravity,
    frictionless slide along the skin normal at `angle_deg`; the object shifted by `offset`
    [m] along the fingertip's y; the hand's joints locked) and returns (taxel forces (42,),
    the plant's contact force on the fingertip along the slide and its magnitude [N]).
    skin_pressure False leaves the sensor's geometry_query unconnected: a point contact's
    force is then spread over the nearby taxels. Cached: the fine presses serve two tests."""
    return _cached_press(dataclasses.astuple(contact), kind, load, angle_deg, offset,
                         skin_pressure)


@functools.lru_cache(maxsize=None)
def _cached_press(contact_fields, kind, load, angle_deg, offset, skin_pressure):
    readings, along, force, _ = _settle(FingertipContact(*contact_fields), kind, load,
                                        angle_deg, offset, skin_pressure=skin_pressure)
    return readings, along, force


def _settle(contact, kind, load, angle_deg, offset, *, skin_pressure=True, twist=None):
    """_press's simulation. twist None: the object is welded to the world, frictionless;
    twist (torque [N m], friction): the object is a body on a revolute joint about the
    press direction through the pressed point, with that friction coefficient, and the
    torque turns it about the joint. Returns _press's figures and the object's angle on
    the joint at the end [rad] (0 when welded)."""
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(**dict(PLANT_CONFIG, time_step=TIME_STEP[contact.model]))
    plant, scene_graph, parser = AddGeodexPlant(builder, plant_config=config)
    (hand,) = parser.AddModels(url=model_url("allegro_hand"))
    SetFingertipContact(plant, scene_graph, contact)
    plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
    # Where the fingertip is in the hand with HAND_Q, from a scratch plant.
    p_F, n_F = _skin_point(angle_deg)
    X_HF = _fingertip_in_hand()
    n_H = X_HF.rotation() @ n_F
    plant.AddJoint(PrismaticJoint(
        "press", plant.AddFrame(FixedOffsetFrame("press_base", plant.world_frame(),
                                                 RigidTransform())),
        plant.GetFrameByName("hand_root", hand), n_H))
    shape, extent = _object(kind)
    gap = 5e-4
    p_WC = X_HF @ p_F + gap * n_H  # the hand starts at the world origin
    y_H = X_HF.rotation() @ np.array([0.0, 1.0, 0.0])
    x_G = n_H
    z_G = y_H if kind == "cylinder" else np.cross(x_G, y_H)
    R_WG = RotationMatrix(np.column_stack([x_G, np.cross(z_G, x_G), z_G]))
    properties = ProximityProperties()
    AddRigidHydroelasticProperties(0.004, properties)
    # Frictionless: the contact force is all normal, whatever the pose settles to.
    mu = 0.0 if twist is None else twist[1]
    properties.AddProperty("material", "coulomb_friction", CoulombFriction(mu, mu))
    X_WG = RigidTransform(R_WG, p_WC + extent * n_H + offset * y_H)
    if twist is None:
        target = plant.RegisterCollisionGeometry(plant.world_body(), X_WG, shape, "object",
                                                 properties)
    else:  # a 0.1 kg body, its origin on the joint's axis at the pressed point
        mass, side = 0.1, 2 * extent
        turned = plant.AddRigidBody("object", plant.AddModelInstance("object"), SpatialInertia(
            mass, np.zeros(3), UnitInertia.SolidBox(side, side, side)))
        joint = plant.AddJoint(RevoluteJoint(
            "twist", plant.AddFrame(FixedOffsetFrame("twist_axis", plant.world_frame(),
                                                     RigidTransform(p_WC))),
            turned.body_frame(), n_H))
        target = plant.RegisterCollisionGeometry(
            turned, RigidTransform(p_WC).inverse() @ X_WG, shape, "object", properties)
    plant.Finalize()
    # Only the index fingertip touches the object.
    others = [g for body in plant.GetBodyIndices(hand) if plant.get_body(body).name() != "index_tip"
              for g in plant.GetCollisionGeometriesForBody(plant.get_body(body))]
    scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeBetween(
        GeometrySet(target), GeometrySet(others)))
    sensor = builder.AddSystem(TactileSensorModel(plant, params=TactileSensorParams.ideal()))
    builder.Connect(plant.get_contact_results_output_port(),
                    sensor.get_contact_results_input_port())
    builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
    if skin_pressure:
        builder.Connect(scene_graph.get_query_output_port(),
                        sensor.get_geometry_query_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(context)
    _set_hand(plant, plant_context)
    for k in range(16):  # a rigid hand: the press is the contact's alone
        plant.GetJointByName(f"joint_{k}").Lock(plant_context)
    plant.get_desired_state_input_port(hand).FixValue(plant_context, np.r_[HAND_Q, np.zeros(16)])
    push = ExternallyAppliedSpatialForce()
    push.body_index = plant.GetBodyByName("palm_link", hand).index()
    push.F_Bq_W = SpatialForce(np.zeros(3), load * n_H)
    pushes = [push]
    if twist is not None:
        turn = ExternallyAppliedSpatialForce()
        turn.body_index = turned.index()
        turn.F_Bq_W = SpatialForce(twist[0] * n_H, np.zeros(3))
        pushes.append(turn)
    plant.get_applied_spatial_force_input_port().FixValue(plant_context, pushes)
    simulator.AdvanceTo(SETTLE_S)
    readings = sensor.get_taxel_forces_output_port().Eval(
        sensor.GetMyContextFromRoot(context)).reshape(4, -1)[INDEX]
    body = plant.GetBodyByName("index_tip")
    results = plant.get_contact_results_output_port().Eval(plant_context)
    force = _contact_force_on(plant, results, body)
    angle = 0.0 if twist is None else joint.get_angle(plant_context)
    return readings, -force @ n_H, np.linalg.norm(force), angle


_X_HF = None


def _set_hand(plant, context):
    for k, angle in enumerate(HAND_Q):
        plant.GetJointByName(f"joint_{k}").set_angle(context, angle)


def _fingertip_in_hand():
    global _X_HF
    if _X_HF is None:
        builder = DiagramBuilder()
        plant, _, parser = AddGeodexPlant(builder)
        (hand,) = parser.AddModels(url=model_url("allegro_hand"))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("hand_root", hand))
        plant.Finalize()
        context = plant.CreateDefaultContext()
        _set_hand(plant, context)
        _X_HF = plant.CalcRelativeTransform(context, plant.GetFrameByName("hand_root", hand),
                                            plant.GetFrameByName("index_tip", hand))
    return _X_HF


def _contact_force_on(plant, results, body):
    """The net contact force ON `body` in W [N]."""
    force = np.zeros(3)
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        if info.bodyB_index() == body.index():
            force += info.contact_force()  # on B
        elif info.bodyA_index() == body.index():
            force -= info.contact_force()
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        surface = info.contact_surface()
        skins = plant.GetCollisionGeometriesForBody(body)
        if surface.id_M() in skins:
            force += info.F_Ac_W().translational()  # on the body of M
        elif surface.id_N() in skins:
            force -= info.F_Ac_W().translational()
    return force


def _centroid(readings):
    return readings @ TaxelLayout.load().positions / readings.sum()


def _pattern(readings, share=0.05):
    return set(np.flatnonzero(readings >= share * readings.sum()).tolist())


def _inversions(fine, fast, taxels, tie=0.1):
    """Pairs of `taxels` whose fine readings differ by more than `tie` of the largest and
    whose fast readings are in the other order."""
    scale = tie * fine.max()
    return [(i, j) for i in taxels for j in taxels
            if fine[i] > fine[j] + scale and not fast[i] > fast[j]]


CASES = [  # object, load [N], skin angle [deg], offset [m]
    ("flat", 1.0, 0, 0.0), ("flat", 3.0, 0, 0.0), ("flat", 6.0, 0, 0.0),
    ("flat", 3.0, 45, 0.0), ("flat", 3.0, 90, 0.0), ("flat", 6.0, 90, 0.0),
    ("sphere", 1.0, 0, 0.0), ("sphere", 3.0, 30, 0.003), ("sphere", 6.0, 90, 0.002),
    ("cylinder", 1.0, 45, 0.0), ("cylinder", 3.0, 90, 0.0), ("cylinder", 6.0, 60, 0.003),
]


def _disagreements(fine, fast):
    """What of the pattern check fails: [] when the fast reading is the fine one's."""
    found = []
    gap = np.linalg.norm(_centroid(fast) - _centroid(fine))
    if gap > 1e-3:
        found.append(f"centroids {gap * 1e3:.2f} mm apart")
    if _pattern(fast) != _pattern(fine):
        found.append(f"fine reads {sorted(_pattern(fine))}, fast {sorted(_pattern(fast))}")
    inversions = _inversions(fine, fast, _pattern(fine))
    if inversions:
        found.append(f"taxel pairs in the other order: {inversions}")
    return found


@pytest.mark.parametrize("kind, load, angle, offset", CASES)
def test_fast_contact_reads_like_the_fine_one(kind, load, angle, offset):
    fine, fine_along, fine_force = _press(FINE, kind, load, angle, offset)
    fast, fast_along, fast_force = _press(FAST, kind, load, angle, offset)
    # both settled under the load
    np.testing.assert_allclose([fine_along, fast_along], load, rtol=0.02)
    # the taxels sum to the plant's contact force (frictionless: all of it normal)
    np.testing.assert_allclose(fast.sum(), fast_force, rtol=0.02)
    np.testing.assert_allclose(fine.sum(), fine_force, rtol=0.02)
    assert not _disagreements(fine, fast)


def test_negative_control_a_spread_point_force_does_not_read_like_the_fine_skin():
    """The same check on the point contact's force spread over the taxels near the point
    (TactileSensorModel without geometry_query) fails: a patch of fixed size is right at
    some loads only (it failed 6 of CASES when this was written; three of them here)."""
    failing = []
    for case in (("flat", 1.0, 0, 0.0), ("flat", 6.0, 90, 0.0), ("cylinder", 1.0, 45, 0.0)):
        fine = _press(FINE, *case)[0]
        spread = _press(FAST, *case, skin_pressure=False)[0]
        failing.append(bool(_disagreements(fine, spread)))
    assert all(failing), failing


@pytest.mark.parametrize("kind, load, angle, offset", CASES)
def test_multipoint_contact_reads_like_the_fine_one(kind, load, angle, offset):
    """The multipoint skin settles under the load, its taxels (the skin patch rebuilt from
    the geometry, for its points' summed normal force) sum to its plant's contact force,
    and its reading is the fine model's by the fast model's checks (centroid, pattern)."""
    fine, fine_along, _ = _press(FINE, kind, load, angle, offset)
    multi, multi_along, multi_force = _press(MULTIPOINT, kind, load, angle, offset)
    np.testing.assert_allclose([fine_along, multi_along], load, rtol=0.02)
    np.testing.assert_allclose(multi.sum(), multi_force, rtol=0.02)
    assert not _disagreements(fine, multi)


def _torsion_capacity(load, mu):
    """The largest torque [N m] that friction `mu` can carry about the normal of the fine
    skin's patch pressed on a flat with `load` [N]: pressure (E / r) x depth over a circle
    of radius a = sqrt(2 r d), load pi E d^2, so the pressure falls as 1 - (rho / a)^2 and
    the torque is mu load 8 a / 15."""
    radius = TaxelLayout.load().radius
    depth = math.sqrt(load / (math.pi * SKIN_HYDROELASTIC_MODULUS))
    return mu * load * 8.0 / 15.0 * math.sqrt(2.0 * radius * depth)


def test_multipoint_contact_resists_a_twist_and_point_contact_does_not():
    """The index fingertip pressed with 3 N on a flat (friction 0.8) that half the fine
    patch's torsional capacity turns about the normal: the multipoint skin holds it as the
    fine skin does (both creep by about a degree in 0.4 s: the solver's regularized
    friction), within 1.5 times the fine skin's angle and under 2 degrees; point contact,
    the negative control, carries no torque about its one point and lets it spin (more
    than a radian). (At 1.5 times the capacity both skins let it spin.)"""
    load, mu = 3.0, 0.8
    torque = 0.5 * _torsion_capacity(load, mu)
    held = _settle(MULTIPOINT, "flat", load, 0, 0.0, twist=(torque, mu))
    fine = _settle(FINE, "flat", load, 0, 0.0, twist=(torque, mu))
    spun = _settle(FAST, "flat", load, 0, 0.0, twist=(torque, mu))
    np.testing.assert_allclose([held[1], fine[1]], load, rtol=0.02)  # pressed with the load
    assert abs(held[3]) < min(1.5 * abs(fine[3]), math.radians(2.0)), (held[3], fine[3])
    assert abs(spun[3]) > 1.0, spun[3]
