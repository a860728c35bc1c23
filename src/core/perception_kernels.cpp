#include "segue/core/perception_kernels.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "clones.hpp"

namespace segue {

namespace {

SEGUE_CLONES void gather4(const float* table, int64_t dim, const int64_t* index,
                          const float* weights, int64_t num_points, float* out) {
  for (int64_t k = 0; k < num_points; ++k) {
    const float* r0 = table + index[4 * k] * dim;
    const float* r1 = table + index[4 * k + 1] * dim;
    const float* r2 = table + index[4 * k + 2] * dim;
    const float* r3 = table + index[4 * k + 3] * dim;
    const float w0 = weights[4 * k], w1 = weights[4 * k + 1], w2 = weights[4 * k + 2],
                w3 = weights[4 * k + 3];
    float* o = out + k * dim;
    // same association as the numpy reference: ((r0 w0 + r1 w1) + r2 w2) + r3 w3
    for (int64_t d = 0; d < dim; ++d) {
      float v = r0[d] * w0;
      v += r1[d] * w1;
      v += r2[d] * w2;
      v += r3[d] * w3;
      o[d] = v;
    }
  }
}

}  // namespace

void bilinearGather(const float* table, int64_t rows, int64_t dim, const int64_t* index,
                    const float* weights, int64_t num_points, float* out) {
  for (int64_t i = 0; i < 4 * num_points; ++i) {
    if (index[i] < 0 || index[i] >= rows)
      throw std::out_of_range("bilinearGather: index " + std::to_string(index[i]) +
                              " outside the table's " + std::to_string(rows) + " rows");
  }
  gather4(table, dim, index, weights, num_points, out);
}

float quarterPower(float x) {
  const double y = std::sqrt(std::sqrt(static_cast<double>(x)));
  const float f = static_cast<float>(y);
  uint32_t bits;
  std::memcpy(&bits, &f, sizeof bits);
  // f a power of two (or 0, inf, NaN) has neighbours at different distances: std::pow decides
  if ((bits & 0x007fffffu) == 0u || (bits & 0x7f800000u) == 0x7f800000u)
    return std::pow(x, 0.25f);
  const uint32_t exponent_bits = bits & 0x7f800000u;
  float scale;
  std::memcpy(&scale, &exponent_bits, sizeof scale);
  const double ulp = static_cast<double>(scale) * 0x1p-23;
  // y within kQuarterMidpointBand ulp of the midpoint between two floats: std::pow decides
  if (std::fabs(y - static_cast<double>(f)) > (0.5 - kQuarterMidpointBand) * ulp)
    return std::pow(x, 0.25f);
  return f;
}

namespace {

// |cos(incidence)| of pixel (v, u) from the back-projected points X = rx d, Y = ry d, Z = d of
// its row and the rows above and below (clamped at the image edge), with the same arithmetic,
// in the same order, as the numpy reference (segue.perception.simulated.surface_cosines).
inline float cosineAt(const float* X, const float* Y, const float* Z, int64_t row, int64_t up,
                      int64_t down, int u0, int u, int u1, float rx, float ry) {
  const float du0 = X[row + u1] - X[row + u0], du1 = Y[row + u1] - Y[row + u0],
              du2 = Z[row + u1] - Z[row + u0];
  const float dv0 = X[down + u] - X[up + u], dv1 = Y[down + u] - Y[up + u],
              dv2 = Z[down + u] - Z[up + u];
  const float nx = du1 * dv2 - du2 * dv1;
  const float ny = du2 * dv0 - du0 * dv2;
  const float nz = du0 * dv1 - du1 * dv0;
  const float cos_num = std::fabs(nx * rx + ny * ry + nz);
  const float den = std::sqrt((nx * nx + ny * ny + nz * nz) * (rx * rx + ry * ry + 1.0f));
  const float cs = cos_num / den;
  return std::isfinite(cs) ? std::min(cs, 1.0f) : 1.0f;
}

inline float cosinePower(float x, float angle_exponent) {
  if (angle_exponent == 0.5f) return std::sqrt(x);
  if (angle_exponent == 0.25f) return quarterPower(x);
  return std::pow(x, angle_exponent);
}

}  // namespace

// x[k] = quarterPower(x[k]) for k < n (x in [0, 1]), two lanes of doubles at a time: the same
// operations as quarterPower (IEEE square roots, conversions rounding to nearest), lanes that
// quarterPower would hand to std::pow get it here too
void quarterPowers(float* x, int n) {
  int k = 0;
#if defined(__SSE2__)
  const __m128d band = _mm_set1_pd(0.5 - kQuarterMidpointBand);
  const __m128d ulp_of_scale = _mm_set1_pd(0x1p-23);
  const __m128d abs_mask = _mm_castsi128_pd(_mm_set1_epi64x(0x7fffffffffffffffLL));
  const __m128i exponent_mask = _mm_set1_epi32(0x7f800000);
  const __m128i mantissa_mask = _mm_set1_epi32(0x007fffff);
  const __m128i zero = _mm_setzero_si128();
  for (; k + 4 <= n; k += 4) {
    const __m128 xs = _mm_loadu_ps(x + k);
    const __m128d y_lo = _mm_sqrt_pd(_mm_sqrt_pd(_mm_cvtps_pd(xs)));
    const __m128d y_hi = _mm_sqrt_pd(_mm_sqrt_pd(_mm_cvtps_pd(_mm_movehl_ps(xs, xs))));
    const __m128 f = _mm_movelh_ps(_mm_cvtpd_ps(y_lo), _mm_cvtpd_ps(y_hi));
    const __m128i bits = _mm_castps_si128(f);
    const __m128i exponent_bits = _mm_and_si128(bits, exponent_mask);
    const __m128 scale = _mm_castsi128_ps(exponent_bits);
    const __m128d ulp_lo = _mm_mul_pd(_mm_cvtps_pd(scale), ulp_of_scale);
    const __m128d ulp_hi = _mm_mul_pd(_mm_cvtps_pd(_mm_movehl_ps(scale, scale)), ulp_of_scale);
    const __m128d far_lo = _mm_cmpgt_pd(
        _mm_and_pd(_mm_sub_pd(y_lo, _mm_cvtps_pd(f)), abs_mask), _mm_mul_pd(band, ulp_lo));
    const __m128d far_hi = _mm_cmpgt_pd(
        _mm_and_pd(_mm_sub_pd(y_hi, _mm_cvtps_pd(_mm_movehl_ps(f, f))), abs_mask),
        _mm_mul_pd(band, ulp_hi));
    const int special =
        _mm_movemask_ps(_mm_castsi128_ps(_mm_or_si128(
            _mm_cmpeq_epi32(_mm_and_si128(bits, mantissa_mask), zero),
            _mm_cmpeq_epi32(exponent_bits, exponent_mask)))) |
        _mm_movemask_pd(far_lo) | (_mm_movemask_pd(far_hi) << 2);
    float out[4];
    _mm_storeu_ps(out, f);
    if (special != 0) {
      for (int j = 0; j < 4; ++j)
        if (special & (1 << j)) out[j] = std::pow(x[k + j], 0.25f);
    }
    std::memcpy(x + k, out, sizeof out);
  }
#endif
  for (; k < n; ++k) x[k] = quarterPower(x[k]);
}

namespace {

}  // namespace

void simulatedViewQuality(const float* depth, const float* rays, int height, int width,
                          float distance_half_m, float angle_exponent, float* out) {
  const int H = height, W = width;
  const int64_t n = static_cast<int64_t>(H) * W;
  const float inv_half = 1.0f / distance_half_m;
  const bool angle = angle_exponent > 0.0f;
  // planes of the back-projected points (the reference's rays * depth): X, Y and the rays' x, y
  std::vector<float> planes(angle ? 4 * n : 0);
  float* X = planes.data();
  float* Y = X + (angle ? n : 0);
  float* RX = Y + (angle ? n : 0);
  float* RY = RX + (angle ? n : 0);
  if (angle) {
    for (int64_t i = 0; i < n; ++i) {
      const float d = depth[i];
      RX[i] = rays[3 * i];
      RY[i] = rays[3 * i + 1];
      X[i] = rays[3 * i] * d;
      Y[i] = rays[3 * i + 1] * d;
    }
  }
  std::vector<float> cs_row(angle ? W : 0);
  for (int v = 0; v < H; ++v) {
    const int64_t row = static_cast<int64_t>(v) * W;
    const int64_t up = static_cast<int64_t>(std::max(v - 1, 0)) * W;
    const int64_t down = static_cast<int64_t>(std::min(v + 1, H - 1)) * W;
    if (angle) {
      float* cs = cs_row.data();
      int u = 0;
      // the edge columns (one-sided differences) and the remainder: scalar
      auto scalar = [&](int uu) {
        cs[uu] = cosineAt(X, Y, depth, row, up, down, std::max(uu - 1, 0),
                          uu, std::min(uu + 1, W - 1), RX[row + uu], RY[row + uu]);
      };
      scalar(0);
      u = 1;
#if defined(__SSE2__)
      // interior columns, four at a time: the same IEEE operations in the same order as
      // cosineAt (SSE single precision, no fused multiply-add), so the same bits
      const __m128 one = _mm_set1_ps(1.0f);
      const __m128 abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
      const __m128 inf = _mm_set1_ps(std::numeric_limits<float>::infinity());
      for (; u + 4 <= W - 1; u += 4) {
        const int64_t a = row + u + 1, b = row + u - 1, c = down + u, e = up + u;
        const __m128 du0 = _mm_sub_ps(_mm_loadu_ps(X + a), _mm_loadu_ps(X + b));
        const __m128 du1 = _mm_sub_ps(_mm_loadu_ps(Y + a), _mm_loadu_ps(Y + b));
        const __m128 du2 = _mm_sub_ps(_mm_loadu_ps(depth + a), _mm_loadu_ps(depth + b));
        const __m128 dv0 = _mm_sub_ps(_mm_loadu_ps(X + c), _mm_loadu_ps(X + e));
        const __m128 dv1 = _mm_sub_ps(_mm_loadu_ps(Y + c), _mm_loadu_ps(Y + e));
        const __m128 dv2 = _mm_sub_ps(_mm_loadu_ps(depth + c), _mm_loadu_ps(depth + e));
        const __m128 nx = _mm_sub_ps(_mm_mul_ps(du1, dv2), _mm_mul_ps(du2, dv1));
        const __m128 ny = _mm_sub_ps(_mm_mul_ps(du2, dv0), _mm_mul_ps(du0, dv2));
        const __m128 nz = _mm_sub_ps(_mm_mul_ps(du0, dv1), _mm_mul_ps(du1, dv0));
        const __m128 rx = _mm_loadu_ps(RX + row + u), ry = _mm_loadu_ps(RY + row + u);
        const __m128 num = _mm_and_ps(
            _mm_add_ps(_mm_add_ps(_mm_mul_ps(nx, rx), _mm_mul_ps(ny, ry)), nz), abs_mask);
        const __m128 nn = _mm_add_ps(_mm_add_ps(_mm_mul_ps(nx, nx), _mm_mul_ps(ny, ny)),
                                     _mm_mul_ps(nz, nz));
        const __m128 rr = _mm_add_ps(_mm_add_ps(_mm_mul_ps(rx, rx), _mm_mul_ps(ry, ry)), one);
        const __m128 q = _mm_div_ps(num, _mm_sqrt_ps(_mm_mul_ps(nn, rr)));
        // finite ? min(q, 1) : 1 (std::min(q, 1) is q unless 1 < q)
        const __m128 finite = _mm_cmplt_ps(_mm_and_ps(q, abs_mask), inf);
        const __m128 clipped = _mm_or_ps(_mm_and_ps(_mm_cmplt_ps(one, q), one),
                                         _mm_andnot_ps(_mm_cmplt_ps(one, q), q));
        _mm_storeu_ps(cs + u, _mm_or_ps(_mm_and_ps(finite, clipped), _mm_andnot_ps(finite, one)));
      }
#endif
      for (; u < W; ++u) scalar(u);
      if (angle_exponent == 0.25f) quarterPowers(cs, W);
    }
    float* power = cs_row.data();  // |cos|^angle_exponent (0.25: quarterPowers did it)
    if (angle && angle_exponent != 0.25f) {
      for (int u = 0; u < W; ++u) power[u] = cosinePower(power[u], angle_exponent);
    }
    int u = 0;
#if defined(__SSE2__)
    {
      // q = 1 / (1 + r^2) * power, 0 without depth: the scalar loop's operations, four at a time
      const __m128 one = _mm_set1_ps(1.0f);
      const __m128 half = _mm_set1_ps(inv_half);
      const __m128 abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
      const __m128 inf = _mm_set1_ps(std::numeric_limits<float>::infinity());
      const __m128 zero = _mm_setzero_ps();
      for (; u + 4 <= W; u += 4) {
        const __m128 d = _mm_loadu_ps(depth + row + u);
        const __m128 valid =
            _mm_and_ps(_mm_cmplt_ps(_mm_and_ps(d, abs_mask), inf), _mm_cmpgt_ps(d, zero));
        const __m128 r = _mm_mul_ps(d, half);
        __m128 q = _mm_div_ps(one, _mm_add_ps(one, _mm_mul_ps(r, r)));
        if (angle) q = _mm_mul_ps(q, _mm_loadu_ps(power + u));
        _mm_storeu_ps(out + row + u, _mm_and_ps(valid, q));
      }
    }
#endif
    for (; u < W; ++u) {
      const int64_t i = row + u;
      const float d = depth[i];
      if (!(std::isfinite(d) && d > 0.0f)) {
        out[i] = 0.0f;
        continue;
      }
      const float r = d * inv_half;
      float q = 1.0f / (1.0f + r * r);
      if (angle) q *= power[u];
      out[i] = q;
    }
  }
}

void patchMinimum(const int64_t* index, const double* values, int64_t count, int64_t size,
                  double* out) {
  for (int64_t k = 0; k < count; ++k) {
    if (index[k] < 0 || index[k] >= size)
      throw std::out_of_range("patchMinimum: index " + std::to_string(index[k]) +
                              " outside the " + std::to_string(size) + " patches");
  }
  std::fill(out, out + size, std::numeric_limits<double>::infinity());
  for (int64_t k = 0; k < count; ++k) {
    // numpy's minimum, argument for argument: (a < b or a is NaN) ? a : b
    const double a = out[index[k]], b = values[k];
    out[index[k]] = (a < b || std::isnan(a)) ? a : b;
  }
}

// The first formulation (pixel by pixel, std::pow): the reference simulatedViewQuality must
// match bit for bit (test/python/test_perception_kernels_identity.py).
void simulatedViewQualityReference(const float* depth, const float* rays, int height, int width,
                                   float distance_half_m, float angle_exponent, float* out) {
  const int H = height, W = width;
  auto point = [&](int v, int u, float* p) {
    const int64_t i = static_cast<int64_t>(v) * W + u;
    const float d = depth[i];
    p[0] = rays[3 * i] * d;
    p[1] = rays[3 * i + 1] * d;
    p[2] = d;
  };
  const float inv_half = 1.0f / distance_half_m;
  for (int v = 0; v < H; ++v) {
    const int v0 = std::max(v - 1, 0), v1 = std::min(v + 1, H - 1);
    for (int u = 0; u < W; ++u) {
      const int64_t i = static_cast<int64_t>(v) * W + u;
      const float d = depth[i];
      if (!(std::isfinite(d) && d > 0.0f)) {
        out[i] = 0.0f;
        continue;
      }
      const float r = d * inv_half;
      float q = 1.0f / (1.0f + r * r);
      if (angle_exponent > 0.0f) {
        const int u0 = std::max(u - 1, 0), u1 = std::min(u + 1, W - 1);
        float a[3], b[3], c[3], e[3];
        point(v, u1, a);
        point(v, u0, b);
        point(v1, u, c);
        point(v0, u, e);
        const float du0 = a[0] - b[0], du1 = a[1] - b[1], du2 = a[2] - b[2];
        const float dv0 = c[0] - e[0], dv1 = c[1] - e[1], dv2 = c[2] - e[2];
        const float nx = du1 * dv2 - du2 * dv1;
        const float ny = du2 * dv0 - du0 * dv2;
        const float nz = du0 * dv1 - du1 * dv0;
        const float rx = rays[3 * i], ry = rays[3 * i + 1];
        const float cos_num = std::fabs(nx * rx + ny * ry + nz);
        const float den = std::sqrt((nx * nx + ny * ny + nz * nz) * (rx * rx + ry * ry + 1.0f));
        float cs = cos_num / den;
        cs = std::isfinite(cs) ? std::min(cs, 1.0f) : 1.0f;
        q *= angle_exponent == 0.5f ? std::sqrt(cs) : std::pow(cs, angle_exponent);
      }
      out[i] = q;
    }
  }
}

void simulatedPatchSums(const uint16_t* labels, const float* quality, const float* depth,
                        int height, int width, int stride, int num_classes, double* class_sums,
                        int64_t* depth_count, double* depth_sums) {
  const int pw = (width + stride - 1) / stride;
  const int64_t bins = num_classes + 1;
  std::vector<int> col_patch(width);
  for (int u = 0; u < width; ++u) col_patch[u] = u / stride;
  // pixel order, as numpy's bincount adds its weights: the same sums to the last bit
  for (int v = 0; v < height; ++v) {
    const int64_t row = static_cast<int64_t>(v) * width;
    const int prow = (v / stride) * pw;
    for (int u = 0; u < width; ++u) {
      const int64_t i = row + u;
      const int64_t p = prow + col_patch[u];
      const int c = labels[i] > num_classes ? 0 : labels[i];
      const float q = quality[i];
      class_sums[p * bins + c] += static_cast<double>(q);
      const float d = depth[i];
      if (std::isfinite(d) && d > 0.0f && q > 0.0f) {
        depth_count[p] += 1;
        depth_sums[p] += static_cast<double>(d);
      }
    }
  }
}

}  // namespace segue
