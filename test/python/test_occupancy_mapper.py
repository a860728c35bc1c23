"""segue.core.OccupancyMapper: the binding of the C++ occupancy mapper (tested in C++ in depth)."""
import dataclasses

import numpy as np
import pytest
import yaml

from segue import core
from segue.config import ConfigError, from_dict
from segue.grid import OccupancyGrid
from segue.paths import REPO_DIR
from segue.transforms import pose2d_to_T

ROOM = (-2.985, 3.015, -1.985, 2.015)  # x_min, x_max, y_min, y_max [m]; walls off cell edges


def room_scan(T_map_sensor, room=ROOM, ceiling_z=2.5, rings=16, azimuths=720):
    """VLP-16-like scan (rings -15..15 deg) of a box room from inside it, sensor frame, float32."""
    el = np.deg2rad(np.linspace(-15.0, 15.0, rings))
    az = 2.0 * np.pi * np.arange(azimuths) / azimuths
    el, az = np.meshgrid(el, az)
    d_s = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
    d_s = d_s.reshape(-1, 3)
    d_m = d_s @ T_map_sensor[:3, :3].T
    o = T_map_sensor[:3, 3]
    bounds = [(room[0], room[1]), (room[2], room[3]), (0.0, ceiling_z)]
    t = np.full(len(d_m), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, (lo, hi) in enumerate(bounds):
            d = d_m[:, axis]
            s = np.where(d > 0, (hi - o[axis]) / d, (lo - o[axis]) / d)
            t = np.minimum(t, np.where(np.isfinite(s) & (s > 0), s, np.inf))
    return (d_s * t[:, None]).astype(np.float32)


def sensor_pose(x=0.31, y=-0.17, yaw=0.3, z=0.45):
    return pose2d_to_T(x, y, yaw, z)


def value_at(grid: OccupancyGrid, x, y):
    cx, cy = grid.geometry.world_to_cell(x, y)
    return int(grid.data[cy, cx])


def test_config_defaults_come_from_the_cpp_struct_and_bad_fields_are_named():
    cfg = core.OccupancyMapperConfig()
    native = core._core.OccupancyMapperConfig()
    for f in dataclasses.fields(cfg):
        assert getattr(cfg, f.name) == getattr(native, f.name), f.name
    assert cfg.backend == "columns" and cfg.resolution_m == 0.05
    with pytest.raises(ConfigError, match="max_range_m"):
        core.OccupancyMapperConfig(max_range_m=-1.0)
    with pytest.raises(ConfigError, match="backend"):
        core.OccupancyMapperConfig(backend="octree")
    with pytest.raises(ConfigError, match="body_min_sensor_m"):
        core.OccupancyMapperConfig(crop_body=True, body_min_sensor_m=(0.0, 0.0, 1.0))
    with pytest.raises(ConfigError, match="unknown"):
        from_dict(core.OccupancyMapperConfig, {"max_range": 5.0})
    cfg = from_dict(
        core.OccupancyMapperConfig, {"backend": "octomap", "body_max_sensor_m": [1, 1, 1]}
    )
    assert cfg.backend == "octomap" and cfg.body_max_sensor_m == (1.0, 1.0, 1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.max_range_m = 3.0


@pytest.mark.parametrize("backend", ["columns", "grid2d", "octomap"])
def test_box_room_walls_occupied_interior_free_outside_unknown(backend):
    mapper = core.OccupancyMapper(core.OccupancyMapperConfig(backend=backend, grow_margin_m=1.0))
    assert mapper.grid().data.shape == (0, 0)
    T = sensor_pose()
    pts = room_scan(T)
    stats = mapper.insert_scan(pts, T)
    assert stats.points_in == len(pts) and stats.points_used == len(pts)
    assert stats.obstacle_points > len(pts) // 2 and stats.floor_points > 0
    grid = mapper.grid()
    assert isinstance(grid, OccupancyGrid) and grid.data.dtype == np.int8
    assert mapper.revision == 1
    g = grid.geometry
    assert g.resolution_m == 0.05
    assert abs(g.origin_x_m / 0.05 - round(g.origin_x_m / 0.05)) < 1e-9

    xs, ys = g.cell_center(*np.meshgrid(np.arange(g.width), np.arange(g.height)))
    x0, x1, y0, y1 = ROOM
    interior = (xs > x0 + 0.1) & (xs < x1 - 0.1) & (ys > y0 + 0.1) & (ys < y1 - 0.1)
    outside = (xs < x0 - 0.1) | (xs > x1 + 0.1) | (ys < y0 - 0.1) | (ys > y1 + 0.1)
    assert interior.sum() > 8000
    assert (grid.data[interior] == 0).mean() > 0.99
    assert not (grid.data[interior] == 100).any()
    assert (grid.data[outside] == -1).all()
    # The east wall's column of cells (x in [3.0, 3.05)) is occupied along the room.
    wall_y = np.arange(y0 + 0.05, y1 - 0.05, 0.05)
    assert np.mean([value_at(grid, 3.01, y) == 100 for y in wall_y]) > 0.95


@pytest.mark.parametrize("backend", ["columns", "grid2d"])
def test_points_outside_the_band_and_beyond_max_range(backend):
    mapper = core.OccupancyMapper(core.OccupancyMapperConfig(backend=backend, max_range_m=4.0))
    T = sensor_pose(0.0, 0.0, 0.0, z=0.5)
    pts = np.array(
        [[2.02, 0.02, 0.5], [0.02, 2.02, -0.48], [-2.02, 0.02, 2.0], [0.02, -7.0, 0.0]],
        dtype=np.float32,
    )
    s = mapper.insert_scan(pts, T)
    counts = (s.obstacle_points, s.floor_points, s.above_band_points, s.truncated_rays)
    assert counts == (1, 1, 1, 1)
    grid = mapper.grid()
    assert value_at(grid, 2.02, 0.02) == 100  # obstacle in the band
    # floor point: not an obstacle; the 2D path clears its cell, the columns (as OctoMap's
    # projection) know only the voxels in the band that the ray crossed, not the floor below it
    assert value_at(grid, 0.02, 2.02) == (0 if backend == "grid2d" else -1)
    assert value_at(grid, 0.02, 1.0) == 0
    # above the band: the ray clears up to where it leaves the band (z 1.8 at x -1.3 m), the
    # paper's projection (the default)
    assert value_at(grid, -1.0, 0.02) == 0 and value_at(grid, -1.6, 0.02) == -1
    assert value_at(grid, 0.02, -3.8) == 0 and value_at(grid, 0.02, -4.2) == -1  # cut at 4 m
    off = core.OccupancyMapper(core.OccupancyMapperConfig(backend=backend, max_range_m=4.0,
                                                          clear_rays_above_band=False))
    off.insert_scan(pts, T)
    assert value_at(off.grid(), -1.0, 0.02) == -1  # the option: ignored


def test_nan_points_are_dropped_and_counted(rng):
    T = sensor_pose()
    pts = room_scan(T, azimuths=180)
    dirty = pts.copy()
    bad = rng.choice(len(pts), size=37, replace=False)
    dirty[bad[:30], rng.integers(0, 3, size=30)] = np.nan
    dirty[bad[30:], 0] = np.inf
    clean = core.OccupancyMapper()
    clean.insert_scan(pts[np.setdiff1d(np.arange(len(pts)), bad)], T)
    mapper = core.OccupancyMapper()
    s = mapper.insert_scan(dirty, T)
    assert s.dropped_nonfinite == 37 and s.points_used == len(pts) - 37
    assert mapper.totals.dropped_nonfinite == 37
    np.testing.assert_array_equal(mapper.grid().data, clean.grid().data)


def test_growth_keeps_cells_and_deterministic():
    cfg = core.OccupancyMapperConfig(grow_margin_m=0.5)
    a, b = core.OccupancyMapper(cfg), core.OccupancyMapper(cfg)
    T1 = sensor_pose()
    for m in (a, b):
        m.insert_scan(room_scan(T1), T1)
    before = a.grid()
    shifted = tuple(v + d for v, d in zip(ROOM, (20.0, 20.0, -15.0, -15.0)))
    T2 = sensor_pose(20.2, -15.1, -0.4)
    for m in (a, b):
        s = m.insert_scan(room_scan(T2, room=shifted), T2)
    assert s.grid_growths == 1
    after = a.grid()
    dx, dy = after.geometry.offset_of(before.geometry)
    h, w = before.data.shape
    np.testing.assert_array_equal(after.data[dy : dy + h, dx : dx + w], before.data)
    np.testing.assert_array_equal(a.grid().data, b.grid().data)
    assert a.geometry == b.geometry


def test_bad_inputs_raise_value_error_and_leave_the_map():
    mapper = core.OccupancyMapper()
    T = sensor_pose()
    mapper.insert_scan(room_scan(T, azimuths=90), T)
    before = mapper.grid()
    with pytest.raises(ValueError, match="float32"):
        mapper.insert_scan(room_scan(T).astype(np.float64), T)
    with pytest.raises(ValueError, match="axis 1"):
        mapper.insert_scan(np.zeros((5, 4), np.float32), T)
    with pytest.raises(ValueError, match="T_map_sensor"):
        mapper.insert_scan(np.zeros((5, 3), np.float32), T[:3])
    scaled = T.copy()
    scaled[:3, :3] *= 2.0
    with pytest.raises(ValueError, match="rigid"):
        mapper.insert_scan(np.zeros((5, 3), np.float32), scaled)
    with pytest.raises(ValueError, match="last row"):
        mapper.insert_scan(np.zeros((5, 3), np.float32), 2.0 * T)
    with pytest.raises(ValueError, match="NaN"):
        mapper.insert_scan(np.zeros((5, 3), np.float32), np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match="max_grid_size_m"):
        mapper.insert_scan(np.ones((5, 3), np.float32), sensor_pose(1e5, 0.0))
    after = mapper.grid()
    assert after.geometry == before.geometry
    np.testing.assert_array_equal(after.data, before.data)
    assert mapper.totals.scans == 1


def test_save_octomap(tmp_path):
    mapper = core.OccupancyMapper(
        core.OccupancyMapperConfig(backend="octomap", octomap_resolution_m=0.1)
    )
    T = sensor_pose()
    mapper.insert_scan(room_scan(T, azimuths=360), T)
    assert mapper.has_octomap
    vox = mapper.occupied_voxels()
    assert vox.shape[1] == 4 and len(vox) > 300
    assert vox[:, 2].max() < 1.6 and np.all(vox[:, 3] >= 0.1 - 1e-9)
    path = mapper.save_octomap(tmp_path / "map.bt")
    data = path.read_bytes()
    assert data.startswith(b"# Octomap OcTree binary file") and len(data) > 1000
    flat = core.OccupancyMapper()
    assert not flat.has_octomap and flat.occupied_voxels().shape == (0, 4)
    with pytest.raises(RuntimeError, match="columns"):
        flat.save_octomap(tmp_path / "none.bt")


def test_ros_yaml_mapping_values_are_the_core_defaults():
    """config/occupancy_mapper.yaml repeats the C++ defaults (the shell's own keys aside)."""
    with open(REPO_DIR / "config" / "occupancy_mapper.yaml") as fh:
        values = yaml.safe_load(fh)
    cfg = core.OccupancyMapperConfig()
    core_keys = {f.name for f in dataclasses.fields(cfg)} - {
        "crop_body",  # the ROS shell crops the body itself (PCL, box in body_frame)
        "body_min_sensor_m",
        "body_max_sensor_m",
    }
    assert core_keys <= set(values), sorted(core_keys - set(values))
    for key in core_keys:
        assert values[key] == getattr(cfg, key), key


@pytest.mark.parametrize("backend", ["columns", "grid2d"])
def test_clear_max_z_leaves_cells_under_rising_beams_unknown(backend):
    """A beam rising from 0.4 m to a wall point at 1.0 m height clears only its first part with
    clear_max_z_m = 0.45 (it crosses 0.45 m at 1/12 of the way); a beam to the floor clears all."""
    pts = np.array([[6.02, 0.02, 0.6], [0.02, 3.02, -0.4]], dtype=np.float32)  # sensor frame
    T = sensor_pose(0.0, 0.0, 0.0, z=0.4)
    full = core.OccupancyMapper(core.OccupancyMapperConfig(backend=backend))
    low = core.OccupancyMapper(core.OccupancyMapperConfig(backend=backend, clear_max_z_m=0.45))
    for m in (full, low):
        m.insert_scan(pts, T)
    a, b = full.grid(), low.grid()
    for g in (a, b):
        assert value_at(g, 6.02, 0.02) == 100  # the hit counts either way
        assert value_at(g, 0.02, 1.5) == 0  # floor beam (its end: see the band test above)
        assert value_at(g, 0.02, 3.02) == (0 if backend == "grid2d" else -1)
        assert value_at(g, 0.3, 0.02) == 0  # the low start of the rising beam
    assert value_at(a, 3.0, 0.02) == 0 and value_at(a, 5.9, 0.02) == 0
    assert value_at(b, 0.6, 0.02) == -1 and value_at(b, 3.0, 0.02) == -1  # passed above: unknown
    with pytest.raises(ConfigError, match="clear_max_z_m"):
        core.OccupancyMapperConfig(clear_max_z_m=float("nan"))
