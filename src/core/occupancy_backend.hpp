// Private to the occupancy mapper (occupancy_mapper.cpp, occupancy_octomap.cpp): the growing grid
// store and the interface of the two backends.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "segue/core/occupancy_mapper.hpp"

namespace segue::occupancy_detail {

//! What a ray does to the 2D grid (decided once, by the front end).
enum class RayKind : std::uint8_t {
  kHit,              //!< endpoint in the band within range: clear the way, mark the end cell
  kClearToEnd,       //!< floor point: clear the way and the end cell
  kClearBeforeEnd,   //!< ray cut at max range or at the band's top: clear the way only
  kIgnored,          //!< above the band (and clear_rays_above_band is off)
};

//! One ray after the front end: its 2D end in map coordinates [m] and what it does.
struct Ray2D {
  double end_x_m;
  double end_y_m;
  RayKind kind;
  //! Part of the way that clears (OccupancyMapperConfig::clear_max_z_m), as fractions of the
  //! segment from the sensor origin to the end: [clear_from, clear_to]; [0, 1] = all of it.
  double clear_from = 0.0;
  double clear_to = 1.0;
  //! Height of the (cut) end [m, map z]: the columns backend walks the ray in 3D.
  double end_z_m = 0.0;
};

//! One scan after the front end (filtered, transformed into the map frame).
struct PreparedScan {
  Eigen::Vector3d origin_map_m = Eigen::Vector3d::Zero();  //!< sensor origin [m, map]
  std::vector<Eigen::Vector3f> points_map_m;  //!< kept points, not cut at max range [m, map]
  std::vector<Ray2D> rays;                    //!< same order as points_map_m
};

//! The output grid in global cell indices: cell (gx, gy) spans [gx, gx + 1) * resolution_m.
//! Local cell (cx, cy) is global (cx + gx0, cy + gy0).
struct GridStore {
  GridGeometry geometry;  //!< origin = (gx0, gy0) * resolution_m
  long gx0 = 0;
  long gy0 = 0;
  std::vector<std::int8_t> data;

  //! Sets a cell, counting a change.
  void set(std::size_t index, std::int8_t value, std::size_t& changed) {
    if (data[index] != value) {
      data[index] = value;
      ++changed;
    }
  }
};

//! Copies a row-major layer into a larger one: old cell (i, j) goes to (i + dx, j + dy).
template <typename T>
void regrowLayer(std::vector<T>& layer, int old_w, int old_h, int new_w, int new_h, int dx, int dy,
                 const T& fill) {
  std::vector<T> grown(static_cast<std::size_t>(new_w) * static_cast<std::size_t>(new_h), fill);
  for (int j = 0; j < old_h; ++j) {
    const auto src = layer.begin() + static_cast<std::ptrdiff_t>(j) * old_w;
    const auto dst = grown.begin() + (static_cast<std::ptrdiff_t>(j) + dy) * new_w + dx;
    std::copy(src, src + old_w, dst);
  }
  layer.swap(grown);
}

//! FNV-1a over raw bytes, continuing from h (start with kFnvOffset).
constexpr std::uint64_t kFnvOffset = 14695981039346656037ull;
inline std::uint64_t fnv1a(std::uint64_t h, const void* bytes, std::size_t n) {
  const auto* p = static_cast<const unsigned char*>(bytes);
  for (std::size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  return h;
}

inline float probToLogOdds(double p) { return static_cast<float>(std::log(p / (1.0 - p))); }

//! A backend turns prepared scans into grid updates and owns whatever per-cell state it needs.
class Backend {
 public:
  virtual ~Backend() = default;
  //! Extra 2D margin [m] around the rays' ends that the backend's updates may touch.
  virtual double footprintMargin_m() const { return 0.0; }
  //! Throws std::length_error when the backend cannot hold a scan spanning this box [m, map];
  //! called before anything changes.
  virtual void checkExtent(const Eigen::Vector3d& /*min_m*/, const Eigen::Vector3d& /*max_m*/) const {}
  //! The grid grew: resize per-cell layers (old cell (i, j) is now (i + dx, j + dy)).
  virtual void onGrow(int old_w, int old_h, int new_w, int new_h, int dx, int dy) = 0;
  //! Applies the scan; counts changed output cells in stats.cells_changed.
  virtual void insert(const PreparedScan& scan, GridStore& grid, OccupancyScanStats& stats) = 0;
  virtual bool hasOctomap() const { return false; }
  //! The backend's name in messages ("columns", "grid2d", "octomap").
  void setName(const std::string& name) { name_ = name; }
  virtual void saveOctomap(const std::string& path) const;
  virtual void forEachOccupiedVoxel(
      const std::function<void(double, double, double, double)>& /*visit*/) const {}
  //! Folds the backend's own map state into the hash h (OccupancyMapper::stateDigest).
  virtual std::uint64_t digest(std::uint64_t h) const { return h; }

 protected:
  std::string name_;
};

std::unique_ptr<Backend> makeGrid2DBackend(const OccupancyMapperConfig& config);
//! Implementation choices of the columns backend that leave its maps bit for bit as they are
//! (the defaults are the fast ones; the tests compare them with the plain ones).
struct ColumnsOptions {
  //! Misses skip voxels already at the clamping minimum (they would stay there).
  bool skip_settled_misses = true;
};
std::unique_ptr<Backend> makeColumnsBackend(const OccupancyMapperConfig& config,
                                            const ColumnsOptions& options = ColumnsOptions{});
std::unique_ptr<Backend> makeOctomapBackend(const OccupancyMapperConfig& config);

}  // namespace segue::occupancy_detail
