"""Which recorded episodes may have touched an obstacle: ``python3 -m segue.eval.contacts RUNS``.

The simulated robot refuses a sub-step that would collide (``segue.sim.robot``): a robot that
touches something while commanded to move stands still. The navigation server's stall handling
(``NavigationConfig.stall_timeout_s``, 1 s) acts only on such a stand-still, so an episode can
drive differently with and without it only if its trajectory holds

* a *still run*: samples with the pose unchanged (1 mm, 1 mrad) over at least ``min_still_s``
  (a 1 s stall spans at least 0.75 s of 0.25 s samples), and
* at its pose a *contact*: the footprint grown by ``margin_m`` collides with the world. A refused
  sub-step moves the footprint by at most half the collision resolution (0.01 m of translation,
  or of a corner's arc), so a robot that stalled there has the grown footprint in collision.

An episode without a still run in contact therefore never stalled, and the stall handling leaves
it bit for bit as it was. This reads the ``trajectory.npy`` of each episode's artifacts folder
(``segue.eval`` writes them) and prints the candidates per episode.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, List, Optional, Tuple

import numpy as np

from segue.config import check
from segue.transforms import wrap_angle


@dataclass(frozen=True)
class ContactCheckConfig:
    """What counts as a still run and as a contact."""

    min_still_s: float = 0.5  #: shortest still run [s] (below the stall timeout's 0.75 s span)
    still_tolerance_m: float = 1e-3  #: the pose "unchanged" within this [m]
    still_tolerance_rad: float = 1e-3  #: and this [rad]
    #: footprint growth for the contact test [m]; None = 0.6 x the robot's collision resolution
    margin_m: Optional[float] = None

    def __post_init__(self) -> None:
        check(self.min_still_s > 0, "min_still_s must be > 0")
        check(self.still_tolerance_m > 0 and self.still_tolerance_rad > 0,
              "still tolerances must be > 0")
        check(self.margin_m is None or self.margin_m >= 0, "margin_m must be >= 0")


@dataclass(frozen=True)
class StillRun:
    start_s: float
    duration_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    contact: bool


def still_runs(trajectory: np.ndarray, collides: Callable[[float, float, float], bool],
               config: ContactCheckConfig | None = None) -> List[StillRun]:
    """The still runs of a (T, 4) [time_s, x_m, y_m, yaw_rad] trajectory, each with whether
    ``collides`` (the grown footprint's test) holds at its pose."""
    cfg = config or ContactCheckConfig()
    t = np.asarray(trajectory, dtype=np.float64)
    check(t.ndim == 2 and t.shape[1] == 4, f"trajectory must be (T, 4), got {t.shape}")
    out: List[StillRun] = []
    i, n = 0, len(t)
    while i < n:
        j = i
        while j + 1 < n and float(np.hypot(t[j + 1, 1] - t[i, 1], t[j + 1, 2] - t[i, 2])) \
                < cfg.still_tolerance_m and \
                abs(float(wrap_angle(t[j + 1, 3] - t[i, 3]))) < cfg.still_tolerance_rad:
            j += 1
        if t[j, 0] - t[i, 0] >= cfg.min_still_s - 1e-9:
            x, y, yaw = (float(v) for v in t[i, 1:])
            out.append(StillRun(float(t[i, 0]), float(t[j, 0] - t[i, 0]), x, y, yaw,
                                bool(collides(x, y, yaw))))
        i = j + 1
    return out


def check_runs(runs_dir: str | Path, config: ContactCheckConfig | None = None,
               shared_dir: str | None = None) -> dict:
    """``{episode folder: [StillRun, ...]}`` for every ``*/trajectory.npy`` under ``runs_dir``
    (the folder's name starts with the world: ``small_house__segue-us__...``)."""
    from segue.episode import _load_world, resolve_world
    from segue.sim.robot import CollisionModel, RobotConfig

    cfg = config or ContactCheckConfig()
    models: dict = {}
    out: dict = {}
    for traj in sorted(Path(runs_dir).glob("*/trajectory.npy")):
        world = traj.parent.name.split("__")[0]
        if world not in models:
            base = RobotConfig()
            margin = cfg.margin_m if cfg.margin_m is not None else \
                0.6 * base.collision_resolution_m
            robot = RobotConfig(collision_margin_m=base.collision_margin_m + margin)
            world_model = _load_world(resolve_world(world))  # type: ignore[no-untyped-call]
            models[world] = CollisionModel(world_model, robot)
        out[traj.parent.name] = still_runs(np.load(traj), models[world].collides, cfg)
    return out


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", help="an evaluation's runs/ folder (one folder per episode)")
    ap.add_argument("--json", help="also write {episode: [contact runs]} here")
    args = ap.parse_args(argv)
    res = check_runs(args.runs)
    if not res:
        print(f"no */trajectory.npy under {args.runs}", file=sys.stderr)
        return 2
    touched: dict = {}
    for name, runs in res.items():
        hits = [r for r in runs if r.contact]
        if hits:
            touched[name] = [(r.start_s, r.duration_s, r.x_m, r.y_m, r.yaw_rad) for r in hits]
        first: Tuple = ((round(hits[0].start_s, 2), round(hits[0].x_m, 3), round(hits[0].y_m, 3))
                        if hits else ())
        print(f"{name}: {len(runs)} still runs, {len(hits)} in contact"
              + (f" (first at {first[0]} s, ({first[1]}, {first[2]}))" if hits else ""))
    print(f"{len(touched)} of {len(res)} episodes may have touched an obstacle")
    if args.json:
        Path(args.json).write_text(json.dumps(touched, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
