import dataclasses

import numpy as np
import pytest
from explore_doubles import RefPoseScorer, ref_scorer_factory, room_grid

from segue.config import ConfigError
from segue.exploration.reachability import ReachabilityConfig
from segue.exploration.rrg_nbv import RrgNbvConfig, RrgNbvStrategy, segments_clear
from segue.exploration.scores import SCORE_SOURCES, ViewSettings
from segue.exploration.segue_strategy import SegueConfig, SegueStrategy
from segue.exploration.strategies import STRATEGIES, make_strategy
from segue.exploration.types import Blacklist, Done, ExplorationInput, Goal
from segue.navigation import Pose2D

VIEW = {"hfov_rad": float(np.deg2rad(90)), "max_range_m": 2.0}
REACH = {"robot_radius_m": 0.15, "clearance_margin_m": 0.05}


def segue(name="segue-us", seed=0, **extra):
    params = {"view": VIEW, "reachability": REACH, "min_visible_cells": 10}
    if name.endswith("-us"):
        params["uniform"] = {"num_samples": 120}
    else:
        params["importance"] = {"samples_per_iteration": 40}
    params.update(extra)
    return make_strategy(name, params, seed=seed, scorer_factory=ref_scorer_factory)


def semantic_obs(score, occ=None, pose=(1.0, 1.0, 0.0), converged=None):
    occ = occ or room_grid(6.0, 4.0, 0.1)
    conv = np.zeros(occ.geometry.shape, np.uint8) if converged is None else converged
    return ExplorationInput(occ, score.astype(np.float32), conv, score >= 1.0, pose)


def corner_scores(occ_shape, low=0.02):
    s = np.full(occ_shape, low, dtype=np.float32)
    s[25:, 40:] = 0.9  # x > 4 m, y > 2.5 m
    return s


@pytest.mark.parametrize("name", ["segue-us", "segue-is"])
def test_segue_goal_looks_at_the_uncertain_region(name):
    occ = room_grid(6.0, 4.0, 0.1)
    obs = semantic_obs(corner_scores(occ.geometry.shape), occ)
    g = segue(name).next_goal(obs)
    assert isinstance(g, Goal)
    assert g.score > 0.3
    assert g.info["sampler"] == ("uniform" if name.endswith("us") else "importance")
    # the goal's view holds mostly cells of the uncertain corner
    from explore_doubles import ref_view_mask
    m = ref_view_mask(occ, (g.pose.x, g.pose.y, g.pose.yaw),
                      ViewSettings(hfov_rad=np.deg2rad(90), max_range_m=2.0))
    assert np.mean(obs.score_grid[m] > 0.5) > 0.3


def test_segue_terminates_below_tau_and_converged_cells_do_not_count():
    occ = room_grid(6.0, 4.0, 0.1)
    low = np.full(occ.geometry.shape, 0.04, dtype=np.float32)
    d = segue().next_goal(semantic_obs(low, occ))
    assert isinstance(d, Done) and "tau" in d.reason
    assert d.info["max_score"] < 0.05
    # high scores but all converged: nothing to gain
    high = np.ones(occ.geometry.shape, dtype=np.float32)
    conv = np.ones(occ.geometry.shape, np.uint8)
    d2 = segue("segue-is").next_goal(semantic_obs(high, occ, converged=conv))
    assert isinstance(d2, Done)
    # only a handful of uncertain cells (below min_visible_cells): also done
    few = low.copy()
    conv2 = np.ones(occ.geometry.shape, np.uint8)
    conv2[20:22, 30:32] = 0  # 4 live cells
    few[20:22, 30:32] = 1.0
    d3 = segue(min_visible_cells=10).next_goal(semantic_obs(few, occ, converged=conv2))
    assert isinstance(d3, Done)
    # ... but with a guard of 1 cell those 4 cells are worth a visit
    g = segue(min_visible_cells=1).next_goal(semantic_obs(few, occ, converged=conv2))
    assert isinstance(g, Goal) and g.score > 0.9


