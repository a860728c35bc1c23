// The interval sums (RayFan::sumVisible, PoseScorerConfig::interval_sums) against the
// cell-by-cell sweep (RayFan::forEachVisible, the reference path): the same counts and the same
// fixed-point sums, bit for bit, on many seeded maps, cones, ranges and resolutions.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <vector>

#include "segue/core/pose_scorer.hpp"
#include "segue/core/ray_fan.hpp"
#include "segue/core/view_mask.hpp"

namespace {

using segue::GridGeometry;
using segue::GridView;
using segue::IntervalGrid;
using segue::IntervalScratch;
using segue::OccupancyView;
using segue::PoseScorer;
using segue::PoseScorerConfig;
using segue::RankRange;
using segue::RayFan;
using segue::ScoreOutputs;

constexpr double kPi = M_PI;

//! A padded test buffer: blocking flags and one value per cell, and the tables built from
//! them by plain loops (independent of the scorer's builder).
struct Buffer {
  int w, h;
  std::vector<uint8_t> block;
  std::vector<uint64_t> value;
  std::vector<uint64_t> row_prefix, col_prefix, row_bits, col_bits;
  Buffer(int width, int height) : w(width), h(height), block(std::size_t(width) * height, 0), value(block.size(), 0) {}
  IntervalGrid tables() {
    const int rw = (w + 63) / 64, cw = (h + 63) / 64;
    row_prefix.assign(std::size_t(h) * (w + 1), 0);
    col_prefix.assign(std::size_t(h + 1) * w, 0);
    row_bits.assign(std::size_t(h) * rw, 0);
    col_bits.assign(std::size_t(w) * cw, 0);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const std::size_t i = std::size_t(y) * w + x;
        row_prefix[std::size_t(y) * (w + 1) + x + 1] = row_prefix[std::size_t(y) * (w + 1) + x] + value[i];
        col_prefix[std::size_t(y + 1) * w + x] = col_prefix[std::size_t(y) * w + x] + value[i];
        if (block[i]) {
          row_bits[std::size_t(y) * rw + (x >> 6)] |= 1ull << (x & 63);
          col_bits[std::size_t(x) * cw + (y >> 6)] |= 1ull << (y & 63);
        }
      }
    }
    return IntervalGrid{row_prefix.data(), col_prefix.data(), row_bits.data(), col_bits.data(), w, h, rw, cw, 0, 0};
  }
};

struct Ctx {
  const Buffer* b;
  int width, height, origin_cx, origin_cy;
  const int32_t* offsets;
  static constexpr bool kPadded = true;
  bool blocks(std::ptrdiff_t cell) const { return b->block[static_cast<std::size_t>(cell)] != 0; }
};

struct Sum {
  const Buffer* b;
  uint64_t total = 0;
  void visit(uint32_t, uint32_t counted, std::ptrdiff_t cell) {
    if (counted) total += b->value[static_cast<std::size_t>(cell)];
  }
};

//! Random boxes, random single cells, and diagonal walls (the corner rule) inside a border of
//! `pad` blocking cells; values are random 40-bit numbers (any value works: sums are modular).
Buffer clutteredBuffer(int inner, int pad, double density, unsigned seed) {
  Buffer b(inner + 2 * pad, inner + 2 * pad);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::uniform_int_distribution<int> at(pad, pad + inner - 1), len(1, 6);
  for (int y = 0; y < b.h; ++y) {
    for (int x = 0; x < b.w; ++x) {
      const bool border = x < pad || y < pad || x >= pad + inner || y >= pad + inner;
      const std::size_t i = std::size_t(y) * b.w + x;
      b.block[i] = border || u(rng) < density * 0.3;
      b.value[i] = border ? 0 : (rng() & 0xffffffffffull);
    }
  }
  const int boxes = static_cast<int>(inner * inner * density / 20);
  for (int k = 0; k < boxes; ++k) {
    const int x0 = at(rng), y0 = at(rng), bw = len(rng), bh = len(rng);
    for (int y = y0; y < std::min(pad + inner, y0 + bh); ++y)
      for (int x = x0; x < std::min(pad + inner, x0 + bw); ++x) b.block[std::size_t(y) * b.w + x] = 1;
  }
  for (int k = 0; k < 6; ++k) {  // diagonal walls, both directions, with single-cell gaps
    const int x0 = at(rng), y0 = at(rng), n = 10 + len(rng) * 3, dir = (k & 1) ? 1 : -1;
    for (int t = 0; t < n; ++t) {
      const int x = x0 + t, y = y0 + dir * t;
      if (x >= pad + inner || y < pad || y >= pad + inner) break;
      if (t % 9 != 4) b.block[std::size_t(y) * b.w + x] = 1;
    }
  }
  return b;
}

