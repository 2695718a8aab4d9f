"""The 42-taxel fingertip layout: the data file, its generator, and the model's skin."""

import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from geodex_drake._paths import models_dir
from geodex_drake.models import FINGERS, ConfigurePackageMap, TaxelLayout, model_url
from geodex_drake.models.taxels import (
    TAXEL_FILE,
    capsule_distance_and_normal,
    check_fingers,
    generate_taxel_layout,
    taxel_layout_yaml,
)


@pytest.fixture(scope="module")
def layout():
    return TaxelLayout.load()


def test_load_gives_42_taxels_in_each_fingertip_frame(layout):
    assert layout.positions.shape == (42, 3)
    assert layout.normals.shape == (42, 3)
    assert layout.patch_areas.shape == (42,)
    assert list(layout.fingertip_frames) == ["thumb", "index", "middle", "ring"] == list(FINGERS)
    assert [layout.frame_name(f) for f in FINGERS] == [
        "thumb_tip", "index_tip", "middle_tip", "ring_tip"]
    assert Path(layout.source) == models_dir() / TAXEL_FILE
    assert {r: layout.regions.count(r) for r in ("tip", "body", "side")} == {
        "tip": 21, "body": 9, "side": 12}


def test_unknown_finger_raises_naming_it(layout):
    with pytest.raises(ValueError, match=r"'pinky'.*thumb, index, middle, ring"):
        layout.frame_name("pinky")


def test_check_fingers_orders_them_and_names_the_argument_and_value():
    assert check_fingers(["ring", "thumb"]) == ("thumb", "ring")
    assert check_fingers(FINGERS) == FINGERS
    for bad in ([], ["index", "index"], ["pinky"], "index", None, [1]):
        with pytest.raises(ValueError, match=re.escape(
                f"grasp.fingers must be distinct names from {FINGERS}, got {bad!r}")):
            check_fingers(bad, name="grasp.fingers")


def test_normals_are_unit_outward_and_taxels_on_the_surface(layout):
    np.testing.assert_allclose(np.linalg.norm(layout.normals, axis=1), 1.0, atol=1e-9)
    distance, outward = capsule_distance_and_normal(layout.positions, 0.012, 0.016)
    np.testing.assert_allclose(distance, 0.0, atol=1e-9)
    np.testing.assert_allclose(layout.normals, outward, atol=1e-9)
    # outward: stepping along the normal leaves the capsule, stepping against it enters
    assert np.all(capsule_distance_and_normal(layout.positions + 1e-3 * layout.normals,
                                              0.012, 0.016)[0] > 0)
    assert np.all(capsule_distance_and_normal(layout.positions - 1e-3 * layout.normals,
                                              0.012, 0.016)[0] < 0)


def test_every_fingertip_skin_holds_all_taxels_on_its_surface(layout):
    """Against the model's own collision geometry, in the world, for all 4 x 42 taxels."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=1e-3)
    parser = Parser(plant)
    ConfigurePackageMap(parser.package_map())
    parser.AddModels(url=model_url("allegro_hand"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("hand_root"))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    q = np.full(16, 0.3)
    q[12] = 1.0
    plant.SetPositions(plant_context, q)
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    step = 1e-4  # [m]
    for finger in FINGERS:
        body = plant.GetBodyByName(layout.frame_name(finger))
        (skin,) = plant.GetCollisionGeometriesForBody(body)
        X_WF = body.body_frame().CalcPoseInWorld(plant_context)
        for p_FT, n_F in zip(layout.positions, layout.normals):
            for sign in (+1, -1):
                p_WQ = X_WF @ (p_FT + sign * step * n_F)
                (d,) = [r for r in query.ComputeSignedDistanceToPoint(p_WQ, threshold=0.01)
                        if r.id_G == skin]
                assert d.distance == pytest.approx(sign * step, abs=1e-7), (finger, p_FT)


def test_stored_file_is_what_the_generator_writes(layout):
    generated = generate_taxel_layout()
    np.testing.assert_allclose(layout.positions, generated.positions, atol=1e-11)
    np.testing.assert_allclose(layout.normals, generated.normals, atol=1e-11)
    np.testing.assert_allclose(layout.patch_areas, generated.patch_areas, rtol=1e-6)
    assert layout.regions == generated.regions
    assert (layout.radius, layout.body_length) == (generated.radius, generated.body_length)
    assert (models_dir() / TAXEL_FILE).read_text() == taxel_layout_yaml(generated)


def test_patches_tile_the_sensing_surface(layout):
    r, length = layout.radius, layout.body_length
    assert layout.patch_areas.sum() == pytest.approx(2 * np.pi * r**2 + 2 * np.pi * r * length,
                                                     rel=1e-6)
    np.testing.assert_array_equal(layout.nearest_taxel(layout.positions), np.arange(42))
    # An independent Monte Carlo estimate of the Voronoi cell areas agrees with the data.
    rng = np.random.default_rng(7)
    n = 400_000
    cap_area, body_area = 2 * np.pi * r**2, 2 * np.pi * r * length
    on_cap = rng.random(n) < cap_area / (cap_area + body_area)
    azimuth = rng.uniform(0, 2 * np.pi, n)
    cos_polar = rng.uniform(0, 1, n)  # uniform on the hemisphere
    sin_polar = np.sqrt(1 - cos_polar**2)
    z = np.where(on_cap, r * cos_polar, -rng.uniform(0, length, n))
    rho = np.where(on_cap, r * sin_polar, r)
    points = np.stack([rho * np.cos(azimuth), rho * np.sin(azimuth), z], axis=1)
    counts = np.bincount(layout.nearest_taxel(points), minlength=42)
    estimate = counts / n * (cap_area + body_area)
    np.testing.assert_allclose(layout.patch_areas, estimate, rtol=0.05)
    radii = np.sqrt(layout.patch_areas / np.pi)  # of the disks with the patches' areas [m]
    assert radii.min() > 0.002 and radii.max() < 0.006


def _write_modified(tmp_path, pattern, replacement, count=1):
    text = (models_dir() / TAXEL_FILE).read_text()
    changed = re.sub(pattern, replacement, text, count=count)
    assert changed != text
    path = tmp_path / "taxels.yaml"
    path.write_text(changed)
    return path


def test_missing_file_raises_naming_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.yaml"):
        TaxelLayout.load(tmp_path / "nowhere.yaml")


@pytest.mark.parametrize("pattern, replacement, message", [
    (r"normal: \[0\.000000000000, 0\.000000000000, 1\.0+\]", "normal: [0.0, 0.0, 1.1]",
     "not unit"),
    (r"position: \[0\.000000000000, 0\.000000000000, 0\.012000000000\]",
     "position: [0.0, 0.0, 0.013]", "off the sensing surface"),
    (r"normal: \[0\.000000000000, 0\.000000000000, 1\.0+\]", "normal: [1.0, 0.0, 0.0]",
     "not the outward"),
    (r"position: \[0\.000000000000, 0\.000000000000, 0\.012000000000\]", "position: [0.0, 0.012]",
     "malformed"),
    (r"patch_area: [0-9.e+-]+", "patch_area: -1.0", "patch_areas"),
    (r"num_taxels: 42", "num_taxels: 41", "num_taxels is 41"),
    (r"\{thumb: thumb_tip, index: index_tip", "{thumb: index_tip, index: index_tip",
     "fingertip_frames"),
])
def test_bad_file_raises_naming_it(tmp_path, pattern, replacement, message):
    path = _write_modified(tmp_path, pattern, replacement)
    with pytest.raises(ValueError, match=message) as error:
        TaxelLayout.load(path)
    assert str(path) in str(error.value)
