"""Figures of an evaluation run (matplotlib, Agg backend, PNG).

* ``maps_<world>.png``: as the paper's Figs. 2 and 3, for frontier and SeGuE US (the first seed,
  first start pose): the occupancy grid with the trajectory, and the semantic class map in the
  ADE20K colours with a legend of the most frequent classes.
* ``curves_<world>.png``: coverage and average entropy against path length and against
  simulated time for every Table I method, mean ± std over the episodes (after an episode ends
  its final value is held, so every curve runs to the longest episode).
* ``sweeps.png``: coverage and average entropy against the sampler setting (Tables II and III),
  mean ± std, one line per world.

Figures read the per-episode artifacts written by :mod:`segue.eval.runner` (``runs/<slug>/``).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from segue.eval import paper
from segue.eval.experiments import (
    DISPLAY_NAMES,
    METHODS,
    WORLD_DISPLAY,
    Config,
    Table,
    default_config,
)
from segue.eval.tables import aggregate, rows_for

COLORS = {"frontier": "tab:gray", "rrg-nbv": "tab:brown", "noscore-us": "tab:cyan",
          "noscore-is": "tab:blue", "segue-us": "tab:red", "segue-is": "tab:orange"}
#: (axis key, label) of the curve figures
X_AXES = (("path_length_m", "path length [m]"), ("time_s", "simulated time [s]"))
Y_AXES = (("coverage", "coverage ↑"), ("average_entropy", "average entropy [nats] ↓"))


def _save(fig, path: str | Path) -> Path:
    """Lay out, write (PNG, 110 dpi, creating the folder) and close a figure."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def load_curves(out_dir: Path, row: dict[str, Any]) -> dict[str, np.ndarray] | None:
    p = out_dir / str(row.get("artifacts") or "") / "curves.npz"
    if not row.get("artifacts") or not p.is_file():
        return None
    with np.load(p) as z:
        return {k: z[k] for k in z.files}


def load_maps(out_dir: Path, row: dict[str, Any]
              ) -> tuple[dict[str, np.ndarray], np.ndarray] | None:
    """(maps dict, trajectory (T, 4)) of an episode, or None if its artifacts are missing."""
    folder = out_dir / str(row.get("artifacts") or "")
    if not row.get("artifacts") or not (folder / "maps.npz").is_file():
        return None
    with np.load(folder / "maps.npz") as z:
        maps = {k: z[k] for k in z.files}
    traj = np.load(folder / "trajectory.npy") if (folder / "trajectory.npy").is_file() \
        else np.zeros((0, 4), np.float32)
    return maps, traj


