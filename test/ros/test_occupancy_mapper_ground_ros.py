#!/usr/bin/python3
"""rostest of occupancy_mapper_ground.test: the obstacle band follows ground_frame, not map z.

The world: a box room (floor at z 0, walls, ceiling at 2.5 m) with a low box (0.3 m tall), a
robot whose footprint stands on the floor and a VLP-16-like sensor 0.45 m above it. The SLAM's
map -> odom has drifted +0.5 m in z (published on /tf at 10 Hz), so in map z the floor lies at
0.5 m, inside the band [0.10, 1.80] m. tf: map -> odom (dynamic) -> base_footprint -> base_link
(0.10 m) -> velodyne (0.35 m).
"""
import time
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from nav_msgs.msg import OccupancyGrid
from ros_test_helpers import transform
from rosgraph_msgs.msg import Log
from sensor_msgs import point_cloud2
from std_msgs.msg import Header

DRIFT_Z = 0.5  # map z of the floor under the robot [m]
ROBOT_XY = (1.0, 0.5)  # base_footprint in map (and odom) [m]
SENSOR_HEIGHT = 0.45  # velodyne above the floor [m]
ROOM = (-1.985, 4.015, -1.485, 2.515, 0.0, 2.5)  # x, y, z bounds [m]; walls off cell edges
BOX = (2.515, 3.015, -0.985, -0.485, 0.0, 0.30)  # the low box [m]


def sensor_points():
    """Sensor-frame points: 16 rings x 1800 azimuths meeting the room's inside or the box."""
    el = np.deg2rad(np.linspace(-15.0, 15.0, 16))
    az = np.deg2rad(np.arange(0.0, 360.0, 0.2))
    el, az = np.meshgrid(el, az)
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)
    o = np.array([ROBOT_XY[0], ROBOT_XY[1], SENSOR_HEIGHT])
    with np.errstate(divide="ignore", invalid="ignore"):
        t_room = np.full(len(d), np.inf)  # leaving the room
        for axis in range(3):
            lo, hi = ROOM[2 * axis], ROOM[2 * axis + 1]
            s = np.where(d[:, axis] > 0, (hi - o[axis]) / d[:, axis], (lo - o[axis]) / d[:, axis])
            t_room = np.minimum(t_room, np.where(np.isfinite(s) & (s > 0), s, np.inf))
        t_in, t_out = np.zeros(len(d)), np.full(len(d), np.inf)  # slabs of the box
        for axis in range(3):
            lo, hi = BOX[2 * axis], BOX[2 * axis + 1]
            a, b = (lo - o[axis]) / d[:, axis], (hi - o[axis]) / d[:, axis]
            parallel = d[:, axis] == 0
            inside = (lo <= o[axis]) & (o[axis] <= hi)
            a = np.where(parallel, np.where(inside, -np.inf, np.inf), a)  # outside: a miss
            b = np.where(parallel, np.inf, b)
            t_in = np.maximum(t_in, np.minimum(a, b))
            t_out = np.minimum(t_out, np.maximum(a, b))
    t_box = np.where((t_in <= t_out) & (t_in > 0), t_in, np.inf)
    return (d * np.minimum(t_room, t_box)[:, None]).tolist()


def cells(grid: OccupancyGrid):
    """(x, y) centres [m] and values of every cell."""
    info = grid.info
    iy, ix = np.mgrid[0:info.height, 0:info.width]
    x = info.origin.position.x + (ix + 0.5) * info.resolution
    y = info.origin.position.y + (iy + 0.5) * info.resolution
    return x.ravel(), y.ravel(), np.asarray(grid.data, dtype=np.int16)


def in_rect(x, y, rect, margin):
    """Whether (x, y) lies in rect (x_min, x_max, y_min, y_max) grown by margin [m]."""
    return ((x > rect[0] - margin) & (x < rect[1] + margin)
            & (y > rect[2] - margin) & (y < rect[3] + margin))


