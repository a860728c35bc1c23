#include "segue/core/fusion.hpp"
#include "segue/core/half.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>

#if defined(__x86_64__) && defined(__GNUC__)
#include <cpuid.h>
#include <immintrin.h>
#endif

#include "clones.hpp"
#define SEGUE_INLINE inline __attribute__((always_inline))

namespace segue {

void FusionConfig::checkValid() const {
  if (feature_dim < 1) throw std::invalid_argument("FusionConfig: feature_dim must be >= 1");
  if (num_classes < 2) throw std::invalid_argument("FusionConfig: num_classes must be >= 2");
  if (!(convergence_ratio > 1.0) || !std::isfinite(convergence_ratio))
    throw std::invalid_argument("FusionConfig: convergence_ratio must be finite and > 1");
  if (chunk_cells < 1) throw std::invalid_argument("FusionConfig: chunk_cells must be >= 1");
  if (logit_cache_cells < 1) throw std::invalid_argument("FusionConfig: logit_cache_cells must be >= 1");
}

namespace {

// ----------------------------------------------------------------------------------------------
// Vector helpers (inlined into the multiversioned kernels below). Reductions use 16 independent
// lanes so that the compiler vectorises them without -ffast-math.
// ----------------------------------------------------------------------------------------------
constexpr int kLanes = 16;
//! Largest finite fp16 value: stored features saturate here instead of becoming Inf.
constexpr float kHalfMax = 65504.0f;

SEGUE_INLINE void axpy(float* acc, const float* x, float w, int n) {
  for (int i = 0; i < n; ++i) acc[i] += w * x[i];
}

SEGUE_INLINE void axpy_half(float* acc, const half* x, float w, int n) {
  for (int i = 0; i < n; ++i) acc[i] += w * static_cast<float>(x[i]);
}

//! 0 when every value is finite, NaN otherwise (x * 0 is NaN exactly for NaN and Inf).
SEGUE_INLINE bool all_finite(const float* x, int n) {
  float acc[kLanes] = {0};
  int i = 0;
  for (; i + kLanes <= n; i += kLanes)
    for (int j = 0; j < kLanes; ++j) acc[j] += x[i + j] * 0.0f;
  float s = 0.0f;
  for (int j = 0; j < kLanes; ++j) s += acc[j];
  for (; i < n; ++i) s += x[i] * 0.0f;
  return s == 0.0f;
}

SEGUE_INLINE bool all_finite_half(const half* x, int n) {
  float acc[kLanes] = {0};
  int i = 0;
  for (; i + kLanes <= n; i += kLanes)
    for (int j = 0; j < kLanes; ++j) acc[j] += static_cast<float>(x[i + j]) * 0.0f;
  float s = 0.0f;
  for (int j = 0; j < kLanes; ++j) s += acc[j];
  for (; i < n; ++i) s += static_cast<float>(x[i]) * 0.0f;
  return s == 0.0f;
}

//! exp(x) for x <= 0 (Cephes-style range reduction and polynomial, relative error ~2e-7),
//! written branch-free so that it vectorises.
SEGUE_INLINE float exp_nonpositive(float x) {
  x = std::max(x, -87.0f);
  const float t = x * 1.44269504088896341f;
  const float fi = std::floor(t + 0.5f);
  float r = x - fi * 0.693359375f;
  r = r + fi * 2.12194440e-4f;
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  p = p * r * r + r + 1.0f;
  const int32_t e = static_cast<int32_t>(fi) + 127;
  const int32_t scale_bits = e << 23;
  float scale;
  std::memcpy(&scale, &scale_bits, sizeof scale);  // (std::bit_cast is C++20, GCC 11)
  return p * scale;
}

// ----------------------------------------------------------------------------------------------
// Multiversioned kernels
// ----------------------------------------------------------------------------------------------

//! Adds every fused point's weighted feature (and logits) to its cell's accumulators.
SEGUE_CLONES void accumulate_points_generic(int64_t num_points, const int32_t* local, const float* w,
                                    const void* features, bool f16, const float* logits, int n,
                                    int m, float* fsum, float* lsum, float* wsum, int32_t* count) {
  for (int64_t i = 0; i < num_points; ++i) {
    const int32_t j = local[i];
    if (j < 0) continue;
    const float wi = w ? w[i] : 1.0f;
    float* acc = fsum + static_cast<int64_t>(j) * n;
    if (f16) {
      axpy_half(acc, static_cast<const half*>(features) + i * n, wi, n);
    } else {
      axpy(acc, static_cast<const float*>(features) + i * n, wi, n);
    }
    if (logits) axpy(lsum + static_cast<int64_t>(j) * m, logits + i * m, wi, m);
    wsum[j] += wi;
    count[j] += 1;
  }
}

#if defined(__x86_64__) && defined(__GNUC__)
//! acc[0..n) += w * x[0..n) for fp16 x (F16C conversions, 8 at a time).
__attribute__((target("avx2,fma,f16c"))) inline void axpy_half_f16c(float* acc, const half* x,
                                                                    float w, int n) {
  const __m256 vw = _mm256_set1_ps(w);
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256 xv = _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(x + i)));
    _mm256_storeu_ps(acc + i, _mm256_fmadd_ps(vw, xv, _mm256_loadu_ps(acc + i)));
  }
  for (; i < n; ++i) acc[i] += w * static_cast<float>(x[i]);
}

