// Tests of the columns backend's 3D group walk (src/core/column_walk.hpp): the fast walker
// against the plain walk, bit for bit, on random seeded groups; and the whole backend against a
// per-beam reference (each ray walked on its own line, voxel by voxel, OctoMap's update rule)
// on a small seeded room.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <tuple>
#include <utility>
#include <vector>

#include "../../src/core/column_walk.hpp"
#include "../../src/core/occupancy_backend.hpp"
#include "segue/core/line_walk.hpp"
#include "segue/core/occupancy_mapper.hpp"

namespace {

using segue::GridGeometry;
using segue::OccupancyMapper;
using segue::OccupancyMapperConfig;
using segue::occupancy_detail::ColumnGroupWalker;
using segue::occupancy_detail::ColumnPrefix;
using segue::occupancy_detail::ColumnRay;
using segue::occupancy_detail::walkColumnGroupReference;

constexpr double kPi = 3.14159265358979323846;

using Calls = std::vector<std::pair<std::size_t, std::uint64_t>>;

//! A random group: one firing column (slopes of rings a few degrees apart) or arbitrary rays;
//! sometimes with heights on voxel edges (integer start, slopes in quarters), parts that clear
//! only from or up to somewhere, ends left alone, and a sensor outside the band.
struct GroupCase {
  double x0, y0, ux, uy;
  int bins;
  std::vector<ColumnRay> members;
};

GroupCase randomGroup(std::mt19937& gen) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  GroupCase g;
  const double az = 2.0 * kPi * u(gen);
  g.x0 = 200.0 + 10.0 * u(gen);
  g.y0 = 200.0 + 10.0 * u(gen);
  g.ux = std::cos(az);
  g.uy = std::sin(az);
  g.bins = 1 + static_cast<int>(u(gen) * 64.0) % 64;
  const int kind = static_cast<int>(u(gen) * 4.0);
  const bool on_edges = kind == 3;
  const double bin0 = on_edges ? std::floor(u(gen) * g.bins)
                               : (u(gen) < 0.8 ? u(gen) * g.bins : (u(gen) - 0.5) * 3.0 * g.bins);
  const int count = 1 + static_cast<int>(u(gen) * 16.0);
  for (int k = 0; k < count; ++k) {
    ColumnRay m{};
    m.len = u(gen) < 0.1 ? u(gen) * 3.0 : 1.0 + u(gen) * 180.0;
    if (kind == 0) {  // a firing column: elevations -15 .. 15 deg, voxels as high as cells
      m.bin_slope = std::tan((-15.0 + 2.0 * static_cast<int>(u(gen) * 16.0)) * kPi / 180.0);
    } else if (on_edges) {
      m.bin_slope = (static_cast<int>(u(gen) * 9.0) - 4) * 0.25;
    } else {
      m.bin_slope = (u(gen) - 0.5) * (u(gen) < 0.2 ? 2.0 : 0.2);
    }
    const double r = u(gen);
    m.s_from = r < 0.15 ? u(gen) * m.len : 0.0;
    m.s_end = r > 0.85 ? m.s_from + u(gen) * (m.len - m.s_from) : m.len;
    if (r > 0.5 && r < 0.55) m.s_from = m.s_end = m.len;  // nothing clears
    m.bin0 = bin0;
    m.exclude_end = u(gen) < 0.3;
    g.members.push_back(m);
  }
  std::sort(g.members.begin(), g.members.end(),
            [](const ColumnRay& a, const ColumnRay& b) { return a.len > b.len; });
  return g;
}

