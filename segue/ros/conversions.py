"""ROS messages <-> the package's numpy types, both ways (round trips are tested).

* ``nav_msgs/OccupancyGrid`` <-> :class:`segue.grid.OccupancyGrid` (same conventions: row-major
  from the lower-left cell, origin = lower-left corner, -1 unknown). Rotated origins are refused.
* ``segue/ScoreGrid`` <-> :class:`SemanticGrids` (score, converged, has_feature on a geometry);
  ``segue/ClassMap`` <-> int16 classes; :func:`segue.grid.resample_aligned` moves grids onto a
  grown one.
* ``sensor_msgs/PointCloud2`` <-> points (N, 3) float32 [+ ring (N,) uint16], written with the
  Velodyne driver's ``x y z intensity ring time`` layout and read from any layout that has
  ``x``, ``y``, ``z`` (any numeric type, either endianness, padded rows).
* ``sensor_msgs/Image`` <-> numpy for ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` (ZED), ``mono8``,
  ``mono16``, ``16UC1`` (labels), ``32FC1`` (depth [m]) and ``16UC1`` depth in mm on read.
* ``sensor_msgs/CompressedImage`` (image_transport's ``compressed``: JPEG / PNG; and
  ``compressedDepth``: 32FC1 quantised inverse depth or 16UC1 mm, PNG) -> numpy, and back.
* ``sensor_msgs/CameraInfo`` <-> :class:`segue.camera.PinholeCamera`.
* ``geometry_msgs`` transforms and poses <-> 4x4 ``T_a_b`` matrices; ``nav_msgs/Path``.

Large arrays are passed as bytes or numpy arrays (``rospy.numpy_msg`` messages work too), never
as Python lists.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import rospy
from geometry_msgs.msg import Pose, PoseStamped, Quaternion, Transform, TransformStamped
from nav_msgs.msg import MapMetaData, Path
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2, PointField

from segue.camera import PinholeCamera
from segue.grid import GridGeometry, OccupancyGrid, resample_aligned
from segue.msg import ClassMap, ScoreGrid
from segue.results import json_safe as json_safe  # re-exported (older imports)
from segue.transforms import make_T, rot_z

# ---------------------------------------------------------------------------------------------
# time
# ---------------------------------------------------------------------------------------------


def to_time(seconds: float) -> rospy.Time:
    """rospy.Time of a time in seconds (sim or wall)."""
    return rospy.Time.from_sec(max(0.0, float(seconds)))




# ---------------------------------------------------------------------------------------------
# rotations and transforms
# ---------------------------------------------------------------------------------------------


def quaternion_from_R(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix, w >= 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        w, x = 0.25 * s, (R[2, 1] - R[1, 2]) / s
        y, z = (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x = (R[2, 1] - R[1, 2]) / s, 0.25 * s
        y, z = (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s
        y, z = 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s
        y, z = (R[1, 2] + R[2, 1]) / s, 0.25 * s
    q = np.array([x, y, z, w])
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def R_from_quaternion(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation matrix of a quaternion (normalised first; ValueError if it is zero or NaN)."""
    q = np.array([x, y, z, w], dtype=np.float64)
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"invalid quaternion {q.tolist()}")
    x, y, z, w = q / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def yaw_from_quaternion(q) -> float:
    """Yaw [rad] of a geometry_msgs/Quaternion (roll and pitch ignored)."""
    R = R_from_quaternion(q.x, q.y, q.z, q.w)
    return float(np.arctan2(R[1, 0], R[0, 0]))


def quaternion_msg(R: np.ndarray) -> Quaternion:
    x, y, z, w = quaternion_from_R(R)
    return Quaternion(x, y, z, w)


def yaw_quaternion_msg(yaw: float) -> Quaternion:
    return quaternion_msg(rot_z(float(yaw)))


def transform_to_T(t: Transform) -> np.ndarray:
    """4x4 matrix of a geometry_msgs/Transform (child -> parent, i.e. T_parent_child)."""
    r = t.rotation
    return make_T(R_from_quaternion(r.x, r.y, r.z, r.w),
                  (t.translation.x, t.translation.y, t.translation.z))


def T_to_transform(T: np.ndarray) -> Transform:
    msg = Transform()
    msg.translation.x, msg.translation.y, msg.translation.z = (float(v) for v in T[:3, 3])
    msg.rotation = quaternion_msg(T[:3, :3])
    return msg


