"""The evaluation command: experiment plan, result files and resume, tables, claims, the metric
path, and the CLI on a tiny run (embedded world, one method, seconds of simulated time)."""
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from metric_doubles import entropy_of, one_hot_head

from segue.eval import experiments as ex
from segue.eval import paper, report, runner, tables
from segue.eval.__main__ import main

LN150 = math.log(150)


# ---------------------------------------------------------------------------------------------
# Experiments
# ---------------------------------------------------------------------------------------------

def fake_worlds():
    return [ex.WorldSpec("small_house", "/nowhere/small_house.world"),
            ex.WorldSpec("bookstore", "/nowhere/bookstore.world")]


def test_paper_sweeps_and_shared_episodes_are_planned_once():
    assert ex.US_SWEEP == (10, 50, 100, 200, 500, 1000)
    assert ex.IS_SWEEP == ((2, 50), (5, 20), (10, 10), (10, 20), (10, 50), (10, 100))
    tabs = ex.make_tables()
    assert [t.table_id for t in tabs] == ["I", "II", "III"]
    assert [r.config.method for r in tabs[0].rows] == list(ex.METHODS)
    poses = {"small_house": [(-6.67, -1.03, 0.0)], "bookstore": [(0.0, 0.0, 0.0), (1.0, 2.0, 0.5)]}
    specs = ex.plan(tabs, fake_worlds(), [0, 1, 2, 3, 4], poses)
    keys = [s.key for s in specs]
    assert len(keys) == len(set(keys))
    # per world, seed and pose: 6 methods + 6 US + 6 IS, less Table I's SeGuE US (200 samples)
    # and SeGuE IS (2 x 50), which are Table II's and Table III's default rows
    assert len(specs) == 16 * 5 * (1 + 2)
    t1_us = tabs[0].rows[4].config
    assert t1_us == ex.uniform_config("segue-us", 200) == ex.default_config("segue-us")
    assert tabs[0].rows[5].config == ex.importance_config("segue-is", 2, 50)
    assert t1_us.slug == "us200" and tabs[2].rows[0].config.slug == "is2x50"
    assert ex.Config("frontier").slug == "default"
    # every method of a world starts from the same pose
    sh = {s.start_pose for s in specs if s.world.name == "small_house"}
    assert sh == {(-6.67, -1.03, 0.0)}


def test_every_planned_config_is_a_valid_strategy():
    from segue.exploration.strategies import make_strategy

    for t in ex.make_tables(sweep_noscore=True):
        for r in t.rows:
            make_strategy(r.config.method, r.config.params, seed=0)  # unknown keys would raise


def test_settings_build_the_episode_config():
    from segue.episode import EpisodeConfig

    spec = ex.EpisodeSpec(ex.WorldSpec("embedded"), ex.uniform_config("segue-us", 50), 3, 0,
                          (1.0, 2.0, 0.5))
    cfg = ex.Settings(max_sim_time_s=60.0, max_path_length_m=30.0,
                      projection="lidar").episode_config(spec)
    assert cfg.max_sim_time_s == 60.0 and cfg.max_path_length_m == 30.0
    assert cfg.projection == "lidar" and cfg.extractor == EpisodeConfig().extractor
    assert cfg.sim.start_pose == (1.0, 2.0, 0.5)
    assert cfg.strategy_params == {"uniform": {"num_samples": 50}}


def test_start_poses_default_explicit_and_drawn():
    from segue.sim.robot import CollisionModel
    from segue.sim.simulator import SimConfig

    spec = ex.resolve_world("embedded")
    world = spec.load()
    assert ex.start_poses(spec, world) == [tuple(world.spawn_pose)]
    assert ex.start_poses(spec, world, 1, [(0.5, 0.5, 1.0)]) == [(0.5, 0.5, 1.0)]
    poses = ex.start_poses(spec, world, 4, seed=7)
    assert poses[0] == tuple(world.spawn_pose) and len(set(poses)) == 4
    assert poses == ex.start_poses(spec, world, 4, seed=7)  # seeded
    assert poses != ex.start_poses(spec, world, 4, seed=8)
    col = CollisionModel(world, SimConfig().robot)
    for x, y, yaw in poses:
        assert not col.collides(x, y, yaw) and col.clearance_m(x, y) >= 0.5


