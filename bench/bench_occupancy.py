"""Per-scan time of the occupancy mapper: the 2D fast path and the voxel columns (the default, the
paper's grid) against OctoMap at a few resolutions.

A synthetic VLP-16 scan (16 rings x 1800 azimuths, -15..+15 degrees) of a 14 m x 10 m room with a
2.6 m ceiling, furniture boxes and pillars (ranges up to ~10 m), from poses along a short drive.
Every backend maps the same scans in one run, on one thread, so the numbers compare side by side.

    python3 bench/bench_occupancy.py [--scans 6] [--resolutions 0.05 0.1 0.2]
    python3 bench/bench_occupancy.py --resolutions   # no OctoMap rows (they take seconds a scan)

Prints, per backend, the median insert time per scan (C++ wall time inside insert_scan, after the
first scan that allocates the grid) and the process CPU time per scan (equal to the wall time when
one core is used).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from segue import core
from segue.transforms import pose2d_to_T

ROOM = (-7.0, 7.0, -5.0, 5.0, 2.6)  # x_min, x_max, y_min, y_max, ceiling z [m]
BOXES = [  # (min xyz, max xyz) [m]: tables, a cupboard, pillars
    ((1.0, 1.0, 0.0), (2.2, 1.8, 0.75)),
    ((-4.0, -3.0, 0.0), (-2.5, -2.2, 0.75)),
    ((4.5, -4.9, 0.0), (6.5, -4.3, 2.0)),
    ((-1.5, 3.0, 0.0), (-1.2, 3.3, 2.6)),
    ((3.5, 2.5, 0.0), (3.8, 2.8, 2.6)),
]


def vlp16_scan(T_map_sensor: np.ndarray, rings: int = 16, azimuths: int = 1800) -> np.ndarray:
    """Points (float32 (rings * azimuths, 3), sensor frame) where the beams meet the scene."""
    el = np.deg2rad(np.linspace(-15.0, 15.0, rings))
    az = 2.0 * np.pi * np.arange(azimuths) / azimuths
    el, az = np.meshgrid(el, az)
    d_s = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
    d_s = d_s.reshape(-1, 3)
    d = d_s @ T_map_sensor[:3, :3].T
    o = T_map_sensor[:3, 3]
    x0, x1, y0, y1, zc = ROOM
    t = np.full(len(d), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, (lo, hi) in enumerate([(x0, x1), (y0, y1), (0.0, zc)]):
            s = np.where(d[:, axis] > 0, (hi - o[axis]) / d[:, axis], (lo - o[axis]) / d[:, axis])
            t = np.minimum(t, np.where(np.isfinite(s) & (s > 0), s, np.inf))
        for bmin, bmax in BOXES:  # slab test
            ta = (np.asarray(bmin) - o) / d
            tb = (np.asarray(bmax) - o) / d
            t_near = np.nanmax(np.minimum(ta, tb), axis=1)
            t_far = np.nanmin(np.maximum(ta, tb), axis=1)
            hit = (t_near <= t_far) & (t_near > 0)
            t = np.where(hit, np.minimum(t, t_near), t)
    rng = np.random.default_rng(0)
    t = t + rng.normal(0.0, 0.01, size=t.shape)  # 1 cm range noise
    return (d_s * t[:, None]).astype(np.float32)


def drive(n: int) -> list[np.ndarray]:
    """Sensor poses (z 0.45 m) along an arc through the room."""
    s = np.linspace(0.0, 1.0, n)
    return [pose2d_to_T(-3.5 + 7.0 * u, -0.8 + 2.0 * np.sin(np.pi * u), 0.4 * u, z=0.45) for u in s]


def run(config: core.OccupancyMapperConfig, scans) -> dict:
    mapper = core.OccupancyMapper(config)
    inner, cpu = [], []
    for pts, T in scans:
        c0 = time.process_time()
        stats = mapper.insert_scan(pts, T)
        cpu.append(time.process_time() - c0)
        inner.append(stats.seconds)
    grid = mapper.grid()
    return {
        "ms": 1e3 * float(np.median(inner[1:])),
        "first_ms": 1e3 * inner[0],
        "cpu_ms": 1e3 * float(np.median(cpu[1:])),
        "known": int(grid.known_mask().sum()),
        "occupied": int(grid.occupied_mask().sum()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scans", type=int, default=6, help="scans per backend (>= 2)")
    ap.add_argument("--resolutions", type=float, nargs="*", default=[0.05, 0.1, 0.2],
                    help="OctoMap voxel edges [m] (none: no OctoMap rows)")
    args = ap.parse_args()
    poses = drive(max(args.scans, 2))
    scans = [(vlp16_scan(T), T) for T in poses]
    n = len(scans[0][0])
    ranges = np.linalg.norm(scans[0][0], axis=1)
    print(f"scan: {n} points (16 x 1800), ranges {ranges.min():.2f}..{ranges.max():.2f} m, "
          f"{len(scans)} scans; grid cells 0.05 m; max range "
          f"{core.OccupancyMapperConfig().max_range_m:g} m")

    rows = [("grid2d (2D fast path)", core.OccupancyMapperConfig(backend="grid2d")),
            ("columns (paper's grid)", core.OccupancyMapperConfig(backend="columns"))]
    for r in args.resolutions:
        rows.append((f"octomap {r:.2f} m", core.OccupancyMapperConfig(
            backend="octomap", octomap_resolution_m=r)))
    results = [(name, run(cfg, scans)) for name, cfg in rows]
    base = results[0][1]["ms"]
    print(f"{'backend':<24}{'ms/scan':>10}{'cpu ms':>10}{'first ms':>10}{'x grid2d':>10}"
          f"{'known':>9}{'occupied':>9}")
    for name, r in results:
        print(f"{name:<24}{r['ms']:>10.1f}{r['cpu_ms']:>10.1f}{r['first_ms']:>10.1f}"
              f"{r['ms'] / base:>10.1f}{r['known']:>9}{r['occupied']:>9}")
    target = 50.0
    for name, r in results[:2]:
        verdict = "meets" if r["ms"] <= target else "MISSES"
        print(f"{name}: {r['ms']:.1f} ms per VLP-16 scan, {verdict} the {target:.0f} ms target")
    print(f"columns / grid2d: {results[1][1]['ms'] / base:.2f} x wall, "
          f"{results[1][1]['cpu_ms'] / results[0][1]['cpu_ms']:.2f} x cpu")


if __name__ == "__main__":
    main()
