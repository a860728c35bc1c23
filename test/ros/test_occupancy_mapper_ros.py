#!/usr/bin/python3
"""rostest (wiring only) of occupancy_mapper.test: clouds in, grids, markers and services out.

Publishes a synthetic VLP-16 cloud of a box room in the `velodyne` frame at 5 Hz, starting one
second before tf exists (the mappers must wait for it), plus body points and NaN points; then
checks the grids of the grid2d nodelet, the octomap nodelet and the standalone node.
"""
import math
import os
import tempfile
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from nav_msgs.msg import OccupancyGrid
from ros_test_helpers import box_room_points, transform, value_at
from sensor_msgs import point_cloud2
from std_msgs.msg import Header
from visualization_msgs.msg import Marker, MarkerArray

from segue.srv import SaveOctomap

ROBOT_XY = (1.0, 0.5)  # base_link in map [m]
SENSOR_Z = 0.45  # velodyne above base_link [m]
ROOM = (-1.985, 4.015, -1.485, 2.515)  # x_min, x_max, y_min, y_max [m]; walls off cell edges
BODY_POINTS = [(0.2, 0.1, -0.3), (-0.25, -0.2, -0.35)]  # inside the body box (sensor frame)


def room_points():
    """Sensor-frame points: 16 rings x 1800 azimuths meeting walls/floor, body points, NaNs."""
    pts = box_room_points(ROOM, ROBOT_XY, SENSOR_Z, 0.2).tolist() + [list(p) for p in BODY_POINTS]
    return pts + [[math.nan, 0.0, 0.0], [1.0, math.nan, math.nan]]


class OccupancyMapperWiring(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("occupancy_mapper_wiring")
        cls.cloud_pub = rospy.Publisher("velodyne_points", point_cloud2.PointCloud2, queue_size=2)
        cls.cloud = point_cloud2.create_cloud_xyz32(Header(frame_id="velodyne"), room_points())
        cls.tf_broadcaster = tf2_ros.StaticTransformBroadcaster()
        cls.cloud_timer = rospy.Timer(rospy.Duration(0.2), cls.publish_cloud)
        rospy.sleep(1.0)  # clouds without tf: queued by the mappers' tf filters
        cls.tf_broadcaster.sendTransform(
            [
                transform("map", "base_link", ROBOT_XY[0], ROBOT_XY[1], 0.0, rospy.Time(0)),
                transform("base_link", "velodyne", 0.0, 0.0, SENSOR_Z, rospy.Time(0)),
                # ground_frame
                transform("base_link", "base_footprint", 0.0, 0.0, 0.0, rospy.Time(0)),
            ]
        )

    @classmethod
    def tearDownClass(cls):
        cls.cloud_timer.shutdown()

    @classmethod
    def publish_cloud(cls, _event):
        cls.cloud.header.stamp = rospy.Time.now()
        cls.cloud_pub.publish(cls.cloud)

    def check_room_grid(self, topic):
        grid = rospy.wait_for_message(topic, OccupancyGrid, timeout=30.0)
        self.assertEqual(grid.header.frame_id, "map")
        self.assertAlmostEqual(grid.info.resolution, 0.05, places=6)
        self.assertGreater(grid.info.width * grid.info.height, 100 * 80)
        east = [value_at(grid, 4.02, y) for y in np.arange(-1.4, 2.45, 0.05)]
        north = [value_at(grid, x, 2.52) for x in np.arange(-1.9, 3.95, 0.05)]
        self.assertGreater(east.count(100), 0.9 * len(east), f"{topic}: east wall")
        self.assertGreater(north.count(100), 0.9 * len(north), f"{topic}: north wall")
        self.assertEqual(value_at(grid, 0.0, 0.5), 0, f"{topic}: interior")
        self.assertEqual(value_at(grid, 3.0, -1.0), 0, f"{topic}: interior")
        # The body points (map (1.2, 0.6), (0.75, 0.3)) were cropped: free, not obstacles.
        self.assertEqual(value_at(grid, 1.2, 0.6), 0, f"{topic}: body point cropped")
        self.assertEqual(value_at(grid, 0.75, 0.3), 0, f"{topic}: body point cropped")
        self.assertIn(value_at(grid, 4.6, 0.5), (None, -1), f"{topic}: beyond the wall")
        return grid

    def test_grid2d_nodelet_publishes_the_room(self):
        self.check_room_grid("map")

    def test_octomap_nodelet_publishes_the_room(self):
        self.check_room_grid("map_octomap")

    def test_standalone_node_with_the_yaml_config_publishes_the_room(self):
        self.check_room_grid("map_node")

    def test_markers_only_for_octomap_and_on_subscription(self):
        got = []
        sub = rospy.Subscriber("occupied_voxels", MarkerArray, got.append)
        deadline = rospy.Time.now() + rospy.Duration(30.0)
        while not rospy.is_shutdown() and rospy.Time.now() < deadline and not got:
            rospy.sleep(0.1)
        sub.unregister()
        self.assertTrue(got, "no MarkerArray on occupied_voxels")
        cubes = [m for m in got[0].markers if m.type == Marker.CUBE_LIST]
        self.assertTrue(cubes and sum(len(m.points) for m in cubes) > 100)
        self.assertTrue(all(m.header.frame_id == "map" for m in cubes))

    def test_save_octomap_service(self):
        rospy.wait_for_service("mapper_octomap/save_octomap", timeout=30.0)
        rospy.wait_for_message("map_octomap", OccupancyGrid, timeout=30.0)
        path = os.path.join(tempfile.mkdtemp(), "room.bt")
        res = rospy.ServiceProxy("mapper_octomap/save_octomap", SaveOctomap)(path)
        self.assertTrue(res.success, res.message)
        self.assertEqual(res.path, path)
        with open(path, "rb") as fh:
            self.assertTrue(fh.read(64).startswith(b"# Octomap OcTree binary file"))
        rospy.wait_for_service("mapper2d/save_octomap", timeout=30.0)
        res = rospy.ServiceProxy("mapper2d/save_octomap", SaveOctomap)(path + ".2d")
        self.assertFalse(res.success)
        self.assertIn("grid2d", res.message)


if __name__ == "__main__":
    rostest.rosrun("segue", "occupancy_mapper_wiring", OccupancyMapperWiring)
