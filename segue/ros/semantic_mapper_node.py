"""The semantic mapper node: camera + LiDAR -> patch features -> the semantic map -> score grid.

Inputs, synchronised by ``message_filters.ApproximateTimeSynchronizer``: the camera image
(``camera/rgb/image_raw``), its ``camera/rgb/camera_info``, the LiDAR cloud
(``velodyne_points``), and, when the extractor needs them (``simulated``), the depth image
(``camera/depth/image_raw``, 32FC1 [m] or 16UC1 [mm]) and the ground-truth label image
(``camera/labels``). With ``image_transport: compressed`` the image is a CompressedImage (JPEG or
PNG) on ``<image topic>/compressed``, with ``depth_transport: compressedDepth`` the depth on
``<depth topic>/compressedDepth``, as image_transport names them (the ZED 2i wrapper publishes
both; bags are usually recorded so). Poses come from tf2 (``map_frame`` <- camera frame at the
image's stamp, ``map_frame`` <- cloud frame at the cloud's stamp), the grid from ``map`` (the
occupancy mapper's OccupancyGrid: the semantic map is kept aligned with it, growing as it grows).

Per set: the chosen extractor (``segue.perception``) gives patch features, the LiDAR points (or
the depth pixels, ``projection_source: depth``) are projected into them
(``segue.mapping.projection``) and fused into the :class:`segue.mapping.SemanticMap`. Then it
publishes ``score_grid`` (segue/ScoreGrid), ``class_map`` (segue/ClassMap) and ``~metrics``
(segue/MapMetrics), and, only while someone subscribes, ``~entropy_map`` (OccupancyGrid, the
normalised entropy in percent: rviz's costmap colours make it a heatmap) and ``~class_markers``
(MarkerArray, cells in the ADE20K palette).

The callback queue is never blocked: the synchroniser's callback only stores the newest set; a
worker thread processes one set at a time, and a set that arrives while the worker is busy
replaces the waiting one (counted as dropped). After each set (fused or not) the worker publishes
its image stamp on ``~frame_done`` (std_msgs/Time): the simulator waits for it before the next
frame (``sim`` parameter ``wait_for_frame_done``), so that no frame is dropped there. Services
``~save_map`` (segue/SaveMap) and ``~load_map`` (segue/LoadMap); a periodic checkpoint
(``checkpoint_period_s``) and a save on shutdown (``save_on_shutdown``, on SIGINT and SIGTERM
alike) write the same files.

Faults: the worker thread survives every exception (counted in ``failed_by`` under
``error: <type>`` and logged). A clock that jumps back (a bag loop, a sim restart) restarts the
checkpoint and publish periods instead of silencing them until the old time comes round again. A
checkpoint carries ``checkpoint.json`` (the launch's ``/run_id``, the stamp and the counters); a
mapper restarted in the same launch (respawn) resumes from it (``resume_checkpoint``), losing at
most one checkpoint period of fusion.
"""
from __future__ import annotations

import json
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import message_filters
import numpy as np
import rospy
import tf2_ros
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from rospy.numpy_msg import numpy_msg
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2
from std_msgs.msg import ColorRGBA
from std_msgs.msg import Time as TimeMsg
from visualization_msgs.msg import Marker, MarkerArray

from segue.config import ConfigError, check, from_dict
from segue.frames import CameraFrame
from segue.grid import OccupancyGrid
from segue.mapping import SemanticMap, SemanticMapConfig
from segue.mapping import metrics as map_metrics
from segue.mapping.projection import ProjectionConfig, project_depth, project_points
from segue.msg import ClassMap, MapMetrics, ScoreGrid
from segue.perception import EXTRACTORS
from segue.results import json_safe
from segue.ros.conversions import (
    SemanticGrids,
    camera_from_msg,
    check_image_size,
    class_map_to_msg,
    cloud_from_msg,
    depth_from_any,
    image_from_msg,
    occupancy_from_msg,
    rgb_from_any,
    score_grid_to_msg,
    transform_to_T,
)
from segue.srv import LoadMap, LoadMapResponse, SaveMap, SaveMapResponse
from segue.transforms import invert

#: image_transport names read for the colour and the depth image (the topic gets "/<name>")
IMAGE_TRANSPORTS = ("raw", "compressed")
DEPTH_TRANSPORTS = ("raw", "compressedDepth")
PROJECTION_SOURCES = ("lidar", "depth")
RESUME_MODES = ("never", "same_run", "always")
#: file stem of a saved map inside its directory
MAP_STEM = "semantic_map"
#: the checkpoint's own record (run id, stamp, counters) beside the map files
CHECKPOINT_META = "checkpoint.json"


