"""Rigid transforms as 4x4 homogeneous numpy matrices.

Naming follows voxblox: ``T_a_b`` maps points from frame b into frame a (``p_a = T_a_b @ p_b``),
so ``T_a_c = T_a_b @ T_b_c``. Points are (N, 3) arrays; 2D poses are (x, y, yaw) with yaw in
radians, counter-clockwise from +x (REP-103).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # numpy.typing needs numpy >= 1.20 at runtime; annotations only
    import numpy.typing as npt


def make_T(R: np.ndarray | None = None, t: npt.ArrayLike = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Homogeneous transform from a 3x3 rotation and a translation."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = t
    return T


def rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(pitch: float) -> np.ndarray:
    c, s = np.cos(pitch), np.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_x(roll: float) -> np.ndarray:
    c, s = np.cos(roll), np.sin(roll)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rpy_to_R(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation of fixed-axis roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)), as URDF/SDF."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def pose_to_T(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Transform of an SDF/URDF pose ``x y z roll pitch yaw``."""
    return make_T(rpy_to_R(roll, pitch, yaw), (x, y, z))


def pose2d_to_T(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    """Transform of a planar pose (the robot base on the floor)."""
    return make_T(rot_z(yaw), (x, y, z))


def T_to_pose2d(T: np.ndarray) -> tuple[float, float, float]:
    """(x, y, yaw) of a transform, ignoring roll and pitch."""
    return float(T[0, 3]), float(T[1, 3]), float(np.arctan2(T[1, 0], T[0, 0]))


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform."""
    R = T[:3, :3]
    Ti = np.eye(4)
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ T[:3, 3]
    return Ti


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply ``T`` to (N, 3) points."""
    points = np.asarray(points, dtype=np.float64)
    return points @ T[:3, :3].T + T[:3, 3]


def wrap_angle(a: npt.ArrayLike) -> Any:
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


#: Rotation from a camera's body frame (x forward, y left, z up; REP-103) to its optical frame
#: (z forward, x right, y down; REP-103 "_optical"): ``p_optical = R_OPTICAL_BODY @ p_body``.
R_OPTICAL_BODY = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
