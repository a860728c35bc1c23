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
from typing import Any

import numpy as np

from segue.config import check
from segue.exploration.explorer import Explorer, ExplorerConfig, ExplorerStatus
from segue.exploration.strategies import make_strategy
from segue.exploration.types import ExplorationInput
from segue.grid import OccupancyGrid

PROJECTIONS = ("depth", "lidar")


def _sim_config():
    from segue.sim.simulator import SimConfig

    return SimConfig()


def _occupancy_config():
    from segue.core import OccupancyMapperConfig

    # Beams clear cells only up to 5 cm above the VLP-16 (mounted at 0.40 m): a beam rising above
    # a bed or a sofa says nothing about the column below it, and without the limit the tops of
    # low furniture became "known free" cells that no LiDAR point (and, with the LiDAR
    # projection, no feature) can ever reach (8 % of the known cells of the embedded world).
    return OccupancyMapperConfig(max_range_m=10.0, clear_max_z_m=0.45)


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
    """Everything an episode needs besides the world, the method name and the seed."""

    max_sim_time_s: float = 900.0  #: budget of simulated time [s]
    max_path_length_m: float = float("inf")  #: budget of driven distance [m]
    control_dt_s: float = 0.05  #: simulator and navigation step [s]
    explorer_period_s: float = 0.25  #: how often the explorer sees new maps [s]
    metrics_period_s: float = 2.0  #: spacing of the metric curves [s of sim time]
    projection: str = "depth"  #: "depth" (RGB-D image) or "lidar" (LiDAR points, the paper's)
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
    occupancy: Any = field(default_factory=_occupancy_config)  #: core.OccupancyMapperConfig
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
    termination: str  #: why the episode ended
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
    from segue.core import OccupancyMapper
    from segue.mapping.metrics import average_entropy, coverage
    from segue.mapping.projection import project_depth, project_points
    from segue.mapping.semantic_map import SemanticMap
    from segue.perception import EXTRACTORS
    from segue.sim.navigation_server import InProcessNavigationClient, NavigationServer
    from segue.sim.sensors import LidarMeasurement
    from segue.sim.simulator import Simulator
    from segue.transforms import invert

    wall0 = time.perf_counter()
    timings = {k: 0.0 for k in ("sim", "occupancy", "perception", "semantic", "explorer",
                                "navigation", "metrics")}

    def tick(key: str, t0: float) -> float:
        t1 = time.perf_counter()
        timings[key] += t1 - t0
        return t1

    sim_cfg = cfg.sim
    if cfg.semantic_period_s > 0 and sim_cfg.camera.rate_hz * cfg.semantic_period_s > 1.0:
        # frames the semantic mapper would skip are not rendered at all
        sim_cfg = dataclasses.replace(sim_cfg, camera=dataclasses.replace(
            sim_cfg.camera, rate_hz=1.0 / cfg.semantic_period_s))
    sim = Simulator(_load_world(world), sim_cfg, seed=seed)
    mapper = OccupancyMapper(cfg.occupancy)
    params = dict(cfg.extractor_params)
    if cfg.extractor == "simulated":
        params.setdefault("seed", seed)
    extractor = EXTRACTORS.create(cfg.extractor, params)
    server = NavigationServer(cfg.navigation)
    explorer = Explorer(make_strategy(method, cfg.strategy_params, seed=seed),
                        InProcessNavigationClient(server), cfg.explorer)
    T_cam_lidar = invert(sim.T_base_cam) @ sim.T_base_lidar

    grid: OccupancyGrid | None = None
    smap: SemanticMap | None = None
    last_scan = None
    traj: list[tuple[float, float, float, float]] = []
    curves: dict[str, list[float]] = {k: [] for k in ("time_s", "path_length_m", "coverage",
                                                       "average_entropy")}
    path_m = 0.0
    prev = sim.robot_pose
    next_explorer_s = 0.0
    next_metrics_s = 0.0
    next_semantic_s = 0.0
    termination = ""
    budget_hit = False
    explorer.start()

    def record_metrics() -> None:
        t0 = time.perf_counter()
        if grid is not None and smap is not None:
            smap.align_to(grid.geometry)
            cov, ent = float(coverage(smap, grid)), float(average_entropy(smap, grid))
        else:
            cov, ent = 0.0, float(np.log(150.0))
        if curves["time_s"] and curves["time_s"][-1] >= sim.time_s - 1e-9:
            for v in curves.values():  # the final record at a sample's time replaces it
                v.pop()
        curves["time_s"].append(sim.time_s)
        curves["path_length_m"].append(path_m)
        curves["coverage"].append(cov)
        curves["average_entropy"].append(ent)
        explorer.set_metrics(coverage=cov, average_entropy=ent)
        if progress is not None:
            progress(float(sim.time_s), float(path_m))
        tick("metrics", t0)

    while True:
        t0 = time.perf_counter()
        measurements = sim.poll_sensors()
        t0 = tick("sim", t0)
        frames = []
        for m in measurements:
            if isinstance(m, LidarMeasurement):
                mapper.insert_scan(m.scan.points, m.scan.T_map_sensor)
                last_scan = m.scan
            else:
                frames.append(m)
        if measurements:
            grid = mapper.grid()
        t0 = tick("occupancy", t0)
        for frame in frames:
            if grid is None or frame.stamp_s + 1e-9 < next_semantic_s:
                continue
            next_semantic_s = frame.stamp_s + cfg.semantic_period_s
            pf = extractor.extract(frame)
            t0 = tick("perception", t0)
            if smap is None:
                smap = SemanticMap(grid.geometry, extractor.head, cfg.semantic,
                                   extractor_name=cfg.extractor)
            smap.align_to(grid.geometry)
            if cfg.projection == "depth":
                proj = project_depth(frame, pf, cfg.projection_config)
            elif last_scan is not None:
                proj = project_points(last_scan.points, frame.camera, T_cam_lidar,
                                      last_scan.T_map_sensor, pf, cfg.projection_config)
            else:
                proj = None
            if proj is not None:
                smap.integrate_projection(proj)
            t0 = tick("semantic", t0)

        if sim.time_s + 1e-9 >= next_metrics_s:
            record_metrics()
            next_metrics_s += cfg.metrics_period_s
            t0 = time.perf_counter()
        if grid is not None and smap is not None and sim.time_s + 1e-9 >= next_explorer_s:
            smap.align_to(grid.geometry)
            obs = ExplorationInput(grid, smap.score_grid(), smap.converged_mask(),
                                   smap.feature_mask(), sim.robot_pose, sim.time_s)
            explorer.step(obs)
            next_explorer_s += cfg.explorer_period_s
            t0 = tick("explorer", t0)
            if explorer.finished:
                termination = explorer.reason
                break
        if sim.time_s >= cfg.max_sim_time_s - 1e-9:
            termination = f"simulated time budget of {cfg.max_sim_time_s:g} s reached"
            budget_hit = True
            break
        if path_m >= cfg.max_path_length_m:
            termination = f"path length budget of {cfg.max_path_length_m:g} m reached"
            budget_hit = True
            break

        v, w = server.step(cfg.control_dt_s, sim.robot_pose, grid) if grid is not None else (0, 0)
        t0 = tick("navigation", t0)
        sim.set_cmd_vel(v, w)
        sim.step(cfg.control_dt_s)
        tick("sim", t0)
        pose = sim.robot_pose
        path_m += float(np.hypot(pose[0] - prev[0], pose[1] - prev[1]))
        prev = pose
        traj.append((sim.time_s, *pose))

    state = explorer.state.value
    if budget_hit:
        explorer.stop(termination)
    record_metrics()
    t = explorer.tracker
    timings["total"] = time.perf_counter() - wall0
    return EpisodeResult(
        method=method,
        seed=seed,
        termination=termination,
        explorer_state=state,
        terminated_by_explorer=not budget_hit,
        sim_time_s=sim.time_s,
        path_length_m=path_m,
        trajectory=np.asarray(traj, dtype=np.float64).reshape(-1, 4),
        occupancy=grid if grid is not None else OccupancyGrid.unknown(_empty_geometry()),
        semantic_map=smap,
        curves={k: np.asarray(v, dtype=np.float64) for k, v in curves.items()},
        history=list(explorer.history),
        goals_sent=t.goals_sent,
        goals_reached=t.goals_reached,
        goals_failed=t.goals_failed,
        planning_times_s=np.asarray(explorer.planning_times_s),
        timings_s=timings,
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
        "goals": [r.goals_sent, r.goals_reached, r.goals_failed],
        "planning_ms_median": float(np.median(pt)), "planning_ms_max": float(pt.max()),
        "wall_s": wall_s, "timings_s": {k: round(v, 2) for k, v in r.timings_s.items()},
    }


