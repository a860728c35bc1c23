// Exact line-of-sight visibility on a uniform grid: precomputed tables for a sweep that casts
// shadows over the exact set of bearings of the cells in range, and the traversal that walks it
// with a caller-supplied per-cell action (the costmap_2d raytraceLine<ActionType> idea).
//
// The rule, computed exactly (cell units, the pose snapped to the centre of its cell, offsets
// (dx, dy) from it; cell (i, j) is the closed square [i - 1/2, i + 1/2] x [j - 1/2, j + 1/2]):
//   S(c) = the cells whose closed square the segment from the origin's centre to c's centre
//   touches. Corners included: a segment through a grid vertex touches all four cells around it,
//   so any of them blocks it (nothing leaks between two diagonal wall cells, and neither side of a
//   45-degree line is favoured). A cell c is visible when no cell of S(c) other than c itself
//   blocks (the origin never does); a blocking cell is itself visible. The rule is symmetric under
//   every mirror and quarter turn of the grid: mirrored maps give mirrored masks.
//
// Why a sweep computes it exactly:
//  * A cell b other than c is in S(c) exactly when c's bearing lies in b's closed angular extent
//    (the bearings of the points of its square) and b is touched before c's centre. In c's
//    octant (0 <= dy <= dx, the others by symmetry) the segment spans x in [0, dx], so every
//    touched cell lies in a Chebyshev ring max(|x|, |y|) < dx, except on the 45-degree diagonal,
//    where (dx, dx - 1) and (dx - 1, dx) of c's own ring are touched at the corner. And no cell of
//    a nearer ring whose extent holds c's bearing is touched after c's centre.
//  * So: sweep the rings outwards, each ring's diagonal corners after its other cells; a cell is
//    visible when its bearing is not yet in shadow; every blocking cell (visible or not) then
//    shades its extent. Bearings are the distinct bearings of the cells in range ("ranks", exact
//    integer order), extents precomputed as rank ranges with exact integer tests, the shadow a
//    bitset over ranks.
//  * A cone [yaw - hfov/2, yaw + hfov/2] (closed, 1e-9 rad of slack) is a circular range of
//    ranks; a ring is swept only within the cone widened by the widest extent of that ring (a
//    cell can only shade bearings within its own extent), and the sweep stops once every rank of
//    the cone is in shadow.
//  * Segments between cells of a rectangular grid never leave it, so cells off the grid are
//    skipped (or, in a padded buffer, shade harmlessly).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#define SEGUE_UNLIKELY(x) __builtin_expect(!!(x), 0)

namespace segue {

namespace ray_fan_detail {
struct Offset {
  int dx, dy;
  bool counted;
};
}  // namespace ray_fan_detail

//! Ranks [first, first + count) modulo the fan's number of ranks; count == numRanks() is the
//! circle.
struct RankRange {
  uint32_t first = 0;
  uint32_t count = 0;
};

//! Where a sweep runs: the grid, the origin cell and how cells block. Sweeps take any type with
//! these members and a `bool blocks(std::ptrdiff_t cell) const`; this one reads occupancy values
//! through a 256-entry table. A context with `static constexpr bool kPadded = true` promises a
//! border of at least reachCells() blocking cells around the grid in its buffer, so cells are
//! read without bounds checks.
struct FanWalkContext {
  const int8_t* occupancy = nullptr;  //!< row-major occupancy values, width * height
  const uint8_t* blocking = nullptr;  //!< 256-entry table: blocking[uint8_t(value)] != 0 blocks rays
  int width = 0;                      //!< grid (buffer) width [cells]
  int height = 0;                     //!< grid (buffer) height [cells]
  int origin_cx = 0;                  //!< origin cell (the pose's cell), inside the grid
  int origin_cy = 0;
  const int32_t* offsets = nullptr;  //!< RayFan::linearOffsets(width)
  static constexpr bool kPadded = false;