@dataclass(frozen=True)
class SemanticMapperNodeConfig:
    """Private parameters of the semantic mapper node (``~name``; nested configs nest)."""

    extractor: str = "simulated"  #: "simulated" (needs labels + depth) or "dinov2"
    #: extractor parameters (SimulatedExtractorConfig / Dinov2Config fields), checked at start
    simulated: dict = field(default_factory=dict)
    dinov2: dict = field(default_factory=dict)
    #: "lidar" (project the LiDAR points, the paper's way) or "depth" (depth image pixels)
    projection_source: str = "lidar"
    projection: ProjectionConfig = field(default_factory=ProjectionConfig)
    map: SemanticMapConfig = field(default_factory=SemanticMapConfig)
    map_frame: str = "map"
    #: colour image transport, as image_transport names it: "raw" (sensor_msgs/Image) or
    #: "compressed" (CompressedImage, JPEG or PNG, on "<image topic>/compressed": the ZED 2i
    #: wrapper's rgb/image_rect_color/compressed, and what bags are usually recorded with)
    image_transport: str = "raw"
    #: depth image transport: "raw" (32FC1 [m] or 16UC1 [mm]) or "compressedDepth"
    #: (CompressedImage on "<depth topic>/compressedDepth", PNG)
    depth_transport: str = "raw"
    #: frame whose z is the height of a point (projection.max_height_m): the robot's ground
    #: frame (``base_footprint``), immune to a 3D SLAM's z drift; "" = absolute map z
    ground_frame: str = ""
    #: odometry frame: a jump of ``map_frame -> odom_frame`` between two fused sets past
    #: ``loop_closure_jump_m`` or ``loop_closure_jump_rad`` is logged as a loop closure (or a
    #: relocalisation); "" = not watched
    odom_frame: str = "odom"
    loop_closure_jump_m: float = 0.10  #: translation jump threshold [m]
    loop_closure_jump_rad: float = 0.05  #: yaw jump threshold [rad]
    sync_slop_s: float = 0.05  #: camera and cloud stamps may differ by this much [s]
    sync_queue_size: int = 10  #: messages per input kept for matching
    tf_timeout_s: float = 0.5  #: the worker waits this long for a transform [s, wall]
    tf_cache_s: float = 60.0  #: tf buffer length [s]; covers a lagging worker at sim speed
    publish_period_s: float = 0.0  #: at most one score grid per period (stamp time) [s]; 0 = all
    checkpoint_period_s: float = 0.0  #: save a checkpoint this often (stamp time) [s]; 0 = off
    checkpoint_dir: str = "segue_checkpoint"  #: relative paths are under ROS_HOME
    #: start from the checkpoint in ``checkpoint_dir`` (when ``load_map`` is empty): "same_run"
    #: only if it was written in this launch (its /run_id: a respawned mapper), "always", "never"
    resume_checkpoint: str = "same_run"
    save_on_shutdown: str = ""  #: directory the map is written to on shutdown; "" = none
    load_map: str = ""  #: a saved map to start from (its .npz or directory); "" = empty map
    stats_period_s: float = 30.0  #: wall time between progress lines in the log [s]
    #: relative map paths (services, checkpoint_dir, load_map, save_on_shutdown) may leave
    #: ROS_HOME through ".."; absolute paths are always taken as given
    allow_paths_outside_ros_home: bool = False

    def __post_init__(self) -> None:
        check(self.extractor in EXTRACTORS,
              f"extractor must be one of {EXTRACTORS.names()}, got {self.extractor!r}")
        check(self.projection_source in PROJECTION_SOURCES,
              f"projection_source must be one of {list(PROJECTION_SOURCES)}")
        check(bool(self.map_frame), "map_frame must not be empty")
        check(self.image_transport in IMAGE_TRANSPORTS,
              f"image_transport must be one of {list(IMAGE_TRANSPORTS)}, got "
              f"{self.image_transport!r}")
        check(self.depth_transport in DEPTH_TRANSPORTS,
              f"depth_transport must be one of {list(DEPTH_TRANSPORTS)}, got "
              f"{self.depth_transport!r}")
        check(self.sync_slop_s >= 0, "sync_slop_s must be >= 0")
        check(self.sync_queue_size >= 1, "sync_queue_size must be >= 1")
        check(self.tf_timeout_s >= 0, "tf_timeout_s must be >= 0")
        check(self.tf_cache_s > 0, "tf_cache_s must be > 0")
        check(self.publish_period_s >= 0, "publish_period_s must be >= 0")
        check(self.checkpoint_period_s >= 0, "checkpoint_period_s must be >= 0")
        check(self.resume_checkpoint in RESUME_MODES,
              f"resume_checkpoint must be one of {list(RESUME_MODES)}")
        check(self.stats_period_s > 0, "stats_period_s must be > 0")
        check(self.loop_closure_jump_m > 0, "loop_closure_jump_m must be > 0")
        check(self.loop_closure_jump_rad > 0, "loop_closure_jump_rad must be > 0")
        for name in ("simulated", "dinov2"):
            check(isinstance(getattr(self, name), dict), f"{name} must be a mapping")

    @property
    def needs_ground_truth(self) -> bool:
        """The simulated extractor reads the label and depth images."""
        return self.extractor == "simulated"


