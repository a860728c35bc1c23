# The SeGuE score grid, aligned cell for cell with the occupancy grid it was made against.
# Row-major from the lower-left cell, as nav_msgs/OccupancyGrid.
std_msgs/Header header
nav_msgs/MapMetaData info
# Normalised prediction entropy H(softmax(g(x))) / ln(M) per cell, in [0, 1]; 1 where no feature.
float32[] score
# 1 where the cell passed the convergence ratio test and is left out of pose scoring.
uint8[] converged
# 1 where the cell holds a fused feature (the semantic map observed it).
uint8[] has_feature