def transform_stamped(parent: str, child: str, T_parent_child: np.ndarray,
                      stamp: rospy.Time) -> TransformStamped:
    """A tf2 TransformStamped placing ``child`` in ``parent``."""
    msg = TransformStamped()
    msg.header.frame_id = parent
    msg.header.stamp = stamp
    msg.child_frame_id = child
    msg.transform = T_to_transform(T_parent_child)
    return msg


def pose_to_T(p: Pose) -> np.ndarray:
    o = p.orientation
    return make_T(R_from_quaternion(o.x, o.y, o.z, o.w), (p.position.x, p.position.y,
                                                          p.position.z))


def T_to_pose(T: np.ndarray) -> Pose:
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in T[:3, 3])
    msg.orientation = quaternion_msg(T[:3, :3])
    return msg


def pose2d_to_pose(x: float, y: float, yaw: float) -> Pose:
    msg = Pose()
    msg.position.x, msg.position.y = float(x), float(y)
    msg.orientation = yaw_quaternion_msg(yaw)
    return msg


def pose_to_pose2d(p: Pose) -> tuple[float, float, float]:
    """(x, y, yaw) of a geometry_msgs/Pose."""
    return float(p.position.x), float(p.position.y), yaw_from_quaternion(p.orientation)


def path_msg(path_xy: np.ndarray, frame_id: str, stamp: rospy.Time,
             yaw_along: bool = True) -> Path:
    """nav_msgs/Path of (N, 2) map-frame points; orientations follow the path when asked."""
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    p = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    yaws = np.zeros(len(p))
    if yaw_along and len(p) > 1:
        d = np.diff(p, axis=0)
        yaws[:-1] = np.arctan2(d[:, 1], d[:, 0])
        yaws[-1] = yaws[-2]
    for (x, y), yaw in zip(p, yaws):
        ps = PoseStamped()
        ps.header = msg.header
        ps.pose = pose2d_to_pose(x, y, yaw)
        msg.poses.append(ps)
    return msg


def path_from_msg(msg: Path) -> np.ndarray:
    """(N, 2) positions of a nav_msgs/Path."""
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses],
                    dtype=np.float64).reshape(-1, 2)


# ---------------------------------------------------------------------------------------------
# grids
# ---------------------------------------------------------------------------------------------


def map_metadata(geometry: GridGeometry, stamp: rospy.Time | None = None) -> MapMetaData:
    info = MapMetaData()
    if stamp is not None:
        info.map_load_time = stamp
    info.resolution = float(geometry.resolution_m)
    info.width = geometry.width
    info.height = geometry.height
    info.origin.position.x = geometry.origin_x_m
    info.origin.position.y = geometry.origin_y_m
    info.origin.orientation.w = 1.0
    return info


def geometry_from_metadata(info: MapMetaData) -> GridGeometry:
    """The grid geometry of a MapMetaData; ValueError for a rotated origin."""
    o = info.origin.orientation
    if abs(o.x) > 1e-6 or abs(o.y) > 1e-6 or abs(yaw_from_quaternion(o)) > 1e-6:
        raise ValueError("rotated grid origins are not supported (origin orientation must be "
                         "the identity)")
    # float32 on the wire: take the shortest decimal that is this float32, so 0.05 stays 0.05
    resolution = float(np.format_float_positional(np.float32(info.resolution)))
    return GridGeometry(int(info.width), int(info.height), resolution,
                        float(info.origin.position.x), float(info.origin.position.y))


def occupancy_to_msg(grid: OccupancyGrid, frame_id: str, stamp: rospy.Time) -> OccupancyGridMsg:
    """nav_msgs/OccupancyGrid of a grid (data as bytes: fast to serialise)."""
    msg = OccupancyGridMsg()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.info = map_metadata(grid.geometry, stamp)
    msg.data = np.ascontiguousarray(grid.data, dtype=np.int8).reshape(-1)
    return msg


def occupancy_from_msg(msg: OccupancyGridMsg) -> OccupancyGrid:
    """:class:`OccupancyGrid` of a nav_msgs/OccupancyGrid (plain or numpy_msg)."""
    geometry = geometry_from_metadata(msg.info)
    data = _as_array(msg.data, np.int8)
    if data.size != geometry.size:
        raise ValueError(f"OccupancyGrid: {data.size} cells for a {geometry.width}x"
                         f"{geometry.height} grid")
    data = data.reshape(geometry.shape).copy()
    np.clip(data, -1, 100, out=data)  # values outside -1..100 (e.g. -128) are not valid cells
    return OccupancyGrid(data, geometry)