  bool blocks(std::ptrdiff_t cell) const { return blocking[static_cast<uint8_t>(occupancy[cell])] != 0; }
};

//! Per-call tables for RayFan::sumVisible(): a padded buffer (a border of at least reachCells()
//! blocking cells around the grid) described by prefix sums of a caller-chosen 64-bit value per
//! cell along rows and along columns, and bitmaps of the blocking cells row by row and column by
//! column. Sums are modulo 2^64, so a difference of two prefix sums is the exact sum of the
//! cells between them whenever that sum fits 64 bits. Only the rows the sweeps can reach need
//! valid entries.
struct IntervalGrid {
  const uint64_t* row_prefix = nullptr;  //!< height x (width + 1): [y][x] = sum of (0..x-1, y)
  const uint64_t* col_prefix = nullptr;  //!< (height + 1) x width: [y][x] = sum of (x, 0..y-1)
  const uint64_t* row_bits = nullptr;    //!< height x row_words: bit x of row y: (x, y) blocks
  const uint64_t* col_bits = nullptr;    //!< width x col_words: bit y of column x: (x, y) blocks
  int width = 0;                         //!< buffer width [cells]
  int height = 0;                        //!< buffer height [cells]
  int row_words = 0;
  int col_words = 0;
  int origin_cx = 0;  //!< origin cell in the buffer
  int origin_cy = 0;

  uint64_t rowSum(int y, int x0, int x1) const {  // cells x0..x1 (inclusive) of row y
    const uint64_t* r = row_prefix + static_cast<std::ptrdiff_t>(y) * (width + 1);
    return r[x1 + 1] - r[x0];
  }
  uint64_t colSum(int x, int y0, int y1) const {  // cells y0..y1 (inclusive) of column x
    return col_prefix[static_cast<std::ptrdiff_t>(y1 + 1) * width + x] -
           col_prefix[static_cast<std::ptrdiff_t>(y0) * width + x];
  }
  bool blocks(int x, int y) const {
    return (row_bits[static_cast<std::ptrdiff_t>(y) * row_words + (x >> 6)] >> (x & 63)) & 1u;
  }
};

//! Scratch of RayFan::sumVisible(), one per thread.
struct IntervalScratch {
  struct Gap {
    uint32_t lo, hi;  // lit ranks, inclusive, relative to the cone's first rank
    uint32_t seg;     // the segment they belong to
  };
  std::vector<Gap> gaps, next;
  std::vector<std::pair<uint32_t, uint32_t>> shades;
};

//! The precomputed sweep tables for one (max range, min range) in cells. Immutable and shareable
//! between threads; building one takes about 30 ms for a 100-cell range.
class RayFan {
 public:
  //! Rank of a cell that is not in range (it blocks but is never counted).
  static constexpr uint32_t kNoRank = 0x40000000u;
  //! Largest max range [cells]: 50 m at 0.05 m (about 8 million cells, a few hundred MB).
  static constexpr double kMaxRangeCells = 1000.0;

  //! max_range_cells > 0: cells whose centre is within this distance of the origin's centre are
  //! covered [cells]; min_range_cells in [0, max]: nearer cells still block but are never counted
  //! [cells]. Both bounds are inclusive, with 1e-6 cells of slack. Throws std::invalid_argument
  //! (also above kMaxRangeCells).
  RayFan(double max_range_cells, double min_range_cells = 0.0);

  //! A process-wide cache of fans (the last few distinct ranges), safe to call from any thread.
  static std::shared_ptr<const RayFan> cached(double max_range_cells, double min_range_cells);

  double maxRangeCells() const { return max_range_cells_; }
  double minRangeCells() const { return min_range_cells_; }
  //! Cells the sweep may read: those in range and those up to one cell past it that can block
  //! one in range.
  std::size_t numCells() const { return dx_.size(); }
  //! Cells in range (the origin excluded): cells with a rank.
  std::size_t numOwned() const { return num_owned_; }
  //! Distinct bearings of the cells in range.
  uint32_t numRanks() const { return num_ranks_; }
  //! Words of the shadow scratch a sweep needs.
  std::size_t shadowWords() const { return (static_cast<std::size_t>(num_ranks_) + 1 + 63) / 64; }
  //! Largest |dx| or |dy| of any cell [cells].
  int reachCells() const { return reach_; }
  //! Whether the origin cell itself counts as visible (min range 0: the camera stands in it).
  bool originVisible() const { return min_range_cells_ <= 1e-6; }

