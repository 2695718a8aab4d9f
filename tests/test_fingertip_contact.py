"""The fingertip skins' contact model (models/fingertip_contact.py): its checks, the
properties it gives the skins, and a press on the table with each model."""

import numpy as np
import pytest
from conftest import add_hand_on_a_slide, set_index_press
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from geodex_drake.models import PLANT_CONFIG, AddGeodexPlant, model_url
from geodex_drake.models.fingertip_contact import (MULTIPOINT_SPHERE_RADIUS, FingertipContact,
                                                   SetFingertipContact, capsule_surface_points)
from geodex_drake.station.scenario import LoadScenario

GRAVITY = 9.81


@pytest.mark.parametrize("fields, message", [
    ({"model": "soft"}, "fingertip_contact.model must be one of"),
    ({"resolution_hint": 0.0},
     r"fingertip_contact.resolution_hint \[m\] \(or null\) must be in \[0.0005, 0.05\], got 0.0"),
    ({"resolution_hint": float("nan")},
     r"fingertip_contact.resolution_hint \[m\] \(or null\) must be in \[0.0005, 0.05\], got nan"),
    ({"resolution_hint": True},
     r"fingertip_contact.resolution_hint \[m\] \(or null\) must be a number, got True"),
    ({"model": "point", "point_contact_stiffness": -5.0},
     r"fingertip_contact.point_contact_stiffness \[N/m\] \(or null\) must be in \[1, 1e\+07\]"),
    ({"model": "point", "resolution_hint": 0.006}, "point contact has no mesh"),
    ({"point_contact_stiffness": 3000.0}, "is for model 'point'"),
    ({"model": "multipoint", "point_contact_stiffness": 3000.0}, "is for model 'point'"),
    ({"model": "multipoint", "resolution_hint": 0.006}, "point contact has no mesh"),
    ({"model": "point", "point_spacing": 0.003}, "is for model 'multipoint'"),
    ({"model": "multipoint", "point_spacing": 0.0},
     r"fingertip_contact.point_spacing \[m\] \(or null\) must be in \[0.0005, 0.01\], got 0.0"),
])
def test_check_names_the_bad_field(fields, message):
    with pytest.raises(ValueError, match=message):
        FingertipContact(**fields).check()


def test_a_scenario_key_sets_it_and_a_bad_value_is_refused():
    scenario = LoadScenario(scenario_name="sphere_pinch",
                            overrides={"fingertip_contact": {"model": "point"}})
    assert scenario.fingertip_contact == FingertipContact(model="point")
    fine = LoadScenario(scenario_name="sphere_pinch",
                        overrides={"fingertip_contact": {"model": "hydroelastic"}})
    assert fine.fingertip_contact == FingertipContact()
    with pytest.raises(ValueError, match="fingertip_contact.model must be one of"):
        LoadScenario(scenario_name="sphere_pinch",
                     overrides={"fingertip_contact": {"model": "soft"}})


def test_the_hydroelastic_tactile_fields_are_refused_with_the_multipoint_skin_too():
    """Its taxels read the rebuilt patch, as point contact's: a field that shapes the
    hydroelastic pressure field is not used (the fine model takes it: the control)."""
    with pytest.raises(ValueError, match="fingertip_contact.model is 'multipoint'"):
        LoadScenario(scenario_name="wrench_grasp", overrides={
            "tactile": {"scale_to_solver_force": False},
            "fingertip_contact": {"model": "multipoint"}})
    assert not LoadScenario(scenario_name="wrench_grasp", overrides={
        "tactile": {"scale_to_solver_force": False},
        "fingertip_contact": {"model": "hydroelastic"}}).tactile.scale_to_solver_force


def _hand_plant(contact):
    builder = DiagramBuilder()
    plant, scene_graph, parser = AddGeodexPlant(
        builder, "table", plant_config=MultibodyPlantConfig(**PLANT_CONFIG))
    parser.AddModels(url=model_url("allegro_hand"))
    changed = SetFingertipContact(plant, scene_graph, contact)
    plant.Finalize()
    return plant, scene_graph.model_inspector(), changed


def _skins(plant):
    return {finger: plant.GetCollisionGeometriesForBody(plant.GetBodyByName(f"{finger}_tip"))
            for finger in ("thumb", "index", "middle", "ring")}


def test_point_model_takes_the_skins_out_of_hydroelastic_contact_only():
    plant, inspector, changed = _hand_plant(FingertipContact(model="point"))
    skins = [g for geometries in _skins(plant).values() for g in geometries]
    assert sorted(changed, key=lambda g: g.get_value()) == sorted(
        skins, key=lambda g: g.get_value())
    assert len(skins) == 4
    for skin in skins:
        properties = inspector.GetProximityProperties(skin)
        assert not properties.HasProperty("hydroelastic", "compliance_type")
        stiffness = properties.GetProperty("material", "point_contact_stiffness")
        assert stiffness == pytest.approx(np.sqrt(np.pi * 5e5 * 3.0))  # 2170 N/m
        # friction is kept
        assert properties.HasProperty("material", "coulomb_friction")
    table = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("table"))[0]
    assert inspector.GetProximityProperties(table).HasProperty("hydroelastic", "compliance_type")


