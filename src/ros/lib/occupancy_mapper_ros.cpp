// ROS shell of the occupancy mapper (see include/segue/ros/occupancy_mapper_ros.hpp and
// docs/ros_api.md, section occupancy_mapper). The only file of the package that includes PCL.
#include "segue/ros/occupancy_mapper_ros.hpp"

#include <geometry_msgs/TransformStamped.h>
#include <map_msgs/OccupancyGridUpdate.h>
#include <message_filters/subscriber.h>
#include <nav_msgs/OccupancyGrid.h>
#include <pcl/filters/crop_box.h>
#include <pcl/filters/filter.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl_conversions/pcl_conversions.h>
#include <ros/ros.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/message_filter.h>
#include <tf2_ros/transform_listener.h>
#include <visualization_msgs/MarkerArray.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "segue/SaveOctomap.h"
#include "segue/ros/msg_checks.hpp"
#include "segue/ros/param_reader.hpp"

namespace segue {

// ---------------------------------------------------------------------------------------------
// Parameters
// ---------------------------------------------------------------------------------------------

const OccupancyMapperRosParams& OccupancyMapperRosParams::checkValid() const {
  auto require = [](bool ok, const char* msg) {
    if (!ok) throw std::invalid_argument(std::string("occupancy_mapper: ") + msg);
  };
  require(!map_frame.empty(), "map_frame must not be empty");
  if (crop_body) {
    for (int i = 0; i < 3; ++i) {
      require(std::isfinite(body_min_m[i]) && std::isfinite(body_max_m[i]) && body_min_m[i] < body_max_m[i],
              "body_min_m must be < body_max_m on every axis");
    }
  }
  require(std::isfinite(voxel_leaf_m) && voxel_leaf_m >= 0.0, "voxel_leaf_m must be >= 0 (0 = off)");
  require(cloud_queue_size >= 1, "cloud_queue_size must be >= 1");
  require(std::isfinite(tf_tolerance_s) && tf_tolerance_s >= 0.0, "tf_tolerance_s must be >= 0");
  require(std::isfinite(map_min_period_s) && map_min_period_s >= 0.0, "map_min_period_s must be >= 0");
  require(std::isfinite(map_full_period_s) && map_full_period_s >= 0.0, "map_full_period_s must be >= 0");
  require(std::isfinite(markers_period_s) && markers_period_s >= 0.0, "markers_period_s must be >= 0");
  require(!octomap_path.empty(), "octomap_path must not be empty");
  return *this;
}

namespace {

Eigen::Isometry3d toIsometry(const geometry_msgs::Transform& t) {
  Eigen::Quaterniond q(t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z);
  q.normalize();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.toRotationMatrix();
  T.translation() = Eigen::Vector3d(t.translation.x, t.translation.y, t.translation.z);
  return T;
}

std_msgs::ColorRGBA heightColor(double z, double z_min, double z_max) {
  // Blue (low) -> green -> red (high), the usual OctoMap height colouring.
  const double h = std::clamp((z - z_min) / std::max(z_max - z_min, 1e-6), 0.0, 1.0);
  std_msgs::ColorRGBA c;
  c.r = static_cast<float>(std::clamp(2.0 * h - 1.0, 0.0, 1.0));
  c.g = static_cast<float>(1.0 - std::abs(2.0 * h - 1.0));
  c.b = static_cast<float>(std::clamp(1.0 - 2.0 * h, 0.0, 1.0));
  c.a = 1.0f;
  return c;
}

}  // namespace

std::pair<OccupancyMapperRosParams, OccupancyMapperConfig> OccupancyMapperRos::loadParams(
    const ros::NodeHandle& pnh) {
  OccupancyMapperRosParams p;
  OccupancyMapperConfig c;
  ParamReader r(pnh);
  // Shell
  r.get("map_frame", p.map_frame);
  r.get("body_frame", p.body_frame);
  r.get("ground_frame", p.ground_frame);
  r.get("crop_body", p.crop_body);
  r.get("body_min_m", p.body_min_m);
  r.get("body_max_m", p.body_max_m);
  r.get("voxel_leaf_m", p.voxel_leaf_m);
  r.get("cloud_queue_size", p.cloud_queue_size);
  r.get("tf_tolerance_s", p.tf_tolerance_s);
  r.get("map_min_period_s", p.map_min_period_s);
  r.get("map_full_period_s", p.map_full_period_s);
  r.get("publish_map_updates", p.publish_map_updates);
  r.get("publish_markers", p.publish_markers);
  r.get("markers_period_s", p.markers_period_s);
  r.get("octomap_path", p.octomap_path);
  // Core (the body box is the shell's, in body_frame; the core's own crop stays off)
  std::string backend = toString(c.backend);
  r.get("backend", backend);
  c.backend = parseOccupancyBackend(backend);
  r.get("resolution_m", c.resolution_m);
  r.get("octomap_resolution_m", c.octomap_resolution_m);
  r.get("column_bin_height_m", c.column_bin_height_m);
  r.get("min_range_m", c.min_range_m);
  r.get("max_range_m", c.max_range_m);
  r.get("obstacle_min_z_m", c.obstacle_min_z_m);
  r.get("obstacle_max_z_m", c.obstacle_max_z_m);
  r.get("clear_rays_above_band", c.clear_rays_above_band);
  r.get("clear_max_z_m", c.clear_max_z_m);
  r.get("prob_hit", c.prob_hit);
  r.get("prob_miss", c.prob_miss);
  r.get("clamp_min_prob", c.clamp_min_prob);
  r.get("clamp_max_prob", c.clamp_max_prob);
  r.get("occupied_prob", c.occupied_prob);
  r.get("grow_margin_m", c.grow_margin_m);
  r.get("max_grid_size_m", c.max_grid_size_m);
  c.crop_body = false;

  // A typo must not fall back to a default silently: unknown private parameters are an error.
  r.throwOnUnknown();
  p.checkValid();
  c.checkValid();
  return {p, c};
}

// ---------------------------------------------------------------------------------------------
// The shell
// ---------------------------------------------------------------------------------------------

struct OccupancyMapperRos::Impl {
  using Cloud = pcl::PointCloud<pcl::PointXYZ>;

