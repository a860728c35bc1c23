<library path="lib/libsegue_nodelets">
  <class name="segue/occupancy_mapper" type="segue::OccupancyMapperNodelet"
         base_class_type="nodelet::Nodelet">
    <description>
      LiDAR point clouds -> 2D occupancy grid (nav_msgs/OccupancyGrid on "map") by the 2D fast
      path or OctoMap; see docs/ros_api.md, section occupancy_mapper.
    </description>
  </class>
  <class name="segue/pose_scorer" type="segue::PoseScorerNodelet"
         base_class_type="nodelet::Nodelet">
    <description>
      Holds the latest occupancy grid ("map") and score grid ("score_grid") and serves
      segue/ScorePoses ("score_poses") with the C++ pose scorer; see docs/ros_api.md, section
      pose_scorer.
    </description>
  </class>
</library>
