#!/usr/bin/python3
"""rostest of occupancy_mapper_faults.test: malformed clouds and a clock that jumps back.

The test node owns /clock (use_sim_time). It first sends malformed PointCloud2 messages (a header
claiming a million points over 120 bytes, width x height past uint32, a field past point_step,
big-endian data): before the layout checks these crashed the mapper (SIGSEGV) and its nodelet
manager. Then a box room is mapped. Then the data's stamps jump back by 60 s while the clock runs
on (a bag looped on wall time): before the fix the tf buffer kept its newest data, every later
transform was TF_OLD_DATA and every later cloud was dropped; the wider room the clouds now show
must be mapped. Then the clock itself jumps back by ~100 s (a restarted simulator) with another
room, which must be mapped too.
"""
import struct
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from geometry_msgs.msg import Pose2D
from nav_msgs.msg import OccupancyGrid
from ros_test_helpers import box_room_points, transform, value_at, wait_until
from rosgraph_msgs.msg import Clock
from sensor_msgs import point_cloud2
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from segue.srv import ScorePoses

ROBOT_XY = (1.0, 0.5)
SENSOR_Z = 0.45
ROOM_A = (-1.985, 4.015, -1.485, 2.515)  # east wall at x = 4.015
ROOM_C = (-1.985, 5.015, -1.485, 2.515)  # after the stamps jump: east wall at x = 5.015
ROOM_B = (-1.985, 6.015, -1.485, 2.515)  # after the clock jumps: east wall at x = 6.015
T0_S, T_JUMP_S = 100.0, 10.0
STAMP_JUMP_S = 60.0  # the data's stamps jump back by this while the clock runs on


def malformed_clouds():
    """The layouts that crashed or fooled the mapper before its layout checks."""
    xyz = [PointField("x", 0, PointField.FLOAT32, 1), PointField("y", 4, PointField.FLOAT32, 1),
           PointField("z", 8, PointField.FLOAT32, 1)]
    h = Header(frame_id="velodyne")
    yield PointCloud2(header=h, height=1, width=1000000, fields=xyz, is_bigendian=False,
                      point_step=12, row_step=12000000, data=bytes(120), is_dense=True)
    yield PointCloud2(header=h, height=1 << 20, width=1 << 20, fields=xyz, is_bigendian=False,
                      point_step=12, row_step=0, data=b"", is_dense=True)
    far = [PointField("x", 0, PointField.FLOAT32, 1), PointField("y", 4, PointField.FLOAT32, 1),
           PointField("z", 400, PointField.FLOAT32, 1)]
    yield PointCloud2(header=h, height=1, width=10, fields=far, is_bigendian=False, point_step=12,
                      row_step=120, data=struct.pack("30f", *range(30)), is_dense=True)
    yield PointCloud2(header=h, height=1, width=10, fields=xyz, is_bigendian=True, point_step=12,
                      row_step=120, data=struct.pack(">30f", *range(30)), is_dense=True)


def east_wall_share(grid, x):
    vals = [value_at(grid, x, y) for y in np.arange(-1.4, 2.45, 0.05)]
    return vals.count(100) / len(vals)