TEST(IntervalSums, FansPassTheirChecks) {
  for (double range : {1.0, 1.5, 2.0, 3.7, 10.0, 25.5, 40.0, 100.0, 150.0}) {
    for (double min_range : {0.0, 0.5 * range}) {
      RayFan fan(range, min_range);
      EXPECT_TRUE(fan.intervalsValid()) << "range " << range << " min " << min_range;
    }
  }
}

TEST(IntervalSums, EqualTheCellByCellSweepOnClutteredMaps) {
  std::mt19937 rng(99);
  std::uniform_real_distribution<double> uyaw(-kPi, kPi);
  int nonempty = 0, poses = 0;
  for (double range : {2.0, 5.5, 17.3, 40.0}) {
    for (double min_range : {0.0, 0.3 * range}) {
      RayFan fan(range, min_range);
      ASSERT_TRUE(fan.intervalsValid());
      const int pad = fan.reachCells();
      const std::vector<double> hfovs{0.05, kPi / 3, kPi / 2, 2.5, 2 * kPi};
      for (unsigned seed = 0; seed < 6; ++seed) {
        const double density = 0.02 + 0.05 * seed;
        Buffer b = clutteredBuffer(90, pad, density, 1000 * seed + static_cast<unsigned>(range));
        IntervalGrid g = b.tables();
        const std::vector<int32_t> offsets = fan.linearOffsets(b.w);
        std::vector<uint64_t> shadow(fan.shadowWords());
        IntervalScratch scratch;
        std::uniform_int_distribution<int> at(pad, pad + 89);
        for (int k = 0; k < 60; ++k) {
          const int cx = at(rng), cy = at(rng);
          const double hfov = hfovs[k % hfovs.size()];
          const RankRange ranks = fan.ranksForCone(uyaw(rng), hfov);
          Ctx ctx{&b, b.w, b.h, cx, cy, offsets.data()};
          Sum ref{&b};
          fan.forEachVisible(ctx, ranks, shadow.data(), ref);
          g.origin_cx = cx;
          g.origin_cy = cy;
          const uint64_t got = fan.sumVisible(g, ranks, scratch);
          ASSERT_EQ(got, ref.total) << "range " << range << " min " << min_range << " seed " << seed << " pose "
                                    << k << " at " << cx << "," << cy << " hfov " << hfov;
          nonempty += ref.total != 0;
          ++poses;
        }
      }
    }
  }
  EXPECT_GT(nonempty, poses * 3 / 4);
}

TEST(IntervalSums, EqualTheCellByCellSweepWithCountsOnEveryCell) {
  // Value 1 per cell: the sum is the number of visible cells of the cone (a mask size check).
  RayFan fan(30.0, 0.0);
  const int pad = fan.reachCells();
  Buffer b = clutteredBuffer(70, pad, 0.06, 5);
  for (std::size_t i = 0; i < b.value.size(); ++i) b.value[i] = b.value[i] ? 1 : 0;
  IntervalGrid g = b.tables();
  const std::vector<int32_t> offsets = fan.linearOffsets(b.w);
  std::vector<uint64_t> shadow(fan.shadowWords());
  IntervalScratch scratch;
  for (int cy = pad; cy < pad + 70; cy += 3) {
    for (int cx = pad; cx < pad + 70; cx += 3) {
      for (double yaw : {0.0, kPi / 4, -kPi / 2, 3.0}) {
        const RankRange ranks = fan.ranksForCone(yaw, kPi / 2);
        Ctx ctx{&b, b.w, b.h, cx, cy, offsets.data()};
        Sum ref{&b};
        fan.forEachVisible(ctx, ranks, shadow.data(), ref);
        g.origin_cx = cx;
        g.origin_cy = cy;
        ASSERT_EQ(fan.sumVisible(g, ranks, scratch), ref.total) << cx << "," << cy << " yaw " << yaw;
      }
    }
  }
}

