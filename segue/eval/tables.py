"""Aggregate episode rows over seeds (and start poses) and print the paper's tables in Markdown.

Every table cell of ours is ``mean ± std`` over the episodes of that world and configuration
(sample standard deviation, ddof = 1; a single episode prints its value alone). Coverage is
better higher (↑), average entropy lower (↓); the best mean of each column and world is bold.
Beside every configuration: the paper's number (``paper.py``), path length and simulated time to
termination (so a method that wins by driving further is visible as such), how many episodes the
explorer ended on its own (the rest hit a budget), wall time, the median planning time and n.
"""
from __future__ import annotations

import csv
import json
import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from segue.eval import paper
from segue.eval.experiments import WORLD_DISPLAY, Config, Table, TableRow

METRICS = ("coverage", "average_entropy_nats", "feature_entropy_nats", "path_length_m",
           "sim_time_s", "wall_time_s", "planning_ms_median")


def row_value(row: dict[str, Any], key: str) -> float | None:
    """A metric of a row; h (``feature_entropy_nats``) from C and E for rows written before the
    column existed."""
    v = row.get(key)
    if v is None and key == "feature_entropy_nats":
        v = paper.feature_entropy(row.get("coverage"), row.get("average_entropy_nats"))
    return None if v is None else float(v)


@dataclass
class Stats:
    """One configuration in one world, over its episodes."""

    n: int = 0  #: episodes without error
    n_errors: int = 0
    n_explorer_ended: int = 0  #: episodes the explorer ended (not a budget)
    mean: dict[str, float] = field(default_factory=dict)
    std: dict[str, float] = field(default_factory=dict)
    values: dict[str, list[float]] = field(default_factory=dict)
    terminations: dict[str, int] = field(default_factory=dict)
    seeds: list[int] = field(default_factory=list)


