// View masks on small hand-built grids, and the ray fan's invariants.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "segue/core/ray_fan.hpp"
#include "segue/core/view_mask.hpp"

namespace {

using segue::RankRange;
using segue::GridGeometry;
using segue::OccupancyView;
using segue::Pose2D;
using segue::RayFan;
using segue::ViewMaskConfig;

constexpr double kPi = M_PI;

//! A caller-owned grid of occupancy values, all free unless set.
struct TestGrid {
  GridGeometry geometry;
  std::vector<int8_t> data;
  TestGrid(int width, int height, double resolution_m = 1.0, int8_t fill = 0)
      : geometry{width, height, resolution_m, 0.0, 0.0}, data(geometry.size(), fill) {}
  void set(int cx, int cy, int8_t v) { data[geometry.index(cx, cy)] = v; }
  OccupancyView view() const { return OccupancyView(data.data(), geometry); }
  //! Pose at the centre of cell (cx, cy).
  Pose2D at(int cx, int cy, double yaw = 0.0) const {
    return {geometry.centerX(cx), geometry.centerY(cy), yaw};
  }
  std::vector<uint8_t> mask(const Pose2D& pose, const ViewMaskConfig& config) const {
    std::vector<uint8_t> m(geometry.size(), 7);  // every byte must be overwritten
    segue::computeViewMask(view(), pose, config, m.data());
    return m;
  }
  bool visible(const std::vector<uint8_t>& m, int cx, int cy) const {
    return m[geometry.index(cx, cy)] != 0;
  }
};

ViewMaskConfig config360(double max_range_m) {
  ViewMaskConfig c;
  c.hfov_rad = 2 * kPi;
  c.max_range_m = max_range_m;
  return c;
}

int countOf(const std::vector<uint8_t>& m) {
  int n = 0;
  for (uint8_t v : m) n += v != 0;
  return n;
}

double wrapAngle(double a) { return std::remainder(a, 2 * kPi); }

double bearingOf(int dx, int dy) {
  double b = std::atan2(dy, dx);
  return b < 0 ? b + 2 * kPi : b;
}

TEST(RayFan, CountsEveryCellInRangeExactlyOnce) {
  for (double R : {1.0, 2.5, 7.3, 30.0, 100.0}) {
    RayFan fan(R, 0.0);
    const int Rc = static_cast<int>(std::floor(R));
    std::size_t expected = 0;
    for (int dy = -Rc; dy <= Rc; ++dy)
      for (int dx = -Rc; dx <= Rc; ++dx)
        if ((dx != 0 || dy != 0) && std::hypot(dx, dy) <= R + 1e-6) ++expected;
    EXPECT_EQ(fan.numOwned(), expected) << "R=" << R;
    // Each counted cell is in range, appears once, and its rank orders it by bearing.
    std::vector<int> seen(static_cast<std::size_t>((2 * Rc + 5) * (2 * Rc + 5)), 0);
    std::size_t owned = 0;
    for (std::size_t i = 0; i < fan.numCells(); ++i) {
      const int dx = fan.cellDx()[i], dy = fan.cellDy()[i];
      ASSERT_LE(std::hypot(dx, dy), R + 1.0 + 1e-9);
      const uint32_t r = fan.cellRank(i);
      if (r == RayFan::kNoRank) {
        EXPECT_GT(std::hypot(dx, dy), R);
        continue;
      }
      ++owned;
      ASSERT_LT(r, fan.numRanks());
      EXPECT_NEAR(fan.rankBearing(r), bearingOf(dx, dy), 1e-12);
      EXPECT_EQ(++seen[static_cast<std::size_t>((dy + Rc + 2) * (2 * Rc + 5) + dx + Rc + 2)], 1);
      // The cell's own bearing lies in its extent.
      const auto ext = fan.cellExtent(i);
      const uint32_t len = (ext.second + fan.numRanks() - ext.first) % fan.numRanks();
      EXPECT_LE((r + fan.numRanks() - ext.first) % fan.numRanks(), len);
    }
    EXPECT_EQ(owned, expected);
    for (uint32_t r = 1; r < fan.numRanks(); ++r) EXPECT_LT(fan.rankBearing(r - 1), fan.rankBearing(r));
  }
}

TEST(RayFan, MinRangeCellsAreNotCounted) {
  RayFan fan(10.0, 3.0);
  for (std::size_t i = 0; i < fan.numCells(); ++i) {
    if (fan.cellRank(i) != RayFan::kNoRank) {
      EXPECT_GE(std::hypot(fan.cellDx()[i], fan.cellDy()[i]), 3.0 - 1e-6);
    }
  }
  EXPECT_FALSE(fan.originVisible());
  EXPECT_THROW(RayFan(10.0, 11.0), std::invalid_argument);
  EXPECT_THROW(RayFan(-1.0, 0.0), std::invalid_argument);
  EXPECT_THROW(RayFan(std::nan(""), 0.0), std::invalid_argument);
}

TEST(RayFan, ConeRanksFollowTheBearings) {
  RayFan fan(100.0, 0.0);
  const uint32_t M = fan.numRanks();
  for (double yaw : {0.0, 0.3, kPi, -kPi, 3.0, -2.0, 100.0}) {
    for (double hfov : {0.01, kPi / 2, 3.0, 2 * kPi - 0.01}) {
      const RankRange r = fan.ranksForCone(yaw, hfov);
      for (uint32_t j = 0; j < M; ++j) {
        const double off = std::fabs(wrapAngle(fan.rankBearing(j) - yaw));
        if (off < hfov / 2 - 1e-8) {
          EXPECT_TRUE(fan.rankInRange(j, r)) << yaw << " " << hfov;
        }
        if (off > hfov / 2 + 1e-8) {
          EXPECT_FALSE(fan.rankInRange(j, r)) << yaw << " " << hfov;
        }
      }
    }
  }
  EXPECT_EQ(fan.ranksForCone(1.0, 2 * kPi).count, M);
  EXPECT_EQ(fan.ranksForCone(kPi, kPi / 2).first, fan.ranksForCone(-kPi, kPi / 2).first);
}

//! The exact rule, by brute force: no cell of S(target) but the target and the origin blocks.
bool exactlyVisible(const TestGrid& grid, const std::vector<uint8_t>& blocks, int ox, int oy, int tx, int ty) {
  for (const auto& c : RayFan::touchedCells(tx - ox, ty - oy)) {
    if ((c.first == 0 && c.second == 0) || (c.first == tx - ox && c.second == ty - oy)) continue;
    const int x = ox + c.first, y = oy + c.second;
    if (!grid.geometry.contains(x, y) || blocks[grid.geometry.index(x, y)]) return false;
  }
  return true;
}

TEST(ViewMask, EqualsTheExactRuleOnClutteredMaps) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int trial = 0; trial < 30; ++trial) {
    TestGrid grid(57, 49, 0.1);
    const double occupied = 0.01 + 0.14 * u(rng), unknown = 0.02 + 0.28 * u(rng);
    for (auto& v : grid.data) {
      const double p = u(rng);
      v = p < occupied ? 100 : (p < occupied + unknown ? -1 : 0);
    }
    const int ox = static_cast<int>(rng() % 57), oy = static_cast<int>(rng() % 49);
    grid.set(ox, oy, 0);
    ViewMaskConfig c;
    c.max_range_m = 1.0 + 3.0 * u(rng);
    c.hfov_rad = trial % 3 == 0 ? 2 * kPi : (kPi / 3) + (5 * kPi / 3) * u(rng);
    c.unknown_is_transparent = trial % 2 == 0;
    const double yaw = 7 * u(rng) - 3.5;
    const auto m = grid.mask(grid.at(ox, oy, yaw), c);
    const auto table = c.blockingTable();
    std::vector<uint8_t> blocks(grid.data.size());
    for (std::size_t i = 0; i < blocks.size(); ++i) blocks[i] = table[static_cast<uint8_t>(grid.data[i])];
    for (int ty = 0; ty < 49; ++ty) {
      for (int tx = 0; tx < 57; ++tx) {
        const int dx = tx - ox, dy = ty - oy;
        bool expected = dx == 0 && dy == 0;
        if (!expected && std::hypot(dx, dy) <= c.max_range_m / 0.1 + 1e-6) {
          const double off = std::fabs(wrapAngle(std::atan2(dy, dx) - yaw));
          if (c.hfov_rad < 2 * kPi && std::fabs(off - c.hfov_rad / 2) < 1e-7) continue;  // edge
          expected = (c.hfov_rad >= 2 * kPi || off <= c.hfov_rad / 2) && exactlyVisible(grid, blocks, ox, oy, tx, ty);
        }
        EXPECT_EQ(grid.visible(m, tx, ty), expected) << trial << ": " << ox << "," << oy << " -> " << tx << "," << ty;
      }
    }
  }
}

