#include "segue/core/pose_scorer.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace segue {

namespace {

constexpr float kScaleF = static_cast<float>(PoseScorer::kScoreScale);

inline uint32_t quantize(float s) { return static_cast<uint32_t>(s * kScaleF); }

//! Sums the scores of visible non-converged cells of the cone in fixed point.
struct ScoreSum {
  const float* score;
  const uint8_t* converged;
  uint64_t q = 0;
  uint64_t n = 0;

  //! Adds the cell to (q, n) when it counts.
  inline void add(uint32_t counted, std::ptrdiff_t cell, uint64_t& to_q, uint64_t& to_n) const {
    const uint64_t w = static_cast<uint64_t>(counted) & static_cast<uint64_t>(converged[cell] == 0);
    to_q += quantize(score[cell]) & (0 - w);
    to_n += w;
  }
  inline void visit(uint32_t /*rank*/, uint32_t counted, std::ptrdiff_t cell) { add(counted, cell, q, n); }
};

//! One 32-bit word per cell, packed once per call when many poses share the grid, in a buffer
//! with a border of reachCells() around the grid: bit 31 the cell blocks (so does the border),
//! bit 30 it counts (not converged), bits 0..24 its quantized score when it counts.
constexpr uint32_t kBlocksBit = 0x80000000u;
constexpr uint32_t kCountsBit = 0x40000000u;
constexpr uint32_t kScoreBits = 0x01ffffffu;

struct PackedCells {
  const uint32_t* words;
  int width;  // of the buffer
  int height;
  int origin_cx;  // in the buffer
  int origin_cy;
  const int32_t* offsets;
  static constexpr bool kPadded = true;
  bool blocks(std::ptrdiff_t cell) const { return (words[cell] & kBlocksBit) != 0; }
};

struct PackedScoreSum {
  const uint32_t* words;
  uint64_t q = 0;
  uint64_t n = 0;

  inline void add(uint32_t counted, std::ptrdiff_t cell, uint64_t& to_q, uint64_t& to_n) const {
    const uint32_t word = words[cell];
    const uint64_t w = static_cast<uint64_t>(counted) & (word >> 30);
    to_q += (word & kScoreBits) & (0 - w);
    to_n += w;
  }
  inline void visit(uint32_t /*rank*/, uint32_t counted, std::ptrdiff_t cell) { add(counted, cell, q, n); }
};

//! Sums of a 360-degree walk per segment of ranks, for many cones at once: the cones' ends cut
//! the circle of ranks into segments, each cone is a run of whole segments, and a cell adds to
//! the segment of its rank (a table of numRanks() entries, shared by every position of a call).
template <class Sum>
struct SegmentSums {
  const Sum* sum;              // its add() does the per-cell work
  const uint16_t* segment_of;  // numRanks() entries
  uint64_t* q_at;              // one per segment
  uint64_t* n_at;

  inline void visit(uint32_t rank, uint32_t counted, std::ptrdiff_t cell) {
    if (counted == 0) return;  // (rank may then be RayFan::kNoRank)
    const uint32_t s = segment_of[rank];
    sum->add(counted, cell, q_at[s], n_at[s]);
  }
};

//! The segments that the cones' ends cut the circle of M ranks into: segment_of[r] for every
//! rank, and for every cone the segments it covers, as (first segment, number of segments).
struct ConeSegments {
  std::vector<uint16_t> segment_of;
  std::vector<std::pair<uint32_t, uint32_t>> cone_span;
  uint32_t num_segments = 1;
  std::vector<uint32_t> cuts;  // segment j starts at cuts[j] (none: one segment, the circle)