  Impl(const ros::NodeHandle& nh_in, const ros::NodeHandle& pnh_in, const OccupancyMapperRosParams& p,
       const OccupancyMapperConfig& c)
      : nh(nh_in),
        pnh(pnh_in),
        params(p.checkValid()),
        mapper(c),
        tf_listener(tf_buffer, nh),
        cloud_sub(nh, "points", 2),
        tf_filter(cloud_sub, tf_buffer, params.map_frame, static_cast<uint32_t>(params.cloud_queue_size), nh) {
    tf_filter.setTolerance(ros::Duration(params.tf_tolerance_s));
    tf_filter.registerCallback(&Impl::cloudCallback, this);
    tf_filter.registerFailureCallback(
        [this](const sensor_msgs::PointCloud2ConstPtr& msg, tf2_ros::FilterFailureReason reason) {
          std::lock_guard<std::mutex> lock(mutex);
          ++dropped_tf;
          ROS_WARN_THROTTLE(5.0,
                            "occupancy_mapper: no transform %s <- '%s' at %.3f: %s; %zu "
                            "cloud(s) dropped so far",
                            params.map_frame.c_str(), msg->header.frame_id.c_str(),
                            msg->header.stamp.toSec(), filterFailureReasonText(static_cast<int>(reason)).c_str(),
                            dropped_tf);
        });
    // Time that runs backwards (a bag replayed with --loop, a simulator restarted): checkTimeJump.
    cloud_sub.registerCallback(&Impl::watchStamp, this);
    time_timer = nh.createWallTimer(ros::WallDuration(0.2), [this](const ros::WallTimerEvent&) {
      std::lock_guard<std::mutex> lock(mutex);
      checkTimeJump();
    });
    map_pub = nh.advertise<nav_msgs::OccupancyGrid>("map", 1, /*latch=*/true);
    if (params.publish_map_updates && params.map_full_period_s > 0.0) {
      updates_pub = nh.advertise<map_msgs::OccupancyGridUpdate>("map_updates", 10);
    }
    if (params.publish_markers && mapper.hasOctomap()) {
      markers_pub = nh.advertise<visualization_msgs::MarkerArray>("occupied_voxels", 1);
    }
    save_srv = pnh.advertiseService("save_octomap", &Impl::saveOctomap, this);
    // Changes held back by the rate bound, and the full map owed after updates, go out on a timer.
    const double tick_s = std::max(params.map_min_period_s, 0.05);
    map_timer = nh.createTimer(ros::Duration(tick_s), [this](const ros::TimerEvent&) {
      std::lock_guard<std::mutex> lock(mutex);
      const ros::Time now = ros::Time::now();
      if (!rateDue(now)) return;
      if (mapper.revision() != published_revision || (full_owed && fullDue(now))) publishMap(last_stamp);
    });
    ROS_INFO("occupancy_mapper: backend %s, %.3f m cells, band [%.2f, %.2f] m above %s, max range %.1f m; "
             "clouds on %s -> grid on %s (frame %s)",
             toString(c.backend).c_str(), c.resolution_m, c.obstacle_min_z_m, c.obstacle_max_z_m,
             params.ground_frame.empty() ? "map z 0" : params.ground_frame.c_str(), c.max_range_m,
             cloud_sub.getTopic().c_str(), map_pub.getTopic().c_str(), params.map_frame.c_str());
  }

