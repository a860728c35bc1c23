// Occupancy mapper: config checks, the front end shared by both backends (filtering, transform,
// ray classification), grid growth, and the 2D fast-path backend.
#include "segue/core/occupancy_mapper.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "occupancy_backend.hpp"
#include "segue/core/line_walk.hpp"

namespace segue {

namespace {

void require(bool ok, const char* message) {
  if (!ok) throw std::invalid_argument(std::string("OccupancyMapperConfig: ") + message);
}

bool finite(double v) { return std::isfinite(v); }

}  // namespace

const OccupancyMapperConfig& OccupancyMapperConfig::checkValid() const {
  require(finite(resolution_m) && resolution_m > 0.0, "resolution_m must be finite and > 0");
  require(finite(octomap_resolution_m) && octomap_resolution_m > 0.0,
          "octomap_resolution_m must be finite and > 0");
  require(finite(column_bin_height_m) && column_bin_height_m > 0.0,
          "column_bin_height_m must be finite and > 0");
  require(backend != Backend::kColumns ||
              (obstacle_max_z_m - obstacle_min_z_m) / column_bin_height_m <= 64.0 + 1e-9,
          "(obstacle_max_z_m - obstacle_min_z_m) / column_bin_height_m must be <= 64 voxels "
          "(columns backend)");
  require(finite(min_range_m) && min_range_m >= 0.0, "min_range_m must be finite and >= 0");
  require(finite(max_range_m) && max_range_m > min_range_m,
          "max_range_m must be finite and > min_range_m");
  require(finite(obstacle_min_z_m) && finite(obstacle_max_z_m) && obstacle_min_z_m < obstacle_max_z_m,
          "obstacle_min_z_m must be < obstacle_max_z_m (both finite)");
  require(finite(prob_hit) && prob_hit > 0.5 && prob_hit < 1.0, "prob_hit must be in (0.5, 1)");
  require(finite(prob_miss) && prob_miss > 0.0 && prob_miss < 0.5, "prob_miss must be in (0, 0.5)");
  require(finite(clamp_min_prob) && clamp_min_prob > 0.0 && clamp_min_prob < 0.5,
          "clamp_min_prob must be in (0, 0.5)");
  require(finite(clamp_max_prob) && clamp_max_prob > 0.5 && clamp_max_prob < 1.0,
          "clamp_max_prob must be in (0.5, 1)");
  require(finite(occupied_prob) && occupied_prob > clamp_min_prob && occupied_prob < clamp_max_prob,
          "occupied_prob must lie strictly between clamp_min_prob and clamp_max_prob");
  if (crop_body) {
    for (int i = 0; i < 3; ++i) {
      require(finite(body_min_sensor_m[i]) && finite(body_max_sensor_m[i]) &&
                  body_min_sensor_m[i] < body_max_sensor_m[i],
              "body_min_sensor_m must be < body_max_sensor_m on every axis (both finite)");
    }
  }
  require(!std::isnan(clear_max_z_m), "clear_max_z_m must not be NaN (infinity: no limit)");
  require(finite(grow_margin_m) && grow_margin_m >= 0.0, "grow_margin_m must be finite and >= 0");
  require(finite(max_grid_size_m) && max_grid_size_m >= 2.0 * max_range_m,
          "max_grid_size_m must be finite and >= 2 * max_range_m");
  require(max_grid_size_m / resolution_m <= 100000.0,
          "max_grid_size_m / resolution_m must be <= 100000 cells");
  if (backend == Backend::kOctomap) {
    // OctoMap keys are 16 bit: coordinates within +-32768 voxels of the origin.
    require(max_grid_size_m / octomap_resolution_m < 32768.0,
            "max_grid_size_m / octomap_resolution_m must be < 32768 (OctoMap's key range)");
  }
  return *this;
}

OccupancyMapperConfig::Backend parseOccupancyBackend(const std::string& name) {
  if (name == "columns") return OccupancyMapperConfig::Backend::kColumns;
  if (name == "grid2d") return OccupancyMapperConfig::Backend::kGrid2D;
  if (name == "octomap") return OccupancyMapperConfig::Backend::kOctomap;
  throw std::invalid_argument(
      "OccupancyMapperConfig: backend must be 'columns', 'grid2d' or 'octomap', got '" + name +
      "'");
}

std::string toString(OccupancyMapperConfig::Backend backend) {
  switch (backend) {
    case OccupancyMapperConfig::Backend::kColumns: return "columns";
    case OccupancyMapperConfig::Backend::kGrid2D: return "grid2d";
    case OccupancyMapperConfig::Backend::kOctomap: return "octomap";
  }
  return "?";
}

OccupancyScanStats& OccupancyScanStats::operator+=(const OccupancyScanStats& o) {
  scans += o.scans;
  points_in += o.points_in;
  dropped_nonfinite += o.dropped_nonfinite;
  dropped_body += o.dropped_body;
  dropped_min_range += o.dropped_min_range;
  points_used += o.points_used;
  obstacle_points += o.obstacle_points;
  floor_points += o.floor_points;
  above_band_points += o.above_band_points;
  truncated_rays += o.truncated_rays;
  cells_changed += o.cells_changed;
  grid_growths += o.grid_growths;
  seconds += o.seconds;
  return *this;
}

namespace occupancy_detail {

void Backend::saveOctomap(const std::string& /*path*/) const {
  throw std::runtime_error(
      "OccupancyMapper: no OctoMap to save (only backend 'octomap' keeps one; this one is '" +
      name_ + "')");
}

namespace {

//! The 2D fast path: log-odds per cell, one update per cell per scan (a hit wins over misses in
//! the same scan, as OctoMap's computeUpdate does), clamped.
class Grid2DBackend final : public Backend {
 public:
  explicit Grid2DBackend(const OccupancyMapperConfig& c)
      : l_hit_(probToLogOdds(c.prob_hit)),
        l_miss_(probToLogOdds(c.prob_miss)),
        l_min_(probToLogOdds(c.clamp_min_prob)),
        l_max_(probToLogOdds(c.clamp_max_prob)),
        l_occupied_(probToLogOdds(c.occupied_prob)) {}

