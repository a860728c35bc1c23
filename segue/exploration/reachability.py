"""Which cells of an occupancy grid the robot can drive to.

A cell is *traversable* when it is known free and its clearance (Euclidean distance from the cell
centre to the nearest occupied cell centre, from OpenCV's exact distance transform) is at least
``robot_radius_m + clearance_margin_m``. A cell is *reachable* when it is traversable and
8-connected to the robot's cell through traversable cells. Unknown cells are never reachable
(they do not count as obstacles for clearance: the robot may stand next to unexplored space).

If the robot's own cell is not traversable (it stands close to a wall, or the map is still
nearly empty), the search starts from the nearest traversable cell that lies in the robot's
8-connected component of free space, within ``start_search_radius_m``.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from scipy import ndimage

from segue.config import check
from segue.grid import GridGeometry, OccupancyGrid

if TYPE_CHECKING:
    from segue.exploration.types import Blacklist

_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class ReachabilityConfig:
    """Reachability test parameters."""

    robot_radius_m: float = 0.33  #: circumscribed radius of the footprint [m] (Jackal: 0.333)
    clearance_margin_m: float = 0.05  #: extra clearance beyond the radius [m]
    start_search_radius_m: float = 1.0  #: how far to look for a start cell off the robot [m]

    def __post_init__(self) -> None:
        check(self.robot_radius_m >= 0.0, "robot_radius_m must be >= 0")
        check(self.clearance_margin_m >= 0.0, "clearance_margin_m must be >= 0")
        check(self.start_search_radius_m >= 0.0, "start_search_radius_m must be >= 0")

    @property
    def min_clearance_m(self) -> float:
        return self.robot_radius_m + self.clearance_margin_m


class ReachableSet:
    """The reachable cells of one occupancy grid seen from one robot position.

    ``mask`` (bool, (H, W)) marks reachable cells; ``traversable`` marks free cells with enough
    clearance whether connected or not; ``clearance_m`` holds each cell's distance to the
    nearest occupied cell [m] (inf on a grid without obstacles).
    """

    def __init__(
        self,
        geometry: GridGeometry,
        mask: np.ndarray,
        traversable: np.ndarray,
        clearance_m: np.ndarray,
        start_cell: tuple[int, int] | None,
    ) -> None:
        self.geometry = geometry
        self.mask = mask
        self.traversable = traversable
        self.clearance_m = clearance_m
        self.start_cell = start_cell  #: (cx, cy) the connectivity search started from, or None
        self._cells_xy: np.ndarray | None = None

    @property
    def count(self) -> int:
        """Number of reachable cells."""
        return int(self.mask.sum())

    @property
    def empty(self) -> bool:
        return self.count == 0

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Whether map-frame points (K, 2) [m] fall in reachable cells; bool (K,)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        cx, cy = self.geometry.world_to_cell(xy[:, 0], xy[:, 1])
        inside = self.geometry.contains(cx, cy)
        out = np.zeros(len(xy), dtype=bool)
        out[inside] = self.mask[cy[inside], cx[inside]]
        return out

    def cells_xy(self) -> np.ndarray:
        """Map-frame centres (M, 2) [m] of the reachable cells (row-major order)."""
        if self._cells_xy is None:
            cy, cx = np.nonzero(self.mask)
            x, y = self.geometry.cell_center(cx, cy)
            self._cells_xy = np.stack([x, y], axis=1)
        return self._cells_xy

    def nearest(self, xy: np.ndarray) -> np.ndarray:
        """For map-frame points (K, 2): themselves if reachable, else the nearest reachable cell
        centre [m]. Raises ValueError on an empty set."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if self.empty:
            raise ValueError("ReachableSet.nearest: no reachable cells")
        out = xy.copy()
        bad = ~self.contains(xy)
        if bad.any():
            cells = self.cells_xy()
            for i in np.nonzero(bad)[0]:
                d2 = np.sum((cells - xy[i]) ** 2, axis=1)
                out[i] = cells[int(np.argmin(d2))]
        return out

    def excluding(self, blacklist: Blacklist | None) -> ReachableSet:
        """A copy whose mask leaves out every cell centre inside a blacklist entry."""
        if blacklist is None or len(blacklist) == 0:
            return self
        mask = self.mask.copy()
        g = self.geometry
        for x, y, r in blacklist.entries:
            lo_x, lo_y = g.world_to_cell(x - r, y - r)
            hi_x, hi_y = g.world_to_cell(x + r, y + r)
            c0, c1 = max(int(lo_x), 0), min(int(hi_x), g.width - 1)
            r0, r1 = max(int(lo_y), 0), min(int(hi_y), g.height - 1)
            if c0 > c1 or r0 > r1:
                continue
            cx, cy = np.meshgrid(np.arange(c0, c1 + 1), np.arange(r0, r1 + 1))
            px, py = g.cell_center(cx, cy)
            inside = (px - x) ** 2 + (py - y) ** 2 < r * r
            mask[cy[inside], cx[inside]] = False
        return ReachableSet(g, mask, self.traversable, self.clearance_m, self.start_cell)


