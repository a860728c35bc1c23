#include "segue/core/perception_kernels.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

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

void simulatedViewQuality(const float* depth, const float* rays, int height, int width,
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

}  // namespace segue
