#!/usr/bin/python3
"""rostest (wiring) of nodelets.test: both nodelets run in one manager, and ScorePoses (nodelet and
standalone node) equals segue.core.PoseScorer on the same grids, built from the same parameters.

Seeded synthetic grids: a room with walls, furniture and unknown space; random scores and
converged flags; poses on free cells, in walls, off the grid. Scores are exact (the core sums in
fixed point), so equality is exact.
"""
import time
import unittest

import numpy as np
import rospy
import rosservice
import rostest
from geometry_msgs.msg import Pose2D as Pose2DMsg
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg

from segue.core import PoseScorer, PoseScorerConfig, ViewMaskConfig, view_mask
from segue.grid import GridGeometry, OccupancyGrid
from segue.msg import ScoreGrid
from segue.ros import conversions as cv
from segue.srv import ScorePoses

SERVICES = ("score_poses", "score_poses_node")


def room(rng) -> OccupancyGrid:
    g = GridGeometry(120, 90, 0.05, -2.0, -1.5)
    data = np.zeros(g.shape, np.int8)
    data[:, :3] = data[:, -3:] = data[:3, :] = data[-3:, :] = 100
    data[40:44, 20:70] = 100  # an inner wall with a gap
    data[20:30, 90:100] = 100  # furniture
    data[60:, 80:] = -1  # unexplored corner
    noise = rng.uniform(size=g.shape) < 0.01
    data[noise] = 100
    return OccupancyGrid(data, g)


def grids_msg(geometry, score, converged) -> ScoreGrid:
    grids = cv.SemanticGrids(geometry, score, converged, score < 1.0)
    return cv.score_grid_to_msg(grids, "map", rospy.Time.now())


def python_scorer() -> PoseScorer:
    p = rospy.get_param("/pose_scorer")
    view = ViewMaskConfig(**{k: p[k] for k in ("hfov_rad", "min_range_m", "max_range_m",
                                               "unknown_is_transparent", "occupied_threshold")
                             if k in p})
    return PoseScorer(PoseScorerConfig(view, min_visible_cells=p.get("min_visible_cells", 1)))


