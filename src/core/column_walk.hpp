// Private to the columns backend (occupancy_columns.cpp) and its tests: the 3D walk of a group of
// rays (one firing column of a spinning LiDAR) through the voxel columns of the 2D cells that the
// group's line crosses. Two implementations that give the same masks, bit for bit:
// walkColumnGroupReference, the plain one (cell by cell, every member in every cell), and
// ColumnGroupWalker, the fast one the backend uses (the members one by one over the cells, with
// the per-cell work in flat arrays). test_occupancy_mapper.cpp checks that they agree.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "segue/core/line_walk.hpp"

namespace segue::occupancy_detail {

//! A ray of a group: its 2D length [cells], the part of it that clears (as distances along it
//! [cells]), its height at the start and its change per cell [voxels], and whether its end
//! cell is left alone (cut at max range or the band's top).
struct ColumnRay {
  double len;              //!< 2D length [cells]
  double s_from, s_end;    //!< the part that clears, as distances along it [cells]
  double bin0, bin_slope;  //!< height at the start and its change per cell, in voxels
  bool exclude_end;
};

//! Most rays in a group.
constexpr std::size_t kMaxColumnGroup = 64;

//! Over the first p members of a group (the p longest): their slopes' range and largest gap
//! (sorted), the latest start and the earliest end of the parts that clear.
struct ColumnPrefix {
  double min_slope, max_slope, max_gap, max_s_from, min_s_end;
};

//! prefix[p] for p = 1 .. count (members sorted by length, longest first).
inline void columnPrefixes(const ColumnRay* members, std::size_t count,
                           std::vector<ColumnPrefix>& prefix) {
  prefix.resize(count + 1);
  double slopes[kMaxColumnGroup];
  ColumnPrefix acc{members[0].bin_slope, members[0].bin_slope, 0.0, members[0].s_from,
                   members[0].s_end};
  for (std::size_t p = 1; p <= count; ++p) {
    const ColumnRay& m = members[p - 1];
    std::size_t j = p - 1;  // insert m's slope into the sorted slopes[0 .. p-1)
    while (j > 0 && slopes[j - 1] > m.bin_slope) {
      slopes[j] = slopes[j - 1];
      --j;
    }
    slopes[j] = m.bin_slope;
    acc.min_slope = std::min(acc.min_slope, m.bin_slope);
    acc.max_slope = std::max(acc.max_slope, m.bin_slope);
    acc.max_s_from = std::max(acc.max_s_from, m.s_from);
    acc.min_s_end = std::min(acc.min_s_end, m.s_end);
    acc.max_gap = 0.0;
    for (std::size_t k = 1; k < p; ++k) {
      acc.max_gap = std::max(acc.max_gap, slopes[k] - slopes[k - 1]);
    }
    prefix[p] = acc;
  }
}

//! columnPrefixes' result, bit for bit, without recomputing the largest gap at every p: a new
//! slope splits one gap of the sorted slopes (or adds one at an end), so the largest gap is the
//! old one or one of the new gaps, unless the split gap was the largest (then it is recomputed).
//! The gaps are the same differences of the same slopes, so their maximum is the same double.
inline void columnPrefixesFast(const ColumnRay* members, std::size_t count,
                               std::vector<ColumnPrefix>& prefix) {
  prefix.resize(count + 1);
  double slopes[kMaxColumnGroup];
  ColumnPrefix acc{members[0].bin_slope, members[0].bin_slope, 0.0, members[0].s_from,
                   members[0].s_end};
  for (std::size_t p = 1; p <= count; ++p) {
    const ColumnRay& m = members[p - 1];
    std::size_t j = p - 1;  // insert m's slope into the sorted slopes[0 .. p-1)
    while (j > 0 && slopes[j - 1] > m.bin_slope) {
      slopes[j] = slopes[j - 1];
      --j;
    }
    slopes[j] = m.bin_slope;
    acc.min_slope = std::min(acc.min_slope, m.bin_slope);
    acc.max_slope = std::max(acc.max_slope, m.bin_slope);
    acc.max_s_from = std::max(acc.max_s_from, m.s_from);
    acc.min_s_end = std::min(acc.min_s_end, m.s_end);
    if (p >= 2) {
      const bool inner = j > 0 && j + 1 < p;  // between slopes[j - 1] and slopes[j + 1]
      if (inner && slopes[j + 1] - slopes[j - 1] >= acc.max_gap) {
        acc.max_gap = 0.0;  // the largest gap was split: recompute
        for (std::size_t k = 1; k < p; ++k) {
          acc.max_gap = std::max(acc.max_gap, slopes[k] - slopes[k - 1]);
        }
      } else {
        if (j > 0) acc.max_gap = std::max(acc.max_gap, slopes[j] - slopes[j - 1]);
        if (j + 1 < p) acc.max_gap = std::max(acc.max_gap, slopes[j + 1] - slopes[j]);
      }
    }
    prefix[p] = acc;
  }
}

//! Voxels b0 .. b1 (0 <= b0, b1 <= 63) as a mask; empty when b0 > b1.
inline std::uint64_t voxelRun(int b0, int b1) {
  return (~std::uint64_t{0} >> (63 - b1)) & (~std::uint64_t{0} << b0);
}

//! Near the sensor the members pass within one voxel of each other (their heights differ by the
//! distance times the slopes' gap): there the voxels they miss in a cell are one run, from the
//! lowest to the highest, and need no loop over the members. Sets `mask` and returns true when
//! the cell [s_in, s_out] is such a cell for the `active` longest members.
inline bool columnFanRun(const ColumnRay* members, std::size_t active, const ColumnPrefix& pa,
                         double s_in, double s_out, int bins, std::uint64_t& mask) {
  if (!(members[active - 1].len > s_out && pa.max_s_from <= s_in && pa.min_s_end >= s_out &&
        s_out * pa.max_gap < 1.0)) {
    return false;
  }
  const double bin0 = members[0].bin0, top = bins - 1;
  const double lo = bin0 + (pa.min_slope >= 0.0 ? s_in : s_out) * pa.min_slope;
  const double hi = bin0 + (pa.max_slope >= 0.0 ? s_out : s_in) * pa.max_slope;
  mask = 0;
  if (hi < 0.0 || lo >= bins) return true;  // the whole fan is below or above the band here
  const int b0 = static_cast<int>(std::min(std::max(lo, 0.0), top));
  const int b1 = static_cast<int>(std::min(std::max(hi, 0.0), top));
  mask = voxelRun(b0, b1);
  return true;
}

//! The voxels that member m misses in the cell it crosses from s_in to s_out, and the height
//! (in voxels) where that part of it begins (za).
struct MemberCell {
  std::uint64_t mask;
  double za;
};
inline MemberCell columnMemberCell(const ColumnRay& m, double s_in, double s_out, int bins) {
  const double top = bins - 1;
  const bool end_here = s_out >= m.len;
  const double a = std::max(s_in, m.s_from);
  const double b = std::min(s_out, m.s_end);
  const double za = m.bin0 + a * m.bin_slope, zb = m.bin0 + b * m.bin_slope;
  const double lo = std::min(za, zb), hi = std::max(za, zb);
  const bool valid = (b >= a) & !(end_here & m.exclude_end) & (hi >= 0.0) & (lo < bins);
  const int b0 = static_cast<int>(std::min(std::max(lo, 0.0), top));
  const int b1 = static_cast<int>(std::min(std::max(hi, 0.0), top));
  return {valid ? voxelRun(b0, b1) : 0u, za};
}

//! The plain walk: along the unit direction (ux, uy) from (x0, y0) (continuous cell
//! coordinates) up to the longest member (members sorted by length, longest first), as
//! walkLine2D steps (Amanatides & Woo), it calls miss_mask(cell, mask) in each cell with the
//! voxels between each member's heights where it enters and leaves the cell: a 3D ray walk
//! through the columns. Cells where no member misses a voxel may be left out.
template <typename MissMask>
void walkColumnGroupReference(double x0, double y0, double ux, double uy,
                              const ColumnRay* members, std::size_t count, std::size_t width,
                              int bins, std::vector<ColumnPrefix>& prefix, MissMask&& miss_mask) {
  const double len = members[0].len;
  columnPrefixes(members, count, prefix);
  GridWalk2D walk(x0, y0, x0 + ux * len, y0 + uy * len);
  std::size_t active = count;  // members[0 .. active) still reach past the current cell's entry
  double s_in = 0.0;           // distance along the line where the current cell is entered
  auto visit = [&](double s_out) {
    while (active > 0 && members[active - 1].len <= s_in) --active;
    if (active == 0) return;
    const std::size_t cell =
        static_cast<std::size_t>(walk.cy()) * width + static_cast<std::size_t>(walk.cx());
    std::uint64_t mask = 0;
    if (!columnFanRun(members, active, prefix[active], s_in, s_out, bins, mask)) {
      for (std::size_t k = 0; k < active; ++k) {
        mask |= columnMemberCell(members[k], s_in, s_out, bins).mask;
      }
    }
    if (mask != 0) miss_mask(cell, mask);
  };
  for (int i = 0; i < walk.steps(); ++i) {
    visit(std::min(walk.exitT(), 1.0) * len);
    s_in = std::min(walk.exitT(), 1.0) * len;
    walk.step();
  }
  visit(len);  // the end cell (of the longest member; members that end in it leave it alone
               // when they exclude their end)
}

//! The fast walk, with the reference's result (the same calls of miss_mask, in the same order).
//! It walks the 2D cells once into flat arrays (cell, entry and exit distance, how many
//! members reach the cell, and the one-run mask of the near field); then, in the cells past the
//! near field, it takes the members one at a time over the cells they reach (their constants
//! in registers, no branch on the cell) and stops a member once it has left the band for good.
//! Keeps its scratch arrays between groups (no allocation per group).
class ColumnGroupWalker {
 public:
  //! `prefetch(cell)` is called a few cells ahead of miss_mask (to fetch the cell's state).
  template <typename MissMask, typename Prefetch>
  void walk(double x0, double y0, double ux, double uy, const ColumnRay* members,
            std::size_t count, std::size_t width, int bins, MissMask&& miss_mask,
            Prefetch&& prefetch) {
    columnPrefixesFast(members, count, prefix_);
    traceCells(x0, y0, ux, uy, members, count, width, bins);
    if (first_slow_ < cells_.size()) {
      std::fill(acc_.begin() + static_cast<std::ptrdiff_t>(first_slow_), acc_.end(), 0u);
      for (std::size_t k = 0; k < count; ++k) accumulateMember(members[k], reach_[k], bins);
    }
    constexpr std::size_t kAhead = 8;
    const std::size_t n = cells_.size();
    for (std::size_t i = 0; i < std::min(kAhead, n); ++i) prefetch(cells_[i]);
    for (std::size_t i = 0; i < n; ++i) {
      if (i + kAhead < n) prefetch(cells_[i + kAhead]);
      const std::uint64_t mask = slow_[i] ? acc_[i] : fast_[i];
      if (mask != 0) miss_mask(cells_[i], mask);
    }
  }

