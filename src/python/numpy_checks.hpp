// Argument checks shared by every binding: a wrong dtype, shape, layout or value raises
// ValueError naming the argument, never a crash or a silent copy.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>
#include <initializer_list>
#include <sstream>
#include <string>
#include <vector>

#include "segue/core/grid.hpp"

namespace segue::python {

namespace py = pybind11;

//! Fails with ValueError unless `arr` is a C-contiguous array of dtype T with `ndim` dimensions;
//! each entry of `shape` that is >= 0 must match. Returns the array cast without copying.
template <typename T>
py::array_t<T, py::array::c_style> require_array(const py::handle& obj, const char* name, int ndim,
                                                 std::initializer_list<py::ssize_t> shape = {}) {
  if (!py::isinstance<py::array>(obj)) {
    throw py::value_error(std::string(name) + ": expected a numpy array, got " +
                          std::string(Py_TYPE(obj.ptr())->tp_name));  // py::type: pybind11 >= 2.6
  }
  py::array arr = py::reinterpret_borrow<py::array>(obj);
  py::dtype want = py::dtype::of<T>();
  if (!arr.dtype().is(want) && !arr.dtype().equal(want)) {
    throw py::value_error(std::string(name) + ": expected dtype " + std::string(py::str(want)) +
                          ", got " + std::string(py::str(arr.dtype())));
  }
  if (arr.ndim() != ndim) {
    throw py::value_error(std::string(name) + ": expected " + std::to_string(ndim) +
                          "-D array, got " + std::to_string(arr.ndim()) + "-D");
  }
  int d = 0;
  for (py::ssize_t s : shape) {
    if (s >= 0 && arr.shape(d) != s) {
      std::ostringstream os;
      os << name << ": expected size " << s << " along axis " << d << ", got " << arr.shape(d);
      throw py::value_error(os.str());
    }
    ++d;
  }
  if (!(arr.flags() & py::array::c_style)) {
    throw py::value_error(std::string(name) +
                          ": array must be C-contiguous (use numpy.ascontiguousarray)");
  }
  return py::reinterpret_borrow<py::array_t<T, py::array::c_style>>(arr);
}

//! Fails with ValueError when any value of a float array is NaN or infinite.
template <typename T>
void require_finite(const py::array_t<T, py::array::c_style>& arr, const char* name) {
  const T* p = arr.data();
  for (py::ssize_t i = 0; i < arr.size(); ++i) {
    if (!std::isfinite(p[i])) {
      throw py::value_error(std::string(name) + ": contains NaN or Inf at flat index " +
                            std::to_string(i));
    }
  }
}

//! A 2-D array's shape must agree with a grid geometry (height rows, width columns).
inline void require_grid_shape(const py::array& arr, const GridGeometry& g, const char* name) {
  if (arr.ndim() != 2 || arr.shape(0) != g.height || arr.shape(1) != g.width) {
    std::ostringstream os;
    os << name << ": expected shape (" << g.height << ", " << g.width << ") to match the grid";
    throw py::value_error(os.str());
  }
}

}  // namespace segue::python
