"""segue.core.PoseScorer: batched equals one-by-one, shared headings equal separate cones, the
scores are those of the view masks, and bad input raises ValueError naming the argument."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from segue import core
from segue.grid import GridGeometry, OccupancyGrid
from segue.testing.view_mask import score_from_mask, score_numpy

SETTINGS = settings(
    derandomize=True, max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


def _scene(seed: int, width=160, height=120, resolution=0.05):
    rng = np.random.default_rng(seed)
    data = np.zeros((height, width), dtype=np.int8)
    for _ in range(width * height // 300):
        x, y = rng.integers(0, width), rng.integers(0, height)
        data[y : y + rng.integers(1, 6), x : x + rng.integers(1, 6)] = rng.choice([100, -1])
    occupancy = OccupancyGrid(data, GridGeometry(width, height, resolution, -3.0, 1.0))
    score = rng.uniform(0.0, 1.0, (height, width)).astype(np.float32)
    converged = (rng.uniform(size=(height, width)) < 0.25).astype(np.uint8)
    return occupancy, score, converged


def _poses(occupancy: OccupancyGrid, k: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x0, x1, y0, y1 = occupancy.geometry.extent_m
    return np.stack(
        [rng.uniform(x0, x1, k), rng.uniform(y0, y1, k), rng.uniform(-4, 4, k)], axis=1
    )


@st.composite
def scorer_cases(draw):
    width = draw(st.integers(5, 40))
    height = draw(st.integers(5, 40))
    occ = draw(arrays(np.int8, (height, width), elements=st.sampled_from([0, 0, 0, 100, -1])))
    score = draw(
        arrays(np.float32, (height, width), elements=st.sampled_from([0.0, 0.25, 0.5, 1.0]))
    )
    converged = draw(arrays(np.uint8, (height, width), elements=st.sampled_from([0, 0, 1])))
    geometry = GridGeometry(width, height, 0.1, 0.3, -0.4)
    k = draw(st.integers(1, 12))
    x0, x1, y0, y1 = geometry.extent_m
    poses = np.array(
        [
            [
                draw(st.floats(x0 - 0.2, x1 + 0.2)),
                draw(st.floats(y0 - 0.2, y1 + 0.2)),
                draw(st.floats(-7, 7)),
            ]
            for _ in range(k)
        ]
    )
    config = core.PoseScorerConfig(
        view=core.ViewMaskConfig(
            hfov_rad=draw(st.sampled_from([0.5, np.pi / 2, 3.0, 2 * np.pi])),
            max_range_m=draw(st.floats(0.15, 1.6)),
            min_range_m=draw(st.sampled_from([0.0, 0.0, 0.12])),
            unknown_is_transparent=draw(st.booleans()),
        ),
        min_visible_cells=draw(st.integers(0, 20)),
        num_threads=draw(st.sampled_from([1, 2])),
    )
    return OccupancyGrid(occ, geometry), score, converged, poses, config


@SETTINGS
@given(scorer_cases())
def test_batched_scores_equal_one_by_one_and_the_view_masks(case):
    occupancy, score, converged, poses, config = case
    scorer = core.PoseScorer(config)
    batch = scorer.score(occupancy, score, converged, poses)
    assert batch.mean.dtype == np.float32 and batch.count.dtype == np.int32
    assert batch.mean.shape == batch.count.shape == batch.total.shape == (len(poses),)
    for k, pose in enumerate(poses):
        one = scorer.score(occupancy, score, converged, pose[None, :].copy())
        assert one.mean[0] == batch.mean[k]
        assert one.count[0] == batch.count[k]
        assert one.total[0] == batch.total[k]
        mask = core.view_mask(occupancy, pose, config.view)
        mean, count, total = score_from_mask(mask, score, converged, config.min_visible_cells)
        assert batch.count[k] == count
        assert batch.total[k] == pytest.approx(total, abs=1e-5)
        assert batch.mean[k] == pytest.approx(mean, abs=1e-6)


@SETTINGS
@given(scorer_cases(), st.lists(st.floats(-7, 7), min_size=1, max_size=9))
def test_shared_headings_equal_separate_cones(case, yaws):
    occupancy, score, converged, poses, config = case
    scorer = core.PoseScorer(config)
    yaws = np.array(yaws)
    positions = np.ascontiguousarray(poses[:, :2])
    shared = scorer.score_headings(occupancy, score, converged, positions, yaws)
    assert shared.mean.shape == (len(poses), len(yaws))
    separate_poses = np.array([[x, y, yaw] for x, y in positions for yaw in yaws])
    separate = scorer.score(occupancy, score, converged, separate_poses)
    np.testing.assert_array_equal(shared.count.ravel(), separate.count)
    np.testing.assert_array_equal(shared.mean.ravel(), separate.mean)
    np.testing.assert_array_equal(shared.total.ravel(), separate.total)


def test_results_do_not_depend_on_the_thread_count():
    occupancy, score, converged = _scene(1)
    poses = _poses(occupancy, 300, 2)
    results = [
        core.PoseScorer(core.PoseScorerConfig(num_threads=t)).score(
            occupancy, score, converged, poses
        )
        for t in (1, 2, 3)
    ]
    for r in results[1:]:
        np.testing.assert_array_equal(r.mean, results[0].mean)
        np.testing.assert_array_equal(r.count, results[0].count)
    assert (results[0].count > 0).sum() > 100


def test_scores_equal_the_exact_reference():
    """The view mask is exact, so counts equal the numpy straight-segment reference's, and means
    agree to the fixed-point quantum (2^-24 per cell), on a cluttered map."""
    occupancy, score, converged = _scene(3)
    poses = _poses(occupancy, 30, 4)
    config = core.PoseScorerConfig()
    fast = core.PoseScorer(config).score(occupancy, score, converged, poses)
    ref = np.array([score_numpy(occupancy, score, converged, p, config.view) for p in poses])
    assert (ref[:, 1] > 50).sum() > 10
    np.testing.assert_array_equal(fast.count, ref[:, 1].astype(int))
    np.testing.assert_allclose(fast.mean, ref[:, 0], atol=1e-5)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_interval_sums_equal_the_cell_by_cell_sweep_bit_for_bit(seed):
    """The default scorer sums runs of cells with prefix sums; interval_sums=False walks cell by
    cell (the reference path). Masks, counts and fixed-point sums are the same, so means and
    totals are equal to the bit, and so is the best pose (argmax), for score and score_headings
    (enough poses that the call builds its tables)."""
    occupancy, score, converged = _scene(10 + seed, width=150 + 20 * seed)
    poses = _poses(occupancy, 600, 20 + seed)
    for transparent in (True, False):
        config = core.PoseScorerConfig(
            view=core.ViewMaskConfig(
                hfov_rad=[np.pi / 2, 1.3, 2 * np.pi, 2.2][seed],
                max_range_m=[5.0, 2.0, 3.0, 1.2][seed],
                min_range_m=0.3 if seed == 3 else 0.0,
                unknown_is_transparent=transparent,
            ),
            num_threads=1 + seed % 2,
        )
        fast = core.PoseScorer(config)
        cells = core.PoseScorer(config, interval_sums=False)
        a = fast.score(occupancy, score, converged, poses)
        b = cells.score(occupancy, score, converged, poses)
        np.testing.assert_array_equal(a.count, b.count)
        np.testing.assert_array_equal(a.mean.view(np.uint32), b.mean.view(np.uint32))
        np.testing.assert_array_equal(a.total.view(np.uint32), b.total.view(np.uint32))
        assert int(np.argmax(a.mean)) == int(np.argmax(b.mean))
        assert (a.count > 0).sum() > 300
        positions = np.ascontiguousarray(poses[:, :2])
        yaws = np.arange(8) * (np.pi / 4)
        ha = fast.score_headings(occupancy, score, converged, positions, yaws)
        hb = cells.score_headings(occupancy, score, converged, positions, yaws)
        np.testing.assert_array_equal(ha.count, hb.count)
        np.testing.assert_array_equal(ha.mean.view(np.uint32), hb.mean.view(np.uint32))


def test_one_scorer_serves_concurrent_threads():
    """The C++ work runs without the GIL; a scorer shared by threads gives the same results."""
    from concurrent.futures import ThreadPoolExecutor

    occupancy, score, converged = _scene(9)
    poses = _poses(occupancy, 200, 10)
    scorer = core.PoseScorer(core.PoseScorerConfig(num_threads=1))
    expected = scorer.score(occupancy, score, converged, poses)
    with ThreadPoolExecutor(4) as pool:
        results = list(
            pool.map(lambda _: scorer.score(occupancy, score, converged, poses), range(8))
        )
    for r in results:
        np.testing.assert_array_equal(r.mean, expected.mean)
        np.testing.assert_array_equal(r.count, expected.count)


def test_converged_cells_and_minimum_visible_cells():
    occupancy = OccupancyGrid(np.zeros((41, 41), np.int8), GridGeometry(41, 41, 0.1))
    score = np.full((41, 41), 0.5, np.float32)
    converged = np.zeros((41, 41), np.uint8)
    pose = np.array([[2.05, 2.05, 0.0]])
    view = core.ViewMaskConfig(hfov_rad=2 * np.pi, max_range_m=0.5)
    r = core.PoseScorer(core.PoseScorerConfig(view=view)).score(occupancy, score, converged, pose)
    assert (r.count[0], r.mean[0], r.total[0]) == (81, 0.5, 40.5)
    converged[20, 20:26] = 1
    r = core.PoseScorer(core.PoseScorerConfig(view=view)).score(occupancy, score, converged, pose)
    assert r.count[0] == 75
    strict = core.PoseScorer(core.PoseScorerConfig(view=view, min_visible_cells=76))
    r = strict.score(occupancy, score, converged, pose)
    assert (r.count[0], r.mean[0], r.total[0]) == (75, 0.0, 37.5)


def test_bad_input_raises_value_error_naming_the_argument():
    occupancy, score, converged = _scene(5, 30, 20)
    scorer = core.PoseScorer()
    poses = _poses(occupancy, 4, 6)
    cases = [
        ({"score_grid": score.astype(np.float64)}, "score_grid"),
        ({"score_grid": score[:, :-1].copy()}, "score_grid"),
        ({"score_grid": np.asfortranarray(score)}, "score_grid"),
        ({"converged": converged.astype(bool)}, "converged"),
        ({"converged": converged[::2]}, "converged"),
        ({"poses": poses.astype(np.float32)}, "poses"),
        ({"poses": poses[:, :2].copy()}, "poses"),
        ({"poses": poses[:, ::-1]}, "poses"),
        ({"poses": np.where(np.arange(12).reshape(4, 3) == 4, np.nan, poses)}, "poses"),
        ({"poses": poses.tolist()}, "poses"),
        ({"score_grid": np.full_like(score, 1.5)}, "score_grid"),
        ({"score_grid": np.full_like(score, np.nan)}, "score_grid"),
    ]
    for change, name in cases:
        args = {"score_grid": score, "converged": converged, "poses": poses, **change}
        with pytest.raises(ValueError, match=name):
            scorer.score(occupancy, **args)
    with pytest.raises(ValueError, match="occupancy"):
        scorer.score(occupancy.data, score, converged, poses)
    positions = np.ascontiguousarray(poses[:, :2])
    with pytest.raises(ValueError, match="positions"):
        scorer.score_headings(occupancy, score, converged, poses, np.zeros(3))
    with pytest.raises(ValueError, match="yaws"):
        scorer.score_headings(occupancy, score, converged, positions, np.array([0.0, np.inf]))
    with pytest.raises(ValueError, match="yaws"):
        scorer.score_headings(occupancy, score, converged, positions, np.zeros((2, 2)))


def test_outputs_are_fresh_arrays_and_inputs_are_untouched():
    occupancy, score, converged = _scene(7, 50, 40)
    before = (occupancy.data.copy(), score.copy(), converged.copy())
    poses = _poses(occupancy, 5, 8)
    r = core.PoseScorer().score(occupancy, score, converged, poses)
    assert r.mean.flags.c_contiguous and r.mean.flags.owndata
    np.testing.assert_array_equal(before[0], occupancy.data)
    np.testing.assert_array_equal(before[1], score)
    np.testing.assert_array_equal(before[2], converged)