  //! The ranks of a cone: bearings in [yaw - hfov/2, yaw + hfov/2] (1e-9 rad slack).
  //! hfov_rad >= 2*pi (less 1e-9) gives the whole circle. Any finite yaw [rad].
  RankRange ranksForCone(double yaw_rad, double hfov_rad) const;
  bool rankInRange(uint32_t rank, RankRange range) const {
    if (rank >= num_ranks_) return false;
    uint32_t d = rank - range.first;
    if (d >= num_ranks_) d += num_ranks_;
    return d < range.count;
  }
  //! Bearing of a rank, in [0, 2*pi) [rad].
  double rankBearing(uint32_t rank) const { return rank_bearing_[rank]; }

  //! Map-frame offsets dy * width + dx of every cell, for FanWalkContext::offsets.
  std::vector<int32_t> linearOffsets(int width) const;

  //! Cell arrays, in sweep order.
  const int16_t* cellDx() const { return dx_.data(); }
  const int16_t* cellDy() const { return dy_.data(); }
  //! Bearing rank of cell i if it is in range, kNoRank otherwise.
  uint32_t cellRank(std::size_t i) const { return cells_[i].rank; }
  //! Closed extent of cell i as an inclusive circular rank range [lo, hi] (lo > hi wraps
  //! through rank 0). Cells whose extent holds no rank are not swept at all.
  std::pair<uint32_t, uint32_t> cellExtent(std::size_t i) const { return {cells_[i].lo, cells_[i].hi}; }

  //! The cells S(c) of the exact rule for offset (dx, dy), the origin and the cell included, in
  //! no particular order (for tests).
  static std::vector<std::pair<int, int>> touchedCells(int dx, int dy);

  //! Sweeps the cone `ranks` and calls, for cells it reads whose bearing is not in shadow,
  //!   void visit(uint32_t rank, uint32_t counted, std::ptrdiff_t cell)
  //! with counted = 1 when the cell is in range, inside the cone and visible, else 0 (preferably
  //! used without a branch). Each visible cell of the cone is visited with counted = 1 exactly
  //! once. cell = cy * width + cx (of the context's buffer). shadow: shadowWords() words of
  //! scratch (overwritten). The origin cell is not swept: callers handle it (it must lie on the
  //! grid and not block).
  template <class Ctx, class Action>
  void forEachVisible(const Ctx& ctx, RankRange ranks, uint64_t* shadow, Action& action) const {
    if (ranks.count == 0 || num_ranks_ == 0) return;
    std::fill(shadow, shadow + shadowWords(), 0);
    const bool full = ranks.count >= num_ranks_;
    if (full) ranks = RankRange{0, num_ranks_};
    const std::ptrdiff_t base = static_cast<std::ptrdiff_t>(ctx.origin_cy) * ctx.width + ctx.origin_cx;
    const bool fits = Ctx::kPadded || (ctx.origin_cx - reach_ >= 0 && ctx.origin_cx + reach_ < ctx.width &&
                                       ctx.origin_cy - reach_ >= 0 && ctx.origin_cy + reach_ < ctx.height);
    if (fits) {
      sweep<false>(ctx, base, ranks, full, shadow, action);
    } else {
      sweep<true>(ctx, base, ranks, full, shadow, action);
    }
  }

  //! Whether sumVisible() applies to this fan (its tables passed the checks made when it was
  //! built: monotone extents and ranks within each ring, no cell of a ring holding the bearing
  //! of another); false means callers must use forEachVisible().
  bool intervalsValid() const { return intervals_valid_; }

