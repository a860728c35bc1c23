"""Frontier exploration, equivalent to explore_lite (m-explore, noetic), as a strategy.

What explore_lite does, and so do we:
* The search starts at the robot's cell (or the nearest free cell) and floods free space
  4-connected. A frontier cell is an unknown cell with at least one free 4-neighbour; a frontier
  is a group of 8-connected frontier cells, started from an unknown cell next to the robot's free
  space.
* Per frontier: ``size`` (cells), ``centroid`` (mean of the cell centres), ``min_distance``
  (Euclidean distance from the robot to its nearest cell [m]). Frontiers with
  ``size * resolution < min_frontier_size`` are dropped.
* ``cost = potential_scale * min_distance * resolution - gain_scale * size * resolution``
  (explore_lite's ``frontierCost``, including its extra factor of resolution on the distance);
  frontiers are sorted by ascending cost.
* The goal is the centroid of the cheapest frontier whose centroid is not blacklisted; no such
  frontier ends the exploration. The goal orientation is the identity (yaw 0), as explore_lite
  sends it (``goal_yaw = "travel"`` faces the direction of travel instead).
* At ``planner_frequency`` (an explorer parameter, same name and default) the plan is redone; a
  different goal (centroid moved by 1 cm or more) preempts the current one, no frontiers left
  ends the exploration. ``progress_timeout`` and the blacklist on ABORTED goals live in the
  explorer's goal tracker (same names and defaults).

One deliberate difference: explore_lite's centroid sums every cell but the first while dividing by
the full size (a small bias towards the map origin); ours is the plain mean. ``orientation_scale``
is read and, as in explore_lite, unused.

Defaults that differ from explore_lite's code (``explore.cpp``, m-explore noetic-devel), kept
because the evaluation (docs/results.md) was run with them; set them to match exactly:
* ``min_frontier_size`` is 0.75 m here, the value of explore_lite's own ``launch/explore.launch``;
  its code default (no parameter given) is 0.5 m. :data:`EXPLORE_LITE_CODE_DEFAULTS`.
* A failed goal blacklists frontier centroids within ``navigation.blacklist_radius_m`` = 0.5 m of
  it (a disc, the explorer's goal tracker, the same for every strategy); explore_lite's
  ``goalOnBlacklist`` blacklists a square, |dx| and |dy| both under 5 cells (0.25 m on a 0.05 m
  grid). The disc holds the square (its corners are 0.35 m away), so ours blacklists more:
  ``blacklist_radius_m: 0.25`` is the nearest disc inside it.
* ``potential_scale`` is the code default 1e-3 (explore.launch sets 3.0).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from segue.config import check
from segue.exploration.types import Done, ExplorationInput, Goal, StrategyBase
from segue.grid import OccupancyGrid
from segue.navigation import Pose2D

#: explore_lite's code defaults (``explore.cpp``) where ours differ; see the module docstring.
EXPLORE_LITE_CODE_DEFAULTS = {"min_frontier_size": 0.5, "blacklist_tolerance_cells": 5}

_FOUR = ndimage.generate_binary_structure(2, 1)
_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class FrontierConfig:
    """explore_lite's parameters (same names, defaults and units)."""

    potential_scale: float = 1e-3  #: weight of the distance term [1/m]
    orientation_scale: float = 0.0  #: weight of the orientation term (unused, as explore_lite)
    gain_scale: float = 1.0  #: weight of the frontier size term [1/m]
    min_frontier_size: float = 0.75  #: frontiers shorter than this are ignored [m]
    goal_yaw: str = "identity"  #: "identity" (yaw 0, explore_lite) or "travel"

    def __post_init__(self) -> None:
        check(self.potential_scale >= 0.0, "potential_scale must be >= 0")
        check(self.gain_scale >= 0.0, "gain_scale must be >= 0")
        check(self.min_frontier_size >= 0.0, "min_frontier_size must be >= 0")
        check(self.goal_yaw in ("identity", "travel"), "goal_yaw must be 'identity' or 'travel'")


@dataclass(frozen=True)
class Frontier:
    """One frontier: size [cells], centroid and nearest point [m], min_distance [m], cost."""

    size: int
    centroid: tuple[float, float]
    middle: tuple[float, float]
    min_distance: float
    cost: float
    cells: np.ndarray  #: (n, 2) int (cx, cy)


