"""The paper's experiments as data: worlds, method configurations, tables and episode specs.

* **Table I**: every method (frontier, RRG-NBV, No Score US/IS, SeGuE US/IS) with the paper's
  sampler settings (US: ``TABLE_I_US_SAMPLES`` = 200 poses, IS: ``TABLE_I_IS`` = 2 x 50).
* **Table II**: the uniform-sampling sweep, 10, 50, 100, 200, 500, 1000 samples (SeGuE US, and
  No Score US on request).
* **Table III**: the importance-sampling sweep, iterations x samples 2x50, 5x20, 10x10, 10x20,
  10x50, 10x100 (SeGuE IS, and No Score IS on request).

A table row is a :class:`Config` (method + explicit strategy parameters); an episode is a config
in a world from a start pose with a seed (:class:`EpisodeSpec`). Configs that two tables share
(Table I's SeGuE US is Table II's 200-sample row) are run once: episodes are identified by
:attr:`EpisodeSpec.key`, which names the world, method, parameters, seed and start pose.

Worlds by name: ``embedded`` (the package's apartment), ``small_house`` and ``bookstore`` (from
``segue.paths.shared_worlds_dir()``), or any ``.world`` path (models from ``model_paths``).
Every method starts a world's episodes from the same pose (:func:`start_poses`).
"""
from __future__ import annotations

import json
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from segue.config import ConfigError, check

#: the paper's methods, in its table order
METHODS = ("frontier", "rrg-nbv", "noscore-us", "noscore-is", "segue-us", "segue-is")
#: how tables name the methods
DISPLAY_NAMES = {
    "frontier": "Frontier",
    "rrg-nbv": "RRG-NBV",
    "noscore-us": "No Score US",
    "noscore-is": "No Score IS",
    "segue-us": "SeGuE US",
    "segue-is": "SeGuE IS",
}
#: the paper's sweeps
US_SWEEP = (10, 50, 100, 200, 500, 1000)
IS_SWEEP = ((2, 50), (5, 20), (10, 10), (10, 20), (10, 50), (10, 100))
#: the reduced sweeps of ``--quick``
QUICK_US_SWEEP = (10, 100)
QUICK_IS_SWEEP = ((2, 50), (10, 10))

TABLES = ("I", "II", "III")
SHARED_WORLDS = ("small_house", "bookstore")
WORLD_NAMES = ("embedded", *SHARED_WORLDS)
WORLD_DISPLAY = {"embedded": "Embedded apartment", "small_house": "Small House",
                 "bookstore": "Bookstore"}

def canonical_params(params: Any) -> str:
    """Strategy parameters as canonical JSON (sorted keys, no spaces): the identity of a config."""
    return json.dumps(params or {}, sort_keys=True, separators=(",", ":"))


@dataclass(frozen=True)
class Config:
    """A method with explicit strategy parameters (``params_json``, canonical JSON) and, for the
    "beyond the paper" rows, overrides of the episode's configuration (``episode_json``,
    canonical JSON of nested ``EpisodeConfig`` fields, applied by :func:`apply_overrides`)."""

    method: str
    params_json: str = "{}"
    episode_json: str = "{}"

    @property
    def params(self) -> dict[str, Any]:
        return json.loads(self.params_json)

    @property
    def episode_overrides(self) -> dict[str, Any]:
        return json.loads(self.episode_json)

    @property
    def identity(self) -> str:
        """Strategy parameters, plus the episode overrides when there are any (so the paper's
        rows keep the keys they always had)."""
        if self.episode_json == "{}":
            return self.params_json
        return f"{self.params_json}|episode={self.episode_json}"

    @property
    def sampler_settings(self) -> dict[str, int | None]:
        """num_samples (US), iterations and samples_per_iteration (IS); None where n/a."""
        p = self.params
        return {
            "num_samples": p.get("uniform", {}).get("num_samples"),
            "iterations": p.get("importance", {}).get("iterations"),
            "samples_per_iteration": p.get("importance", {}).get("samples_per_iteration"),
        }

    @property
    def slug(self) -> str:
        """A short file-name-safe tag of the parameters ("default", "us1000", "is2x50", hash)."""
        if self.episode_json != "{}":
            return f"x{zlib.crc32(self.identity.encode()):08x}"
        p = self.params
        if not p:
            return "default"
        s = self.sampler_settings
        if set(p) == {"uniform"} and set(p["uniform"]) == {"num_samples"}:
            return f"us{s['num_samples']}"
        if set(p) == {"importance"} and set(p["importance"]) == {"iterations",
                                                                 "samples_per_iteration"}:
            return f"is{s['iterations']}x{s['samples_per_iteration']}"
        return f"p{zlib.crc32(self.params_json.encode()):08x}"

    @property
    def setting(self) -> str:
        """The sampler setting for tables: "1000 samples", "2 x 50", or "" (no sampler)."""
        s = self.sampler_settings
        if s["num_samples"] is not None:
            return f"{s['num_samples']} samples"
        if s["iterations"] is not None:
            return f"{s['iterations']} x {s['samples_per_iteration']}"
        return ""