  //! The sum of the values of the cells forEachVisible() visits with counted = 1 for the same
  //! cone, the origin excluded, computed from runs of cells instead of cell by cell: the lit
  //! ranks of the cone are kept as a list of gaps; a ring's non-corner cells cannot hide one
  //! another, so for each gap the ring's cells whose extents meet it are a run of consecutive
  //! cells (found through the bearing bins), cut into straight lines of the grid; each line's
  //! visible counted cells are summed with one difference of prefix sums, its blocking cells
  //! found in the bitmaps shade their extents, and the ring's diagonal corners follow one by
  //! one. Needs intervalsValid() and a padded grid.
  uint64_t sumVisible(const IntervalGrid& g, RankRange ranks, IntervalScratch& scratch) const {
    if (ranks.count == 0 || num_ranks_ == 0) return 0;
    if (ranks.count >= num_ranks_) ranks = RankRange{0, num_ranks_};
    uint64_t sum = 0;
    const uint32_t end = ranks.count;
    sumVisibleSegments(g, ranks.first, ranks.count, &end, 1, &sum, scratch);
    return sum;
  }
  //! sumVisible() per segment of a cone of `count` ranks from rank `first` (count <= numRanks()):
  //! segment j holds the relative ranks [segment_ends[j - 1], segment_ends[j]) (from 0; the ends
  //! increase and the last is count), and sums[j] receives the sum of the visible counted cells
  //! whose ranks lie in it.
  void sumVisibleSegments(const IntervalGrid& g, uint32_t first, uint32_t count, const uint32_t* segment_ends,
                          uint32_t num_segments, uint64_t* sums, IntervalScratch& scratch) const;

 private:
  //! A straight piece of a ring's non-corner cells in sweep order: cells [first, end), the first
  //! at offset (dx0, dy0), each next one a step (sx, sy) along a row (sy = 0) or a column; all of
  //! them in range (counted) or none.
  struct Line {
    uint32_t first;
    uint32_t end;
    int16_t dx0, dy0;
    int8_t sx, sy;
    bool counted;
  };
  struct RingLines {
    uint32_t line_begin;  // lines_[line_begin, line_end) cover the ring's cells [begin, corners)
    uint32_t line_end;
    uint32_t wrap;        // the non-corner cell whose extent wraps through rank 0, or kNoRank
    uint32_t flat_begin;  // first non-corner cell after it (extents monotone from here)
    int32_t half_bins;    // the ring's widest half extent in bearing bins, rounded up, plus one
  };
  void buildLines();
  struct Ring {
    uint32_t begin;          // first cell of the ring (bearing order, corners excluded)
    uint32_t corners;        // first of its diagonal corners (swept last)
    uint32_t end;            // one past its last cell
    double half_extent_rad;  // widest half extent of a cell of the ring
  };
  static constexpr int kRingBins = 512;  // bearing bins of the per-ring lookup

  struct SweepCell {
    uint32_t rank;  // kNoRank when not counted
    uint32_t lo;    // closed extent, inclusive circular rank range (lo > hi wraps through 0)
    uint32_t hi;
  };
  std::vector<SweepCell> ranksAndExtents(const std::vector<ray_fan_detail::Offset>& cells,
                                         const std::vector<std::pair<int, int>>& dirs) const;
  void orderForSweep(std::vector<ray_fan_detail::Offset>& all, const std::vector<SweepCell>& tables);

  template <bool kCheckBounds, class Ctx, class Action>
  void sweep(const Ctx& ctx, std::ptrdiff_t base, RankRange ranks, bool full, uint64_t* shadow,
             Action& action) const {
    double lo = 0.0, hi = 0.0;
    if (!full) {
      lo = rank_bearing_[ranks.first];
      hi = rank_bearing_[(ranks.first + ranks.count - 1) % num_ranks_];
      if (hi < lo) hi += 2 * kPiRad;
    }
    for (std::size_t k = 0; k < rings_.size(); ++k) {
      const Ring& ring = rings_[k];
      if (full) {
        sweepCells<kCheckBounds>(ctx, base, ring.begin, ring.corners, ranks, shadow, action);
      } else {
        sweepWindow<kCheckBounds>(ctx, base, k, lo - ring.half_extent_rad, hi + ring.half_extent_rad, ranks,
                                  shadow, action);
      }
      sweepCells<kCheckBounds>(ctx, base, ring.corners, ring.end, ranks, shadow, action);
      if ((k & 7) == 7 && allShadowed(shadow, ranks)) return;
    }
  }

