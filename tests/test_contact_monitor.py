"""RobotContactMonitor: the object's contact forces with the robot's bodies other than the
allowed ones (the grasp's fingertips), point-pair and hydroelastic alike; the table's and
the allowed bodies' are not counted."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from geodex_drake.models import PLANT_CONFIG, AddGeodexPlant
from geodex_drake.systems.contact_monitor import RobotContactMonitor

# A free 2 cm cube, rigid hydroelastic (the compliant fingertip skin makes contact surfaces
# with it; the hand's phalanx boxes, without hydroelastic properties, point contacts).
PROBE = """<?xml version="1.0"?>
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="probe"><link name="probe">
    <inertial><mass>0.05</mass><inertia><ixx>3.3e-6</ixx><iyy>3.3e-6</iyy><izz>3.3e-6</izz>
      <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
    <collision name="box"><geometry><box><size>0.02 0.02 0.02</size></box></geometry>
      <drake:proximity_properties><drake:rigid_hydroelastic/>
        <drake:mesh_resolution_hint>0.004</drake:mesh_resolution_hint>
      </drake:proximity_properties></collision>
  </link></model>
</sdf>"""
HALF = 0.01      # [m] the probe's half size
OVERLAP = 0.001  # [m] how far the probe starts inside the body it presses
# The contact results of the context's state (a sampled port would hold the last step's,
# none before the first step).
CONFIG = MultibodyPlantConfig(**PLANT_CONFIG, use_sampled_output_ports=False)


def _monitor_diagram(allowed_names):
    """The Allegro on its fixed base over the table (fingers straight down, pads facing +x
    of W), the probe, and a RobotContactMonitor of the hand whose allowed bodies are
    `allowed_names`."""
    builder = DiagramBuilder()
    plant, _, parser = AddGeodexPlant(builder, "allegro_fixed_table", plant_config=CONFIG)
    parser.AddModelsFromString(PROBE, "sdf")
    plant.Finalize()
    hand = plant.GetModelInstanceByName("allegro_hand")
    probe = plant.GetBodyByName("probe")
    monitor = builder.AddSystem(RobotContactMonitor(
        plant, probe, [hand], [plant.GetBodyByName(name, hand) for name in allowed_names]))
    builder.Connect(plant.get_contact_results_output_port(),
                    monitor.get_contact_results_input_port())
    diagram = builder.Build()
    return diagram, plant, monitor, probe


def _press(diagram, plant, probe, body_name, p_BS):
    """A context with the probe's centre at p_BS + HALF - OVERLAP along +x of the body
    `body_name` (p_BS: the point of the body's surface it presses, in the body's frame)."""
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    X_WB = plant.EvalBodyPoseInWorld(plant_context, plant.GetBodyByName(body_name))
    p_WC = X_WB.multiply(np.add(p_BS, [HALF - OVERLAP, 0.0, 0.0]))
    plant.SetFreeBodyPose(plant_context, probe, RigidTransform(X_WB.rotation(), p_WC))
    return context


def _contact_forces(plant, context):
    """The contact results' forces [N], by kind: (point pair, hydroelastic) magnitudes."""
    results = plant.get_contact_results_output_port().Eval(plant.GetMyContextFromRoot(context))
    point = [np.linalg.norm(results.point_pair_contact_info(i).contact_force())
             for i in range(results.num_point_pair_contacts())]
    hydro = [np.linalg.norm(results.hydroelastic_contact_info(i).F_Ac_W().translational())
             for i in range(results.num_hydroelastic_contacts())]
    return point, hydro


FINGERTIPS = ("thumb_tip", "index_tip", "middle_tip", "ring_tip")


