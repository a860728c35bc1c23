import numpy as np
import pytest
from explore_doubles import RefPoseScorer, room_grid

from segue.config import ConfigError
from segue.exploration.gmm import fit_pose_mixture, kappa_from_resultant
from segue.exploration.reachability import ReachabilityConfig, compute_reachable
from segue.exploration.sampling import (
    SAMPLERS,
    ImportanceSamplerConfig,
    UniformSamplerConfig,
    importance_sample,
    sample_uniform,
)
from segue.exploration.scores import PoseEvaluator, ScoreMaps, ViewSettings
from segue.transforms import wrap_angle

CFG = ReachabilityConfig(robot_radius_m=0.15, clearance_margin_m=0.05)


def l_shaped_world():
    """An L-shaped free region: a 6 x 2 m bar plus a 2 x 4 m leg (0.1 m cells)."""
    occ = room_grid(6.0, 6.0, 0.1)
    occ.data[21:, 21:] = 100  # block the upper-right 4 x 4 m
    return occ


def test_uniform_samples_are_reachable_and_cover_the_set_uniformly():
    occ = l_shaped_world()
    reach = compute_reachable(occ, (1.0, 1.0), CFG)
    rng = np.random.default_rng(1)
    s = sample_uniform(reach, 4000, rng)
    assert len(s.poses) == 4000 and not s.exhausted
    assert reach.contains(s.poses[:, :2]).all()
    # The share in the leg (x < 2.1, y > 2.1) matches its share of reachable cells.
    cy, cx = np.nonzero(reach.mask)
    x, y = reach.geometry.cell_center(cx, cy)
    leg_cells = np.mean((x < 2.1) & (y > 2.1))
    leg_samples = np.mean((s.poses[:, 0] < 2.1) & (s.poses[:, 1] > 2.1))
    sd = np.sqrt(leg_cells * (1 - leg_cells) / 4000)
    assert abs(leg_samples - leg_cells) < 4 * sd
    # Per-cell counts are consistent with a uniform multinomial (chi-square, 1000 bins of 4).
    sx, sy = reach.geometry.world_to_cell(s.poses[:, 0], s.poses[:, 1])
    counts = np.zeros(reach.geometry.shape)
    np.add.at(counts, (sy, sx), 1)
    c = counts[reach.mask]
    expected = 4000 / reach.count
    chi2 = np.sum((c - expected) ** 2 / expected)
    dof = reach.count - 1
    assert abs(chi2 - dof) < 5 * np.sqrt(2 * dof)
    # yaw is uniform: small mean resultant length, full range
    assert np.hypot(np.cos(s.poses[:, 2]).mean(), np.sin(s.poses[:, 2]).mean()) < 0.05
    assert s.poses[:, 2].min() >= -np.pi and s.poses[:, 2].max() < np.pi


def test_uniform_sampling_is_seeded_and_reports_an_exhausted_budget():
    occ = room_grid(6.0, 6.0, 0.1)
    occ.data[:, :] = -1
    occ.data[28:33, 28:33] = 0  # a 0.5 m free square in an unknown map
    reach = compute_reachable(occ, (3.05, 3.05), ReachabilityConfig(0.1, 0.0))
    assert 0 < reach.count < 30
    a = sample_uniform(reach, 100, np.random.default_rng(3), max_draws_per_sample=1.0)
    b = sample_uniform(reach, 100, np.random.default_rng(3), max_draws_per_sample=1.0)
    assert np.array_equal(a.poses, b.poses)
    assert a.exhausted and len(a.poses) < 100 and a.n_drawn == 100
    full = sample_uniform(reach, 100, np.random.default_rng(3), max_draws_per_sample=400.0)
    assert not full.exhausted and len(full.poses) == 100 and full.n_drawn > 100


