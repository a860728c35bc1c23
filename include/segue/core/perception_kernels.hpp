// Per-pixel and per-point kernels of the perception layer, moved out of numpy for speed (they run
// on every camera frame). bilinearGather and simulatedViewQuality have plain numpy references in
// segue/perception, which the tests compare them with; simulatedViewQuality, simulatedPatchSums
// and patchMinimum give their first formulations' results bit for bit (the scalar kernel below,
// numpy's bincount and minimum.at: test/python/test_perception_kernels_identity.py), so episodes
// replay to the last bit. The SSE paths use the scalar code's IEEE operations in its order; a
// build that contracts multiply-adds (-march=native with FMA) is not covered by that check.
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
//! The first, pixel-by-pixel formulation of simulatedViewQuality (the same bits; for tests).
void simulatedViewQualityReference(const float* depth, const float* rays, int height, int width,
                                   float distance_half_m, float angle_exponent, float* out);

//! out[p] = the minimum of values[k] over the k < count with index[k] = p, +inf where there is
//! none (size patches): numpy's ``np.minimum.at(out, index, values)`` on an inf-filled out, the
//! same bits (NaN propagates, ties keep the later value). Indices outside [0, size) are
//! checked (std::out_of_range).
void patchMinimum(const int64_t* index, const double* values, int64_t count, int64_t size,
                  double* out);

//! std::pow(x, 0.25f) for x in [0, 1], bit for bit, about twice as fast: the double square
//! root of the double square root rounded to float, except where that lies within
//! kQuarterMidpointBand of a float ulp of the midpoint between two floats (a rounding that the
//! libm's powf may take the other way), at a power of two, 0, inf or NaN: std::pow there.
//! bench/pow_quarter_check.cpp checks every float in [0, 1] against std::pow.
constexpr double kQuarterMidpointBand = 0.01;
float quarterPower(float x);
//! x[k] = quarterPower(x[k]) for k < n, several at a time (the same bits).
void quarterPowers(float* x, int n);

//! Per-patch sums of the simulated extractor over an H x W frame cut into stride x stride
//! patches (ceil(W / stride) per row, row-major): class_sums[p * (num_classes + 1) + c] +=
//! quality of each pixel of patch p whose label is c (labels above num_classes count as 0,
//! void), and over the pixels with finite depth > 0 and quality > 0, depth_count[p] += 1 and
//! depth_sums[p] += depth. Added in pixel order in double precision, as numpy's bincount with
//! weights does (the same bits). The outputs must be zeroed by the caller.
void simulatedPatchSums(const uint16_t* labels, const float* quality, const float* depth,
                        int height, int width, int stride, int num_classes, double* class_sums,
                        int64_t* depth_count, double* depth_sums);

}  // namespace segue
