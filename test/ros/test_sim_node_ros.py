#!/usr/bin/python3
"""rostest (wiring) of sim_node.test: the simulator as a ROS node with its move_base server.

Checks the sensor topics (VLP-16 cloud with a ring field, rgb8 / 32FC1 / 16UC1 images, camera
info), REP-105 tf, /clock, and move_base's outcomes as a client sees them: SUCCEEDED (goals in
map and base_link frames), PREEMPTED by a new goal and by cancel, ABORTED for a goal inside a
wall, REJECTED for an unknown frame; the plan as nav_msgs/Path; then manual driving on cmd_vel.
"""
import math
import time
import unittest

import actionlib
import numpy as np
import rospy
import rostest
from actionlib_msgs.msg import GoalStatus
from geometry_msgs.msg import Twist
from move_base_msgs.msg import MoveBaseAction, MoveBaseGoal
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from ros_test_helpers import tf_buffer, wait_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, PointCloud2

from segue.navigation import GoalState, Pose2D
from segue.ros import conversions as cv
from segue.ros.navigation import ActionlibNavigationClient
from segue.sim.embedded import SPAWN_POSE

WALL_S = 40.0  # wall-clock patience for any one condition [s]


class SimNodeWiring(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("sim_node_wiring")
        cls.tf, cls.tf_listener = tf_buffer()
        cls.nav = ActionlibNavigationClient("move_base")
        cls.plans = []
        cls.plan_sub = rospy.Subscriber("move_base/NavfnROS/plan", Path, cls.plans.append)
        assert wait_until(cls.nav.server_ready, 60.0), "move_base never came up"
        # the sim's move_base plans on the mapper's map: wait for one
        rospy.wait_for_message("map", OccupancyGrid, timeout=60.0)

    def robot_pose(self):
        t = self.tf.lookup_transform("map", "base_link", rospy.Time(0))
        return cv.pose_to_pose2d(cv.T_to_pose(cv.transform_to_T(t.transform)))

    def drive(self, goal: Pose2D, timeout_s=WALL_S) -> GoalState:
        self.nav.send(goal)
        wait_until(lambda: self.nav.state().is_terminal, timeout_s)
        return self.nav.state()

    # -- sensors, tf, clock ---------------------------------------------------------------------
    def test_1_sensor_topics(self):
        cloud = rospy.wait_for_message("velodyne_points", PointCloud2, timeout=WALL_S)
        self.assertEqual(cloud.header.frame_id, "velodyne")
        pts, ring = cv.cloud_from_msg(cloud)
        self.assertGreater(len(pts), 10000)
        self.assertIsNotNone(ring)
        self.assertEqual(set(np.unique(ring).tolist()), set(range(16)))
        r = np.linalg.norm(pts, axis=1)
        self.assertGreater(r.min(), 0.39)  # VLP-16 blind zone
        self.assertLess(r.max(), 12.0)  # inside the apartment

        rgb = rospy.wait_for_message("camera/rgb/image_raw", Image, timeout=WALL_S)
        depth = rospy.wait_for_message("camera/depth/image_raw", Image, timeout=WALL_S)
        labels = rospy.wait_for_message("camera/labels", Image, timeout=WALL_S)
        info = rospy.wait_for_message("camera/rgb/camera_info", CameraInfo, timeout=WALL_S)
        self.assertEqual((rgb.encoding, depth.encoding, labels.encoding),
                         ("rgb8", "32FC1", "16UC1"))
        for m in (rgb, depth, labels, info):
            self.assertEqual(m.header.frame_id, "camera_optical_frame")
            self.assertEqual((m.width, m.height), (640, 360))
        cam = cv.camera_from_msg(info)
        from segue.camera import ZED2I  # the one camera model: 70 deg vertical at 16:9

        self.assertAlmostEqual(math.degrees(cam.hfov_rad), ZED2I.hfov_deg, places=3)
        d = cv.depth_from_msg(depth)
        self.assertTrue(np.isfinite(d).mean() > 0.5)
        self.assertTrue(np.nanmin(d) >= 0.3 and np.nanmax(d) <= 10.0)
        lab = cv.image_from_msg(labels)
        self.assertLessEqual(int(lab.max()), 150)
        self.assertGreater(len(np.unique(lab)), 3)  # wall, floor, furniture...
        self.assertEqual(cv.rgb_from_msg(rgb).shape, (360, 640, 3))

    def test_2_tf_clock_odometry(self):
        c0 = rospy.wait_for_message("/clock", Clock, timeout=WALL_S).clock
        c1 = wait_until(lambda: (rospy.Time.now() > c0 + rospy.Duration(2.0)) and rospy.Time.now(),
                        WALL_S)
        self.assertTrue(c1, "/clock does not advance")
        # REP-105 chain and static mounts
        for parent, child in [("map", "odom"), ("odom", "base_link"), ("base_link", "velodyne"),
                              ("base_link", "camera_link"),
                              ("camera_link", "camera_optical_frame")]:
            self.assertTrue(wait_until(lambda p=parent, c=child: self.tf.can_transform(
                p, c, rospy.Time(0)), 10.0), f"{parent} -> {child}")
        T = cv.transform_to_T(self.tf.lookup_transform("base_link", "camera_optical_frame",
                                                       rospy.Time(0)).transform)
        # optical frame: z forward (= base x), x right (= -base y), y down (= -base z)
        np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-9)
        np.testing.assert_allclose(T[:3, 0], [0, -1, 0], atol=1e-9)
        odom = rospy.wait_for_message("odometry/filtered", Odometry, timeout=WALL_S)
        self.assertEqual((odom.header.frame_id, odom.child_frame_id), ("odom", "base_link"))
        x, y, yaw = self.robot_pose()
        T_map_odom = cv.transform_to_T(self.tf.lookup_transform("map", "odom",
                                                                rospy.Time(0)).transform)
        p = T_map_odom @ np.array([odom.pose.pose.position.x, odom.pose.pose.position.y, 0, 1])
        self.assertLess(math.hypot(p[0] - x, p[1] - y), 0.6)  # the robot is slow; stamps differ

    # -- move_base ------------------------------------------------------------------------------
    def test_3_goals_succeed_in_map_and_base_link_frames(self):
        x0, y0, yaw0 = self.robot_pose()
        self.assertLess(math.hypot(x0 - SPAWN_POSE[0], y0 - SPAWN_POSE[1]), 0.05)
        self.assertEqual(self.drive(Pose2D(-0.5, 2.2, 1.0)), GoalState.SUCCEEDED,
                         self.nav.status_text())
        x, y, yaw = self.robot_pose()
        self.assertLess(math.hypot(x + 0.5, y - 2.2), 0.3)
        self.assertLess(abs(math.remainder(yaw - 1.0, 2 * math.pi)), 0.3)
        self.assertTrue(any(len(p.poses) > 5 and p.header.frame_id == "map" for p in self.plans),
                        "no plan on move_base/NavfnROS/plan")
        # 1 m ahead of the robot, in base_link
        client = actionlib.SimpleActionClient("move_base", MoveBaseAction)
        self.assertTrue(client.wait_for_server(rospy.Duration(10.0)))
        goal = MoveBaseGoal()
        goal.target_pose.header.frame_id = "base_link"
        goal.target_pose.pose = cv.pose2d_to_pose(0.8, 0.0, 0.0)
        x0, y0, yaw0 = self.robot_pose()
        client.send_goal(goal)
        wait_until(lambda: client.get_state() not in (GoalStatus.PENDING, GoalStatus.ACTIVE),
                   WALL_S)
        self.assertEqual(client.get_state(), GoalStatus.SUCCEEDED, client.get_goal_status_text())
        x, y, _ = self.robot_pose()
        self.assertLess(math.hypot(x - (x0 + 0.8 * math.cos(yaw0)),
                                   y - (y0 + 0.8 * math.sin(yaw0))), 0.3)

    def test_4_preempted_by_new_goal_and_by_cancel(self):
        client = actionlib.SimpleActionClient("move_base", MoveBaseAction)
        self.assertTrue(client.wait_for_server(rospy.Duration(10.0)))
        first = MoveBaseGoal()
        first.target_pose.header.frame_id = "map"
        first.target_pose.pose = cv.pose2d_to_pose(-3.0, 1.2, 0.0)
        states = []
        client.send_goal(first, done_cb=lambda s, r: states.append(s))
        self.assertTrue(wait_until(lambda: client.get_state() == GoalStatus.ACTIVE, WALL_S))
        # a second client's goal preempts the first (move_base's SimpleActionServer semantics)
        self.nav.send(Pose2D(-2.5, 2.8, 0.0))
        self.assertTrue(wait_until(lambda: states, WALL_S), "first goal never finished")
        self.assertEqual(states[0], GoalStatus.PREEMPTED)
        self.assertTrue(wait_until(lambda: self.nav.state() == GoalState.ACTIVE, WALL_S))
        self.nav.cancel()
        self.assertTrue(wait_until(lambda: self.nav.state().is_terminal, WALL_S))
        self.assertEqual(self.nav.state(), GoalState.PREEMPTED)
        # stopped: the robot stays where it is
        p0 = self.robot_pose()
        c0 = rospy.Time.now()
        wait_until(lambda: rospy.Time.now() > c0 + rospy.Duration(2.0), WALL_S)
        p1 = self.robot_pose()
        self.assertLess(math.hypot(p1[0] - p0[0], p1[1] - p0[1]), 0.1)

    def test_5_aborted_inside_a_wall_and_rejected_frames(self):
        # inside the x = 1 partition: no passable cell within the goal tolerance
        self.assertEqual(self.drive(Pose2D(1.0, 0.6, 0.0)), GoalState.ABORTED)
        self.assertIn("plan", self.nav.status_text())
        client = actionlib.SimpleActionClient("move_base", MoveBaseAction)
        self.assertTrue(client.wait_for_server(rospy.Duration(10.0)))
        goal = MoveBaseGoal()
        goal.target_pose.header.frame_id = "no_such_frame"
        goal.target_pose.pose = cv.pose2d_to_pose(0.0, 0.0, 0.0)
        client.send_goal(goal)
        wait_until(lambda: client.get_state() not in (GoalStatus.PENDING, GoalStatus.ACTIVE),
                   WALL_S)
        self.assertEqual(client.get_state(), GoalStatus.REJECTED)
        self.assertIn("no_such_frame", client.get_goal_status_text())

    def test_6_cmd_vel_drives_the_robot(self):
        pub = rospy.Publisher("cmd_vel", Twist, queue_size=1)
        # the 2 s of sim time below are 0.5 s of wall time at the sim's 4x cap: connect first
        wait_until(lambda: pub.get_num_connections() > 0, WALL_S)
        x0, y0, yaw0 = self.robot_pose()
        c0 = rospy.Time.now()
        cmd = Twist()
        cmd.angular.z = 0.5
        while rospy.Time.now() < c0 + rospy.Duration(2.0) and not rospy.is_shutdown():
            pub.publish(cmd)
            time.sleep(0.01)
        _, _, yaw = self.robot_pose()
        turned = abs(math.remainder(yaw - yaw0, 2 * math.pi))
        self.assertGreater(turned, 0.4)  # 0.5 rad/s for 2 s, less acceleration and latency
        # without cmd_vel the robot stops (cmd_vel_timeout_s)
        wait_until(lambda: rospy.Time.now() > c0 + rospy.Duration(3.0), WALL_S)
        _, _, y1 = self.robot_pose()
        c1 = rospy.Time.now()
        wait_until(lambda: rospy.Time.now() > c1 + rospy.Duration(2.0), WALL_S)
        _, _, y2 = self.robot_pose()
        self.assertLess(abs(math.remainder(y2 - y1, 2 * math.pi)), 0.02)


if __name__ == "__main__":
    rostest.rosrun("segue", "sim_node_wiring", SimNodeWiring)
