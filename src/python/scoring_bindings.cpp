#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "bindings.hpp"
#include "numpy_checks.hpp"
#include "segue/core/pose_scorer.hpp"

namespace segue::python {

namespace py = pybind11;

namespace {

struct GridArgs {
  py::array_t<int8_t, py::array::c_style> occupancy;
  py::array_t<float, py::array::c_style> score;
  py::array_t<uint8_t, py::array::c_style> converged;
};

GridArgs check_grids(const py::handle& occupancy, const GridGeometry& geometry,
                     const py::handle& score_grid, const py::handle& converged) {
  GridArgs a{require_array<int8_t>(occupancy, "occupancy", 2),
             require_array<float>(score_grid, "score_grid", 2),
             require_array<uint8_t>(converged, "converged", 2)};
  require_grid_shape(a.occupancy, geometry, "occupancy");
  require_grid_shape(a.score, geometry, "score_grid");
  require_grid_shape(a.converged, geometry, "converged");
  return a;
}

}  // namespace

void def_scoring_bindings(py::module_& m) {
  py::class_<PoseScorerConfig>(m, "PoseScorerConfig",
                               "Pose scoring settings (C++ twin of segue.core.PoseScorerConfig).")
      .def(py::init([](const ViewMaskConfig& view, int min_visible_cells, int num_threads, bool interval_sums) {
             PoseScorerConfig c;
             c.view = view;
             c.min_visible_cells = min_visible_cells;
             c.num_threads = num_threads;
             c.interval_sums = interval_sums;
             c.checkValid();
             return c;
           }),
           py::arg("view"), py::arg("min_visible_cells"), py::arg("num_threads"),
           py::arg("interval_sums") = true,
           "Make a config; ValueError naming the field when one is out of range.")
      .def_readonly("interval_sums", &PoseScorerConfig::interval_sums,
                    "True: score() sums visible cells by runs (prefix sums, the fast path); False: "
                    "cell by cell (the reference path). Same results either way.")
      .def_readonly("view", &PoseScorerConfig::view, "The ViewMaskConfig poses see with.")
      .def_readonly("min_visible_cells", &PoseScorerConfig::min_visible_cells,
                    "Poses seeing fewer visible non-converged cells score 0 [cells].")
      .def_readonly("num_threads", &PoseScorerConfig::num_threads,
                    "OpenMP threads over poses; 0 for all cores.");

  py::class_<PoseScorer>(m, "PoseScorer",
                         "Scores poses by the mean score of the visible non-converged cells. "
                         "Keeps the precomputed ray fan and grid offsets between calls.")
      .def(py::init<const PoseScorerConfig&>(), py::arg("config"),
           "A scorer for one config; ValueError on a bad config.")
      .def_property_readonly("threads", &PoseScorer::threads, "Threads the next call uses.")
      .def(
          "score",
          [](const PoseScorer& self, const py::handle& occupancy, const GridGeometry& geometry,
             const py::handle& score_grid, const py::handle& converged, const py::handle& poses) {
            GridArgs a = check_grids(occupancy, geometry, score_grid, converged);
            auto p = require_array<double>(poses, "poses", 2, {-1, 3});
            require_finite(p, "poses");
            const py::ssize_t k = p.shape(0);
            py::array_t<float> mean(k), total(k);
            py::array_t<int32_t> count(k);
            ScoreOutputs out{mean.mutable_data(), count.mutable_data(), total.mutable_data()};
            {
              py::gil_scoped_release release;
              self.score(OccupancyView(a.occupancy.data(), geometry),
                         GridView<const float>(a.score.data(), geometry),
                         GridView<const uint8_t>(a.converged.data(), geometry), p.data(),
                         static_cast<std::size_t>(k), out);
            }
            return py::make_tuple(mean, count, total);
          },
          py::arg("occupancy"), py::arg("geometry"), py::arg("score_grid"), py::arg("converged"),
          py::arg("poses"),
          "Scores K poses: returns (mean float32 (K,), count int32 (K,), total float32 (K,)).\n\n"
          "occupancy int8 (H, W), score_grid float32 (H, W) in [0, 1], converged uint8 (H, W) "
          "(nonzero: converged), all C-contiguous on `geometry`; poses float64 (K, 3) rows (x [m], "
          "y [m], yaw [rad]). ValueError naming the argument on a wrong dtype, shape, layout, a "
          "non-finite pose or a score outside [0, 1]. Runs without the GIL, over OpenMP threads.")
      .def(
          "score_headings",
          [](const PoseScorer& self, const py::handle& occupancy, const GridGeometry& geometry,
             const py::handle& score_grid, const py::handle& converged, const py::handle& positions,
             const py::handle& yaws) {
            GridArgs a = check_grids(occupancy, geometry, score_grid, converged);
            auto p = require_array<double>(positions, "positions", 2, {-1, 2});
            require_finite(p, "positions");
            auto y = require_array<double>(yaws, "yaws", 1);
            require_finite(y, "yaws");
            const py::ssize_t k = p.shape(0), h = y.shape(0);
            py::array_t<float> mean({k, h}), total({k, h});
            py::array_t<int32_t> count({k, h});
            ScoreOutputs out{mean.mutable_data(), count.mutable_data(), total.mutable_data()};
            {
              py::gil_scoped_release release;
              self.scoreHeadings(OccupancyView(a.occupancy.data(), geometry),
                                 GridView<const float>(a.score.data(), geometry),
                                 GridView<const uint8_t>(a.converged.data(), geometry), p.data(),
                                 static_cast<std::size_t>(k), y.data(), static_cast<std::size_t>(h),
                                 out);
            }
            return py::make_tuple(mean, count, total);
          },
          py::arg("occupancy"), py::arg("geometry"), py::arg("score_grid"), py::arg("converged"),
          py::arg("positions"), py::arg("yaws"),
          "Scores every yaw at every position from one 360-degree traversal per position: returns "
          "(mean float32 (K, Hd), count int32 (K, Hd), total float32 (K, Hd)), equal to score() "
          "of the poses (x, y, yaw). positions float64 (K, 2) [m], yaws float64 (Hd,) [rad]; the "
          "grids as in score(). ValueError naming the argument on bad input.");
}

}  // namespace segue::python