def test_resolution_hint_replaces_the_skin_mesh_size_and_the_default_changes_nothing():
    plant, inspector, changed = _hand_plant(FingertipContact(resolution_hint=0.006))
    assert len(changed) == 4
    for skin in changed:
        properties = inspector.GetProximityProperties(skin)
        assert properties.GetProperty("hydroelastic", "resolution_hint") == 0.006
        assert properties.HasProperty("hydroelastic", "compliance_type")
    plant, inspector, changed = _hand_plant(FingertipContact())
    assert changed == []
    for skin in [g for geometries in _skins(plant).values() for g in geometries]:
        assert inspector.GetProximityProperties(skin).GetProperty(
            "hydroelastic", "resolution_hint") == 0.003


def test_after_finalize_it_is_refused():
    plant, inspector, _ = _hand_plant(FingertipContact())
    from pydrake.geometry import SceneGraph
    with pytest.raises(ValueError, match="before plant.Finalize"):
        SetFingertipContact(plant, SceneGraph(), FingertipContact(model="point"))


def _press(contact, depth=-0.001):
    """The hand's weight on the index fingertip (conftest's press), settled for 0.5 s."""
    builder = DiagramBuilder()
    plant, slide, hand = add_hand_on_a_slide(
        builder, MultibodyPlantConfig(**PLANT_CONFIG), fingertip_contact=contact)
    simulator = Simulator(builder.Build())
    plant_context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    set_index_press(plant, plant_context, slide, hand, depth=depth)
    simulator.AdvanceTo(0.5)
    weight = plant.CalcTotalMass(plant_context, [hand]) * GRAVITY
    return plant, plant_context, weight


def test_each_model_carries_the_hands_weight_on_the_fingertip():
    for contact, surfaces, points, min_faces in (
            (FingertipContact(), 1, 0, 20),
            (FingertipContact(resolution_hint=0.006), 1, 0, 1),
            (FingertipContact(model="point"), 0, 1, 0)):
        plant, plant_context, weight = _press(contact)
        results = plant.get_contact_results_output_port().Eval(plant_context)
        assert results.num_hydroelastic_contacts() == surfaces, contact
        assert results.num_point_pair_contacts() == points, contact
        if surfaces:
            info = results.hydroelastic_contact_info(0)
            assert info.contact_surface().num_faces() >= min_faces
            force = abs(info.F_Ac_W().translational()[2])
        else:
            force = abs(results.point_pair_contact_info(0).contact_force()[2])
        np.testing.assert_allclose(force, weight, rtol=0.01, err_msg=str(contact))
    # the coarse skin resolves the patch with fewer faces than the model's
    fine = _press(FingertipContact())
    coarse = _press(FingertipContact(resolution_hint=0.006))
    faces = [p.get_contact_results_output_port().Eval(c).hydroelastic_contact_info(0)
             .contact_surface().num_faces() for p, c, _ in (fine, coarse)]
    assert faces[1] < faces[0] / 2, faces


def test_the_layout_names_the_fingertips_it_sets():
    """Another hand's fingertips, by the layout: here two Allegro tips under other finger
    names; only their skins change, and a finger the layout does not have is refused."""
    from geodex_drake.models.taxels import TaxelLayout
    layout = TaxelLayout.load().with_fingertips({"a": "thumb_tip", "b": "ring_tip"})
    builder = DiagramBuilder()
    plant, scene_graph, parser = AddGeodexPlant(
        builder, "table", plant_config=MultibodyPlantConfig(**PLANT_CONFIG))
    parser.AddModels(url=model_url("allegro_hand"))
    with pytest.raises(ValueError, match="fingers must be distinct names from"):
        SetFingertipContact(plant, scene_graph, FingertipContact(model="point"),
                            fingers=["thumb"], layout=layout)
    changed = SetFingertipContact(plant, scene_graph, FingertipContact(model="point"),
                                  layout=layout)
    plant.Finalize()
    skins = _skins(plant)
    assert set(changed) == set(skins["thumb"]) | set(skins["ring"])
    assert not set(changed) & (set(skins["index"]) | set(skins["middle"]))


def test_the_multipoint_skin_carries_the_hands_weight_on_a_patch_of_points():
    """The hand's weight (about 5 N) on the index fingertip's apex: no contact surface, the
    apex's point and at least the ring of 6 around it pressed, their forces summing to the
    weight."""
    plant, plant_context, weight = _press(FingertipContact(model="multipoint"))
    results = plant.get_contact_results_output_port().Eval(plant_context)
    assert results.num_hydroelastic_contacts() == 0
    assert results.num_point_pair_contacts() >= 7
    force = sum(results.point_pair_contact_info(i).contact_force()[2]
                for i in range(results.num_point_pair_contacts()))
    np.testing.assert_allclose(abs(force), weight, rtol=0.01)