def rows_for(rows: Iterable[dict[str, Any]], world: str, config: Config) -> list[dict[str, Any]]:
    return [r for r in rows if r["world"] == world and r["method"] == config.method
            and r["params"] == config.params_json
            and (r.get("overrides") or "{}") == config.episode_json]


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """(mean, sample std); NaN std for fewer than two values; NaN mean for none."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], np.float64)
    if v.size == 0:
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else math.nan


def aggregate(rows: Iterable[dict[str, Any]], world: str, config: Config) -> Stats:
    sel = rows_for(rows, world, config)
    ok = [r for r in sel if not r.get("error")]
    st = Stats(n=len(ok), n_errors=len(sel) - len(ok))
    st.n_explorer_ended = sum(bool(r.get("terminated_by_explorer")) for r in ok)
    st.terminations = dict(Counter(str(r.get("termination")) for r in ok))
    st.seeds = sorted({int(r["seed"]) for r in ok})
    for k in METRICS:
        vals = [v for v in (row_value(r, k) for r in ok) if v is not None]
        st.values[k] = vals
        st.mean[k], st.std[k] = mean_std(vals)
    return st


def fmt_mean_std(mean: float, std: float, digits: int) -> str:
    """"0.938 ± 0.004", "0.938" (one episode), "–" (none)."""
    if not math.isfinite(mean):
        return "–"
    if not math.isfinite(std):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def _paper_cell(value: float | None, digits: int = 3) -> str:
    return paper.NOT_AVAILABLE if value is None else f"{value:.{digits}f}"


NA_NOTE = ("paper: the paper's own number (single runs; – where the paper has none: its sweeps "
           "ran in the Small House only). h: mean entropy of the known cells that hold a "
           "feature, h = (E - (1 - C) ln 150) / C, for the paper's rows from its C and E.")


def _bold_best(stats: Iterable[Stats], key: str, higher: bool) -> float | None:
    vals = [s.mean[key] for s in stats if s.n and math.isfinite(s.mean[key])]
    if not vals:
        return None
    return max(vals) if higher else min(vals)


def _metric_cell(s: Stats, key: str, best: float | None, digits: int = 3) -> str:
    cell = fmt_mean_std(s.mean[key], s.std[key], digits)
    if best is not None and s.n and math.isfinite(s.mean[key]) and np.isclose(s.mean[key], best):
        cell = f"**{cell}**"
    return cell


def world_table(table: Table, world: str, rows: Sequence[dict[str, Any]]) -> list[str]:
    """Markdown lines of one table in one world (one line per configuration)."""
    stats = [(r, aggregate(rows, world, r.config)) for r in table.rows]
    only = [s for _, s in stats]
    best_c = _bold_best(only, "coverage", True)
    best_e = _bold_best(only, "average_entropy_nats", False)
    head = ("| Method | Coverage ↑ | paper | Avg. entropy [nats] ↓ | paper | h [nats] | paper h | "
            "Path length [m] | Time to end [sim s] | Ended by explorer | Wall [s] | "
            "Planning [ms] | n |")
    lines = [head, "| --- |" + " ---: |" * 12]
    for row, s in stats:
        pv = paper.paper_value(table.table_id, world, row.row_id)
        ended = f"{s.n_explorer_ended}/{s.n}" if s.n else "–"
        n = f"{s.n}" + (f" (+{s.n_errors} failed)" if s.n_errors else "")
        lines.append(
            f"| {row.name} | {_metric_cell(s, 'coverage', best_c)} | "
            f"{_paper_cell(pv.coverage)} | {_metric_cell(s, 'average_entropy_nats', best_e)} | "
            f"{_paper_cell(pv.average_entropy_nats)} | "
            f"{fmt_mean_std(s.mean['feature_entropy_nats'], s.std['feature_entropy_nats'], 3)} | "
            f"{_paper_cell(pv.feature_entropy_nats)} | "
            f"{fmt_mean_std(s.mean['path_length_m'], s.std['path_length_m'], 1)} | "
            f"{fmt_mean_std(s.mean['sim_time_s'], s.std['sim_time_s'], 0)} | {ended} | "
            f"{fmt_mean_std(s.mean['wall_time_s'], s.std['wall_time_s'], 0)} | "
            f"{fmt_mean_std(s.mean['planning_ms_median'], s.std['planning_ms_median'], 1)} | "
            f"{n} |")
    return lines


def _pairs(table: Table) -> list[tuple[str, TableRow | None, TableRow | None]]:
    """A sweep's rows as (setting, Semantic Score row, No Score row), in sweep order."""
    out: dict[str, list[TableRow | None]] = {}
    for r in table.rows:
        slot = out.setdefault(r.config.setting, [None, None])
        slot[0 if r.config.method.startswith("segue") else 1] = r
    return [(k, a, b) for k, (a, b) in out.items()]


