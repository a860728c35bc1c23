// One def_*_bindings per core source file, gathered by module.cpp into segue._core.
#pragma once

#include <pybind11/pybind11.h>

// Ubuntu 20.04 (ROS Noetic) ships pybind11 2.4, which names the module type py::module; 2.6
// renamed it py::module_ (keeping the old name as an alias). scripts/check_py38.sh compiles
// the bindings against 2.4.
#if PYBIND11_VERSION_MAJOR == 2 && PYBIND11_VERSION_MINOR < 6
namespace pybind11 {
using module_ = module;
}  // namespace pybind11
#endif

namespace segue::python {

void def_grid_bindings(pybind11::module_& m);       // grid_bindings.cpp
void def_view_mask_bindings(pybind11::module_& m);  // view_mask_bindings.cpp (issue 2)
void def_scoring_bindings(pybind11::module_& m);    // scoring_bindings.cpp (issue 2)
void def_fusion_bindings(pybind11::module_& m);     // fusion_bindings.cpp (issue 3)
void def_occupancy_bindings(pybind11::module_& m);  // occupancy_bindings.cpp (issue 6)
void def_raster_bindings(pybind11::module_& m);     // raster_bindings.cpp (issue 4, simulator)
void def_perception_bindings(pybind11::module_& m);  // perception_bindings.cpp (episode speed)

}  // namespace segue::python
