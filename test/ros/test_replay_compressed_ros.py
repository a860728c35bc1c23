#!/usr/bin/python3
"""rostest of replay_compressed.test: the ZED 2i as it is recorded on the robot.

The same scripted 16 s drive through the embedded apartment is recorded twice (segue.ros.sim_bag;
the simulator is deterministic): bag A as the simulator records it (raw images, depth, ground-truth
labels), bag B as a robot records the ZED 2i (record.launch image_transport:=compressed
depth_transport:=compressedDepth labels_topic:=""): JPEG CompressedImage on
``camera/rgb/image_raw/compressed``, the depth as 32FC1 compressedDepth PNG, no label topic.

A is replayed through ``replay.launch`` with the simulated extractor, B with ``extractor:=dinov2``
(ViT-S/14 with random weights saved in the official layout, ``dinov2_input_size:=126``, so
180x320 frames become 126x224: 9 x 16 patches) and ``image_transport:=compressed``, at 0.15 x
real time so that the CPU forward mostly keeps up. Both project the same LiDAR points into the same
camera, so the map's coverage (known cells with a feature) depends on the geometry, not on the
features. Stated tolerance: |coverage(B) - coverage(A)| <= 0.05, and at least half of B's frames
fused (the rest are dropped while the extractor is busy, and counted).
"""
import json
import shutil
import tempfile
import unittest
from pathlib import Path

import rospy
import rostest
import torch
from ros_test_helpers import REPLAY_DRIVE, replay, replay_sim_config

from segue.perception import dinov2 as d2
from segue.perception.heads import make_bn_conv_head, save_head_checkpoint
from segue.ros.sim_bag import record_sim_bag
from segue.sim.embedded import embedded_world

COVERAGE_TOLERANCE = 0.05
MIN_FUSED_FRACTION = 0.5
INPUT_SIZE_PX = 126


class ReplayCompressedDinov2(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("replay_compressed_test", anonymous=True)
        cls.tmp = Path(tempfile.mkdtemp(prefix="segue_replay_zed_"))
        config = replay_sim_config()
        cls.raw = record_sim_bag(cls.tmp / "raw.bag", embedded_world(), REPLAY_DRIVE, config)
        cls.zed = record_sim_bag(cls.tmp / "zed.bag", embedded_world(), REPLAY_DRIVE, config,
                                 image_transport="compressed", depth_transport="compressedDepth",
                                 labels=False)
        torch.manual_seed(0)
        cls.weights = d2.save_backbone(d2.build_model("vits14"),
                                       cls.tmp / "dinov2_vits14_pretrain.pth")
        cls.head = save_head_checkpoint(make_bn_conv_head(384),
                                        cls.tmp / "dinov2_vits14_ade20k_linear_head.pth")

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_bag_is_what_a_robot_records(self):
        import rosbag

        with rosbag.Bag(str(self.zed.path)) as bag:
            topics = bag.get_type_and_topic_info().topics
        self.assertEqual(topics["/camera/rgb/image_raw/compressed"].msg_type,
                         "sensor_msgs/CompressedImage")
        self.assertEqual(topics["/camera/depth/image_raw/compressedDepth"].msg_type,
                         "sensor_msgs/CompressedImage")
        self.assertNotIn("/camera/labels", topics)
        self.assertNotIn("/camera/rgb/image_raw", topics)

    def test_dinov2_replay_of_compressed_bag_matches_simulated_geometry(self):
        out_a, out_b = self.tmp / "map_simulated", self.tmp / "map_dinov2"
        log_a = replay(self.raw.path, out_a, timeout_s=420)
        log_b = replay(self.zed.path, out_b, "extractor:=dinov2", f"dinov2_weights:={self.weights}",
                       f"dinov2_head:={self.head}", f"dinov2_input_size:={INPUT_SIZE_PX}",
                       "dinov2_weights_sha256:=" + d2.file_sha256(self.weights),
                       "image_transport:=compressed", "depth_transport:=compressedDepth",
                       "rate:=0.15", "delay_s:=25", timeout_s=420)
        for out, log in ((out_a, log_a), (out_b, log_b)):
            for name in ("semantic_map.npz", "semantic_map_occupancy.yaml", "map_metrics.json"):
                self.assertTrue((out / name).is_file(), f"{out / name} not written:\n{log}")
        meta = json.loads((out_b / "semantic_map.json").read_text())
        self.assertEqual(meta.get("extractor_name", meta.get("extractor")), "dinov2")
        # the node's own coverage on its final grid (test_replay_ros checks it against
        # segue.mapping.metrics.coverage of the saved files)
        m_a = json.loads((out_a / "map_metrics.json").read_text())
        m_b = json.loads((out_b / "map_metrics.json").read_text())
        cov = {"simulated": m_a["coverage"], "dinov2": m_b["coverage"]}
        print(f"replay_compressed: coverage dinov2 (JPEG bag, {INPUT_SIZE_PX} px) "
              f"{cov['dinov2']:.4f}, simulated (raw bag) {cov['simulated']:.4f}; dinov2 frames "
              f"fused {m_b['frames_fused']}, dropped {m_b['frames_dropped']} of "
              f"{self.zed.frames}", flush=True)
        self.assertGreater(cov["simulated"], 0.2)
        self.assertLessEqual(abs(cov["dinov2"] - cov["simulated"]), COVERAGE_TOLERANCE)
        self.assertGreaterEqual(m_b["frames_fused"], MIN_FUSED_FRACTION * self.zed.frames)
        # only sets that came before the first occupancy grid may fail (counted as such)
        self.assertLessEqual(set(m_b["failed_by"]), {"no map yet"}, m_b["failed_by"])
        self.assertLessEqual(m_b["frames_failed"], 3, m_b["failed_by"])


if __name__ == "__main__":
    rostest.rosrun("segue", "replay_compressed_dinov2", ReplayCompressedDinov2)
