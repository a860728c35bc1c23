from collections import deque

import numpy as np
import pytest
from explore_doubles import room_grid

from segue.config import ConfigError
from segue.exploration.frontier import FrontierConfig, FrontierStrategy, find_frontiers
from segue.exploration.types import Blacklist, Done, ExplorationInput, Goal
from segue.grid import GridGeometry, OccupancyGrid


def reference_frontiers(occ: OccupancyGrid, robot_cell):
    """A literal, slow re-implementation of explore_lite's FrontierSearch::searchFrom (BFS over
    free space, 8-connected frontier growth), returning {frozenset(cells)}."""
    H, W = occ.geometry.shape
    free = occ.free_mask()
    unknown = ~occ.known_mask()

    def n4(c):
        x, y = c
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            if 0 <= x + dx < W and 0 <= y + dy < H:
                yield (x + dx, y + dy)

    def n8(c):
        x, y = c
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                if (dx or dy) and 0 <= x + dx < W and 0 <= y + dy < H:
                    yield (x + dx, y + dy)

    def is_new_frontier(c, flag):
        x, y = c
        return unknown[y, x] and c not in flag and any(free[b] for b in
                                                       ((q[1], q[0]) for q in n4(c)))

    visited = {robot_cell}
    flag: set = set()
    out = []
    bfs = deque([robot_cell])
    while bfs:
        c = bfs.popleft()
        for nb in n4(c):
            if free[nb[1], nb[0]] and nb not in visited:
                visited.add(nb)
                bfs.append(nb)
            elif is_new_frontier(nb, flag):
                flag.add(nb)
                cells = {nb}
                q = deque([nb])
                while q:
                    d = q.popleft()
                    for e in n8(d):
                        if is_new_frontier(e, flag):
                            flag.add(e)
                            cells.add(e)
                            q.append(e)
                out.append(frozenset(cells))
    return set(out)


