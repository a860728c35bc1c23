#!/usr/bin/python3
"""rostest of slam_standin.test: SeGuE explores on an external SLAM's map.

The map is at 0.1 m (segue's own grid is 0.05 m), its origin is off every lattice and moves
with the stand-in's drift on each publication, and map -> odom drifts and jumps once (a loop
closure). The exploration must still finish (its simulated-time limit, or done earlier), with
the semantic mapper fusing throughout: frames fused, the score grid on the SLAM's lattice,
coverage above COVERAGE_MIN, the resampling and the loop closure logged, no frame failing with
an error, and segue's own occupancy mapper not publishing map (mapping:=external).
"""
import unittest

import rosgraph
import rospy
import rostest
from nav_msgs.msg import OccupancyGrid
from ros_test_helpers import wait_until
from rosgraph_msgs.msg import Log

from segue.msg import ExplorationStatus, MapMetrics, ScoreGrid

COVERAGE_MIN = 0.5  #: within 100 s of simulated time (the full run reaches ~0.99 in ~290 s)
WALL_LIMIT_S = 240.0


class SlamStandIn(unittest.TestCase):
    def test_exploration_on_an_external_map(self):
        rospy.init_node("slam_standin_test")
        statuses = []
        logs = []
        rospy.Subscriber("explorer/status", ExplorationStatus, statuses.append, queue_size=100)
        rospy.Subscriber("/rosout", Log, logs.append, queue_size=1000)

        def wait_for(cond, timeout_s):
            return wait_until(cond, timeout_s, period_s=0.2)

        # map comes from the stand-in only
        m = rospy.wait_for_message("map", OccupancyGrid, timeout=120.0)
        self.assertAlmostEqual(m.info.resolution, 0.1, places=6)
        pubs = dict(rosgraph.Master("/slam_standin_test").getSystemState()[0])
        self.assertEqual(pubs.get("/map"), ["/slam_standin"])

        finished = wait_for(lambda: statuses and statuses[-1].state in ("done", "failed"),
                            WALL_LIMIT_S)
        last = statuses[-1] if statuses else None
        self.assertTrue(finished, f"not finished; last status: {last}")
        self.assertEqual(last.state, "done", last.reason)
        print(f"slam_standin: {last.reason}; {last.goals_sent} goals sent, {last.goals_reached} "
              f"reached; coverage {last.coverage:.3f}; sim time {last.header.stamp.to_sec():.0f} s",
              flush=True)
        self.assertGreaterEqual(last.goals_reached, 2)
        self.assertGreater(last.coverage, COVERAGE_MIN)

        metrics = rospy.wait_for_message("semantic_mapper/metrics", MapMetrics, timeout=10.0)
        self.assertGreater(metrics.frames_fused, 30)
        self.assertGreater(metrics.feature_cells, 100)
        score = rospy.wait_for_message("score_grid", ScoreGrid, timeout=10.0)
        m = rospy.wait_for_message("map", OccupancyGrid, timeout=10.0)
        self.assertAlmostEqual(score.info.resolution, 0.1, places=6)
        # on the SLAM's lattice: origins a whole number of cells apart
        for a, b in ((score.info.origin.position.x, m.info.origin.position.x),
                     (score.info.origin.position.y, m.info.origin.position.y)):
            k = (a - b) / 0.1
            self.assertLess(abs(k - round(k)), 0.05)

        text = [lg.msg for lg in logs if lg.name.lstrip("/") == "semantic_mapper"]
        names = sorted({lg.name for lg in logs})
        self.assertTrue(any("resampled" in t for t in text),
                        f"no resampling logged ({len(logs)} log lines from {names})")
        self.assertTrue(any("loop closure" in t for t in text), "no loop closure logged")
        self.assertFalse([t for t in text if "frame failed" in t], "frames failed with errors")


if __name__ == "__main__":
    rostest.rosrun("segue", "slam_standin_explore", SlamStandIn)