def test_worlds_by_name_or_path(shared_worlds):
    sh = ex.resolve_world("small_house")
    assert Path(sh.path) == shared_worlds / "small_house" / "small_house.world"
    p = ex.resolve_world(str(shared_worlds / "bookstore" / "bookstore.world"), ["/tmp"])
    assert p.name == "bookstore" and p.model_paths == (str(Path("/tmp").resolve()),)
    with pytest.raises(ex.ConfigError, match="unknown world"):
        ex.resolve_world("atlantis")


# ---------------------------------------------------------------------------------------------
# Fake rows
# ---------------------------------------------------------------------------------------------

def fake_row(world, config, seed, coverage, entropy, path=50.0, sim=300.0, explorer=True,
             error=""):
    spec = ex.EpisodeSpec(ex.WorldSpec(world, f"/nowhere/{world}.world"), config, seed, 0,
                          (0.0, 0.0, 0.0))
    row = runner.spec_fields(spec, ex.Settings())
    row.update({"coverage": coverage, "average_entropy_nats": entropy, "known_cells": 1000,
                "feature_cells": int(1000 * coverage), "path_length_m": path,
                "sim_time_s": sim, "wall_time_s": 100.0 + seed, "planning_time_s": 1.5,
                "planning_calls": 30, "planning_ms_median": 20.0, "planning_ms_max": 40.0,
                "termination": "no pose reaches tau" if explorer else "budget",
                "terminated_by_explorer": explorer, "explorer_state": "done",
                "goals_sent": 10, "goals_reached": 9, "goals_failed": 1, "artifacts": "",
                "error": error})
    if error:
        row.update({"coverage": None, "average_entropy_nats": None, "termination": "error"})
    return row


#: (coverage, entropy, path) per method: SeGuE best, No Score second
GOOD = {"frontier": (0.80, 4.4, 40.0), "rrg-nbv": (0.75, 4.5, 30.0),
        "noscore-us": (0.90, 4.2, 70.0), "noscore-is": (0.89, 4.25, 65.0),
        "segue-us": (0.95, 3.9, 90.0), "segue-is": (0.94, 3.95, 60.0)}


def fake_table_rows(worlds=("small_house", "bookstore"), seeds=range(5), values=GOOD):
    rows = []
    for w in worlds:
        for m, (c, e, p) in values.items():
            for s in seeds:
                jitter = 0.004 * (s - 2)
                rows.append(fake_row(w, ex.default_config(m), s, c + jitter, e - jitter, p + s))
    return rows


# ---------------------------------------------------------------------------------------------
# Result files and resume
# ---------------------------------------------------------------------------------------------

def test_result_store_streams_csv_json_and_survives_a_torn_line(tmp_path):
    store = runner.ResultStore(tmp_path)
    rows = fake_table_rows(worlds=("small_house",), seeds=range(2))
    rows.append(fake_row("bookstore", ex.Config("frontier"), 9, 0, 0, error="Traceback: boom"))
    for r in rows:
        store.add(r)
    with open(tmp_path / "episodes.jsonl", "a") as f:
        f.write('{"key": "half a li')  # interrupted mid-write
    again = runner.ResultStore(tmp_path)
    loaded = again.load()
    assert len(loaded) == len(rows)
    assert again.done_keys() == {r["key"] for r in rows[:-1]}  # the error row is not done
    js = json.loads((tmp_path / "episodes.json").read_text())
    assert sorted(r["key"] for r in js) == sorted(r["key"] for r in rows)
    csv_rows = runner.read_csv_rows(tmp_path / "episodes.csv")
    assert list(csv_rows[0]) == list(runner.ROW_FIELDS)
    by_key = {r["key"]: r for r in csv_rows}
    for r in rows:
        c = by_key[r["key"]]
        for k in runner.ROW_FIELDS:
            want = r.get(k)
            if isinstance(want, float) and not isinstance(want, bool):
                assert c[k] == pytest.approx(want), k
            else:
                assert c[k] == want, k


