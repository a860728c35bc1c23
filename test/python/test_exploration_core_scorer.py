"""The strategies on the real C++ scorer (segue.core), and the test double checked against it."""
import numpy as np
import pytest
from explore_doubles import ref_view_mask, room_grid

from segue.core import seal_wall_gaps
from segue.exploration.scores import CoreScorer, ViewSettings, core_scorer_factory
from segue.exploration.strategies import make_strategy
from segue.exploration.types import Done, ExplorationInput, Goal

VIEW = ViewSettings(hfov_rad=float(np.deg2rad(90)), max_range_m=2.0)


def cluttered_room():
    occ = room_grid(6.0, 4.0, 0.1)
    occ.data[10:30, 30] = 100
    occ.data[5:8, 10:40] = -1
    return occ


def test_the_test_double_sees_what_the_core_sees(rng):
    occ = cluttered_room()
    core = CoreScorer(VIEW, 1)
    ious = []
    for _ in range(20):
        p = (rng.uniform(0.5, 5.5), rng.uniform(0.5, 3.5), rng.uniform(-np.pi, np.pi))
        # the core scorer looks through the grid with its wall gaps sealed
        a, b = ref_view_mask(seal_wall_gaps(occ), p, VIEW), core.view_mask(occ, p)
        # (a pose inside a sealed cell sees nothing in both)
        ious.append((a & b).sum() / (a | b).sum() if (a | b).any() else 1.0)
    assert np.median(ious) > 0.85 and min(ious) > 0.6


@pytest.mark.parametrize("name", ["segue-us", "segue-is", "noscore-us", "noscore-is"])
def test_segue_family_on_the_core_scorer(name):
    occ = room_grid(6.0, 4.0, 0.1)
    score = np.full(occ.geometry.shape, 0.02, dtype=np.float32)
    score[25:, 40:] = 0.9
    fm = score < 0.5
    conv = np.zeros(occ.geometry.shape, np.uint8)
    params = {"view": {"hfov_rad": VIEW.hfov_rad, "max_range_m": 2.0},
              "reachability": {"robot_radius_m": 0.15}, "min_visible_cells": 10}
    s = make_strategy(name, params, seed=1)
    g = s.next_goal(ExplorationInput(occ, score, conv, fm, (1.0, 1.0, 0.0)))
    assert isinstance(g, Goal) and g.score > 0.3
    seen = s.scorer.view_mask(occ, (g.pose.x, g.pose.y, g.pose.yaw))
    assert np.mean(score[seen] > 0.5) > 0.3
    done = s.next_goal(ExplorationInput(occ, np.full_like(score, 0.01), conv,
                                        np.ones_like(fm), (1.0, 1.0, 0.0)))
    assert isinstance(done, Done)


def test_rrg_gain_on_the_core_scorer_counts_unknown_cells():
    occ = room_grid(8.0, 2.0, 0.1)
    occ.data[1:-1, 40:-1] = -1
    s = make_strategy("rrg-nbv", {"sensor_max_range_m": 2.0, "min_edge_distance_m": 0.3,
                                  "max_edge_distance_m": 0.8,
                                  "reachability": {"robot_radius_m": 0.15}}, seed=0)
    g = s.next_goal(ExplorationInput(occ, None, None, None, (1.0, 1.0, 0.0)))
    assert isinstance(g, Goal)
    full = core_scorer_factory(ViewSettings(hfov_rad=2 * np.pi, max_range_m=2.0,
                                            unknown_is_transparent=True), 1)
    seen = full.view_mask(occ, (g.pose.x, g.pose.y, 0.0))
    assert g.info["gain_cells"] == pytest.approx(np.sum(seen & ~occ.known_mask()))