def test_segue_is_deterministic_for_a_seed_and_avoids_blacklisted_discs():
    occ = room_grid(6.0, 4.0, 0.1)
    obs = semantic_obs(corner_scores(occ.geometry.shape), occ)
    a, b = segue(seed=4).next_goal(obs), segue(seed=4).next_goal(obs)
    assert a.pose == b.pose
    bl = Blacklist()
    bl.add(a.pose.x, a.pose.y, 1.0)
    obs.blacklist = bl
    c = segue(seed=4).next_goal(obs)
    assert np.hypot(c.pose.x - a.pose.x, c.pose.y - a.pose.y) >= 1.0


def test_sampling_budget_exhaustion_is_reported():
    occ = room_grid(6.0, 4.0, 0.1)
    obs = semantic_obs(corner_scores(occ.geometry.shape), occ)
    g = segue(uniform={"num_samples": 2000, "max_draws_per_sample": 1.0}).next_goal(obs)
    assert g.info["exhausted"] and "budget exhausted" in g.info["status"]
    assert g.info["n_sampled"] < 2000


def test_noscore_source_and_strategy():
    occ = room_grid(6.0, 4.0, 0.1)
    fm = np.ones(occ.geometry.shape, bool)
    fm[25:, 40:] = False
    maps = SCORE_SOURCES.create("noscore")(ExplorationInput(occ, None, None, fm, (1, 1, 0)))
    assert maps.score_grid.dtype == np.float32
    assert np.array_equal(maps.score_grid, np.where(fm, 0.0, 1.0))
    assert not maps.converged.any()
    s = segue("noscore-us")
    g = s.next_goal(ExplorationInput(occ, None, None, fm, (1.0, 1.0, 0.0)))
    assert isinstance(g, Goal) and g.pose.x > 2.0 and g.pose.y > 1.0
    d = s.next_goal(ExplorationInput(occ, None, None, np.ones_like(fm), (1.0, 1.0, 0.0)))
    assert isinstance(d, Done)
    with pytest.raises(ValueError, match="feature_mask"):
        s.next_goal(ExplorationInput(occ, None, None, None, (1.0, 1.0, 0.0)))


def test_drop_goal_below_tau_while_driving():
    occ = room_grid(6.0, 4.0, 0.1)
    score = corner_scores(occ.geometry.shape)
    keep = segue()
    drop = segue(drop_goal_below_tau=True)
    obs = semantic_obs(score, occ)
    g = drop.next_goal(obs)
    assert drop.reconsider(obs, g) is None  # still worth it
    seen = semantic_obs(np.full_like(score, 0.01), occ)  # the corner got mapped meanwhile
    assert keep.reconsider(seen, g) is None  # the paper's behaviour: drive on
    r = drop.reconsider(seen, g)
    assert isinstance(r, Done)  # nothing else is worth it either


def test_registry_names_and_errors():
    assert STRATEGIES.names() == sorted(
        ["segue-us", "segue-is", "noscore-us", "noscore-is", "frontier", "rrg-nbv"])
    with pytest.raises(KeyError, match="frontier, noscore-is"):
        make_strategy("segue")
    with pytest.raises(ConfigError, match="fixed"):
        make_strategy("segue-us", {"sampler": "importance"}, scorer_factory=ref_scorer_factory)
    with pytest.raises(ConfigError, match="valid"):
        make_strategy("frontier", {"potential_scal": 1.0})
    with pytest.raises(ConfigError, match="tau"):
        SegueConfig(tau=2.0)
    s = make_strategy("noscore-is", {"tau": 0.1}, scorer_factory=ref_scorer_factory)
    assert isinstance(s, SegueStrategy) and s.config.sampler == "importance"
    assert s.config.score == "noscore" and s.config.tau == 0.1


def test_config_defaults_match_the_paper():
    c = SegueConfig()
    assert c.tau == 0.05 and not c.drop_goal_below_tau
    assert c.uniform.num_samples == 200
    # the paper's termination: tau alone (the gate and the guard are named options)
    assert c.min_visible_cells == 1 and c.unobservable_after_visits == 0
    assert (c.importance.iterations, c.importance.samples_per_iteration) == (2, 50)


