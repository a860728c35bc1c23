"""The in-process episode runner: simulator -> mappers -> explorer -> navigation server."""
import os

import numpy as np
import pytest

from segue.config import ConfigError
from segue.episode import EpisodeConfig, run_episode
from segue.mapping.metrics import average_entropy, coverage


@pytest.fixture(scope="module")
def world():
    from segue.sim.embedded import embedded_world

    return embedded_world()


def test_short_episodes_are_deterministic_for_a_seed(world):
    cfg = EpisodeConfig(max_sim_time_s=12.0)
    a = run_episode(world, "segue-us", cfg, seed=3)
    b = run_episode(world, "segue-us", cfg, seed=3)
    assert a.termination == "simulated time budget of 12 s reached"
    assert not a.terminated_by_explorer and a.explorer_state == "navigating"
    assert a.ending_rule == "budget"
    assert np.array_equal(a.trajectory, b.trajectory)
    for k in a.curves:
        assert np.array_equal(a.curves[k], b.curves[k])
    assert np.array_equal(a.occupancy.data, b.occupancy.data)
    assert np.array_equal(a.semantic_map.score_grid(), b.semantic_map.score_grid())
    assert a.path_length_m > 1.0  # it drove


def test_path_length_budget_and_lidar_projection(world):
    cfg = EpisodeConfig(max_path_length_m=1.5, projection="lidar")
    r = run_episode(world, "frontier", cfg, seed=0)
    assert r.termination == "path length budget of 1.5 m reached"
    assert 1.5 <= r.path_length_m < 1.6
    # features come through the LiDAR points projected into the camera image
    assert r.semantic_map.feature_mask().sum() > 100
    steps = np.hypot(np.diff(r.trajectory[:, 1]), np.diff(r.trajectory[:, 2]))
    assert r.path_length_m == pytest.approx(np.hypot(*(r.trajectory[0, 1:3] - world.spawn_pose[:2]))
                                            + steps.sum(), abs=1e-6)


def test_config_is_validated():
    with pytest.raises(ConfigError, match="projection"):
        EpisodeConfig(projection="stereo")
    with pytest.raises(ConfigError, match="explorer_period_s"):
        EpisodeConfig(control_dt_s=0.1, explorer_period_s=0.05)


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("SEGUE_SLOW_TESTS") != "1",
                    reason="a 600 s episode (13 min of wall time here); SEGUE_SLOW_TESTS=1 runs it")
def test_segue_us_covers_the_embedded_world_and_stops_on_its_own(world):
    # with the paper's configuration (tau alone) SeGuE US does not stop within 900 s here (seed 0:
    # budget, coverage 0.883; README, Known limitations), so this test runs the package's named
    # termination option, the visible-cells gate and the unobservable guard. Measured with the
    # voxel-column grid (seed 0): tau at 393 s, coverage 0.882, 36 of 36 goals reached. The
    # apartment's known cells that no view can give a feature (the top of the bed, which the
    # paper's grid knows from the beams above it) cap its coverage near 0.88.
    from segue.exploration.segue_strategy import GATED_SEGUE

    cfg = EpisodeConfig(max_sim_time_s=600.0, strategy_params=dict(GATED_SEGUE))
    r = run_episode(world, "segue-us", cfg, seed=0)
    assert r.terminated_by_explorer, r.termination
    assert r.explorer_state == "done" and r.ending_rule in ("tau", "gate"), r.termination
    assert r.final_coverage >= 0.85
    # the curves are what the final maps say, and they grow
    assert r.curves["coverage"][-1] == pytest.approx(coverage(r.semantic_map, r.occupancy))
    assert r.curves["average_entropy"][-1] == pytest.approx(
        average_entropy(r.semantic_map, r.occupancy))
    assert r.curves["coverage"][0] < 0.5 < r.curves["coverage"][-1]
    assert np.all(np.diff(r.curves["time_s"]) > 0)
    assert np.all(np.diff(r.curves["path_length_m"]) >= 0)
    assert r.sim_time_s < 600.0 and r.path_length_m > 10.0
    assert r.goals_reached >= 3 and len(r.planning_times_s) >= r.goals_sent
    assert r.semantic_map.geometry == r.occupancy.geometry
    states = [h.state for h in r.history if h.event == "transition"]
    assert states[0] == "waiting" and states[-1] == "done"
