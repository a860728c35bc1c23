// LiDAR points -> 2D occupancy grid that grows as the robot explores (ROS-free).
//
// Points come in the sensor frame with the pose T_map_sensor. Three backends fill the grid:
//  * kColumns (default, the paper's grid): a 3D LiDAR map projected onto the ground plane. Each
//    cell holds a column of voxels over the height band [obstacle_min_z_m, obstacle_max_z_m]
//    (column_bin_height_m each, OctoMap's sensor model), every ray is walked through them in 3D,
//    and a cell is occupied when a voxel of its column is, free when one is known and none is
//    occupied (the projection of octomap_server), without an octree.
//  * kGrid2D (the 2D fast path): every ray is projected onto the grid and walked in 2D with
//    log-odds hit/miss updates and clamping; obstacles are the endpoints inside the height band
//    (map frame). A beam passing above a low obstacle clears the obstacle's cells here, so over
//    many scans the misses outvote the hits on the side of a bed, a sofa or a table top.
//  * kOctomap: the points go into an OctoMap (3D ray casting, max range), and the grid is the
//    projection of the voxels whose centres lie in the same height band; the OctoMap can be saved
//    as a .bt file.
// The grid follows nav_msgs/OccupancyGrid (see grid.hpp): -1 unknown, 0 free, 100 occupied. Its
// origin stays on multiples of resolution_m, so cells keep their world position when it grows.
#pragma once

#include <Eigen/Geometry>

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "segue/core/grid.hpp"

namespace segue {

//! Parameters of the occupancy mapper. Fields carry their units; heights are map-frame z.
struct OccupancyMapperConfig {
  enum class Backend { kColumns, kGrid2D, kOctomap };

  //! Which backend builds the grid: voxel columns (the paper's projected 3D map), the 2D fast
  //! path, or OctoMap with projection.
  Backend backend = Backend::kColumns;
  //! Edge of a 2D grid cell [m].
  double resolution_m = 0.05;
  //! Edge of an OctoMap leaf voxel [m] (octomap backend only).
  double octomap_resolution_m = 0.05;
  //! Height of one voxel of a cell's column [m] (columns backend only): OctoMap's leaf edge.
  double column_bin_height_m = 0.05;
  //! Points nearer the sensor origin than this are dropped (counted) [m].
  double min_range_m = 0.0;
  //! Rays longer than this are cut here: free space up to the cut, no obstacle [m]. The
  //! default is a stated indoor range for the VLP-16 (datasheet: 100 m): 30 m is longer than any
  //! room or corridor of the worlds, so every beam that hits a wall indoors maps its whole way,
  //! and it bounds the grid a beam through an open door or window can grow.
  double max_range_m = 30.0;
  //! Bottom of the obstacle band: endpoints below are floor and only clear space [m, map z].
  double obstacle_min_z_m = 0.10;
  //! Top of the obstacle band: endpoints above are ceiling/overhang [m, map z].
  double obstacle_max_z_m = 1.80;
  //! Columns and 2D backends: a ray to a point above the band clears cells up to where it
  //! leaves the band (true: the paper's grid, 3D LiDAR data projected onto the ground plane,
  //! where every beam clears what it passes within the band), or is ignored (false). The
  //! octomap backend always ray-casts such rays in 3D.
  bool clear_rays_above_band = true;
  //! Columns and 2D backends: a ray clears cells only where it is at most this high (map z) [m];
  //! its endpoint still counts (hit or floor). Infinity (the default, the paper's projection):
  //! every ray clears its whole path within the band. A finite value is the "low-beam clearing"
  //! option (kLowBeamClearMaxZ_m, 5 cm above the VLP-16): an ascending beam that passes above a low
  //! obstacle (a bed or a sofa lower than the beam) shows nothing about the column below it, so
  //! such cells stay unknown instead of becoming free. That is the safer grid for navigation
  //! (nothing the LiDAR has not seen from the side is called free); the metrics use the paper's.
  double clear_max_z_m = std::numeric_limits<double>::infinity();
  //! Probability of occupancy after a hit / after a miss (OctoMap's sensor model) [0..1].
  double prob_hit = 0.7;
  double prob_miss = 0.4;
  //! Log-odds clamping bounds, as probabilities [0..1].
  double clamp_min_prob = 0.12;
  double clamp_max_prob = 0.97;
  //! A cell (or voxel) is occupied at or above this probability, free below [0..1].
  double occupied_prob = 0.5;
  //! Drop points inside the box [body_min_sensor_m, body_max_sensor_m] (sensor frame): the
  //! robot's own body.
  bool crop_body = false;
  std::array<double, 3> body_min_sensor_m{{-0.3, -0.3, -0.5}};  //!< [m, sensor frame]
  std::array<double, 3> body_max_sensor_m{{0.3, 0.3, 0.1}};     //!< [m, sensor frame]
  //! When a scan leaves the grid, the grid grows to the scan's extent plus this margin [m].
  double grow_margin_m = 5.0;
  //! A scan that would make the grid wider or taller than this is rejected (std::length_error)
  //! and the map is left as it was: a guard against a wild T_map_sensor [m].
  double max_grid_size_m = 200.0;

