// The columns backend of the occupancy mapper: the paper's grid, a 3D LiDAR map projected onto
// the ground plane, without an octree.
//
// Every grid cell holds a column of voxels over the obstacle band [obstacle_min_z_m,
// obstacle_max_z_m], column_bin_height_m high each (at most 64), with OctoMap's sensor model:
// log-odds per voxel, one update per voxel per scan (a hit wins over misses), clamped. What a
// scan did to a column is a pair of 64-bit masks, so the many rays that cross a cell near the
// sensor cost a mask test each; a third mask, kept across scans, holds the voxels at the
// clamping minimum, which a miss leaves as they are (most of the free space of a mapped
// area): their misses cost that test too, without reading the column. A ray is walked in 3D
// through these voxels: in each 2D cell that it crosses (Amanatides & Woo, as walkLine2D), the
// voxels between its heights at the cell's entry and exit are missed; its endpoint's voxel is hit.
// A cell of the output grid is occupied when any voxel of its column is occupied, free when some
// voxel is known and none is occupied, and unknown otherwise: the projection OctoMap-based
// mappers make (octomap_server's projected map). A beam that passes above a low obstacle (the
// top of a bed, a sofa, a table) therefore clears the voxels it passes and leaves the obstacle's
// voxels below it occupied, where the 2D fast path would let its misses outvote the hits on the
// obstacle's side.
//
// The rays of a firing column are walked as a group (column_walk.hpp): the 2D cells once, then
// each ray over them run by run of constant voxel, which gives the plain cell-by-cell walk's
// masks bit for bit (test_column_walk.cpp; bench/occupancy_digest.py checks whole maps).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "column_walk.hpp"
#include "occupancy_backend.hpp"

namespace segue::occupancy_detail {

namespace {

class ColumnsBackend final : public Backend {
 public:
  ColumnsBackend(const OccupancyMapperConfig& c, const ColumnsOptions& options)
      : skip_settled_(options.skip_settled_misses),
        l_hit_(quantize(probToLogOdds(c.prob_hit))),
        l_miss_(quantize(probToLogOdds(c.prob_miss))),
        l_min_(quantize(probToLogOdds(c.clamp_min_prob))),
        l_max_(quantize(probToLogOdds(c.clamp_max_prob))),
        l_occupied_(quantize(probToLogOdds(c.occupied_prob))),
        z_min_(c.obstacle_min_z_m),
        bin_m_(c.column_bin_height_m),
        bins_(std::max(1, static_cast<int>(std::ceil(
                              (c.obstacle_max_z_m - c.obstacle_min_z_m) / c.column_bin_height_m -
                              1e-9)))) {}

  void onGrow(int old_w, int old_h, int new_w, int new_h, int dx, int dy) override {
    // Each cell's column is `bins_` consecutive voxels: a row of cells is a row of voxels.
    regrowLayer<std::int8_t>(logodds_, old_w * bins_, old_h, new_w * bins_, new_h, dx * bins_,
                             dy, kUnknownVoxel);
    regrowLayer<CellScan>(cell_scan_, old_w, old_h, new_w, new_h, dx, dy, CellScan{});
    regrowLayer<std::uint8_t>(occupied_, old_w, old_h, new_w, new_h, dx, dy, 0);
  }

