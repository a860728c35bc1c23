"""One exploration episode in one process, without ROS: simulator, mappers, explorer, move_base.

``run_episode(world, method, EpisodeConfig, seed)`` wires the same components that run as ROS
nodes, by direct calls and on simulated time:

    Simulator (VLP-16 10 Hz, RGB-D camera 5 Hz)
      LiDAR scan    -> segue.core.OccupancyMapper.insert_scan -> OccupancyGrid (grows)
      camera frame  -> extractor ("simulated" by default) -> projection (depth image or LiDAR
                       points) -> SemanticMap.align_to(grid) + integrate_projection
    every ``explorer_period_s``: Explorer.step(ExplorationInput(grid, score grid, converged,
                       feature mask, robot pose, time))  -> goals to the in-process move_base
    every ``control_dt_s``: NavigationServer.step(dt, pose, grid) -> cmd_vel -> Simulator.step

until the explorer finishes (done or failed), or a budget of simulated time or path length runs
out. Everything is seeded from ``seed`` (simulator noise, the simulated extractor, the strategy),
so an episode is deterministic for a seed. The result holds the trajectory, the final occupancy
grid and semantic map, the metric curves (coverage and average entropy against time and path
length), the explorer's status stream, why the episode ended, and wall-clock timings.
"""
from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from segue.config import check
from segue.exploration.explorer import Explorer, ExplorerConfig, ExplorerStatus
from segue.exploration.strategies import make_strategy
from segue.exploration.types import ExplorationInput
from segue.grid import OccupancyGrid

if TYPE_CHECKING:  # annotations only: the loop imports these where it needs them
    from segue.frames import LidarScan
    from segue.mapping.semantic_map import SemanticMap

PROJECTIONS = ("depth", "lidar")


def _sim_config():
    from segue.sim.simulator import SimConfig

    return SimConfig()


def _occupancy_config():
    from segue.core import OccupancyMapperConfig

    # the C++ struct's defaults: the paper's grid (every beam clears its way within the obstacle
    # band, 30 m indoor range)
    return OccupancyMapperConfig()


def low_beam_occupancy_config():
    """The low-beam clearing option (``OccupancyMapperConfig.clear_max_z_m`` 5 cm above the
    VLP-16): beams clear cells only while they are low, so the tops of beds and sofas stay unknown
    instead of free. Safer for navigation; give it as ``EpisodeConfig.navigation_occupancy``
    (the navigation server plans on it; the metrics stay on the paper's grid)."""
    from segue.core import LOW_BEAM_CLEAR_MAX_Z_M, OccupancyMapperConfig

    return OccupancyMapperConfig(clear_max_z_m=LOW_BEAM_CLEAR_MAX_Z_M)


def _navigation_config():
    from segue.sim.navigation_server import NavigationConfig

    return NavigationConfig()  # Jackal-sized: 0.333 m lethal radius, 0.3 m lookahead, recovery


def _semantic_config():
    from segue.mapping.semantic_map import SemanticMapConfig

    return SemanticMapConfig()


def _projection_config():
    from segue.mapping.projection import ProjectionConfig

    return ProjectionConfig()


