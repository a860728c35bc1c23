"""Goal tracking over a :class:`segue.navigation.NavigationClient` (move_base).

The tracker sends one goal at a time and, called with the robot pose and the time, reports what
became of it:

* SUCCEEDED: reached; the consecutive-failure count is reset.
* ABORTED, REJECTED, LOST, RECALLED, or PREEMPTED by someone else: failed; the goal's
  neighbourhood (``blacklist_radius_m``) is blacklisted.
* No progress for ``progress_timeout`` seconds (the distance to the goal has not fallen by
  ``progress_min_distance_m`` below its best value so far): the goal is cancelled and fails as
  above, as explore_lite does.

* The action server is lost while a goal is active (the client's ``server_ready()`` turns false:
  its status topic went silent or it disconnected): SERVER_LOST, every update until it is back;
  the progress timeout is held meanwhile. When it is back the goal is re-sent (RESENT), as it is
  when a server that restarted between two updates reports the goal LOST (at most
  ``max_goal_resends`` times per goal; a goal lost more often fails as above).

After ``max_consecutive_failures`` failures in a row (0: never) :attr:`GoalTracker.gave_up` is
true; the explorer stops with that reason. Time is whatever clock the caller passes (sim time
in episodes, ROS time on the robot), so the tracker is deterministic.
"""
from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from segue.config import check
from segue.exploration.types import Blacklist
from segue.navigation import GoalState, NavigationClient, Pose2D


@dataclass(frozen=True)
class GoalTrackerConfig:
    """Goal tracking parameters."""

    progress_timeout: float = 30.0  #: [s] without progress before a goal is abandoned
    progress_min_distance_m: float = 0.1  #: a drop of the goal distance that counts as progress
    blacklist_radius_m: float = 0.5  #: neighbourhood of a failed goal that is blacklisted [m]
    #: give up after this many failures in a row (0: never; each failure is blacklisted anyway)
    max_consecutive_failures: int = 5
    #: re-sends of one goal after the server was lost or restarted before it counts as failed
    max_goal_resends: int = 3

    def __post_init__(self) -> None:
        check(self.progress_timeout > 0.0, "progress_timeout must be > 0")
        check(self.progress_min_distance_m > 0.0, "progress_min_distance_m must be > 0")
        check(self.blacklist_radius_m >= 0.0, "blacklist_radius_m must be >= 0")
        check(self.max_consecutive_failures >= 0,
              "max_consecutive_failures must be >= 0 (0 = never give up)")
        check(self.max_goal_resends >= 0, "max_goal_resends must be >= 0")


class GoalEvent(enum.Enum):
    NONE = "none"  #: no goal, or still on the way
    REACHED = "reached"
    FAILED = "failed"
    SERVER_LOST = "server_lost"  #: the action server is gone; waiting for it
    RESENT = "resent"  #: the server is back (or restarted): the goal was sent again


_FAILED_STATES = (GoalState.ABORTED, GoalState.REJECTED, GoalState.LOST, GoalState.RECALLED,
                  GoalState.PREEMPTED)


class GoalTracker:
    """Sends goals through a navigation client and watches them (see the module docstring)."""

    def __init__(self, client: NavigationClient, config: GoalTrackerConfig | None = None,
                 blacklist: Blacklist | None = None) -> None:
        self.client = client
        self.config = config or GoalTrackerConfig()
        self.blacklist = blacklist if blacklist is not None else Blacklist()
        self.goal: Pose2D | None = None
        self.goals_sent = 0
        self.goals_reached = 0
        self.goals_failed = 0
        self.consecutive_failures = 0
        self.last_failure = ""
        self._best_distance = np.inf
        self._last_progress_s = 0.0
        self._blacklist_failures = True
        self._lost_since_s: float | None = None  # when the server was found lost
        self._resends = 0  # of the current goal
        self.goals_resent = 0
        self.server_losses = 0

    @property
    def active(self) -> bool:
        return self.goal is not None

    @property
    def gave_up(self) -> bool:
        m = self.config.max_consecutive_failures
        return m > 0 and self.consecutive_failures >= m

    def send(self, goal: Pose2D, robot_pose: Sequence[float], time_s: float,
             blacklist_on_failure: bool = True) -> None:
        """Send ``goal`` (preempting any current one) and start watching it."""
        self.client.send(goal)
        self.goal = goal
        self.goals_sent += 1
        self._best_distance = self._distance(robot_pose)
        self._last_progress_s = float(time_s)
        self._blacklist_failures = blacklist_on_failure
        self._resends = 0
        self._lost_since_s = None

    @property
    def server_lost(self) -> bool:
        """The server was lost while a goal was active and is not back yet."""
        return self._lost_since_s is not None

    def _resend(self, robot_pose: Sequence[float], time_s: float, why: str
                ) -> tuple[GoalEvent, str]:
        assert self.goal is not None
        self.client.send(self.goal)
        self._resends += 1
        self.goals_resent += 1
        self._best_distance = self._distance(robot_pose)
        self._last_progress_s = float(time_s)
        return GoalEvent.RESENT, why

    def cancel(self) -> None:
        """Cancel the current goal (not counted as a failure)."""
        if self.goal is not None:
            self.client.cancel()
        self.goal = None

    def _distance(self, robot_pose: Sequence[float]) -> float:
        if self.goal is None:
            return np.inf
        return float(np.hypot(robot_pose[0] - self.goal.x, robot_pose[1] - self.goal.y))

    def _fail(self, reason: str) -> tuple[GoalEvent, str]:
        assert self.goal is not None
        if self._blacklist_failures:
            self.blacklist.add(self.goal.x, self.goal.y, self.config.blacklist_radius_m)
        self.goals_failed += 1
        self.consecutive_failures += 1
        self.last_failure = reason
        self.goal = None
        self._lost_since_s = None
        return GoalEvent.FAILED, reason

    def update(self, robot_pose: Sequence[float], time_s: float) -> tuple[GoalEvent, str]:
        """Check the current goal; returns the event and a reason for failures."""
        if self.goal is None:
            return GoalEvent.NONE, ""
        state = GoalState(self.client.state())
        if state == GoalState.SUCCEEDED:
            self.goals_reached += 1
            self.consecutive_failures = 0
            self.goal = None
            self._lost_since_s = None
            return GoalEvent.REACHED, "goal reached"
        if not self.client.server_ready():
            if self._lost_since_s is None:
                self._lost_since_s = float(time_s)
                self.server_losses += 1
            return GoalEvent.SERVER_LOST, (
                f"move_base server lost {time_s - self._lost_since_s:.0f} s ago (status silent "
                f"or disconnected); waiting for it to come back")
        can_resend = self._resends < self.config.max_goal_resends
        if self._lost_since_s is not None:
            away = time_s - self._lost_since_s
            self._lost_since_s = None
            if can_resend:
                return self._resend(robot_pose, time_s,
                                    f"move_base server is back after {away:.0f} s; goal re-sent")
        if state == GoalState.LOST and can_resend:  # the server restarted between two updates
            return self._resend(robot_pose, time_s, "move_base lost the goal (server restarted?); "
                                                    "goal re-sent")
        if state in _FAILED_STATES:
            return self._fail(f"move_base reported {state.name}")
        d = self._distance(robot_pose)
        if d < self._best_distance - self.config.progress_min_distance_m:
            self._best_distance = d
            self._last_progress_s = float(time_s)
        elif time_s - self._last_progress_s > self.config.progress_timeout:
            self.client.cancel()
            return self._fail(f"no progress for {self.config.progress_timeout:g} s")
        return GoalEvent.NONE, ""