def build_extractor(config: SemanticMapperNodeConfig):
    """The configured extractor (the simulated one's parameters are checked even when unused)."""
    from segue.perception import create_extractor
    from segue.perception.simulated import SimulatedExtractorConfig

    simulated = from_dict(SimulatedExtractorConfig, config.simulated, where="simulated")
    if config.extractor == "simulated":
        return create_extractor("simulated", simulated)
    # the parameters of extractor <name> are the node's field <name> (checked by the factory)
    return create_extractor(config.extractor, getattr(config, config.extractor, None))


def transport_topic(base: str, transport: str) -> str:
    """The topic of ``base`` over an image_transport: ``base`` resolved (remappings applied,
    as image_transport resolves the base name), then ``/<transport>`` unless raw."""
    resolved = rospy.resolve_name(base)
    return resolved if transport == "raw" else f"{resolved}/{transport}"


def resolve_dir(path: str, allow_outside: bool = False) -> Path:
    """``path`` as given if absolute, else under ROS_HOME (~/.ros), like roslaunch's cwd.

    A relative path is resolved (``..``, symbolic links) and must stay inside ROS_HOME unless
    ``allow_outside``: ValueError naming both otherwise (``../../etc`` from a service call)."""
    p = Path(path).expanduser()
    if p.is_absolute():
        return p
    home = Path(os.environ.get("ROS_HOME", str(Path.home() / ".ros")))
    full = home / p
    if allow_outside:
        return full
    real_home, real = home.resolve(), full.resolve()
    if real != real_home and real_home not in real.parents:
        raise ValueError(f"relative path {path!r} resolves to {real}, outside ROS_HOME "
                         f"({real_home}); give an absolute path, or set "
                         f"allow_paths_outside_ros_home")
    return real


@dataclass
class _Counters:
    received: int = 0
    fused: int = 0
    dropped: int = 0
    failed: int = 0
    failed_by: dict = field(default_factory=dict)
    points_fused: int = 0
    last_processing_s: float = float("nan")
    map_resamples: int = 0  #: grids off the semantic map's lattice (resampled onto them)
    loop_closures: int = 0  #: jumps of map -> odom past the thresholds

    def fail(self, why: str) -> None:
        self.failed += 1
        self.failed_by[why] = self.failed_by.get(why, 0) + 1