@dataclass
class SemanticGrids:
    """What a segue/ScoreGrid carries: the semantic map's per-cell views on one geometry."""

    geometry: GridGeometry
    score: np.ndarray  #: float32 (H, W): normalised entropy in [0, 1], 1 where no feature
    converged: np.ndarray  #: uint8 (H, W): 1 = converged (left out of pose scoring)
    has_feature: np.ndarray  #: bool (H, W): the cell holds a fused feature

    def __post_init__(self) -> None:
        shape = self.geometry.shape
        self.score = np.ascontiguousarray(self.score, dtype=np.float32)
        self.converged = np.ascontiguousarray(self.converged, dtype=np.uint8)
        self.has_feature = np.ascontiguousarray(self.has_feature, dtype=bool)
        for name in ("score", "converged", "has_feature"):
            if getattr(self, name).shape != shape:
                raise ValueError(f"SemanticGrids.{name}: shape {getattr(self, name).shape} does "
                                 f"not match the grid {shape}")

    def aligned_to(self, geometry: GridGeometry) -> SemanticGrids:
        """The same cells on another geometry (a grown or shifted occupancy grid): cells not
        covered score 1, are not converged and hold no feature. A geometry off this one's
        lattice (an external SLAM's sub-cell shift or another resolution, before the semantic
        mapper has followed it) takes, per cell, the cell under its centre."""
        if geometry == self.geometry:
            return self
        resample = resample_aligned if self.geometry.is_aligned_with(geometry) \
            else resample_nearest
        return SemanticGrids(geometry,
                             resample(self.score, self.geometry, geometry, 1.0),
                             resample(self.converged, self.geometry, geometry, 0),
                             resample(self.has_feature, self.geometry, geometry, False))


def resample_nearest(values: np.ndarray, src: GridGeometry, dst: GridGeometry,
                     fill) -> np.ndarray:
    """``values`` (on ``src``) sampled at the centres of ``dst``'s cells (any lattice)."""
    values = np.asarray(values)
    out = np.full(dst.shape, fill, dtype=values.dtype)
    if src.size == 0 or dst.size == 0:
        return out
    x, y = dst.cell_center(np.arange(dst.width), np.arange(dst.height))
    cx, _ = src.world_to_cell(x, np.zeros_like(x))
    _, cy = src.world_to_cell(np.zeros_like(y), y)
    okx = (cx >= 0) & (cx < src.width)
    oky = (cy >= 0) & (cy < src.height)
    out[np.ix_(oky, okx)] = values[np.ix_(cy[oky], cx[okx])]
    return out


def score_grid_to_msg(grids: SemanticGrids, frame_id: str, stamp: rospy.Time) -> ScoreGrid:
    """segue/ScoreGrid of the semantic grids."""
    msg = ScoreGrid()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.info = map_metadata(grids.geometry, stamp)
    msg.score = grids.score.reshape(-1)
    msg.converged = grids.converged.reshape(-1).tobytes()
    msg.has_feature = grids.has_feature.astype(np.uint8).reshape(-1).tobytes()
    return msg


def score_grid_from_msg(msg: ScoreGrid) -> SemanticGrids:
    """The grids of a segue/ScoreGrid (plain or numpy_msg). An empty ``has_feature`` (a publisher
    that does not fill it) is taken as ``score < 1``."""
    geometry = geometry_from_metadata(msg.info)
    score = _as_array(msg.score, np.float32)
    converged = _as_array(msg.converged, np.uint8)
    has = _as_array(msg.has_feature, np.uint8)
    n = geometry.size
    if score.size != n or converged.size != n or has.size not in (0, n):
        raise ValueError(f"ScoreGrid: {score.size} scores / {converged.size} converged / "
                         f"{has.size} feature flags for a {geometry.width}x{geometry.height} grid")
    score = score.reshape(geometry.shape).copy()
    has_feature = has.reshape(geometry.shape) != 0 if has.size else score < 1.0
    return SemanticGrids(geometry, score, converged.reshape(geometry.shape).copy(), has_feature)


def class_map_to_msg(classes: np.ndarray, geometry: GridGeometry, frame_id: str,
                     stamp: rospy.Time) -> ClassMap:
    """segue/ClassMap: int16 (H, W) argmax classes, -1 where no feature."""
    classes = np.asarray(classes, dtype=np.int16)
    if classes.shape != geometry.shape:
        raise ValueError(f"classes {classes.shape} do not match the grid {geometry.shape}")
    msg = ClassMap()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.info = map_metadata(geometry, stamp)
    msg.classes = np.ascontiguousarray(classes).reshape(-1)
    return msg