  //! Throws std::invalid_argument naming the first bad field; returns *this for
  //! `config_(config.checkValid())`.
  const OccupancyMapperConfig& checkValid() const;
};

//! clear_max_z_m of the low-beam clearing option: 5 cm above the simulated VLP-16 (0.40 m).
constexpr double kLowBeamClearMaxZ_m = 0.45;

//! "columns" | "grid2d" | "octomap" <-> Backend; parseOccupancyBackend throws
//! std::invalid_argument listing them.
OccupancyMapperConfig::Backend parseOccupancyBackend(const std::string& name);
std::string toString(OccupancyMapperConfig::Backend backend);

//! What happened to the points of one scan (or, summed, of all scans).
struct OccupancyScanStats {
  std::size_t scans = 0;              //!< scans inserted (1 for one scan's stats)
  std::size_t points_in = 0;          //!< points offered
  std::size_t dropped_nonfinite = 0;  //!< NaN or Inf coordinates
  std::size_t dropped_body = 0;       //!< inside the body crop box
  std::size_t dropped_min_range = 0;  //!< nearer than min_range_m (or at the sensor origin)
  std::size_t points_used = 0;        //!< rays given to the backend
  std::size_t obstacle_points = 0;    //!< endpoints in the height band within max range
  std::size_t floor_points = 0;       //!< endpoints below the band (clear space only)
  std::size_t above_band_points = 0;  //!< endpoints above the band
  std::size_t truncated_rays = 0;     //!< rays cut at max_range_m
  std::size_t cells_changed = 0;      //!< grid cells whose value changed
  std::size_t grid_growths = 0;       //!< times the grid grew
  double seconds = 0.0;               //!< wall time of insertScan [s]

  OccupancyScanStats& operator+=(const OccupancyScanStats& o);
};

//! Builds the 2D occupancy grid from LiDAR scans. Deterministic; not thread-safe (one writer).
class OccupancyMapper {
 public:
  static constexpr int8_t kUnknown = -1;
  static constexpr int8_t kFree = 0;
  static constexpr int8_t kOccupied = 100;

  //! Validates the config (std::invalid_argument on a bad field).
  explicit OccupancyMapper(const OccupancyMapperConfig& config);
  ~OccupancyMapper();
  OccupancyMapper(const OccupancyMapper&) = delete;
  OccupancyMapper& operator=(const OccupancyMapper&) = delete;
  OccupancyMapper(OccupancyMapper&&) noexcept;
  OccupancyMapper& operator=(OccupancyMapper&&) noexcept;

  //! Inserts one scan: `num_points` points in the sensor frame [m], point i at
  //! xyz[i * stride_floats + {0, 1, 2}] (stride 3 for packed xyz, 4 for pcl::PointXYZ), and the
  //! sensor pose. NaN/Inf points, body points and points nearer than min_range_m are dropped and
  //! counted. Throws std::invalid_argument for a non-rigid or non-finite T_map_sensor or a stride
  //! below 3, and std::length_error when the grid would exceed max_grid_size_m; the map is
  //! unchanged then.
  OccupancyScanStats insertScan(const float* xyz, std::size_t num_points, std::size_t stride_floats,
                                const Eigen::Isometry3d& T_map_sensor);
  OccupancyScanStats insertScan(const std::vector<Eigen::Vector3f>& points_sensor,
                                const Eigen::Isometry3d& T_map_sensor);

  //! Geometry of the grid (0 x 0 before the first scan).
  const GridGeometry& geometry() const;
  //! Row-major cell values (height x width): -1 unknown, 0 free, 100 occupied.
  const std::vector<int8_t>& data() const;
  //! Increases whenever a cell value changes or the grid grows (publish-on-change).
  std::uint64_t revision() const;
  //! Sum of the stats of every inserted scan.
  const OccupancyScanStats& totals() const;
  const OccupancyMapperConfig& config() const;

  //! Whether an OctoMap is kept (the octomap backend).
  bool hasOctomap() const;
  //! Writes the OctoMap as a binary .bt file (max-likelihood); throws std::runtime_error without
  //! an OctoMap or when the file cannot be written.
  void saveOctomap(const std::string& path) const;
  //! Calls visit(x_m, y_m, z_m, size_m) for each occupied OctoMap leaf (centre and edge, map
  //! frame); nothing without an OctoMap.
  void forEachOccupiedVoxel(
      const std::function<void(double x_m, double y_m, double z_m, double size_m)>& visit) const;
  //! A 64-bit hash (FNV-1a) of the whole map state: the grid's geometry and cells and the
  //! backend's own per-cell state (the columns backend: every voxel's log-odds and each column's
  //! count of occupied voxels). Equal maps give equal digests: regression checks that a change
  //! of an implementation leaves its results bit-identical (bench/occupancy_digest.py).
  std::uint64_t stateDigest() const;

  class Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace segue
