"""Test helper: a small N-fingered tactile hand and the ball it holds, written as SDF files.

Not a model of a real hand: the least hand that exercises the GeoDEx loop with a finger set
other than the Allegro's. A fixed palm (no collision geometry; weld it to the world) and N
fingers around a vertical axis; finger k is one prismatic joint ``f<k>_slide`` that moves its
fingertip body ``f<k>_tip`` along its pad normal, straight at the ball's centre. Positive
joint positions [m] press the pad into the ball; at q = 0 the pad just touches it.

Each fingertip frame F is the taxel layout's (geodex_drake/models/taxels.py): origin at the
centre of the skin's cap, +z along the finger toward the tip, +x palmar (the pad). Its one
collision geometry is the layout's sensing capsule, radius 0.012 m, its straight part of
0.016 m from z = -0.016 to z = 0 in F; the ball touches the middle of the pad, at
p_F = (r, 0, -L/2). The skin is point contact with the stiffness the package gives the
fingertips' point contact (FingertipContact(model="point").stiffness(), 2170 N/m), as the
scenarios' fast plant uses.

The pads meet the ball below its equator, DEPRESSION below it, so that the pushes carry part
of its weight and friction the rest. Frames: the palm frame P has z up (against gravity once
welded upright); the ball's centre sits BALL_HEIGHT above Po. Units: SI (m, kg, N, s).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix

from geodex_drake.models.fingertip_contact import FingertipContact
from geodex_drake.models.taxels import BODY_LENGTH, TIP_RADIUS, TaxelLayout

BALL_RADIUS = 0.035        # [m]
BALL_MASS = 0.1            # [kg] (a solid ball: inertia 2/5 m R^2)
BALL_HEIGHT = 0.08         # [m] the ball's centre above the palm frame's origin
FRICTION = 0.9             # skin and ball alike: Drake's combined coefficient is 0.9 too
DEPRESSION = math.radians(15.0)  # the contacts' angle below the ball's equator [rad]

TIP_MASS = 0.02            # [kg] a fingertip body (a solid capsule, as the Allegro's tip)
PALM_MASS = 0.2            # [kg]
SLIDE_LIMITS = (-0.03, 0.01)  # [m] the slide's travel, retracted to pressed
SLIDE_EFFORT = 20.0        # [N] the actuator's force limit
SLIDE_DAMPING = 0.5        # [N*s/m] joint damping
PD_GAINS = (1000.0, 8.0)   # the slides' PD: p [N/m], d [N*s/m] (about critically damped)
SKIN_STIFFNESS = FingertipContact(model="point").stiffness()  # [N/m]
BALL_STIFFNESS = 1.0e5     # [N/m] the ball's point-contact stiffness (nearly rigid)
# The pad against the ball: Drake puts the two point-contact stiffnesses in series.
CONTACT_STIFFNESS = SKIN_STIFFNESS * BALL_STIFFNESS / (SKIN_STIFFNESS + BALL_STIFFNESS)


def finger_names(num_fingers: int) -> tuple[str, ...]:
    """("f0", ..., "f<N-1>"): the test hand's fingers, in port order."""
    if not isinstance(num_fingers, int) or not 2 <= num_fingers <= 8:
        raise ValueError(f"num_fingers must be an int in [2, 8], got {num_fingers!r}")
    return tuple(f"f{k}" for k in range(num_fingers))


def fingertip_frames(num_fingers: int) -> dict:
    """finger -> fingertip body name, in port order: {"f0": "f0_tip", ...}."""
    return {finger: f"{finger}_tip" for finger in finger_names(num_fingers)}


def hand_layout(num_fingers: int) -> TaxelLayout:
    """The packaged skin on the test hand's fingertips."""
    return TaxelLayout.load().with_fingertips(fingertip_frames(num_fingers))