def resample(x: np.ndarray, y: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """``y(x)`` on ``grid`` (x non-decreasing); before x[0] the first value, after x[-1] the
    last (held)."""
    x = np.maximum.accumulate(np.asarray(x, np.float64))
    return np.interp(grid, x, np.asarray(y, np.float64))


def mean_curve(curves: Sequence[dict[str, np.ndarray]], xkey: str, ykey: str, n: int = 300):
    """(grid, mean, std) over episodes on a common x grid up to the longest episode."""
    curves = [c for c in curves if len(c.get(xkey, ())) > 0]
    if not curves:
        return None
    xmax = max(float(np.max(c[xkey])) for c in curves)
    grid = np.linspace(0.0, max(xmax, 1e-6), n)
    ys = np.stack([resample(c[xkey], c[ykey], grid) for c in curves])
    std = ys.std(axis=0, ddof=1) if len(ys) > 1 else np.zeros(n)
    return grid, ys.mean(axis=0), std


def _episode_row(rows, world: str, config: Config) -> dict[str, Any] | None:
    sel = [r for r in rows_for(rows, world, config) if not r.get("error") and r.get("artifacts")]
    if not sel:
        return None
    return min(sel, key=lambda r: (r["start_index"], r["seed"]))


def _occupancy_rgb(occ: np.ndarray) -> np.ndarray:
    img = np.full(occ.shape + (3,), 190, np.uint8)  # unknown: grey
    img[occ == 0] = 255
    img[occ >= 65] = 0
    return img


def _extent(geometry: np.ndarray) -> tuple[float, float, float, float]:
    w, h, res, x0, y0 = (float(v) for v in geometry)
    return (x0, x0 + w * res, y0, y0 + h * res)


def _known_limits(occ: np.ndarray, geometry: np.ndarray, margin_m: float = 0.5):
    """(x0, x1), (y0, y1) of the known cells plus a margin (the whole grid if none known)."""
    w, h, res, x0, y0 = (float(v) for v in geometry)
    ys, xs = np.nonzero(occ >= 0)
    if xs.size == 0:
        return (x0, x0 + w * res), (y0, y0 + h * res)
    return ((x0 + xs.min() * res - margin_m, x0 + (xs.max() + 1) * res + margin_m),
            (y0 + ys.min() * res - margin_m, y0 + (ys.max() + 1) * res + margin_m))


def map_figure(rows, out_dir: str | Path, world: str, path: str | Path,
               methods: Sequence[str] = METHODS, top_classes: int = 12) -> Path | None:
    """Occupancy + trajectory, class map and entropy map of each method (see the module
    doc)."""
    from matplotlib.patches import Patch

    from segue.perception import ade20k

    plt = _plt()
    out_dir = Path(out_dir)
    picked: list[tuple[str, dict[str, Any], dict[str, np.ndarray], np.ndarray]] = []
    for m in methods:
        row = _episode_row(rows, world, default_config(m))
        loaded = load_maps(out_dir, row) if row is not None else None
        if row is not None and loaded is not None:
            picked.append((m, row, *loaded))
    if not picked:
        return None
    fig, axes = plt.subplots(len(picked), 3, figsize=(19, 4.6 * len(picked)), squeeze=False)
    for i, (m, row, maps, traj) in enumerate(picked):
        occ, classes = maps["occupancy"], maps["classes"]
        ext = _extent(maps["geometry"])
        ax = axes[i, 0]
        ax.imshow(_occupancy_rgb(occ), origin="lower", extent=ext, interpolation="nearest")
        if len(traj):
            ax.plot(traj[:, 1], traj[:, 2], "-", color="tab:blue", lw=1.2, label="trajectory")
            ax.plot(traj[0, 1], traj[0, 2], "o", color="tab:green", ms=7, label="start")
            ax.plot(traj[-1, 1], traj[-1, 2], "s", color="tab:red", ms=6, label="end")
            ax.legend(loc="upper right", fontsize=8)
        ax.set_title(f"{DISPLAY_NAMES.get(m, m)}: occupancy and trajectory "
                     f"(seed {row['seed']}, {row['path_length_m']:.0f} m, "
                     f"{row['sim_time_s']:.0f} s)", fontsize=10)
        ax = axes[i, 1]
        rgb = ade20k.colorize(classes)
        none = classes < 0
        rgb[none] = _occupancy_rgb(occ)[none] // 4 * 3 + 64  # faded occupancy under the gaps
        ax.imshow(rgb, origin="lower", extent=ext, interpolation="nearest")
        ax.set_title(f"{DISPLAY_NAMES.get(m, m)}: semantic classes (coverage "
                     f"{row['coverage']:.3f}, average entropy "
                     f"{row['average_entropy_nats']:.2f} nats)", fontsize=10)
        counts = np.bincount(classes[classes >= 0].astype(np.int64), minlength=ade20k.NUM_CLASSES)
        top = [c for c in np.argsort(counts)[::-1][:top_classes] if counts[c] > 0]
        names, pal = ade20k.class_names(), ade20k.palette()
        ax.legend(handles=[Patch(color=pal[c] / 255.0, label=names[c]) for c in top],
                  loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=7, frameon=False)
        ax = axes[i, 2]
        ent = np.asarray(maps["entropy_nats"], np.float32).copy()
        ent[occ < 0] = np.nan  # unknown cells: not in the metrics
        im = ax.imshow(ent, origin="lower", extent=ext, interpolation="nearest",
                       cmap="viridis", vmin=0.0, vmax=math.log(150.0))
        h = row.get("feature_entropy_nats")
        ax.set_title(f"{DISPLAY_NAMES.get(m, m)}: entropy [nats] of known cells (ln 150 where "
                     "no feature" + (f"; h = {h:.2f}" if h is not None else "") + ")",
                     fontsize=10)
        fig.colorbar(im, ax=ax, fraction=0.04)
        xl, yl = _known_limits(occ, maps["geometry"])
        for a in axes[i]:
            a.set_xlim(*xl)
            a.set_ylim(*yl)
            a.set_xlabel("x [m]")
            a.set_ylabel("y [m]")
            a.set_aspect("equal")
    fig.suptitle(f"{WORLD_DISPLAY.get(world, world)}: the maps of every method (first seed)",
                 fontsize=12)
    return _save(fig, path)


def curves_figure(rows, out_dir: str | Path, world: str, table: Table, path: str | Path
                  ) -> Path | None:
    """Coverage and average entropy against path length and sim time (see the module doc)."""
    plt = _plt()
    out_dir = Path(out_dir)
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5), squeeze=False)
    drawn = 0
    for trow in table.rows:
        eps = [r for r in rows_for(rows, world, trow.config) if not r.get("error")]
        curves = [c for c in (load_curves(out_dir, r) for r in eps) if c is not None]
        if not curves:
            continue
        drawn += 1
        color = COLORS.get(trow.config.method)
        for j, (xk, _) in enumerate(X_AXES):
            for i, (yk, _) in enumerate(Y_AXES):
                mc = mean_curve(curves, xk, yk)
                if mc is None:
                    continue
                grid, mean, std = mc
                ax = axes[i, j]
                ax.plot(grid, mean, color=color, lw=1.6, label=f"{trow.name} (n={len(curves)})")
                if len(curves) > 1:
                    ax.fill_between(grid, mean - std, mean + std, color=color, alpha=0.15, lw=0)
                pv = paper.paper_value(table.table_id, world, trow.row_id)
                target = pv.coverage if yk == "coverage" else pv.average_entropy_nats
                if target is not None:  # the paper's final value of this method
                    ax.axhline(target, color=color, lw=1.0, ls=":", alpha=0.9)
    if not drawn:
        plt.close(fig)
        return None
    for j, (_, xl) in enumerate(X_AXES):
        for i, (_, yl) in enumerate(Y_AXES):
            ax = axes[i, j]
            ax.set_xlabel(xl)
            ax.set_ylabel(yl)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="lower right")
    fig.suptitle(f"{WORLD_DISPLAY.get(world, world)}: Table I methods, mean ± std over episodes "
                 "(final values held after an episode ends); dotted: the paper's final value",
                 fontsize=11)
    return _save(fig, path)


