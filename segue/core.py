"""Facade over the compiled C++ core ``segue._core``.

Everything the rest of the package needs from C++ is imported from here, never from
``segue._core`` directly, so that argument conversion and checks live in one place.

View masks and pose scoring (issue 2)
-------------------------------------
:func:`view_mask` and :class:`PoseScorer` raytrace an :class:`~segue.grid.OccupancyGrid` from
poses ``(x, y, yaw)`` with a :class:`ViewMaskConfig`: a horizontal field of view between a
minimum and a maximum range. Rays stop at the first occupied cell, which is itself visible;
leaving the map stops a ray; unknown cells are transparent by default (an NBV-style optimistic
assumption: a pose next to unexplored space is credited with what it may see there), or block
with ``unknown_is_transparent=False``. A pose off the map, or in a blocking cell, sees nothing.

The C++ core snaps the pose to the centre of its cell and computes exactly the rule of one
straight segment from there to each cell's centre, corners included (a segment through a grid
vertex touches all four cells around it, any of which blocks it): a sweep over the exact
bearings of the cells in range (``include/segue/core/ray_fan.hpp``). The test reference with the
same rule, two independent ways: :mod:`segue.testing.view_mask`.

Arrays go in and out without copies: occupancy ``int8 (H, W)``, score grid ``float32 (H, W)``
with scores in ``[0, 1]``, converged ``uint8 (H, W)``, poses ``float64 (K, 3)``; each must be
C-contiguous. A wrong dtype, shape, layout, or a NaN raises ``ValueError`` naming the argument.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Tuple

import numpy as np

from segue.config import ConfigError, check
from segue.grid import DEFAULT_OCCUPIED_THRESHOLD, GridGeometry, OccupancyGrid

try:
    import segue._core as _core  # compiled (pybind11), no stubs: Any to mypy
except ImportError as exc:  # pragma: no cover - only without a build
    raise ImportError(
        "segue._core (the compiled C++ core) is not importable. Build the package with "
        "`make build` and source .build/ws/devel/setup.bash (or run through `make test`)."
    ) from exc

__all__ = [
    "OCCUPANCY_BACKENDS",
    "OccupancyMapper",
    "OccupancyMapperConfig",
    "PoseScorer",
    "PoseScorerConfig",
    "ScoreResult",
    "ViewMaskConfig",
    "core_geometry",
    "core_version",
    "ray_fan_info",
    "seal_wall_gaps",
    "view_mask",
]

TWO_PI = 2.0 * math.pi


def core_version() -> str:
    """Version string of the compiled core."""
    return _core.__version__


def core_geometry(geometry: GridGeometry) -> _core.GridGeometry:
    """The C++ twin of a :class:`segue.grid.GridGeometry`."""
    return _core.GridGeometry(
        geometry.width,
        geometry.height,
        geometry.resolution_m,
        geometry.origin_x_m,
        geometry.origin_y_m,
    )


@dataclass(frozen=True)
class ViewMaskConfig:
    """What a camera at a pose sees.

    The occupied threshold is this config's, not the grid's ``occupied_threshold``.
    """

    hfov_rad: float = math.pi / 2  #: horizontal field of view, (0, 2*pi] [rad]
    min_range_m: float = 0.0  #: nearer cells are not visible (they still block) [m]
    max_range_m: float = 5.0  #: farther cells are not visible [m]
    #: unknown cells let rays through (NBV-optimistic default); False: they block (and are seen)
    unknown_is_transparent: bool = True
    occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD  #: values >= this block [1..100]

    def __post_init__(self) -> None:
        check(
            math.isfinite(self.hfov_rad) and 0.0 < self.hfov_rad <= TWO_PI + 1e-9,
            f"hfov_rad must be in (0, 2*pi], got {self.hfov_rad}",
        )
        check(
            math.isfinite(self.max_range_m) and self.max_range_m > 0.0,
            f"max_range_m must be finite and > 0, got {self.max_range_m}",
        )
        check(
            math.isfinite(self.min_range_m) and 0.0 <= self.min_range_m < self.max_range_m,
            f"min_range_m must be in [0, max_range_m), got {self.min_range_m}",
        )
        check(
            isinstance(self.unknown_is_transparent, bool), "unknown_is_transparent must be a bool"
        )
        check(
            int(self.occupied_threshold) == self.occupied_threshold
            and 1 <= self.occupied_threshold <= 100,
            f"occupied_threshold must be an int in [1, 100], got {self.occupied_threshold}",
        )
        object.__setattr__(self, "hfov_rad", min(float(self.hfov_rad), TWO_PI))
        object.__setattr__(self, "min_range_m", float(self.min_range_m))
        object.__setattr__(self, "max_range_m", float(self.max_range_m))
        object.__setattr__(self, "occupied_threshold", int(self.occupied_threshold))

    def to_core(self) -> _core.ViewMaskConfig:
        """The C++ twin of this config."""
        return _core.ViewMaskConfig(
            self.hfov_rad,
            self.min_range_m,
            self.max_range_m,
            self.unknown_is_transparent,
            self.occupied_threshold,
        )


@dataclass(frozen=True)
class PoseScorerConfig:
    """Pose scoring: what a pose sees, and when it sees too little to score."""

    view: ViewMaskConfig = field(default_factory=ViewMaskConfig)
    #: poses seeing fewer visible non-converged cells than this get mean 0 [cells]
    min_visible_cells: int = 1
    num_threads: int = 0  #: OpenMP threads over poses; 0: all cores

    def __post_init__(self) -> None:
        check(isinstance(self.view, ViewMaskConfig), "view must be a ViewMaskConfig")
        check(
            int(self.min_visible_cells) == self.min_visible_cells and self.min_visible_cells >= 0,
            f"min_visible_cells must be an int >= 0, got {self.min_visible_cells}",
        )
        check(
            int(self.num_threads) == self.num_threads and self.num_threads >= 0,
            f"num_threads must be an int >= 0, got {self.num_threads}",
        )
        object.__setattr__(self, "min_visible_cells", int(self.min_visible_cells))
        object.__setattr__(self, "num_threads", int(self.num_threads))

    def to_core(self) -> _core.PoseScorerConfig:
        """The C++ twin of this config."""
        return _core.PoseScorerConfig(self.view.to_core(), self.min_visible_cells, self.num_threads)


@dataclass(frozen=True)
class ScoreResult:
    """Scores of poses: arrays of one shape, (K,) from ``score`` or (K, Hd) from headings."""

    mean: np.ndarray  #: float32 mean score of visible non-converged cells (0 below the minimum)
    count: np.ndarray  #: int32 number of visible non-converged cells [cells]
    total: np.ndarray  #: float32 sum of their scores


def _check_occupancy(occupancy: OccupancyGrid) -> None:
    if not isinstance(occupancy, OccupancyGrid):
        raise ValueError(
            f"occupancy: expected a segue.grid.OccupancyGrid, got {type(occupancy).__name__}"
        )


def view_mask(
    occupancy: OccupancyGrid, pose, config: ViewMaskConfig | None = None
) -> np.ndarray:
    """Cells visible from ``pose = (x [m], y [m], yaw [rad])``: bool (H, W), True = visible.

    ``config`` defaults to ``ViewMaskConfig()``. ValueError on a non-finite pose.
    """
    _check_occupancy(occupancy)
    config = ViewMaskConfig() if config is None else config
    return _core.view_mask(
        occupancy.data, core_geometry(occupancy.geometry), tuple(pose), config.to_core()
    )


def ray_fan_info(max_range_cells: float, min_range_cells: float = 0.0) -> dict:
    """Facts about the C++ visibility sweep for a range in cells (see ``_core.ray_fan_info``)."""
    return dict(_core.ray_fan_info(float(max_range_cells), float(min_range_cells)))


def seal_wall_gaps(occupancy: OccupancyGrid) -> OccupancyGrid:
    """A copy of ``occupancy`` in which every unknown cell with an occupied 8-neighbour is
    occupied (100), for ray casting only (``segue::sealWallGaps``, which the pose scorer nodelet
    runs too): one-cell gaps in walls and the unknown side of a wall close; doorways and
    frontiers stay open (they lose one cell at each jamb)."""
    _check_occupancy(occupancy)
    sealed = _core.seal_wall_gaps(occupancy.data, int(occupancy.occupied_threshold))
    return OccupancyGrid(sealed, occupancy.geometry, occupancy.occupied_threshold)


class PoseScorer:
    """Scores candidate poses over a score grid (SeGuE, No Score and RRG-NBV gains alike).

    For each pose: the mean score of the visible cells that have not converged, their count and
    their sum. Parallel over poses (OpenMP, ``num_threads``), without the GIL, deterministic for
    any thread count (fixed-point sums, 2^-24 per unit). The C++ scorer keeps its precomputed
    ray fan for the grid's resolution between calls.
    """

    def __init__(
        self, config: PoseScorerConfig | None = None, *, interval_sums: bool = True
    ) -> None:
        """``interval_sums=False`` scores cell by cell (the reference path of the tests and
        bench/bench_scoring.py); the default sums runs of cells with prefix sums. Results are
        the same, bit for bit."""
        self.config = PoseScorerConfig() if config is None else config
        core_config = self.config.to_core()
        if not interval_sums:
            core_config = _core.PoseScorerConfig(
                core_config.view, core_config.min_visible_cells, core_config.num_threads,
                interval_sums=False,
            )
        self._scorer = _core.PoseScorer(core_config)

    @property
    def threads(self) -> int:
        """Threads the next call uses."""
        return self._scorer.threads

    def score(
        self,
        occupancy: OccupancyGrid,
        score_grid: np.ndarray,
        converged: np.ndarray,
        poses: np.ndarray,
    ) -> ScoreResult:
        """Scores ``poses`` float64 (K, 3) rows ``(x [m], y [m], yaw [rad])``.

        ``score_grid`` float32 (H, W) in [0, 1] (1 where a cell has no feature), ``converged``
        uint8 (H, W), nonzero where a cell has converged; both on ``occupancy``'s geometry.
        Returns :class:`ScoreResult` of (K,) arrays.
        """
        _check_occupancy(occupancy)
        mean, count, total = self._scorer.score(
            occupancy.data, core_geometry(occupancy.geometry), score_grid, converged, poses
        )
        return ScoreResult(mean, count, total)

    def score_headings(
        self,
        occupancy: OccupancyGrid,
        score_grid: np.ndarray,
        converged: np.ndarray,
        positions: np.ndarray,
        yaws: np.ndarray,
    ) -> ScoreResult:
        """Scores every yaw of ``yaws`` float64 (Hd,) [rad] at every row of ``positions``
        float64 (K, 2) ``(x [m], y [m])``, from one 360-degree traversal per position.

        Returns :class:`ScoreResult` of (K, Hd) arrays, equal to :meth:`score` of the poses
        ``(x, y, yaw)``.
        """
        _check_occupancy(occupancy)
        mean, count, total = self._scorer.score_headings(
            occupancy.data,
            core_geometry(occupancy.geometry),
            score_grid,
            converged,
            positions,
            yaws,
        )
        return ScoreResult(mean, count, total)


# =============================================================================================
# Occupancy mapping (issue 6): LiDAR scans -> a growing 2D occupancy grid (C++ core,
# src/core/occupancy_mapper.cpp).
# =============================================================================================

#: Names of the occupancy mapper's backends.
OCCUPANCY_BACKENDS = ("columns", "grid2d", "octomap")

# The defaults live in the C++ struct (also used by the ROS nodelet); the dataclass reads them.
_OCC_DEFAULTS = _core.OccupancyMapperConfig()
#: ``clear_max_z_m`` of the low-beam clearing option (C++ ``segue::kLowBeamClearMaxZ_m``) [m]
LOW_BEAM_CLEAR_MAX_Z_M: float = float(_core.LOW_BEAM_CLEAR_MAX_Z_M)


@dataclass(frozen=True)
class OccupancyMapperConfig:
    """Parameters of :class:`OccupancyMapper` (the C++ ``segue::OccupancyMapperConfig``).

    Heights are map-frame z [m]; the body box is in the sensor frame [m]. Validated on
    construction (:class:`segue.config.ConfigError` naming the field).
    """

    #: "columns" (voxel columns over the band, projected: the paper's grid, the default),
    #: "grid2d" (2D ray casting with log-odds, the fast path) or "octomap" (OctoMap + projection)
    backend: str = _OCC_DEFAULTS.backend
    resolution_m: float = _OCC_DEFAULTS.resolution_m  #: 2D cell edge [m]
    octomap_resolution_m: float = _OCC_DEFAULTS.octomap_resolution_m  #: voxel edge [m]
    #: height of a voxel of a cell's column (columns backend) [m]
    column_bin_height_m: float = _OCC_DEFAULTS.column_bin_height_m
    min_range_m: float = _OCC_DEFAULTS.min_range_m  #: nearer points are dropped [m]
    max_range_m: float = _OCC_DEFAULTS.max_range_m  #: longer rays are cut, no obstacle [m]
    obstacle_min_z_m: float = _OCC_DEFAULTS.obstacle_min_z_m  #: band bottom; below = floor [m]
    obstacle_max_z_m: float = _OCC_DEFAULTS.obstacle_max_z_m  #: band top; above ignored [m]
    #: 2D path: rays to points above the band clear cells up to where they leave it
    clear_rays_above_band: bool = _OCC_DEFAULTS.clear_rays_above_band
    #: 2D path: rays clear cells only where they are at most this high [m] (inf: everywhere);
    #: with the sensor's height, beams rising above low furniture leave its top unknown
    clear_max_z_m: float = _OCC_DEFAULTS.clear_max_z_m
    prob_hit: float = _OCC_DEFAULTS.prob_hit  #: occupancy probability of a hit
    prob_miss: float = _OCC_DEFAULTS.prob_miss  #: occupancy probability of a miss
    clamp_min_prob: float = _OCC_DEFAULTS.clamp_min_prob  #: log-odds clamp, lower
    clamp_max_prob: float = _OCC_DEFAULTS.clamp_max_prob  #: log-odds clamp, upper
    occupied_prob: float = _OCC_DEFAULTS.occupied_prob  #: occupied at or above
    crop_body: bool = _OCC_DEFAULTS.crop_body  #: drop points inside the body box
    body_min_sensor_m: Tuple[float, float, float] = _OCC_DEFAULTS.body_min_sensor_m
    body_max_sensor_m: Tuple[float, float, float] = _OCC_DEFAULTS.body_max_sensor_m
    grow_margin_m: float = _OCC_DEFAULTS.grow_margin_m  #: growth margin past a scan [m]
    #: scans that would make the grid larger than this (a wild pose) are rejected [m]
    max_grid_size_m: float = _OCC_DEFAULTS.max_grid_size_m

    def __post_init__(self) -> None:
        check(
            self.backend in OCCUPANCY_BACKENDS,
            f"backend must be one of {list(OCCUPANCY_BACKENDS)}, got {self.backend!r}",
        )
        for name in ("body_min_sensor_m", "body_max_sensor_m"):
            value = tuple(float(v) for v in getattr(self, name))
            check(len(value) == 3, f"{name} must hold 3 values (x, y, z)")
            object.__setattr__(self, name, value)
        self.to_core()  # the C++ checkValid() is the one validation

    def to_core(self) -> _core.OccupancyMapperConfig:
        """The C++ twin, validated (ConfigError naming the field)."""
        native = _core.OccupancyMapperConfig()
        for f in fields(self):
            setattr(native, f.name, getattr(self, f.name))
        try:
            native.check_valid()
        except ValueError as exc:
            raise ConfigError(str(exc)) from exc
        return native


class OccupancyMapper:
    """LiDAR scans -> a 2D occupancy grid that grows as the robot explores (deterministic).

    Cells hold -1 (unknown), 0 (free) or 100 (occupied); the grid's origin stays on multiples of
    ``resolution_m``, so a cell keeps its world position when the grid grows.
    """

    def __init__(self, config: OccupancyMapperConfig | None = None) -> None:
        self.config = config if config is not None else OccupancyMapperConfig()
        self._mapper = _core.OccupancyMapper(self.config.to_core())

    def insert_scan(self, points_sensor: np.ndarray, T_map_sensor: np.ndarray):
        """Insert one scan and return its :class:`segue._core.OccupancyScanStats`.

        ``points_sensor``: float32 (N, 3), sensor frame [m]; NaN/Inf rows are dropped and
        counted. ``T_map_sensor``: float64 (4, 4) rigid transform (sensor -> map). Raises
        ValueError on a wrong dtype/shape, a non-rigid transform, or a scan that would grow the
        grid past ``max_grid_size_m`` (the map is then unchanged).
        """
        return self._mapper.insert_scan(points_sensor, T_map_sensor)

    def grid(self) -> OccupancyGrid:
        """A copy of the current grid as :class:`segue.grid.OccupancyGrid` (0 x 0 before scans)."""
        return OccupancyGrid(self._mapper.grid_data(), self.geometry)

    @property
    def geometry(self) -> GridGeometry:
        """Current grid geometry."""
        g = self._mapper.geometry
        return GridGeometry(g.width, g.height, g.resolution_m, g.origin_x_m, g.origin_y_m)

    @property
    def revision(self) -> int:
        """Increases whenever a cell value changes or the grid grows."""
        return self._mapper.revision

    def state_digest(self) -> int:
        """A 64-bit hash of the whole map state (grid cells and the backend's voxels): equal
        maps, equal digests (checks that an optimisation leaves the results bit-identical)."""
        return self._mapper.state_digest()

    @property
    def totals(self):
        """Sum of the :class:`segue._core.OccupancyScanStats` of all scans."""
        return self._mapper.totals

    @property
    def has_octomap(self) -> bool:
        """Whether an OctoMap is kept (backend "octomap")."""
        return self._mapper.has_octomap

    def save_octomap(self, path: str | Path) -> Path:
        """Write the OctoMap as a binary ``.bt`` file (octovis, octomap_server can read it).

        Raises RuntimeError with the grid2d backend or when the file cannot be written.
        """
        path = Path(path)
        self._mapper.save_octomap(str(path))
        return path

    def occupied_voxels(self) -> np.ndarray:
        """Occupied OctoMap leaves, float64 (K, 4): centre x, y, z and edge [m], map frame."""
        return self._mapper.occupied_voxels()
