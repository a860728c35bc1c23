#include "segue/core/ray_fan.hpp"

#include <cmath>
#include <limits>
#include <list>
#include <mutex>
#include <stdexcept>
#include <string>
#include <utility>

namespace segue {

using ray_fan_detail::Offset;

namespace {

constexpr double kTwoPi = 6.283185307179586476925286766559;
constexpr double kRangeSlackCells = 1e-6;
constexpr double kConeSlackRad = 1e-9;

int floorDiv(long a, long b) {  // b > 0
  long q = a / b;
  if ((a % b != 0) && (a < 0)) --q;
  return static_cast<int>(q);
}
int ceilDiv(long a, long b) { return -floorDiv(-a, b); }

//! Calls fn(x, y) for every cell whose closed square the segment from (0, 0) to (a, b) touches
//! (both ends included). Worked out in the octant 0 <= B <= A and mapped back, so the result is
//! exactly symmetric; column i covers x in [i - 1/2, i + 1/2] and the segment there spans
//! y in [B (i - 1/2) / A, B (i + 1/2) / A], clipped to [0, A].
template <class Fn>
void forEachTouched(int a, int b, Fn&& fn) {
  if (a == 0 && b == 0) {
    fn(0, 0);
    return;
  }
  long A = std::abs(a), B = std::abs(b);
  const bool swapped = B > A;
  if (swapped) std::swap(A, B);
  const int sa = a < 0 ? -1 : 1, sb = b < 0 ? -1 : 1;
  for (long i = 0; i <= A; ++i) {
    const int jlo = i == 0 ? 0 : ceilDiv(B * (2 * i - 1) - A, 2 * A);
    const int jhi = i == A ? static_cast<int>(B) : floorDiv(B * (2 * i + 1) + A, 2 * A);
    for (int j = jlo; j <= jhi; ++j) {
      const int u = static_cast<int>(i), v = j;
      if (swapped) {
        fn(sa * v, sb * u);
      } else {
        fn(sa * u, sb * v);
      }
    }
  }
}

double bearingOf(int dx, int dy) {
  double b = std::atan2(static_cast<double>(dy), static_cast<double>(dx));
  if (b < 0.0) b += kTwoPi;
  return b;
}

}  // namespace



std::vector<std::pair<int, int>> RayFan::touchedCells(int dx, int dy) {
  std::vector<std::pair<int, int>> out;
  forEachTouched(dx, dy, [&](int x, int y) { out.emplace_back(x, y); });
  return out;
}

namespace {

void checkRanges(double max_range_cells, double min_range_cells) {
  if (!std::isfinite(max_range_cells) || !(max_range_cells > 0.0) || max_range_cells > RayFan::kMaxRangeCells) {
    throw std::invalid_argument("RayFan: max_range_cells must be in (0, " +
                                std::to_string(static_cast<int>(RayFan::kMaxRangeCells)) + "], got " +
                                std::to_string(max_range_cells));
  }
  if (!std::isfinite(min_range_cells) || min_range_cells < 0.0 || min_range_cells > max_range_cells) {
    throw std::invalid_argument("RayFan: min_range_cells must be in [0, max_range_cells], got " +
                                std::to_string(min_range_cells));
  }
}

//! Exact circular order of offsets by bearing from +x, counter-clockwise; collinear offsets
//! (same ray) by distance.
int quadrantOf(long x, long y) {
  if (x > 0 && y >= 0) return 0;
  if (x <= 0 && y > 0) return 1;
  if (x < 0 && y <= 0) return 2;
  return 3;
}
bool bearingBefore(long ax, long ay, long bx, long by) {  // strictly, ignoring distance
  const int qa = quadrantOf(ax, ay), qb = quadrantOf(bx, by);
  if (qa != qb) return qa < qb;
  return ax * by - ay * bx > 0;
}

//! Step 1: the cells the sweep reads: every cell within max range + 1 of the origin (the
//! origin excluded); those within [min range, max range] are counted.
std::vector<Offset> cellsToSweep(double R, double Rmin) {
  const int Rb = static_cast<int>(std::floor(R + 1.0));
  std::vector<Offset> cells;
  for (int dy = -Rb; dy <= Rb; ++dy) {
    for (int dx = -Rb; dx <= Rb; ++dx) {
      if (dx == 0 && dy == 0) continue;
      const double d = std::hypot(static_cast<double>(dx), static_cast<double>(dy));
      if (d > R + 1.0) continue;
      cells.push_back({dx, dy, d <= R + kRangeSlackCells && d >= Rmin - kRangeSlackCells});
    }
  }
  return cells;
}

//! Step 2: the distinct bearings of the counted cells in exact order: one representative
//! direction (the nearest cell) per rank.
std::vector<std::pair<int, int>> rankDirections(const std::vector<Offset>& cells) {
  std::vector<std::pair<int, int>> dirs;
  for (const Offset& c : cells) {
    if (c.counted) dirs.emplace_back(c.dx, c.dy);
  }
  std::sort(dirs.begin(), dirs.end(), [](const std::pair<int, int>& p, const std::pair<int, int>& q) {
    if (bearingBefore(p.first, p.second, q.first, q.second)) return true;
    if (bearingBefore(q.first, q.second, p.first, p.second)) return false;
    return p.first * p.first + p.second * p.second < q.first * q.first + q.second * q.second;
  });
  std::vector<std::pair<int, int>> unique;
  for (const auto& d : dirs) {
    if (!unique.empty() && !bearingBefore(unique.back().first, unique.back().second, d.first, d.second)) continue;
    unique.push_back(d);
  }
  return unique;
}

}  // namespace

RayFan::RayFan(double max_range_cells, double min_range_cells)
    : max_range_cells_(max_range_cells), min_range_cells_(min_range_cells) {
  checkRanges(max_range_cells, min_range_cells);
  std::vector<Offset> cells = cellsToSweep(max_range_cells, min_range_cells);
  const std::vector<std::pair<int, int>> dirs = rankDirections(cells);
  num_ranks_ = static_cast<uint32_t>(dirs.size());
  if (num_ranks_ >= (1u << 29)) throw std::invalid_argument("RayFan: range too large");
  rank_bearing_.resize(dirs.size());
  for (std::size_t r = 0; r < dirs.size(); ++r) rank_bearing_[r] = bearingOf(dirs[r].first, dirs[r].second);
  std::vector<SweepCell> tables = ranksAndExtents(cells, dirs);
  orderForSweep(cells, tables);
  buildLines();
}

namespace {

int ringOf(int dx, int dy) { return std::max(std::abs(dx), std::abs(dy)); }
bool isCorner(int dx, int dy) { return std::abs(dx) == std::abs(dy); }

}  // namespace

//! Step 4: sweep order: by Chebyshev ring; in a ring, the diagonal corners last (their segments
//! touch the two cells beside them in the same ring), the others by bearing; and the per-ring
//! bearing bins that find a cone's window.
void RayFan::orderForSweep(std::vector<Offset>& all, const std::vector<SweepCell>& tables) {
  std::vector<uint32_t> order;
  for (uint32_t i = 0; i < all.size(); ++i) {
    if (tables[i].lo != kNoRank) order.push_back(i);  // an empty extent shades and counts nothing
  }
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) {
    const Offset& p = all[a];
    const Offset& q = all[b];
    const int rp = ringOf(p.dx, p.dy), rq = ringOf(q.dx, q.dy);
    if (rp != rq) return rp < rq;
    const bool cp = isCorner(p.dx, p.dy), cq = isCorner(q.dx, q.dy);
    if (cp != cq) return cq;
    return bearingBefore(p.dx, p.dy, q.dx, q.dy);
  });
  std::vector<Offset> cells(order.size());
  cells_.resize(order.size());
  for (std::size_t i = 0; i < order.size(); ++i) {
    cells[i] = all[order[i]];
    cells_[i] = tables[order[i]];
  }
  dx_.resize(cells.size());
  dy_.resize(cells.size());
  num_owned_ = 0;
  for (std::size_t i = 0; i < cells.size(); ++i) {
    num_owned_ += cells_[i].rank != kNoRank;
    dx_[i] = static_cast<int16_t>(cells[i].dx);
    dy_[i] = static_cast<int16_t>(cells[i].dy);
    reach_ = std::max(reach_, ringOf(cells[i].dx, cells[i].dy));
  }
  run_end_.assign(cells_.size(), 0);
  for (std::size_t j = cells_.size(); j-- > 0;) {
    const SweepCell& c = cells_[j];
    if (c.lo > c.hi) {
      run_end_[j] = static_cast<uint32_t>(j);
      continue;
    }
    const bool extends = j + 1 < cells_.size() && cells_[j + 1].lo <= cells_[j + 1].hi &&
                         c.lo <= cells_[j + 1].lo && c.hi <= cells_[j + 1].hi;
    run_end_[j] = extends ? run_end_[j + 1] : static_cast<uint32_t>(j + 1);
  }
  for (uint32_t i = 0; i < cells.size();) {
    const int k = ringOf(cells[i].dx, cells[i].dy);
    Ring ring{i, i, i, 0.0};
    while (ring.end < cells.size() && ringOf(cells[ring.end].dx, cells[ring.end].dy) == k) {
      const Offset& c = cells[ring.end];
      if (!isCorner(c.dx, c.dy)) ring.corners = ring.end + 1;
      // Widest angle between the cell's centre and a corner of its square.
      const double centre = std::atan2(static_cast<double>(c.dy), static_cast<double>(c.dx));
      for (int q = 0; q < 4; ++q) {
        const double a = std::atan2(c.dy + ((q & 2) ? 0.5 : -0.5), c.dx + ((q & 1) ? 0.5 : -0.5));
        ring.half_extent_rad = std::max(ring.half_extent_rad, std::fabs(std::remainder(a - centre, 2 * kPiRad)));
      }
      ++ring.end;
    }
    ring.half_extent_rad += 1e-9;
    // Bins: start[b] = first non-corner cell of the ring with bearing >= b * 2 pi / kRingBins.
    uint32_t j = ring.begin;
    for (int b = 0; b <= kRingBins; ++b) {
      const double edge = b * (2 * kPiRad / kRingBins);
      while (j < ring.corners && (b == kRingBins || bearingOf(cells[j].dx, cells[j].dy) < edge)) ++j;
      ring_bins_.push_back(j);
    }
    rings_.push_back(ring);
    i = ring.end;
  }
}