TEST(ColumnWalk, FastWalkerGivesThePlainWalksMasksBitForBit) {
  std::mt19937 gen(20261216);
  ColumnGroupWalker walker;
  std::vector<ColumnPrefix> prefix;
  std::size_t calls = 0, cases = 0;
  for (int n = 0; n < 20000; ++n) {
    const GroupCase g = randomGroup(gen);
    const std::size_t width = 1000;
    Calls ref, fast;
    walkColumnGroupReference(g.x0, g.y0, g.ux, g.uy, g.members.data(), g.members.size(), width,
                             g.bins, prefix,
                             [&](std::size_t c, std::uint64_t m) { ref.emplace_back(c, m); });
    walker.walk(g.x0, g.y0, g.ux, g.uy, g.members.data(), g.members.size(), width, g.bins,
                [&](std::size_t c, std::uint64_t m) { fast.emplace_back(c, m); },
                [](std::size_t) {});
    ASSERT_EQ(ref, fast) << "case " << n << ": " << g.members.size() << " members, " << g.bins
                         << " bins, bin0 " << g.members[0].bin0;
    calls += ref.size();
    cases += !ref.empty();
  }
  std::printf("[ column walk ] 20000 groups (%zu with misses), %zu cell masks equal\n", cases,
              calls);
  EXPECT_GT(calls, 100000u);
}

// ---------------------------------------------------------------------------------------------
// The backend against a per-beam reference
// ---------------------------------------------------------------------------------------------

struct Box {
  Eigen::Vector3d lo, hi;
};

//! Distance along the unit ray (o, d) to where it leaves the inside of `room` (walls, floor,
//! ceiling) or first enters one of `boxes`.
double castRay(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Box& room,
               const std::vector<Box>& boxes) {
  double t = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (d[a] > 0.0) t = std::min(t, (room.hi[a] - o[a]) / d[a]);
    if (d[a] < 0.0) t = std::min(t, (room.lo[a] - o[a]) / d[a]);
  }
  for (const Box& b : boxes) {
    double t0 = 0.0, t1 = t;
    for (int a = 0; a < 3 && t0 <= t1; ++a) {
      if (d[a] == 0.0) {
        if (o[a] < b.lo[a] || o[a] > b.hi[a]) t0 = t1 + 1.0;
        continue;
      }
      double ta = (b.lo[a] - o[a]) / d[a], tb = (b.hi[a] - o[a]) / d[a];
      if (ta > tb) std::swap(ta, tb);
      t0 = std::max(t0, ta);
      t1 = std::min(t1, tb);
    }
    if (t0 <= t1 && t0 > 0.0) t = std::min(t, t0);
  }
  return t;
}

//! A VLP-16-like scan (16 rings, -15 .. 15 deg) in the sensor frame, with range noise.
std::vector<Eigen::Vector3f> scanScene(const Eigen::Isometry3d& T, const Box& room,
                                       const std::vector<Box>& boxes, int azimuths,
                                       std::mt19937& gen) {
  std::normal_distribution<double> noise(0.0, 0.01);
  std::vector<Eigen::Vector3f> pts;
  for (int a = 0; a < azimuths; ++a) {
    for (int k = 0; k < 16; ++k) {
      const double az = 2.0 * kPi * a / azimuths, el = (-15.0 + 2.0 * k) * kPi / 180.0;
      const Eigen::Vector3d d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az),
                              std::sin(el));
      const double t = castRay(T.translation(), T.linear() * d, room, boxes);
      if (std::isfinite(t)) pts.push_back((d * (t + noise(gen))).cast<float>());
    }
  }
  return pts;
}

//! The paper's grid the plain way: every ray on its own 2D line (GridWalk2D in global cells),
//! in each cell the voxels between its heights where it enters and leaves, its end voxel hit;
//! per scan each voxel updated once, a hit winning; log-odds in the backend's 1/32 steps.
class PerBeamReference {
 public:
  explicit PerBeamReference(const OccupancyMapperConfig& c)
      : c_(c),
        bins_(static_cast<int>(std::ceil((c.obstacle_max_z_m - c.obstacle_min_z_m) /
                                         c.column_bin_height_m - 1e-9))),
        l_hit_(q(c.prob_hit)), l_miss_(q(c.prob_miss)), l_min_(q(c.clamp_min_prob)),
        l_max_(q(c.clamp_max_prob)), l_occ_(q(c.occupied_prob)) {}

