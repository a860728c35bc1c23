// Fusion of per-point semantic features into a 2D grid of cells (VLMaps-style), with the
// per-cell score s = H(softmax(g(x))) / ln M of a linear head g and the ratio convergence test.
//
// Storage is sparse: only observed cells own a slot. A slot holds the cell's fused feature
// (N values, stored as IEEE fp16, accumulated in fp32), its observation weight, score, argmax
// class, convergence flag and global cell coordinates. Slots live in fixed-size chunks that are
// allocated on demand, so memory is about N * 2 + 28 bytes per observed cell plus constants.
//
// g is affine, so the fused logits equal the weighted mean of the observations' logits. The
// logits of recently updated cells are kept in a fixed-size fp32 cache (least recently used cells
// are evicted); a cell outside the cache gets its logits recomputed from its stored feature when
// it is next updated. Callers may pass per-point logits (sampled from the extractor's patch
// logits, which is how the semantic mapper stays fast), or let the store apply g to the fused
// features of the touched cells.
//
// Cells are addressed in a global lattice whose cell (0, 0) is cell (0, 0) of the first grid the
// map was made for; the caller's current grid (its "window") sits at offset (origin_gx,
// origin_gy) in that lattice, so a grid that grows or shifts re-indexes without moving data.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "segue/core/grid.hpp"

namespace segue {

//! When the ratio test s_prev / s_new < convergence_ratio runs.
enum class ConvergenceTest {
  //! On every integrate() call that updates a cell: s_prev is its score before the call. With
  //! frames at camera rate this compares two views from nearly the same place, so nearly every
  //! cell converges on its second frame (kept for comparison).
  kEveryUpdate,
  //! At checkpoint() calls (the caller makes one whenever the viewpoint has changed enough): a
  //! cell updated since the last checkpoint is tested with s_prev = its score at the checkpoint
  //! before (its first checkpoint only records it), so the test compares distinct viewpoints.
  kCheckpoint,
};

//! Parameters of a FeatureStore.
struct FusionConfig {
  int feature_dim = 0;             //!< N, dimensions of a feature
  int num_classes = 0;             //!< M, classes of the head g
  double convergence_ratio = 1.1;  //!< a cell converges when s_prev / s_new < this (> 1)
  ConvergenceTest convergence_test = ConvergenceTest::kEveryUpdate;  //!< when the test runs
  int chunk_cells = 4096;          //!< slots per storage chunk (allocation granularity)
  int logit_cache_cells = 16384;   //!< cells whose fused fp32 logits are cached (>= 1); the
                                   //!< cache grows if one call touches more cells than this

  //! Throws std::invalid_argument naming the field when a value is unusable.
  void checkValid() const;
};

//! What one integrate() call did. Points are dropped, counted, never fused, when their position
//! is not finite, they fall outside the window, their weight is not finite or not > 0, or their
//! feature (or logits) hold NaN/Inf.
struct FusionStats {
  int64_t points_in = 0;                  //!< points given
  int64_t points_fused = 0;               //!< points that reached a cell
  int64_t dropped_nonfinite_point = 0;    //!< NaN/Inf coordinates
  int64_t dropped_outside_map = 0;        //!< outside the current grid
  int64_t dropped_bad_weight = 0;         //!< weight NaN/Inf or <= 0
  int64_t dropped_nonfinite_feature = 0;  //!< feature or logits with NaN/Inf (or overflowing)
  int64_t cells_touched = 0;              //!< distinct cells updated
  int64_t cells_new = 0;                  //!< of which observed for the first time
  int64_t cells_converged = 0;            //!< cells that converged in this call
  int64_t logit_cache_misses = 0;         //!< updated cells whose logits were recomputed
};

//! What one checkpoint() call did.
struct CheckpointStats {
  int64_t cells_tested = 0;      //!< cells updated since the last checkpoint that had a reference
  int64_t cells_converged = 0;   //!< of which converged now
  int64_t cells_registered = 0;  //!< cells at their first checkpoint (reference recorded only)
};

//! Dense arrays on the caller's current grid, owned by the caller, updated in place: the slot of
//! each cell (-1 none), its score (1 where no feature) and converged flag (0/1).
struct FusionGrids {
  int32_t* slot = nullptr;
  float* score = nullptr;
  uint8_t* converged = nullptr;
  GridGeometry geometry;  //!< the current grid
  int origin_gx = 0;      //!< global lattice x of the grid's cell (0, 0)
  int origin_gy = 0;      //!< global lattice y of the grid's cell (0, 0)
};

//! One cell's state as exported (or imported when a map is loaded).
struct FusedCell {
  int32_t gx = 0, gy = 0;
  float weight = 0.0f;
  float score = 1.0f;
  int16_t cls = -1;
  uint8_t converged = 0;
  //! Convergence-checkpoint state (ConvergenceTest::kCheckpoint): the score at the last
  //! checkpoint that saw the cell updated (NaN: none yet) and whether it was updated since.
  //! cell() always fills them; addCell() takes them only with has_checkpoint_state, else the
  //! cell's reference is its score and it is not pending (maps saved without this state).
  bool has_checkpoint_state = false;
  float checkpoint_ref = std::numeric_limits<float>::quiet_NaN();
  uint8_t checkpoint_pending = 0;
};

//! Sparse store of fused features with the incremental score and convergence update.
class FeatureStore {
 public:
  //! `head_weight` is M x N row-major and `head_bias` M values: g(x) = W x + b.
  FeatureStore(const FusionConfig& config, const float* head_weight, const float* head_bias);
  ~FeatureStore();
  FeatureStore(const FeatureStore&) = delete;
  FeatureStore& operator=(const FeatureStore&) = delete;

