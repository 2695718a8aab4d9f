# The sphere of sphere.dmd.yaml in the air, its centre 15.5 cm above the table top (z = 0),
# between the fingers of the hand of allegro_fixed_table.dmd.yaml (hand_root at
# (0.6, 0, 0.27), pointing down): in front of its palm, where the thumb from above and the
# index and middle fingertips from below can meet it. A free body: only the grasp holds it
# up.
directives:
- add_model:
    name: sphere
    file: package://geodex_models/objects/sphere.sdf
    default_free_body_pose:
      sphere:
        base_frame: world
        translation: [0.70, -0.02, 0.155]
        rotation: !Rpy { deg: [0.0, 0.0, 0.0] }
