#!/usr/bin/python3
"""rostest of load.test: the shortened load benchmark (bench/bench_load.py) with assertions.

For SIM_DURATION_S of simulated time the monitor of bench_load samples every node process's
resident memory and the lag of the semantic mapper's and the occupancy grid's outputs. Checks:
no node's memory grows by more than MAX_GROWTH_MIB over the second half of the run, neither lag's
p95 grows by more than MAX_LAG_GROWTH_S from the first half to the second (a queue that grows
makes its output ever older), the mapper fused frames and counted every set it received. The
drop rate ("busy") is printed, not asserted: it depends on the machine's load.
"""
import json
import sys
import time
import unittest
from pathlib import Path

import rospy
import rostest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
from bench_load import LoadMonitor, check  # noqa: E402

SIM_DURATION_S = 90.0
WALL_LIMIT_S = 300.0
MAX_GROWTH_MIB = 64.0
MAX_LAG_GROWTH_S = 2.0


class LoadShort(unittest.TestCase):
    def test_memory_levels_off_and_no_queue_grows(self):
        rospy.init_node("load_monitor")
        deadline = time.monotonic() + 120.0
        while rospy.get_time() <= 0 and time.monotonic() < deadline:  # /clock starts late
            time.sleep(0.2)
        self.assertGreater(rospy.get_time(), 0, "the simulator never started its clock")
        summary = LoadMonitor(sample_period_s=1.0).run(SIM_DURATION_S, WALL_LIMIT_S)
        print(json.dumps(summary, indent=2), flush=True)
        self.assertTrue(summary["reached_duration"],
                        f"only {summary['sim_duration_s']:.0f} s of sim time in {WALL_LIMIT_S} s")
        problems = check(summary, MAX_GROWTH_MIB, MAX_LAG_GROWTH_S)
        self.assertEqual(problems, [])
        names = " ".join(summary["nodes"])
        for node in ("/sim", "/semantic_mapper", "/segue_manager", "/explorer"):
            self.assertIn(node, names)
        m = summary["semantic_mapper"]
        self.assertGreater(m["frames_fused"], 0)
        self.assertLessEqual(m["frames_fused"] + m["frames_dropped_busy"] + m["frames_failed"],
                             m["frames_received"] + 1)  # the set in progress
        self.assertGreater(m["processing_ms"]["n"], 10)
        print(f"load_short: drop rate (busy) {100 * m['drop_rate']:.1f} % of "
              f"{m['frames_received']} sets; processing p50 {m['processing_ms']['p50']:.0f} ms, "
              f"p95 {m['processing_ms']['p95']:.0f} ms", flush=True)


if __name__ == "__main__":
    rostest.rosrun("segue", "load_short", LoadShort)
