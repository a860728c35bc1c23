// Bindings of the simulator's C++ sensors: the Embree ray caster and the z-buffer rasteriser.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <stdexcept>

#include "bindings.hpp"
#include "numpy_checks.hpp"
#include "segue/core/raster.hpp"
#include "segue/core/sim_planner.hpp"
#ifdef SEGUE_WITH_EMBREE
#include "segue/core/raster_embree.hpp"
#endif

namespace segue::python {

namespace py = pybind11;
using segue::sim::Rasterizer;
using segue::sim::RasterCamera;
#ifdef SEGUE_WITH_EMBREE
using segue::sim::EmbreeScene;
using segue::sim::RayBatching;
#endif

namespace {

template <typename Fn>
auto rethrowAsValueError(Fn&& fn) {
  try {
    return fn();
  } catch (const std::invalid_argument& e) {
    throw py::value_error(e.what());
  }
}

#ifdef SEGUE_WITH_EMBREE
RayBatching batchingFrom(const std::string& name) {
  if (name == "single") return RayBatching::kSingle;
  if (name == "packet16") return RayBatching::kPacket16;
  throw py::value_error("batching must be 'single' or 'packet16', got '" + name + "'");
}
#endif

}  // namespace

void def_raster_bindings(py::module_& m) {
#ifdef SEGUE_WITH_EMBREE
  py::class_<EmbreeScene>(m, "EmbreeScene",
                          "Embree 3 BVH over a copy of a triangle mesh; first-hit ray queries.")
      .def(py::init([](const py::object& vertices, const py::object& triangles, bool robust) {
             auto v = require_array<float>(vertices, "vertices", 2, {-1, 3});
             auto t = require_array<std::uint32_t>(triangles, "triangles", 2, {-1, 3});
             require_finite(v, "vertices");
             return rethrowAsValueError([&] {
               return std::make_unique<EmbreeScene>(v.data(), v.shape(0), t.data(), t.shape(0),
                                                    robust);
             });
           }),
           py::arg("vertices"), py::arg("triangles"), py::arg("robust") = false,
           "vertices: (V, 3) float32 [m]; triangles: (T, 3) uint32; robust: Embree's ROBUST "
           "scene flag. ValueError on bad input.")
      .def_property_readonly("num_triangles", &EmbreeScene::numTriangles, "Triangles in the scene.")
      .def(
          "cast",
          [](const EmbreeScene& s, const py::object& rays, float tnear, float tfar, int num_threads,
             const std::string& batching) {
            auto r = require_array<float>(rays, "rays", 2, {-1, 6});
            const auto n = r.shape(0);
            py::array_t<float> t(n);
            py::array_t<std::int32_t> tri(n);
            const RayBatching b = batchingFrom(batching);
            {
              py::gil_scoped_release release;
              s.cast(r.data(), static_cast<std::size_t>(n), tnear, tfar, t.mutable_data(),
                     tri.mutable_data(), num_threads, b);
            }
            return py::make_tuple(t, tri);
          },
          py::arg("rays"), py::arg("tnear") = 0.0f, py::arg("tfar") = 1e30f,
          py::arg("num_threads") = 0, py::arg("batching") = "packet16",
          "First hits of (N, 6) float32 rays [ox oy oz dx dy dz] -> (t (N,) float32, inf = no hit; "
          "triangle (N,) int32, -1 = no hit). t is in units of each direction's length.")
      .def(
          "cast_from",
          [](const EmbreeScene& s, const py::object& origin, const py::object& R_world_sensor,
             const py::object& directions, float tnear, float tfar, int num_threads,
             const std::string& batching) {
            auto o = require_array<double>(origin, "origin", 1, {3});
            auto R = require_array<double>(R_world_sensor, "R_world_sensor", 2, {3, 3});
            auto d = require_array<float>(directions, "directions", 2, {-1, 3});
            const auto n = d.shape(0);
            py::array_t<float> t(n);
            py::array_t<std::int32_t> tri(n);
            const RayBatching b = batchingFrom(batching);
            {
              py::gil_scoped_release release;
              s.castFromOrigin(o.data(), R.data(), d.data(), static_cast<std::size_t>(n), tnear,
                               tfar, t.mutable_data(), tri.mutable_data(), num_threads, b);
            }
            return py::make_tuple(t, tri);
          },
          py::arg("origin"), py::arg("R_world_sensor"), py::arg("directions"),
          py::arg("tnear") = 0.0f, py::arg("tfar") = 1e30f, py::arg("num_threads") = 0,
          py::arg("batching") = "packet16",
          "Rays from one world-frame origin (3,) float64 along (N, 3) float32 sensor-frame "
          "directions rotated by R_world_sensor (3, 3) float64. Returns (t, triangle) as cast().");

#endif
  m.attr("has_embree") = py::bool_(
#ifdef SEGUE_WITH_EMBREE
      true
#else
      false
#endif
  );

  py::class_<Rasterizer>(m, "Rasterizer",
                         "Z-buffer rasteriser of a copy of a triangle mesh for a pinhole camera.")
      .def(py::init([](const py::object& vertices, const py::object& triangles) {
             auto v = require_array<float>(vertices, "vertices", 2, {-1, 3});
             auto t = require_array<std::uint32_t>(triangles, "triangles", 2, {-1, 3});
             require_finite(v, "vertices");
             return rethrowAsValueError([&] {
               return std::make_unique<Rasterizer>(v.data(), v.shape(0), t.data(), t.shape(0));
             });
           }),
           py::arg("vertices"), py::arg("triangles"),
           "vertices: (V, 3) float32 [m]; triangles: (T, 3) uint32. ValueError on bad input.")
      .def_property_readonly("num_triangles", &Rasterizer::numTriangles, "Triangles held.")
      .def(
          "render",
          [](const Rasterizer& r, const py::object& T_cam_world, int width, int height, double fx,
             double fy, double cx, double cy, double near_m, double far_m, int num_threads) {
            auto T = require_array<double>(T_cam_world, "T_cam_world", 2, {4, 4});
            require_finite(T, "T_cam_world");
            RasterCamera cam{width, height, fx, fy, cx, cy, near_m, far_m};
            rethrowAsValueError([&] {
              cam.checkValid();
              return 0;
            });
            py::array_t<float> depth({height, width});
            py::array_t<std::int32_t> tri({height, width});
            {
              py::gil_scoped_release release;
              r.render(T.data(), cam, depth.mutable_data(), tri.mutable_data(), num_threads);
            }
            return py::make_tuple(depth, tri);
          },
          py::arg("T_cam_world"), py::arg("width"), py::arg("height"), py::arg("fx"), py::arg("fy"),
          py::arg("cx"), py::arg("cy"), py::arg("near_m") = 0.05, py::arg("far_m") = 100.0,
          py::arg("num_threads") = 0,
          "Render from T_cam_world (4, 4) float64 (world -> optical frame) -> (depth (H, W) float32 "
          "along the optical axis [m], inf = nothing; triangle (H, W) int32, -1 = nothing). Pixel "
          "(u, v) samples the ray through its centre, like PinholeCamera.pixel_rays().");

  m.def(
      "shade_frame",
      [](const py::object& triangle, const py::object& depth, const py::object& colors,
         const py::object& labels, double min_depth_m, double max_depth_m) {
        auto tri = require_array<std::int32_t>(triangle, "triangle", 2);
        auto d = require_array<float>(depth, "depth", 2, {tri.shape(0), tri.shape(1)});
        auto c = require_array<std::uint8_t>(colors, "colors", 2, {-1, 3});
        auto l = require_array<std::uint16_t>(labels, "labels", 1, {c.shape(0)});
        if (c.shape(0) < 1) throw py::value_error("colors: needs at least the background row");
        const py::ssize_t h = tri.shape(0), w = tri.shape(1);
        py::array_t<std::uint8_t> rgb({h, w, static_cast<py::ssize_t>(3)});
        py::array_t<std::uint16_t> lab({h, w});
        py::array_t<float> dep({h, w});
        {
          py::gil_scoped_release release;
          segue::sim::shadeFrame(tri.data(), d.data(), static_cast<std::size_t>(h * w), c.data(),
                                 l.data(), static_cast<std::size_t>(c.shape(0) - 1), min_depth_m,
                                 max_depth_m, rgb.mutable_data(), lab.mutable_data(),
                                 dep.mutable_data());
        }
        return py::make_tuple(rgb, lab, dep);
      },
      py::arg("triangle"), py::arg("depth"), py::arg("colors"), py::arg("labels"),
      py::arg("min_depth_m"), py::arg("max_depth_m"),
      "Camera images from a render: (rgb (H, W, 3) uint8, labels (H, W) uint16, depth (H, W) "
      "float32, NaN outside [min_depth_m, max_depth_m]). colors (T+1, 3) uint8 and labels (T+1,) "
      "uint16 are per-triangle tables whose last row is used where no triangle was drawn.");

  m.def(
      "grid_astar",
      [](const py::object& cost, std::int64_t start, const py::object& targets, double min_cost) {
        auto c = require_array<double>(cost, "cost", 2);
        auto t = require_array<std::uint8_t>(targets, "targets", 2, {c.shape(0), c.shape(1)});
        segue::sim::GridPath p;
        rethrowAsValueError([&] {
          py::gil_scoped_release release;
          p = segue::sim::gridAstar(c.data(), static_cast<int>(c.shape(1)),
                                    static_cast<int>(c.shape(0)), start, t.data(), min_cost);
          return 0;
        });
        py::array_t<std::int64_t> cells(static_cast<py::ssize_t>(p.cells.size()));
        std::copy(p.cells.begin(), p.cells.end(), cells.mutable_data());
        return py::make_tuple(p.ok, cells, p.cost, p.expanded);
      },
      py::arg("cost"), py::arg("start"), py::arg("targets"), py::arg("min_cost"),
      "Cheapest 8-connected path on (H, W) float64 cell costs (non-finite = lethal) from flat "
      "index start to the first reached cell of targets (H, W) uint8 -> (ok, cells (N,) int64 "
      "flat indices from start, cost, expanded). One target: A* with the octile heuristic times "
      "min_cost; several: Dijkstra.");

  m.def(
      "slice_triangles",
      [](const py::object& vertices, const py::object& triangles, const py::object& triangle_mask,
         double z0_m, double z1_m, const GridGeometry& geometry) {
        auto v = require_array<float>(vertices, "vertices", 2, {-1, 3});
        auto t = require_array<std::uint32_t>(triangles, "triangles", 2, {-1, 3});
        const std::uint8_t* mask = nullptr;
        py::array_t<std::uint8_t, py::array::c_style> mask_arr;
        if (!triangle_mask.is_none()) {
          mask_arr = require_array<std::uint8_t>(triangle_mask, "triangle_mask", 1, {t.shape(0)});
          mask = mask_arr.data();
        }
        py::array_t<std::uint8_t> out({geometry.height, geometry.width});
        std::fill(out.mutable_data(), out.mutable_data() + out.size(), std::uint8_t{0});
        rethrowAsValueError([&] {
          py::gil_scoped_release release;
          segue::sim::sliceTriangles(v.data(), v.shape(0), t.data(), t.shape(0), mask, z0_m, z1_m,
                                     geometry, out.mutable_data());
          return 0;
        });
        return out;
      },
      py::arg("vertices"), py::arg("triangles"), py::arg("triangle_mask"), py::arg("z0_m"),
      py::arg("z1_m"), py::arg("geometry"),
      "Conservative 2D slice of a mesh: (H, W) uint8, 1 where the part of a (masked) triangle "
      "between z0_m and z1_m overlaps a cell of geometry (a segue._core.GridGeometry). "
      "triangle_mask: (T,) uint8 or None.");
}

}  // namespace segue::python
