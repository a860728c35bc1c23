"""A collision model for tests: thin obstacles (points) that the footprint box may not contain."""
from __future__ import annotations

from typing import Any

import numpy as np

from segue.sim.robot import RobotConfig


class PointObstacles:
    """``collides(x, y, yaw)`` as :class:`segue.sim.robot.CollisionModel`'s, for the given
    obstacle points [m] and the Jackal's footprint grown by ``margin_m`` on every side."""

    def __init__(self, points: Any, margin_m: float = 0.0) -> None:
        self.points = np.asarray(points, float).reshape(-1, 2)
        cfg = RobotConfig()
        self.half_l = cfg.length_m / 2 + margin_m
        self.half_w = cfg.width_m / 2 + margin_m

    def collides(self, x: float, y: float, yaw: float) -> bool:
        p = self.points - (x, y)
        c, s = np.cos(yaw), np.sin(yaw)
        bx = c * p[:, 0] + s * p[:, 1]
        by = -s * p[:, 0] + c * p[:, 1]
        return bool(np.any((np.abs(bx) <= self.half_l) & (np.abs(by) <= self.half_w)))