  ConeSegments(const std::vector<RankRange>& cones, uint32_t M) : segment_of(M, 0), cone_span(cones.size()) {
    for (const RankRange& c : cones) {
      if (c.count == 0 || c.count >= M) continue;
      cuts.push_back(c.first % M);
      cuts.push_back((c.first + c.count) % M);
    }
    std::sort(cuts.begin(), cuts.end());
    cuts.erase(std::unique(cuts.begin(), cuts.end()), cuts.end());
    if (!cuts.empty()) {
      // Segment j starts at cuts[j]; ranks before cuts[0] belong to the last one (it wraps).
      num_segments = static_cast<uint32_t>(cuts.size());
      for (uint32_t j = 0; j < num_segments; ++j) {
        const uint32_t end = j + 1 < num_segments ? cuts[j + 1] : M;
        std::fill(segment_of.begin() + cuts[j], segment_of.begin() + end, static_cast<uint16_t>(j));
      }
      std::fill(segment_of.begin(), segment_of.begin() + cuts[0], static_cast<uint16_t>(num_segments - 1));
    }
    for (std::size_t h = 0; h < cones.size(); ++h) {
      const RankRange& c = cones[h];
      if (c.count == 0) {
        cone_span[h] = {0, 0};
      } else if (c.count >= M || cuts.empty()) {
        cone_span[h] = {0, num_segments};
      } else {
        const uint32_t a = static_cast<uint32_t>(
            std::lower_bound(cuts.begin(), cuts.end(), c.first % M) - cuts.begin());
        const uint32_t e = static_cast<uint32_t>(
            std::lower_bound(cuts.begin(), cuts.end(), (c.first + c.count) % M) - cuts.begin());
        cone_span[h] = {a, (e + num_segments - a) % num_segments};
      }
    }
  }
};

//! Whether every score in [begin, end) lies in [0, 1]. On the bits: a float is in [0, 1] iff its
//! pattern is at most that of 1.0f or is -0.0f (negatives and NaNs have larger patterns); unlike
//! float compares, this vectorizes.
bool scoresValid(const float* s, std::size_t begin, std::size_t end) {
  uint32_t bad = 0;
  for (std::size_t i = begin; i < end; ++i) {
    uint32_t bits;
    std::memcpy(&bits, s + i, sizeof bits);
    bad |= static_cast<uint32_t>(bits > 0x3f800000u) & static_cast<uint32_t>(bits != 0x80000000u);
  }
  return bad == 0;
}

//! Packs grid rows [row_lo, row_hi) into the padded buffer (row width w + 2 pad, grid cell
//! (x, y) at buffer cell (x + pad, y + pad)) and writes the border around them: the pad columns
//! of those rows, and pad rows above and below (as far as the rows reachable from them).
//! Returns whether their scores are all valid (scoresValid).
bool packRows(const OccupancyView& occ, const float* score, const uint8_t* conv, const uint8_t* blocking,
              int row_lo, int row_hi, int pad, uint32_t* words, int threads) {
  const int w = occ.width(), h = occ.height();
  const std::size_t bw = static_cast<std::size_t>(w) + 2 * static_cast<std::size_t>(pad);
  const int8_t* o = occ.data();
  uint32_t bad = 0;
#pragma omp parallel for schedule(static) num_threads(threads) reduction(| : bad)
  for (int y = row_lo - pad; y < row_hi + pad; ++y) {
    uint32_t* row = words + static_cast<std::size_t>(y + pad) * bw;
    if (y < 0 || y >= h) {
      std::fill(row, row + bw, kBlocksBit);
      continue;
    }
    if (y < row_lo || y >= row_hi) continue;  // reachable rows are [row_lo, row_hi) only
    std::fill(row, row + pad, kBlocksBit);
    std::fill(row + pad + w, row + bw, kBlocksBit);
    const std::size_t base = static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
    uint32_t* out = row + pad;
    for (std::size_t i = base; i < base + static_cast<std::size_t>(w); ++i) {
      uint32_t bits;
      std::memcpy(&bits, score + i, sizeof bits);
      bad |= static_cast<uint32_t>(bits > 0x3f800000u) & static_cast<uint32_t>(bits != 0x80000000u);
      const uint32_t b = blocking[static_cast<uint8_t>(o[i])] ? kBlocksBit : 0u;
      const uint32_t c = conv[i] == 0 ? (kCountsBit | quantize(score[i])) : 0u;
      out[i - base] = b | c;
    }
  }
  return bad == 0;
}

//! An order of the poses along a Morton curve over 32 x 32-cell tiles, so that poses processed
//! one after another read overlapping parts of the grid from cache. Results are written by pose
//! index, so the order changes nothing but speed.
std::vector<uint32_t> spatialOrder(const std::vector<ViewOrigin>& origins) {
  auto spread = [](uint32_t v) {  // 16 bits -> even bits
    v &= 0xffffu;
    v = (v | (v << 8)) & 0x00ff00ffu;
    v = (v | (v << 4)) & 0x0f0f0f0fu;
    v = (v | (v << 2)) & 0x33333333u;
    v = (v | (v << 1)) & 0x55555555u;
    return v;
  };
  std::vector<std::pair<uint32_t, uint32_t>> keyed(origins.size());
  for (std::size_t k = 0; k < origins.size(); ++k) {
    const ViewOrigin& o = origins[k];
    const uint32_t key = o.valid ? (spread(static_cast<uint32_t>(o.cx) >> 5) |
                                    (spread(static_cast<uint32_t>(o.cy) >> 5) << 1))
                                 : 0xffffffffu;
    keyed[k] = {key, static_cast<uint32_t>(k)};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<uint32_t> order(origins.size());
  for (std::size_t k = 0; k < order.size(); ++k) order[k] = keyed[k].second;
  return order;
}

}  // namespace

//! The per-call tables of RayFan::sumVisible() over the padded buffer's geometry (a border of
//! `pad` blocking cells): each cell's value is (quantized score << shift) | 1 when it counts,
//! else 0, so one 64-bit sum holds a run's score sum and count; blocking bitmaps by rows and by
//! columns. Only buffer rows [row0, row1) are filled (those the poses can reach), and every
//! cell of a row outside the grid's reachable rows [lo, hi) is a blocking border cell. The
//! vectors are kept by the scorer between calls (no page faults on every call).
struct PoseScorerIntervalTables {
  std::vector<uint64_t> row_prefix, col_prefix, row_bits, col_bits;
  IntervalGrid grid;
  int shift = 0;
};

namespace {

using IntervalTables = PoseScorerIntervalTables;

//! a[i] bit j -> a[j] bit i (bit 0 the least significant): a 64 x 64 bit matrix transposed.
void transpose64(uint64_t* a) {
  uint64_t m = 0x00000000ffffffffull;
  for (int j = 32; j != 0; j >>= 1, m ^= (m << j)) {
    for (int k = 0; k < 64; k = ((k | j) + 1) & ~j) {
      const uint64_t t = ((a[k] >> j) ^ a[k | j]) & m;
      a[k] ^= t << j;
      a[k | j] ^= t;
    }
  }
}

//! Bits for the count in the per-cell values: enough for every cell of the fan; 0 when the
//! sums could overflow 64 bits (very long ranges), then the cell-by-cell path runs.
int intervalShift(const RayFan& fan) {
  const double n = static_cast<double>(fan.numOwned()) + 1.0;
  int shift = 1;
  while (std::ldexp(1.0, shift) <= n) ++shift;
  const double bound = n * (PoseScorer::kScoreScale * std::ldexp(1.0, shift) + 1.0);
  return bound < 0x1p63 ? shift : 0;
}

constexpr std::size_t kMaxIntervalCells = std::size_t{1} << 23;  // ~150 MB of tables

void buildIntervals(IntervalTables& t, const OccupancyView& occ, const float* score, const uint8_t* conv,
                    const uint8_t* blocking, int lo, int hi, int pad, int shift, int threads) {
  const int W = occ.width(), H = occ.height();
  const int bw = W + 2 * pad, bh = H + 2 * pad;
  const int rw = (bw + 63) / 64, cw = (bh + 63) / 64;
  const std::size_t rp_stride = static_cast<std::size_t>(bw) + 1;
  auto fit = [](std::vector<uint64_t>& v, std::size_t n) {
    if (v.size() < n) v.resize(n);
  };
  fit(t.row_prefix, static_cast<std::size_t>(bh) * rp_stride);
  fit(t.col_prefix, (static_cast<std::size_t>(bh) + 1) * static_cast<std::size_t>(bw));
  fit(t.row_bits, static_cast<std::size_t>(cw) * 64 * rw);  // whole 64-row blocks
  fit(t.col_bits, static_cast<std::size_t>(rw) * 64 * cw);  // whole 64-column blocks
  t.shift = shift;
  t.grid = IntervalGrid{t.row_prefix.data(), t.col_prefix.data(), t.row_bits.data(), t.col_bits.data(), bw, bh, rw,
                        cw, 0, 0};
  const int row0 = lo, row1 = hi + 2 * pad;  // buffer rows of grid rows [lo - pad, hi + pad)
  const int8_t* o = occ.data();
  uint64_t* const row_prefix = t.row_prefix.data();
  uint64_t* const col_prefix = t.col_prefix.data();
  uint64_t* const row_bits = t.row_bits.data();
  uint64_t* const col_bits = t.col_bits.data();
  // Rows: prefix sums and blocking bits, every word of every filled row written.
  auto build_row = [&](int yb) {
    const int gy = yb - pad;
    const bool live = gy >= lo && gy < hi;
    uint64_t* rp = row_prefix + static_cast<std::size_t>(yb) * rp_stride;
    uint64_t* rb = row_bits + static_cast<std::size_t>(yb) * rw;
    rp[0] = 0;
    if (!live) {
      std::fill(rp + 1, rp + bw + 1, 0);
      std::fill(rb, rb + rw, ~0ull);
      return;
    }
    std::fill(rp + 1, rp + pad + 1, 0);
    std::fill(rb, rb + rw, 0);
    uint64_t acc = 0;
    uint64_t word = 0;  // the blocking bits of the current 64-cell word, stored when full
    const std::size_t base = static_cast<std::size_t>(gy) * static_cast<std::size_t>(W);
    for (int x = 0; x < W; ++x) {
      const std::size_t i = base + static_cast<std::size_t>(x);
      const uint64_t v = conv[i] == 0 ? ((static_cast<uint64_t>(quantize(score[i])) << shift) | 1u) : 0u;
      acc += v;
      rp[pad + x + 1] = acc;
      const int xb = pad + x;
      word |= static_cast<uint64_t>(blocking[static_cast<uint8_t>(o[i])] != 0) << (xb & 63);
      if ((xb & 63) == 63) {
        rb[xb >> 6] = word;
        word = 0;
      }
    }
    if (((pad + W) & 63) != 0) rb[(pad + W) >> 6] = word;
    std::fill(rp + pad + W + 1, rp + bw + 1, acc);
    for (int xb = 0; xb < pad; ++xb) rb[xb >> 6] |= 1ull << (xb & 63);  // after the stores above
    for (int xb = pad + W; xb < bw; ++xb) rb[xb >> 6] |= 1ull << (xb & 63);
  };
  auto col_row = [&](int yb, int x0, int x1) {  // column prefix row yb + 1 from row yb
    const uint64_t* rp = row_prefix + static_cast<std::size_t>(yb) * rp_stride;
    const uint64_t* prev = col_prefix + static_cast<std::size_t>(yb) * bw;
    uint64_t* next = col_prefix + static_cast<std::size_t>(yb + 1) * bw;
    for (int x = x0; x < x1; ++x) next[x] = prev[x] + (rp[x + 1] - rp[x]);
  };
  const bool fused = threads <= 1;  // one thread: each row's column sums while it is in cache
  if (fused) {
    std::fill(col_prefix + static_cast<std::size_t>(row0) * bw, col_prefix + static_cast<std::size_t>(row0 + 1) * bw,
              0);
    for (int yb = row0; yb < row1; ++yb) {
      build_row(yb);
      col_row(yb, 0, bw);
    }
  } else {
#pragma omp parallel for schedule(static) num_threads(threads)
    for (int yb = row0; yb < row1; ++yb) build_row(yb);
  }
  // Column bits: the row bits transposed 64 x 64 at a time (rows outside [row0, row1) of a
  // block carry stale bits that no sweep reads).
  const int blk0 = row0 >> 6, blk1 = (row1 - 1) >> 6;
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int blk = blk0; blk <= blk1; ++blk) {
    uint64_t a[64];
    for (int cb = 0; cb < rw; ++cb) {
      for (int i = 0; i < 64; ++i) a[i] = row_bits[(static_cast<std::size_t>(blk) * 64 + i) * rw + cb];
      transpose64(a);
      for (int j = 0; j < 64; ++j) col_bits[(static_cast<std::size_t>(cb) * 64 + j) * cw + blk] = a[j];
    }
  }
  // Columns (several threads): prefix sums down the filled rows, from the row differences.
  if (!fused) {
    const int chunk = 256;
#pragma omp parallel for schedule(static) num_threads(threads)
    for (int x0 = 0; x0 < bw; x0 += chunk) {
      const int x1 = std::min(bw, x0 + chunk);
      uint64_t* cp = col_prefix + static_cast<std::size_t>(row0) * bw;
      std::fill(cp + x0, cp + x1, 0);
      for (int yb = row0; yb < row1; ++yb) col_row(yb, x0, x1);
    }
  }
}

//! Per-call state shared by all poses: the fan, the grids and, when packed, the packed words.
struct CallFrame {
  const RayFan* fan;
  const std::vector<int32_t>* offsets;         // for the grid's width
  const std::vector<int32_t>* padded_offsets;  // for the packed buffer's width
  const OccupancyView* occupancy;
  const uint8_t* blocking;
  const float* score;
  const uint8_t* conv;
  std::unique_ptr<uint32_t[]> words;  // null: read the three grids directly
  int pad = 0;
  std::shared_ptr<IntervalTables> intervals;  // set instead of words: RayFan::sumVisible