 private:
  //! Walks the cells of the group's line (up to the last one a member reaches) into the arrays.
  void traceCells(double x0, double y0, double ux, double uy, const ColumnRay* members,
                  std::size_t count, std::size_t width, int bins) {
    const double len = members[0].len;
    GridWalk2D walk(x0, y0, x0 + ux * len, y0 + uy * len);
    x0_ = x0;
    y0_ = y0;
    ux_ = ux;
    uy_ = uy;
    cx0_ = walk.cx();
    cy0_ = walk.cy();
    const std::size_t n = static_cast<std::size_t>(walk.steps()) + 1;
    cells_.resize(n);
    bnd_.resize(n + 1);
    slow_.resize(n);
    fast_.resize(n);
    reach_.assign(count, 0);
    first_slow_ = n;
    monotone_ = true;
    std::size_t active = count, used = 0;
    double s_in = 0.0;
    bnd_[0] = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      cells_[i] = static_cast<std::size_t>(walk.cy()) * width + static_cast<std::size_t>(walk.cx());
      const double s_out = i + 1 < n ? std::min(walk.exitAndStep(), 1.0) * len : len;
      while (active > 0 && members[active - 1].len <= s_in) reach_[--active] = i;
      if (active == 0) break;  // no member reaches this cell or any later one
      std::uint64_t mask = 0;
      const bool fast = columnFanRun(members, active, prefix_[active], s_in, s_out, bins, mask);
      if (!fast && first_slow_ == n) first_slow_ = i;
      monotone_ &= s_out >= s_in;
      bnd_[i + 1] = s_out;
      slow_[i] = !fast;
      fast_[i] = mask;
      used = i + 1;
      s_in = s_out;
    }
    for (std::size_t k = 0; k < active; ++k) reach_[k] = used;
    cells_.resize(used);
    first_slow_ = std::min(first_slow_, used);
    acc_.resize(used);
  }

