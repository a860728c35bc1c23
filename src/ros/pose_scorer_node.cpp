// Standalone node of PoseScorerRos (the same class as the nodelet segue/pose_scorer).
#include <ros/ros.h>

#include <exception>

#include "segue/ros/pose_scorer_ros.hpp"

int main(int argc, char** argv) {
  ros::init(argc, argv, "pose_scorer");
  try {
    segue::PoseScorerRos scorer(ros::NodeHandle(), ros::NodeHandle("~"));
    ros::spin();
  } catch (const std::exception& e) {
    ROS_FATAL("pose_scorer: %s", e.what());
    return 1;
  }
  return 0;
}
