<!-- The mapping half of segue, the same on the robot, on a bag and in the simulator:
     the occupancy mapper and the pose scorer as nodelets in one manager, and the semantic
     mapper. Included by sim_explore.launch, jackal.launch and replay.launch; topic names are
     those of docs/ros_api.md (remap them in the including file). -->
<launch>
  <!-- occupancy_mapper's clear_max_z_m (beams clear cells only below this height [m]); empty:
       config/occupancy_mapper.yaml's value -->
  <arg name="clear_max_z_m" default=""/>
  <!-- simulated (ground-truth labels and depth: simulator and simulator bags) | dinov2 -->
  <arg name="extractor" default="simulated"/>
  <!-- lidar (project LiDAR points, the paper's way) | depth (depth image pixels) -->
  <arg name="projection_source" default="lidar"/>
  <!-- DINOv2 checkpoint files (extractor dinov2) and its device -->
  <arg name="dinov2_variant" default="vits14"/>
  <arg name="dinov2_weights" default=""/>
  <arg name="dinov2_head" default=""/>
  <arg name="dinov2_device" default="cpu"/>
  <!-- short image side fed to DINOv2 [px], a multiple of 14 (0: full size); the files' SHA-256
       (checked before torch.load; "" = unchecked): docs/perception.md -->
  <arg name="dinov2_input_size" default="0"/>
  <arg name="dinov2_weights_sha256" default=""/>
  <arg name="dinov2_head_sha256" default=""/>
  <!-- image_transport of the colour image (raw | compressed: image_topic/compressed, JPEG or
       PNG) and of the depth image (raw | compressedDepth) -->
  <arg name="image_transport" default="raw"/>
  <arg name="depth_transport" default="raw"/>
  <!-- machine of the semantic mapper ("" = this one; jackal.launch declares a GPU laptop) -->
  <arg name="semantic_machine" default=""/>
  <!-- a saved map to start from, a folder the map is written to on shutdown -->
  <arg name="load_map" default=""/>
  <arg name="save_on_shutdown" default=""/>
  <arg name="nodelet_manager" default="segue_manager"/>
  <!-- input topics (the simulator's names; jackal.launch passes the VLP-16 and ZED 2i ones) -->
  <arg name="lidar_topic" default="velodyne_points"/>
  <arg name="image_topic" default="camera/rgb/image_raw"/>
  <arg name="camera_info_topic" default="camera/rgb/camera_info"/>
  <arg name="depth_topic" default="camera/depth/image_raw"/>
  <arg name="labels_topic" default="camera/labels"/>
  <arg name="required" default="false"/>
  <!-- the semantic mapper's periodic checkpoint [s of stamp time; 0: off] and its folder
       (relative: ROS_HOME); a mapper restarted in the same launch resumes from it -->
  <arg name="checkpoint_period_s" default="20.0"/>
  <arg name="checkpoint_dir" default="segue_checkpoint"/>
  <!-- restart a semantic mapper that died (not with required:=true) -->
  <arg name="respawn_semantic_mapper" default="true"/>
  <!-- segue: segue's occupancy mapper publishes map (and map_updates) | external: a SLAM or
       localization (gmapping, cartographer, slam_toolbox, AMCL + map_server) publishes map and
       map -> odom; the occupancy mapper then builds its grid on occupancy_topic only (a costmap
       source), or not at all with occupancy_mapper:=false. The semantic map follows the
       external grid: growth, sub-cell origin shifts and resolution changes are resampled. -->
  <arg name="mapping" default="segue"/>
  <arg name="occupancy_topic" default="segue/occupancy_map"/>
  <arg name="occupancy_mapper" default="true"/>
  <arg if="$(eval mapping not in ('segue', 'external'))" name="mapping_must_be_segue_or_external"
       value="$(eval arg('mapping_must_be_segue_or_external_not_' + mapping))"/>
  <!-- tf frames (REP-105): the map, odometry and robot frames; ground_frame's z is a point's
       height for the semantic mapper's height band and the occupancy mapper's obstacle band
       ("" = map z; base_footprint on a robot with a 3D SLAM) -->
  <arg name="map_frame" default="map"/>
  <arg name="odom_frame" default="odom"/>
  <arg name="base_frame" default="base_link"/>
  <arg name="ground_frame" default=""/>

  <node pkg="nodelet" type="nodelet" name="$(arg nodelet_manager)" args="manager"
        output="screen" required="$(arg required)"/>

  <node pkg="nodelet" type="nodelet" name="occupancy_mapper"
        args="load segue/occupancy_mapper $(arg nodelet_manager)" output="screen"
        required="$(arg required)" if="$(eval mapping == 'segue' or occupancy_mapper)">
    <rosparam command="load" file="$(find segue)/config/occupancy_mapper.yaml"/>
    <param name="clear_max_z_m" value="$(arg clear_max_z_m)" if="$(eval arg('clear_max_z_m') != '')"/>
    <param name="map_frame" value="$(arg map_frame)"/>
    <param name="body_frame" value="$(arg base_frame)"/>
    <param name="ground_frame" value="$(arg ground_frame)"/>
    <remap from="points" to="$(arg lidar_topic)"/>
    <remap if="$(eval mapping == 'external')" from="map" to="$(arg occupancy_topic)"/>
    <remap if="$(eval mapping == 'external')" from="map_updates"
           to="$(arg occupancy_topic)_updates"/>
  </node>

  <node pkg="nodelet" type="nodelet" name="pose_scorer"
        args="load segue/pose_scorer $(arg nodelet_manager)" output="screen"
        required="$(arg required)">
    <rosparam command="load" file="$(find segue)/config/pose_scorer.yaml"/>
    <rosparam command="load" file="$(find segue)/config/view.yaml"/>
    <param name="map_frame" value="$(arg map_frame)"/>
  </node>

  <node pkg="segue" type="semantic_mapper" name="semantic_mapper" output="screen"
        machine="$(arg semantic_machine)" required="$(arg required)"
        respawn="$(eval arg('respawn_semantic_mapper') and not arg('required'))" respawn_delay="2">
    <rosparam command="load" file="$(find segue)/config/semantic_mapper.yaml"/>
    <param name="extractor" value="$(arg extractor)"/>
    <param name="projection_source" value="$(arg projection_source)"/>
    <param name="load_map" value="$(arg load_map)"/>
    <param name="save_on_shutdown" value="$(arg save_on_shutdown)"/>
    <param name="checkpoint_period_s" value="$(arg checkpoint_period_s)"/>
    <param name="checkpoint_dir" value="$(arg checkpoint_dir)"/>
    <param name="dinov2/variant" value="$(arg dinov2_variant)"/>
    <param name="dinov2/weights_path" value="$(arg dinov2_weights)"/>
    <param name="dinov2/head_path" value="$(arg dinov2_head)"/>
    <param name="dinov2/device" value="$(arg dinov2_device)"/>
    <param name="dinov2/input_size_px" type="int" value="$(arg dinov2_input_size)"/>
    <param name="dinov2/weights_sha256" type="str" value="$(arg dinov2_weights_sha256)"/>
    <param name="dinov2/head_sha256" type="str" value="$(arg dinov2_head_sha256)"/>
    <param name="image_transport" value="$(arg image_transport)"/>
    <param name="depth_transport" value="$(arg depth_transport)"/>
    <param name="map_frame" value="$(arg map_frame)"/>
    <param name="odom_frame" value="$(arg odom_frame)"/>
    <param name="ground_frame" value="$(arg ground_frame)"/>
    <remap from="velodyne_points" to="$(arg lidar_topic)"/>
    <remap from="camera/rgb/image_raw" to="$(arg image_topic)"/>
    <remap from="camera/rgb/camera_info" to="$(arg camera_info_topic)"/>
    <remap from="camera/depth/image_raw" to="$(arg depth_topic)"/>
    <remap from="camera/labels" to="$(arg labels_topic)"/>
  </node>
</launch>
