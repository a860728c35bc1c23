"""``python3 -m segue.eval``: the paper's Tables I-III as one command (docs/evaluation.md).

Runs every episode the tables need (in parallel, streamed to ``<out>/episodes.{jsonl,csv,json}``,
``--resume`` skips finished ones), then writes ``<out>/summary.{csv,json}``, the figures and the
Markdown report (``docs/results.md`` by default).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
import time
from pathlib import Path

from segue.config import ConfigError
from segue.eval import experiments as ex
from segue.eval import figures, report, runner, tables
from segue.paths import REPO_DIR

QUICK_SIM_TIME_S = 40.0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python3 -m segue.eval",
        description="Reproduce the SeGuE paper's Tables I-III (coverage, average entropy) with "
                    "several seeds, figures and a Markdown report.")
    ap.add_argument("--worlds", nargs="+", default=list(ex.SHARED_WORLDS),
                    help="world names (embedded, small_house, bookstore) or .world paths "
                         "(default: small_house bookstore)")
    ap.add_argument("--model-path", action="append", default=[], metavar="DIR",
                    help="model folder for .world paths (GAZEBO_MODEL_PATH; repeatable)")
    ap.add_argument("--tables", nargs="+", default=list(ex.ALL_TABLES), choices=ex.ALL_TABLES,
                    help="tables to run (default: I II III B; B = the package's own choices "
                         "beyond the paper)")
    ap.add_argument("--methods", nargs="+", default=list(ex.METHODS), choices=ex.METHODS,
                    help="Table I methods (default: all six)")
    ap.add_argument("--sweep-noscore", action="store_true", default=True,
                    help="sweep No Score US / IS in Tables II / III beside SeGuE (the default, "
                         "as the paper's No Score columns)")
    ap.add_argument("--no-sweep-noscore", dest="sweep_noscore", action="store_false",
                    help="sweep SeGuE alone")
    ap.add_argument("--seeds", nargs="+", type=int, default=None,
                    help="episode seeds for every table (default: 10 seeds for Table I, 5 for "
                         "II, III and B; --quick: 0)")
    ap.add_argument("--num-seeds", type=int, default=None, help="seeds 0..N-1")
    ap.add_argument("--start-pose", nargs=3, type=float, action="append", default=[],
                    metavar=("X", "Y", "YAW"),
                    help="start pose [m, m, rad] (repeatable; needs a single world); "
                         "default: the world's own start pose")
    ap.add_argument("--num-start-poses", type=int, default=1,
                    help="start poses per world: the default (or given) ones, then poses drawn "
                         "from the free space connected to the first")
    ap.add_argument("--start-pose-seed", type=int, default=0,
                    help="seed of the drawn start poses")
    ap.add_argument("--max-sim-time", type=float, default=None,
                    help="budget of simulated time per episode [s] (default 900; --quick 40)")
    ap.add_argument("--max-path-length", type=float, default=math.inf,
                    help="budget of path length per episode [m] (default: none)")
    ap.add_argument("--projection", choices=("depth", "lidar"), default=None,
                    help="feature projection (default: EpisodeConfig's)")
    ap.add_argument("--extractor", default=None,
                    help="feature extractor (default: EpisodeConfig's, the simulated one)")
    ap.add_argument("--workers", type=int, default=runner.default_workers(),
                    help="parallel episodes (default: one per core; 0 = in this process)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run the episodes on this dask.distributed scheduler (tcp://host:8786) "
                         "instead of the local process pool; same result files and resume")
    ap.add_argument("--results", default=None, metavar="DIR",
                    help="also export the per-episode results (episodes.jsonl/csv, summary, "
                         "run.json, without machine paths) here (default: docs/results when "
                         "the report is docs/results.md)")
    ap.add_argument("--from-results", default=None, metavar="DIR",
                    help="run nothing: rebuild tables and report from exported results (e.g. "
                         "docs/results); figures are redrawn where --out still has the "
                         "episodes' artifacts, else the existing ones are kept")
    ap.add_argument("--out", default=None,
                    help="results folder (default: out/eval, --quick: out/eval-quick)")
    ap.add_argument("--report", default=None,
                    help="Markdown report (default: docs/results.md, --quick: <out>/results.md);"
                         " figures go to a folder of the report's name beside it")
    ap.add_argument("--resume", action="store_true",
                    help="keep the finished episodes in --out and run only the others")
    ap.add_argument("--report-only", action="store_true",
                    help="run nothing: rebuild tables, figures and report from --out")
    ap.add_argument("--dry-run", action="store_true", help="list the episodes and stop")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: seed 0, 40 s of sim time, reduced sweeps, own out folder")
    ap.add_argument("--min-seeds", type=int, default=report.MIN_SEEDS,
                    help="seeds a claim needs before the report decides it (default 5)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    return ap


def _resolve(args) -> dict:
    if args.num_seeds is not None and args.seeds is not None:
        raise ConfigError("give --seeds or --num-seeds, not both")
    seeds: list[int] | dict[str, list[int]]
    if args.seeds is not None:
        seeds = list(dict.fromkeys(args.seeds))
    elif args.num_seeds is not None:
        if args.num_seeds < 1:
            raise ConfigError("--num-seeds must be >= 1")
        seeds = list(range(args.num_seeds))
    else:
        seeds = [0] if args.quick else {t: list(range(n)) for t, n in ex.DEFAULT_SEEDS.items()}
    if args.start_pose and len(args.worlds) != 1:
        raise ConfigError("--start-pose needs a single world (--worlds NAME)")
    max_sim = args.max_sim_time if args.max_sim_time is not None else (
        QUICK_SIM_TIME_S if args.quick else 900.0)
    out = Path(args.out) if args.out else REPO_DIR / "out" / ("eval-quick" if args.quick
                                                             else "eval")
    rep = Path(args.report) if args.report else (out / "results.md" if args.quick
                                                 else REPO_DIR / "docs" / "results.md")
    worlds = [ex.resolve_world(w, args.model_path) for w in args.worlds]
    names = [w.name for w in worlds]
    if len(set(names)) != len(names):
        raise ConfigError(f"worlds named twice: {names}")
    results = Path(args.results) if args.results else (
        REPO_DIR / "docs" / "results" if rep.resolve() == (REPO_DIR / "docs" / "results.md")
        .resolve() and not args.from_results else None)
    return {"seeds": seeds, "max_sim": max_sim, "out": out, "report": rep, "worlds": worlds,
            "results": results}


def _settings(args, r, worlds_loaded) -> ex.Settings:
    poses = {}
    for spec, world in worlds_loaded:
        poses[spec.name] = ex.start_poses(spec, world, args.num_start_poses, args.start_pose,
                                          seed=args.start_pose_seed)
    return ex.Settings(max_sim_time_s=r["max_sim"], max_path_length_m=args.max_path_length,
                       projection=args.projection, extractor=args.extractor,
                       start_poses={k: [list(p) for p in v] for k, v in poses.items()})


def _load_run_info(out: Path) -> dict:
    p = out / "run.json"
    return json.loads(p.read_text()) if p.is_file() else {}


def _save_run_info(out: Path, info: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "run.json").write_text(json.dumps(info, indent=1, sort_keys=True) + "\n")


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    command = "python3 -m segue.eval" + ("" if argv is None and len(sys.argv) <= 1 else
                                         " " + shlex.join(sys.argv[1:] if argv is None else argv))
    try:
        r = _resolve(args)
        tabs = ex.make_tables(args.tables, args.methods, args.sweep_noscore, args.quick)
        out: Path = r["out"]
        if args.from_results:
            src = Path(args.from_results)
            info = _load_run_info(src)
            rows = runner.ResultStore(src).load()
            if not rows:
                raise ConfigError(f"no results in {src} (episodes.jsonl)")
        elif args.report_only:
            info = _load_run_info(out)
            store = runner.ResultStore(out)
            rows = store.load()
            if not rows:
                raise ConfigError(f"no results in {out}")
        else:
            loaded = [(w, w.load()) for w in r["worlds"]]
            settings = _settings(args, r, loaded)
            specs = ex.plan(tabs, r["worlds"], r["seeds"],
                            {k: [(float(p[0]), float(p[1]), float(p[2])) for p in v]
                             for k, v in settings.start_poses.items()})
            if args.dry_run:
                for s in specs:
                    print(s.key, s.start_pose)
                print(f"{len(specs)} episodes", file=sys.stderr)
                return 0
            info = _load_run_info(out) if args.resume else {}
            if args.resume and info.get("settings") not in (None, settings.to_json()):
                raise ConfigError(
                    f"{out} holds results made with other settings ({info['settings']}); "
                    f"now {settings.to_json()}: use another --out, or run without --resume")
            t0 = time.time()
            finished = [0]
            info.update({"settings": settings.to_json(), "workers": max(args.workers, 1),
                         "scheduler": "dask.distributed" if args.scheduler else "local pool",
                         "cpu_count": os.cpu_count(), "machine": report.machine(),
                         "commit": report.git_commit(REPO_DIR), "command": command})
            info.setdefault("elapsed_s", 0.0)
            _save_run_info(out, info)
            try:
                rows = runner.run_episodes(
                    specs, settings, out, workers=args.workers, resume=args.resume,
                    progress=not args.no_progress,
                    on_row=lambda _row: finished.__setitem__(0, finished[0] + 1),
                    scheduler=args.scheduler)
            finally:
                info["elapsed_s"] = float(info.get("elapsed_s", 0.0)) + time.time() - t0
                info["episodes_run"] = int(info.get("episodes_run", 0)) + finished[0]
                _save_run_info(out, info)
            planned = {s.key for s in specs}
            rows = [row for row in rows if row["key"] in planned]
        names = [w.name for w in r["worlds"]]
        rows = [row for row in rows if row["world"] in names]
        tables.write_summary(tabs, names, rows, out)
        fig_dir = r["report"].parent / r["report"].stem
        figs = figures.make_figures(rows, out, names, tabs, fig_dir)
        if args.from_results:  # figures whose artifacts are gone: keep the committed ones
            for f in sorted(fig_dir.glob("*.png")):
                figs.setdefault(f.stem, f)
        shown = command
        if (args.report_only or args.from_results) and info.get("command"):
            shown = f"{info['command']}` (report rebuilt by `{command}"
        if r["results"] is not None:
            runner.export_results(rows, info, r["results"])
            tables.write_summary(tabs, names, rows, r["results"])
        report.write_report(r["report"], rows, tabs, names, figs, info, shown,
                            min_seeds=args.min_seeds)
    except ConfigError as exc:
        print(f"segue.eval: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("segue.eval: interrupted; finished episodes are kept (rerun with --resume)",
              file=sys.stderr)
        return 130
    print(tables.markdown_tables(tabs, names, rows))
    print(f"results: {out}/episodes.csv, report: {r['report']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
