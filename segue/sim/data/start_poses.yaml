# Default robot start poses of the shared worlds, keyed by world name (the .world file's stem,
# World.name). Every method starts here (as in the paper, one start per world). `load_world` sets
# a world's `spawn_pose` from this table when its name is listed; `SimConfig.start_pose`
# overrides it. Each pose lies in open space: `clearance_m` is the distance from the robot's
# centre to the nearest obstacle of the 0.05-0.60 m slice (the collision model's), well above
# the Jackal's 0.33 m circumscribed radius plus the VLP-16's 0.4 m minimum range, so the robot
# can turn on the spot and its first scan sees everything around it
# (test_sim_start_poses.py checks both).
#
#   name: {pose: [x_m, y_m, yaw_rad], clearance_m: ..., where: ...}
small_house:
  pose: [1.0, 2.5, 0.0]
  clearance_m: 1.35
  where: central living room, between the L-shaped sofa (south) and the dining table (north-east)
bookstore:
  pose: [0.0, -0.5, 0.0]
  clearance_m: 1.03
  where: central aisle, south of the two middle book shelves