TEST(ViewMask, ADiagonalIsBlockedFromEitherSide) {
  // The case: from (2, 2) facing 45 degrees, a single occupied cell touching the
  // diagonal at a corner, on either side of it, hides the diagonal behind it.
  for (int side = 0; side < 2; ++side) {
    TestGrid grid(16, 16);
    grid.set(side ? 4 : 3, side ? 3 : 4, 100);
    ViewMaskConfig c;
    c.max_range_m = 20.0;
    const auto m = grid.mask(grid.at(2, 2, kPi / 4), c);
    EXPECT_TRUE(grid.visible(m, 3, 3));
    for (int k = 4; k <= 13; ++k) EXPECT_FALSE(grid.visible(m, k, k)) << side << " " << k;
  }
}

TEST(ViewMask, MirroredMapsGiveMirroredMasks) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 41;
    TestGrid grid(n, n, 0.1), flipped(n, n, 0.1), transposed(n, n, 0.1);
    for (int y = 0; y < n; ++y) {
      for (int x = 0; x < n; ++x) {
        const int8_t v = u(rng) < 0.12 ? 100 : 0;
        grid.set(x, y, v);
        flipped.set(x, n - 1 - y, v);
        transposed.set(y, x, v);
      }
    }
    const int ox = 5 + static_cast<int>(rng() % 31), oy = 5 + static_cast<int>(rng() % 31);
    grid.set(ox, oy, 0);
    flipped.set(ox, n - 1 - oy, 0);
    transposed.set(oy, ox, 0);
    ViewMaskConfig c;
    c.max_range_m = 2.0;
    c.hfov_rad = trial % 2 ? 2 * kPi : 2.0;
    const double yaw = 6 * u(rng) - 3;
    const auto m = grid.mask(grid.at(ox, oy, yaw), c);
    const auto mf = flipped.mask(flipped.at(ox, n - 1 - oy, -yaw), c);
    const auto mt = transposed.mask(transposed.at(oy, ox, kPi / 2 - yaw), c);
    for (int y = 0; y < n; ++y) {
      for (int x = 0; x < n; ++x) {
        EXPECT_EQ(grid.visible(m, x, y), flipped.visible(mf, x, n - 1 - y)) << trial;
        const double off = std::fabs(wrapAngle(std::atan2(y - oy, x - ox) - yaw));
        if (std::fabs(off - c.hfov_rad / 2) < 1e-7) continue;  // the transposed yaw rounds
        EXPECT_EQ(grid.visible(m, x, y), transposed.visible(mt, y, x)) << trial;
      }
    }
  }
}

