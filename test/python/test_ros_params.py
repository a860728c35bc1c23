"""The rosparam loader (segue.ros.params) and the shipped config/*.yaml files.

Every YAML file loads into its node's Config dataclass (a typo in a file fails here, not on the
robot); unknown names, at any depth, are errors that name them; lists become tuples.
"""
from pathlib import Path

import pytest
import yaml

from segue.config import ConfigError
from segue.core import ViewMaskConfig
from segue.ros.params import load_config
from segue.ros.semantic_mapper_node import SemanticMapperNodeConfig, build_extractor
from segue.ros.sim_node import SimNodeConfig

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "config"


def yaml_of(name: str) -> dict:
    return yaml.safe_load((CONFIG / name).read_text()) or {}


def test_nested_values_and_tuples():
    c = load_config(SimNodeConfig, {
        "world": "embedded", "step_s": 0.1, "wait_for_subscribers": ["a", "b/c"],
        "sim": {"lidar": {"num_beams": 8, "mount": [0, 0, 0.5, 0, 0, 0]},
                "start_pose": [1.0, 2.0, 0.5]},
        "navigation": {"planner": {"robot_radius_m": 0.3}},
    }, "/sim")
    assert c.step_s == 0.1 and c.wait_for_subscribers == ("a", "b/c")
    assert c.sim.lidar.num_beams == 8 and c.sim.lidar.mount == (0, 0, 0.5, 0, 0, 0)
    assert c.sim.start_pose == (1.0, 2.0, 0.5)
    assert c.navigation.planner.robot_radius_m == 0.3
    # untouched fields keep the dataclass defaults (the only defaults)
    assert c.sim.camera == SimNodeConfig().sim.camera
    assert load_config(SimNodeConfig, None) == SimNodeConfig()


@pytest.mark.parametrize("values, where", [
    ({"step": 0.1}, "step"),
    ({"sim": {"lidar": {"beams": 8}}}, "beams"),
    ({"navigation": {"planner": {"radius": 1}}}, "radius"),
])
def test_unknown_names_are_errors_naming_them(values, where):
    with pytest.raises(ConfigError, match=where) as err:
        load_config(SimNodeConfig, values, "/sim")
    assert "/sim" in str(err.value) and "valid" in str(err.value)


def test_bad_values_are_errors():
    with pytest.raises(ConfigError, match="step_s"):
        load_config(SimNodeConfig, {"step_s": 0.0})
    with pytest.raises(ConfigError, match="max_real_time_factor"):
        load_config(SimNodeConfig, {"max_real_time_factor": -1})
    with pytest.raises(ConfigError, match="extractor"):
        load_config(SemanticMapperNodeConfig, {"extractor": "clip"})
    with pytest.raises(ConfigError, match="namespace"):
        load_config(SimNodeConfig, "not a mapping", "/sim")


def test_shipped_yaml_files_load():
    sim = load_config(SimNodeConfig, yaml_of("sim.yaml"), "sim.yaml")
    assert "move_base/status" in sim.wait_for_subscribers
    mapper = load_config(SemanticMapperNodeConfig, yaml_of("semantic_mapper.yaml"),
                         "semantic_mapper.yaml")
    assert mapper == SemanticMapperNodeConfig()  # the file changes nothing
    extractor = build_extractor(mapper)  # the simulated extractor's params are valid
    assert extractor.head.num_classes == 150
    # view.yaml is the explorer's ViewSettings and the pose scorer's view parameters
    from segue.exploration.scores import ViewSettings

    v = yaml_of("view.yaml")
    settings = ViewSettings(**v)
    assert not settings.unknown_is_transparent and settings.seal_wall_gaps
    view = ViewMaskConfig(**{k: x for k, x in v.items() if k != "seal_wall_gaps"})
    assert view.max_range_m == 5.0 and 1.7 < view.hfov_rad < 1.8
    assert view.unknown_is_transparent == settings.unknown_is_transparent


def test_unused_extractor_params_are_still_checked():
    with pytest.raises(ConfigError, match="noise"):
        build_extractor(load_config(SemanticMapperNodeConfig,
                                    {"extractor": "simulated", "simulated": {"noise": 1.0}}))


def test_occupancy_mapper_yaml_repeats_the_core_defaults():
    # the C++ shell rejects unknown names at start (rostest); here: the mapping half of the file
    # equals segue.core.OccupancyMapperConfig's defaults, as its header says
    from segue.core import OccupancyMapperConfig

    values = yaml_of("occupancy_mapper.yaml")
    core = OccupancyMapperConfig()
    for name in ("backend", "resolution_m", "max_range_m", "obstacle_min_z_m", "prob_hit"):
        assert values[name] == getattr(core, name), name


# -- the explorer node's parameters ------------------------------------------------------------

def explorer_config(**values):
    from segue.ros.explorer_node import ExplorerNodeConfig

    return load_config(ExplorerNodeConfig, values, "/explorer")


