"""Reference view masks and pose scores: one exact straight segment per cell.

The rule (the one ``segue.core.view_mask`` computes exactly). A cell is visible from a pose when

* the pose lies on the map and its own cell does not block; the segment starts at the centre of
  the pose's cell (poses are snapped to their cell's centre);
* the cell lies in the field of view: its centre's distance from the start in
  ``[min_range_m, max_range_m]`` (1e-6 cells of slack), its centre's bearing within
  ``hfov_rad / 2`` of the yaw (closed; the C++ core allows 1e-9 rad of slack);
* the segment from the start to the cell's centre touches no blocking cell other than the cell
  itself, where cell (i, j) is the *closed* square [i, i+1] x [j, j+1]: corners included, so a
  segment through a grid vertex touches all four cells around it and any of them blocks it. The
  rule is symmetric under mirrors and quarter turns of the map. Occupied cells block (and are
  themselves visible); unknown cells block only when ``unknown_is_transparent`` is False.
  (Segments between cell centres never leave the map, so off-map cells play no part.)
* the pose's own cell is at distance 0: visible when ``min_range_m`` is 0.

Two independent implementations: :func:`view_mask_reference`, a plain Python loop over cells that
walks each segment cell by cell with exact integer arithmetic, and :func:`view_mask_numpy`, which
tests every blocking cell near the pose against every segment at once (the separating-line test on
the closed square, in integers). They agree exactly (test_view_mask.py).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from segue.grid import OccupancyGrid

if TYPE_CHECKING:  # annotations only: the reference needs no compiled core
    from segue.core import ViewMaskConfig

    #: a pose (x [m], y [m], yaw [rad]); an alias for annotations only (3.8 cannot subscript
    #: collections.abc at run time)
    Pose = Sequence[float]

#: Range bounds are inclusive with this slack, in cells (as in the C++ core).
RANGE_SLACK_CELLS = 1e-6


def blocking_mask(occupancy: OccupancyGrid, config: ViewMaskConfig) -> np.ndarray:
    """bool (H, W): cells that block rays under ``config`` (a ViewMaskConfig)."""
    v = occupancy.data.astype(np.int16)
    unknown = (v < 0) | (v > 100)
    occupied = ~unknown & (v >= config.occupied_threshold)
    if config.unknown_is_transparent:
        return occupied
    return occupied | unknown


def _origin(occupancy: OccupancyGrid, pose: Pose) -> tuple[int, int] | None:
    """The pose's cell (cx, cy), or None when it is off the map."""
    g = occupancy.geometry
    cx = math.floor((float(pose[0]) - g.origin_x_m) / g.resolution_m)
    cy = math.floor((float(pose[1]) - g.origin_y_m) / g.resolution_m)
    if not (0 <= cx < g.width and 0 <= cy < g.height):
        return None
    return cx, cy


def _start(occupancy: OccupancyGrid, pose: Pose, config: ViewMaskConfig
           ) -> tuple[np.ndarray, np.ndarray, tuple[int, int] | None, int]:
    """What both implementations start from: (mask with the pose's own cell set when
    ``min_range_m`` is 0, blocking mask, the pose's cell or None when no cell can be visible
    (off the map, or a blocking cell), reach in cells around it)."""
    g = occupancy.geometry
    mask = np.zeros(g.shape, dtype=bool)
    blocking = blocking_mask(occupancy, config)
    origin = _origin(occupancy, pose)
    reach = math.ceil(config.max_range_m / g.resolution_m) + 2
    if origin is None or blocking[origin[1], origin[0]]:
        return mask, blocking, None, reach
    if config.min_range_m / g.resolution_m <= RANGE_SLACK_CELLS:
        mask[origin[1], origin[0]] = True
    return mask, blocking, origin, reach


def _in_view(dx: int, dy: int, yaw: float, config: ViewMaskConfig, resolution_m: float) -> bool:
    """Whether a cell centre at integer offset (dx, dy) cells from the start is in the field of
    view."""
    d_cells = math.hypot(dx, dy)
    if d_cells > config.max_range_m / resolution_m + RANGE_SLACK_CELLS:
        return False
    if d_cells < config.min_range_m / resolution_m - RANGE_SLACK_CELLS:
        return False
    if config.hfov_rad >= 2 * math.pi - 1e-9:
        return True
    off = math.remainder(math.atan2(dy, dx) - yaw, 2 * math.pi)
    return abs(off) <= config.hfov_rad / 2


