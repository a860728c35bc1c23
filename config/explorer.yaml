# Parameters of the explorer (scripts/explorer, segue.ros.explorer_node.ExplorerNodeConfig;
# docs/ros_api.md, section explorer). Defaults live in that dataclass, in
# segue.exploration.ExplorerConfig (~explorer) and in each strategy's Config
# (~strategies/<method with _ for ->: SegueConfig, FrontierConfig, RrgNbvConfig; see
# docs/exploration.md); the view model (~view) comes from config/view.yaml. The method, the
# sample count, the seed and the output folder come from launch arguments. Set here only what
# the ROS setup changes; an unknown name is an error.
{}
