"""Cell scores for pose scoring, and the pose evaluator over the C++ ``PoseScorer``.

A *score source* turns an :class:`~segue.exploration.types.ExplorationInput` into the two grids
the scorer reads, a float32 score per cell and a uint8 converged mask (converged cells leave
scoring):

* ``semantic`` (SeGuE): the semantic map's score grid (prediction entropy / ln 150, 1 where no
  feature) and its converged mask.
* ``noscore`` (the paper's No Score variant): 1 on every cell without a feature, 0 on every cell
  with one; nothing is converged.

A pose's score is the mean score of the non-converged cells that the view mask says are visible
from it (``segue.core.PoseScorer``). The maximum possible score is 1 for both sources. A pose
seeing fewer than ``min_visible_cells`` non-converged cells scores 0, so that poses that see only
a handful of cells neither attract the robot nor keep the exploration from terminating.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from segue.camera import ZED2I
from segue.config import check
from segue.exploration.types import ExplorationInput
from segue.grid import OccupancyGrid
from segue.registry import Registry

#: Maximum score a pose can reach with either score source.
MAX_POSE_SCORE = 1.0


@dataclass(frozen=True)
class ViewSettings:
    """The view model of pose scoring (mirrors ``segue.core.ViewMaskConfig``)."""

    #: horizontal field of view: the camera's (``segue.camera.ZED2I``, 102.4 deg)
    hfov_rad: float = ZED2I.hfov_rad
    min_range_m: float = 0.0  #: cells nearer than this are not seen [m]
    max_range_m: float = 5.0  #: cells farther than this are not seen [m]
    #: rays pass through unknown cells (True), or stop at the first one and see it (False, the
    #: default for SeGuE / No Score: with the mean pose score, rays through wall gaps into
    #: never-observable unknown space made pockets that scored 1.0 forever; docs/exploration.md)
    unknown_is_transparent: bool = False
    #: unknown cells next to an occupied cell (8-neighbours) block rays, as walls: without it a
    #: ray slips through every unknown (or wrongly cleared) cell of a wall seen at a grazing
    #: angle and counts the 100 unknown cells behind it, so single rays through pinholes make
    #: "pure" pockets of min_visible_cells unseen cells that no camera can ever observe
    seal_wall_gaps: bool = True

    def __post_init__(self) -> None:
        check(0.0 < self.hfov_rad <= 2.0 * np.pi + 1e-9, "hfov_rad must be in (0, 2 pi]")
        check(self.min_range_m >= 0.0, "min_range_m must be >= 0")
        check(self.max_range_m > self.min_range_m, "max_range_m must be > min_range_m")


@dataclass
class ScoreMaps:
    """The per-cell inputs of the pose scorer, on the occupancy grid's geometry."""

    score_grid: np.ndarray  #: float32 (H, W), 0..1
    converged: np.ndarray  #: uint8 (H, W), 1 = converged (ignored by scoring)


ScoreSource = Callable[[ExplorationInput], ScoreMaps]
SCORE_SOURCES: Registry[ScoreSource] = Registry("score source")


@SCORE_SOURCES.register("semantic")
def semantic_source() -> ScoreSource:
    """SeGuE: the semantic map's score grid and converged mask."""

    def source(obs: ExplorationInput) -> ScoreMaps:
        if obs.score_grid is None or obs.converged is None:
            raise ValueError("the semantic score needs obs.score_grid and obs.converged")
        return ScoreMaps(
            np.ascontiguousarray(obs.score_grid, dtype=np.float32),
            np.ascontiguousarray(obs.converged, dtype=np.uint8),
        )

    return source


@SCORE_SOURCES.register("noscore")
def noscore_source() -> ScoreSource:
    """No Score: 1 where a cell holds no feature, 0 where it holds one; nothing converged."""

    def source(obs: ExplorationInput) -> ScoreMaps:
        if obs.feature_mask is None:
            raise ValueError("the noscore score needs obs.feature_mask")
        fm = np.asarray(obs.feature_mask, dtype=bool)
        return ScoreMaps(
            np.where(fm, 0.0, 1.0).astype(np.float32),
            np.zeros(fm.shape, dtype=np.uint8),
        )

    return source


class PoseScorerLike(Protocol):
    """What the strategies need of the C++ core: ``segue.core.PoseScorer``'s two calls and the
    view mask of one pose (a test double may stand in)."""

    def score(self, occupancy, score_grid, converged, poses) -> Any:
        """-> object with ``mean`` (K,), ``count`` (K,), ``total`` (K,)."""

    def score_headings(self, occupancy, score_grid, converged, positions, yaws) -> Any:
        """-> object with ``mean``, ``count``, ``total`` of shape (K, Hd)."""

    def view_mask(self, occupancy, pose) -> np.ndarray:
        """bool (H, W): the cells visible from ``pose`` (x, y, yaw)."""


