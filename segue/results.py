"""An exploration's result files, written one way for the explorer node and the evaluation.

ROS-free. The explorer node (``segue.ros.explorer_node``) calls :func:`write_run_results` when
exploration ends, or when the node is shut down before (SIGINT, SIGTERM, a required node's
death); the figure comes from the same helpers as the evaluation's (``segue.eval.figures``:
occupancy colours, extent, the known-cells frame, the PNG writer), so the two never drift apart.

Files, in one folder:

* ``trajectory.csv``: ``time_s,x_m,y_m,yaw_rad`` per row.
* ``trajectory.png``: the occupancy grid (free white, occupied black, unknown grey) framed on its
  known cells, the trajectory, its start and end, and the goals.
* ``exploration.json``: the summary the caller gives (NaN/Inf become null: strict JSON).
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from segue.grid import OccupancyGrid

if TYPE_CHECKING:  # numpy.typing needs numpy >= 1.20 at runtime; annotations only
    import numpy.typing as npt

TRAJECTORY_CSV = "trajectory.csv"
TRAJECTORY_PNG = "trajectory.png"
SUMMARY_JSON = "exploration.json"
TRAJECTORY_HEADER = "time_s,x_m,y_m,yaw_rad"


def json_safe(v: Any) -> Any:
    """A JSON-safe copy of ``v``: numpy scalars become Python numbers, NaN/Inf become None,
    tuples become lists, keys become strings."""
    if isinstance(v, dict):
        return {str(k): json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_safe(x) for x in v]
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def write_json(path: str | Path, data: Any) -> Path:
    """``data`` as indented strict JSON, written to a temporary file and moved over ``path``
    (a crash while writing never leaves half a file)."""
    import os

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(json_safe(data), indent=2) + "\n")
    os.replace(tmp, path)
    return path


def trajectory_array(trajectory: npt.ArrayLike) -> np.ndarray:
    """float64 (T, 4): time_s, x_m, y_m, yaw_rad."""
    return np.asarray(trajectory, dtype=np.float64).reshape(-1, 4)


def write_trajectory_csv(path: str | Path, trajectory: npt.ArrayLike) -> Path:
    path = Path(path)
    np.savetxt(path, trajectory_array(trajectory), delimiter=",", header=TRAJECTORY_HEADER,
               comments="", fmt="%.4f")
    return path


def read_trajectory_csv(path: str | Path) -> np.ndarray:
    """The (T, 4) array of a file written by :func:`write_trajectory_csv`."""
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).reshape(-1, 4)


def _geometry_row(occupancy: OccupancyGrid) -> np.ndarray:
    g = occupancy.geometry
    return np.array([g.width, g.height, g.resolution_m, g.origin_x_m, g.origin_y_m])


def draw_trajectory(ax: Any, occupancy: OccupancyGrid | None, trajectory: npt.ArrayLike,
                    goals: Sequence[Sequence[float]] = (), margin_m: float = 0.5) -> None:
    """The occupancy grid framed on its known cells, the trajectory (start, end) and the goals
    ((x, y, ...) rows) on a matplotlib axis."""
    from segue.eval.figures import _extent, _known_limits, _occupancy_rgb

    traj = trajectory_array(trajectory)
    if occupancy is not None and occupancy.geometry.size:
        occ = np.asarray(occupancy.data)
        geom = _geometry_row(occupancy)
        ax.imshow(_occupancy_rgb(occ), origin="lower", extent=_extent(geom),
                  interpolation="nearest")
        xl, yl = _known_limits(occ, geom, margin_m)
        ax.set_xlim(*xl)
        ax.set_ylim(*yl)
    if len(traj):
        ax.plot(traj[:, 1], traj[:, 2], "-", color="tab:blue", lw=1.2, label="trajectory")
        ax.plot(traj[0, 1], traj[0, 2], "o", color="tab:green", ms=7, label="start")
        ax.plot(traj[-1, 1], traj[-1, 2], "s", color="tab:red", ms=6, label="end")
    g = np.asarray(goals, dtype=np.float64)
    if g.size:
        g = g.reshape(len(goals), -1)
        ax.plot(g[:, 0], g[:, 1], "x", color="tab:purple", label="goals")
    if len(traj) or g.size:
        ax.legend(loc="upper right", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def trajectory_figure(path: str | Path, occupancy: OccupancyGrid | None,
                      trajectory: npt.ArrayLike,
                      goals: Sequence[Sequence[float]] = (), title: str = "") -> Path:
    """``trajectory.png``: see :func:`draw_trajectory`."""
    from segue.eval.figures import _plt, _save

    fig, ax = _plt().subplots(figsize=(8, 6))
    draw_trajectory(ax, occupancy, trajectory, goals)
    if title:
        ax.set_title(title, fontsize=10)
    return _save(fig, path)


def write_run_results(directory: str | Path, summary: dict[str, Any],
                      trajectory: npt.ArrayLike,
                      occupancy: OccupancyGrid | None = None,
                      goals: Sequence[Sequence[float]] = (), title: str = "",
                      figure: bool = True) -> list[Path]:
    """Write ``trajectory.csv``, ``trajectory.png`` (unless ``figure`` is false, or it fails:
    then the reason goes into the summary as ``figure_error``) and ``exploration.json`` into
    ``directory`` (made if missing); the summary last, so its presence means the run is
    complete. Returns the files written."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    files = [write_trajectory_csv(d / TRAJECTORY_CSV, trajectory)]
    summary = dict(summary)
    if figure:
        try:
            files.append(trajectory_figure(d / TRAJECTORY_PNG, occupancy, trajectory, goals,
                                           title))
        except Exception as exc:  # a figure must never cost the run its summary
            summary["figure_error"] = repr(exc)
    files.append(write_json(d / SUMMARY_JSON, summary))
    return files
