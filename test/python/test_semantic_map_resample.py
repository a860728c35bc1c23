"""SemanticMap.align_to on grids off its lattice: shifted by a fraction of a cell, rescaled,
grown on every side. Every fused feature is kept (issue 12 item 2, issue 13 defect 2)."""
import numpy as np
import pytest

from segue.grid import GridGeometry, OccupancyGrid
from segue.mapping import SemanticMap, SemanticMapConfig
from segue.mapping import metrics as map_metrics
from segue.perception.heads import LinearHead

GEO = GridGeometry(60, 40, 0.05, -1.5, -1.0)


def make_head(rng, n=12, m=20):
    return LinearHead((0.5 * rng.standard_normal((m, n))).astype(np.float32),
                      (0.1 * rng.standard_normal(m)).astype(np.float32), name="test")


def filled_map(rng, head, geometry=GEO, frames=4, k=600):
    smap = SemanticMap(geometry, head, SemanticMapConfig())
    x0, x1, y0, y1 = geometry.extent_m
    for _ in range(frames):
        pts = np.c_[rng.uniform(x0 + 0.2, x1 - 0.2, k), rng.uniform(y0 + 0.2, y1 - 0.2, k),
                    np.zeros(k)]
        smap.integrate(pts, rng.standard_normal((k, head.feature_dim)).astype(np.float32))
    return smap


def stored(smap):
    """(x, y) centres [m], features (k, N) float32, weights of every stored cell."""
    cells = smap.cell_arrays()
    g = smap.geometry
    ox, oy = smap.window_origin
    x, y = g.cell_center(cells["gx"] - ox, cells["gy"] - oy)
    slots = np.arange(cells["gx"].size)
    return x, y, smap._store.features(slots), cells["weight"], cells


def test_fractional_shift_keeps_every_cell_bit_for_bit(rng):
    head = make_head(rng)
    smap = filled_map(rng, head)
    x, y, feats, w, cells = stored(smap)
    n = smap.num_observed_cells
    shifted = GridGeometry(61, 41, 0.05, -1.513, -0.987)  # cartographer-style: off the lattice
    assert not smap.is_on_lattice(shifted)
    assert smap.align_to(shifted) == 0
    assert smap.geometry == shifted and smap.num_observed_cells == n
    # each cell moved to the cell under its old centre (at most half a cell away), unchanged
    cx, cy = shifted.world_to_cell(x, y)
    np.testing.assert_array_equal(smap.features_at(cx, cy), feats)
    np.testing.assert_array_equal(smap.weight_grid()[cy, cx], w)
    np.testing.assert_array_equal(smap.score_grid()[cy, cx], cells["score"])
    np.testing.assert_array_equal(smap.class_map()[cy, cx], cells["classes"])
    nx, ny = shifted.cell_center(cx, cy)
    assert np.abs(nx - x).max() <= 0.025 + 1e-9 and np.abs(ny - y).max() <= 0.025 + 1e-9
    assert smap.feature_mask().sum() == n
    # fusion goes on, on the new lattice
    st = smap.integrate(np.array([[-1.5, -0.98, 0.0]]), np.ones((1, head.feature_dim),
                                                                np.float32))
    assert st.points_fused == 1 and smap.feature_mask()[0, 0]
    # the case: an origin of -5.013 on a 0.05 grid after one at -5.0
    m2 = filled_map(rng, head, GridGeometry(100, 100, 0.05, -5.0, -5.0), frames=1)
    n2 = m2.num_observed_cells
    m2.align_to(GridGeometry(101, 101, 0.05, -5.013, -5.013))
    assert m2.num_observed_cells == n2 == m2.feature_mask().sum()


