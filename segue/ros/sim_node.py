"""The headless simulator as a ROS node: sensors, odometry, tf, /clock, cmd_vel and move_base.

It owns simulated time: every cycle it steps the :class:`segue.sim.simulator.Simulator` by
``step_s``, publishes ``/clock`` (run everything else with ``use_sim_time``), tf and odometry, and
whatever sensor data fell due. It runs as fast as the CPU allows (or at most
``max_real_time_factor`` times real time). Topics are those of a Jackal with a VLP-16 and an
RGB-D camera; every one is a relative name (remap it):

* ``velodyne_points`` (PointCloud2, ``x y z intensity ring time`` like the Velodyne driver),
* ``camera/rgb/image_raw`` (rgb8), ``camera/rgb/camera_info``, ``camera/depth/image_raw``
  (32FC1 [m], NaN = no depth), ``camera/depth/camera_info``, ``camera/labels`` (16UC1, ADE20K
  index + 1, 0 = void),
* ``odometry/filtered`` (nav_msgs/Odometry), ``/tf`` (map -> odom -> base_link), ``/tf_static``
  (base_link -> velodyne, base_link -> camera_link -> camera_optical_frame), REP-105,
* subscribes ``cmd_vel`` (Twist; manual driving, and a real move_base's output) and, with
  ``serve_move_base``, ``map`` (the robot's own OccupancyGrid, which its move_base plans on),
* serves ``move_base`` (:class:`segue.ros.move_base_server.MoveBaseServer`).

docs/ros_api.md (section sim) lists every topic and parameter.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Tuple

import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from rospy.numpy_msg import numpy_msg
from sensor_msgs.msg import CameraInfo, Image, PointCloud2

from segue.config import check
from segue.frames import CameraFrame
from segue.grid import GridGeometry, OccupancyGrid
from segue.ros.conversions import (
    camera_info_to_msg,
    cloud_to_msg,
    image_to_msg,
    occupancy_from_msg,
    to_time,
    transform_stamped,
    yaw_quaternion_msg,
)
from segue.ros.move_base_server import MoveBaseServer
from segue.ros.params import exit_after_shutdown
from segue.sim.navigation_server import NavigationConfig, NavigationServer
from segue.sim.sensors import LidarMeasurement
from segue.sim.simulator import SimConfig, Simulator
from segue.sim.world import World

#: names accepted by ``~world`` besides a file path
SHARED_WORLD_NAMES = ("small_house", "bookstore")


@dataclass(frozen=True)
class SimNodeConfig:
    """Private parameters of the sim node (``~name``; nested configs are sub-namespaces)."""

    #: "embedded" (the package's apartment), "small_house" / "bookstore" (the shared worlds,
    #: under $SEGUE_SHARED_DIR/worlds), or the path of a Gazebo .world file
    world: str = "embedded"
    model_paths: Tuple[str, ...] = ()  #: extra Gazebo model folders (GAZEBO_MODEL_PATH's role)
    seed: int = 0  #: seeds the sensor noise
    step_s: float = 0.05  #: simulated time per cycle [s]: /clock, tf, odometry and control rate
    #: at most this many times real time; 0 = as fast as the CPU allows
    max_real_time_factor: float = 0.0
    cmd_vel_timeout_s: float = 0.5  #: a cmd_vel older than this (sim time) stops the robot [s]
    serve_move_base: bool = True  #: serve move_base (False: run a real move_base in front)
    publish_depth: bool = True  #: camera/depth/* (32FC1)
    publish_labels: bool = True  #: camera/labels (16UC1, ground truth)
    #: topics (resolved like the node's own) that must have a subscriber before time starts
    #: (the sim waits, /clock at 0, so that nothing is missed while nodes come up)
    wait_for_subscribers: Tuple[str, ...] = ()
    stats_period_s: float = 30.0  #: wall time between progress lines in the log [s]
    #: a std_msgs/Time topic on which the semantic mapper says which frame it has handled
    #: (``semantic_mapper/frame_done``): while it has a publisher, each camera frame waits
    #: until the one before was handled, so that the mapper never drops a frame as busy; "" = off
    wait_for_frame_done: str = ""
    #: the longest wait for one frame_done [s, wall]; then the frame goes out anyway (counted)
    frame_done_timeout_s: float = 5.0
    sim: SimConfig = field(default_factory=SimConfig)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)

    def __post_init__(self) -> None:
        check(self.step_s > 0, "step_s must be > 0")
        check(self.max_real_time_factor >= 0, "max_real_time_factor must be >= 0 (0 = no cap)")
        check(self.cmd_vel_timeout_s > 0, "cmd_vel_timeout_s must be > 0")
        check(self.stats_period_s > 0, "stats_period_s must be > 0")
        check(self.frame_done_timeout_s > 0, "frame_done_timeout_s must be > 0")
        check(isinstance(self.world, str) and self.world != "", "world must be a name or path")
        object.__setattr__(self, "model_paths", tuple(str(p) for p in self.model_paths))
        object.__setattr__(self, "wait_for_subscribers",
                           tuple(str(t) for t in self.wait_for_subscribers))


def resolve_world(world: str, model_paths: tuple[str, ...] = ()) -> World:
    """Load the world named by ``~world`` (see :class:`SimNodeConfig`)."""
    from segue.sim.world import load_world

    if world == "embedded":
        from segue.sim.embedded import embedded_world

        return embedded_world()
    if world in SHARED_WORLD_NAMES:
        from segue.paths import shared_worlds_dir

        path = shared_worlds_dir() / world / f"{world}.world"
    else:
        path = Path(world).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"world {world!r}: no file {path} (names: embedded, "
                                f"{', '.join(SHARED_WORLD_NAMES)}, or a .world path)")
    return load_world(path, list(model_paths) or None)


# ---------------------------------------------------------------------------------------------
# Messages of the simulator's outputs (the node publishes them; tests write them into bags)
# ---------------------------------------------------------------------------------------------


def static_tf_msgs(sim: Simulator) -> list:
    """TransformStamped of the sensor mounts (/tf_static)."""
    stamp = to_time(sim.time_s)
    return [transform_stamped(p, ch, T, stamp) for p, ch, T in sim.static_transforms()]


def dynamic_tf_msgs(sim: Simulator, stamp: rospy.Time) -> list:
    """TransformStamped map -> odom -> base_link (/tf)."""
    return [transform_stamped(p, ch, T, stamp) for p, ch, T in sim.dynamic_transforms()]


def odometry_msg(sim: Simulator, stamp: rospy.Time) -> Odometry:
    """nav_msgs/Odometry of base_link in odom (exact odometry: small covariances)."""
    o = sim.odometry()
    msg = Odometry()
    msg.header.frame_id = o.frame_id
    msg.header.stamp = stamp
    msg.child_frame_id = o.child_frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y = o.x, o.y
    msg.pose.pose.orientation = yaw_quaternion_msg(o.yaw)
    msg.twist.twist.linear.x, msg.twist.twist.angular.z = o.v_mps, o.w_radps
    cov = np.diag([1e-4, 1e-4, 1e6, 1e6, 1e6, 1e-4]).reshape(-1).tolist()  # x y z r p yaw
    msg.pose.covariance = cov
    msg.twist.covariance = cov
    return msg


def lidar_msg(m: LidarMeasurement) -> PointCloud2:
    """The VLP-16 revolution as the Velodyne driver's PointCloud2 (with ``ring``)."""
    s = m.scan
    return cloud_to_msg(s.points, s.frame_id, to_time(s.stamp_s), s.ring)


