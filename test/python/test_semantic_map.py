"""SemanticMap: the C++ store against the numpy reference, drops, growth, convergence, memory."""
import math

import numpy as np
import pytest

from segue.config import ConfigError
from segue.grid import GridGeometry
from segue.mapping import SemanticMap, SemanticMapConfig
from segue.perception.heads import LinearHead
from segue.testing.fusion import ReferenceFusion, normalized_entropy


def make_head(rng, n=16, m=150, scale=0.3):
    return LinearHead((scale * rng.standard_normal((m, n))).astype(np.float32),
                      (0.1 * rng.standard_normal(m)).astype(np.float32), name="test")


def random_frame(rng, k, n, geometry, extent=0.8):
    x0, x1, y0, y1 = geometry.extent_m
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    pts = np.c_[rng.uniform(cx - extent * (cx - x0), cx + extent * (x1 - cx), k),
                rng.uniform(cy - extent * (cy - y0), cy + extent * (y1 - cy), k),
                rng.uniform(0, 2, k)]
    return pts, rng.standard_normal((k, n)).astype(np.float32)


GEO = GridGeometry(40, 30, 0.1, -2.0, -1.5)


@pytest.mark.parametrize("test", ["update", "checkpoint"])
@pytest.mark.parametrize("mode", ["logits", "no_logits", "fp16", "weights"])
def test_matches_numpy_reference(rng, mode, test):
    head = make_head(rng)
    smap = SemanticMap(GEO, head, SemanticMapConfig(convergence_test=test))
    ref = ReferenceFusion(GEO, head, convergence_test=test)
    for k in range(9):
        pts, feats = random_frame(rng, 800, head.feature_dim, GEO)
        lg = head.logits(feats) if mode != "no_logits" else None
        w = rng.uniform(0.2, 2.0, len(pts)).astype(np.float32) if mode == "weights" else None
        f_in = feats.astype(np.float16) if mode == "fp16" else feats
        stats = smap.integrate(pts, f_in, weights=w, logits=lg)
        ref.integrate(pts, f_in.astype(np.float32), logits=lg, weights=w)
        assert stats.points_fused == len(pts)
        if k % 2 == 1:  # an explicit checkpoint after every second frame
            st = smap.checkpoint()
            assert abs(st["cells_converged"] - ref.checkpoint()) <= 2
    if test == "checkpoint":
        assert 0 < smap.converged_mask().sum() < smap.feature_mask().sum()
    np.testing.assert_array_equal(smap.feature_mask(), ref.feature_mask())
    np.testing.assert_allclose(smap.score_grid(), ref.score_grid(), atol=2e-5)
    np.testing.assert_array_equal(smap.class_map(), ref.class_map())
    # converged flags agree except where the ratio test is within rounding of its threshold
    diff = smap.converged_mask() != ref.converged_mask()
    assert diff.sum() <= 2
    cy, cx = np.nonzero(smap.feature_mask())
    got = smap.features_at(cx, cy)
    want = ref.features.reshape(GEO.height, GEO.width, -1)[cy, cx].astype(np.float32)
    np.testing.assert_allclose(got, want, atol=1e-3)
    np.testing.assert_allclose(smap.weight_grid()[cy, cx],
                               ref.weight.reshape(GEO.shape)[cy, cx], rtol=1e-5)
    got_l = smap.logits_at(cx, cy)
    want_l = ref.logits.reshape(GEO.height, GEO.width, -1)[cy, cx]
    np.testing.assert_allclose(got_l, want_l, atol=2e-4)


def test_running_mean_and_fp16_storage(rng):
    head = make_head(rng, n=8)
    smap = SemanticMap(GEO, head)
    p = np.array([[0.05, 0.05, 0.0]])
    feats = rng.standard_normal((5, 8)).astype(np.float32)
    for f in feats:
        smap.integrate(p, f[None])
    cx, cy = GEO.world_to_cell(0.05, 0.05)
    # each update re-stores fp16(a * fp16(old) + b * new): replay that exactly
    x = np.zeros(8, np.float32)
    for i, f in enumerate(feats):
        x = ((i / (i + 1)) * x.astype(np.float32) + (1 / (i + 1)) * f).astype(np.float16)
    np.testing.assert_array_equal(smap.features_at([cx], [cy])[0], x.astype(np.float32))
    np.testing.assert_allclose(smap.features_at([cx], [cy])[0], feats.mean(0), atol=3e-3)
    assert smap.weight_grid()[cy, cx] == 5
    s = head.normalized_entropy(feats.mean(0))
    assert smap.score_grid()[cy, cx] == pytest.approx(float(s), abs=2e-3)
    assert smap.entropy_nats()[cy, cx] == pytest.approx(float(s) * math.log(150), abs=1e-2)


