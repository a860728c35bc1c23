// Exhaustive check of the simulated extractor's x^(1/4) shortcut (src/core/perception_kernels.cpp,
// quarterPower) against std::pow(x, 0.25f) for every float x in [0, 1] (about 1.07e9 values):
// prints the number of inputs whose bits differ (must be 0) and the time of both per call.
//
//   g++ -O3 -std=c++17 -I include bench/pow_quarter_check.cpp src/core/perception_kernels.cpp
//     -o /tmp/pow_quarter_check && /tmp/pow_quarter_check
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>

#include "segue/core/perception_kernels.hpp"

int main() {
  volatile float exponent = 0.25f;  // not folded into the loop
  const float e = exponent;
  uint64_t mismatches = 0, n = 0;
  double t_pow = 0.0, t_quarter = 0.0, t_rows = 0.0;
  const uint32_t last = 0x3f800000u;  // 1.0f
  const uint32_t block = 1u << 20;
  static float xs[1u << 20], a[1u << 20], b[1u << 20], c[1u << 20];
  for (uint32_t start = 0; start <= last; start += block) {
    uint32_t m = 0;
    for (uint32_t bits = start; bits <= last && m < block; ++bits, ++m) std::memcpy(&xs[m], &bits, 4);
    auto t0 = std::chrono::steady_clock::now();
    for (uint32_t k = 0; k < m; ++k) a[k] = std::pow(xs[k], e);
    auto t1 = std::chrono::steady_clock::now();
    for (uint32_t k = 0; k < m; ++k) b[k] = segue::quarterPower(xs[k]);
    auto t2 = std::chrono::steady_clock::now();
    std::memcpy(c, xs, m * sizeof(float));
    segue::quarterPowers(c, static_cast<int>(m));
    auto t3 = std::chrono::steady_clock::now();
    t_rows += std::chrono::duration<double>(t3 - t2).count();
    t_pow += std::chrono::duration<double>(t1 - t0).count();
    t_quarter += std::chrono::duration<double>(t2 - t1).count();
    for (uint32_t k = 0; k < m; ++k) {
      if (std::memcmp(&a[k], &b[k], 4) != 0 || std::memcmp(&a[k], &c[k], 4) != 0) {
        if (mismatches < 8)
          std::printf("x=%a pow=%a quarter=%a rows=%a\n", xs[k], a[k], b[k], c[k]);
        ++mismatches;
      }
    }
    n += m;
  }
  std::printf("checked %llu floats in [0, 1]: %llu mismatches; ns per value: pow %.2f, "
              "quarterPower %.2f, quarterPowers %.2f\n",
              static_cast<unsigned long long>(n), static_cast<unsigned long long>(mismatches),
              1e9 * t_pow / n, 1e9 * t_quarter / n, 1e9 * t_rows / n);
  return mismatches == 0 ? 0 : 1;
}