def uniform_config(method: str, num_samples: int) -> Config:
    return Config(method, canonical_params({"uniform": {"num_samples": int(num_samples)}}))


def importance_config(method: str, iterations: int, samples: int) -> Config:
    return Config(method, canonical_params(
        {"importance": {"iterations": int(iterations), "samples_per_iteration": int(samples)}}))


def default_config(method: str) -> Config:
    """A method with its Config defaults, sampler parameters written out (so Table I's SeGuE US
    is the same episode as Table II's row with the default sample count)."""
    from segue.exploration.sampling import ImportanceSamplerConfig, UniformSamplerConfig

    if method.endswith("-us"):
        return uniform_config(method, UniformSamplerConfig().num_samples)
    if method.endswith("-is"):
        d = ImportanceSamplerConfig()
        return importance_config(method, d.iterations, d.samples_per_iteration)
    return Config(method)


@dataclass(frozen=True)
class TableRow:
    """One row of a results table: its id (for the paper's numbers), name and config."""

    row_id: str
    name: str
    config: Config


@dataclass(frozen=True)
class Table:
    table_id: str  #: "I", "II", "III"
    title: str
    rows: tuple[TableRow, ...]


#: Table I's sampler settings, the paper's: its Table I rows equal the 200-sample row of its
#: Table II and the 2 x 50 row of its Table III
TABLE_I_US_SAMPLES = 200
TABLE_I_IS = (2, 50)  #: iterations, samples per iteration


def table_i_config(method: str) -> Config:
    """A method as Table I runs it: US with 200 samples, IS with 2 x 50, others as they are."""
    if method.endswith("-us"):
        return uniform_config(method, TABLE_I_US_SAMPLES)
    if method.endswith("-is"):
        return importance_config(method, *TABLE_I_IS)
    return Config(method)


def table_i(methods: Sequence[str] = METHODS) -> Table:
    rows = tuple(TableRow(m, DISPLAY_NAMES.get(m, m), table_i_config(m)) for m in methods)
    return Table("I", "Exploration methods (US 200 samples, IS 2 x 50, as the paper)", rows)


def table_ii(methods: Sequence[str] = ("segue-us",), sweep: Sequence[int] = US_SWEEP) -> Table:
    rows = tuple(TableRow(f"{m}:{n}", f"{DISPLAY_NAMES.get(m, m)}, {n} samples",
                          uniform_config(m, n)) for m in methods for n in sweep)
    return Table("II", "Uniform sampling: samples per planning step", rows)


def table_iii(methods: Sequence[str] = ("segue-is",),
              sweep: Sequence[tuple[int, int]] = IS_SWEEP) -> Table:
    rows = tuple(TableRow(f"{m}:{i}x{s}", f"{DISPLAY_NAMES.get(m, m)}, {i} x {s}",
                          importance_config(m, i, s)) for m in methods for i, s in sweep)
    return Table("III", "Importance sampling: iterations x samples per iteration", rows)


@dataclass(frozen=True)
class Extra:
    """A package choice beyond the paper, as overrides of the paper configuration: strategy
    parameters (merged into the method's) and ``EpisodeConfig`` fields (nested mappings)."""

    row_id: str
    name: str
    why: str  #: what the choice is for (printed beside the row)
    strategy: dict[str, Any] = field(default_factory=dict)
    episode: dict[str, Any] = field(default_factory=dict)


