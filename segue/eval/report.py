"""``docs/results.md``: the tables, the figures and what they do and do not show.

The "what this shows" section is computed from the rows: each of the evaluation issue's claims is
checked on the means over episodes, with Welch's t-test (two-sided, scipy) to say whether a
difference stands out from the spread between seeds; claims the rows cannot decide (missing
methods, fewer than ``min_seeds`` seeds) say so instead of passing.
"""
from __future__ import annotations

import math
import os
import platform
import subprocess
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from segue.eval import paper
from segue.eval.experiments import (
    DISPLAY_NAMES,
    WORLD_DISPLAY,
    Table,
    default_config,
)
from segue.eval.tables import aggregate, markdown_tables

#: the claims need this many seeds per configuration (the issue: "at least 5 seeds")
MIN_SEEDS = 5
#: SeGuE US coverage the issue asks for in both worlds (the paper: 0.938 and 0.940)
COVERAGE_TARGET = 0.93
#: the issue's speed targets
EPISODE_WALL_TARGET_S = 180.0
TABLE_I_WALL_TARGET_S = 2 * 3600.0
#: a method that wins while driving this many times further is called out
PATH_RATIO_FLAG = 2.0
ALPHA = 0.05


@dataclass
class Claim:
    """One checked statement: ``holds`` True / False, or None when the data cannot decide."""

    text: str
    holds: bool | None
    detail: str

    @property
    def verdict(self) -> str:
        return {True: "holds", False: "does not hold", None: "not decided"}[self.holds]