def sweeps_figure(rows, worlds: Sequence[str], tables: Sequence[Table], path: str | Path
                  ) -> Path | None:
    """Coverage and average entropy against the sampler setting (Tables II and III)."""
    sweeps = [t for t in tables if t.table_id in ("II", "III")]
    if not sweeps:
        return None
    plt = _plt()
    fig, axes = plt.subplots(len(sweeps), 2, figsize=(12, 4.2 * len(sweeps)), squeeze=False)
    drawn = 0
    markers = ["o", "s", "^", "D"]
    for i, t in enumerate(sweeps):
        methods = list(dict.fromkeys(r.config.method for r in t.rows))
        for k, (key, label) in enumerate((("coverage", "coverage ↑"),
                                          ("average_entropy_nats",
                                           "average entropy [nats] ↓"))):
            ax = axes[i, k]
            for wi, w in enumerate(worlds):
                for m in methods:
                    trows = [r for r in t.rows if r.config.method == m]
                    st = [aggregate(rows, w, r.config) for r in trows]
                    xs = np.arange(len(trows))
                    mean = np.array([s.mean[key] for s in st])
                    std = np.array([s.std[key] if math.isfinite(s.std[key]) else 0.0
                                    for s in st])
                    if not np.isfinite(mean).any():
                        continue
                    drawn += 1
                    ax.errorbar(xs, mean, yerr=std, marker=markers[wi % len(markers)],
                                capsize=3, color=COLORS.get(m),
                                alpha=1.0 if wi == 0 else 0.6,
                                linestyle="-" if wi == 0 else "--",
                                label=f"{DISPLAY_NAMES.get(m, m)}, {WORLD_DISPLAY.get(w, w)}")
                    ax.set_xticks(xs)  # labels separately: matplotlib 3.1 (Noetic)
                    ax.set_xticklabels([r.config.setting for r in trows], rotation=20,
                                       fontsize=8)
                    pv = [paper.paper_value(t.table_id, w, r.row_id) for r in trows]
                    pys = np.array([np.nan if (v.coverage if key == "coverage" else
                                               v.average_entropy_nats) is None else
                                    (v.coverage if key == "coverage" else v.average_entropy_nats)
                                    for v in pv], np.float64)
                    if np.isfinite(pys).any():
                        ax.plot(xs, pys, "x", ms=9, mew=2, color=COLORS.get(m),
                                label=f"{DISPLAY_NAMES.get(m, m)}, paper")
            ax.set_ylabel(label)
            ax.set_title(f"Table {t.table_id}: {t.title}", fontsize=10)
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
    if not drawn:
        plt.close(fig)
        return None
    return _save(fig, path)


def make_figures(rows, out_dir: str | Path, worlds: Sequence[str], tables: Sequence[Table],
                 fig_dir: str | Path) -> dict[str, Path]:
    """Every figure the rows allow; returns name -> path."""
    fig_dir = Path(fig_dir)
    out: dict[str, Path] = {}
    t1 = next((t for t in tables if t.table_id == "I"), None)
    for w in worlds:
        p = map_figure(rows, out_dir, w, fig_dir / f"maps_{w}.png")
        if p is not None:
            out[f"maps_{w}"] = p
        if t1 is not None:
            p = curves_figure(rows, out_dir, w, t1, fig_dir / f"curves_{w}.png")
            if p is not None:
                out[f"curves_{w}"] = p
    p = sweeps_figure(rows, worlds, tables, fig_dir / "sweeps.png")
    if p is not None:
        out["sweeps"] = p
    return out