  void onGrow(int old_w, int old_h, int new_w, int new_h, int dx, int dy) override {
    regrowLayer<float>(logodds_, old_w, old_h, new_w, new_h, dx, dy, 0.0f);
    regrowLayer<std::uint32_t>(stamp_, old_w, old_h, new_w, new_h, dx, dy, 0u);
  }

  void insert(const PreparedScan& scan, GridStore& grid, OccupancyScanStats& stats) override {
    if (scan_id_ >= (std::numeric_limits<std::uint32_t>::max() >> 1) - 1) {
      std::fill(stamp_.begin(), stamp_.end(), 0u);
      scan_id_ = 0;
    }
    ++scan_id_;
    // Tags grow with every scan, so "stamp >= hit_tag" means "touched in this scan".
    const std::uint32_t hit_tag = 2u * scan_id_;
    const std::uint32_t miss_tag = hit_tag + 1u;
    const GridGeometry& g = grid.geometry;
    const std::size_t w = static_cast<std::size_t>(g.width);
    std::uint32_t* stamp = stamp_.data();
    float* logodds = logodds_.data();

    hit_cells_.clear();
    for (const Ray2D& r : scan.rays) {
      if (r.kind != RayKind::kHit) continue;
      const std::size_t idx = g.index(g.cellX(r.end_x_m), g.cellY(r.end_y_m));
      if (stamp[idx] != hit_tag) {
        stamp[idx] = hit_tag;
        hit_cells_.push_back(idx);
      }
    }

    std::size_t changed = 0;
    const float l_miss = l_miss_, l_min = l_min_, l_occupied = l_occupied_;
    auto miss = [&](int cx, int cy) {
      const std::size_t idx = static_cast<std::size_t>(cy) * w + static_cast<std::size_t>(cx);
      if (stamp[idx] >= hit_tag) return;  // already hit or cleared in this scan
      stamp[idx] = miss_tag;
      const float l = std::max(logodds[idx] + l_miss, l_min);
      logodds[idx] = l;
      grid.set(idx, l >= l_occupied ? OccupancyMapper::kOccupied : OccupancyMapper::kFree, changed);
    };
    const double sx = g.toCellX(scan.origin_map_m.x());
    const double sy = g.toCellY(scan.origin_map_m.y());
    for (const Ray2D& r : scan.rays) {
      if (r.kind == RayKind::kIgnored) continue;
      const double ex = g.toCellX(r.end_x_m), ey = g.toCellY(r.end_y_m);
      if (r.clear_from <= 0.0 && r.clear_to >= 1.0) {
        walkLine2D(sx, sy, ex, ey, r.kind == RayKind::kClearToEnd, miss);
      } else if (r.clear_to > r.clear_from) {  // only the part of the way low enough clears
        walkLine2D(sx + r.clear_from * (ex - sx), sy + r.clear_from * (ey - sy),
                   sx + r.clear_to * (ex - sx), sy + r.clear_to * (ey - sy),
                   r.kind == RayKind::kClearToEnd && r.clear_to >= 1.0, miss);
      }
    }

    for (std::size_t idx : hit_cells_) {
      const float l = std::min(logodds[idx] + l_hit_, l_max_);
      logodds[idx] = l;
      grid.set(idx, l >= l_occupied ? OccupancyMapper::kOccupied : OccupancyMapper::kFree, changed);
    }
    stats.cells_changed += changed;
  }

