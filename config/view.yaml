# The camera's view model for pose scoring: what a robot pose sees (segue.core.ViewMaskConfig /
# segue.exploration.scores.ViewSettings fields). One file for both users: loaded into the
# pose_scorer nodelet's namespace and into the explorer's ~view (which applies it to every
# strategy that scores views: SeGuE and No Score). Docs: docs/ros_api.md.
# Every value equals ViewSettings' default (test_ros_params checks it): the pose scorer's C++
# defaults are not the camera's, so the file states them for it.
hfov_rad: 1.788052429840777    # 102.4 degrees: segue.camera.ZED2I (ZED 2i, 70 deg vertical, 16:9)
min_range_m: 0.0               # nearer cells are not counted as seen [m]
max_range_m: 5.0               # cells farther away are not counted as seen [m]
unknown_is_transparent: false  # rays stop at, and see, the first unknown cell (docs/exploration.md)
seal_wall_gaps: true           # unknown cells next to an occupied cell block rays