TEST(ViewMask, EmptyMapFullCircleSeesEveryCellInRange) {
  TestGrid grid(61, 61, 0.05);
  const ViewMaskConfig c = config360(1.25);  // 25 cells
  const auto m = grid.mask(grid.at(30, 30), c);
  for (int cy = 0; cy < 61; ++cy) {
    for (int cx = 0; cx < 61; ++cx) {
      const bool in_range = std::hypot(cx - 30, cy - 30) <= 25.0 + 1e-9;
      EXPECT_EQ(grid.visible(m, cx, cy), in_range) << cx << "," << cy;
    }
  }
}

TEST(ViewMask, NoCellInTheConeIsMissedAtMaxRange) {
  // 5 m at 0.05 m: the benchmark's range. Every cell whose centre bearing is inside the cone
  // must be visible on an empty map; none outside.
  TestGrid grid(221, 221, 0.05);
  ViewMaskConfig c;
  c.hfov_rad = kPi / 2;
  c.max_range_m = 5.0;
  for (double yaw : {0.0, 0.7, kPi, -2.5}) {
    const auto m = grid.mask(grid.at(110, 110, yaw), c);
    const double half_bin = 1e-8;
    int inside = 0;
    for (int cy = 0; cy < 221; ++cy) {
      for (int cx = 0; cx < 221; ++cx) {
        const int dx = cx - 110, dy = cy - 110;
        const double d = std::hypot(dx, dy);
        if (d > 100.0 + 1e-9) {
          EXPECT_FALSE(grid.visible(m, cx, cy));
          continue;
        }
        if (d == 0) continue;
        const double off = std::fabs(wrapAngle(std::atan2(dy, dx) - yaw));
        if (off < kPi / 4 - half_bin) {
          EXPECT_TRUE(grid.visible(m, cx, cy)) << dx << "," << dy;
          ++inside;
        }
        if (off > kPi / 4 + half_bin) {
          EXPECT_FALSE(grid.visible(m, cx, cy)) << dx << "," << dy;
        }
      }
    }
    EXPECT_GT(inside, 7750);  // the cone holds about pi * 100^2 / 4 = 7854 cells
  }
}