def test_coarser_grid_merges_by_weighted_mean(rng):
    head = make_head(rng)
    smap = filled_map(rng, head)
    x, y, feats, w, cells = stored(smap)
    total_w = float(w.sum())
    coarse = GridGeometry(30, 20, 0.1, -1.5, -1.0)
    info = smap.resample_to(coarse)
    assert info["cells_before"] == len(x) and info["merged"] > 0
    assert smap.geometry == coarse
    # every old cell fed the coarse cell under its centre; the weights add up
    cx, cy = coarse.world_to_cell(x, y)
    assert smap.feature_mask()[cy, cx].all()
    np.testing.assert_allclose(smap.weight_grid().sum(), total_w, rtol=1e-6)
    # one coarse cell: the weighted mean of its old cells, score/class from the head
    key = cy * coarse.width + cx
    k = np.bincount(key).argmax()
    sel = key == k
    want = (feats[sel] * w[sel, None]).sum(0) / w[sel].sum()
    got = smap.features_at([k % coarse.width], [k // coarse.width])[0]
    np.testing.assert_allclose(got, want, atol=2e-3)
    lg = head.logits(got[None])[0]
    assert smap.class_map()[k // coarse.width, k % coarse.width] == lg.argmax()
    p = np.exp(lg - lg.max())
    p /= p.sum()
    ent = -(p * np.log(p)).sum() / np.log(head.num_classes)
    assert smap.score_grid()[k // coarse.width, k % coarse.width] == pytest.approx(ent, abs=1e-4)


def test_finer_grid_splits_cells_and_round_trips(rng):
    head = make_head(rng)
    coarse = GridGeometry(30, 20, 0.1, -1.5, -1.0)
    smap = filled_map(rng, head, coarse)
    x, y, feats, w, _ = stored(smap)
    n = smap.num_observed_cells
    fine = GridGeometry(60, 40, 0.05, -1.5, -1.0)
    info = smap.resample_to(fine)
    assert info["cells_after"] == 4 * n and info["split"] == n and info["merged"] == 0
    # each fine cell holds the feature of the coarse cell that contains it
    for dx in (-0.025, 0.025):
        for dy in (-0.025, 0.025):
            cx, cy = fine.world_to_cell(x + dx, y + dy)
            np.testing.assert_array_equal(smap.features_at(cx, cy), feats)
    # and back to 0.1 m: the same features (the mean of four equal ones) and 4x the weight
    smap.align_to(coarse)
    assert smap.num_observed_cells == n
    cx, cy = coarse.world_to_cell(x, y)
    np.testing.assert_allclose(smap.features_at(cx, cy), feats, atol=1e-6)
    np.testing.assert_allclose(smap.weight_grid()[cy, cx], 4 * w, rtol=1e-6)


def test_rescaled_005_to_01_keeps_coverage(rng):
    head = make_head(rng)
    smap = filled_map(rng, head)
    x, y, _, _, _ = stored(smap)
    occ_fine = OccupancyGrid(np.zeros(GEO.shape, np.int8), GEO)
    coarse = GridGeometry(31, 21, 0.1, -1.55, -1.05)  # another resolution, off the lattice too
    occ_coarse = OccupancyGrid(np.zeros(coarse.shape, np.int8), coarse)
    # metrics on a grid the map has not followed yet do not fail
    cov = map_metrics.coverage(smap, occ_coarse)
    assert 0 < cov <= 1
    smap.align_to(coarse)
    cx, cy = coarse.world_to_cell(x, y)
    has = np.zeros(coarse.shape, bool)
    has[cy, cx] = True
    np.testing.assert_array_equal(smap.feature_mask(), has)
    assert map_metrics.summary(smap, occ_coarse)["feature_cells"] == has.sum()
    assert map_metrics.coverage(smap, occ_fine) > 0


def test_grown_on_every_side_off_lattice(rng):
    head = make_head(rng)
    smap = filled_map(rng, head)
    x, y, feats, _, _ = stored(smap)
    n = smap.num_observed_cells
    grown = GridGeometry(130, 110, 0.05, -3.507, -2.993)  # grows left, down, right, up
    assert smap.align_to(grown) == 0
    cx, cy = grown.world_to_cell(x, y)
    np.testing.assert_array_equal(smap.features_at(cx, cy), feats)
    assert smap.feature_mask().sum() == n
    # then a smaller off-lattice window: hidden cells are kept, and come back
    small = GridGeometry(20, 20, 0.05, -0.511, -0.489)
    outside = smap.align_to(small)
    assert outside == n - smap.feature_mask().sum() > 0
    smap.align_to(grown)
    np.testing.assert_array_equal(smap.features_at(cx, cy), feats)


def test_resampled_map_saves_and_loads(rng, tmp_path):
    head = make_head(rng)
    smap = filled_map(rng, head)
    g = GridGeometry(40, 30, 0.1, -2.013, -1.52)
    smap.align_to(g)
    smap.save(tmp_path / "m")
    back = SemanticMap.load(tmp_path / "m.npz", head)
    back.align_to(g)
    np.testing.assert_array_equal(back.feature_mask(), smap.feature_mask())
    np.testing.assert_array_equal(back.class_map(), smap.class_map())


def test_checkpoint_convergence_after_resampling(rng):
    head = make_head(rng)
    smap = filled_map(rng, head)
    smap.checkpoint()
    smap.align_to(GridGeometry(60, 40, 0.05, -1.52, -1.01))
    assert smap.pending_checkpoint_cells == 0
    pts = np.array([[0.0, 0.0, 0.0]])
    smap.integrate(pts, rng.standard_normal((1, head.feature_dim)).astype(np.float32))
    assert smap.pending_checkpoint_cells == 1
    st = smap.checkpoint()
    assert st["cells_tested"] + st["cells_registered"] == 1
