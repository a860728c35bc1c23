<!-- Record what a replay needs (replay.launch): tf, the LiDAR cloud and the camera topics.
     In the simulator the depth and label images are recorded too (extractor simulated replays
     them); on the robot pass the ZED 2i names and labels_topic:="" (no ground truth).
       roslaunch segue record.launch bag:=/data/run1
     writes /data/run1_<date>.bag (lz4-compressed; rosbag adds the date). -->
<launch>
  <arg name="bag" default="segue"/>
  <arg name="lidar_topic" default="/velodyne_points"/>
  <arg name="image_topic" default="/camera/rgb/image_raw"/>
  <arg name="camera_info_topic" default="/camera/rgb/camera_info"/>
  <arg name="depth_topic" default="/camera/depth/image_raw"/>
  <arg name="labels_topic" default="/camera/labels"/>
  <!-- more topics to record, space-separated (e.g. /odometry/filtered /map) -->
  <arg name="extra_topics" default=""/>

  <node pkg="rosbag" type="record" name="segue_record" output="screen"
        args="--lz4 -o $(arg bag) /tf /tf_static $(arg lidar_topic) $(arg image_topic)
              $(arg camera_info_topic) $(arg depth_topic) $(arg labels_topic)
              $(arg extra_topics)"/>
</launch>