struct Scene {
  GridGeometry geometry;
  std::vector<int8_t> occ;
  std::vector<float> score;
  std::vector<uint8_t> conv;
};

Scene scene(int width, int height, double res, unsigned seed, double density) {
  Scene s{GridGeometry{width, height, res, -1.0, 2.0}, {}, {}, {}};
  std::mt19937 rng(seed);
  s.occ.assign(s.geometry.size(), 0);
  std::uniform_int_distribution<int> ux(0, width - 1), uy(0, height - 1), len(1, 8);
  const int boxes = static_cast<int>(width * height * density / 20);
  for (int b = 0; b < boxes; ++b) {
    const int x0 = ux(rng), y0 = uy(rng), w = len(rng), h = len(rng);
    const int8_t v = (b % 4 == 0) ? int8_t(-1) : int8_t(100);
    for (int y = y0; y < std::min(height, y0 + h); ++y)
      for (int x = x0; x < std::min(width, x0 + w); ++x) s.occ[s.geometry.index(x, y)] = v;
  }
  std::uniform_real_distribution<float> u01(0.0f, 1.0f);
  s.score.resize(s.geometry.size());
  s.conv.resize(s.geometry.size());
  for (std::size_t i = 0; i < s.geometry.size(); ++i) {
    const float r = u01(rng);
    s.score[i] = r < 0.05f ? 1.0f : (r < 0.1f ? 0.0f : u01(rng));  // the ends of [0, 1] too
    s.conv[i] = u01(rng) < 0.2f ? 1 : 0;
  }
  return s;
}

TEST(IntervalSums, PoseScorerResultsAreBitIdenticalToTheReferencePath) {
  std::mt19937 rng(7);
  int compared = 0;
  for (unsigned seed = 0; seed < 8; ++seed) {
    const double res = seed % 2 ? 0.05 : 0.1;
    const Scene s = scene(150 + 10 * static_cast<int>(seed), 120, res, seed, 0.03 + 0.03 * (seed % 4));
    const OccupancyView occ(s.occ.data(), s.geometry);
    const GridView<const float> sc(s.score.data(), s.geometry);
    const GridView<const uint8_t> cv(s.conv.data(), s.geometry);
    const auto& g = s.geometry;
    std::uniform_real_distribution<double> ux(g.origin_x_m - 0.2, g.origin_x_m + g.width * res + 0.2);
    std::uniform_real_distribution<double> uy(g.origin_y_m - 0.2, g.origin_y_m + g.height * res + 0.2);
    std::uniform_real_distribution<double> uyaw(-4.0, 4.0);
    const std::size_t n = 400;
    std::vector<double> poses;
    for (std::size_t k = 0; k < n; ++k) {
      poses.push_back(ux(rng));
      poses.push_back(uy(rng));
      poses.push_back(uyaw(rng));
    }
    for (bool transparent : {true, false}) {
      for (double hfov : {kPi / 2, 1.2, 2 * kPi}) {
        PoseScorerConfig c;
        c.view.hfov_rad = hfov;
        c.view.max_range_m = seed % 3 ? 2.0 : 3.3;
        c.view.min_range_m = seed % 4 == 3 ? 0.4 : 0.0;
        c.view.unknown_is_transparent = transparent;
        c.min_visible_cells = 5;
        c.num_threads = 1 + static_cast<int>(seed % 2);
        PoseScorerConfig ref_c = c;
        ref_c.interval_sums = false;
        std::vector<float> m1(n), t1(n), m2(n), t2(n);
        std::vector<int32_t> c1(n), c2(n);
        PoseScorer(c).score(occ, sc, cv, poses.data(), n, ScoreOutputs{m1.data(), c1.data(), t1.data()});
        PoseScorer(ref_c).score(occ, sc, cv, poses.data(), n, ScoreOutputs{m2.data(), c2.data(), t2.data()});
        for (std::size_t k = 0; k < n; ++k) {
          ASSERT_EQ(c1[k], c2[k]) << "seed " << seed << " pose " << k;
          ASSERT_EQ(std::memcmp(&m1[k], &m2[k], sizeof(float)), 0) << "seed " << seed << " pose " << k;
          ASSERT_EQ(std::memcmp(&t1[k], &t2[k], sizeof(float)), 0) << "seed " << seed << " pose " << k;
          compared += c1[k] > 0;
        }
      }
    }
  }
  EXPECT_GT(compared, 8 * 6 * 200);
}