def find_frontiers(
    occupancy: OccupancyGrid, robot_xy: tuple[float, float], config: FrontierConfig
) -> list[Frontier]:
    """Frontiers reachable from the robot, sorted by ascending cost (explore_lite's search)."""
    g = occupancy.geometry
    if g.size == 0:
        return []
    free = occupancy.free_mask()
    unknown = ~occupancy.known_mask()
    cx, cy = (int(v) for v in g.world_to_cell(robot_xy[0], robot_xy[1]))
    if not g.contains(cx, cy):
        return []  # explore_lite: "Robot out of costmap bounds"
    if not free[cy, cx]:
        fy, fx = np.nonzero(free)
        if len(fx) == 0:
            return []
        k = int(np.argmin((fx - cx) ** 2 + (fy - cy) ** 2))
        sx, sy = int(fx[k]), int(fy[k])
    else:
        sx, sy = cx, cy
    labels, _ = ndimage.label(free, structure=_FOUR)
    region = labels == labels[sy, sx]

    # Frontier cells: unknown with a free 4-neighbour. Seeds: those 4-adjacent to the region.
    def four_adjacent(mask: np.ndarray) -> np.ndarray:
        return ndimage.binary_dilation(mask, structure=_FOUR) & ~mask

    candidate = unknown & four_adjacent(free)
    seeds = candidate & four_adjacent(region)
    groups, n = ndimage.label(candidate, structure=_EIGHT)
    if n == 0:
        return []
    keep = np.unique(groups[seeds])
    keep = keep[keep > 0]
    res = g.resolution_m
    rx, ry = g.cell_center(cx, cy)
    out: list[Frontier] = []
    objects = ndimage.find_objects(groups)
    for lab in keep:
        sl = objects[lab - 1]
        ly, lx = np.nonzero(groups[sl] == lab)
        ly = ly + sl[0].start
        lx = lx + sl[1].start
        size = len(lx)
        if size * res < config.min_frontier_size:
            continue
        px, py = g.cell_center(lx, ly)
        d = np.hypot(px - rx, py - ry)
        j = int(np.argmin(d))
        cost = config.potential_scale * float(d[j]) * res - config.gain_scale * size * res
        centroid = (float(px.mean()), float(py.mean()))
        middle = (float(px[j]), float(py[j]))
        out.append(Frontier(size, centroid, middle, float(d[j]), cost, np.column_stack([lx, ly])))
    out.sort(key=lambda f: f.cost)
    return out


class FrontierStrategy(StrategyBase):
    """explore_lite's greedy frontier exploration."""

    #: explore_lite never gives up on failed goals: it blacklists each one and goes on until no
    #: frontier is left (centroids next to walls are often lethal for move_base, so failures
    #: come in runs)
    max_consecutive_failures = 0

    def __init__(self, config: FrontierConfig | None = None, seed: int = 0,
                 name: str = "frontier") -> None:
        self.config = config or FrontierConfig()
        self.name = name
        self.last_frontiers: list[Frontier] = []

    def _plan(self, obs: ExplorationInput) -> Goal | Done:
        frontiers = find_frontiers(obs.occupancy, obs.robot_pose[:2], self.config)
        self.last_frontiers = frontiers
        info: dict[str, Any] = {"n_frontiers": len(frontiers)}
        if not frontiers:
            return Done("no frontiers left", info, rule="no_frontier")
        centroids = np.array([f.centroid for f in frontiers])
        blocked = obs.blacklist.contains(centroids)
        free_idx = np.nonzero(~blocked)[0]
        if len(free_idx) == 0:
            return Done(f"all {len(frontiers)} frontiers are blacklisted", info,
                        rule="no_frontier")
        f = frontiers[int(free_idx[0])]
        x, y = f.centroid
        yaw = 0.0
        if self.config.goal_yaw == "travel":
            yaw = float(np.arctan2(y - obs.robot_pose[1], x - obs.robot_pose[0]))
        info.update(size_cells=f.size, cost=f.cost, min_distance_m=f.min_distance,
                    n_blacklisted=int(blocked.sum()))
        return Goal(Pose2D(x, y, yaw), -f.cost, info)

    def next_goal(self, obs: ExplorationInput) -> Goal | Done:
        return self._plan(obs)

    def reconsider(self, obs: ExplorationInput, goal: Goal) -> Goal | Done | None:
        new = self._plan(obs)
        if isinstance(new, Done):
            return new
        if np.hypot(new.pose.x - goal.pose.x, new.pose.y - goal.pose.y) < 0.01:
            return None
        return new