//! Step 3: each cell's rank (counted cells) and the closed extent of its square as a circular
//! range of ranks, with exact integer tests: rank direction v is in the extent when it lies
//! between the square's two extreme corners, cross(u_first, v) >= 0 and cross(v, u_last) >= 0.
std::vector<RayFan::SweepCell> RayFan::ranksAndExtents(const std::vector<Offset>& cells,
                                                       const std::vector<std::pair<int, int>>& dirs) const {
  const std::size_t n = cells.size();
  const uint32_t M = num_ranks_;
  std::vector<SweepCell> out(n, SweepCell{kNoRank, kNoRank, kNoRank});
  auto find_rank = [&](long x, long y) {  // first rank not before (x, y), circularly
    const auto it = std::lower_bound(dirs.begin(), dirs.end(), std::make_pair(0, 0),
                                     [&](const std::pair<int, int>& d, const std::pair<int, int>&) {
                                       return bearingBefore(d.first, d.second, x, y);
                                     });
    return static_cast<uint32_t>((it - dirs.begin()) % std::max<long>(M, 1));
  };
  for (std::size_t i = 0; i < n; ++i) {
    const Offset& c = cells[i];
    if (c.counted) out[i].rank = find_rank(c.dx, c.dy);
    if (M == 0) continue;
    // Corners in doubled coordinates; the extreme ones as seen from the origin.
    long cx[4], cy[4];
    for (int q = 0; q < 4; ++q) {
      cx[q] = 2L * c.dx + ((q & 1) ? 1 : -1);
      cy[q] = 2L * c.dy + ((q & 2) ? 1 : -1);
    }
    int first = 0, last = 0;
    for (int q = 1; q < 4; ++q) {
      if (cx[q] * cy[first] - cy[q] * cx[first] > 0) first = q;  // q is clockwise of first
      if (cx[last] * cy[q] - cy[last] * cx[q] > 0) last = q;     // q is counter-clockwise of last
    }
    const long ux = cx[first], uy = cy[first], wx = cx[last], wy = cy[last];
    auto inside = [&](uint32_t r) {
      const long vx = dirs[r].first, vy = dirs[r].second;
      return ux * vy - uy * vx >= 0 && vx * wy - vy * wx >= 0;
    };
    uint32_t lo = find_rank(ux, uy);
    if (!inside(lo)) {
      // bearingBefore is strict, so lo is the first rank at or after u's bearing; if it is not
      // inside, no rank is.
      continue;
    }
    uint32_t hi = lo;
    for (uint32_t steps = 1; steps < M && inside((hi + 1) % M); ++steps) hi = (hi + 1) % M;
    out[i].lo = lo;
    out[i].hi = hi;
  }
  return out;
}