  void insert(const std::vector<Eigen::Vector3f>& pts, const Eigen::Isometry3d& T) {
    std::set<Key> hits, misses;
    const Eigen::Vector3d o = T.translation();
    for (const Eigen::Vector3f& p : pts) {
      Eigen::Vector3d end = T * p.cast<double>();
      bool keep_end = true, hit = false;
      if (end.z() > c_.obstacle_max_z_m) {  // cut at the band's top, its end cell left alone
        end = o + (end - o) * ((c_.obstacle_max_z_m - o.z()) / (end.z() - o.z()));
        keep_end = false;
      } else {
        hit = end.z() >= c_.obstacle_min_z_m;
      }
      const double r = c_.resolution_m;
      GridWalk ray(o.x() / r, o.y() / r, end.x() / r, end.y() / r);
      const int b_end = bin(end.z());
      if (hit && b_end >= 0) hits.insert({ray.endX(), ray.endY(), b_end});
      ray.forEachCell(keep_end, [&](long gx, long gy, double t0, double t1) {
        const double z0 = o.z() + t0 * (end.z() - o.z()), z1 = o.z() + t1 * (end.z() - o.z());
        const double lo = (std::min(z0, z1) - c_.obstacle_min_z_m) / c_.column_bin_height_m;
        const double hi = (std::max(z0, z1) - c_.obstacle_min_z_m) / c_.column_bin_height_m;
        if (hi < 0.0) return;  // below the band
        for (int b = std::max(0, int(std::floor(lo))); b <= std::min(bins_ - 1, int(hi)); ++b) {
          misses.insert({gx, gy, b});
        }
      });
    }
    for (const Key& k : misses) {
      if (hits.count(k) == 0) update(k, l_miss_);
    }
    for (const Key& k : hits) update(k, l_hit_);
  }

  //! -1 unknown, 0 free, 100 occupied: the projection of the columns.
  int cell(long gx, long gy) const {
    auto it = voxels_.lower_bound({gx, gy, 0});
    int v = -1;
    for (; it != voxels_.end() && std::get<0>(it->first) == gx && std::get<1>(it->first) == gy;
         ++it) {
      v = std::max(v, it->second >= l_occ_ ? 100 : 0);
    }
    return v;
  }

 private:
  using Key = std::tuple<long, long, int>;
  //! GridWalk2D with global cell numbers and where the line enters and leaves each cell.
  class GridWalk {
   public:
    GridWalk(double x0, double y0, double x1, double y1) : w_(x0, y0, x1, y1) {
      segue::GridWalk2D end = w_;
      for (int i = 0; i < w_.steps(); ++i) end.step();
      ex_ = end.cx();
      ey_ = end.cy();
    }
    long endX() const { return ex_; }
    long endY() const { return ey_; }
    template <typename F>
    void forEachCell(bool include_end, F&& f) {
      double t = 0.0;
      for (int i = 0; i < w_.steps(); ++i) {
        const double t1 = std::min(w_.exitT(), 1.0);
        f(w_.cx(), w_.cy(), t, t1);
        t = t1;
        w_.step();
      }
      if (include_end) f(w_.cx(), w_.cy(), t, 1.0);
    }

   private:
    segue::GridWalk2D w_;
    long ex_ = 0, ey_ = 0;
  };

  static int q(double p) {
    return static_cast<int>(std::lround(static_cast<double>(
                                static_cast<float>(std::log(p / (1.0 - p)))) * 32.0));
  }
  int bin(double z) const {
    const int b = static_cast<int>(std::floor((z - c_.obstacle_min_z_m) / c_.column_bin_height_m));
    return b >= 0 && b < bins_ ? b : -1;
  }
  void update(const Key& k, int dl) {
    auto it = voxels_.find(k);
    const int l = it == voxels_.end() ? 0 : it->second;
    voxels_[k] = std::clamp(l + dl, l_min_, l_max_);
  }

  OccupancyMapperConfig c_;
  int bins_, l_hit_, l_miss_, l_min_, l_max_, l_occ_;
  std::map<Key, int> voxels_;
};