@dataclass(frozen=True)
class EpisodeConfig:
    """Everything an episode needs besides the world, the method name and the seed. The
    defaults are the paper's setup (docs/exploration.md, "The paper's configuration")."""

    max_sim_time_s: float = 900.0  #: budget of simulated time [s]
    max_path_length_m: float = float("inf")  #: budget of driven distance [m]
    control_dt_s: float = 0.05  #: simulator and navigation step [s]
    explorer_period_s: float = 0.25  #: how often the explorer sees new maps [s]
    metrics_period_s: float = 2.0  #: spacing of the metric curves [s of sim time]
    projection: str = "lidar"  #: "lidar" (LiDAR points, the paper's) or "depth" (RGB-D image)
    #: integrate a camera frame at most this often [s of sim time] (0 = every frame, 5 Hz);
    #: stands in for a feature extractor slower than the camera (DINOv2 on the robot). The
    #: simulated camera then renders at this rate (frames that would be skipped are not made)
    semantic_period_s: float = 0.0
    extractor: str = "simulated"  #: perception.EXTRACTORS name
    #: extractor Config fields; the simulated extractor's ``seed`` defaults to the episode seed
    extractor_params: Mapping[str, Any] = field(default_factory=dict)
    strategy_params: Mapping[str, Any] = field(default_factory=dict)  #: the strategy's Config
    explorer: ExplorerConfig = field(default_factory=ExplorerConfig)
    sim: Any = field(default_factory=_sim_config)  #: segue.sim.simulator.SimConfig
    #: core.OccupancyMapperConfig of the grid the explorer and the metrics use (the paper's)
    occupancy: Any = field(default_factory=_occupancy_config)
    #: a second core.OccupancyMapperConfig for the grid the navigation server plans on (e.g.
    #: :func:`low_beam_occupancy_config`); None = it plans on ``occupancy``'s grid
    navigation_occupancy: Any = None
    navigation: Any = field(default_factory=_navigation_config)  #: sim NavigationConfig
    semantic: Any = field(default_factory=_semantic_config)  #: mapping.SemanticMapConfig
    projection_config: Any = field(default_factory=_projection_config)  #: ProjectionConfig
    #: threads of numpy's BLAS while the episode runs (0 = leave as is). Its matrices are small
    #: (a frame's patches times the head), and idle OpenBLAS threads spin: with the default two
    #: threads an episode spent most of its CPU time in the kernel (sys time) for nothing
    blas_threads: int = 1

    def __post_init__(self) -> None:
        check(self.max_sim_time_s > 0, "max_sim_time_s must be > 0")
        check(self.max_path_length_m > 0, "max_path_length_m must be > 0")
        check(self.control_dt_s > 0, "control_dt_s must be > 0")
        check(self.explorer_period_s >= self.control_dt_s,
              "explorer_period_s must be >= control_dt_s")
        check(self.metrics_period_s > 0, "metrics_period_s must be > 0")
        check(self.semantic_period_s >= 0, "semantic_period_s must be >= 0")
        check(self.projection in PROJECTIONS, f"projection must be one of {PROJECTIONS}")
        check(self.blas_threads >= 0, "blas_threads must be >= 0 (0 = leave as is)")


@dataclass
class EpisodeResult:
    """What an episode produced."""

    method: str
    seed: int
    termination: str  #: why the episode ended (the explorer's reason, or the budget)
    explorer_state: str  #: "done", "failed", or the state the budget interrupted
    terminated_by_explorer: bool  #: the explorer ended it (not a budget)
    sim_time_s: float
    path_length_m: float
    trajectory: np.ndarray  #: (T, 4) [time_s, x_m, y_m, yaw_rad] at every control step
    occupancy: OccupancyGrid
    semantic_map: Any  #: segue.mapping.SemanticMap
    curves: dict[str, np.ndarray]  #: time_s, path_length_m, coverage, average_entropy
    history: list[ExplorerStatus]
    goals_sent: int
    goals_reached: int
    goals_failed: int
    planning_times_s: np.ndarray  #: wall time of every planning call [s]
    timings_s: dict[str, float]  #: wall time per component [s]
    #: which rule ended it (``segue.exploration.types.ENDING_RULES``: tau, gate,
    #: no_reachable_pose, no_frontier, no_gain, navigation_failures, budget)
    ending_rule: str = ""
    #: the navigation server's and the robot's counters: ``stalls`` and ``nudges``
    #: (contact seen while driving, and the straight nudges away from it), ``recoveries``
    #: (recovery behaviours run), ``bumps`` (simulator sub-steps refused for a collision)
    navigation: dict[str, int] = field(default_factory=dict)

    @property
    def final_coverage(self) -> float:
        return float(self.curves["coverage"][-1]) if len(self.curves["coverage"]) else 0.0

    @property
    def final_average_entropy(self) -> float:
        c = self.curves["average_entropy"]
        return float(c[-1]) if len(c) else float("nan")


def _load_world(world):
    if isinstance(world, (str, Path)):
        if str(world) == "embedded":
            from segue.sim.embedded import embedded_world

            return embedded_world()
        from segue.sim.world import load_world

        return load_world(world)
    return world


def _blas_limit(threads: int):
    """A context that holds numpy's BLAS at ``threads`` threads (threadpoolctl), or does nothing
    (``threads`` 0, or threadpoolctl missing)."""
    import contextlib

    if threads <= 0:
        return contextlib.nullcontext()
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - python3-threadpoolctl is a dependency
        return contextlib.nullcontext()
    return threadpool_limits(limits=threads, user_api="blas")