@pytest.mark.parametrize("spacing", [0.002, 0.003, 0.005])
def test_capsule_surface_points_cover_the_capsule_evenly(spacing):
    radius, length = 0.012, 0.016
    points, normals, areas = capsule_surface_points(radius, length, spacing)
    np.testing.assert_allclose(areas.sum(), 2 * np.pi * radius * length + 4 * np.pi * radius ** 2,
                               rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, rtol=1e-12)
    # on the surface: at the radius from the axis segment, along the normal
    axis = np.column_stack([np.zeros((len(points), 2)),
                            np.clip(points[:, 2], -length / 2, length / 2)])
    np.testing.assert_allclose(points - axis, radius * normals, atol=1e-12)
    gaps = np.linalg.norm(points[:, None] - points[None], axis=2)
    np.fill_diagonal(gaps, np.inf)
    nearest = gaps.min(axis=1)
    assert 0.9 * spacing < nearest.min() and nearest.max() < 1.1 * spacing, (nearest.min(),
                                                                             nearest.max())
    assert 0.7 * spacing ** 2 < areas.min() and areas.max() < 1.1 * spacing ** 2


@pytest.mark.parametrize("arguments", [(0.012, 0.016, 0.0), (0.012, 0.016, 0.02),
                                       (0.0, 0.016, 0.003), (0.012, -0.001, 0.003)])
def test_capsule_surface_points_refuse_bad_sizes(arguments):
    with pytest.raises(ValueError):
        capsule_surface_points(*arguments)


def test_multipoint_model_replaces_each_skin_by_spheres_with_the_skins_pressure_law():
    """Each skin loses its proximity role to spheres on its sensing surface (the tip's cap
    and the cylinder, as the taxel layout's), each with point contact of stiffness E a / r
    (so that the stiffnesses sum to E / r times the sensing surface's area), the skin's
    friction and modulus, and the skin's collision filter against its finger's medial
    link (the negative control below: a sphere registered as it is lacks it)."""
    from pydrake.geometry import Role
    plant, inspector, changed = _hand_plant(FingertipContact(model="multipoint",
                                                             point_spacing=0.003))
    modulus, radius, length = 5e5, 0.012, 0.016
    sensing_area = 2 * np.pi * radius * length + 2 * np.pi * radius ** 2
    for finger, medial in (("thumb", "link_14"), ("index", "link_2"), ("middle", "link_6"),
                           ("ring", "link_10")):
        body = plant.GetBodyByName(f"{finger}_tip")
        spheres = inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body.index()),
                                          Role.kProximity)
        assert set(spheres) <= set(changed)
        (skin,) = [g for g in plant.GetCollisionGeometriesForBody(body) if g not in spheres]
        assert skin in changed and inspector.GetProximityProperties(skin) is None
        assert len(spheres) == 230  # of capsule_surface_points' 335 at 3 mm
        stiffness = 0.0
        (link,) = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(medial))
        for sphere in spheres:
            assert inspector.GetShape(sphere).radius() == MULTIPOINT_SPHERE_RADIUS
            properties = inspector.GetProximityProperties(sphere)
            assert not properties.HasProperty("hydroelastic", "compliance_type")
            assert properties.GetProperty("hydroelastic", "hydroelastic_modulus") == modulus
            assert properties.HasProperty("material", "coulomb_friction")
            stiffness += properties.GetProperty("material", "point_contact_stiffness")
            assert inspector.CollisionFiltered(sphere, link)
        np.testing.assert_allclose(stiffness, modulus / radius * sensing_area, rtol=1e-9)


def test_negative_control_a_sphere_registered_on_the_fingertip_misses_the_skins_filter():
    """What the multipoint model's filter copy is for: a sphere registered on the
    fingertip as it is may collide with the finger's medial link, which the skin may not."""
    from pydrake.geometry import ProximityProperties, Sphere
    from pydrake.math import RigidTransform
    builder = DiagramBuilder()
    plant, scene_graph, parser = AddGeodexPlant(
        builder, "table", plant_config=MultibodyPlantConfig(**PLANT_CONFIG))
    parser.AddModels(url=model_url("allegro_hand"))
    body = plant.GetBodyByName("index_tip")
    sphere = plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(5e-4), "plain",
                                             ProximityProperties())
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    (link,) = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("link_2"))
    (skin,) = [g for g in plant.GetCollisionGeometriesForBody(body) if g != sphere]
    assert inspector.CollisionFiltered(skin, link)
    assert not inspector.CollisionFiltered(sphere, link)