def test_run_episodes_resume_reruns_only_unfinished(tmp_path, monkeypatch):
    world = ex.WorldSpec("small_house", "/nowhere/small_house.world")
    specs = [ex.EpisodeSpec(world, ex.Config(m), 0, 0, (0.0, 0.0, 0.0))
             for m in ("frontier", "rrg-nbv", "segue-us")]
    calls = []
    tries = {"rrg-nbv": 0}

    def fake_run_spec(spec, settings, out_dir):
        calls.append(spec.key)
        if spec.config.method == "rrg-nbv":
            tries["rrg-nbv"] += 1
        if spec.config.method == "rrg-nbv" and tries["rrg-nbv"] == 1:
            return runner.error_row(spec, settings, "first try fails")
        return fake_row(world.name, spec.config, spec.seed, 0.9, 4.0)

    monkeypatch.setattr(runner, "run_spec", fake_run_spec)
    settings = ex.Settings()
    rows = runner.run_episodes(specs, settings, tmp_path, workers=0, progress=False)
    assert len(calls) == 3 and sum(bool(r["error"]) for r in rows) == 1
    calls.clear()
    rows = runner.run_episodes(specs, settings, tmp_path, workers=0, resume=True, progress=False)
    assert calls == [specs[1].key]  # only the failed one ran again
    assert len(rows) == 3 and not any(r["error"] for r in rows)
    calls.clear()
    runner.run_episodes(specs[:1], settings, tmp_path, workers=0, progress=False)  # no resume
    assert calls == [specs[0].key]
    assert len(runner.ResultStore(tmp_path).load()) == 1  # a fresh run starts new files


# ---------------------------------------------------------------------------------------------
# Tables and claims
# ---------------------------------------------------------------------------------------------

def test_tables_mean_std_paper_column_and_best_in_bold():
    rows = fake_table_rows()
    rows.append(fake_row("small_house", ex.default_config("frontier"), 7, 0, 0, error="boom"))
    rows.append(fake_row("small_house", ex.default_config("rrg-nbv"), 7, 0.7, 4.6, explorer=False))
    st = tables.aggregate(rows, "small_house", ex.default_config("segue-us"))
    covs = [0.95 + 0.004 * (s - 2) for s in range(5)]
    assert st.n == 5 and st.mean["coverage"] == pytest.approx(np.mean(covs))
    assert st.std["coverage"] == pytest.approx(np.std(covs, ddof=1))
    assert st.seeds == [0, 1, 2, 3, 4]
    lines = tables.world_table(ex.make_tables(["I"])[0], "small_house", rows)
    seg = next(line for line in lines if line.startswith("| SeGuE US |"))
    cells = [c.strip() for c in seg.split("|")[1:-1]]
    assert cells[1] == f"**{np.mean(covs):.3f} ± {np.std(covs, ddof=1):.3f}**"
    assert cells[2] == "0.938"  # the paper's number beside ours
    assert cells[4] == "n/a"
    assert cells[5].startswith("92.0 ± ")  # path length
    assert cells[7] == "5/5" and cells[10] == "5"
    fr = [c.strip() for c in next(x for x in lines if x.startswith("| Frontier |")).split("|")]
    assert fr[-2] == "5 (+1 failed)"
    rrg = [c.strip() for c in next(x for x in lines if x.startswith("| RRG-NBV |")).split("|")]
    assert rrg[8] == "5/6"  # one of six episodes hit the budget
    md = tables.markdown_tables(ex.make_tables(["I"]), ["small_house", "bookstore"], rows)
    assert "**Small House**" in md and "**Bookstore**" in md and "0.940" in md
    assert tables.fmt_mean_std(0.5, math.nan, 3) == "0.500"
    assert tables.fmt_mean_std(math.nan, math.nan, 3) == "–"


def test_summary_files(tmp_path):
    rows = fake_table_rows()
    cs, js = tables.write_summary(ex.make_tables(["I"]), ["small_house", "bookstore"], rows,
                                  tmp_path)
    recs = json.loads(js.read_text())
    assert len(recs) == 12
    rec = next(r for r in recs if r["world"] == "bookstore" and r["row"] == "segue-us")
    assert rec["paper_coverage"] == 0.940 and rec["n"] == 5
    assert rec["coverage_mean"] == pytest.approx(0.95)
    assert cs.read_text().count("\n") == 13