#: the package's own choices, each measured as an extra row beside the paper's configuration
#: (SeGuE US with Table I's settings). Option names as in the strategy and episode Configs.
EXTRAS: tuple[Extra, ...] = (
    Extra("gate", "+ visible-cells gate (50 cells)",
          "poses that see fewer than 50 non-converged cells score 0 (no goals for a handful of "
          "cells)", strategy={"min_visible_cells": 50}),
    Extra("distance-weighted", "+ distance-weighted fusion",
          "near observations weigh more in a cell's fused feature",
          episode={"semantic": {"fusion": "distance_weighted"}}),
    Extra("checkpoint", "+ checkpointed convergence",
          "the ratio test compares scores at distinct viewpoints, not frame to frame",
          episode={"semantic": {"convergence_test": "checkpoint"}}),
    Extra("low-beam", "+ low-beam clearing (0.45 m)",
          "LiDAR beams clear cells only below 0.45 m: tops of low furniture stay unknown",
          episode={"occupancy": {"clear_max_z_m": 0.45}}),
)
EXTRA_BASE = "segue-us"  #: the method the extras modify


def extra_config(extra: Extra, base: str = EXTRA_BASE) -> Config:
    params = default_config(base).params
    params.update(extra.strategy)
    return Config(base, canonical_params(params), canonical_params(extra.episode))


def table_extras(extras: Sequence[Extra] = EXTRAS, base: str = EXTRA_BASE) -> Table:
    rows = [TableRow(base, f"{DISPLAY_NAMES.get(base, base)} (the paper's configuration)",
                     default_config(base))]
    rows += [TableRow(f"{base}+{e.row_id}", f"{DISPLAY_NAMES.get(base, base)} {e.name}",
                      extra_config(e, base)) for e in extras]
    return Table("B", "Beyond the paper: the package's own choices, one at a time",
                 tuple(rows))


#: every table id (B = beyond the paper)
ALL_TABLES = (*TABLES, "B")
#: seeds per table by default (the issue: at least 10 for Table I, at least 5 for the others)
DEFAULT_SEEDS = {"I": 10, "II": 5, "III": 5, "B": 5}


def make_tables(tables: Sequence[str] = TABLES, methods: Sequence[str] = METHODS,
                sweep_noscore: bool = True, quick: bool = False) -> list[Table]:
    """The requested tables (Table I with ``methods``; sweeps for SeGuE and No Score, as the
    paper's Semantic Score and No Score columns, SeGuE alone without ``sweep_noscore``; reduced
    sweeps with ``quick``; B: the package's own choices beside the paper's configuration)."""
    for t in tables:
        check(t in ALL_TABLES, f"unknown table {t!r}; valid: {ALL_TABLES}")
    out = []
    if "I" in tables:
        out.append(table_i(methods))
    if "II" in tables:
        ms = ("segue-us", "noscore-us") if sweep_noscore else ("segue-us",)
        out.append(table_ii(ms, QUICK_US_SWEEP if quick else US_SWEEP))
    if "III" in tables:
        ms = ("segue-is", "noscore-is") if sweep_noscore else ("segue-is",)
        out.append(table_iii(ms, QUICK_IS_SWEEP if quick else IS_SWEEP))
    if "B" in tables:
        out.append(table_extras())
    return out


def apply_overrides(config: Any, overrides: dict[str, Any], where: str = "") -> Any:
    """``config`` (a frozen dataclass) with nested ``overrides`` replaced; an unknown field is a
    ConfigError naming it."""
    import dataclasses

    if not overrides:
        return config
    names = {f.name for f in dataclasses.fields(config)}
    kw: dict[str, Any] = {}
    for k, v in overrides.items():
        path = f"{where}.{k}" if where else k
        check(k in names, f"episode override {path!r}: {type(config).__name__} has no such "
                          f"field; valid: {sorted(names)}")
        cur = getattr(config, k)
        if isinstance(v, dict) and dataclasses.is_dataclass(cur):
            kw[k] = apply_overrides(cur, v, path)
        else:
            kw[k] = tuple(v) if isinstance(v, list) else v
    return dataclasses.replace(config, **kw)


