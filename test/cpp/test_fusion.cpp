#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "segue/core/fusion.hpp"
#include "segue/core/half.hpp"

using segue::FeatureStore;
using segue::FusionConfig;
using segue::FusionGrids;
using segue::GridGeometry;

namespace {

//! Normalised entropy in double precision, the reference for the store's kernel.
double referenceEntropy(const std::vector<float>& l, int* argmax) {
  double mx = l[0];
  int am = 0;
  for (std::size_t k = 1; k < l.size(); ++k)
    if (l[k] > mx) {
      mx = l[k];
      am = static_cast<int>(k);
    }
  double z = 0.0, t = 0.0;
  for (float v : l) {
    const double d = v - mx;
    z += std::exp(d);
    t += std::exp(d) * d;
  }
  *argmax = am;
  return (std::log(z) - t / z) / std::log(static_cast<double>(l.size()));
}

struct Fixture {
  explicit Fixture(int n = 8, int m = 150, int cache = 16384) : geometry{6, 4, 1.0, 0.0, 0.0} {
    std::mt19937 rng(7);
    std::normal_distribution<float> nd;
    weight.resize(static_cast<std::size_t>(m) * n);
    for (float& v : weight) v = 0.5f * nd(rng);
    bias.assign(m, 0.0f);
    FusionConfig c;
    c.feature_dim = n;
    c.num_classes = m;
    c.logit_cache_cells = cache;
    store = std::make_unique<FeatureStore>(c, weight.data(), bias.data());
    slot.assign(geometry.size(), -1);
    score.assign(geometry.size(), 1.0f);
    conv.assign(geometry.size(), 0);
  }
  FusionGrids grids() {
    FusionGrids g;
    g.slot = slot.data();
    g.score = score.data();
    g.converged = conv.data();
    g.geometry = geometry;
    return g;
  }
  std::vector<float> logitsOf(const float* x) const {
    const int n = store->config().feature_dim, m = store->config().num_classes;
    std::vector<float> l(m, 0.0f);
    for (int k = 0; k < m; ++k)
      for (int i = 0; i < n; ++i) l[k] += weight[static_cast<std::size_t>(k) * n + i] * x[i];
    return l;
  }
  GridGeometry geometry;
  std::vector<float> weight, bias;
  std::unique_ptr<FeatureStore> store;
  std::vector<int32_t> slot;
  std::vector<float> score;
  std::vector<uint8_t> conv;
};

}  // namespace

TEST(FeatureStore, EntropyKernelMatchesDoublePrecision) {
  std::mt19937 rng(3);
  std::normal_distribution<float> nd;
  for (int m : {2, 7, 8, 150, 151}) {
    for (float scale : {0.0f, 0.1f, 3.0f, 40.0f}) {
      std::vector<float> l(m);
      for (float& v : l) v = scale * nd(rng);
      int am = -2, am_ref = -3;
      const float s = FeatureStore::normalizedEntropy(l.data(), m, &am);
      const double s_ref = referenceEntropy(l, &am_ref);
      EXPECT_NEAR(s, s_ref, 2e-6) << "m=" << m << " scale=" << scale;
      EXPECT_EQ(am, am_ref);
    }
  }
  std::vector<float> uniform(150, 1.5f);
  EXPECT_NEAR(FeatureStore::normalizedEntropy(uniform.data(), 150, nullptr), 1.0f, 1e-6);
}

TEST(FeatureStore, FusesRunningMeanAndScores) {
  Fixture f;
  const int n = 8;
  std::vector<double> pts = {0.5, 0.5, 0.0, 0.7, 0.2, 0.0, 3.5, 2.5, 0.0};
  std::vector<float> feats(3 * n);
  for (int i = 0; i < 3 * n; ++i) feats[i] = 0.25f * static_cast<float>(i % 7) - 0.5f;
  auto st = f.store->integrate(f.grids(), pts.data(), 3, 3, feats.data(), false, nullptr, nullptr);
  EXPECT_EQ(st.points_fused, 3);
  EXPECT_EQ(st.cells_touched, 2);
  EXPECT_EQ(st.cells_new, 2);
  EXPECT_EQ(f.store->numCells(), 2);
  const int32_t s0 = f.slot[f.geometry.index(0, 0)];
  ASSERT_GE(s0, 0);
  std::vector<float> x(n);
  f.store->feature(s0, x.data());
  for (int i = 0; i < n; ++i) EXPECT_NEAR(x[i], 0.5f * (feats[i] + feats[n + i]), 1e-3f);
  EXPECT_FLOAT_EQ(f.store->cell(s0).weight, 2.0f);
  int am = -1, am_ref = -1;
  auto l = f.logitsOf(x.data());
  const double s_ref = referenceEntropy(l, &am_ref);
  EXPECT_NEAR(f.score[f.geometry.index(0, 0)], s_ref, 1e-4);
  f.store->normalizedEntropy(l.data(), 150, &am);
  EXPECT_EQ(f.store->cell(s0).cls, am_ref);
  EXPECT_EQ(f.store->cell(s0).gx, 0);
  EXPECT_EQ(f.store->cell(f.slot[f.geometry.index(3, 2)]).gy, 2);
  // untouched cells keep "no feature"
  EXPECT_EQ(f.slot[f.geometry.index(1, 1)], -1);
  EXPECT_FLOAT_EQ(f.score[f.geometry.index(1, 1)], 1.0f);
}

