#!/usr/bin/python3
"""A SLAM stand-in for slam_standin.test: what cartographer or slam_toolbox look like to segue.

It takes the simulator-frame grid (segue's occupancy mapper run in the frame ``~source_frame``,
on ``~source_topic``) and republishes it as ``map`` in ``~map_frame`` the way an external SLAM
does:

* at another resolution (``~resolution_m``, cells: occupied if any source cell under them is,
  else free if any is, else unknown),
* with an origin off every lattice segue has seen (``~origin_offset_m`` plus the drift),
* with a drifting ``map_frame -> source_frame`` on tf (a slow circle of radius ``~drift_m``
  and period ``~drift_period_s``), so that ``map -> odom`` drifts as a SLAM's does,
* and one loop closure: at ``~jump_at_s`` (sim time since start) the drift jumps by
  ``~jump_m`` in x (above the semantic mapper's 0.10 m threshold).

The grid follows the drift, so grid, tf and sensors stay consistent, as with a real SLAM.
"""
import math

import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid


class SlamStandIn:
    def __init__(self):
        p = rospy.get_param
        self.map_frame = p("~map_frame", "map")
        self.source_frame = p("~source_frame", "sim_map")
        self.res = float(p("~resolution_m", 0.1))
        self.offset = float(p("~origin_offset_m", 0.013))
        self.drift_m = float(p("~drift_m", 0.04))
        self.drift_period_s = float(p("~drift_period_s", 60.0))
        self.jump_at_s = float(p("~jump_at_s", 30.0))
        self.jump_m = float(p("~jump_m", 0.25))
        self.period_s = float(p("~publish_period_s", 1.0))
        self.t0 = None
        self.source = None
        self.maps_out = 0
        self.last_tf = None
        self.tf = tf2_ros.TransformBroadcaster()
        self.pub = rospy.Publisher("map", OccupancyGrid, queue_size=1, latch=True)
        rospy.Subscriber(p("~source_topic", "sim_grid"), OccupancyGrid, self._on_source,
                         queue_size=1, buff_size=2 ** 24)
        rospy.Timer(rospy.Duration(0.05), self._on_tf)
        rospy.Timer(rospy.Duration(self.period_s), self._on_map)

    def drift(self, now):
        """(dx, dy) of source_frame in map_frame at ROS time ``now`` [m]."""
        if self.t0 is None:
            self.t0 = now
        t = (now - self.t0).to_sec()
        a = 2.0 * math.pi * t / self.drift_period_s
        dx = self.drift_m * math.sin(a)
        dy = self.drift_m * (1.0 - math.cos(a))
        if t >= self.jump_at_s:
            dx += self.jump_m
        return dx, dy

    def _on_source(self, msg):
        self.source = msg

    def _on_tf(self, _event):
        now = rospy.Time.now()
        if now.is_zero() or (self.last_tf is not None and now <= self.last_tf):
            return  # sim time has not moved since the last one (TF_REPEATED_DATA)
        self.last_tf = now
        dx, dy = self.drift(now)
        t = TransformStamped()
        t.header.stamp = now
        t.header.frame_id = self.map_frame
        t.child_frame_id = self.source_frame
        t.transform.translation.x, t.transform.translation.y = dx, dy
        t.transform.rotation.w = 1.0
        self.tf.sendTransform(t)

    def _on_map(self, _event):
        src = self.source
        now = rospy.Time.now()
        if src is None or src.info.width == 0 or now.is_zero():
            return
        dx, dy = self.drift(now)
        w, h, r = src.info.width, src.info.height, src.info.resolution
        data = np.asarray(src.data, dtype=np.int8).reshape(h, w)
        ox = src.info.origin.position.x + dx
        oy = src.info.origin.position.y + dy
        # the new lattice: one cell of margin, then off by `offset` from anything seen
        nox = ox - self.res + self.offset
        noy = oy - self.res + self.offset
        nw = int(math.ceil((w * r + 2 * self.res) / self.res))
        nh = int(math.ceil((h * r + 2 * self.res) / self.res))
        cy, cx = np.mgrid[0:h, 0:w]
        x = ox + (cx + 0.5) * r
        y = oy + (cy + 0.5) * r
        ix = np.clip(np.floor((x - nox) / self.res).astype(np.int64), 0, nw - 1)
        iy = np.clip(np.floor((y - noy) / self.res).astype(np.int64), 0, nh - 1)
        code = np.where(data < 0, 0, np.where(data >= 65, 2, 1)).astype(np.int8)
        out = np.zeros(nh * nw, np.int8)
        np.maximum.at(out, (iy * nw + ix).ravel(), code.ravel())
        grid = np.choose(out, [-1, 0, 100]).astype(np.int8)
        m = OccupancyGrid()
        m.header.stamp = now
        m.header.frame_id = self.map_frame
        m.info.map_load_time = now
        m.info.resolution = self.res
        m.info.width, m.info.height = nw, nh
        m.info.origin.position.x, m.info.origin.position.y = nox, noy
        m.info.origin.orientation.w = 1.0
        m.data = grid.tolist()
        self.pub.publish(m)
        self.maps_out += 1
        if self.maps_out == 1 or self.maps_out % 30 == 0:
            rospy.loginfo("slam_standin: map %d: %dx%d at %.3f m, origin (%.4f, %.4f), drift "
                          "(%.3f, %.3f) m", self.maps_out, nw, nh, self.res, nox, noy, dx, dy)


if __name__ == "__main__":
    rospy.init_node("slam_standin")
    SlamStandIn()
    rospy.spin()
