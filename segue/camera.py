"""Pinhole camera with the ``sensor_msgs/CameraInfo`` fields and plumb_bob distortion.

Points are in the camera's optical frame (z forward, x right, y down). Pixel (u, v) has u along
the image columns and v along the rows; pixel centres are at integer coordinates, as OpenCV.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from segue.config import check


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics as in CameraInfo: K = [fx 0 cx; 0 fy cy; 0 0 1], D = (k1, k2, p1, p2, k3)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))
    distortion_model: str = "plumb_bob"

    def __post_init__(self) -> None:
        check(self.width > 0 and self.height > 0, "camera width and height must be > 0")
        check(self.fx > 0 and self.fy > 0, "camera fx and fy must be > 0")
        check(
            self.distortion_model in ("plumb_bob", "rational_polynomial", "none", ""),
            f"unsupported distortion_model {self.distortion_model!r} (plumb_bob or none)",
        )
        d = tuple(float(v) for v in self.distortion)
        check(len(d) in (0, 4, 5, 8), "distortion must have 0, 4, 5 or 8 coefficients")
        object.__setattr__(self, "distortion", d)

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_rad: float) -> PinholeCamera:
        """Undistorted camera with square pixels and the principal point at the image centre."""
        f = (width / 2.0) / np.tan(hfov_rad / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @classmethod
    def from_camera_info(cls, width: int, height: int, K: Sequence[float], D: Sequence[float],
                         distortion_model: str = "plumb_bob") -> PinholeCamera:
        k = np.asarray(K, dtype=np.float64).reshape(3, 3)
        return cls(int(width), int(height), k[0, 0], k[1, 1], k[0, 2], k[1, 2], tuple(D),
                   distortion_model or "plumb_bob")

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def hfov_rad(self) -> float:
        return float(2.0 * np.arctan2(self.width / 2.0, self.fx))

    @property
    def has_distortion(self) -> bool:
        return any(abs(v) > 0.0 for v in self.distortion)

    def project(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N, 2) of optical-frame points and a mask of those in front (z > 0).

        Points behind the camera get NaN coordinates. Inside-the-image tests are the caller's
        (see :meth:`in_image`).
        """
        p = np.asarray(points_cam, dtype=np.float64)
        z = p[:, 2]
        front = z > 1e-9
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(front, p[:, 0] / z, np.nan)
            y = np.where(front, p[:, 1] / z, np.nan)
        if self.has_distortion:
            x, y = self._distort(x, y)
        uv = np.stack([self.fx * x + self.cx, self.fy * y + self.cy], axis=1)
        return uv, front

    def in_image(self, uv: np.ndarray) -> np.ndarray:
        """Pixels whose centre-based coordinates fall inside the image."""
        u, v = uv[:, 0], uv[:, 1]
        with np.errstate(invalid="ignore"):
            return (u >= -0.5) & (v >= -0.5) & (u < self.width - 0.5) & (v < self.height - 0.5)

    def _distort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = list(self.distortion) + [0.0] * (8 - len(self.distortion))
        k1, k2, p1, p2, k3, k4, k5, k6 = d
        r2 = x * x + y * y
        radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return xd, yd

    def undistort_pixels(self, uv: np.ndarray, iterations: int = 20) -> np.ndarray:
        """Normalised image coordinates (x, y) = (X/Z, Y/Z) (N, 2) of pixels (N, 2).

        Inverts :meth:`project`'s distortion by fixed-point iteration (as OpenCV's
        ``undistortPoints``); exact when the camera has no distortion.
        """
        uv = np.asarray(uv, dtype=np.float64)
        xd = (uv[:, 0] - self.cx) / self.fx
        yd = (uv[:, 1] - self.cy) / self.fy
        if not self.has_distortion:
            return np.stack([xd, yd], axis=1)
        d = list(self.distortion) + [0.0] * (8 - len(self.distortion))
        k1, k2, p1, p2, k3, k4, k5, k6 = d
        x: np.ndarray = xd.copy()
        y: np.ndarray = yd.copy()
        for _ in range(iterations):
            r2 = x * x + y * y
            icdist = (1 + r2 * (k4 + r2 * (k5 + r2 * k6))) / (1 + r2 * (k1 + r2 * (k2 + r2 * k3)))
            dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            x = (xd - dx) * icdist
            y = (yd - dy) * icdist
        return np.stack([x, y], axis=1)

    def pixel_rays(self) -> np.ndarray:
        """Unit-z rays (H, W, 3) through every pixel centre of an undistorted image."""
        u, v = np.meshgrid(np.arange(self.width), np.arange(self.height))
        x = (u - self.cx) / self.fx
        y = (v - self.cy) / self.fy
        return np.stack([x, y, np.ones_like(x)], axis=-1)


@dataclass(frozen=True)
class CameraModel:
    """A camera as its datasheet states it, reduced to the rectified pinhole image the mappers
    see: image size and the vertical field of view; the horizontal one follows from the aspect
    ratio (a rectified pinhole image cannot keep a datasheet's "max" horizontal and vertical
    field of view at once)."""

    name: str
    width: int  #: image columns [px]
    height: int  #: image rows [px]
    vfov_deg: float  #: vertical field of view [deg]

    def __post_init__(self) -> None:
        check(self.width > 0 and self.height > 0, "camera width and height must be > 0")
        check(0.0 < self.vfov_deg < 180.0, "vfov_deg must be in (0, 180)")

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view of the square-pixel pinhole image [deg]."""
        half_v = np.radians(self.vfov_deg) / 2.0
        return float(np.degrees(2.0 * np.arctan(np.tan(half_v) * self.width / self.height)))

    @property
    def hfov_rad(self) -> float:
        return float(np.radians(self.hfov_deg))

    def pinhole(self) -> PinholeCamera:
        return PinholeCamera.from_hfov(self.width, self.height, self.hfov_rad)


#: The paper's camera, the one camera model of the package: a Stereolabs ZED 2i with its standard
#: 2.1 mm lens (the datasheet: 110 (H) x 70 (V) x 120 (D) degrees "max" field of view, 16:9
#: HD720 at 1280 x 720), at half resolution (640 x 360, what the feature extractor needs). The
#: datasheet's 110 x 70 degrees are those of the raw sensor; the rectified 16:9 pinhole image
#: keeps the 70 degree vertical field of view, so its horizontal one is
#: 2 atan(16/9 tan 35 deg) = 102.4 degrees (the ZED SDK's rectified HD720 calibration has about
#: the same, fx near 530 px at 1280 columns). The simulated camera (``segue.sim.sensors.
#: CameraConfig``), the view model of pose scoring (``segue.exploration.scores.ViewSettings``,
#: ``config/view.yaml``) and the docs take their field of view from here.
ZED2I = CameraModel("ZED 2i, 2.1 mm lens, HD720 rectified, half resolution", 640, 360, 70.0)