#: Builds a scorer from a view model, a minimum visible cell count and a thread count.
ScorerFactory = Callable[[ViewSettings, int, int], PoseScorerLike]


class CoreScorer:
    """``segue.core.PoseScorer`` and ``segue.core.view_mask`` for one view model (with
    ``seal_wall_gaps``, on the sealed copy of each occupancy grid made once per grid by
    ``segue.core.seal_wall_gaps``, the pose scorer nodelet's own C++ ``segue::sealWallGaps``)."""

    def __init__(self, view: ViewSettings, min_visible_cells: int, num_threads: int = 1) -> None:
        from segue.core import (
            PoseScorer,
            PoseScorerConfig,
            ViewMaskConfig,
            seal_wall_gaps,
            view_mask,
        )

        self.view_config = ViewMaskConfig(
            hfov_rad=view.hfov_rad,
            min_range_m=view.min_range_m,
            max_range_m=view.max_range_m,
            unknown_is_transparent=view.unknown_is_transparent,
        )
        self._scorer = PoseScorer(
            PoseScorerConfig(view=self.view_config, min_visible_cells=int(min_visible_cells),
                             num_threads=int(num_threads))
        )
        self._view_mask = view_mask
        self._seal_wall_gaps = seal_wall_gaps
        self._seal = bool(view.seal_wall_gaps)
        self._sealed: tuple[OccupancyGrid, OccupancyGrid] | None = None  # (given, sealed)

    def _grid(self, occupancy: OccupancyGrid) -> OccupancyGrid:
        if not self._seal:
            return occupancy
        if self._sealed is None or self._sealed[0] is not occupancy:
            self._sealed = (occupancy, self._seal_wall_gaps(occupancy))
        return self._sealed[1]

    def score(self, occupancy, score_grid, converged, poses):
        return self._scorer.score(self._grid(occupancy), score_grid, converged, poses)

    def score_headings(self, occupancy, score_grid, converged, positions, yaws):
        return self._scorer.score_headings(self._grid(occupancy), score_grid, converged,
                                           positions, yaws)

    def view_mask(self, occupancy, pose) -> np.ndarray:
        return np.asarray(self._view_mask(self._grid(occupancy), tuple(float(v) for v in pose),
                                          self.view_config), dtype=bool)


def core_scorer_factory(view: ViewSettings, min_visible_cells: int,
                        num_threads: int = 1) -> PoseScorerLike:
    """The C++ scorer and view mask for ``view`` (imports the compiled core); ``num_threads``
    OpenMP threads over poses, 0 = all cores."""
    return CoreScorer(view, min_visible_cells, num_threads)


class PoseEvaluator:
    """Scores poses on one set of grids: ``mean`` where at least ``min_visible_cells``
    non-converged cells are visible, else 0. Counts the poses it scored."""

    def __init__(
        self,
        scorer: PoseScorerLike,
        occupancy: OccupancyGrid,
        maps: ScoreMaps,
        min_visible_cells: int,
    ) -> None:
        self.scorer = scorer
        self.occupancy = occupancy
        self.maps = maps
        self.min_visible_cells = int(min_visible_cells)
        self.n_scored = 0
        #: the best score of any pose scored so far, ignoring ``min_visible_cells`` (0 before the
        #: first): tells the ``gate`` ending rule from ``tau``
        self.max_ungated = 0.0

    def __call__(self, poses: np.ndarray) -> np.ndarray:
        """Scores (K,) float64 of poses (K, 3)."""
        poses = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, 3))
        if len(poses) == 0:
            return np.zeros(0)
        r = self.scorer.score(self.occupancy, self.maps.score_grid, self.maps.converged, poses)
        mean = np.asarray(r.mean, dtype=np.float64)
        count = np.asarray(r.count)
        self.n_scored += len(poses)
        ungated = np.where((count >= 1) & np.isfinite(mean), mean, 0.0)
        self.max_ungated = max(self.max_ungated, float(ungated.max()))
        return np.where(count >= self.min_visible_cells, ungated, 0.0)

    def totals(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(total score, visible count) of poses (K, 3), without the minimum-count guard."""
        poses = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, 3))
        if len(poses) == 0:
            return np.zeros(0), np.zeros(0, dtype=np.int64)
        r = self.scorer.score(self.occupancy, self.maps.score_grid, self.maps.converged, poses)
        self.n_scored += len(poses)
        return np.asarray(r.total, dtype=np.float64), np.asarray(r.count)