TEST(ColumnWalk, ColumnsMatchAPerBeamReferenceOnSeededRooms) {
  // Rays of a group are walked on the group's line (within 0.1 cell of their own), so a few
  // cells that rays graze differ; everything else must agree.
  OccupancyMapperConfig c;
  c.crop_body = false;
  c.min_range_m = 0.0;
  for (unsigned seed : {1u, 2u}) {
    std::mt19937 gen(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const Box room{{-3.0 - u(gen), -2.0 - u(gen), 0.0}, {3.0 + u(gen), 2.0 + u(gen), 2.4}};
    std::vector<Box> boxes;
    for (int b = 0; b < 4; ++b) {
      const Eigen::Vector3d lo(-2.5 + 5.0 * u(gen), -1.8 + 3.6 * u(gen), 0.0);
      boxes.push_back({lo, lo + Eigen::Vector3d(0.2 + 0.8 * u(gen), 0.2 + 0.6 * u(gen),
                                                0.3 + 2.0 * u(gen))});
    }
    OccupancyMapper columns(c);
    PerBeamReference ref(c);
    for (int s = 0; s < 4; ++s) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.translate(Eigen::Vector3d(-1.0 + 0.6 * s + 0.1 * u(gen), 0.3 * u(gen), 0.4 + 0.1 * u(gen)));
      T.rotate(Eigen::AngleAxisd(2.0 * kPi * u(gen), Eigen::Vector3d::UnitZ()));
      const auto pts = scanScene(T, room, boxes, 600, gen);
      columns.insertScan(pts, T);
      ref.insert(pts, T);
    }
    const GridGeometry& g = columns.geometry();
    const long gx0 = std::lround(g.origin_x_m / g.resolution_m);
    const long gy0 = std::lround(g.origin_y_m / g.resolution_m);
    int both = 0, agree = 0, only_one = 0, known = 0;
    for (int cy = 0; cy < g.height; ++cy) {
      for (int cx = 0; cx < g.width; ++cx) {
        const int a = columns.data()[g.index(cx, cy)], b = ref.cell(gx0 + cx, gy0 + cy);
        known += a >= 0;
        both += a >= 0 && b >= 0;
        agree += a >= 0 && a == b;
        only_one += (a >= 0) != (b >= 0);
      }
    }
    std::printf("[ per-beam reference ] seed %u: both know %d, agree %.4f, known by one %d\n",
                seed, both, double(agree) / both, only_one);
    EXPECT_GT(both, 3000);
    EXPECT_GE(double(agree) / both, 0.99);
    EXPECT_LT(only_one, 0.01 * known);
  }
}

TEST(ColumnWalk, FastPrefixesAreThePlainOnesBitForBit) {
  // Random groups (firing columns with repeated slopes, slopes on quarter steps, arbitrary
  // ones): every prefix of the incremental largest gap equals the recomputed one exactly.
  std::mt19937 gen(11);
  std::vector<ColumnPrefix> plain, fast;
  for (int n = 0; n < 20000; ++n) {
    const GroupCase g = randomGroup(gen);
    segue::occupancy_detail::columnPrefixes(g.members.data(), g.members.size(), plain);
    segue::occupancy_detail::columnPrefixesFast(g.members.data(), g.members.size(), fast);
    ASSERT_EQ(plain.size(), fast.size());
    for (std::size_t p = 1; p < plain.size(); ++p) {
      ASSERT_EQ(std::memcmp(&plain[p], &fast[p], sizeof(ColumnPrefix)), 0)
          << "group " << n << " prefix " << p << ": gap " << plain[p].max_gap << " vs "
          << fast[p].max_gap;
    }
  }
}

