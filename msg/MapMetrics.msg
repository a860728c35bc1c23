# The semantic map's metrics on the occupancy grid's known cells, and the mapper's counters.
std_msgs/Header header
float64 coverage              # share of known cells holding a feature, [0, 1]
float64 average_entropy_nats  # mean entropy over known cells (ln 150 where no feature) [nats]
uint32 known_cells            # free or occupied cells of the occupancy grid
uint32 feature_cells          # known cells holding a feature
uint32 observed_cells         # cells holding a feature, known or not
uint32 frames_received        # synchronised camera + cloud sets received
uint32 frames_fused           # of which were fused
uint32 frames_dropped         # skipped because perception was busy (the newest set wins)
uint32 frames_failed          # no transform, no map yet, or bad data
uint64 points_fused
float64 last_processing_s     # wall time of the last frame's extraction + projection + fusion [s]
