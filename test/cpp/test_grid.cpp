#include <gtest/gtest.h>

#include "segue/core/grid.hpp"

using segue::GridGeometry;
using segue::OccupancyConvention;

TEST(GridGeometry, CellConversionsFollowOccupancyGridConventions) {
  GridGeometry g{10, 5, 0.5, -1.0, 2.0};
  EXPECT_EQ(g.cellX(-1.0), 0);
  EXPECT_EQ(g.cellX(-0.76), 0);
  EXPECT_EQ(g.cellX(3.99), 9);
  EXPECT_EQ(g.cellX(-1.01), -1);
  EXPECT_EQ(g.cellY(4.49), 4);
  EXPECT_DOUBLE_EQ(g.centerX(0), -0.75);
  EXPECT_DOUBLE_EQ(g.centerY(4), 4.25);
  EXPECT_TRUE(g.contains(9, 4));
  EXPECT_FALSE(g.contains(10, 4));
  EXPECT_EQ(g.index(3, 2), 23u);
}

TEST(GridGeometry, InvalidGeometryThrows) {
  GridGeometry g{10, 5, 0.0, 0.0, 0.0};
  EXPECT_THROW(g.checkValid(), std::invalid_argument);
}

TEST(OccupancyConvention, ClassifiesValues) {
  OccupancyConvention c;
  EXPECT_TRUE(c.isUnknown(-1));
  EXPECT_TRUE(c.isFree(0));
  EXPECT_TRUE(c.isFree(64));
  EXPECT_TRUE(c.isOccupied(65));
  EXPECT_TRUE(c.isOccupied(100));
  EXPECT_FALSE(c.isOccupied(-1));
}

TEST(SealWallGaps, ClosesOneCellGapsAndKeepsDoorways) {
  // 10 x 8 grid: free west half, a wall at x = 5 with a one-cell gap at y = 6 and a 3-cell
  // doorway at y = 1..3, unknown east of it
  GridGeometry g{10, 8, 0.1, 0.0, 0.0};
  std::vector<int8_t> d(g.size(), 0);
  for (int cy = 0; cy < 8; ++cy) {
    for (int cx = 6; cx < 10; ++cx) d[g.index(cx, cy)] = -1;
    d[g.index(5, cy)] = 100;
  }
  d[g.index(5, 6)] = -1;  // the gap
  for (int cy = 1; cy <= 3; ++cy) d[g.index(5, cy)] = 0;  // the doorway
  const segue::OccupancyView occ(d.data(), g);
  const std::vector<int8_t> s = segue::sealWallGaps(occ, OccupancyConvention{});
  ASSERT_EQ(s.size(), d.size());
  EXPECT_EQ(s[g.index(5, 6)], 100);  // the gap is closed ...
  EXPECT_EQ(s[g.index(6, 6)], 100);  // ... and so is the unknown cell behind the wall
  EXPECT_EQ(s[g.index(6, 2)], -1);   // the doorway's middle stays open
  EXPECT_EQ(s[g.index(7, 6)], -1);   // two cells behind the wall: unknown as before
  for (int cy = 0; cy < 8; ++cy)
    for (int cx = 0; cx < 5; ++cx) EXPECT_EQ(s[g.index(cx, cy)], d[g.index(cx, cy)]);  // known cells unchanged
  // free and occupied cells never change; only unknown cells next to occupied ones do
  for (std::size_t i = 0; i < d.size(); ++i) {
    if (d[i] != s[i]) {
      EXPECT_EQ(d[i], -1);
      EXPECT_EQ(s[i], 100);
    }
  }
}