def clearance_map(occupancy: OccupancyGrid) -> np.ndarray:
    """Distance [m] from each cell centre to the nearest occupied cell centre (float32).

    Unknown cells are not obstacles here. A grid without occupied cells gives ``inf``.
    """
    occ = occupancy.occupied_mask()
    if not occ.any():
        return np.full(occ.shape, np.inf, dtype=np.float32)
    # OpenCV's exact Euclidean transform (DIST_MASK_PRECISE), ~5x faster than scipy's.
    d = cv2.distanceTransform((~occ).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return d * np.float32(occupancy.resolution_m)


def compute_reachable(
    occupancy: OccupancyGrid, robot_xy: tuple[float, float], config: ReachabilityConfig
) -> ReachableSet:
    """The :class:`ReachableSet` of ``occupancy`` from the robot at ``robot_xy`` [m]."""
    g = occupancy.geometry
    clearance = clearance_map(occupancy)
    free = occupancy.free_mask()
    # A small tolerance so that a clearance of exactly k cells passes on float32 round-off.
    traversable = free & (clearance >= config.min_clearance_m - 1e-4)
    empty = np.zeros(g.shape, dtype=bool)
    if g.size == 0:
        return ReachableSet(g, empty, traversable, clearance, None)
    start = _start_cell(free, traversable, g, robot_xy, config.start_search_radius_m)
    if start is None:
        return ReachableSet(g, empty, traversable, clearance, None)
    _, labels = cv2.connectedComponents(traversable.astype(np.uint8), connectivity=8)
    mask = labels == labels[start[1], start[0]]
    return ReachableSet(g, mask, traversable, clearance, start)


def _start_cell(free: np.ndarray, traversable: np.ndarray, g: GridGeometry,
                robot_xy: Sequence[float], radius_m: float) -> tuple[int, int] | None:
    cx, cy = (int(v) for v in g.world_to_cell(robot_xy[0], robot_xy[1]))
    if g.contains(cx, cy) and traversable[cy, cx]:
        return cx, cy
    r = int(np.ceil(radius_m / g.resolution_m))
    x0, x1 = max(cx - r, 0), min(cx + r, g.width - 1)
    y0, y1 = max(cy - r, 0), min(cy + r, g.height - 1)
    if x0 > x1 or y0 > y1:
        return None
    window_free = free[y0 : y1 + 1, x0 : x1 + 1]
    window_trav = traversable[y0 : y1 + 1, x0 : x1 + 1]
    if not window_trav.any():
        return None
    # The robot's free-space component (seeded by its own cell, or by the nearest free cell).
    labels, n = ndimage.label(window_free, structure=_EIGHT)
    if n == 0:
        return None
    ly, lx = cy - y0, cx - x0
    wy, wx = np.mgrid[0 : window_free.shape[0], 0 : window_free.shape[1]]
    d2 = (wx - lx) ** 2 + (wy - ly) ** 2
    if 0 <= ly < window_free.shape[0] and 0 <= lx < window_free.shape[1] and window_free[ly, lx]:
        comp = labels[ly, lx]
    else:
        fy, fx = np.nonzero(window_free)
        k = int(np.argmin(d2[fy, fx]))
        comp = labels[fy[k], fx[k]]
    cand = window_trav & (labels == comp) & (d2 <= r * r)
    if not cand.any():
        return None
    ty, tx = np.nonzero(cand)
    k = int(np.argmin(d2[ty, tx]))
    return int(tx[k] + x0), int(ty[k] + y0)
