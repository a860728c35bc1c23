"""Run episodes in parallel and stream their results to disk.

Each episode runs in a fresh worker process (a ``spawn`` process pool, one task per child, so
episodes share no state and a crash takes only its own episode). When an episode ends its row is
appended to ``episodes.jsonl`` (flushed and fsynced) and ``episodes.csv`` / ``episodes.json`` are
rewritten from all rows (atomically), so an interrupted run keeps every finished row and
``resume`` skips them. An episode that raises becomes a row with ``error`` set (it is retried by
the next resumed run); a worker process that dies is retried once, then recorded as an error.

Per episode the worker also writes ``runs/<slug>/``: ``curves.npz`` (time_s, path_length_m,
coverage, average_entropy), ``trajectory.npy`` (float32 (T, 4) time, x, y, yaw every 0.25 s of
sim time), ``maps.npz`` (occupancy int8, class map int16, entropy float16 and the grid geometry)
and ``classes.png`` (the ADE20K palette PNG of ``segue.mapping.io``). The figures read these.

Progress (tqdm, to stderr): one bar for the whole run (episodes) and one per running episode
(simulated seconds out of the budget).
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import csv
import json
import math
import multiprocessing as mp
import os
import queue as queue_mod
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from segue.eval.experiments import EpisodeSpec, Settings

#: columns of episodes.csv, in order (episodes.json rows have the same keys)
ROW_FIELDS = (
    "key", "world", "method", "params", "overrides", "num_samples", "iterations",
    "samples_per_iteration",
    "seed", "start_index", "start_x_m", "start_y_m", "start_yaw_rad",
    "coverage", "average_entropy_nats", "feature_entropy_nats", "known_cells", "feature_cells",
    "path_length_m", "sim_time_s", "wall_time_s",
    "planning_time_s", "planning_calls", "planning_ms_median", "planning_ms_max",
    "termination", "terminated_by_explorer", "explorer_state",
    "goals_sent", "goals_reached", "goals_failed",
    "navigation_stalls", "navigation_nudges", "navigation_recoveries", "collision_bumps",
    "max_sim_time_s", "max_path_length_m", "machine", "artifacts", "error",
)
TRAJECTORY_PERIOD_S = 0.25


# ---------------------------------------------------------------------------------------------
# Rows
# ---------------------------------------------------------------------------------------------

def _num(x: Any) -> float | None:
    """A float for JSON, None for NaN/inf/None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def spec_fields(spec: EpisodeSpec, settings: Settings) -> dict[str, Any]:
    """The identity columns of a row."""
    s = spec.config.sampler_settings
    return {
        "key": spec.key,
        "world": spec.world.name,
        "method": spec.config.method,
        "params": spec.config.params_json,
        "overrides": spec.config.episode_json,
        "num_samples": s["num_samples"],
        "iterations": s["iterations"],
        "samples_per_iteration": s["samples_per_iteration"],
        "seed": spec.seed,
        "start_index": spec.start_index,
        "start_x_m": spec.start_pose[0],
        "start_y_m": spec.start_pose[1],
        "start_yaw_rad": spec.start_pose[2],
        "max_sim_time_s": _num(settings.max_sim_time_s),
        "max_path_length_m": _num(settings.max_path_length_m),
    }


