# The paper's experiments (GeoDEx, section IV) as scenarios for geodex_drake.LoadScenario,
# and fixed_hand_grasp: the hand alone on a fixed base (no arm), holding an object in the air.
# Frames: W has z up, the table top surface at z = 0 (models/directives/table.dmd.yaml);
# grasp contact points and normals are in the object's body frame O (normals into the
# object). Finger order: thumb, index, middle, ring.
# The scenarios use the fast fingertip contact (fingertip_contact: {model: point}, the
# Scenario default: point contact in the plant, the taxels reading the skin's pressure
# field rebuilt from the geometry), all but screwdriver_pivot (see there);
# `--set fingertip_contact.model=hydroelastic` runs the fine one (the compliant
# hydroelastic skin), about five times slower.

wrench_grasp:
  description: >-
    3-finger grasp of a 0.3 kg wrench (mu 0.9), hold, lift 5 cm and put back (paper Fig. 8, 12).
  plant_config: &fast_plant
    time_step: 0.002
    discrete_contact_approximation: sap
    contact_model: hydroelastic_with_fallback
  object: wrench
  directives:
  - add_directives: {file: package://geodex_models/directives/fr3_allegro_table.dmd.yaml}
  - add_directives: {file: package://geodex_models/directives/objects/wrench.dmd.yaml}
  duration: 8.0
  grasp:
    fingers: [thumb, index, middle]
    # On the handle's side faces (y = -/+0.015 in O), 21.5 mm above the table (z_O = 0.004),
    # the thumb opposite the index and middle fingers, around the COM (x_O = 0.041).
    contact_points: [[0.041, -0.015, 0.004], [0.019, 0.015, 0.004], [0.063, 0.015, 0.004]]
    contact_normals: [[0, 1, 0], [0, -1, 0], [0, -1, 0]]
    hand_direction: [0, 0, -1]
    hand_alignment: 1.5
    # Found without the links' clearance check, and checked in simulation instead (only
    # the fingertips touch the wrench); with the check the IK lands on a grasp in which
    # the wrench turns 4.4 deg at the lift.
    link_clearance: null
    nominal_positions:
      fr3_joint2: 0.5
      fr3_joint4: -1.9
      fr3_joint6: 2.4
      joint_1: 0.6
      joint_2: 0.5
      joint_5: 0.6
      joint_6: 0.5
      joint_9: 1.4
      joint_10: 1.5
      joint_11: 1.2
      joint_12: 1.3
      joint_13: 0.6
      joint_14: 0.5
      joint_15: 0.4
  arm_motion:  # hold until 3 s, lift 5 cm by 4 s, hold, put back by 7 s
    times: [0.0, 3.0, 4.0, 6.0, 7.0]
    offsets: [[0, 0, 0], [0, 0, 0], [0, 0, 0.05], [0, 0, 0.05], [0, 0, 0]]
  # The forces are judged once lifted (4-6 s), where they balance gravity alone: before
  # the lift the table carries part of the weight.
  metrics:
    convergence_time: 4.0
    hold_start: 1.5
    lift_end: 6.0
    lift_height: 0.05
  object_params: {mass: 0.3, com: [0.0408, 0.0, 0.0], finger_friction: 0.9}
  # Planned at grasp time (the paper's way); replanned only if the contacts move by 2 cm.
  # min_force 3 sigma: a finger's true normal force stays positive under a 3-sigma reading
  # error (at 0.5 N a finger let go in the load change of the lift: docs/results.md, "The
  # closed loop: the minimum force").
  planner: {sigma: 0.5, min_force: 1.5, max_force: 10.0, replan_distance: 0.02, replan_angle: 0.5}
  # A stiff hand, a documented deviation from the real hand's p <= 3 N*m/rad: with the
  # real hand's gains the wrench turns in the hand at the lift (docs/results.md, "The
  # closed loop: the hand's gains (wrench)"). The admittance stiffness K scales with it.
  hand_gains: {p: 50.0, d: 0.5}
  admittance: {closing_force: 1.0, stiffness: 500.0}

sphere_pinch:
  description: >-
    2-finger pinch (thumb and index) of a 0.082 kg sphere, held still (paper Fig. 11).
  plant_config: *fast_plant
  object: sphere
  directives:
  - add_directives: {file: package://geodex_models/directives/fr3_allegro_table.dmd.yaml}
  - add_directives: {file: package://geodex_models/directives/objects/sphere.dmd.yaml}
  duration: 5.0
  grasp:
    fingers: [thumb, index]
    # At the equator (3 cm above the table), across the sphere along y.
    contact_points: [[0, -0.03, 0], [0, 0.03, 0]]
    contact_normals: [[0, 1, 0], [0, -1, 0]]
    hand_alignment: 1.5
    nominal_positions: &grasp_nominal
      fr3_joint2: 0.5
      fr3_joint4: -1.9
      fr3_joint6: 2.4
      joint_1: 0.6
      joint_2: 0.5
      joint_5: 1.4
      joint_6: 1.5
      joint_7: 1.2
      joint_9: 1.4
      joint_10: 1.5
      joint_11: 1.2
      joint_12: 1.3
      joint_13: 0.6
      joint_14: 0.5
      joint_15: 0.4
  # "Forces converge; object still": a pinched sphere may roll about the pinch axis, so
  # only its displacement in the hand is judged.
  metrics: {convergence_time: 2.0, hold_start: 1.0, lift_end: 5.0, lift_height: 0.0,
            max_rotation: null, max_displacement: 0.002}
  object_params: {mass: 0.082, com: [0, 0, 0], finger_friction: 0.8}
  planner: {sigma: 0.5, min_force: 0.5, max_force: 10.0, replan_distance: 0.005, replan_angle: 0.2}
  # The stiff hand of wrench_grasp: at the model's p 3 the sphere moved 4.9 mm in the hand.
  hand_gains: {p: 50.0, d: 0.5}
  admittance: {closing_force: 1.0, stiffness: 500.0}

cylinder_grasp:
  description: >-
    4-finger grasp of a 0.36 kg cylinder (diameter 0.11 m), hold and lift 5 cm (paper Fig. 13).
  plant_config: *fast_plant
  object: cylinder
  directives:
  - add_directives: {file: package://geodex_models/directives/fr3_allegro_table.dmd.yaml}
  - add_directives: {file: package://geodex_models/directives/objects/cylinder.dmd.yaml}
  duration: 8.0
  grasp:
    fingers: [thumb, index, middle, ring]
    # At mid-height (6 cm above the table): the thumb at -y, the fingers around +y, 37 deg
    # apart (the fingers' 43.5 mm spacing at the fingertip centres' radius of 67 mm).
    contact_points: [[0, -0.055, 0], [-0.0331, 0.0439, 0], [0, 0.055, 0], [0.0331, 0.0439, 0]]
    contact_normals: [[0, 1, 0], [0.602, -0.799, 0], [0, -1, 0], [-0.602, -0.799, 0]]
    pad_alignment: 0.8  # the hand's span needs the fingertips to meet the can at an angle
    hand_alignment: 2.0
    nominal_positions: *grasp_nominal
  arm_motion:
    times: [0.0, 3.0, 4.0, 6.0, 7.0]
    offsets: [[0, 0, 0], [0, 0, 0], [0, 0, 0.05], [0, 0, 0.05], [0, 0, 0]]
  # The forces judged once lifted (4-6 s), as for the wrench.
  metrics: {convergence_time: 4.0, hold_start: 1.5, lift_end: 6.0, lift_height: 0.05}
  object_params: {mass: 0.36, com: [0, 0, 0], finger_friction: 0.8}
  # min_force 1 N: at 1.5 N (the wrench's 3 sigma) the estimate's normal error stayed
  # larger and the can turned over 1 deg in the hand; at 1 N it held (docs/results.md,
  # "The closed loop: the minimum force").
  planner: {sigma: 0.5, min_force: 1.0, max_force: 10.0, replan_distance: 0.005, replan_angle: 0.2}
  # The stiff hand of wrench_grasp: at the model's p 3 the can turned 6.5 deg at the lift.
  hand_gains: {p: 50.0, d: 0.5}
  admittance: {closing_force: 1.0, stiffness: 500.0}

cube_pivot:
  description: >-
    2-finger pivot of a 0.15 kg, 8 cm cube about its vertical edge on the table, yaw 58 -> 30 deg
    (paper Fig. 9, 14, 16).
  plant_config: *fast_plant
  object: cube
  directives:
  - add_directives: {file: package://geodex_models/directives/fr3_allegro_table.dmd.yaml}
  - add_directives: {file: package://geodex_models/directives/objects/cube.dmd.yaml}
  duration: 10.0
  grasp:
    fingers: [thumb, index]
    # Across the cube on its -y and +y faces (O at the cube's centre), 5 cm above the table.
    contact_points: [[0, -0.04, 0.01], [0, 0.04, 0.01]]
    contact_normals: [[0, 1, 0], [0, -1, 0]]
    # Pads within 17 deg of the faces; at 0.8 rad the index wraps round and its phalanges
    # shove the cube. The hand points at least about 18 deg down from horizontal: on its
    # side (hand_alignment 3), the index runs along the +y face, and the part of the turn
    # the fingers do swings that face into its middle and distal links.
    pad_alignment: 0.3
    hand_alignment: 1.25
    nominal_positions: *grasp_nominal
  # About the vertical edge at the cube's (+x, +y) corner; the hand's base turns 2/3 of the
  # way (the paper's precomputed path), the fingers the rest (by inverse kinematics with the
  # links kept 2 mm clear of the cube; this grasp also allows 0.5-0.7).
  pivot:
    axis: [0, 0, 1]
    point: [0.04, 0.04, -0.04]
    start_angle: 58.0
    end_angle: 30.0
    times: [2.0, 8.0]
    arm_fraction: 0.67
    extrinsic_points: [[0.04, 0.04, -0.04], [-0.04, 0.04, -0.04], [-0.04, -0.04, -0.04],
                       [0.04, -0.04, -0.04]]
    # The angle loop through the fingers' forces (PivotTracker): the plan holds the cube at
    # the reference, this turns it there. With the real hand's soft PD the fingers' position
    # reference alone lags the turn under the table's friction (docs/notes/tuning.md).
    # 5 N*m/rad: 1 deg of error asks the thumb for about 0.8 N; 2.5 and 10 track as well.
    tracking: {gain: 5.0, damping: 0.5, max_force: 1.0}
  # Judged by the angle's tracking (the paper's criterion); the pivot's slip is reported.
  metrics: {convergence_time: 2.0, hold_start: 2.0, lift_end: 10.0, max_angle_rms: 2.0,
            max_pivot_slip: null}
  object_params: {mass: 0.15, com: [0, 0, 0], finger_friction: 0.8, extrinsic_friction: 0.6}
  estimator: {method: extrinsic_qp}
  # The table's four contacts carry at least 0.3 N each (1.2 N of the 1.47 N weight): left
  # free, the minimum-normal-force plan put 59% of the weight on the fingers' friction, and
  # with the real hand's gains their feed-forward lifted the cube 1.2 cm off its pivot.
  planner: {sigma: 0.5, min_force: 1.5, max_force: 10.0, extrinsic_min_force: 0.3}
  # The real hand: the stock Allegro's p (0.5-1.25 N*m/rad), the model's own d; the
  # admittance stiffness K = 10 p, as in the gains sweep (docs/notes/tuning.md), and the
  # closing force scaled with it (a closing speed closing_force / K of 0.02, as at p 50): at
  # 10 N the fingers slammed into the cube and a grasp could slip through its turn.
  hand_gains: {p: 0.5, d: 0.1}
  admittance: {closing_force: 0.1, stiffness: 5.0}

screwdriver_pivot:
  description: >-
    2-finger pivot of a 0.3 kg screwdriver about its tip on the table, lifting the handle
    8 -> 25 deg (paper Fig. 15, 17).
  object: screwdriver
  directives:
  - add_directives: {file: package://geodex_models/directives/fr3_allegro_table.dmd.yaml}
  - add_directives: {file: package://geodex_models/directives/objects/screwdriver_pivot.dmd.yaml}
  # The fine skin: a 2-finger pinch of the leaning handle needs the pressure patches'
  # torsional friction about the pinch axis, which point contact lacks (with the fast
  # model the screwdriver turned 13 deg in the pinch within 0.5 s and fell). The
  # multipoint skin has it too, at a fraction of the cost but not real time
  # (--set fingertip_contact.model=multipoint --set plant_config.time_step=0.002;
  # docs/notes/simulation_speed.md).
  fingertip_contact: {model: hydroelastic}
  duration: 9.0
  grasp:
    fingers: [thumb, index]
    # Across the handle (radius 0.016 m; O on the shaft's axis at the tip, x along it), at
    # its sides 33 mm beyond the COM (x_O = 0.167), so that the tip carries part of the
    # weight: at the COM the plan has no room for the tip's friction.
    contact_points: [[0.20, -0.016, 0.0], [0.20, 0.016, 0.0]]
    contact_normals: [[0, 1, 0], [0, -1, 0]]
    squeeze: 0.002  # held from the first instant: lying free it would fall onto its handle
    pad_alignment: 0.8
    hand_alignment: 1.5
    # The arm turned a little toward the handle: from the others' nominal the IK lands on
    # an arm folded into itself (links 1 and 3 overlapping).
    nominal_positions: {<<: *grasp_nominal, fr3_joint1: -0.3}
  # The hand's base carries the handle along the whole arc about the tip (the fingers
  # hold); the inverse kinematics found no finger motion for a 2/3 share here.
  pivot:
    axis: [1, 0, 0]
    point: [0.0, 0.0, -0.004]
    start_angle: 8.0
    end_angle: 25.0
    times: [2.0, 7.0]
    arm_fraction: 1.0
    extrinsic_points: [[0.0, 0.0, -0.004]]
  metrics: {convergence_time: 2.0, hold_start: 2.0, lift_end: 9.0, max_angle_rms: 7.0,
            max_pivot_slip: 0.01}
  object_params: {mass: 0.3, com: [0.1674, 0, 0], finger_friction: 0.6, extrinsic_friction: 0.6}
  estimator: {method: extrinsic_qp}
  # The paper's 1 sigma ellipsoid. A 90% one (--set planner.confidence=0.9) rescues the
  # raw baseline too (docs/results.md, "The pivots: screwdriver trials"), so the comparison
  # keeps the paper's.
  planner: {sigma: 0.5, min_force: 1.0, max_force: 10.0}
  hand_gains: {p: 50.0, d: 0.5}
  admittance: {closing_force: 10.0, stiffness: 500.0}

fixed_hand_grasp:
  description: >-
    The hand alone, welded pointing down over the table (no arm): a 3-finger grasp holds a
    0.082 kg sphere in the air (its centre 15.5 cm above the table), against gravity.
  plant_config: *fast_plant
  object: sphere
  robot: {arm: null}
  directives:
  - add_directives: {file: package://geodex_models/directives/allegro_fixed_table.dmd.yaml}
  - add_directives: {file: package://geodex_models/directives/objects/sphere_in_hand.dmd.yaml}
  duration: 5.0
  grasp:
    fingers: [thumb, index, middle]
    # A tripod in front of the palm (the thumb reaches no lower than about 11 cm below the
    # palm): the thumb on top, along the axis (0.29, 0, 0.96) tilted toward the palmar
    # side, the index and middle fingertips below, 25 deg either side of the axis.
    contact_points: [[0.0087, 0.0, 0.0287], [-0.0079, -0.0127, -0.026], [-0.0079, 0.0127, -0.026]]
    contact_normals: [[-0.289, 0.0, -0.957], [0.262, 0.423, 0.868], [0.262, -0.423, 0.868]]
    # Pads within 46 deg of the normals: at 0.5 rad the thumb, at the edge of its reach,
    # missed by a fraction of a millimetre on many of the trials' 1 mm contact shifts.
    pad_alignment: 0.8
    nominal_positions:
      joint_1: 0.6
      joint_2: 0.5
      joint_5: 0.6
      joint_6: 0.5
      joint_9: 1.4
      joint_10: 1.5
      joint_11: 1.2
      joint_12: 1.3
      joint_13: 0.6
      joint_14: 0.5
      joint_15: 0.4
  # No lift (nothing moves the hand): the sphere is judged still in the hand from 1 s on.
  # The index and middle fingertips below cradle it: the hand's position reference alone
  # holds it too (feedback none succeeds); a grasp whose fingertips stop short drops it.
  metrics: {convergence_time: 2.0, hold_start: 1.0, lift_end: 5.0, lift_height: 0.0,
            max_rotation: null, max_displacement: 0.002}
  object_params: {mass: 0.082, com: [0, 0, 0], finger_friction: 0.8}
  planner: {sigma: 0.5, min_force: 0.5, max_force: 10.0, replan_distance: 0.005, replan_angle: 0.2}
  hand_gains: {p: 50.0, d: 0.5}
  admittance: {closing_force: 1.0, stiffness: 500.0}
