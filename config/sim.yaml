# Parameters of the sim node (scripts/sim, segue.ros.sim_node.SimNodeConfig; docs/ros_api.md,
# section sim). The defaults live in SimNodeConfig and the configs it nests (~sim: SimConfig with
# lidar, camera, robot, frames; ~navigation: NavigationConfig with planner); set here only what
# differs from them. The world and the real-time cap come from launch arguments. An unknown name
# is an error that lists the valid ones.

# Time starts once the mappers and the explorer are listening (nothing is missed while nodes
# come up; /clock stays at 0 until then).
wait_for_subscribers: [velodyne_points, camera/rgb/image_raw, move_base/status]

# The built-in move_base plans for a disc; the Jackal is a 0.508 x 0.430 m box (circumscribed
# radius 0.333 m). With the simulator's defaults (lethal radius 0.25 m, 0.6 m lookahead) the
# robot cuts corners and wedges against thin obstacles such as the embedded bedroom's open door
# leaf; the in-process episode runner (segue.episode) uses these values for the same reason.
navigation:
  lookahead_m: 0.3
  planner:
    robot_radius_m: 0.33
