"""The explorer's :class:`segue.navigation.NavigationClient` over the ``move_base`` action.

``ActionlibNavigationClient`` never blocks: it is built before move_base exists, and
:meth:`server_ready` answers at once whether the action server is connected (the check that
``actionlib``'s ``wait_for_server`` loops on, done once), so a node can keep spinning, mapping and
publishing status while it waits (STYLE.md #9: no constructor blocking on ``waitForServer``).

A server that dies is noticed within ``status_timeout_s`` (wall time): :meth:`server_ready` turns
false as soon as its connections drop or its status topic (5-20 Hz from move_base) falls silent;
the goal tracker then holds the goal and re-sends it when the server is back.
"""
from __future__ import annotations

import time

import actionlib
import rospy
from actionlib import CommState
from actionlib_msgs.msg import GoalID, GoalStatusArray
from move_base_msgs.msg import MoveBaseAction, MoveBaseGoal

from segue.navigation import GoalState, Pose2D
from segue.ros.conversions import pose2d_to_pose


class ActionlibNavigationClient:
    """``NavigationClient`` of a ``move_base_msgs/MoveBaseAction`` server (``move_base``)."""

    def __init__(self, action_ns: str = "move_base", frame_id: str = "map",
                 status_timeout_s: float = 2.0) -> None:
        self.action_ns = action_ns
        self.frame_id = frame_id
        self.status_timeout_s = float(status_timeout_s)
        # the plain ActionClient: one handle per goal, so updates of a goal replaced by a newer one
        # are ignored quietly (SimpleActionClient logs an error for each of them)
        self._client = actionlib.ActionClient(action_ns, MoveBaseAction)
        self._gh = None
        self.goals_sent = 0
        self._status_wall_s: float | None = None  # time.monotonic() of the last status message
        self._status_sub = rospy.Subscriber(rospy.remap_name(action_ns) + "/status",
                                            GoalStatusArray, self._on_status, queue_size=1)

    def _on_status(self, _msg) -> None:
        self._status_wall_s = time.monotonic()

    def status_age_s(self) -> float:
        """Wall seconds since the last status message (inf before any)."""
        t = self._status_wall_s
        return float("inf") if t is None else time.monotonic() - t

    def server_ready(self) -> bool:
        """True once the server's status arrived and goal/cancel/result/feedback are connected,
        and only while its status keeps coming (at most ``status_timeout_s`` old)."""
        ac = self._client
        status = ac.last_status_msg
        if status is None:
            return False
        if self.status_timeout_s > 0 and self.status_age_s() > self.status_timeout_s:
            return False
        try:
            server = status._connection_header["callerid"]
        except (AttributeError, KeyError, TypeError):
            return False
        if not (ac.pub_goal.impl.has_connection(server)
                and ac.pub_cancel.impl.has_connection(server)):
            return False
        return (any(c.callerid_pub == server for c in ac.result_sub.impl.connections)
                and any(c.callerid_pub == server for c in ac.feedback_sub.impl.connections))

    def send(self, goal: Pose2D) -> None:
        """Send a goal in ``frame_id`` (move_base preempts the previous one)."""
        msg = MoveBaseGoal()
        msg.target_pose.header.frame_id = self.frame_id
        msg.target_pose.header.stamp = rospy.Time.now()
        msg.target_pose.pose = pose2d_to_pose(goal.x, goal.y, goal.yaw)
        self._gh = self._client.send_goal(msg)
        self.goals_sent += 1

    def state(self) -> GoalState:
        """State of the last goal (LOST before any), as move_base reports it."""
        gh = self._gh
        if gh is None:
            return GoalState.LOST
        comm = gh.get_comm_state()
        if comm == CommState.LOST:
            return GoalState.LOST
        if comm == CommState.DONE:
            return GoalState(int(gh.get_terminal_state()))
        return GoalState(int(gh.get_goal_status()))

    def status_text(self) -> str:
        gh = self._gh
        if gh is None or gh.get_comm_state() == CommState.LOST:
            return ""
        return gh.get_goal_status_text()

    def cancel(self) -> None:
        if self._gh is not None and not self.state().is_terminal:
            self._gh.cancel()

    @property
    def goal_id(self) -> str:
        """The actionlib goal id of the last goal sent ("" before any)."""
        gh = self._gh
        if gh is None:
            return ""
        try:
            return str(gh.comm_state_machine.action_goal.goal_id.id)
        except AttributeError:
            return ""

    def cancel_goal_id(self, goal_id: str) -> None:
        """Cancel a goal by its id (one another client instance sent, e.g. before a restart)."""
        if goal_id:
            self._client.pub_cancel.publish(GoalID(stamp=rospy.Time(0), id=goal_id))