  //! Calls fn(ctx, sum) with the context and an empty sum for traversals from cell (cx, cy).
  template <class Fn>
  void withContext(int cx, int cy, Fn&& fn) const {
    const int w = occupancy->width(), h = occupancy->height();
    if (words) {
      PackedCells ctx{words.get(), w + 2 * pad, h + 2 * pad, cx + pad, cy + pad,
                      padded_offsets->data()};
      PackedScoreSum sum{words.get()};
      fn(ctx, sum);
    } else {
      FanWalkContext ctx{occupancy->data(), blocking, w, h, cx, cy, offsets->data()};
      ScoreSum sum{score, conv};
      fn(ctx, sum);
    }
  }
};

//! Packs the rows the traversals can reach when that costs less than a quarter of the node
//! visits it speeds up (a packed cell costs about as much as a visit; packing halves visits).
//! Checks every score of the grid either way: throws std::invalid_argument on one outside [0, 1]
//! (only after packing, which has no effect outside the frame).
void packAndCheck(CallFrame& frame, const std::vector<ViewOrigin>& origins, double share_of_fan,
                  int threads, std::shared_ptr<IntervalTables>* intervals = nullptr) {
  const OccupancyView& occ = *frame.occupancy;
  const std::size_t width = static_cast<std::size_t>(occ.width());
  int lo = occ.height(), hi = -1;
  std::size_t valid = 0;
  for (const ViewOrigin& o : origins) {
    if (!o.valid) continue;
    ++valid;
    lo = std::min(lo, o.cy);
    hi = std::max(hi, o.cy);
  }
  bool ok = true;
  int packed_lo = 0, packed_hi = 0;
  if (valid > 0) {
    const int reach = frame.fan->reachCells();
    lo = std::max(0, lo - reach);
    hi = std::min(occ.height(), hi + reach + 1);
    const double cells = static_cast<double>(hi - lo) * static_cast<double>(width + 2 * reach);
    const double visits =
        static_cast<double>(valid) * static_cast<double>(frame.fan->numCells()) * share_of_fan;
    const int shift = intervals && frame.fan->intervalsValid() ? intervalShift(*frame.fan) : 0;
    const std::size_t buffer_cells = (width + 2 * static_cast<std::size_t>(reach)) *
                                     (static_cast<std::size_t>(occ.height()) + 2 * static_cast<std::size_t>(reach));
    if (cells <= visits / 4 && shift > 0 && buffer_cells <= kMaxIntervalCells) {
      frame.pad = reach;
      frame.intervals = *intervals ? std::move(*intervals) : std::make_shared<IntervalTables>();
      buildIntervals(*frame.intervals, occ, frame.score, frame.conv, frame.blocking, lo, hi, reach, shift, threads);
    } else if (cells <= visits / 4) {
      frame.pad = reach;
      const std::size_t bw = width + 2 * static_cast<std::size_t>(reach);
      const std::size_t bh = static_cast<std::size_t>(occ.height()) + 2 * static_cast<std::size_t>(reach);
      frame.words.reset(new uint32_t[bw * bh]);
      ok = packRows(occ, frame.score, frame.conv, frame.blocking, lo, hi, reach, frame.words.get(), threads);
      packed_lo = lo;
      packed_hi = hi;
    }
  }
  ok = ok && scoresValid(frame.score, 0, static_cast<std::size_t>(packed_lo) * width) &&
       scoresValid(frame.score, static_cast<std::size_t>(packed_hi) * width, occ.geometry().size());
  if (!ok) throw std::invalid_argument("score_grid: values must lie in [0, 1] (no NaN)");
}

}  // namespace