def run_episode(world, method: str, config: EpisodeConfig | None = None,
                seed: int = 0, progress: Callable[[float, float], None] | None = None
                ) -> EpisodeResult:
    """Run ``method`` (a strategy name) on ``world`` (a ``segue.sim.world.World``, a .world path,
    or ``"embedded"``) until the explorer finishes or a budget runs out.

    ``progress(sim_time_s, path_length_m)``, if given, is called at every metrics sample
    (``metrics_period_s`` of simulated time), for progress bars."""
    cfg = config or EpisodeConfig()
    with _blas_limit(cfg.blas_threads):
        return _run_episode(world, method, cfg, seed, progress)


def _run_episode(world, method: str, cfg: EpisodeConfig, seed: int,
                 progress: Callable[[float, float], None] | None) -> EpisodeResult:
    ep = _Episode(world, method, cfg, seed, progress)
    while True:
        frames = ep.sense()
        ep.fuse(frames)
        ep.sample_metrics()
        if ep.plan() or ep.budget_spent():
            break
        ep.drive()
    return ep.result()


class _Episode:
    """One running episode: the components, the loop's state, and its named steps (each times
    itself into ``timings``)."""

    def __init__(self, world, method: str, cfg: EpisodeConfig, seed: int,
                 progress: Callable[[float, float], None] | None) -> None:
        from segue.core import OccupancyMapper
        from segue.perception import EXTRACTORS
        from segue.sim.navigation_server import InProcessNavigationClient, NavigationServer
        from segue.sim.simulator import Simulator
        from segue.transforms import invert

        self.wall0 = time.perf_counter()
        self.timings = {k: 0.0 for k in ("sim", "occupancy", "perception", "semantic", "explorer",
                                         "navigation", "metrics")}
        self.method, self.cfg, self.seed, self.progress = method, cfg, seed, progress
        sim_cfg = cfg.sim
        if cfg.semantic_period_s > 0 and sim_cfg.camera.rate_hz * cfg.semantic_period_s > 1.0:
            # frames the semantic mapper would skip are not rendered at all
            sim_cfg = dataclasses.replace(sim_cfg, camera=dataclasses.replace(
                sim_cfg.camera, rate_hz=1.0 / cfg.semantic_period_s))
        self.sim = Simulator(_load_world(world), sim_cfg, seed=seed)
        self.mapper = OccupancyMapper(cfg.occupancy)
        self.nav_mapper = (OccupancyMapper(cfg.navigation_occupancy)
                           if cfg.navigation_occupancy is not None else None)
        params = dict(cfg.extractor_params)
        if cfg.extractor == "simulated":
            params.setdefault("seed", seed)
        self.extractor = EXTRACTORS.create(cfg.extractor, params)
        self.server = NavigationServer(cfg.navigation)
        self.explorer = Explorer(make_strategy(method, cfg.strategy_params, seed=seed),
                                 InProcessNavigationClient(self.server), cfg.explorer)
        self.T_cam_lidar = invert(self.sim.T_base_cam) @ self.sim.T_base_lidar

        self.grid: OccupancyGrid | None = None  #: the paper's grid (explorer, metrics)
        self.nav_grid: OccupancyGrid | None = None  #: the grid navigation plans on
        self.smap: SemanticMap | None = None  #: made at the first frame
        self.last_scan: LidarScan | None = None
        self.traj: list[tuple[float, float, float, float]] = []
        self.curves: dict[str, list[float]] = {
            k: [] for k in ("time_s", "path_length_m", "coverage", "average_entropy")}
        self.path_m = 0.0
        self.prev = self.sim.robot_pose
        self.next_explorer_s = 0.0
        self.next_metrics_s = 0.0
        self.next_semantic_s = 0.0
        self.termination = ""
        self.ending_rule = ""
        self.budget_hit = False
        self.explorer.start()

    def _tick(self, key: str, t0: float) -> float:
        t1 = time.perf_counter()
        self.timings[key] += t1 - t0
        return t1

    # -- the steps of the loop ------------------------------------------------------------------
    def sense(self) -> list:
        """Poll the simulator; LiDAR scans go into the occupancy mapper(s) at once. Returns the
        camera frames that fell due."""
        from segue.sim.sensors import LidarMeasurement

        t0 = time.perf_counter()
        measurements = self.sim.poll_sensors()
        t0 = self._tick("sim", t0)
        frames = []
        for m in measurements:
            if isinstance(m, LidarMeasurement):
                self.mapper.insert_scan(m.scan.points, m.scan.require_T_map_sensor())
                if self.nav_mapper is not None:
                    self.nav_mapper.insert_scan(m.scan.points, m.scan.require_T_map_sensor())
                self.last_scan = m.scan
            else:
                frames.append(m)
        if measurements:
            self.grid = self.mapper.grid()
            self.nav_grid = self.nav_mapper.grid() if self.nav_mapper is not None else self.grid
        self._tick("occupancy", t0)
        return frames

    def fuse(self, frames) -> None:
        """Extract, project and fuse each camera frame due (``semantic_period_s``)."""
        from segue.mapping.projection import project_depth, project_points
        from segue.mapping.semantic_map import SemanticMap

        cfg = self.cfg
        t0 = time.perf_counter()
        for frame in frames:
            if self.grid is None or frame.stamp_s + 1e-9 < self.next_semantic_s:
                continue
            self.next_semantic_s = frame.stamp_s + cfg.semantic_period_s
            pf = self.extractor.extract(frame)
            t0 = self._tick("perception", t0)
            if self.smap is None:
                self.smap = SemanticMap(self.grid.geometry, self.extractor.head, cfg.semantic,
                                        extractor_name=cfg.extractor)
            self.smap.align_to(self.grid.geometry)
            if cfg.projection == "depth":
                proj = project_depth(frame, pf, cfg.projection_config)
            elif self.last_scan is not None:
                proj = project_points(self.last_scan.points, frame.camera, self.T_cam_lidar,
                                      self.last_scan.require_T_map_sensor(), pf,
                                      cfg.projection_config)
            else:
                proj = None
            if proj is not None:
                self.smap.integrate_projection(proj)
            t0 = self._tick("semantic", t0)

    def sample_metrics(self) -> None:
        """A point of the metric curves every ``metrics_period_s`` of simulated time."""
        if self.sim.time_s + 1e-9 >= self.next_metrics_s:
            self.record_metrics()
            self.next_metrics_s += self.cfg.metrics_period_s

    def record_metrics(self) -> None:
        """Coverage and average entropy now, on the paper's grid (a record at the time of the
        last one replaces it)."""
        from segue.mapping.metrics import average_entropy, coverage

        t0 = time.perf_counter()
        grid, smap, curves = self.grid, self.smap, self.curves
        if grid is not None and smap is not None:
            smap.align_to(grid.geometry)
            cov, ent = float(coverage(smap, grid)), float(average_entropy(smap, grid))
        else:
            cov, ent = 0.0, float(np.log(150.0))
        if curves["time_s"] and curves["time_s"][-1] >= self.sim.time_s - 1e-9:
            for v in curves.values():
                v.pop()
        curves["time_s"].append(self.sim.time_s)
        curves["path_length_m"].append(self.path_m)
        curves["coverage"].append(cov)
        curves["average_entropy"].append(ent)
        self.explorer.set_metrics(coverage=cov, average_entropy=ent)
        if self.progress is not None:
            self.progress(float(self.sim.time_s), float(self.path_m))
        self._tick("metrics", t0)

    def plan(self) -> bool:
        """Let the explorer see the maps every ``explorer_period_s``; True once it finished."""
        grid, smap = self.grid, self.smap
        if grid is None or smap is None or self.sim.time_s + 1e-9 < self.next_explorer_s:
            return False
        t0 = time.perf_counter()
        smap.align_to(grid.geometry)
        obs = ExplorationInput(grid, smap.score_grid(), smap.converged_mask(),
                               smap.feature_mask(), self.sim.robot_pose, self.sim.time_s)
        self.explorer.step(obs)
        self.next_explorer_s += self.cfg.explorer_period_s
        self._tick("explorer", t0)
        if self.explorer.finished:
            self.termination = self.explorer.reason
            self.ending_rule = self.explorer.ending_rule
            return True
        return False

    def budget_spent(self) -> bool:
        """True (and the episode's ending rule is ``budget``) once a budget has run out."""
        cfg = self.cfg
        if self.sim.time_s >= cfg.max_sim_time_s - 1e-9:
            self.termination = f"simulated time budget of {cfg.max_sim_time_s:g} s reached"
        elif self.path_m >= cfg.max_path_length_m:
            self.termination = f"path length budget of {cfg.max_path_length_m:g} m reached"
        else:
            return False
        self.budget_hit = True
        self.ending_rule = "budget"
        return True

    def drive(self) -> None:
        """One control step: the navigation server's command, the simulator's physics, the
        trajectory and path length."""
        t0 = time.perf_counter()
        sim = self.sim
        v, w = ((self.server.step(self.cfg.control_dt_s, sim.robot_pose, self.nav_grid))
                if self.nav_grid is not None else (0, 0))
        t0 = self._tick("navigation", t0)
        sim.set_cmd_vel(v, w)
        sim.step(self.cfg.control_dt_s)
        self._tick("sim", t0)
        pose = sim.robot_pose
        self.path_m += float(np.hypot(pose[0] - self.prev[0], pose[1] - self.prev[1]))
        self.prev = pose
        self.traj.append((sim.time_s, *pose))

    def result(self) -> EpisodeResult:
        """Close the episode: the final metrics and everything it recorded."""
        explorer = self.explorer
        state = explorer.state.value
        if self.budget_hit:
            explorer.stop(self.termination, rule="budget")
        self.record_metrics()
        t = explorer.tracker
        self.timings["total"] = time.perf_counter() - self.wall0
        return EpisodeResult(
            method=self.method,
            seed=self.seed,
            termination=self.termination,
            explorer_state=state,
            terminated_by_explorer=not self.budget_hit,
            sim_time_s=self.sim.time_s,
            path_length_m=self.path_m,
            trajectory=np.asarray(self.traj, dtype=np.float64).reshape(-1, 4),
            occupancy=(self.grid if self.grid is not None
                       else OccupancyGrid.unknown(_empty_geometry())),
            semantic_map=self.smap,
            curves={k: np.asarray(v, dtype=np.float64) for k, v in self.curves.items()},
            history=list(explorer.history),
            goals_sent=t.goals_sent,
            goals_reached=t.goals_reached,
            goals_failed=t.goals_failed,
            planning_times_s=np.asarray(explorer.planning_times_s),
            timings_s=self.timings,
            ending_rule=self.ending_rule,
            navigation={"stalls": self.server.num_stalls, "nudges": self.server.num_nudges,
                        "recoveries": self.server.num_recoveries,
                        "bumps": self.sim.robot.num_bumps},
        )