def _episode_job(args) -> dict[str, Any]:
    world, method, seed, cfg = args
    t0 = time.perf_counter()
    r = run_episode(resolve_world(world), method, cfg, seed=seed)
    return episode_summary(world, r, time.perf_counter() - t0)


def ended_how(d: Mapping[str, Any]) -> str:
    """A short termination class for tables: done (the strategy's own stop), failed (the
    explorer gave up), budget (a budget ran out)."""
    if not d["terminated_by_explorer"]:
        return "budget"
    return "failed" if d["explorer_state"] == "failed" else "done"


def summary_table(rows: list[Mapping[str, Any]]) -> str:
    """Markdown table, one row per (world, method): mean +- std over the seeds."""
    def ms(values, fmt):
        a = np.asarray(values, dtype=np.float64)
        return f"{a.mean():{fmt}} +- {a.std():{fmt}}" if len(a) > 1 else f"{a.mean():{fmt}}"

    out = ["| world | method | seeds | coverage | average entropy [nats] | path [m] | sim time [s] "
           "| wall [s] | ended |", "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]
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
    ap.add_argument("--jobs", type=int, default=1, help="episodes run at the same time")
    ap.add_argument("--out", help="append each episode's summary (JSON lines) to this file")
    args = ap.parse_args(argv)
    methods = list(METHODS) if args.method == ["all"] else args.method
    for w in args.world:
        resolve_world(w)  # fail early on a missing world
    cfg = EpisodeConfig(max_sim_time_s=args.max_sim_time, projection=args.projection)
    jobs = [(w, m, s, cfg) for w in args.world for m in methods for s in args.seeds]
    print("world | method | seed | ended because | sim time s | path m | coverage | "
          "average entropy nats | goals sent/reached/failed | planning ms median/max | wall s",
          flush=True)
    rows = []

    def report(d):
        rows.append(d)
        print(f"{d['world']} | {d['method']} | {d['seed']} | {d['termination']} | "
              f"{d['sim_time_s']:.0f} | {d['path_length_m']:.1f} | {d['coverage']:.3f} | "
              f"{d['average_entropy']:.2f} | {'/'.join(str(v) for v in d['goals'])} | "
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