def class_map_from_msg(msg: ClassMap) -> tuple[np.ndarray, GridGeometry]:
    """(int16 (H, W) classes, geometry) of a segue/ClassMap."""
    geometry = geometry_from_metadata(msg.info)
    classes = _as_array(msg.classes, np.int16)
    if classes.size != geometry.size:
        raise ValueError(f"ClassMap: {classes.size} cells for a {geometry.width}x"
                         f"{geometry.height} grid")
    return classes.reshape(geometry.shape).copy(), geometry


def _as_array(data, dtype) -> np.ndarray:
    """numpy view of a message array field: bytes, numpy array, or a list/tuple of numbers."""
    if isinstance(data, (bytes, bytearray, memoryview)):
        return np.frombuffer(data, dtype=dtype)
    return np.asarray(data, dtype=dtype).reshape(-1)


# ---------------------------------------------------------------------------------------------
# point clouds
# ---------------------------------------------------------------------------------------------

_FIELD_DTYPES = {
    PointField.INT8: np.int8, PointField.UINT8: np.uint8, PointField.INT16: np.int16,
    PointField.UINT16: np.uint16, PointField.INT32: np.int32, PointField.UINT32: np.uint32,
    PointField.FLOAT32: np.float32, PointField.FLOAT64: np.float64,
}

#: The layout written by :func:`cloud_to_msg` (velodyne_pointcloud's XYZIRT, 22 bytes a point).
VELODYNE_DTYPE = np.dtype({
    "names": ["x", "y", "z", "intensity", "ring", "time"],
    "formats": ["<f4", "<f4", "<f4", "<f4", "<u2", "<f4"],
    "offsets": [0, 4, 8, 12, 16, 18],
    "itemsize": 22,
})


def cloud_to_msg(points: np.ndarray, frame_id: str, stamp: rospy.Time,
                 ring: np.ndarray | None = None, intensity: np.ndarray | None = None,
                 time_s: np.ndarray | None = None) -> PointCloud2:
    """An unorganised PointCloud2 with the Velodyne driver's fields.

    ``points`` (N, 3) [m, ``frame_id``]; ``ring`` (N,) beam index (0 = lowest); ``intensity``
    (N,) (0 when not given); ``time_s`` (N,) offset from the stamp [s] (0: one instant).
    """
    p = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    n = len(p)
    buf = np.zeros(n, dtype=VELODYNE_DTYPE)
    buf["x"], buf["y"], buf["z"] = p[:, 0], p[:, 1], p[:, 2]
    for name, values in (("ring", ring), ("intensity", intensity), ("time", time_s)):
        if values is not None:
            values = np.asarray(values).reshape(-1)
            if len(values) != n:
                raise ValueError(f"{name}: {len(values)} values for {n} points")
            buf[name] = values
    msg = PointCloud2()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.height = 1
    msg.width = n
    layout = VELODYNE_DTYPE.fields
    assert layout is not None  # a structured dtype
    msg.fields = [
        PointField(name, layout[name][1], dt, 1)
        for name, dt in (("x", PointField.FLOAT32), ("y", PointField.FLOAT32),
                         ("z", PointField.FLOAT32), ("intensity", PointField.FLOAT32),
                         ("ring", PointField.UINT16), ("time", PointField.FLOAT32))
    ]
    msg.is_bigendian = False
    msg.point_step = VELODYNE_DTYPE.itemsize
    msg.row_step = msg.point_step * n
    msg.is_dense = bool(np.isfinite(p).all())
    msg.data = buf.tobytes()
    return msg