def random_map(rng, shape=(40, 50)):
    g = GridGeometry(shape[1], shape[0], 0.1)
    data = np.full(g.shape, -1, dtype=np.int8)
    # a random blob of known cells around the centre, with obstacles
    yy, xx = np.mgrid[0 : g.height, 0 : g.width]
    r = np.hypot(xx - g.width / 2, yy - g.height / 2)
    known = r < 12 + 6 * rng.random(g.shape)
    data[known] = 0
    data[known & (rng.random(g.shape) < 0.12)] = 100
    data[g.height // 2, g.width // 2] = 0
    return OccupancyGrid(data, g)


def test_frontier_cells_match_the_explore_lite_reference(rng):
    cfg = FrontierConfig(min_frontier_size=0.0)
    for _ in range(5):
        occ = random_map(rng)
        g = occ.geometry
        robot = (g.width // 2, g.height // 2)
        xy = g.cell_center(*robot)
        got = {frozenset(map(tuple, f.cells.tolist())) for f in find_frontiers(occ, xy, cfg)}
        ref = reference_frontiers(occ, robot)
        assert got == ref
        assert len(ref) > 3


def room_with_openings():
    """A 6 x 4 m known room (0.1 m cells); unknown outside it on the right (a 2 m opening) and
    at the top (a 1 m opening), the rest of the border walls."""
    occ = room_grid(8.0, 6.0, 0.1)
    occ.data[:, 61:] = -1
    occ.data[41:, :] = -1
    occ.data[:41, 60] = 100
    occ.data[40, :61] = 100
    occ.data[10:30, 60] = 0  # right opening: 2 m
    occ.data[40, 20:30] = 0  # top opening: 1 m
    return occ


def test_frontiers_sizes_costs_and_min_size():
    occ = room_with_openings()
    fs = find_frontiers(occ, (1.0, 1.0), FrontierConfig())
    assert len(fs) == 2
    big, small = fs  # sorted by cost: bigger gain first with explore_lite's defaults
    assert big.size == 20 and small.size == 10
    assert big.centroid == pytest.approx((6.15, 2.0), abs=1e-9)
    assert small.centroid == pytest.approx((2.5, 4.15), abs=1e-9)
    res = 0.1
    expected = 1e-3 * big.min_distance * res - 1.0 * 20 * res
    assert big.cost == pytest.approx(expected)
    assert big.min_distance == pytest.approx(np.hypot(6.15 - 1.05, 1.05 - 1.05))
    # min_frontier_size in metres: the 1 m frontier goes at 1.5 m
    fs15 = find_frontiers(occ, (1.0, 1.0), FrontierConfig(min_frontier_size=1.5))
    assert [f.size for f in fs15] == [20]
    # a large potential_scale makes the nearer frontier win
    near_first = find_frontiers(occ, (2.0, 3.5), FrontierConfig(potential_scale=100.0))
    assert near_first[0].size == 10


def test_frontier_strategy_goal_blacklist_and_done():
    occ = room_with_openings()
    s = FrontierStrategy()
    obs = ExplorationInput(occ, None, None, None, (1.0, 1.0, 0.0))
    g = s.next_goal(obs)
    assert isinstance(g, Goal)
    assert (g.pose.x, g.pose.y, g.pose.yaw) == pytest.approx((6.15, 2.0, 0.0))
    bl = Blacklist()
    bl.add(6.15, 2.0, 0.25)
    g2 = s.next_goal(ExplorationInput(occ, None, None, None, (1.0, 1.0, 0.0), blacklist=bl))
    assert (g2.pose.x, g2.pose.y) == pytest.approx((2.5, 4.15))
    bl.add(2.5, 4.15, 0.25)
    d = s.next_goal(ExplorationInput(occ, None, None, None, (1.0, 1.0, 0.0), blacklist=bl))
    assert isinstance(d, Done) and "blacklisted" in d.reason
    closed = room_grid(6.0, 4.0, 0.1)
    d2 = s.next_goal(ExplorationInput(closed, None, None, None, (1.0, 1.0, 0.0)))
    assert isinstance(d2, Done) and "no frontiers" in d2.reason
    # travel yaw option
    t = FrontierStrategy(FrontierConfig(goal_yaw="travel")).next_goal(obs)
    assert t.pose.yaw == pytest.approx(np.arctan2(2.0 - 1.0, 6.15 - 1.0))


def test_frontier_reconsider_keeps_the_same_goal_and_switches_on_change():
    occ = room_with_openings()
    s = FrontierStrategy()
    obs = ExplorationInput(occ, None, None, None, (1.0, 1.0, 0.0))
    g = s.next_goal(obs)
    assert s.reconsider(obs, g) is None
    occ2 = occ.copy()
    occ2.data[10:30, 60] = 100  # the right opening closes
    new = s.reconsider(ExplorationInput(occ2, None, None, None, (1.0, 1.0, 0.0)), g)
    assert isinstance(new, Goal) and new.pose.y == pytest.approx(4.15)


def test_frontiers_unreachable_from_the_robot_are_ignored():
    occ = room_with_openings()
    occ.data[:, 30] = 100  # a wall splits the room; the robot is on the left
    fs = find_frontiers(occ, (1.0, 1.0), FrontierConfig())
    assert [f.size for f in fs] == [10]


def test_config_names_and_validation():
    c = FrontierConfig()
    assert (c.potential_scale, c.orientation_scale, c.gain_scale, c.min_frontier_size) == (
        1e-3, 0.0, 1.0, 0.75)
    with pytest.raises(ConfigError, match="goal_yaw"):
        FrontierConfig(goal_yaw="north")


def test_differences_from_explore_lite_code_are_stated_in_the_docs():
    """0.75 m vs explore_lite's code default 0.5 m, the 0.5 m disc vs its 5-cell square: kept
    (the evaluation ran with them) and stated where a user reads the defaults."""
    from pathlib import Path

    from segue.exploration.frontier import EXPLORE_LITE_CODE_DEFAULTS
    from segue.exploration.navigation import GoalTrackerConfig

    assert EXPLORE_LITE_CODE_DEFAULTS["min_frontier_size"] != FrontierConfig().min_frontier_size
    radius = GoalTrackerConfig().blacklist_radius_m
    half_square = EXPLORE_LITE_CODE_DEFAULTS["blacklist_tolerance_cells"] * 0.05
    assert radius >= half_square * 2 ** 0.5  # our disc holds explore_lite's whole square
    doc = (Path(__file__).resolve().parents[2] / "docs" / "exploration.md").read_text()
    assert "its code default is 0.5" in doc
    assert "< 5 cells" in doc and "blacklist_radius_m" in doc


def test_explore_lite_code_default_min_size_keeps_a_smaller_frontier():
    """With explore_lite's code default (0.5 m) a 0.6 m frontier counts; with ours it does not."""
    occ = OccupancyGrid(np.full((40, 40), -1, np.int8), GridGeometry(40, 40, 0.05, 0.0, 0.0))
    occ.data[5:35, 5:35] = 0
    occ.data[4, :] = occ.data[35, :] = 100
    occ.data[:, 4] = occ.data[:, 35] = 100
    occ.data[20:32, 35] = -1  # a 12-cell (0.6 m) opening in the right wall
    from segue.exploration.frontier import EXPLORE_LITE_CODE_DEFAULTS

    lite = FrontierConfig(min_frontier_size=EXPLORE_LITE_CODE_DEFAULTS["min_frontier_size"])
    assert [f.size for f in find_frontiers(occ, (1.0, 1.0), lite)] == [12]
    assert find_frontiers(occ, (1.0, 1.0), FrontierConfig()) == []
