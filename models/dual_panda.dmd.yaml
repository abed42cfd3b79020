# Two Franka Pandas on a table holding a tray (the paper's dual-arm set-up). The cup is added by
# pmaf_drake.scene.add_dual_panda_scene: cup.sdf (eight contact points) or cup_hydroelastic.sdf,
# as the scenario's simulation.cup_contact says.
# Bases: the authors' DQ base poses; joints: the scenes' start values (docs/authors-code.md, "Set-up").
# The tray pose below is the start pose rounded; pmaf_drake.scene.add_dual_panda_scene
# recomputes it exactly from the arms' forward kinematics and adds the two weld constraints.
directives:
- add_model:
    name: table
    file: package://pmaf_drake_models/table.sdf
- add_weld:
    parent: world
    child: table::table_top
- add_model:
    name: left_panda
    file: package://pmaf_drake_models/panda/panda.sdf
    default_joint_positions:
      panda_joint1: [1.387537]
      panda_joint2: [1.308997]
      panda_joint3: [-1.570796]
      panda_joint4: [-0.610865]
      panda_joint5: [0.0]
      panda_joint6: [2.530727]
      panda_joint7: [1.308997]
- add_weld:
    parent: world
    child: left_panda::panda_link0
    X_PC:
      translation: [-0.035, -0.75, 0.07]
      rotation: !Rpy { deg: [0.0, 0.0, 90.0] }
- add_model:
    name: right_panda
    file: package://pmaf_drake_models/panda/panda.sdf
    default_joint_positions:
      panda_joint1: [-1.404990]
      panda_joint2: [1.308997]
      panda_joint3: [1.570796]
      panda_joint4: [-0.610865]
      panda_joint5: [0.0]
      panda_joint6: [2.530727]
      panda_joint7: [-1.308997]
- add_weld:
    parent: world
    child: right_panda::panda_link0
    X_PC:
      translation: [-0.035, 0.75, 0.07]
      rotation: !Rpy { deg: [0.0, 0.0, -90.0] }
- add_model:
    name: tray
    file: package://pmaf_drake_models/tray.sdf
    default_free_body_pose:
      tray:
        translation: [-0.757, 0.0063, 0.6185]
        rotation: !Rpy { deg: [0.0, 0.0, 91.26] }
# Collision filters across models (self-collision inside each arm is filtered in panda.sdf).
# The first links' capsules reach into the table top under the bases.
- add_collision_filter_group:
    name: table_and_bases
    members:
    - table::table_top
    - left_panda::panda_link0
    - left_panda::panda_link1
    - right_panda::panda_link0
    - right_panda::panda_link1
    ignored_collision_filter_groups: [table_and_bases]
# The tray is welded to the hands; hand, fingers and wrist never push on it through contact.
- add_collision_filter_group:
    name: grippers_and_tray
    members:
    - tray::tray
    - left_panda::panda_link6
    - left_panda::panda_link7
    - left_panda::panda_link8
    - left_panda::panda_hand
    - left_panda::panda_ee
    - left_panda::panda_leftfinger
    - left_panda::panda_rightfinger
    - right_panda::panda_link6
    - right_panda::panda_link7
    - right_panda::panda_link8
    - right_panda::panda_hand
    - right_panda::panda_ee
    - right_panda::panda_leftfinger
    - right_panda::panda_rightfinger
    ignored_collision_filter_groups: [grippers_and_tray]