# ----------------------------------------------------------------------------- RRG-NBV
def corridor_world():
    """An 8 x 2 m corridor (0.1 m cells) whose right half is unknown."""
    occ = room_grid(8.0, 2.0, 0.1)
    occ.data[1:-1, 40:-1] = -1
    return occ


def rrg(seed=0, **kw):
    cfg = RrgNbvConfig(sensor_max_range_m=2.0, min_edge_distance_m=0.3, max_edge_distance_m=0.8,
                       local_sampling_radius_m=2.0,
                       reachability=ReachabilityConfig(0.15, 0.05), **kw)
    return RrgNbvStrategy(cfg, seed=seed, scorer_factory=ref_scorer_factory)


def test_segments_clear():
    occ = room_grid(4.0, 4.0, 0.1)
    occ.data[:, 20] = 100
    trav = occ.free_mask()
    a = np.array([[0.5, 0.5], [0.5, 0.5]])
    b = np.array([[1.5, 3.5], [3.5, 0.5]])
    assert segments_clear(trav, occ.geometry, a, b).tolist() == [True, False]


def test_rrg_graph_goal_gain_and_done():
    occ = corridor_world()
    s = rrg()
    obs = ExplorationInput(occ, None, None, None, (1.0, 1.0, 0.0))
    g = s.next_goal(obs)
    assert isinstance(g, Goal)
    n = s.n_nodes
    assert n > 5
    alive = np.nonzero(s.alive)[0]
    # every node is reachable, every edge is clear and not longer than the max
    from segue.exploration.reachability import compute_reachable
    reach = compute_reachable(occ, (1.0, 1.0), s.config.reachability)
    assert reach.contains(s.nodes[alive]).all()
    for i in alive:
        for j in s.edges[int(i)]:
            assert np.hypot(*(s.nodes[i] - s.nodes[j])) <= 0.8 + 1e-9
    # the goal is a node near the unknown half, with gain, facing along its last edge
    assert g.pose.x > 2.0
    assert g.info["gain_cells"] > 0
    # gain is the number of unknown cells a 360-degree 2 m LiDAR sees (reference scorer)
    # through unknown space (RNE's optimistic gain); the test double scores the raw grid (the
    # core scorer seals wall gaps first: test_seal_wall_gaps)
    ref = RefPoseScorer(ViewSettings(hfov_rad=2 * np.pi, max_range_m=2.0,
                                     unknown_is_transparent=True))
    unknown = (~occ.known_mask()).astype(np.float32)
    expect = ref.score(occ, unknown, np.zeros_like(unknown, np.uint8),
                       np.array([[g.pose.x, g.pose.y, 0.0]])).total[0]
    assert g.info["gain_cells"] == pytest.approx(expect)
    # the graph persists and grows
    s.next_goal(obs)
    assert s.n_nodes >= n
    # a fully known corridor: every node becomes explored and the strategy ends
    known = room_grid(8.0, 2.0, 0.1)
    d = s.next_goal(ExplorationInput(known, None, None, None, (1.0, 1.0, 0.0)))
    assert isinstance(d, Done) and "min_view_score" in d.reason
    assert s.explored[s.alive].all()


def test_rrg_prunes_nodes_and_edges_behind_new_obstacles_and_respects_the_blacklist():
    occ = room_grid(8.0, 2.0, 0.1)
    occ.data[1:-1, 60:-1] = -1
    s = rrg(seed=1)
    g = s.next_goal(ExplorationInput(occ, None, None, None, (1.0, 1.0, 0.0)))
    assert isinstance(g, Goal)
    occ2 = occ.copy()
    occ2.data[:, 30] = 100  # a wall appears at x = 3 m
    g2 = s.next_goal(ExplorationInput(occ2, None, None, None, (1.0, 1.0, 0.0)))
    alive = np.nonzero(s.alive)[0]
    assert np.all(s.nodes[alive, 0] < 3.0)
    for i in alive:
        for j in s.edges[int(i)]:
            assert (s.nodes[i, 0] < 3.0) and (s.nodes[j, 0] < 3.0)
    # nothing unknown is left on the robot's side of the wall: done
    assert isinstance(g2, Done)
    # blacklisted nodes are not chosen
    s3 = rrg(seed=2)
    obs = ExplorationInput(occ, None, None, None, (1.0, 1.0, 0.0))
    first = s3.next_goal(obs)
    bl = Blacklist()
    bl.add(first.pose.x, first.pose.y, 0.5)
    obs.blacklist = bl
    second = s3.next_goal(obs)
    assert isinstance(second, Goal)
    assert np.hypot(second.pose.x - first.pose.x, second.pose.y - first.pose.y) >= 0.5


