# move_base for the Jackal when segue's occupancy grid is the map (jackal.launch, move_base:=true).
# Loaded into move_base's private namespace. Global planning on segue's grid (topic map, unknown
# space plannable as in exploration), local obstacles from the VLP-16. Values follow
# jackal_navigation's params (footprint, speeds, DWA); untested on this machine (no move_base).
base_global_planner: navfn/NavfnROS
base_local_planner: dwa_local_planner/DWAPlannerROS
controller_frequency: 10.0
planner_frequency: 0.0            # plan once per goal, replan when blocked
planner_patience: 5.0
controller_patience: 10.0
oscillation_timeout: 15.0
oscillation_distance: 0.2
recovery_behavior_enabled: true
clearing_rotation_allowed: true
NavfnROS:
  allow_unknown: true
  default_tolerance: 0.2
DWAPlannerROS:
  max_vel_x: 0.5
  min_vel_x: 0.0
  max_vel_y: 0.0
  min_vel_y: 0.0
  max_vel_trans: 0.5
  min_vel_trans: 0.1
  max_vel_theta: 1.0
  min_vel_theta: 0.3
  acc_lim_x: 1.0
  acc_lim_theta: 3.0
  acc_lim_y: 0.0
  xy_goal_tolerance: 0.25
  yaw_goal_tolerance: 0.25
  holonomic_robot: false
footprint: [[-0.254, -0.215], [-0.254, 0.215], [0.254, 0.215], [0.254, -0.215]]
global_costmap:
  global_frame: map
  robot_base_frame: base_link
  update_frequency: 2.0
  publish_frequency: 1.0
  rolling_window: false
  track_unknown_space: true
  footprint: [[-0.254, -0.215], [-0.254, 0.215], [0.254, 0.215], [0.254, -0.215]]
  plugins:
    - {name: static_layer, type: "costmap_2d::StaticLayer"}
    - {name: inflation_layer, type: "costmap_2d::InflationLayer"}
  static_layer: {map_topic: map, subscribe_to_updates: false, track_unknown_space: true,
                 unknown_cost_value: -1, lethal_cost_threshold: 65}
  inflation_layer: {inflation_radius: 0.55, cost_scaling_factor: 5.0}
local_costmap:
  global_frame: odom
  robot_base_frame: base_link
  update_frequency: 5.0
  publish_frequency: 2.0
  rolling_window: true
  width: 6.0
  height: 6.0
  resolution: 0.05
  footprint: [[-0.254, -0.215], [-0.254, 0.215], [0.254, 0.215], [0.254, -0.215]]
  plugins:
    - {name: obstacle_layer, type: "costmap_2d::ObstacleLayer"}
    - {name: inflation_layer, type: "costmap_2d::InflationLayer"}
  obstacle_layer:
    observation_sources: lidar
    lidar: {data_type: PointCloud2, topic: velodyne_points, marking: true, clearing: true,
            min_obstacle_height: 0.1, max_obstacle_height: 1.8, obstacle_range: 5.0,
            raytrace_range: 6.0}
  inflation_layer: {inflation_radius: 0.55, cost_scaling_factor: 5.0}