  std::uint64_t memberCell(const ColumnRay& m, std::size_t i, int bins) const {
    return columnMemberCell(m, bnd_[i], bnd_[i + 1], bins).mask;
  }

  //! ORs member m's voxels into acc_ over the cells [first_slow_, end) (those it reaches): cell
  //! by cell where its clearing part begins or ends or where it ends (columnMemberCell), and in
  //! between (the interior, where it enters and leaves each cell on the line) run by run.
  void accumulateMember(const ColumnRay& m, std::size_t end, int bins) {
    std::size_t i = first_slow_;
    if (i >= end) return;
    if (!monotone_) {
      for (; i < end; ++i) acc_[i] |= memberCell(m, i, bins);
      return;
    }
    // The interior [p, q): s_in >= s_from, s_out <= s_end and s_out < len (the distances grow
    // along the walk, so these cells are one range).
    const double* bnd = bnd_.data();
    const std::size_t p =
        bnd[i] >= m.s_from  // the usual case: it clears from its start
            ? i
            : static_cast<std::size_t>(std::lower_bound(bnd + i, bnd + end, m.s_from) - bnd);
    std::size_t q;
    if (m.s_end >= m.len && bnd[end] >= m.len && end - 1 >= p) {
      q = end - 1;  // the usual case: it clears to its end, which is in its last cell
    } else {
      q = static_cast<std::size_t>(
          std::partition_point(bnd + p + 1, bnd + end + 1,
                               [&](double s) { return s <= m.s_end && s < m.len; }) -
          (bnd + 1));
    }
    for (; i < p; ++i) acc_[i] |= memberCell(m, i, bins);
    if (p < q) accumulateRuns(m, p, q, bins);
    for (i = std::max(p, q); i < end; ++i) acc_[i] |= memberCell(m, i, bins);
  }