const PoseScorerConfig& PoseScorerConfig::checkValid() const {
  view.checkValid();
  if (min_visible_cells < 0) throw std::invalid_argument("PoseScorerConfig: min_visible_cells must be >= 0");
  if (num_threads < 0) throw std::invalid_argument("PoseScorerConfig: num_threads must be >= 0");
  return *this;
}

PoseScorer::PoseScorer(const PoseScorerConfig& config) : config_(config.checkValid()) {
  blocks_ = config_.view.blockingTable();
}

int PoseScorer::threads() const {
  return config_.num_threads > 0 ? config_.num_threads : omp_get_max_threads();
}

PoseScorer::Prepared PoseScorer::prepare(const GridGeometry& geometry) const {
  auto fan = config_.view.fanFor(geometry.resolution_m);
  std::lock_guard<std::mutex> lock(mutex_);
  if (prepared_.fan != fan || prepared_width_ != geometry.width) {
    prepared_.fan = fan;
    prepared_.offsets = std::make_shared<const std::vector<int32_t>>(fan->linearOffsets(geometry.width));
    prepared_.padded_offsets = std::make_shared<const std::vector<int32_t>>(
        fan->linearOffsets(geometry.width + 2 * fan->reachCells()));
    prepared_width_ = geometry.width;
  }
  return prepared_;
}