namespace {

//! Whether rank r lies in the inclusive circular range [lo, hi].
bool inExtent(uint32_t r, uint32_t lo, uint32_t hi) { return lo <= hi ? (r >= lo && r <= hi) : (r >= lo || r <= hi); }

}  // namespace

//! Step 5: the tables of sumVisible(), and the checks that make it exact. In each ring's
//! non-corner cells (bearing order): at most one extent wraps through rank 0, the ring's first
//! cell; after it, lo, hi and the ranks of counted cells never decrease (ranks strictly rise);
//! every counted cell's rank lies in its own extent and in no other non-corner cell's extent of
//! its ring (so those cells cannot hide one another, and the shadow before the ring decides
//! them all). The lines: maximal runs of cells one row or column step apart, all counted or none.
void RayFan::buildLines() {
  intervals_valid_ = num_ranks_ > 0 && cells_.size() < kNoRank;
  lines_.clear();
  ring_lines_.clear();
  line_of_.assign(cells_.size(), 0);
  grow_.assign(static_cast<std::size_t>(reach_) + 2, 2.0f);
  for (int r = 1; r <= reach_ + 1; ++r) grow_[static_cast<std::size_t>(r)] = static_cast<float>(r + 1) / static_cast<float>(r);
  rank_bin_.resize(num_ranks_);
  for (uint32_t r = 0; r < num_ranks_; ++r) {
    rank_bin_[r] = static_cast<int32_t>(std::floor(rank_bearing_[r] * (kRingBins / (2 * kPiRad))));
  }
  for (const Ring& ring : rings_) {
    RingLines rl{static_cast<uint32_t>(lines_.size()), 0, kNoRank, ring.begin,
                 static_cast<int32_t>(std::ceil(ring.half_extent_rad * kRingBins / (2 * kPiRad))) + 1};
    for (uint32_t i = ring.begin; i < ring.corners; ++i) {
      const SweepCell& c = cells_[i];
      if (c.lo > c.hi) {
        if (i != ring.begin) intervals_valid_ = false;
        rl.wrap = i;
        rl.flat_begin = i + 1;
      }
      const bool counted = c.rank != kNoRank;
      if (counted && !inExtent(c.rank, c.lo, c.hi)) intervals_valid_ = false;
      if (i > rl.flat_begin) {
        const SweepCell& p = cells_[i - 1];
        if (c.lo < p.lo || c.hi < p.hi) intervals_valid_ = false;
      }
      const int sx = i > ring.begin ? dx_[i] - dx_[i - 1] : 9, sy = i > ring.begin ? dy_[i] - dy_[i - 1] : 9;
      const bool unit = std::abs(sx) + std::abs(sy) == 1;
      bool extend = false;
      if (!lines_.empty() && i > ring.begin && unit) {
        Line& l = lines_.back();
        if (l.counted == counted) {
          if (l.end - l.first == 1) {
            l.sx = static_cast<int8_t>(sx);
            l.sy = static_cast<int8_t>(sy);
            extend = true;
          } else {
            extend = l.sx == sx && l.sy == sy;
          }
        }
      }
      if (extend) {
        ++lines_.back().end;
      } else {
        lines_.push_back(Line{i, i + 1, dx_[i], dy_[i], 1, 0, counted});
      }
      line_of_[i] = static_cast<uint32_t>(lines_.size() - 1);
    }
    rl.line_end = static_cast<uint32_t>(lines_.size());
    // Ranks: strictly rising after the wrapping cell, and in no other cell's extent.
    std::vector<uint32_t> counted_cells;
    for (uint32_t i = ring.begin; i < ring.corners; ++i) {
      if (cells_[i].rank != kNoRank) counted_cells.push_back(i);
    }
    for (std::size_t a = 0; a < counted_cells.size(); ++a) {
      const uint32_t i = counted_cells[a];
      if (a > 0 && i > rl.flat_begin && counted_cells[a - 1] >= rl.flat_begin &&
          !(cells_[i].rank > cells_[counted_cells[a - 1]].rank)) {
        intervals_valid_ = false;
      }
    }
    // Extents and ranks are monotone, so for a cell after the wrapping one the nearest counted
    // cells on either side are the only ones whose ranks could lie in its extent; the wrapping
    // cell is checked against every cell, both ways.
    const uint32_t wrap_rank = rl.wrap != kNoRank ? cells_[rl.wrap].rank : kNoRank;
    std::size_t a = 0;  // counted_cells[a] is the first counted cell >= i
    for (uint32_t i = ring.begin; i < ring.corners; ++i) {
      while (a < counted_cells.size() && counted_cells[a] < i) ++a;
      const SweepCell& c = cells_[i];
      if (i == rl.wrap) {
        for (const uint32_t j : counted_cells) {
          if (j != i && inExtent(cells_[j].rank, c.lo, c.hi)) intervals_valid_ = false;
        }
        continue;
      }
      if (wrap_rank != kNoRank && inExtent(wrap_rank, c.lo, c.hi)) intervals_valid_ = false;
      const std::size_t after = a < counted_cells.size() && counted_cells[a] == i ? a + 1 : a;
      if (a > 0 && inExtent(cells_[counted_cells[a - 1]].rank, c.lo, c.hi)) intervals_valid_ = false;
      if (after < counted_cells.size() && inExtent(cells_[counted_cells[after]].rank, c.lo, c.hi)) {
        intervals_valid_ = false;
      }
    }
    ring_lines_.push_back(rl);
  }
}