  //! Time running backwards, in either of its two forms, resets the tf buffer and the queue of
  //! clouds waiting for transforms (all stamped in the abandoned future); the map is kept.
  //! - ros::Time::now() jumps back (sim time: a restarted simulator, `rosbag play --clock --loop`).
  //!   tf2_ros's listener clears its buffer itself on the next tf message; this also clears the
  //!   cloud queue and the publishing timers.
  //! - The data's stamps jump back while the clock runs on (a bag looped on wall time, a driver
  //!   restarted with another time base): no listener notices, the buffer keeps its newest data,
  //!   every new transform is "TF_OLD_DATA" and every new cloud is older than the buffer holds.
  //!   A cloud stamped more than kTimeJumpTolerance before the newest one seen triggers the reset.
  //! Runs on a wall-time timer (sim-time timers stall across a jump, and the tf filter's queue
  //! must not be cleared from inside its own callback). Returns true when it reset.
  bool checkTimeJump() {
    const ros::Time now = ros::Time::now();
    const ros::Time before = last_now;
    const bool clock_jumped = !before.isZero() && now + ros::Duration(kTimeJumpTolerance) < before;
    last_now = now;
    if (!clock_jumped && stamp_jump_s <= 0.0) return false;
    ++time_jumps;
    if (clock_jumped) {
      ROS_WARN("occupancy_mapper: the clock jumped back by %.2f s (a restarted simulator or a bag loop): "
               "tf buffer, the queue of waiting clouds and the publishing timers reset, map kept (%zu "
               "jump(s) so far)",
               (before - now).toSec(), time_jumps);
    } else {
      ROS_WARN("occupancy_mapper: cloud stamps jumped back by %.2f s while the clock ran on (a bag looped "
               "on wall time?): tf buffer and the queue of waiting clouds reset, map kept (%zu jump(s) so far)",
               stamp_jump_s, time_jumps);
    }
    stamp_jump_s = 0.0;
    if (clock_jumped) newest_cloud_stamp = ros::Time();  // the stamps went back with the clock
    tf_filter.clear();
    tf_buffer.clear();  // static transforms survive (tf2 keeps them through clear())
    last_map_pub = last_markers_pub = last_full_pub = ros::Time();
    return true;
  }

