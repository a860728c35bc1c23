# navigation's move_base for a Clearpath Jackal (0.508 x 0.430 m, diff drive) with a VLP-16,
# driving on segue's occupancy grid or an external SLAM's (topic map, latched, with map_updates).
# Loaded into move_base's private namespace by jackal.launch (move_base:=true) and
# sim_explore.launch (serve_move_base:=false). docs/move_base.md: how to get move_base on Noetic,
# the interfaces it needs, and how this file was checked against the simulator.
#
# Tested against segue's simulator (embedded apartment, 5 goals through doorways): the previous
# version of this file reached 4/5 and 3/5 (DWA oscillated at doorways, one "Robot is
# oscillating" ABORTED); with the local costmap's inflation at 0.35 m and cost scaling 10, and no
# other change, 5/5 in 4-20 s each. The DWA and navfn values below are those of that run (most
# of them the planners' own defaults, now written out so that each is explained). New since that
# run, and not yet driven with a real move_base (it is not in Debian, so not on the development
# machine): the global costmap's obstacle layer on the VLP-16, subscribe_to_updates (the
# occupancy mapper now publishes map_updates), and the explicit recovery list (the defaults'
# ClearCostmapRecovery clears a layer named "obstacles", which this file does not have).

# --- move_base itself -------------------------------------------------------------------------
base_global_planner: navfn/NavfnROS               # Dijkstra on the global costmap (navfn)
base_local_planner: dwa_local_planner/DWAPlannerROS  # samples (v, w), scores rollouts
controller_frequency: 10.0   # [Hz] local planner rate: the VLP-16's 10 Hz; the sim steps 20 Hz
planner_frequency: 0.0       # [Hz] 0 = plan once per goal and again when the local planner is
                             # stuck (exploration goals are near; the map changes under them)
planner_patience: 5.0        # [s] without a valid global plan before recovery behaviours
controller_patience: 10.0    # [s] without valid velocity commands before recovery behaviours
max_planning_retries: -1     # -1: retry until planner_patience runs out
oscillation_timeout: 15.0    # [s] moving less than oscillation_distance this long = oscillating
oscillation_distance: 0.2    # [m] (with the inflation below DWA no longer dithers at doorways)
shutdown_costmaps: false     # keep the costmaps running between goals (explorer goals follow
                             # each other)
recovery_behavior_enabled: true
clearing_rotation_allowed: true  # the Jackal turns on the spot (diff drive)
conservative_reset_dist: 3.0     # [m] legacy name of conservative_reset's reset_distance
# Recovery, in order, when planning or control fails: clear obstacles farther than 3 m, turn
# on the spot (a full VLP-16 view refills the local costmap), clear everything farther than
# 2 x the circumscribed radius, then give up (ABORTED; the explorer blacklists the goal).
# layer_names must name this file's obstacle layer: ClearCostmapRecovery's default
# ("obstacles") would clear nothing here.
recovery_behaviors:
  - {name: conservative_reset, type: clear_costmap_recovery/ClearCostmapRecovery}
  - {name: rotate_recovery, type: rotate_recovery/RotateRecovery}
  - {name: aggressive_reset, type: clear_costmap_recovery/ClearCostmapRecovery}
conservative_reset: {reset_distance: 3.0, layer_names: [obstacle_layer]}
aggressive_reset: {reset_distance: 0.67, layer_names: [obstacle_layer]}  # 2 x 0.333 m

# The Jackal's footprint [m, base_link]: its 0.508 x 0.430 m chassis (inscribed radius 0.215 m,
# circumscribed 0.333 m); both costmaps read it from here (move_base's namespace).
footprint: [[-0.254, -0.215], [-0.254, 0.215], [0.254, 0.215], [0.254, -0.215]]
footprint_padding: 0.0       # [m] the chassis box above is the collision outline