  //! floor(z) held to [-1, bins] (without a branch), z the height of member m at distance s.
  static int heightKey(const ColumnRay& m, double s, double bins) {
    const double z = m.bin0 + s * m.bin_slope;
    return static_cast<int>(std::min(std::max(z, 0.0), bins)) - (z < 0.0 ? 1 : 0);
  }

  //! Member m's voxels in the interior cells [p, q). There a cell's voxels are those between
  //! the member's heights where it enters and leaves (columnMemberCell with a = s_in, b = s_out):
  //! with key(z) = floor(z) held to [-1, bins], the voxels max(min key, 0) .. min(max key, top),
  //! none when both keys are -1 or both are bins. The height at a cell's exit is the one at the
  //! next cell's entry, and the keys grow (or fall) with the distance: between two boundaries
  //! of equal key every boundary has it, and each cell there gets that one voxel. A run's end is
  //! guessed where the line meets the next voxel edge and then confirmed on the exact keys.
  void accumulateRuns(const ColumnRay& m, std::size_t p, std::size_t q, int bins) {
    const double* bnd = bnd_.data();  // boundary j: the entry of cell j (the exit of j - 1)
    const double nb = bins;
    auto key = [&](std::size_t j) { return heightKey(m, bnd[j], nb); };
    std::uint64_t* acc = acc_.data();
    const int top = bins - 1;
    const bool up = m.bin_slope > 0.0;
    const double inv_slope = 1.0 / m.bin_slope;  // for guesses only
    std::size_t j = p;
    int c = key(j);
    while (j < q) {
      if (m.bin_slope == 0.0 || (up ? c >= bins : c < 0)) {  // no change ahead, or beyond
        if (c >= 0 && c < bins) fillRun(acc, j, q, std::uint64_t{1} << c);
        return;
      }
      const double edge = up ? c + 1.0 : static_cast<double>(c);
      double s_edge = (edge - m.bin0) * inv_slope;
      if (!(s_edge > bnd[j])) s_edge = bnd[j];  // held to the interior (and not NaN)
      if (!(s_edge < bnd[q])) s_edge = bnd[q];
      // The run of key c lasts over the boundaries j .. g - 1; g is the first other one (from
      // the guess, moved back while its predecessor differs and on while it does not).
      std::size_t g = std::min(std::max(cellAt(s_edge) + 1, j + 1), q);
      int kg = key(g);
      while (g > j + 1) {
        const int kb = key(g - 1);
        if (kb == c) break;
        kg = kb;
        --g;
      }
      while (kg == c && g < q) kg = key(++g);
      const std::uint64_t bit = c >= 0 && c < bins ? std::uint64_t{1} << c : 0u;
      if (kg == c) {  // the key holds up to the interior's end
        fillRun(acc, j, q, bit);
        return;
      }
      fillRun(acc, j, g - 1, bit);
      const int lo = std::min(c, kg), hi = std::max(c, kg);  // cell g - 1: from c to kg
      if (hi >= 0 && lo <= top) acc[g - 1] |= voxelRun(std::max(lo, 0), std::min(hi, top));
      j = g;
      c = kg;
    }
  }