def test_empty_cells_score_one_and_ln150(rng):
    smap = SemanticMap(GEO, make_head(rng))
    assert (smap.score_grid() == 1).all()
    assert np.allclose(smap.entropy_nats(), math.log(150))
    assert (smap.class_map() == -1).all() and not smap.feature_mask().any()
    assert smap.num_observed_cells == 0
    assert smap.score_grid().flags.writeable is False


def test_bad_points_are_dropped_and_counted(rng):
    head = make_head(rng)
    smap = SemanticMap(GEO, head)
    pts, feats = random_frame(rng, 10, head.feature_dim, GEO)
    pts[0, 0] = np.nan
    pts[1, 1] = np.inf
    pts[2] = [50.0, 0.0, 0.0]  # outside
    feats[3, 5] = np.nan
    lg = head.logits(feats)
    lg[4, 7] = np.inf
    w = np.ones(10, np.float32)
    w[5] = 0.0
    w[6] = np.nan
    st = smap.integrate(pts, feats, weights=w, logits=lg)
    assert st.dropped_nonfinite_point == 2
    assert st.dropped_outside_map == 1
    assert st.dropped_bad_weight == 2
    assert st.dropped_nonfinite_feature == 2
    assert st.points_fused == 3
    assert st.dropped + st.points_fused == st.points_in
    # only the good points' cells exist, and they hold finite features
    good = [7, 8, 9]
    cx, cy = GEO.world_to_cell(pts[good, 0], pts[good, 1])
    assert smap.feature_mask()[cy, cx].all()
    assert smap.num_observed_cells == len({(a, b) for a, b in zip(cx, cy)})
    assert np.isfinite(smap.features_at(cx, cy)).all()
    assert np.isfinite(smap.score_grid()).all()


def test_bad_observation_does_not_touch_a_cell_with_good_ones(rng):
    head = make_head(rng)
    smap = SemanticMap(GEO, head)
    p = np.array([[0.05, 0.05, 0.0], [0.06, 0.06, 0.0]])
    f = rng.standard_normal((2, head.feature_dim)).astype(np.float32)
    smap.integrate(p[:1], f[:1])
    before = smap.features_at(*GEO.world_to_cell(0.05, 0.05))
    bad = f.copy()
    bad[1, :] = np.inf
    st = smap.integrate(p, bad)
    assert st.dropped_nonfinite_feature == 1 and st.points_fused == 1
    after = smap.features_at(*GEO.world_to_cell(0.05, 0.05))
    np.testing.assert_allclose(after, (before + f[:1]) / 2, atol=2e-3)
    # overflow to Inf in the sum: the whole cell's contribution is dropped
    huge = np.full((2, head.feature_dim), 3e38, np.float32)
    st = smap.integrate(p, huge)
    assert st.dropped_nonfinite_feature == 2 and st.points_fused == 0
    np.testing.assert_array_equal(smap.features_at(*GEO.world_to_cell(0.05, 0.05)), after)
    # values beyond the fp16 range saturate in storage instead of becoming Inf
    p2 = np.array([[1.05, 1.05, 0.0]])
    smap.integrate(p2, np.full((1, head.feature_dim), 1e6, np.float32))
    stored = smap.features_at(*GEO.world_to_cell(1.05, 1.05))
    assert np.isfinite(stored).all() and stored.max() == 65504.0