def test_weighted_em_recovers_clusters_and_respects_weights():
    rng = np.random.default_rng(7)
    a = np.column_stack([rng.normal(1.0, 0.2, 300), rng.normal(1.0, 0.2, 300),
                         rng.vonmises(0.5, 8.0, 300)])
    b = np.column_stack([rng.normal(4.0, 0.3, 300), rng.normal(2.0, 0.3, 300),
                         rng.vonmises(-2.0, 4.0, 300)])
    poses = np.concatenate([a, b])
    mix = fit_pose_mixture(poses, np.ones(600), 2, rng)
    order = np.argsort(mix.means_xy[:, 0])
    assert np.allclose(mix.means_xy[order], [[1.0, 1.0], [4.0, 2.0]], atol=0.08)
    assert np.allclose(mix.weights[order], [0.5, 0.5], atol=0.05)
    assert np.allclose(wrap_angle(mix.mean_yaw[order] - [0.5, -2.0]), 0.0, atol=0.1)
    assert mix.kappa[order][0] > mix.kappa[order][1]
    # zero weight on cluster b: every component sits on a
    w = np.r_[np.ones(300), np.zeros(300)]
    mix_a = fit_pose_mixture(poses, w, 2, rng)
    assert np.all(np.hypot(*(mix_a.means_xy - [1.0, 1.0]).T) < 0.3)
    # weights proportional to score pull the fitted mass towards the heavy cluster
    mix_w = fit_pose_mixture(poses, np.r_[np.full(300, 0.1), np.full(300, 0.9)], 2, rng)
    heavy = np.argmin(np.hypot(*(mix_w.means_xy - [4.0, 2.0]).T))
    assert mix_w.weights[heavy] == pytest.approx(0.9, abs=0.05)


def test_yaw_is_handled_as_an_angle():
    rng = np.random.default_rng(11)
    yaw = wrap_angle(np.pi + rng.vonmises(0.0, 20.0, 400))  # around +-pi
    poses = np.column_stack([rng.normal(0, 0.1, 400), rng.normal(0, 0.1, 400), yaw])
    mix = fit_pose_mixture(poses, None, 1, rng)
    assert abs(wrap_angle(mix.mean_yaw[0] - np.pi)) < 0.05  # a linear mean would give ~0
    assert mix.kappa[0] == pytest.approx(20.0, rel=0.25)
    drawn = mix.sample(2000, rng)
    assert np.all(drawn[:, 2] >= -np.pi) and np.all(drawn[:, 2] < np.pi)
    assert np.mean(np.cos(drawn[:, 2])) < -0.9
    # log densities integrate to ~1 over a grid (the von Mises normalisation is right)
    assert kappa_from_resultant(0.0) == 0.0 and kappa_from_resultant(0.99) > 40.0
    t = np.linspace(-np.pi, np.pi, 721)[:-1]
    pdf = np.exp(mix.log_pdf(np.column_stack([np.zeros_like(t), np.zeros_like(t), t])))
    from segue.testing.gmm import gauss_log_pdf  # position density at the mean
    g0 = np.exp(gauss_log_pdf(np.zeros((1, 2)), mix.means_xy[0], mix.covs_xy[0]))[0]
    assert np.sum(pdf) * (2 * np.pi / 720) / g0 == pytest.approx(1.0, rel=1e-3)


def bump_score(center, width=0.5):
    def score(poses):
        d = np.hypot(poses[:, 0] - center[0], poses[:, 1] - center[1])
        return np.exp(-0.5 * (d / width) ** 2)

    return score


def test_importance_sampling_concentrates_on_the_high_score_region():
    occ = room_grid(8.0, 6.0, 0.1)
    reach = compute_reachable(occ, (1.0, 1.0), CFG)
    center = (6.0, 4.5)
    cfg = ImportanceSamplerConfig(samples_per_iteration=50, iterations=3)
    dist_uniform, dist_last, answers = [], [], []
    for seed in range(10):
        r = importance_sample(reach, bump_score(center), np.random.default_rng(seed), cfg)
        d = np.hypot(r.poses[:, 0] - center[0], r.poses[:, 1] - center[1])
        dist_uniform.append(d[r.iteration == 0].mean())
        dist_last.append(d[r.iteration == 2].mean())
        answers.append(np.hypot(r.best_pose[0] - center[0], r.best_pose[1] - center[1]))
        assert reach.contains(r.poses[:, :2]).all()
        assert reach.contains(r.best_pose[None, :2])[0]
        assert len(r.poses) == 150 and r.answer in ("component_mean", "best_sample")
    assert np.mean(dist_last) < 0.5 * np.mean(dist_uniform)
    assert np.median(answers) < 0.6


