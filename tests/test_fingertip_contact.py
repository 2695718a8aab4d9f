"""The fingertip skins' contact model (models/fingertip_contact.py): its checks, the
properties it gives the skins, and a press on the table with each model."""

import numpy as np
import pytest
from conftest import add_hand_on_a_slide, set_index_press
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from geodex_drake.models import PLANT_CONFIG, AddGeodexPlant, model_url
from geodex_drake.models.fingertip_contact import FingertipContact, SetFingertipContact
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