  //! Every cloud as it arrives, before the tf filter: watches its stamp for a jump back.
  void watchStamp(const sensor_msgs::PointCloud2ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex);
    const ros::Time stamp = msg->header.stamp;
    if (!newest_cloud_stamp.isZero() && stamp + ros::Duration(kTimeJumpTolerance) < newest_cloud_stamp) {
      stamp_jump_s = (newest_cloud_stamp - stamp).toSec();
    }
    newest_cloud_stamp = stamp;
  }

  void cloudCallback(const sensor_msgs::PointCloud2ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex);
    ++clouds_in;
    const std::string bad = checkCloudLayout(*msg);
    if (!bad.empty()) {
      ++dropped_bad;
      ROS_WARN_THROTTLE(5.0, "occupancy_mapper: malformed cloud from '%s' dropped: %s (%zu so far)",
                        msg->header.frame_id.c_str(), bad.c_str(), dropped_bad);
      return;
    }
    Cloud cloud;
    // no points: nothing to convert (pcl::fromROSMsg indexes data[0] even then: UB on an empty
    // buffer, found by UBSan)
    if (std::uint64_t(msg->width) * msg->height > 0) pcl::fromROSMsg(*msg, cloud);
    const std::size_t n_in = cloud.size();

    // NaN/Inf (no-return) points.
    cloud.is_dense = false;
    pcl::Indices kept;
    pcl::removeNaNFromPointCloud(cloud, cloud, kept);
    dropped_nonfinite += n_in - cloud.size();

    // The robot's own body: a box in body_frame.
    if (params.crop_body && !cloud.empty()) {
      const std::string& body = params.body_frame.empty() ? msg->header.frame_id : params.body_frame;
      Eigen::Isometry3d T_body_sensor = Eigen::Isometry3d::Identity();
      if (body != msg->header.frame_id) {
        try {
          T_body_sensor = toIsometry(tf_buffer.lookupTransform(body, msg->header.frame_id, msg->header.stamp,
                                                               ros::Duration(0.05)).transform);
        } catch (const tf2::TransformException& e) {
          ++dropped_tf;
          ROS_WARN_THROTTLE(5.0, "occupancy_mapper: no transform %s <- %s for the body crop: %s (%zu dropped)",
                            body.c_str(), msg->header.frame_id.c_str(), e.what(), dropped_tf);
          return;
        }
      }
      pcl::CropBox<pcl::PointXYZ> crop;
      crop.setInputCloud(cloud.makeShared());
      crop.setMin(Eigen::Vector4f(float(params.body_min_m[0]), float(params.body_min_m[1]),
                                  float(params.body_min_m[2]), 1.0f));
      crop.setMax(Eigen::Vector4f(float(params.body_max_m[0]), float(params.body_max_m[1]),
                                  float(params.body_max_m[2]), 1.0f));
      crop.setTransform(Eigen::Affine3f(T_body_sensor.matrix().cast<float>()));  // points -> body
      crop.setNegative(true);  // keep what lies outside the body
      Cloud outside;
      crop.filter(outside);
      dropped_body += cloud.size() - outside.size();
      cloud.swap(outside);
    }

    if (params.voxel_leaf_m > 0.0 && !cloud.empty()) {
      pcl::VoxelGrid<pcl::PointXYZ> voxel;
      voxel.setInputCloud(cloud.makeShared());
      const float leaf = static_cast<float>(params.voxel_leaf_m);
      voxel.setLeafSize(leaf, leaf, leaf);
      Cloud down;
      voxel.filter(down);
      cloud.swap(down);
    }

    Eigen::Isometry3d T_map_sensor;
    try {
      T_map_sensor = toIsometry(
          tf_buffer.lookupTransform(params.map_frame, msg->header.frame_id, msg->header.stamp).transform);
    } catch (const tf2::TransformException& e) {  // the MessageFilter said it was there
      ++dropped_tf;
      ROS_WARN_THROTTLE(5.0, "occupancy_mapper: %s (%zu dropped)", e.what(), dropped_tf);
      return;
    }