def test_claims_hold_fail_or_stay_undecided():
    claims = report.evaluate_claims(fake_table_rows(), ["small_house", "bookstore"])
    assert len(claims) == 2 * (8 + 2 + 1)
    assert all(c.holds is True for c in claims), [c for c in claims if not c.holds]
    # fewer than 5 seeds: nothing is decided
    few = report.evaluate_claims(fake_table_rows(seeds=range(3)), ["small_house"])
    assert all(c.holds is None for c in few)
    # SeGuE US under the coverage target, No Score IS with lower entropy than SeGuE IS
    bad = dict(GOOD, **{"segue-us": (0.92, 3.9, 90.0), "noscore-is": (0.89, 3.5, 65.0)})
    claims = {c.text: c for c in report.evaluate_claims(fake_table_rows(values=bad),
                                                        ["small_house"])}
    assert claims["Small House: SeGuE US coverage at least 0.93 (the paper: 0.938)"].holds is False
    assert claims["Small House: SeGuE IS has lower average entropy than No Score IS"].holds \
        is False
    assert claims["Small House: SeGuE US has higher coverage than Frontier"].holds is True
    # missing methods cannot be decided
    only = [r for r in fake_table_rows() if r["method"] == "segue-us"]
    assert all(c.holds is None for c in report.evaluate_claims(only, ["bookstore"])
               if "Frontier" in c.text)


def test_cost_notes_call_out_twice_the_path():
    notes = report.cost_notes(fake_table_rows(), ["small_house"])
    us = next(n for n in notes if n.startswith("Small House, SeGuE US"))
    assert "2.19x the path (**at least twice as far**)" in us  # 92 m against frontier's 42 m
    assert "Every episode was ended by its explorer" in notes[-1]
    rows = fake_table_rows() + [fake_row("small_house", ex.default_config("frontier"), 9, 0.5,
                                         4.5, explorer=False)]
    assert any("Small House Frontier: 1" in n for n in report.cost_notes(rows, ["small_house"]))


def test_paper_numbers_are_only_the_known_ones():
    known = paper.known_values()
    assert {k: v.coverage for k, v in known.items()} == {
        ("I", "small_house", "segue-us"): 0.938, ("I", "bookstore", "segue-us"): 0.940}
    assert all(v.average_entropy_nats is None for v in known.values())
    assert paper.paper_value("I", "small_house", "frontier").coverage is None
    assert paper.fmt(None) == paper.NOT_AVAILABLE == "n/a (not available offline)"


def test_report_and_sweep_figure_from_fake_rows(tmp_path):
    from segue.eval import figures

    tabs = ex.make_tables()
    rows = fake_table_rows()
    t1 = {r.config for r in tabs[0].rows}
    for t in tabs[1:]:
        for r in t.rows:
            if r.config not in t1:  # Table I's SeGuE rows are the sweeps' default rows
                rows += [fake_row("small_house", r.config, s, 0.9, 4.0) for s in range(2)]
    fig = figures.sweeps_figure(rows, ["small_house", "bookstore"], tabs, tmp_path / "s.png")
    assert fig is not None and fig.stat().st_size > 10_000
    info = {"settings": ex.Settings(start_poses={"small_house": [[-6.67, -1.03, 0.0]]}).to_json(),
            "workers": 2, "elapsed_s": 3600.0, "episodes_run": 10}
    md = report.write_report(tmp_path / "results.md", rows, tabs, ["small_house", "bookstore"],
                             {"sweeps": fig}, info, "python3 -m segue.eval").read_text()
    assert "## What this shows, and what it does not" in md
    assert "(-6.67, -1.03, 0.00)" in md and "![sweeps](s.png)" in md
    assert "Table I episodes (60)" in md
    assert "**does not hold**" not in md or "**holds**" in md


# ---------------------------------------------------------------------------------------------
# The metric path of the evaluation on a hand-computed map
# ---------------------------------------------------------------------------------------------



