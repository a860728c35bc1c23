"""Faults of the explorer node (issue 13), on the node class with fakes (ros_fakes: no master).

* a failing ``score_poses`` (scorer: service) never stops the step loop: retries with backoff,
  the in-process scorer answers meanwhile, or without it the exploration fails with the reason;
* any other failing step is counted, and the exploration fails after ``max_step_failures``;
* a semantic mapper that stops publishing pauses the exploration, which resumes when it is back;
* move_base lost with a goal active: held, and the goal re-sent when the server is back;
* a restarted explorer takes up its checkpoint and adopts the goal still active on move_base;
* shutdown before the end writes the results, marked interrupted.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import rospy
from explore_doubles import ScriptedNavClient
from geometry_msgs.msg import TransformStamped
from ros_fakes import install

from segue.grid import GridGeometry, OccupancyGrid
from segue.navigation import GoalState, Pose2D

pytest.importorskip("segue.msg", reason="needs the built messages (source devel/setup.bash)")

from segue.ros import explorer_node as en  # noqa: E402
from segue.ros.conversions import SemanticGrids, score_grid_to_msg  # noqa: E402


class NavDouble(ScriptedNavClient):
    """ScriptedNavClient with actionlib goal ids (what the checkpoint keeps)."""

    def __init__(self, ready: bool = True) -> None:
        super().__init__(ready)
        self.cancelled_ids: list[str] = []

    def send(self, goal: Pose2D) -> None:
        super().send(goal)

    @property
    def goal_id(self) -> str:
        return f"goal-{len(self.sent)}" if self.sent else ""

    def cancel_goal_id(self, goal_id: str) -> None:
        self.cancelled_ids.append(goal_id)


def room() -> OccupancyGrid:
    """A 4 m x 3 m room: free inside, walls around, all known."""
    data = np.zeros((60, 80), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    return OccupancyGrid(data, GridGeometry(80, 60, 0.05, 0.0, 0.0))


def set_pose(node, t_s: float, x: float = 2.0, y: float = 1.5) -> None:
    ts = TransformStamped()
    ts.header.frame_id = "map"
    ts.header.stamp = rospy.Time.from_sec(t_s)
    ts.child_frame_id = "base_link"
    ts.transform.translation.x, ts.transform.translation.y = x, y
    ts.transform.rotation.w = 1.0
    node.tf.set_transform(ts, "test")


def score_msg(t_s: float):
    g = room().geometry
    grids = SemanticGrids(g, np.full(g.shape, 0.9, np.float32), np.zeros(g.shape, np.uint8),
                          np.ones(g.shape, bool))
    return score_grid_to_msg(grids, "map", rospy.Time.from_sec(t_s))


def make_node(ros, tmp_path, nav=None, run_id="run-1", **params):
    cfg = dict(method="segue-us", output_dir=str(tmp_path / "out"),
               checkpoint_path=str(tmp_path / "explorer_checkpoint.json"))
    cfg.update(params)
    node = en.ExplorerNode(en.ExplorerNodeConfig(**cfg), client=nav or NavDouble(),
                           run_id=run_id)
    node._occupancy = room()
    return node


def step(ros, node, t_s: float, **pose) -> str:
    ros.set_time(t_s)
    set_pose(node, t_s, **pose)
    node._on_timer(None)
    return node.explorer.state.value


@pytest.fixture
def ros(monkeypatch, tmp_path):
    monkeypatch.setenv("ROS_HOME", str(tmp_path))
    return install(monkeypatch)


# ------------------------------------------------------------------------ defect 3: scoring


class ScorePosesDouble:
    """Answers ``score_poses`` calls (installed as the fake ServiceProxy's handler)."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, poses):
        from types import SimpleNamespace

        self.calls += 1
        n = len(poses)
        return SimpleNamespace(scores=[0.5] * n, visible_counts=[100] * n,
                               score_sums=[50.0] * n, success=True, message="")


def service_node(ros, tmp_path, **params):
    node = en.ExplorerNode(en.ExplorerNodeConfig(method="segue-us", scorer="service", **params),
                           client=NavDouble(), run_id="r")
    node._occupancy = room()
    clock = [100.0]
    node.service_scorer.clock = lambda: clock[0]
    return node, clock


def test_failed_score_poses_falls_back_and_retries_with_backoff(ros, tmp_path):
    node, clock = service_node(ros, tmp_path)
    service = ScorePosesDouble()
    # score_poses is not there (the nodelet manager died): the in-process scorer plans
    assert step(ros, node, 1.0) == "navigating"
    sc = node.service_scorer
    assert sc.total_failures == 1 and sc.fallback_calls >= 1 and sc.retry_at == 101.0
    ros.service_handlers["score_poses"] = service
    # within the 1 s backoff the service is not asked again
    node.client.set_state(GoalState.SUCCEEDED)
    step(ros, node, 2.0)
    assert service.calls == 0 and node.step_failures == 0
    del ros.service_handlers["score_poses"]
    clock[0] = 101.5  # past it: tried, fails again, the next wait is 2 s
    node.client.set_state(GoalState.SUCCEEDED)
    step(ros, node, 3.0)
    assert sc.failures == 2 and sc.retry_at == pytest.approx(103.5)
    ros.service_handlers["score_poses"] = service
    clock[0] = 104.0
    node.client.set_state(GoalState.SUCCEEDED)
    fallback_calls = sc.fallback_calls
    assert step(ros, node, 4.0) == "navigating"
    assert sc.failures == 0 and service.calls >= 1 and sc.fallback_calls == fallback_calls
    assert node.step_errors == 0 and node.explorer.tracker.goals_reached == 3


def test_score_poses_down_without_fallback_fails_with_a_reason(ros, tmp_path):
    node, clock = service_node(ros, tmp_path, scorer_fallback=False, score_service_give_up_s=60.0,
                               output_dir=str(tmp_path / "out"))
    for k in range(10):  # waits (and says so) without counting step failures
        clock[0] = 5.0 * k
        assert step(ros, node, 1.0 + k) == "planning"
    assert node.step_failures == 0
    clock[0] = 61.0
    assert step(ros, node, 20.0) == "failed"
    reason = node.explorer.reason
    assert "pose scorer service is unavailable" in reason and "score_poses" in reason
    statuses = ros.published("~status")
    assert statuses[-1].state == "failed" and statuses[-1].reason == reason
    summary = json.loads((tmp_path / "out" / "exploration.json").read_text())
    assert summary["state"] == "failed" and summary["faults"]["score_service_failures"] >= 1


def test_a_step_that_keeps_failing_fails_the_exploration_not_the_timer(ros, tmp_path):
    node = make_node(ros, tmp_path, max_step_failures=3)

    def boom(obs):
        raise RuntimeError("strategy exploded")

    node.strategy.next_goal = boom
    assert step(ros, node, 1.0) == "planning"
    assert step(ros, node, 2.0) == "planning" and node.step_failures == 2
    assert step(ros, node, 3.0) == "failed"
    assert "3 explorer steps failed in a row" in node.explorer.reason
    assert "strategy exploded" in node.explorer.reason
    assert (tmp_path / "out" / "exploration.json").is_file()
    step(ros, node, 4.0)  # still callable: nothing raises out of the timer callback


# --------------------------------------------------------------- a mapper that went silent


def test_silent_mapper_pauses_and_resumes(ros, tmp_path):
    node = make_node(ros, tmp_path, score_grid_timeout_s=10.0)
    ros.set_time(1.0)
    node._on_score(score_msg(1.0))
    assert step(ros, node, 1.5) == "navigating"
    sent = len(node.client.sent)
    assert step(ros, node, 8.0) == "navigating"  # 7 s: not stale yet
    assert step(ros, node, 12.0) == "paused"
    assert "semantic mapper stopped publishing" in node.explorer.reason
    assert node.client.cancels >= 1  # no driving on stale data
    assert step(ros, node, 14.0) == "paused" and len(node.client.sent) == sent
    ros.set_time(15.0)
    node._on_score(score_msg(15.0))
    assert step(ros, node, 15.5) in ("planning", "navigating")
    assert node.fault_counts()["mapper_stale_pauses"] == 1
    # a pause asked for through ~pause is not lifted by the mapper coming back
    node._srv_pause(None)
    node._on_score(score_msg(16.0))
    assert step(ros, node, 16.5) == "paused"


# ----------------------------------------------------------------------- move_base lost


def test_lost_move_base_holds_the_goal_and_resends_it():
    from segue.exploration.navigation import GoalEvent, GoalTracker, GoalTrackerConfig

    nav = NavDouble()
    t = GoalTracker(nav, GoalTrackerConfig(progress_timeout=10.0))
    t.send(Pose2D(3.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
    nav.ready = False  # the server died
    for ts in (1.0, 5.0, 30.0):  # far past the progress timeout: still held, not failed
        ev, why = t.update((0.0, 0.0, 0.0), ts)
        assert ev == GoalEvent.SERVER_LOST and "lost" in why
    assert t.server_lost and t.goals_failed == 0 and len(t.blacklist) == 0
    nav.ready = True
    nav.set_state(GoalState.LOST)  # the new server does not know the goal
    ev, why = t.update((0.0, 0.0, 0.0), 31.0)
    assert ev == GoalEvent.RESENT and "back after 30 s" in why
    assert nav.sent[-1] == Pose2D(3.0, 0.0, 0.0) and len(nav.sent) == 2
    assert t.update((0.5, 0.0, 0.0), 32.0)[0] == GoalEvent.NONE  # progress timer restarted
    # a server that restarted between two updates: LOST is re-sent, a bounded number of times
    for _ in range(t.config.max_goal_resends - 1):
        nav.set_state(GoalState.LOST)
        assert t.update((0.5, 0.0, 0.0), 33.0)[0] == GoalEvent.RESENT
    nav.set_state(GoalState.LOST)
    assert t.update((0.5, 0.0, 0.0), 34.0)[0] == GoalEvent.FAILED
    assert t.server_losses == 1


def test_explorer_waits_for_move_base_and_says_so(ros, tmp_path):
    node = make_node(ros, tmp_path)
    assert step(ros, node, 1.0) == "navigating"
    goal = node.client.sent[-1]
    node.client.ready = False
    for ts in (2.0, 10.0, 50.0):
        assert step(ros, node, ts) == "navigating"
    assert node.explorer.reason.startswith("move_base server lost")
    assert ros.published("~status")[-1].reason.startswith("move_base server lost")
    node.client.ready = True
    step(ros, node, 51.0)
    assert node.client.sent[-1] == goal and "goal re-sent" in node.explorer.reason
    assert node.explorer.tracker.goals_failed == 0


# ------------------------------------------------------------------- restart, shutdown


def test_restarted_explorer_takes_up_its_checkpoint_and_adopts_the_goal(ros, tmp_path):
    node = make_node(ros, tmp_path, checkpoint_period_s=1.0)
    for k, x in enumerate((2.0, 2.2, 2.4)):
        step(ros, node, 1.0 + k, x=x)
    node.explorer.tracker.blacklist.add(0.5, 0.5, 0.3)
    node.explorer.tracker.goals_failed = 2
    step(ros, node, 4.0, x=2.6)
    assert node.explorer.state.value == "navigating" and node.checkpoints_written >= 2
    goal = node.explorer.goal
    old_id = node.client.goal_id
    before = node.checkpoint_state()

    nav2 = NavDouble(ready=False)
    again = make_node(ros, tmp_path, nav=nav2, checkpoint_period_s=1.0)
    assert again.resumed_from is not None
    assert again.trajectory == node.trajectory and again.goals == node.goals
    t2 = again.explorer.tracker
    assert t2.blacklist.entries == node.explorer.tracker.blacklist.entries
    assert (t2.goals_sent, t2.goals_failed) == (before["goals_sent"], 2)
    assert again.explorer.start_pose == node.explorer.start_pose
    assert math.isclose(again.explorer.path_length_m, node.explorer.path_length_m)
    assert step(ros, again, 5.0, x=2.6) == "waiting"  # move_base not up yet
    nav2.ready = True
    assert step(ros, again, 6.0, x=2.6) == "navigating"
    assert nav2.cancelled_ids == [old_id]
    assert nav2.sent[0] == goal.pose
    assert any("adopted the goal" in h.reason for h in again.explorer.history)

    # another launch (another /run_id) starts afresh
    fresh = make_node(ros, tmp_path, run_id="run-2")
    assert fresh.resumed_from is None and fresh.trajectory == []


def test_shutdown_before_the_end_writes_interrupted_results(ros, tmp_path):
    node = make_node(ros, tmp_path)
    assert node._on_shutdown in ros.shutdown_hooks
    for k in range(3):
        step(ros, node, 1.0 + k, x=2.0 + 0.1 * k)
    node._on_shutdown()
    out = tmp_path / "out"
    summary = json.loads((out / "exploration.json").read_text())
    assert summary["interrupted"] is True and summary["state"] == "navigating"
    traj = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)
    assert traj.shape == (3, 4) and traj[-1, 1] == pytest.approx(2.2)
    assert (out / "trajectory.png").stat().st_size > 1000
    assert (tmp_path / "explorer_checkpoint.json").is_file()
