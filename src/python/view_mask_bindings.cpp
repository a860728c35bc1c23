#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <string>
#include <vector>

#include "bindings.hpp"
#include "numpy_checks.hpp"
#include "segue/core/ray_fan.hpp"
#include "segue/core/view_mask.hpp"

namespace segue::python {

namespace py = pybind11;

namespace {

//! (x, y, yaw) from a Python sequence of three finite numbers; ValueError naming `name`.
Pose2D pose_from_python(const py::handle& obj, const char* name) {
  std::vector<double> v;
  try {
    v = obj.cast<std::vector<double>>();
  } catch (const py::cast_error&) {
    throw py::value_error(std::string(name) + ": expected a sequence (x, y, yaw) of numbers");
  }
  if (v.size() != 3) {
    throw py::value_error(std::string(name) + ": expected 3 values (x, y, yaw), got " +
                          std::to_string(v.size()));
  }
  for (double x : v) {
    if (!std::isfinite(x)) throw py::value_error(std::string(name) + ": contains NaN or Inf");
  }
  return {v[0], v[1], v[2]};
}

}  // namespace

void def_view_mask_bindings(py::module_& m) {
  py::class_<ViewMaskConfig>(m, "ViewMaskConfig",
                             "What a camera sees (C++ twin of segue.core.ViewMaskConfig; build it "
                             "through the facade).")
      .def(py::init([](double hfov_rad, double min_range_m, double max_range_m,
                       bool unknown_is_transparent, int occupied_threshold) {
             ViewMaskConfig c;
             c.hfov_rad = hfov_rad;
             c.min_range_m = min_range_m;
             c.max_range_m = max_range_m;
             c.unknown_is_transparent = unknown_is_transparent;
             c.occupied_threshold = occupied_threshold;
             c.checkValid();  // std::invalid_argument -> ValueError naming the field
             return c;
           }),
           py::arg("hfov_rad"), py::arg("min_range_m"), py::arg("max_range_m"),
           py::arg("unknown_is_transparent"), py::arg("occupied_threshold"),
           "Make a config; ValueError naming the field when one is out of range.")
      .def_readonly("hfov_rad", &ViewMaskConfig::hfov_rad, "Horizontal field of view, (0, 2*pi] [rad].")
      .def_readonly("min_range_m", &ViewMaskConfig::min_range_m, "Nearer cells are not visible [m].")
      .def_readonly("max_range_m", &ViewMaskConfig::max_range_m, "Farther cells are not visible [m].")
      .def_readonly("unknown_is_transparent", &ViewMaskConfig::unknown_is_transparent,
                    "Whether unknown cells let rays through.")
      .def_readonly("occupied_threshold", &ViewMaskConfig::occupied_threshold,
                    "Occupancy values >= this (and <= 100) block rays.");

  m.def(
      "view_mask",
      [](const py::handle& occupancy, const GridGeometry& geometry, const py::handle& pose,
         const ViewMaskConfig& config) {
        auto occ = require_array<int8_t>(occupancy, "occupancy", 2);
        require_grid_shape(occ, geometry, "occupancy");
        const Pose2D p = pose_from_python(pose, "pose");
        py::array_t<bool> mask({static_cast<py::ssize_t>(geometry.height),
                                static_cast<py::ssize_t>(geometry.width)});
        auto* out = reinterpret_cast<uint8_t*>(mask.mutable_data());
        {
          py::gil_scoped_release release;
          computeViewMask(OccupancyView(occ.data(), geometry), p, config, out);
        }
        return mask;
      },
      py::arg("occupancy"), py::arg("geometry"), py::arg("pose"), py::arg("config"),
      "View mask of one pose: bool (H, W), True where the cell is visible.\n\n"
      "occupancy: int8 (H, W) C-contiguous, nav_msgs/OccupancyGrid values; geometry: its "
      "GridGeometry; pose: (x [m], y [m], yaw [rad]) in the map frame; config: ViewMaskConfig. "
      "ValueError naming the argument on a wrong dtype, shape, layout or a non-finite pose.");

  m.def(
      "ray_fan_info",
      [](double max_range_cells, double min_range_cells) {
        const auto fan = RayFan::cached(max_range_cells, min_range_cells);
        py::dict d;
        d["num_ranks"] = fan->numRanks();
        d["num_cells"] = fan->numCells();
        d["num_owned"] = fan->numOwned();
        d["reach_cells"] = fan->reachCells();
        return d;
      },
      py::arg("max_range_cells"), py::arg("min_range_cells") = 0.0,
      "Facts about the precomputed visibility sweep for a range in cells: num_ranks (distinct "
      "bearings of the cells in range), num_cells (cells a 360-degree sweep may read, those up to "
      "one cell past the range included), num_owned (cells covered, the origin excluded) and "
      "reach_cells (largest |dx| or |dy|).");
}

}  // namespace segue::python