class OccupancyMapperFaults(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("occupancy_mapper_faults")
        cls.nodelets = rospy.get_param("~nodelets", True)
        cls.lock = threading.Lock()
        cls.t_s = T0_S
        cls.stamp_offset_s = 0.0
        cls.room = ROOM_A
        cls.send_clouds = False
        cls.stop = False
        cls.clock_pub = rospy.Publisher("/clock", Clock, queue_size=10)
        cls.cloud_pub = rospy.Publisher("velodyne_points", PointCloud2, queue_size=10)
        cls.tf_pub = tf2_ros.TransformBroadcaster()
        cls.static = tf2_ros.StaticTransformBroadcaster()
        cls.static.sendTransform([
            transform("base_link", "velodyne", 0.0, 0.0, SENSOR_Z, rospy.Time.from_sec(0.0)),
            transform("base_link", "base_footprint", 0.0, 0.0, 0.0, rospy.Time.from_sec(0.0))])
        cls.clouds = {room: box_room_points(room, ROBOT_XY, SENSOR_Z, 0.4).tolist()
                      for room in (ROOM_A, ROOM_B, ROOM_C)}
        cls.grids = {"map": [], "map_node": []}
        cls.subs = [rospy.Subscriber(topic, OccupancyGrid, cls.grids[topic].append)
                    for topic in cls.grids]
        cls.thread = threading.Thread(target=cls.run_clock, daemon=True)
        cls.thread.start()

    @classmethod
    def tearDownClass(cls):
        cls.stop = True
        cls.thread.join(2.0)

    @classmethod
    def run_clock(cls):
        """Sim time at 2x wall time; every 0.1 s of sim time a tf and, when on, a cloud."""
        tick = 0
        while not cls.stop and not rospy.is_shutdown():
            with cls.lock:
                cls.t_s += 0.05
                t_s, room, send = cls.t_s, cls.room, cls.send_clouds
                stamp_s = t_s - cls.stamp_offset_s
            cls.clock_pub.publish(Clock(clock=rospy.Time.from_sec(t_s)))
            tick += 1
            if tick % 2 == 0:
                cls.tf_pub.sendTransform(
                    transform("map", "base_link", ROBOT_XY[0], ROBOT_XY[1], 0.0,
                              rospy.Time.from_sec(stamp_s)))
                if send:
                    header = Header(frame_id="velodyne", stamp=rospy.Time.from_sec(stamp_s))
                    cloud = point_cloud2.create_cloud_xyz32(header, cls.clouds[room])
                    cls.cloud_pub.publish(cloud)
            time.sleep(0.025)

    def wait_for(self, predicate, timeout_s, what):
        if not wait_until(predicate, timeout_s, period_s=0.1):
            self.fail(f"timed out after {timeout_s} s waiting for {what}")

    def topics(self):
        return ["map", "map_node"] if self.nodelets else ["map_node"]

    def call_scorer(self, service):
        rospy.wait_for_service(service, timeout=20.0)
        return rospy.ServiceProxy(service, ScorePoses)([Pose2D(ROBOT_XY[0], ROBOT_XY[1], 0.0)])

    def wait_for_room(self, room, wall_x, what, **state):
        with self.lock:
            type(self).room = room
            for key, value in state.items():
                setattr(type(self), key, value)
        for topic in self.topics():
            def mapped(topic=topic):
                return any(east_wall_share(g, wall_x) > 0.9 for g in self.grids[topic])
            self.wait_for(mapped, 40.0, f"the east wall at x = {wall_x} m on {topic} {what}")

    def test_malformed_clouds_then_time_jumps(self):
        time.sleep(1.0)  # the mappers are up and subscribed
        for _ in range(3):
            for bad in malformed_clouds():
                with self.lock:
                    bad.header.stamp = rospy.Time.from_sec(self.t_s)
                self.cloud_pub.publish(bad)
                time.sleep(0.05)
        time.sleep(1.0)
        # every process is still there: the scorers answer (the nodelet one shares the manager)
        for service in (["score_poses"] if self.nodelets else []) + ["score_poses_node"]:
            self.assertIsNotNone(self.call_scorer(service))

        with self.lock:
            type(self).send_clouds = True
        for topic in self.topics():
            def room_a(topic=topic):
                return any(east_wall_share(g, 4.02) > 0.9 for g in self.grids[topic])
            self.wait_for(room_a, 40.0, f"room A on {topic}")

        self.wait_for_room(ROOM_C, 5.02, "after the stamps jumped back by 60 s",
                           stamp_offset_s=STAMP_JUMP_S)
        self.wait_for_room(ROOM_B, 6.02, "after the clock jumped back", t_s=T_JUMP_S,
                           stamp_offset_s=0.0)
        for service in (["score_poses"] if self.nodelets else []) + ["score_poses_node"]:
            res = self.call_scorer(service)
            self.assertTrue(res.success, res.message)


if __name__ == "__main__":
    rostest.rosrun("segue", "occupancy_mapper_faults", OccupancyMapperFaults)
