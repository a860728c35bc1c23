// Per-pixel and per-point kernels of the perception layer, moved out of numpy for speed (they run
// on every camera frame). Both have plain numpy references in segue/perception, which the tests
// compare them with.
#pragma once

#include <cstdint>

namespace segue {

//! out[k, :] = sum_{c < 4} weights[k, c] * table[index[k, c], :] for k < num_points: bilinear
//! sampling of patch features (or logits), `table` is rows x dim row-major. Indices must lie in
//! [0, rows) (checked: std::out_of_range).
void bilinearGather(const float* table, int64_t rows, int64_t dim, const int64_t* index,
                    const float* weights, int64_t num_points, float* out);

//! View quality of the simulated extractor per pixel, on an H x W depth image [m] (NaN = none)
//! with unit-z pixel rays `rays` (H x W x 3, distortion removed):
//!   q = 1 / (1 + (depth / distance_half_m)^2) * |cos(incidence)|^angle_exponent
//! with the surface normal from central differences of the back-projected points (one-sided at
//! the image edge); |cos| is 1 where the normal cannot be formed, q is 0 without depth.
void simulatedViewQuality(const float* depth, const float* rays, int height, int width,
                          float distance_half_m, float angle_exponent, float* out);

}  // namespace segue
