"""What every exploration strategy takes and returns (docs/architecture.md, "Exploration").

A strategy is asked ``next_goal(obs)`` with an :class:`ExplorationInput` (the current occupancy
grid, the semantic map's score grid, converged mask and feature mask on the same geometry, the
robot pose and the time) and answers a :class:`Goal` or :class:`Done` with a reason. While the
robot drives, the explorer asks ``reconsider(obs, goal)`` at the planner frequency; the answer is
``None`` (keep driving), a new :class:`Goal`, or :class:`Done`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from segue.grid import OccupancyGrid
from segue.navigation import Pose2D


class Blacklist:
    """Map-frame discs around failed goals; poses inside any disc are not goal candidates."""

    def __init__(self) -> None:
        self._entries: list[tuple[float, float, float]] = []

    def add(self, x_m: float, y_m: float, radius_m: float) -> None:
        """Blacklist the disc of ``radius_m`` around (x_m, y_m) [m]."""
        self._entries.append((float(x_m), float(y_m), float(radius_m)))

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def entries(self) -> list[tuple[float, float, float]]:
        """(x_m, y_m, radius_m) of every entry, oldest first."""
        return list(self._entries)

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Whether map-frame points (K, 2) [m] lie inside any entry; bool (K,)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        out = np.zeros(len(xy), dtype=bool)
        for x, y, r in self._entries:
            out |= (xy[:, 0] - x) ** 2 + (xy[:, 1] - y) ** 2 < r * r
        return out

    def copy(self) -> Blacklist:
        other = Blacklist()
        other._entries = list(self._entries)
        return other


@dataclass
class ExplorationInput:
    """One observation of the world for a strategy. All grids share ``occupancy.geometry``.

    ``score_grid`` (float32, 0..1, 1 where no feature), ``converged`` (uint8, 1 = converged) and
    ``feature_mask`` (bool, cell holds a feature) come from the semantic map after it has been
    aligned to the occupancy grid; strategies that do not use them (frontier, RRG-NBV) accept
    ``None``. ``blacklist`` is filled in by the explorer from its goal tracker.
    """

    occupancy: OccupancyGrid
    score_grid: np.ndarray | None
    converged: np.ndarray | None
    feature_mask: np.ndarray | None
    robot_pose: tuple[float, float, float]  #: (x [m], y [m], yaw [rad]) in the map frame
    time_s: float = 0.0
    blacklist: Blacklist = field(default_factory=Blacklist)

    def __post_init__(self) -> None:
        shape = self.occupancy.geometry.shape
        for name in ("score_grid", "converged", "feature_mask"):
            arr = getattr(self, name)
            if arr is not None and np.shape(arr) != shape:
                raise ValueError(
                    f"ExplorationInput.{name}: shape {np.shape(arr)} does not match the occupancy "
                    f"grid {shape}; align the semantic map to the occupancy grid first"
                )
        pose = tuple(float(v) for v in self.robot_pose)
        if len(pose) != 3 or not np.all(np.isfinite(pose)):
            raise ValueError(f"ExplorationInput.robot_pose must be a finite (x, y, yaw): {pose}")
        self.robot_pose = pose  # type: ignore[assignment]


@dataclass(frozen=True)
class Goal:
    """A pose to drive to, with the strategy's score for it and planning details."""

    pose: Pose2D
    score: float = float("nan")
    info: dict[str, Any] = field(default_factory=dict, compare=False)


#: Which rule ended an exploration (``Done.rule``, ``Explorer.ending_rule``,
#: ``EpisodeResult.ending_rule``):
#:
#: * ``tau``: no sampled pose scores tau * the maximum score (the paper's rule; SeGuE, No Score),
#: * ``gate``: some pose would reach tau, but only by seeing fewer cells than the
#:   ``min_visible_cells`` gate asks (a named option, off in the paper configuration),
#: * ``no_reachable_pose``: no free, reachable pose is left to sample or score,
#: * ``no_frontier``: frontier exploration has no (usable) frontier left,
#: * ``no_gain``: RRG-NBV has no graph node with enough gain left,
#: * ``navigation_failures``: the explorer gave up after consecutive navigation failures,
#: * ``budget``: the episode's simulated-time or path-length budget ran out,
#: * ``stopped``: stopped from outside (a ROS ``~stop`` call, a duration limit).
ENDING_RULES = ("tau", "gate", "no_reachable_pose", "no_frontier", "no_gain",
                "navigation_failures", "budget", "stopped")


@dataclass(frozen=True)
class Done:
    """The strategy has nothing left to explore (or cannot go on), why, and by which of
    :data:`ENDING_RULES`."""

    reason: str
    info: dict[str, Any] = field(default_factory=dict, compare=False)
    rule: str = "tau"

    def __post_init__(self) -> None:
        if self.rule not in ENDING_RULES:
            raise ValueError(f"Done.rule must be one of {ENDING_RULES}, not {self.rule!r}")


class Strategy(Protocol):
    """An exploration strategy (SeGuE, No Score, frontier, RRG-NBV)."""

    name: str

    def next_goal(self, obs: ExplorationInput) -> Goal | Done:
        """Choose the next goal, or say that exploration is over."""

    def reconsider(self, obs: ExplorationInput, goal: Goal) -> Goal | Done | None:
        """While driving to ``goal``: ``None`` keeps it, a Goal replaces it, Done ends."""

    def notify_result(self, goal: Goal, reached: bool) -> None:
        """Told when a goal was reached (True) or failed (False)."""


class StrategyBase:
    """Defaults for the optional parts of :class:`Strategy`: keep goals, ignore results."""

    name = "base"
    #: the explorer's give-up rule for this strategy: None = its
    #: ``navigation.max_consecutive_failures``; 0 = never give up (failed goals are blacklisted)
    max_consecutive_failures: int | None = None

    def reconsider(self, obs: ExplorationInput, goal: Goal) -> Goal | Done | None:
        return None

    def notify_result(self, goal: Goal, reached: bool) -> None:
        return None
