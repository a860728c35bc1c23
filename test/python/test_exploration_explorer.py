import numpy as np
import pytest
from explore_doubles import (
    KinematicNavClient,
    ScriptedNavClient,
    ref_scorer_factory,
    ref_view_mask,
    room_grid,
)

from segue.exploration.explorer import Explorer, ExplorerConfig, ExplorerState
from segue.exploration.navigation import GoalEvent, GoalTracker, GoalTrackerConfig
from segue.exploration.scores import ViewSettings
from segue.exploration.strategies import make_strategy
from segue.exploration.types import Done, ExplorationInput, Goal, StrategyBase
from segue.navigation import GoalState, Pose2D

# ----------------------------------------------------------------------------- tracker


def test_tracker_success_resets_failures_and_abort_blacklists():
    nav = ScriptedNavClient()
    t = GoalTracker(nav, GoalTrackerConfig(blacklist_radius_m=0.4, max_consecutive_failures=2,
                                           max_goal_resends=0))  # LOST fails at once
    t.send(Pose2D(2.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
    assert t.update((0.5, 0.0, 0.0), 1.0) == (GoalEvent.NONE, "")
    nav.set_state(GoalState.ABORTED)
    ev, why = t.update((0.5, 0.0, 0.0), 2.0)
    assert ev == GoalEvent.FAILED and "ABORTED" in why
    assert t.blacklist.contains(np.array([[2.1, 0.1], [2.5, 0.0]])).tolist() == [True, False]
    assert t.consecutive_failures == 1 and not t.gave_up
    t.send(Pose2D(0.0, 3.0, 0.0), (0.5, 0.0, 0.0), 3.0)
    nav.set_state(GoalState.SUCCEEDED)
    assert t.update((0.0, 3.0, 0.0), 4.0)[0] == GoalEvent.REACHED
    assert t.consecutive_failures == 0 and t.goals_reached == 1
    for k, state in enumerate((GoalState.REJECTED, GoalState.LOST)):
        t.send(Pose2D(5.0 + k, 5.0, 0.0), (0.0, 3.0, 0.0), 5.0 + k)
        nav.set_state(state)
        assert t.update((0.0, 3.0, 0.0), 5.5 + k)[0] == GoalEvent.FAILED
    assert t.gave_up and t.goals_failed == 3 and len(t.blacklist) == 3
    assert t.update((0, 0, 0), 9.0) == (GoalEvent.NONE, "")  # no goal


def test_tracker_progress_timeout_cancels_and_blacklists():
    nav = ScriptedNavClient()
    t = GoalTracker(nav, GoalTrackerConfig(progress_timeout=10.0, progress_min_distance_m=0.1))
    t.send(Pose2D(5.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
    # progress until t = 6 s, then stuck at x = 3
    for ts in range(0, 7):
        assert t.update((ts * 0.5, 0.0, 0.0), float(ts))[0] == GoalEvent.NONE
    assert t.update((3.0, 0.0, 0.0), 16.0)[0] == GoalEvent.NONE  # exactly 10 s: not yet
    ev, why = t.update((3.05, 0.0, 0.0), 16.5)  # 5 cm is not progress
    assert ev == GoalEvent.FAILED and "no progress for 10 s" in why
    assert nav.cancels == 1 and t.blacklist.contains(np.array([[5.0, 0.0]]))[0]


# ----------------------------------------------------------------------------- explorer


class ListStrategy(StrategyBase):
    """TEST DOUBLE: answers the goals of a list, then Done."""

    name = "list"

    def __init__(self, goals, reconsider_answers=None):
        self.goals = list(goals)
        self.calls = 0
        self.results = []
        self.reconsider_answers = list(reconsider_answers or [])
        self.seen_blacklists = []

    def next_goal(self, obs):
        self.calls += 1
        self.seen_blacklists.append(len(obs.blacklist))
        if not self.goals:
            return Done("list exhausted")
        return Goal(Pose2D(*self.goals.pop(0)), 1.0)

    def reconsider(self, obs, goal):
        return self.reconsider_answers.pop(0) if self.reconsider_answers else None

    def notify_result(self, goal, reached):
        self.results.append(reached)


def obs_at(pose, t):
    return ExplorationInput(room_grid(4.0, 4.0, 0.1), None, None, None, tuple(pose), t)


def run(explorer, nav, t_end=100.0, dt=0.1, hook=None):
    t = 0.0
    while t < t_end and not explorer.finished:
        explorer.step(obs_at(nav.pose, t))
        if hook:
            hook(explorer, t)
        nav.advance(dt)
        t += dt
    return t


def test_explorer_waits_for_the_server_without_blocking():
    nav = KinematicNavClient((0.5, 0.5, 0.0))
    nav.ready = False
    s = ListStrategy([(1.0, 1.0, 0.0)])
    ex = Explorer(s, nav, ExplorerConfig(status_period_s=1.0))
    assert ex.state == ExplorerState.IDLE
    ex.step(obs_at(nav.pose, 0.0))
    assert ex.state == ExplorerState.IDLE and s.calls == 0  # not started
    ex.start()
    for k in range(30):
        assert ex.step(obs_at(nav.pose, k * 0.1)) == ExplorerState.WAITING
    assert s.calls == 0 and not nav.sent
    assert any("waiting for the move_base" in h.reason for h in ex.history)
    nav.ready = True
    ex.step(obs_at(nav.pose, 3.0))
    assert ex.state == ExplorerState.NAVIGATING and len(nav.sent) == 1


def test_explorer_runs_goals_to_done_and_records_status():
    nav = KinematicNavClient((0.5, 0.5, 0.0), speed_mps=1.0)
    s = ListStrategy([(2.5, 0.5, 0.0), (2.5, 2.5, 1.0)])
    statuses = []
    ex = Explorer(s, nav, ExplorerConfig(), on_status=statuses.append)
    ex.start()
    ex.set_metrics(coverage=0.5, average_entropy=3.0)
    run(ex, nav)
    assert ex.state == ExplorerState.DONE and ex.reason == "list exhausted"
    assert s.results == [True, True]
    assert ex.tracker.goals_sent == 2 and ex.tracker.goals_reached == 2
    assert ex.path_length_m == pytest.approx(4.0, abs=0.11)
    assert len(ex.planning_times_s) == 3
    assert statuses == ex.history
    states = [h.state for h in ex.history if h.event == "transition"]
    assert states == ["waiting", "planning", "navigating", "planning", "navigating",
                      "planning", "done"]
    plans = [h for h in ex.history if h.event == "plan"]
    assert all(np.isfinite(h.planning_time_s) for h in plans)
    assert ex.history[-1].coverage == 0.5 and ex.history[-1].average_entropy == 3.0
    times = [h.time_s for h in ex.history]
    assert times == sorted(times)


def test_explorer_returns_to_start():
    nav = KinematicNavClient((0.5, 0.5, 0.3))
    ex = Explorer(ListStrategy([(3.0, 3.0, 0.0)]), nav, ExplorerConfig(return_to_start=True))
    ex.start()
    seen = set()
    run(ex, nav, hook=lambda e, t: seen.add(e.state))
    assert ExplorerState.RETURNING in seen
    assert ex.state == ExplorerState.DONE and "returned to the start pose" in ex.reason
    assert np.allclose(nav.pose, (0.5, 0.5, 0.3))
    assert nav.sent[-1] == Pose2D(0.5, 0.5, 0.3)


def test_explorer_blacklists_failures_and_gives_up():
    occ = room_grid(4.0, 4.0, 0.1)
    nav = KinematicNavClient((0.5, 0.5, 0.0), occupancy=occ)
    walls = [(0.0, float(k), 0.0) for k in range(4)]  # every goal is inside a wall -> ABORTED
    s = ListStrategy(walls + [(2.0, 2.0, 0.0)])
    ex = Explorer(s, nav, ExplorerConfig(
        navigation=GoalTrackerConfig(max_consecutive_failures=3)))
    ex.start()
    run(ex, nav)
    assert ex.state == ExplorerState.FAILED
    assert "3 consecutive navigation failures" in ex.reason and "ABORTED" in ex.reason
    assert s.results == [False, False, False]
    assert s.seen_blacklists == [0, 1, 2]  # the strategy sees the growing blacklist
    # a success in between resets the count
    nav2 = KinematicNavClient((0.5, 0.5, 0.0), occupancy=occ)
    s2 = ListStrategy(walls[:2] + [(2.0, 2.0, 0.0)] + walls[2:])
    ex2 = Explorer(s2, nav2, ExplorerConfig(
        navigation=GoalTrackerConfig(max_consecutive_failures=3)))
    ex2.start()
    run(ex2, nav2)
    assert ex2.state == ExplorerState.DONE and s2.results == [False, False, True, False, False]
    # a strategy that never gives up (frontier, as explore_lite) overrides the explorer's rule
    nav3 = KinematicNavClient((0.5, 0.5, 0.0), occupancy=occ)
    s3 = ListStrategy(walls + [(2.0, 2.0, 0.0)])
    s3.max_consecutive_failures = 0
    ex3 = Explorer(s3, nav3, ExplorerConfig(
        navigation=GoalTrackerConfig(max_consecutive_failures=3)))
    ex3.start()
    run(ex3, nav3)
    assert ex3.state == ExplorerState.DONE and s3.results == [False] * 4 + [True]
    from segue.exploration.frontier import FrontierStrategy
    assert FrontierStrategy.max_consecutive_failures == 0


def test_explorer_pause_resume_and_stop():
    nav = KinematicNavClient((0.5, 0.5, 0.0), speed_mps=0.5)
    s = ListStrategy([(3.5, 0.5, 0.0), (3.5, 3.5, 0.0)])
    ex = Explorer(s, nav)
    ex.start()
    t = 0.0
    for _ in range(20):
        ex.step(obs_at(nav.pose, t))
        nav.advance(0.1)
        t += 0.1
    assert ex.state == ExplorerState.NAVIGATING
    ex.pause()
    assert ex.state == ExplorerState.PAUSED and nav.cancels == 1
    x_paused = nav.pose[0]
    for _ in range(20):
        ex.step(obs_at(nav.pose, t))
        nav.advance(0.1)
        t += 0.1
    assert nav.pose[0] == x_paused and s.calls == 1  # holds still, does not plan
    ex.resume()
    ex.step(obs_at(nav.pose, t))
    assert ex.state == ExplorerState.NAVIGATING and s.calls == 2  # planned anew
    ex.stop()
    assert ex.state == ExplorerState.DONE and ex.reason == "stopped on request"
    ex.step(obs_at(nav.pose, t + 1))
    assert ex.state == ExplorerState.DONE and s.calls == 2


def test_explorer_reconsiders_at_the_planner_frequency():
    nav = KinematicNavClient((0.5, 0.5, 0.0), speed_mps=0.1)
    replacement = Goal(Pose2D(0.5, 1.5, 0.0), 2.0)
    s = ListStrategy([(3.5, 0.5, 0.0)], reconsider_answers=[None, replacement])
    ex = Explorer(s, nav, ExplorerConfig(planner_frequency=0.5))  # every 2 s
    ex.start()
    t = 0.0
    while t < 4.05:
        ex.step(obs_at(nav.pose, t))
        nav.advance(0.1)
        t += 0.1
    assert nav.sent[-1] == replacement.pose and len(nav.sent) == 2
    assert ex.goal is replacement


def test_frontier_explorer_maps_a_toy_world():
    """Frontier exploration end to end on a toy world: a 'sensor' reveals the true map within
    1.5 m of the robot; a kinematic move_base drives there. Exploration ends with the reachable
    space known."""
    truth = room_grid(6.0, 4.0, 0.1)
    truth.data[:25, 30] = 100  # an inner wall with a gap at the top
    known = truth.copy()
    known.data[:] = -1
    nav = KinematicNavClient((1.0, 1.0, 0.0), speed_mps=1.0)
    ex = Explorer(make_strategy("frontier"), nav, ExplorerConfig(planner_frequency=1.0))
    ex.start()
    g = truth.geometry
    yy, xx = np.mgrid[0 : g.height, 0 : g.width]
    cx, cy = g.cell_center(xx, yy)
    t = 0.0
    while t < 300 and not ex.finished:
        near = np.hypot(cx - nav.pose[0], cy - nav.pose[1]) < 1.5
        known.data[near] = truth.data[near]
        ex.step(ExplorationInput(known.copy(), None, None, None, tuple(nav.pose), t))
        nav.advance(0.1)
        t += 0.1
    assert ex.state == ExplorerState.DONE and "no frontiers" in ex.reason
    interior = truth.free_mask()
    assert np.mean(known.data[interior] >= 0) > 0.97
    assert ex.tracker.goals_reached >= 2


def test_segue_explorer_on_a_toy_world_terminates():
    """No Score end to end: a toy camera marks cells within 1.5 m in front of the robot as
    featured; the explorer stops when no pose sees enough unfeatured cells."""
    truth = room_grid(5.0, 4.0, 0.1)
    fm = np.zeros(truth.geometry.shape, bool)
    nav = KinematicNavClient((1.0, 1.0, 0.0), speed_mps=1.0)
    s = make_strategy("noscore-us", {"view": {"hfov_rad": 1.6, "max_range_m": 1.5},
                                     "reachability": {"robot_radius_m": 0.15},
                                     "uniform": {"num_samples": 60}, "min_visible_cells": 20},
                      seed=3, scorer_factory=ref_scorer_factory)
    ex = Explorer(s, nav)
    ex.start()
    cam = ViewSettings(hfov_rad=1.6, max_range_m=1.5)
    t = 0.0
    while t < 400 and not ex.finished:
        fm |= ref_view_mask(truth, nav.pose, cam)
        ex.step(ExplorationInput(truth, None, None, fm.copy(), tuple(nav.pose), t))
        nav.advance(0.5)
        t += 0.5
    assert ex.state == ExplorerState.DONE and "tau" in ex.reason
    assert np.mean(fm[truth.free_mask()]) > 0.9


def toy_noscore_run(unobservable_after_visits, t_end=150.0):
    truth = room_grid(5.0, 4.0, 0.1)
    fm = np.zeros(truth.geometry.shape, bool)
    pocket = np.zeros_like(fm)
    pocket[10:20, 30:40] = True  # 1 m x 1 m the toy camera never maps
    nav = KinematicNavClient((1.0, 1.0, 0.0), speed_mps=1.0)
    s = make_strategy("noscore-us", {"view": {"hfov_rad": 1.6, "max_range_m": 1.5},
                                     "reachability": {"robot_radius_m": 0.15},
                                     "uniform": {"num_samples": 60}, "min_visible_cells": 20,
                                     "unobservable_after_visits": unobservable_after_visits},
                      seed=3, scorer_factory=ref_scorer_factory)
    ex = Explorer(s, nav)
    ex.start()
    cam = ViewSettings(hfov_rad=1.6, max_range_m=1.5)
    t = 0.0
    while t < t_end and not ex.finished:
        fm |= ref_view_mask(truth, nav.pose, cam) & ~pocket
        ex.step(ExplorationInput(truth, None, None, fm.copy(), tuple(nav.pose), t))
        nav.advance(0.5)
        t += 0.5
    return ex, s, pocket


def test_unobservable_cells_stop_drawing_the_robot_back():
    ex, s, pocket = toy_noscore_run(2)
    assert ex.state == ExplorerState.DONE and "tau" in ex.reason
    done = s.visits.at_least(s.visits.geometry, 2)
    assert done[pocket].mean() > 0.9  # the pocket was written off ...
    assert done[~pocket].mean() < 0.05  # ... and little else
    stuck, _, _ = toy_noscore_run(0)  # without the guard the pocket keeps it going
    assert not stuck.finished
    assert stuck.tracker.goals_reached > ex.tracker.goals_reached


def test_visit_counts_follow_a_growing_grid():
    from segue.exploration.segue_strategy import VisitCounts
    from segue.grid import GridGeometry
    v = VisitCounts()
    g = GridGeometry(4, 3, 0.5, 0.0, 0.0)
    m = np.zeros(g.shape, bool)
    m[1, 2] = True
    v.add(g, m)
    v.add(g, m)
    bigger = GridGeometry(6, 5, 0.5, -0.5, -1.0)  # grew by 1 cell left, 2 cells down
    assert np.argwhere(v.at_least(bigger, 2)).tolist() == [[3, 3]]
    assert np.argwhere(v.at_least(g, 2)).tolist() == [[1, 2]]  # and back
    v.add(GridGeometry(4, 3, 0.3), np.ones((3, 4), bool))  # not aligned: starts over
    assert v.counts.max() == 1


def test_featured_cells_that_visits_do_not_update_are_written_off():
    """SeGuE: cells holding a feature that has not converged (score 0.6) but that reached goals
    leave unchanged (a camera that never maps them from there) stop counting after two visits;
    cells whose score the visit changed keep counting."""
    truth = room_grid(5.0, 4.0, 0.1)
    g = truth.geometry
    score = np.full(g.shape, 0.6, np.float32)
    conv = np.zeros(g.shape, np.uint8)
    feat = np.ones(g.shape, bool)
    params = {"view": {"hfov_rad": 1.6, "max_range_m": 1.5},
              "reachability": {"robot_radius_m": 0.15}, "uniform": {"num_samples": 60},
              "min_visible_cells": 20, "unobservable_after_visits": 2}

    def run(update_seen):
        s = make_strategy("segue-us", params, seed=1, scorer_factory=ref_scorer_factory)
        pose = (1.0, 1.0, 0.0)
        sc = np.zeros_like(score)
        sc[5:20, 5:20] = 0.6  # a patch of 1.5 m x 1.5 m that the goals all look at
        views = []
        for _ in range(3):
            goal = s.next_goal(ExplorationInput(truth, sc.copy(), conv, feat, pose, 0.0))
            assert isinstance(goal, Goal)
            pose = (goal.pose.x, goal.pose.y, goal.pose.yaw)
            seen = ref_view_mask(truth, pose, ViewSettings(hfov_rad=1.6, max_range_m=1.5))
            views.append(seen)
            if update_seen:
                sc[seen] *= 0.95  # the visit observed them: their score fell
            s.notify_result(goal, True)
        s.next_goal(ExplorationInput(truth, sc.copy(), conv, feat, pose, 0.0))  # absorbs
        return s, views

    s, views = run(update_seen=False)
    done = s.visits.at_least(g, 2)
    twice = np.sum(views, axis=0) >= 2
    patch = np.zeros(g.shape, bool)
    patch[5:20, 5:20] = True
    assert done.any() and np.array_equal(done, twice & patch)
    s, _ = run(update_seen=True)
    assert not s.visits.at_least(g, 1).any()
