// ROS shell of the occupancy mapper: one class, built by the nodelet segue/occupancy_mapper
// (occupancy_mapper_nodelet.cpp) and by the standalone node (occupancy_mapper_node.cpp).
// PCL, tf2_ros and message_filters stay in the .cpp (compile time); see docs/ros_api.md.
#pragma once

#include <ros/node_handle.h>

#include <array>
#include <memory>
#include <string>
#include <utility>

#include "segue/core/occupancy_mapper.hpp"

namespace segue {

//! Parameters of the ROS shell itself (the mapping ones are OccupancyMapperConfig's). The
//! defaults here are the only defaults; rosparam names are the field names.
struct OccupancyMapperRosParams {
  std::string map_frame = "map";         //!< frame of the grid and of the OctoMap
  std::string body_frame = "base_link";  //!< frame of the body box; "" = the cloud's own frame
  //! Frame whose origin is height 0 of the obstacle band (obstacle_min_z_m, obstacle_max_z_m,
  //! clear_max_z_m): the robot's footprint on the floor, looked up in map_frame at each cloud's
  //! stamp, so that a 3D SLAM's z drift does not move the band. Only its z counts (the band stays
  //! level in map_frame). "" = absolute map_frame z.
  std::string ground_frame = "base_footprint";
  bool crop_body = true;                 //!< drop points inside the body box (PCL CropBox)
  std::array<double, 3> body_min_m{{-0.35, -0.30, -0.10}};  //!< body box corner [m, body_frame]
  std::array<double, 3> body_max_m{{0.35, 0.30, 0.60}};     //!< body box corner [m, body_frame]
  double voxel_leaf_m = 0.0;       //!< PCL VoxelGrid leaf before mapping [m]; 0 = off
  int cloud_queue_size = 5;        //!< clouds waiting for their transform to the map frame
  double tf_tolerance_s = 0.0;     //!< tf2 MessageFilter tolerance [s]
  double map_min_period_s = 0.2;   //!< at most one map or map_updates message per this period [s]; 0 = each change
  double map_full_period_s = 1.0;  //!< at most one full map per this period [s]; changes between go out as map_updates; 0 = only full maps
  bool publish_map_updates = true; //!< publish map_updates (map_msgs/OccupancyGridUpdate) for the changed window
  bool publish_markers = true;     //!< OctoMap voxels as markers (octomap backend, when subscribed)
  double markers_period_s = 1.0;   //!< at most one marker message per this period [s]
  std::string octomap_path = "segue_octomap.bt";  //!< default file of ~save_octomap (relative: ROS_HOME)

  //! Throws std::invalid_argument naming the first bad field.
  const OccupancyMapperRosParams& checkValid() const;
};

//! Subscribes to `points` (sensor_msgs/PointCloud2), filters it with PCL (NaN, body crop, voxel
//! grid), looks up T_map_sensor in tf2 (clouds wait in a tf2 MessageFilter, drops are counted)
//! and the z of ground_frame in map_frame (the height 0 of the obstacle band),
//! feeds the core OccupancyMapper, and publishes `map` (nav_msgs/OccupancyGrid, latched: at most
//! every map_full_period_s, and at once when the grid grows) and `map_updates`
//! (map_msgs/OccupancyGridUpdate, the window of the cells changed since the last message, at most
//! every map_min_period_s), as gmapping and costmap_2d do, `occupied_voxels` (visualization_msgs/MarkerArray, only while subscribed), and serves
//! `~save_octomap` (segue/SaveOctomap).
class OccupancyMapperRos {
 public:
  //! Reads every parameter from `pnh` (see loadParams); throws std::invalid_argument on a bad one.
  OccupancyMapperRos(const ros::NodeHandle& nh, const ros::NodeHandle& pnh);
  //! Takes the parameters directly (no parameter server).
  OccupancyMapperRos(const ros::NodeHandle& nh, const ros::NodeHandle& pnh,
                     const OccupancyMapperRosParams& params, const OccupancyMapperConfig& config);
  ~OccupancyMapperRos();
  OccupancyMapperRos(const OccupancyMapperRos&) = delete;
  OccupancyMapperRos& operator=(const OccupancyMapperRos&) = delete;

  //! The one place that reads rosparam: each field by its own name, with the struct's default.
  //! Validates both structs; std::invalid_argument on a bad value, a wrong type or an unknown
  //! private parameter (a typo is an error, not a silent default).
  static std::pair<OccupancyMapperRosParams, OccupancyMapperConfig> loadParams(
      const ros::NodeHandle& pnh);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace segue
