"""The C++ view mask against the exact straight-segment reference (segue.testing.view_mask).

The rule: from the centre of the pose's cell, a cell is visible when the segment to its centre
touches no blocking cell other than itself, cells being closed squares (corners included: a
segment through a grid vertex touches all four cells around it). The C++ core computes this
rule exactly, so masks must be equal, except only for cells whose bearing lies within 1e-7 rad of
a cone edge (the C++ cone allows 1e-9 rad of slack, the reference none, and libm and numpy may
round atan2 differently there). Checked on hypothesis-drawn maps, including cluttered ones
(occupied density 0.01-0.15, unknown density 0.02-0.30), several resolutions and fields of view
60-360 degrees, as mean and worst Jaccard index and cell by cell; and under mirrors of the map.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from segue import core
from segue.config import ConfigError
from segue.grid import GridGeometry, OccupancyGrid, load_map_server
from segue.testing.view_mask import touched_cells, view_mask_numpy, view_mask_reference

EDGE_SLACK_RAD = 1e-7
SETTINGS = settings(
    derandomize=True,
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def near_cone_edge(occupancy, pose, config) -> np.ndarray:
    """bool (H, W): cells whose bearing from the pose's cell centre lies within EDGE_SLACK_RAD
    of a cone edge (where the two implementations may round differently)."""
    g = occupancy.geometry
    if config.hfov_rad >= 2 * math.pi - 1e-9:
        return np.zeros(g.shape, dtype=bool)
    pcx = math.floor((pose[0] - g.origin_x_m) / g.resolution_m)
    pcy = math.floor((pose[1] - g.origin_y_m) / g.resolution_m)
    ys, xs = np.mgrid[0 : g.height, 0 : g.width]
    off = np.abs(np.remainder(np.arctan2(ys - pcy, xs - pcx) - pose[2] + math.pi, 2 * math.pi)
                 - math.pi)
    return np.abs(off - config.hfov_rad / 2) < EDGE_SLACK_RAD


def jaccard(a: np.ndarray, b: np.ndarray) -> float:
    union = (a | b).sum()
    return 1.0 if union == 0 else float((a & b).sum() / union)


@st.composite
def scenes(draw):
    """A random map (free, occupied, unknown cells), a pose on or near it, and a config."""
    width = draw(st.integers(4, 26))
    height = draw(st.integers(4, 26))
    cells = draw(
        arrays(np.int8, (height, width), elements=st.sampled_from([0, 0, 0, 0, 0, 30, 100, -1]))
    )
    resolution = draw(st.sampled_from([0.05, 0.1, 0.25]))
    geometry = GridGeometry(width, height, resolution, draw(st.sampled_from([0.0, -1.3])), 0.7)
    occupancy = OccupancyGrid(cells, geometry)
    x0, x1, y0, y1 = geometry.extent_m
    fx = draw(st.floats(-0.1, 1.1))
    fy = draw(st.floats(-0.1, 1.1))
    pose = (x0 + fx * (x1 - x0), y0 + fy * (y1 - y0), draw(st.floats(-7.0, 7.0)))
    max_cells = draw(st.floats(1.0, 14.0))
    min_cells = draw(st.sampled_from([0.0, 0.0, 1.5, 3.0]))
    if min_cells >= max_cells:
        min_cells = 0.0
    config = core.ViewMaskConfig(
        hfov_rad=draw(st.sampled_from([0.3, math.pi / 2, 2.0, math.pi, 5.0, 2 * math.pi])),
        min_range_m=min_cells * resolution,
        max_range_m=max_cells * resolution,
        unknown_is_transparent=draw(st.booleans()),
        occupied_threshold=draw(st.sampled_from([25, 65])),
    )
    return occupancy, pose, config


@st.composite
def cluttered_scenes(draw):
    """Cluttered maps as the issue asks: occupied density 0.01-0.15, unknown density 0.02-0.30,
    resolutions 0.05-0.2 m, fields of view 60-360 degrees, ranges up to 25 cells; the pose on a
    free cell."""
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    size = draw(st.integers(20, 56))
    occupied = draw(st.floats(0.01, 0.15))
    unknown = draw(st.floats(0.02, 0.30))
    p = rng.uniform(size=(size, size))
    data = np.where(p < occupied, 100, np.where(p < occupied + unknown, -1, 0)).astype(np.int8)
    resolution = draw(st.sampled_from([0.05, 0.1, 0.2]))
    geometry = GridGeometry(size, size, resolution, -0.4, 0.3)
    cx, cy = (int(v) for v in rng.integers(0, size, 2))
    data[cy, cx] = 0
    occupancy = OccupancyGrid(data, geometry)
    x, y = geometry.cell_center(cx, cy)
    jitter = rng.uniform(-0.45, 0.45, 2) * resolution
    pose = (float(x + jitter[0]), float(y + jitter[1]), float(rng.uniform(-4, 4)))
    config = core.ViewMaskConfig(
        hfov_rad=math.radians(draw(st.sampled_from([60, 90, 110, 180, 270, 360]))),
        max_range_m=draw(st.floats(3.0, 25.0)) * resolution,
        unknown_is_transparent=draw(st.booleans()),
    )
    return occupancy, pose, config


@SETTINGS
@given(scenes())
def test_cpp_mask_equals_the_exact_reference(scene):
    occupancy, pose, config = scene
    mask = core.view_mask(occupancy, pose, config)
    ref = view_mask_reference(occupancy, pose, config)
    assert mask.dtype == bool and mask.shape == occupancy.geometry.shape
    differ = (mask ^ ref) & ~near_cone_edge(occupancy, pose, config)
    assert not differ.any(), (list(zip(*np.nonzero(differ))), pose, config)


@SETTINGS
@given(scenes())
def test_numpy_implementation_equals_reference(scene):
    occupancy, pose, config = scene
    ref = view_mask_reference(occupancy, pose, config)
    vec = view_mask_numpy(occupancy, pose, config)
    differ = (ref ^ vec) & ~near_cone_edge(occupancy, pose, config)
    assert not differ.any(), (list(zip(*np.nonzero(differ))), pose, config)


_JACCARDS: list = []


@settings(derandomize=True, max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(cluttered_scenes())
def test_cluttered_maps_jaccard_per_scene(scene):
    occupancy, pose, config = scene
    mask = core.view_mask(occupancy, pose, config)
    ref = view_mask_numpy(occupancy, pose, config)
    edge = near_cone_edge(occupancy, pose, config)
    _JACCARDS.append(jaccard(mask & ~edge, ref & ~edge))
    assert _JACCARDS[-1] >= 0.9


def test_cluttered_maps_mean_and_worst_jaccard():
    """The issue's targets, on a fixed sample of cluttered scenes: mean >= 0.97, worst >= 0.9
    (exactness makes both 1.0)."""
    rng = np.random.default_rng(99)
    values = []
    for _ in range(60):
        size = int(rng.integers(24, 64))
        occupied, unknown = rng.uniform(0.01, 0.15), rng.uniform(0.02, 0.30)
        p = rng.uniform(size=(size, size))
        data = np.where(p < occupied, 100, np.where(p < occupied + unknown, -1, 0)).astype(np.int8)
        res = float(rng.choice([0.05, 0.1, 0.2]))
        occ = OccupancyGrid(data, GridGeometry(size, size, res))
        cx, cy = (int(v) for v in rng.integers(0, size, 2))
        occ.data[cy, cx] = 0
        x, y = occ.geometry.cell_center(cx, cy)
        pose = (float(x), float(y), float(rng.uniform(-4, 4)))
        config = core.ViewMaskConfig(hfov_rad=math.radians(float(rng.uniform(60, 360))),
                                     max_range_m=float(rng.uniform(5, 30)) * res,
                                     unknown_is_transparent=bool(rng.integers(2)))
        edge = near_cone_edge(occ, pose, config)
        mask = core.view_mask(occ, pose, config) & ~edge
        values.append(jaccard(mask, view_mask_numpy(occ, pose, config) & ~edge))
    assert np.mean(values) >= 0.97 and min(values) >= 0.9
    assert min(values) == 1.0  # exact


@SETTINGS
@given(cluttered_scenes(), st.sampled_from(["flip_x", "flip_y", "transpose"]))
def test_mirrored_map_gives_the_mirrored_mask(scene, mirror):
    occupancy, pose, config = scene
    g = occupancy.geometry
    pcx = math.floor((pose[0] - g.origin_x_m) / g.resolution_m)
    pcy = math.floor((pose[1] - g.origin_y_m) / g.resolution_m)
    if mirror == "flip_x":
        data, cell, yaw = occupancy.data[:, ::-1], (g.width - 1 - pcx, pcy), math.pi - pose[2]
    elif mirror == "flip_y":
        data, cell, yaw = occupancy.data[::-1, :], (pcx, g.height - 1 - pcy), -pose[2]
    else:
        data, cell, yaw = occupancy.data.T, (pcy, pcx), math.pi / 2 - pose[2]
    mirrored = OccupancyGrid(np.ascontiguousarray(data), g)
    x, y = g.cell_center(*cell)
    mask = core.view_mask(occupancy, pose, config)
    other = core.view_mask(mirrored, (float(x), float(y), yaw), config)
    back = {"flip_x": other[:, ::-1], "flip_y": other[::-1, :], "transpose": other.T}[mirror]
    edge = near_cone_edge(occupancy, pose, config)
    assert np.array_equal(mask & ~edge, back & ~edge)


def test_a_corner_touch_blocks_from_either_side_of_a_diagonal():
    """The issue's case: from (2, 2) facing 45 degrees, (3, 4) and (4, 3) each hide (4, 4) to
    (13, 13): the diagonal passes through a corner of each."""
    for wall in ((3, 4), (4, 3)):
        data = np.zeros((16, 16), np.int8)
        data[wall[1], wall[0]] = 100
        occ = OccupancyGrid(data, GridGeometry(16, 16, 1.0))
        mask = core.view_mask(occ, (2.5, 2.5, math.pi / 4), core.ViewMaskConfig(max_range_m=20.0))
        assert mask[3, 3] and mask[wall[1], wall[0]]
        assert not any(mask[k, k] for k in range(4, 14)), wall


def test_touched_cells_are_the_closed_squares_the_segment_meets():
    assert set(touched_cells(2, 0)) == {(0, 0), (1, 0), (2, 0)}
    assert set(touched_cells(1, 1)) == {(0, 0), (1, 0), (0, 1), (1, 1)}
    assert set(touched_cells(3, 1)) == {(0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (3, 1)}
    for dx, dy in ((5, 2), (-3, 7), (4, -4), (-6, -1)):
        forward = set(touched_cells(dx, dy))
        mirrored = {(-x, y) for x, y in touched_cells(-dx, dy)}
        assert forward == mirrored


def _room_with_obstacles(seed: int) -> OccupancyGrid:
    """A seeded 120 x 100 room at 0.05 m: walls, boxes, an unknown patch."""
    rng = np.random.default_rng(seed)
    data = np.zeros((100, 120), dtype=np.int8)
    data[[0, -1], :] = 100
    data[:, [0, -1]] = 100
    for _ in range(12):
        x, y = rng.integers(5, 110), rng.integers(5, 90)
        data[y : y + rng.integers(1, 8), x : x + rng.integers(1, 8)] = 100
    data[60:80, 20:40] = -1
    return OccupancyGrid(data, GridGeometry(120, 100, 0.05, -2.0, -1.0))


def _free_poses(occupancy: OccupancyGrid, k: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ys, xs = np.nonzero(occupancy.free_mask())
    pick = rng.choice(xs.size, size=k, replace=False)
    x, y = occupancy.geometry.cell_center(xs[pick], ys[pick])
    x = x + rng.uniform(-0.02, 0.02, k)
    y = y + rng.uniform(-0.02, 0.02, k)
    return np.stack([x, y, rng.uniform(-np.pi, np.pi, k)], axis=1)


def _mismatches(occupancy: OccupancyGrid, poses: np.ndarray, config) -> int:
    diff = seen = 0
    for pose in poses:
        edge = near_cone_edge(occupancy, pose, config)
        mask = core.view_mask(occupancy, pose, config) & ~edge
        ref = view_mask_numpy(occupancy, pose, config) & ~edge
        diff += int((mask ^ ref).sum())
        seen += int(ref.sum())
    assert seen > 0
    return diff


def test_masks_are_exact_in_a_room():
    occupancy = _room_with_obstacles(3)
    config = core.ViewMaskConfig(max_range_m=2.0)
    assert _mismatches(occupancy, _free_poses(occupancy, 20, 4), config) == 0
    config = core.ViewMaskConfig(max_range_m=2.0, unknown_is_transparent=False)
    assert _mismatches(occupancy, _free_poses(occupancy, 20, 6), config) == 0


def test_masks_are_exact_in_the_small_house(shared_worlds):
    occupancy = load_map_server(
        shared_worlds / "small_house" / "maps" / "turtlebot3_waffle_pi" / "map.yaml"
    )
    config = core.ViewMaskConfig(max_range_m=2.5)
    assert _mismatches(occupancy, _free_poses(occupancy, 8, 5), config) == 0


def test_view_mask_sees_the_room_and_nothing_behind_a_wall():
    data = np.zeros((100, 120), dtype=np.int8)
    data[:, 70] = 100  # a wall across the map
    occupancy = OccupancyGrid(data, GridGeometry(120, 100, 0.05, -2.0, -1.0))
    x, y = occupancy.geometry.cell_center(40, 50)
    mask = core.view_mask(occupancy, (x, y, 0.0), core.ViewMaskConfig(hfov_rad=2 * np.pi))
    assert mask.dtype == bool and mask.shape == (100, 120)
    assert mask[:, :70].sum() > 5000
    assert mask[45:56, 70].all()  # the wall's face
    assert not mask[:, 71:].any()


def test_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="hfov_rad"):
        core.ViewMaskConfig(hfov_rad=0.0)
    with pytest.raises(ConfigError, match="hfov_rad"):
        core.ViewMaskConfig(hfov_rad=7.0)
    with pytest.raises(ConfigError, match="min_range_m"):
        core.ViewMaskConfig(min_range_m=5.0, max_range_m=5.0)
    with pytest.raises(ConfigError, match="max_range_m"):
        core.ViewMaskConfig(max_range_m=float("nan"))
    with pytest.raises(ConfigError, match="occupied_threshold"):
        core.ViewMaskConfig(occupied_threshold=0)
    with pytest.raises(ConfigError, match="min_visible_cells"):
        core.PoseScorerConfig(min_visible_cells=-1)
    with pytest.raises(ConfigError, match="num_threads"):
        core.PoseScorerConfig(num_threads=-2)
    assert core.ViewMaskConfig(hfov_rad=2 * np.pi).hfov_rad == 2 * np.pi


def test_view_mask_rejects_bad_poses():
    occupancy = _room_with_obstacles(3)
    with pytest.raises(ValueError, match="pose"):
        core.view_mask(occupancy, (np.nan, 0.0, 0.0))
    with pytest.raises(ValueError, match="pose"):
        core.view_mask(occupancy, (0.0, 0.0))
    with pytest.raises(ValueError, match="occupancy"):
        core.view_mask(occupancy.data, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="occupancy"):
        core._core.view_mask(
            occupancy.data[:, ::2], core.core_geometry(occupancy.geometry), (0, 0, 0),
            core.ViewMaskConfig().to_core(),
        )