  //! The ring's non-corner cells whose bearing lies in [lo, hi] (a superset, through the bins).
  template <bool kCheckBounds, class Ctx, class Action>
  void sweepWindow(const Ctx& ctx, std::ptrdiff_t base, std::size_t k, double lo, double hi, RankRange ranks,
                   uint64_t* shadow, Action& action) const {
    const Ring& ring = rings_[k];
    const uint32_t* start = ring_bins_.data() + k * (kRingBins + 1);
    const double scale = kRingBins / (2 * kPiRad);
    if (hi - lo >= 2 * kPiRad) {
      sweepCells<kCheckBounds>(ctx, base, ring.begin, ring.corners, ranks, shadow, action);
      return;
    }
    long b0 = static_cast<long>(std::floor(lo * scale));
    long b1 = static_cast<long>(std::floor(hi * scale)) + 1;
    if (b0 < 0) {
      b0 += kRingBins;
      b1 += kRingBins;
    }
    if (b1 <= kRingBins) {
      sweepCells<kCheckBounds>(ctx, base, start[b0], start[b1], ranks, shadow, action);
    } else {
      sweepCells<kCheckBounds>(ctx, base, start[b0], start[kRingBins], ranks, shadow, action);
      sweepCells<kCheckBounds>(ctx, base, start[0], start[std::min<long>(b1 - kRingBins, b0)], ranks, shadow,
                               action);
    }
  }

  //! Sweeps cells [begin, end) of one ring in bearing order. A cell whose whole extent is
  //! already in shadow is hidden and shades nothing new: it is skipped, and so is the run of
  //! cells after it whose extents lie in the same shadowed run of ranks (shadowcasting's skip
  //! over dark spans, in rank space).
  template <bool kCheckBounds, class Ctx, class Action>
  void sweepCells(const Ctx& ctx, std::ptrdiff_t base, uint32_t begin, uint32_t end, RankRange ranks,
                  uint64_t* shadow, Action& action_ref) const {
    Action action = action_ref;  // a local copy stays in registers (no aliasing with shadow)
    const uint32_t M = num_ranks_;
    const SweepCell* cells = cells_.data();
    const int32_t* off = ctx.offsets;
    uint32_t i = begin;
    while (i < end) {
      const SweepCell& c = cells[i];
      const uint32_t r = c.rank;
      const uint32_t rs = std::min(r, M);  // bit M is never set
      const bool lit = ((shadow[rs >> 6] >> (rs & 63)) & 1u) == 0;
      if (!lit && c.lo <= c.hi) {
        const uint32_t u = firstUnset(shadow, c.lo);
        if (u > c.hi && ((shadow[c.lo >> 6] >> (c.lo & 63)) & 1u)) {
          const uint32_t lo = c.lo;
          ++i;
          if (i < end && cells[i].lo >= lo) i = skipMonotone(i, std::min(end, run_end_[i]), u);
          while (i < end && cells[i].lo >= lo && cells[i].hi < u && cells[i].lo <= cells[i].hi) ++i;
          continue;
        }
      }
      if constexpr (kCheckBounds) {
        const int x = ctx.origin_cx + dx_[i];
        const int y = ctx.origin_cy + dy_[i];
        if (static_cast<unsigned>(x) >= static_cast<unsigned>(ctx.width) ||
            static_cast<unsigned>(y) >= static_cast<unsigned>(ctx.height)) {
          ++i;
          continue;
        }
      }
      const std::ptrdiff_t cell = base + off[i];
      if (lit) {
        uint32_t d = r - ranks.first;
        if (static_cast<int32_t>(d) < 0) d += M;
        action.visit(r, static_cast<uint32_t>(d < ranks.count), cell);
      }
      if (SEGUE_UNLIKELY(ctx.blocks(cell))) shade(shadow, c.lo, c.hi);
      ++i;
    }
    action_ref = action;
  }

