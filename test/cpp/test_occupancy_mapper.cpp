// Tests of the occupancy mapper on small synthetic, seeded scans: a box room seen by a VLP-16-like
// sensor, single rays, and a brute-force reference of the 2D fast path.
#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "segue/core/line_walk.hpp"
#include "segue/core/occupancy_mapper.hpp"

namespace {

using segue::GridGeometry;
using segue::OccupancyMapper;
using segue::OccupancyMapperConfig;
using segue::OccupancyScanStats;
using Backend = OccupancyMapperConfig::Backend;

constexpr double kPi = 3.14159265358979323846;

// ---------------------------------------------------------------------------------------------
// Synthetic scenes
// ---------------------------------------------------------------------------------------------

struct Box {
  Eigen::Vector3d min_m, max_m;
};

//! A closed room [x_min, x_max] x [y_min, y_max], floor at z = 0, ceiling at ceiling_z_m, with
//! optional boxes inside. Walls sit off cell boundaries so that each wall cell is well defined.
struct Room {
  double x_min = -2.985, x_max = 3.015, y_min = -1.985, y_max = 2.015, ceiling_z_m = 2.5;
  std::vector<Box> boxes;
};

//! Distance along a unit ray to a box (slab test), or +inf.
double rayBox(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Box& b) {
  double t0 = 0.0, t1 = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 3; ++i) {
    if (std::abs(d[i]) < 1e-12) {
      if (o[i] < b.min_m[i] || o[i] > b.max_m[i]) return std::numeric_limits<double>::infinity();
      continue;
    }
    double ta = (b.min_m[i] - o[i]) / d[i], tb = (b.max_m[i] - o[i]) / d[i];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  return t0 <= t1 && t0 > 0.0 ? t0 : std::numeric_limits<double>::infinity();
}

//! Distance from inside the room to its walls, floor or ceiling along a unit ray.
double rayRoom(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Room& r) {
  double t = std::numeric_limits<double>::infinity();
  auto plane = [&](double coord, double origin, double dir) {
    if (std::abs(dir) > 1e-12) {
      const double s = (coord - origin) / dir;
      if (s > 0.0) t = std::min(t, s);
    }
  };
  plane(d.x() > 0 ? r.x_max : r.x_min, o.x(), d.x());
  plane(d.y() > 0 ? r.y_max : r.y_min, o.y(), d.y());
  if (d.z() < 0) plane(0.0, o.z(), d.z());
  if (d.z() > 0 && r.ceiling_z_m > 0) plane(r.ceiling_z_m, o.z(), d.z());
  for (const Box& b : r.boxes) t = std::min(t, rayBox(o, d, b));
  return t;
}

//! A VLP-16-like scan (rings from -15 to +15 degrees, `azimuths` columns) of the room from
//! T_map_sensor, in the sensor frame. Rays without a return are left out (as drivers do).
std::vector<Eigen::Vector3f> scanRoom(const Room& room, const Eigen::Isometry3d& T_map_sensor,
                                      int rings = 16, int azimuths = 1800, double noise_m = 0.0,
                                      unsigned seed = 7) {
  std::mt19937 gen(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<Eigen::Vector3f> pts;
  pts.reserve(static_cast<std::size_t>(rings) * azimuths);
  const Eigen::Vector3d o = T_map_sensor.translation();
  for (int a = 0; a < azimuths; ++a) {
    const double az = 2.0 * kPi * a / azimuths;
    for (int k = 0; k < rings; ++k) {
      const double el = (rings == 1 ? 0.0 : (-15.0 + 30.0 * k / (rings - 1))) * kPi / 180.0;
      const Eigen::Vector3d d_s(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      const double t = rayRoom(o, T_map_sensor.linear() * d_s, room);
      if (!std::isfinite(t)) continue;
      const double range = t + (noise_m > 0.0 ? noise_m * noise(gen) : 0.0);
      pts.push_back((d_s * range).cast<float>());
    }
  }
  return pts;
}

Eigen::Isometry3d pose(double x, double y, double z, double yaw) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translate(Eigen::Vector3d(x, y, z));
  T.rotate(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  return T;
}

//! Value of the cell holding world point (x, y), or -2 when it is off the grid.
int valueAt(const OccupancyMapper& m, double x, double y) {
  const GridGeometry& g = m.geometry();
  const int cx = g.cellX(x), cy = g.cellY(y);
  return g.contains(cx, cy) ? m.data()[g.index(cx, cy)] : -2;
}

struct RoomCensus {
  int wall = 0, wall_occupied = 0;
  int interior = 0, interior_free = 0, interior_occupied = 0;
  int outside = 0, outside_unknown = 0;
};

//! Counts cell states by where the cell's centre lies: in a wall cell, inside the room more than
//! `inner_margin_m` from the walls, or outside more than two cells beyond them.
RoomCensus census(const OccupancyMapper& m, const Room& r, double inner_margin_m = 0.10) {
  RoomCensus c;
  const GridGeometry& g = m.geometry();
  const int wx0 = g.cellX(r.x_min), wx1 = g.cellX(r.x_max);
  const int wy0 = g.cellY(r.y_min), wy1 = g.cellY(r.y_max);
  for (int cy = 0; cy < g.height; ++cy) {
    for (int cx = 0; cx < g.width; ++cx) {
      const int v = m.data()[g.index(cx, cy)];
      const double x = g.centerX(cx), y = g.centerY(cy);
      const bool on_x_wall = (cx == wx0 || cx == wx1) && cy >= wy0 && cy <= wy1;
      const bool on_y_wall = (cy == wy0 || cy == wy1) && cx >= wx0 && cx <= wx1;
      if (on_x_wall || on_y_wall) {
        ++c.wall;
        c.wall_occupied += v == OccupancyMapper::kOccupied;
      } else if (x > r.x_min + inner_margin_m && x < r.x_max - inner_margin_m &&
                 y > r.y_min + inner_margin_m && y < r.y_max - inner_margin_m) {
        ++c.interior;
        c.interior_free += v == OccupancyMapper::kFree;
        c.interior_occupied += v == OccupancyMapper::kOccupied;
      } else if (cx < wx0 - 2 || cx > wx1 + 2 || cy < wy0 - 2 || cy > wy1 + 2) {
        ++c.outside;
        c.outside_unknown += v == OccupancyMapper::kUnknown;
      }
    }
  }
  return c;
}

OccupancyMapperConfig config2d() {
  OccupancyMapperConfig c;
  c.backend = Backend::kGrid2D;
  c.grow_margin_m = 1.0;
  return c;
}

OccupancyMapperConfig configOctomap(double res = 0.05) {
  OccupancyMapperConfig c = config2d();
  c.backend = Backend::kOctomap;
  c.octomap_resolution_m = res;
  return c;
}

OccupancyMapperConfig configColumns() {
  OccupancyMapperConfig c = config2d();
  c.backend = Backend::kColumns;
  return c;
}

OccupancyMapperConfig configFor(Backend backend) {
  switch (backend) {
    case Backend::kOctomap: return configOctomap();
    case Backend::kColumns: return configColumns();
    default: return config2d();
  }
}

//! Share of cells on which two grids agree among those both know, and how many cells only one
//! of them knows (same resolution, origins on multiples of it).
struct Agreement {
  int both = 0, agree = 0, only_a = 0, only_b = 0, known_a = 0;
  double share() const { return both > 0 ? double(agree) / both : 0.0; }
};

Agreement compareGrids(const OccupancyMapper& a, const OccupancyMapper& b) {
  Agreement r;
  const GridGeometry &ga = a.geometry(), &gb = b.geometry();
  const int dx = int(std::lround((ga.origin_x_m - gb.origin_x_m) / ga.resolution_m));
  const int dy = int(std::lround((ga.origin_y_m - gb.origin_y_m) / ga.resolution_m));
  for (int cy = 0; cy < ga.height; ++cy) for (int cx = 0; cx < ga.width; ++cx) {
    const int va = a.data()[ga.index(cx, cy)];
    const int vb = gb.contains(cx + dx, cy + dy) ? b.data()[gb.index(cx + dx, cy + dy)] : -1;
    r.known_a += va >= 0;
    if (va >= 0 && vb >= 0) {
      ++r.both;
      r.agree += va == vb;
    } else if (va >= 0) {
      ++r.only_a;
    } else if (vb >= 0) {
      ++r.only_b;
    }
  }
  return r;
}

// ---------------------------------------------------------------------------------------------
// walkLine2D against a brute-force reference (exact segment-square intersection)
// ---------------------------------------------------------------------------------------------

//! Whether the segment p0-p1 meets the open square (cx, cx+1) x (cy, cy+1) (Liang-Barsky).
bool segmentMeetsCell(double x0, double y0, double x1, double y1, int cx, int cy) {
  double t0 = 0.0, t1 = 1.0;
  const double d[2] = {x1 - x0, y1 - y0}, p[2] = {x0, y0}, lo[2] = {double(cx), double(cy)};
  for (int i = 0; i < 2; ++i) {
    if (std::abs(d[i]) < 1e-15) {
      if (p[i] <= lo[i] || p[i] >= lo[i] + 1.0) return false;
      continue;
    }
    double ta = (lo[i] - p[i]) / d[i], tb = (lo[i] + 1.0 - p[i]) / d[i];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  return t1 - t0 > 1e-12;
}

TEST(WalkLine2D, MatchesBruteForceOnRandomSegments) {
  std::mt19937 gen(12345);
  std::uniform_real_distribution<double> u(-20.0, 20.0);
  for (int trial = 0; trial < 2000; ++trial) {
    const double x0 = u(gen), y0 = u(gen);
    const double x1 = x0 + u(gen) * (trial % 3 == 0 ? 0.05 : 1.0), y1 = y0 + u(gen);
    std::vector<std::pair<int, int>> walked;
    segue::walkLine2D(x0, y0, x1, y1, true, [&](int cx, int cy) { walked.emplace_back(cx, cy); });
    // Starts at the start cell, ends at the end cell, 4-connected, no repeats.
    ASSERT_FALSE(walked.empty());
    EXPECT_EQ(walked.front(), std::make_pair(int(std::floor(x0)), int(std::floor(y0))));
    EXPECT_EQ(walked.back(), std::make_pair(int(std::floor(x1)), int(std::floor(y1))));
    for (std::size_t i = 1; i < walked.size(); ++i) {
      EXPECT_EQ(std::abs(walked[i].first - walked[i - 1].first) +
                    std::abs(walked[i].second - walked[i - 1].second), 1);
    }
    std::set<std::pair<int, int>> got(walked.begin(), walked.end());
    EXPECT_EQ(got.size(), walked.size());
    std::set<std::pair<int, int>> want;
    for (int cx = int(std::floor(std::min(x0, x1))) - 1; cx <= int(std::floor(std::max(x0, x1))) + 1; ++cx)
      for (int cy = int(std::floor(std::min(y0, y1))) - 1; cy <= int(std::floor(std::max(y0, y1))) + 1; ++cy)
        if (segmentMeetsCell(x0, y0, x1, y1, cx, cy)) want.emplace(cx, cy);
    ASSERT_EQ(got, want) << "segment (" << x0 << ", " << y0 << ") -> (" << x1 << ", " << y1 << ")";
  }
}

TEST(WalkLine2D, ExcludedEndAndAxisAlignedSegments) {
  std::vector<std::pair<int, int>> cells;
  auto collect = [&](int cx, int cy) { cells.emplace_back(cx, cy); };
  segue::walkLine2D(0.5, 0.5, 3.5, 0.5, false, collect);
  EXPECT_EQ(cells, (std::vector<std::pair<int, int>>{{0, 0}, {1, 0}, {2, 0}}));
  cells.clear();
  segue::walkLine2D(0.5, 0.5, 0.5, -1.5, true, collect);
  EXPECT_EQ(cells, (std::vector<std::pair<int, int>>{{0, 0}, {0, -1}, {0, -2}}));
  cells.clear();
  segue::walkLine2D(0.2, 0.2, 0.7, 0.9, false, collect);  // inside one cell, end excluded
  EXPECT_TRUE(cells.empty());
}

// ---------------------------------------------------------------------------------------------
// Config
// ---------------------------------------------------------------------------------------------

TEST(OccupancyMapperConfig, DefaultsAreValidAndBadFieldsAreNamed) {
  EXPECT_NO_THROW(OccupancyMapperConfig().checkValid());
  auto expect_bad = [](auto mutate, const std::string& field) {
    OccupancyMapperConfig c;
    mutate(c);
    try {
      c.checkValid();
      ADD_FAILURE() << "no error for " << field;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  expect_bad([](auto& c) { c.resolution_m = 0.0; }, "resolution_m");
  expect_bad([](auto& c) { c.max_range_m = -1.0; }, "max_range_m");
  expect_bad([](auto& c) { c.min_range_m = 40.0; }, "max_range_m");
  expect_bad([](auto& c) { c.obstacle_min_z_m = 2.0; }, "obstacle_min_z_m");
  expect_bad([](auto& c) { c.prob_hit = 0.4; }, "prob_hit");
  expect_bad([](auto& c) { c.prob_miss = 0.6; }, "prob_miss");
  expect_bad([](auto& c) { c.occupied_prob = 0.99; }, "occupied_prob");
  expect_bad([](auto& c) { c.crop_body = true; c.body_min_sensor_m[2] = 1.0; }, "body_min_sensor_m");
  expect_bad([](auto& c) { c.max_grid_size_m = 5.0; }, "max_grid_size_m");
  expect_bad([](auto& c) { c.octomap_resolution_m = std::nan(""); }, "octomap_resolution_m");
  OccupancyMapperConfig bad;
  bad.resolution_m = -1.0;
  EXPECT_THROW(OccupancyMapper mapper(bad), std::invalid_argument);
  EXPECT_EQ(segue::parseOccupancyBackend("octomap"), Backend::kOctomap);
  EXPECT_EQ(segue::toString(segue::parseOccupancyBackend("grid2d")), "grid2d");
  EXPECT_THROW(segue::parseOccupancyBackend("octree"), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// Box room
// ---------------------------------------------------------------------------------------------

void expectRoomMapped(Backend backend) {
  const Room room;
  OccupancyMapperConfig c = configFor(backend);
  OccupancyMapper m(c);
  const auto T = pose(0.31, -0.17, 0.45, 0.3);
  const auto pts = scanRoom(room, T);
  const OccupancyScanStats s = m.insertScan(pts, T);
  EXPECT_EQ(s.points_in, pts.size());
  EXPECT_EQ(s.points_used, pts.size());
  EXPECT_GT(s.obstacle_points, pts.size() / 2);
  EXPECT_GT(s.floor_points, 0u);
  EXPECT_EQ(s.above_band_points, 0u);  // the walls hide the ceiling below 1.8 m
  EXPECT_GT(s.cells_changed, 0u);
  EXPECT_EQ(m.revision(), 1u);

  // Origin on multiples of the resolution; the grid covers the room.
  const GridGeometry& g = m.geometry();
  EXPECT_NEAR(std::remainder(g.origin_x_m, c.resolution_m), 0.0, 1e-9);
  EXPECT_NEAR(std::remainder(g.origin_y_m, c.resolution_m), 0.0, 1e-9);
  EXPECT_LE(g.origin_x_m, room.x_min);
  EXPECT_GE(g.origin_x_m + g.width * g.resolution_m, room.x_max);

  const RoomCensus rc = census(m, room);
  EXPECT_GT(rc.wall, 300);
  EXPECT_GE(rc.wall_occupied, 0.95 * rc.wall) << rc.wall_occupied << " of " << rc.wall;
  EXPECT_GT(rc.interior, 8000);
  EXPECT_GE(rc.interior_free, 0.99 * rc.interior) << rc.interior_free << " of " << rc.interior;
  EXPECT_EQ(rc.interior_occupied, 0);
  EXPECT_GT(rc.outside, 100);
  EXPECT_EQ(rc.outside_unknown, rc.outside);
}

TEST(OccupancyMapper, BoxRoomFromTheCentreGrid2D) { expectRoomMapped(Backend::kGrid2D); }
TEST(OccupancyMapper, BoxRoomFromTheCentreOctomap) { expectRoomMapped(Backend::kOctomap); }
TEST(OccupancyMapper, BoxRoomFromTheCentreColumns) { expectRoomMapped(Backend::kColumns); }

TEST(OccupancyMapper, OctomapAndGrid2DAgreeOnABoxRoom) {
  // A room with a table-high box and a pillar, two poses. The backends differ by design only
  // where the 2D path clears the last stretch of a floor ray below the band (OctoMap keeps the
  // voxels there out of the projection) and at wall cells grazed by voxel/cell aliasing. Here
  // (voxels = cells = 5 cm, 1 cm range noise) we measured 2 differing cells of ~10000; we require
  // >= 99% agreement on the cells both know, and the known sets to differ by < 2%.
  Room room;
  room.boxes.push_back({{0.8, 0.6, 0.0}, {1.3, 1.1, 0.7}});
  room.boxes.push_back({{-1.6, -1.2, 0.0}, {-1.4, -1.0, 2.5}});
  OccupancyMapper a(config2d()), b(configOctomap(0.05));
  for (const auto& T : {pose(0.31, -0.17, 0.45, 0.3), pose(-0.5, 0.9, 0.45, -1.0)}) {
    const auto pts = scanRoom(room, T, 16, 1800, 0.01, 3);
    a.insertScan(pts, T);
    b.insertScan(pts, T);
  }
  // Same cell size and origins on multiples of it: compare cell by cell in world position.
  const GridGeometry &ga = a.geometry(), &gb = b.geometry();
  const int dx = int(std::lround((ga.origin_x_m - gb.origin_x_m) / ga.resolution_m));
  const int dy = int(std::lround((ga.origin_y_m - gb.origin_y_m) / ga.resolution_m));
  int both = 0, agree = 0, only_a = 0, only_b = 0, known_a = 0;
  std::size_t known_b_total = 0;
  for (int8_t v : b.data()) known_b_total += v >= 0;
  std::size_t known_b_seen = 0;
  for (int cy = 0; cy < ga.height; ++cy) for (int cx = 0; cx < ga.width; ++cx) {
    const int va = a.data()[ga.index(cx, cy)];
    const int vb = gb.contains(cx + dx, cy + dy) ? b.data()[gb.index(cx + dx, cy + dy)] : -1;
    known_b_seen += vb >= 0;
    known_a += va >= 0;
    if (va >= 0 && vb >= 0) {
      ++both;
      agree += va == vb;
    } else if (va >= 0) {
      ++only_a;
    } else if (vb >= 0) {
      ++only_b;
    }
  }
  EXPECT_EQ(known_b_seen, known_b_total) << "OctoMap knows cells outside the 2D grid";
  std::printf("[ agreement ] both known %d, agree %.4f, only 2D %d, only OctoMap %d\n", both,
              double(agree) / both, only_a, only_b);
  EXPECT_GE(agree, 0.99 * both);
  EXPECT_LT(only_a + only_b, 0.02 * known_a);
  // The pillar and the box are obstacles in both.
  EXPECT_EQ(valueAt(a, -1.41, -1.01), OccupancyMapper::kOccupied);
  EXPECT_EQ(valueAt(b, -1.41, -1.01), OccupancyMapper::kOccupied);
  EXPECT_EQ(valueAt(a, 0.81, 0.85), OccupancyMapper::kOccupied);
  EXPECT_EQ(valueAt(b, 0.81, 0.85), OccupancyMapper::kOccupied);
}

// ---------------------------------------------------------------------------------------------
// Single rays: height band, max range, bad points, body crop
// ---------------------------------------------------------------------------------------------

TEST(OccupancyMapper, HeightBandDecidesWhatIsAnObstacle) {
  OccupancyMapperConfig c = config2d();
  const auto T = pose(0.0, 0.0, 0.5, 0.0);
  // Sensor-frame points, the map z is +0.5: band point (z 1.0), floor point (z 0.02), ceiling
  // point (z 2.5).
  const std::vector<Eigen::Vector3f> pts{
      {2.02f, 0.02f, 0.5f}, {0.02f, 2.02f, -0.48f}, {-2.02f, 0.02f, 2.0f}};
  c.clear_rays_above_band = false;  // the option: rays above the band say nothing
  OccupancyMapper m(c);
  const auto s = m.insertScan(pts, T);
  EXPECT_EQ(s.obstacle_points, 1u);
  EXPECT_EQ(s.floor_points, 1u);
  EXPECT_EQ(s.above_band_points, 1u);
  EXPECT_EQ(valueAt(m, 2.02, 0.02), OccupancyMapper::kOccupied);  // band endpoint
  EXPECT_EQ(valueAt(m, 1.0, 0.01), OccupancyMapper::kFree);       // on its way
  EXPECT_EQ(valueAt(m, 0.02, 2.02), OccupancyMapper::kFree);      // floor endpoint: free
  EXPECT_EQ(valueAt(m, 0.01, 1.0), OccupancyMapper::kFree);
  EXPECT_EQ(valueAt(m, -1.0, 0.01), OccupancyMapper::kUnknown);   // ceiling ray: ignored
  EXPECT_EQ(valueAt(m, -2.02, 0.02), OccupancyMapper::kUnknown);

  // With clear_rays_above_band (the default: the paper's projection) the ceiling ray clears up
  // to where it leaves the band (z 1.8 at 2 * 1.3 / 2.0 = 1.3 m), and no further.
  c.clear_rays_above_band = true;
  EXPECT_TRUE(OccupancyMapperConfig().clear_rays_above_band);
  OccupancyMapper m2(c);
  m2.insertScan(pts, T);
  EXPECT_EQ(valueAt(m2, -1.2, 0.01), OccupancyMapper::kFree);
  EXPECT_EQ(valueAt(m2, -1.4, 0.01), OccupancyMapper::kUnknown);
  EXPECT_EQ(valueAt(m2, -2.02, 0.02), OccupancyMapper::kUnknown);
}

TEST(OccupancyMapper, DefaultsAreThePapersProjectionAndLowBeamClearingIsAnOption) {
  // The defaults: every beam clears what it passes within the band, up to an indoor range of at
  // least 30 m (VLP-16: 100 m).
  const OccupancyMapperConfig d;
  EXPECT_GE(d.max_range_m, 30.0);
  EXPECT_TRUE(d.clear_rays_above_band);
  EXPECT_TRUE(std::isinf(d.clear_max_z_m));
  // A VLP-16 0.40 m up; a low bed (top 0.3 m) from x 1.0 to 2.0 m; beams rising over it hit a
  // wall at x 4 m (z 0.8 m) and the ceiling (z 2.4 m, straight up-ish), one falls on the bed's
  // near side (z 0.2 m).
  const auto T = pose(0.0, 0.0, 0.4, 0.0);
  const std::vector<Eigen::Vector3f> pts{
      {4.02f, 0.02f, 0.4f}, {1.02f, 0.02f, -0.2f}, {3.02f, 0.52f, 2.0f}};
  OccupancyMapperConfig c = d;
  c.grow_margin_m = 1.0;
  OccupancyMapper paper(c);
  paper.insertScan(pts, T);
  EXPECT_EQ(valueAt(paper, 4.02, 0.02), OccupancyMapper::kOccupied);  // the wall
  EXPECT_EQ(valueAt(paper, 1.02, 0.02), OccupancyMapper::kOccupied);  // the bed's side
  EXPECT_EQ(valueAt(paper, 1.5, 0.02), OccupancyMapper::kFree);   // the beam passed above the bed
  EXPECT_EQ(valueAt(paper, 3.0, 0.02), OccupancyMapper::kFree);
  // the ceiling beam clears until it leaves the band (z 1.8 at 1.4 / 2.0 of the way: x 2.11 m)
  EXPECT_EQ(valueAt(paper, 2.0, 0.34), OccupancyMapper::kFree);
  EXPECT_EQ(valueAt(paper, 2.5, 0.43), OccupancyMapper::kUnknown);

  // Low-beam clearing: beams clear only below kLowBeamClearMaxZ_m (5 cm above the sensor), so
  // the cells the beam passed above the bed stay unknown: the safer grid for navigation.
  c.clear_max_z_m = segue::kLowBeamClearMaxZ_m;
  OccupancyMapper low(c);
  low.insertScan(pts, T);
  EXPECT_DOUBLE_EQ(segue::kLowBeamClearMaxZ_m, 0.45);
  EXPECT_EQ(valueAt(low, 4.02, 0.02), OccupancyMapper::kOccupied);
  EXPECT_EQ(valueAt(low, 1.02, 0.02), OccupancyMapper::kOccupied);
  EXPECT_EQ(valueAt(low, 0.2, 0.01), OccupancyMapper::kFree);      // below 0.45 m: cleared
  EXPECT_EQ(valueAt(low, 1.5, 0.02), OccupancyMapper::kUnknown);   // above it: unknown
  EXPECT_EQ(valueAt(low, 3.0, 0.02), OccupancyMapper::kUnknown);
}

// ---------------------------------------------------------------------------------------------
// The columns backend (the default): the paper's projected 3D map, checked against OctoMap
// ---------------------------------------------------------------------------------------------

//! A room with a bed lower than the sensor's rising beams (0.56 m, the sensor at 0.40 m), a
//! table-high box and a pillar, scanned along a drive around the bed.
struct BedScene {
  Room room;
  std::vector<Eigen::Isometry3d> poses;
  BedScene() {
    room.boxes.push_back({{0.5, -0.8, 0.0}, {2.5, 0.8, 0.56}});    // the bed
    room.boxes.push_back({{-2.2, 1.0, 0.0}, {-1.6, 1.6, 0.75}});   // a cabinet
    room.boxes.push_back({{-1.6, -1.2, 0.0}, {-1.4, -1.0, 2.5}});  // a pillar
    for (int i = 0; i < 12; ++i) {
      const double a = 2.0 * kPi * i / 12.0;
      poses.push_back(pose(1.5 + 2.1 * std::cos(a) * 0.9, 0.0 + 1.4 * std::sin(a) * 0.9, 0.40, a));
    }
  }
};

//! Share of the bed's side cells (the ring of cells just inside its footprint) that are occupied.
double bedSideOccupied(const OccupancyMapper& m, const Box& bed) {
  const GridGeometry& g = m.geometry();
  int side = 0, occupied = 0;
  const int x0 = g.cellX(bed.min_m.x() + 0.01), x1 = g.cellX(bed.max_m.x() - 0.01);
  const int y0 = g.cellY(bed.min_m.y() + 0.01), y1 = g.cellY(bed.max_m.y() - 0.01);
  for (int cy = y0; cy <= y1; ++cy) for (int cx = x0; cx <= x1; ++cx) {
    if (cx != x0 && cx != x1 && cy != y0 && cy != y1) continue;
    ++side;
    occupied += m.data()[g.index(cx, cy)] == OccupancyMapper::kOccupied;
  }
  return side > 0 ? double(occupied) / side : 0.0;
}

TEST(OccupancyMapper, ColumnsKeepALowObstacleThatBeamsPassAbove) {
  // Over many scans the rising beams that pass above the bed miss its side cells far more often
  // than the beams that hit the side hit them. In 3D (OctoMap, the columns) the misses fall in
  // voxels above the bed and its side stays occupied; the 2D fast path counts them in the same
  // cell and the side turns free, which opens the bed's top to view rays.
  const BedScene scene;
  OccupancyMapper columns(configColumns()), flat(config2d());
  for (int lap = 0; lap < 3; ++lap) {
    for (const auto& T : scene.poses) {
      const auto pts = scanRoom(scene.room, T, 16, 900, 0.005, 11 + lap);
      columns.insertScan(pts, T);
      flat.insertScan(pts, T);
    }
  }
  const Box& bed = scene.room.boxes[0];
  const double share_columns = bedSideOccupied(columns, bed), share_flat = bedSideOccupied(flat, bed);
  std::printf("[ bed side ] occupied: columns %.3f, grid2d %.3f\n", share_columns, share_flat);
  EXPECT_GE(share_columns, 0.9);
  EXPECT_LT(share_flat, share_columns);
  // The top of the bed: the beams above it cleared its voxels over the band, none saw the
  // mattress below them: free (as in OctoMap's projection), but walled in by its occupied side.
  EXPECT_EQ(valueAt(columns, 1.5, 0.02), OccupancyMapper::kFree);
  // The pillar and the cabinet are obstacles (their faces: the inside of a solid stays unknown);
  // the floor between is free.
  auto occupied_cells = [&](const Box& b) {
    const GridGeometry& g = columns.geometry();
    int n = 0;
    for (int cy = g.cellY(b.min_m.y()) - 1; cy <= g.cellY(b.max_m.y()) + 1; ++cy)
      for (int cx = g.cellX(b.min_m.x()) - 1; cx <= g.cellX(b.max_m.x()) + 1; ++cx)
        n += columns.data()[g.index(cx, cy)] == OccupancyMapper::kOccupied;
    return n;
  };
  EXPECT_GE(occupied_cells(scene.room.boxes[1]), 10);
  EXPECT_GE(occupied_cells(scene.room.boxes[2]), 3);
  EXPECT_EQ(valueAt(columns, -0.5, -1.5), OccupancyMapper::kFree);
}

TEST(OccupancyMapper, ColumnsMatchOctomapsProjectionOverManyScans) {
  // The same voxels (5 cm, band bottom on a multiple of 5 cm), the same sensor model and one
  // update per voxel per scan: the columns must give OctoMap's projected grid up to the rays
  // that graze voxel corners (floating point). Measured: see the printout; required >= 99% of
  // the cells both know, and the known sets within 1% of each other.
  const BedScene scene;
  OccupancyMapper columns(configColumns()), oct(configOctomap(0.05));
  for (std::size_t i = 0; i < scene.poses.size(); i += 2) {
    const auto& T = scene.poses[i];
    const auto pts = scanRoom(scene.room, T, 16, 600, 0.005, 3 + unsigned(i));
    columns.insertScan(pts, T);
    oct.insertScan(pts, T);
  }
  const Agreement r = compareGrids(columns, oct);
  std::printf("[ columns vs octomap ] both known %d, agree %.4f, only columns %d, only octomap %d\n",
              r.both, r.share(), r.only_a, r.only_b);
  EXPECT_GT(r.both, 5000);
  EXPECT_GE(r.share(), 0.99);
  EXPECT_LT(r.only_a + r.only_b, 0.01 * r.known_a);
  EXPECT_NEAR(bedSideOccupied(columns, scene.room.boxes[0]),
              bedSideOccupied(oct, scene.room.boxes[0]), 0.05);
}

TEST(OccupancyMapper, ColumnsAreTheDefaultAndFollowTheBand) {
  EXPECT_EQ(OccupancyMapperConfig().backend, Backend::kColumns);
  EXPECT_EQ(segue::parseOccupancyBackend("columns"), Backend::kColumns);
  EXPECT_EQ(segue::toString(Backend::kColumns), "columns");
  OccupancyMapperConfig bad = configColumns();
  bad.column_bin_height_m = 0.0;
  EXPECT_THROW(OccupancyMapper{bad}, std::invalid_argument);
  // A point below the band clears on its way only where the ray is in the band; a point above
  // it (clear_rays_above_band) clears up to the band's top; a point in the band is an obstacle.
  OccupancyMapper m(configColumns());
  const auto T = pose(0.0, 0.0, 0.5, 0.0);
  const std::vector<Eigen::Vector3f> pts{
      {2.02f, 0.02f, 0.5f}, {0.02f, 2.02f, -0.48f}, {-2.02f, 0.02f, 2.0f}};
  m.insertScan(pts, T);
  EXPECT_EQ(valueAt(m, 2.02, 0.02), OccupancyMapper::kOccupied);
  EXPECT_EQ(valueAt(m, 1.0, 0.01), OccupancyMapper::kFree);
  EXPECT_EQ(valueAt(m, 0.01, 1.0), OccupancyMapper::kFree);     // the floor ray, at z 0.26
  EXPECT_EQ(valueAt(m, 0.02, 2.02), OccupancyMapper::kUnknown);  // its end: below the band
  EXPECT_EQ(valueAt(m, -1.2, 0.01), OccupancyMapper::kFree);    // the ceiling ray, in the band
  EXPECT_EQ(valueAt(m, -1.4, 0.01), OccupancyMapper::kUnknown);  // above it
}

TEST(OccupancyMapper, MaxRangeCutsRaysWithoutAnObstacle) {
  for (Backend backend : {Backend::kColumns, Backend::kGrid2D, Backend::kOctomap}) {
    OccupancyMapperConfig c = configFor(backend);
    c.max_range_m = 4.0;
    OccupancyMapper m(c);
    const std::vector<Eigen::Vector3f> pts{{7.0f, 0.02f, 0.0f}, {0.02f, 3.01f, 0.0f}};
    const auto s = m.insertScan(pts, pose(0.0, 0.0, 0.5, 0.0));
    EXPECT_EQ(s.truncated_rays, 1u);
    EXPECT_EQ(s.obstacle_points, 1u);
    EXPECT_EQ(valueAt(m, 3.8, 0.02), OccupancyMapper::kFree) << toString(backend);
    EXPECT_EQ(valueAt(m, 4.2, 0.02), OccupancyMapper::kUnknown) << toString(backend);
    EXPECT_EQ(valueAt(m, 7.0, 0.02), -2) << "the grid does not grow past max range";
    EXPECT_EQ(valueAt(m, 0.02, 3.01), OccupancyMapper::kOccupied) << toString(backend);
  }
}

TEST(OccupancyMapper, NonFinitePointsAreDroppedAndCounted) {
  const Room room;
  const auto T = pose(0.31, -0.17, 0.45, 0.3);
  auto pts = scanRoom(room, T, 16, 360);
  auto dirty = pts;
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  dirty.insert(dirty.begin() + 5, Eigen::Vector3f(nan, 1.0f, 1.0f));
  dirty.insert(dirty.begin() + 50, Eigen::Vector3f(1.0f, inf, 0.0f));
  dirty.push_back(Eigen::Vector3f(0.0f, 0.0f, -inf));
  dirty.push_back(Eigen::Vector3f(0.0f, 0.0f, 0.0f));  // at the origin: dropped by range
  OccupancyMapper clean(config2d()), m(config2d());
  // A first scan with nothing usable leaves the map empty (no grid around the sensor).
  const auto s0 = m.insertScan(std::vector<Eigen::Vector3f>(3, Eigen::Vector3f(nan, 0.0f, 0.0f)), T);
  EXPECT_EQ(s0.dropped_nonfinite, 3u);
  EXPECT_EQ(m.geometry().width, 0);
  EXPECT_EQ(m.revision(), 0u);
  clean.insertScan(pts, T);
  const auto s = m.insertScan(dirty, T);
  EXPECT_EQ(s.points_in, pts.size() + 4);
  EXPECT_EQ(s.dropped_nonfinite, 3u);
  EXPECT_EQ(s.dropped_min_range, 1u);
  EXPECT_EQ(s.points_used, pts.size());
  EXPECT_EQ(m.totals().dropped_nonfinite, 6u);
  EXPECT_EQ(m.totals().scans, 2u);
  EXPECT_EQ(m.data(), clean.data());
  // An all-NaN scan changes nothing.
  const auto rev = m.revision();
  const std::vector<Eigen::Vector3f> all_nan(10, Eigen::Vector3f(nan, nan, nan));
  const auto s2 = m.insertScan(all_nan, T);
  EXPECT_EQ(s2.dropped_nonfinite, 10u);
  EXPECT_EQ(m.revision(), rev);
  EXPECT_EQ(m.data(), clean.data());
}

TEST(OccupancyMapper, BodyCropAndMinRangeDropPoints) {
  OccupancyMapperConfig c = config2d();
  c.crop_body = true;
  c.body_min_sensor_m = {-0.4, -0.3, -0.6};
  c.body_max_sensor_m = {0.4, 0.3, 0.1};
  c.min_range_m = 0.2;
  OccupancyMapper m(c);
  const std::vector<Eigen::Vector3f> pts{{0.3f, 0.1f, -0.3f},   // body
                                         {0.1f, 0.05f, 0.05f},  // body (and near)
                                         {0.0f, 0.1f, 0.15f},   // above the box, nearer than 0.2
                                         {2.01f, 0.01f, 0.3f}};  // kept
  const auto s = m.insertScan(pts, pose(1.0, 1.0, 0.5, 0.0));
  EXPECT_EQ(s.dropped_body, 2u);
  EXPECT_EQ(s.dropped_min_range, 1u);
  EXPECT_EQ(s.points_used, 1u);
  EXPECT_EQ(valueAt(m, 3.01, 1.01), OccupancyMapper::kOccupied);
  EXPECT_EQ(valueAt(m, 1.31, 1.11), OccupancyMapper::kUnknown);  // the body point: no hit
  EXPECT_EQ(valueAt(m, 2.0, 1.005), OccupancyMapper::kFree);
}

TEST(OccupancyMapper, BadTransformAndStrideAreErrorsAndLeaveTheMap) {
  OccupancyMapper m(config2d());
  const std::vector<Eigen::Vector3f> pts{{2.0f, 0.0f, 0.0f}};
  m.insertScan(pts, pose(0, 0, 0.5, 0));
  const auto before = m.data();
  const auto geometry = m.geometry();
  Eigen::Isometry3d scaled = pose(0, 0, 0.5, 0);
  scaled.linear() *= 2.0;
  EXPECT_THROW(m.insertScan(pts, scaled), std::invalid_argument);
  Eigen::Isometry3d nan_T = pose(0, 0, 0.5, 0);
  nan_T.translation().x() = std::nan("");
  EXPECT_THROW(m.insertScan(pts, nan_T), std::invalid_argument);
  EXPECT_THROW(m.insertScan(pts.front().data(), 1, 2, pose(0, 0, 0, 0)), std::invalid_argument);
  EXPECT_THROW(m.insertScan(pts, pose(1e6, 0, 0.5, 0)), std::length_error);  // wild pose
  EXPECT_EQ(m.data(), before);
  EXPECT_EQ(m.geometry().width, geometry.width);
  EXPECT_EQ(m.totals().scans, 1u);
  OccupancyMapper oct(configOctomap());
  EXPECT_THROW(oct.insertScan(pts, pose(5000.0, 0, 0.5, 0)), std::length_error);  // key range
}

// ---------------------------------------------------------------------------------------------
// Growth, log-odds dynamics, hit precedence
// ---------------------------------------------------------------------------------------------

TEST(OccupancyMapper, GrowthKeepsEarlierCells) {
  for (Backend backend : {Backend::kColumns, Backend::kGrid2D, Backend::kOctomap}) {
    OccupancyMapperConfig c = configFor(backend);
    OccupancyMapper m(c);
    const Room room;
    const auto T = pose(0.31, -0.17, 0.45, 0.3);
    m.insertScan(scanRoom(room, T, 16, 720), T);
    const GridGeometry g0 = m.geometry();
    const std::vector<int8_t> d0 = m.data();

    // A second room 40 m east and 25 m south, mapped from its centre: the grid grows both ways.
    Room far;
    far.x_min += 40.0; far.x_max += 40.0; far.y_min -= 25.0; far.y_max -= 25.0;
    const auto T2 = pose(40.2, -25.1, 0.45, -0.4);
    const auto s = m.insertScan(scanRoom(far, T2, 16, 720), T2);
    EXPECT_EQ(s.grid_growths, 1u);
    const GridGeometry& g1 = m.geometry();
    EXPECT_GE(g1.width, g0.width + 700);
    EXPECT_NEAR(std::remainder(g1.origin_y_m, c.resolution_m), 0.0, 1e-9);
    const int dx = int(std::lround((g0.origin_x_m - g1.origin_x_m) / c.resolution_m));
    const int dy = int(std::lround((g0.origin_y_m - g1.origin_y_m) / c.resolution_m));
    for (int cy = 0; cy < g0.height; ++cy)
      for (int cx = 0; cx < g0.width; ++cx)
        ASSERT_EQ(m.data()[g1.index(cx + dx, cy + dy)], d0[g0.index(cx, cy)])
            << toString(backend) << " cell " << cx << ", " << cy;
    EXPECT_EQ(census(m, far).interior_occupied, 0);
    EXPECT_GE(census(m, far).wall_occupied, 0.9 * census(m, far).wall);
  }
}

TEST(OccupancyMapper, ObstaclesThatLeaveAreClearedAndRepeatedHitsClamp) {
  for (Backend backend : {Backend::kColumns, Backend::kGrid2D, Backend::kOctomap}) {
    OccupancyMapperConfig c = configFor(backend);
    OccupancyMapper m(c);
    const auto T = pose(0.0, 0.0, 0.5, 0.0);
    // A person at 2 m for 30 scans (clamped at 0.97), then gone (the wall at 4 m is seen): with
    // log-odds logit(0.97) = 3.48 and a miss of logit(0.4) = -0.405, 9 misses make it free.
    const std::vector<Eigen::Vector3f> person{{2.02f, 0.02f, 0.0f}}, wall{{4.02f, 0.02f, 0.0f}};
    for (int i = 0; i < 30; ++i) m.insertScan(person, T);
    EXPECT_EQ(valueAt(m, 2.02, 0.02), OccupancyMapper::kOccupied);
    for (int i = 0; i < 8; ++i) m.insertScan(wall, T);
    EXPECT_EQ(valueAt(m, 2.02, 0.02), OccupancyMapper::kOccupied) << toString(backend);
    m.insertScan(wall, T);
    EXPECT_EQ(valueAt(m, 2.02, 0.02), OccupancyMapper::kFree) << toString(backend);
    EXPECT_EQ(valueAt(m, 4.02, 0.02), OccupancyMapper::kOccupied);
  }
}

TEST(OccupancyMapper, AHitInAScanWinsOverRaysPassingItsCell) {
  // A low box hit by a downward ray; a ray over it to a far wall (same scan) does not clear it.
  OccupancyMapper m(config2d());
  const auto T = pose(0.0, 0.0, 0.5, 0.0);
  const std::vector<Eigen::Vector3f> pts{{2.02f, 0.02f, -0.3f}, {4.0f, 0.02f, 0.3f}};
  for (int i = 0; i < 3; ++i) m.insertScan(pts, T);
  EXPECT_EQ(valueAt(m, 2.02, 0.02), OccupancyMapper::kOccupied);
  EXPECT_EQ(valueAt(m, 3.0, 0.02), OccupancyMapper::kFree);
}

// ---------------------------------------------------------------------------------------------
// The 2D fast path against a brute-force reference
// ---------------------------------------------------------------------------------------------

//! Straightforward re-implementation of the 2D path's rules: global cells in a map, cells of a ray
//! found by exact segment/square intersection, one update per cell per scan, hits first.
class ReferenceGrid2D {
 public:
  explicit ReferenceGrid2D(const OccupancyMapperConfig& c) : c_(c) {}

  void insert(const std::vector<Eigen::Vector3f>& pts, const Eigen::Isometry3d& T) {
    const double res = c_.resolution_m;
    const Eigen::Vector3d o = T.translation();
    std::set<std::pair<long, long>> hits, misses;
    std::vector<std::pair<Eigen::Vector3d, int>> rays;  // end, kind: 0 hit, 1 to end, 2 before end
    for (const auto& pf : pts) {
      const Eigen::Vector3d p_s = pf.cast<double>();
      const double r = p_s.norm();
      if (!p_s.allFinite() || r < std::max(c_.min_range_m, 1e-6)) continue;
      Eigen::Vector3d e = T * p_s;
      const bool cut = r > c_.max_range_m;
      if (cut) e = o + (e - o) * (c_.max_range_m / r);
      if (e.z() > c_.obstacle_max_z_m) continue;  // clear_rays_above_band is off
      const int kind = cut ? 2 : (e.z() < c_.obstacle_min_z_m ? 1 : 0);
      rays.emplace_back(e, kind);
      if (kind == 0) hits.emplace(cellOf(e.x()), cellOf(e.y()));
    }
    for (const auto& [e, kind] : rays) {
      const double x0 = o.x() / res, y0 = o.y() / res, x1 = e.x() / res, y1 = e.y() / res;
      const std::pair<long, long> end(cellOf(e.x()), cellOf(e.y()));
      for (long cx = long(std::floor(std::min(x0, x1))); cx <= long(std::floor(std::max(x0, x1))); ++cx)
        for (long cy = long(std::floor(std::min(y0, y1))); cy <= long(std::floor(std::max(y0, y1))); ++cy) {
          const std::pair<long, long> cell(cx, cy);
          if (cell == end && kind != 1) continue;
          const bool start = cx == long(std::floor(x0)) && cy == long(std::floor(y0));
          if ((start || cell == end || segmentMeetsCell(x0, y0, x1, y1, int(cx), int(cy))) &&
              !hits.count(cell))
            misses.insert(cell);
        }
    }
    auto lo = [](double p) { return std::log(p / (1 - p)); };
    for (const auto& cell : misses)
      logodds_[cell] = std::max(logodds_[cell] + float(lo(c_.prob_miss)), float(lo(c_.clamp_min_prob)));
    for (const auto& cell : hits)
      logodds_[cell] = std::min(logodds_[cell] + float(lo(c_.prob_hit)), float(lo(c_.clamp_max_prob)));
  }

  //! -1 unknown, 0 free, 100 occupied at global cell (gx, gy).
  int value(long gx, long gy) const {
    const auto it = logodds_.find({gx, gy});
    if (it == logodds_.end()) return -1;
    return it->second >= float(std::log(c_.occupied_prob / (1 - c_.occupied_prob))) ? 100 : 0;
  }
  std::size_t known() const { return logodds_.size(); }

 private:
  long cellOf(double v) const { return long(std::floor(v / c_.resolution_m)); }
  OccupancyMapperConfig c_;
  std::map<std::pair<long, long>, float> logodds_;
};

TEST(OccupancyMapper, Grid2DMatchesBruteForceReferenceOnRandomScans) {
  OccupancyMapperConfig c = config2d();
  c.resolution_m = 0.1;
  c.max_range_m = 5.0;
  c.min_range_m = 0.3;
  c.clear_rays_above_band = false;  // the reference ignores rays above the band
  OccupancyMapper m(c);
  ReferenceGrid2D ref(c);
  std::mt19937 gen(2024);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int scan = 0; scan < 12; ++scan) {
    const auto T = pose(3.0 * u(gen), 3.0 * u(gen), 0.5, kPi * u(gen));
    std::vector<Eigen::Vector3f> pts;
    for (int i = 0; i < 400; ++i)  // ranges up to ~7 m (some cut), heights across the band
      pts.emplace_back(float(6.0 * u(gen)), float(6.0 * u(gen)), float(1.2 * u(gen)));
    m.insertScan(pts, T);
    ref.insert(pts, T);
  }
  const GridGeometry& g = m.geometry();
  const long gx0 = std::lround(g.origin_x_m / g.resolution_m), gy0 = std::lround(g.origin_y_m / g.resolution_m);
  std::size_t known = 0, mismatches = 0;
  for (int cy = 0; cy < g.height; ++cy)
    for (int cx = 0; cx < g.width; ++cx) {
      const int v = m.data()[g.index(cx, cy)];
      known += v >= 0;
      mismatches += v != ref.value(gx0 + cx, gy0 + cy);
    }
  EXPECT_GT(known, 1000u);
  EXPECT_EQ(known, ref.known());
  EXPECT_EQ(mismatches, 0u);
}

// ---------------------------------------------------------------------------------------------
// OctoMap file
// ---------------------------------------------------------------------------------------------

TEST(OccupancyMapper, SavesTheOctomapAsBt) {
  const Room room;
  const auto T = pose(0.31, -0.17, 0.45, 0.3);
  OccupancyMapper m(configOctomap(0.1));
  m.insertScan(scanRoom(room, T, 16, 360), T);
  ASSERT_TRUE(m.hasOctomap());
  std::size_t occupied = 0;
  double max_z = -1e9;
  m.forEachOccupiedVoxel([&](double, double, double z, double size) {
    ++occupied;
    max_z = std::max(max_z, z);
    EXPECT_GE(size, 0.1 - 1e-9);
  });
  EXPECT_GT(occupied, 500u);
  EXPECT_LT(max_z, 1.6);  // walls seen up to about 1.45 m

  const std::string path = ::testing::TempDir() + "segue_occupancy_test.bt";
  m.saveOctomap(path);
  octomap::OcTree loaded(0.5);
  ASSERT_TRUE(loaded.readBinary(path));
  EXPECT_DOUBLE_EQ(loaded.getResolution(), 0.1);
  std::size_t loaded_occupied = 0;
  m.forEachOccupiedVoxel([&](double x, double y, double z, double) {
    const octomap::OcTreeNode* node = loaded.search(x, y, z);
    loaded_occupied += node != nullptr && loaded.isNodeOccupied(node);
  });
  EXPECT_EQ(loaded_occupied, occupied);
  std::remove(path.c_str());

  OccupancyMapper flat(config2d());
  EXPECT_FALSE(flat.hasOctomap());
  EXPECT_THROW(flat.saveOctomap(path), std::runtime_error);
  EXPECT_THROW(m.saveOctomap("/nonexistent-dir/x.bt"), std::runtime_error);
}

}  // namespace
