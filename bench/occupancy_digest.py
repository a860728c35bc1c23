"""Bit-identity check of the occupancy backends: the map state's digest after every scan.

Maps the benchmark's synthetic VLP-16 scans (bench_occupancy.py) and, optionally, scans recorded
from an exploration episode, under a few configs (the default, the low-beam clearing option, a
short max range), and prints one line per config with a hash of the digests after every scan
(OccupancyMapper.state_digest: grid cells, every voxel's log-odds) and of each scan's
cells_changed. Run it before and after changing an implementation: equal output, equal maps.

    python3 bench/occupancy_digest.py [--scans 8] [--backend columns] [--npz scans.npz]
    python3 bench/occupancy_digest.py --record scans.npz --world small_house --sim-time 20

--record runs an episode (segue-us, seed 0) and saves the scans its mapper was given.
"""
from __future__ import annotations

import argparse
import hashlib
import time

import numpy as np

from segue import core

try:  # run as a script from the repository root or from bench/
    from bench_occupancy import drive, vlp16_scan
except ImportError:  # pragma: no cover
    from bench.bench_occupancy import drive, vlp16_scan


def configs(backend: str) -> list:
    return [
        ("default", core.OccupancyMapperConfig(backend=backend)),
        ("low_beam", core.OccupancyMapperConfig(
            backend=backend, clear_max_z_m=core.LOW_BEAM_CLEAR_MAX_Z_M)),
        ("range_4m", core.OccupancyMapperConfig(backend=backend, max_range_m=4.0)),
        ("no_above", core.OccupancyMapperConfig(backend=backend, clear_rays_above_band=False)),
    ]


def digest_run(config, scans) -> tuple:
    """(hash of the per-scan digests and cells_changed, final digest, ms per scan)."""
    mapper = core.OccupancyMapper(config)
    h = hashlib.sha256()
    seconds = 0.0
    for pts, T in scans:
        stats = mapper.insert_scan(pts, T)
        seconds += stats.seconds
        h.update(f"{mapper.state_digest():016x} {stats.cells_changed};".encode())
    return h.hexdigest()[:16], f"{mapper.state_digest():016x}", 1e3 * seconds / len(scans)


def record(path: str, world: str, sim_time_s: float) -> None:
    from segue import episode

    scans = []
    original = core.OccupancyMapper.insert_scan

    def recording(self, points, T):
        if self.config.clear_max_z_m == float("inf"):  # the paper's grid, not the nav grid
            scans.append((np.array(points, dtype=np.float32), np.array(T, dtype=np.float64)))
        return original(self, points, T)

    core.OccupancyMapper.insert_scan = recording
    try:
        episode.main(["--world", world, "--method", "segue-us", "--seed", "0",
                      "--max-sim-time", str(sim_time_s)])
    finally:
        core.OccupancyMapper.insert_scan = original
    np.savez_compressed(path, points=np.array([p for p, _ in scans], dtype=object),
                        T=np.stack([T for _, T in scans]))
    print(f"recorded {len(scans)} scans to {path}")


def load(path: str) -> list:
    z = np.load(path, allow_pickle=True)
    return list(zip(z["points"], z["T"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scans", type=int, default=8, help="synthetic scans")
    ap.add_argument("--backend", default="columns")
    ap.add_argument("--npz", nargs="*", default=[], help="recorded scans (--record)")
    ap.add_argument("--record", help="record an episode's scans to this .npz and exit")
    ap.add_argument("--world", default="small_house")
    ap.add_argument("--sim-time", type=float, default=20.0)
    args = ap.parse_args()
    if args.record:
        record(args.record, args.world, args.sim_time)
        return
    sets = [("synthetic", [(vlp16_scan(T), T) for T in drive(args.scans)])]
    sets += [(path, load(path)) for path in args.npz]
    t0 = time.perf_counter()
    for name, scans in sets:
        for cname, cfg in configs(args.backend):
            run_hash, final, ms = digest_run(cfg, scans)
            print(f"{name} {cname} scans={len(scans)} run={run_hash} final={final} "
                  f"({ms:.1f} ms/scan)")
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