def row_from_result(spec: EpisodeSpec, settings: Settings, result,
                    artifacts: str = "") -> dict[str, Any]:
    """One results row from an ``EpisodeResult``. Coverage and average entropy are recomputed
    with ``segue.mapping.metrics`` on the final occupancy grid and semantic map (the paper's
    definitions: share of known cells holding a feature; mean entropy in nats over known cells,
    ln 150 where a known cell has no feature)."""
    from segue.eval.paper import feature_entropy
    from segue.eval.report import machine
    from segue.mapping.metrics import summary

    if result.semantic_map is not None:
        result.semantic_map.align_to(result.occupancy.geometry)
        m = summary(result.semantic_map, result.occupancy)
    else:  # no camera frame reached the map: every known cell counts ln M
        known = int(result.occupancy.known_mask().sum())
        m = {"coverage": 0.0, "average_entropy_nats": math.log(150.0) if known else math.nan,
             "known_cells": known, "feature_cells": 0}
    pt = np.asarray(result.planning_times_s, dtype=np.float64)
    nav = getattr(result, "navigation", None) or {}
    row = spec_fields(spec, settings)
    row.update({
        "coverage": _num(m["coverage"]),
        "average_entropy_nats": _num(m["average_entropy_nats"]),
        "feature_entropy_nats": _num(feature_entropy(m["coverage"], m["average_entropy_nats"])),
        "known_cells": int(m["known_cells"]),
        "feature_cells": int(m["feature_cells"]),
        "path_length_m": _num(result.path_length_m),
        "sim_time_s": _num(result.sim_time_s),
        "wall_time_s": _num(result.timings_s.get("total")),
        "planning_time_s": _num(pt.sum()),
        "planning_calls": int(pt.size),
        "planning_ms_median": _num(np.median(pt) * 1e3) if pt.size else None,
        "planning_ms_max": _num(pt.max() * 1e3) if pt.size else None,
        "termination": str(result.termination),
        "terminated_by_explorer": bool(result.terminated_by_explorer),
        "explorer_state": str(result.explorer_state),
        "goals_sent": int(result.goals_sent),
        "goals_reached": int(result.goals_reached),
        "goals_failed": int(result.goals_failed),
        **{k: (int(nav[n]) if n in nav else None) for k, n in (
            ("navigation_stalls", "stalls"), ("navigation_nudges", "nudges"),
            ("navigation_recoveries", "recoveries"), ("collision_bumps", "bumps"))},
        "machine": machine(),  # the wall times' machine (runs may be merged across machines)
        "artifacts": artifacts,
        "error": "",
    })
    return row


def error_row(spec: EpisodeSpec, settings: Settings, message: str) -> dict[str, Any]:
    row: dict[str, Any] = {k: None for k in ROW_FIELDS}
    row.update(spec_fields(spec, settings))
    row.update({"termination": "error", "error": message[-2000:], "artifacts": ""})
    return row


def save_artifacts(result, folder: Path) -> None:
    """curves.npz, trajectory.npy, maps.npz and classes.png of one episode (see module doc)."""
    from segue.mapping.io import save_class_png

    folder.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(folder / "curves.npz",
                        **{k: np.asarray(v, np.float64) for k, v in result.curves.items()})
    traj = np.asarray(result.trajectory, np.float64).reshape(-1, 4)
    if len(traj) > 1:
        dt = float(np.median(np.diff(traj[:, 0]))) or TRAJECTORY_PERIOD_S
        step = max(1, int(round(TRAJECTORY_PERIOD_S / dt)))
        keep = np.unique(np.r_[np.arange(0, len(traj), step), len(traj) - 1])
        traj = traj[keep]
    np.save(folder / "trajectory.npy", traj.astype(np.float32))
    occ = result.occupancy
    g = occ.geometry
    if result.semantic_map is not None:
        result.semantic_map.align_to(g)
        classes = result.semantic_map.class_map().astype(np.int16)
        entropy = result.semantic_map.entropy_nats().astype(np.float16)
    else:
        classes = np.full(g.shape, -1, np.int16)
        entropy = np.full(g.shape, math.log(150.0), np.float16)
    np.savez_compressed(folder / "maps.npz", occupancy=np.asarray(occ.data, np.int8),
                        classes=classes, entropy_nats=entropy,
                        geometry=np.array([g.width, g.height, g.resolution_m, g.origin_x_m,
                                           g.origin_y_m], np.float64))
    save_class_png(classes, folder / "classes.png")


# ---------------------------------------------------------------------------------------------
# The worker side
# ---------------------------------------------------------------------------------------------

_QUEUE = None  # the progress queue of this worker process


def _worker_init(progress_queue) -> None:
    global _QUEUE
    _QUEUE = progress_queue


