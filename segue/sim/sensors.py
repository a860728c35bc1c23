"""Simulated sensors: a Velodyne VLP-16 and a ZED 2i-like RGB-D camera with ground-truth labels.

Frames (REP-103/105): the LiDAR measures in ``velodyne`` (x forward, z up), the camera in
``camera_optical_frame`` (z forward, x right, y down), mounted on ``base_link`` through
``camera_link`` (x forward). Mounts are ``(x, y, z, roll, pitch, yaw)`` of the sensor body frame
in ``base_link`` [m, rad]; ``base_link`` sits on the floor at the robot's rotation centre.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import numpy as np

from segue.camera import ZED2I, PinholeCamera
from segue.config import check
from segue.frames import LABEL_VOID, CameraFrame, LidarScan
from segue.sim.classes import class_colors
from segue.sim.native import Rasterizer, shade_frame
from segue.sim.raycast import RayCaster
from segue.sim.world import World
from segue.transforms import R_OPTICAL_BODY, invert, make_T, pose_to_T

CAMERA_BACKENDS = ("raster", "raycast")


def _check_mount(mount, name: str) -> tuple[float, ...]:
    m = tuple(float(v) for v in mount)
    check(len(m) == 6 and all(np.isfinite(m)), f"{name} must be 6 finite numbers "
          "(x, y, z, roll, pitch, yaw)")
    return m


@dataclass(frozen=True)
class LidarConfig:
    """A spinning multi-beam LiDAR (defaults: Velodyne VLP-16 on a Jackal's top plate)."""

    num_beams: int = 16
    min_elevation_deg: float = -15.0
    max_elevation_deg: float = 15.0
    azimuth_resolution_deg: float = 0.2  #: 1800 azimuth steps per revolution
    min_range_m: float = 0.4  #: returns closer than this are dropped (robot body, blind zone)
    max_range_m: float = 100.0
    rate_hz: float = 10.0  #: revolutions per second
    range_noise_std_m: float = 0.0  #: Gaussian range noise (seeded by the simulator)
    #: velodyne in base_link: (x, y, z, roll, pitch, yaw) [m, rad]
    mount: Tuple[float, ...] = (0.0, 0.0, 0.40, 0.0, 0.0, 0.0)
    frame_id: str = "velodyne"

    def __post_init__(self) -> None:
        check(self.num_beams >= 1, "num_beams must be >= 1")
        check(self.max_elevation_deg >= self.min_elevation_deg,
              "max_elevation_deg must be >= min_elevation_deg")
        check(-90 <= self.min_elevation_deg and self.max_elevation_deg <= 90,
              "elevations must be within [-90, 90] degrees")
        check(0 < self.azimuth_resolution_deg <= 360, "azimuth_resolution_deg must be in (0, 360]")
        check(0 <= self.min_range_m < self.max_range_m, "need 0 <= min_range_m < max_range_m")
        check(self.rate_hz > 0, "rate_hz must be > 0")
        check(self.range_noise_std_m >= 0, "range_noise_std_m must be >= 0")
        object.__setattr__(self, "mount", _check_mount(self.mount, "mount"))

    @property
    def num_azimuths(self) -> int:
        return int(round(360.0 / self.azimuth_resolution_deg))

    @property
    def T_base_sensor(self) -> np.ndarray:
        return pose_to_T(*self.mount)


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole RGB-D camera with ground-truth labels (defaults: ``segue.camera.ZED2I``)."""

    width: int = ZED2I.width
    height: int = ZED2I.height
    #: horizontal field of view (``segue.camera.ZED2I``: 70 degrees vertical at 16:9)
    hfov_deg: float = ZED2I.hfov_deg
    rate_hz: float = 5.0
    min_depth_m: float = 0.3  #: depth pixels nearer than this are NaN
    max_depth_m: float = 10.0  #: depth pixels farther than this are NaN (rgb/labels still drawn)
    far_clip_m: float = 100.0  #: nothing farther is drawn at all
    backend: str = "raster"  #: "raster" (C++ z-buffer) or "raycast" (Embree, the reference)
    ambient: float = 0.45  #: shading: colour * (ambient + (1 - ambient) * |n . light|)
    light_dir: Tuple[float, ...] = (0.3, 0.5, 0.8)  #: world-frame direction to the light
    background_rgb: Tuple[int, ...] = (178, 178, 178)  #: where no surface is drawn
    #: camera_link in base_link: (x, y, z, roll, pitch, yaw) [m, rad]
    mount: Tuple[float, ...] = (0.15, 0.0, 0.55, 0.0, 0.0, 0.0)
    frame_id: str = "camera_optical_frame"

    def __post_init__(self) -> None:
        check(self.width > 0 and self.height > 0, "width and height must be > 0")
        check(0 < self.hfov_deg < 180, "hfov_deg must be in (0, 180)")
        check(self.rate_hz > 0, "rate_hz must be > 0")
        check(0 < self.min_depth_m < self.max_depth_m <= self.far_clip_m,
              "need 0 < min_depth_m < max_depth_m <= far_clip_m")
        check(self.backend in CAMERA_BACKENDS, f"backend must be one of {CAMERA_BACKENDS}")
        check(0 <= self.ambient <= 1, "ambient must be in [0, 1]")
        check(len(self.light_dir) == 3 and bool(np.linalg.norm(self.light_dir) > 0),
              "light_dir must be a non-zero 3-vector")
        check(len(self.background_rgb) == 3 and all(0 <= c <= 255 for c in self.background_rgb),
              "background_rgb must be 3 values in 0..255")
        object.__setattr__(self, "mount", _check_mount(self.mount, "mount"))

    def pinhole(self) -> PinholeCamera:
        return PinholeCamera.from_hfov(self.width, self.height, np.radians(self.hfov_deg))

    @property
    def T_base_link(self) -> np.ndarray:
        """camera_link (x forward, z up) in base_link."""
        return pose_to_T(*self.mount)

    @property
    def T_base_optical(self) -> np.ndarray:
        """camera_optical_frame in base_link."""
        return self.T_base_link @ T_LINK_OPTICAL


#: camera_optical_frame in camera_link (the fixed REP-103 rotation).
T_LINK_OPTICAL = make_T(R_OPTICAL_BODY.T)


@dataclass
class LidarMeasurement:
    """A LiDAR revolution with the ground truth the simulator knows."""

    scan: LidarScan  #: returns only (no-return rays dropped, as the Velodyne driver does)
    labels: np.ndarray  #: (N,) uint16 ADE20K index + 1 of each return's surface
    ranges_m: np.ndarray  #: (num_azimuths, num_beams) float32 organised ranges, NaN = no return
    azimuth_index: np.ndarray  #: (N,) int32 azimuth step of each return


class Lidar:
    """Casts one revolution of a :class:`LidarConfig` LiDAR into a world."""

    def __init__(self, config: LidarConfig) -> None:
        self.config = config
        c = config
        el = np.radians(np.linspace(c.min_elevation_deg, c.max_elevation_deg, c.num_beams))
        az = np.radians(np.arange(c.num_azimuths) * c.azimuth_resolution_deg)
        A, E = np.meshgrid(az, el, indexing="ij")  # azimuth-major: the driver's firing order
        dirs = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1)
        self.directions = np.ascontiguousarray(dirs.reshape(-1, 3), dtype=np.float32)
        self.ring = np.tile(np.arange(c.num_beams, dtype=np.uint16), c.num_azimuths)
        self.azimuth = np.repeat(np.arange(c.num_azimuths, dtype=np.int32), c.num_beams)
        self.elevations_rad = el

    @property
    def rays_per_scan(self) -> int:
        return len(self.directions)

    def measure(self, caster: RayCaster, T_map_sensor: np.ndarray, stamp_s: float,
                rng: np.random.Generator | None = None) -> LidarMeasurement:
        """One revolution from ``T_map_sensor`` (all rays at one instant: no motion skew)."""
        c = self.config
        hits = caster.cast_from(T_map_sensor[:3, 3], self.directions, T_map_sensor[:3, :3],
                                tnear=0.0, tfar=c.max_range_m)
        r = hits.t.astype(np.float32, copy=True)
        if c.range_noise_std_m > 0 and rng is not None:
            r += rng.normal(0.0, c.range_noise_std_m, size=r.shape).astype(np.float32)
        ok = hits.hit & (r >= c.min_range_m) & (r <= c.max_range_m)
        keep = np.flatnonzero(ok)  # integer gathers: faster than boolean ones on (N, 3) rows
        pts = self.directions[keep] * r[keep, None]
        labels = (caster.world.tri_class[hits.triangle[keep]].astype(np.uint16) + 1)
        organised = np.where(ok, r, np.nan).reshape(c.num_azimuths, c.num_beams)
        scan = LidarScan(np.ascontiguousarray(pts, np.float32), self.ring[keep], stamp_s,
                         c.frame_id, T_map_sensor.copy())
        return LidarMeasurement(scan, labels, organised.astype(np.float32), self.azimuth[keep])


class Camera:
    """Renders :class:`CameraFrame` s (rgb8, depth, labels) of a world."""

    def __init__(self, config: CameraConfig, world: World, caster: RayCaster | None = None,
                 num_threads: int = 1) -> None:
        self.config = config
        self.num_threads = int(num_threads)
        self.world = world
        self.pinhole = config.pinhole()
        self._caster = caster
        self._raster = None
        if config.backend == "raster":
            self._raster = Rasterizer(np.ascontiguousarray(world.vertices, np.float32),
                                            np.ascontiguousarray(world.triangles, np.uint32))
        elif caster is None:
            self._caster = RayCaster(world, num_threads=num_threads)
        rays = self.pinhole.pixel_rays().reshape(-1, 3)
        norm = np.linalg.norm(rays, axis=1, keepdims=True)
        self._unit_rays = np.ascontiguousarray(rays / norm, dtype=np.float32)
        self._z_of_unit = (1.0 / norm[:, 0]).astype(np.float32)  # optical z per unit of range
        # colours: one shaded colour per triangle, plus the background at index -1
        n = _triangle_normals(world)
        light = np.asarray(config.light_dir, dtype=np.float64)
        light /= np.linalg.norm(light)
        shade = config.ambient + (1.0 - config.ambient) * np.abs(n @ light)
        base = class_colors()[world.tri_class].astype(np.float64)
        table = np.clip(np.round(base * shade[:, None]), 0, 255).astype(np.uint8)
        self._colors = np.concatenate([table, np.array([config.background_rgb], np.uint8)])
        self._labels = np.concatenate([world.tri_class.astype(np.uint16) + 1,
                                       np.array([LABEL_VOID], np.uint16)])
        self.rays_cast = 0  #: pixels rendered so far (for throughput reports)

    def render_ids(self, T_map_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(depth along z [m] (H, W) float32, inf = nothing; triangle (H, W) int32, -1 = none)."""
        c, p = self.config, self.pinhole
        self.rays_cast += p.width * p.height
        if self._raster is not None:
            T_cam_map = np.ascontiguousarray(invert(T_map_cam))
            return self._raster.render(T_cam_map, p.width, p.height, p.fx, p.fy, p.cx, p.cy,
                                       c.min_depth_m * 0.5, c.far_clip_m, self.num_threads)
        caster = self._caster
        assert caster is not None  # made in __init__ unless the raster renders
        hits = caster.cast_from(T_map_cam[:3, 3], self._unit_rays, T_map_cam[:3, :3],
                                tnear=0.0, tfar=c.far_clip_m)
        t = hits.t.copy()
        tri = hits.triangle.copy()
        # the raster clips at a near plane (z = near): look past nearer surfaces the same way
        near = c.min_depth_m * 0.5
        o = T_map_cam[:3, 3].astype(np.float32)
        dirs_w = self._unit_rays @ T_map_cam[:3, :3].T.astype(np.float32)
        for _ in range(8):
            close = np.nonzero((tri >= 0) & (t * self._z_of_unit < near))[0]
            if len(close) == 0:
                break
            rays = np.empty((len(close), 6), np.float32)
            rays[:, :3] = o + dirs_w[close] * (t[close, None] + 1e-4)
            rays[:, 3:] = dirs_w[close]
            again = caster.cast(rays, 0.0, c.far_clip_m)
            t[close] = np.where(again.hit, t[close] + 1e-4 + again.t, np.inf)
            tri[close] = again.triangle
        depth = t * self._z_of_unit
        tri = np.where(depth <= c.far_clip_m, tri, -1).reshape(p.height, p.width)
        depth = np.where(tri >= 0, depth.reshape(p.height, p.width), np.inf).astype(np.float32)
        return depth, tri.astype(np.int32)

    def capture(self, T_map_cam: np.ndarray, stamp_s: float) -> CameraFrame:
        """rgb8 (class colours, shaded), depth [m] (NaN outside min..max depth), labels."""
        c = self.config
        depth, tri = self.render_ids(T_map_cam)
        # one C++ pass: colour and label lookups (-1 = background row), depth limits -> NaN
        rgb, labels, depth_m = shade_frame(np.ascontiguousarray(tri, np.int32),
                                           np.ascontiguousarray(depth, np.float32), self._colors,
                                           self._labels, c.min_depth_m, c.max_depth_m)
        return CameraFrame(rgb, self.pinhole, stamp_s, depth_m, labels, c.frame_id,
                           T_map_cam.copy())


def _triangle_normals(world: World) -> np.ndarray:
    v = world.triangle_vertices()
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(norm > 0, norm, 1.0)