TEST(ViewMask, RoomWithKnownVisibility) {
  // An 11 x 11 free room inside a wall ring, in a free 21 x 21 map. From the centre the camera
  // sees the room and the inner faces of the walls; the four wall corners are hidden behind the
  // wall cells beside them (the lines to them pass the corner between two walls); nothing outside.
  TestGrid grid(21, 21);
  for (int i = 4; i <= 16; ++i) {
    grid.set(i, 4, 100);
    grid.set(i, 16, 100);
    grid.set(4, i, 100);
    grid.set(16, i, 100);
  }
  const auto m = grid.mask(grid.at(10, 10), config360(30.0));
  for (int cy = 0; cy < 21; ++cy) {
    for (int cx = 0; cx < 21; ++cx) {
      const bool inside = cx >= 5 && cx <= 15 && cy >= 5 && cy <= 15;
      const bool wall = !inside && cx >= 4 && cx <= 16 && cy >= 4 && cy <= 16;
      const bool corner = (cx == 4 || cx == 16) && (cy == 4 || cy == 16);
      EXPECT_EQ(grid.visible(m, cx, cy), inside || (wall && !corner)) << cx << "," << cy;
    }
  }
  EXPECT_EQ(countOf(m), 121 + 48 - 4);
}

TEST(ViewMask, PillarCastsAShadow) {
  TestGrid grid(41, 41);
  grid.set(25, 20, 100);  // 5 cells east of the pose
  const auto m = grid.mask(grid.at(20, 20), config360(20.0));
  EXPECT_TRUE(grid.visible(m, 25, 20));  // the pillar's face
  for (int cx = 26; cx <= 40; ++cx) EXPECT_FALSE(grid.visible(m, cx, 20)) << cx;
  EXPECT_FALSE(grid.visible(m, 40, 21));  // the line at x = 25 has y = 20.25: through the pillar
  EXPECT_TRUE(grid.visible(m, 30, 22));   // passes the pillar at y = 20.9
  EXPECT_TRUE(grid.visible(m, 30, 18));
  EXPECT_TRUE(grid.visible(m, 24, 20));
}

TEST(ViewMask, PoseInsideAnObstacleSeesNothing) {
  TestGrid grid(21, 21);
  grid.set(10, 10, 100);
  EXPECT_EQ(countOf(grid.mask(grid.at(10, 10), config360(5.0))), 0);
  // Unknown under the pose: transparent by default (sees), blocking when configured (nothing).
  grid.set(10, 10, -1);
  EXPECT_GT(countOf(grid.mask(grid.at(10, 10), config360(5.0))), 0);
  ViewMaskConfig blocking = config360(5.0);
  blocking.unknown_is_transparent = false;
  EXPECT_EQ(countOf(grid.mask(grid.at(10, 10), blocking)), 0);
}

TEST(ViewMask, PoseOffTheMapSeesNothing) {
  TestGrid grid(21, 21);
  EXPECT_EQ(countOf(grid.mask({-0.01, 5.0, 0.0}, config360(5.0))), 0);
  EXPECT_EQ(countOf(grid.mask({5.0, 21.0, 0.0}, config360(5.0))), 0);
  EXPECT_THROW(grid.mask({std::nan(""), 5.0, 0.0}, config360(5.0)), std::invalid_argument);
}