 private:
  float l_hit_, l_miss_, l_min_, l_max_, l_occupied_;
  std::vector<float> logodds_;
  std::vector<std::uint32_t> stamp_;
  std::vector<std::size_t> hit_cells_;
  std::uint32_t scan_id_ = 0;
};

}  // namespace

std::unique_ptr<Backend> makeGrid2DBackend(const OccupancyMapperConfig& config) {
  return std::make_unique<Grid2DBackend>(config);
}

}  // namespace occupancy_detail

// ---------------------------------------------------------------------------------------------
// OccupancyMapper
// ---------------------------------------------------------------------------------------------

class OccupancyMapper::Impl {
 public:
  explicit Impl(const OccupancyMapperConfig& config) : config_(config.checkValid()) {
    grid_.geometry.resolution_m = config_.resolution_m;
    switch (config_.backend) {
      case OccupancyMapperConfig::Backend::kOctomap:
        backend_ = occupancy_detail::makeOctomapBackend(config_);
        break;
      case OccupancyMapperConfig::Backend::kGrid2D:
        backend_ = occupancy_detail::makeGrid2DBackend(config_);
        break;
      case OccupancyMapperConfig::Backend::kColumns:
        backend_ = occupancy_detail::makeColumnsBackend(config_);
        break;
    }
    backend_->setName(toString(config_.backend));
  }

  OccupancyScanStats insertScan(const float* xyz, std::size_t n, std::size_t stride,
                                const Eigen::Isometry3d& T_map_sensor) {
    const auto t0 = std::chrono::steady_clock::now();
    if (stride < 3) throw std::invalid_argument("OccupancyMapper::insertScan: stride_floats must be >= 3");
    if (n > 0 && xyz == nullptr) throw std::invalid_argument("OccupancyMapper::insertScan: null points");
    checkRigid(T_map_sensor);

    OccupancyScanStats stats;
    stats.scans = 1;
    stats.points_in = n;
    prepare(xyz, n, stride, T_map_sensor, stats);
    if (scan_.rays.empty()) {  // nothing usable: the map (and its extent) stays as it is
      stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      totals_ += stats;
      return stats;
    }
    const double pad = backend_->footprintMargin_m();
    const double z = T_map_sensor.translation().z(), reach = config_.max_range_m + pad;
    backend_->checkExtent(Eigen::Vector3d(bbox_min_.x() - pad, bbox_min_.y() - pad, z - reach),
                          Eigen::Vector3d(bbox_max_.x() + pad, bbox_max_.y() + pad, z + reach));
    growFor(stats);  // may throw std::length_error; nothing has changed yet
    backend_->insert(scan_, grid_, stats);
    if (stats.cells_changed > 0 || stats.grid_growths > 0) ++revision_;
    stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    totals_ += stats;
    return stats;
  }