def _empty_geometry():
    from segue.grid import GridGeometry

    return GridGeometry(0, 0)


METHODS = ("segue-us", "segue-is", "noscore-us", "noscore-is", "frontier", "rrg-nbv")


def resolve_world(name: str) -> str:
    """``"embedded"``, a shared world's name (``small_house``, ``bookstore``: found under
    :func:`segue.paths.shared_worlds_dir`) or a ``.world`` path."""
    if name == "embedded" or name.endswith(".world") or "/" in name:
        return name
    from segue.paths import shared_worlds_dir

    path = shared_worlds_dir() / name / f"{name}.world"
    if not path.is_file():
        raise FileNotFoundError(f"world {name!r}: {path} not found (set SEGUE_SHARED_DIR)")
    return str(path)


def episode_summary(world: str, r: EpisodeResult, wall_s: float) -> dict[str, Any]:
    """The numbers of one episode for tables (JSON-friendly)."""
    pt = r.planning_times_s * 1e3 if len(r.planning_times_s) else np.zeros(1)
    return {
        "world": Path(world).stem if world != "embedded" else "embedded",
        "method": r.method, "seed": r.seed, "termination": r.termination,
        "terminated_by_explorer": r.terminated_by_explorer, "explorer_state": r.explorer_state,
        "sim_time_s": r.sim_time_s, "path_length_m": r.path_length_m,
        "coverage": r.final_coverage, "average_entropy": r.final_average_entropy,
        "feature_cell_entropy": feature_cell_entropy(r.final_coverage, r.final_average_entropy),
        "ending_rule": r.ending_rule,
        "goals": [r.goals_sent, r.goals_reached, r.goals_failed],
        "navigation": dict(r.navigation),
        "planning_ms_median": float(np.median(pt)), "planning_ms_max": float(pt.max()),
        "wall_s": wall_s, "timings_s": {k: round(v, 2) for k, v in r.timings_s.items()},
    }