def touched_cells(dx: int, dy: int) -> list[tuple[int, int]]:
    """The cells (offsets from the start cell) whose closed square the segment from the start
    cell's centre to the centre of the cell at offset (dx, dy) touches, in order along it (cells
    touched at one vertex come in the order x-neighbour, y-neighbour, diagonal), both ends
    included.

    Walks the grid lines the segment crosses in doubled integer coordinates (centres at even
    numbers, cell edges at odd ones): the segment meets vertical line x = 2i+1 at parameter
    (2i+1)/(2|dx|) and horizontal line y = 2j+1 at (2j+1)/(2|dy|); it takes the nearer, or both at
    once at a vertex, which touches the two cells beside it as well.
    """
    sx = 1 if dx > 0 else -1
    sy = 1 if dy > 0 else -1
    ax, ay = abs(dx), abs(dy)
    x = y = 0
    cells = [(0, 0)]
    # Next crossings (in units of the offset index): vertical line after |x| steps is at
    # parameter (2|x|+1)/(2 ax); compare (2|x|+1) * ay with (2|y|+1) * ax.
    while (abs(x), abs(y)) != (ax, ay):
        vx = (2 * abs(x) + 1) * ay if ax else None  # scaled parameter of the next vertical line
        vy = (2 * abs(y) + 1) * ax if ay else None
        if vy is None or (vx is not None and vx < vy):
            x += sx
        elif vx is None or vy < vx:
            y += sy
        else:  # a vertex: the two cells beside it are touched, then the diagonal one
            cells.append((x + sx, y))
            cells.append((x, y + sy))
            x += sx
            y += sy
        cells.append((x, y))
    return cells


def segment_reaches(blocks: Callable[[int, int], bool], start_cell: tuple[int, int],
                    target: tuple[int, int]) -> bool:
    """Whether the segment from the centre of ``start_cell`` to the centre of ``target`` touches
    no blocking cell but the target itself. ``blocks(i, j)`` is True for cells that block."""
    ox, oy = start_cell
    dx, dy = target[0] - ox, target[1] - oy
    for cx, cy in touched_cells(dx, dy)[1:]:
        if (cx, cy) == (dx, dy):
            continue
        if blocks(ox + cx, oy + cy):
            return False
    return True


def view_mask_reference(occupancy: OccupancyGrid, pose: Pose, config: ViewMaskConfig
                        ) -> np.ndarray:
    """bool (H, W) view mask of ``pose = (x, y, yaw)``: one straight segment per cell."""
    g = occupancy.geometry
    mask, blocking, origin, reach = _start(occupancy, pose, config)
    if origin is None:
        return mask

    def blocks(i: int, j: int) -> bool:
        return not (0 <= i < g.width and 0 <= j < g.height) or bool(blocking[j, i])

    yaw = float(pose[2])
    for cy in range(max(0, origin[1] - reach), min(g.height, origin[1] + reach + 1)):
        for cx in range(max(0, origin[0] - reach), min(g.width, origin[0] + reach + 1)):
            if (cx, cy) == origin:
                continue
            if not _in_view(cx - origin[0], cy - origin[1], yaw, config, g.resolution_m):
                continue
            if segment_reaches(blocks, origin, (cx, cy)):
                mask[cy, cx] = True
    return mask


