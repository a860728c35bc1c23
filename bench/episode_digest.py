"""Bit-identity check of a whole in-process episode: one sha256 of its end state.

Runs ``segue.episode.run_episode`` for a budget of simulated seconds and hashes the trajectory
(time, x, y, yaw at every control step), the final occupancy grid (values and geometry), the
semantic map's per-cell arrays (gx, gy, weight, score, classes, converged) and stored fp16
features, and the metric curves. Run it before and after a change meant to be speed-only:
equal digests, equal episodes. ROS-free.

    python3 bench/episode_digest.py --world small_house --method segue-us --seed 0 --sim-time 60
    python3 bench/episode_digest.py --world bookstore --method noscore-is --seed 1 --sim-time 60
    python3 bench/episode_digest.py --sim-time 150 --cpu-time   # per-component CPU seconds

Prints one line per part (a short hash each) and the episode's overall sha256, then its
wall timings per component.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import time

import numpy as np


def _update(h, a) -> None:
    a = np.ascontiguousarray(a)
    h.update(f"{a.dtype.str}{a.shape};".encode())
    h.update(a.tobytes())


def episode_digests(result) -> dict:
    """{part: sha256 hex} of an EpisodeResult, and "episode" over all parts."""
    parts = {}

    def part(name, arrays) -> None:
        h = hashlib.sha256()
        for a in arrays:
            _update(h, a)
        parts[name] = h.hexdigest()

    part("trajectory", [result.trajectory])
    g = result.occupancy
    geo = g.geometry
    part("occupancy", [g.data, np.array([geo.width, geo.height], dtype=np.int64),
                       np.array([geo.resolution_m, geo.origin_x_m, geo.origin_y_m])])
    smap = result.semantic_map
    if smap is not None:
        cells = smap.cell_arrays()
        keys = sorted(cells)
        n = len(cells[keys[0]]) if keys else 0
        feats = smap.features_fp16(np.arange(n, dtype=np.int64))
        part("semantic", [cells[k] for k in keys] + [feats, smap.score_grid(),
                                                      smap.converged_mask(), smap.slot_grid()])
    part("curves", [result.curves[k] for k in sorted(result.curves)])
    part("goals", [np.array([result.goals_sent, result.goals_reached, result.goals_failed])])
    h = hashlib.sha256()
    for k in sorted(parts):
        h.update(f"{k}={parts[k]};".encode())
    parts["episode"] = h.hexdigest()
    return parts


def main(argv=None) -> int:
    from segue.episode import EpisodeConfig, resolve_world, run_episode

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="small_house")
    ap.add_argument("--method", default="segue-us")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sim-time", type=float, default=60.0)
    ap.add_argument("--projection", default="lidar")
    ap.add_argument("--json", help="append the digests and timings as one JSON line here")
    ap.add_argument("--cpu-time", action="store_true",
                    help="timings_s in CPU seconds of this process (time.process_time) instead "
                         "of wall seconds: steadier on a shared machine")
    args = ap.parse_args(argv)
    if args.cpu_time:
        import types

        import segue.episode as episode_module

        episode_module.time = types.SimpleNamespace(perf_counter=time.process_time)  # type: ignore
    cfg = EpisodeConfig(max_sim_time_s=args.sim_time, projection=args.projection)
    t0, c0 = time.perf_counter(), time.process_time()
    r = run_episode(resolve_world(args.world), args.method, cfg, seed=args.seed)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    d = episode_digests(r)
    for k in sorted(d):
        if k != "episode":
            print(f"{k:11s} {d[k][:16]}")
    print(f"{args.world} {args.method} seed {args.seed} {args.sim_time:g} s: "
          f"coverage {r.final_coverage!r} entropy {r.final_average_entropy!r} "
          f"path {r.path_length_m!r}")
    print(f"episode sha256 {d['episode']}")
    print("timings_s " + " ".join(f"{k}={v:.2f}" for k, v in r.timings_s.items())
          + f" wall={wall:.2f} cpu={cpu:.2f}" + (" (cpu seconds)" if args.cpu_time else ""))
    if args.json:
        with open(args.json, "a") as fh:
            fh.write(json.dumps({"world": args.world, "method": args.method, "seed": args.seed,
                                 "sim_time_s": args.sim_time, "digests": d,
                                 "timings_s": r.timings_s, "wall_s": wall, "cpu_s": cpu,
                                 "cpu_timings": bool(args.cpu_time),
                                 "coverage": r.final_coverage,
                                 "average_entropy": r.final_average_entropy,
                                 "path_length_m": r.path_length_m,
                                 "goals": [r.goals_sent, r.goals_reached, r.goals_failed]})
                     + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