def contact_directions(num_fingers: int) -> np.ndarray:
    """(N, 3) unit vectors in P from the ball's centre to each finger's contact: finger k at
    azimuth 2 pi k / N, DEPRESSION below the equator. The contact normals (into the ball)
    are their negatives."""
    azimuth = 2 * np.pi * np.arange(len(finger_names(num_fingers))) / num_fingers
    c, s = math.cos(DEPRESSION), math.sin(DEPRESSION)
    return np.stack([c * np.cos(azimuth), c * np.sin(azimuth), np.full_like(azimuth, -s)], 1)


def fingertip_poses(num_fingers: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(R_PF, p_PF) of each fingertip frame at q = 0, where its pad just touches the ball:
    +x_F along the normal into the ball, +z_F up along the ball's surface, and the ball's
    centre at (r + R, 0, -L/2) in F."""
    centre = np.array([0.0, 0.0, BALL_HEIGHT])
    poses = []
    for d in contact_directions(num_fingers):
        x = -d
        z = np.array([-d[2] * d[0], -d[2] * d[1], d[0] ** 2 + d[1] ** 2])
        z /= np.linalg.norm(z)  # the upward tangent in the vertical plane through d
        R_PF = np.column_stack([x, np.cross(z, x), z])
        p_PF = centre + (BALL_RADIUS + TIP_RADIUS) * d + 0.5 * BODY_LENGTH * z
        poses.append((R_PF, p_PF))
    return poses


def press_state(num_fingers: int, force: float) -> tuple[np.ndarray, np.ndarray]:
    """(q, q_d) [m]: the slides' positions where each pad presses the ball with `force` [N]
    along its normal, and the PD's desired positions that hold that push (contact
    stiffness and PD stiffness in series, gravity compensated; the ball's weight moves it a
    little). force 0 is the touch; a negative force is refused."""
    if not force >= 0:
        raise ValueError(f"force must be >= 0 N, got {force!r}")
    depth = force / CONTACT_STIFFNESS
    q = np.full(len(finger_names(num_fingers)), depth)
    return q, q + force / PD_GAINS[0]


def _pose_text(R, p) -> str:
    rpy = RollPitchYaw(RotationMatrix(R)).vector()
    return " ".join(f"{v:.9f}" for v in (*p, *rpy))


def _fingertip_link(finger: str, R_PF, p_PF) -> str:
    r, length = TIP_RADIUS, BODY_LENGTH
    # The inertia of a solid cylinder as long as the capsule (L + 2r), about its centre
    # (z = -L/2 in F): a little more than the capsule's, plausible for a test body.
    ixx = TIP_MASS * (r ** 2 / 4 + (length + 2 * r) ** 2 / 12)
    izz = TIP_MASS * r ** 2 / 2
    capsule = f"<capsule><radius>{r}</radius><length>{length}</length></capsule>"
    lower, upper = SLIDE_LIMITS
    return f"""
    <link name="{finger}_tip">
      <pose relative_to="palm">{_pose_text(R_PF, p_PF)}</pose>
      <inertial>
        <pose>0 0 {-length / 2} 0 0 0</pose>
        <mass>{TIP_MASS}</mass>
        <inertia><ixx>{ixx:.6e}</ixx><iyy>{ixx:.6e}</iyy><izz>{izz:.6e}</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
      <collision name="tactile_skin">
        <pose>0 0 {-length / 2} 0 0 0</pose>
        <geometry>{capsule}</geometry>
        <drake:proximity_properties>
          <drake:point_contact_stiffness>{SKIN_STIFFNESS:.6g}</drake:point_contact_stiffness>
          <drake:hunt_crossley_dissipation>5.0</drake:hunt_crossley_dissipation>
          <drake:mu_dynamic>{FRICTION}</drake:mu_dynamic>
          <drake:mu_static>{FRICTION}</drake:mu_static>
        </drake:proximity_properties>
      </collision>
      <visual name="tactile_skin_visual">
        <pose>0 0 {-length / 2} 0 0 0</pose>
        <geometry>{capsule}</geometry>
        <material><diffuse>0.95 0.95 0.9 1</diffuse></material>
      </visual>
    </link>
    <joint name="{finger}_slide" type="prismatic">
      <parent>palm</parent>
      <child>{finger}_tip</child>
      <axis>
        <xyz>1 0 0</xyz>
        <limit><lower>{lower}</lower><upper>{upper}</upper><effort>{SLIDE_EFFORT}</effort><velocity>1</velocity></limit>
        <dynamics><damping>{SLIDE_DAMPING}</damping></dynamics>
      </axis>
      <drake:controller_gains p="{PD_GAINS[0]}" d="{PD_GAINS[1]}"/>
    </joint>"""


def write_hand_sdf(directory, num_fingers: int) -> Path:
    """Writes <directory>/tactile_hand_<N>.sdf, the model "tactile_hand_<N>" (palm link
    "palm", its frame "hand_root" at Po); returns its path."""
    links = "".join(_fingertip_link(finger, R, p) for finger, (R, p) in
                    zip(finger_names(num_fingers), fingertip_poses(num_fingers)))
    text = f"""<?xml version="1.0"?>