void PoseScorer::checkGrids(const OccupancyView& occupancy, const GridView<const float>& score_grid,
                            const GridView<const uint8_t>& converged) const {
  const GridGeometry& g = occupancy.geometry();
  if (score_grid.width() != g.width || score_grid.height() != g.height) {
    throw std::invalid_argument("score_grid: shape does not match the occupancy grid");
  }
  if (converged.width() != g.width || converged.height() != g.height) {
    throw std::invalid_argument("converged: shape does not match the occupancy grid");
  }
}

void PoseScorer::writeResult(const ScoreOutputs& out, std::size_t i, uint64_t sum_q,
                             uint32_t count) const {
  const double total = static_cast<double>(sum_q) / kScoreScale;
  out.count[i] = static_cast<int32_t>(count);
  out.total[i] = static_cast<float>(total);
  const bool enough = count > 0 && count >= static_cast<uint32_t>(config_.min_visible_cells);
  out.mean[i] = enough ? static_cast<float>(total / count) : 0.0f;
}

void PoseScorer::score(const OccupancyView& occupancy, const GridView<const float>& score_grid,
                       const GridView<const uint8_t>& converged, const double* poses,
                       std::size_t num_poses, const ScoreOutputs& out) const {
  checkGrids(occupancy, score_grid, converged);
  for (std::size_t i = 0; i < 3 * num_poses; ++i) {
    if (!std::isfinite(poses[i])) {
      throw std::invalid_argument("poses: pose " + std::to_string(i / 3) + " is not finite");
    }
  }
  const Prepared prep = prepare(occupancy.geometry());
  const RayFan& fan = *prep.fan;
  const int threads = this->threads();
  CallFrame frame{&fan, prep.offsets.get(), prep.padded_offsets.get(), &occupancy, blocks_.data(),
                  score_grid.data(), converged.data(), nullptr, 0, nullptr};
  std::vector<ViewOrigin> origins(num_poses);
  for (std::size_t k = 0; k < num_poses; ++k) {
    origins[k] = viewOrigin(occupancy, frame.blocking, poses[3 * k], poses[3 * k + 1]);
  }
  const double hfov = config_.view.hfov_rad;
  std::shared_ptr<IntervalTables> spare;  // the tables of an earlier call, reused
  if (config_.interval_sums) {
    std::lock_guard<std::mutex> lock(mutex_);
    spare = std::move(spare_tables_);
  }
  packAndCheck(frame, origins, std::min(1.0, hfov / (2 * M_PI)), threads,
               config_.interval_sums ? &spare : nullptr);
  if (num_poses == 0) return;
  const GridGeometry& g = occupancy.geometry();
  const std::vector<uint32_t> order = spatialOrder(origins);
  const long n = static_cast<long>(num_poses);
#pragma omp parallel num_threads(threads)
  {
  std::vector<uint64_t> shadow(frame.intervals ? 0 : fan.shadowWords());
  IntervalScratch scratch;
#pragma omp for schedule(dynamic, 16)
  for (long i = 0; i < n; ++i) {
    const std::size_t k = order[static_cast<std::size_t>(i)];
    const ViewOrigin& origin = origins[k];
    uint64_t sum_q = 0;
    uint64_t count = 0;
    if (origin.valid) {
      const std::size_t oc = g.index(origin.cx, origin.cy);
      if (fan.originVisible() && frame.conv[oc] == 0) {
        sum_q += quantize(frame.score[oc]);
        count += 1;
      }
      const RankRange ranks = fan.ranksForCone(poses[3 * k + 2], hfov);
      if (frame.intervals) {
        IntervalGrid grid = frame.intervals->grid;
        grid.origin_cx = origin.cx + frame.pad;
        grid.origin_cy = origin.cy + frame.pad;
        const uint64_t s = fan.sumVisible(grid, ranks, scratch);
        const int shift = frame.intervals->shift;
        sum_q += s >> shift;
        count += s & ((uint64_t{1} << shift) - 1);
        writeResult(out, k, sum_q, static_cast<uint32_t>(count));
        continue;
      }
      frame.withContext(origin.cx, origin.cy, [&](const auto& ctx, auto& sum) {
        fan.forEachVisible(ctx, ranks, shadow.data(), sum);
        sum_q += sum.q;
        count += sum.n;
      });
    }
    writeResult(out, k, sum_q, static_cast<uint32_t>(count));
  }
  }
  if (frame.intervals) {
    std::lock_guard<std::mutex> lock(mutex_);
    spare_tables_ = std::move(frame.intervals);
  }
}

