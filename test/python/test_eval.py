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
    # the sweeps have the paper's No Score columns
    assert {r.config.method for r in tabs[1].rows} == {"segue-us", "noscore-us"}
    assert {r.config.method for r in tabs[2].rows} == {"segue-is", "noscore-is"}
    poses = {"small_house": [(-6.67, -1.03, 0.0)], "bookstore": [(0.0, 0.0, 0.0), (1.0, 2.0, 0.5)]}
    specs = ex.plan(tabs, fake_worlds(), [0, 1, 2, 3, 4], poses)
    keys = [s.key for s in specs]
    assert len(keys) == len(set(keys))
    # Small House: Table I and both sweeps, each config once (Table I's US / IS rows are sweep
    # rows); the Bookstore only runs Table I (the paper swept in the Small House only)
    configs = {r.config for t in tabs for r in t.rows}
    assert len(specs) == 5 * (len(configs) + 2 * 6)
    t1_us = tabs[0].rows[4].config
    assert t1_us == ex.default_config("segue-us") and t1_us in {r.config for r in tabs[1].rows}
    assert tabs[0].rows[5].config in {r.config for r in tabs[2].rows}
    assert tabs[2].rows[0].config.slug == "is2x50"
    assert ex.Config("frontier").slug == "default"
    # every method of a world starts from the same pose
    sh = {s.start_pose for s in specs if s.world.name == "small_house"}
    assert sh == {(-6.67, -1.03, 0.0)}
    # seeds per table: 10 for Table I, 5 for the sweeps
    per = ex.plan(tabs, fake_worlds()[:1], {t: list(range(n)) for t, n in
                                            ex.DEFAULT_SEEDS.items()}, poses)
    frontier = [s for s in per if s.config.method == "frontier"]
    sweep_only = [s for s in per if s.config == ex.uniform_config("segue-us", 10)]
    assert len(frontier) == 10 and len(sweep_only) == 5
    assert ex.DEFAULT_SEEDS["I"] >= 10 and min(ex.DEFAULT_SEEDS.values()) >= 5


def test_extras_are_episode_overrides_beside_the_paper_configuration():
    from segue.episode import EpisodeConfig

    tb = ex.make_tables(["B"])[0]
    assert tb.rows[0].config == ex.default_config("segue-us")  # the paper's configuration
    ids = [r.row_id for r in tb.rows[1:]]
    assert ids == ["segue-us+gate", "segue-us+distance-weighted", "segue-us+checkpoint",
                   "segue-us+low-beam"]
    world = ex.WorldSpec("embedded")
    cfgs = {r.row_id: ex.Settings().episode_config(ex.EpisodeSpec(world, r.config, 0, 0,
                                                                  (0.0, 0.0, 0.0)))
            for r in tb.rows}
    assert cfgs["segue-us+distance-weighted"].semantic.fusion == "distance_weighted"
    assert cfgs["segue-us+low-beam"].occupancy.clear_max_z_m == 0.45
    assert cfgs["segue-us+checkpoint"].semantic.convergence_test == "checkpoint"
    assert cfgs["segue-us+gate"].strategy_params["min_visible_cells"] == 50
    assert cfgs["segue-us+gate"].strategy_params["uniform"] == \
        ex.default_config("segue-us").params["uniform"]
    # the paper's row keeps its key; extras have their own
    keys = {ex.EpisodeSpec(world, r.config, 0, 0, (0.0, 0.0, 0.0)).key for r in tb.rows}
    assert len(keys) == len(tb.rows)
    assert "episode=" not in ex.EpisodeSpec(world, tb.rows[0].config, 0, 0, (0, 0, 0)).key
    with pytest.raises(ex.ConfigError, match="no such field"):
        ex.apply_overrides(EpisodeConfig(), {"semantic": {"fusoin": "mean"}})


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
                "goals_sent": 10, "goals_reached": 9, "goals_failed": 1,
                "machine": "a test machine", "artifacts": "", "error": error})
    if error:
        row.update({"coverage": None, "average_entropy_nats": None, "termination": "error"})
    return row


