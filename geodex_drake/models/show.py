"""A Meshcat picture (a standalone HTML file) of the Allegro hand on the FR3 arm over the
table, with one of the paper's objects on the table (``geodex-drake show-model``).

Works headless: the Meshcat (geodex_drake.visualization.StartLocalMeshcat) serves on localhost
and nothing needs a display.
"""

from pathlib import Path

from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.multibody.parsing import Parser, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from geodex_drake.models.catalog import ConfigurePackageMap, LoadDirectives

SCENE = "fr3_allegro_table"
# p_WC and p_WT: in front of the table, to the +y side (the palm faces +y at the home pose).
CAMERA_POSITION = (1.55, 1.15, 0.85)
CAMERA_TARGET = (0.45, 0.0, 0.3)


def MakeModelScene(*, object_name: str = "wrench", meshcat: Meshcat | None = None):
    """The FR3 + Allegro + table scene with ``object_name`` on the table, in its default pose.
    Returns (diagram, plant); visualizes illustration geometry in ``meshcat`` if given."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=1e-3)
    parser = Parser(plant)
    ConfigurePackageMap(parser.package_map())
    # LoadDirectives raises a ValueError naming an unknown object.
    ProcessModelDirectives(LoadDirectives(SCENE, object_name), plant, parser)
    plant.Finalize()
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration))
    diagram = builder.Build()
    diagram.set_name(f"{SCENE}_{object_name}")
    return diagram, plant


def WriteSceneHtml(filename, *, object_name: str = "wrench",
                   meshcat: Meshcat | None = None) -> Path:
    """Publishes one frame of the scene to `meshcat` (default: StartLocalMeshcat(), on
    localhost) and writes its StaticHtml."""
    path = Path(filename)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"html: folder {path.parent} does not exist")
    if meshcat is None:
        from geodex_drake.visualization import StartLocalMeshcat
        meshcat = StartLocalMeshcat()
    diagram, _ = MakeModelScene(object_name=object_name, meshcat=meshcat)
    diagram.ForcedPublish(diagram.CreateDefaultContext())
    meshcat.SetCameraPose(CAMERA_POSITION, CAMERA_TARGET)
    path.write_text(meshcat.StaticHtml())
    return path