def _report(*msg) -> None:
    if _QUEUE is not None:
        with contextlib.suppress(Exception):
            _QUEUE.put_nowait(msg)


def _progress_reporter(key: str, min_interval_s: float = 0.5):
    """A ``run_episode`` progress callback that sends the episode's simulated time to the
    parent's progress bars (at most every ``min_interval_s`` of wall time); None without a
    queue (in-process runs)."""
    if _QUEUE is None:
        return None
    last = [0.0]

    def report(sim_time_s: float, path_length_m: float) -> None:
        now = time.monotonic()
        if now - last[0] >= min_interval_s:
            last[0] = now
            _report("progress", key, float(sim_time_s))

    return report


def run_spec(spec: EpisodeSpec, settings: Settings, out_dir: str | None) -> dict[str, Any]:
    """Run one episode (in a worker or in-process) and return its row; exceptions become an
    error row."""
    from segue.episode import run_episode

    _report("start", spec.key, 0.0)
    try:
        world = spec.world.load()
        cfg = settings.episode_config(spec)
        result = run_episode(world, spec.config.method, cfg, seed=spec.seed,
                             progress=_progress_reporter(spec.key))
        artifacts = ""
        if out_dir is not None:
            rel = Path("runs") / spec.slug
            save_artifacts(result, Path(out_dir) / rel)
            artifacts = str(rel)
        row = row_from_result(spec, settings, result, artifacts)
    except Exception:  # recorded, the run goes on
        row = error_row(spec, settings, traceback.format_exc())
    _report("end", spec.key, row.get("sim_time_s") or 0.0)
    return row


# ---------------------------------------------------------------------------------------------
# Result files
# ---------------------------------------------------------------------------------------------