//! A scan for the columns backend as the front end would give it: firing columns of 16 rings
//! (random ranges, each ring a random kind), a few stray rays, now and then a part that clears
//! only from or up to somewhere; the sensor near (x, y) [m], 0.45 m high.
segue::occupancy_detail::PreparedScan randomPreparedScan(double x, double y, std::mt19937& gen) {
  using segue::occupancy_detail::Ray2D;
  using segue::occupancy_detail::RayKind;
  std::uniform_real_distribution<double> u(0.0, 1.0);
  segue::occupancy_detail::PreparedScan scan;
  scan.origin_map_m = Eigen::Vector3d(x + 0.05 * u(gen), y + 0.05 * u(gen), 0.45);
  const int columns = 360;
  for (int c = 0; c < columns; ++c) {
    const double az = 2.0 * kPi * (c + 0.2 * u(gen)) / columns;
    for (int ring = 0; ring < 16; ++ring) {
      const double el = (-15.0 + 2.0 * ring) * kPi / 180.0;
      const double range = u(gen) < 0.05 ? 0.3 * u(gen) : 0.5 + 5.5 * u(gen);
      Ray2D r{scan.origin_map_m.x() + range * std::cos(el) * std::cos(az),
              scan.origin_map_m.y() + range * std::cos(el) * std::sin(az), RayKind::kHit};
      r.end_z_m = 0.45 + range * std::sin(el);
      const double k = u(gen);
      r.kind = r.end_z_m < 0.1    ? RayKind::kClearToEnd
               : k < 0.15       ? RayKind::kClearBeforeEnd
               : k < 0.2        ? RayKind::kIgnored
                                : RayKind::kHit;
      if (u(gen) < 0.05) r.clear_from = 0.5 * u(gen);
      if (u(gen) < 0.05) r.clear_to = r.clear_from + (1.0 - r.clear_from) * u(gen);
      scan.rays.push_back(r);
    }
    if (u(gen) < 0.05) {  // a stray point
      Ray2D r{x + 6.0 * (u(gen) - 0.5), y + 6.0 * (u(gen) - 0.5), RayKind::kHit};
      r.end_z_m = 2.0 * u(gen);
      scan.rays.push_back(r);
    }
  }
  return scan;
}

TEST(ColumnWalk, SkippingSettledMissesGivesThePlainUpdatesMapsBitForBit) {
  // Two columns backends, misses on voxels at the clamping minimum skipped in one and applied
  // in the other, map the same seeded scans; after every scan the grids, every voxel's log-odds
  // and the counts of changed cells must be equal. The sensor stays within a few cells, so most
  // free voxels near it are missed scan after scan and reach the minimum (5 misses with the
  // defaults) early on; hits come and go where the random ranges put them.
  using segue::occupancy_detail::ColumnsOptions;
  using segue::occupancy_detail::GridStore;
  using segue::occupancy_detail::makeColumnsBackend;
  for (unsigned seed : {3u, 4u, 5u}) {
    OccupancyMapperConfig c;
    if (seed == 5u) c.prob_miss = 0.3;  // another miss step (2 misses from unknown to the minimum)
    ColumnsOptions plain;
    plain.skip_settled_misses = false;
    auto fast = makeColumnsBackend(c, ColumnsOptions{});
    auto ref = makeColumnsBackend(c, plain);
    GridStore grid_fast, grid_ref;
    const int w = 400, h = 400;  // 20 m x 20 m at 0.05 m, origin (0, 0)
    for (GridStore* g : {&grid_fast, &grid_ref}) {
      g->geometry.resolution_m = c.resolution_m;
      g->geometry.width = w;
      g->geometry.height = h;
      g->data.assign(static_cast<std::size_t>(w) * h, OccupancyMapper::kUnknown);
    }
    fast->onGrow(0, 0, w, h, 0, 0);
    ref->onGrow(0, 0, w, h, 0, 0);
    std::mt19937 gen(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::size_t changed = 0;
    for (int s = 0; s < 25; ++s) {
      const auto scan = randomPreparedScan(10.0 + 0.1 * u(gen), 10.0 + 0.1 * u(gen), gen);
      segue::OccupancyScanStats st_fast, st_ref;
      fast->insert(scan, grid_fast, st_fast);
      ref->insert(scan, grid_ref, st_ref);
      ASSERT_EQ(st_fast.cells_changed, st_ref.cells_changed) << "seed " << seed << " scan " << s;
      ASSERT_EQ(grid_fast.data, grid_ref.data) << "seed " << seed << " scan " << s;
      ASSERT_EQ(fast->digest(segue::occupancy_detail::kFnvOffset),
                ref->digest(segue::occupancy_detail::kFnvOffset))
          << "seed " << seed << " scan " << s;
      changed += st_ref.cells_changed;
    }
    EXPECT_GT(changed, 5000u);  // the scans map something
    EXPECT_GT(std::count(grid_ref.data.begin(), grid_ref.data.end(), OccupancyMapper::kOccupied),
              100);
  }
}

}  // namespace
