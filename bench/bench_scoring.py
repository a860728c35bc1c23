#!/usr/bin/env python3
"""Pose scoring speed: the C++ core against a shadowcasting C kernel, numpy and the plain Python
reference, side by side.

The peer (bench/shadowcast_peer.c, compiled here with the system C compiler and called through
ctypes) scores the same poses under the same exact rule by column-by-column shadowcasting; its
counts must equal the core's (checked, printed), and the ratio of CPU times is printed.

Grid 0.05 m, max range 5 m, 90-degree field of view, 1000 poses on free cells (seeded), on the
Small House map (skipped with a message when ../shared is absent), a seeded random 1000 x 1000
map, and (for information) an all-free 1000 x 1000 map where every ray runs to max range.

Prints per map: microseconds per pose for the C++ scorer on 1 and 2 threads (best of several
runs), the numpy and plain-reference times per pose (timed on a subset of the poses and scaled
per pose, as those take milliseconds to a second per pose), the speed ratios, and the cost of 8
shared headings per position relative to one heading. Ratios come from this one run.

The C++ scorer runs twice, side by side: the default interval sums (runs of cells summed with
per-row and per-column prefix sums, ``interval_sums=True``) and the cell-by-cell sweep they
replace (``PoseScorer(..., interval_sums=False)``, the reference path); their results must be
bit-identical (checked, printed), and the ratio of their CPU times is printed for one heading
and for 8 shared headings.

Single-threaded timings (C++ 1 thread, numpy, plain reference, headings) are process CPU time,
so that other processes on a shared machine do not inflate them; the 2-thread time is wall-clock
time (best of 35 runs) and is only meaningful while no other process holds a core (the load
average is printed).

    source .build/ws/devel/setup.bash && python3 bench/bench_scoring.py [--quick]
"""
from __future__ import annotations

import argparse
import ctypes
import math
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from segue import core
from segue.grid import GridGeometry, OccupancyGrid, load_map_server
from segue.paths import shared_worlds_dir
from segue.testing.view_mask import blocking_mask, score_numpy, score_reference

RESOLUTION_M = 0.05
NUM_POSES = 1000
TARGETS = {
    "vs numpy": 50.0,  # at least this many times faster
    "vs plain": 500.0,
    "us/pose 1 thread": 20.0,  # at most
    "ms/1000 poses 2 threads": 15.0,
    "vs shadowcasting": 2.0,
    "8 headings / 1 heading": 4.0,
}


def shadowcast_peer():
    """The peer kernel, compiled into a temporary shared library (None without a C compiler)."""
    src = Path(__file__).with_name("shadowcast_peer.c")
    out = Path(tempfile.mkdtemp(prefix="segue_peer_")) / "libshadowcast_peer.so"
    cc = os.environ.get("CC", "cc")
    try:
        subprocess.run([cc, "-O3", "-shared", "-fPIC", str(src), "-o", str(out), "-lm"], check=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"shadowcasting peer: SKIPPED (cannot compile {src}: {exc})")
        return None
    lib = ctypes.CDLL(str(out))
    fn = lib.segue_shadowcast_score
    fn.restype = ctypes.c_int
    return fn


def peer_score(fn, occupancy: OccupancyGrid, score, converged, poses, view):
    """(mean, count) of every pose from the peer kernel."""
    g = occupancy.geometry
    blocks = np.ascontiguousarray(blocking_mask(occupancy, view).astype(np.uint8))
    score = np.ascontiguousarray(score, dtype=np.float32)
    converged = np.ascontiguousarray(converged, dtype=np.uint8)
    poses = np.ascontiguousarray(poses, dtype=np.float64)
    mean = np.zeros(len(poses), np.float32)
    count = np.zeros(len(poses), np.int32)
    ptr = ctypes.c_void_p
    rc = fn(ptr(blocks.ctypes.data), ptr(score.ctypes.data), ptr(converged.ctypes.data),
            ctypes.c_int(g.width), ctypes.c_int(g.height), ctypes.c_double(g.resolution_m),
            ctypes.c_double(g.origin_x_m), ctypes.c_double(g.origin_y_m), ptr(poses.ctypes.data),
            ctypes.c_int(len(poses)), ctypes.c_double(view.hfov_rad),
            ctypes.c_double(view.max_range_m), ptr(mean.ctypes.data), ptr(count.ctypes.data))
    assert rc == 0
    return mean, count


def small_house() -> OccupancyGrid | None:
    """The Small House map from ../shared (None when absent)."""
    path = shared_worlds_dir() / "small_house" / "maps" / "turtlebot3_waffle_pi" / "map.yaml"
    if not path.exists():
        return None
    return load_map_server(path)