def welch_p(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided Welch t-test p-value (NaN with fewer than two values a side or no spread)."""
    from scipy import stats

    xa = np.asarray(a, np.float64)
    xb = np.asarray(b, np.float64)
    if xa.size < 2 or xb.size < 2 or (xa.std() == 0 and xb.std() == 0):
        return math.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # nearly identical samples
        return float(stats.ttest_ind(xa, xb, equal_var=False).pvalue)


def _stat(rows, world: str, method: str):
    return aggregate(rows, world, default_config(method))


def _compare(rows, world: str, better: str, worse: str, key: str, higher: bool,
             min_seeds: int) -> Claim:
    what = "coverage" if key == "coverage" else "average entropy"
    rel = "higher" if higher else "lower"
    text = (f"{WORLD_DISPLAY.get(world, world)}: {DISPLAY_NAMES[better]} has {rel} {what} than "
            f"{DISPLAY_NAMES[worse]}")
    a, b = _stat(rows, world, better), _stat(rows, world, worse)
    if a.n == 0 or b.n == 0:
        missing = [DISPLAY_NAMES[m] for m, s in ((better, a), (worse, b)) if s.n == 0]
        return Claim(text, None, f"no episodes of {', '.join(missing)}")
    ma, mb = a.mean[key], b.mean[key]
    holds = ma > mb if higher else ma < mb
    p = welch_p(a.values[key], b.values[key])
    detail = f"{ma:.3f} vs {mb:.3f} (n = {a.n} / {b.n}"
    detail += f", Welch p = {p:.2g})" if math.isfinite(p) else ")"
    if holds and math.isfinite(p) and p >= ALPHA:
        detail += "; on the means only, within the spread between seeds"
    if min(a.n, b.n) < min_seeds:
        detail += f"; fewer than {min_seeds} seeds, so not decided"
        return Claim(text, None, detail)
    return Claim(text, bool(holds), detail)


def evaluate_claims(rows: Sequence[dict[str, Any]], worlds: Sequence[str],
                    min_seeds: int = MIN_SEEDS) -> list[Claim]:
    """The issue's claims, per world (see the module doc)."""
    claims: list[Claim] = []
    for w in worlds:
        for seg in ("segue-us", "segue-is"):
            for base in ("frontier", "rrg-nbv"):
                claims.append(_compare(rows, w, seg, base, "coverage", True, min_seeds))
                claims.append(_compare(rows, w, seg, base, "average_entropy_nats", False,
                                       min_seeds))
        for seg, ns in (("segue-us", "noscore-us"), ("segue-is", "noscore-is")):
            claims.append(_compare(rows, w, seg, ns, "average_entropy_nats", False, min_seeds))
        s = _stat(rows, w, "segue-us")
        text = (f"{WORLD_DISPLAY.get(w, w)}: SeGuE US coverage at least {COVERAGE_TARGET} "
                f"(the paper: {_paper_cov(w)})")
        if s.n == 0:
            claims.append(Claim(text, None, "no SeGuE US episodes"))
        else:
            c = s.mean["coverage"]
            lo = min(s.values["coverage"])
            detail = f"mean {c:.3f}, lowest episode {lo:.3f} (n = {s.n})"
            if s.n < min_seeds:
                claims.append(Claim(text, None, detail + f"; fewer than {min_seeds} seeds"))
            else:
                claims.append(Claim(text, bool(c >= COVERAGE_TARGET), detail))
    return claims


def _paper_cov(world: str) -> str:
    v = paper.paper_value("I", world, "segue-us").coverage
    return "n/a" if v is None else f"{v:.3f}"


def cost_notes(rows: Sequence[dict[str, Any]], worlds: Sequence[str]) -> list[str]:
    """Path length and time to termination of SeGuE against the baselines it is compared with;
    budget terminations."""
    notes = []
    for w in worlds:
        for seg in ("segue-us", "segue-is"):
            s = _stat(rows, w, seg)
            if s.n == 0:
                continue
            parts = []
            for base in ("frontier", "rrg-nbv", seg.replace("segue", "noscore")):
                b = _stat(rows, w, base)
                if b.n == 0 or not b.mean["path_length_m"]:
                    continue
                pr = s.mean["path_length_m"] / b.mean["path_length_m"]
                tr = s.mean["sim_time_s"] / b.mean["sim_time_s"] if b.mean["sim_time_s"] \
                    else math.nan
                flag = " (**at least twice as far**)" if pr >= PATH_RATIO_FLAG else ""
                parts.append(f"{pr:.2f}x the path{flag} and {tr:.2f}x the time of "
                             f"{DISPLAY_NAMES[base]}")
            if parts:
                notes.append(f"{WORLD_DISPLAY.get(w, w)}, {DISPLAY_NAMES[seg]} "
                             f"({s.mean['path_length_m']:.0f} m, {s.mean['sim_time_s']:.0f} s): "
                             + "; ".join(parts) + ".")
    budget: dict[str, int] = {}
    for r in rows:
        if not r.get("error") and not r.get("terminated_by_explorer"):
            w, m = r["world"], r["method"]
            k = f"{WORLD_DISPLAY.get(w, w)} {DISPLAY_NAMES.get(m, m)}"
            budget[k] = budget.get(k, 0) + 1
    if budget:
        notes.append("Episodes that a budget ended (their numbers are the state at the budget, "
                     "not at termination): " + ", ".join(f"{k}: {v}" for k, v in
                                                          sorted(budget.items())) + ".")
    else:
        notes.append("Every episode was ended by its explorer, none by a budget.")
    errors = [r for r in rows if r.get("error")]
    if errors:
        notes.append(f"{len(errors)} episode(s) failed with an error and are left out of the "
                     "tables (see `error` in episodes.csv).")
    return notes


def speed_notes(rows: Sequence[dict[str, Any]], run_info: dict[str, Any]) -> list[str]:
    """The issue's speed targets, from the episodes' wall times."""
    notes = []
    # Table I's SeGuE configurations (the sweeps' other sampler settings are not "a SeGuE
    # episode" of the target)
    seg = [r for r in rows if r["world"] == "small_house" and r["method"].startswith("segue")
           and r["params"] == default_config(r["method"]).params_json
           and not r.get("error") and r.get("wall_time_s") is not None]
    if seg:
        walls = np.array([r["wall_time_s"] for r in seg])
        ok = walls.max() < EPISODE_WALL_TARGET_S
        notes.append("SeGuE episodes (Table I's settings) in the Small House: wall time median "
                     f"{np.median(walls):.0f} s, max {walls.max():.0f} s over {len(walls)} "
                     "episodes (target: under "
                     f"{EPISODE_WALL_TARGET_S:.0f} s): **{'met' if ok else 'not met'}**.")
    t1 = [r for r in rows if not r.get("error") and r.get("wall_time_s") is not None
          and r["params"] == default_config(r["method"]).params_json]
    workers = int(run_info.get("workers") or 1)
    if t1:
        total = sum(r["wall_time_s"] for r in t1)
        est = total / max(workers, 1)
        notes.append(f"Table I episodes ({len(t1)}): {total / 3600:.2f} h of episode wall time, "
                     f"about {est / 3600:.2f} h on {workers} worker(s) (target for 6 methods x 2 "
                     f"worlds x 5 seeds: under {TABLE_I_WALL_TARGET_S / 3600:.0f} h).")
    if run_info.get("elapsed_s"):
        notes.append(f"The whole run took {run_info['elapsed_s'] / 3600:.2f} h of wall time "
                     f"({run_info.get('episodes_run', '?')} episodes run, "
                     f"{workers} worker(s), {run_info.get('cpu_count', '?')} cores).")
    return notes


def git_commit(repo: Path) -> str:
    try:
        out = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain"],
                               capture_output=True, text=True, timeout=10)
        return out.stdout.strip() + ("+changes" if dirty.stdout.strip() else "")
    except Exception:
        return "unknown"