# --- global planner -------------------------------------------------------------------------
NavfnROS:
  allow_unknown: true        # plan through unknown cells: exploration goals border them
  default_tolerance: 0.2     # [m] an unreachable goal cell is replaced by a free one this near
  visualize_potential: false  # no potential point cloud (CPU)
  planner_window_x: 0.0      # [m] 0: the whole costmap
  planner_window_y: 0.0      # 0: the whole costmap

# --- local planner (DWA) ----------------------------------------------------------------------
DWAPlannerROS:
  # velocities and accelerations: Clearpath's jackal_navigation values, capped at 0.5 m/s
  max_vel_x: 0.5             # [m/s] forward
  min_vel_x: 0.0             # [m/s] no reversing (the VLP-16 sees behind, the costmap less so)
  max_vel_y: 0.0             # [m/s] non-holonomic
  min_vel_y: 0.0             # [m/s] non-holonomic
  max_vel_trans: 0.5         # [m/s]
  min_vel_trans: 0.1         # [m/s] below this a command counts as standing still
  max_vel_theta: 1.0         # [rad/s]
  min_vel_theta: 0.3         # [rad/s] the smallest turn rate that overcomes skid-steer friction
  acc_lim_x: 1.0             # [m/s^2]
  acc_lim_y: 0.0             # [m/s^2] non-holonomic
  acc_lim_theta: 3.0         # [rad/s^2]
  holonomic_robot: false     # diff drive
  # goal tolerances: the explorer's view poses need no finer placement
  xy_goal_tolerance: 0.25    # [m]
  yaw_goal_tolerance: 0.25   # [rad]
  latch_xy_goal_tolerance: false  # turn to the goal yaw without leaving the xy tolerance
  # forward simulation (the planner's defaults)
  sim_time: 1.7              # [s] rollout length: 0.85 m at full speed, inside the 3 m window
  sim_granularity: 0.025     # [m] collision-check step along a rollout
  vx_samples: 3              # forward velocities sampled
  vy_samples: 1              # non-holonomic: vy = 0 only
  vth_samples: 20            # turn rates sampled
  controller_frequency: 10.0 # [Hz] as move_base's
  # scoring (the planner's defaults): follow the global path, approach the goal, keep off
  # inflated cells
  path_distance_bias: 32.0   # weight of staying on the global path
  goal_distance_bias: 24.0   # weight of approaching the local goal
  occdist_scale: 0.01        # weight of avoiding inflated cost
  forward_point_distance: 0.325  # [m] point ahead of the robot scored against the path
  stop_time_buffer: 0.2      # [s] stop this long before a collision
  scaling_speed: 0.25        # [m/s] the footprint grows with speed above this ...
  max_scaling_factor: 0.2    # ... by at most 20 %
  oscillation_reset_dist: 0.05   # [m] travelled before oscillation flags reset
  prune_plan: true           # drop the global path behind the robot
  publish_traj_pc: false     # no debug clouds (CPU)
  publish_cost_grid_pc: false  # no debug clouds (CPU)

