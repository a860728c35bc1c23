import numpy as np
import pytest
from grid_reference import cellwise_resample

from segue.config import ConfigError
from segue.grid import (
    GridGeometry,
    OccupancyGrid,
    load_map_server,
    resample_aligned,
    save_map_server,
)


def test_world_cell_round_trip():
    g = GridGeometry(width=10, height=5, resolution_m=0.5, origin_x_m=-1.0, origin_y_m=2.0)
    cx, cy = g.world_to_cell([-1.0, -0.76, 3.99], [2.0, 2.49, 4.49])
    assert cx.tolist() == [0, 0, 9]
    assert cy.tolist() == [0, 0, 4]
    x, y = g.cell_center(cx, cy)
    assert np.allclose(x, [-0.75, -0.75, 3.75])
    assert np.allclose(y, [2.25, 2.25, 4.25])
    assert g.contains(cx, cy).all()
    assert not g.contains(10, 0)


def test_offsets_between_aligned_grids():
    a = GridGeometry(10, 10, 0.05, 0.0, 0.0)
    b = GridGeometry(4, 4, 0.05, 0.25, -0.10)
    assert a.offset_of(b) == (5, -2)
    with pytest.raises(ValueError):
        a.offset_of(GridGeometry(4, 4, 0.05, 0.26, 0.0))


@pytest.mark.parametrize("dst", [
    GridGeometry(20, 15, 0.05, -0.20, -0.40),  # grown on every side
    GridGeometry(5, 4, 0.05, 0.25, -0.10),  # a window inside
    GridGeometry(6, 6, 0.05, 0.40, 0.0),  # partly overlapping (right, top)
    GridGeometry(6, 6, 0.05, -0.15, -0.35),  # partly overlapping (left, bottom)
    GridGeometry(3, 3, 0.05, 5.0, 5.0),  # disjoint
    GridGeometry(9, 6, 0.05, 0.10, -0.20),  # the same grid
    GridGeometry(0, 4, 0.05, 0.10, -0.20),  # empty
])
def test_resample_aligned_matches_a_cellwise_copy(rng, dst):
    src = GridGeometry(9, 6, 0.05, 0.10, -0.20)
    for values, fill in ((rng.uniform(size=src.shape).astype(np.float32), np.nan),
                         (rng.integers(0, 9, src.shape).astype(np.int32), -1),
                         (rng.uniform(size=src.shape) < 0.5, False),
                         (rng.normal(size=src.shape + (3,)), 0.0)):  # trailing axes are kept
        got = resample_aligned(values, src, dst, fill)
        assert got.dtype == values.dtype
        np.testing.assert_array_equal(got, cellwise_resample(values, src, dst, fill))


def test_resample_aligned_round_trips_and_rejects_bad_input(rng):
    src = GridGeometry(9, 6, 0.05, 0.10, -0.20)
    values = rng.integers(1, 100, src.shape).astype(np.int16)
    big = GridGeometry(30, 20, 0.05, -0.50, -0.60)
    np.testing.assert_array_equal(resample_aligned(resample_aligned(values, src, big, 0), big,
                                                   src, 0), values)  # growth loses nothing
    with pytest.raises(ValueError, match="not aligned"):
        resample_aligned(values, src, GridGeometry(5, 5, 0.05, 0.12, 0.0), 0)
    with pytest.raises(ValueError, match="not aligned"):
        resample_aligned(values, src, GridGeometry(5, 5, 0.1, 0.1, -0.2), 0)
    with pytest.raises(ValueError, match="source grid"):
        resample_aligned(values[:, :-1], src, big, 0)


def test_bad_geometry_is_a_clear_error():
    with pytest.raises(ConfigError, match="resolution_m"):
        GridGeometry(3, 3, 0.0)


def test_occupancy_masks_and_shape_check():
    g = GridGeometry(3, 2, 0.1)
    grid = OccupancyGrid(np.array([[-1, 0, 64], [65, 100, 10]], dtype=np.int8), g)
    assert grid.known_mask().sum() == 5
    assert grid.occupied_mask().tolist() == [[False, False, False], [True, True, False]]
    assert grid.free_mask().sum() == 3
    with pytest.raises(ValueError, match="shape"):
        OccupancyGrid(np.zeros((3, 3), dtype=np.int8), g)


def test_map_server_round_trip(tmp_path):
    g = GridGeometry(4, 3, 0.05, -1.0, -2.0)
    data = np.array([[-1, 0, 100, 0], [0, 0, 100, -1], [100, 100, 0, 0]], dtype=np.int8)
    pgm, yml = save_map_server(OccupancyGrid(data, g), tmp_path / "map")
    back = load_map_server(yml)
    assert back.geometry == g
    assert np.array_equal(back.data, data)


def test_loads_the_shared_small_house_map(shared_worlds):
    grid = load_map_server(shared_worlds / "small_house/maps/turtlebot3_waffle_pi/map.yaml")
    assert grid.geometry.resolution_m == pytest.approx(0.05)
    assert grid.occupied_mask().sum() > 1000
    assert grid.free_mask().sum() > grid.occupied_mask().sum()