def test_importance_sampling_on_a_synthetic_score_map_with_the_reference_scorer():
    """A room whose score is high only in its upper-right corner: IS looks there."""
    occ = room_grid(6.0, 4.0, 0.1)
    reach = compute_reachable(occ, (1.0, 1.0), CFG)
    score = np.full(occ.geometry.shape, 0.02, dtype=np.float32)
    score[25:, 40:] = 1.0  # x > 4 m, y > 2.5 m
    maps = ScoreMaps(score, np.zeros(occ.geometry.shape, np.uint8))
    view = ViewSettings(hfov_rad=np.deg2rad(90), max_range_m=2.0)
    ev = PoseEvaluator(RefPoseScorer(view), occ, maps, min_visible_cells=10)
    cfg = ImportanceSamplerConfig(samples_per_iteration=40, iterations=2)
    r = importance_sample(reach, ev, np.random.default_rng(5), cfg)
    assert ev.n_scored == 80 + len(r.component_scores)
    first, second = r.scores[r.iteration == 0], r.scores[r.iteration == 1]
    assert second.mean() > first.mean()
    assert r.best_score > 0.5
    # the answer is a component mean (moved to a reachable cell)
    assert r.answer == "component_mean"
    assert np.any(np.all(np.isclose(r.component_poses, r.best_pose), axis=1))


def test_importance_sampling_is_deterministic_for_a_seed():
    occ = room_grid(6.0, 4.0, 0.1)
    reach = compute_reachable(occ, (1.0, 1.0), CFG)
    cfg = ImportanceSamplerConfig()
    a = importance_sample(reach, bump_score((4, 3)), np.random.default_rng(2), cfg)
    b = importance_sample(reach, bump_score((4, 3)), np.random.default_rng(2), cfg)
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.best_pose, b.best_pose)


def test_vectorised_mixture_density_matches_the_per_component_reference():
    from segue.testing.gmm import component_log_pdf
    rng = np.random.default_rng(5)
    poses = np.column_stack([rng.normal(0, 1, 300), rng.normal(0, 1, 300),
                             rng.uniform(-np.pi, np.pi, 300)])
    mix = fit_pose_mixture(poses, rng.random(300), 3, rng)
    assert mix.n_components == 3
    np.testing.assert_allclose(mix.component_log_pdf(poses), component_log_pdf(mix, poses),
                               rtol=1e-10, atol=1e-10)


def test_samplers_are_chosen_by_name_and_answer_as_their_functions_do():
    assert SAMPLERS.names() == ["importance", "uniform"]
    with pytest.raises(KeyError, match="importance, uniform"):
        SAMPLERS.get("gibbs")
    from segue.exploration.segue_strategy import SegueConfig
    with pytest.raises(ConfigError, match="importance"):
        SegueConfig(sampler="gibbs")
    occ = room_grid(6.0, 4.0, 0.1)
    reach = compute_reachable(occ, (1.0, 1.0), CFG)
    score = bump_score((4, 3))
    # uniform: the best of sample_uniform's poses, drawn from the same random stream
    u = SAMPLERS.create("uniform", UniformSamplerConfig(num_samples=200))(
        reach, score, np.random.default_rng(7))
    s = sample_uniform(reach, 200, np.random.default_rng(7))
    k = int(np.argmax(score(s.poses)))
    assert np.array_equal(u.best_pose, s.poses[k])
    assert u.best_score == u.max_score == pytest.approx(float(score(s.poses).max()))
    assert u.n_drawn == s.n_drawn and u.info["n_sampled"] == 200 and not u.info["exhausted"]
    # importance: importance_sample's answer and counters
    cfg = ImportanceSamplerConfig(samples_per_iteration=40, iterations=2)
    i = SAMPLERS.create("importance", cfg)(reach, score, np.random.default_rng(8))
    r = importance_sample(reach, score, np.random.default_rng(8), cfg)
    assert np.array_equal(i.best_pose, r.best_pose) and i.best_score == r.best_score
    assert i.max_score == r.max_score >= i.best_score > 0.5
    assert i.info["answer"] == r.answer and i.info["n_sampled"] == len(r.poses) == 80
    # None: the sampler's defaults
    assert SAMPLERS.create("uniform")(reach, score, np.random.default_rng(7)).info[
        "n_requested"] == UniformSamplerConfig().num_samples


@pytest.mark.parametrize("name", ["uniform", "importance"])
def test_a_sampler_without_reachable_poses_answers_none(name):
    occ = room_grid(4.0, 4.0, 0.1)
    occ.data[:, :] = 100  # nothing free: the reachable set is empty
    reach = compute_reachable(occ, (1.95, 1.95), CFG)
    assert reach.empty
    found = SAMPLERS.create(name)(reach, bump_score((2, 2)), np.random.default_rng(0))
    assert found.best_pose is None and found.best_score == found.max_score == 0.0
    assert found.info["n_sampled"] == 0 and found.info["exhausted"]
