#include "segue/core/grid.hpp"

#include "segue/core/version.hpp"

namespace segue {

const char* version() { return SEGUE_CORE_VERSION; }

std::vector<int8_t> sealWallGaps(const OccupancyView& occupancy, const OccupancyConvention& convention) {
  convention.checkValid();
  const int w = occupancy.width(), h = occupancy.height();
  std::vector<int8_t> out(occupancy.data(), occupancy.data() + occupancy.geometry().size());
  for (int cy = 0; cy < h; ++cy) {
    for (int cx = 0; cx < w; ++cx) {
      if (!convention.isUnknown(occupancy(cx, cy))) continue;
      bool near = false;
      for (int dy = -1; dy <= 1 && !near; ++dy) {
        for (int dx = -1; dx <= 1 && !near; ++dx) {
          const int nx = cx + dx, ny = cy + dy;
          near = (dx != 0 || dy != 0) && occupancy.geometry().contains(nx, ny) &&
                 convention.isOccupied(occupancy(nx, ny));
        }
      }
      if (near) out[occupancy.geometry().index(cx, cy)] = 100;
    }
  }
  return out;
}

}  // namespace segue