  const FusionConfig& config() const { return config_; }

  //! Fuses K observations. `points` are K rows of `point_stride` doubles (x, y first, map frame
  //! [m]); `features` K x N (fp32, or fp16 when features_f16); `logits` K x M fp32 or null (then
  //! g is applied to the fused features of the touched cells); `weights` K values or null (1).
  //! Only touched cells of `grids` are rewritten.
  FusionStats integrate(const FusionGrids& grids, const double* points, int64_t point_stride,
                        int64_t num_points, const void* features, bool features_f16,
                        const float* logits, const float* weights);

  //! The convergence test of ConvergenceTest::kCheckpoint over the cells updated since the last
  //! checkpoint (a no-op for kEveryUpdate); converged flags of cells inside the window are
  //! written into `grids.converged`.
  CheckpointStats checkpoint(const FusionGrids& grids);

  //! Cells updated since the last checkpoint (kCheckpoint).
  int64_t pendingCheckpointCells() const;

  //! Writes slot, score and converged of every stored cell inside the window into `grids` (which
  //! the caller has reset to -1 / 1 / 0). Returns the number of stored cells inside.
  int64_t fillGrids(const FusionGrids& grids) const;

  //! Appends a cell (loading a map); the caller makes sure no two slots share a cell. Its logits
  //! are recomputed from the feature when needed. Returns its slot.
  int64_t addCell(const FusedCell& cell, const uint16_t* feature_fp16_bits);

  int64_t numCells() const { return num_cells_; }
  FusedCell cell(int64_t slot) const;
  //! The fused feature of a slot as fp32 (N values into `out`).
  void feature(int64_t slot, float* out) const;
  //! The fused feature of a slot as fp16 bit patterns (N values into `out`).
  void featureBits(int64_t slot, uint16_t* out) const;
  //! The fused logits of a slot (M values into `out`), from the cache or recomputed.
  void logits(int64_t slot, float* out) const;

  //! Bytes held: slot chunks, the logit cache and scratch buffers (not the caller's grids).
  std::size_t memoryBytes() const;
  //! Bytes of slot storage alone (chunks).
  std::size_t slotBytes() const;

  //! Normalised entropy H(softmax(l)) / ln M and argmax of M logits (exposed for tests).
  static float normalizedEntropy(const float* logits, int m, int* argmax);

 private:
  struct Chunk;
  struct Impl;
  Chunk& newSlot(int64_t* slot);
  int32_t cacheEntryFor(int64_t slot, uint64_t stamp);
  //! integrate()'s last pass for touched cell j (fusion.cpp).
  void updateCell(std::size_t j, const FusionGrids& grids, const float* logits, uint64_t stamp,
                  FusionStats& st);
  void recomputeLogits(int64_t slot, float* out) const;

  FusionConfig config_;
  std::vector<float> head_weight_;  // M x N
  std::vector<float> head_bias_;    // M
  std::vector<std::unique_ptr<Chunk>> chunks_;
  int64_t num_cells_ = 0;
  std::unique_ptr<Impl> impl_;      // logit cache and scratch
};

}  // namespace segue