class OccupancyMapperGround(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("occupancy_mapper_ground")
        cls.logs = []
        cls.log_sub = rospy.Subscriber("/rosout", Log, cls.logs.append, queue_size=100)
        static = tf2_ros.StaticTransformBroadcaster()
        static.sendTransform([
            transform("odom", "base_footprint", ROBOT_XY[0], ROBOT_XY[1], 0.0, rospy.Time(0)),
            transform("base_footprint", "base_link", 0.0, 0.0, 0.10, rospy.Time(0)),
            transform("base_link", "velodyne", 0.0, 0.0, SENSOR_HEIGHT - 0.10, rospy.Time(0)),
        ])
        cls.tf_pub = tf2_ros.TransformBroadcaster()
        cls.cloud_pub = rospy.Publisher("velodyne_points", point_cloud2.PointCloud2, queue_size=2)
        cls.cloud = point_cloud2.create_cloud_xyz32(Header(frame_id="velodyne"), sensor_points())
        cls.tick = 0
        cls.timer = rospy.Timer(rospy.Duration(0.1), cls.publish)

    @classmethod
    def tearDownClass(cls):
        cls.timer.shutdown()

    @classmethod
    def publish(cls, _event):
        """map -> odom (the drifted z) at 10 Hz, a cloud at 5 Hz stamped between two of them."""
        now = rospy.Time.now()
        cls.tf_pub.sendTransform(transform("map", "odom", 0.0, 0.0, DRIFT_Z, now))
        cls.tick += 1
        if cls.tick % 2 == 0:
            cls.cloud.header.stamp = now - rospy.Duration(0.05)
            cls.cloud_pub.publish(cls.cloud)

    def grid_after_scans(self, topic):
        """The newest grid 2 s after the first one (the first may hold only one scan; a grid
        that stops changing is not published again)."""
        got = []
        sub = rospy.Subscriber(topic, OccupancyGrid, got.append)
        deadline = time.monotonic() + 60.0
        while not got and time.monotonic() < deadline:
            time.sleep(0.1)
        self.assertTrue(got, f"no grid on {topic}")
        time.sleep(2.0)
        sub.unregister()
        grid = got[-1]
        self.assertEqual(grid.header.frame_id, "map")
        return grid

    def interior_occupied(self, grid):
        """Occupied cells on the floor: inside the room, away from its walls and from the box."""
        x, y, v = cells(grid)
        floor = in_rect(x, y, ROOM[:4], -0.3) & ~in_rect(x, y, BOX[:4], 0.3)
        return int(np.count_nonzero(floor & (v == 100))), int(np.count_nonzero(floor & (v >= 0)))

    def check_banded_by_ground(self, topic):
        grid = self.grid_after_scans(topic)
        occupied, known = self.interior_occupied(grid)
        self.assertGreater(known, 1000, f"{topic}: the floor was seen")
        self.assertEqual(occupied, 0, f"{topic}: floor cells called obstacles")
        x, y, v = cells(grid)
        box = in_rect(x, y, BOX[:4], 0.05)
        self.assertGreater(int(np.count_nonzero(box & (v == 100))), 10, f"{topic}: the 0.3 m box")
        east = (np.abs(x - 4.04) < 0.03) & (y > -1.4) & (y < 2.45)
        self.assertGreater(np.count_nonzero(east & (v == 100)), 0.9 * np.count_nonzero(east),
                           f"{topic}: east wall")

    def test_yaml_ground_frame_keeps_the_floor_free(self):
        self.check_banded_by_ground("map_ground")

    def test_default_ground_frame_with_the_octomap_backend(self):
        self.check_banded_by_ground("map_ground_octomap")

    def test_map_z_bands_the_drifted_floor_as_obstacles(self):
        grid = self.grid_after_scans("map_map_z")
        occupied, known = self.interior_occupied(grid)
        self.assertGreater(known, 1000)
        # the floor rings (0.45 m / tan(el): 1.68 m, 1.95 m, 2.3 m, ... from the robot) in the band
        self.assertGreater(occupied, 100, "map z: the drifted floor should read as obstacles")

    def test_missing_ground_transform_drops_clouds_with_the_reason(self):
        self.grid_after_scans("map_ground")  # clouds are flowing
        deadline = time.monotonic() + 20.0
        warned = []
        while time.monotonic() < deadline and not warned:
            warned = [m for m in list(self.logs) if m.level == Log.WARN
                      and "no_such_footprint" in m.msg and "ground_frame" in m.msg]
            time.sleep(0.2)
        self.assertTrue(warned, "no warning naming the missing ground frame")
        self.assertIn("cloud dropped", warned[0].msg)
        self.assertIn("mapper_no_ground", warned[0].name)
        got = []
        sub = rospy.Subscriber("map_no_ground", OccupancyGrid, got.append)
        rospy.sleep(1.0)
        sub.unregister()
        self.assertFalse(got, "a map from clouds whose ground height is unknown")


if __name__ == "__main__":
    rostest.rosrun("segue", "occupancy_mapper_ground", OccupancyMapperGround)