def sweep_table(table: Table, world: str, rows: Sequence[dict[str, Any]]) -> list[str]:
    """Markdown lines of a sweep (Table II or III) in the paper's layout: per setting the
    Semantic Score (SeGuE) and No Score columns side by side, ours and the paper's, with h and
    Welch's p of SeGuE against No Score."""
    from segue.eval.report import welch_p

    pairs = _pairs(table)
    sts = [(k, aggregate(rows, world, a.config) if a else Stats(),
            aggregate(rows, world, b.config) if b else Stats(), a, b) for k, a, b in pairs]
    for _, sa, sb, _, _ in sts:
        for stat in (sa, sb):
            for key in METRICS:
                stat.mean.setdefault(key, math.nan)
                stat.std.setdefault(key, math.nan)
    head = ("| Setting | SeGuE C ↑ | paper | SeGuE E ↓ | paper | SeGuE h | paper | "
            "No Score C ↑ | paper | No Score E ↓ | paper | No Score h | paper | p (C) | p (E) "
            "| n |")
    lines = [head, "| --- |" + " ---: |" * 15]
    for k, sa, sb, a, b in sts:
        pa = paper.paper_value(table.table_id, world, a.row_id) if a else paper.PaperValue()
        pb = paper.paper_value(table.table_id, world, b.row_id) if b else paper.PaperValue()
        cells = [k]
        for s, pv in ((sa, pa), (sb, pb)):
            cells += [fmt_mean_std(s.mean["coverage"], s.std["coverage"], 3),
                      _paper_cell(pv.coverage),
                      fmt_mean_std(s.mean["average_entropy_nats"],
                                   s.std["average_entropy_nats"], 3),
                      _paper_cell(pv.average_entropy_nats),
                      fmt_mean_std(s.mean["feature_entropy_nats"],
                                   s.std["feature_entropy_nats"], 3),
                      _paper_cell(pv.feature_entropy_nats)]
        for key in ("coverage", "average_entropy_nats"):
            p = welch_p(sa.values.get(key, []), sb.values.get(key, []))
            cells.append(f"{p:.2g}" if math.isfinite(p) else "–")
        cells.append(f"{sa.n} / {sb.n}")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def markdown_tables(tables: Sequence[Table], worlds: Sequence[str],
                    rows: Sequence[dict[str, Any]], heading: str = "###") -> str:
    """Every table in every world it ran in, as Markdown (one sub-table per world)."""
    out: list[str] = []
    for t in tables:
        out.append(f"{heading} Table {t.table_id}: {t.title}")
        out.append("")
        sweep = t.table_id in ("II", "III")
        ws = [w for w in worlds if not sweep or "small_house" not in worlds
              or w == "small_house"]
        for w in ws:
            if not any(rows_for(rows, w, r.config) for r in t.rows):
                continue
            out.append(f"**{WORLD_DISPLAY.get(w, w)}**")
            out.append("")
            out.extend(sweep_table(t, w, rows) if sweep else world_table(t, w, rows))
            out.append("")
        out.append(NA_NOTE + (" p: Welch's two-sided p of SeGuE against No Score at that "
                              "setting." if sweep else " Wall and planning times: mean ± std of "
                              "each episode's total wall time and median planning-step time."))
        out.append("")
    return "\n".join(out)


def summary_records(tables: Sequence[Table], worlds: Sequence[str],
                    rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One record per (table, world, row): the aggregated numbers and the paper's."""
    out = []
    for t in tables:
        for w in worlds:
            for r in t.rows:
                s = aggregate(rows, w, r.config)
                pv = paper.paper_value(t.table_id, w, r.row_id)
                rec: dict[str, Any] = {"table": t.table_id, "world": w, "row": r.row_id,
                                       "name": r.name, "method": r.config.method,
                                       "params": r.config.params_json,
                                       "overrides": r.config.episode_json, "n": s.n,
                                       "n_errors": s.n_errors,
                                       "n_explorer_ended": s.n_explorer_ended}
                for k in METRICS:
                    rec[f"{k}_mean"] = None if not math.isfinite(s.mean[k]) else s.mean[k]
                    rec[f"{k}_std"] = None if not math.isfinite(s.std[k]) else s.std[k]
                rec["paper_coverage"] = pv.coverage
                rec["paper_average_entropy_nats"] = pv.average_entropy_nats
                rec["paper_feature_entropy_nats"] = pv.feature_entropy_nats
                out.append(rec)
    return out


def write_summary(tables: Sequence[Table], worlds: Sequence[str], rows: Sequence[dict[str, Any]],
                  out_dir: str | Path) -> tuple[Path, Path]:
    """``summary.csv`` and ``summary.json`` (the aggregated tables) in ``out_dir``."""
    recs = summary_records(tables, worlds, rows)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    js = out / "summary.json"
    js.write_text(json.dumps(recs, indent=1) + "\n")
    cs = out / "summary.csv"
    with open(cs, "w", newline="") as f:
        if recs:
            w = csv.DictWriter(f, fieldnames=list(recs[0]))
            w.writeheader()
            for r in recs:
                w.writerow({k: "" if v is None else v for k, v in r.items()})
    return cs, js


def stats_dict(s: Stats) -> dict[str, Any]:
    return asdict(s)