def random_map(seed: int = 2024, size: int = 1000) -> OccupancyGrid:
    """Free ground with 2000 occupied boxes (1-12 cells a side) and 150 unknown patches."""
    rng = np.random.default_rng(seed)
    data = np.zeros((size, size), dtype=np.int8)
    for _ in range(150):
        x, y = rng.integers(0, size, 2)
        w, h = rng.integers(5, 40, 2)
        data[y : y + h, x : x + w] = -1
    for _ in range(2000):
        x, y = rng.integers(0, size, 2)
        w, h = rng.integers(1, 13, 2)
        data[y : y + h, x : x + w] = 100
    return OccupancyGrid(data, GridGeometry(size, size, RESOLUTION_M, -25.0, -25.0))


def open_map(size: int = 1000) -> OccupancyGrid:
    """An all-free map: every ray runs to max range (the worst case)."""
    return OccupancyGrid(
        np.zeros((size, size), np.int8), GridGeometry(size, size, RESOLUTION_M, 0.0, 0.0)
    )


def free_poses(occupancy: OccupancyGrid, k: int, seed: int) -> np.ndarray:
    """k poses uniformly inside random free cells, random yaw."""
    rng = np.random.default_rng(seed)
    ys, xs = np.nonzero(occupancy.free_mask())
    pick = rng.integers(0, xs.size, k)
    g = occupancy.geometry
    x = g.origin_x_m + (xs[pick] + rng.uniform(0, 1, k)) * g.resolution_m
    y = g.origin_y_m + (ys[pick] + rng.uniform(0, 1, k)) * g.resolution_m
    return np.stack([x, y, rng.uniform(-math.pi, math.pi, k)], axis=1)


def best_time(fn, repeats: int, clock=time.process_time) -> float:
    """Best of ``repeats`` runs of ``fn`` [s], by ``clock`` (CPU time unless told)."""
    best = math.inf
    for _ in range(repeats):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def bench_map(name: str, occupancy: OccupancyGrid, args, peer=None) -> dict:
    """Times every implementation on one map; returns the row of numbers printed."""
    rng = np.random.default_rng(7)
    shape = occupancy.geometry.shape
    score = rng.uniform(0.0, 1.0, shape).astype(np.float32)
    converged = (rng.uniform(size=shape) < 0.1).astype(np.uint8)
    poses = free_poses(occupancy, NUM_POSES, 11)
    positions = np.ascontiguousarray(poses[:, :2])
    yaws8 = np.arange(8) * (math.pi / 4)
    view = core.ViewMaskConfig(hfov_rad=math.pi / 2, max_range_m=5.0)
    scorer1 = core.PoseScorer(core.PoseScorerConfig(view=view, num_threads=1))
    scorer2 = core.PoseScorer(core.PoseScorerConfig(view=view, num_threads=2))
    cells1 = core.PoseScorer(core.PoseScorerConfig(view=view, num_threads=1), interval_sums=False)
    result = scorer1.score(occupancy, score, converged, poses)  # warm: builds the ray fan
    reference = cells1.score(occupancy, score, converged, poses)
    differs = int(((result.count != reference.count) | (result.total.view(np.uint32)
                   != reference.total.view(np.uint32)) | (result.mean.view(np.uint32)
                   != reference.mean.view(np.uint32))).sum())
    heads = scorer1.score_headings(occupancy, score, converged, positions, yaws8)
    heads_ref = cells1.score_headings(occupancy, score, converged, positions, yaws8)
    differs += int(((heads.count != heads_ref.count)
                    | (heads.total.view(np.uint32) != heads_ref.total.view(np.uint32))).sum())
    repeats = 3 if args.quick else 7
    # New and old alternate, so that a change in the machine's load hits both alike.
    t1 = t1_cells = math.inf
    for _ in range(repeats):
        t1 = min(t1, best_time(lambda: scorer1.score(occupancy, score, converged, poses), 1))
        t1_cells = min(
            t1_cells, best_time(lambda: cells1.score(occupancy, score, converged, poses), 1)
        )
    # Wall clock: take the best of many runs, to catch moments when no other process holds a core.
    t2 = best_time(
        lambda: scorer2.score(occupancy, score, converged, poses), 5 * repeats, time.perf_counter
    )
    th = best_time(
        lambda: scorer1.score_headings(occupancy, score, converged, positions, yaws8), repeats
    )
    th1 = best_time(
        lambda: scorer1.score_headings(occupancy, score, converged, positions, yaws8[:1]), repeats
    )
    th_cells = best_time(
        lambda: cells1.score_headings(occupancy, score, converged, positions, yaws8), repeats
    )
    t_peer = math.nan
    peer_differs = -1
    if peer is not None:
        t_peer = best_time(lambda: peer_score(peer, occupancy, score, converged, poses, view),
                           repeats)
        peer_differs = int((peer_score(peer, occupancy, score, converged, poses, view)[1]
                            != result.count).sum())
    # numpy and the plain reference on subsets, scaled per pose.
    n_np = 5 if args.quick else 20
    n_ref = 1 if args.quick else 3
    t_np = best_time(
        lambda: [score_numpy(occupancy, score, converged, p, view) for p in poses[:n_np]], 1
    )
    t_ref = best_time(
        lambda: [score_reference(occupancy, score, converged, p, view) for p in poses[:n_ref]], 1
    )
    us1 = t1 / NUM_POSES * 1e6
    row = {
        "map": name,
        "cells": occupancy.geometry.size,
        "visible": float(result.count.mean()),
        "us/pose 1 thread": us1,
        "cells us/pose": t1_cells / NUM_POSES * 1e6,
        "vs cell by cell": t1_cells / t1,
        "8 headings cells us/pos": th_cells / NUM_POSES * 1e6,
        "headings vs cell by cell": th_cells / th,
        "reference entries differing": differs,
        "us/pose 2 threads": t2 / NUM_POSES * 1e6,
        "ms/1000 poses 2 threads": t2 * 1e3,
        "numpy us/pose": t_np / n_np * 1e6,
        "plain us/pose": t_ref / n_ref * 1e6,
        "vs numpy": (t_np / n_np) / (t1 / NUM_POSES),
        "vs plain": (t_ref / n_ref) / (t1 / NUM_POSES),
        "peer us/pose": t_peer / NUM_POSES * 1e6,
        "vs shadowcasting": t_peer / t1,
        "peer poses differing": peer_differs,
        "8 headings us/pos": th / NUM_POSES * 1e6,
        "8 headings / 1 heading": th / t1,
        "360 pass us/pos": th1 / NUM_POSES * 1e6,
        "n_np": n_np,
        "n_ref": n_ref,
    }
    return row