def view_mask_numpy(occupancy: OccupancyGrid, pose: Pose, config: ViewMaskConfig,
                    chunk: int = 2048) -> np.ndarray:
    """:func:`view_mask_reference` by another route: every blocking cell near the pose is tested
    against every segment at once. In doubled coordinates from the start (the segment from (0, 0)
    to (2 dx, 2 dy)), the closed square of a cell at offset (bx, by) spans [2bx - 1, 2bx + 1] x
    [2by - 1, 2by + 1]; the segment touches it when their bounding boxes overlap and the square's
    four corners do not all lie strictly on one side of the segment's line."""
    g = occupancy.geometry
    mask, blocking, origin, reach = _start(occupancy, pose, config)
    if origin is None:
        return mask
    ocx, ocy = origin
    y0, y1 = max(0, ocy - reach), min(g.height, ocy + reach + 1)
    x0, x1 = max(0, ocx - reach), min(g.width, ocx + reach + 1)
    ty, tx = np.mgrid[y0:y1, x0:x1]
    tx, ty = tx.ravel(), ty.ravel()
    dx = (tx - ocx).astype(np.int64)
    dy = (ty - ocy).astype(np.int64)
    d_cells = np.hypot(dx, dy)
    keep = (d_cells <= config.max_range_m / g.resolution_m + RANGE_SLACK_CELLS) & (
        d_cells >= config.min_range_m / g.resolution_m - RANGE_SLACK_CELLS
    )
    keep &= (dx != 0) | (dy != 0)
    if config.hfov_rad < 2 * math.pi - 1e-9:
        off = np.abs(np.remainder(np.arctan2(dy, dx) - float(pose[2]) + math.pi, 2 * math.pi)
                     - math.pi)
        keep &= off <= config.hfov_rad / 2
    tx, ty, dx, dy = tx[keep], ty[keep], dx[keep], dy[keep]
    by, bx = np.nonzero(blocking[y0:y1, x0:x1])
    bx = (bx + x0 - ocx).astype(np.int64)
    by = (by + y0 - ocy).astype(np.int64)
    hidden = np.zeros(tx.size, dtype=bool)
    corners = [(sx, sy) for sx in (-1, 1) for sy in (-1, 1)]
    for k in range(0, bx.size, chunk):
        cbx, cby = bx[k:k + chunk, None], by[k:k + chunk, None]
        qx, qy = 2 * dx[None, :], 2 * dy[None, :]
        touch = (np.minimum(0, qx) <= 2 * cbx + 1) & (2 * cbx - 1 <= np.maximum(0, qx))
        touch &= (np.minimum(0, qy) <= 2 * cby + 1) & (2 * cby - 1 <= np.maximum(0, qy))
        all_pos = np.ones(touch.shape, dtype=bool)
        all_neg = np.ones(touch.shape, dtype=bool)
        for sx, sy in corners:
            cross = qx * (2 * cby + sy) - qy * (2 * cbx + sx)
            all_pos &= cross > 0
            all_neg &= cross < 0
        touch &= ~(all_pos | all_neg)
        touch &= ~((cbx == dx[None, :]) & (cby == dy[None, :]))  # the target itself
        hidden |= touch.any(axis=0)
    mask[ty[~hidden], tx[~hidden]] = True
    return mask


def score_from_mask(
    mask: np.ndarray, score_grid: np.ndarray, converged: np.ndarray, min_visible_cells: int
) -> tuple[float, int, float]:
    """(mean, count, total) of the visible non-converged cells; mean 0 below the minimum."""
    counted = mask & (converged == 0)
    count = int(counted.sum())
    total = float(score_grid[counted].astype(np.float64).sum())
    mean = total / count if count >= max(min_visible_cells, 1) else 0.0
    return mean, count, total


def score_reference(occupancy: OccupancyGrid, score_grid: np.ndarray, converged: np.ndarray,
                    pose: Pose, config: ViewMaskConfig, min_visible_cells: int = 1, **kw: Any
                    ) -> tuple[float, int, float]:
    """Pose score from :func:`view_mask_reference`."""
    return score_from_mask(
        view_mask_reference(occupancy, pose, config, **kw), score_grid, converged, min_visible_cells
    )


def score_numpy(occupancy: OccupancyGrid, score_grid: np.ndarray, converged: np.ndarray,
                pose: Pose, config: ViewMaskConfig, min_visible_cells: int = 1, **kw: Any
                ) -> tuple[float, int, float]:
    """Pose score from :func:`view_mask_numpy`."""
    return score_from_mask(
        view_mask_numpy(occupancy, pose, config, **kw), score_grid, converged, min_visible_cells
    )
