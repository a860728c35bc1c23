// Grid traversal of a 2D segment (Amanatides & Woo), with the per-cell action as a parameter
// (as costmap_2d's raytraceLine<ActionType>): the occupancy mapper clears cells with it; other
// users (view masks, gains, metrics) can pass their own action.
#pragma once

#include <cmath>
#include <cstdlib>
#include <limits>

namespace segue {

//! Visits, in order, every cell that the segment from (x0, y0) to (x1, y1) crosses, in
//! continuous cell coordinates (cell (i, j) spans [i, i+1) x [j, j+1); see
//! GridGeometry::toCellX). The cells form a 4-connected chain from the start cell to the end
//! cell; the end cell is visited only when `include_end` (so a segment inside one cell visits
//! nothing without it). `action(int cx, int cy)` is called once per cell; bounds are the caller's
//! business. At an exact corner crossing the step in x comes first.
//! The stepping of walkLine2D, for walks that also need where the segment crosses the cells
//! (the occupancy mapper's 3D walk through voxel columns): the current cell, the number of
//! steps to the end cell, the segment parameter t in [0, 1] where it leaves the current cell,
//! and step() to the next cell.
class GridWalk2D {
 public:
  GridWalk2D(double x0, double y0, double x1, double y1)
      : cx_(static_cast<int>(std::floor(x0))),
        cy_(static_cast<int>(std::floor(y0))),
        ex_(static_cast<int>(std::floor(x1))),
        ey_(static_cast<int>(std::floor(y1))) {
    const double dx = x1 - x0;
    const double dy = y1 - y0;
    constexpr double kInf = std::numeric_limits<double>::infinity();
    step_x_ = dx > 0.0 ? 1 : -1;
    step_y_ = dy > 0.0 ? 1 : -1;
    t_delta_x_ = dx != 0.0 ? std::abs(1.0 / dx) : kInf;
    t_delta_y_ = dy != 0.0 ? std::abs(1.0 / dy) : kInf;
    t_max_x_ = dx > 0.0 ? (cx_ + 1 - x0) * t_delta_x_ : (dx < 0.0 ? (x0 - cx_) * t_delta_x_ : kInf);
    t_max_y_ = dy > 0.0 ? (cy_ + 1 - y0) * t_delta_y_ : (dy < 0.0 ? (y0 - cy_) * t_delta_y_ : kInf);
    // Exactly |ex - cx| + |ey - cy| steps reach the end cell; once one axis has arrived, only the
    // other one moves, so rounding in t_max can never walk past the end.
    steps_ = std::abs(ex_ - cx_) + std::abs(ey_ - cy_);
  }

  int cx() const { return cx_; }
  int cy() const { return cy_; }
  //! Steps from the start cell to the end cell.
  int steps() const { return steps_; }
  //! Where the segment leaves the current cell (the end cell: past 1).
  double exitT() const { return alongX() ? t_max_x_ : t_max_y_; }
  //! exitT() then step() (one test of the axis): where the segment leaves the current cell.
  double exitAndStep() {
    if (alongX()) {
      const double t = t_max_x_;
      cx_ += step_x_;
      t_max_x_ += t_delta_x_;
      return t;
    }
    const double t = t_max_y_;
    cy_ += step_y_;
    t_max_y_ += t_delta_y_;
    return t;
  }
  //! Moves to the next cell. At an exact corner crossing the step in x comes first.
  void step() {
    if (alongX()) {
      cx_ += step_x_;
      t_max_x_ += t_delta_x_;
    } else {
      cy_ += step_y_;
      t_max_y_ += t_delta_y_;
    }
  }

 private:
  bool alongX() const { return cy_ == ey_ || (cx_ != ex_ && t_max_x_ <= t_max_y_); }

  int cx_, cy_, ex_, ey_, step_x_ = 1, step_y_ = 1, steps_ = 0;
  double t_delta_x_ = 0.0, t_delta_y_ = 0.0, t_max_x_ = 0.0, t_max_y_ = 0.0;
};

template <typename Action>
inline void walkLine2D(double x0, double y0, double x1, double y1, bool include_end,
                       Action&& action) {
  GridWalk2D walk(x0, y0, x1, y1);
  for (int i = 0; i < walk.steps(); ++i) {
    action(walk.cx(), walk.cy());
    walk.step();
  }
  if (include_end) action(walk.cx(), walk.cy());
}

}  // namespace segue