# ---------------------------------------------------------------------------------------------
# Worlds and start poses
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class WorldSpec:
    """A world by name: ``embedded``, a shared world, or a .world file with model paths."""

    name: str
    path: str | None = None  #: None for the embedded world
    model_paths: tuple[str, ...] = ()

    @property
    def display(self) -> str:
        return WORLD_DISPLAY.get(self.name, self.name)

    def load(self):
        """The ``segue.sim.world.World``."""
        if self.path is None:
            from segue.sim.embedded import embedded_world

            return embedded_world()
        from segue.sim.world import load_world

        return load_world(self.path, list(self.model_paths) or None)


def resolve_world(name_or_path: str, model_paths: Sequence[str | Path] = ()) -> WorldSpec:
    """``embedded``, ``small_house``, ``bookstore`` or a ``.world`` path (ConfigError if none)."""
    from segue.paths import shared_worlds_dir

    mp = tuple(str(Path(p).resolve()) for p in model_paths)
    if name_or_path == "embedded":
        return WorldSpec("embedded")
    if name_or_path in SHARED_WORLDS:
        path = shared_worlds_dir() / name_or_path / f"{name_or_path}.world"
        check(path.is_file(), f"shared world {name_or_path!r} not found at {path} "
                              "(set SEGUE_SHARED_DIR, or clone beside ../shared)")
        return WorldSpec(name_or_path, str(path), mp)
    path = Path(name_or_path)
    if path.suffix in (".world", ".sdf") and path.is_file():
        return WorldSpec(path.stem, str(path.resolve()), mp)
    raise ConfigError(f"unknown world {name_or_path!r}: give one of {WORLD_NAMES} or an "
                      "existing .world file")


def default_start_pose(spec: WorldSpec, world) -> tuple[float, float, float]:
    """The world's spawn pose (its own, or a shared world's documented start pose from
    ``segue/sim/data/start_poses.yaml``, which ``load_world`` sets), else the simulator's rule
    (the free pose nearest the map origin)."""
    if world.spawn_pose is not None:
        return tuple(float(v) for v in world.spawn_pose)  # type: ignore[return-value]
    from segue.sim.robot import CollisionModel
    from segue.sim.simulator import SimConfig, find_free_pose

    return find_free_pose(CollisionModel(world, SimConfig().robot), (0.0, 0.0))


def start_poses(spec: WorldSpec, world, n: int = 1,
                explicit: Sequence[Sequence[float]] = (), seed: int = 0,
                clearance_m: float = 0.6, min_separation_m: float = 2.0
                ) -> list[tuple[float, float, float]]:
    """Start poses for a world: ``explicit`` ones if given, else the default one; with ``n``
    larger than that, more poses drawn (seeded by ``seed`` and the world name) uniformly from the
    free space connected to the first pose, at least ``clearance_m`` from obstacles and (when
    possible) ``min_separation_m`` from each other, yaw uniform. Every pose is checked against the
    robot's collision footprint."""
    from scipy import ndimage

    from segue.sim.robot import CollisionModel
    from segue.sim.simulator import SimConfig

    check(n >= 1, "at least one start pose")
    poses = [tuple(float(v) for v in p) for p in explicit]
    for p in poses:
        check(len(p) == 3, f"a start pose is (x, y, yaw), got {p}")
    if not poses:
        poses = [default_start_pose(spec, world)]
    if len(poses) >= n:
        return poses  # type: ignore[return-value]
    collision = CollisionModel(world, SimConfig().robot)
    grid = collision.grid
    geo = grid.geometry
    free = ~grid.occupied_mask()
    clear = ndimage.distance_transform_edt(free) * geo.resolution_m >= clearance_m
    labels, _ = ndimage.label(free)
    cx, cy = (int(v) for v in geo.world_to_cell(poses[0][0], poses[0][1]))
    check(bool(geo.contains(cx, cy)) and labels[cy, cx] > 0,
          f"start pose {poses[0]} is not on free space of {spec.name}")
    cand_y, cand_x = np.nonzero(clear & (labels == labels[cy, cx]))
    check(len(cand_x) > 0, f"no free space with {clearance_m} m clearance in {spec.name}")
    rng = np.random.default_rng([int(seed), zlib.crc32(spec.name.encode())])
    order = rng.permutation(len(cand_x))
    xs, ys = geo.cell_center(cand_x[order], cand_y[order])
    yaws = rng.uniform(-np.pi, np.pi, size=len(order))
    for sep in (min_separation_m, 0.0):
        for x, y, yaw in zip(xs, ys, yaws):
            if len(poses) >= n:
                break
            if any(np.hypot(x - p[0], y - p[1]) < max(sep, 1e-6) for p in poses):
                continue
            if collision.collides(float(x), float(y), float(yaw)):
                continue
            poses.append((round(float(x), 3), round(float(y), 3), round(float(yaw), 3)))
    check(len(poses) >= n, f"found only {len(poses)} start poses in {spec.name}")
    return poses  # type: ignore[return-value]