class SemanticMapperNode:
    """See the module docstring. ``extractor`` may be given (tests); else it is built."""

    def __init__(self, config: SemanticMapperNodeConfig, extractor=None, run_id: str | None = None
                 ) -> None:
        self.config = c = config
        #: the launch's id (roslaunch sets /run_id); checkpoints carry it
        self.run_id = run_id if run_id is not None else str(rospy.get_param("/run_id", ""))
        self.extractor = extractor if extractor is not None else build_extractor(c)
        self.head = self.extractor.head
        self.smap: SemanticMap | None = None
        self.occupancy: OccupancyGrid | None = None
        self.counters = _Counters()
        self._map_lock = threading.Lock()  # the semantic map and the occupancy grid
        self._cond = threading.Condition()
        self._pending: tuple[Any, ...] | None = None  #: the latest synchronised set
        self._stop = False
        self._last_publish_s = -np.inf
        self._last_checkpoint_s: float | None = None
        self._checkpoint_busy = threading.Lock()  # one checkpoint write at a time
        self._last_fused_s = float("nan")  # stamp of the newest fused set
        self.checkpoints_written = 0
        self.resumed_from: Path | None = None
        self._last_stats = time.monotonic()
        self._occ_msg = None
        self._T_map_odom: np.ndarray | None = None  # the last fused set's map -> odom

        self.tf = tf2_ros.Buffer(cache_time=rospy.Duration(c.tf_cache_s))
        self._tf_listener = tf2_ros.TransformListener(self.tf)
        self._score_pub = rospy.Publisher("score_grid", ScoreGrid, queue_size=1, latch=True)
        self._class_pub = rospy.Publisher("class_map", ClassMap, queue_size=1, latch=True)
        self._metrics_pub = rospy.Publisher("~metrics", MapMetrics, queue_size=5, latch=True)
        self._entropy_pub = rospy.Publisher("~entropy_map", OccupancyGridMsg, queue_size=1,
                                            latch=True)
        self._markers_pub = rospy.Publisher("~class_markers", MarkerArray, queue_size=1)
        self._done_pub = rospy.Publisher("~frame_done", TimeMsg, queue_size=5)
        self._map_sub = rospy.Subscriber("map", numpy_msg(OccupancyGridMsg), self._on_map,
                                         queue_size=1, buff_size=2 ** 24)
        big = 2 ** 24
        inputs = [("image", transport_topic("camera/rgb/image_raw", c.image_transport),
                   CompressedImage if c.image_transport == "compressed" else Image),
                  ("info", "camera/rgb/camera_info", CameraInfo)]
        if c.projection_source == "lidar":
            inputs.append(("cloud", "velodyne_points", PointCloud2))
        if c.needs_ground_truth or c.projection_source == "depth":
            inputs.append(("depth", transport_topic("camera/depth/image_raw", c.depth_transport),
                           CompressedImage if c.depth_transport != "raw" else Image))
        if c.needs_ground_truth:
            inputs.append(("labels", "camera/labels", Image))
        subs = [message_filters.Subscriber(topic, cls, buff_size=big)
                for _, topic, cls in inputs]
        self._input_keys = [key for key, _, _ in inputs]
        self._input_names = [rospy.resolve_name(topic) for _, topic, _ in inputs]
        self._sync = message_filters.ApproximateTimeSynchronizer(subs, c.sync_queue_size,
                                                                 c.sync_slop_s)
        self._sync.registerCallback(self._on_set)
        self._save_srv = rospy.Service("~save_map", SaveMap, self._on_save)
        self._load_srv = rospy.Service("~load_map", LoadMap, self._on_load)
        if c.load_map:
            self._load(c.load_map)
        elif c.resume_checkpoint != "never":
            self._resume()
        if c.save_on_shutdown or c.checkpoint_period_s > 0:
            rospy.on_shutdown(self._save_at_shutdown)
        self._worker = threading.Thread(target=self._work, name="semantic_mapper", daemon=True)
        self._worker.start()
        rospy.loginfo("semantic_mapper: extractor %s (%d-dim features, head %s), projection "
                      "from %s; inputs %s", c.extractor, self.head.feature_dim, self.head.name,
                      c.projection_source, ", ".join(self._input_names))

    # -- callbacks: store only ----------------------------------------------------------------
    def _on_map(self, msg) -> None:
        with self._cond:
            self._occ_msg = msg

    def _on_set(self, *msgs) -> None:
        with self._cond:
            self.counters.received += 1
            if self._pending is not None:
                self.counters.dropped += 1  # perception is slower than the camera
            self._pending = msgs
            self._cond.notify()

    # -- the worker ---------------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._stop:
                    self._cond.wait(0.5)
                if self._stop:
                    return
                msgs, self._pending = self._pending, None
            self.work_once(msgs)

    def work_once(self, msgs) -> None:
        """One iteration of the worker: process a set, then the periodic log line. Nothing it
        raises leaves this method: an exception is counted (``error: <type>``) and logged."""
        for step in (lambda: self.process(msgs), lambda: self._frame_done(msgs), self._log_stats):
            try:
                step()
            except Exception as exc:  # never let one bad set (or a bad metric) stop mapping
                self.counters.fail(f"error: {type(exc).__name__}")
                rospy.logerr_throttle(5.0, f"semantic_mapper: worker step failed: {exc!r}")

    def _frame_done(self, msgs) -> None:
        """``~frame_done``: the image stamp of the set just handled (the simulator's pacing)."""
        try:
            image = msgs[self._input_keys.index("image")]
            self._done_pub.publish(TimeMsg(data=image.header.stamp))
        except Exception as exc:  # a shutting-down publisher must not stop the worker
            rospy.logdebug(f"semantic_mapper: frame_done not sent: {exc!r}")

    def _latest_occupancy(self) -> OccupancyGrid | None:
        with self._cond:
            msg, self._occ_msg = self._occ_msg, None
        if msg is not None:
            try:
                self.occupancy = occupancy_from_msg(msg)
            except ValueError as exc:
                rospy.logwarn_throttle(10.0, f"semantic_mapper: map dropped: {exc}")
            else:
                self._follow(self.occupancy)
        return self.occupancy

    def _follow(self, occupancy: OccupancyGrid) -> None:
        """Keep the semantic map on the occupancy grid's geometry (map lock held): re-index on
        growth, resample when the grid left the map's lattice (an external SLAM's fractional
        origin shift or a new resolution); every fused feature is kept."""
        smap = self.smap
        g = occupancy.geometry
        if smap is None or g.size == 0 or g == smap.geometry:
            return
        if smap.is_on_lattice(g):
            smap.align_to(g)
            return
        old = smap.geometry
        info = smap.resample_to(g)
        self.counters.map_resamples += 1
        rospy.loginfo_throttle(
            10.0, "semantic_mapper: map left the semantic map's lattice (%.4g m at (%.4f, %.4f) "
            "-> %.4g m at (%.4f, %.4f)): resampled %d cells onto %d (%d merged, %d split); %d "
            "resamplings so far", old.resolution_m, old.origin_x_m, old.origin_y_m,
            g.resolution_m, g.origin_x_m, g.origin_y_m, info["cells_before"],
            info["cells_after"], info["merged"], info["split"], self.counters.map_resamples)

    def _watch_map_odom(self, stamp: rospy.Time) -> None:
        """Log a loop closure: a jump of map -> odom between two fused sets past the stated
        thresholds. Features fused before it stay at the map coordinates they were fused at
        (docs/ros_api.md, "External map"); later frames fuse at the corrected poses."""
        c = self.config
        if not c.odom_frame:
            return
        try:
            t = self.tf.lookup_transform(c.map_frame, c.odom_frame, stamp,
                                         rospy.Duration(c.tf_timeout_s))
        except tf2_ros.TransformException:
            return
        T = transform_to_T(t.transform)
        last, self._T_map_odom = self._T_map_odom, T
        if last is None:
            return
        d = float(np.linalg.norm(T[:3, 3] - last[:3, 3]))
        dyaw = float(np.arctan2(T[1, 0], T[0, 0]) - np.arctan2(last[1, 0], last[0, 0]))
        dyaw = abs(float(np.arctan2(np.sin(dyaw), np.cos(dyaw))))
        if d > c.loop_closure_jump_m or dyaw > c.loop_closure_jump_rad:
            self.counters.loop_closures += 1
            rospy.logwarn("semantic_mapper: loop closure at t=%.2f s: %s -> %s jumped %.3f m, "
                          "%.1f deg (thresholds %.3f m, %.1f deg; %d so far); the %d cells fused "
                          "before it stay where they were fused", stamp.to_sec(), c.map_frame,
                          c.odom_frame, d, np.degrees(dyaw), c.loop_closure_jump_m,
                          np.degrees(c.loop_closure_jump_rad), self.counters.loop_closures,
                          self.smap.num_observed_cells if self.smap is not None else 0)

    def _lookup(self, frame: str, stamp: rospy.Time) -> np.ndarray:
        t = self.tf.lookup_transform(self.config.map_frame, frame, stamp,
                                     rospy.Duration(self.config.tf_timeout_s))
        return transform_to_T(t.transform)

    def _checked_camera(self, named: dict):
        """The set's camera, or None after a counted, logged drop: a camera_info that cannot be
        a camera ("bad camera_info"), or an image whose size is not the camera's ("image size",
        whatever the extractor: features would be projected through the wrong pixels)."""
        try:
            camera = camera_from_msg(named["info"])
        except ValueError as exc:
            self.counters.fail("bad camera_info")
            rospy.logwarn_throttle(5.0, f"semantic_mapper: set dropped: {exc}")
            return None
        try:
            for key in ("image", "depth", "labels"):
                if hasattr(named.get(key), "width"):  # raw Images; compressed once decoded
                    check_image_size(named[key], camera, key)
        except ValueError as exc:
            self.counters.fail("image size")
            rospy.logwarn_throttle(5.0, f"semantic_mapper: set dropped: {exc}")
            return None
        return camera

    def process(self, msgs) -> bool:
        """Extract, project and fuse one synchronised set; publish. False when it was dropped."""
        c = self.config
        t0 = time.perf_counter()
        named = dict(zip(self._input_keys, msgs))
        image = named["image"]
        with self._map_lock:
            occupancy = self._latest_occupancy()
        if occupancy is None or occupancy.geometry.size == 0:
            self.counters.fail("no map yet")
            return False
        camera = self._checked_camera(named)
        if camera is None:
            return False
        try:
            T_map_cam = self._lookup(image.header.frame_id, image.header.stamp)
            T_ground_map = None
            if c.ground_frame:
                T_ground_map = invert(self._lookup(c.ground_frame, image.header.stamp))
            cloud = named.get("cloud")
            T_map_lidar = points = None
            if cloud is not None:
                points, _ = cloud_from_msg(cloud)
                T_map_lidar = self._lookup(cloud.header.frame_id, cloud.header.stamp)
        except tf2_ros.TransformException as exc:
            self.counters.fail("tf")
            rospy.logwarn_throttle(5.0, f"semantic_mapper: no transform: {exc}")
            return False
        except ValueError as exc:
            self.counters.fail("bad data")
            rospy.logwarn_throttle(5.0, f"semantic_mapper: bad input: {exc}")
            return False
        depth_msg = named.get("depth")
        labels_msg = named.get("labels")
        try:
            rgb = rgb_from_any(image)  # Image or CompressedImage (JPEG / PNG)
            depth = depth_from_any(depth_msg) if depth_msg is not None else None
            labels = image_from_msg(labels_msg) if labels_msg is not None else None
        except ValueError as exc:
            self.counters.fail("bad data")
            rospy.logwarn_throttle(5.0, f"semantic_mapper: bad image: {exc}")
            return False
        try:  # a CompressedImage's size is known only now
            for key, pixels in (("image", rgb), ("depth", depth)):
                if pixels is not None and not hasattr(named.get(key), "width"):
                    check_image_size(pixels, camera, key)
        except ValueError as exc:
            self.counters.fail("image size")
            rospy.logwarn_throttle(5.0, f"semantic_mapper: set dropped: {exc}")
            return False
        stamp_s = image.header.stamp.to_sec()
        frame = CameraFrame(rgb, camera, stamp_s, depth, labels, image.header.frame_id, T_map_cam)
        features = self.extractor.extract(frame)
        if c.projection_source == "lidar":
            assert points is not None and T_map_lidar is not None  # the cloud is a synced input
            T_cam_lidar = invert(T_map_cam) @ T_map_lidar
            proj = project_points(points, camera, T_cam_lidar, T_map_lidar, features,
                                  c.projection, T_ground_map=T_ground_map)
        else:
            proj = project_depth(frame, features, c.projection, T_ground_map=T_ground_map)
        self._watch_map_odom(image.header.stamp)
        with self._map_lock:
            if self.smap is None:
                self.smap = SemanticMap(occupancy.geometry, self.head, c.map,
                                        extractor_name=c.extractor)
            latest = self._latest_occupancy()  # a map that came during extraction
            if latest is not None:
                self._follow(latest)
            stats = self.smap.integrate_projection(proj)
            self.counters.fused += 1
            self._last_fused_s = stamp_s
            self.counters.points_fused += stats.points_fused
            self.counters.last_processing_s = time.perf_counter() - t0
            if stamp_s < self._last_publish_s:  # the clock jumped back: restart the period
                self._last_publish_s = -np.inf
            if c.publish_period_s <= 0 or stamp_s - self._last_publish_s >= c.publish_period_s:
                self._publish(image.header.stamp)
                self._last_publish_s = stamp_s
            self._checkpoint(stamp_s)
        return True

    # -- outputs ------------------------------------------------------------------------------
    def _map(self) -> SemanticMap:
        """The semantic map, made at the first fused frame (map lock held by the caller)."""
        if self.smap is None:
            raise RuntimeError("semantic_mapper: no semantic map before the first fused frame")
        return self.smap

    def grids(self) -> SemanticGrids:
        """The semantic map's grids on its current geometry (map lock held by the caller)."""
        m = self._map()
        return SemanticGrids(m.geometry, m.score_grid(copy=True), m.converged_mask(copy=True),
                             m.feature_mask())

    def metrics(self) -> dict:
        """coverage, average entropy and counts on the latest occupancy grid (lock held)."""
        out: dict[str, Any] = {"coverage": 0.0, "average_entropy_nats": float("nan"),
                               "known_cells": 0,
               "feature_cells": 0}
        if self.smap is not None and self.occupancy is not None:
            out.update(map_metrics.summary(self.smap, self.occupancy))
        out["observed_cells"] = self.smap.num_observed_cells if self.smap is not None else 0
        k = self.counters
        out.update(frames_received=k.received, frames_fused=k.fused, frames_dropped=k.dropped,
                   frames_failed=k.failed, failed_by=dict(k.failed_by),
                   points_fused=k.points_fused, last_processing_s=k.last_processing_s,
                   map_resamples=k.map_resamples, loop_closures=k.loop_closures)
        return out

    def _publish(self, stamp: rospy.Time) -> None:
        c = self.config
        grids = self.grids()
        self._score_pub.publish(score_grid_to_msg(grids, c.map_frame, stamp))
        classes = self._map().class_map()
        self._class_pub.publish(class_map_to_msg(classes, grids.geometry, c.map_frame, stamp))
        m = self.metrics()
        msg = MapMetrics()
        msg.header.frame_id = c.map_frame
        msg.header.stamp = stamp
        for key in ("coverage", "average_entropy_nats", "known_cells", "feature_cells",
                    "observed_cells", "frames_received", "frames_fused", "frames_dropped",
                    "frames_failed", "points_fused", "last_processing_s"):
            setattr(msg, key, m[key])
        self._metrics_pub.publish(msg)
        if self._entropy_pub.get_num_connections():
            self._entropy_pub.publish(self._entropy_msg(grids, stamp))
        if self._markers_pub.get_num_connections():
            self._markers_pub.publish(self._class_markers(classes, grids, stamp))

    def _entropy_msg(self, grids: SemanticGrids, stamp: rospy.Time) -> OccupancyGridMsg:
        from segue.ros.conversions import map_metadata

        pct = np.where(grids.has_feature, np.round(grids.score * 100.0), -1).astype(np.int8)
        msg = OccupancyGridMsg()
        msg.header.frame_id = self.config.map_frame
        msg.header.stamp = stamp
        msg.info = map_metadata(grids.geometry, stamp)
        msg.data = pct.reshape(-1)
        return msg

    def _class_markers(self, classes: np.ndarray, grids: SemanticGrids,
                       stamp: rospy.Time) -> MarkerArray:
        from geometry_msgs.msg import Point

        from segue.perception import ade20k

        g = grids.geometry
        cy, cx = np.nonzero(classes >= 0)
        x, y = g.cell_center(cx, cy)
        pal = ade20k.palette().astype(np.float32) / 255.0
        m = Marker()
        m.header.frame_id = self.config.map_frame
        m.header.stamp = stamp
        m.ns = "class_map"
        m.id = 0
        m.type = Marker.CUBE_LIST
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = g.resolution_m
        m.scale.z = 0.01
        m.points = [Point(float(a), float(b), 0.0) for a, b in zip(x, y)]
        m.colors = [ColorRGBA(float(r), float(gg), float(b), 1.0)
                    for r, gg, b in pal[classes[cy, cx]]]
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = self.config.map_frame
        return MarkerArray(markers=[clear, m])

    # -- files --------------------------------------------------------------------------------
    def save(self, directory: str | Path) -> list[Path]:
        """Write the map into ``directory`` (made if missing; relative paths under ROS_HOME):
        ``semantic_map.npz/.json``, ``semantic_map_occupancy.pgm/.yaml``,
        ``semantic_map_classes.png`` and ``map_metrics.json``. Returns the files."""
        from segue.mapping.io import save_semantic_map

        d = resolve_dir(str(directory), self.config.allow_paths_outside_ros_home)
        with self._map_lock:
            if self.smap is None:
                raise RuntimeError("nothing to save yet: no frame has been fused")
            occ = self.occupancy
            if occ is not None:
                self.smap.align_to(occ.geometry)
            d.mkdir(parents=True, exist_ok=True)
            npz = save_semantic_map(self.smap, d / MAP_STEM, occ)
            metrics = self.metrics()
        files = [npz, npz.with_suffix(".json")]
        if occ is not None:
            files += [d / f"{MAP_STEM}_occupancy.pgm", d / f"{MAP_STEM}_occupancy.yaml",
                      d / f"{MAP_STEM}_classes.png"]
        mpath = d / "map_metrics.json"
        mpath.write_text(json.dumps(json_safe(metrics), indent=2) + "\n")
        files.append(mpath)
        return files

    def _load(self, path: str) -> SemanticMap:
        p = resolve_dir(path, self.config.allow_paths_outside_ros_home)
        if p.is_dir():
            p = p / f"{MAP_STEM}.npz"
        smap = SemanticMap.load(p, self.head, self.config.map)
        with self._map_lock:
            if self.occupancy is not None:
                smap.align_to(self.occupancy.geometry)
            self.smap = smap
        rospy.loginfo("semantic_mapper: loaded %s (%d cells)", p, smap.num_observed_cells)
        return smap

    def _on_save(self, req) -> SaveMapResponse:
        try:
            files = self.save(req.directory or self.config.checkpoint_dir)
        except (OSError, RuntimeError, ValueError) as exc:
            return SaveMapResponse(False, str(exc), [])
        rospy.loginfo("semantic_mapper: map saved to %s", files[0].parent)
        return SaveMapResponse(True, f"saved {len(files)} files", [str(f) for f in files])

    def _on_load(self, req) -> LoadMapResponse:
        try:
            smap = self._load(req.path)
        except (OSError, ValueError) as exc:
            return LoadMapResponse(False, str(exc))
        return LoadMapResponse(True, f"loaded {smap.num_observed_cells} cells")

    def _checkpoint(self, stamp_s: float) -> None:
        c = self.config
        if c.checkpoint_period_s <= 0:
            return
        last = self._last_checkpoint_s
        if last is not None and stamp_s < last:
            # a bag loop or a sim restart: the period restarts at the new time (else nothing
            # would be written until the clock came round to the old time again)
            rospy.logwarn(f"semantic_mapper: the clock jumped back {last - stamp_s:.1f} s "
                          f"(stamp {stamp_s:.1f} s); the checkpoint period restarts")
            last = None
        if last is None:
            self._last_checkpoint_s = stamp_s
            return
        if stamp_s - last < c.checkpoint_period_s:
            return
        if not self._checkpoint_busy.acquire(blocking=False):
            return  # the previous checkpoint is still being written: try at the next frame
        self._last_checkpoint_s = stamp_s
        # written outside the lock would race the worker; the save itself takes the lock
        threading.Thread(target=self._checkpoint_thread, args=(c.checkpoint_dir, stamp_s),
                         daemon=True).start()

    def _checkpoint_thread(self, directory: str, stamp_s: float) -> None:
        try:
            self._safe_save(directory, stamp_s)
        finally:
            self._checkpoint_busy.release()

    def _safe_save(self, directory: str, stamp_s: float = float("nan")) -> bool:
        """A checkpoint: written beside ``directory`` first, then moved in file by file (each
        move atomic, ``checkpoint.json`` last), so a crash while writing never leaves a
        half-written checkpoint file."""
        import shutil

        final = resolve_dir(directory, self.config.allow_paths_outside_ros_home)
        partial = final.with_name(final.name + ".partial")
        try:
            files = self.save(partial)
            k = self.counters
            meta = {"run_id": self.run_id, "stamp_s": stamp_s, "wall_time": time.time(),
                    "frames_fused": k.fused, "frames_received": k.received,
                    "files": [f.name for f in files]}
            mpath = partial / CHECKPOINT_META
            mpath.write_text(json.dumps(json_safe(meta), indent=2) + "\n")
            final.mkdir(parents=True, exist_ok=True)
            for f in [*files, mpath]:
                os.replace(f, final / f.name)
            shutil.rmtree(partial, ignore_errors=True)
            self.checkpoints_written += 1
            return True
        except (OSError, RuntimeError, ValueError) as exc:
            rospy.logwarn(f"semantic_mapper: checkpoint failed: {exc}")
            return False

    def _resume(self) -> bool:
        """Start from the checkpoint in ``checkpoint_dir`` if ``resume_checkpoint`` allows it
        (see the config). False when there is none to resume from; a checkpoint that cannot be
        read is logged and skipped (the mapper starts empty, it never stops)."""
        c = self.config
        d = resolve_dir(c.checkpoint_dir)
        meta_path = d / CHECKPOINT_META
        if not (d / f"{MAP_STEM}.npz").is_file() or not meta_path.is_file():
            return False
        try:
            meta = json.loads(meta_path.read_text())
            if not isinstance(meta, dict):
                raise ValueError("checkpoint.json is not an object")
        except (OSError, ValueError) as exc:
            rospy.logwarn(f"semantic_mapper: checkpoint {d} ignored: {exc}")
            return False
        if c.resume_checkpoint == "same_run" and (not self.run_id
                                                  or meta.get("run_id") != self.run_id):
            rospy.loginfo("semantic_mapper: checkpoint %s is from another run (%s); starting "
                          "empty", d, meta.get("run_id"))
            return False
        try:
            self._load(str(d))
        except (OSError, ValueError) as exc:
            rospy.logwarn(f"semantic_mapper: checkpoint {d} ignored: {exc}")
            return False
        self.resumed_from = d
        rospy.logwarn("semantic_mapper: resumed from the checkpoint in %s (stamp %.1f s, %s frames "
                      "fused before)", d, float(meta.get("stamp_s") or "nan"),
                      meta.get("frames_fused"))
        return True

    def _save_at_shutdown(self) -> None:
        """rospy's shutdown hook (SIGINT, SIGTERM, rosnode kill, a required node's death): stop
        the worker, then write a last checkpoint and the ``save_on_shutdown`` map."""
        c = self.config
        with self._cond:
            self._stop = True
            self._cond.notify()
        if self._worker.is_alive():
            self._worker.join(timeout=10.0)
        if c.checkpoint_period_s > 0 and self.smap is not None:
            with self._checkpoint_busy:
                if self._safe_save(c.checkpoint_dir, self._last_fused_s):
                    print(f"semantic_mapper: checkpoint written to "
                          f"{resolve_dir(c.checkpoint_dir)}", flush=True)
        if not c.save_on_shutdown:
            return
        try:
            files = self.save(c.save_on_shutdown)
            print(f"semantic_mapper: map written to {files[0].parent}", flush=True)
        except (OSError, RuntimeError, ValueError) as exc:
            print(f"semantic_mapper: no map written at shutdown: {exc}", flush=True)

    def _log_stats(self) -> None:
        now = time.monotonic()
        if now - self._last_stats < self.config.stats_period_s:
            return
        self._last_stats = now
        with self._map_lock:
            m = self.metrics()
        rospy.loginfo("semantic_mapper: %d sets received, %d fused, %d dropped (busy), %d failed "
                      "%s; coverage %.3f, avg entropy %.3f nats; last frame %.0f ms",
                      m["frames_received"], m["frames_fused"], m["frames_dropped"],
                      m["frames_failed"], m["failed_by"] or "", m["coverage"],
                      m["average_entropy_nats"], 1e3 * m["last_processing_s"])

    def shutdown(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()


def main() -> None:
    """Entry point of ``scripts/semantic_mapper``."""
    from segue.ros.params import exit_after_shutdown, load_private_config

    rospy.init_node("semantic_mapper")
    try:
        config = load_private_config(SemanticMapperNodeConfig)
        SemanticMapperNode(config)
    except (ConfigError, ValueError, OSError) as exc:
        rospy.logfatal(f"semantic_mapper: {exc}")
        raise SystemExit(1) from exc
    rospy.spin()  # the shutdown hook (save_on_shutdown) has run when this returns
    exit_after_shutdown()