__attribute__((target("avx2,fma,f16c"))) inline void axpy_f32_avx2(float* acc, const float* x,
                                                                   float w, int n) {
  const __m256 vw = _mm256_set1_ps(w);
  int i = 0;
  for (; i + 8 <= n; i += 8)
    _mm256_storeu_ps(acc + i, _mm256_fmadd_ps(vw, _mm256_loadu_ps(x + i), _mm256_loadu_ps(acc + i)));
  for (; i < n; ++i) acc[i] += w * x[i];
}

__attribute__((target("avx2,fma,f16c"))) void accumulate_points_f16c(
    int64_t num_points, const int32_t* local, const float* w, const void* features, bool f16,
    const float* logits, int n, int m, float* fsum, float* lsum, float* wsum, int32_t* count) {
  for (int64_t i = 0; i < num_points; ++i) {
    const int32_t j = local[i];
    if (j < 0) continue;
    const float wi = w ? w[i] : 1.0f;
    float* acc = fsum + static_cast<int64_t>(j) * n;
    if (f16) {
      axpy_half_f16c(acc, static_cast<const half*>(features) + i * n, wi, n);
    } else {
      axpy_f32_avx2(acc, static_cast<const float*>(features) + i * n, wi, n);
    }
    if (logits) axpy_f32_avx2(lsum + static_cast<int64_t>(j) * m, logits + i * m, wi, m);
    wsum[j] += wi;
    count[j] += 1;
  }
}

__attribute__((target("avx2,fma,f16c"))) void blend_feature_f16c(half* stored, const float* sum,
                                                                 float a, float b, int n,
                                                                 float* x_old, float* x_new) {
  const __m256 va = _mm256_set1_ps(a), vb = _mm256_set1_ps(b);
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    __m128i* p = reinterpret_cast<__m128i*>(stored + i);
    const __m256 xo = _mm256_cvtph_ps(_mm_loadu_si128(p));
    __m256 xn = _mm256_fmadd_ps(va, xo, _mm256_mul_ps(vb, _mm256_loadu_ps(sum + i)));
    xn = _mm256_min_ps(_mm256_max_ps(xn, _mm256_set1_ps(-kHalfMax)), _mm256_set1_ps(kHalfMax));
    _mm256_storeu_ps(x_old + i, xo);
    _mm256_storeu_ps(x_new + i, xn);
    _mm_storeu_si128(p, _mm256_cvtps_ph(xn, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC));
  }
  for (; i < n; ++i) {
    x_old[i] = static_cast<float>(stored[i]);
    x_new[i] = std::min(kHalfMax, std::max(-kHalfMax, a * x_old[i] + b * sum[i]));
    stored[i] = static_cast<half>(x_new[i]);
  }
}
#endif

//! Whether a point's feature (and logits) row is finite.
SEGUE_CLONES bool point_row_finite(int64_t i, const void* features, bool f16, const float* logits,
                                   int n, int m) {
  const bool ok = f16 ? all_finite_half(static_cast<const half*>(features) + i * n, n)
                      : all_finite(static_cast<const float*>(features) + i * n, n);
  return ok && (!logits || all_finite(logits + i * m, m));
}

SEGUE_CLONES bool rows_finite(const float* a, int n, const float* b, int m) {
  return all_finite(a, n) && (!b || all_finite(b, m));
}

//! x_old (fp32 out) <- stored; stored <- fp16(a * x_old + b * sum); x_new (fp32 out).
SEGUE_CLONES void blend_feature_generic(half* stored, const float* sum, float a, float b, int n,
                                float* x_old, float* x_new) {
  for (int i = 0; i < n; ++i) x_old[i] = static_cast<float>(stored[i]);
  for (int i = 0; i < n; ++i)
    x_new[i] = std::min(kHalfMax, std::max(-kHalfMax, a * x_old[i] + b * sum[i]));
  for (int i = 0; i < n; ++i) stored[i] = static_cast<half>(x_new[i]);
}

using AccumulateFn = void (*)(int64_t, const int32_t*, const float*, const void*, bool,
                              const float*, int, int, float*, float*, float*, int32_t*);
using BlendFn = void (*)(half*, const float*, float, float, int, float*, float*);

bool cpu_has_avx2_fma_f16c() {
#if defined(__x86_64__) && defined(__GNUC__)
  __builtin_cpu_init();
  // F16C by CPUID leaf 1 (GCC before 11 has no __builtin_cpu_supports("f16c"))
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  const bool f16c = __get_cpuid(1, &eax, &ebx, &ecx, &edx) && (ecx & bit_F16C) != 0;
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") && f16c;
#else
  return false;
#endif
}

void accumulate_points(int64_t num_points, const int32_t* local, const float* w,
                       const void* features, bool f16, const float* logits, int n, int m,
                       float* fsum, float* lsum, float* wsum, int32_t* count) {
#if defined(__x86_64__) && defined(__GNUC__)
  static const AccumulateFn fn =
      cpu_has_avx2_fma_f16c() ? accumulate_points_f16c : accumulate_points_generic;
#else
  static const AccumulateFn fn = accumulate_points_generic;
#endif
  fn(num_points, local, w, features, f16, logits, n, m, fsum, lsum, wsum, count);
}