TEST(FeatureStore, DropsBadInputAndCountsIt) {
  Fixture f;
  const int n = 8;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> pts = {nan, 0.5, 0, 0.5, 0.5, 0, 9.0, 0.5, 0, -0.1, 0.5, 0, 1.5, 1.5, 0};
  std::vector<float> feats(5 * n, 1.0f);
  feats[4 * n + 3] = std::numeric_limits<float>::infinity();
  std::vector<float> w = {1.0f, 1.0f, 1.0f, 1.0f, 1.0f};
  auto st = f.store->integrate(f.grids(), pts.data(), 3, 5, feats.data(), false, nullptr, w.data());
  EXPECT_EQ(st.dropped_nonfinite_point, 1);
  EXPECT_EQ(st.dropped_outside_map, 2);
  EXPECT_EQ(st.dropped_nonfinite_feature, 1);
  EXPECT_EQ(st.points_fused, 1);
  EXPECT_EQ(f.store->numCells(), 1);  // the cell of the bad feature was never created
  EXPECT_EQ(f.slot[f.geometry.index(1, 1)], -1);
  w[1] = -1.0f;
  st = f.store->integrate(f.grids(), pts.data(), 3, 5, feats.data(), false, nullptr, w.data());
  EXPECT_EQ(st.dropped_bad_weight, 1);
  EXPECT_EQ(st.points_fused, 0);
}

TEST(FeatureStore, RatioTestConvergesOnlyRepeatedUpdates) {
  Fixture f;
  const int n = 8;
  std::vector<double> p = {2.5, 1.5, 0.0};
  std::vector<float> x(n, 0.3f);
  auto st = f.store->integrate(f.grids(), p.data(), 3, 1, x.data(), false, nullptr, nullptr);
  EXPECT_EQ(st.cells_converged, 0);
  st = f.store->integrate(f.grids(), p.data(), 3, 1, x.data(), false, nullptr, nullptr);
  EXPECT_EQ(st.cells_converged, 1);  // same score: s0 / s1 = 1 < 1.1
  EXPECT_EQ(f.conv[f.geometry.index(2, 1)], 1);
  st = f.store->integrate(f.grids(), p.data(), 3, 1, x.data(), false, nullptr, nullptr);
  EXPECT_EQ(st.cells_converged, 0);  // already converged, still updated
  EXPECT_FLOAT_EQ(f.store->cell(0).weight, 3.0f);
}

TEST(FeatureStore, EvictedLogitsAreRecomputedFromTheFeature) {
  // A cache of 2 cells: it grows to the 12 cells one call touches (they must all be held at
  // once), and alternating halves of the grid then evict each other.
  Fixture f(8, 150, 2);
  const int n = 8, m = 150;
  std::mt19937 rng(5);
  std::normal_distribution<float> nd;
  int64_t misses = 0;
  for (int round = 0; round < 4; ++round) {
    std::vector<double> pts;
    std::vector<float> feats, logits;
    for (int cy = 0; cy < 4; ++cy)
      for (int cx = 0; cx < 6; ++cx) {
        if ((cx + cy + round) % 2) continue;
        pts.insert(pts.end(), {cx + 0.5, cy + 0.5, 0.0});
        std::vector<float> x(n);
        for (float& v : x) v = nd(rng);
        auto l = f.logitsOf(x.data());
        feats.insert(feats.end(), x.begin(), x.end());
        logits.insert(logits.end(), l.begin(), l.end());
      }
    auto st = f.store->integrate(f.grids(), pts.data(), 3, 12, feats.data(), false, logits.data(),
                                 nullptr);
    misses += st.logit_cache_misses;
    EXPECT_EQ(st.cells_touched, 12);
  }
  EXPECT_GT(misses, 0);
  // Every cell's logits (cached or recomputed) equal g of its stored feature.
  for (int64_t s = 0; s < f.store->numCells(); ++s) {
    std::vector<float> x(n), l(m);
    f.store->feature(s, x.data());
    f.store->logits(s, l.data());
    auto want = f.logitsOf(x.data());
    for (int k = 0; k < m; ++k) EXPECT_NEAR(l[k], want[k], 5e-3f);
  }
}

TEST(FeatureStore, FillGridsPlacesCellsInAShiftedWindow) {
  Fixture f;
  std::vector<double> p = {4.5, 3.5, 0.0};
  std::vector<float> x(8, 1.0f);
  f.store->integrate(f.grids(), p.data(), 3, 1, x.data(), false, nullptr, nullptr);
  GridGeometry g2{3, 3, 1.0, 3.0, 2.0};
  std::vector<int32_t> slot(9, -1);
  std::vector<float> score(9, 1.0f);
  std::vector<uint8_t> conv(9, 0);
  FusionGrids w{slot.data(), score.data(), conv.data(), g2, 3, 2};
  EXPECT_EQ(f.store->fillGrids(w), 1);
  EXPECT_EQ(slot[g2.index(1, 1)], 0);
  EXPECT_LT(score[g2.index(1, 1)], 1.0f);
}