def test_growth_and_shift_keep_every_feature(rng):
    head = make_head(rng)
    smap = SemanticMap(GEO, head)
    for _ in range(3):
        smap.integrate(*random_frame(rng, 300, head.feature_dim, GEO))
    n = smap.num_observed_cells
    cy, cx = np.nonzero(smap.feature_mask())
    wx, wy = GEO.cell_center(cx, cy)
    feats = smap.features_at(cx, cy)
    scores = smap.score_grid()[cy, cx]
    conv = smap.converged_mask()[cy, cx]
    grown = GridGeometry(70, 55, 0.1, -4.5, -3.0)  # grows left, down, right and up
    assert smap.align_to(grown) == 0
    assert smap.geometry == grown
    gx, gy = grown.world_to_cell(wx, wy)
    np.testing.assert_array_equal(smap.features_at(gx, gy), feats)
    np.testing.assert_array_equal(smap.score_grid()[gy, gx], scores)
    np.testing.assert_array_equal(smap.converged_mask()[gy, gx], conv)
    assert smap.feature_mask().sum() == n
    # fusing after growth lands in the right cells
    st = smap.integrate(np.array([[-4.45, -2.95, 0.0]]), np.ones((1, head.feature_dim), np.float32))
    assert st.cells_new == 1 and smap.feature_mask()[0, 0]
    # a smaller grid hides cells but keeps them; growing back shows them again
    small = GridGeometry(10, 10, 0.1, -0.5, -0.5)
    outside = smap.align_to(small)
    assert outside == smap.num_observed_cells - smap.feature_mask().sum() > 0
    smap.align_to(grown)
    np.testing.assert_array_equal(smap.features_at(gx, gy), feats)
    assert smap.num_observed_cells == n + 1


def test_align_to_follows_misaligned_grids(rng):
    """Off the lattice or at another resolution the map resamples (test_semantic_map_resample
    has the details) instead of refusing, as it did before external maps."""
    head = make_head(rng)
    smap = SemanticMap(GEO, head)
    smap.integrate(*random_frame(rng, 300, head.feature_dim, GEO))
    n = smap.num_observed_cells
    g1 = GridGeometry(40, 30, 0.1, -2.03, -1.5)
    assert not smap.is_on_lattice(g1)
    smap.align_to(g1)
    assert smap.geometry == g1 and smap.num_observed_cells == n
    g2 = GridGeometry(80, 60, 0.05, -2.03, -1.5)
    smap.align_to(g2)
    assert smap.geometry == g2 and smap.num_observed_cells == 4 * n


def test_convergence_ratio_test_on_every_update(rng):
    head = make_head(rng, n=8)
    smap = SemanticMap(GEO, head, SemanticMapConfig(convergence_test="update"))
    p = np.array([[0.05, 0.05, 0.0]])
    cx, cy = GEO.world_to_cell(0.05, 0.05)
    f = rng.standard_normal((1, 8)).astype(np.float32)
    st = smap.integrate(p, f)
    assert st.cells_converged == 0 and smap.converged_mask()[cy, cx] == 0  # first: never
    st = smap.integrate(p, f)  # same observation: s0 == s1, ratio 1 < 1.1
    assert st.cells_converged == 1 and smap.converged_mask()[cy, cx] == 1
    w = smap.weight_grid()[cy, cx]
    smap.integrate(p, 3 * f)  # converged cells keep being updated and stay converged
    assert smap.weight_grid()[cy, cx] == w + 1 and smap.converged_mask()[cy, cx] == 1


def test_large_score_drop_does_not_converge(rng):
    n = 4
    w = np.zeros((150, n), np.float32)
    w[0, 0] = 1.0
    head = LinearHead(w, np.zeros(150, np.float32))
    smap = SemanticMap(GEO, head, SemanticMapConfig(convergence_test="update"))
    p = np.array([[0.05, 0.05, 0.0]])
    cx, cy = GEO.world_to_cell(0.05, 0.05)
    e = np.zeros((1, n), np.float32)
    e[0, 0] = 2.0
    smap.integrate(p, e)
    s0 = smap.score_grid()[cy, cx]
    smap.integrate(p, 20 * e)  # mean 11: much more confident
    s1 = smap.score_grid()[cy, cx]
    assert s0 / s1 > 1.1 and smap.converged_mask()[cy, cx] == 0
    lg = np.zeros((1, 150), np.float32)
    lg[0, 0] = 21.0
    assert s1 == pytest.approx(float(normalized_entropy(lg)[0]), abs=1e-5)