void PoseScorer::scoreHeadings(const OccupancyView& occupancy, const GridView<const float>& score_grid,
                               const GridView<const uint8_t>& converged, const double* positions,
                               std::size_t num_positions, const double* yaws, std::size_t num_yaws,
                               const ScoreOutputs& out) const {
  checkGrids(occupancy, score_grid, converged);
  for (std::size_t i = 0; i < 2 * num_positions; ++i) {
    if (!std::isfinite(positions[i])) {
      throw std::invalid_argument("positions: position " + std::to_string(i / 2) + " is not finite");
    }
  }
  for (std::size_t i = 0; i < num_yaws; ++i) {
    if (!std::isfinite(yaws[i])) throw std::invalid_argument("yaws: yaw " + std::to_string(i) + " is not finite");
  }
  const Prepared prep = prepare(occupancy.geometry());
  const RayFan& fan = *prep.fan;
  const int threads = this->threads();
  CallFrame frame{&fan, prep.offsets.get(), prep.padded_offsets.get(), &occupancy, blocks_.data(),
                  score_grid.data(), converged.data(), nullptr, 0, nullptr};
  std::vector<ViewOrigin> origins(num_positions);
  for (std::size_t k = 0; k < num_positions; ++k) {
    origins[k] = viewOrigin(occupancy, frame.blocking, positions[2 * k], positions[2 * k + 1]);
  }
  const double hfov = config_.view.hfov_rad;
  const double cover = static_cast<double>(num_yaws) * std::min(1.0, hfov / (2 * M_PI));
  // One circle per position when the cones cover at least twice the circle (the threshold of
  // the earlier per-rank sums, whose clearing and prefix sums cost about a circle more; with the
  // segments the circle costs about 1.2 circles of cone walks, not re-tuned). Segment indices
  // are 16 bits: at most 2 * 32767 cones' ends.
  const bool circle = cover >= 2.0 && num_yaws <= 32767;
  std::shared_ptr<IntervalTables> spare;  // the tables of an earlier call, reused
  if (config_.interval_sums) {
    std::lock_guard<std::mutex> lock(mutex_);
    spare = std::move(spare_tables_);
  }
  packAndCheck(frame, origins, circle ? 1.0 : cover, threads, config_.interval_sums ? &spare : nullptr);
  if (num_positions == 0 || num_yaws == 0) return;
  const GridGeometry& g = occupancy.geometry();
  const uint32_t M = fan.numRanks();
  std::vector<RankRange> cones(num_yaws);
  for (std::size_t h = 0; h < num_yaws; ++h) cones[h] = fan.ranksForCone(yaws[h], hfov);
  const ConeSegments segments = circle ? ConeSegments(cones, M) : ConeSegments({}, 0);
  // The interval sums' segments: ranks relative to the first cut, segment j up to seg_ends[j].
  std::vector<uint32_t> seg_ends;
  const uint32_t seg_first = segments.cuts.empty() ? 0 : segments.cuts[0];
  for (uint32_t j = 0; j < segments.num_segments; ++j) {
    seg_ends.push_back(j + 1 < segments.num_segments ? segments.cuts[j + 1] - seg_first : M);
  }
  const std::vector<uint32_t> order = spatialOrder(origins);
  const long n = static_cast<long>(num_positions);
#pragma omp parallel num_threads(threads)
  {
    std::vector<uint64_t> shadow(frame.intervals ? 0 : fan.shadowWords());
    std::vector<uint64_t> q_at(segments.num_segments);
    std::vector<uint64_t> n_at(segments.num_segments);
    std::vector<uint64_t> seg_sums(segments.num_segments);
    IntervalScratch scratch;
    auto write_cones = [&](std::size_t row, uint64_t origin_q, uint64_t origin_n) {  // from q_at, n_at
      const uint32_t S = segments.num_segments;
      for (std::size_t h = 0; h < num_yaws; ++h) {
        uint64_t q = 0;
        uint64_t cnt = 0;
        const auto span = segments.cone_span[h];
        for (uint32_t j = 0, s = span.first; j < span.second; ++j, s = s + 1 == S ? 0 : s + 1) {
          q += q_at[s];
          cnt += n_at[s];
        }
        writeResult(out, row + h, q + origin_q, static_cast<uint32_t>(cnt + origin_n));
      }
    };
#pragma omp for schedule(dynamic, 16)
    for (long i = 0; i < n; ++i) {
      const std::size_t k = order[static_cast<std::size_t>(i)];
      const ViewOrigin& origin = origins[k];
      const std::size_t row = k * num_yaws;
      if (!origin.valid) {
        for (std::size_t h = 0; h < num_yaws; ++h) writeResult(out, row + h, 0, 0);
        continue;
      }
      uint64_t origin_q = 0, origin_n = 0;
      const std::size_t oc = g.index(origin.cx, origin.cy);
      if (fan.originVisible() && frame.conv[oc] == 0) {
        origin_q = quantize(frame.score[oc]);
        origin_n = 1;
      }
      if (frame.intervals) {
        IntervalGrid grid = frame.intervals->grid;
        grid.origin_cx = origin.cx + frame.pad;
        grid.origin_cy = origin.cy + frame.pad;
        const int shift = frame.intervals->shift;
        const uint64_t mask = (uint64_t{1} << shift) - 1;
        if (!circle) {
          for (std::size_t h = 0; h < num_yaws; ++h) {
            const uint64_t v = fan.sumVisible(grid, cones[h], scratch);
            writeResult(out, row + h, (v >> shift) + origin_q, static_cast<uint32_t>((v & mask) + origin_n));
          }
          continue;
        }
        fan.sumVisibleSegments(grid, seg_first, M, seg_ends.data(), segments.num_segments, seg_sums.data(),
                               scratch);
        for (uint32_t j = 0; j < segments.num_segments; ++j) {
          q_at[j] = seg_sums[j] >> shift;
          n_at[j] = seg_sums[j] & mask;
        }
        write_cones(row, origin_q, origin_n);
        continue;
      }
      frame.withContext(origin.cx, origin.cy, [&](const auto& ctx, auto& sum) {
        if (!circle) {
          for (std::size_t h = 0; h < num_yaws; ++h) {
            auto cone = sum;
            fan.forEachVisible(ctx, cones[h], shadow.data(), cone);
            writeResult(out, row + h, cone.q + origin_q, static_cast<uint32_t>(cone.n + origin_n));
          }
          return;
        }
        // Per-segment sums of the circle; a cone sums its segments.
        std::fill(q_at.begin(), q_at.end(), 0);
        std::fill(n_at.begin(), n_at.end(), 0);
        SegmentSums<std::decay_t<decltype(sum)>> per_segment{&sum, segments.segment_of.data(), q_at.data(),
                                                             n_at.data()};
        fan.forEachVisible(ctx, RankRange{0, M}, shadow.data(), per_segment);
        write_cones(row, origin_q, origin_n);
      });
    }
  }
  if (frame.intervals) {
    std::lock_guard<std::mutex> lock(mutex_);
    spare_tables_ = std::move(frame.intervals);
  }
}

}  // namespace segue