  //! Index along the walk of the cell holding the point at distance s on the line (a guess:
  //! off by a step where the line passes near a cell corner).
  std::size_t cellAt(double s) const {
    const double x = std::max(x0_ + s * ux_, 0.0), y = std::max(y0_ + s * uy_, 0.0);
    return static_cast<std::size_t>(std::labs(static_cast<long>(x) - cx0_) +
                                    std::labs(static_cast<long>(y) - cy0_));
  }

  static void fillRun(std::uint64_t* acc, std::size_t from, std::size_t to, std::uint64_t bit) {
    if (bit == 0) return;
    for (std::size_t i = from; i < to; ++i) acc[i] |= bit;
  }

  std::vector<ColumnPrefix> prefix_;
  std::vector<std::size_t> cells_;    //!< per cell of the walk: its index in the grid
  std::vector<double> bnd_;           //!< where the line enters cell i (leaves cell i - 1) [cells]
  std::vector<std::uint8_t> slow_;    //!< whether the members are taken one by one there
  std::vector<std::uint64_t> fast_;   //!< the near field's one-run mask
  std::vector<std::uint64_t> acc_;    //!< the members' masks (slow cells)
  std::vector<std::size_t> reach_;    //!< per member: the end of the cells it reaches
  std::size_t first_slow_ = 0;
  bool monotone_ = true;
  double x0_ = 0.0, y0_ = 0.0, ux_ = 1.0, uy_ = 0.0;  //!< the line (guesses of run ends)
  long cx0_ = 0, cy0_ = 0;                           //!< its first cell
};

}  // namespace segue::occupancy_detail
