"""A move_base-compatible action server over the simulator's in-process ``NavigationServer``.

Toward its clients it is ``move_base``: action ``move_base`` (``move_base_msgs/MoveBaseAction``)
with move_base's goal semantics, the global plan on ``move_base/NavfnROS/plan``
(``nav_msgs/Path``) and the goal on ``move_base/current_goal``; so the explorer, explore_lite or
``rostopic pub move_base_simple/goal`` drive the simulated robot as they would drive the real one.

* a new goal preempts the current one (PREEMPTED, "preempted by a new goal"), as move_base's
  SimpleActionServer does; ``move_base_simple/goal`` (PoseStamped) sends a goal too;
* cancel: PREEMPTED while active, RECALLED before it started;
* SUCCEEDED / ABORTED with the reason (no valid plan for ``planner_patience_s``, no progress for
  ``progress_timeout_s``) as the result's status text;
* goals in another frame are transformed into the map frame by the owner's ``resolve_frame``;
  an unknown frame or a non-finite pose is REJECTED.

actionlib's callbacks only queue the requests; the owner's control loop (the sim node) applies
them in :meth:`process_requests` and reports outcomes in :meth:`update`, both in its own thread
and at its own (simulated) time, so a goal's fate does not depend on thread scheduling.
"""
from __future__ import annotations

import threading
from collections import deque
from typing import Any, Callable  # subscripted at run time (aliases): collections.abc on 3.9+ only

import actionlib
import numpy as np
import rospy
from actionlib_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from move_base_msgs.msg import MoveBaseAction, MoveBaseFeedback, MoveBaseResult
from nav_msgs.msg import Path

from segue.navigation import GoalState, Pose2D
from segue.ros.conversions import path_msg, pose2d_to_pose, pose_to_T
from segue.sim.navigation_server import NavigationServer
from segue.transforms import T_to_pose2d

#: (frame_id) -> T_map_frame (4x4) or None when the frame is unknown
FrameResolver = Callable[[str], "np.ndarray | None"]


