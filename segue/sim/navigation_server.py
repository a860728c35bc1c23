"""An in-process move_base: global plan, path following, replanning, goal states.

:class:`NavigationServer` behaves like ``move_base`` (``move_base_msgs/MoveBaseAction``) toward
the explorer, but is driven by its caller, which owns time and the robot's map::

    server.send_goal(Pose2D(x, y, yaw))          # preempts the current goal, like actionlib
    v, w = server.step(dt_s, robot_pose, occupancy)   # every control cycle
    server.state()  # GoalState: PENDING, ACTIVE, SUCCEEDED, ABORTED, PREEMPTED, RECALLED
    server.path     # the current global plan, (N, 2) map frame (nav_msgs/Path)

It plans on the robot's own :class:`~segue.grid.OccupancyGrid` (not the ground truth) with
:mod:`segue.sim.planner`, follows the plan with a pure-pursuit controller, replans every
``replan_period_s`` and at once when a lethal cell appears on the remaining path, and reports:

* SUCCEEDED when the robot is within ``xy_goal_tolerance_m`` and ``yaw_goal_tolerance_rad``;
* ABORTED when no plan is found for ``planner_patience_s`` (unreachable goal), or when the robot
  is stuck and every recovery behaviour has been tried without the robot making progress;
* PREEMPTED when cancelled while active, or replaced by a new goal (RECALLED if cancelled
  before it started, as actionlib does).

Recovery, as move_base's recovery behaviours: the robot is *stuck* when it was commanded to move
but its pose has not changed for ``stuck_timeout_s`` (wedged against something its map does not
show, e.g. an obstacle inside the LiDAR's minimum range), or when it has not moved
``progress_distance_m`` for ``progress_timeout_s`` (move_base's oscillation timeout). Then the
next behaviour of ``recovery_behaviors`` runs: ``"clear"`` (rebuild the costmap and replan),
``"back_up"`` (drive straight backwards ``backup_distance_m``, if the map shows the cells behind
the robot free), ``"rotate"`` (turn on the spot by ``rotate_angle_rad``, move_base's
rotate_recovery). Each ends after its motion or ``recovery_timeout_s``; then the robot replans
and drives on. Progress (moving ``progress_distance_m`` outside a recovery) starts the list over;
when it is exhausted the goal is ABORTED ("no progress after recovery").

:class:`InProcessNavigationClient` is the :class:`segue.navigation.NavigationClient` over it. A
ROS node serves ``move_base`` by forwarding the action's goal/cancel to the same object and
publishing :attr:`NavigationServer.path` as ``nav_msgs/Path`` (:attr:`plan_version` changes
whenever it does).
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Tuple

import numpy as np

from segue.config import check
from segue.grid import OccupancyGrid
from segue.navigation import GoalState, Pose2D
from segue.sim.planner import Costmap, PlannerConfig, build_costmap, path_blocked, plan
from segue.sim.robot import RobotConfig
from segue.transforms import wrap_angle

log = logging.getLogger(__name__)


RECOVERY_BEHAVIORS = ("clear", "back_up", "rotate")


def _jackal_planner() -> PlannerConfig:
    # navfn plans for a disc: the Jackal's circumscribed radius (0.333 m for 0.508 x 0.430 m)
    # keeps the whole box clear at any heading
    return PlannerConfig(robot_radius_m=round(RobotConfig().circumscribed_radius_m, 3))


@dataclass(frozen=True)
class NavigationConfig:
    """move_base-like behaviour (defaults close to a Jackal's navigation stack)."""

    planner: PlannerConfig = field(default_factory=_jackal_planner)
    xy_goal_tolerance_m: float = 0.25
    yaw_goal_tolerance_rad: float = 0.25
    max_linear_mps: float = 0.5
    max_angular_radps: float = 1.0
    #: pure-pursuit lookahead along the plan; short, so that the robot stays on the plan around
    #: corners (pure pursuit cuts corners by up to about half the lookahead)
    lookahead_m: float = 0.3
    rotate_in_place_rad: float = 0.9  #: turn on the spot when the heading error exceeds this
    #: depth of the strip ahead of the footprint's front edge that must be free of occupied cells
    #: before driving forward [m] (0 = no check)
    front_check_m: float = 0.1
    heading_gain: float = 2.0  #: w = gain * heading error (rotations in place, final yaw)
    slow_down_m: float = 0.6  #: speed ramps down linearly within this distance of the goal
    min_linear_mps: float = 0.05  #: slowest forward speed while following
    replan_period_s: float = 0.0  #: periodic replanning (0 = only on new goals and blockages,
    #: move_base's planner_frequency 0)
    planner_retry_s: float = 0.5  #: after a failed plan, try again this often
    planner_patience_s: float = 3.0  #: abort after this long without any valid plan
    #: recover (then abort) after this long without moving progress_distance_m
    progress_timeout_s: float = 15.0
    progress_distance_m: float = 0.2
    blocked_check_period_s: float = 0.5  #: how often the remaining path is checked for lethal cells
    #: behaviours tried in turn when the robot is stuck (empty: abort at once)
    recovery_behaviors: Tuple[str, ...] = ("clear", "back_up", "rotate", "back_up", "rotate")
    #: stuck: commanded to move, yet moved less than 0.02 m and turned less than 0.05 rad in this
    #: long [s] (0 = only the progress timeout detects it)
    stuck_timeout_s: float = 2.0
    backup_distance_m: float = 0.3  #: how far "back_up" reverses [m]
    footprint_length_m: float = RobotConfig.length_m  #: the box "back_up" checks behind [m]
    footprint_width_m: float = RobotConfig.width_m
    backup_speed_mps: float = 0.15  #: reversing speed [m/s]
    rotate_angle_rad: float = 2.0 * np.pi  #: how far "rotate" turns
    recovery_timeout_s: float = 10.0  #: a recovery behaviour ends after this long at most [s]
    #: the list of recovery behaviours starts over once the robot is this far from where the
    #: last one began (so a robot that backs up and wedges itself again runs out of them) [m]
    recovery_reset_distance_m: float = 1.0
    #: a stall: commanded to move, yet the pose moved less than 1 mm and 1 mrad in this long [s],
    #: i.e. the footprint touches something (0 = off: only the stuck watchdog sees it). A stall
    #: starts a straight nudge of ``nudge_distance_m`` away from the contact, then a replan with
    #: ``stall_clearance_m`` more clearance. A robot never stalls in free motion, so an episode
    #: without contact drives exactly as it did without this
    stall_timeout_s: float = 1.0
    #: how far a nudge drives straight [m]: backwards after a stalled forward motion, forwards
    #: after a stalled backward one, forwards then backwards (alternating) after a stalled turn
    #: on the spot; only where the map shows the strip free. Where it shows an occupied cell
    #: within this strip, the nudge is as long as the free part of the strip, in steps of half a
    #: map cell (the strip test's sampling step, the finest the map resolves), down to one step
    nudge_distance_m: float = 0.1
    max_nudges_per_goal: int = 4  #: then stalls are left to the stuck watchdog and recovery
    #: extra clearance of the plans after a stall, for the rest of the goal [m]: the planner's
    #: disc keeps occupied cell centres 0.333 m away, while the rotating box with the world's
    #: obstacle surfaces needs up to about 0.35-0.39 m (the box's corners plus half a map cell's
    #: diagonal); falls back to the normal clearance when no such plan exists
    stall_clearance_m: float = 0.05

    def __post_init__(self) -> None:
        check(self.xy_goal_tolerance_m > 0, "xy_goal_tolerance_m must be > 0")
        check(self.yaw_goal_tolerance_rad > 0, "yaw_goal_tolerance_rad must be > 0")
        check(self.max_linear_mps > 0 and self.max_angular_radps > 0, "speed limits must be > 0")
        check(self.lookahead_m > 0, "lookahead_m must be > 0")
        check(0 < self.rotate_in_place_rad <= np.pi, "rotate_in_place_rad must be in (0, pi]")
        check(self.front_check_m >= 0, "front_check_m must be >= 0 (0 = no check)")
        check(self.heading_gain > 0, "heading_gain must be > 0")
        check(self.slow_down_m >= 0 and self.min_linear_mps >= 0, "slow_down_m, min_linear_mps "
              "must be >= 0")
        check(self.replan_period_s >= 0, "replan_period_s must be >= 0")
        check(self.planner_patience_s >= 0, "planner_patience_s must be >= 0")
        check(self.planner_retry_s >= 0, "planner_retry_s must be >= 0")
        check(self.progress_timeout_s > 0 and self.progress_distance_m > 0,
              "progress_timeout_s and progress_distance_m must be > 0")
        check(self.blocked_check_period_s >= 0, "blocked_check_period_s must be >= 0")
        object.__setattr__(self, "recovery_behaviors", tuple(self.recovery_behaviors))
        bad = [b for b in self.recovery_behaviors if b not in RECOVERY_BEHAVIORS]
        check(not bad, f"recovery_behaviors: unknown {bad}; valid: {RECOVERY_BEHAVIORS}")
        check(self.stuck_timeout_s >= 0, "stuck_timeout_s must be >= 0")
        check(self.backup_distance_m > 0 and self.backup_speed_mps > 0,
              "backup_distance_m and backup_speed_mps must be > 0")
        check(self.rotate_angle_rad > 0, "rotate_angle_rad must be > 0")
        check(self.footprint_length_m > 0 and self.footprint_width_m > 0,
              "footprint_length_m and footprint_width_m must be > 0")
        check(self.recovery_timeout_s > 0, "recovery_timeout_s must be > 0")
        check(self.recovery_reset_distance_m > 0, "recovery_reset_distance_m must be > 0")
        check(self.stall_timeout_s >= 0, "stall_timeout_s must be >= 0 (0 = off)")
        check(self.nudge_distance_m > 0, "nudge_distance_m must be > 0")
        check(self.max_nudges_per_goal >= 0, "max_nudges_per_goal must be >= 0")
        check(self.stall_clearance_m >= 0, "stall_clearance_m must be >= 0")


@dataclass
class _Goal:
    goal_id: int
    pose: Pose2D
    state: GoalState = GoalState.PENDING
    started_s: float | None = None
    text: str = ""


class NavigationServer:
    """move_base in one process; see the module docstring."""

    def __init__(self, config: NavigationConfig | None = None) -> None:
        self.config = config or NavigationConfig()
        self.time_s = 0.0
        self._goals: dict[int, _Goal] = {}
        self._current: _Goal | None = None
        self._last_id = 0
        self.path = np.zeros((0, 2))  #: current global plan (N, 2) [m], map frame
        self.plan_version = 0  #: increments whenever :attr:`path` changes
        self.num_plans = 0  #: planning calls so far
        self.num_replans_blocked = 0  #: replans triggered by a blocked path
        self.num_front_blocks = 0  #: control steps that the front check turned into a turn/stop
        self._path_index = 0
        self._last_plan_s = -np.inf
        self._last_block_check_s = -np.inf
        self._first_fail_s: float | None = None
        self._progress_pose: tuple[float, float] | None = None
        self._progress_s = 0.0
        self._costmap: Costmap | None = None
        self._fail_reason = ""
        self.num_recoveries = 0  #: recovery behaviours run so far (all goals)
        self.recovery_log: list[tuple[float, str, str]] = []  #: (time_s, behaviour, why)
        self.num_stalls = 0  #: stalls seen (all goals)
        self.num_nudges = 0  #: nudges started (all goals)
        #: (time_s, x, y, yaw, what): every stall and what was done about it
        self.stall_log: list[tuple[float, float, float, float, str]] = []
        self._last_cmd = (0.0, 0.0)
        self._reset_recovery_state()

    def _reset_recovery_state(self) -> None:
        self._recovery_index = 0
        self._recovering: str | None = None
        self._recovery_start_s = 0.0
        self._recovery_start_pose: tuple[float, float, float] | None = None
        self._recovery_anchor: tuple[float, float] | None = None  # where the last one began
        self._recovery_turned = 0.0
        self._recovery_last_yaw = 0.0
        self._stuck_ref: tuple[float, float, float] | None = None
        self._stuck_ref_s = 0.0
        self._stall_ref: tuple[float, float, float] | None = None
        self._stall_ref_s = 0.0
        self._stall_cmd = (0.0, 0.0)
        self._nudging = 0  # +1 forwards, -1 backwards, 0 not nudging
        self._nudge_start_s = 0.0
        self._nudge_start_pose: tuple[float, float] = (0.0, 0.0)
        self._nudge_length_m = 0.0  # this nudge's [m]
        self._nudges = 0  # this goal's
        self._careful = False  # plans keep stall_clearance_m more clearance (this goal)

    # -- the action interface -----------------------------------------------------------------
    def send_goal(self, pose: Pose2D) -> int:
        """Accept a new goal (map frame); an active or pending goal is preempted. Returns its id."""
        if self._current is not None and not self._current.state.is_terminal:
            self._finish(GoalState.PREEMPTED if self._current.state == GoalState.ACTIVE
                         else GoalState.RECALLED, "preempted by a new goal")
        self._last_id += 1
        if not all(np.isfinite([pose.x, pose.y, pose.yaw])):
            g = _Goal(self._last_id, pose, GoalState.REJECTED, text="goal is not finite")
            self._goals[g.goal_id] = g
            self._current = g
            return g.goal_id
        g = _Goal(self._last_id, Pose2D(float(pose.x), float(pose.y),
                                        float(wrap_angle(pose.yaw))))
        self._goals[g.goal_id] = g
        self._current = g
        self._clear_plan()
        return g.goal_id

    def cancel(self, goal_id: int | None = None) -> None:
        """Cancel the current goal (or the given one, if it is current)."""
        g = self._current
        if g is None or g.state.is_terminal or (goal_id is not None and goal_id != g.goal_id):
            return
        self._finish(GoalState.PREEMPTED if g.state == GoalState.ACTIVE else GoalState.RECALLED,
                     "cancelled")

    def state(self, goal_id: int | None = None) -> GoalState:
        """State of the given goal, or of the last goal sent (LOST before any)."""
        g = self._goals.get(goal_id) if goal_id is not None else self._current
        return g.state if g is not None else GoalState.LOST

    def status_text(self, goal_id: int | None = None) -> str:
        g = self._goals.get(goal_id) if goal_id is not None else self._current
        return g.text if g is not None else ""

    @property
    def goal(self) -> Pose2D | None:
        """The goal being pursued (None when idle)."""
        g = self._current
        return g.pose if g is not None and not g.state.is_terminal else None

    @property
    def active(self) -> bool:
        return self.goal is not None

    @property
    def _pursued(self) -> _Goal:
        """The current goal, for the control steps (which only run while there is one)."""
        assert self._current is not None
        return self._current

    @property
    def recovering(self) -> str | None:
        """The recovery behaviour running now, or None."""
        return self._recovering

    # -- the control cycle --------------------------------------------------------------------
    def step(self, dt_s: float, robot_pose, occupancy: OccupancyGrid) -> tuple[float, float]:
        """Advance ``dt_s`` [s]: plan/replan, recover as needed; return (v [m/s], w [rad/s])."""
        self.time_s += max(0.0, float(dt_s))
        g = self._current
        if g is None or g.state.is_terminal:
            self._last_cmd = (0.0, 0.0)
            return 0.0, 0.0
        x, y, yaw = (float(v) for v in robot_pose)
        if g.state == GoalState.PENDING:
            g.state = GoalState.ACTIVE
            g.started_s = self.time_s
            self._progress_pose = (x, y)
            self._progress_s = self.time_s
            self._first_fail_s = None
            self._reset_recovery_state()
        v, w = self._step_active(g, x, y, yaw, occupancy)
        self._last_cmd = (float(v), float(w))
        return self._last_cmd

    def _step_active(self, g: _Goal, x: float, y: float, yaw: float,
                     occupancy: OccupancyGrid) -> tuple[float, float]:
        c = self.config
        if self._recovering is not None:
            return self._recover(x, y, yaw, occupancy)
        if self._nudging:
            return self._nudge(x, y, yaw)
        if self._recovery_anchor is not None and np.hypot(
                x - self._recovery_anchor[0],
                y - self._recovery_anchor[1]) >= c.recovery_reset_distance_m:
            self._recovery_index = 0  # got away: a later blockage starts the list over
            self._recovery_anchor = None
        if self._stalled(x, y, yaw):
            cmd = self._start_nudge(x, y, yaw, occupancy)
            if cmd is not None:
                return cmd
        if self._is_stuck(x, y, yaw):
            return self._start_recovery(x, y, yaw, occupancy, "the robot is not moving although "
                                        f"commanded to, for {c.stuck_timeout_s:g} s")
        dist_goal = float(np.hypot(g.pose.x - x, g.pose.y - y))
        # goal reached in position: turn to the goal's yaw, then succeed
        if dist_goal <= c.xy_goal_tolerance_m:
            err = float(wrap_angle(g.pose.yaw - yaw))
            if abs(err) <= c.yaw_goal_tolerance_rad:
                self._finish(GoalState.SUCCEEDED, "goal reached")
                return 0.0, 0.0
            self._touch_progress(x, y, force=True)
            return 0.0, self._turn(err)
        # progress watchdog (move_base's oscillation timeout)
        if self._touch_progress(x, y):
            return self._start_recovery(x, y, yaw, occupancy,
                                        f"no progress for {c.progress_timeout_s:g} s")
        # (re)planning
        since_plan = self.time_s - self._last_plan_s
        if len(self.path) == 0:
            need = since_plan >= c.planner_retry_s  # after a failure, retry at this pace
        else:
            need = c.replan_period_s > 0 and since_plan >= c.replan_period_s
        if not need and len(self.path) and \
                self.time_s - self._last_block_check_s >= c.blocked_check_period_s:
            self._last_block_check_s = self.time_s
            if path_blocked(self.path, occupancy, c.planner.robot_radius_m, self._path_index,
                            skip_m=c.planner.robot_radius_m):
                self.num_replans_blocked += 1
                need = True
        if need and not self._replan(x, y, occupancy):
            assert self._first_fail_s is not None  # a failed _replan sets it
            if self.time_s - self._first_fail_s >= c.planner_patience_s:
                self._finish(GoalState.ABORTED, "failed to find a valid plan: "
                             + self._fail_reason)
            return 0.0, 0.0
        if len(self.path) == 0:
            return 0.0, 0.0
        return self._follow(x, y, yaw, dist_goal, occupancy)

    # -- stalls -------------------------------------------------------------------------------
    def _stalled(self, x: float, y: float, yaw: float) -> bool:
        """Commanded to move, yet the pose has not changed (1 mm, 1 mrad) for
        ``stall_timeout_s``: the footprint touches an obstacle. Free motion at the slowest
        commands moves 2.5 mm or 10 mrad per 0.05 s step, so it never stalls."""
        c = self.config
        if c.stall_timeout_s <= 0:
            return False
        ref = self._stall_ref
        v, w = self._last_cmd
        commanded = abs(v) > 1e-6 or abs(w) > 1e-6
        if (ref is None or not commanded or np.hypot(x - ref[0], y - ref[1]) > 1e-3
                or abs(wrap_angle(yaw - ref[2])) > 1e-3):
            self._stall_ref = (x, y, yaw) if commanded else None
            self._stall_ref_s = self.time_s
            self._stall_cmd = (v, w)
            return False
        return self.time_s - self._stall_ref_s >= c.stall_timeout_s

    def _start_nudge(self, x: float, y: float, yaw: float,
                     occupancy: OccupancyGrid) -> tuple[float, float] | None:
        """A straight nudge away from the contact, where the map shows the strip free; None
        when there is none to make (the stuck watchdog then starts the recovery behaviours)."""
        c = self.config
        self.num_stalls += 1
        self._stall_ref = None
        v_cmd = self._stall_cmd[0]
        if v_cmd > 1e-6:
            dirs: tuple[int, ...] = (-1,)
        elif v_cmd < -1e-6:
            dirs = (1,)
        else:  # a turn on the spot: a corner touches; which one the map cannot tell
            dirs = (1, -1) if self._nudges % 2 == 0 else (-1, 1)
        what = "stalled; "
        if self._nudges >= c.max_nudges_per_goal:
            what += f"no nudge ({c.max_nudges_per_goal} this goal already)"
            dirs = ()
        for d in dirs:
            length = self._nudge_length(x, y, yaw, d, occupancy)
            if length > 0:
                self._nudges += 1
                self.num_nudges += 1
                self._nudging = d
                self._nudge_length_m = length
                self._nudge_start_s = self.time_s
                self._nudge_start_pose = (x, y)
                self._stuck_ref = (x, y, yaw)
                self._stuck_ref_s = self.time_s
                self.stall_log.append((self.time_s, x, y, yaw, what + (
                    "nudge forwards" if d > 0 else "nudge backwards")
                    + ("" if length >= c.nudge_distance_m else f" {length:.3f} m")))
                log.info("navigation goal %d: stalled at (%.2f, %.2f, %.2f) commanding "
                         "(%.2f, %.2f); nudging %s %.3f m", self._pursued.goal_id, x, y, yaw,
                         self._stall_cmd[0], self._stall_cmd[1],
                         "forwards" if d > 0 else "backwards", length)
                return self._nudge(x, y, yaw)
        if dirs:
            what += "no nudge (the map shows obstacles in the way)"
        self.stall_log.append((self.time_s, x, y, yaw, what))
        return None

    def _nudge_length(self, x: float, y: float, yaw: float, d: int,
                      occupancy: OccupancyGrid) -> float:
        """How far a nudge in direction ``d`` (+1 forwards, -1 backwards) may go [m]:
        ``nudge_distance_m`` where the map shows that strip free, else the longest free strip
        in steps of half a map cell; 0 when not even one step is free."""
        c = self.config
        half_l = 0.5 * c.footprint_length_m
        step = 0.5 * occupancy.geometry.resolution_m
        lengths = [c.nudge_distance_m]
        lengths += [k * step for k in range(int(np.ceil(c.nudge_distance_m / step - 1e-9)) - 1,
                                            0, -1)]
        for length in lengths:
            x0, x1 = (half_l, half_l + length) if d > 0 else (-half_l - length, -half_l)
            if self._strip_clear(x, y, yaw, x0, x1, occupancy):
                return float(length)
        return 0.0

    def _nudge(self, x: float, y: float, yaw: float) -> tuple[float, float]:
        """Drive straight until the nudge's length is covered or the nudge stalls too; then
        replan with ``stall_clearance_m`` more clearance."""
        c = self.config
        x0, y0 = self._nudge_start_pose
        elapsed = self.time_s - self._nudge_start_s
        moved = float(np.hypot(x - x0, y - y0))
        speed = c.backup_speed_mps
        length = self._nudge_length_m
        if moved >= length - 1e-9 or elapsed >= 3.0 * length / speed \
                or (elapsed >= c.stall_timeout_s and moved < 1e-3):
            self._nudging = 0
            self._careful = True
            self._stall_ref = None
            self._stuck_ref = (x, y, yaw)
            self._stuck_ref_s = self.time_s
            self._clear_plan()
            self._first_fail_s = None
            return 0.0, 0.0
        return self._nudging * speed, 0.0

    # -- recovery -----------------------------------------------------------------------------
    def _is_stuck(self, x: float, y: float, yaw: float) -> bool:
        """Commanded to move, yet the pose has not changed for ``stuck_timeout_s``."""
        c = self.config
        ref = self._stuck_ref
        commanded = abs(self._last_cmd[0]) > 1e-6 or abs(self._last_cmd[1]) > 1e-6
        if (ref is None or not commanded or np.hypot(x - ref[0], y - ref[1]) >= 0.02
                or abs(wrap_angle(yaw - ref[2])) >= 0.05):
            self._stuck_ref = (x, y, yaw)
            self._stuck_ref_s = self.time_s
            return False
        return c.stuck_timeout_s > 0 and self.time_s - self._stuck_ref_s >= c.stuck_timeout_s

    def _start_recovery(self, x: float, y: float, yaw: float, occupancy: OccupancyGrid,
                        why: str) -> tuple[float, float]:
        c = self.config
        while self._recovery_index < len(c.recovery_behaviors):
            b = c.recovery_behaviors[self._recovery_index]
            self._recovery_index += 1
            if b == "back_up" and not self._backup_clear(x, y, yaw, occupancy):
                self.recovery_log.append((self.time_s, b, "skipped: the map shows an obstacle "
                                          "behind the robot"))
                continue
            self.num_recoveries += 1
            self.recovery_log.append((self.time_s, b, why))
            log.info("navigation goal %d: %s; recovery behaviour %d/%d: %s",
                     self._pursued.goal_id, why, self._recovery_index,
                     len(c.recovery_behaviors), b)
            if self._recovery_anchor is None:
                self._recovery_anchor = (x, y)
            if b == "clear":  # a fresh costmap and plan from the current map
                self._costmap = None
                self._end_recovery(x, y, yaw)
                return 0.0, 0.0
            self._recovering = b
            self._stuck_ref = (x, y, yaw)
            self._stuck_ref_s = self.time_s
            self._recovery_start_s = self.time_s
            self._recovery_start_pose = (x, y, yaw)
            self._recovery_turned = 0.0
            self._recovery_last_yaw = yaw
            return self._recover(x, y, yaw, occupancy)
        n = len(c.recovery_behaviors)
        self._finish(GoalState.ABORTED, f"no progress after recovery ({n} behaviours tried; "
                     f"last trigger: {why})" if n else f"no progress ({why})")
        return 0.0, 0.0

    def _recover(self, x: float, y: float, yaw: float,
                 occupancy: OccupancyGrid) -> tuple[float, float]:
        c = self.config
        b = self._recovering
        elapsed = self.time_s - self._recovery_start_s
        assert self._recovery_start_pose is not None  # _start_recovery set it
        x0, y0, _ = self._recovery_start_pose
        self._recovery_turned += abs(float(wrap_angle(yaw - self._recovery_last_yaw)))
        self._recovery_last_yaw = yaw
        if elapsed >= c.recovery_timeout_s:
            self._end_recovery(x, y, yaw)
            return 0.0, 0.0
        if b == "back_up":
            if np.hypot(x - x0, y - y0) >= c.backup_distance_m or \
                    (elapsed >= c.stuck_timeout_s > 0 and self._is_stuck(x, y, yaw)):
                self._end_recovery(x, y, yaw)
                return 0.0, 0.0
            self._is_stuck(x, y, yaw)
            return -c.backup_speed_mps, 0.0
        # rotate
        if self._recovery_turned >= c.rotate_angle_rad - 1e-6 or \
                (elapsed >= c.stuck_timeout_s > 0 and self._is_stuck(x, y, yaw)):
            self._end_recovery(x, y, yaw)
            return 0.0, 0.0
        self._is_stuck(x, y, yaw)
        return 0.0, c.max_angular_radps

    def _end_recovery(self, x: float, y: float, yaw: float) -> None:
        self._recovering = None
        self._progress_pose = (x, y)
        self._progress_s = self.time_s
        self._stuck_ref = (x, y, yaw)
        self._stuck_ref_s = self.time_s
        self._clear_plan()  # replan from where the recovery left the robot
        self._first_fail_s = None

    def _backup_clear(self, x: float, y: float, yaw: float, occupancy: OccupancyGrid) -> bool:
        """Whether the map shows no occupied cell in the strip the robot backs up through."""
        half_l = 0.5 * self.config.footprint_length_m
        return self._strip_clear(x, y, yaw, -half_l - self.config.backup_distance_m, -half_l,
                                 occupancy)

    def _strip_clear(self, x: float, y: float, yaw: float, x0: float, x1: float,
                     occupancy: OccupancyGrid) -> bool:
        """Whether the map shows no occupied cell in the footprint-wide strip from ``x0`` to
        ``x1`` along the robot's heading (robot frame [m])."""
        c = self.config
        half_w = 0.5 * c.footprint_width_m
        g = occupancy.geometry
        occ = occupancy.occupied_mask()
        step = 0.5 * g.resolution_m
        bx = np.arange(x0, x1 + 1e-9, step)
        by = np.arange(-half_w, half_w + 1e-9, step)
        bx, by = np.meshgrid(bx, by)
        cs, sn = np.cos(yaw), np.sin(yaw)
        wx = x + cs * bx.ravel() - sn * by.ravel()
        wy = y + sn * bx.ravel() + cs * by.ravel()
        cx, cy = g.world_to_cell(wx, wy)
        cx, cy = np.asarray(cx, np.int64), np.asarray(cy, np.int64)
        inside = g.contains(cx, cy)
        return not bool(occ[cy[inside], cx[inside]].any())

    # -- internals ----------------------------------------------------------------------------
    def _replan(self, x: float, y: float, occupancy: OccupancyGrid) -> bool:
        c = self.config
        g = self._pursued
        self._last_plan_s = self.time_s
        self._last_block_check_s = self.time_s
        self.num_plans += 1
        res = None
        if self._careful and c.stall_clearance_m > 0:
            r = c.planner.robot_radius_m + c.stall_clearance_m
            careful = dataclasses.replace(c.planner, robot_radius_m=r, inflation_radius_m=max(
                r, c.planner.inflation_radius_m))
            self._costmap = build_costmap(occupancy, careful)
            res = plan(occupancy, (x, y), (g.pose.x, g.pose.y), careful, self._costmap)
        if res is None or not res.ok:
            self._costmap = build_costmap(occupancy, c.planner)
            res = plan(occupancy, (x, y), (g.pose.x, g.pose.y), c.planner, self._costmap)
        if not res.ok:
            self._clear_plan()
            self._last_plan_s = self.time_s
            self._fail_reason = res.reason
            if self._first_fail_s is None:
                self._first_fail_s = self.time_s
            return False
        self._first_fail_s = None
        self.path = res.path_xy
        self.plan_version += 1
        self._path_index = 0
        return True

    def _follow(self, x: float, y: float, yaw: float, dist_goal: float,
                occupancy: OccupancyGrid | None = None) -> tuple[float, float]:
        c = self.config
        p = self.path
        # advance along the path: nearest point at or after the current index (a window ahead)
        hi = min(len(p), self._path_index + 200)
        d = np.hypot(p[self._path_index:hi, 0] - x, p[self._path_index:hi, 1] - y)
        self._path_index += int(np.argmin(d))
        # lookahead point: first path point at least lookahead_m away (or the path's end)
        rest = p[self._path_index:]
        far = np.nonzero(np.hypot(rest[:, 0] - x, rest[:, 1] - y) >= c.lookahead_m)[0]
        goal = self._pursued.pose
        tx, ty = rest[far[0]] if len(far) else (goal.x, goal.y)
        if not len(far):
            # near the end: aim at the goal itself
            tx, ty = goal.x, goal.y
        heading = float(np.arctan2(ty - y, tx - x))
        err = float(wrap_angle(heading - yaw))
        if abs(err) > c.rotate_in_place_rad:
            return 0.0, self._turn(err)
        L = max(float(np.hypot(tx - x, ty - y)), 1e-3)
        v = c.max_linear_mps * max(0.0, np.cos(err))
        if c.slow_down_m > 0:
            v = min(v, c.max_linear_mps * dist_goal / c.slow_down_m)
        v = float(np.clip(max(v, c.min_linear_mps), 0.0, c.max_linear_mps))
        w = 2.0 * v * np.sin(err) / L  # pure pursuit curvature
        w = float(np.clip(w, -c.max_angular_radps, c.max_angular_radps))
        if c.front_check_m > 0 and occupancy is not None:
            # a local planner's collision check: never drive the footprint's front edge into an
            # occupied cell (pure pursuit cuts corners; a footprint corner then meets a wall the
            # centre line clears). Turn on the spot towards the path instead; if already facing
            # it, stop and let the stuck watchdog start the recovery behaviours
            half_l = 0.5 * c.footprint_length_m
            ahead = yaw + 0.5 * w * c.front_check_m / max(v, 1e-3)
            if not self._strip_clear(x, y, ahead, half_l, half_l + c.front_check_m,
                                     occupancy):
                self.num_front_blocks += 1
                return (0.0, self._turn(err)) if abs(err) > 0.1 else (0.0, 0.0)
        return v, w

    def _turn(self, err: float) -> float:
        c = self.config
        w = c.heading_gain * err
        # at least a slow turn, so a small error does not stall
        if abs(w) < 0.2:
            w = 0.2 * np.sign(err)
        return float(np.clip(w, -c.max_angular_radps, c.max_angular_radps))

    def _touch_progress(self, x: float, y: float, force: bool = False) -> bool:
        """Update the progress watchdog; True when it has expired."""
        c = self.config
        if force or self._progress_pose is None or np.hypot(
                x - self._progress_pose[0], y - self._progress_pose[1]) >= c.progress_distance_m:
            self._progress_pose = (x, y)
            self._progress_s = self.time_s
            return False
        return self.time_s - self._progress_s > c.progress_timeout_s

    def _finish(self, state: GoalState, text: str) -> None:
        g = self._current
        if g is None:
            return
        g.state = state
        g.text = text
        log.info("navigation goal %d (%.2f, %.2f): %s (%s)", g.goal_id, g.pose.x, g.pose.y,
                 state.name, text)
        self._clear_plan()

    def _clear_plan(self) -> None:
        if len(self.path):
            self.plan_version += 1
        self.path = np.zeros((0, 2))
        self._path_index = 0
        self._last_plan_s = -np.inf
        self._fail_reason = ""


class InProcessNavigationClient:
    """:class:`segue.navigation.NavigationClient` over an in-process :class:`NavigationServer`."""

    def __init__(self, server: NavigationServer) -> None:
        self.server = server

    def server_ready(self) -> bool:
        return True

    def send(self, goal: Pose2D) -> None:
        self.server.send_goal(goal)

    def state(self) -> GoalState:
        return self.server.state()

    def cancel(self) -> None:
        self.server.cancel()
