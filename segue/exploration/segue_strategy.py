"""SeGuE (Algorithm 1's planning step) and the No Score variant.

Each planning step: compute the reachable set from the robot (minus blacklisted discs), sample
reachable poses uniformly (US) or by iterative importance sampling (IS), score them with the
chosen score source through the C++ pose scorer, and answer the best pose; if no scored pose
reaches ``tau`` times the maximum possible score (1), answer :class:`Done`.

Unobservable cells: a cell that is still scored (lacks a feature, or holds one that has not
converged) and whose score no visit changed, although it lay in the view of
``unobservable_after_visits`` reached goals, is treated as converged from then on. A visit is
judged when the goal is reached (at the next planning step, on the map of that time) against the
score the cell had when the goal was chosen: a cell that the drive there and the view at the goal
did not update was not observed. Without this guard a pocket that the 2D view model calls visible
but the camera never maps (under furniture, behind low obstacles, floor nearer than the LiDAR's
lowest ring with the LiDAR projection) would draw the robot back forever and keep the
exploration from terminating. 0 turns the guard off.

While driving, a goal that the updated map has made unreachable (no reachable cell within
``replan_unreachable_goal_m``) is replaced at once by a new planning step's answer, instead of
waiting for move_base to give up on it. With ``drop_goal_below_tau`` the current goal is
re-scored on the updated maps at the explorer's planner frequency and replaced by a new planning
step's answer once its score falls below ``tau`` (the paper drives to the goal, so the default is
off).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from segue.config import check
from segue.exploration.reachability import ReachabilityConfig, compute_reachable
from segue.exploration.sampling import (
    SAMPLERS,
    ImportanceSamplerConfig,
    UniformSamplerConfig,
)
from segue.exploration.scores import (
    MAX_POSE_SCORE,
    SCORE_SOURCES,
    PoseEvaluator,
    ScoreMaps,
    ScorerFactory,
    ViewSettings,
    core_scorer_factory,
)
from segue.exploration.types import Done, ExplorationInput, Goal, StrategyBase
from segue.grid import GridGeometry, resample_aligned
from segue.navigation import Pose2D


class VisitCounts:
    """A per-cell counter that follows a growing grid (aligned geometries keep their counts)."""

    def __init__(self) -> None:
        self.geometry: GridGeometry | None = None
        self.counts = np.zeros((0, 0), dtype=np.int32)

    def _align(self, geometry: GridGeometry) -> None:
        if self.geometry == geometry:
            return
        if self.geometry is not None and geometry.is_aligned_with(self.geometry):
            new = resample_aligned(self.counts, self.geometry, geometry, 0)
        else:
            new = np.zeros(geometry.shape, dtype=np.int32)
        self.geometry, self.counts = geometry, new

    def add(self, geometry: GridGeometry, mask: np.ndarray) -> None:
        """Add one to the cells of ``mask`` (bool, on ``geometry``)."""
        self._align(geometry)
        self.counts[mask] += 1

    def at_least(self, geometry: GridGeometry, n: int) -> np.ndarray:
        """bool (H, W) on ``geometry``: cells counted ``n`` times or more."""
        self._align(geometry)
        return self.counts >= n


@dataclass(frozen=True)
class SegueConfig:
    """Parameters of SeGuE / No Score planning."""

    #: "uniform" (US) or "importance" (IS): a name in ``sampling.SAMPLERS``, configured by the
    #: field of the same name below
    sampler: str = "uniform"
    score: str = "semantic"  #: score source: "semantic" (SeGuE) or "noscore" (No Score)
    tau: float = 0.05  #: stop when no pose reaches tau * max possible score (the paper's 5 %)
    #: the visible-cells gate: poses seeing fewer non-converged cells score 0. 1 = off (the
    #: paper's configuration: any pose that sees a scored cell has its mean score); 50 is the
    #: package's named option (``GATED_SEGUE``), which stops SeGuE before it chases pockets of a
    #: few cells (the ending rule is then ``gate``, not ``tau``)
    min_visible_cells: int = 1
    drop_goal_below_tau: bool = False  #: re-score the goal while driving; drop it below tau
    #: the unobservable guard: scored cells that this many reached goals had in view without
    #: updating them are treated as converged. 0 = off (the paper's configuration); 2 is the
    #: named option (``GATED_SEGUE``) that keeps pockets the camera never maps from drawing the
    #: robot back
    unobservable_after_visits: int = 0
    scorer_threads: int = 1  #: OpenMP threads of the C++ pose scorer (0 = all cores)
    #: while driving, replan when no reachable cell is left within this distance of the goal
    #: (the map grew an obstacle around it); negative: never
    replan_unreachable_goal_m: float = 0.2
    view: ViewSettings = field(default_factory=ViewSettings)  #: the camera's view model
    reachability: ReachabilityConfig = field(default_factory=ReachabilityConfig)
    uniform: UniformSamplerConfig = field(default_factory=UniformSamplerConfig)
    importance: ImportanceSamplerConfig = field(default_factory=ImportanceSamplerConfig)

    def __post_init__(self) -> None:
        check(self.sampler in SAMPLERS,
              f"sampler must be one of {SAMPLERS.names()}, not {self.sampler!r}")
        check(
            self.score in SCORE_SOURCES,
            f"score must be one of {SCORE_SOURCES.names()}, not {self.score!r}",
        )
        check(0.0 <= self.tau < 1.0, "tau must be in [0, 1)")
        check(self.min_visible_cells >= 1, "min_visible_cells must be >= 1")
        check(self.unobservable_after_visits >= 0, "unobservable_after_visits must be >= 0")
        check(self.scorer_threads >= 0, "scorer_threads must be >= 0")


#: The package's own termination gates on top of the paper's tau rule, as strategy parameters
#: (``segue.episode --gates`` / ``make_strategy(name, GATED_SEGUE)``): the visible-cells gate and
#: the unobservable guard. Without them an episode can only end on tau (or a budget).
GATED_SEGUE = {"min_visible_cells": 50, "unobservable_after_visits": 2}


class SegueStrategy(StrategyBase):
    """SeGuE / No Score with uniform or importance sampling."""

    def __init__(
        self,
        config: SegueConfig | None = None,
        seed: int = 0,
        scorer_factory: ScorerFactory | None = None,
        name: str = "segue",
    ) -> None:
        self.config = config or SegueConfig()
        self.name = name
        self.rng = np.random.default_rng(seed)
        factory = scorer_factory or core_scorer_factory
        self.scorer = factory(self.config.view, self.config.min_visible_cells,
                              self.config.scorer_threads)
        self.source = SCORE_SOURCES.create(self.config.score)
        #: the sampler named ``config.sampler``, with the config field of that name (if any)
        self.sampler = SAMPLERS.create(self.config.sampler,
                                       getattr(self.config, self.config.sampler, None))
        self.visits = VisitCounts()
        #: (goal pose, geometry and score grid when the goal was chosen) of reached goals
        self._pending_visits: list[tuple[Pose2D, GridGeometry, np.ndarray]] = []
        self._goal_snapshot: tuple[Pose2D, GridGeometry, np.ndarray] | None = None

    @property
    def threshold(self) -> float:
        """Score a pose must reach to be worth driving to: tau * max possible score."""
        return self.config.tau * MAX_POSE_SCORE

    def notify_result(self, goal: Goal, reached: bool) -> None:
        snap = self._goal_snapshot
        if reached and self.config.unobservable_after_visits > 0 and snap is not None \
                and snap[0] == goal.pose:
            self._pending_visits.append(snap)
        self._goal_snapshot = None

    def _absorb_visits(self, obs: ExplorationInput, maps: ScoreMaps) -> None:
        """Count, for each reached goal, the still-scored cells in its view that it left as
        they were when it was chosen."""
        if not self._pending_visits:
            return
        geo = obs.occupancy.geometry
        scored = (np.asarray(maps.converged) == 0) & (np.asarray(maps.score_grid) > 0)
        for pose, geo0, score0 in self._pending_visits:
            if geo0.is_aligned_with(geo):
                # NaN where geo0 had no cell: compares unequal, so those cells count as changed
                old = resample_aligned(score0.astype(np.float32, copy=False), geo0, geo, np.nan)
                unchanged = np.asarray(maps.score_grid) == old
            else:
                unchanged = np.zeros(geo.shape, dtype=bool)
            seen = self.scorer.view_mask(obs.occupancy, (pose.x, pose.y, pose.yaw))
            self.visits.add(geo, seen & unchanged & scored)
        self._pending_visits.clear()

    def _evaluator(self, obs: ExplorationInput) -> PoseEvaluator:
        maps = self.source(obs)
        n = self.config.unobservable_after_visits
        if n > 0:
            self._absorb_visits(obs, maps)
            done = self.visits.at_least(obs.occupancy.geometry, n)
            if done.any():
                maps.converged = np.ascontiguousarray(maps.converged | done.astype(np.uint8))
        return PoseEvaluator(self.scorer, obs.occupancy, maps, self.config.min_visible_cells)

    def next_goal(self, obs: ExplorationInput) -> Goal | Done:
        cfg = self.config
        t0 = time.perf_counter()
        reach = compute_reachable(obs.occupancy, obs.robot_pose[:2], cfg.reachability)
        reach = reach.excluding(obs.blacklist)
        t1 = time.perf_counter()
        info: dict = {"sampler": cfg.sampler, "score": cfg.score, "reachable_cells": reach.count,
                      "t_reachability_s": t1 - t0}
        if reach.empty:
            info["t_total_s"] = time.perf_counter() - t0
            return Done("no reachable pose: no free cell with enough clearance is connected to "
                        "the robot", info, rule="no_reachable_pose")
        evaluate = self._evaluator(obs)
        found = self.sampler(reach, evaluate, self.rng)
        info.update(found.info)
        if found.best_pose is None:
            info["t_total_s"] = time.perf_counter() - t0
            return Done(f"no reachable pose found in {found.n_drawn} draws", info,
                        rule="no_reachable_pose")
        best_pose, best_score, max_score = found.best_pose, found.best_score, found.max_score
        info["n_scored"] = evaluate.n_scored
        if cfg.unobservable_after_visits > 0 and self.visits.geometry is not None:
            info["n_unobservable"] = int(
                self.visits.at_least(obs.occupancy.geometry, cfg.unobservable_after_visits).sum())
        info["max_score"] = max_score
        info["max_ungated_score"] = evaluate.max_ungated
        if info.get("exhausted"):
            info["status"] = (f"sampling budget exhausted: {info['n_sampled']} reachable poses in "
                              f"{info['n_drawn']} draws")
        info["t_total_s"] = time.perf_counter() - t0
        if max_score < self.threshold:
            return self._below_tau(max_score, evaluate.max_ungated, info)
        pose = Pose2D(float(best_pose[0]), float(best_pose[1]), float(best_pose[2]))
        if cfg.unobservable_after_visits > 0:
            # the scores when the goal was chosen (a copy: the semantic map updates in place)
            self._goal_snapshot = (pose, obs.occupancy.geometry,
                                   np.array(evaluate.maps.score_grid))
        return Goal(pose, best_score, info)

    def _below_tau(self, max_score: float, max_ungated: float, info: dict) -> Done:
        """Done by ``tau`` when no scored pose reaches tau * max score even without the
        visible-cells gate, else by ``gate`` (a pose reached it on fewer cells than the gate
        asks). A score of exactly tau * max score is not below it: exploration goes on."""
        if max_ungated >= self.threshold and self.config.min_visible_cells > 1:
            return Done(f"visible-cells gate: the best pose reaching tau ({max_ungated:.4f}) "
                        f"sees fewer than {self.config.min_visible_cells} scored cells; the "
                        f"best gated score is {max_score:.4f} < {self.threshold:.4f}", info,
                        rule="gate")
        return Done(f"no sampled pose reaches tau * max score ({max_score:.4f} < "
                    f"{self.threshold:.4f})", info, rule="tau")

    def goal_score(self, obs: ExplorationInput, goal: Goal) -> float:
        """The goal pose's score on the current maps."""
        p = goal.pose
        return float(self._evaluator(obs)(np.array([[p.x, p.y, p.yaw]]))[0])

    def goal_unreachable(self, obs: ExplorationInput, goal: Goal) -> bool:
        """True when the updated map leaves no reachable cell within
        ``replan_unreachable_goal_m`` of the goal (an empty reachable set does not count)."""
        tol = self.config.replan_unreachable_goal_m
        if tol < 0:
            return False
        reach = compute_reachable(obs.occupancy, obs.robot_pose[:2], self.config.reachability)
        if reach.empty:
            return False
        xy = np.array([[goal.pose.x, goal.pose.y]])
        return bool(np.hypot(*(reach.nearest(xy)[0] - xy[0])) > tol)

    def reconsider(self, obs: ExplorationInput, goal: Goal) -> Goal | Done | None:
        if self.goal_unreachable(obs, goal):
            return self.next_goal(obs)
        if not self.config.drop_goal_below_tau:
            return None
        if self.goal_score(obs, goal) >= self.threshold:
            return None
        return self.next_goal(obs)