def cloud_from_msg(msg: PointCloud2, finite_only: bool = True
                   ) -> tuple[np.ndarray, np.ndarray | None]:
    """(points (N, 3) float32, ring (N,) uint16 or None) of a PointCloud2.

    Reads ``x``, ``y``, ``z`` of any numeric type at their offsets (padded rows, either
    endianness); ``finite_only`` drops points with a NaN/Inf coordinate. ValueError when a
    coordinate field is missing or the buffer is shorter than the header says.
    """
    fields = {f.name: f for f in msg.fields}
    for name in ("x", "y", "z"):
        if name not in fields:
            raise ValueError(f"PointCloud2 has no '{name}' field (fields: {sorted(fields)})")
    n_rows, n_cols = int(msg.height), int(msg.width)
    step, row_step = int(msg.point_step), int(msg.row_step)
    raw = np.frombuffer(msg.data, dtype=np.uint8) if not isinstance(msg.data, np.ndarray) \
        else msg.data.view(np.uint8).reshape(-1)
    if n_rows * n_cols == 0:
        return np.zeros((0, 3), np.float32), (np.zeros(0, np.uint16) if "ring" in fields
                                               else None)
    if row_step < n_cols * step or len(raw) < (n_rows - 1) * row_step + n_cols * step:
        raise ValueError(f"PointCloud2: {len(raw)} data bytes for {n_rows} rows x {n_cols} "
                         f"points of {step} bytes (row_step {row_step})")
    order: Literal[">", "<"] = ">" if msg.is_bigendian else "<"
    wanted = [n for n in ("x", "y", "z", "ring") if n in fields]
    names: list[str] = []
    formats: list[np.dtype] = []
    offsets: list[int] = []
    for name in wanted:
        f = fields[name]
        if f.datatype not in _FIELD_DTYPES:
            raise ValueError(f"PointCloud2 field '{name}' has unknown datatype {f.datatype}")
        size = np.dtype(_FIELD_DTYPES[f.datatype]).itemsize
        if int(f.count) < 1 or int(f.offset) + size > step:
            raise ValueError(f"PointCloud2 field '{name}' (offset {f.offset}, {size} bytes, "
                             f"count {f.count}) does not fit a point of {step} bytes")
        names.append(name)
        formats.append(np.dtype(_FIELD_DTYPES[f.datatype]).newbyteorder(order))
        offsets.append(int(f.offset))
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    rows: list[np.ndarray] = [
        np.ndarray((n_cols,), dtype=dtype, buffer=raw, offset=r * row_step)
        for r in range(n_rows)]
    arr = rows[0] if n_rows == 1 else np.concatenate(rows)
    pts = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(np.float32)
    ring = arr["ring"].astype(np.uint16) if "ring" in fields else None
    if finite_only:
        ok = np.isfinite(pts).all(axis=1)
        if not ok.all():
            pts = pts[ok]
            ring = ring[ok] if ring is not None else None
    return np.ascontiguousarray(pts), ring


# ---------------------------------------------------------------------------------------------
# images and camera info
# ---------------------------------------------------------------------------------------------

#: encoding -> (numpy dtype, channels)
_ENCODINGS = {
    "rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "rgba8": (np.uint8, 4), "bgra8": (np.uint8, 4),
    "mono8": (np.uint8, 1), "8UC1": (np.uint8, 1), "8UC3": (np.uint8, 3),
    "mono16": (np.uint16, 1), "16UC1": (np.uint16, 1), "32FC1": (np.float32, 1),
}