  const OccupancyMapperConfig& config() const { return config_; }
  const occupancy_detail::GridStore& grid() const { return grid_; }
  std::uint64_t revision() const { return revision_; }
  const OccupancyScanStats& totals() const { return totals_; }
  const occupancy_detail::Backend& backend() const { return *backend_; }

 private:
  static void checkRigid(const Eigen::Isometry3d& T) {
    const Eigen::Matrix4d& m = T.matrix();
    if (!m.allFinite())
      throw std::invalid_argument("OccupancyMapper::insertScan: T_map_sensor is not finite");
    const Eigen::Matrix3d R = m.topLeftCorner<3, 3>();
    const double err = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    if (err > 1e-5 || R.determinant() < 0.0) {
      throw std::invalid_argument(
          "OccupancyMapper::insertScan: T_map_sensor's rotation is not orthonormal (not rigid)");
    }
  }

  //! Drops bad points, transforms into the map frame, classifies each ray.
  void prepare(const float* xyz, std::size_t n, std::size_t stride, const Eigen::Isometry3d& T,
               OccupancyScanStats& stats) {
    using occupancy_detail::Ray2D;
    using occupancy_detail::RayKind;
    const OccupancyMapperConfig& c = config_;
    const Eigen::Matrix3d R = T.linear();
    const Eigen::Vector3d o = T.translation();
    scan_.origin_map_m = o;
    scan_.points_map_m.clear();
    scan_.rays.clear();
    scan_.points_map_m.reserve(n);
    scan_.rays.reserve(n);
    const double min_range = std::max(c.min_range_m, 1e-6);
    bbox_min_ = o.head<2>();
    bbox_max_ = o.head<2>();
    for (std::size_t i = 0; i < n; ++i) {
      const float* q = xyz + i * stride;
      if (!std::isfinite(q[0]) || !std::isfinite(q[1]) || !std::isfinite(q[2])) {
        ++stats.dropped_nonfinite;
        continue;
      }
      const Eigen::Vector3d p_s(q[0], q[1], q[2]);
      if (c.crop_body && p_s.x() >= c.body_min_sensor_m[0] && p_s.x() <= c.body_max_sensor_m[0] &&
          p_s.y() >= c.body_min_sensor_m[1] && p_s.y() <= c.body_max_sensor_m[1] &&
          p_s.z() >= c.body_min_sensor_m[2] && p_s.z() <= c.body_max_sensor_m[2]) {
        ++stats.dropped_body;
        continue;
      }
      const double range = p_s.norm();
      if (range < min_range) {
        ++stats.dropped_min_range;
        continue;
      }
      const Eigen::Vector3d p_m = R * p_s + o;
      scan_.points_map_m.push_back(p_m.cast<float>());
      ++stats.points_used;

      Eigen::Vector3d end = p_m;
      const bool truncated = range > c.max_range_m;
      if (truncated) {
        end = o + (p_m - o) * (c.max_range_m / range);
        ++stats.truncated_rays;
      }
      // The backends may touch anything between the origin and the (cut) end.
      bbox_min_ = bbox_min_.cwiseMin(end.head<2>());
      bbox_max_ = bbox_max_.cwiseMax(end.head<2>());

      RayKind kind;
      if (end.z() > c.obstacle_max_z_m) {
        ++stats.above_band_points;
        kind = RayKind::kIgnored;
        if (c.clear_rays_above_band && o.z() < c.obstacle_max_z_m) {
          end = o + (end - o) * ((c.obstacle_max_z_m - o.z()) / (end.z() - o.z()));
          kind = RayKind::kClearBeforeEnd;
        }
      } else if (truncated) {
        kind = RayKind::kClearBeforeEnd;
      } else if (end.z() < c.obstacle_min_z_m) {
        ++stats.floor_points;
        kind = RayKind::kClearToEnd;
      } else {
        ++stats.obstacle_points;
        kind = RayKind::kHit;
      }
      Ray2D ray{end.x(), end.y(), kind};
      ray.end_z_m = end.z();
      if (kind != RayKind::kIgnored && std::isfinite(c.clear_max_z_m)) {
        // the way is the segment o -> end; z is linear along it
        const double zc = c.clear_max_z_m, z0 = o.z(), z1 = end.z();
        if (z0 <= zc && z1 <= zc) {
          // all of it is low enough
        } else if (z0 > zc && z1 > zc) {
          ray.clear_from = ray.clear_to = 1.0;  // none of it
        } else if (z1 > z0) {
          ray.clear_to = (zc - z0) / (z1 - z0);  // ascending: clears until it rises past zc
        } else {
          ray.clear_from = (z0 - zc) / (z0 - z1);  // descending from above zc
        }
      }
      scan_.rays.push_back(ray);
    }
  }

