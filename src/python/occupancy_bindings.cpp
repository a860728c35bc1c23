// segue._core bindings of the occupancy mapper (segue/core/occupancy_mapper.hpp). The facade is
// segue.core.OccupancyMapper / OccupancyMapperConfig.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <array>
#include <string>
#include <vector>

#include "bindings.hpp"
#include "numpy_checks.hpp"
#include "segue/core/occupancy_mapper.hpp"

namespace segue::python {

namespace py = pybind11;

namespace {

py::tuple toTuple(const std::array<double, 3>& a) { return py::make_tuple(a[0], a[1], a[2]); }

std::array<double, 3> fromSequence(const py::sequence& s, const char* name) {
  if (py::len(s) != 3) throw py::value_error(std::string(name) + ": expected 3 values (x, y, z)");
  return {s[0].cast<double>(), s[1].cast<double>(), s[2].cast<double>()};
}

Eigen::Isometry3d toIsometry(const py::handle& obj) {
  auto T = require_array<double>(obj, "T_map_sensor", 2, {4, 4});
  require_finite(T, "T_map_sensor");
  const double* t = T.data();
  if (t[12] != 0.0 || t[13] != 0.0 || t[14] != 0.0 || t[15] != 1.0)
    throw py::value_error("T_map_sensor: last row must be [0, 0, 0, 1]");
  Eigen::Isometry3d iso;
  iso.matrix() = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(t);
  return iso;
}

}  // namespace

void def_occupancy_bindings(py::module_& m) {
  m.attr("LOW_BEAM_CLEAR_MAX_Z_M") = segue::kLowBeamClearMaxZ_m;
  using Config = OccupancyMapperConfig;
  py::class_<Config>(m, "OccupancyMapperConfig",
                     "Parameters of the occupancy mapper (C++ struct; the Python facade is the "
                     "frozen dataclass segue.core.OccupancyMapperConfig, whose defaults are these).")
      .def(py::init<>(), "Defaults.")
      .def_property(
          "backend", [](const Config& c) { return toString(c.backend); },
          [](Config& c, const std::string& s) { c.backend = parseOccupancyBackend(s); },
          "'columns' (voxel columns: the paper's projected 3D map), 'grid2d' (2D fast path) or "
          "'octomap' (OctoMap + projection).")
      .def_readwrite("resolution_m", &Config::resolution_m, "2D cell edge [m].")
      .def_readwrite("octomap_resolution_m", &Config::octomap_resolution_m, "OctoMap voxel edge [m].")
      .def_readwrite("column_bin_height_m", &Config::column_bin_height_m,
                     "Height of a voxel of a cell's column (columns backend) [m].")
      .def_readwrite("min_range_m", &Config::min_range_m, "Nearer points are dropped [m].")
      .def_readwrite("max_range_m", &Config::max_range_m, "Rays are cut here, no obstacle [m].")
      .def_readwrite("obstacle_min_z_m", &Config::obstacle_min_z_m,
                     "Bottom of the obstacle band, map z [m]; below is floor (clears only).")
      .def_readwrite("obstacle_max_z_m", &Config::obstacle_max_z_m,
                     "Top of the obstacle band, map z [m]; above is ignored (2D path).")
      .def_readwrite("clear_rays_above_band", &Config::clear_rays_above_band,
                     "2D path: rays to points above the band clear up to where they leave it.")
      .def_readwrite("clear_max_z_m", &Config::clear_max_z_m,
                     "2D path: rays clear cells only where they are at most this high, map z [m] "
                     "(inf: the whole way).")
      .def_readwrite("prob_hit", &Config::prob_hit, "Occupancy probability of a hit.")
      .def_readwrite("prob_miss", &Config::prob_miss, "Occupancy probability of a miss.")
      .def_readwrite("clamp_min_prob", &Config::clamp_min_prob, "Lower clamping bound.")
      .def_readwrite("clamp_max_prob", &Config::clamp_max_prob, "Upper clamping bound.")
      .def_readwrite("occupied_prob", &Config::occupied_prob, "Occupied at or above this.")
      .def_readwrite("crop_body", &Config::crop_body, "Drop points in the body box.")
      .def_property(
          "body_min_sensor_m", [](const Config& c) { return toTuple(c.body_min_sensor_m); },
          [](Config& c, const py::sequence& s) { c.body_min_sensor_m = fromSequence(s, "body_min_sensor_m"); },
          "Body box lower corner (x, y, z), sensor frame [m].")
      .def_property(
          "body_max_sensor_m", [](const Config& c) { return toTuple(c.body_max_sensor_m); },
          [](Config& c, const py::sequence& s) { c.body_max_sensor_m = fromSequence(s, "body_max_sensor_m"); },
          "Body box upper corner (x, y, z), sensor frame [m].")
      .def_readwrite("grow_margin_m", &Config::grow_margin_m, "Growth margin past a scan [m].")
      .def_readwrite("max_grid_size_m", &Config::max_grid_size_m,
                     "Scans that would grow the grid past this side are rejected [m].")
      .def("check_valid", [](const Config& c) { c.checkValid(); },
           "Raise ValueError naming the first bad field.");

  using Stats = OccupancyScanStats;
  py::class_<Stats>(m, "OccupancyScanStats", "What happened to the points of one or all scans.")
      .def_readonly("scans", &Stats::scans, "Scans inserted.")
      .def_readonly("points_in", &Stats::points_in, "Points offered.")
      .def_readonly("dropped_nonfinite", &Stats::dropped_nonfinite, "NaN/Inf points dropped.")
      .def_readonly("dropped_body", &Stats::dropped_body, "Points in the body box dropped.")
      .def_readonly("dropped_min_range", &Stats::dropped_min_range, "Points nearer than min range.")
      .def_readonly("points_used", &Stats::points_used, "Rays given to the backend.")
      .def_readonly("obstacle_points", &Stats::obstacle_points, "Endpoints in the band, in range.")
      .def_readonly("floor_points", &Stats::floor_points, "Endpoints below the band.")
      .def_readonly("above_band_points", &Stats::above_band_points, "Endpoints above the band.")
      .def_readonly("truncated_rays", &Stats::truncated_rays, "Rays cut at max range.")
      .def_readonly("cells_changed", &Stats::cells_changed, "Grid cells whose value changed.")
      .def_readonly("grid_growths", &Stats::grid_growths, "Times the grid grew.")
      .def_readonly("seconds", &Stats::seconds, "Wall time of the insertion(s) [s].")
      .def("as_dict", [](const Stats& s) {
        py::dict d;
        d["scans"] = s.scans;
        d["points_in"] = s.points_in;
        d["dropped_nonfinite"] = s.dropped_nonfinite;
        d["dropped_body"] = s.dropped_body;
        d["dropped_min_range"] = s.dropped_min_range;
        d["points_used"] = s.points_used;
        d["obstacle_points"] = s.obstacle_points;
        d["floor_points"] = s.floor_points;
        d["above_band_points"] = s.above_band_points;
        d["truncated_rays"] = s.truncated_rays;
        d["cells_changed"] = s.cells_changed;
        d["grid_growths"] = s.grid_growths;
        d["seconds"] = s.seconds;
        return d;
      }, "The counters as a dict.");

  py::class_<OccupancyMapper>(m, "OccupancyMapper",
                              "LiDAR scans -> growing 2D occupancy grid (-1 unknown, 0 free, 100 "
                              "occupied), by the 2D fast path or OctoMap.")
      .def(py::init<const Config&>(), py::arg("config"),
           "Make a mapper; ValueError naming the field on a bad config.")
      .def(
          "insert_scan",
          [](OccupancyMapper& self, const py::handle& points, const py::handle& T) {
            auto pts = require_array<float>(points, "points_sensor", 2, {-1, 3});
            const Eigen::Isometry3d T_map_sensor = toIsometry(T);
            const float* data = pts.data();
            const std::size_t n = static_cast<std::size_t>(pts.shape(0));
            py::gil_scoped_release release;
            return self.insertScan(data, n, 3, T_map_sensor);
          },
          py::arg("points_sensor"), py::arg("T_map_sensor"),
          "Insert one scan: points_sensor float32 (N, 3) in the sensor frame [m] (NaN/Inf rows "
          "are dropped and counted), T_map_sensor float64 (4, 4) rigid. Returns "
          "OccupancyScanStats. ValueError on a bad array or transform, or when the grid would "
          "exceed max_grid_size_m (the map is then unchanged).")
      .def(
          "grid_data",
          [](const OccupancyMapper& self) {
            const GridGeometry& g = self.geometry();
            py::array_t<int8_t> out({static_cast<py::ssize_t>(g.height), static_cast<py::ssize_t>(g.width)});
            std::copy(self.data().begin(), self.data().end(), out.mutable_data());
            return out;
          },
          "Copy of the grid values, int8 (height, width), row 0 at the lowest y.")
      .def_property_readonly(
          "geometry", [](const OccupancyMapper& self) { return self.geometry(); },
          "Grid geometry now (a copy: GridGeometry).")
      .def_property_readonly("revision", &OccupancyMapper::revision,
                             "Increases when a cell changes or the grid grows.")
      .def("state_digest", &OccupancyMapper::stateDigest,
           "64-bit hash of the whole map state (grid and backend voxels): regression checks.")
      .def_property_readonly(
          "totals", [](const OccupancyMapper& self) { return self.totals(); },
          "Sum of all scans' stats (a copy).")
      .def_property_readonly(
          "config", [](const OccupancyMapper& self) { return self.config(); },
          "The mapper's config (a copy).")
      .def_property_readonly("has_octomap", &OccupancyMapper::hasOctomap,
                             "Whether an OctoMap is kept (backend 'octomap').")
      .def("save_octomap", &OccupancyMapper::saveOctomap, py::arg("path"),
           "Write the OctoMap as a binary .bt file; RuntimeError without one or on I/O failure.")
      .def(
          "occupied_voxels",
          [](const OccupancyMapper& self) {
            std::vector<double> v;
            self.forEachOccupiedVoxel([&](double x, double y, double z, double s) {
              v.insert(v.end(), {x, y, z, s});
            });
            py::array_t<double> out({static_cast<py::ssize_t>(v.size() / 4), py::ssize_t{4}});
            std::copy(v.begin(), v.end(), out.mutable_data());
            return out;
          },
          "Occupied OctoMap leaves as float64 (K, 4): centre x, y, z and edge [m], map frame; "
          "(0, 4) without an OctoMap.");
}

}  // namespace segue::python
