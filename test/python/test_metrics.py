"""Coverage and average entropy on a small hand-computed map."""
import math

import numpy as np
import pytest
from metric_doubles import entropy_of, one_hot_head

from segue.grid import GridGeometry, OccupancyGrid
from segue.mapping import SemanticMap, metrics

LN150 = math.log(150)




@pytest.fixture
def setup():
    geo = GridGeometry(4, 3, 1.0)
    # 12 cells: row 0 free free occ unknown; row 1 free unknown unknown occ; row 2 all unknown
    occ = np.full((3, 4), -1, np.int8)
    occ[0, :3] = [0, 0, 100]
    occ[1, 0] = 0
    occ[1, 3] = 100
    grid = OccupancyGrid(occ, geo)
    smap = SemanticMap(geo, one_hot_head())
    # features: cell (0,0) x=(5,0); cell (2,0) x=(0,3); cell (1,1) (unknown) x=(1,1); (3,2) unknown
    pts = np.array([[0.5, 0.5, 0], [2.5, 0.5, 0], [1.5, 1.5, 0], [3.5, 2.5, 0]])
    feats = np.array([[5, 0], [0, 3], [1, 1], [2, 2]], np.float32)
    smap.integrate(pts, feats)
    return smap, grid


def test_coverage_counts_known_cells_with_features(setup):
    smap, grid = setup
    # known: (0,0) (1,0) (2,0) (0,1) (3,1) = 5; with a feature: (0,0), (2,0) = 2
    assert metrics.coverage(smap, grid) == pytest.approx(2 / 5)


def test_average_entropy_counts_ln150_for_known_cells_without_feature(setup):
    smap, grid = setup
    l1 = [5.0] + [0.0] * 149
    l2 = [0.0, 3.0] + [0.0] * 148
    want = (entropy_of(l1) + entropy_of(l2) + 3 * LN150) / 5
    assert metrics.average_entropy(smap, grid) == pytest.approx(want, rel=1e-4)
    assert LN150 == pytest.approx(5.0106, abs=1e-4)
    s = metrics.summary(smap, grid)
    assert s["known_cells"] == 5 and s["feature_cells"] == 2
    assert s["coverage"] == pytest.approx(0.4)
    assert s["average_entropy_nats"] == pytest.approx(want, rel=1e-4)


def test_decomposition_h_is_the_mean_entropy_of_known_feature_cells(setup):
    """E = (1 - C) ln 150 + C h: h from C and E (segue.eval.paper.feature_entropy, the report's
    column) equals the mean entropy of the known cells holding a feature, measured directly;
    the unknown cells' features count in neither."""
    from segue.eval.paper import feature_entropy

    smap, grid = setup
    s = metrics.summary(smap, grid)
    direct = (entropy_of([5.0] + [0.0] * 149) + entropy_of([0.0, 3.0] + [0.0] * 148)) / 2
    h = feature_entropy(s["coverage"], s["average_entropy_nats"])
    assert h == pytest.approx(direct, rel=1e-4)
    known = grid.known_mask() & smap.feature_mask()
    assert h == pytest.approx(float(smap.entropy_nats()[known].mean()), rel=1e-4)


def test_empty_and_fully_unknown_maps(setup):
    smap, grid = setup
    empty = SemanticMap(grid.geometry, one_hot_head())
    assert metrics.coverage(empty, grid) == 0.0
    assert metrics.average_entropy(empty, grid) == pytest.approx(LN150, rel=1e-6)
    unknown = OccupancyGrid.unknown(grid.geometry)
    assert metrics.coverage(smap, unknown) == 0.0
    assert math.isnan(metrics.average_entropy(smap, unknown))


def test_per_class_coverage_and_histogram(setup):
    smap, grid = setup
    truth = np.full((3, 4), -1, np.int16)
    truth[0, :3] = [0, 0, 1]  # wall wall building
    truth[1, 0] = 1
    truth[1, 3] = 3
    pcc = metrics.per_class_coverage(smap, grid, truth)
    assert pcc == {0: (1, 2, 0.5), 1: (1, 2, 0.5), 3: (0, 1, 0.0)}
    hist = metrics.class_histogram(smap, grid)
    assert hist[0] == 1 and hist[1] == 1 and hist.sum() == 2


def test_metrics_on_a_grown_occupancy_grid(setup):
    """The occupancy grid grew (origin moved by whole cells): metrics still match cells."""
    smap, grid = setup
    geo2 = GridGeometry(6, 5, 1.0, -1.0, -1.0)
    occ2 = np.full((5, 6), -1, np.int8)
    occ2[1:4, 1:5] = grid.data
    occ2[0, 0] = 0  # a new known cell without a feature
    grid2 = OccupancyGrid(occ2, geo2)
    assert metrics.coverage(smap, grid2) == pytest.approx(2 / 6)
    smap.align_to(geo2)
    assert metrics.coverage(smap, grid2) == pytest.approx(2 / 6)
    # a grid off the map's lattice (an external SLAM's): each of its cells takes the stored
    # cell under its centre, before and after the map follows it (resampling)
    off = OccupancyGrid(np.zeros((3, 4), np.int8), GridGeometry(4, 3, 1.0, 0.5, 0.0))
    before = metrics.coverage(smap, off)
    assert 0.0 < before <= 1.0
    smap.align_to(off.geometry)
    assert metrics.coverage(smap, off) == pytest.approx(before)