  //! Grows the grid so that every cell the scan may touch lies inside, with one spare cell.
  void growFor(OccupancyScanStats& stats) {
    const double res = config_.resolution_m;
    const double pad = backend_->footprintMargin_m();
    const long need_x0 = static_cast<long>(std::floor((bbox_min_.x() - pad) / res)) - 1;
    const long need_y0 = static_cast<long>(std::floor((bbox_min_.y() - pad) / res)) - 1;
    const long need_x1 = static_cast<long>(std::floor((bbox_max_.x() + pad) / res)) + 1;  // incl.
    const long need_y1 = static_cast<long>(std::floor((bbox_max_.y() + pad) / res)) + 1;
    GridGeometry& g = grid_.geometry;
    const bool empty = g.width == 0 || g.height == 0;
    const long cur_x1 = grid_.gx0 + g.width - 1;
    const long cur_y1 = grid_.gy0 + g.height - 1;
    if (!empty && need_x0 >= grid_.gx0 && need_y0 >= grid_.gy0 && need_x1 <= cur_x1 &&
        need_y1 <= cur_y1) {
      return;
    }
    const long max_cells = static_cast<long>(std::floor(config_.max_grid_size_m / res));
    // Tight union first (must fit), then with the growth margin (clamped to the limit).
    long x0 = empty ? need_x0 : std::min(need_x0, grid_.gx0);
    long y0 = empty ? need_y0 : std::min(need_y0, grid_.gy0);
    long x1 = empty ? need_x1 : std::max(need_x1, cur_x1);
    long y1 = empty ? need_y1 : std::max(need_y1, cur_y1);
    if (x1 - x0 + 1 > max_cells || y1 - y0 + 1 > max_cells) {
      std::ostringstream os;
      os << "OccupancyMapper::insertScan: the grid would grow to " << (x1 - x0 + 1) * res << " x "
         << (y1 - y0 + 1) * res << " m, beyond max_grid_size_m = " << config_.max_grid_size_m
         << " m (is T_map_sensor right?); scan rejected";
      throw std::length_error(os.str());
    }
    const long margin = static_cast<long>(std::ceil(config_.grow_margin_m / res));
    auto expand = [&](long& lo, long& hi, long need_lo, long need_hi, long cur_lo, long cur_hi) {
      const long new_lo = (empty || need_lo < cur_lo) ? lo - margin : lo;
      const long new_hi = (empty || need_hi > cur_hi) ? hi + margin : hi;
      if (new_hi - new_lo + 1 <= max_cells) {
        lo = new_lo;
        hi = new_hi;
      }
    };
    expand(x0, x1, need_x0, need_x1, grid_.gx0, cur_x1);
    expand(y0, y1, need_y0, need_y1, grid_.gy0, cur_y1);

    const int old_w = g.width, old_h = g.height;
    const int new_w = static_cast<int>(x1 - x0 + 1), new_h = static_cast<int>(y1 - y0 + 1);
    const int dx = empty ? 0 : static_cast<int>(grid_.gx0 - x0);
    const int dy = empty ? 0 : static_cast<int>(grid_.gy0 - y0);
    occupancy_detail::regrowLayer<std::int8_t>(grid_.data, old_w, old_h, new_w, new_h, dx, dy,
                                                OccupancyMapper::kUnknown);
    backend_->onGrow(old_w, old_h, new_w, new_h, dx, dy);
    grid_.gx0 = x0;
    grid_.gy0 = y0;
    g.width = new_w;
    g.height = new_h;
    g.origin_x_m = static_cast<double>(x0) * res;
    g.origin_y_m = static_cast<double>(y0) * res;
    ++stats.grid_growths;
  }

