#include <pybind11/pybind11.h>

#include "bindings.hpp"
#include "segue/core/version.hpp"

PYBIND11_MODULE(_core, m) {
  m.doc() =
      "segue._core: the C++ core of segue (view masks, pose scoring, feature fusion, occupancy "
      "mapping). Use it through the Python facade in segue.core, which documents every call.";
  m.attr("__version__") = segue::version();
  segue::python::def_grid_bindings(m);
  segue::python::def_view_mask_bindings(m);
  segue::python::def_scoring_bindings(m);
  segue::python::def_fusion_bindings(m);
  segue::python::def_occupancy_bindings(m);
  segue::python::def_raster_bindings(m);
  segue::python::def_perception_bindings(m);
}