TEST(FeatureStore, InvalidConfigThrows) {
  FusionConfig c;
  c.feature_dim = 0;
  c.num_classes = 150;
  EXPECT_THROW(c.checkValid(), std::invalid_argument);
  c.feature_dim = 4;
  c.convergence_ratio = 1.0;
  EXPECT_THROW(c.checkValid(), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// The portable binary16 conversions (the half type on compilers without _Float16, GCC 9)
// ---------------------------------------------------------------------------------------------
namespace {
std::uint32_t floatBits(float f) {
  std::uint32_t b;
  std::memcpy(&b, &f, sizeof b);
  return b;
}
float bitsFloat(std::uint32_t b) {
  float f;
  std::memcpy(&f, &b, sizeof f);
  return f;
}
}  // namespace

TEST(HalfBits, EveryHalfValueRoundTripsAndKnownValuesConvert) {
  using segue::half_bits::fromFloat;
  using segue::half_bits::toFloat;
  EXPECT_EQ(toFloat(0x3C00), 1.0f);
  EXPECT_EQ(toFloat(0xC000), -2.0f);
  EXPECT_EQ(toFloat(0x7BFF), 65504.0f);
  EXPECT_EQ(toFloat(0x0001), std::ldexp(1.0f, -24));  // smallest subnormal
  EXPECT_EQ(toFloat(0x03FF), std::ldexp(1023.0f, -24));  // largest subnormal
  EXPECT_TRUE(std::isinf(toFloat(0x7C00)) && toFloat(0xFC00) < 0.0f);
  EXPECT_EQ(fromFloat(65520.0f), 0x7C00);  // halfway above the largest half: rounds to Inf
  EXPECT_EQ(fromFloat(65519.0f), 0x7BFF);
  EXPECT_EQ(fromFloat(std::ldexp(1.0f, -25)), 0x0000);  // tie to even (0)
  EXPECT_EQ(fromFloat(std::ldexp(3.0f, -25)), 0x0002);  // tie to even (2)
  EXPECT_EQ(fromFloat(1.0f + std::ldexp(1.0f, -11)), 0x3C00);  // tie to even, down
  EXPECT_EQ(fromFloat(1.0f + 3 * std::ldexp(1.0f, -11)), 0x3C02);  // tie to even, up
  EXPECT_EQ(fromFloat(-0.0f), 0x8000);
  for (std::uint32_t h = 0; h < 0x10000; ++h) {
    const float f = toFloat(static_cast<std::uint16_t>(h));
    if (std::isnan(f)) {
      EXPECT_EQ(h & 0x7C00u, 0x7C00u);
      EXPECT_NE(h & 0x3FFu, 0u);
      EXPECT_TRUE(std::isnan(toFloat(fromFloat(f))));
      continue;
    }
    ASSERT_EQ(fromFloat(f), h) << "half bits " << h;
  }
}

TEST(HalfBits, FloatsRoundToTheNearestHalfTiesToEven) {
  using segue::half_bits::fromFloat;
  using segue::half_bits::toFloat;
  std::mt19937 rng(7);
  std::uniform_int_distribution<std::uint32_t> bits;
  for (int k = 0; k < 200000; ++k) {
    // magnitudes over the half range and just beyond it (exponents 2^-27 .. 2^17)
    std::uint32_t b = bits(rng);
    b = (b & 0x807FFFFFu) | ((100u + (b >> 23) % 45u) << 23);
    const float f = bitsFloat(b);
    const std::uint16_t h = fromFloat(f);
#if defined(__FLT16_MAX__)
    const _Float16 ref = static_cast<_Float16>(f);
    std::uint16_t ref_bits;
    std::memcpy(&ref_bits, &ref, sizeof ref_bits);
    ASSERT_EQ(h, ref_bits) << "float bits " << floatBits(f);
#endif
    // against the definition: no half value lies nearer, and ties go to the even one
    const double x = f, got = toFloat(h);
    if (std::isinf(got)) {
      EXPECT_GE(std::abs(x), 65520.0);
      continue;
    }
    for (int d : {-1, 1}) {
      const std::uint16_t nb = static_cast<std::uint16_t>(h + d);
      if ((h & 0x7FFFu) == 0 && d == -1) continue;  // (no neighbour below zero's bits)
      const double other = toFloat(nb);
      if (std::isnan(other) || std::isinf(other)) continue;
      const double e_got = std::abs(x - got), e_other = std::abs(x - other);
      ASSERT_LE(e_got, e_other) << "float bits " << floatBits(f);
      if (e_got == e_other) {
        ASSERT_EQ(h & 1u, 0u) << "tie not to even: " << floatBits(f);
      }
    }
  }
}