class NodeletsWiring(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("nodelets_wiring")
        cls.rng = np.random.default_rng(7)
        cls.grid = room(cls.rng)
        g = cls.grid.geometry
        cls.map_pub = rospy.Publisher("map", OccupancyGridMsg, queue_size=1, latch=True)
        cls.score_pub = rospy.Publisher("score_grid", ScoreGrid, queue_size=1, latch=True)
        x = cls.rng.uniform(g.origin_x_m - 0.5, g.extent_m[1] + 0.5, 300)
        y = cls.rng.uniform(g.origin_y_m - 0.5, g.extent_m[3] + 0.5, 300)
        yaw = cls.rng.uniform(-np.pi, np.pi, 300)
        cls.poses = np.stack([x, y, yaw], axis=1)
        cls.scorer = python_scorer()
        for s in SERVICES:
            rospy.wait_for_service(s, timeout=30.0)
        cls.proxies = {s: rospy.ServiceProxy(s, ScorePoses) for s in SERVICES}

    def call(self, service, poses):
        req = [Pose2DMsg(float(x), float(y), float(t)) for x, y, t in poses]
        return self.proxies[service](req)

    def call_when_ready(self, service, poses, check, timeout_s=20.0, accept_failures=False):
        """Call until ``check(response)`` holds (the nodelet gets grids asynchronously). Unless
        ``accept_failures``, only successful responses are checked."""
        deadline = time.monotonic() + timeout_s
        last = None
        while time.monotonic() < deadline:
            try:
                last = self.call(service, poses)
                if (last.success or accept_failures) and check(last):
                    return last
            except rospy.ServiceException:
                pass
            time.sleep(0.1)
        return last

    def assert_equal_to_binding(self, score, converged, occupancy=None):
        occupancy = occupancy or self.grid
        want = self.scorer.score(occupancy, score, converged, self.poses)
        self.assertGreater(int((want.count > 0).sum()), 100)  # the test sees something
        for s in SERVICES:
            res = self.call_when_ready(s, self.poses, lambda r, w=want: np.array_equal(
                np.asarray(r.score_sums, np.float32), w.total))
            self.assertIsNotNone(res, s)
            np.testing.assert_array_equal(np.asarray(res.scores, np.float32), want.mean, s)
            np.testing.assert_array_equal(np.asarray(res.visible_counts), want.count, s)
            np.testing.assert_array_equal(np.asarray(res.score_sums, np.float32), want.total, s)

    def test_1_both_nodelets_loaded_in_the_manager(self):
        rospy.wait_for_service("occupancy_mapper/save_octomap", timeout=30.0)
        nodes = rosservice.get_service_node("/occupancy_mapper/save_octomap")
        # a nodelet's services live in its manager's process
        self.assertEqual(nodes, "/manager")
        self.assertEqual(rosservice.get_service_node("/score_poses"), "/manager")
        self.assertEqual(rosservice.get_service_node("/score_poses_node"), "/pose_scorer_node")

    def test_2_scores_before_any_score_grid_are_all_ones(self):
        self.map_pub.publish(cv.occupancy_to_msg(self.grid, "map", rospy.Time.now()))
        shape = self.grid.geometry.shape
        self.assert_equal_to_binding(np.ones(shape, np.float32), np.zeros(shape, np.uint8))

    def test_3_scores_equal_the_python_binding(self):
        g = self.grid.geometry
        score = self.rng.uniform(0, 1, g.shape).astype(np.float32)
        converged = (self.rng.uniform(size=g.shape) < 0.2).astype(np.uint8)
        self.score_pub.publish(grids_msg(g, score, converged))
        self.assert_equal_to_binding(score, converged)

    def test_4_smaller_score_grid_is_placed_by_origin(self):
        # the occupancy grid grew since the score grid was made: the score grid covers a window
        g = self.grid.geometry
        sub = GridGeometry(70, 50, g.resolution_m, g.origin_x_m + 10 * g.resolution_m,
                           g.origin_y_m + 20 * g.resolution_m)
        score = self.rng.uniform(0, 1, sub.shape).astype(np.float32)
        converged = (self.rng.uniform(size=sub.shape) < 0.2).astype(np.uint8)
        full_score = np.ones(g.shape, np.float32)
        full_conv = np.zeros(g.shape, np.uint8)
        full_score[20:70, 10:80] = score
        full_conv[20:70, 10:80] = converged
        self.score_pub.publish(grids_msg(sub, score, converged))
        self.assert_equal_to_binding(full_score, full_conv)

    def test_5_unaligned_score_grid_fails_the_call_with_its_reason(self):
        g = self.grid.geometry
        bad = GridGeometry(10, 10, g.resolution_m, g.origin_x_m + 0.021, g.origin_y_m)
        self.score_pub.publish(grids_msg(bad, np.ones(bad.shape, np.float32),
                                         np.zeros(bad.shape, np.uint8)))
        res = self.call_when_ready("score_poses", self.poses[:3], lambda r: not r.success,
                                   accept_failures=True)
        self.assertIsNotNone(res)
        self.assertFalse(res.success, "an unaligned score grid must fail ScorePoses")
        self.assertIn("not aligned", res.message)
        self.assertEqual(len(res.scores), 0)

    def test_5b_non_finite_pose_fails_the_call_with_its_reason(self):
        res = self.call("score_poses", [(0.5, float("nan"), 0.0)])
        self.assertFalse(res.success)
        self.assertIn("pose 0", res.message)
        self.assertIn("not finite", res.message)

    def test_6_view_mask_topic_equals_the_binding(self):
        got = []
        sub = rospy.Subscriber("pose_scorer/view_mask", OccupancyGridMsg, got.append)
        pub = rospy.Publisher("pose_scorer/view_mask_pose", PoseStamped, queue_size=1)
        pose = (0.5, 1.5, -0.7)
        ps = PoseStamped()
        ps.header.frame_id = "map"
        ps.pose = cv.pose2d_to_pose(*pose)
        deadline = time.monotonic() + 20.0
        while not got and time.monotonic() < deadline:
            pub.publish(ps)
            time.sleep(0.2)
        sub.unregister()
        self.assertTrue(got, "no view mask published")
        mask = cv.occupancy_from_msg(got[-1]).data == 100
        want = view_mask(self.grid, pose, self.scorer.config.view)
        self.assertGreater(int(want.sum()), 50)
        np.testing.assert_array_equal(mask, want)


if __name__ == "__main__":
    rostest.rosrun("segue", "nodelets_wiring", NodeletsWiring)