<!-- tests/hand_models.py: a {num_fingers}-finger test hand with tactile fingertips. -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="tactile_hand_{num_fingers}">
    <link name="palm">
      <inertial>
        <mass>{PALM_MASS}</mass>
        <inertia><ixx>1e-4</ixx><iyy>1e-4</iyy><izz>1e-4</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
      <visual name="palm_visual">
        <geometry><cylinder><radius>0.05</radius><length>0.01</length></cylinder></geometry>
        <material><diffuse>0.2 0.2 0.2 1</diffuse></material>
      </visual>
    </link>
    <frame name="hand_root" attached_to="palm"/>{links}
  </model>
</sdf>
"""
    path = Path(directory) / f"tactile_hand_{num_fingers}.sdf"
    path.write_text(text)
    return path


def write_ball_sdf(directory) -> Path:
    """Writes <directory>/test_ball.sdf, the model "test_ball" (one free link "ball", its
    frame at the centre); returns its path."""
    inertia = 0.4 * BALL_MASS * BALL_RADIUS ** 2
    sphere = f"<sphere><radius>{BALL_RADIUS}</radius></sphere>"
    text = f"""<?xml version="1.0"?>
<!-- tests/hand_models.py: the ball the test hand holds. -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="test_ball">
    <link name="ball">
      <inertial>
        <mass>{BALL_MASS}</mass>
        <inertia><ixx>{inertia:.6e}</ixx><iyy>{inertia:.6e}</iyy><izz>{inertia:.6e}</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
      <collision name="ball">
        <geometry>{sphere}</geometry>
        <drake:proximity_properties>
          <drake:rigid_hydroelastic/>
          <drake:mesh_resolution_hint>0.004</drake:mesh_resolution_hint>
          <drake:point_contact_stiffness>{BALL_STIFFNESS:.6g}</drake:point_contact_stiffness>
          <drake:mu_dynamic>{FRICTION}</drake:mu_dynamic>
          <drake:mu_static>{FRICTION}</drake:mu_static>
        </drake:proximity_properties>
      </collision>
      <visual name="ball_visual">
        <geometry>{sphere}</geometry>
        <material><diffuse>0.9 0.5 0.1 1</diffuse></material>
      </visual>
    </link>
  </model>
</sdf>
"""
    path = Path(directory) / "test_ball.sdf"
    path.write_text(text)
    return path


def AddAllegroAndSphere(builder):
    """The packaged Allegro fixed over the table (allegro_fixed_table) and the packaged
    sphere, a free body, finalized: (plant, scene_graph)."""
    from pydrake.multibody.parsing import LoadModelDirectivesFromString, ProcessModelDirectives

    from geodex_drake.models import AddGeodexPlant, model_url

    plant, scene_graph, parser = AddGeodexPlant(builder, "allegro_fixed_table")
    ProcessModelDirectives(LoadModelDirectivesFromString(f"""
directives:
- add_model:
    name: sphere
    file: "{model_url('sphere')}"
"""), plant, parser)
    plant.Finalize()
    return plant, scene_graph