TEST(IntervalSums, SharedHeadingsAreBitIdenticalToTheReferencePath) {
  std::mt19937 rng(11);
  int compared = 0;
  for (unsigned seed = 0; seed < 4; ++seed) {
    const double res = 0.05;
    const Scene s = scene(140, 130, res, 50 + seed, 0.04 + 0.03 * seed);
    const OccupancyView occ(s.occ.data(), s.geometry);
    const GridView<const float> sc(s.score.data(), s.geometry);
    const GridView<const uint8_t> cv(s.conv.data(), s.geometry);
    const auto& g = s.geometry;
    std::uniform_real_distribution<double> ux(g.origin_x_m, g.origin_x_m + g.width * res);
    std::uniform_real_distribution<double> uy(g.origin_y_m, g.origin_y_m + g.height * res);
    const std::size_t n = 300;
    std::vector<double> positions;
    for (std::size_t k = 0; k < n; ++k) {
      positions.push_back(ux(rng));
      positions.push_back(uy(rng));
    }
    // 8 and 5 yaws share one circle per position (per-segment sums); 1 yaw walks its cone.
    const std::vector<std::vector<double>> yaw_sets{
        {0, kPi / 4, kPi / 2, 3 * kPi / 4, kPi, -3 * kPi / 4, -kPi / 2, -kPi / 4}, {0.3, 1.9, -2.2, 2.9, -0.7}, {1.1}};
    for (const auto& yaws : yaw_sets) {
      for (double hfov : {kPi / 2, 2 * kPi}) {
        PoseScorerConfig c;
        c.view.hfov_rad = hfov;
        c.view.max_range_m = 2.5;
        c.view.unknown_is_transparent = seed % 2 == 0;
        c.num_threads = 1;
        PoseScorerConfig ref_c = c;
        ref_c.interval_sums = false;
        const std::size_t m = n * yaws.size();
        std::vector<float> m1(m), t1(m), m2(m), t2(m);
        std::vector<int32_t> c1(m), c2(m);
        PoseScorer(c).scoreHeadings(occ, sc, cv, positions.data(), n, yaws.data(), yaws.size(),
                                    ScoreOutputs{m1.data(), c1.data(), t1.data()});
        PoseScorer(ref_c).scoreHeadings(occ, sc, cv, positions.data(), n, yaws.data(), yaws.size(),
                                        ScoreOutputs{m2.data(), c2.data(), t2.data()});
        for (std::size_t k = 0; k < m; ++k) {
          ASSERT_EQ(c1[k], c2[k]) << "seed " << seed << " entry " << k << " yaws " << yaws.size();
          ASSERT_EQ(std::memcmp(&m1[k], &m2[k], sizeof(float)), 0) << "seed " << seed << " entry " << k;
          ASSERT_EQ(std::memcmp(&t1[k], &t2[k], sizeof(float)), 0) << "seed " << seed << " entry " << k;
          compared += c1[k] > 0;
        }
      }
    }
  }
  EXPECT_GT(compared, 4 * 2 * 300 * 14 / 2);
}

}  // namespace
