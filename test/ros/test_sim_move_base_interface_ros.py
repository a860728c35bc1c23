#!/usr/bin/python3
"""rostest of sim_move_base_interface.test: the simulator's interfaces against move_base's.

move_base (navigation, wiki.ros.org/move_base and costmap_2d / base_local_planner pages) needs
from the robot:

* tf ``global_frame -> robot_base_frame``: ``map -> odom -> base_link`` (REP-105), and the
  sensor frames under ``base_link``;
* ``odom`` (nav_msgs/Odometry, remapped from ``odometry/filtered``): header frame ``odom``,
  child ``base_link``, the twist filled in (the local planner reads the robot's velocity there);
* a sensor source for the costmaps: ``velodyne_points`` (sensor_msgs/PointCloud2) in a frame
  with a transform to ``base_link``;
* ``cmd_vel`` (geometry_msgs/Twist) that the base obeys;
* ``/clock`` with ``use_sim_time``;
* and none of move_base's own topics published by the robot (``move_base/status`` etc.).

With ``serve_move_base: false`` the sim serves no move_base: the shipped config/sim.yaml lists
``move_base/status`` in ``wait_for_subscribers``, which the sim must skip, not die on.
"""
import math
import time
import unittest

import numpy as np
import rosgraph
import rospy
import rostest
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from ros_test_helpers import tf_buffer, wait_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, PointCloud2

from segue.ros import conversions as cv

WALL_S = 30.0


class SimMoveBaseInterface(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("sim_move_base_interface")
        cls.tf, cls.tf_listener = tf_buffer()
        cls.odom = []
        # what move_base subscribes to (remapped as jackal.launch / sim_explore.launch do)
        cls.odom_sub = rospy.Subscriber("odometry/filtered", Odometry, cls.odom.append)
        cls.cloud_sub = rospy.Subscriber("velodyne_points", PointCloud2, lambda m: None)
        # config/sim.yaml also waits for the camera (the semantic mapper, in a full system)
        cls.image_sub = rospy.Subscriber("camera/rgb/image_raw", Image, lambda m: None)
        cls.cmd_pub = rospy.Publisher("cmd_vel", Twist, queue_size=1)

    def test_1_time_starts_without_move_base_status(self):
        c = rospy.wait_for_message("/clock", Clock, timeout=WALL_S).clock
        self.assertTrue(wait_until(lambda: rospy.Time.now() > c + rospy.Duration(1.0), WALL_S),
                        "/clock does not advance: the sim waits for move_base/status")

    def test_2_no_move_base_topics_from_the_sim(self):
        master = rosgraph.Master("/sim_move_base_interface")
        pubs, subs, _ = master.getSystemState()
        sim_topics = {t for t, nodes in pubs if "/sim" in nodes}
        self.assertFalse({t for t in sim_topics if t.startswith("/move_base")},
                         "the sim publishes move_base topics with serve_move_base false")
        self.assertIn("/cmd_vel", {t for t, nodes in subs if "/sim" in nodes})
        types = dict(master.getTopicTypes())
        self.assertEqual(types["/odometry/filtered"], "nav_msgs/Odometry")
        self.assertEqual(types["/velodyne_points"], "sensor_msgs/PointCloud2")
        self.assertEqual(types["/clock"], "rosgraph_msgs/Clock")
        self.assertEqual(types["/cmd_vel"], "geometry_msgs/Twist")

    def test_3_frames_and_odometry(self):
        for parent, child in [("map", "odom"), ("odom", "base_link"), ("base_link", "velodyne")]:
            self.assertTrue(wait_until(lambda p=parent, c=child: self.tf.can_transform(
                p, c, rospy.Time(0)), 10.0), f"no tf {parent} -> {child}")
        self.assertTrue(wait_until(lambda: len(self.odom) > 5, WALL_S))
        o = self.odom[-1]
        self.assertEqual((o.header.frame_id, o.child_frame_id), ("odom", "base_link"))
        # the odometry pose is tf's odom -> base_link at the message's stamp
        t = self.tf.lookup_transform("odom", "base_link", o.header.stamp, rospy.Duration(2.0))
        T = cv.transform_to_T(t.transform)
        self.assertAlmostEqual(T[0, 3], o.pose.pose.position.x, places=3)
        self.assertAlmostEqual(T[1, 3], o.pose.pose.position.y, places=3)
        cloud = rospy.wait_for_message("velodyne_points", PointCloud2, timeout=WALL_S)
        self.assertEqual(cloud.header.frame_id, "velodyne")
        self.assertTrue(self.tf.can_transform("base_link", cloud.header.frame_id,
                                              cloud.header.stamp, rospy.Duration(2.0)))

    def test_4_cmd_vel_moves_the_base_and_odometry_reports_it(self):
        self.assertTrue(wait_until(lambda: len(self.odom) > 0, WALL_S))
        c0 = rospy.Time.now()
        cmd = Twist()
        cmd.angular.z = 0.5
        yaw0 = self._yaw()
        while rospy.Time.now() < c0 + rospy.Duration(2.0) and not rospy.is_shutdown():
            self.cmd_pub.publish(cmd)
            time.sleep(0.01)
        self.assertGreater(max(abs(o.twist.twist.angular.z) for o in self.odom[-10:]), 0.2)
        self.assertGreater(abs(math.remainder(self._yaw() - yaw0, 2 * math.pi)), 0.4)

    def _yaw(self):
        T = cv.transform_to_T(self.tf.lookup_transform("odom", "base_link",
                                                       rospy.Time(0)).transform)
        return float(np.arctan2(T[1, 0], T[0, 0]))


if __name__ == "__main__":
    rostest.rosrun("segue", "sim_move_base_interface", SimMoveBaseInterface)
