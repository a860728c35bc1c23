"""Record the simulator's topics into a rosbag without a running ROS graph.

The same messages as the sim node publishes (the builders of :mod:`segue.ros.sim_node`), on the
same topics, stamped with simulated time, while the robot follows a list of velocity commands:
what ``record.launch`` records from a running ``sim_explore.launch``, in a few seconds and
deterministically. Tests replay such a bag through ``replay.launch``.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import rosbag
import rospy
from tf2_msgs.msg import TFMessage

from segue.ros.conversions import to_time
from segue.ros.sim_node import (
    CAMERA_TOPICS,
    LIDAR_TOPIC,
    ODOMETRY_TOPIC,
    camera_msgs,
    dynamic_tf_msgs,
    lidar_msg,
    odometry_msg,
    static_tf_msgs,
)
from segue.sim.sensors import LidarMeasurement
from segue.sim.simulator import SimConfig, Simulator
from segue.sim.world import World


@dataclass
class BagInfo:
    """What :func:`record_sim_bag` wrote."""

    path: Path
    duration_s: float
    clouds: int
    frames: int
    end_pose: tuple[float, float, float]


def _as_recorded(role: str, msg, image_transport: str, depth_transport: str,
                 jpeg_quality: int):
    """(topic, message) of one camera message as a robot bag holds it: the colour image on
    ``<topic>/compressed`` (JPEG or PNG, image_transport's format strings) and the depth on
    ``<topic>/compressedDepth`` (32FC1 PNG) when asked, else raw."""
    from segue.ros.conversions import (
        compressed_depth_to_msg,
        compressed_image_to_msg,
        depth_from_msg,
        image_from_msg,
    )

    topic = "/" + CAMERA_TOPICS[role]
    h = msg.header
    if role == "rgb" and image_transport != "raw":
        fmt = {"compressed": "jpeg", "compressed_png": "png"}[image_transport]
        return (topic + "/compressed",
                compressed_image_to_msg(image_from_msg(msg), msg.encoding, h.frame_id, h.stamp,
                                        fmt=fmt, jpeg_quality=jpeg_quality))
    if role == "depth" and depth_transport == "compressedDepth":
        return (topic + "/compressedDepth",
                compressed_depth_to_msg(depth_from_msg(msg), h.frame_id, h.stamp))
    return topic, msg


def record_sim_bag(path: str | Path, world: World, commands: Sequence[tuple[float, float, float]],
                   config: SimConfig | None = None, seed: int = 0, step_s: float = 0.05,
                   compression: str = "lz4", image_transport: str = "raw",
                   depth_transport: str = "raw", labels: bool = True,
                   jpeg_quality: int = 90) -> BagInfo:
    """Drive the simulated robot through ``commands`` (duration [s], v [m/s], w [rad/s]) and write
    /tf, /tf_static (latched), the cloud, the camera topics and odometry into ``path``.

    As a robot's bag (record.launch with the ZED 2i): ``image_transport`` "compressed" (JPEG) or
    "compressed_png" writes the colour image as CompressedImage on ``.../image_raw/compressed``,
    ``depth_transport`` "compressedDepth" the depth on ``.../compressedDepth``, and
    ``labels=False`` leaves out the ground-truth label image."""
    if image_transport not in ("raw", "compressed", "compressed_png"):
        raise ValueError(f"image_transport: raw, compressed or compressed_png, not "
                         f"{image_transport!r}")
    if depth_transport not in ("raw", "compressedDepth"):
        raise ValueError(f"depth_transport: raw or compressedDepth, not {depth_transport!r}")
    sim = Simulator(world, config or SimConfig(), seed=seed)
    path = Path(path)
    clouds = frames = 0
    with rosbag.Bag(str(path), "w", compression=compression) as bag:
        t0 = rospy.Time(0, 1000)  # a bag's record times must be > 0
        static = TFMessage(static_tf_msgs(sim))
        latched = {"topic": "/tf_static", "type": static._type, "md5sum": static._md5sum,
                   "message_definition": static._full_text, "latching": "1",
                   "callerid": "/sim"}
        bag.write("/tf_static", static, t0, connection_header=latched)
        for duration, v, w in commands:
            n = max(1, int(round(duration / step_s)))
            for _ in range(n):
                sim.set_cmd_vel(v, w)
                sim.step(step_s)
                stamp = to_time(sim.time_s)
                bag.write("/tf", TFMessage(dynamic_tf_msgs(sim, stamp)), stamp)
                bag.write("/" + ODOMETRY_TOPIC, odometry_msg(sim, stamp), stamp)
                for m in sim.poll_sensors():
                    if isinstance(m, LidarMeasurement):
                        bag.write("/" + LIDAR_TOPIC, lidar_msg(m), stamp)
                        clouds += 1
                    else:
                        for role, msg in camera_msgs(m).items():
                            if role == "labels" and not labels:
                                continue
                            topic, out = _as_recorded(role, msg, image_transport,
                                                      depth_transport, jpeg_quality)
                            bag.write(topic, out, stamp)
                        frames += 1
    return BagInfo(path, sim.time_s, clouds, frames, sim.robot_pose)
