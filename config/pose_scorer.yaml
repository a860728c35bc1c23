# Parameters of the pose scorer (nodelet segue/pose_scorer, node pose_scorer_node;
# docs/ros_api.md, section pose_scorer). Defaults live in PoseScorerRosParams and
# segue::PoseScorerConfig / ViewMaskConfig; the view model (hfov_rad, max_range_m) comes from
# config/view.yaml, loaded beside this file. Set here only what the SeGuE setup changes.
num_threads: 1                 # the robot's computer also runs the mappers