    // Heights from the ground frame: the scan goes in with map x and y and z measured from the
    // ground frame's origin, so the core's band (map z in the core) is the height above the
    // robot's footprint, whatever z the SLAM gives the robot.
    double ground_z_m = 0.0;
    if (!params.ground_frame.empty() && params.ground_frame != params.map_frame) {
      try {
        ground_z_m = tf_buffer.lookupTransform(params.map_frame, params.ground_frame, msg->header.stamp,
                                               ros::Duration(0.05)).transform.translation.z;
      } catch (const tf2::TransformException& e) {
        ++dropped_tf;
        ++dropped_ground;
        ROS_WARN_THROTTLE(5.0,
                          "occupancy_mapper: cloud dropped: no transform %s <- %s (ground_frame, the height 0 "
                          "of the obstacle band) at %.3f: %s; %zu cloud(s) dropped for it so far (ground_frame "
                          "\"\" bands by map z)",
                          params.map_frame.c_str(), params.ground_frame.c_str(), msg->header.stamp.toSec(),
                          e.what(), dropped_ground);
        return;
      }
    }
    Eigen::Isometry3d T_band_sensor = T_map_sensor;  // map x, y; z above the ground frame
    T_band_sensor.translation().z() -= ground_z_m;

    static_assert(sizeof(pcl::PointXYZ) % sizeof(float) == 0, "PointXYZ is floats");
    try {
      const OccupancyScanStats s = mapper.insertScan(
          cloud.empty() ? nullptr : cloud.points.front().data, cloud.size(),
          sizeof(pcl::PointXYZ) / sizeof(float), T_band_sensor);
      ROS_DEBUG("occupancy_mapper: %zu points -> %zu rays, %zu cells changed in %.1f ms", n_in,
                s.points_used, s.cells_changed, 1e3 * s.seconds);
    } catch (const std::exception& e) {
      ++dropped_rejected;
      ROS_ERROR_THROTTLE(5.0, "occupancy_mapper: scan rejected: %s (%zu so far)", e.what(), dropped_rejected);
      return;
    }
    ++clouds_used;
    last_stamp = msg->header.stamp;