def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _csv_value(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return v


class ResultStore:
    """Rows of a run on disk: ``episodes.jsonl`` (append-only, the source of truth for resume),
    ``episodes.csv`` and ``episodes.json`` (rewritten after every row)."""

    def __init__(self, out_dir: str | Path) -> None:
        self.dir = Path(out_dir)
        self.jsonl = self.dir / "episodes.jsonl"
        self.csv = self.dir / "episodes.csv"
        self.json = self.dir / "episodes.json"
        self.rows: dict[str, dict[str, Any]] = {}

    def load(self) -> list[dict[str, Any]]:
        """Read existing rows (episodes.jsonl, else episodes.json); a torn last line is skipped.
        A later row of the same key replaces an earlier one."""
        self.rows = {}
        if self.jsonl.is_file():
            for line in self.jsonl.read_text().splitlines():
                line = line.strip()
                if not line:
                    continue
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue  # interrupted mid-write
                if isinstance(row, dict) and "key" in row:
                    self.rows[row["key"]] = row
        elif self.json.is_file():
            for row in json.loads(self.json.read_text()):
                self.rows[row["key"]] = row
        return list(self.rows.values())

    def done_keys(self) -> set[str]:
        """Keys of rows that finished without error."""
        return {k for k, r in self.rows.items() if not r.get("error")}

    def add(self, row: dict[str, Any]) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        with open(self.jsonl, "a") as f:
            f.write(json.dumps(row, sort_keys=True) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.rows[row["key"]] = row
        self.write_tables()

    def write_tables(self) -> None:
        """Rewrite episodes.csv and episodes.json from the rows."""
        self.dir.mkdir(parents=True, exist_ok=True)
        rows = list(self.rows.values())
        _atomic_write(self.json, json.dumps(rows, indent=1, sort_keys=True) + "\n")
        tmp = self.csv.with_name(self.csv.name + ".tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(ROW_FIELDS), extrasaction="ignore")
            w.writeheader()
            for r in rows:
                w.writerow({k: _csv_value(r.get(k)) for k in ROW_FIELDS})
        os.replace(tmp, self.csv)


def read_csv_rows(path: str | Path) -> list[dict[str, Any]]:
    """Rows of an episodes.csv with numbers parsed back (empty = None)."""
    ints = {"num_samples", "iterations", "samples_per_iteration", "seed", "start_index",
            "known_cells", "feature_cells", "planning_calls", "goals_sent", "goals_reached",
            "goals_failed", "navigation_stalls", "navigation_nudges", "navigation_recoveries",
            "collision_bumps"}
    text = {"key", "world", "method", "params", "overrides", "termination", "explorer_state",
            "machine", "artifacts", "error"}
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row: dict[str, Any] = {}
            for k, v in r.items():
                if k in text:
                    row[k] = v
                elif v == "":
                    row[k] = None
                elif k == "terminated_by_explorer":
                    row[k] = v == "True"
                elif k in ints:
                    row[k] = int(v)
                else:
                    row[k] = float(v)
            out.append(row)
    return out


# ---------------------------------------------------------------------------------------------
# Progress bars
# ---------------------------------------------------------------------------------------------

class Progress:
    """An overall bar (episodes) and one bar per running episode (sim time), on stderr."""

    def __init__(self, total: int, budget_s: float, workers: int, enabled: bool = True) -> None:
        self.enabled = enabled
        self.budget_s = budget_s
        self.bars: dict[str, Any] = {}
        self.free_slots = list(range(1, workers + 1))
        self.finished: set[str] = set()
        self.overall = None
        if enabled:
            from tqdm import tqdm

            self._tqdm = tqdm
            self.overall = tqdm(total=total, desc="episodes", unit="ep", position=0,
                                file=sys.stderr, dynamic_ncols=True)

    def _bar(self, key: str):
        if key not in self.bars:
            slot = self.free_slots.pop(0) if self.free_slots else None
            desc = key.split("|")
            label = f"{desc[0]} {desc[1]} {desc[3]}"
            self.bars[key] = (self._tqdm(total=round(self.budget_s, 1), desc=label, unit="sim s",
                                         position=slot, leave=False, file=sys.stderr,
                                         dynamic_ncols=True,
                                         bar_format="{desc}: {percentage:3.0f}%|{bar}| "
                                                    "{n:.0f}/{total:.0f} sim s [{elapsed}]"),
                              slot)
        return self.bars[key][0]

    def message(self, kind: str, key: str, t: float) -> None:
        if not self.enabled or key in self.finished:
            return
        if kind == "end":
            self.close_episode(key)
            return
        bar = self._bar(key)
        bar.n = min(t, self.budget_s)
        bar.refresh()

    def close_episode(self, key: str) -> None:
        if key in self.bars:
            bar, slot = self.bars.pop(key)
            bar.close()
            if slot is not None:
                self.free_slots.append(slot)
                self.free_slots.sort()

    def episode_done(self, row: dict[str, Any]) -> None:
        if not self.enabled or self.overall is None:
            return
        self.finished.add(row["key"])
        self.close_episode(row["key"])
        self.overall.update(1)
        cov = row.get("coverage")
        self.overall.set_postfix_str(
            f"last: {row['world']} {row['method']} s{row['seed']} "
            + ("ERROR" if row.get("error") else f"cov {cov:.3f}"))

    def close(self) -> None:
        for key in list(self.bars):
            self.close_episode(key)
        if self.overall is not None:
            self.overall.close()


# ---------------------------------------------------------------------------------------------
# The run
# ---------------------------------------------------------------------------------------------

def run_episodes(specs: Sequence[EpisodeSpec], settings: Settings, out_dir: str | Path,
                 workers: int = 2, resume: bool = False, progress: bool = True,
                 on_row: Callable[[dict[str, Any]], None] | None = None,
                 max_crash_retries: int = 1, scheduler: Any = None) -> list[dict[str, Any]]:
    """Run the episodes not done yet (all, unless ``resume``) on ``workers`` processes
    (``workers <= 0``: in this process, one after another), or on the dask.distributed
    ``scheduler`` (an address such as ``tcp://host:8786``, or a cluster object), and return
    every row of the results folder, finished and earlier ones. Rows are stored as they arrive,
    the same files either way."""
    store = ResultStore(out_dir)
    if resume:
        store.load()
    else:
        for p in (store.jsonl, store.csv, store.json):
            p.unlink(missing_ok=True)
    done = store.done_keys()
    todo = [s for s in specs if s.key not in done]
    bars = Progress(len(specs), settings.max_sim_time_s, max(workers, 1), enabled=progress)
    if bars.overall is not None:
        bars.overall.update(len(specs) - len(todo))

    def finish(row: dict[str, Any]) -> None:
        store.add(row)
        bars.episode_done(row)
        if on_row is not None:
            on_row(row)

    try:
        if scheduler is not None:
            _run_dask(todo, settings, str(out_dir), scheduler, bars, finish)
        elif workers <= 0:
            _run_inline(todo, settings, str(out_dir), bars, finish)
        else:
            _run_pool(todo, settings, str(out_dir), workers, bars, finish, max_crash_retries)
    finally:
        bars.close()
    return list(store.rows.values())


def run_spec_packed(spec: EpisodeSpec, settings: Settings) -> tuple[dict[str, Any],
                                                                   dict[str, bytes]]:
    """Run one episode on a cluster worker: its row and its artifact files (path relative to
    the results folder -> bytes), so that the client writes them where the local pool would,
    with no shared file system needed."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="segue-episode-") as tmp:
        row = run_spec(spec, settings, tmp)
        files = {}
        if row.get("artifacts"):
            folder = Path(tmp) / row["artifacts"]
            for f in sorted(folder.iterdir()):
                if f.is_file():
                    files[str(Path(row["artifacts"]) / f.name)] = f.read_bytes()
    return row, files


def _run_dask(todo: Sequence[EpisodeSpec], settings: Settings, out_dir: str, scheduler: Any,
              bars: Progress, finish: Callable[[dict[str, Any]], None]) -> None:
    """Episodes as dask.distributed tasks (one per episode, not pure: each runs once); rows and
    artifacts come back to this process, which stores them as the local pool does. A task whose
    worker died more often than the scheduler allows becomes an error row."""
    from distributed import Client, as_completed

    if not todo:
        return
    saved_path = list(sys.path)
    sys.path[:] = _child_sys_path()
    try:
        client = Client(scheduler)
    finally:
        sys.path[:] = saved_path
    try:
        futures = {client.submit(run_spec_packed, spec, settings, pure=False,
                                 key=f"segue-episode-{spec.slug}-{os.getpid()}-{time.time()}"):
                   spec for spec in todo}
        for fut in as_completed(list(futures)):
            spec = futures[fut]
            try:
                row, files = fut.result()
            except Exception:
                finish(error_row(spec, settings, "on the dask cluster: "
                                 + traceback.format_exc()))
                continue
            for rel, data in files.items():
                dst = Path(out_dir) / rel
                dst.parent.mkdir(parents=True, exist_ok=True)
                dst.write_bytes(data)
            finish(row)
    finally:
        client.close()


def export_results(rows: Sequence[dict[str, Any]], run_info: dict[str, Any],
                   folder: str | Path) -> Path:
    """Write the per-episode rows (``episodes.jsonl``, ``episodes.csv``, ``episodes.json``,
    sorted by key) and ``run.json`` to ``folder`` for committing: tables and report rebuild from
    them (``python3 -m segue.eval --from-results``). Machine paths are removed (tracebacks,
    the command)."""
    from segue.eval.report import sanitize

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    store = ResultStore(folder)
    clean = []
    for r in sorted(rows, key=lambda x: x["key"]):
        r = dict(r)
        if r.get("error"):
            r["error"] = sanitize(r["error"])
        clean.append(r)
    store.rows = {r["key"]: r for r in clean}
    _atomic_write(store.jsonl, "".join(json.dumps(r, sort_keys=True) + "\n" for r in clean))
    store.write_tables()
    info = {k: v for k, v in run_info.items()}
    if "command" in info:
        info["command"] = sanitize(info["command"])
    _atomic_write(folder / "run.json", json.dumps(info, indent=1, sort_keys=True) + "\n")
    return folder


def _run_inline(todo: Iterable[EpisodeSpec], settings: Settings, out_dir: str, bars: Progress,
                finish: Callable[[dict[str, Any]], None]) -> None:
    global _QUEUE
    q: queue_mod.Queue = queue_mod.Queue()
    _QUEUE = q
    try:
        for spec in todo:
            row = run_spec(spec, settings, out_dir)
            while not q.empty():
                bars.message(*q.get_nowait())
            finish(row)
    finally:
        _QUEUE = None


def _run_pool(todo: Sequence[EpisodeSpec], settings: Settings, out_dir: str, workers: int,
              bars: Progress, finish: Callable[[dict[str, Any]], None],
              max_crash_retries: int) -> None:
    ctx = mp.get_context("spawn")
    # one BLAS/OpenMP thread per worker (the workers are the parallelism); spawned children
    # read these at start-up
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    q = ctx.Queue()
    crashes: dict[str, int] = {}
    pending = list(todo)
    saved_path = list(sys.path)
    sys.path[:] = _child_sys_path()  # read by every worker the pool spawns
    try:
        _pool_loop(pending, settings, out_dir, workers, bars, finish, max_crash_retries, ctx, q,
                   crashes)
    finally:
        sys.path[:] = saved_path


def _pool_loop(pending, settings, out_dir, workers, bars, finish, max_crash_retries, ctx, q,
               crashes) -> None:
    while pending:
        # a fresh process per episode where Python allows it (3.11+; 3.8 reuses workers)
        fresh: dict[str, Any] = {"max_tasks_per_child": 1} if sys.version_info >= (3, 11) else {}
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                    initializer=_worker_init, initargs=(q,), **fresh) as pool:
            futures = {pool.submit(run_spec, s, settings, out_dir): s for s in pending}
            pending = []
            broken = False
            try:
                while futures:
                    done, _ = cf.wait(list(futures), timeout=0.2,
                                      return_when=cf.FIRST_COMPLETED)
                    _drain(q, bars)
                    for fut in done:
                        spec = futures.pop(fut)
                        try:
                            finish(fut.result())
                        except cf.process.BrokenProcessPool:
                            broken = True
                            crashes[spec.key] = crashes.get(spec.key, 0) + 1
                            bars.close_episode(spec.key)
                            if crashes[spec.key] > max_crash_retries:
                                finish(error_row(spec, settings, "the worker process died "
                                                 f"{crashes[spec.key]} times"))
                            else:
                                pending.append(spec)
                    if broken:
                        break
            except KeyboardInterrupt:
                for f in futures:  # Executor.shutdown(cancel_futures=True) is 3.9+
                    f.cancel()
                pool.shutdown(wait=False)
                raise
            if broken:  # the pool is unusable: every unfinished episode goes to a new one
                for spec in futures.values():
                    if spec not in pending:
                        pending.append(spec)
                    bars.close_episode(spec.key)
        _drain(q, bars)


def _child_sys_path() -> list[str]:
    """``sys.path`` for spawned workers: the folder whose ``segue`` holds the compiled
    ``_core`` first.

    In a catkin devel space the package's generated ``__init__`` puts the source checkout at the
    front of ``sys.path`` and extends ``segue.__path__`` to the devel folder with ``_core``. A
    spawned child gets the parent's ``sys.path`` and would import the source ``segue`` alone
    (without ``_core``); with the devel folder first it imports the package as the parent did.
    """
    import segue

    first = []
    for p in segue.__path__:
        if any(Path(p).glob("_core*.so")):
            first.append(str(Path(p).parent))
    return first + [p for p in sys.path if p not in first]


def _drain(q, bars: Progress) -> None:
    while True:
        try:
            msg = q.get_nowait()
        except (queue_mod.Empty, OSError, ValueError):
            return
        bars.message(*msg)


def default_workers() -> int:
    """One worker per core."""
    return max(1, os.cpu_count() or 1)