def test_explorer_yaml_and_view_reach_the_strategy():
    from segue.exploration import make_strategy
    from segue.ros.explorer_node import ExplorerNodeConfig

    values = yaml_of("explorer.yaml")
    values["view"] = yaml_of("view.yaml")
    c = load_config(ExplorerNodeConfig, values, "explorer.yaml")
    for method in ("segue-us", "segue-is", "noscore-us", "noscore-is"):
        params = load_config(ExplorerNodeConfig, {**values, "method": method}).strategy_params()
        s = make_strategy(method, params)
        assert s.config.view.hfov_rad == pytest.approx(yaml_of("view.yaml")["hfov_rad"])
        assert s.config.view.max_range_m == 5.0
    # frontier and RRG-NBV have no camera view: ~view does not reach them
    assert "view" not in load_config(ExplorerNodeConfig, {**values, "method": "frontier"}
                                     ).strategy_params()
    assert c.scorer == "core"


def test_samples_set_each_strategys_sample_count():
    from segue.exploration import make_strategy

    for method, path in (("segue-us", ("uniform", "num_samples")),
                         ("noscore-is", ("importance", "samples_per_iteration")),
                         ("rrg-nbv", ("samples_per_step",))):
        s = make_strategy(method, explorer_config(method=method, samples=77).strategy_params())
        v = s.config
        for key in path:
            v = getattr(v, key)
        assert v == 77, method
    with pytest.raises(ConfigError, match="does not sample"):
        explorer_config(method="frontier", samples=10).strategy_params()


def test_gates_apply_the_packages_termination_gates_as_segue_episode_does():
    from segue.exploration import make_strategy
    from segue.exploration.segue_strategy import GATED_SEGUE

    for method in ("segue-us", "noscore-is"):
        paper = make_strategy(method, explorer_config(method=method).strategy_params()).config
        gated = make_strategy(method, explorer_config(method=method, gates=True).strategy_params())
        for name, value in GATED_SEGUE.items():
            assert getattr(gated.config, name) == value, (method, name)
            assert getattr(paper, name) != value, (method, name)  # off in the paper's setup
    # an explicit strategy parameter wins over the gate's value
    params = explorer_config(method="segue-us", gates=True,
                             strategies={"segue_us": {"min_visible_cells": 7}}).strategy_params()
    assert params["min_visible_cells"] == 7
    assert params["unobservable_after_visits"] == GATED_SEGUE["unobservable_after_visits"]
    with pytest.raises(ConfigError, match="gates: only SeGuE and No Score"):
        explorer_config(method="frontier", gates=True)


def test_strategy_params_and_their_errors():
    from segue.exploration import make_strategy

    c = explorer_config(method="segue-is", strategies={
        "segue_is": {"tau": 0.1, "view": {"max_range_m": 4.0}}}, view={"max_range_m": 6.0})
    s = make_strategy("segue-is", c.strategy_params())
    assert s.config.tau == 0.1
    assert s.config.view.max_range_m == 4.0  # the strategy's own entry wins over ~view
    with pytest.raises(ConfigError, match="unknown method"):
        explorer_config(strategies={"segue": {}}).strategy_params()
    with pytest.raises(ConfigError, match="tua"):
        make_strategy("segue-us", explorer_config(strategies={"segue_us": {"tua": 1}})
                      .strategy_params())
    with pytest.raises(ConfigError, match="service"):
        explorer_config(method="frontier", scorer="service")
    with pytest.raises(ConfigError, match="scorer"):
        explorer_config(scorer="gpu")


def test_recording_scorer_passes_scores_through_and_keeps_candidates(rng):
    import numpy as np

    from segue.exploration.scores import ViewSettings, core_scorer_factory
    from segue.grid import GridGeometry, OccupancyGrid
    from segue.ros.explorer_node import RecordingScorer

    g = GridGeometry(60, 40, 0.05)
    data = np.zeros(g.shape, np.int8)
    data[:, :2] = data[:, -2:] = data[:2] = data[-2:] = 100
    occ = OccupancyGrid(data, g)
    score = rng.uniform(size=g.shape).astype(np.float32)
    conv = np.zeros(g.shape, np.uint8)
    inner = core_scorer_factory(ViewSettings(), 5, 1)
    rec = RecordingScorer(inner, 5)
    poses = np.column_stack([rng.uniform(0.2, 2.8, 50), rng.uniform(0.2, 1.8, 50),
                             rng.uniform(-3, 3, 50)])
    a = rec.score(occ, score, conv, poses)
    b = inner.score(occ, score, conv, poses)
    np.testing.assert_array_equal(a.mean, b.mean)
    yaws = np.array([0.0, 1.0, 2.0])
    h = rec.score_headings(occ, score, conv, np.ascontiguousarray(poses[:4, :2]), yaws)
    cand, scores = rec.candidates()
    assert cand.shape == (50 + 12, 3) and scores.shape == (62,)
    np.testing.assert_array_equal(scores[:50], np.where(b.count >= 5, b.mean, 0.0))
    np.testing.assert_array_equal(cand[50:53, 2], yaws)
    np.testing.assert_array_equal(scores[50:], np.where(h.count >= 5, h.mean, 0.0).ravel())
    rec.clear()
    assert rec.candidates()[0].shape == (0, 3)
