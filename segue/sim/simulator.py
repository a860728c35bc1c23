"""The headless simulator: a Jackal with a VLP-16 and an RGB-D camera in an imported world.

Deterministic for a seed and driven by its caller (simulated time only moves in :meth:`step`)::

    sim = Simulator(world, SimConfig(), seed=0)
    sim.set_cmd_vel(0.3, 0.1)
    sim.step(0.1)                          # advance simulated time [s]
    for update in sim.poll_sensors():      # what fell due at each sensor's rate
        ...                                # LidarMeasurement or CameraFrame

Everything a ROS node publishes comes from here (see docs/simulator.md for the topic mapping):
``time_s`` (/clock), :meth:`lidar_measurement` (PointCloud2 with a ring field),
:meth:`camera_frame` (rgb8, 32FC1 depth, 16UC1 labels, CameraInfo from ``frame.camera``),
:meth:`odometry` (nav_msgs/Odometry), :meth:`dynamic_transforms` and :meth:`static_transforms`
(tf, REP-105 frames: map -> odom -> base_link -> velodyne / camera_link -> camera_optical_frame).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Tuple

import numpy as np

from segue.config import check
from segue.frames import CameraFrame, LidarScan
from segue.sim.raycast import RayCaster
from segue.sim.robot import CollisionModel, DiffDriveRobot, RobotConfig
from segue.sim.sensors import (
    T_LINK_OPTICAL,
    Camera,
    CameraConfig,
    Lidar,
    LidarConfig,
    LidarMeasurement,
)
from segue.sim.world import World
from segue.transforms import invert, pose2d_to_T, wrap_angle


@dataclass(frozen=True)
class FrameNames:
    """tf frame ids (REP-105)."""

    map: str = "map"
    odom: str = "odom"
    base_link: str = "base_link"
    lidar: str = "velodyne"
    camera_link: str = "camera_link"
    camera_optical: str = "camera_optical_frame"


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulator needs besides the world and the seed."""

    lidar: LidarConfig = field(default_factory=LidarConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    frames: FrameNames = field(default_factory=FrameNames)
    #: (x, y, yaw) start pose in the map; None = the world's spawn pose (the embedded world's
    #: own, or a shared world's documented one from sim/data/start_poses.yaml), else the pose
    #: nearest the map origin with ``start_clearance_m`` of open space around it
    start_pose: Optional[Tuple[float, ...]] = None
    start_clearance_m: float = 1.0  #: clearance the fallback start-pose search demands [m]
    physics_dt_s: float = 0.02  #: robot integration step inside :meth:`Simulator.step`
    enable_lidar: bool = True
    enable_camera: bool = True
    num_threads: int = 1  #: threads for ray casting and rendering (0 = all cores)

    def __post_init__(self) -> None:
        check(self.physics_dt_s > 0, "physics_dt_s must be > 0")
        check(self.num_threads >= 0, "num_threads must be >= 0")
        check(self.start_clearance_m >= 0, "start_clearance_m must be >= 0")
        if self.start_pose is not None:
            sp = tuple(float(v) for v in self.start_pose)
            check(len(sp) == 3 and all(np.isfinite(sp)), "start_pose must be (x, y, yaw)")
            object.__setattr__(self, "start_pose", sp)


@dataclass
class Odometry:
    """nav_msgs/Odometry content: base_link in odom, and its velocity in base_link."""

    stamp_s: float
    x: float
    y: float
    yaw: float
    v_mps: float
    w_radps: float
    frame_id: str = "odom"
    child_frame_id: str = "base_link"


class Simulator:
    """See the module docstring."""

    def __init__(self, world: World, config: SimConfig | None = None, seed: int = 0) -> None:
        self.world = world
        self.config = config or SimConfig()
        c = self.config
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.caster = RayCaster(world, num_threads=c.num_threads)
        self.lidar = Lidar(c.lidar)
        self.camera = Camera(c.camera, world, self.caster, num_threads=c.num_threads)
        self.collision = CollisionModel(world, c.robot)
        x0, y0, yaw0 = c.start_pose or world.spawn_pose or find_free_pose(
            self.collision, (0.0, 0.0), min_clearance_m=c.start_clearance_m)
        start = (x0, y0, yaw0)  # start_pose was checked to hold three values
        self.robot = DiffDriveRobot(c.robot, self.collision, start)
        self.time_s = 0.0
        self._T_map_odom = pose2d_to_T(*start)  # odometry starts at the start pose
        self._next_lidar_s = 0.0
        self._next_camera_s = 0.0
        self.lidar_rays = 0  #: rays cast by the LiDAR so far
        self.camera_pixels = 0  #: pixels rendered by the camera so far

    # -- static mounts ------------------------------------------------------------------------
    @property
    def T_base_lidar(self) -> np.ndarray:
        """velodyne in base_link."""
        return self.config.lidar.T_base_sensor

    @property
    def T_base_cam(self) -> np.ndarray:
        """camera_optical_frame in base_link."""
        return self.config.camera.T_base_optical

    @property
    def T_base_camera_link(self) -> np.ndarray:
        return self.config.camera.T_base_link

    # -- state --------------------------------------------------------------------------------
    @property
    def robot_pose(self) -> tuple[float, float, float]:
        """Ground-truth (x, y, yaw) of base_link in the map."""
        return self.robot.pose

    @property
    def T_map_base(self) -> np.ndarray:
        return pose2d_to_T(*self.robot.pose)

    @property
    def T_map_odom(self) -> np.ndarray:
        return self._T_map_odom.copy()

    def set_cmd_vel(self, v_mps: float, w_radps: float) -> None:
        """geometry_msgs/Twist on cmd_vel: forward speed and turn rate (clamped to limits)."""
        self.robot.set_cmd_vel(v_mps, w_radps)

    def step(self, dt_s: float) -> None:
        """Advance simulated time by ``dt_s`` [s], moving the robot in physics sub-steps."""
        if not np.isfinite(dt_s) or dt_s < 0:
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        h = self.config.physics_dt_s
        remaining = float(dt_s)
        while remaining > 1e-12:
            d = min(h, remaining)
            self.robot.step(d)
            remaining -= d
        self.time_s += float(dt_s)

    # -- sensors ------------------------------------------------------------------------------
    def lidar_measurement(self) -> LidarMeasurement:
        """A LiDAR revolution now, with its ground-truth labels and organised ranges."""
        T = self.T_map_base @ self.T_base_lidar
        m = self.lidar.measure(self.caster, T, self.time_s, self.rng)
        self.lidar_rays += self.lidar.rays_per_scan
        return m

    def lidar_scan(self) -> LidarScan:
        """A LiDAR revolution now (points in the velodyne frame, ring per point)."""
        return self.lidar_measurement().scan

    def camera_frame(self) -> CameraFrame:
        """A camera image now: rgb8, depth [m] (NaN = none), ADE20K labels (index + 1)."""
        T = self.T_map_base @ self.T_base_cam
        self.camera_pixels += self.camera.pinhole.width * self.camera.pinhole.height
        return self.camera.capture(T, self.time_s)

    def poll_sensors(self) -> list[LidarMeasurement | CameraFrame]:
        """The measurements that fell due since the last poll, at each sensor's rate.

        A sensor that is late (the caller stepped past several periods) produces one
        measurement, stamped now, and is rescheduled a period later (like a real driver
        dropping frames it could not send).
        """
        out: list[LidarMeasurement | CameraFrame] = []
        c = self.config
        eps = 1e-9
        if c.enable_lidar and self.time_s + eps >= self._next_lidar_s:
            out.append(self.lidar_measurement())
            self._next_lidar_s = _next_tick(self._next_lidar_s, 1.0 / c.lidar.rate_hz,
                                            self.time_s)
        if c.enable_camera and self.time_s + eps >= self._next_camera_s:
            out.append(self.camera_frame())
            self._next_camera_s = _next_tick(self._next_camera_s, 1.0 / c.camera.rate_hz,
                                             self.time_s)
        return out

    # -- odometry and tf ----------------------------------------------------------------------
    def odometry(self) -> Odometry:
        """Wheel odometry (exact: no drift, so map -> odom stays the start pose)."""
        T_odom_base = invert(self._T_map_odom) @ self.T_map_base
        yaw = float(np.arctan2(T_odom_base[1, 0], T_odom_base[0, 0]))
        s = self.robot.state
        f = self.config.frames
        return Odometry(self.time_s, float(T_odom_base[0, 3]), float(T_odom_base[1, 3]),
                        float(wrap_angle(yaw)), s.v_mps, s.w_radps, f.odom, f.base_link)

    def dynamic_transforms(self) -> list[tuple[str, str, np.ndarray]]:
        """(parent, child, T_parent_child) published on /tf: map->odom, odom->base_link."""
        f = self.config.frames
        T_odom_base = invert(self._T_map_odom) @ self.T_map_base
        return [(f.map, f.odom, self.T_map_odom), (f.odom, f.base_link, T_odom_base)]

    def static_transforms(self) -> list[tuple[str, str, np.ndarray]]:
        """(parent, child, T_parent_child) published on /tf_static (sensor mounts)."""
        f = self.config.frames
        return [(f.base_link, f.lidar, self.T_base_lidar),
                (f.base_link, f.camera_link, self.T_base_camera_link),
                (f.camera_link, f.camera_optical, T_LINK_OPTICAL.copy())]


def _next_tick(scheduled: float, period: float, now: float) -> float:
    nxt = scheduled + period
    if nxt <= now + 1e-9:  # late: skip the missed ticks
        nxt = now + period
    return nxt


def find_free_pose(collision: CollisionModel, near_xy=(0.0, 0.0), min_clearance_m: float = 1.0,
                   max_radius_m: float = 20.0, step_m: float = 0.1) -> tuple[float, float, float]:
    """The pose (yaw 0) nearest ``near_xy``, searched on rings ``step_m`` apart, whose centre is
    at least ``min_clearance_m`` [m] from every obstacle of the collision slice (and never less
    than the footprint's circumscribed radius). The default 1 m is open space: the Jackal's
    0.33 m circumscribed radius plus the VLP-16's 0.4 m minimum range (closer obstacles are not
    in the first scans, so the robot would plan into them) plus room to turn on the spot.

    Used for worlds without a spawn pose or a documented start pose
    (``segue/sim/data/start_poses.yaml``). Raises ValueError if no such pose lies within
    ``max_radius_m``.
    """
    need = max(float(min_clearance_m), collision.radius)
    x0, y0 = (float(v) for v in near_xy)

    def ok(x: float, y: float) -> bool:
        return collision.clearance_m(x, y) >= need and not collision.collides(x, y, 0.0)

    if ok(x0, y0):
        return (x0, y0, 0.0)
    r = step_m
    while r <= max_radius_m + 1e-9:
        n = max(8, int(2 * np.pi * r / step_m))
        for a in np.linspace(0.0, 2 * np.pi, n, endpoint=False):
            x, y = x0 + r * np.cos(a), y0 + r * np.sin(a)
            if ok(x, y):
                return (float(x), float(y), 0.0)
        r += step_m
    raise ValueError(f"no pose with {need:.2f} m clearance within {max_radius_m} m of {near_xy}")