void blend_feature(half* stored, const float* sum, float a, float b, int n, float* x_old,
                   float* x_new) {
#if defined(__x86_64__) && defined(__GNUC__)
  static const BlendFn fn = cpu_has_avx2_fma_f16c() ? blend_feature_f16c : blend_feature_generic;
#else
  static const BlendFn fn = blend_feature_generic;
#endif
  fn(stored, sum, a, b, n, x_old, x_new);
}

//! out = a * old + b * sum (M values).
SEGUE_CLONES void blend_logits(const float* old, const float* sum, float a, float b, int m,
                               float* out) {
  for (int i = 0; i < m; ++i) out[i] = a * old[i] + b * sum[i];
}

//! out = W x + bias with W given transposed (N x M row-major): M-wide axpys, no reductions.
SEGUE_CLONES void apply_head(const float* wt, const float* bias, const float* x, int n, int m,
                             float* out) {
  for (int k = 0; k < m; ++k) out[k] = bias[k];
  for (int i = 0; i < n; ++i) {
    const float xi = x[i];
    const float* row = wt + static_cast<int64_t>(i) * m;
    for (int k = 0; k < m; ++k) out[k] += xi * row[k];
  }
}

SEGUE_CLONES void half_to_float(const half* src, int n, float* dst) {
  for (int i = 0; i < n; ++i) dst[i] = static_cast<float>(src[i]);
}

//! First index of the maximum of l (m >= 1), and the maximum.
SEGUE_INLINE int argmax_of(const float* l, int m, float mx) {
  for (int k = 0; k < m; ++k)
    if (l[k] == mx) return k;
  return 0;
}

//! H(softmax(l)) / ln M and argmax, portable version.
float entropy_generic(const float* l, int m, int* argmax) {
  float mx = l[0];
  for (int k = 1; k < m; ++k) mx = std::max(mx, l[k]);
  float zs = 0.0f, ts = 0.0f;
  for (int k = 0; k < m; ++k) {
    const float d = l[k] - mx;
    const float e = exp_nonpositive(d);
    zs += e;
    ts += e * d;
  }
  if (argmax) *argmax = argmax_of(l, m, mx);
  const float s = (std::log(zs) - ts / zs) / std::log(static_cast<float>(m));
  return std::min(1.0f, std::max(0.0f, s));
}

#if defined(__x86_64__) && defined(__GNUC__)
//! exp(x) of 8 values x <= 0 (the same range reduction and polynomial as exp_nonpositive).
__attribute__((target("avx2,fma"))) inline __m256 exp8_nonpositive(__m256 x) {
  x = _mm256_max_ps(x, _mm256_set1_ps(-87.0f));
  const __m256 fi = _mm256_round_ps(_mm256_mul_ps(x, _mm256_set1_ps(1.44269504088896341f)),
                                    _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m256 r = _mm256_fnmadd_ps(fi, _mm256_set1_ps(0.693359375f), x);
  r = _mm256_fmadd_ps(fi, _mm256_set1_ps(2.12194440e-4f), r);
  __m256 p = _mm256_set1_ps(1.9875691500e-4f);
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.3981999507e-3f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(8.3334519073e-3f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(4.1665795894e-2f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.6666665459e-1f));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(5.0000001201e-1f));
  p = _mm256_fmadd_ps(_mm256_mul_ps(p, r), r, _mm256_add_ps(r, _mm256_set1_ps(1.0f)));
  const __m256i e = _mm256_slli_epi32(
      _mm256_add_epi32(_mm256_cvtps_epi32(fi), _mm256_set1_epi32(127)), 23);
  return _mm256_mul_ps(p, _mm256_castsi256_ps(e));
}

__attribute__((target("avx2,fma"))) inline float hsum8(__m256 v) {
  __m128 s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  s = _mm_add_ps(s, _mm_movehl_ps(s, s));
  s = _mm_add_ss(s, _mm_shuffle_ps(s, s, 1));
  return _mm_cvtss_f32(s);
}

//! H(softmax(l)) / ln M and argmax, AVX2 + FMA.
__attribute__((target("avx2,fma"))) float entropy_avx2(const float* l, int m, int* argmax) {
  int k = 0;
  __m256 vmax = _mm256_set1_ps(-std::numeric_limits<float>::infinity());
  for (; k + 8 <= m; k += 8) vmax = _mm256_max_ps(vmax, _mm256_loadu_ps(l + k));
  __m128 h = _mm_max_ps(_mm256_castps256_ps128(vmax), _mm256_extractf128_ps(vmax, 1));
  h = _mm_max_ps(h, _mm_movehl_ps(h, h));
  h = _mm_max_ss(h, _mm_shuffle_ps(h, h, 1));
  float mx = _mm_cvtss_f32(h);
  for (; k < m; ++k) mx = std::max(mx, l[k]);
  const __m256 vm = _mm256_set1_ps(mx);
  __m256 vz = _mm256_setzero_ps(), vt = _mm256_setzero_ps();
  for (k = 0; k + 8 <= m; k += 8) {
    const __m256 d = _mm256_sub_ps(_mm256_loadu_ps(l + k), vm);
    const __m256 e = exp8_nonpositive(d);
    vz = _mm256_add_ps(vz, e);
    vt = _mm256_fmadd_ps(e, d, vt);
  }
  float zs = hsum8(vz), ts = hsum8(vt);
  for (; k < m; ++k) {
    const float d = l[k] - mx;
    const float e = exp_nonpositive(d);
    zs += e;
    ts += e * d;
  }
  if (argmax) *argmax = argmax_of(l, m, mx);
  const float s = (std::log(zs) - ts / zs) / std::log(static_cast<float>(m));
  return std::min(1.0f, std::max(0.0f, s));
}

