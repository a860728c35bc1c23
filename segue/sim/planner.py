"""Global planning on the robot's own occupancy grid, as move_base's navfn does.

The costmap follows costmap_2d's inflation layer: cells within ``robot_radius_m`` of an occupied
cell are lethal; beyond it the cost decays as ``252 * exp(-cost_scaling_factor * (d - r))`` out to
``inflation_radius_m``. navfn turns costmap values c into per-cell traversal costs
``neutral_cost + cost_factor * c``; unknown cells cost ``unknown_cost`` when ``allow_unknown``
(navfn: just below lethal), else they are lethal. The planner finds the cheapest 8-connected path
(A* in C++, checked against scipy's Dijkstra in ``segue.testing.dijkstra``) from the start cell
to the goal cell, or to the cheapest-to-reach passable cell within ``goal_tolerance_m`` of the
goal.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Callable, Tuple

import numpy as np

from segue.config import check
from segue.grid import GridGeometry, OccupancyGrid

LETHAL = np.inf
INSCRIBED_COST = 253.0  #: costmap_2d's INSCRIBED_INFLATED_OBSTACLE
MAX_NONLETHAL = 252.0


@dataclass(frozen=True)
class PlannerConfig:
    """navfn-like global planner on an inflated occupancy grid."""

    robot_radius_m: float = 0.25  #: inscribed radius: closer to an obstacle is lethal
    inflation_radius_m: float = 0.55  #: cost falls to 0 beyond this distance from obstacles
    cost_scaling_factor: float = 5.0  #: costmap_2d's exponential decay [1/m]
    neutral_cost: float = 50.0  #: navfn's COST_NEUTRAL, per cell of a free path
    cost_factor: float = 0.8  #: navfn's COST_FACTOR (costmap value -> extra traversal cost)
    allow_unknown: bool = True  #: plan through unknown cells (at ``unknown_cost``)
    unknown_cost: float = 253.0  #: traversal cost of an unknown cell (navfn: COST_OBS - 1)
    goal_tolerance_m: float = 0.2  #: accept the reachable cell nearest the goal within this

    def __post_init__(self) -> None:
        check(self.robot_radius_m >= 0, "robot_radius_m must be >= 0")
        check(self.inflation_radius_m >= self.robot_radius_m,
              "inflation_radius_m must be >= robot_radius_m")
        check(self.cost_scaling_factor >= 0, "cost_scaling_factor must be >= 0")
        check(self.neutral_cost > 0, "neutral_cost must be > 0")
        check(self.cost_factor >= 0, "cost_factor must be >= 0")
        check(self.unknown_cost >= self.neutral_cost, "unknown_cost must be >= neutral_cost")
        check(self.goal_tolerance_m >= 0, "goal_tolerance_m must be >= 0")


@dataclass
class Costmap:
    """Per-cell traversal costs (inf = lethal) on an occupancy grid's geometry."""

    cost: np.ndarray  #: (H, W) float64, >= neutral_cost, inf where lethal
    geometry: GridGeometry
    distance_m: np.ndarray  #: (H, W) distance to the nearest occupied cell [m]

    def lethal_mask(self) -> np.ndarray:
        return ~np.isfinite(self.cost)


def build_costmap(occupancy: OccupancyGrid, config: PlannerConfig) -> Costmap:
    """Inflate ``occupancy`` into traversal costs (see the module docstring)."""
    from scipy.ndimage import distance_transform_edt

    g = occupancy.geometry
    occ = occupancy.occupied_mask()
    if occ.any():
        dist = distance_transform_edt(~occ) * g.resolution_m
    else:
        dist = np.full(g.shape, np.inf)
    c = config
    inflation = np.where(dist <= c.robot_radius_m, INSCRIBED_COST,
                         MAX_NONLETHAL * np.exp(-c.cost_scaling_factor
                                                * np.maximum(dist - c.robot_radius_m, 0.0)))
    inflation = np.where(dist > c.inflation_radius_m, 0.0, inflation)
    cost = c.neutral_cost + c.cost_factor * np.minimum(inflation, MAX_NONLETHAL)
    unknown = ~occupancy.known_mask()
    if c.allow_unknown:
        cost = np.where(unknown, np.maximum(cost, c.unknown_cost), cost)
    else:
        cost = np.where(unknown, LETHAL, cost)
    cost = np.where(dist <= c.robot_radius_m, LETHAL, cost)
    return Costmap(cost.astype(np.float64), g, dist)


@dataclass
class PlanResult:
    """Outcome of one planning call."""

    ok: bool
    path_xy: np.ndarray  #: (N, 2) map-frame cell centres from start to goal [m]; empty if not ok
    cost: float  #: total path cost (navfn units), inf if not ok
    reason: str = ""  #: why planning failed
    goal_xy: tuple[float, float] | None = None  #: the cell actually planned to


#: A grid search: ``(cost (H, W) float64, start flat index, targets (H, W) uint8, neutral_cost)
#: -> (ok, path cells (N,) flat indices from start to target, total cost)``, cheapest path to
#: any target over the 8-connected grid, edge cost ``0.5 * (c_a + c_b) * step length``.
GridSearch = Callable[[np.ndarray, int, np.ndarray, float], Tuple[bool, np.ndarray, float]]