# ---------------------------------------------------------------------------------------------
# Episodes
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class EpisodeSpec:
    """One episode: a config in a world, from a start pose, with a seed."""

    world: WorldSpec
    config: Config
    seed: int
    start_index: int
    start_pose: tuple[float, float, float]

    @property
    def key(self) -> str:
        """Identity of the episode in result files (what ``--resume`` matches)."""
        return (f"{self.world.name}|{self.config.method}|{self.config.identity}|"
                f"seed={self.seed}|start={self.start_index}")

    @property
    def slug(self) -> str:
        """File-name-safe tag for the episode's artifact folder."""
        return (f"{self.world.name}__{self.config.method}__{self.config.slug}__s{self.seed}"
                f"__p{self.start_index}")


@dataclass(frozen=True)
class Settings:
    """What every episode of a run shares; a resumed run must have the same settings."""

    max_sim_time_s: float = 900.0
    max_path_length_m: float = float("inf")
    projection: Optional[str] = None  #: None = EpisodeConfig's default
    extractor: Optional[str] = None  #: None = EpisodeConfig's default
    #: world name -> start poses used (recorded for the run; filled in by :func:`plan`)
    start_poses: Dict[str, List[List[float]]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "max_sim_time_s": self.max_sim_time_s,
            "max_path_length_m": (None if not np.isfinite(self.max_path_length_m)
                                  else self.max_path_length_m),
            "projection": self.projection,
            "extractor": self.extractor,
            "start_poses": {k: [list(map(float, p)) for p in v]
                            for k, v in sorted(self.start_poses.items())},
        }

    def episode_config(self, spec: EpisodeSpec):
        """The ``segue.episode.EpisodeConfig`` of one episode."""
        import dataclasses

        from segue.episode import EpisodeConfig

        kw: dict[str, Any] = {"max_sim_time_s": self.max_sim_time_s,
                              "max_path_length_m": self.max_path_length_m,
                              "strategy_params": spec.config.params}
        if self.projection is not None:
            kw["projection"] = self.projection
        if self.extractor is not None:
            kw["extractor"] = self.extractor
        cfg = apply_overrides(EpisodeConfig(**kw), spec.config.episode_overrides)
        return dataclasses.replace(
            cfg, sim=dataclasses.replace(cfg.sim, start_pose=tuple(spec.start_pose)))


def table_worlds(table_id: str, worlds: Sequence[WorldSpec]) -> list[WorldSpec]:
    """The worlds a table runs in: Table I and B in every world; the sweeps (II, III) in the
    Small House as the paper (in every world when the Small House is not among them)."""
    if table_id in ("II", "III") and any(w.name == "small_house" for w in worlds):
        return [w for w in worlds if w.name == "small_house"]
    return list(worlds)


def plan(tables: Sequence[Table], worlds: Sequence[WorldSpec],
         seeds: Sequence[int] | dict[str, Sequence[int]],
         poses: dict[str, list[tuple[float, float, float]]]) -> list[EpisodeSpec]:
    """Every episode the tables need, without duplicates, in a stable order (world, table order,
    seed, start pose). ``seeds`` is one list for every table or a list per table id; the sweeps
    run in :func:`table_worlds`."""
    seen: set[str] = set()
    out: list[EpisodeSpec] = []
    for w in worlds:
        for table in tables:
            if w not in table_worlds(table.table_id, worlds):
                continue
            tseeds = seeds[table.table_id] if isinstance(seeds, dict) else seeds
            for row in table.rows:
                for seed in tseeds:
                    for i, pose in enumerate(poses[w.name]):
                        spec = EpisodeSpec(w, row.config, int(seed), i,
                                           tuple(float(v) for v in pose))  # type: ignore[arg-type]
                        if spec.key not in seen:
                            seen.add(spec.key)
                            out.append(spec)
    return out
