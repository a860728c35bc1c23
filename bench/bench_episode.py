"""Per-frame costs of an in-process episode: the rewritten kernels against their first formulations.

Records the inputs of a short episode (camera frames, LiDAR poses, the projections' arguments;
``--world``, ``--sim-time``), then times on them, side by side and in CPU time (the machine is
shared; CPU time moves less with its load than wall time), each kernel rewritten for speed and
its first formulation (segue.testing.perf_reference, the scalar view-quality kernel; their
passes alternate), and checks
that both give the same bytes:

    view_quality   SimulatedExtractor.view_quality   (C++: SSE, x^(1/4) without powf)
    extract        SimulatedExtractor.extract        (+ the per-patch sums in one C++ pass)
    project_points mapping.projection.project_points (integer-index stages)
    lidar.measure  sim.sensors.Lidar.measure         (without the Embree cast, which is shared)

and prints ms per call for both, the ratio, and the total per episode of ``--episode-s``
simulated seconds (751 frames and 1501 scans per 150 s). ``--episode`` also runs one episode
and prints its ``timings_s``.

    python3 bench/bench_episode.py [--world small_house] [--sim-time 20] [--repeat 3]
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def record(world: str, sim_time_s: float):
    """(camera frames, projection argument tuples, LiDAR (caster, T, stamp) triples) of an
    episode of ``sim_time_s``."""
    import segue.mapping.projection as projection
    import segue.perception.simulated as simulated
    from segue.episode import EpisodeConfig, resolve_world, run_episode
    from segue.sim.sensors import Lidar

    frames, projections, scans = [], [], []
    extract, project, measure = (simulated.SimulatedExtractor.extract, projection.project_points,
                                 Lidar.measure)

    def extract_spy(self, frame):
        frames.append(frame)
        return extract(self, frame)

    def project_spy(*args, **kw):
        projections.append((args, kw))
        return project(*args, **kw)

    def measure_spy(self, caster, T, stamp_s, rng=None):
        scans.append((self, caster, np.array(T), stamp_s))
        return measure(self, caster, T, stamp_s, rng)

    simulated.SimulatedExtractor.extract = extract_spy
    projection.project_points = project_spy
    Lidar.measure = measure_spy
    try:
        run_episode(resolve_world(world), "segue-us", EpisodeConfig(max_sim_time_s=sim_time_s))
    finally:
        simulated.SimulatedExtractor.extract = extract
        projection.project_points = project
        Lidar.measure = measure
    return frames, projections, scans


def cpu_ms(old, new, items, repeat: int) -> tuple[float, float]:
    """(old, new): best of ``repeat`` passes over ``items`` each, the passes of the two
    alternating (so both see the same load): CPU ms per item."""
    best = [float("inf"), float("inf")]
    for _ in range(repeat):
        for k, fn in enumerate((old, new)):
            t0 = time.process_time()
            for it in items:
                fn(it)
            best[k] = min(best[k], time.process_time() - t0)
    n = max(len(items), 1)
    return 1e3 * best[0] / n, 1e3 * best[1] / n


def same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def main(argv=None) -> int:
    from threadpoolctl import threadpool_limits

    from segue.perception.simulated import SimulatedExtractor
    from segue.testing import perf_reference as ref

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="small_house")
    ap.add_argument("--sim-time", type=float, default=20.0, help="episode recorded [s]")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--episode-s", type=float, default=150.0,
                    help="simulated seconds the per-episode totals are for")
    ap.add_argument("--episode", action="store_true", help="also run one episode and print "
                    "its timings_s")
    args = ap.parse_args(argv)
    frames, projections, scans = record(args.world, args.sim_time)
    print(f"{args.world}: {len(frames)} frames, {len(projections)} projections, {len(scans)} "
          f"scans from {args.sim_time:g} s")
    rows = []
    with threadpool_limits(limits=1, user_api="blas"):
        ex = SimulatedExtractor()
        def vq_new(f):
            return ex.view_quality(f)

        def vq_old(f):
            return ref.view_quality_reference(ex, f)

        ok = all(same(vq_new(f), vq_old(f)) for f in frames)
        rows.append(("view_quality", *cpu_ms(vq_old, vq_new, frames, args.repeat), ok, 5.0))

        a, b = SimulatedExtractor(), SimulatedExtractor()
        ok = True
        for f in frames:
            pf = a.extract(f)
            feats, logits = ref.extract_reference(b, f)
            ok &= same(pf.features, feats) and same(pf.logits, logits)
        rows.append(("extract", *cpu_ms(lambda f: ref.extract_reference(b, f), a.extract, frames,
                                        args.repeat), ok, 5.0))

        from segue.mapping.projection import project_points

        ok = True
        for pa, kw in projections:
            n, o = project_points(*pa, **kw), ref.project_points_reference(*pa, **kw)
            ok &= all(same(x, y) for x, y in zip(
                (n.points_map, n.features, n.logits, n.ranges_m, n.uv),
                (o.points_map, o.features, o.logits, o.ranges_m, o.uv))) and n.drops == o.drops
        rows.append(("project_points",
                     *cpu_ms(lambda it: ref.project_points_reference(*it[0], **it[1]),
                             lambda it: project_points(*it[0], **it[1]), projections,
                             args.repeat), ok, 5.0))

        # the Embree cast is the same call in both: cast once, time the rest
        class Cached:
            def __init__(self, caster, hits):
                self.world, self._hits = caster.world, hits

            def cast_from(self, *a, **kw):
                return self._hits

        cached = [(lid, Cached(caster, caster.cast_from(T[:3, 3], lid.directions, T[:3, :3],
                                                        tnear=0.0, tfar=lid.config.max_range_m)),
                   T, s) for lid, caster, T, s in scans]
        ok = True
        for lid, caster, T, s in cached:
            m = lid.measure(caster, T, s, np.random.default_rng(1))
            r = ref.measure_reference(lid, caster, T, s, np.random.default_rng(1))
            ok &= all(same(x, y) for x, y in ((m.scan.points, r.scan.points),
                                              (m.scan.ring, r.scan.ring), (m.labels, r.labels),
                                              (m.ranges_m, r.ranges_m)))
        rng = np.random.default_rng(2)
        rows.append(("lidar.measure",
                     *cpu_ms(lambda it: ref.measure_reference(it[0], it[1], it[2], it[3], rng),
                             lambda it: it[0].measure(it[1], it[2], it[3], rng), cached,
                             args.repeat), ok, 10.0))

    print(f"{'kernel':15s} {'first ms':>9s} {'now ms':>8s} {'ratio':>6s} {'same bits':>9s} "
          f"{'s per ' + format(args.episode_s, 'g') + ' s episode (first / now)':>36s}")
    for name, old, new, ok, rate_hz in rows:
        if name == "view_quality":
            per = "(part of extract)"
        else:
            n = rate_hz * args.episode_s
            per = f"{old * n / 1e3:.1f} / {new * n / 1e3:.1f}"
        print(f"{name:15s} {old:9.2f} {new:8.2f} {old / new:6.2f} {str(ok):>9s} {per:>36s}")
    if not all(r[3] for r in rows):
        print("MISMATCH: a rewrite does not give its first formulation's bytes")
        return 1
    if args.episode:
        from segue.episode import EpisodeConfig, resolve_world, run_episode

        r = run_episode(resolve_world(args.world), "segue-us",
                        EpisodeConfig(max_sim_time_s=args.episode_s))
        print("episode timings_s " + " ".join(f"{k}={v:.2f}" for k, v in r.timings_s.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