using EntropyFn = float (*)(const float*, int, int*);
EntropyFn pick_entropy() {
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return entropy_avx2;
  return entropy_generic;
}
#else
using EntropyFn = float (*)(const float*, int, int*);
EntropyFn pick_entropy() { return entropy_generic; }
#endif

//! Normalised entropy and argmax of M logits (the best kernel for this CPU).
float entropy_kernel(const float* l, int m, int* argmax) {
  static const EntropyFn fn = pick_entropy();
  return fn(l, m, argmax);
}

}  // namespace

// ----------------------------------------------------------------------------------------------
// Storage
// ----------------------------------------------------------------------------------------------
struct FeatureStore::Chunk {
  explicit Chunk(int cells, int n)
      : feat(new half[static_cast<std::size_t>(cells) * n]),
        weight(new float[cells]),
        score(new float[cells]),
        gx(new int32_t[cells]),
        gy(new int32_t[cells]),
        cache(new int32_t[cells]),
        cls(new int16_t[cells]),
        conv(new uint8_t[cells]),
        ref(new float[cells]),
        dirty(new uint8_t[cells]) {}
  std::unique_ptr<half[]> feat;
  std::unique_ptr<float[]> weight, score;
  std::unique_ptr<int32_t[]> gx, gy, cache;
  std::unique_ptr<int16_t[]> cls;
  std::unique_ptr<uint8_t[]> conv;
  // kCheckpoint: score at the last checkpoint that saw the cell updated (NaN: none yet), and
  // whether it was updated since the last checkpoint.
  std::unique_ptr<float[]> ref;
  std::unique_ptr<uint8_t[]> dirty;
};

struct FeatureStore::Impl {
  // Logit cache: entry e holds the fused fp32 logits of slot owner[e].
  std::vector<float> logits;
  std::vector<int64_t> owner;
  std::vector<uint64_t> stamp;
  std::vector<int32_t> free_entries;
  uint64_t call = 0;
  // Scratch (grows to the largest call).
  std::vector<int32_t> local;
  std::vector<int64_t> cell_index, prev_slot, final_slot;
  std::vector<float> fsum, lsum, wsum, x_old, x_new, l_old, l_new;
  std::vector<int32_t> count;
  std::vector<uint8_t> bad;
  // kCheckpoint: slots updated since the last checkpoint (each once).
  std::vector<int64_t> dirty_slots;

  // The passes of integrate() that need only this scratch (defined below).
  void assignCells(const FusionGrids& grids, const double* points, int64_t point_stride,
                   int64_t num_points, const float* weights, FusionStats& st);
  void accumulate(int64_t num_points, const void* features, bool features_f16,
                  const float* logits, const float* weights, int n, int m);
  void dropNonFiniteRows(int64_t num_points, const void* features, bool features_f16,
                         const float* logits, const float* weights, int n, int m,
                         FusionStats& st);
};

FeatureStore::FeatureStore(const FusionConfig& config, const float* head_weight,
                           const float* head_bias)
    : config_(config), impl_(new Impl) {
  config_.checkValid();
  if (!head_weight || !head_bias) throw std::invalid_argument("FeatureStore: null head");
  const int n = config_.feature_dim, m = config_.num_classes;
  head_weight_.resize(static_cast<std::size_t>(n) * m);  // transposed: N x M
  for (int k = 0; k < m; ++k)
    for (int i = 0; i < n; ++i)
      head_weight_[static_cast<std::size_t>(i) * m + k] = head_weight[static_cast<std::size_t>(k) * n + i];
  head_bias_.assign(head_bias, head_bias + m);
  for (float v : head_weight_)
    if (!std::isfinite(v)) throw std::invalid_argument("FeatureStore: head weight has NaN/Inf");
  for (float v : head_bias_)
    if (!std::isfinite(v)) throw std::invalid_argument("FeatureStore: head bias has NaN/Inf");
}

FeatureStore::~FeatureStore() = default;

FeatureStore::Chunk& FeatureStore::newSlot(int64_t* slot) {
  const int64_t ch = config_.chunk_cells;
  if (num_cells_ == static_cast<int64_t>(chunks_.size()) * ch) {
    chunks_.emplace_back(new Chunk(config_.chunk_cells, config_.feature_dim));
  }
  *slot = num_cells_++;
  Chunk& c = *chunks_[*slot / ch];
  const int64_t o = *slot % ch;
  c.weight[o] = 0.0f;
  c.score[o] = 1.0f;
  c.gx[o] = 0;
  c.gy[o] = 0;
  c.cache[o] = -1;
  c.cls[o] = -1;
  c.conv[o] = 0;
  c.ref[o] = std::numeric_limits<float>::quiet_NaN();
  c.dirty[o] = 0;
  std::memset(static_cast<void*>(&c.feat[o * config_.feature_dim]), 0,
              sizeof(half) * config_.feature_dim);
  return c;
}