void RayFan::sumVisibleSegments(const IntervalGrid& g, uint32_t first, uint32_t count, const uint32_t* segment_ends,
                                uint32_t num_segments, uint64_t* sums, IntervalScratch& scratch) const {
  const uint32_t M = num_ranks_;
  for (uint32_t j = 0; j < num_segments; ++j) sums[j] = 0;
  if (count == 0 || M == 0) return;
  count = std::min(count, M);
  first %= M;
  auto& gaps = scratch.gaps;
  auto& next = scratch.next;
  auto& shade_buf = scratch.shades;
  if (shade_buf.size() < 64) shade_buf.resize(64);
  std::size_t ns = 0;
  auto add_shade = [&](uint32_t a, uint32_t b) {
    if (SEGUE_UNLIKELY(ns == shade_buf.size())) shade_buf.resize(2 * ns);
    shade_buf[ns++] = {a, b};
  };
  gaps.clear();
  for (uint32_t j = 0, lo = 0; j < num_segments; ++j) {
    const uint32_t end = std::min(segment_ends[j], count);
    if (end > lo) gaps.push_back({lo, end - 1, j});
    lo = std::max(lo, end);
  }
  const int ox = g.origin_cx, oy = g.origin_cy;
  const SweepCell* cells = cells_.data();

  auto rel = [&](uint32_t r) { return r >= first ? r - first : r + M - first; };
  // An absolute circular extent as cone-relative pieces.
  auto push_shade = [&](uint32_t lo, uint32_t hi) {
    const uint32_t a = rel(lo), b = rel(hi);
    if (a <= b) {
      if (a < count) add_shade(a, std::min(b, count - 1));
    } else {
      add_shade(0u, std::min(b, count - 1));
      if (a < count) add_shade(a, count - 1);
    }
  };
  // gaps minus the union of shades (sorted here), into gaps.
  auto apply_shades = [&]() {
    if (ns == 0) return;
    auto* shades = shade_buf.data();
    if (ns > 1) std::sort(shades, shades + ns);
    next.clear();
    std::size_t si = 0;
    for (const auto& gap : gaps) {
      uint32_t cur = gap.lo;
      const uint32_t b = gap.hi;
      while (si < ns && shades[si].second < cur) ++si;
      std::size_t sj = si;
      for (;;) {
        if (sj >= ns || shades[sj].first > b) {
          next.push_back({cur, b, gap.seg});
          break;
        }
        if (shades[sj].first > cur) next.push_back({cur, shades[sj].first - 1, gap.seg});
        if (shades[sj].second >= b) break;
        cur = std::max(cur, shades[sj].second + 1);
        ++sj;
      }
    }
    gaps.swap(next);
    ns = 0;
  };
  // Whether the cells of an absolute circular extent meet a gap.
  auto meets_gaps = [&](uint32_t lo, uint32_t hi) {
    uint32_t a = rel(lo), b = rel(hi);
    auto overlaps = [&](uint32_t x, uint32_t y) {
      for (const auto& gap : gaps) {
        if (gap.lo > y) return false;
        if (gap.hi >= x) return true;
      }
      return false;
    };
    if (a <= b) return a < count && overlaps(a, std::min(b, count - 1));
    return overlaps(0, std::min(b, count - 1)) || (a < count && overlaps(a, count - 1));
  };
  auto in_gaps = [&](uint32_t r) -> uint64_t* {  // the sum of the gap holding rank r, or null
    const uint32_t x = rel(r);
    if (x >= count) return nullptr;
    for (const auto& gap : gaps) {
      if (x < gap.lo) return nullptr;
      if (x <= gap.hi) return sums + gap.seg;
    }
    return nullptr;
  };
  // Blocking cells of line l's cells [j0, j1): shade their extents.
  auto shade_blocking = [&](const Line& l, uint32_t j0, uint32_t j1) {
    const int t0 = static_cast<int>(j0 - l.first), t1 = static_cast<int>(j1 - 1 - l.first);
    const uint64_t* bits;
    int p0, p1, base;
    int step;
    if (l.sy == 0) {
      base = ox + l.dx0;
      step = l.sx;
      p0 = base + t0 * step;
      p1 = base + t1 * step;
      bits = g.row_bits + static_cast<std::ptrdiff_t>(oy + l.dy0) * g.row_words;
    } else {
      base = oy + l.dy0;
      step = l.sy;
      p0 = base + t0 * step;
      p1 = base + t1 * step;
      bits = g.col_bits + static_cast<std::ptrdiff_t>(ox + l.dx0) * g.col_words;
    }
    if (p0 > p1) std::swap(p0, p1);
    const int w0 = p0 >> 6, w1 = p1 >> 6;
    for (int w = w0; w <= w1; ++w) {
      uint64_t word = bits[w];
      if (w == w0) word &= ~0ull << (p0 & 63);
      if (w == w1) word &= ~0ull >> (63 - (p1 & 63));
      while (word) {
        const int p = (w << 6) + __builtin_ctzll(word);
        word &= word - 1;
        const uint32_t j = l.first + static_cast<uint32_t>((p - base) * step);
        push_shade(cells[j].lo, cells[j].hi);
      }
    }
  };
  auto cell_value = [&](uint32_t j) { return g.rowSum(oy + dy_[j], ox + dx_[j], ox + dx_[j]); };
  auto cell_blocks = [&](uint32_t j) { return g.blocks(ox + dx_[j], oy + dy_[j]); };

  for (std::size_t k = 0; k < rings_.size() && !gaps.empty(); ++k) {
    const Ring& ring = rings_[k];
    const RingLines& rl = ring_lines_[k];
    const uint32_t* start = ring_bins_.data() + k * (kRingBins + 1);
    auto piece = [&](uint32_t A, uint32_t B, uint64_t& total) {  // absolute, A <= B
      // Prefetches (hints only, no effect on results): the bins of ring k + 2 and the cells of
      // ring k + 1 that the same ranks will look up.
      if (k + 2 < rings_.size()) {
        const uint32_t* s2 = start + 2 * (kRingBins + 1);
        const int32_t h2 = ring_lines_[k + 2].half_bins;
        __builtin_prefetch(s2 + std::max<int32_t>(rank_bin_[A] - h2, 0));
        __builtin_prefetch(s2 + std::min<int32_t>(rank_bin_[B] + h2 + 1, kRingBins));
      }
      if (k + 1 < rings_.size()) {
        const uint32_t* s1 = start + (kRingBins + 1);
        const int32_t h1 = ring_lines_[k + 1].half_bins;
        const uint32_t n0 = s1[std::max<int32_t>(rank_bin_[A] - h1, 0)];
        const uint32_t n1 = s1[std::min<int32_t>(rank_bin_[B] + h1 + 1, kRingBins)];
        __builtin_prefetch(cells + n0);
        __builtin_prefetch(line_of_.data() + n0);
        __builtin_prefetch(cells + std::max<uint32_t>(n1, 1) - 1);
      }
      if (rl.wrap != kNoRank) {
        const SweepCell& c = cells[rl.wrap];
        if (A <= c.hi || B >= c.lo) {
          if (c.rank != kNoRank && c.rank >= A && c.rank <= B) total += cell_value(rl.wrap);
          if (cell_blocks(rl.wrap)) push_shade(c.lo, c.hi);
        }
      }
      // Bins by integer arithmetic, one bin wider each way than the bearings need (rounding).
      const int32_t b0 = std::min<int32_t>(std::max<int32_t>(rank_bin_[A] - rl.half_bins, 0), kRingBins);
      const int32_t b1 = std::min<int32_t>(std::max<int32_t>(rank_bin_[B] + rl.half_bins + 1, 0), kRingBins);
      uint32_t i0 = std::max(start[b0], rl.flat_begin);
      while (i0 < ring.corners && cells[i0].hi < A) ++i0;
      uint32_t i1 = start[b1];
      while (i1 > i0 && cells[i1 - 1].lo > B) --i1;
      if (i0 >= i1) return;
      for (uint32_t li = line_of_[i0];; ++li) {
        const Line& l = lines_[li];
        const uint32_t j0 = std::max(i0, l.first), j1 = std::min(i1, l.end);
        if (l.counted) {
          uint32_t c0 = j0, c1 = j1;
          while (c0 < c1 && cells[c0].rank < A) ++c0;
          while (c1 > c0 && cells[c1 - 1].rank > B) --c1;
          if (c0 < c1) {
            const int t0 = static_cast<int>(c0 - l.first), t1 = static_cast<int>(c1 - 1 - l.first);
            if (l.sy == 0) {
              int x0 = ox + l.dx0 + t0 * l.sx, x1 = ox + l.dx0 + t1 * l.sx;
              if (x0 > x1) std::swap(x0, x1);
              total += g.rowSum(oy + l.dy0, x0, x1);
              // The same bearings one ring further out (a hint for the next ring's reads).
              const int r = std::max(std::abs(l.dy0), 1);
              const int ny = oy + l.dy0 + (l.dy0 > 0 ? 1 : -1);
              const float f = grow_[r];
              const int nx0 = ox + static_cast<int>(static_cast<float>(x0 - ox) * f);
              const int nx1 = ox + static_cast<int>(static_cast<float>(x1 + 1 - ox) * f);
              const uint64_t* nrow = g.row_prefix + static_cast<std::ptrdiff_t>(ny) * (g.width + 1);
              __builtin_prefetch(nrow + nx0);
              __builtin_prefetch(nrow + nx1);
              __builtin_prefetch(g.row_bits + static_cast<std::ptrdiff_t>(ny) * g.row_words + (nx0 >> 6));
            } else {
              int y0 = oy + l.dy0 + t0 * l.sy, y1 = oy + l.dy0 + t1 * l.sy;
              if (y0 > y1) std::swap(y0, y1);
              total += g.colSum(ox + l.dx0, y0, y1);
              const int r = std::max(std::abs(l.dx0), 1);
              const int nx = ox + l.dx0 + (l.dx0 > 0 ? 1 : -1);
              const float f = grow_[r];
              const int ny0 = oy + static_cast<int>(static_cast<float>(y0 - oy) * f);
              const int ny1 = oy + static_cast<int>(static_cast<float>(y1 + 1 - oy) * f);
              __builtin_prefetch(g.col_prefix + static_cast<std::ptrdiff_t>(ny0) * g.width + nx);
              __builtin_prefetch(g.col_prefix + static_cast<std::ptrdiff_t>(ny1) * g.width + nx);
              __builtin_prefetch(g.col_bits + static_cast<std::ptrdiff_t>(nx) * g.col_words + (ny0 >> 6));
            }
          }
        }
        shade_blocking(l, j0, j1);
        if (j1 >= i1) break;
      }
    };
    for (const auto& gap : gaps) {
      uint32_t A = first + gap.lo, B = first + gap.hi;
      if (A >= M) A -= M;
      if (B >= M) B -= M;
      if (A <= B) {
        piece(A, B, sums[gap.seg]);
      } else {
        piece(A, M - 1, sums[gap.seg]);
        piece(0, B, sums[gap.seg]);
      }
    }
    apply_shades();
    for (uint32_t j = ring.corners; j < ring.end && !gaps.empty(); ++j) {
      const SweepCell& c = cells[j];
      if (!meets_gaps(c.lo, c.hi)) continue;  // it neither counts nor shades a lit rank
      if (c.rank != kNoRank) {
        if (uint64_t* sum = in_gaps(c.rank)) *sum += cell_value(j);
      }
      if (cell_blocks(j)) {
        push_shade(c.lo, c.hi);
        apply_shades();
      }
    }
  }
}

