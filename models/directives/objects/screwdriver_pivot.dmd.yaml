# The screwdriver of screwdriver.dmd.yaml at the start of its pivot: shaft along +y, its
# tip (the shaft's end, radius 0.004 m) on the table top (z = 0), the handle raised 8 deg
# (its near end 5 mm above the table). Lying free, it would fall back onto its handle:
# the grasp holds it there.
directives:
- add_model:
    name: screwdriver
    file: package://geodex_models/objects/screwdriver.sdf
    default_free_body_pose:
      screwdriver:
        base_frame: world
        translation: [0.55, -0.198, 0.00396]
        rotation: !Rpy { deg: [0.0, -8.0, 90.0] }