def _cam(x, y, yaw=0.0):
    """T_map_cam of a camera at (x, y, 0.55) whose optical axis points along yaw."""
    from segue.transforms import make_T

    c, s = np.cos(yaw), np.sin(yaw)
    # optical frame: z forward, x right, y down
    R = np.array([[s, 0.0, c], [-c, 0.0, s], [0.0, -1.0, 0.0]])
    return make_T(R, np.array([x, y, 0.55]))


def test_checkpoint_convergence_compares_distinct_viewpoints(rng):
    """Frames from one place never converge a cell, however many; the score at the next
    viewpoint is compared with the score at the last one; the first checkpoint only records."""
    head = make_head(rng, n=8)
    smap = SemanticMap(GEO, head, SemanticMapConfig(checkpoint_distance_m=1.0))
    p = np.array([[0.05, 0.05, 0.0]])
    cx, cy = GEO.world_to_cell(0.05, 0.05)
    f = rng.standard_normal((1, 8)).astype(np.float32)
    for _ in range(20):  # 20 identical frames (s0 == s1) from the same place
        st = smap.integrate(p, f, T_map_cam=_cam(0.0, 0.0))
        assert st.checkpoints == 0
    assert smap.converged_mask()[cy, cx] == 0 and smap.pending_checkpoint_cells == 1
    smap.integrate(p, f, T_map_cam=_cam(0.4, 0.3, 2.0))  # 0.5 m away, turned: no checkpoint
    assert smap.num_checkpoints == 0
    st = smap.integrate(p, f, T_map_cam=_cam(1.0, 0.1))  # 1 m: checkpoint (registers the cell)
    assert st.checkpoints == 1 and st.cells_converged == 0
    assert smap.converged_mask()[cy, cx] == 0 and smap.pending_checkpoint_cells == 1
    # next viewpoint: the same observation again, the score did not fall: converged
    st = smap.integrate(p, f, T_map_cam=_cam(2.0, 0.1))
    assert st.checkpoints == 1 and st.cells_converged == 1
    assert smap.converged_mask()[cy, cx] == 1
    w = smap.weight_grid()[cy, cx]
    smap.integrate(p, 3 * f, T_map_cam=_cam(2.0, 0.1))  # converged cells keep being updated
    assert smap.weight_grid()[cy, cx] == w + 1 and smap.converged_mask()[cy, cx] == 1


def test_checkpoint_keeps_cells_whose_score_falls_and_skips_unseen_ones():
    n = 4
    w = np.zeros((150, n), np.float32)
    w[0, 0] = 1.0
    head = LinearHead(w, np.zeros(150, np.float32))
    smap = SemanticMap(GEO, head)
    a, b = np.array([[0.05, 0.05, 0.0]]), np.array([[1.05, 0.55, 0.0]])
    e = np.zeros((1, n), np.float32)
    e[0, 0] = 2.0
    smap.integrate(np.r_[a, b], np.r_[e, e])
    assert smap.checkpoint()["cells_registered"] == 2
    smap.integrate(a, 6 * e)  # a: a much better view from a new viewpoint (mean 7); b: not seen
    st = smap.checkpoint()
    assert st == {"cells_tested": 1, "cells_converged": 0, "cells_registered": 0}
    assert smap.converged_mask().sum() == 0
    smap.integrate(a, 3.5 * e)  # keeps the mean at 7: the score stops falling
    assert smap.checkpoint()["cells_converged"] == 1
    assert smap.converged_mask()[GEO.world_to_cell(0.05, 0.05)[::-1]] == 1
    # b was never seen again: untested, still not converged
    assert smap.converged_mask()[GEO.world_to_cell(1.05, 0.55)[::-1]] == 0