def camera_msgs(f: CameraFrame) -> dict[str, object]:
    """The camera frame's messages by role: ``rgb``, ``info``, ``depth``, ``labels``."""
    stamp = to_time(f.stamp_s)
    out = {"rgb": image_to_msg(f.rgb, "rgb8", f.frame_id, stamp),
           "info": camera_info_to_msg(f.camera, f.frame_id, stamp)}
    if f.depth_m is not None:
        out["depth"] = image_to_msg(f.depth_m.astype(np.float32), "32FC1", f.frame_id, stamp)
    if f.labels is not None:
        out["labels"] = image_to_msg(f.labels.astype(np.uint16), "16UC1", f.frame_id, stamp)
    return out


#: topic of each camera message role (relative names, as the node publishes them)
CAMERA_TOPICS = {"rgb": "camera/rgb/image_raw", "info": "camera/rgb/camera_info",
                 "depth": "camera/depth/image_raw", "depth_info": "camera/depth/camera_info",
                 "labels": "camera/labels"}
LIDAR_TOPIC = "velodyne_points"
ODOMETRY_TOPIC = "odometry/filtered"


class SimNode:
    """The sim node; :meth:`run` loops until shutdown (see the module docstring)."""

    def __init__(self, config: SimNodeConfig, world: World | None = None) -> None:
        self.config = c = config
        t0 = time.monotonic()
        self.world = world if world is not None else resolve_world(c.world, c.model_paths)
        self.sim = Simulator(self.world, c.sim, seed=c.seed)
        self.frames = c.sim.frames
        rospy.loginfo("sim: world %s (%d triangles) loaded in %.1f s; robot at (%.2f, %.2f, "
                      "%.2f)", c.world, len(self.world.triangles), time.monotonic() - t0,
                      *self.sim.robot_pose)
        self._lock = threading.Lock()
        self._cmd: tuple[float, float, float] | None = None  # (v, w, sim time received)
        self._map_msg = None
        self._map_grid: OccupancyGrid | None = None
        self._empty_grid = OccupancyGrid.unknown(GridGeometry(0, 0))
        self.counts = {"clouds": 0, "images": 0, "cmd_vel": 0, "maps": 0, "cycles": 0,
                       "frame_waits": 0, "frame_wait_timeouts": 0}
        self._frame_done = threading.Condition()
        self._frame_done_s = -np.inf  # stamp of the newest frame the mapper has handled
        self._last_frame_s: float | None = None  # stamp of the newest frame sent
        self._done_sub = None
        if c.wait_for_frame_done:
            from std_msgs.msg import Time as TimeMsg

            self._done_sub = rospy.Subscriber(c.wait_for_frame_done, TimeMsg,
                                              self._on_frame_done, queue_size=10)

        self._clock_pub = rospy.Publisher("/clock", Clock, queue_size=10)
        t = CAMERA_TOPICS
        self._cloud_pub = rospy.Publisher(LIDAR_TOPIC, PointCloud2, queue_size=2)
        self._rgb_pub = rospy.Publisher(t["rgb"], Image, queue_size=2)
        self._rgb_info_pub = rospy.Publisher(t["info"], CameraInfo, queue_size=2)
        self._depth_pub = self._depth_info_pub = self._labels_pub = None
        if c.publish_depth:
            self._depth_pub = rospy.Publisher(t["depth"], Image, queue_size=2)
            self._depth_info_pub = rospy.Publisher(t["depth_info"], CameraInfo, queue_size=2)
        if c.publish_labels:
            self._labels_pub = rospy.Publisher(t["labels"], Image, queue_size=2)
        self._odom_pub = rospy.Publisher(ODOMETRY_TOPIC, Odometry, queue_size=5)
        self._tf = tf2_ros.TransformBroadcaster()
        self._tf_static = tf2_ros.StaticTransformBroadcaster()
        self._cmd_sub = rospy.Subscriber("cmd_vel", Twist, self._on_cmd_vel, queue_size=1)
        self.nav: NavigationServer | None = None
        self.move_base: MoveBaseServer | None = None
        if c.serve_move_base:
            self.nav = NavigationServer(c.navigation)
            self.move_base = MoveBaseServer(self.nav, self._resolve_frame, self.frames.map)
            # goals in frames the sim does not publish (an external SLAM's map above the sim's
            # own, e.g. the SLAM stand-in test's map -> sim_map) are resolved through tf
            self._tf_buffer = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
            self._tf_listener = tf2_ros.TransformListener(self._tf_buffer)
            self._map_sub = rospy.Subscriber("map", numpy_msg(OccupancyGridMsg), self._on_map,
                                             queue_size=1, buff_size=2 ** 24)
        self._wait_topics = self._topics_to_wait_for()
        self._publish_static()

    def _topics_to_wait_for(self) -> list[str]:
        """``wait_for_subscribers``, resolved and checked at start (a bad name stops the node
        in :func:`main`'s error handling). Without ``serve_move_base`` the node publishes no
        ``move_base/*`` topic, so those names (config/sim.yaml waits for ``move_base/status``)
        are dropped with a log line: with a real move_base in front, wait for its inputs
        instead (``odometry/filtered``, as sim_explore.launch does)."""
        from rospy.impl.registration import get_topic_manager

        manager = get_topic_manager()
        out = []
        for name in self.config.wait_for_subscribers:
            topic = rospy.resolve_name(name)
            if manager.get_publisher_impl(topic) is not None:
                out.append(topic)
            elif self.move_base is None and "move_base/" in topic:
                rospy.loginfo("sim: serve_move_base is false: not waiting for a subscriber on "
                              "%s (a real move_base serves it)", topic)
            else:
                raise ValueError(f"wait_for_subscribers: {topic} is not published by this node")
        return out

    # -- callbacks ----------------------------------------------------------------------------
    def _on_cmd_vel(self, msg: Twist) -> None:
        with self._lock:
            self._cmd = (float(msg.linear.x), float(msg.angular.z), self.sim.time_s)
            self.counts["cmd_vel"] += 1

    def _on_frame_done(self, msg) -> None:
        with self._frame_done:
            self._frame_done_s = max(self._frame_done_s, msg.data.to_sec())
            self._frame_done.notify_all()

    def _wait_for_frame_done(self) -> None:
        """Hold the next camera frame until the mapper has handled the last one sent (only
        while ``wait_for_frame_done`` has a publisher; at most ``frame_done_timeout_s``)."""
        if (self._done_sub is None or self._last_frame_s is None
                or self._done_sub.get_num_connections() == 0):
            return
        want = self._last_frame_s - 1e-6
        deadline = time.monotonic() + self.config.frame_done_timeout_s
        with self._frame_done:
            if self._frame_done_s >= want:
                return
            self.counts["frame_waits"] += 1
            while self._frame_done_s < want and not rospy.is_shutdown():
                left = deadline - time.monotonic()
                if left <= 0:
                    self.counts["frame_wait_timeouts"] += 1
                    rospy.logwarn_throttle(
                        10.0, f"sim: no frame_done for the frame at {self._last_frame_s:.2f} s "
                        f"within {self.config.frame_done_timeout_s:.1f} s; sending the next one")
                    return
                self._frame_done.wait(min(left, 0.1))

    def _on_map(self, msg) -> None:
        with self._lock:
            self._map_msg = msg
            self.counts["maps"] += 1

    def _resolve_frame(self, frame: str) -> np.ndarray | None:
        f = self.frames
        if frame == f.map:
            return np.eye(4)
        if frame == f.odom:
            return self.sim.T_map_odom
        if frame == f.base_link:
            return self.sim.T_map_base
        try:
            t = self._tf_buffer.lookup_transform(f.map, frame, rospy.Time(0))
        except tf2_ros.TransformException:
            return None
        from segue.ros.conversions import transform_to_T

        return transform_to_T(t.transform)

    def _occupancy(self) -> OccupancyGrid:
        """The latest map as an OccupancyGrid (converted once per message)."""
        with self._lock:
            msg, self._map_msg = self._map_msg, None
        if msg is not None:
            try:
                self._map_grid = occupancy_from_msg(msg)
            except ValueError as exc:
                rospy.logwarn_throttle(10.0, f"sim: map message dropped: {exc}")
        return self._map_grid if self._map_grid is not None else self._empty_grid

    # -- publishing ---------------------------------------------------------------------------
    def _publish_static(self) -> None:
        self._tf_static.sendTransform(static_tf_msgs(self.sim))

    def _publish_state(self, stamp: rospy.Time) -> None:
        self._clock_pub.publish(Clock(clock=stamp))
        self._tf.sendTransform(dynamic_tf_msgs(self.sim, stamp))
        self._odom_pub.publish(odometry_msg(self.sim, stamp))

    def _publish_lidar(self, m: LidarMeasurement) -> None:
        if self._cloud_pub.get_num_connections() == 0:
            return
        self._cloud_pub.publish(lidar_msg(m))
        self.counts["clouds"] += 1

    def _publish_camera(self, f: CameraFrame) -> None:
        self._wait_for_frame_done()
        self._last_frame_s = f.stamp_s
        if not self.config.publish_depth:
            f.depth_m = None
        if not self.config.publish_labels:
            f.labels = None
        msgs = camera_msgs(f)
        if self._rgb_pub.get_num_connections():
            self._rgb_pub.publish(msgs["rgb"])
        self._rgb_info_pub.publish(msgs["info"])
        if "depth" in msgs and self._depth_pub is not None and self._depth_info_pub is not None:
            if self._depth_pub.get_num_connections():
                self._depth_pub.publish(msgs["depth"])
            self._depth_info_pub.publish(msgs["info"])
        if "labels" in msgs and self._labels_pub is not None and \
                self._labels_pub.get_num_connections():
            self._labels_pub.publish(msgs["labels"])
        self.counts["images"] += 1

    # -- the loop -----------------------------------------------------------------------------
    def _control(self) -> None:
        """Pick this cycle's command: recent cmd_vel (manual or a real move_base) wins over the
        built-in move_base (like twist_mux's priority for teleop); nothing recent = stop."""
        with self._lock:
            cmd = self._cmd
        now = self.sim.time_s
        manual = cmd is not None and now - cmd[2] <= self.config.cmd_vel_timeout_s
        v = w = 0.0
        if self.move_base is not None and self.nav is not None:  # made together
            self.move_base.process_requests()
            if self.nav.active:
                v, w = self.nav.step(self.config.step_s, self.sim.robot_pose, self._occupancy())
        if manual and cmd is not None:
            v, w = cmd[0], cmd[1]
        self.sim.set_cmd_vel(v, w)

    def step(self) -> None:
        """One cycle: control, physics, /clock + tf + odometry, the sensors that fell due."""
        self._control()
        self.sim.step(self.config.step_s)
        stamp = to_time(self.sim.time_s)
        self._publish_state(stamp)
        if self.move_base is not None:
            self.move_base.update(self.sim.robot_pose, stamp)
        for m in self.sim.poll_sensors():
            if isinstance(m, LidarMeasurement):
                self._publish_lidar(m)
            else:
                self._publish_camera(m)
        self.counts["cycles"] += 1

    def _wait_for_subscribers(self) -> None:
        """Hold time at 0 until each of ``wait_for_subscribers`` (topics this node publishes,
        e.g. ``velodyne_points``, ``move_base/status``) has a subscriber."""
        from rospy.impl.registration import get_topic_manager

        manager = get_topic_manager()
        impls = {t: manager.get_publisher_impl(t) for t in self._wait_topics}
        if not impls:
            return
        last_log = time.monotonic()
        while not rospy.is_shutdown():
            missing = [t for t, impl in impls.items() if impl.get_num_connections() == 0]
            if not missing:
                break
            if time.monotonic() - last_log > 10.0:
                rospy.loginfo("sim: time starts once these topics have subscribers: %s",
                              ", ".join(missing))
                last_log = time.monotonic()
            time.sleep(0.05)

    def run(self) -> None:
        """Step until shutdown, paced by ``max_real_time_factor`` (0 = flat out)."""
        c = self.config
        self._wait_for_subscribers()
        wall0 = time.monotonic()
        sim0 = self.sim.time_s
        last_stats = wall0
        stats_sim = sim0
        rospy.loginfo("sim: running (step %.3f s, real-time cap %s)", c.step_s,
                      f"{c.max_real_time_factor:g}x" if c.max_real_time_factor else "none")
        while not rospy.is_shutdown():
            self.step()
            now = time.monotonic()
            if c.max_real_time_factor > 0:
                ahead = (self.sim.time_s - sim0) / c.max_real_time_factor - (now - wall0)
                if ahead > 0:
                    time.sleep(ahead)
                    now = time.monotonic()
            if now - last_stats >= c.stats_period_s:
                rtf = (self.sim.time_s - stats_sim) / max(now - last_stats, 1e-9)
                x, y, yaw = self.sim.robot_pose
                nav = self.move_base
                rospy.loginfo(
                    "sim: t=%.1f s, %.1fx real time; robot (%.2f, %.2f, %.2f); %d clouds, %d "
                    "images sent; move_base goals: %d received, %d succeeded, %d aborted, %d "
                    "preempted; %d frames waited for the mapper (%d timed out)",
                    self.sim.time_s, rtf, x, y, yaw, self.counts["clouds"],
                    self.counts["images"], nav.goals_received if nav else 0,
                    nav.goals_succeeded if nav else 0, nav.goals_aborted if nav else 0,
                    nav.goals_preempted if nav else 0, self.counts["frame_waits"],
                    self.counts["frame_wait_timeouts"])
                last_stats, stats_sim = now, self.sim.time_s


def main() -> None:
    """Entry point of ``scripts/sim``."""
    from segue.ros.params import load_private_config

    rospy.init_node("sim")
    try:
        config = load_private_config(SimNodeConfig)
        node = SimNode(config)
    except (ValueError, FileNotFoundError) as exc:
        rospy.logfatal(f"sim: {exc}")
        raise SystemExit(1) from exc
    try:
        node.run()
    except (ValueError, RuntimeError) as exc:
        rospy.logfatal(f"sim: {exc}")
        raise SystemExit(1) from exc
    exit_after_shutdown()
