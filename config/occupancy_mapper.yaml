# Parameters of the occupancy mapper (nodelet segue/occupancy_mapper, node occupancy_mapper_node),
# for a Clearpath Jackal with a VLP-16. Load into the node's private namespace:
#   <rosparam command="load" file="$(find segue)/config/occupancy_mapper.yaml"/>
# Every value here equals the built-in default (OccupancyMapperRosParams / OccupancyMapperConfig);
# an unknown name is an error. docs/ros_api.md (section occupancy_mapper) documents each one.

# --- ROS shell -------------------------------------------------------------------------------
map_frame: map              # frame of the grid and the OctoMap
body_frame: base_link       # frame of the body box ("" = the cloud's own frame)
ground_frame: base_footprint  # its z in map_frame is z 0 of the obstacle band and clear_max_z_m
                            # below (immune to a 3D SLAM's z drift); "" = absolute map z
crop_body: true             # drop points inside the robot's body box
body_min_m: [-0.35, -0.30, -0.10]   # body box corner [m, body_frame] (Jackal: 0.51 x 0.43 m)
body_max_m: [0.35, 0.30, 0.60]      # includes the sensor mast
voxel_leaf_m: 0.0           # PCL VoxelGrid leaf [m] before mapping; 0 = off (try 0.05..0.1 with octomap)
cloud_queue_size: 5         # clouds waiting for their map transform before being dropped
tf_tolerance_s: 0.0         # tf2 MessageFilter tolerance [s]
map_min_period_s: 0.2       # at most one map or map_updates message per period [s]; 0 = every change
map_full_period_s: 1.0      # at most one full map per period [s] while cells change; map_updates between
publish_map_updates: true   # map_updates (map_msgs/OccupancyGridUpdate): the changed window
publish_markers: true       # OctoMap voxels on occupied_voxels (octomap backend, only when subscribed)
markers_period_s: 1.0       # at most one marker array per period [s]
octomap_path: segue_octomap.bt   # default file of ~save_octomap (relative to ROS_HOME)

# --- Mapping (segue::OccupancyMapperConfig) ---------------------------------------------------
backend: columns            # columns (voxel columns projected: the paper's grid) | grid2d (2D fast path) | octomap
resolution_m: 0.05          # grid cell edge [m]
octomap_resolution_m: 0.05  # voxel edge [m] (octomap backend)
column_bin_height_m: 0.05   # height of a column's voxel [m] (columns backend)
min_range_m: 0.0            # nearer points are dropped [m]
max_range_m: 30.0           # rays are cut here: free space up to it, no obstacle [m] (VLP-16 indoors)
obstacle_min_z_m: 0.10      # map z of the obstacle band's bottom: below = floor, clears only [m]
obstacle_max_z_m: 1.80      # map z of the band's top: above = ceiling/overhang [m]
clear_rays_above_band: true  # columns, grid2d: rays to points above the band clear up to where they leave it
clear_max_z_m: .inf         # columns, grid2d: rays clear cells only where they are at most this high [m];
                            # .inf = the paper's projection, 0.45 = low-beam clearing (mapping.launch arg)
prob_hit: 0.7               # occupancy probability of a hit
prob_miss: 0.4              # occupancy probability of a miss
clamp_min_prob: 0.12        # log-odds clamping bounds
clamp_max_prob: 0.97
occupied_prob: 0.5          # occupied (100) at or above, free (0) below
grow_margin_m: 5.0          # the grid grows this far past a scan that leaves it [m]
max_grid_size_m: 200.0      # a scan that would grow the grid beyond this is rejected [m]