def test_goal_pose_type():
    g = Goal(Pose2D(1.0, 2.0, 0.5), 0.3)
    assert g.pose.x == 1.0 and g.info == {}


def test_segue_replans_when_the_map_walls_off_its_goal():
    occ = room_grid(6.0, 4.0, 0.1)
    score = corner_scores(occ.geometry.shape)
    s = segue()
    obs = semantic_obs(score, occ)
    g = s.next_goal(obs)
    assert s.reconsider(obs, g) is None
    walled = occ.copy()
    gx, gy = walled.geometry.world_to_cell(g.pose.x, g.pose.y)
    walled.data[max(gy - 6, 0):gy + 7, max(gx - 6, 0):gx + 7] = 100  # an obstacle on the goal
    new = s.reconsider(semantic_obs(score, walled), g)
    assert isinstance(new, Goal)
    assert np.hypot(new.pose.x - g.pose.x, new.pose.y - g.pose.y) > 0.5
    off = segue(replan_unreachable_goal_m=-1.0)
    assert off.reconsider(semantic_obs(score, walled), g) is None


def test_rrg_replans_only_when_its_goal_is_walled_off():
    occ = corridor_world()
    s = rrg()
    obs = ExplorationInput(occ, None, None, None, (1.0, 1.0, 0.0))
    g = s.next_goal(obs)
    assert s.reconsider(obs, g) is None
    walled = occ.copy()
    gx, gy = walled.geometry.world_to_cell(g.pose.x, g.pose.y)
    walled.data[:, gx - 1:gx + 2] = 100  # a wall through the goal
    new = s.reconsider(ExplorationInput(walled, None, None, None, (1.0, 1.0, 0.0)), g)
    assert new is not None and (isinstance(new, Done) or new.pose.x < g.pose.x)


def test_seal_wall_gaps():
    """Unknown cells next to an occupied cell block the core scorer's rays; a gap in a wall no
    longer leaks into the unknown behind it, a doorway stays open."""
    from segue.core import seal_wall_gaps
    from segue.exploration.scores import CoreScorer
    from segue.grid import FREE, OCCUPIED, UNKNOWN

    occ = room_grid(8.0, 4.0, 0.1)
    g = occ.geometry
    occ.data[:, 40:] = UNKNOWN  # the east half is unexplored ...
    occ.data[:, 40] = OCCUPIED  # ... behind a wall at x = 4.0 m
    occ.data[20, 40] = UNKNOWN  # with a one-cell gap at y = 2.0 m
    occ.data[5:12, 40] = FREE  # and a 0.7 m doorway
    sealed = seal_wall_gaps(occ)
    assert sealed.data[20, 40] == OCCUPIED and sealed.data[20, 41] == OCCUPIED
    assert (sealed.data[7:10, 41] == UNKNOWN).all()  # the doorway's middle stays open
    assert np.array_equal(sealed.data[:, :39], occ.data[:, :39])
    view = ViewSettings(hfov_rad=0.2, max_range_m=3.0, unknown_is_transparent=True)
    behind = np.zeros(g.shape, bool)
    behind[:, 42:] = True
    pose = (2.0, 2.05, 0.0)  # looking east straight at the gap
    leaky = CoreScorer(dataclasses.replace(view, seal_wall_gaps=False), 1).view_mask(occ, pose)
    tight = CoreScorer(view, 1).view_mask(occ, pose)
    assert (leaky & behind).sum() > 5 and not (tight & behind).any()
    door = CoreScorer(view, 1).view_mask(occ, (2.0, 0.85, 0.0))  # through the doorway
    assert (door & behind).sum() > 5
