# The camera's view model for pose scoring: what a robot pose sees (segue.core.ViewMaskConfig /
# segue.exploration.scores.ViewSettings fields). One file for both users: loaded into the
# pose_scorer nodelet's namespace and into the explorer's ~view (which applies it to every
# strategy that scores views: SeGuE and No Score). Docs: docs/ros_api.md.
hfov_rad: 1.7802358370342162   # 102 degrees, the simulated ZED 2i's horizontal field of view
max_range_m: 5.0               # cells farther away are not counted as seen [m]
unknown_is_transparent: false  # rays stop at, and see, the first unknown cell (docs/exploration.md)
seal_wall_gaps: true           # unknown cells next to an occupied cell block rays