  void insert(const PreparedScan& scan, GridStore& grid, OccupancyScanStats& stats) override {
    const GridGeometry& g = grid.geometry;
    const std::size_t w = static_cast<std::size_t>(g.width);
    const std::size_t nb = static_cast<std::size_t>(bins_);
    std::size_t changed = 0;
    hit_cells_.clear();
    missed_cells_.clear();
    // Voxel b of a cell moves to log-odds l: keep the cell's count of occupied voxels.
    auto update = [&](std::size_t cell, int b, int l) {
      std::int8_t& v = logodds_[cell * nb + static_cast<std::size_t>(b)];
      const int was = v != kUnknownVoxel && v >= l_occupied_;
      const int now = l >= l_occupied_;
      v = static_cast<std::int8_t>(l);
      occupied_[cell] = static_cast<std::uint8_t>(occupied_[cell] + now - was);
    };
    // The output cell after a cell's updates: occupied when any voxel of its column is, else
    // free (a voxel is known now). Setting it once after several voxels of one kind (all
    // misses, or all hits) changes it as often as setting it after each: the count moves one
    // way, so the cell flips at most once, from what it was to what it is now.
    auto project = [&](std::size_t cell) {
      grid.set(cell, occupied_[cell] > 0 ? OccupancyMapper::kOccupied : OccupancyMapper::kFree,
               changed);
    };
    // Hits are marked first, so that the misses of this scan skip their voxels (a hit wins).
    for (const Ray2D& r : scan.rays) {
      if (r.kind != RayKind::kHit) continue;
      const int b = bin(r.end_z_m);
      if (b < 0) continue;  // on the band's edge, outside it after rounding
      const std::size_t cell = g.index(g.cellX(r.end_x_m), g.cellY(r.end_y_m));
      CellScan& cs = cell_scan_[cell];
      if (cs.hit == 0) hit_cells_.push_back(cell);
      cs.hit |= std::uint64_t{1} << b;
    }

    const double sx = g.toCellX(scan.origin_map_m.x());
    const double sy = g.toCellY(scan.origin_map_m.y());
    const double sz = scan.origin_map_m.z();
    const int l_miss = l_miss_, l_min = l_min_, l_occupied = l_occupied_;
    // Voxels at the clamping minimum stay there when missed (max(l_min + l_miss, l_min) =
    // l_min: l_miss <= 0), their cell's count of occupied voxels and output cell with them (the
    // output cell of a cell with a known voxel is always its column's projection): skipping
    // them leaves the map bit for bit as it is (skip_settled_misses off: the plain updates).
    const std::uint64_t settled_filter = skip_settled_ ? ~std::uint64_t{0} : 0u;
    // Misses the voxels of `mask` in a cell that this scan has not hit or missed yet.
    auto miss_mask = [&](std::size_t cell, std::uint64_t mask) {
      if (mask == 0) return;
      CellScan& cs = cell_scan_[cell];
      std::uint64_t fresh = mask & ~(cs.hit | cs.miss | (cs.settled & settled_filter));
      if (fresh == 0) return;  // every voxel already hit or missed in this scan, or settled
      if (cs.miss == 0) missed_cells_.push_back(cell);
      cs.miss |= fresh;
      // update() for each voxel, with the cell's count and mask in registers (the int8 stores
      // may alias them in memory): the count moves by the sum of the voxels' changes; a missed
      // voxel ends at the minimum or above it, so the mask only gains bits.
      std::int8_t* column = logodds_.data() + cell * nb;
      int occupied_change = 0;
      std::uint64_t at_min = 0;
      while (fresh != 0) {
        const int b = __builtin_ctzll(fresh);
        fresh &= fresh - 1;
        const int v = column[b];
        const int l = std::max((v == kUnknownVoxel ? 0 : v) + l_miss, l_min);
        // (an unknown voxel, -128, is below any quantized l_occupied: no test for it)
        occupied_change += (l >= l_occupied) - (v >= l_occupied);
        column[b] = static_cast<std::int8_t>(l);
        at_min |= static_cast<std::uint64_t>(l == l_min) << b;
      }
      occupied_[cell] = static_cast<std::uint8_t>(occupied_[cell] + occupied_change);
      cs.settled |= at_min;
      project(cell);
    };

    // The state of a cell that the walk will reach soon: fetch it into the cache now.
    auto prefetch = [&](std::size_t cell) {
      __builtin_prefetch(&cell_scan_[cell], 1);
      const std::int8_t* column = logodds_.data() + cell * nb;
      __builtin_prefetch(column, 1);
      __builtin_prefetch(column + nb - 1, 1);
    };

    // Rays that leave the sensor in the same 2D direction (a firing column of a spinning LiDAR:
    // its rings differ only in elevation) cross the same cells: they are walked once, as a group,
    // and each cell gets the union of the voxels its members pass. A ray joins the group while
    // its end lies within kGroupDeviationCells of the group's line (so no member is walked more
    // than that far from its own line), in the same direction; points that do not come
    // column by column only make smaller groups.
    std::size_t i = 0;
    const std::size_t n = scan.rays.size();
    while (i < n) {
      group_.clear();
      double ux = 0.0, uy = 0.0;
      for (; i < n && group_.size() < kMaxColumnGroup; ++i) {
        const Ray2D& r = scan.rays[i];
        if (r.kind == RayKind::kIgnored || r.clear_to <= r.clear_from) continue;
        const double vx = g.toCellX(r.end_x_m) - sx, vy = g.toCellY(r.end_y_m) - sy;
        const double len = std::hypot(vx, vy);
        if (group_.empty()) {
          if (len < 1e-9) {  // straight up or down: its own cell only
            const ColumnRay m = member(r, 1e-9, sz);
            walker_.walk(sx, sy, 1.0, 0.0, &m, 1, w, bins_, miss_mask, prefetch);
            continue;
          }
          ux = vx / len;
          uy = vy / len;
        } else if (vx * ux + vy * uy <= 0.0 || std::abs(vx * uy - vy * ux) > kGroupDeviationCells) {
          break;  // another direction: this ray starts the next group
        }
        group_.push_back(member(r, len, sz));
      }
      if (group_.empty()) continue;
      std::sort(group_.begin(), group_.end(),
                [](const ColumnRay& a, const ColumnRay& b) { return a.len > b.len; });
      walker_.walk(sx, sy, ux, uy, group_.data(), group_.size(), w, bins_, miss_mask,
                   prefetch);
    }

    for (std::size_t k = 0; k < hit_cells_.size(); ++k) {
      if (k + 8 < hit_cells_.size()) prefetch(hit_cells_[k + 8]);
      const std::size_t cell = hit_cells_[k];
      CellScan& cs = cell_scan_[cell];
      std::uint64_t hits = cs.hit;
      while (hits != 0) {
        const int b = __builtin_ctzll(hits);
        hits &= hits - 1;
        const int l = logodds_[cell * nb + static_cast<std::size_t>(b)];
        update(cell, b, std::min((l == kUnknownVoxel ? 0 : l) + l_hit_, l_max_));
      }
      cs.settled &= ~cs.hit;  // a hit raises a voxel above the minimum (or keeps it: clearing
                              // the bit then only costs a miss update)
      project(cell);
    }
    for (std::size_t cell : hit_cells_) cell_scan_[cell].clearScan();  // for the next scan
    for (std::size_t cell : missed_cells_) cell_scan_[cell].clearScan();
    stats.cells_changed += changed;
  }