def test_checkpoint_by_angle_and_after_loading(rng, tmp_path):
    head = make_head(rng, n=8)
    cfg = SemanticMapConfig(checkpoint_distance_m=5.0, checkpoint_angle_rad=1.0)
    smap = SemanticMap(GEO, head, cfg)
    p = np.array([[0.05, 0.05, 0.0]])
    f = rng.standard_normal((1, 8)).astype(np.float32)
    smap.integrate(p, f, T_map_cam=_cam(0.0, 0.0, 0.0))
    assert smap.integrate(p, f, T_map_cam=_cam(0.0, 0.0, 0.9)).checkpoints == 0
    assert smap.integrate(p, f, T_map_cam=_cam(0.0, 0.0, -1.1)).checkpoints == 1  # turned 1.1
    assert smap.integrate(p, f, T_map_cam=_cam(0.0, 0.0, -0.5)).checkpoints == 0
    assert smap.integrate(p, f, T_map_cam=_cam(0.0, 0.0, 0.0)).checkpoints == 1
    assert smap.converged_mask().sum() == 1
    # loading: a stored cell's reference is its saved score (the next checkpoint tests it)
    other = SemanticMap(GEO, head)
    q = np.array([[0.55, 0.55, 0.0]])
    other.integrate(q, f)
    other.checkpoint()
    other.save(tmp_path / "m")
    loaded = SemanticMap.load(tmp_path / "m", head)
    assert loaded.config.convergence_test == "checkpoint"
    loaded.integrate(q, f)
    assert loaded.checkpoint()["cells_converged"] == 1
    with pytest.raises(ValueError, match="4x4"):
        smap.observe_viewpoint(np.eye(3))


def test_only_touched_cells_change(rng):
    head = make_head(rng)
    smap = SemanticMap(GEO, head)
    smap.integrate(*random_frame(rng, 500, head.feature_dim, GEO))
    before_s = smap.score_grid(copy=True)
    before_c = smap.converged_mask(copy=True)
    pts = np.array([[0.05, 0.05, 0.0], [0.55, 0.25, 0.0]])
    smap.integrate(pts, rng.standard_normal((2, head.feature_dim)).astype(np.float32))
    changed = (smap.score_grid() != before_s) | (smap.converged_mask() != before_c)
    cx, cy = GEO.world_to_cell(pts[:, 0], pts[:, 1])
    allowed = np.zeros(GEO.shape, bool)
    allowed[cy, cx] = True
    assert not (changed & ~allowed).any()


def test_distance_weighted_fusion(rng):
    head = make_head(rng, n=8)
    cfg = SemanticMapConfig(fusion="distance_weighted", distance_weight_half_m=2.0)
    smap = SemanticMap(GEO, head, cfg)
    p = np.array([[0.05, 0.05, 0.0], [0.05, 0.05, 0.0]])
    f = rng.standard_normal((2, 8)).astype(np.float32)
    r = np.array([1.0, 4.0])
    with pytest.raises(ValueError, match="ranges_m"):
        smap.integrate(p, f)
    smap.integrate(p, f, ranges_m=r)
    w = 1 / (1 + (r / 2.0) ** 2)
    want = (w[:, None] * f).sum(0) / w.sum()
    got = smap.features_at(*GEO.world_to_cell(0.05, 0.05))[0]
    np.testing.assert_allclose(got, want, atol=3e-3)
    assert smap.weight_grid()[GEO.world_to_cell(0.05, 0.05)[::-1]] == pytest.approx(w.sum())


def test_small_logit_cache_recomputes_from_features(rng):
    head = make_head(rng)
    smap = SemanticMap(GEO, head, SemanticMapConfig(logit_cache_cells=8))
    ref = ReferenceFusion(GEO, head)
    misses = 0
    for _ in range(5):
        pts, feats = random_frame(rng, 400, head.feature_dim, GEO)
        lg = head.logits(feats)
        misses += smap.integrate(pts, feats, logits=lg).logit_cache_misses
        ref.integrate(pts, feats, logits=lg)
    assert misses > 0
    np.testing.assert_allclose(smap.score_grid(), ref.score_grid(), atol=2e-3)


