<!-- Exploration in the headless simulator through the whole ROS graph: the sim node (sensors,
     tf, /clock, its move_base server), the mapping nodes, and the explorer.

       roslaunch segue sim_explore.launch                                  # embedded apartment
       roslaunch segue sim_explore.launch world:=small_house method:=segue-is rviz:=true

     When the explorer is done it writes the map, the trajectory and the metrics into output_dir
     (relative: under ROS_HOME) and the launch ends. -->
<launch>
  <!-- embedded | small_house | bookstore | a .world path -->
  <arg name="world" default="embedded"/>
  <!-- segue-us | segue-is | noscore-us | noscore-is | frontier | rrg-nbv -->
  <arg name="method" default="segue-us"/>
  <!-- candidate poses per planning call (0: the strategy's default) -->
  <arg name="samples" default="0"/>
  <arg name="seed" default="0"/>
  <!-- kept for old command lines: the sim is always headless, rviz follows rviz alone -->
  <arg name="headless" default="true"/>
  <arg name="rviz" default="false"/>
  <!-- the simulator runs at most this many times real time (0: as fast as it can) -->
  <arg name="real_time_factor" default="3.0"/>
  <!-- stop exploring after this much simulated time [s] (0: no limit) -->
  <arg name="max_duration_s" default="0"/>
  <arg name="output_dir" default="segue_sim_explore"/>
  <!-- gates:=true: SeGuE / No Score with the package's termination gates on top of the paper's
       tau (explorer param gates; make demo uses it); false = the paper's configuration -->
  <arg name="gates" default="false"/>
  <!-- pose scoring: core (in the explorer) | service (the pose_scorer nodelet's ScorePoses) -->
  <arg name="scorer" default="core"/>
  <arg name="extractor" default="simulated"/>
  <!-- lidar (the paper's LiDAR points, as segue.episode) | depth (the simulated RGB-D camera's
       depth pixels) -->
  <arg name="projection_source" default="lidar"/>
  <!-- occupancy_mapper's clear_max_z_m: "" = the paper's grid (every beam clears its way within
       the obstacle band, as segue.episode); 0.45 = low-beam clearing (docs/exploration.md) -->
  <arg name="clear_max_z_m" default=""/>
  <!-- DINOv2 (extractor:=dinov2): files, device, input size (docs/perception.md) -->
  <arg name="dinov2_variant" default="vits14"/>
  <arg name="dinov2_weights" default="$(optenv SEGUE_DINOV2_WEIGHTS )"/>
  <arg name="dinov2_head" default="$(optenv SEGUE_DINOV2_HEAD )"/>
  <arg name="dinov2_device" default="cpu"/>
  <arg name="dinov2_input_size" default="0"/>
  <arg name="dinov2_weights_sha256" default=""/>
  <arg name="dinov2_head_sha256" default=""/>

  <!-- the address every node of this launch binds and advertises: loopback unless ROS_IP is set
       (a ROS 1 master and its nodes take commands from anyone who can reach them) -->
  <arg name="ros_ip" default="$(optenv ROS_IP 127.0.0.1)"/>
  <env name="ROS_IP" value="$(arg ros_ip)"/>
  <!-- true: the sim serves move_base itself | false: a real move_base (navigation's, see
       docs/move_base.md) drives the sim on cmd_vel; start_move_base starts it here with
       config/jackal_move_base.yaml (move_base must be installed) -->
  <arg name="serve_move_base" default="true"/>
  <arg name="start_move_base" default="$(eval not serve_move_base)"/>
  <!-- segue (segue's occupancy mapper publishes map) | external (a SLAM publishes map and
       map -> odom; see mapping.launch) -->
  <arg name="mapping" default="segue"/>
  <!-- tf frames the sim publishes and every node uses (REP-105) -->
  <arg name="map_frame" default="map"/>
  <arg name="odom_frame" default="odom"/>
  <arg name="base_frame" default="base_link"/>
  <arg name="lidar_frame" default="velodyne"/>
  <arg name="camera_frame" default="camera_optical_frame"/>
  <!-- heights for the semantic mapper's band: the sim's base_link lies on the floor -->
  <arg name="ground_frame" default="$(arg base_frame)"/>

  <param name="use_sim_time" value="true"/>

  <node pkg="segue" type="sim" name="sim" output="screen" required="true">
    <rosparam command="load" file="$(find segue)/config/sim.yaml"/>
    <param name="world" value="$(arg world)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="max_real_time_factor" value="$(arg real_time_factor)"/>
    <param name="serve_move_base" value="$(arg serve_move_base)"/>
    <!-- with a real move_base, time starts once it listens to the odometry -->
    <rosparam unless="$(arg serve_move_base)">
      wait_for_subscribers: [velodyne_points, camera/rgb/image_raw, odometry/filtered]
    </rosparam>
    <param name="sim/frames/map" value="$(arg map_frame)"/>
    <param name="sim/frames/odom" value="$(arg odom_frame)"/>
    <param name="sim/frames/base_link" value="$(arg base_frame)"/>
    <param name="sim/frames/lidar" value="$(arg lidar_frame)"/>
    <param name="sim/lidar/frame_id" value="$(arg lidar_frame)"/>
    <param name="sim/frames/camera_optical" value="$(arg camera_frame)"/>
    <param name="sim/camera/frame_id" value="$(arg camera_frame)"/>
  </node>

  <node if="$(arg start_move_base)" pkg="move_base" type="move_base" name="move_base"
        output="screen" required="true">
    <rosparam command="load" file="$(find segue)/config/jackal_move_base.yaml"/>
    <param name="global_costmap/global_frame" value="$(arg map_frame)"/>
    <param name="global_costmap/robot_base_frame" value="$(arg base_frame)"/>
    <param name="local_costmap/global_frame" value="$(arg odom_frame)"/>
    <param name="local_costmap/robot_base_frame" value="$(arg base_frame)"/>
    <remap from="odom" to="odometry/filtered"/>
  </node>

  <include file="$(find segue)/launch/mapping.launch">
    <arg name="extractor" value="$(arg extractor)"/>
    <arg name="projection_source" value="$(arg projection_source)"/>
    <arg name="dinov2_variant" value="$(arg dinov2_variant)"/>
    <arg name="dinov2_weights" value="$(arg dinov2_weights)"/>
    <arg name="dinov2_head" value="$(arg dinov2_head)"/>
    <arg name="dinov2_device" value="$(arg dinov2_device)"/>
    <arg name="dinov2_input_size" value="$(arg dinov2_input_size)"/>
    <arg name="dinov2_weights_sha256" value="$(arg dinov2_weights_sha256)"/>
    <arg name="dinov2_head_sha256" value="$(arg dinov2_head_sha256)"/>
    <arg name="clear_max_z_m" value="$(arg clear_max_z_m)"/>
    <!-- on any shutdown (the end, SIGINT/SIGTERM, a required node's death) the mapper writes
         its map beside the explorer's results -->
    <arg name="save_on_shutdown" value="$(arg output_dir)"/>
    <arg name="mapping" value="$(arg mapping)"/>
    <arg name="map_frame" value="$(arg map_frame)"/>
    <arg name="odom_frame" value="$(arg odom_frame)"/>
    <arg name="base_frame" value="$(arg base_frame)"/>
    <arg name="ground_frame" value="$(arg ground_frame)"/>
  </include>

  <node pkg="segue" type="explorer" name="explorer" output="screen" required="true">
    <rosparam command="load" file="$(find segue)/config/explorer.yaml"/>
    <rosparam command="load" file="$(find segue)/config/view.yaml" ns="view"/>
    <param name="method" value="$(arg method)"/>
    <param name="samples" value="$(arg samples)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="max_duration_s" value="$(arg max_duration_s)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
    <param name="scorer" value="$(arg scorer)"/>
    <param name="gates" value="$(arg gates)"/>
    <param name="shutdown_when_done" value="true"/>
    <param name="map_frame" value="$(arg map_frame)"/>
    <param name="base_frame" value="$(arg base_frame)"/>
  </node>

  <!-- rviz:=true opens rviz (headless only describes the sim, which never opens a window) -->
  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz"
        args="-d $(find segue)/rviz/segue.rviz -f $(arg map_frame)"/>
</launch>