def machine() -> str:
    """CPU model, core count and OS of this machine, for the report."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def write_report(path: str | Path, rows: Sequence[dict[str, Any]], tables: Sequence[Table],
                 worlds: Sequence[str], figures: dict[str, Path], run_info: dict[str, Any],
                 command: str, min_seeds: int = MIN_SEEDS) -> Path:
    """Write the Markdown report (see the module doc) and return its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    base = path.parent
    settings = run_info.get("settings", {})
    seeds = sorted({int(r["seed"]) for r in rows if not r.get("error")})
    from segue.paths import REPO_DIR

    doc = os.path.relpath(REPO_DIR / "docs" / "evaluation.md", base)
    lines = [
        "# Evaluation results",
        "",
        f"Generated by `{command}` (see [evaluation.md]({doc})) on "
        f"{datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}, commit "
        f"{run_info.get('commit', 'unknown')}, {run_info.get('machine', machine())}. "
        "Do not edit by hand: rerun the command.",
        "",
        f"Reference: {paper.CITATION}. Our numbers are mean ± std over the episodes of each "
        "configuration (seeds x start poses); the paper's are single runs.",
        "",
        "Settings: worlds " + ", ".join(WORLD_DISPLAY.get(w, w) for w in worlds)
        + f"; seeds {seeds or '–'}; budget {settings.get('max_sim_time_s', '?')} s of simulated "
        "time" + (f" and {settings['max_path_length_m']} m of path"
                  if settings.get("max_path_length_m") else ", no path-length budget")
        + "; projection "
        + f"{settings.get('projection') or 'EpisodeConfig default'}, extractor "
        f"{settings.get('extractor') or 'EpisodeConfig default'}; start poses (x, y, yaw) "
        + "; ".join(f"{WORLD_DISPLAY.get(w, w)} "
                    + ", ".join(f"({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f})" for p in ps)
                    for w, ps in settings.get("start_poses", {}).items() if w in worlds)
        + ". Every method starts from the same pose in a world.",
        "",
        "## What this shows, and what it does not",
        "",
    ]
    claims = evaluate_claims(rows, worlds, min_seeds)
    n_hold = sum(c.holds is True for c in claims)
    n_fail = sum(c.holds is False for c in claims)
    n_open = sum(c.holds is None for c in claims)
    lines.append(f"Of the evaluation issue's {len(claims)} checks, {n_hold} hold, {n_fail} do "
                 f"not and {n_open} cannot be decided from these runs (a check needs at least "
                 f"{min_seeds} seeds of both configurations). A check \"holds\" on the means; "
                 f"where Welch's test gives p >= {ALPHA} the difference is within the spread "
                 "between seeds and is marked so.")
    lines.append("")
    for c in claims:
        lines.append(f"- {c.text}: **{c.verdict}**; {c.detail}.")
    lines.append("")
    lines.append("Cost of the results (path length and simulated time to termination, SeGuE "
                 "over each baseline):")
    lines.append("")
    lines.extend(f"- {n}" for n in cost_notes(rows, worlds))
    lines.append("")
    lines.append("Speed:")
    lines.append("")
    lines.extend(f"- {n}" for n in speed_notes(rows, run_info) or ["no timings"])
    lines.append("")
    lines.append("## Tables")
    lines.append("")
    lines.append(markdown_tables(tables, worlds, rows, heading="###"))
    if figures:
        lines.append("## Figures")
        lines.append("")
        for name, p in figures.items():
            rel = os.path.relpath(p, base)
            lines.append(f"![{name}]({rel})")
            lines.append("")
    lines.append("## Definitions")
    lines.append("")
    lines.append("Coverage: share of the occupancy grid's known cells (free or occupied) that "
                 "hold a semantic feature. Average entropy: mean over the known cells of the "
                 "prediction entropy H(softmax(g(x))) in nats, where a known cell without a "
                 "feature counts ln 150 = 5.01 (`segue.mapping.metrics`, as the paper). Both "
                 "are measured on the final maps of an episode: when the explorer ends it, or "
                 "when a budget does. Time to end is simulated time; wall time is the "
                 "episode's own, on one core.")
    lines.append("")
    path.write_text("\n".join(lines))
    return path