def image_to_msg(array: np.ndarray, encoding: str, frame_id: str, stamp: rospy.Time) -> Image:
    """sensor_msgs/Image of an (H, W) or (H, W, C) array (little endian, no row padding)."""
    if encoding not in _ENCODINGS:
        raise ValueError(f"unsupported encoding {encoding!r}; supported: {sorted(_ENCODINGS)}")
    dtype, channels = _ENCODINGS[encoding]
    a = np.asarray(array)
    if a.dtype != dtype:
        raise ValueError(f"{encoding} needs {np.dtype(dtype).name} pixels, got {a.dtype}")
    if (channels == 1 and a.ndim != 2) or (channels > 1 and (a.ndim != 3 or
                                                             a.shape[2] != channels)):
        want = "(H, W)" if channels == 1 else f"(H, W, {channels})"
        raise ValueError(f"{encoding} needs shape {want}, got {a.shape}")
    msg = Image()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.height, msg.width = int(a.shape[0]), int(a.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = False
    msg.step = msg.width * channels * np.dtype(dtype).itemsize
    msg.data = np.ascontiguousarray(a, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()
    return msg


def image_from_msg(msg: Image) -> np.ndarray:
    """The pixels of an Image as (H, W) or (H, W, C) in the message's own channel order."""
    if msg.encoding not in _ENCODINGS:
        raise ValueError(f"unsupported encoding {msg.encoding!r}; supported: "
                         f"{sorted(_ENCODINGS)}")
    dtype, channels = _ENCODINGS[msg.encoding]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * channels * dt.itemsize
    raw = np.frombuffer(msg.data, dtype=np.uint8) if not isinstance(msg.data, np.ndarray) \
        else msg.data.view(np.uint8).reshape(-1)
    if h and (step < row or len(raw) < (h - 1) * step + row):
        raise ValueError(f"Image: {len(raw)} bytes for {h} rows of {row} bytes (step {step})")
    rows = np.lib.stride_tricks.as_strided(raw, shape=(h, row), strides=(step, 1))
    pixels = np.ascontiguousarray(rows).view(dt).astype(dtype, copy=False)
    shape = (h, w) if channels == 1 else (h, w, channels)
    return pixels.reshape(shape)


def rgb_from_msg(msg: Image) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a colour or mono image (bgr/bgra are reordered, alpha dropped)."""
    a = image_from_msg(msg)
    e = msg.encoding
    if e in ("rgb8", "8UC3"):
        return a
    if e == "bgr8":
        return np.ascontiguousarray(a[:, :, ::-1])
    if e == "rgba8":
        return np.ascontiguousarray(a[:, :, :3])
    if e == "bgra8":
        return np.ascontiguousarray(a[:, :, 2::-1])
    if e in ("mono8", "8UC1"):
        return np.repeat(a[:, :, None], 3, axis=2)
    raise ValueError(f"not a colour image: {e!r}")


def depth_from_msg(msg: Image) -> np.ndarray:
    """(H, W) float32 depth [m] of a 32FC1 image [m] or a 16UC1 image [mm] (0 -> NaN)."""
    a = image_from_msg(msg)
    if msg.encoding == "32FC1":
        return a.astype(np.float32, copy=False)
    if msg.encoding in ("16UC1", "mono16"):
        d = a.astype(np.float32) * 1e-3
        d[a == 0] = np.nan
        return d
    raise ValueError(f"not a depth image: {msg.encoding!r} (32FC1 in m or 16UC1 in mm)")


# ---------------------------------------------------------------------------------------------
# sensor_msgs/CompressedImage: image_transport's "compressed" and "compressedDepth" formats
# ---------------------------------------------------------------------------------------------
#: compressed_depth_image_transport's header before the PNG: int32 format, float32 quant A, B
_DEPTH_HEADER = np.dtype([("format", "<i4"), ("quant_a", "<f4"), ("quant_b", "<f4")])


def _cv2():
    import cv2  # python3-opencv (Debian) / OpenCV 4.2 on Noetic

    return cv2


def compressed_image_to_msg(array: np.ndarray, encoding: str, frame_id: str, stamp: rospy.Time,
                            fmt: str = "jpeg", jpeg_quality: int = 90) -> CompressedImage:
    """CompressedImage as compressed_image_transport writes it: colour is compressed as bgr8,
    ``format`` is ``"<encoding>; <jpeg|png> compressed bgr8"`` (mono: ``... compressed mono8``)."""
    cv2 = _cv2()
    if fmt not in ("jpeg", "png"):
        raise ValueError(f"format must be 'jpeg' or 'png', got {fmt!r}")
    a = np.asarray(array)
    if encoding in ("rgb8", "bgr8"):
        bgr = a[:, :, ::-1] if encoding == "rgb8" else a
        target = "bgr8"
    elif encoding == "mono8":
        bgr, target = a, "mono8"
    else:
        raise ValueError(f"compressed images of {encoding!r} are not written (rgb8, bgr8, mono8)")
    params = [int(cv2.IMWRITE_JPEG_QUALITY), int(jpeg_quality)] if fmt == "jpeg" else []
    ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", np.ascontiguousarray(bgr), params)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {a.shape} image as {fmt}")
    msg = CompressedImage()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.format = f"{encoding}; {fmt} compressed {target}"
    msg.data = buf.tobytes()
    return msg


def _compressed_bytes(msg: CompressedImage) -> np.ndarray:
    data = msg.data
    if isinstance(data, np.ndarray):
        return data.view(np.uint8).reshape(-1)
    return np.frombuffer(bytes(data) if not isinstance(data, (bytes, bytearray)) else data,
                         dtype=np.uint8)


def compressed_image_from_msg(msg: CompressedImage) -> np.ndarray:
    """Decoded pixels of a JPEG or PNG CompressedImage: (H, W, 3) uint8 **RGB** for colour,
    (H, W) for mono. Every ``format`` image_transport writes is read: ``"jpeg"`` / ``"png"``
    (old drivers), ``"bgr8; jpeg compressed bgr8"``, ``"rgb8; png compressed bgr8"`` and so on.
    ``compressedDepth`` messages are refused (see :func:`compressed_depth_from_msg`)."""
    fmt = (msg.format or "").lower()
    if "compresseddepth" in fmt:
        raise ValueError(f"CompressedImage format {msg.format!r} is a depth image: subscribe it "
                         "as depth (depth_image_transport: compressedDepth)")
    if fmt and "jpeg" not in fmt and "jpg" not in fmt and "png" not in fmt:
        raise ValueError(f"CompressedImage format {msg.format!r}: only JPEG and PNG are read")
    raw = _compressed_bytes(msg)
    if raw.size == 0:
        raise ValueError("CompressedImage without data")
    cv2 = _cv2()
    img = cv2.imdecode(raw, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"CompressedImage ({msg.format!r}, {raw.size} bytes) does not decode")
    if img.ndim == 2:
        return img
    if img.dtype != np.uint8:
        raise ValueError(f"CompressedImage decodes to {img.dtype} pixels, not 8-bit colour")
    if img.shape[2] == 4:
        img = img[:, :, :3]
    return np.ascontiguousarray(img[:, :, ::-1])  # OpenCV decodes to BGR


def compressed_rgb_from_msg(msg: CompressedImage) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a JPEG / PNG CompressedImage (mono is repeated to 3 channels)."""
    a = compressed_image_from_msg(msg)
    if a.ndim == 2:
        if a.dtype != np.uint8:
            raise ValueError(f"not a colour image: {a.dtype} mono CompressedImage")
        return np.repeat(a[:, :, None], 3, axis=2)
    return a


def compressed_depth_to_msg(depth_m: np.ndarray, frame_id: str, stamp: rospy.Time,
                            encoding: str = "32FC1", depth_max_m: float = 10.0,
                            depth_quantization: float = 100.0) -> CompressedImage:
    """CompressedImage as compressed_depth_image_transport writes it (PNG; the 12-byte header).

    32FC1: inverse depth quantised to uint16 with its defaults (depth_max 10 m, quantisation
    100), invalid / out-of-range pixels 0. 16UC1: the depth in mm as a 16-bit PNG."""
    cv2 = _cv2()
    d = np.asarray(depth_m, dtype=np.float32)
    header = np.zeros(1, dtype=_DEPTH_HEADER)
    if encoding == "32FC1":
        qa = depth_quantization * (depth_quantization + 1.0)
        qb = 1.0 - qa / depth_max_m
        ok = np.isfinite(d) & (d > 0) & (d < depth_max_m)
        inv = np.zeros(d.shape, np.uint16)
        inv[ok] = (qa / d[ok] + qb).astype(np.uint16)
        png = inv
        header["quant_a"], header["quant_b"] = qa, qb
    elif encoding == "16UC1":
        mm = np.where(np.isfinite(d), np.round(d * 1000.0), 0.0)
        png = np.clip(mm, 0, 65535).astype(np.uint16)
    else:
        raise ValueError(f"compressedDepth is 32FC1 or 16UC1, not {encoding!r}")
    ok, buf = cv2.imencode(".png", png)
    if not ok:
        raise ValueError("OpenCV could not encode the depth PNG")
    msg = CompressedImage()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.format = f"{encoding}; compressedDepth png"
    msg.data = header.tobytes() + buf.tobytes()
    return msg


def compressed_depth_from_msg(msg: CompressedImage) -> np.ndarray:
    """(H, W) float32 depth [m] of a compressedDepth CompressedImage (0 / invalid -> NaN).

    ``format`` ``"32FC1; compressedDepth[ png]"`` (quantised inverse depth, decoded with the
    header's quantisation parameters) or ``"16UC1; compressedDepth[ png]"`` (mm). RVL (newer
    compressed_depth_image_transport) is refused with a clear error."""
    fmt = msg.format or ""
    enc = fmt.split(";")[0].strip()
    if "compresseddepth" not in fmt.lower():
        raise ValueError(f"CompressedImage format {fmt!r} is not compressedDepth")
    if "rvl" in fmt.lower():
        raise ValueError(f"CompressedImage format {fmt!r}: RVL is not supported (use png)")
    raw = _compressed_bytes(msg)
    n = _DEPTH_HEADER.itemsize
    if raw.size <= n:
        raise ValueError(f"compressedDepth message of {raw.size} bytes: no image after the "
                         f"{n}-byte header")
    header = np.frombuffer(raw[:n].tobytes(), dtype=_DEPTH_HEADER)[0]
    cv2 = _cv2()
    img = cv2.imdecode(np.ascontiguousarray(raw[n:]), cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 2 or img.dtype != np.uint16:
        raise ValueError(f"compressedDepth ({fmt!r}): the PNG does not decode to 16-bit mono")
    if enc == "32FC1":
        qa, qb = float(header["quant_a"]), float(header["quant_b"])
        out = np.full(img.shape, np.nan, np.float32)
        ok = img > 0
        out[ok] = qa / (img[ok].astype(np.float32) - qb)
        return out
    if enc in ("16UC1", "mono16"):
        out = img.astype(np.float32) * 1e-3
        out[img == 0] = np.nan
        return out
    raise ValueError(f"compressedDepth encoding {enc!r}: 32FC1 [m] or 16UC1 [mm] expected")


def _is_compressed(msg) -> bool:
    return getattr(msg, "_type", "") == "sensor_msgs/CompressedImage"


def rgb_from_any(msg) -> np.ndarray:
    """RGB of an Image or a CompressedImage (the semantic mapper takes either)."""
    if _is_compressed(msg):
        return compressed_rgb_from_msg(msg)
    return rgb_from_msg(msg)


def depth_from_any(msg) -> np.ndarray:
    """Depth [m] of an Image (32FC1 / 16UC1) or a compressedDepth CompressedImage."""
    if _is_compressed(msg):
        return compressed_depth_from_msg(msg)
    return depth_from_msg(msg)


def camera_info_to_msg(camera: PinholeCamera, frame_id: str, stamp: rospy.Time) -> CameraInfo:
    """CameraInfo (K, D, R = I, P = [K | 0]) of a pinhole camera."""
    msg = CameraInfo()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.width, msg.height = camera.width, camera.height
    model = camera.distortion_model or "plumb_bob"
    msg.distortion_model = "plumb_bob" if model == "none" else model
    d = list(camera.distortion)
    if msg.distortion_model == "plumb_bob":
        d = (d + [0.0] * 5)[:5]
    msg.D = [float(v) for v in d]
    msg.K = [float(v) for v in camera.K.reshape(-1)]
    msg.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.P = [camera.fx, 0.0, camera.cx, 0.0, 0.0, camera.fy, camera.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


#: the largest image side a camera_info or image may claim [px] (16K video is 15360 wide)
MAX_IMAGE_SIDE_PX = 32768


def validate_camera_info(msg: CameraInfo) -> None:
    """ValueError naming the problem when a CameraInfo cannot describe a camera: a size of 0 or
    past :data:`MAX_IMAGE_SIDE_PX`, K not 9 finite numbers, fx or fy not > 0, a non-finite
    principal point or distortion coefficient."""
    w, h = int(msg.width), int(msg.height)
    if not (0 < w <= MAX_IMAGE_SIDE_PX and 0 < h <= MAX_IMAGE_SIDE_PX):
        raise ValueError(f"camera_info: size {w} x {h} px is not in 1..{MAX_IMAGE_SIDE_PX}")
    K = np.asarray(msg.K, dtype=np.float64).reshape(-1)
    if K.size != 9:
        raise ValueError(f"camera_info: K has {K.size} values, not 9")
    names = ("fx", "K[1]", "cx", "K[3]", "fy", "cy", "K[6]", "K[7]", "K[8]")
    bad = [f"{n} = {v}" for n, v in zip(names, K) if not np.isfinite(v)]
    if bad:
        raise ValueError(f"camera_info: non-finite intrinsics: {', '.join(bad)}")
    if not (K[0] > 0 and K[4] > 0):
        raise ValueError(f"camera_info: fx = {K[0]} and fy = {K[4]} must be > 0")
    D = np.asarray(msg.D, dtype=np.float64).reshape(-1)
    bad = [f"D[{i}] = {v}" for i, v in enumerate(D) if not np.isfinite(v)]
    if bad:
        raise ValueError(f"camera_info: non-finite distortion: {', '.join(bad)}")


def check_image_size(image, camera: PinholeCamera, what: str = "image") -> None:
    """ValueError when an image's size differs from its camera's (``what`` names the image).
    ``image`` is a sensor_msgs/Image or decoded pixels (an array, rows x columns first): a
    CompressedImage carries no size, so it is checked once decoded."""
    if isinstance(image, np.ndarray):
        width, height = int(image.shape[1]), int(image.shape[0])
    else:
        width, height = int(image.width), int(image.height)
    if (width, height) != (camera.width, camera.height):
        raise ValueError(f"{what} is {width} x {height} px, camera_info says "
                         f"{camera.width} x {camera.height}")


def camera_from_msg(msg: CameraInfo) -> PinholeCamera:
    """PinholeCamera of a CameraInfo (K and D; ValueError for zero, non-finite or otherwise
    invalid intrinsics, see :func:`validate_camera_info`)."""
    validate_camera_info(msg)
    d = tuple(float(v) for v in msg.D)
    if len(d) not in (0, 4, 5, 8):  # some drivers send 14 (rational + thin prism): keep 8
        d = d[:8] if len(d) > 8 else (d + (0.0,) * 5)[:5]
    return PinholeCamera.from_camera_info(msg.width, msg.height, list(msg.K), d,
                                          msg.distortion_model or "plumb_bob")