RankRange RayFan::ranksForCone(double yaw_rad, double hfov_rad) const {
  if (!(hfov_rad < kTwoPi - 1e-9)) return {0, num_ranks_};
  if (!(hfov_rad > 0.0) || num_ranks_ == 0) return {0, 0};
  // Bearings in [lo, lo + hfov] (mod 2 pi), lo in [0, 2 pi).
  double lo = std::remainder(yaw_rad, kTwoPi) - 0.5 * hfov_rad - kConeSlackRad;
  lo -= kTwoPi * std::floor(lo / kTwoPi);
  if (lo >= kTwoPi) lo = 0.0;
  const double width = hfov_rad + 2 * kConeSlackRad;
  const double hi = lo + width;
  const auto b0 = rank_bearing_.begin();
  const auto first = std::lower_bound(b0, rank_bearing_.end(), lo) - b0;
  long count;
  if (hi < kTwoPi) {
    count = std::upper_bound(b0, rank_bearing_.end(), hi) - b0 - first;
  } else {
    count = (rank_bearing_.end() - b0 - first) + (std::upper_bound(b0, rank_bearing_.end(), hi - kTwoPi) - b0);
  }
  count = std::min<long>(std::max<long>(count, 0), num_ranks_);
  return {static_cast<uint32_t>(first % num_ranks_), static_cast<uint32_t>(count)};
}

