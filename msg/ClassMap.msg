# The semantic map's argmax ADE20K class per cell, on the grid of the score grid published with it.
# Row-major from the lower-left cell, as nav_msgs/OccupancyGrid. Class indices 0..149 (mmseg
# order, 0 = wall); -1 where the cell holds no feature.
std_msgs/Header header
nav_msgs/MapMetaData info
int16[] classes