    const ros::Time now = ros::Time::now();
    if (mapper.revision() != published_revision && rateDue(now)) {
      publishMap(msg->header.stamp);
    }
    if (markers_pub && markers_pub.getNumSubscribers() > 0 &&
        (now - last_markers_pub).toSec() >= params.markers_period_s) {
      publishMarkers(msg->header.stamp);
      last_markers_pub = now;
    }
    const OccupancyScanStats& t = mapper.totals();
    ROS_INFO_THROTTLE(30.0,
                      "occupancy_mapper: %zu clouds used of %zu; dropped: %zu tf (%zu of them ground_frame), "
                      "%zu bad, %zu rejected; points dropped: %zu NaN/Inf, %zu body, %zu near; grid %dx%d",
                      clouds_used, clouds_in, dropped_tf, dropped_ground, dropped_bad, dropped_rejected,
                      dropped_nonfinite + t.dropped_nonfinite, dropped_body, t.dropped_min_range,
                      mapper.geometry().width, mapper.geometry().height);
  }

  //! map_min_period_s has passed since the last map or map_updates message (or the clock jumped
  //! back past it).
  bool rateDue(const ros::Time& now) const {
    return params.map_min_period_s <= 0.0 || now < last_map_pub ||
           (now - last_map_pub).toSec() >= params.map_min_period_s;
  }

  bool fullDue(const ros::Time& now) const {
    return last_full_pub.isZero() || (now - last_full_pub).toSec() >= params.map_full_period_s ||
           now < last_full_pub;  // the clock jumped back (bag loop, sim restart)
  }

  //! A full `map` when one is due (first map, grown grid, map_full_period_s elapsed, updates
  //! off), else a `map_updates` message with the bounding window of the cells that differ from
  //! what subscribers hold (nothing when no cell changed).
  void publishMap(const ros::Time& stamp) {
    const GridGeometry& g = mapper.geometry();
    const ros::Time now = ros::Time::now();
    const bool same_geometry = g.width == sent_geometry.width && g.height == sent_geometry.height &&
                               g.resolution_m == sent_geometry.resolution_m &&
                               g.origin_x_m == sent_geometry.origin_x_m &&
                               g.origin_y_m == sent_geometry.origin_y_m;
    if (!updates_pub || !same_geometry || sent_data.empty() || fullDue(now)) {
      nav_msgs::OccupancyGrid msg;
      msg.header.frame_id = params.map_frame;
      msg.header.stamp = stamp;
      msg.info.map_load_time = stamp;
      msg.info.resolution = static_cast<float>(g.resolution_m);
      msg.info.width = static_cast<uint32_t>(g.width);
      msg.info.height = static_cast<uint32_t>(g.height);
      msg.info.origin.position.x = g.origin_x_m;
      msg.info.origin.position.y = g.origin_y_m;
      msg.info.origin.orientation.w = 1.0;
      msg.data = mapper.data();
      map_pub.publish(msg);
      if (updates_pub) {
        sent_data = msg.data;
        sent_geometry = g;
      }
      last_full_pub = now;
      full_owed = false;
      ++maps_full;
    } else {
      const std::vector<int8_t>& data = mapper.data();
      const int w = g.width, h = g.height;
      int x0 = w, y0 = h, x1 = -1, y1 = -1;
      for (int y = 0; y < h; ++y) {
        const int8_t* a = &data[static_cast<std::size_t>(y) * w];
        const int8_t* b = &sent_data[static_cast<std::size_t>(y) * w];
        if (std::equal(a, a + w, b)) continue;
        int lo = 0, hi = w - 1;
        while (a[lo] == b[lo]) ++lo;
        while (a[hi] == b[hi]) --hi;
        x0 = std::min(x0, lo);
        x1 = std::max(x1, hi);
        y0 = std::min(y0, y);
        y1 = y;
      }
      if (x1 >= 0) {
        map_msgs::OccupancyGridUpdate u;
        u.header.frame_id = params.map_frame;
        u.header.stamp = stamp;
        u.x = x0;
        u.y = y0;
        u.width = static_cast<uint32_t>(x1 - x0 + 1);
        u.height = static_cast<uint32_t>(y1 - y0 + 1);
        u.data.reserve(static_cast<std::size_t>(u.width) * u.height);
        for (int y = y0; y <= y1; ++y) {
          const std::size_t row = static_cast<std::size_t>(y) * w;
          u.data.insert(u.data.end(), data.begin() + row + x0, data.begin() + row + x1 + 1);
          std::copy(data.begin() + row + x0, data.begin() + row + x1 + 1, sent_data.begin() + row + x0);
        }
        updates_pub.publish(u);
        full_owed = true;  // `map`-only subscribers get the change with the next full map
        ++maps_updates;
      }
    }
    published_revision = mapper.revision();
    last_map_pub = now;
  }

  void publishMarkers(const ros::Time& stamp) {
    // One CUBE_LIST per voxel size (pruned leaves are larger), coloured by height.
    std::map<int, visualization_msgs::Marker> by_size;
    std::vector<std::array<double, 4>> voxels;
    double z_min = 1e9, z_max = -1e9;
    mapper.forEachOccupiedVoxel([&](double x, double y, double z, double s) {
      voxels.push_back({x, y, z, s});
      z_min = std::min(z_min, z);
      z_max = std::max(z_max, z);
    });
    for (const auto& v : voxels) {
      const int key = static_cast<int>(std::lround(v[3] * 1e4));
      visualization_msgs::Marker& m = by_size[key];
      if (m.points.empty()) {
        m.header.frame_id = params.map_frame;
        m.header.stamp = stamp;
        m.ns = "occupied_voxels";
        m.id = key;
        m.type = visualization_msgs::Marker::CUBE_LIST;
        m.action = visualization_msgs::Marker::ADD;
        m.pose.orientation.w = 1.0;
        m.scale.x = m.scale.y = m.scale.z = v[3];
      }
      geometry_msgs::Point p;
      p.x = v[0];
      p.y = v[1];
      p.z = v[2];
      m.points.push_back(p);
      m.colors.push_back(heightColor(v[2], z_min, z_max));
    }
    visualization_msgs::MarkerArray arr;
    visualization_msgs::Marker clear;
    clear.header.frame_id = params.map_frame;
    clear.ns = "occupied_voxels";
    clear.action = visualization_msgs::Marker::DELETEALL;
    arr.markers.push_back(clear);
    for (auto& kv : by_size) arr.markers.push_back(std::move(kv.second));
    markers_pub.publish(arr);
  }

  bool saveOctomap(segue::SaveOctomap::Request& req, segue::SaveOctomap::Response& res) {
    std::lock_guard<std::mutex> lock(mutex);
    res.path = req.path.empty() ? params.octomap_path : req.path;
    try {
      mapper.saveOctomap(res.path);
      res.success = true;
      res.message = "OctoMap written";
      ROS_INFO("occupancy_mapper: OctoMap written to %s", res.path.c_str());
    } catch (const std::exception& e) {
      res.success = false;
      res.message = e.what();
      ROS_WARN("occupancy_mapper: save_octomap failed: %s", e.what());
    }
    return true;  // the outcome is in the response
  }

  ros::NodeHandle nh, pnh;
  OccupancyMapperRosParams params;
  OccupancyMapper mapper;
  std::mutex mutex;
  static constexpr double kTimeJumpTolerance = 1.0;  //!< [s] of backwards time that count as a jump
  tf2_ros::Buffer tf_buffer;
  tf2_ros::TransformListener tf_listener;
  message_filters::Subscriber<sensor_msgs::PointCloud2> cloud_sub;
  tf2_ros::MessageFilter<sensor_msgs::PointCloud2> tf_filter;
  ros::Publisher map_pub, updates_pub, markers_pub;
  ros::ServiceServer save_srv;
  ros::Timer map_timer;
  ros::WallTimer time_timer;
  std::uint64_t published_revision = 0;
  ros::Time last_stamp, last_map_pub, last_markers_pub, last_full_pub, last_now, newest_cloud_stamp;
  double stamp_jump_s = 0.0;  //!< set by watchStamp, handled by checkTimeJump
  std::size_t time_jumps = 0;
  std::vector<int8_t> sent_data;  // the grid as map + map_updates subscribers hold it
  GridGeometry sent_geometry;
  bool full_owed = false;         // updates went out since the last full map
  std::size_t maps_full = 0, maps_updates = 0;
  std::size_t clouds_in = 0, clouds_used = 0, dropped_tf = 0, dropped_bad = 0, dropped_rejected = 0;
  std::size_t dropped_nonfinite = 0, dropped_body = 0;
  std::size_t dropped_ground = 0;  //!< clouds without map_frame <- ground_frame (also in dropped_tf)
};

OccupancyMapperRos::OccupancyMapperRos(const ros::NodeHandle& nh, const ros::NodeHandle& pnh) {
  const auto [params, config] = loadParams(pnh);
  impl_ = std::make_unique<Impl>(nh, pnh, params, config);
}

OccupancyMapperRos::OccupancyMapperRos(const ros::NodeHandle& nh, const ros::NodeHandle& pnh,
                                       const OccupancyMapperRosParams& params,
                                       const OccupancyMapperConfig& config)
    : impl_(std::make_unique<Impl>(nh, pnh, params, config)) {}

OccupancyMapperRos::~OccupancyMapperRos() = default;

}  // namespace segue