int32_t FeatureStore::cacheEntryFor(int64_t slot, uint64_t stamp) {
  Impl& im = *impl_;
  const int m = config_.num_classes;
  const int64_t ch = config_.chunk_cells;
  Chunk& c = *chunks_[slot / ch];
  const int64_t o = slot % ch;
  if (c.cache[o] >= 0) {
    im.stamp[c.cache[o]] = stamp;
    return c.cache[o];
  }
  int32_t e;
  const int64_t used = static_cast<int64_t>(im.owner.size());
  if (!im.free_entries.empty()) {
    e = im.free_entries.back();
    im.free_entries.pop_back();
  } else if (used < config_.logit_cache_cells) {
    e = static_cast<int32_t>(used);
    im.owner.push_back(-1);
    im.stamp.push_back(0);
    im.logits.resize(static_cast<std::size_t>(used + 1) * m);
  } else {
    // Evict the least recently used quarter of the entries not used in this call; when every
    // entry is in use by this call (a call touching more cells than the cache holds), grow.
    std::vector<int32_t> cand;
    cand.reserve(im.owner.size());
    for (int32_t i = 0; i < static_cast<int32_t>(im.owner.size()); ++i)
      if (im.stamp[i] < stamp) cand.push_back(i);
    if (cand.empty()) {
      e = static_cast<int32_t>(used);
      im.owner.push_back(-1);
      im.stamp.push_back(0);
      im.logits.resize(static_cast<std::size_t>(used + 1) * m);
    } else {
      const std::size_t k = std::max<std::size_t>(1, std::min(cand.size(), im.owner.size() / 4));
      std::nth_element(cand.begin(), cand.begin() + (k - 1), cand.end(),
                       [&](int32_t a, int32_t b) { return im.stamp[a] < im.stamp[b]; });
      for (std::size_t i = 0; i < k; ++i) {
        const int32_t ev = cand[i];
        const int64_t s = im.owner[ev];
        if (s >= 0) chunks_[s / ch]->cache[s % ch] = -1;
        im.owner[ev] = -1;
        im.free_entries.push_back(ev);
      }
      e = im.free_entries.back();
      im.free_entries.pop_back();
    }
  }
  im.owner[e] = slot;
  im.stamp[e] = stamp;
  c.cache[o] = e;
  return e;
}

void FeatureStore::recomputeLogits(int64_t slot, float* out) const {
  const int n = config_.feature_dim;
  const int64_t ch = config_.chunk_cells;
  const Chunk& c = *chunks_[slot / ch];
  std::vector<float> x(n);
  half_to_float(&c.feat[(slot % ch) * n], n, x.data());
  apply_head(head_weight_.data(), head_bias_.data(), x.data(), n, config_.num_classes, out);
}

float FeatureStore::normalizedEntropy(const float* logits, int m, int* argmax) {
  if (m < 2) throw std::invalid_argument("normalizedEntropy: need at least 2 classes");
  return entropy_kernel(logits, m, argmax);
}

// ----------------------------------------------------------------------------------------------
// integrate
// ----------------------------------------------------------------------------------------------
namespace {
//! Writes every touched cell's final slot back into the caller's slot grid, also when an
//! exception leaves the call half done (cells then point at their old or newly made slot).
struct SlotGridRestore {
  int32_t* grid;
  const std::vector<int64_t>& cell;
  const std::vector<int64_t>& final_slot;
  std::size_t n;
  ~SlotGridRestore() {
    for (std::size_t j = 0; j < n; ++j) grid[cell[j]] = static_cast<int32_t>(final_slot[j]);
  }
};
}  // namespace

// -- the passes of FeatureStore::integrate ------------------------------------------------------

//! Pass 1: the cell of every point; each touched cell gets a local id j (cell_index[j],
//! prev_slot[j]), parked in the slot grid as -(2 + j) for the duration of the call
//! (SlotGridRestore puts the real slot back). Points off the map or with a bad weight are dropped.
void FeatureStore::Impl::assignCells(const FusionGrids& grids, const double* points,
                                     int64_t point_stride, int64_t num_points,
                                     const float* weights, FusionStats& st) {
  const GridGeometry& g = grids.geometry;
  local.resize(num_points);
  cell_index.clear();
  prev_slot.clear();
  final_slot.clear();
  const double inv_res = 1.0 / g.resolution_m;
  for (int64_t i = 0; i < num_points; ++i) {
    const double x = points[i * point_stride], y = points[i * point_stride + 1];
    local[i] = -1;
    if (!std::isfinite(x) || !std::isfinite(y)) {
      ++st.dropped_nonfinite_point;
      continue;
    }
    if (weights && !(std::isfinite(weights[i]) && weights[i] > 0.0f)) {
      ++st.dropped_bad_weight;
      continue;
    }
    const double fx = std::floor((x - g.origin_x_m) * inv_res);
    const double fy = std::floor((y - g.origin_y_m) * inv_res);
    if (fx < 0.0 || fy < 0.0 || fx >= g.width || fy >= g.height) {
      ++st.dropped_outside_map;
      continue;
    }
    const int64_t idx = static_cast<int64_t>(fy) * g.width + static_cast<int64_t>(fx);
    const int32_t v = grids.slot[idx];
    if (v <= -2) {
      local[i] = -(v + 2);
    } else {
      const int32_t j = static_cast<int32_t>(cell_index.size());
      cell_index.push_back(idx);
      prev_slot.push_back(v);
      grids.slot[idx] = -(2 + j);
      local[i] = j;
    }
  }
  final_slot = prev_slot;
}