def astar_search(cost: np.ndarray, start: int, targets: np.ndarray,
                 neutral_cost: float) -> tuple[bool, np.ndarray, float]:
    """The C++ A* (``segue._core``; admissible heuristic: ``neutral_cost`` per cell step)."""
    from segue.sim.native import grid_astar

    ok, cells, total, _ = grid_astar(np.ascontiguousarray(cost), int(start), targets,
                                     float(neutral_cost))
    return bool(ok), cells, float(total)


def plan(occupancy: OccupancyGrid, start_xy: Sequence[float], goal_xy: Sequence[float],
         config: PlannerConfig, costmap: Costmap | None = None,
         search: GridSearch | None = None) -> PlanResult:
    """Cheapest path from ``start_xy`` to ``goal_xy`` (map frame [m]) on the inflated grid.

    The start cell (and the robot's inscribed disc around it) is never lethal, as move_base
    clears the robot's footprint; a start outside the grid fails. When the goal cell is lethal,
    unknown-but-forbidden or outside the map, the cheapest-to-reach passable cell within
    ``goal_tolerance_m`` of it is the target. ``search`` finds the path (:data:`GridSearch`;
    default :func:`astar_search`; the tests pass ``segue.testing.dijkstra.dijkstra_search``,
    scipy's Dijkstra over the same graph).
    """
    cm = costmap if costmap is not None else build_costmap(occupancy, config)
    g = cm.geometry
    sx, sy = (int(v) for v in g.world_to_cell(start_xy[0], start_xy[1]))
    gx, gy = (int(v) for v in g.world_to_cell(goal_xy[0], goal_xy[1]))
    if not g.contains(sx, sy):
        return PlanResult(False, np.zeros((0, 2)), np.inf, "start is outside the map")
    cost = cm.cost.copy()
    # clear the footprint: lethal-by-inflation cells around the start become passable
    r = int(np.ceil(config.robot_radius_m / g.resolution_m))
    y0, y1 = max(0, sy - r), min(g.height, sy + r + 1)
    x0, x1 = max(0, sx - r), min(g.width, sx + r + 1)
    yy, xx = np.mgrid[y0:y1, x0:x1]
    disc = (yy - sy) ** 2 + (xx - sx) ** 2 <= r * r
    patch = cost[y0:y1, x0:x1]
    patch[disc & ~np.isfinite(patch)] = config.neutral_cost + config.cost_factor * MAX_NONLETHAL
    targets = np.zeros(g.shape, np.uint8)
    if g.contains(gx, gy) and np.isfinite(cost[gy, gx]):
        targets[gy, gx] = 1
    else:
        rt = config.goal_tolerance_m / g.resolution_m
        rr = int(np.ceil(rt))
        ty0, ty1 = max(0, gy - rr), min(g.height, gy + rr + 1)
        tx0, tx1 = max(0, gx - rr), min(g.width, gx + rr + 1)
        if ty0 < ty1 and tx0 < tx1:
            ty, tx = np.mgrid[ty0:ty1, tx0:tx1]
            near = ((tx - gx) ** 2 + (ty - gy) ** 2 <= rt * rt) & np.isfinite(cost[ty0:ty1,
                                                                                  tx0:tx1])
            targets[ty0:ty1, tx0:tx1] = near
    if not targets.any():
        why = "goal is outside the map" if not g.contains(gx, gy) else \
            "goal is lethal or unknown (no passable cell within goal_tolerance_m)"
        return PlanResult(False, np.zeros((0, 2)), np.inf, why)
    start = sy * g.width + sx
    ok, cells, total = (search or astar_search)(cost, int(start), targets,
                                                float(config.neutral_cost))
    if not ok:
        return PlanResult(False, np.zeros((0, 2)), np.inf, "goal is unreachable (enclosed)")
    px, py = g.cell_center(cells % g.width, cells // g.width)
    path = np.stack([px, py], axis=1)
    return PlanResult(True, path, float(total), "", (float(path[-1, 0]), float(path[-1, 1])))


def path_blocked(path_xy: np.ndarray, occupancy: OccupancyGrid, robot_radius_m: float,
                 from_index: int = 0, skip_m: float = 0.0) -> bool:
    """Whether an occupied cell lies within ``robot_radius_m`` of the path beyond ``from_index``
    (ignoring the first ``skip_m`` metres, where the robot's own footprint is).

    Cheap enough to run every control cycle: only occupied cells near the path are looked at.
    """
    from scipy.spatial import cKDTree

    if len(path_xy) == 0:
        return False
    p = np.asarray(path_xy)[from_index:]
    if skip_m > 0 and len(p) > 1:
        seg = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
        p = p[seg >= skip_m]
    if len(p) == 0:
        return False
    g = occupancy.geometry
    r = robot_radius_m + 0.5 * g.resolution_m
    lo = p.min(axis=0) - r
    hi = p.max(axis=0) + r
    cx0, cy0 = (int(v) for v in g.world_to_cell(lo[0], lo[1]))
    cx1, cy1 = (int(v) for v in g.world_to_cell(hi[0], hi[1]))
    cx0, cy0 = max(cx0, 0), max(cy0, 0)
    cx1, cy1 = min(cx1, g.width - 1), min(cy1, g.height - 1)
    if cx0 > cx1 or cy0 > cy1:
        return False
    window = occupancy.occupied_mask()[cy0:cy1 + 1, cx0:cx1 + 1]
    oy, ox = np.nonzero(window)
    if len(ox) == 0:
        return False
    x, y = g.cell_center(ox + cx0, oy + cy0)
    d, _ = cKDTree(p).query(np.stack([x, y], axis=1), distance_upper_bound=robot_radius_m)
    return bool(np.isfinite(d).any())
