"""Projection of LiDAR points (or depth pixels) into the camera's patch features.

:func:`project_points` takes a cloud in the LiDAR frame, keeps the points in front of the camera
and inside the image, resolves occlusion with a z-buffer at feature (patch) resolution (a point
behind a nearer surface in the same patch would take that surface's feature, so it is dropped),
samples each remaining point's feature bilinearly on the patch grid and returns it with the
point's map-frame position. :func:`project_depth` does the same for a depth image (RGB-D),
where the camera sees every pixel it measures, so no z-buffer is needed.

Points with NaN/Inf, behind the camera, outside the image, nearer than ``min_range_m`` or beyond
``max_range_m`` are dropped and counted in :class:`ProjectionDrops`; points outside the map are
dropped (and counted) by :meth:`segue.mapping.SemanticMap.integrate`.

Both return a :class:`Projection`: it unpacks as the 3-tuple ``(points_map, features, drops)``
of the interface contract and also carries ``logits`` (the head's logits sampled with the same
bilinear weights, when the patch features hold them), ``ranges_m`` (camera-to-point) and ``uv``.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from segue.camera import PinholeCamera
from segue.config import check
from segue.frames import CameraFrame
from segue.perception.base import PatchFeatures
from segue.transforms import invert, transform_points


@dataclass(frozen=True)
class ProjectionConfig:
    """Which points are kept and how occlusion is resolved."""

    min_range_m: float = 0.2  #: nearer points (to the sensor) are dropped [m]
    max_range_m: float = 10.0  #: farther points are dropped [m]
    min_depth_m: float = 0.05  #: points with camera z below this are "behind the camera" [m]
    image_margin_px: float = 0.0  #: points this close to the image edge are dropped [px]
    zbuffer: bool = True  #: resolve occlusion at patch resolution (project_points)
    zbuffer_tolerance_m: float = 0.15  #: a point this much behind its patch's nearest is kept [m]
    zbuffer_tolerance_rel: float = 0.03  #: ... or this fraction of that depth, if larger
    zbuffer_dilation_patches: int = 0  #: take the nearest depth over (2k+1)^2 patches
    depth_stride_px: int = 4  #: project_depth uses every n-th pixel in u and v
    #: points higher than this above the ground are dropped [m]: a 2D map cell takes the
    #: features of what stands on it, not of the ceiling above it (inf keeps everything). The
    #: height is z in the map frame (z up, REP-103/105; 0 = the floor), or in the frame given as
    #: ``T_ground_map`` to the projection (the robot's ``base_footprint``: immune to a 3D SLAM's
    #: z drift)
    max_height_m: float = 2.0

    def __post_init__(self) -> None:
        check(0 <= self.min_range_m < self.max_range_m, "need 0 <= min_range_m < max_range_m")
        check(self.min_depth_m > 0, "min_depth_m must be > 0")
        check(self.image_margin_px >= 0, "image_margin_px must be >= 0")
        check(self.zbuffer_tolerance_m >= 0, "zbuffer_tolerance_m must be >= 0")
        check(self.zbuffer_tolerance_rel >= 0, "zbuffer_tolerance_rel must be >= 0")
        check(self.zbuffer_dilation_patches >= 0, "zbuffer_dilation_patches must be >= 0")
        check(self.depth_stride_px >= 1, "depth_stride_px must be >= 1")
        check(self.max_height_m > 0, "max_height_m must be > 0 (inf keeps every point)")


@dataclass
class ProjectionDrops:
    """Counts of points given, kept and dropped by one projection."""

    points_in: int = 0
    kept: int = 0
    nonfinite: int = 0  #: NaN/Inf coordinates (or depth)
    out_of_range: int = 0  #: nearer than min_range_m or beyond max_range_m
    behind_camera: int = 0
    outside_image: int = 0
    occluded: int = 0  #: behind a nearer surface in the same patch (z-buffer)
    above_height: int = 0  #: higher than max_height_m in the map frame (the ceiling)

    @property
    def dropped(self) -> int:
        return self.points_in - self.kept

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class Projection(tuple):
    """``(points_map, features, drops)`` with extra attributes ``logits``, ``ranges_m``, ``uv``,
    ``T_map_cam``.

    Unpacks as the contract's 3-tuple (like ``os.stat_result``); ``points_map`` (K, 3) float64 [m],
    ``features`` (K, N) float32, ``logits`` (K, M) float32 or None, ``ranges_m`` (K,) float64
    camera-to-point [m], ``uv`` (K, 2) float64 pixels, ``T_map_cam`` (4, 4) the camera's pose
    (for the semantic map's convergence checkpoints) or None.
    """

    logits: np.ndarray | None
    ranges_m: np.ndarray
    uv: np.ndarray
    T_map_cam: np.ndarray | None

    def __new__(cls, points_map, features, drops, logits, ranges_m, uv, T_map_cam=None):
        self = super().__new__(cls, (points_map, features, drops))
        self.logits = logits
        self.ranges_m = ranges_m
        self.uv = uv
        self.T_map_cam = T_map_cam
        return self

    @property
    def points_map(self) -> np.ndarray:
        return self[0]

    @property
    def features(self) -> np.ndarray:
        return self[1]

    @property
    def drops(self) -> ProjectionDrops:
        return self[2]


def _check_image(camera: PinholeCamera, pf: PatchFeatures) -> None:
    if tuple(pf.image_size) != (camera.height, camera.width):
        raise ValueError(f"patch features were computed on a {pf.image_size} image, the camera is "
                         f"({camera.height}, {camera.width})")


def _in_image(camera: PinholeCamera, uv: np.ndarray, margin: float) -> np.ndarray:
    inside = camera.in_image(uv)
    if margin > 0:
        u, v = uv[:, 0], uv[:, 1]
        with np.errstate(invalid="ignore"):
            inside &= ((u >= margin - 0.5) & (v >= margin - 0.5)
                       & (u < camera.width - 0.5 - margin) & (v < camera.height - 0.5 - margin))
    return inside


def _patch_minimum(pid: np.ndarray, depth: np.ndarray, size: int) -> np.ndarray:
    """Nearest depth per patch (inf where none): ``segue._core.patch_minimum`` (numpy's
    ``np.minimum.at`` to the bit, 30-50x faster than numpy 1.24's), or numpy itself."""
    from segue.perception.base import _core_module

    core = _core_module()
    if core is None or not hasattr(core, "patch_minimum"):
        zbuf = np.full(size, np.inf)
        np.minimum.at(zbuf, pid, depth)
        return zbuf
    return core.patch_minimum(np.ascontiguousarray(pid, dtype=np.int64),
                              np.ascontiguousarray(depth, dtype=np.float64), int(size))


def zbuffer_visible(pf: PatchFeatures, uv: np.ndarray, depth: np.ndarray,
                    config: ProjectionConfig) -> np.ndarray:
    """Mask of points not hidden behind a nearer point in the same patch (patch-res z-buffer)."""
    h, w = pf.grid_shape
    rc = pf.patch_of_pixel(uv)
    rows = np.clip(rc[:, 0], 0, h - 1)
    cols = np.clip(rc[:, 1], 0, w - 1)
    pid = rows * w + cols
    zbuf = _patch_minimum(pid, depth, h * w).reshape(h, w)
    k = config.zbuffer_dilation_patches
    if k > 0:
        padded = np.pad(zbuf, k, constant_values=np.inf)
        dil = np.full_like(zbuf, np.inf)
        for dr in range(2 * k + 1):
            for dc in range(2 * k + 1):
                dil = np.minimum(dil, padded[dr:dr + h, dc:dc + w])
        zbuf = dil
    nearest = zbuf[rows, cols]
    tol = np.maximum(config.zbuffer_tolerance_m, config.zbuffer_tolerance_rel * nearest)
    return depth <= nearest + tol


def project_points(points_sensor: np.ndarray, camera: PinholeCamera, T_cam_sensor: np.ndarray,
                   T_map_sensor: np.ndarray, patch_features: PatchFeatures,
                   config: ProjectionConfig | None = None,
                   T_ground_map: np.ndarray | None = None) -> Projection:
    """Features for the LiDAR points (K, 3, sensor frame) that the camera sees.

    ``camera`` holds CameraInfo intrinsics (plumb_bob distortion applied when projecting);
    ``T_cam_sensor`` maps sensor points into the camera's optical frame; ``T_map_sensor`` into
    the map frame. Ranges are measured from the sensor for the range limits, and from the
    camera for ``ranges_m``. ``T_ground_map`` (optional) maps map points into the ground frame
    whose z is the height tested against ``max_height_m`` (default: map z).
    """
    config = config or ProjectionConfig()
    _check_image(camera, patch_features)
    pts = np.asarray(points_sensor, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_sensor must be (K, 3), got {pts.shape}")
    drops = ProjectionDrops(points_in=len(pts))
    # Each stage keeps the points of the previous one by integer indices (`sel`: into the
    # in-range points `p`), and `p` itself is only gathered for the map transform at the end:
    # the same values reach every computation as when each stage copied all its arrays
    finite = np.isfinite(pts).all(axis=1)
    drops.nonfinite = len(pts) - int(np.count_nonzero(finite))
    p = pts if drops.nonfinite == 0 else pts[finite]
    r = np.linalg.norm(p, axis=1)
    ok = (r >= config.min_range_m) & (r <= config.max_range_m)
    drops.out_of_range = len(p) - int(np.count_nonzero(ok))
    if drops.out_of_range:
        p = p[ok]
    p_cam = transform_points(T_cam_sensor, p)
    sel = np.flatnonzero(p_cam[:, 2] > config.min_depth_m)
    drops.behind_camera = len(p) - len(sel)
    p_cam = p_cam[sel]
    uv, _ = camera.project(p_cam)
    inside = np.flatnonzero(_in_image(camera, uv, config.image_margin_px))
    drops.outside_image = len(sel) - len(inside)
    sel, p_cam, uv = sel[inside], p_cam[inside], uv[inside]
    if config.zbuffer and len(sel):
        vis = np.flatnonzero(zbuffer_visible(patch_features, uv, p_cam[:, 2], config))
        drops.occluded = len(sel) - len(vis)
        sel, p_cam, uv = sel[vis], p_cam[vis], uv[vis]
    points_map = transform_points(T_map_sensor, p[sel])
    low = np.flatnonzero(_height(points_map, T_ground_map) <= config.max_height_m)
    drops.above_height = len(points_map) - len(low)
    points_map, p_cam, uv = points_map[low], p_cam[low], uv[low]
    drops.kept = len(points_map)
    feats, logits = patch_features.sample(uv)
    ranges = np.linalg.norm(p_cam, axis=1)
    return Projection(points_map, feats, drops, logits, ranges, uv,
                      camera_pose_in_map(T_map_sensor, T_cam_sensor))


def _height(points_map: np.ndarray, T_ground_map: np.ndarray | None) -> np.ndarray:
    """Heights [m] of map points: map z, or z in the ground frame of ``T_ground_map``."""
    if T_ground_map is None:
        return points_map[:, 2]
    T = np.asarray(T_ground_map, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError("T_ground_map must be a finite 4x4 transform")
    return points_map @ T[2, :3] + T[2, 3]


def project_depth(frame: CameraFrame, patch_features: PatchFeatures,
                  config: ProjectionConfig | None = None,
                  T_ground_map: np.ndarray | None = None) -> Projection:
    """Features for every ``depth_stride_px``-th pixel of a depth image (RGB-D, simulators).

    ``frame.depth_m`` is depth along the optical axis [m] (NaN = none); ``frame.T_map_cam`` must
    be set. Ranges are camera-to-point. ``T_ground_map``: as for :func:`project_points`.
    """
    config = config or ProjectionConfig()
    camera = frame.camera
    _check_image(camera, patch_features)
    if frame.depth_m is None:
        raise ValueError("project_depth: the frame has no depth_m")
    if frame.T_map_cam is None:
        raise ValueError("project_depth: the frame has no T_map_cam")
    depth = np.asarray(frame.depth_m, dtype=np.float64)
    if depth.shape != (camera.height, camera.width):
        raise ValueError(f"depth shape {depth.shape} does not match the camera "
                         f"({camera.height}, {camera.width})")
    s = config.depth_stride_px
    v, u = np.mgrid[s // 2:camera.height:s, s // 2:camera.width:s]
    u = u.ravel()
    v = v.ravel()
    d = depth[v, u]
    drops = ProjectionDrops(points_in=d.size)
    finite = np.isfinite(d)
    drops.nonfinite = int((~finite).sum())
    u, v, d = u[finite], v[finite], d[finite]
    front = d > config.min_depth_m
    drops.behind_camera = int((~front).sum())
    u, v, d = u[front], v[front], d[front]
    uv = np.stack([u, v], axis=1).astype(np.float64)
    xy = camera.undistort_pixels(uv)
    p_cam = np.concatenate([xy * d[:, None], d[:, None]], axis=1)
    r = np.linalg.norm(p_cam, axis=1)
    ok = (r >= config.min_range_m) & (r <= config.max_range_m)
    drops.out_of_range = int((~ok).sum())
    uv, p_cam, r = uv[ok], p_cam[ok], r[ok]
    inside = _in_image(camera, uv, config.image_margin_px)
    drops.outside_image = int((~inside).sum())
    uv, p_cam, r = uv[inside], p_cam[inside], r[inside]
    T_map_cam = np.asarray(frame.T_map_cam, dtype=np.float64)
    points_map = transform_points(T_map_cam, p_cam)
    low = _height(points_map, T_ground_map) <= config.max_height_m
    drops.above_height = int((~low).sum())
    points_map, uv, r = points_map[low], uv[low], r[low]
    drops.kept = len(r)
    feats, logits = patch_features.sample(uv)
    return Projection(points_map, feats, drops, logits, r, uv, T_map_cam)


def camera_pose_in_map(T_map_sensor: np.ndarray, T_cam_sensor: np.ndarray) -> np.ndarray:
    """T_map_cam from the sensor's pose and the sensor-to-camera extrinsics."""
    return np.asarray(T_map_sensor) @ invert(np.asarray(T_cam_sensor))
