"""Sensor data passed between the simulator (or ROS conversions) and the mappers.

These are plain numpy containers, the same whether the data came from the headless simulator, a
rosbag, or the robot. Frames follow REP-103/105: ``map``, ``odom``, ``base_link``, ``velodyne``,
``camera_link`` and the optical frame ``camera_optical_frame`` (z forward, x right, y down).

ADE20K labels: class indices 0..149 in the code (mmseg order, 0 = wall). A 16-bit label *image*
stores index + 1, with 0 meaning "no label" (void), as ADE20K's own annotation PNGs do.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from segue.camera import PinholeCamera

#: Value of a label image pixel without a class (ADE20K void).
LABEL_VOID = 0


@dataclass
class LidarScan:
    """One revolution of a spinning LiDAR, in the sensor frame."""

    points: np.ndarray  #: (N, 3) float32, sensor frame [m]; no NaN (drivers drop no-returns)
    ring: np.ndarray  #: (N,) uint16 beam index, 0 = lowest beam (Velodyne convention)
    stamp_s: float  #: acquisition time [s]
    frame_id: str = "velodyne"
    T_map_sensor: np.ndarray | None = None  #: 4x4 pose of the sensor at stamp_s, when known

    def require_T_map_sensor(self) -> np.ndarray:
        """``T_map_sensor``; ValueError for a scan without a pose (the simulator poses every
        scan; a ROS scan gets one from tf)."""
        if self.T_map_sensor is None:
            raise ValueError(f"LiDAR scan at {self.stamp_s:.3f} s has no T_map_sensor")
        return self.T_map_sensor


@dataclass
class CameraFrame:
    """One camera image with optional depth and ground-truth labels (simulation, labelled bags)."""

    rgb: np.ndarray  #: (H, W, 3) uint8
    camera: PinholeCamera
    stamp_s: float
    depth_m: np.ndarray | None = None  #: (H, W) float32 along the optical axis [m], NaN = none
    labels: np.ndarray | None = None  #: (H, W) uint16 ADE20K index + 1, 0 = void
    frame_id: str = "camera_optical_frame"
    T_map_cam: np.ndarray | None = None  #: 4x4 pose of the optical frame at stamp_s, when known
