<!-- Record what a replay needs (replay.launch): tf, the LiDAR cloud and the camera topics.
     In the simulator the depth and label images are recorded too (extractor simulated replays
     them); on the robot pass the ZED 2i names and labels_topic:="" (no ground truth).
       roslaunch segue record.launch bag:=/data/run1
     writes /data/run1_<date>.bag (lz4-compressed; rosbag adds the date). The ZED 2i as usually
     recorded (zed_wrapper's names, compressed images, no labels):
       roslaunch segue record.launch bag:=/data/run1 labels_topic:="" \
           image_topic:=/zed2i/zed_node/rgb/image_rect_color \
           camera_info_topic:=/zed2i/zed_node/rgb/camera_info \
           depth_topic:=/zed2i/zed_node/depth/depth_registered \
           image_transport:=compressed depth_transport:=compressedDepth
     and replays with replay.launch extractor:=dinov2 image_transport:=compressed
     depth_transport:=compressedDepth and the same topic names. -->
<launch>
  <arg name="bag" default="segue"/>
  <arg name="lidar_topic" default="/velodyne_points"/>
  <arg name="image_topic" default="/camera/rgb/image_raw"/>
  <arg name="camera_info_topic" default="/camera/rgb/camera_info"/>
  <arg name="depth_topic" default="/camera/depth/image_raw"/>
  <arg name="labels_topic" default="/camera/labels"/>
  <!-- what the bag holds of the images, as image_transport names it: raw | compressed (the
       colour image's image_topic/compressed, JPEG or PNG as the driver's compressed_image_transport
       is set) ; raw | compressedDepth. A ZED 2i run is usually recorded compressed. -->
  <arg name="image_transport" default="raw"/>
  <arg name="depth_transport" default="raw"/>
  <arg name="image_suffix" value="$(eval '' if arg('image_transport') == 'raw' else '/' + arg('image_transport'))"/>
  <arg name="depth_suffix" value="$(eval '' if arg('depth_transport') == 'raw' else '/' + arg('depth_transport'))"/>
  <!-- more topics to record, space-separated (e.g. /odometry/filtered /map) -->
  <arg name="extra_topics" default=""/>

  <node pkg="rosbag" type="record" name="segue_record" output="screen"
        args="--lz4 -o $(arg bag) /tf /tf_static $(arg lidar_topic) $(arg image_topic)$(arg image_suffix)
              $(arg camera_info_topic) $(arg depth_topic)$(arg depth_suffix) $(arg labels_topic)
              $(arg extra_topics)"/>
</launch>