  OccupancyMapperConfig config_;
  std::unique_ptr<occupancy_detail::Backend> backend_;
  occupancy_detail::GridStore grid_;
  occupancy_detail::PreparedScan scan_;
  Eigen::Vector2d bbox_min_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d bbox_max_ = Eigen::Vector2d::Zero();
  std::uint64_t revision_ = 0;
  OccupancyScanStats totals_;
};

OccupancyMapper::OccupancyMapper(const OccupancyMapperConfig& config)
    : impl_(std::make_unique<Impl>(config)) {}
OccupancyMapper::~OccupancyMapper() = default;
OccupancyMapper::OccupancyMapper(OccupancyMapper&&) noexcept = default;
OccupancyMapper& OccupancyMapper::operator=(OccupancyMapper&&) noexcept = default;

OccupancyScanStats OccupancyMapper::insertScan(const float* xyz, std::size_t num_points,
                                               std::size_t stride_floats,
                                               const Eigen::Isometry3d& T_map_sensor) {
  return impl_->insertScan(xyz, num_points, stride_floats, T_map_sensor);
}

OccupancyScanStats OccupancyMapper::insertScan(const std::vector<Eigen::Vector3f>& points_sensor,
                                               const Eigen::Isometry3d& T_map_sensor) {
  // Eigen::Vector3f is three packed floats (no alignment padding).
  static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float), "Vector3f must be packed");
  return impl_->insertScan(points_sensor.empty() ? nullptr : points_sensor.front().data(),
                           points_sensor.size(), 3, T_map_sensor);
}

const GridGeometry& OccupancyMapper::geometry() const { return impl_->grid().geometry; }
const std::vector<int8_t>& OccupancyMapper::data() const { return impl_->grid().data; }
std::uint64_t OccupancyMapper::revision() const { return impl_->revision(); }
const OccupancyScanStats& OccupancyMapper::totals() const { return impl_->totals(); }
const OccupancyMapperConfig& OccupancyMapper::config() const { return impl_->config(); }
bool OccupancyMapper::hasOctomap() const { return impl_->backend().hasOctomap(); }
void OccupancyMapper::saveOctomap(const std::string& path) const {
  impl_->backend().saveOctomap(path);
}
void OccupancyMapper::forEachOccupiedVoxel(
    const std::function<void(double, double, double, double)>& visit) const {
  impl_->backend().forEachOccupiedVoxel(visit);
}
std::uint64_t OccupancyMapper::stateDigest() const {
  using occupancy_detail::fnv1a;
  const auto& grid = impl_->grid();
  const GridGeometry& g = grid.geometry;
  std::uint64_t h = occupancy_detail::kFnvOffset;
  const long geo[4] = {g.width, g.height, grid.gx0, grid.gy0};
  h = fnv1a(h, geo, sizeof(geo));
  h = fnv1a(h, grid.data.data(), grid.data.size());
  return impl_->backend().digest(h);
}

}  // namespace segue