def verdict(key: str, value: float) -> str:
    """'met' or 'NOT MET' for a measured value against TARGETS[key]."""
    limit = TARGETS[key]
    ok = value >= limit if key.startswith("vs ") else value <= limit
    return "met" if ok else "NOT MET"


def main() -> None:
    """Runs the benchmark on every map and prints the numbers and the targets."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and subset poses")
    args = parser.parse_args()
    fan = core.ray_fan_info(5.0 / RESOLUTION_M)
    print(
        f"pose scoring: {RESOLUTION_M} m grid, 5 m range, 90 deg FOV, {NUM_POSES} poses; sweep "
        f"{fan['num_cells']} cells, {fan['num_ranks']} distinct bearings for {fan['num_owned']} "
        "cells in range"
    )
    peer = shadowcast_peer()
    print(f"load average before the run: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
    maps = []
    house = small_house()
    if house is None:
        print(f"Small House: SKIPPED ({shared_worlds_dir()} has no small_house map)")
    else:
        maps.append(("small house", house))
    maps.append(("random 1000x1000", random_map()))
    maps.append(("open 1000x1000 (worst case)", open_map()))
    rows = [bench_map(name, occ, args, peer) for name, occ in maps]
    for r in rows:
        print(f"\n== {r['map']}: {r['cells']} cells, {r['visible']:.0f} visible non-converged "
              "cells per pose on average")
        print(f"  C++ 1 thread        {r['us/pose 1 thread']:8.2f} us/pose (interval sums)")
        print(f"  C++ 1 thread, old   {r['cells us/pose']:8.2f} us/pose (cell by cell)  -> "
              f"interval sums {r['vs cell by cell']:.2f}x faster; 8 headings "
              f"{r['8 headings cells us/pos']:.2f} us/position -> "
              f"{r['headings vs cell by cell']:.2f}x; entries differing: "
              f"{r['reference entries differing']} (must be 0)")
        print(f"  C++ 2 threads       {r['us/pose 2 threads']:8.2f} us/pose "
              f"({r['ms/1000 poses 2 threads']:.2f} ms per 1000 poses, wall clock)")
        print(f"  shadowcasting peer  {r['peer us/pose']:8.2f} us/pose  -> C++ "
              f"{r['vs shadowcasting']:.2f}x faster; poses whose counts differ: "
              f"{r['peer poses differing']} (must be 0)")
        print(f"  numpy               {r['numpy us/pose']:8.0f} us/pose (first {r['n_np']} poses, "
              f"scaled)  -> C++ {r['vs numpy']:.0f}x faster")
        print(f"  plain reference     {r['plain us/pose']:8.0f} us/pose (first {r['n_ref']} poses, "
              f"scaled)  -> C++ {r['vs plain']:.0f}x faster")
        print(f"  8 shared headings   {r['8 headings us/pos']:8.2f} us/position = "
              f"{r['8 headings / 1 heading']:.2f}x one heading (score_headings with one yaw: "
              f"{r['360 pass us/pos']:.2f} us)")
    print("\ntargets (on the Small House and random maps; the open map is for information):")
    for key, limit in TARGETS.items():
        cmp = ">=" if key.startswith("vs ") else "<="
        for r in rows:
            if r["map"].startswith("open"):
                continue
            print(f"  {key:26s} {cmp} {limit:<6g} {r['map']:18s} {r[key]:9.2f}  "
                  f"{verdict(key, r[key])}")


if __name__ == "__main__":
    main()
