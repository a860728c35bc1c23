// The nodelet shell of PoseScorerRos: segue/pose_scorer (nodelet_plugins.xml).
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>

#include <exception>
#include <memory>

#include "segue/ros/pose_scorer_ros.hpp"

namespace segue {

class PoseScorerNodelet : public nodelet::Nodelet {
 private:
  void onInit() override {
    try {
      scorer_ = std::make_unique<PoseScorerRos>(getNodeHandle(), getPrivateNodeHandle());
    } catch (const std::exception& e) {
      // A bad parameter: say which, and stay inert rather than take the manager down.
      NODELET_FATAL("pose_scorer not started: %s", e.what());
    }
  }

  std::unique_ptr<PoseScorerRos> scorer_;
};

}  // namespace segue

PLUGINLIB_EXPORT_CLASS(segue::PoseScorerNodelet, nodelet::Nodelet)