std::vector<int32_t> RayFan::linearOffsets(int width) const {
  if (width < 0 || static_cast<double>(width) * (reach_ + 1) > 2.0e9) {
    throw std::invalid_argument("RayFan::linearOffsets: grid too wide for 32-bit offsets");
  }
  std::vector<int32_t> off(numCells());
  for (std::size_t i = 0; i < off.size(); ++i) {
    off[i] = static_cast<int32_t>(dy_[i]) * width + static_cast<int32_t>(dx_[i]);
  }
  return off;
}

std::shared_ptr<const RayFan> RayFan::cached(double max_range_cells, double min_range_cells) {
  static std::mutex mutex;
  static std::list<std::pair<std::pair<double, double>, std::shared_ptr<const RayFan>>> cache;
  constexpr std::size_t kCapacity = 8;
  const std::pair<double, double> key{max_range_cells, min_range_cells};
  {
    std::lock_guard<std::mutex> lock(mutex);
    for (auto it = cache.begin(); it != cache.end(); ++it) {
      if (it->first == key) {
        cache.splice(cache.begin(), cache, it);
        return cache.front().second;
      }
    }
  }
  auto fan = std::make_shared<const RayFan>(max_range_cells, min_range_cells);  // outside the lock
  std::lock_guard<std::mutex> lock(mutex);
  cache.emplace_front(key, fan);
  if (cache.size() > kCapacity) cache.pop_back();
  return fan;
}

}  // namespace segue
