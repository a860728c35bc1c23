#!/usr/bin/python3
"""rostest of occupancy_map_updates.test: ``map`` at a bounded rate, ``map_updates`` between.

A synthetic VLP-16 cloud of a box room at 10 Hz, with a pillar that jumps to a new place every
second, so that cells keep changing in a small window. Checks, as a costmap_2d static layer
with ``subscribe_to_updates`` would use them:

* full maps come at most every ``map_full_period_s`` (1 s) and any message at most every
  ``map_min_period_s`` (0.2 s), with slack for scheduling;
* updates carry windows inside the grid, much smaller than it, in the map's frame;
* the last full map plus the updates after it equals the next full map once the clouds stop
  (the grid a subscriber rebuilds is the mapper's);
* the pillar's cells changed through updates (a subscriber of map_updates sees them before the
  next full map).
"""
import math
import time
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from map_msgs.msg import OccupancyGridUpdate
from nav_msgs.msg import OccupancyGrid
from ros_test_helpers import box_room_points, transform
from sensor_msgs import point_cloud2
from std_msgs.msg import Header

ROBOT_XY = (1.0, 0.5)
SENSOR_Z = 0.45
ROOM = (-1.985, 4.015, -1.485, 2.515)
PILLARS = [(2.0, 1.5), (2.6, 1.5), (3.2, 1.5), (2.6, -0.8)]  # map (x, y) [m]


def pillar_points(x, y):
    """A 6 cm pillar from 0.2 to 1.2 m high at map (x, y), in the sensor frame, as a VLP-16
    sees it: points at the heights where its 16 rings (-15 to 15 degrees) reach the pillar. Those
    are also the heights at which the room's rays cross the pillar's cell once it is gone, so the
    voxel columns (the default backend) clear what they had seen there."""
    g = np.arange(-0.03, 0.031, 0.015)
    d = np.hypot(x - ROBOT_XY[0], y - ROBOT_XY[1])
    z = SENSOR_Z + d * np.tan(np.deg2rad(np.linspace(-15.0, 15.0, 16)))
    z = z[(z >= 0.2) & (z <= 1.2)]
    px, py, pz = np.meshgrid(g + x - ROBOT_XY[0], g + y - ROBOT_XY[1], z - SENSOR_Z)
    return np.stack([px.ravel(), py.ravel(), pz.ravel()], 1)


class OccupancyMapUpdates(unittest.TestCase):
    def test_bounded_map_and_updates(self):
        rospy.init_node("occupancy_map_updates")
        events = []  # (wall time, "full" | "update", msg)
        rospy.Subscriber("map", OccupancyGrid,
                         lambda m: events.append((time.monotonic(), "full", m)), queue_size=50)
        rospy.Subscriber("map_updates", OccupancyGridUpdate,
                         lambda m: events.append((time.monotonic(), "update", m)), queue_size=50)
        tfb = tf2_ros.StaticTransformBroadcaster()
        tfb.sendTransform([transform("map", "base_link", ROBOT_XY[0], ROBOT_XY[1], 0.0),
                           transform("base_link", "velodyne", 0.0, 0.0, SENSOR_Z),
                           transform("base_link", "base_footprint", 0.0, 0.0, 0.0)])
        pub = rospy.Publisher("velodyne_points", point_cloud2.PointCloud2, queue_size=2)
        room = box_room_points(ROOM, ROBOT_XY, SENSOR_Z, 0.4)
        rospy.sleep(1.0)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 8.0 and not rospy.is_shutdown():
            k = int((time.monotonic() - t0) // 1.0) % len(PILLARS)
            pts = np.vstack([room, pillar_points(*PILLARS[k])])
            cloud = point_cloud2.create_cloud_xyz32(
                Header(frame_id="velodyne", stamp=rospy.Time.now()), pts.tolist())
            pub.publish(cloud)
            time.sleep(0.1)
        time.sleep(3.0)  # clouds stopped: the owed full map goes out within map_full_period_s

        kinds = [k for _, k, _ in events]
        self.assertGreater(kinds.count("update"), 3, f"too few updates: {kinds}")
        self.assertGreaterEqual(kinds.count("full"), 2)
        fulls = [(t, m) for t, k, m in events if k == "full"]
        # rate bounds (receive times; 0.1 s of scheduling slack); the first full map may follow
        # the latched one at once when the grid grew
        gaps = np.diff([t for t, _, _ in events])
        self.assertGreater(gaps.min(), 0.1, f"messages closer than map_min_period_s: {gaps}")
        same = [(a, b) for (a, ma), (b, mb) in zip(fulls, fulls[1:])
                if (ma.info.width, ma.info.height) == (mb.info.width, mb.info.height)]
        self.assertTrue(same)
        self.assertGreater(min(b - a for a, b in same), 0.8, "full maps faster than 1 s")
        self.assertLess(len(fulls), 8.0 / 0.8 + 3)

        # rebuild the grid from full + updates and compare with the final full map
        grid = None
        pillar_changes = 0
        for _, kind, m in events:
            if kind == "full":
                if grid is not None and m is fulls[-1][1]:
                    np.testing.assert_array_equal(
                        grid, np.asarray(m.data, np.int8).reshape(m.info.height, m.info.width))
                grid = np.asarray(m.data, np.int8).reshape(m.info.height, m.info.width).copy()
                info = m.info
                continue
            self.assertEqual(m.header.frame_id, "map")
            self.assertTrue(0 <= m.x and m.x + m.width <= info.width)
            self.assertTrue(0 <= m.y and m.y + m.height <= info.height)
            self.assertEqual(len(m.data), m.width * m.height)
            self.assertLess(m.width * m.height, info.width * info.height / 4)
            win = np.asarray(m.data, np.int8).reshape(m.height, m.width)
            old = grid[m.y:m.y + m.height, m.x:m.x + m.width]
            self.assertTrue((win != old).any(), "an update that changes nothing")
            for px, py in PILLARS:
                cx = int(math.floor((px - info.origin.position.x) / info.resolution))
                cy = int(math.floor((py - info.origin.position.y) / info.resolution))
                if m.x <= cx < m.x + m.width and m.y <= cy < m.y + m.height:
                    pillar_changes += int(win[cy - m.y, cx - m.x] != old[cy - m.y, cx - m.x])
            grid[m.y:m.y + m.height, m.x:m.x + m.width] = win
        self.assertGreater(pillar_changes, 0, "no pillar cell changed through map_updates")
        self.assertEqual(events[-1][1], "full",
                         "updates after the last full map: the owed full map never came")


if __name__ == "__main__":
    rostest.rosrun("segue", "occupancy_map_updates", OccupancyMapUpdates)
