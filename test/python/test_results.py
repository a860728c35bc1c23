"""segue.results: the one writer of an exploration's result files (explorer node, evaluation)."""
import json

import numpy as np

from segue import results
from segue.grid import GridGeometry, OccupancyGrid


def test_run_results_round_trip(tmp_path):
    data = np.full((30, 40), -1, np.int8)
    data[5:25, 5:35] = 0
    data[5, 5:35] = 100
    occ = OccupancyGrid(data, GridGeometry(40, 30, 0.05, -1.0, -0.5))
    traj = [(0.0, 0.0, 0.0, 0.0), (0.5, 0.2, 0.1, 0.3), (1.0, 0.4, 0.2, 0.6)]
    summary = {"coverage": float("nan"), "n": np.int64(3)}
    files = results.write_run_results(tmp_path / "run", summary, traj, occ, goals=[(0.4, 0.2)],
                                      title="t")
    assert [f.name for f in files] == ["trajectory.csv", "trajectory.png", "exploration.json"]
    np.testing.assert_allclose(results.read_trajectory_csv(files[0]), np.array(traj), atol=1e-4)
    summary = json.loads(files[2].read_text())
    assert summary == {"coverage": None, "n": 3}  # strict JSON: NaN is null
    assert files[1].stat().st_size > 1000 and not list(tmp_path.glob("run/*.tmp"))


def test_a_failing_figure_never_costs_the_summary(tmp_path, monkeypatch):
    def broken(*a, **k):
        raise RuntimeError("no display")

    monkeypatch.setattr(results, "trajectory_figure", broken)
    files = results.write_run_results(tmp_path, {"state": "done"}, [], None)
    assert [f.name for f in files] == ["trajectory.csv", "exploration.json"]
    assert "no display" in json.loads(files[-1].read_text())["figure_error"]
    assert results.read_trajectory_csv(files[0]).shape == (0, 4)
