"""Algorithm 1 as a state machine: plan, navigate, keep mapping, stop.

States: ``idle`` (not started), ``waiting`` (started, move_base's action server not up yet: the
explorer does not block, it reports that it waits), ``planning``, ``navigating``, ``paused``,
``returning`` (driving back to the start pose after exploring), ``done`` and ``failed``.

The owner calls :meth:`Explorer.step` with the newest :class:`ExplorationInput` whenever the maps
or the robot pose change (the episode runner at every control tick, the ROS node on a timer). One
step does at most one planning call. While navigating, the strategy may reconsider the goal at
``planner_frequency`` (frontier replans as explore_lite does; SeGuE drops a goal whose score fell
below tau if so configured). Goals that fail are blacklisted by the goal tracker; after
``max_consecutive_failures`` failures in a row the explorer fails with that reason.

Every transition, every planning call and, at most every ``status_period_s``, the current
progress are recorded as :class:`ExplorerStatus` in :attr:`Explorer.history` and handed to the
``on_status`` callback.
"""
from __future__ import annotations

import dataclasses
import enum
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from segue.config import check
from segue.exploration.navigation import GoalEvent, GoalTracker, GoalTrackerConfig
from segue.exploration.types import Done, ExplorationInput, Goal, Strategy
from segue.navigation import NavigationClient, Pose2D


class ExplorerState(enum.Enum):
    IDLE = "idle"
    WAITING = "waiting"
    PLANNING = "planning"
    NAVIGATING = "navigating"
    PAUSED = "paused"
    RETURNING = "returning"
    DONE = "done"
    FAILED = "failed"

    @property
    def finished(self) -> bool:
        return self in (ExplorerState.DONE, ExplorerState.FAILED)


@dataclass(frozen=True)
class ExplorerConfig:
    """Explorer parameters (``planner_frequency`` and ``progress_timeout`` as explore_lite)."""

    planner_frequency: float = 1.0  #: [Hz] how often a goal is reconsidered while driving
    return_to_start: bool = False  #: drive back to the start pose when exploration is done
    status_period_s: float = 1.0  #: progress records at most this often [s]
    navigation: GoalTrackerConfig = field(default_factory=GoalTrackerConfig)

    def __post_init__(self) -> None:
        check(self.planner_frequency >= 0.0, "planner_frequency must be >= 0 (0 = never)")
        check(self.status_period_s > 0.0, "status_period_s must be > 0")


@dataclass(frozen=True)
class ExplorerStatus:
    """One record of the status stream."""

    time_s: float
    state: str
    reason: str  #: why the last transition happened
    event: str  #: what this record is: "transition", "plan" or "progress"
    goals_sent: int
    goals_reached: int
    goals_failed: int
    path_length_m: float
    coverage: float = float("nan")
    average_entropy: float = float("nan")
    planning_time_s: float = float("nan")  #: wall time of the last planning call
    goal: tuple[float, float, float] | None = None
    goal_score: float = float("nan")


