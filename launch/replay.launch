<!-- Replay a recorded bag (record.launch) into the mappers, with the bag's clock; when the bag
     ends, everything shuts down and the semantic mapper writes the map into output_dir
     (semantic_map.npz/.json, semantic_map_occupancy.pgm/.yaml, semantic_map_classes.png,
     map_metrics.json).
       roslaunch segue replay.launch bag:=/data/run1.bag output_dir:=/data/run1_map
     A simulator bag replays with the simulated extractor (its label and depth images); a robot
     bag with extractor:=dinov2 and the DINOv2 files; a bag recorded with compressed images
     (record.launch image_transport:=compressed) with image_transport:=compressed
     (depth_transport:=compressedDepth for a compressed depth image). -->
<launch>
  <arg name="bag"/>
  <arg name="output_dir" default="segue_replay"/>
  <arg name="rate" default="1.0"/>
  <!-- seconds of the bag to skip at its start -->
  <arg name="start_s" default="0"/>
  <!-- seconds between advertising the bag's topics and playing (the mappers subscribe, DINOv2
       loads its weights); longer for extractor:=dinov2 on a slow machine -->
  <arg name="delay_s" default="3"/>
  <arg name="extractor" default="simulated"/>
  <arg name="projection_source" default="lidar"/>
  <arg name="dinov2_variant" default="vits14"/>
  <arg name="dinov2_weights" default=""/>
  <arg name="dinov2_head" default=""/>
  <arg name="dinov2_device" default="cpu"/>
  <arg name="dinov2_input_size" default="0"/>
  <arg name="dinov2_weights_sha256" default=""/>
  <arg name="dinov2_head_sha256" default=""/>
  <!-- raw | compressed (image_topic/compressed) ; raw | compressedDepth -->
  <arg name="image_transport" default="raw"/>
  <arg name="depth_transport" default="raw"/>
  <arg name="lidar_topic" default="velodyne_points"/>
  <arg name="image_topic" default="camera/rgb/image_raw"/>
  <arg name="camera_info_topic" default="camera/rgb/camera_info"/>
  <arg name="depth_topic" default="camera/depth/image_raw"/>
  <arg name="labels_topic" default="camera/labels"/>

  <param name="use_sim_time" value="true"/>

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
    <arg name="image_transport" value="$(arg image_transport)"/>
    <arg name="depth_transport" value="$(arg depth_transport)"/>
    <arg name="save_on_shutdown" value="$(arg output_dir)"/>
    <arg name="lidar_topic" value="$(arg lidar_topic)"/>
    <arg name="image_topic" value="$(arg image_topic)"/>
    <arg name="camera_info_topic" value="$(arg camera_info_topic)"/>
    <arg name="depth_topic" value="$(arg depth_topic)"/>
    <arg name="labels_topic" value="$(arg labels_topic)"/>
  </include>

  <!-- the mappers subscribe first (delay), then the bag plays; its end ends the launch -->
  <node pkg="rosbag" type="play" name="segue_play" output="screen" required="true"
        args="--clock --delay=$(arg delay_s) --rate=$(arg rate) --start=$(arg start_s) $(arg bag)"/>
</launch>