def test_a_phalanx_pressing_the_object_is_counted():
    diagram, plant, monitor, probe = _monitor_diagram(FINGERTIPS)
    # The index finger's middle phalanx: its collision box (0.0196 deep along x, centred
    # 0.0192 m up link_2) pressed on its pad side, a point contact.
    context = _press(diagram, plant, probe, "link_2", [0.0098, 0.0, 0.0192])
    point, hydro = _contact_forces(plant, context)
    assert len(point) == 1 and not hydro and point[0] > 0.01
    monitor_context = monitor.GetMyContextFromRoot(context)
    forces = monitor.get_body_forces_output_port().Eval(monitor_context)
    names = monitor.body_names
    assert len(forces) == len(names) and "allegro_hand::link_2" in names
    assert "allegro_hand::index_tip" not in names  # allowed
    assert forces[names.index("allegro_hand::link_2")] == pytest.approx(point[0], rel=1e-9)
    assert np.count_nonzero(forces) == 1
    assert monitor.get_max_contact_force_output_port().Eval(monitor_context)[0] == \
        pytest.approx(point[0], rel=1e-9)


def test_an_allowed_fingertip_is_not_counted_and_another_one_is():
    # The index fingertip's pad (+x of its frame, the skin capsule's axis at z = -0.008):
    # a hydroelastic contact of the compliant skin.
    for allowed, counted in ((FINGERTIPS, False), (("thumb_tip",), True)):
        diagram, plant, monitor, probe = _monitor_diagram(allowed)
        context = _press(diagram, plant, probe, "index_tip", [0.012, 0.0, -0.008])
        point, hydro = _contact_forces(plant, context)
        assert not point and len(hydro) == 1 and hydro[0] > 0.01
        got = monitor.get_max_contact_force_output_port().Eval(
            monitor.GetMyContextFromRoot(context))[0]
        assert got == (pytest.approx(hydro[0], rel=1e-9) if counted else 0.0)


def test_the_table_is_not_counted():
    diagram, plant, monitor, probe = _monitor_diagram(FINGERTIPS)
    context = diagram.CreateDefaultContext()
    plant.SetFreeBodyPose(plant.GetMyMutableContextFromRoot(context), probe,
                          RigidTransform([0.9, 0.4, HALF - OVERLAP]))  # on the table, far away
    point, hydro = _contact_forces(plant, context)
    assert sum(point) + sum(hydro) > 0.01  # the table presses the probe
    assert monitor.get_max_contact_force_output_port().Eval(
        monitor.GetMyContextFromRoot(context))[0] == 0.0


def test_bad_arguments_name_themselves():
    builder = DiagramBuilder()
    plant, _, parser = AddGeodexPlant(builder, "allegro_fixed_table", plant_config=CONFIG)
    parser.AddModelsFromString(PROBE, "sdf")
    probe = plant.GetBodyByName("probe")
    hand = plant.GetModelInstanceByName("allegro_hand")
    with pytest.raises(ValueError, match="plant must be finalized"):
        RobotContactMonitor(plant, probe, [hand])
    plant.Finalize()
    with pytest.raises(ValueError, match="robot_model_instances must be one or more"):
        RobotContactMonitor(plant, probe, [])
    with pytest.raises(ValueError, match="object_body must not belong"):
        RobotContactMonitor(plant, plant.GetBodyByName("link_2"), [hand])
    with pytest.raises(ValueError, match="allowed_bodies must be bodies of the robot"):
        RobotContactMonitor(plant, probe, [hand], [plant.GetBodyByName("table")])


def test_the_robot_includes_what_is_welded_to_it_but_not_the_table():
    from geodex_drake.experiments.run import robot_instances
    builder = DiagramBuilder()
    plant, _, _ = AddGeodexPlant(builder, "fr3_allegro_table", plant_config=CONFIG)
    plant.Finalize()
    names = {plant.GetModelInstanceName(i) for i in robot_instances(
        plant, [plant.GetModelInstanceByName("allegro_hand"), plant.GetModelInstanceByName("fr3")])}
    assert names == {"allegro_hand", "fr3", "allegro_adapter"}  # the plate, not the table
    fixed = DiagramBuilder()
    plant, _, _ = AddGeodexPlant(fixed, "allegro_fixed_table", plant_config=CONFIG)
    plant.Finalize()  # the hand welded to the world: the table stays out
    assert {plant.GetModelInstanceName(i) for i in robot_instances(
        plant, [plant.GetModelInstanceByName("allegro_hand")])} == {"allegro_hand"}