  //! In a run [i, limit) of cells whose extents do not wrap and whose lo and hi never decrease
  //! (run_end_), the first cell with hi >= u, found by galloping from i then bisecting. When cell
  //! i's lo is inside the shadowed span [lo, u) the caller found, the cells before the answer lie
  //! in it too: exactly the cells the linear skip would pass (fewer reads on long runs behind a
  //! wall).
  uint32_t skipMonotone(uint32_t i, uint32_t limit, uint32_t u) const {
    const SweepCell* cells = cells_.data();
    uint32_t a = i, b = std::max(i, limit);  // the answer lies in [a, b]
    for (uint32_t step = 1; a < b; step <<= 1) {
      const uint32_t probe = a + step - 1;
      if (probe >= b) break;
      if (cells[probe].hi >= u) {
        b = probe;
        break;
      }
      a = probe + 1;
    }
    while (a < b) {
      const uint32_t mid = a + (b - a) / 2;
      if (cells[mid].hi < u) {
        a = mid + 1;
      } else {
        b = mid;
      }
    }
    return a;
  }

  //! First rank >= r whose shadow bit is clear (at most numRanks(): bit M is never set).
  static uint32_t firstUnset(const uint64_t* s, uint32_t r) {
    uint32_t w = r >> 6;
    uint64_t bits = ~s[w] & (~0ull << (r & 63));
    while (bits == 0) bits = ~s[++w];
    return (w << 6) + static_cast<uint32_t>(__builtin_ctzll(bits));
  }

  void shade(uint64_t* shadow, uint32_t lo, uint32_t hi) const {
    if (lo <= hi) {
      setBits(shadow, lo, hi);
    } else {
      setBits(shadow, lo, num_ranks_ - 1);
      setBits(shadow, 0, hi);
    }
  }
  static void setBits(uint64_t* s, uint32_t lo, uint32_t hi) {  // inclusive
    const uint32_t wl = lo >> 6, wh = hi >> 6;
    const uint64_t ml = ~0ull << (lo & 63), mh = ~0ull >> (63 - (hi & 63));
    if (wl == wh) {
      s[wl] |= ml & mh;
      return;
    }
    s[wl] |= ml;
    for (uint32_t w = wl + 1; w < wh; ++w) s[w] = ~0ull;
    s[wh] |= mh;
  }
  static bool allBits(const uint64_t* s, uint32_t lo, uint32_t hi) {  // inclusive
    const uint32_t wl = lo >> 6, wh = hi >> 6;
    const uint64_t ml = ~0ull << (lo & 63), mh = ~0ull >> (63 - (hi & 63));
    if (wl == wh) return (s[wl] & ml & mh) == (ml & mh);
    if ((s[wl] & ml) != ml || (s[wh] & mh) != mh) return false;
    for (uint32_t w = wl + 1; w < wh; ++w) {
      if (s[w] != ~0ull) return false;
    }
    return true;
  }
  bool allShadowed(const uint64_t* s, RankRange ranks) const {
    const uint32_t last = ranks.first + ranks.count - 1;
    if (last < num_ranks_) return allBits(s, ranks.first, last);
    return allBits(s, ranks.first, num_ranks_ - 1) && allBits(s, 0, last - num_ranks_);
  }

  static constexpr double kPiRad = 3.14159265358979323846;

  double max_range_cells_ = 0.0;
  double min_range_cells_ = 0.0;
  uint32_t num_ranks_ = 0;
  int reach_ = 0;
  std::size_t num_owned_ = 0;
  std::vector<int16_t> dx_, dy_;
  std::vector<SweepCell> cells_;
  //! run_end_[i]: one past the longest run of cells from i in sweep order whose extents do not
  //! wrap and whose lo and hi never decrease (i itself when cell i's extent wraps).
  std::vector<uint32_t> run_end_;
  std::vector<double> rank_bearing_;
  std::vector<Ring> rings_;
  std::vector<uint32_t> ring_bins_;  // per ring, kRingBins + 1 cell indices: first cell of each bin
  bool intervals_valid_ = false;
  std::vector<Line> lines_;
  std::vector<RingLines> ring_lines_;
  std::vector<uint32_t> line_of_;  // per cell, its line (non-corner cells)
  std::vector<int32_t> rank_bin_;  // per rank, floor(bearing * kRingBins / (2 pi))
  std::vector<float> grow_;        // per ring radius r, (r + 1) / r (prefetch hints)
};

}  // namespace segue