  std::uint64_t digest(std::uint64_t h) const override {
    h = fnv1a(h, logodds_.data(), logodds_.size());
    return fnv1a(h, occupied_.data(), occupied_.size());
  }

 private:
  //! Log-odds are kept in 1/32 steps in an int8 (the clamped range, logit(0.12) .. logit(0.97),
  //! is -64 .. 111): a column of 34 voxels is one cache line. The steps round the sensor model's
  //! hit and miss by at most 1.6 % (checked against OctoMap's floats in the tests).
  static constexpr double kLogOddsStep = 1.0 / 32.0;
  static constexpr std::int8_t kUnknownVoxel = std::numeric_limits<std::int8_t>::min();
  static int quantize(float l) {
    const long q = std::lround(static_cast<double>(l) / kLogOddsStep);
    return static_cast<int>(std::clamp<long>(q, -127, 127));
  }

  //! The band's bin holding height z [m], or -1 outside the band.
  int bin(double z) const {
    const int b = static_cast<int>(std::floor((z - z_min_) / bin_m_));
    return b >= 0 && b < bins_ ? b : -1;
  }

  ColumnRay member(const Ray2D& r, double len, double sensor_z_m) const {
    return ColumnRay{len,
                     r.clear_from * len,
                     std::min(r.clear_to, 1.0) * len,
                     (sensor_z_m - z_min_) / bin_m_,
                     (r.end_z_m - sensor_z_m) / bin_m_ / len,
                     r.kind == RayKind::kClearBeforeEnd};
  }
  static constexpr double kGroupDeviationCells = 0.1;

  bool skip_settled_;
  int l_hit_, l_miss_, l_min_, l_max_, l_occupied_;
  double z_min_, bin_m_;
  int bins_;
  //! What the scan being inserted did to a cell's column, bit b: voxel b (hit and miss are
  //! zero between scans: the cells it touched are reset at its end), and which of the column's
  //! voxels are at the clamping minimum (kept across scans). One half cache line per cell.
  struct alignas(32) CellScan {
    std::uint64_t hit = 0;
    std::uint64_t miss = 0;
    std::uint64_t settled = 0;
    void clearScan() { hit = miss = 0; }
  };
  std::vector<std::int8_t> logodds_;  //!< per voxel, cell-major (a column is contiguous)
  std::vector<CellScan> cell_scan_;
  std::vector<std::uint8_t> occupied_;  //!< per cell: occupied voxels of its column
  std::vector<std::size_t> hit_cells_, missed_cells_;  //!< cells the scan hit, missed
  std::vector<ColumnRay> group_;
  ColumnGroupWalker walker_;
};

}  // namespace

std::unique_ptr<Backend> makeColumnsBackend(const OccupancyMapperConfig& config,
                                            const ColumnsOptions& options) {
  return std::make_unique<ColumnsBackend>(config, options);
}

}  // namespace segue::occupancy_detail
