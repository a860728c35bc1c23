# Parameters of the sim node (scripts/sim, segue.ros.sim_node.SimNodeConfig; docs/ros_api.md,
# section sim). The defaults live in SimNodeConfig and the configs it nests (~sim: SimConfig with
# lidar, camera, robot, frames; ~navigation: NavigationConfig with planner); set here only what
# differs from them. The world and the real-time cap come from launch arguments. An unknown name
# is an error that lists the valid ones.

# Time starts once the mappers and the explorer are listening (nothing is missed while nodes
# come up; /clock stays at 0 until then).
wait_for_subscribers: [velodyne_points, camera/rgb/image_raw, move_base/status]

# Navigation: NavigationConfig's defaults, the same as segue.episode's (the Jackal's
# circumscribed radius 0.333 m, 0.3 m lookahead); nothing to set here.

# Each camera frame waits until the semantic mapper has handled the one before (its
# ~frame_done stamps), so that no frame is dropped as "busy" whatever the machine's speed: the
# simulator waits, as segue.episode fuses every frame.
wait_for_frame_done: semantic_mapper/frame_done