# --- global costmap: the map (segue's or the SLAM's) and the VLP-16 ---------------------------
global_costmap:
  global_frame: map          # launch argument map_frame
  robot_base_frame: base_link  # launch argument base_frame
  update_frequency: 2.0      # [Hz]; with map_updates only the changed window is copied
  publish_frequency: 1.0     # [Hz] the costmap for rviz
  transform_tolerance: 0.5   # [s] tf may lag this much (sim time runs up to 3x real time)
  rolling_window: false      # as large as the map; grows with it
  track_unknown_space: true  # unknown stays unknown (navfn allow_unknown plans through it)
  plugins:
    - {name: static_layer, type: "costmap_2d::StaticLayer"}
    - {name: obstacle_layer, type: "costmap_2d::ObstacleLayer"}
    - {name: inflation_layer, type: "costmap_2d::InflationLayer"}
  static_layer:
    map_topic: map                 # segue's occupancy mapper, or the SLAM (mapping:=external)
    subscribe_to_updates: true     # map_updates (map_msgs/OccupancyGridUpdate) between full maps
    track_unknown_space: true      # -1 cells stay unknown (not free)
    use_maximum: false             # the map overwrites, it is the lowest layer
    unknown_cost_value: -1         # OccupancyGrid's -1 = unknown
    lethal_cost_threshold: 65      # segue's occupied threshold (occupancy mapper publishes 0/100)
    trinary_costmap: true          # free / lethal / unknown, as the map is
  obstacle_layer:                  # obstacles not yet in the map (people, doors that moved)
    observation_sources: lidar     # one source: the VLP-16 (below)
    track_unknown_space: true      # keep the static layer's unknowns
    combination_method: 1          # maximum with the static layer below it
    lidar:
      data_type: PointCloud2       # the VLP-16's cloud
      topic: velodyne_points       # remapped to lidar_topic by jackal.launch
      sensor_frame: ""             # "": the cloud's own frame (velodyne)
      marking: true                # returns mark obstacles
      clearing: true               # rays to them clear the cells between
      min_obstacle_height: 0.10    # [m, global frame] the floor's noise lies below
      max_obstacle_height: 1.80    # [m] the occupancy mapper's band: table tops block
      obstacle_range: 5.0          # [m] mark obstacles up to here
      raytrace_range: 6.0          # [m] clear free space up to here
      expected_update_rate: 0.5    # [s] a VLP-16 revolution is 0.1 s; warn past 0.5 s
      observation_persistence: 0.0 # [s] only the latest cloud
      inf_is_valid: false          # a cloud has no inf ranges
  inflation_layer:
    inflation_radius: 0.55         # [m] navfn keeps away from walls: paths through doorway
                                   # middles (0.215 m inscribed + 0.33 m of falling cost)
    cost_scaling_factor: 5.0       # [1/m] exp(-5 (d - 0.215)) cost decay

# --- local costmap: a rolling window on the VLP-16 --------------------------------------------
local_costmap:
  global_frame: odom               # launch argument odom_frame: smooth, no SLAM jumps
  robot_base_frame: base_link      # launch argument base_frame
  update_frequency: 5.0            # [Hz]
  publish_frequency: 2.0           # [Hz]
  transform_tolerance: 0.5         # [s]
  rolling_window: true             # a window centred on the robot
  width: 6.0                       # [m] covers a rollout (0.85 m) and the raytrace range
  height: 6.0                      # [m]
  resolution: 0.05                 # [m] the occupancy grid's cell
  track_unknown_space: false       # unseen = free locally (the global costmap keeps unknowns)
  plugins:
    - {name: obstacle_layer, type: "costmap_2d::ObstacleLayer"}
    - {name: inflation_layer, type: "costmap_2d::InflationLayer"}
  obstacle_layer:
    observation_sources: lidar     # the VLP-16, as in the global costmap
    lidar:
      data_type: PointCloud2       # as the global costmap's source
      topic: velodyne_points       # remapped to lidar_topic by jackal.launch
      sensor_frame: ""             # the cloud's own frame
      marking: true                # returns mark obstacles
      clearing: true               # rays clear the cells before them
      min_obstacle_height: 0.10    # [m, odom frame]
      max_obstacle_height: 1.80    # [m]
      obstacle_range: 5.0          # [m]
      raytrace_range: 6.0          # [m] clears the whole 6 m window from its centre
      expected_update_rate: 0.5    # [s]
      observation_persistence: 0.0 # [s] only the latest cloud
      inf_is_valid: false          # a cloud has no inf ranges
  inflation_layer:
    # The doorway fix: the previous 0.55 m / 5 filled a 0.8 m doorway with cost from both
    # jambs, so every DWA rollout through it scored as near-collision and the robot dithered
    # in front of it. 0.35 m (0.215 m inscribed + 0.135 m) with a steep decay (10 / m) leaves
    # the doorway's middle cheap; 5/5 goals reached instead of 4/5 and 3/5.
    inflation_radius: 0.35         # [m]
    cost_scaling_factor: 10.0      # [1/m]
