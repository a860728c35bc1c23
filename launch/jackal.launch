<!-- segue on the real Jackal: the robot's own drivers publish the VLP-16 cloud and the ZED 2i
     images (Clearpath's bringup, zed_wrapper's zed2i.launch); a localization (SLAM or AMCL)
     publishes map -> odom; the real move_base drives. No simulator, wall-clock time.

       roslaunch segue jackal.launch                      # everything on the robot (DINOv2 on CPU)
       roslaunch segue jackal.launch perception_machine:=laptop laptop_address:=10.0.0.20 \
           dinov2_device:=cuda                            # DINOv2 on the GPU laptop beside it

     Across machines, as ROS 1 does it: both share the robot's ROS master (ROS_MASTER_URI) and
     resolve each other's host names (ROS_IP / ROS_HOSTNAME); roslaunch starts the semantic
     mapper on the laptop over ssh with laptop_env_loader, which must source a workspace with
     segue built (the same commit as on the robot). The laptop receives the camera and the cloud
     over the network, the rest stays on the robot. -->
<launch>
  <arg name="method" default="segue-us"/>
  <arg name="samples" default="0"/>
  <arg name="output_dir" default="segue_jackal"/>
  <arg name="autostart" default="false"/>
  <!-- the VLP-16 and ZED 2i topics (zed_wrapper: /zed2i/zed_node/...) -->
  <arg name="lidar_topic" default="/velodyne_points"/>
  <arg name="image_topic" default="/zed2i/zed_node/rgb/image_rect_color"/>
  <arg name="camera_info_topic" default="/zed2i/zed_node/rgb/camera_info"/>
  <arg name="depth_topic" default="/zed2i/zed_node/depth/depth_registered"/>
  <!-- DINOv2 -->
  <arg name="dinov2_variant" default="vits14"/>
  <arg name="dinov2_weights" default="$(optenv SEGUE_DINOV2_WEIGHTS )"/>
  <arg name="dinov2_head" default="$(optenv SEGUE_DINOV2_HEAD )"/>
  <arg name="dinov2_device" default="cpu"/>
  <arg name="dinov2_input_size" default="0"/>
  <arg name="dinov2_weights_sha256" default=""/>
  <arg name="dinov2_head_sha256" default=""/>
  <!-- raw | compressed (image_topic/compressed) ; raw | compressedDepth -->
  <arg name="image_transport" default="raw"/>
  <arg name="depth_transport" default="raw"/>
  <!-- where the semantic mapper runs: "" (the robot) or "laptop" (the machine below) -->
  <arg name="perception_machine" default=""/>
  <arg name="laptop_address" default="laptop.local"/>
  <arg name="laptop_user" default="$(optenv USER jackal)"/>
  <arg name="laptop_env_loader" default="$(optenv SEGUE_REMOTE_ENV_LOADER /opt/ros/noetic/env.sh)"/>
  <!-- start move_base here with config/jackal_move_base.yaml (false: it is already running) -->
  <arg name="move_base" default="true"/>
  <arg name="rviz" default="false"/>
  <!-- segue (segue's occupancy mapper publishes map) | external (the robot's SLAM publishes map
       and map -> odom; segue's grid goes to occupancy_topic for the costmaps) -->
  <arg name="mapping" default="segue"/>
  <arg name="occupancy_topic" default="segue/occupancy_map"/>
  <!-- tf frames (REP-105); ground_frame's z is a point's height ("" = map z). The Jackal's
       description (jackal_description) puts base_footprint on the floor, 0.0655 m below
       base_link (its footprint_vertical_offset), so base_footprint is the Jackal's ground -->
  <arg name="map_frame" default="map"/>
  <arg name="odom_frame" default="odom"/>
  <arg name="base_frame" default="base_link"/>
  <arg name="ground_frame" default="base_footprint"/>

  <param name="use_sim_time" value="false"/>

  <machine name="laptop" address="$(arg laptop_address)" user="$(arg laptop_user)"
           env-loader="$(arg laptop_env_loader)" default="never" timeout="20"/>

  <include file="$(find segue)/launch/mapping.launch">
    <arg name="extractor" value="dinov2"/>
    <arg name="dinov2_variant" value="$(arg dinov2_variant)"/>
    <arg name="dinov2_weights" value="$(arg dinov2_weights)"/>
    <arg name="dinov2_head" value="$(arg dinov2_head)"/>
    <arg name="dinov2_device" value="$(arg dinov2_device)"/>
    <arg name="dinov2_input_size" value="$(arg dinov2_input_size)"/>
    <arg name="dinov2_weights_sha256" value="$(arg dinov2_weights_sha256)"/>
    <arg name="dinov2_head_sha256" value="$(arg dinov2_head_sha256)"/>
    <arg name="image_transport" value="$(arg image_transport)"/>
    <arg name="depth_transport" value="$(arg depth_transport)"/>
    <arg name="semantic_machine" value="$(arg perception_machine)"/>
    <arg name="save_on_shutdown" value="$(arg output_dir)"/>
    <arg name="lidar_topic" value="$(arg lidar_topic)"/>
    <arg name="image_topic" value="$(arg image_topic)"/>
    <arg name="camera_info_topic" value="$(arg camera_info_topic)"/>
    <arg name="depth_topic" value="$(arg depth_topic)"/>
    <arg name="mapping" value="$(arg mapping)"/>
    <arg name="occupancy_topic" value="$(arg occupancy_topic)"/>
    <arg name="map_frame" value="$(arg map_frame)"/>
    <arg name="odom_frame" value="$(arg odom_frame)"/>
    <arg name="base_frame" value="$(arg base_frame)"/>
    <arg name="ground_frame" value="$(arg ground_frame)"/>
  </include>

  <node pkg="segue" type="explorer" name="explorer" output="screen">
    <rosparam command="load" file="$(find segue)/config/explorer.yaml"/>
    <rosparam command="load" file="$(find segue)/config/view.yaml" ns="view"/>
    <param name="method" value="$(arg method)"/>
    <param name="samples" value="$(arg samples)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
    <param name="autostart" value="$(arg autostart)"/>
    <param name="map_frame" value="$(arg map_frame)"/>
    <param name="base_frame" value="$(arg base_frame)"/>
  </node>

  <node if="$(arg move_base)" pkg="move_base" type="move_base" name="move_base" output="screen">
    <rosparam command="load" file="$(find segue)/config/jackal_move_base.yaml"/>
    <remap from="odom" to="odometry/filtered"/>
    <remap from="velodyne_points" to="$(arg lidar_topic)"/>
    <param name="global_costmap/global_frame" value="$(arg map_frame)"/>
    <param name="global_costmap/robot_base_frame" value="$(arg base_frame)"/>
    <param name="local_costmap/global_frame" value="$(arg odom_frame)"/>
    <param name="local_costmap/robot_base_frame" value="$(arg base_frame)"/>
  </node>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz"
        args="-d $(find segue)/rviz/segue.rviz -f $(arg map_frame)"/>
</launch>
