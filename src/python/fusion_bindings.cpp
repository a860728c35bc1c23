// Bindings of segue/core/fusion.hpp: the sparse feature store behind segue.mapping.SemanticMap.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "bindings.hpp"
#include "numpy_checks.hpp"
#include "segue/core/fusion.hpp"

namespace segue::python {

namespace py = pybind11;

namespace {

py::dtype float16_dtype() { return py::dtype("float16"); }

//! A new 1-D array of k values (the `array_t(count)` constructor gives zero strides in some
//! pybind11 versions, so the shape is spelled out).
template <typename T>
py::array_t<T> vector_array(py::ssize_t k) {
  return py::array_t<T>(std::vector<py::ssize_t>{k});
}

bool is_float16(const py::array& a) { return a.dtype().equal(float16_dtype()); }

//! A C-contiguous float16 array of `ndim` dimensions, viewed as uint16 bit patterns.
py::array require_float16(const py::handle& obj, const char* name, int ndim,
                          std::initializer_list<py::ssize_t> shape = {}) {
  if (!py::isinstance<py::array>(obj))
    throw py::value_error(std::string(name) + ": expected a numpy array");
  py::array arr = py::reinterpret_borrow<py::array>(obj);
  if (!is_float16(arr))
    throw py::value_error(std::string(name) + ": expected dtype float16, got " +
                          std::string(py::str(arr.dtype())));
  if (arr.ndim() != ndim)
    throw py::value_error(std::string(name) + ": expected " + std::to_string(ndim) + "-D array");
  int d = 0;
  for (py::ssize_t s : shape) {
    if (s >= 0 && arr.shape(d) != s)
      throw py::value_error(std::string(name) + ": expected size " + std::to_string(s) +
                            " along axis " + std::to_string(d) + ", got " +
                            std::to_string(arr.shape(d)));
    ++d;
  }
  if (!(arr.flags() & py::array::c_style))
    throw py::value_error(std::string(name) + ": array must be C-contiguous");
  return arr;
}

void require_writeable(const py::array& a, const char* name) {
  if (!a.writeable()) throw py::value_error(std::string(name) + ": array must be writeable");
}

FusionGrids make_grids(py::object slot_obj, py::object score_obj, py::object conv_obj,
                       const GridGeometry& geometry, int origin_gx, int origin_gy,
                       py::array_t<int32_t, py::array::c_style>& slot,
                       py::array_t<float, py::array::c_style>& score,
                       py::array_t<uint8_t, py::array::c_style>& conv) {
  slot = require_array<int32_t>(slot_obj, "slot_grid", 2);
  score = require_array<float>(score_obj, "score_grid", 2);
  conv = require_array<uint8_t>(conv_obj, "converged_grid", 2);
  require_grid_shape(slot, geometry, "slot_grid");
  require_grid_shape(score, geometry, "score_grid");
  require_grid_shape(conv, geometry, "converged_grid");
  require_writeable(slot, "slot_grid");
  require_writeable(score, "score_grid");
  require_writeable(conv, "converged_grid");
  FusionGrids g;
  g.slot = slot.mutable_data();
  g.score = score.mutable_data();
  g.converged = conv.mutable_data();
  g.geometry = geometry;
  g.origin_gx = origin_gx;
  g.origin_gy = origin_gy;
  return g;
}

py::dict stats_to_dict(const FusionStats& s) {
  py::dict d;
  d["points_in"] = s.points_in;
  d["points_fused"] = s.points_fused;
  d["dropped_nonfinite_point"] = s.dropped_nonfinite_point;
  d["dropped_outside_map"] = s.dropped_outside_map;
  d["dropped_bad_weight"] = s.dropped_bad_weight;
  d["dropped_nonfinite_feature"] = s.dropped_nonfinite_feature;
  d["cells_touched"] = s.cells_touched;
  d["cells_new"] = s.cells_new;
  d["cells_converged"] = s.cells_converged;
  d["logit_cache_misses"] = s.logit_cache_misses;
  return d;
}

std::vector<int64_t> check_slots(const FeatureStore& s, py::object slots_obj,
                                 py::array_t<int64_t, py::array::c_style>& slots) {
  slots = require_array<int64_t>(slots_obj, "slots", 1);
  std::vector<int64_t> v(slots.data(), slots.data() + slots.size());
  for (int64_t x : v)
    if (x < 0 || x >= s.numCells())
      throw py::value_error("slots: slot " + std::to_string(x) + " out of range [0, " +
                            std::to_string(s.numCells()) + ")");
  return v;
}

}  // namespace

void def_fusion_bindings(py::module_& m) {
  py::class_<FeatureStore>(
      m, "FeatureStore",
      "Sparse store of fused per-cell features (fp16, accumulated in fp32) with the incremental "
      "score s = H(softmax(W x + b)) / ln M, argmax class and ratio convergence test. Cells are "
      "addressed in a global lattice; the caller's dense slot/score/converged grids cover a "
      "window of it at (origin_gx, origin_gy). Use it through segue.mapping.SemanticMap.")
      .def(py::init([](int feature_dim, int num_classes, py::object weight_obj, py::object bias_obj,
                       double convergence_ratio, int chunk_cells, int logit_cache_cells,
                       const std::string& convergence_test) {
             FusionConfig c;
             c.feature_dim = feature_dim;
             c.num_classes = num_classes;
             c.convergence_ratio = convergence_ratio;
             if (convergence_test == "update") {
               c.convergence_test = ConvergenceTest::kEveryUpdate;
             } else if (convergence_test == "checkpoint") {
               c.convergence_test = ConvergenceTest::kCheckpoint;
             } else {
               throw py::value_error("convergence_test must be 'update' or 'checkpoint', got '" +
                                     convergence_test + "'");
             }
             c.chunk_cells = chunk_cells;
             c.logit_cache_cells = logit_cache_cells;
             try {
               c.checkValid();
             } catch (const std::invalid_argument& e) {
               throw py::value_error(e.what());
             }
             auto w = require_array<float>(weight_obj, "head_weight", 2, {num_classes, feature_dim});
             auto b = require_array<float>(bias_obj, "head_bias", 1, {num_classes});
             try {
               return new FeatureStore(c, w.data(), b.data());
             } catch (const std::invalid_argument& e) {
               throw py::value_error(e.what());
             }
           }),
           py::arg("feature_dim"), py::arg("num_classes"), py::arg("head_weight"),
           py::arg("head_bias"), py::arg("convergence_ratio") = 1.1, py::arg("chunk_cells") = 4096,
           py::arg("logit_cache_cells") = 16384, py::arg("convergence_test") = "update",
           "Make a store for N-dim features and an M-class head (weight float32 (M, N), bias "
           "float32 (M,)). convergence_test: 'update' (the ratio test on every integrate call) or "
           "'checkpoint' (at checkpoint() calls, across distinct viewpoints).")
      .def(
          "checkpoint",
          [](FeatureStore& s, py::object slot_obj, py::object score_obj, py::object conv_obj,
             const GridGeometry& geometry, int origin_gx, int origin_gy) {
            py::array_t<int32_t, py::array::c_style> slot;
            py::array_t<float, py::array::c_style> score;
            py::array_t<uint8_t, py::array::c_style> conv;
            FusionGrids grids = make_grids(slot_obj, score_obj, conv_obj, geometry, origin_gx,
                                           origin_gy, slot, score, conv);
            CheckpointStats st;
            {
              py::gil_scoped_release release;
              st = s.checkpoint(grids);
            }
            py::dict d;
            d["cells_tested"] = st.cells_tested;
            d["cells_converged"] = st.cells_converged;
            d["cells_registered"] = st.cells_registered;
            return d;
          },
          py::arg("slot_grid"), py::arg("score_grid"), py::arg("converged_grid"),
          py::arg("geometry"), py::arg("origin_gx"), py::arg("origin_gy"),
          "The checkpoint convergence test over the cells updated since the last checkpoint "
          "(no-op with convergence_test='update'); writes newly converged cells into the uint8 "
          "converged grid; returns cells_tested, cells_converged, cells_registered.")
      .def_property_readonly("pending_checkpoint_cells", &FeatureStore::pendingCheckpointCells,
                             "Cells updated since the last checkpoint.")
      .def(
          "integrate",
          [](FeatureStore& s, py::object slot_obj, py::object score_obj, py::object conv_obj,
             const GridGeometry& geometry, int origin_gx, int origin_gy, py::object points_obj,
             py::object features_obj, py::object logits_obj, py::object weights_obj) {
            py::array_t<int32_t, py::array::c_style> slot;
            py::array_t<float, py::array::c_style> score;
            py::array_t<uint8_t, py::array::c_style> conv;
            FusionGrids grids = make_grids(slot_obj, score_obj, conv_obj, geometry, origin_gx,
                                           origin_gy, slot, score, conv);
            auto points = require_array<double>(points_obj, "points", 2);
            if (points.shape(1) < 2) throw py::value_error("points: need at least 2 columns (x, y)");
            const py::ssize_t k = points.shape(0);
            const int n = s.config().feature_dim, mcls = s.config().num_classes;
            py::array features;
            bool f16 = false;
            if (py::isinstance<py::array>(features_obj) &&
                is_float16(py::reinterpret_borrow<py::array>(features_obj))) {
              features = require_float16(features_obj, "features", 2, {k, n});
              f16 = true;
            } else {
              features = require_array<float>(features_obj, "features", 2, {k, n});
            }
            py::array_t<float, py::array::c_style> logits, weights;
            if (!logits_obj.is_none()) logits = require_array<float>(logits_obj, "logits", 2, {k, mcls});
            if (!weights_obj.is_none()) weights = require_array<float>(weights_obj, "weights", 1, {k});
            FusionStats st;
            {
              py::gil_scoped_release release;
              st = s.integrate(grids, points.data(), points.shape(1), k, features.data(), f16,
                               logits_obj.is_none() ? nullptr : logits.data(),
                               weights_obj.is_none() ? nullptr : weights.data());
            }
            return stats_to_dict(st);
          },
          py::arg("slot_grid"), py::arg("score_grid"), py::arg("converged_grid"),
          py::arg("geometry"), py::arg("origin_gx"), py::arg("origin_gy"), py::arg("points"),
          py::arg("features"), py::arg("logits") = py::none(), py::arg("weights") = py::none(),
          "Fuse K observations: points float64 (K, >=2) map frame [m]; features float32 or "
          "float16 (K, N); logits float32 (K, M) or None (then the head is applied to the fused "
          "features); weights float32 (K,) or None. Updates the touched cells of the int32 slot, "
          "float32 score and uint8 converged grids in place; returns the drop and update counts.")
      .def(
          "fill_grids",
          [](const FeatureStore& s, py::object slot_obj, py::object score_obj, py::object conv_obj,
             const GridGeometry& geometry, int origin_gx, int origin_gy) {
            py::array_t<int32_t, py::array::c_style> slot;
            py::array_t<float, py::array::c_style> score;
            py::array_t<uint8_t, py::array::c_style> conv;
            FusionGrids grids = make_grids(slot_obj, score_obj, conv_obj, geometry, origin_gx,
                                           origin_gy, slot, score, conv);
            return s.fillGrids(grids);
          },
          py::arg("slot_grid"), py::arg("score_grid"), py::arg("converged_grid"),
          py::arg("geometry"), py::arg("origin_gx"), py::arg("origin_gy"),
          "Write slot, score and converged of every stored cell inside the window into grids the "
          "caller reset to -1 / 1 / 0; returns how many stored cells lie inside.")
      .def(
          "add_cells",
          [](FeatureStore& s, py::object gx_obj, py::object gy_obj, py::object w_obj,
             py::object score_obj, py::object cls_obj, py::object conv_obj, py::object feat_obj,
             py::object ref_obj, py::object pending_obj) {
            auto gx = require_array<int32_t>(gx_obj, "gx", 1);
            const py::ssize_t k = gx.shape(0);
            auto gy = require_array<int32_t>(gy_obj, "gy", 1, {k});
            auto w = require_array<float>(w_obj, "weight", 1, {k});
            auto sc = require_array<float>(score_obj, "score", 1, {k});
            auto cls = require_array<int16_t>(cls_obj, "classes", 1, {k});
            auto cv = require_array<uint8_t>(conv_obj, "converged", 1, {k});
            if (ref_obj.is_none() != pending_obj.is_none())
              throw py::value_error("checkpoint_ref and checkpoint_pending come together (or neither)");
            const bool with_state = !ref_obj.is_none();
            py::array_t<float, py::array::c_style> ref;
            py::array_t<uint8_t, py::array::c_style> pending;
            if (with_state) {
              ref = require_array<float>(ref_obj, "checkpoint_ref", 1, {k});
              pending = require_array<uint8_t>(pending_obj, "checkpoint_pending", 1, {k});
            }
            py::array feat = require_float16(feat_obj, "features", 2, {k, s.config().feature_dim});
            const uint16_t* bits = static_cast<const uint16_t*>(feat.data());
            for (py::ssize_t i = 0; i < k; ++i) {
              FusedCell c;
              c.gx = gx.data()[i];
              c.gy = gy.data()[i];
              c.weight = w.data()[i];
              c.score = sc.data()[i];
              c.cls = cls.data()[i];
              c.converged = cv.data()[i];
              if (with_state) {
                c.has_checkpoint_state = true;
                c.checkpoint_ref = ref.data()[i];
                c.checkpoint_pending = pending.data()[i];
              }
              if (!(c.score >= 0.0f && c.score <= 1.0f))
                throw py::value_error("score: values must lie in [0, 1]");
              try {
                s.addCell(c, bits + i * s.config().feature_dim);
              } catch (const std::invalid_argument& e) {
                throw py::value_error(std::string(e.what()) + " (cell " + std::to_string(i) + ")");
              }
            }
          },
          py::arg("gx"), py::arg("gy"), py::arg("weight"), py::arg("score"), py::arg("classes"),
          py::arg("converged"), py::arg("features"), py::arg("checkpoint_ref") = py::none(),
          py::arg("checkpoint_pending") = py::none(),
          "Append cells (loading a map): int32 gx, gy; float32 weight (> 0), score; int16 "
          "classes; uint8 converged; float16 features (k, N); optionally the convergence-"
          "checkpoint state as cell_arrays() gives it (float32 checkpoint_ref, NaN = none yet; "
          "uint8 checkpoint_pending), else each reference is its score and none is pending. "
          "The caller ensures unique cells.")
      .def(
          "cell_arrays",
          [](const FeatureStore& s) {
            const py::ssize_t k = s.numCells();
            auto gx = vector_array<int32_t>(k), gy = vector_array<int32_t>(k);
            auto w = vector_array<float>(k), sc = vector_array<float>(k);
            auto cls = vector_array<int16_t>(k);
            auto cv = vector_array<uint8_t>(k);
            auto ref = vector_array<float>(k);
            auto pending = vector_array<uint8_t>(k);
            float* pref = ref.mutable_data();
            uint8_t* ppending = pending.mutable_data();
            int32_t* pgx = gx.mutable_data();
            int32_t* pgy = gy.mutable_data();
            float* pw = w.mutable_data();
            float* psc = sc.mutable_data();
            int16_t* pcls = cls.mutable_data();
            uint8_t* pcv = cv.mutable_data();
            for (py::ssize_t i = 0; i < k; ++i) {
              const FusedCell c = s.cell(i);
              pgx[i] = c.gx;
              pgy[i] = c.gy;
              pw[i] = c.weight;
              psc[i] = c.score;
              pcls[i] = c.cls;
              pcv[i] = c.converged;
              pref[i] = c.checkpoint_ref;
              ppending[i] = c.checkpoint_pending;
            }
            py::dict d;
            d["gx"] = gx;
            d["gy"] = gy;
            d["weight"] = w;
            d["score"] = sc;
            d["classes"] = cls;
            d["converged"] = cv;
            d["checkpoint_ref"] = ref;
            d["checkpoint_pending"] = pending;
            return d;
          },
          "Per-slot arrays (copies), indexed by slot: gx, gy, weight, score, classes, converged, "
          "checkpoint_ref (score at the last convergence checkpoint, NaN = none yet) and "
          "checkpoint_pending (updated since it).")
      .def(
          "features",
          [](const FeatureStore& s, py::object slots_obj) {
            py::array_t<int64_t, py::array::c_style> slots;
            auto v = check_slots(s, slots_obj, slots);
            const int n = s.config().feature_dim;
            py::array_t<float> out({static_cast<py::ssize_t>(v.size()), static_cast<py::ssize_t>(n)});
            for (std::size_t i = 0; i < v.size(); ++i) s.feature(v[i], out.mutable_data() + i * n);
            return out;
          },
          py::arg("slots"), "Fused features float32 (k, N) of int64 slots (k,).")
      .def(
          "features_fp16",
          [](const FeatureStore& s, py::object slots_obj) {
            py::array_t<int64_t, py::array::c_style> slots;
            auto v = check_slots(s, slots_obj, slots);
            const int n = s.config().feature_dim;
            py::array out(float16_dtype(),
                          {static_cast<py::ssize_t>(v.size()), static_cast<py::ssize_t>(n)});
            uint16_t* p = static_cast<uint16_t*>(out.mutable_data());
            for (std::size_t i = 0; i < v.size(); ++i) s.featureBits(v[i], p + i * n);
            return out;
          },
          py::arg("slots"), "Stored fused features float16 (k, N) of int64 slots (k,), exact.")
      .def(
          "logits",
          [](const FeatureStore& s, py::object slots_obj) {
            py::array_t<int64_t, py::array::c_style> slots;
            auto v = check_slots(s, slots_obj, slots);
            const int mc = s.config().num_classes;
            py::array_t<float> out({static_cast<py::ssize_t>(v.size()), static_cast<py::ssize_t>(mc)});
            for (std::size_t i = 0; i < v.size(); ++i) s.logits(v[i], out.mutable_data() + i * mc);
            return out;
          },
          py::arg("slots"),
          "Fused logits float32 (k, M) of int64 slots (k,): cached fp32 sums, else W x + b of the "
          "stored feature.")
      .def_property_readonly("num_cells", &FeatureStore::numCells, "Stored (observed) cells.")
      .def_property_readonly("feature_dim", [](const FeatureStore& s) { return s.config().feature_dim; })
      .def_property_readonly("num_classes", [](const FeatureStore& s) { return s.config().num_classes; })
      .def("memory_bytes", &FeatureStore::memoryBytes,
           "Bytes held: slot chunks, logit cache, scratch and head (not the caller's grids).")
      .def("slot_bytes", &FeatureStore::slotBytes, "Bytes of slot storage (chunks) alone.")
      .def_static(
          "normalized_entropy",
          [](py::object logits_obj) {
            auto l = require_array<float>(logits_obj, "logits", 2);
            const py::ssize_t k = l.shape(0);
            const int mc = static_cast<int>(l.shape(1));
            if (mc < 2) throw py::value_error("logits: need at least 2 classes");
            auto s = vector_array<float>(k);
            auto cls = vector_array<int16_t>(k);
            float* ps = s.mutable_data();
            int16_t* pc = cls.mutable_data();
            for (py::ssize_t i = 0; i < k; ++i) {
              int am = -1;
              ps[i] = FeatureStore::normalizedEntropy(l.data() + i * mc, mc, &am);
              pc[i] = static_cast<int16_t>(am);
            }
            return py::make_tuple(s, cls);
          },
          py::arg("logits"),
          "The store's entropy kernel on float32 logits (k, M): (H / ln M float32 (k,), argmax "
          "int16 (k,)).");
}

}  // namespace segue::python
