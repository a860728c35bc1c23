// Scores candidate camera poses over a score grid: for each pose, the mean score of the visible
// cells that have not converged, their count and their sum. The same scorer serves SeGuE
// (semantic score grid), No Score (1 where no feature, else 0) and the RRG-NBV gain (1 for unknown
// cells, a 360-degree view, the LiDAR's range).
//
// * Visibility is ViewMask's (view_mask.hpp, ray_fan.hpp), for the same config.
// * Scores are summed in fixed point (2^-24 per unit, exact integer sums), so results do not
//   depend on the order of summation: they are deterministic for any number of threads, and
//   scoreHeadings() gives exactly what score() gives for the same position and yaw.
// * A pose whose count of visible non-converged cells is below min_visible_cells gets mean 0
//   (count and total still report what it sees).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include "segue/core/grid.hpp"
#include "segue/core/ray_fan.hpp"
#include "segue/core/view_mask.hpp"

namespace segue {

struct PoseScorerIntervalTables;  // pose_scorer.cpp: the per-call tables of the interval sums

struct PoseScorerConfig {
  ViewMaskConfig view;        //!< what a pose sees
  int min_visible_cells = 1;  //!< fewer visible non-converged cells than this: mean 0 [cells]
  int num_threads = 0;        //!< OpenMP threads over poses; 0: OpenMP's default (all cores)
  //! score() and scoreHeadings(): sum each pose's visible cells by runs along rows and columns
  //! (prefix sums and blocking bitmaps built once per call, RayFan::sumVisible) when the call
  //! packs the grid; false: cell by cell (RayFan::forEachVisible), the reference path. Same
  //! results either way, bit for bit.
  bool interval_sums = true;

  const PoseScorerConfig& checkValid() const;
};

//! Caller-owned outputs, one entry per pose (score) or per (position, yaw), yaw fastest
//! (scoreHeadings).
struct ScoreOutputs {
  float* mean = nullptr;      //!< mean score of visible non-converged cells, or 0
  int32_t* count = nullptr;   //!< number of visible non-converged cells [cells]
  float* total = nullptr;     //!< sum of their scores
};

class PoseScorer {
 public:
  explicit PoseScorer(const PoseScorerConfig& config);
  const PoseScorerConfig& config() const { return config_; }
  //! Threads the next call will use.
  int threads() const;

  //! Scores poses (num_poses x 3 doubles: x [m], y [m], yaw [rad], row-major).
  //! score_grid: cell scores in [0, 1]; converged: nonzero where a cell has converged; both on the
  //! occupancy grid's geometry. Throws std::invalid_argument naming the bad argument.
  void score(const OccupancyView& occupancy, const GridView<const float>& score_grid,
             const GridView<const uint8_t>& converged, const double* poses, std::size_t num_poses,
             const ScoreOutputs& out) const;

  //! Scores every yaw at every position. When the cones together cover more than about twice
  //! the circle, with one 360-degree traversal per position: visible cells are summed per bearing
  //! rank, and each yaw's cone is a difference of prefix sums over ranks; else one traversal per
  //! cone. Results equal score()'s either way.
  //! positions: num_positions x 2 doubles (x, y) [m]; yaws: num_yaws doubles [rad]. Outputs
  //! hold num_positions * num_yaws entries, yaw fastest.
  void scoreHeadings(const OccupancyView& occupancy, const GridView<const float>& score_grid,
                     const GridView<const uint8_t>& converged, const double* positions,
                     std::size_t num_positions, const double* yaws, std::size_t num_yaws,
                     const ScoreOutputs& out) const;

  //! Scale of the fixed-point sums: a cell of score s adds floor(s * kScoreScale).
  static constexpr double kScoreScale = 16777216.0;

 private:
  struct Prepared {
    std::shared_ptr<const RayFan> fan;
    std::shared_ptr<const std::vector<int32_t>> offsets;         // for the grid's width
    std::shared_ptr<const std::vector<int32_t>> padded_offsets;  // width + 2 * fan->reachCells()
  };
  Prepared prepare(const GridGeometry& geometry) const;
  //! Shapes only; score values are checked while packing.
  void checkGrids(const OccupancyView& occupancy, const GridView<const float>& score_grid,
                  const GridView<const uint8_t>& converged) const;
  void writeResult(const ScoreOutputs& out, std::size_t i, uint64_t sum_q, uint32_t count) const;

  PoseScorerConfig config_;
  std::array<uint8_t, 256> blocks_{};
  mutable std::mutex mutex_;
  mutable Prepared prepared_;
  mutable int prepared_width_ = -1;
  //! The interval sums' tables of the last call, reused by the next (guarded by mutex_; a call
  //! running beside another one builds its own).
  mutable std::shared_ptr<PoseScorerIntervalTables> spare_tables_;
};

}  // namespace segue
