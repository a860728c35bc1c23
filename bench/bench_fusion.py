#!/usr/bin/env python3
"""Fusion + score update speed and memory per observed cell of the semantic map.

A VLP-16 scan (16 rings, 0.2 deg azimuth steps, 0.4 m above the floor) in a 8 m x 6 m room is cut
to the camera's 110 deg field of view and to exactly 7,500 points; features are N = 384 (ViT-S)
and the head has 150 classes. Timed, side by side in one run:

* ``SemanticMap.integrate`` (C++ store) with per-point logits (the mapper's path), on a map that
  has already seen the previous frames (steady state), and on a fresh map (all cells new);
* the same call without logits (the store applies g to every touched cell);
* ``ReferenceFusion.integrate`` (straightforward numpy, segue/testing/fusion.py) with logits.

Then memory: bytes per observed cell of the store, and a whole 50 m x 50 m floor at 0.05 m
(1,000,000 cells, N = 384) allocated and measured (RSS).

    python3 bench/bench_fusion.py [--repeats 30] [--no-floor]
"""
from __future__ import annotations

import argparse
import gc
import os
import statistics
import time

import numpy as np

from segue.grid import GridGeometry
from segue.mapping import SemanticMap, SemanticMapConfig
from segue.perception.heads import LinearHead
from segue.testing.fusion import ReferenceFusion

N, M, K = 384, 150, 7500


def vlp16_frame(x0: float, y0: float, yaw0: float, rng) -> np.ndarray:
    """Map-frame points (K, 3) of a simulated VLP-16 scan in an 8 x 6 m room, camera FOV only."""
    elev = np.deg2rad(np.arange(-15, 16, 2.0))
    az = np.deg2rad(np.arange(-55, 55, 0.2)) + yaw0
    e, a = np.meshgrid(elev, az, indexing="ij")
    d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1).reshape(-1, 3)
    o = np.array([x0, y0, 0.4])
    t = np.full(len(d), np.inf)
    for axis, lo, hi in ((0, -4.0, 4.0), (1, -3.0, 3.0), (2, 0.0, 2.5)):
        with np.errstate(divide="ignore", invalid="ignore"):
            for wall in (lo, hi):
                tw = (wall - o[axis]) / d[:, axis]
                t = np.where((tw > 0) & (tw < t), tw, t)
    pts = o + d * t[:, None]
    pts += rng.normal(0, 0.01, pts.shape)
    pts = pts[pts[:, 2] < 2.45]  # drop ceiling hits
    return pts[rng.permutation(len(pts))[:K]]


def timeit(fn, repeats: int) -> float:
    """Median wall time [ms] over ``repeats`` calls (after one warm-up)."""
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(ts)


def rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--no-floor", action="store_true", help="skip the 50 m x 50 m floor")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    head = LinearHead((0.05 * rng.standard_normal((M, N))).astype(np.float32),
                      (0.1 * rng.standard_normal(M)).astype(np.float32), name="bench")
    geometry = GridGeometry(200, 160, 0.05, -5.0, -4.0)

    frames = []
    for i in range(args.repeats + 1):
        pts = vlp16_frame(0.02 * i, 0.01 * i, 0.01 * i, rng)
        feats = rng.standard_normal((len(pts), N)).astype(np.float32)
        frames.append((pts, feats, head.logits(feats)))
    pts0, feats0, logits0 = frames[0]
    cells = np.unique(np.floor((pts0[:, :2] - [-5.0, -4.0]) / 0.05).astype(np.int64), axis=0)
    print(f"frame: {len(pts0)} points on {len(cells)} distinct cells, N = {N}, M = {M}")

    # Steady state: each timed call fuses the next frame into a map that saw the previous ones.
    def steady(make, call):
        target = make()
        for p, f, lg in frames[:3]:
            call(target, p, f, lg)
        it = iter(frames * 3)

        def once():
            p, f, lg = next(it)
            call(target, p, f, lg)
        return once

    def smap_logits(t, p, f, lg):
        t.integrate(p, f, logits=lg)

    def smap_nologits(t, p, f, lg):
        t.integrate(p, f)

    def ref_logits(t, p, f, lg):
        t.integrate(p, f, logits=lg)

    cpp = timeit(steady(lambda: SemanticMap(geometry, head), smap_logits), args.repeats)
    ref = timeit(steady(lambda: ReferenceFusion(geometry, head), ref_logits), args.repeats)
    cpp_nolog = timeit(steady(lambda: SemanticMap(geometry, head), smap_nologits),
                       max(3, args.repeats // 5))

    def fresh_cpp():
        SemanticMap(geometry, head).integrate(pts0, feats0, logits=logits0)

    def fresh_ref():
        ReferenceFusion(geometry, head).integrate(pts0, feats0, logits=logits0)

    # Constructing the maps is part of the fresh timings; measure it alone and subtract.
    cpp_ctor = timeit(lambda: SemanticMap(geometry, head), args.repeats)
    ref_ctor = timeit(lambda: ReferenceFusion(geometry, head), args.repeats)
    cpp_fresh = timeit(fresh_cpp, args.repeats) - cpp_ctor
    ref_fresh = timeit(fresh_ref, args.repeats) - ref_ctor

    print("fusion + score update, 7,500 points, N = 384 (median ms per frame):")
    print(f"  steady state, with logits:   C++ {cpp:7.2f} ms   numpy reference {ref:7.2f} ms   "
          f"ratio {ref / cpp:5.1f}x")
    print(f"  fresh map (all cells new):   C++ {cpp_fresh:7.2f} ms   numpy reference "
          f"{ref_fresh:7.2f} ms   ratio {ref_fresh / cpp_fresh:5.1f}x")
    print(f"  steady state, without logits (store applies g per touched cell): C++ "
          f"{cpp_nolog:7.2f} ms")
    print(f"  target: <= 3 ms and >= 5x: {'MET' if cpp <= 3.0 and ref / cpp >= 5 else 'NOT MET'}")

    # Memory per observed cell.
    smap = SemanticMap(geometry, head)
    for p, f, lg in frames:
        smap.integrate(p, f, logits=lg)
    n = smap.num_observed_cells
    print(f"memory: {n} observed cells: slots {smap.slot_bytes() / n:.0f} B/cell (chunk "
          f"granularity included), whole map {smap.memory_bytes() / 1e6:.1f} MB; "
          f"N x 2 = {2 * N} B/cell")

    if not args.no_floor:
        del smap
        gc.collect()
        floor = GridGeometry(1000, 1000, 0.05, 0.0, 0.0)
        base = rss_bytes()
        big = SemanticMap(floor, head, SemanticMapConfig())
        chunk = 50_000
        feats16 = rng.standard_normal((chunk, N)).astype(np.float16)
        t0 = time.perf_counter()
        for start in range(0, floor.size, chunk):
            idx = np.arange(start, start + chunk)
            big._store.add_cells(
                (idx % floor.width).astype(np.int32), (idx // floor.width).astype(np.int32),
                np.ones(chunk, np.float32), np.full(chunk, 0.5, np.float32),
                np.zeros(chunk, np.int16), np.zeros(chunk, np.uint8), feats16)
        big.align_to(floor.replace(width=1001))  # re-index all cells
        dt = time.perf_counter() - t0
        used = rss_bytes() - base
        cells = big.num_observed_cells
        print(f"50 m x 50 m floor at 0.05 m, N = 384: {cells} observed cells, "
              f"RSS +{used / 1e9:.3f} GB ({used / cells:.0f} B/cell, "
              f"{used / (cells * 2 * N):.3f} x N x 2 B), store reports "
              f"{big.memory_bytes() / 1e9:.3f} GB; filled and re-indexed in {dt:.1f} s; "
              f"fits in 2 GB: {'yes' if used < 2e9 else 'NO'}")


if __name__ == "__main__":
    main()
