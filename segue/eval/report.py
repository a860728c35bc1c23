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
    """One checked statement. ``holds``: True (the right direction at Welch p < ALPHA), False
    (the opposite direction at p < ALPHA, or a threshold missed), None (not significant, or not
    decided: too few seeds or a configuration missing; ``decided`` tells them apart)."""

    text: str
    holds: bool | None
    detail: str
    decided: bool = True

    @property
    def verdict(self) -> str:
        if not self.decided:
            return "not decided"
        return {True: "holds", False: "does not hold", None: "not significant"}[self.holds]


def welch_p(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided Welch t-test p-value (NaN with fewer than two values a side or no spread on
    either side)."""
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


def _deterministic(name: str, s) -> str:
    return f"{name} is deterministic here (std 0 over {s.n} seeds)"


def compare(a, b, name_a: str, name_b: str, key: str, higher: bool, text: str,
            min_seeds: int) -> Claim:
    """Claim "a beats b on key": holds only at Welch p < ALPHA."""
    if a.n == 0 or b.n == 0:
        missing = [n for n, s in ((name_a, a), (name_b, b)) if s.n == 0]
        return Claim(text, None, f"no episodes of {', '.join(missing)}", decided=False)
    ma, mb = a.mean[key], b.mean[key]
    right = ma > mb if higher else ma < mb
    p = welch_p(a.values[key], b.values[key])
    detail = f"{ma:.3f} vs {mb:.3f} (n = {a.n} / {b.n}"
    detail += f", Welch p = {p:.2g})" if math.isfinite(p) else ")"
    det = [_deterministic(n, s) for n, s in ((name_a, a), (name_b, b))
           if s.n > 1 and s.std[key] == 0]
    if det:
        detail += "; " + ", ".join(det)
    if min(a.n, b.n) < min_seeds:
        return Claim(text, None, detail + f"; fewer than {min_seeds} seeds", decided=False)
    if not math.isfinite(p):
        if a.std[key] == 0 and b.std[key] == 0 and ma != mb:  # both exact: no test needed
            return Claim(text, bool(right), detail + "; both deterministic")
        return Claim(text, None, detail)
    if p >= ALPHA:
        return Claim(text, None, detail)
    return Claim(text, bool(right), detail)


def _compare(rows, world: str, better: str, worse: str, key: str, higher: bool,
             min_seeds: int) -> Claim:
    what = {"coverage": "coverage", "average_entropy_nats": "average entropy"}[key]
    rel = "higher" if higher else "lower"
    text = (f"{WORLD_DISPLAY.get(world, world)}: {DISPLAY_NAMES[better]} has {rel} {what} than "
            f"{DISPLAY_NAMES[worse]}")
    return compare(_stat(rows, world, better), _stat(rows, world, worse), DISPLAY_NAMES[better],
                   DISPLAY_NAMES[worse], key, higher, text, min_seeds)


#: the issue's coverage ranking per world: each pair (lower, higher)
RANKINGS = {
    "small_house": (("frontier", "rrg-nbv"), ("rrg-nbv", "noscore-us"),
                    ("noscore-us", "segue-us")),
    "bookstore": (("frontier", "noscore-us"), ("rrg-nbv", "noscore-us"),
                  ("noscore-us", "segue-us")),
}
#: the range of h the paper's rows imply for every method [nats]
FEATURE_ENTROPY_RANGE = (0.3, 0.6)


def evaluate_claims(rows: Sequence[dict[str, Any]], worlds: Sequence[str],
                    min_seeds: int = MIN_SEEDS) -> list[Claim]:
    """The paper's and the issue's claims, per world (see the module doc)."""
    claims: list[Claim] = []
    for w in worlds:
        wd = WORLD_DISPLAY.get(w, w)
        for lo, hi in RANKINGS.get(w, ()):
            claims.append(_compare(rows, w, hi, lo, "coverage", True, min_seeds))
        for seg in ("segue-us", "segue-is"):
            for base in ("frontier", "rrg-nbv"):
                for key, higher in (("coverage", True), ("average_entropy_nats", False)):
                    c = _compare(rows, w, seg, base, key, higher, min_seeds)
                    if c.text not in {x.text for x in claims}:
                        claims.append(c)
        for seg, ns in (("segue-us", "noscore-us"), ("segue-is", "noscore-is")):
            for key, higher in (("coverage", True), ("average_entropy_nats", False)):
                c = _compare(rows, w, seg, ns, key, higher, min_seeds)
                if c.text not in {x.text for x in claims}:
                    claims.append(c)
        s = _stat(rows, w, "segue-us")
        text = f"{wd}: SeGuE US coverage at least {COVERAGE_TARGET} (the paper: {_paper_cov(w)})"
        if s.n == 0:
            claims.append(Claim(text, None, "no SeGuE US episodes", decided=False))
        else:
            cov, lo = s.mean["coverage"], min(s.values["coverage"])
            detail = f"mean {cov:.3f}, lowest episode {lo:.3f} (n = {s.n})"
            if s.n < min_seeds:
                claims.append(Claim(text, None, detail + f"; fewer than {min_seeds} seeds",
                                    decided=False))
            else:
                claims.append(Claim(text, bool(cov >= COVERAGE_TARGET), detail))
        lo_h, hi_h = FEATURE_ENTROPY_RANGE
        hs = {m: _stat(rows, w, m) for m in DISPLAY_NAMES}
        have = {m: st for m, st in hs.items() if st.n}
        text = f"{wd}: every method's feature cells average {lo_h}-{hi_h} nats (h)"
        if not have:
            claims.append(Claim(text, None, "no episodes", decided=False))
        else:
            parts = [f"{DISPLAY_NAMES[m]} {st.mean['feature_entropy_nats']:.2f}"
                     for m, st in have.items()]
            ok = all(lo_h <= st.mean["feature_entropy_nats"] <= hi_h for st in have.values())
            few = min(st.n for st in have.values()) < min_seeds or len(have) < len(hs)
            # one method with enough seeds outside the range decides it, whatever is missing
            out = [DISPLAY_NAMES[m] for m, st in have.items() if st.n >= min_seeds
                   and not lo_h <= st.mean["feature_entropy_nats"] <= hi_h]
            if out:
                claims.append(Claim(text, False, ", ".join(parts) + "; outside the range with "
                                    f"{min_seeds} or more seeds: " + ", ".join(out)))
            else:
                claims.append(Claim(text, bool(ok), ", ".join(parts)
                                    + ("; not every method with enough seeds" if few else ""),
                                    decided=not few))
    return claims


def _paper_cov(world: str) -> str:
    v = paper.paper_value("I", world, "segue-us").coverage
    return "–" if v is None else f"{v:.3f}"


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
    """The issue's speed targets, from the episodes' wall times, per machine where the rows
    name theirs (``machine``; rows without one count as the run's machine)."""
    notes = []
    default_machine = str(run_info.get("machine") or "unknown machine")
    workers = int(run_info.get("workers") or 1)
    by_machine: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("error") or r.get("wall_time_s") is None:
            continue
        by_machine.setdefault(str(r.get("machine") or default_machine), []).append(r)
    several = len(by_machine) > 1
    for name, mrows in sorted(by_machine.items(), key=lambda kv: -len(kv[1])):
        where = f" on {name}" if several else ""
        # Table I's SeGuE configurations (the sweeps' other sampler settings are not "a SeGuE
        # episode" of the target)
        t1 = [r for r in mrows if r["params"] == default_config(r["method"]).params_json
              and (r.get("overrides") or "{}") == "{}"]
        seg = [r for r in t1 if r["world"] == "small_house" and r["method"].startswith("segue")]
        if seg:
            walls = np.array([r["wall_time_s"] for r in seg])
            ok = walls.max() < EPISODE_WALL_TARGET_S
            notes.append(f"SeGuE episodes (Table I's settings) in the Small House{where}: wall "
                         f"time median {np.median(walls):.0f} s, max {walls.max():.0f} s over "
                         f"{len(walls)} episodes, {workers} at a time (target: under "
                         f"{EPISODE_WALL_TARGET_S:.0f} s): **{'met' if ok else 'not met'}**.")
        if t1:
            total = sum(r["wall_time_s"] for r in t1)
            line = (f"Table I episodes{where} ({len(t1)}): {total / 3600:.2f} h of episode wall "
                    f"time, about {total / max(workers, 1) / 3600:.2f} h on {workers} "
                    "worker(s)")
            configs: dict[tuple[str, str], list[float]] = {}
            for r in t1:
                configs.setdefault((r["world"], r["method"]), []).append(r["wall_time_s"])
            if len(configs) == 12:  # every method in both worlds: the whole table, 10 seeds
                est = sum(10 * float(np.mean(v)) for v in configs.values()) / max(workers, 1)
                ok = est < TABLE_I_WALL_TARGET_S
                line += (f"; Table I with 10 seeds, from these episodes' mean per configuration: "
                         f"about {est / 3600:.2f} h on {workers} worker(s) (target: under "
                         f"{TABLE_I_WALL_TARGET_S / 3600:.0f} h): "
                         f"**{'met' if ok else 'not met'}**")
            notes.append(line + ".")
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


def sanitize(text: str) -> str:
    """``text`` without this machine's paths: the checkout becomes ``.``, the home folder ``~``,
    other absolute paths their last two parts."""
    import re

    from segue.paths import REPO_DIR

    text = str(text).replace(str(REPO_DIR) + "/", "").replace(str(REPO_DIR), ".")
    home = os.path.expanduser("~")
    if home and home != "/":
        text = text.replace(home, "~")
    return re.sub(r"(?<![\w.~])/(?:[\w.+-]+/)+([\w.+-]+/)?([\w.+-]+)",
                  lambda m: ".../" + (m.group(1) or "") + m.group(2), text)


def seed_counts(rows: Sequence[dict[str, Any]], tables: Sequence[Table],
                worlds: Sequence[str]) -> list[str]:
    """Per table: how many seeds its configurations hold (lowest and highest)."""
    from segue.eval.experiments import table_worlds  # noqa: F401 (documentation)

    out = []
    for t in tables:
        ns = [aggregate(rows, w, r.config).n for w in worlds for r in t.rows]
        ns = [n for n in ns if n > 0]
        if ns:
            out.append(f"Table {t.table_id}: {min(ns)}-{max(ns)} episodes per configuration"
                       if min(ns) != max(ns) else
                       f"Table {t.table_id}: {ns[0]} episodes per configuration")
        else:
            out.append(f"Table {t.table_id}: no episodes")
    return out


#: the paper's statements, checked by the claims whose text contains the key
PAPER_CLAIMS = (
    ("SeGuE and No Score map the semantics better than frontier and RRG-NBV (higher coverage, "
     "lower average entropy; Table I)", ("than Frontier", "than RRG-NBV")),
    ("The semantic score helps: SeGuE has higher coverage and lower average entropy than No "
     "Score with the same sampler (Table I)", ("than No Score",)),
    ("SeGuE US reaches coverage 0.938 / 0.940 (Table I)", ("coverage at least",)),
    ("Feature cells end near 0.4 nats for every method (h from Tables I-III)",
     ("feature cells average",)),
)


def reproduction_section(claims: Sequence[Claim]) -> list[str]:
    """"What reproduces and what does not": the paper's statements with the verdicts and the
    evidence of the claims behind them."""
    lines = ["| the paper says | holds | not significant | does not hold | not decided | "
             "evidence |", "| --- | ---: | ---: | ---: | ---: | --- |"]
    for statement, keys in PAPER_CLAIMS:
        sel = [c for c in claims if any(k in c.text for k in keys)]
        if not sel:
            continue
        counts = {v: sum(c.verdict == v for c in sel)
                  for v in ("holds", "not significant", "does not hold", "not decided")}
        ev = "; ".join(f"{c.text.split(': ', 1)[0]} {c.text.split(': ', 1)[-1]}: {c.verdict} "
                       f"({c.detail})" for c in sel if c.verdict != "holds")
        if not ev:
            ev = "every check holds at p < 0.05"
        lines.append(f"| {statement} | {counts['holds']} | {counts['not significant']} | "
                     f"{counts['does not hold']} | {counts['not decided']} | {ev} |")
    return lines


def extras_section(rows: Sequence[dict[str, Any]], tables: Sequence[Table],
                   worlds: Sequence[str]) -> list[str]:
    """Each package choice against the paper's configuration: the difference in coverage,
    average entropy and path length, with Welch's p."""
    t = next((x for x in tables if x.table_id == "B"), None)
    if t is None:
        return []
    from segue.eval.experiments import EXTRAS

    why = {f"{t.rows[0].row_id}+{e.row_id}": e.why for e in EXTRAS}
    lines = ["| world | choice | Δ coverage | p | Δ avg. entropy [nats] | p | Δ path [m] | p | "
             "n | what it is for |", "| --- | --- |" + " ---: |" * 7 + " --- |"]
    for w in worlds:
        base = aggregate(rows, w, t.rows[0].config)
        for r in t.rows[1:]:
            s = aggregate(rows, w, r.config)
            if not s.n or not base.n:
                continue
            cells = []
            for key, d in (("coverage", 3), ("average_entropy_nats", 3), ("path_length_m", 1)):
                p = welch_p(s.values[key], base.values[key])
                cells += [f"{s.mean[key] - base.mean[key]:+.{d}f}",
                          f"{p:.2g}" if math.isfinite(p) else "–"]
            lines.append(f"| {WORLD_DISPLAY.get(w, w)} | {r.name} | " + " | ".join(cells)
                         + f" | {s.n} / {base.n} | {why.get(r.row_id, '')} |")
    return lines if len(lines) > 2 else []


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

    try:
        (base.resolve()).relative_to(REPO_DIR.resolve())
        doc = f"[evaluation.md]({os.path.relpath(REPO_DIR / 'docs' / 'evaluation.md', base)})"
    except ValueError:  # a report outside the checkout: no link with this machine's paths
        doc = "docs/evaluation.md"
    commit = str(run_info.get("commit", "unknown"))
    lines = [
        "# Evaluation results",
        "",
        f"Generated by `{sanitize(command)}` (see {doc}) on "
        f"{datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}, "  # noqa: UP017 (3.8)
        "results of commit "
        f"{commit}, {run_info.get('machine', machine())}. Do not edit by hand: rerun the "
        "command.",
        "",
    ]
    if commit.endswith("+changes") or commit == "unknown":
        lines += ["**Warning: these results come from a working tree with uncommitted changes "
                  f"(commit {commit}); they cannot be traced to a commit.**", ""]
    lines += [
        f"Reference: {paper.CITATION}. Our numbers are mean ± std over the episodes of each "
        "configuration (seeds x start poses); the paper's are single runs.",
        "",
        "Seeds: " + "; ".join(seed_counts(rows, tables, worlds))
        + f" (seeds used: {seeds or '–'}).",
        "",
        "Settings: worlds " + ", ".join(WORLD_DISPLAY.get(w, w) for w in worlds)
        + f"; budget {settings.get('max_sim_time_s', '?')} s of simulated "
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
        "## What reproduces and what does not",
        "",
    ]
    claims = evaluate_claims(rows, worlds, min_seeds)
    lines.append(f"A check **holds** only where the difference is in the claimed direction at "
                 f"Welch p < {ALPHA} (two-sided); at p >= {ALPHA} it is **not significant**; "
                 "**does not hold** means the opposite direction at p < 0.05 (or a threshold "
                 f"missed); with fewer than {min_seeds} seeds of either side it is **not "
                 "decided**. A configuration with std 0 over its seeds is named deterministic.")
    lines.append("")
    lines.extend(reproduction_section(claims))
    lines.append("")
    counts = {v: sum(c.verdict == v for c in claims)
              for v in ("holds", "not significant", "does not hold", "not decided")}
    lines.append(f"All {len(claims)} checks: " + ", ".join(f"{n} {v}" for v, n in
                                                             counts.items()) + ".")
    lines.append("")
    for c in claims:
        lines.append(f"- {c.text}: **{c.verdict}**; {c.detail}.")
    lines.append("")
    ex_lines = extras_section(rows, tables, worlds)
    if ex_lines:
        lines += ["## Beyond the paper", "",
                  "Each of the package's own choices alone on top of the paper's configuration "
                  "(SeGuE US, Table I's settings), measured the same way (Table B); Δ = choice "
                  "minus paper configuration, p = Welch.", ""] + ex_lines + [""]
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
    lines.append("Coverage C: share of the occupancy grid's known cells (free or occupied) that "
                 "hold a semantic feature. Average entropy E: mean over the known cells of the "
                 "prediction entropy H(softmax(g(x))) in nats, where a known cell without a "
                 "feature counts ln 150 = 5.01 (`segue.mapping.metrics`, as the paper). h: the "
                 "mean entropy of the cells that hold a feature, h = (E - (1 - C) ln 150) / C. "
                 "All are measured on the final maps of an episode: when the explorer ends it, "
                 "or when a budget does. Time to end is simulated time; wall time is the "
                 "episode's own, on one core.")
    lines.append("")
    path.write_text("\n".join(lines))
    return path
