"""Old vs new occupancy mapper, side by side: CPU time per scan and the map digest, alternating.

Runs the same scans (the synthetic bench scans, or scans recorded by occupancy_digest.py
--record) through the columns backend (or --backend) in child processes that load
libsegue_core.so from two folders in turn (LD_LIBRARY_PATH: the Python module finds the library
through its runpath, which LD_LIBRARY_PATH overrides), and prints each round, the ranges and the
ratio old / new, and whether the final map digests agree. Build the old library first, e.g. a
worktree of the old commit, or copy .build/ws/devel/lib/libsegue_core.so before changing the code.

    python3 bench/bench_occupancy_ab.py --old-lib /tmp/old --new-lib .build/ws/devel/lib \\
        [--npz scans.npz] [--scans 301] [--rounds 3]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np


def child(args) -> None:
    from segue import core

    if args.npz:
        z = np.load(args.npz, allow_pickle=True)
        scans = list(zip(z["points"], z["T"]))[: args.scans]
    else:
        try:
            from bench_occupancy import drive, vlp16_scan
        except ImportError:  # pragma: no cover
            from bench.bench_occupancy import drive, vlp16_scan
        scans = [(vlp16_scan(T), T) for T in drive(args.scans)]
    mapper = core.OccupancyMapper(core.OccupancyMapperConfig(backend=args.backend))
    c0 = time.process_time()
    for pts, T in scans:
        mapper.insert_scan(pts, T)
    cpu = time.process_time() - c0
    print(f"{1e3 * cpu / len(scans):.3f} {mapper.state_digest():016x}")


def run_child(lib: str, args) -> tuple:
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = os.path.abspath(lib) + os.pathsep + env.get("LD_LIBRARY_PATH", "")
    cmd = [sys.executable, os.path.abspath(__file__), "--child", "--scans", str(args.scans),
           "--backend", args.backend] + (["--npz", args.npz] if args.npz else [])
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True,
                         cwd=os.path.dirname(os.path.abspath(__file__))).stdout.split()
    return float(out[0]), out[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--old-lib", help="folder with the old libsegue_core.so")
    ap.add_argument("--new-lib", help="folder with the new libsegue_core.so")
    ap.add_argument("--npz", help="recorded scans (occupancy_digest.py --record)")
    ap.add_argument("--scans", type=int, default=8)
    ap.add_argument("--backend", default="columns")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args)
        return
    if not args.old_lib or not args.new_lib:
        ap.error("--old-lib and --new-lib are required")
    times = {"old": [], "new": []}
    digests = {"old": set(), "new": set()}
    for r in range(args.rounds):
        for name, lib in (("old", args.old_lib), ("new", args.new_lib)):
            ms, digest = run_child(lib, args)
            times[name].append(ms)
            digests[name].add(digest)
            print(f"round {r + 1} {name}: {ms:.1f} ms/scan cpu, digest {digest}")
    old, new = times["old"], times["new"]
    print(f"old {min(old):.1f}-{max(old):.1f} ms/scan, new {min(new):.1f}-{max(new):.1f} ms/scan, "
          f"old/new {min(old) / max(new):.2f}-{max(old) / min(new):.2f}x "
          f"(medians {np.median(old) / np.median(new):.2f}x)")
    same = digests["old"] == digests["new"] and len(digests["old"]) == 1
    print("digests " + ("identical" if same else f"DIFFER: {digests}"))


if __name__ == "__main__":
    main()