#: (coverage, entropy, path) per method: SeGuE best, No Score second
GOOD = {"frontier": (0.70, 4.4, 40.0), "rrg-nbv": (0.75, 4.5, 30.0),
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
    assert cells[2] == "0.938" and cells[4] == "0.673"  # the paper's numbers beside ours
    hs = [(e - (1 - c) * LN150) / c for c, e in zip(covs, [3.9 - 0.004 * (s - 2)
                                                            for s in range(5)])]
    assert cells[5] == f"{np.mean(hs):.3f} ± {np.std(hs, ddof=1):.3f}"  # h, ours
    assert cells[6] == f"{(0.673 - (1 - 0.938) * LN150) / 0.938:.3f}" == "0.386"  # the paper's
    assert cells[7].startswith("92.0 ± ")  # path length
    assert cells[9] == "5/5" and cells[12] == "5"
    fr = [c.strip() for c in next(x for x in lines if x.startswith("| Frontier |")).split("|")]
    assert fr[-2] == "5 (+1 failed)"
    rrg = [c.strip() for c in next(x for x in lines if x.startswith("| RRG-NBV |")).split("|")]
    assert rrg[10] == "5/6"  # one of six episodes hit the budget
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


def test_claims_hold_only_when_significant():
    claims = report.evaluate_claims(fake_table_rows(), ["small_house", "bookstore"])
    by = {c.text: c for c in claims}
    # GOOD's h are 4.4-ish nats, far outside 0.3-0.6: that check fails, every other one holds
    hcheck = [c for c in claims if "feature cells average" in c.text]
    assert len(hcheck) == 2 and all(c.verdict == "does not hold" for c in hcheck)
    rest = [c for c in claims if c not in hcheck]
    assert all(c.verdict == "holds" for c in rest), [c for c in rest if c.verdict != "holds"]
    assert "Small House: No Score US has higher coverage than RRG-NBV" in by  # the ranking
    assert "Bookstore: SeGuE US has higher coverage than No Score US" in by
    # fewer than 5 seeds: nothing is decided
    few = report.evaluate_claims(fake_table_rows(seeds=range(3)), ["small_house"])
    assert all(c.verdict == "not decided" for c in few)
    # the h check with a method missing: not decided while every method there is in range, but
    # decided ("does not hold") by one method with 5 seeds outside it
    some = [r for r in fake_table_rows() if r["method"] in ("segue-us", "noscore-us")]
    for r in some:
        r["feature_entropy_nats"] = 0.45
    h = next(c for c in report.evaluate_claims(some, ["small_house"])
             if "feature cells average" in c.text)
    assert h.verdict == "not decided" and "not every method" in h.detail
    for r in some:
        if r["method"] == "noscore-us":
            r["feature_entropy_nats"] = 1.1
    h = next(c for c in report.evaluate_claims(some, ["small_house"])
             if "feature cells average" in c.text)
    assert h.verdict == "does not hold" and h.detail.endswith("seeds: No Score US")
    # SeGuE US under the coverage target, No Score IS with lower entropy than SeGuE IS, and No
    # Score US's entropy within the spread of SeGuE US's: not significant, not "holds"
    bad = dict(GOOD, **{"segue-us": (0.92, 3.9, 90.0), "noscore-is": (0.89, 3.5, 65.0),
                        "noscore-us": (0.90, 3.901, 70.0)})
    claims = {c.text: c for c in report.evaluate_claims(fake_table_rows(values=bad),
                                                        ["small_house"])}
    assert claims["Small House: SeGuE US coverage at least 0.93 (the paper: 0.938)"].holds is False
    assert claims["Small House: SeGuE IS has lower average entropy than No Score IS"].verdict \
        == "does not hold"
    c = claims["Small House: SeGuE US has lower average entropy than No Score US"]
    assert c.verdict == "not significant" and "Welch p = " in c.detail
    assert claims["Small House: SeGuE US has higher coverage than Frontier"].holds is True
    # missing methods cannot be decided
    only = [r for r in fake_table_rows() if r["method"] == "segue-us"]
    assert all(c.verdict == "not decided" for c in report.evaluate_claims(only, ["bookstore"])
               if "Frontier" in c.text)


def test_a_deterministic_baseline_is_named_as_such():
    rows = [r for r in fake_table_rows() if r["method"] != "frontier"]
    rows += [fake_row("small_house", ex.default_config("frontier"), s, 0.80, 4.4) for s in range(5)]
    c = next(c for c in report.evaluate_claims(rows, ["small_house"])
             if c.text == "Small House: SeGuE US has higher coverage than Frontier")
    assert "Frontier is deterministic here (std 0 over 5 seeds)" in c.detail
    assert c.verdict == "holds"  # Welch's test works with one side without spread


def test_cost_notes_call_out_twice_the_path():
    notes = report.cost_notes(fake_table_rows(), ["small_house"])
    us = next(n for n in notes if n.startswith("Small House, SeGuE US"))
    assert "2.19x the path (**at least twice as far**)" in us  # 92 m against frontier's 42 m
    assert "Every episode was ended by its explorer" in notes[-1]
    rows = fake_table_rows() + [fake_row("small_house", ex.default_config("frontier"), 9, 0.5,
                                         4.5, explorer=False)]
    assert any("Small House Frontier: 1" in n for n in report.cost_notes(rows, ["small_house"]))


def test_paper_numbers_and_the_decomposition():
    known = paper.known_values()
    # Table I: 6 methods x 2 worlds; Tables II and III: 6 settings x 2 columns, Small House
    assert len(known) == 12 + 12 + 12
    sh = paper.paper_value("I", "small_house", "frontier")
    assert (sh.coverage, sh.average_entropy_nats) == (0.303, 3.619)
    # h = (E - (1 - C) ln 150) / C, as ../shared/paper/README.md works it out
    assert round(sh.feature_entropy_nats, 3) == 0.418
    assert round(paper.paper_value("I", "bookstore", "rrg-nbv").feature_entropy_nats, 3) == 0.722
    assert round(paper.paper_value("II", "small_house", "noscore-us:200").feature_entropy_nats,
                 3) == 0.365
    assert paper.feature_entropy(0.0, LN150) is None and paper.feature_entropy(None, 1.0) is None
    assert paper.feature_entropy(1.0, 0.4) == pytest.approx(0.4)
    assert paper.feature_entropy(0.5, 0.5 * LN150 + 0.5 * 0.3) == pytest.approx(0.3)
    # the paper's Table I rows are its 200-sample US row and its 2 x 50 IS row
    assert paper.TABLE_II[200][:2] == paper.TABLE_I["segue-us"][0]
    assert paper.TABLE_II[200][2:] == paper.TABLE_I["noscore-us"][0]
    assert paper.TABLE_III[(2, 50)][:2] == paper.TABLE_I["segue-is"][0]
    assert paper.TABLE_III[(2, 50)][2:] == paper.TABLE_I["noscore-is"][0]
    assert paper.paper_value("II", "bookstore", "segue-us:200").coverage is None
    assert paper.fmt(None) == paper.NOT_AVAILABLE


@pytest.fixture(scope="module")
def paper_tex():
    import os

    from segue.paths import shared_dir

    path = shared_dir() / "paper" / "segue_paper.tex"
    if not path.is_file():
        msg = f"the paper's LaTeX source not found at {path} (set SEGUE_SHARED_DIR)"
        if os.environ.get("SEGUE_REQUIRE_SHARED") == "1":
            pytest.fail(msg + "; SEGUE_REQUIRE_SHARED=1 makes this a failure")
        pytest.skip(msg)
    return path.read_text()


def test_paper_numbers_match_the_papers_latex(paper_tex):
    t1 = paper.parse_tex_table(paper_tex, "tab:simulation_results")
    assert len(t1) == 6
    for method, cells in zip(ex.METHODS, t1):
        (c1, e1), (c2, e2) = paper.TABLE_I[method]
        assert [float(x) for x in cells[1:5]] == [c1, e1, c2, e2], method
    t2 = paper.parse_tex_table(paper_tex, "tab:sweep_us")
    assert {int(r[0]): tuple(float(x) for x in r[1:5]) for r in t2} == paper.TABLE_II
    t3 = paper.parse_tex_table(paper_tex, "tab:sweep_is")
    assert {(int(r[0]), int(r[1])): tuple(float(x) for x in r[2:6]) for r in t3} == \
        paper.TABLE_III
    assert "0.735" in paper_tex and "1.753" in paper_tex  # the real-world run
    assert paper.REAL_WORLD == {"coverage": 0.735, "average_entropy_nats": 1.753}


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
    assert "## What reproduces and what does not" in md and "| the paper says |" in md
    assert "(-6.67, -1.03, 0.00)" in md and "![sweeps](s.png)" in md
    assert "Table I episodes (60)" in md
    assert "**does not hold**" not in md or "**holds**" in md


def test_speed_notes_per_machine_and_the_ten_seed_estimate():
    """Wall times of rows merged from two machines are reported per machine; a machine with
    every Table I configuration also gets the 10-seed estimate, from its mean per configuration
    (so 5 or 10 seeds give the same estimate)."""
    def row(world, method, wall, machine, seed=0):
        return {"world": world, "method": method, "params": ex.default_config(method).params_json,
                "overrides": "{}", "wall_time_s": wall, "machine": machine, "error": "",
                "seed": seed}

    rows = [row(w, m, 100.0 if m.startswith("segue") else 10.0, "fast", s)
            for w in ("small_house", "bookstore") for m in ex.METHODS for s in range(5)]
    rows += [row("small_house", "segue-us", 900.0, "slow", s) for s in range(3)]
    rows.append(dict(row("small_house", "segue-us", 1e6, "fast"), error="boom"))  # left out
    notes = report.speed_notes(rows, {"workers": 2})
    fast = [n for n in notes if "on fast" in n]
    slow = [n for n in notes if "on slow" in n]
    assert len(fast) == 2 and len(slow) == 2, notes
    assert "median 100 s" in fast[0] and "**met**" in fast[0] and "10 episodes" in fast[0]
    assert "median 900 s" in slow[0] and "**not met**" in slow[0]
    # 4 SeGuE configurations at 100 s, 8 others at 10 s, 10 seeds each, on 2 workers: 2400 s
    assert "Table I episodes on fast (60)" in fast[1] and "about 0.67 h on 2 worker(s) (target" \
        in fast[1] and fast[1].endswith("**met**.")
    assert "10 seeds" not in slow[1]  # one configuration only: no estimate
    # rows of one machine: no machine named
    one = report.speed_notes([r for r in rows if r["machine"] == "fast"], {"workers": 2})
    assert not any(" on fast" in n for n in one) and "Table I episodes (60)" in one[1]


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
    # h: the decomposition gives the mean entropy of the two known feature cells
    h = (entropy_of([5.0] + [0.0] * 149) + entropy_of([0.0, 3.0] + [0.0] * 148)) / 2
    assert row["feature_entropy_nats"] == pytest.approx(h, rel=1e-4)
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


def test_results_export_and_rebuild_without_rerunning(tmp_path, capsys):
    """Committed per-episode results (no machine paths) rebuild the tables and the report."""
    from segue.paths import REPO_DIR

    rows = fake_table_rows(worlds=("embedded",))
    rows[0] = dict(rows[0], error=f"Traceback: {REPO_DIR}/segue/x.py line 3 in /home/me/a.py")
    info = {"settings": ex.Settings().to_json(), "commit": "abc1234", "workers": 2,
            "command": f"python3 -m segue.eval --out {REPO_DIR}/out/eval"}
    folder = runner.export_results(rows, info, tmp_path / "results")
    text = "".join(p.read_text() for p in folder.iterdir())
    assert str(REPO_DIR) not in text and "/home/me" not in text
    back = runner.ResultStore(folder).load()
    assert sorted(r["key"] for r in back) == sorted(r["key"] for r in rows)
    rep = tmp_path / "results.md"
    assert main(["--worlds", "embedded", "--tables", "I", "--from-results", str(folder),
                 "--out", str(tmp_path / "nothing"), "--report", str(rep),
                 "--no-progress"]) == 0
    md = rep.read_text()
    assert "| SeGuE US |" in md and "abc1234" in md and str(REPO_DIR) not in md
    assert "Table I: 4-5 episodes per configuration" in md  # one error row
    assert "| SeGuE US |" in capsys.readouterr().out


def test_dask_cluster_gives_the_local_pools_episodes(tmp_path):
    """--scheduler: a LocalCluster with two workers runs the same episodes as the local pool."""
    distributed = pytest.importorskip("distributed", reason="python3-distributed not installed")
    world = ex.resolve_world("embedded")
    poses = {"embedded": ex.start_poses(world, world.load())}
    specs = ex.plan(ex.make_tables(["I"], methods=["frontier", "segue-us"]), [world], [0],
                    poses)
    settings = ex.Settings(max_sim_time_s=3.0, start_poses={"embedded": poses["embedded"]})
    local = runner.run_episodes(specs, settings, tmp_path / "local", workers=1, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = runner.run_episodes(specs, settings, tmp_path / "dask", progress=False,
                                     scheduler=cluster.scheduler_address)
    assert len(local) == len(remote) == 2
    same = [k for k in runner.ROW_FIELDS if k not in ("wall_time_s", "planning_time_s",
                                                      "planning_ms_median", "planning_ms_max")]
    by = {r["key"]: r for r in remote}
    for r in local:
        assert not r["error"] and not by[r["key"]]["error"], by[r["key"]]["error"]
        assert {k: r.get(k) for k in same} == {k: by[r["key"]].get(k) for k in same}
        assert (tmp_path / "dask" / r["artifacts"] / "maps.npz").is_file()
    assert runner.read_csv_rows(tmp_path / "dask" / "episodes.csv")[0]["key"] in by