TEST(ViewMask, PoseAtTheMapBorder) {
  // Rays leaving the map stop: looking off the map sees only the pose's own cell; looking in,
  // the mask is the in-map part of the mask a pose with room around it sees.
  ViewMaskConfig c;
  c.max_range_m = 8.0;
  TestGrid edge(20, 20);
  EXPECT_EQ(countOf(edge.mask(edge.at(0, 10, kPi), c)), 1);
  TestGrid big(40, 40);
  for (double yaw : {0.0, kPi / 2, -kPi / 2, 0.3}) {
    const auto me = edge.mask(edge.at(0, 10, yaw), c);
    const auto mb = big.mask(big.at(10, 20, yaw), c);
    for (int cy = 0; cy < 20; ++cy)
      for (int cx = 0; cx < 20; ++cx)
        EXPECT_EQ(edge.visible(me, cx, cy), big.visible(mb, cx + 10, cy + 10)) << yaw << " " << cx << "," << cy;
  }
  // A corner pose with a full circle.
  const auto mc = edge.mask(edge.at(19, 19), config360(8.0));
  for (int cy = 0; cy < 20; ++cy)
    for (int cx = 0; cx < 20; ++cx)
      EXPECT_EQ(edge.visible(mc, cx, cy), std::hypot(cx - 19, cy - 19) <= 8.0 + 1e-9);
}

TEST(ViewMask, FieldOfViewAcrossTheSeam) {
  TestGrid grid(41, 41, 0.1);
  grid.set(5, 20, 100);  // a pillar straight behind (west of) the pose, 15 cells away
  ViewMaskConfig c;
  c.max_range_m = 2.0;
  const auto west = grid.mask(grid.at(20, 20, kPi), c);
  EXPECT_EQ(west, grid.mask(grid.at(20, 20, -kPi), c));
  EXPECT_EQ(west, grid.mask(grid.at(20, 20, 3 * kPi), c));
  EXPECT_TRUE(grid.visible(west, 5, 20));
  EXPECT_FALSE(grid.visible(west, 4, 20));
  EXPECT_TRUE(grid.visible(west, 10, 25));   // bearing above the seam
  EXPECT_TRUE(grid.visible(west, 10, 15));   // bearing below the seam
  EXPECT_FALSE(grid.visible(west, 30, 20));  // ahead of the camera's back
  const double half_bin = 1e-8;
  int n_west = 0;
  for (int cy = 0; cy < 41; ++cy) {
    for (int cx = 0; cx < 41; ++cx) {
      const int dx = cx - 20, dy = cy - 20;
      if (dx == 0 && dy == 0) continue;
      const double off = std::fabs(wrapAngle(std::atan2(dy, dx) - kPi));
      if (grid.visible(west, cx, cy)) {
        EXPECT_LE(off, kPi / 4 + half_bin);
        ++n_west;
      }
    }
  }
  // Looking east on the mirrored map sees the mirrored cells.
  TestGrid mirrored(41, 41, 0.1);
  mirrored.set(35, 20, 100);
  const auto east = mirrored.mask(mirrored.at(20, 20, 0.0), c);
  EXPECT_EQ(n_west + 1, countOf(east));
  for (int cy = 0; cy < 41; ++cy)
    for (int cx = 0; cx < 41; ++cx) EXPECT_EQ(grid.visible(west, cx, cy), mirrored.visible(east, 40 - cx, cy));
}

TEST(ViewMask, NoLeakThroughAThinDiagonalWall) {
  // Wall cells touch only at corners: x + y == 40 (and, second map, x - y == 0).
  TestGrid anti(41, 41), diag(41, 41);
  for (int i = 0; i <= 40; ++i) {
    anti.set(i, 40 - i, 100);
    diag.set(i, i, 100);
  }
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> yaw(-kPi, kPi);
  for (int trial = 0; trial < 40; ++trial) {
    const int a = 2 + trial % 15, b = 2 + (trial * 7) % 15;
    const auto ma = anti.mask(anti.at(a, b, yaw(rng)), config360(60.0));
    const auto md = diag.mask(diag.at(a + 20, b, yaw(rng)), config360(60.0));
    for (int cy = 0; cy < 41; ++cy) {
      for (int cx = 0; cx < 41; ++cx) {
        if (cx + cy > 40) {
          EXPECT_FALSE(anti.visible(ma, cx, cy)) << a << "," << b << " -> " << cx << "," << cy;
        }
        if (cy > cx) {
          EXPECT_FALSE(diag.visible(md, cx, cy)) << a + 20 << "," << b << " -> " << cx << "," << cy;
        }
      }
    }
    EXPECT_GT(countOf(ma), 10);
  }
}