def feature_cell_entropy(coverage: float, average_entropy: float,
                         num_classes: int = 150) -> float:
    """h, the mean entropy of the cells that hold a feature [nats], from the two metrics: the
    average entropy E counts a known cell without a feature at ln M, so
    E = (1 - C) ln M + C h and h = (E - (1 - C) ln M) / C (NaN at C = 0)."""
    if not coverage > 0:
        return float("nan")
    return float((average_entropy - (1.0 - coverage) * np.log(num_classes)) / coverage)


def effective_config(cfg: EpisodeConfig, method: str) -> dict[str, Any]:
    """The settings that decide an episode, as a flat JSON-friendly dict: what the
    one-configuration test compares between ``segue.episode`` and the ROS launch."""
    strategy = make_strategy(method, cfg.strategy_params)
    sc = getattr(strategy, "config", None)
    occ = cfg.occupancy
    out: dict[str, Any] = {
        "method": method,
        "projection": cfg.projection,
        "camera/width": cfg.sim.camera.width,
        "camera/height": cfg.sim.camera.height,
        "camera/hfov_deg": cfg.sim.camera.hfov_deg,
        "camera/rate_hz": cfg.sim.camera.rate_hz,
        "lidar/max_range_m": cfg.sim.lidar.max_range_m,
        "occupancy/backend": occ.backend,
        "occupancy/column_bin_height_m": occ.column_bin_height_m,
        "occupancy/max_range_m": occ.max_range_m,
        "occupancy/clear_rays_above_band": occ.clear_rays_above_band,
        "occupancy/clear_max_z_m": occ.clear_max_z_m,
        "occupancy/obstacle_min_z_m": occ.obstacle_min_z_m,
        "occupancy/obstacle_max_z_m": occ.obstacle_max_z_m,
        "occupancy/resolution_m": occ.resolution_m,
        "navigation/robot_radius_m": cfg.navigation.planner.robot_radius_m,
        "navigation/lookahead_m": cfg.navigation.lookahead_m,
    }
    if sc is not None and hasattr(sc, "view"):
        out.update({
            "view/hfov_rad": sc.view.hfov_rad,
            "view/max_range_m": sc.view.max_range_m,
            "view/min_range_m": sc.view.min_range_m,
            "view/unknown_is_transparent": sc.view.unknown_is_transparent,
            "view/seal_wall_gaps": sc.view.seal_wall_gaps,
            "tau": sc.tau,
            "min_visible_cells": sc.min_visible_cells,
            "unobservable_after_visits": sc.unobservable_after_visits,
            "uniform/num_samples": sc.uniform.num_samples,
            "importance/iterations": sc.importance.iterations,
            "importance/samples_per_iteration": sc.importance.samples_per_iteration,
        })
    return out