def test_memory_per_observed_cell(rng):
    n = 384
    head = make_head(rng, n=n)
    geo = GridGeometry(256, 160, 0.05)
    smap = SemanticMap(geo, head, SemanticMapConfig(chunk_cells=4096))
    cells = geo.size  # 40960 = 10 chunks exactly
    idx = np.arange(cells)
    smap._store.add_cells((idx % geo.width).astype(np.int32), (idx // geo.width).astype(np.int32),
                          np.ones(cells, np.float32), np.full(cells, 0.5, np.float32),
                          np.zeros(cells, np.int16), np.zeros(cells, np.uint8),
                          np.zeros((cells, n), np.float16))
    assert smap.num_observed_cells == cells
    per_cell = smap.slot_bytes() / cells
    assert per_cell <= 1.25 * n * 2
    # whole map: slots + dense grids + logit cache (a constant) + head
    assert smap.memory_bytes() <= 1.25 * cells * n * 2 + 16 * 2**20


def test_input_validation(rng):
    head = make_head(rng)
    smap = SemanticMap(GEO, head)
    pts, feats = random_frame(rng, 5, head.feature_dim, GEO)
    with pytest.raises(ValueError, match="features must be"):
        smap.integrate(pts, feats[:, :3])
    with pytest.raises(ValueError, match="logits must be"):
        smap.integrate(pts, feats, logits=np.zeros((5, 3), np.float32))
    with pytest.raises(ValueError, match="points_map"):
        smap.integrate(pts[:, 0], feats)
    with pytest.raises(ConfigError):
        SemanticMapConfig(fusion="median")
    with pytest.raises(ConfigError):
        SemanticMapConfig(convergence_ratio=1.0)
    with pytest.raises(ConfigError, match="convergence_test"):
        SemanticMapConfig(convergence_test="often")
    with pytest.raises(ConfigError, match="checkpoint_distance_m"):
        SemanticMapConfig(checkpoint_distance_m=0.0)


def test_checkpoint_state_of_every_cell_survives_save_and_load(rng, tmp_path):
    """A mapper restarted from a checkpoint file goes on exactly as the one that wrote it: each
    cell's score at the last convergence checkpoint (NaN before its first) and whether it was
    updated since are saved, so pending cells are tested at the next checkpoint, not a later one."""
    head = make_head(rng)
    cfg = SemanticMapConfig(convergence_test="checkpoint")
    smap = SemanticMap(GEO, head, cfg)
    frames = [random_frame(rng, 600, head.feature_dim, GEO, extent=0.5 + 0.1 * k)
              for k in range(8)]
    for k in range(4):
        smap.integrate(*frames[k])
        if k % 2 == 1:
            smap.checkpoint()
    smap.integrate(*frames[4])  # updated since the last checkpoint: pending
    before = smap.cell_arrays()
    assert before["checkpoint_pending"].any() and not before["checkpoint_pending"].all()
    assert np.isnan(before["checkpoint_ref"]).any()  # cells first seen in frame 4
    assert smap.pending_checkpoint_cells == int(before["checkpoint_pending"].sum())
    smap.save(tmp_path / "m")
    loaded = SemanticMap.load(tmp_path / "m", head, cfg)
    after = loaded.cell_arrays()
    for key in before:
        np.testing.assert_array_equal(after[key], before[key], err_msg=key)
    assert loaded.pending_checkpoint_cells == smap.pending_checkpoint_cells
    for m in (smap, loaded):  # the same future on both
        st = m.checkpoint()
        m.integrate(*frames[5])
        m.integrate(*frames[6])
        st = m.checkpoint()
    assert st["cells_converged"] > 0
    np.testing.assert_array_equal(loaded.converged_mask(), smap.converged_mask())
    np.testing.assert_array_equal(loaded.score_grid(), smap.score_grid())


def test_maps_saved_without_checkpoint_state_still_load(rng, tmp_path):
    head = make_head(rng, n=8)
    smap = SemanticMap(GEO, head)
    smap.integrate(*random_frame(rng, 200, 8, GEO))
    npz = smap.save(tmp_path / "m")
    with np.load(npz) as z:  # an older file: no checkpoint_ref / checkpoint_pending members
        arrays = {k: z[k] for k in z.files if not k.startswith("checkpoint_")}
    np.savez(npz, **arrays)
    loaded = SemanticMap.load(tmp_path / "m", head)
    cells = loaded.cell_arrays()
    np.testing.assert_array_equal(cells["checkpoint_ref"], cells["score"])  # reference = score
    assert not cells["checkpoint_pending"].any()
    arrays.pop("score")  # ... but only one of the two state arrays is a broken file
    np.savez(npz, score=smap.cell_arrays()["score"],
             checkpoint_ref=smap.cell_arrays()["checkpoint_ref"], **arrays)
    with pytest.raises(ValueError, match="checkpoint_pending"):
        SemanticMap.load(tmp_path / "m", head)