//! Pass 2: the weighted sums of the features (and logits) per touched cell.
void FeatureStore::Impl::accumulate(int64_t num_points, const void* features, bool features_f16,
                                    const float* logits, const float* weights, int n, int m) {
  const std::size_t T = cell_index.size();
  fsum.assign(T * n, 0.0f);
  if (logits) lsum.assign(T * m, 0.0f);
  wsum.assign(T, 0.0f);
  count.assign(T, 0);
  accumulate_points(num_points, local.data(), weights, features, features_f16, logits, n, m,
                    fsum.data(), logits ? lsum.data() : nullptr, wsum.data(), count.data());
}

//! Non-finite features (rare): the cells whose sums are not finite are re-accumulated without
//! the bad rows; a cell whose sum still overflows is dropped whole. Stored data is never touched
//! by bad input.
void FeatureStore::Impl::dropNonFiniteRows(int64_t num_points, const void* features,
                                           bool features_f16, const float* logits,
                                           const float* weights, int n, int m, FusionStats& st) {
  const std::size_t T = cell_index.size();
  bad.assign(T, 0);
  bool any_bad = false;
  for (std::size_t j = 0; j < T; ++j) {
    if (!rows_finite(&fsum[j * n], n, logits ? &lsum[j * m] : nullptr, m) ||
        !std::isfinite(wsum[j])) {
      bad[j] = 1;
      any_bad = true;
    }
  }
  if (!any_bad) return;
  for (std::size_t j = 0; j < T; ++j) {
    if (!bad[j]) continue;
    std::fill(&fsum[j * n], &fsum[j * n] + n, 0.0f);
    if (logits) std::fill(&lsum[j * m], &lsum[j * m] + m, 0.0f);
    wsum[j] = 0.0f;
    count[j] = 0;
  }
  for (int64_t i = 0; i < num_points; ++i) {
    const int32_t j = local[i];
    if (j < 0 || !bad[j]) continue;
    if (!point_row_finite(i, features, features_f16, logits, n, m)) {
      ++st.dropped_nonfinite_feature;
      local[i] = -1;
      continue;
    }
    const int32_t lj = j;  // accumulate this single point into cell j
    accumulate_points(1, &lj, weights ? weights + i : nullptr,
                      features_f16 ? static_cast<const void*>(static_cast<const half*>(features) + i * n)
                                   : static_cast<const void*>(static_cast<const float*>(features) + i * n),
                      features_f16, logits ? logits + i * m : nullptr, n, m, fsum.data(),
                      logits ? lsum.data() : nullptr, wsum.data(), count.data());
  }
  for (std::size_t j = 0; j < T; ++j) {
    if (!bad[j]) continue;
    if (!rows_finite(&fsum[j * n], n, logits ? &lsum[j * m] : nullptr, m) ||
        !std::isfinite(wsum[j])) {
      st.dropped_nonfinite_feature += count[j];
      count[j] = 0;
      wsum[j] = 0.0f;
    }
  }
}

//! Pass 3, one touched cell j: blend its sums into the stored feature (a new slot for a new
//! cell), its logits (from the cache, the sums, or the head), the score and the convergence test.
void FeatureStore::updateCell(std::size_t j, const FusionGrids& grids, const float* logits,
                              uint64_t stamp, FusionStats& st) {
  Impl& im = *impl_;
  const GridGeometry& g = grids.geometry;
  const int n = config_.feature_dim, m = config_.num_classes;
  const int64_t ch = config_.chunk_cells;
  int64_t slot = im.prev_slot[j];
  const bool is_new = slot < 0;
  Chunk* c;
  if (is_new) {
    c = &newSlot(&slot);
    const int64_t o = slot % ch;
    c->gx[o] = static_cast<int32_t>(im.cell_index[j] % g.width) + grids.origin_gx;
    c->gy[o] = static_cast<int32_t>(im.cell_index[j] / g.width) + grids.origin_gy;
    im.final_slot[j] = slot;
    ++st.cells_new;
  } else {
    c = chunks_[slot / ch].get();
  }
  const int64_t o = slot % ch;
  const float w_old = c->weight[o];
  const float w_new = w_old + im.wsum[j];
  const float a = w_old / w_new, b = 1.0f / w_new;
  blend_feature(&c->feat[o * n], &im.fsum[j * n], a, b, n, im.x_old.data(), im.x_new.data());

  float* l_new = im.l_new.data();
  if (logits) {
    const int32_t cached = c->cache[o];
    if (w_old <= 0.0f) {
      blend_logits(&im.lsum[j * m], &im.lsum[j * m], 0.0f, b, m, l_new);
    } else if (cached >= 0) {
      blend_logits(&im.logits[static_cast<std::size_t>(cached) * m], &im.lsum[j * m], a, b, m, l_new);
    } else {
      ++st.logit_cache_misses;
      apply_head(head_weight_.data(), head_bias_.data(), im.x_old.data(), n, m, im.l_old.data());
      blend_logits(im.l_old.data(), &im.lsum[j * m], a, b, m, l_new);
    }
  } else {
    apply_head(head_weight_.data(), head_bias_.data(), im.x_new.data(), n, m, l_new);
  }
  const int32_t e = cacheEntryFor(slot, stamp);
  c = chunks_[slot / ch].get();
  std::memcpy(&im.logits[static_cast<std::size_t>(e) * m], l_new, sizeof(float) * m);

  int cls = -1;
  const float s1 = entropy_kernel(l_new, m, &cls);
  const float s0 = c->score[o];
  uint8_t conv = c->conv[o];
  if (config_.convergence_test == ConvergenceTest::kCheckpoint) {
    if (!c->dirty[o]) {
      c->dirty[o] = 1;
      im.dirty_slots.push_back(slot);
    }
  } else if (!is_new && !conv && s0 < static_cast<float>(config_.convergence_ratio) * s1) {
    conv = 1;
    ++st.cells_converged;
  }
  c->weight[o] = w_new;
  c->score[o] = s1;
  c->cls[o] = static_cast<int16_t>(cls);
  c->conv[o] = conv;
  grids.score[im.cell_index[j]] = s1;
  grids.converged[im.cell_index[j]] = conv;
  ++st.cells_touched;
  st.points_fused += im.count[j];
}