class Explorer:
    """Drives a :class:`Strategy` through a :class:`NavigationClient`."""

    def __init__(
        self,
        strategy: Strategy,
        client: NavigationClient,
        config: ExplorerConfig | None = None,
        on_status: Callable[[ExplorerStatus], None] | None = None,
    ) -> None:
        self.strategy = strategy
        self.client = client
        self.config = config or ExplorerConfig()
        nav = self.config.navigation
        override = getattr(strategy, "max_consecutive_failures", None)
        if override is not None:  # the strategy's own give-up rule (frontier: never)
            nav = dataclasses.replace(nav, max_consecutive_failures=int(override))
        self.tracker = GoalTracker(client, nav)
        self.on_status = on_status
        self.state = ExplorerState.IDLE
        self.reason = "not started"
        self.history: list[ExplorerStatus] = []
        self.planning_times_s: list[float] = []
        self.goal: Goal | None = None
        self.start_pose: Pose2D | None = None
        self.path_length_m = 0.0
        self.done_reason = ""
        #: which of ``types.ENDING_RULES`` ended the exploration ("" while it runs)
        self.ending_rule = ""
        self._last_pose: tuple[float, float, float] | None = None
        self._last_reconsider_s = -np.inf
        self._last_record_s = -np.inf
        self._resume_state = ExplorerState.PLANNING
        self._time_s = 0.0
        self._metrics: dict[str, float] = {}

    # -- control -------------------------------------------------------------------------
    def start(self) -> None:
        """Begin exploring (from idle; no effect otherwise)."""
        if self.state == ExplorerState.IDLE:
            self._transition(ExplorerState.WAITING, "started; waiting for the move_base server")

    def stop(self, reason: str = "stopped on request", rule: str = "stopped") -> None:
        """Cancel any goal and finish (``done``); ``rule`` is the ending rule recorded
        (``stopped``, or ``budget`` for a budget that ran out)."""
        if self.state.finished:
            return
        self.tracker.cancel()
        self.goal = None
        self.done_reason = reason
        self.ending_rule = rule
        self._transition(ExplorerState.DONE, reason)

    def fail(self, reason: str) -> None:
        """Cancel any goal and finish (``failed``) with ``reason`` (the owner's own faults)."""
        if self.state.finished:
            return
        self.tracker.cancel()
        self.goal = None
        self.done_reason = reason
        self._transition(ExplorerState.FAILED, reason)

    def adopt(self, goal: Goal, robot_pose: Sequence[float], time_s: float, reason: str) -> None:
        """Take over ``goal`` (an explorer restarted from its checkpoint): send it again and
        navigate to it. Only from ``waiting`` once the server is ready, or from ``planning``."""
        self._time_s = float(time_s)
        self.goal = goal
        self.tracker.send(goal.pose, robot_pose, time_s)
        self._last_reconsider_s = float(time_s)
        self._transition(ExplorerState.NAVIGATING, reason)

    def pause(self, reason: str = "paused on request") -> None:
        """Cancel the current goal and hold until :meth:`resume`."""
        if self.state in (ExplorerState.IDLE, ExplorerState.PAUSED) or self.state.finished:
            return
        self._resume_state = (self.state if self.state in (ExplorerState.RETURNING,
                                                           ExplorerState.WAITING)
                              else ExplorerState.PLANNING)
        self.tracker.cancel()
        self._transition(ExplorerState.PAUSED, reason)

    def resume(self, reason: str = "resumed") -> None:
        """Continue after :meth:`pause`: plan anew (the map has changed), or drive home again."""
        if self.state != ExplorerState.PAUSED:
            return
        if self._resume_state == ExplorerState.RETURNING:
            self._send_home(f"{reason}; driving back to the start pose")
        elif self._resume_state == ExplorerState.WAITING:
            self._transition(ExplorerState.WAITING, f"{reason}; waiting for the move_base server")
        else:
            self._transition(ExplorerState.PLANNING, reason)

    @property
    def finished(self) -> bool:
        return self.state.finished

    def set_metrics(self, **metrics: float) -> None:
        """Metrics to carry in the status stream (``coverage``, ``average_entropy``)."""
        self._metrics.update({k: float(v) for k, v in metrics.items()})

    # -- the loop ------------------------------------------------------------------------
    def step(self, obs: ExplorationInput) -> ExplorerState:
        """Advance the state machine with the newest observation; returns the state."""
        self._time_s = float(obs.time_s)
        self._track_path(obs.robot_pose)
        if self.start_pose is None:
            x, y, yaw = obs.robot_pose
            self.start_pose = Pose2D(x, y, yaw)
        obs = dataclasses.replace(obs, blacklist=self.tracker.blacklist)
        s = self.state
        if s == ExplorerState.WAITING:
            if self.client.server_ready():
                self._transition(ExplorerState.PLANNING, "move_base server is up")
            elif self._time_s - self._last_record_s >= self.config.status_period_s:
                self._record("progress", "waiting for the move_base action server")
        if self.state == ExplorerState.PLANNING:
            self._plan(obs)
        elif self.state == ExplorerState.NAVIGATING:
            self._navigate(obs)
        elif self.state == ExplorerState.RETURNING:
            self._return(obs)
        if (not self.state.finished and self.state != ExplorerState.IDLE
                and self._time_s - self._last_record_s >= self.config.status_period_s):
            self._record("progress", self.reason)
        return self.state

    def _plan(self, obs: ExplorationInput) -> None:
        t0 = time.perf_counter()
        result = self.strategy.next_goal(obs)
        dt = time.perf_counter() - t0
        self.planning_times_s.append(dt)
        self._apply(result, obs, dt, "planned")

    def _apply(self, result: Goal | Done, obs: ExplorationInput, dt: float, verb: str) -> None:
        if isinstance(result, Done):
            self.tracker.cancel()
            self.goal = None
            self.done_reason = result.reason
            self.ending_rule = result.rule
            self._record("plan", result.reason, planning_time_s=dt)
            if self.config.return_to_start:
                self._send_home(f"{result.reason}; driving back to the start pose")
            else:
                self._transition(ExplorerState.DONE, result.reason)
            return
        self.goal = result
        self.tracker.send(result.pose, obs.robot_pose, obs.time_s)
        self._last_reconsider_s = obs.time_s
        p = result.pose
        reason = f"{verb} goal ({p.x:.2f}, {p.y:.2f}, {p.yaw:.2f}) score {result.score:.3f}"
        self._record("plan", reason, planning_time_s=dt)
        self._transition(ExplorerState.NAVIGATING, reason)

    def _server_event(self, event: GoalEvent, why: str) -> bool:
        """The move_base server was lost (hold, say so once) or is back (goal re-sent)."""
        if event == GoalEvent.SERVER_LOST:
            if not self.reason.startswith("move_base server lost"):
                self._transition(self.state, why)
            else:
                self.reason = why
            return True
        if event == GoalEvent.RESENT:
            self._transition(self.state, why)
            return True
        return False

    def _navigate(self, obs: ExplorationInput) -> None:
        event, why = self.tracker.update(obs.robot_pose, obs.time_s)
        if self._server_event(event, why):
            return
        goal = self.goal
        if event == GoalEvent.REACHED:
            if goal is not None:
                self.strategy.notify_result(goal, True)
            self.goal = None
            self._transition(ExplorerState.PLANNING, why)
            self._plan(obs)
            return
        if event == GoalEvent.FAILED:
            if goal is not None:
                self.strategy.notify_result(goal, False)
            self.goal = None
            if self.tracker.gave_up:
                n = self.tracker.consecutive_failures
                self.ending_rule = "navigation_failures"
                self._transition(ExplorerState.FAILED,
                                 f"{n} consecutive navigation failures (last: {why})")
                return
            self._transition(ExplorerState.PLANNING, f"goal failed: {why}; blacklisted")
            self._plan(obs)
            return
        f = self.config.planner_frequency
        if f > 0 and obs.time_s - self._last_reconsider_s >= 1.0 / f and self.goal is not None:
            self._last_reconsider_s = obs.time_s
            t0 = time.perf_counter()
            result = self.strategy.reconsider(obs, self.goal)
            dt = time.perf_counter() - t0
            if result is not None:
                self.planning_times_s.append(dt)
                self._apply(result, obs, dt, "replanned")

    def _send_home(self, reason: str) -> None:
        assert self.start_pose is not None
        self.tracker.send(self.start_pose, self._last_pose or (0.0, 0.0, 0.0), self._time_s,
                          blacklist_on_failure=False)
        self._transition(ExplorerState.RETURNING, reason)

    def _return(self, obs: ExplorationInput) -> None:
        event, why = self.tracker.update(obs.robot_pose, obs.time_s)
        if self._server_event(event, why):
            return
        if event == GoalEvent.REACHED:
            self._transition(ExplorerState.DONE, f"{self.done_reason}; returned to the start pose")
        elif event == GoalEvent.FAILED:
            self._transition(ExplorerState.DONE,
                             f"{self.done_reason}; return to the start pose failed: {why}")

    # -- bookkeeping ---------------------------------------------------------------------
    def _track_path(self, pose: Sequence[float]) -> None:
        if self._last_pose is not None:
            self.path_length_m += float(np.hypot(pose[0] - self._last_pose[0],
                                                 pose[1] - self._last_pose[1]))
        self._last_pose = (float(pose[0]), float(pose[1]), float(pose[2]))

    def _transition(self, state: ExplorerState, reason: str) -> None:
        self.state = state
        self.reason = reason
        self._record("transition", reason)

    def _record(self, event: str, reason: str, planning_time_s: float = float("nan")) -> None:
        g = self.goal
        t = self.tracker
        status = ExplorerStatus(
            time_s=self._time_s,
            state=self.state.value,
            reason=reason,
            event=event,
            goals_sent=t.goals_sent,
            goals_reached=t.goals_reached,
            goals_failed=t.goals_failed,
            path_length_m=self.path_length_m,
            coverage=self._metrics.get("coverage", float("nan")),
            average_entropy=self._metrics.get("average_entropy", float("nan")),
            planning_time_s=planning_time_s,
            goal=(g.pose.x, g.pose.y, g.pose.yaw) if g is not None else None,
            goal_score=g.score if g is not None else float("nan"),
        )
        self._last_record_s = self._time_s
        self.history.append(status)
        if self.on_status is not None:
            self.on_status(status)