def test_eval_rows_use_the_papers_metrics_on_a_hand_computed_map(tmp_path):
    from segue.grid import GridGeometry, OccupancyGrid
    from segue.mapping import SemanticMap
    from segue.mapping.io import load_class_png

    geo = GridGeometry(4, 3, 1.0)
    occ = np.full((3, 4), -1, np.int8)
    occ[0, :3] = [0, 0, 100]
    occ[1, 0] = 0
    occ[1, 3] = 100
    grid = OccupancyGrid(occ, geo)  # 5 known cells
    smap = SemanticMap(geo, one_hot_head())
    pts = np.array([[0.5, 0.5, 0], [2.5, 0.5, 0], [1.5, 1.5, 0], [3.5, 2.5, 0]])
    smap.integrate(pts, np.array([[5, 0], [0, 3], [1, 1], [2, 2]], np.float32))
    result = SimpleNamespace(
        semantic_map=smap, occupancy=grid, path_length_m=12.5, sim_time_s=99.0,
        timings_s={"total": 7.0}, planning_times_s=np.array([0.01, 0.03, 0.02]),
        termination="no pose reaches tau", terminated_by_explorer=True, explorer_state="done",
        goals_sent=3, goals_reached=2, goals_failed=1,
        curves={k: np.array([0.0, 1.0]) for k in ("time_s", "path_length_m", "coverage",
                                                  "average_entropy")},
        trajectory=np.array([[0.05 * i, 0.1 * i, 0.0, 0.0] for i in range(40)]))
    spec = ex.EpisodeSpec(ex.WorldSpec("embedded"), ex.Config("frontier"), 0, 0, (0.0, 0.0, 0.0))
    row = runner.row_from_result(spec, ex.Settings(), result)
    # known cells with a feature: (0,0) and (2,0) of 5; the unknown cells' features do not count
    assert row["coverage"] == pytest.approx(2 / 5)
    want = (entropy_of([5.0] + [0.0] * 149) + entropy_of([0.0, 3.0] + [0.0] * 148)
            + 3 * LN150) / 5
    assert row["average_entropy_nats"] == pytest.approx(want, rel=1e-4)
    assert row["known_cells"] == 5 and row["feature_cells"] == 2
    assert row["planning_calls"] == 3 and row["planning_ms_median"] == pytest.approx(20.0)
    assert row["planning_time_s"] == pytest.approx(0.06)
    runner.save_artifacts(result, tmp_path)
    assert np.array_equal(load_class_png(tmp_path / "classes.png"), smap.class_map())
    with np.load(tmp_path / "maps.npz") as z:
        assert np.array_equal(z["occupancy"], occ)
    traj = np.load(tmp_path / "trajectory.npy")
    assert np.allclose(np.diff(traj[:-1, 0]), 0.25, atol=1e-6)
    assert traj[-1, 0] == pytest.approx(1.95)


# ---------------------------------------------------------------------------------------------
# The command on a tiny run
# ---------------------------------------------------------------------------------------------

def test_cli_tiny_run_writes_rows_tables_figures_and_resumes(tmp_path, capsys):
    out, rep = tmp_path / "out", tmp_path / "docs" / "results.md"
    base = ["--worlds", "embedded", "--tables", "I", "--methods", "segue-us", "--seeds", "0",
            "--out", str(out), "--report", str(rep), "--no-progress"]
    args = base + ["--max-sim-time", "4"]
    assert main(args + ["--workers", "1"]) == 0  # through the process pool
    rows = runner.read_csv_rows(out / "episodes.csv")
    assert len(rows) == 1
    r = rows[0]
    assert r["method"] == "segue-us" and r["world"] == "embedded" and r["num_samples"] == 200
    assert r["error"] == "" and r["termination"] == "simulated time budget of 4 s reached"
    assert r["terminated_by_explorer"] is False and r["sim_time_s"] == pytest.approx(4.0)
    assert 0 < r["coverage"] <= 1 and 0 < r["average_entropy_nats"] <= LN150 + 1e-6
    assert r["wall_time_s"] > 0 and r["path_length_m"] >= 0
    assert (r["start_x_m"], r["start_y_m"]) == (-1.5, 1.5)  # the embedded world's spawn pose
    with np.load(out / r["artifacts"] / "curves.npz") as z:
        assert z["coverage"][-1] == pytest.approx(r["coverage"])
    md = rep.read_text()
    assert "### Table I" in md and "**Embedded apartment**" in md and "| SeGuE US |" in md
    assert "not decided" in md
    assert (rep.parent / "results" / "maps_embedded.png").is_file()
    assert (rep.parent / "results" / "curves_embedded.png").is_file()
    assert "| SeGuE US |" in capsys.readouterr().out
    info = json.loads((out / "run.json").read_text())
    assert info["episodes_run"] == 1 and info["settings"]["max_sim_time_s"] == 4.0
    # resume: nothing left to run, same rows; other settings are refused
    assert main(args + ["--workers", "0", "--resume"]) == 0
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 1
    assert main(base + ["--max-sim-time", "5", "--resume"]) == 2
    assert "other settings" in capsys.readouterr().err
    assert main(args + ["--report-only"]) == 0
