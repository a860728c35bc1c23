"""ROS messages <-> the package's numpy types, both ways (round trips are tested).

* ``nav_msgs/OccupancyGrid`` <-> :class:`segue.grid.OccupancyGrid` (same conventions: row-major
  from the lower-left cell, origin = lower-left corner, -1 unknown). Rotated origins are refused.
* ``segue/ScoreGrid`` <-> :class:`SemanticGrids` (score, converged, has_feature on a geometry);
  ``segue/ClassMap`` <-> int16 classes; :func:`resample_aligned` moves grids onto a grown one.
* ``sensor_msgs/PointCloud2`` <-> points (N, 3) float32 [+ ring (N,) uint16], written with the
  Velodyne driver's ``x y z intensity ring time`` layout and read from any layout that has
  ``x``, ``y``, ``z`` (any numeric type, either endianness, padded rows).
* ``sensor_msgs/Image`` <-> numpy for ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` (ZED), ``mono8``,
  ``mono16``, ``16UC1`` (labels), ``32FC1`` (depth [m]) and ``16UC1`` depth in mm on read.
* ``sensor_msgs/CameraInfo`` <-> :class:`segue.camera.PinholeCamera`.
* ``geometry_msgs`` transforms and poses <-> 4x4 ``T_a_b`` matrices; ``nav_msgs/Path``.

Large arrays are passed as bytes or numpy arrays (``rospy.numpy_msg`` messages work too), never
as Python lists.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import rospy
from geometry_msgs.msg import Pose, PoseStamped, Quaternion, Transform, TransformStamped
from nav_msgs.msg import MapMetaData, Path
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField

from segue.camera import PinholeCamera
from segue.grid import GridGeometry, OccupancyGrid
from segue.msg import ClassMap, ScoreGrid
from segue.transforms import make_T, rot_z

# ---------------------------------------------------------------------------------------------
# time
# ---------------------------------------------------------------------------------------------


def to_time(seconds: float) -> rospy.Time:
    """rospy.Time of a time in seconds (sim or wall)."""
    return rospy.Time.from_sec(max(0.0, float(seconds)))


def json_safe(v):
    """A JSON-safe copy of ``v``: numpy scalars become Python numbers, NaN/Inf become None
    (strict JSON has no NaN), tuples become lists."""
    if isinstance(v, dict):
        return {str(k): json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_safe(x) for x in v]
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        v = v.item()
    if isinstance(v, float) and not np.isfinite(v):
        return None
    return v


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


def resample_aligned(values: np.ndarray, src: GridGeometry, dst: GridGeometry,
                     fill) -> np.ndarray:
    """``values`` (on ``src``) copied onto the aligned grid ``dst``, ``fill`` elsewhere.

    ValueError if the grids do not share a resolution or their origins are not a whole number of
    cells apart (:meth:`GridGeometry.offset_of`).
    """
    values = np.asarray(values)
    out = np.full(dst.shape, fill, dtype=values.dtype)
    if src.size == 0 or dst.size == 0:
        return out
    dx, dy = dst.offset_of(src)  # src cell (i, j) is dst cell (i + dx, j + dy)
    x0, y0 = max(0, dx), max(0, dy)
    x1, y1 = min(dst.width, dx + src.width), min(dst.height, dy + src.height)
    if x1 > x0 and y1 > y0:
        out[y0:y1, x0:x1] = values[y0 - dy:y1 - dy, x0 - dx:x1 - dx]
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
    msg.fields = [
        PointField(name, VELODYNE_DTYPE.fields[name][1], dt, 1)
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
    order = ">" if msg.is_bigendian else "<"
    wanted = [n for n in ("x", "y", "z", "ring") if n in fields]
    spec = {"names": [], "formats": [], "offsets": [], "itemsize": step}
    for name in wanted:
        f = fields[name]
        if f.datatype not in _FIELD_DTYPES:
            raise ValueError(f"PointCloud2 field '{name}' has unknown datatype {f.datatype}")
        spec["names"].append(name)
        spec["formats"].append(np.dtype(_FIELD_DTYPES[f.datatype]).newbyteorder(order))
        spec["offsets"].append(int(f.offset))
    dtype = np.dtype(spec)
    rows = [np.ndarray((n_cols,), dtype=dtype, buffer=raw, offset=r * row_step)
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


def camera_from_msg(msg: CameraInfo) -> PinholeCamera:
    """PinholeCamera of a CameraInfo (K and D; ValueError for zero or invalid intrinsics)."""
    d = tuple(float(v) for v in msg.D)
    if len(d) not in (0, 4, 5, 8):  # some drivers send 14 (rational + thin prism): keep 8
        d = d[:8] if len(d) > 8 else (d + (0.0,) * 5)[:5]
    return PinholeCamera.from_camera_info(msg.width, msg.height, list(msg.K), d,
                                          msg.distortion_model or "plumb_bob")