class MoveBaseServer:
    """See the module docstring. ``ns`` is the action namespace (relative names remap)."""

    def __init__(self, navigation: NavigationServer, resolve_frame: FrameResolver,
                 map_frame: str = "map", ns: str = "move_base") -> None:
        self.nav = navigation
        self.map_frame = map_frame
        self.ns = ns
        self._resolve = resolve_frame
        self._lock = threading.Lock()
        self._requests: deque = deque()
        self._current: tuple[Any, int] | None = None  # (ServerGoalHandle or None, goal id)
        self._published_plan_version = -1
        self.goals_received = 0
        self.goals_succeeded = 0
        self.goals_aborted = 0
        self.goals_preempted = 0
        self.goals_rejected = 0
        self._plan_pub = rospy.Publisher(f"{ns}/NavfnROS/plan", Path, queue_size=1, latch=True)
        self._goal_pub = rospy.Publisher(f"{ns}/current_goal", PoseStamped, queue_size=1,
                                         latch=True)
        self._server = actionlib.ActionServer(ns, MoveBaseAction, self._on_goal, self._on_cancel,
                                              auto_start=False)
        self._simple_sub = rospy.Subscriber(f"{ns}_simple/goal", PoseStamped, self._on_simple)
        self._server.start()

    # -- actionlib threads: queue only -------------------------------------------------------
    def _on_goal(self, gh) -> None:
        with self._lock:
            self._requests.append(("goal", gh))

    def _on_cancel(self, gh) -> None:
        with self._lock:
            self._requests.append(("cancel", gh))

    def _on_simple(self, msg: PoseStamped) -> None:
        with self._lock:
            self._requests.append(("simple", msg))

    # -- the owner's loop ---------------------------------------------------------------------
    @property
    def has_goal(self) -> bool:
        return self._current is not None

    def process_requests(self) -> None:
        """Apply queued goals and cancels (call before stepping the navigation server)."""
        with self._lock:
            requests = list(self._requests)
            self._requests.clear()
        for kind, item in requests:
            if kind == "goal":
                self._accept(item)
            elif kind == "simple":
                self._accept(None, item)
            else:
                self._cancel(item)

    def _to_map(self, stamped: PoseStamped) -> tuple[Pose2D | None, str]:
        frame = stamped.header.frame_id.lstrip("/") or self.map_frame
        try:
            T_frame_goal = pose_to_T(stamped.pose)
        except ValueError as exc:
            return None, f"invalid goal orientation: {exc}"
        T_map_frame = self._resolve(frame)
        if T_map_frame is None:
            return None, f"unknown goal frame '{frame}' (use '{self.map_frame}')"
        x, y, yaw = T_to_pose2d(T_map_frame @ T_frame_goal)
        if not np.all(np.isfinite([x, y, yaw])):
            return None, "goal is not finite"
        return Pose2D(x, y, yaw), ""

    def _accept(self, gh, simple: PoseStamped | None = None) -> None:
        self.goals_received += 1
        stamped = simple if gh is None else gh.get_goal().target_pose
        if gh is not None and gh.get_goal_status().status == GoalStatus.RECALLING:
            gh.set_canceled(MoveBaseResult(), "cancelled before it started")
            self.goals_preempted += 1
            return
        pose, why = self._to_map(stamped)
        if pose is None:
            self.goals_rejected += 1
            rospy.logwarn("move_base (sim): goal rejected: %s", why)
            if gh is not None:
                gh.set_rejected(MoveBaseResult(), why)
            return
        self._finish_current(GoalState.PREEMPTED, "preempted by a new goal")
        goal_id = self.nav.send_goal(pose)
        if gh is not None:
            gh.set_accepted("goal accepted")
        self._current = (gh, goal_id)
        ps = PoseStamped()
        ps.header.frame_id = self.map_frame
        ps.header.stamp = rospy.Time.now()
        ps.pose = pose2d_to_pose(pose.x, pose.y, pose.yaw)
        self._goal_pub.publish(ps)

    def _cancel(self, gh) -> None:
        cur = self._current
        if cur is not None and cur[0] is not None and cur[0].get_goal_id().id == \
                gh.get_goal_id().id:
            self.nav.cancel(cur[1])
            self._finish_current(GoalState.PREEMPTED, "cancelled")
        elif gh.get_goal_status().status in (GoalStatus.RECALLING, GoalStatus.PREEMPTING):
            # not ours (yet): a goal still queued is cancelled when it is accepted
            pass

    def _finish_current(self, state: GoalState, text: str) -> None:
        if self._current is None:
            return
        gh, goal_id = self._current
        self._current = None
        if self.nav.state(goal_id) not in (GoalState.PENDING, GoalState.ACTIVE):
            state = self.nav.state(goal_id)
            text = self.nav.status_text(goal_id) or text
        elif state == GoalState.PREEMPTED:
            self.nav.cancel(goal_id)
        self._report(gh, state, text)

    def _report(self, gh, state: GoalState, text: str) -> None:
        if state == GoalState.SUCCEEDED:
            self.goals_succeeded += 1
        elif state in (GoalState.PREEMPTED, GoalState.RECALLED):
            self.goals_preempted += 1
        elif state == GoalState.REJECTED:
            self.goals_rejected += 1
        else:
            self.goals_aborted += 1
        if gh is None:
            return
        result = MoveBaseResult()
        if state == GoalState.SUCCEEDED:
            gh.set_succeeded(result, text)
        elif state in (GoalState.PREEMPTED, GoalState.RECALLED):
            gh.set_canceled(result, text)
        elif state == GoalState.REJECTED:
            gh.set_rejected(result, text)
        else:
            gh.set_aborted(result, text)

    def update(self, robot_pose: tuple[float, float, float], stamp: rospy.Time) -> None:
        """Report a finished goal, publish feedback and a changed plan (after each step)."""
        if self._current is not None:
            gh, goal_id = self._current
            state = self.nav.state(goal_id)
            if state.is_terminal:
                self._current = None
                self._report(gh, state, self.nav.status_text(goal_id))
            elif gh is not None:
                fb = MoveBaseFeedback()
                fb.base_position.header.frame_id = self.map_frame
                fb.base_position.header.stamp = stamp
                fb.base_position.pose = pose2d_to_pose(*robot_pose)
                gh.publish_feedback(fb)
        if self.nav.plan_version != self._published_plan_version:
            self._published_plan_version = self.nav.plan_version
            self._plan_pub.publish(path_msg(self.nav.path, self.map_frame, stamp))