FusionStats FeatureStore::integrate(const FusionGrids& grids, const double* points,
                                    int64_t point_stride, int64_t num_points, const void* features,
                                    bool features_f16, const float* logits, const float* weights) {
  FusionStats st;
  st.points_in = num_points;
  if (num_points <= 0) return st;
  grids.geometry.checkValid();
  if (!points || !features) throw std::invalid_argument("FeatureStore::integrate: null input");
  if (point_stride < 2) throw std::invalid_argument("FeatureStore::integrate: point_stride < 2");
  if (grids.geometry.size() > 0 && (!grids.slot || !grids.score || !grids.converged))
    throw std::invalid_argument("FeatureStore::integrate: null grid");
  const int n = config_.feature_dim, m = config_.num_classes;
  Impl& im = *impl_;
  const uint64_t stamp = ++im.call;

  im.assignCells(grids, points, point_stride, num_points, weights, st);
  const std::size_t T = im.cell_index.size();
  SlotGridRestore restore{grids.slot, im.cell_index, im.final_slot, T};
  if (T == 0) return st;
  im.accumulate(num_points, features, features_f16, logits, weights, n, m);
  im.dropNonFiniteRows(num_points, features, features_f16, logits, weights, n, m, st);

  im.x_old.resize(n);
  im.x_new.resize(n);
  im.l_old.resize(m);
  im.l_new.resize(m);
  for (std::size_t j = 0; j < T; ++j) {
    if (im.count[j] == 0 || !(im.wsum[j] > 0.0f)) continue;  // everything dropped
    updateCell(j, grids, logits, stamp, st);
  }
  return st;
}

CheckpointStats FeatureStore::checkpoint(const FusionGrids& grids) {
  CheckpointStats st;
  Impl& im = *impl_;
  if (config_.convergence_test != ConvergenceTest::kCheckpoint) return st;
  const GridGeometry& g = grids.geometry;
  if (g.size() > 0 && !grids.converged)
    throw std::invalid_argument("FeatureStore::checkpoint: null converged grid");
  const int64_t ch = config_.chunk_cells;
  const float ratio = static_cast<float>(config_.convergence_ratio);
  for (const int64_t slot : im.dirty_slots) {
    Chunk& c = *chunks_[slot / ch];
    const int64_t o = slot % ch;
    c.dirty[o] = 0;
    const float s1 = c.score[o];
    const float s0 = c.ref[o];
    c.ref[o] = s1;
    if (std::isnan(s0)) {  // its first checkpoint (its first feature never converges a cell)
      ++st.cells_registered;
      continue;
    }
    if (c.conv[o]) continue;
    ++st.cells_tested;
    if (s0 < ratio * s1) {
      c.conv[o] = 1;
      ++st.cells_converged;
      const int64_t cx = static_cast<int64_t>(c.gx[o]) - grids.origin_gx;
      const int64_t cy = static_cast<int64_t>(c.gy[o]) - grids.origin_gy;
      if (cx >= 0 && cy >= 0 && cx < g.width && cy < g.height) grids.converged[cy * g.width + cx] = 1;
    }
  }
  im.dirty_slots.clear();
  return st;
}

int64_t FeatureStore::pendingCheckpointCells() const {
  return static_cast<int64_t>(impl_->dirty_slots.size());
}

int64_t FeatureStore::fillGrids(const FusionGrids& grids) const {
  const GridGeometry& g = grids.geometry;
  const int64_t ch = config_.chunk_cells;
  int64_t inside = 0;
  for (int64_t s = 0; s < num_cells_; ++s) {
    const Chunk& c = *chunks_[s / ch];
    const int64_t o = s % ch;
    const int64_t cx = static_cast<int64_t>(c.gx[o]) - grids.origin_gx;
    const int64_t cy = static_cast<int64_t>(c.gy[o]) - grids.origin_gy;
    if (cx < 0 || cy < 0 || cx >= g.width || cy >= g.height) continue;
    const int64_t idx = cy * g.width + cx;
    grids.slot[idx] = static_cast<int32_t>(s);
    grids.score[idx] = c.score[o];
    grids.converged[idx] = c.conv[o];
    ++inside;
  }
  return inside;
}

