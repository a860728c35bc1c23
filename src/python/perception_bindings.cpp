// Bindings of segue/core/perception_kernels.hpp (patch sampling, the simulated view quality).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "bindings.hpp"
#include "numpy_checks.hpp"
#include "segue/core/perception_kernels.hpp"

namespace segue::python {

namespace py = pybind11;

void def_perception_bindings(py::module_& m) {
  m.def(
      "bilinear_gather",
      [](py::object table_obj, py::object index_obj, py::object weights_obj) {
        auto table = require_array<float>(table_obj, "table", 2);
        auto index = require_array<int64_t>(index_obj, "index", 2, {-1, 4});
        const py::ssize_t k = index.shape(0);
        auto weights = require_array<float>(weights_obj, "weights", 2, {k, 4});
        const py::ssize_t rows = table.shape(0), dim = table.shape(1);
        py::array_t<float> out(std::vector<py::ssize_t>{k, dim});
        const float* t = table.data();
        const int64_t* ix = index.data();
        const float* w = weights.data();
        float* o = out.mutable_data();
        {
          py::gil_scoped_release release;
          bilinearGather(t, rows, dim, ix, w, k, o);
        }
        return out;
      },
      py::arg("table"), py::arg("index"), py::arg("weights"),
      "Bilinear sampling: out[k] = sum_c weights[k, c] * table[index[k, c]]. table float32 "
      "(rows, dim), index int64 (K, 4), weights float32 (K, 4); returns float32 (K, dim). An "
      "index outside the table raises IndexError.");
  m.def(
      "simulated_view_quality",
      [](py::object depth_obj, py::object rays_obj, float distance_half_m, float angle_exponent,
         bool scalar_reference) {
        auto depth = require_array<float>(depth_obj, "depth", 2);
        const py::ssize_t h = depth.shape(0), w = depth.shape(1);
        auto rays = require_array<float>(rays_obj, "rays", 3, {h, w, 3});
        if (!(distance_half_m > 0.0f)) throw py::value_error("distance_half_m must be > 0");
        if (!(angle_exponent >= 0.0f)) throw py::value_error("angle_exponent must be >= 0");
        py::array_t<float> out(std::vector<py::ssize_t>{h, w});
        const float* d = depth.data();
        const float* r = rays.data();
        float* o = out.mutable_data();
        {
          py::gil_scoped_release release;
          (scalar_reference ? simulatedViewQualityReference : simulatedViewQuality)(
              d, r, static_cast<int>(h), static_cast<int>(w), distance_half_m, angle_exponent, o);
        }
        return out;
      },
      py::arg("depth"), py::arg("rays"), py::arg("distance_half_m"), py::arg("angle_exponent"),
      py::arg("scalar_reference") = false,
      "The simulated extractor's distance x incidence view quality per pixel: depth float32 "
      "(H, W) [m] (NaN = none), rays float32 (H, W, 3) unit-z pixel rays; returns float32 (H, W), "
      "0 without depth (see segue.perception.simulated.SimulatedExtractor.view_quality). "
      "scalar_reference: the first pixel-by-pixel formulation (the same bits, for tests).");
  m.def(
      "patch_minimum",
      [](py::object index_obj, py::object values_obj, py::ssize_t size) {
        auto index = require_array<int64_t>(index_obj, "index", 1);
        auto values = require_array<double>(values_obj, "values", 1, {index.shape(0)});
        if (size < 0) throw py::value_error("size must be >= 0");
        py::array_t<double> out(std::vector<py::ssize_t>{size});
        const int64_t* ix = index.data();
        const double* v = values.data();
        double* o = out.mutable_data();
        {
          py::gil_scoped_release release;
          patchMinimum(ix, v, index.shape(0), size, o);
        }
        return out;
      },
      py::arg("index"), py::arg("values"), py::arg("size"),
      "out[p] = min of values[k] with index[k] == p, inf where none: np.minimum.at on an "
      "inf-filled float64 array of size, the same bits. index int64 (K,), values float64 (K,); "
      "an index outside [0, size) raises IndexError.");
  m.def(
      "simulated_patch_sums",
      [](py::object labels_obj, py::object quality_obj, py::object depth_obj, int stride,
         int num_classes) {
        auto labels = require_array<uint16_t>(labels_obj, "labels", 2);
        const py::ssize_t h = labels.shape(0), w = labels.shape(1);
        auto quality = require_array<float>(quality_obj, "quality", 2, {h, w});
        auto depth = require_array<float>(depth_obj, "depth", 2, {h, w});
        if (stride < 1) throw py::value_error("stride must be >= 1");
        if (num_classes < 1) throw py::value_error("num_classes must be >= 1");
        const py::ssize_t patches = ((h + stride - 1) / stride) * ((w + stride - 1) / stride);
        py::array_t<double> sums(std::vector<py::ssize_t>{patches, num_classes + 1});
        py::array_t<int64_t> count(std::vector<py::ssize_t>{patches});
        py::array_t<double> dsum(std::vector<py::ssize_t>{patches});
        double* s = sums.mutable_data();
        int64_t* c = count.mutable_data();
        double* ds = dsum.mutable_data();
        std::fill(s, s + patches * (num_classes + 1), 0.0);
        std::fill(c, c + patches, int64_t{0});
        std::fill(ds, ds + patches, 0.0);
        const uint16_t* l = labels.data();
        const float* q = quality.data();
        const float* d = depth.data();
        {
          py::gil_scoped_release release;
          simulatedPatchSums(l, q, d, static_cast<int>(h), static_cast<int>(w), stride,
                             num_classes, s, c, ds);
        }
        return py::make_tuple(sums, count, dsum);
      },
      py::arg("labels"), py::arg("quality"), py::arg("depth"), py::arg("stride"),
      py::arg("num_classes"),
      "The simulated extractor's per-patch sums in one pass (stride x stride patches, "
      "row-major): (class_sums float64 (P, num_classes + 1): quality per patch and label, "
      "labels above num_classes as 0; depth_count int64 (P,) and depth_sums float64 (P,) over "
      "the pixels with finite depth > 0 and quality > 0). labels uint16 (H, W), quality and "
      "depth float32 (H, W). The same bits as numpy's bincount.");
}

}  // namespace segue::python