TEST(ViewMask, RangeLimits) {
  TestGrid grid(41, 41, 0.5);
  ViewMaskConfig c = config360(5.0);  // 10 cells
  c.min_range_m = 1.5;                // 3 cells
  const auto m = grid.mask(grid.at(20, 20), c);
  EXPECT_TRUE(grid.visible(m, 30, 20));   // 10 cells: inclusive
  EXPECT_TRUE(grid.visible(m, 28, 26));   // (8, 6): 10 cells
  EXPECT_FALSE(grid.visible(m, 28, 27));  // 10.6 cells
  EXPECT_FALSE(grid.visible(m, 31, 20));
  EXPECT_TRUE(grid.visible(m, 23, 20));   // 3 cells: inclusive
  EXPECT_FALSE(grid.visible(m, 22, 20));  // nearer than min range
  EXPECT_FALSE(grid.visible(m, 22, 22));  // 2.83 cells
  EXPECT_FALSE(grid.visible(m, 20, 20));  // the pose's own cell: min range > 0
  // Cells nearer than the minimum range still block.
  grid.set(22, 20, 100);
  const auto blocked = grid.mask(grid.at(20, 20), c);
  EXPECT_FALSE(grid.visible(blocked, 22, 20));
  EXPECT_FALSE(grid.visible(blocked, 25, 20));
  EXPECT_TRUE(grid.visible(blocked, 25, 22));
}

TEST(ViewMask, UnknownCellsTransparentByDefault) {
  TestGrid grid(31, 31);
  for (int y = 0; y < 31; ++y) grid.set(20, y, -1);  // a wall of unknown cells
  const auto seen = grid.mask(grid.at(10, 15), config360(20.0));
  EXPECT_TRUE(grid.visible(seen, 20, 15));
  EXPECT_TRUE(grid.visible(seen, 25, 15));
  ViewMaskConfig blocking = config360(20.0);
  blocking.unknown_is_transparent = false;
  const auto hidden = grid.mask(grid.at(10, 15), blocking);
  EXPECT_TRUE(grid.visible(hidden, 20, 15));  // the unknown cell itself is seen
  EXPECT_FALSE(grid.visible(hidden, 25, 15));
  // Values outside 0..100 are unknown too; the occupied threshold is configurable.
  grid.set(20, 15, 70);
  ViewMaskConfig high = config360(20.0);
  high.occupied_threshold = 80;
  EXPECT_TRUE(grid.visible(grid.mask(grid.at(10, 15), high), 21, 15));
  EXPECT_FALSE(grid.visible(grid.mask(grid.at(10, 15), config360(20.0)), 21, 15));
}

TEST(ViewMaskConfig, RejectsBadFields) {
  ViewMaskConfig c;
  c.hfov_rad = 0.0;
  EXPECT_THROW(c.checkValid(), std::invalid_argument);
  c = ViewMaskConfig();
  c.hfov_rad = 7.0;
  EXPECT_THROW(c.checkValid(), std::invalid_argument);
  c = ViewMaskConfig();
  c.min_range_m = 6.0;
  EXPECT_THROW(c.checkValid(), std::invalid_argument);
  c = ViewMaskConfig();
  c.occupied_threshold = 0;
  EXPECT_THROW(c.checkValid(), std::invalid_argument);
  c = ViewMaskConfig();
  c.hfov_rad = 2 * kPi;
  EXPECT_NO_THROW(c.checkValid());
}

}  // namespace

namespace {

TEST(RayFan, TinyAndHugeRanges) {
  // A range below one cell: no nodes, only the pose's own cell is visible.
  TestGrid grid(5, 5, 1.0);
  ViewMaskConfig c = config360(0.4);
  EXPECT_EQ(countOf(grid.mask(grid.at(2, 2), c)), 1);
  EXPECT_EQ(RayFan(0.4, 0.0).numOwned(), 0u);
  EXPECT_THROW(RayFan(RayFan::kMaxRangeCells + 1, 0.0), std::invalid_argument);
  c.max_range_m = 2000.0;
  EXPECT_THROW(grid.mask(grid.at(2, 2), c), std::invalid_argument);
}

}  // namespace
