#!/usr/bin/python3
"""rostest of paper_config.test: the ROS graph of sim_explore.launch runs the configuration that
``segue.episode`` runs in process (world embedded, SeGuE US, seed 0).

The ROS side is read where the nodes read it: the parameter server, through the nodes' own
Config loaders (SimNodeConfig, ExplorerNodeConfig with its strategy parameters, the occupancy
mapper's and pose scorer's parameters over the C++ defaults), and the camera_info the simulator
publishes. Both sides go through ``segue.episode.effective_config`` and must be equal. While the
run goes on, the semantic mapper must fuse frames and drop none as busy (the simulator waits for
its ``~frame_done``).
"""
import dataclasses
import math
import time
import unittest

import rospy
import rostest
from sensor_msgs.msg import CameraInfo

from segue.msg import MapMetrics

METHOD = "segue-us"


def ros_effective_config() -> dict:
    from segue.core import OccupancyMapperConfig, PoseScorerConfig
    from segue.episode import EpisodeConfig, effective_config
    from segue.ros.explorer_node import ExplorerNodeConfig
    from segue.ros.params import load_config
    from segue.ros.sim_node import SimNodeConfig

    sim = load_config(SimNodeConfig, rospy.get_param("/sim"), "/sim")
    explorer = load_config(ExplorerNodeConfig, rospy.get_param("/explorer"), "/explorer")
    occ_params = rospy.get_param("/occupancy_mapper")
    names = {f.name for f in dataclasses.fields(OccupancyMapperConfig)}
    occ = OccupancyMapperConfig(**{k: v for k, v in occ_params.items() if k in names})
    projection = rospy.get_param("/semantic_mapper/projection_source")
    cfg = EpisodeConfig(sim=sim.sim, navigation=sim.navigation, occupancy=occ,
                        projection=projection, strategy_params=explorer.strategy_params())
    out = effective_config(cfg, explorer.method)
    scorer = rospy.get_param("/pose_scorer")
    out["pose_scorer/hfov_rad"] = scorer["hfov_rad"]
    out["pose_scorer/max_range_m"] = scorer["max_range_m"]
    out["pose_scorer/min_visible_cells"] = scorer.get("min_visible_cells",
                                                      PoseScorerConfig().min_visible_cells)
    return out


class PaperConfig(unittest.TestCase):
    def test_same_configuration_and_no_busy_drops(self):
        from segue.episode import EpisodeConfig, effective_config

        rospy.init_node("paper_config_test")
        infos, metrics = [], []
        rospy.Subscriber("camera/rgb/camera_info", CameraInfo, infos.append, queue_size=2)
        rospy.Subscriber("semantic_mapper/metrics", MapMetrics, metrics.append, queue_size=20)
        deadline = time.monotonic() + 150.0
        while time.monotonic() < deadline and not rospy.is_shutdown():
            if infos and metrics and metrics[-1].frames_fused >= 40:
                break
            time.sleep(0.2)
        self.assertTrue(infos, "no camera_info")
        self.assertTrue(metrics and metrics[-1].frames_fused >= 40,
                        f"the semantic mapper fused too few frames: {metrics[-1:]}")

        want = effective_config(EpisodeConfig(), METHOD)
        want["pose_scorer/hfov_rad"] = want["view/hfov_rad"]
        want["pose_scorer/max_range_m"] = want["view/max_range_m"]
        want["pose_scorer/min_visible_cells"] = want["min_visible_cells"]
        got = ros_effective_config()
        diff = {k: (want.get(k), got.get(k)) for k in set(want) | set(got)
                if not _same(want.get(k), got.get(k))}
        self.assertEqual(diff, {}, "in process vs ROS: (episode, ros)")
        # the camera the simulator publishes is the one configured
        info = infos[-1]
        hfov = math.degrees(2 * math.atan2(info.width / 2.0, info.K[0]))
        self.assertAlmostEqual(hfov, want["camera/hfov_deg"], places=3)
        self.assertEqual((info.width, info.height), (want["camera/width"],
                                                     want["camera/height"]))
        # every frame the mapper got was fused or failed for a reason; none dropped as busy
        m = metrics[-1]
        self.assertEqual(m.frames_dropped, 0, f"{m.frames_dropped} of {m.frames_received} "
                                              "frames dropped as busy")


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, (int, float)):
        return (math.isinf(a) and math.isinf(b) and (a > 0) == (b > 0)) or \
            abs(a - float(b)) <= 1e-9 * max(1.0, abs(a))
    return a == b


if __name__ == "__main__":
    rostest.rosrun("segue", "paper_config", PaperConfig)