def _episode_job(args) -> dict[str, Any]:
    world, method, seed, cfg = args
    t0 = time.perf_counter()
    r = run_episode(resolve_world(world), method, cfg, seed=seed)
    return episode_summary(world, r, time.perf_counter() - t0)


def ended_how(d: Mapping[str, Any]) -> str:
    """A short termination class for tables: done (the strategy's own stop), failed (the
    explorer gave up), budget (a budget ran out)."""
    if d.get("ending_rule"):
        return str(d["ending_rule"])
    if not d["terminated_by_explorer"]:
        return "budget"
    return "failed" if d["explorer_state"] == "failed" else "done"


def summary_table(rows: list[Mapping[str, Any]]) -> str:
    """Markdown table, one row per (world, method): mean +- std over the seeds."""
    def ms(values, fmt):
        a = np.asarray(values, dtype=np.float64)
        return f"{a.mean():{fmt}} +- {a.std():{fmt}}" if len(a) > 1 else f"{a.mean():{fmt}}"

    out = ["| world | method | seeds | coverage | average entropy [nats] | h [nats] | path [m] "
           "| sim time [s] | wall [s] | ended |",
           "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]
    keys = []
    for d in rows:
        k = (d["world"], d["method"])
        if k not in keys:
            keys.append(k)
    for world, method in keys:
        g = [d for d in rows if d["world"] == world and d["method"] == method]
        ended: dict[str, int] = {}
        for d in g:
            ended[ended_how(d)] = ended.get(ended_how(d), 0) + 1
        out.append(
            f"| {world} | {method} | {len(g)} | {ms([d['coverage'] for d in g], '.3f')} | "
            f"{ms([d['average_entropy'] for d in g], '.2f')} | "
            f"{ms([d.get('feature_cell_entropy', float('nan')) for d in g], '.2f')} | "
            f"{ms([d['path_length_m'] for d in g], '.0f')} | "
            f"{ms([d['sim_time_s'] for d in g], '.0f')} | {ms([d['wall_s'] for d in g], '.0f')} | "
            + ", ".join(f"{v} {k}" for k, v in sorted(ended.items())) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    """``python3 -m segue.episode [--world embedded small_house ...] [--method ...]
    [--seeds 0 1 2] [--jobs 2] [--out FILE.jsonl]``: run episodes (``--jobs`` at a time, each in
    its own process), print one line per episode, then a table of mean +- std per world and
    method."""
    import argparse
    import json
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ap = argparse.ArgumentParser(description="Run exploration episodes in one process each.")
    ap.add_argument("--world", nargs="+", default=["embedded"],
                    help='"embedded", small_house, bookstore (the shared worlds) or .world paths')
    ap.add_argument("--method", nargs="+", default=["segue-us"],
                    help=f"strategies ({', '.join(METHODS)}) or 'all'")
    ap.add_argument("--seed", type=int, nargs="+", default=[0], dest="seeds",
                    help="seeds (one episode per world, method and seed)")
    ap.add_argument("--max-sim-time", type=float, default=EpisodeConfig.max_sim_time_s)
    ap.add_argument("--projection", default=EpisodeConfig.projection, choices=PROJECTIONS)
    ap.add_argument("--gates", action="store_true",
                    help="SeGuE / No Score with the package's termination gates (the visible-"
                         "cells gate and the unobservable guard) on top of the paper's tau")
    ap.add_argument("--low-beam-navigation", action="store_true",
                    help="navigation plans on a second grid with low-beam clearing (the metrics "
                         "stay on the paper's grid)")
    ap.add_argument("--jobs", type=int, default=1, help="episodes run at the same time")
    ap.add_argument("--out", help="append each episode's summary (JSON lines) to this file")
    args = ap.parse_args(argv)
    methods = list(METHODS) if args.method == ["all"] else args.method
    for w in args.world:
        resolve_world(w)  # fail early on a missing world
    from segue.exploration.segue_strategy import GATED_SEGUE

    base = EpisodeConfig(max_sim_time_s=args.max_sim_time, projection=args.projection,
                         navigation_occupancy=(low_beam_occupancy_config()
                                               if args.low_beam_navigation else None))

    def config_for(method: str) -> EpisodeConfig:
        if args.gates and method.split("-")[0] in ("segue", "noscore"):
            return dataclasses.replace(base, strategy_params=dict(GATED_SEGUE))
        return base

    jobs = [(w, m, s, config_for(m)) for w in args.world for m in methods for s in args.seeds]
    print("world | method | seed | ended because | sim time s | path m | coverage | "
          "average entropy nats | h nats | rule | goals sent/reached/failed | "
          "planning ms median/max | wall s",
          flush=True)
    rows = []

    def report(d):
        rows.append(d)
        print(f"{d['world']} | {d['method']} | {d['seed']} | {d['termination']} | "
              f"{d['sim_time_s']:.0f} | {d['path_length_m']:.1f} | {d['coverage']:.3f} | "
              f"{d['average_entropy']:.2f} | {d['feature_cell_entropy']:.2f} | "
              f"{d['ending_rule']} | {'/'.join(str(v) for v in d['goals'])} | "
              f"{d['planning_ms_median']:.1f}/{d['planning_ms_max']:.1f} | {d['wall_s']:.0f}",
              flush=True)
        if args.out:
            with open(args.out, "a") as fh:
                fh.write(json.dumps(d) + "\n")

    if args.jobs <= 1:
        for j in jobs:
            report(_episode_job(j))
    else:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            futures = {pool.submit(_episode_job, j): k for k, j in enumerate(jobs)}
            for f in as_completed(futures):
                report(f.result())
        order = {(Path(w).stem, m, s): k for k, (w, m, s, _) in enumerate(jobs)}
        rows.sort(key=lambda d: order.get((d["world"], d["method"], d["seed"]), 0))
    print()
    print(summary_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
