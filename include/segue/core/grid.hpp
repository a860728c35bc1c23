// Grid geometry and non-owning views over caller-owned arrays, with the conventions of
// nav_msgs/OccupancyGrid: row-major storage, row 0 at the lowest y, the origin at the lower-left
// corner of cell (0, 0), resolution in metres per cell, occupancy values -1 (unknown) and 0..100.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace segue {

//! Placement of a 2D grid in the map frame. The map frame's yaw is the grid's (no rotation).
struct GridGeometry {
  int width = 0;              //!< cells along x [cells]
  int height = 0;             //!< cells along y [cells]
  double resolution_m = 0.05; //!< cell edge [m]
  double origin_x_m = 0.0;    //!< x of the lower-left corner of cell (0, 0) [m]
  double origin_y_m = 0.0;    //!< y of the lower-left corner of cell (0, 0) [m]

  //! Throws std::invalid_argument naming the field when the geometry is unusable.
  void checkValid() const {
    if (width < 0 || height < 0) throw std::invalid_argument("GridGeometry: width and height must be >= 0");
    if (!(resolution_m > 0.0) || !std::isfinite(resolution_m))
      throw std::invalid_argument("GridGeometry: resolution_m must be finite and > 0");
    if (!std::isfinite(origin_x_m) || !std::isfinite(origin_y_m))
      throw std::invalid_argument("GridGeometry: origin must be finite");
  }

  std::size_t size() const { return static_cast<std::size_t>(width) * static_cast<std::size_t>(height); }
  bool contains(int cx, int cy) const { return cx >= 0 && cy >= 0 && cx < width && cy < height; }
  std::size_t index(int cx, int cy) const {
    return static_cast<std::size_t>(cy) * static_cast<std::size_t>(width) + static_cast<std::size_t>(cx);
  }
  //! Continuous cell coordinates of a map-frame point: cell (i, j) spans [i, i+1) x [j, j+1).
  double toCellX(double x_m) const { return (x_m - origin_x_m) / resolution_m; }
  double toCellY(double y_m) const { return (y_m - origin_y_m) / resolution_m; }
  int cellX(double x_m) const { return static_cast<int>(std::floor(toCellX(x_m))); }
  int cellY(double y_m) const { return static_cast<int>(std::floor(toCellY(y_m))); }
  //! Map-frame centre of a cell [m].
  double centerX(int cx) const { return origin_x_m + (cx + 0.5) * resolution_m; }
  double centerY(int cy) const { return origin_y_m + (cy + 0.5) * resolution_m; }
};

//! A non-owning, row-major view of width x height values of type T.
template <typename T>
class GridView {
 public:
  GridView() = default;
  GridView(T* data, const GridGeometry& geometry) : data_(data), geometry_(geometry) {
    geometry_.checkValid();
    if (data_ == nullptr && geometry_.size() > 0) throw std::invalid_argument("GridView: null data");
  }
  const GridGeometry& geometry() const { return geometry_; }
  int width() const { return geometry_.width; }
  int height() const { return geometry_.height; }
  T* data() const { return data_; }
  T& operator()(int cx, int cy) const { return data_[geometry_.index(cx, cy)]; }
  T& operator[](std::size_t i) const { return data_[i]; }

 private:
  T* data_ = nullptr;
  GridGeometry geometry_;
};

//! How occupancy values are read: -1 (or anything outside 0..100) unknown, values at or above
//! occupied_threshold occupied, the rest free.
struct OccupancyConvention {
  int occupied_threshold = 65;  //!< [0..100], as map_server's occupied_thresh 0.65

  void checkValid() const {
    if (occupied_threshold < 1 || occupied_threshold > 100)
      throw std::invalid_argument("OccupancyConvention: occupied_threshold must be in [1, 100]");
  }
  bool isUnknown(int8_t v) const { return v < 0 || v > 100; }
  bool isOccupied(int8_t v) const { return !isUnknown(v) && v >= occupied_threshold; }
  bool isFree(int8_t v) const { return !isUnknown(v) && v < occupied_threshold; }
};

using OccupancyView = GridView<const int8_t>;

//! A copy of `occupancy` in which every unknown cell with an occupied 8-neighbour is occupied
//! (100), for ray casting only: one-cell gaps in a wall seen at a grazing angle, and the unknown
//! side of a wall, block rays; doorways and frontiers stay open (they lose one cell at each
//! jamb). Bound to Python as segue.core.seal_wall_gaps (the explorer's in-process scorer).
std::vector<int8_t> sealWallGaps(const OccupancyView& occupancy, const OccupancyConvention& convention);

}  // namespace segue