int64_t FeatureStore::addCell(const FusedCell& cell, const uint16_t* bits) {
  if (!(cell.weight > 0.0f) || !std::isfinite(cell.weight))
    throw std::invalid_argument("FeatureStore::addCell: weight must be finite and > 0");
  if (cell.cls < -1 || cell.cls >= config_.num_classes)
    throw std::invalid_argument("FeatureStore::addCell: class out of range");
  int64_t slot;
  Chunk& c = newSlot(&slot);
  const int64_t o = slot % config_.chunk_cells;
  c.gx[o] = cell.gx;
  c.gy[o] = cell.gy;
  c.weight[o] = cell.weight;
  c.score[o] = cell.score;
  c.cls[o] = cell.cls;
  c.conv[o] = cell.converged ? 1 : 0;
  if (cell.has_checkpoint_state) {  // as it was saved: reference (NaN: none yet) and pending
    if (!(std::isnan(cell.checkpoint_ref) || (cell.checkpoint_ref >= 0.0f && cell.checkpoint_ref <= 1.0f)))
      throw std::invalid_argument("FeatureStore::addCell: checkpoint_ref must be NaN or in [0, 1]");
    c.ref[o] = cell.checkpoint_ref;
    c.dirty[o] = cell.checkpoint_pending ? 1 : 0;
    if (c.dirty[o]) impl_->dirty_slots.push_back(slot);
  } else {
    c.ref[o] = cell.score;  // a map saved without the state: the reference is its saved score
    c.dirty[o] = 0;
  }
  std::memcpy(static_cast<void*>(&c.feat[o * config_.feature_dim]), bits,
              sizeof(uint16_t) * config_.feature_dim);
  return slot;
}

FusedCell FeatureStore::cell(int64_t slot) const {
  if (slot < 0 || slot >= num_cells_) throw std::out_of_range("FeatureStore::cell: bad slot");
  const Chunk& c = *chunks_[slot / config_.chunk_cells];
  const int64_t o = slot % config_.chunk_cells;
  FusedCell fc;
  fc.gx = c.gx[o];
  fc.gy = c.gy[o];
  fc.weight = c.weight[o];
  fc.score = c.score[o];
  fc.cls = c.cls[o];
  fc.converged = c.conv[o];
  fc.has_checkpoint_state = true;
  fc.checkpoint_ref = c.ref[o];
  fc.checkpoint_pending = c.dirty[o];
  return fc;
}

void FeatureStore::feature(int64_t slot, float* out) const {
  if (slot < 0 || slot >= num_cells_) throw std::out_of_range("FeatureStore::feature: bad slot");
  const Chunk& c = *chunks_[slot / config_.chunk_cells];
  half_to_float(&c.feat[(slot % config_.chunk_cells) * config_.feature_dim], config_.feature_dim, out);
}

void FeatureStore::featureBits(int64_t slot, uint16_t* out) const {
  if (slot < 0 || slot >= num_cells_) throw std::out_of_range("FeatureStore::featureBits: bad slot");
  const Chunk& c = *chunks_[slot / config_.chunk_cells];
  std::memcpy(out, static_cast<const void*>(&c.feat[(slot % config_.chunk_cells) * config_.feature_dim]),
              sizeof(uint16_t) * config_.feature_dim);
}

void FeatureStore::logits(int64_t slot, float* out) const {
  if (slot < 0 || slot >= num_cells_) throw std::out_of_range("FeatureStore::logits: bad slot");
  const Chunk& c = *chunks_[slot / config_.chunk_cells];
  const int32_t e = c.cache[slot % config_.chunk_cells];
  if (e >= 0) {
    std::memcpy(out, &impl_->logits[static_cast<std::size_t>(e) * config_.num_classes],
                sizeof(float) * config_.num_classes);
  } else {
    recomputeLogits(slot, out);
  }
}

std::size_t FeatureStore::slotBytes() const {
  const std::size_t per = sizeof(half) * config_.feature_dim + 3 * sizeof(float) +
                          3 * sizeof(int32_t) + sizeof(int16_t) + 2 * sizeof(uint8_t);
  return chunks_.size() * static_cast<std::size_t>(config_.chunk_cells) * per;
}

std::size_t FeatureStore::memoryBytes() const {
  const Impl& im = *impl_;
  std::size_t b = slotBytes() + chunks_.capacity() * sizeof(void*);
  b += im.logits.capacity() * sizeof(float) + im.owner.capacity() * sizeof(int64_t) +
       im.stamp.capacity() * sizeof(uint64_t) + im.free_entries.capacity() * sizeof(int32_t);
  b += im.local.capacity() * sizeof(int32_t) +
       (im.cell_index.capacity() + im.prev_slot.capacity() + im.final_slot.capacity()) * sizeof(int64_t);
  b += (im.fsum.capacity() + im.lsum.capacity() + im.wsum.capacity() + im.x_old.capacity() +
        im.x_new.capacity() + im.l_old.capacity() + im.l_new.capacity()) * sizeof(float);
  b += im.dirty_slots.capacity() * sizeof(int64_t);
  b += im.count.capacity() * sizeof(int32_t) + im.bad.capacity();
  b += (head_weight_.capacity() + head_bias_.capacity()) * sizeof(float);
  return b;
}

}  // namespace segue
