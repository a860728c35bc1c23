// ROS shell of the pose scorer: one class, built by the nodelet segue/pose_scorer
// (pose_scorer_nodelet.cpp) and by the standalone node (pose_scorer_node.cpp); see
// docs/ros_api.md, section pose_scorer.
#pragma once

#include <ros/node_handle.h>

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "segue/core/grid.hpp"
#include "segue/core/pose_scorer.hpp"

namespace segue {

//! Parameters of the ROS shell itself (scoring ones are PoseScorerConfig's). The defaults here
//! are the only defaults; rosparam names are the field names.
struct PoseScorerRosParams {
  std::string map_frame = "map";   //!< frame of the grids and of the poses
  bool publish_view_mask = true;   //!< serve ~view_mask_pose -> ~view_mask (when subscribed)
  //! unknown cells next to an occupied cell block rays (segue::sealWallGaps), as the explorer's
  //! in-process scorer does (view.seal_wall_gaps)
  bool seal_wall_gaps = true;

  //! Throws std::invalid_argument naming the first bad field.
  const PoseScorerRosParams& checkValid() const;
};

//! The score grid on the occupancy grid's geometry: cells the score grid does not cover score 1
//! (no feature) and are not converged. Throws std::invalid_argument when the two grids are not
//! aligned (different resolution, or origins not a whole number of cells apart).
void alignScoreGrid(const GridGeometry& occupancy, const GridGeometry& score_geometry,
                    const std::vector<float>& score, const std::vector<uint8_t>& converged,
                    std::vector<float>& score_out, std::vector<uint8_t>& converged_out);

//! Subscribes to `map` (nav_msgs/OccupancyGrid) and `score_grid` (segue/ScoreGrid), keeps the
//! latest of each, and serves `score_poses` (segue/ScorePoses) with the core PoseScorer: for each
//! pose the mean score of the visible non-converged cells, their count and their sum. Before any
//! score grid every cell scores 1 (no feature). With publish_view_mask, a pose on `~view_mask_pose`
//! (geometry_msgs/PoseStamped) gets its view mask on `~view_mask` (nav_msgs/OccupancyGrid,
//! 100 = visible), only while someone subscribes.
class PoseScorerRos {
 public:
  //! Reads every parameter from `pnh` (see loadParams); throws std::invalid_argument on a bad one.
  PoseScorerRos(const ros::NodeHandle& nh, const ros::NodeHandle& pnh);
  //! Takes the parameters directly (no parameter server).
  PoseScorerRos(const ros::NodeHandle& nh, const ros::NodeHandle& pnh, const PoseScorerRosParams& params,
                const PoseScorerConfig& config);
  ~PoseScorerRos();
  PoseScorerRos(const PoseScorerRos&) = delete;
  PoseScorerRos& operator=(const PoseScorerRos&) = delete;

  //! The one place that reads rosparam (the view config under the same names as
  //! segue.core.ViewMaskConfig: hfov_rad, min_range_m, max_range_m, unknown_is_transparent,
  //! occupied_threshold; then min_visible_cells, num_threads). std::invalid_argument on a bad
  //! value, a wrong type or an unknown private parameter.
  static std::pair<PoseScorerRosParams, PoseScorerConfig> loadParams(const ros::NodeHandle& pnh);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace segue
