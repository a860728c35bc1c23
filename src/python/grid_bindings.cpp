#include <pybind11/pybind11.h>

#include <cstring>

#include "bindings.hpp"
#include "numpy_checks.hpp"
#include "segue/core/grid.hpp"

namespace segue::python {

namespace py = pybind11;

void def_grid_bindings(py::module_& m) {
  py::class_<GridGeometry>(m, "GridGeometry",
                           "Placement of a 2D grid in the map frame, nav_msgs/OccupancyGrid "
                           "conventions: row-major, row 0 at the lowest y, origin at the lower-left "
                           "corner of cell (0, 0).")
      .def(py::init([](int width, int height, double resolution_m, double origin_x_m,
                       double origin_y_m) {
             GridGeometry g{width, height, resolution_m, origin_x_m, origin_y_m};
             try {
               g.checkValid();
             } catch (const std::invalid_argument& e) {
               throw py::value_error(e.what());
             }
             return g;
           }),
           py::arg("width"), py::arg("height"), py::arg("resolution_m"), py::arg("origin_x_m") = 0.0,
           py::arg("origin_y_m") = 0.0, "Make a geometry; ValueError on a bad field.")
      .def_readonly("width", &GridGeometry::width, "Cells along x.")
      .def_readonly("height", &GridGeometry::height, "Cells along y.")
      .def_readonly("resolution_m", &GridGeometry::resolution_m, "Cell edge [m].")
      .def_readonly("origin_x_m", &GridGeometry::origin_x_m, "x of cell (0, 0)'s lower-left corner [m].")
      .def_readonly("origin_y_m", &GridGeometry::origin_y_m, "y of cell (0, 0)'s lower-left corner [m].")
      .def("__repr__", [](const GridGeometry& g) {
        return "GridGeometry(width=" + std::to_string(g.width) + ", height=" + std::to_string(g.height) +
               ", resolution_m=" + std::to_string(g.resolution_m) + ", origin_x_m=" +
               std::to_string(g.origin_x_m) + ", origin_y_m=" + std::to_string(g.origin_y_m) + ")";
      });

  m.def(
      "seal_wall_gaps",
      [](const py::handle& occupancy, int occupied_threshold) {
        auto occ = require_array<int8_t>(occupancy, "occupancy", 2);
        OccupancyConvention conv;
        conv.occupied_threshold = occupied_threshold;
        try {
          conv.checkValid();
        } catch (const std::invalid_argument& e) {
          throw py::value_error(e.what());
        }
        const GridGeometry g{static_cast<int>(occ.shape(1)), static_cast<int>(occ.shape(0)), 1.0, 0.0, 0.0};
        py::array_t<int8_t> out({occ.shape(0), occ.shape(1)});
        {
          py::gil_scoped_release release;
          const std::vector<int8_t> sealed = sealWallGaps(OccupancyView(occ.data(), g), conv);
          std::memcpy(out.mutable_data(), sealed.data(), sealed.size());
        }
        return out;
      },
      py::arg("occupancy"), py::arg("occupied_threshold") = 65,
      "segue::sealWallGaps: a copy of int8 (H, W) occupancy in which every unknown cell with an "
      "occupied 8-neighbour is occupied (100). ValueError on a bad array or threshold.");
}

}  // namespace segue::python
