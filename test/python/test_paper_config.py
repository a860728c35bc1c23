"""The paper's configuration: one camera model, one set of defaults, the paper's ending rule
(tau), and the bookkeeping of which rule ended an exploration."""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from explore_doubles import KinematicNavClient, ref_scorer_factory, room_grid

from segue.camera import ZED2I, CameraModel
from segue.exploration import Explorer, ExplorerConfig
from segue.exploration.navigation import GoalTrackerConfig
from segue.exploration.reachability import compute_reachable
from segue.exploration.sampling import sample_uniform
from segue.exploration.scores import ViewSettings
from segue.exploration.segue_strategy import GATED_SEGUE, SegueConfig
from segue.exploration.strategies import make_strategy
from segue.exploration.types import ENDING_RULES, Done, ExplorationInput, Goal, StrategyBase

REPO = Path(__file__).resolve().parents[2]
REACH = {"robot_radius_m": 0.15, "clearance_margin_m": 0.05}
VIEW = {"hfov_rad": float(np.deg2rad(90)), "max_range_m": 2.0}


def yaml_of(name):
    with open(REPO / "config" / name) as fh:
        return yaml.safe_load(fh) or {}


def strategy(name="segue-us", seed=0, **extra):
    params = {"view": VIEW, "reachability": REACH, "uniform": {"num_samples": 60}}
    params.update(extra)
    return make_strategy(name, params, seed=seed, scorer_factory=ref_scorer_factory)


def obs_of(score, occ, pose=(1.0, 1.0, 0.0), converged=None):
    conv = np.zeros(occ.geometry.shape, np.uint8) if converged is None else converged
    return ExplorationInput(occ, score.astype(np.float32), conv, score < 1.0, pose)


# -- the camera model --------------------------------------------------------------------------

def test_zed2i_is_the_one_camera_model():
    # 70 degrees vertical at 16:9 -> 2 atan(16/9 tan 35 deg) horizontal
    assert ZED2I.hfov_deg == pytest.approx(math.degrees(
        2 * math.atan(16 / 9 * math.tan(math.radians(35.0)))))
    assert 102.0 < ZED2I.hfov_deg < 103.0 and (ZED2I.width, ZED2I.height) == (640, 360)
    from segue.sim.sensors import CameraConfig

    cam = CameraConfig()
    assert cam.hfov_deg == ZED2I.hfov_deg and (cam.width, cam.height) == (640, 360)
    assert cam.pinhole().hfov_rad == pytest.approx(ZED2I.hfov_rad)
    # the vertical field of view of the simulated image is the datasheet's 70 degrees
    p = cam.pinhole()
    assert math.degrees(2 * math.atan2(p.height / 2, p.fy)) == pytest.approx(70.0, abs=1e-6)
    assert ViewSettings().hfov_rad == ZED2I.hfov_rad
    with pytest.raises(ValueError):
        CameraModel("bad", 640, 360, 190.0)


def test_view_yaml_is_view_settings():
    v = yaml_of("view.yaml")
    assert v == dataclasses.asdict(ViewSettings())


def test_ros_yaml_files_leave_the_defaults_alone():
    """sim.yaml no longer overrides navigation (the ROS sim plans with the same Jackal radius as
    segue.episode), and the view and termination agree between the pose scorer and SeGuE."""
    from segue.core import PoseScorerConfig
    from segue.episode import EpisodeConfig
    from segue.ros.params import load_config
    from segue.ros.sim_node import SimNodeConfig

    sim = load_config(SimNodeConfig, yaml_of("sim.yaml"), "sim.yaml")
    ep = EpisodeConfig()
    assert sim.navigation == ep.navigation
    assert sim.navigation.planner.robot_radius_m == pytest.approx(0.333)
    assert sim.sim == ep.sim
    assert sim.wait_for_frame_done == "semantic_mapper/frame_done"
    assert SegueConfig().min_visible_cells == PoseScorerConfig().min_visible_cells == 1


def test_episode_defaults_are_the_papers_setup():
    from segue.core import OccupancyMapperConfig
    from segue.episode import EpisodeConfig, effective_config, low_beam_occupancy_config

    ep = EpisodeConfig()
    assert ep.projection == "lidar"
    assert ep.occupancy == OccupancyMapperConfig() and ep.navigation_occupancy is None
    occ = ep.occupancy
    assert occ.max_range_m >= 30.0 and occ.clear_rays_above_band and math.isinf(occ.clear_max_z_m)
    # the paper's grid: a 3D LiDAR map projected onto the ground plane (voxel columns)
    assert occ.backend == "columns"
    assert low_beam_occupancy_config().clear_max_z_m == pytest.approx(0.45)
    eff = effective_config(ep, "segue-us")
    assert eff["occupancy/backend"] == "columns"
    assert eff["tau"] == 0.05 and eff["min_visible_cells"] == 1
    assert eff["unobservable_after_visits"] == 0 and eff["uniform/num_samples"] == 200
    assert (eff["importance/iterations"], eff["importance/samples_per_iteration"]) == (2, 50)
    assert eff["view/hfov_rad"] == pytest.approx(math.radians(eff["camera/hfov_deg"]))
    gated = effective_config(dataclasses.replace(ep, strategy_params=GATED_SEGUE), "segue-is")
    assert gated["min_visible_cells"] == 50 and gated["unobservable_after_visits"] == 2


def test_table_i_uses_200_samples_and_2_x_50():
    from segue.eval import experiments as ex

    rows = {r.config.method: r.config for r in ex.table_i().rows}
    assert rows["segue-us"].sampler_settings["num_samples"] == 200
    assert rows["noscore-us"].sampler_settings["num_samples"] == 200
    for m in ("segue-is", "noscore-is"):
        s = rows[m].sampler_settings
        assert (s["iterations"], s["samples_per_iteration"]) == (2, 50)
    assert rows["frontier"].params == {}


# -- ending rules ------------------------------------------------------------------------------

def test_done_rule_is_checked():
    assert Done("x").rule == "tau"
    with pytest.raises(ValueError, match="rule"):
        Done("x", rule="bored")
    assert set(ENDING_RULES) >= {"tau", "gate", "no_reachable_pose", "navigation_failures",
                                 "budget"}


def test_tau_decides_and_the_gate_is_a_named_rule():
    occ = room_grid(6.0, 4.0, 0.1)
    low = np.full(occ.geometry.shape, 0.04, np.float32)
    d = strategy().next_goal(obs_of(low, occ))
    assert isinstance(d, Done) and d.rule == "tau" and "tau" in d.reason
    # four uncertain cells in a converged map: the paper's configuration drives there ...
    few = low.copy()
    conv = np.ones(occ.geometry.shape, np.uint8)
    conv[20:22, 30:32] = 0
    few[20:22, 30:32] = 1.0
    g = strategy().next_goal(obs_of(few, occ, converged=conv))
    assert isinstance(g, Goal) and g.score > 0.9
    # ... the visible-cells gate stops, and says it was the gate, not tau
    d = strategy(min_visible_cells=10).next_goal(obs_of(few, occ, converged=conv))
    assert isinstance(d, Done) and d.rule == "gate"
    assert d.info["max_ungated_score"] > 0.9 and d.info["max_score"] == 0.0
    # with the gate on but nothing above tau anyway, the rule is still tau
    d = strategy(min_visible_cells=10).next_goal(obs_of(low, occ))
    assert d.rule == "tau"


def test_a_score_of_exactly_tau_goes_on():
    occ = room_grid(6.0, 4.0, 0.1)
    tau = 0.0625  # exact in float32 and float64
    at = np.full(occ.geometry.shape, tau, np.float32)
    g = strategy(tau=tau).next_goal(obs_of(at, occ))
    assert isinstance(g, Goal) and g.score == tau
    below = np.full(occ.geometry.shape, np.float32(0.0624), np.float32)
    assert strategy(tau=tau).next_goal(obs_of(below, occ)).rule == "tau"


def test_equal_scores_go_to_the_first_sampled_pose():
    """Tie-break: among poses of equal (maximum) score the first one sampled wins (numpy's
    argmax), so the choice depends on the seed only."""
    occ = room_grid(6.0, 4.0, 0.1)
    flat = np.ones(occ.geometry.shape, np.float32)  # every pose sees only 1.0 cells
    s = strategy(seed=3)
    g = s.next_goal(obs_of(flat, occ))
    assert g.score == 1.0
    reach = compute_reachable(occ, (1.0, 1.0), s.config.reachability)
    first = sample_uniform(reach, 60, np.random.default_rng(3), 50.0).poses[0]
    assert (g.pose.x, g.pose.y, g.pose.yaw) == pytest.approx(tuple(first))


def test_no_reachable_pose_is_its_own_rule():
    occ = room_grid(6.0, 4.0, 0.1)
    occ.data[:] = 100  # nothing free
    d = strategy().next_goal(obs_of(np.ones(occ.geometry.shape, np.float32), occ))
    assert isinstance(d, Done) and d.rule == "no_reachable_pose"


class _Script(StrategyBase):
    name = "script"

    def __init__(self, answers):
        self.answers = list(answers)

    def next_goal(self, obs):
        return self.answers.pop(0)


def _run(explorer, nav, t_end=60.0, dt=0.1):
    occ = room_grid(4.0, 4.0, 0.1)
    t = 0.0
    while t < t_end and not explorer.finished:
        explorer.step(ExplorationInput(occ, None, None, None, tuple(nav.pose), t))
        nav.advance(dt)
        t += dt


def test_the_explorer_records_the_ending_rule():
    from segue.navigation import Pose2D

    nav = KinematicNavClient((0.5, 0.5, 0.0))
    ex = Explorer(_Script([Goal(Pose2D(1.0, 1.0, 0.0), 0.5), Done("tau", rule="tau")]), nav)
    ex.start()
    _run(ex, nav)
    assert ex.finished and ex.ending_rule == "tau"
    occ = room_grid(4.0, 4.0, 0.1)
    nav = KinematicNavClient((0.5, 0.5, 0.0), occupancy=occ)
    wall = [Goal(Pose2D(0.0, float(k), 0.0), 0.5) for k in range(3)]
    ex = Explorer(_Script(wall), nav, ExplorerConfig(
        navigation=GoalTrackerConfig(max_consecutive_failures=3)))
    ex.start()
    _run(ex, nav)
    assert ex.state.value == "failed" and ex.ending_rule == "navigation_failures"
    ex = Explorer(_Script([]), KinematicNavClient())
    ex.start()
    ex.stop("time", rule="budget")
    assert ex.ending_rule == "budget"


def test_feature_cell_entropy_decomposition():
    from segue.episode import feature_cell_entropy

    # the paper's Small House frontier row (shared/paper/README.md): C 0.303, E 3.619 -> h 0.418
    assert feature_cell_entropy(0.303, 3.619) == pytest.approx(0.418, abs=5e-4)
    assert feature_cell_entropy(1.0, 0.4) == pytest.approx(0.4)
    assert math.isnan(feature_cell_entropy(0.0, 5.0))


def test_a_budget_ends_an_episode_by_the_budget_rule():
    from segue.episode import EpisodeConfig, episode_summary, run_episode

    r = run_episode("embedded", "segue-us", EpisodeConfig(max_sim_time_s=3.0), seed=0)
    assert r.ending_rule == "budget" and not r.terminated_by_explorer
    d = episode_summary("embedded", r, 1.0)
    assert d["ending_rule"] == "budget" and "feature_cell_entropy" in d


def test_service_scorer_keeps_the_unobservable_guard():
    """With ``scorer: service`` the nodelet scores with the semantic mapper's converged mask;
    the explorer takes the guard's extra converged cells out of its answer, so that service and
    core scoring agree."""
    from types import SimpleNamespace

    from segue.exploration.scores import CoreScorer
    from segue.ros.explorer_node import ServiceScorer

    occ = room_grid(6.0, 4.0, 0.1)
    rng = np.random.default_rng(1)
    score = rng.uniform(0.1, 1.0, occ.geometry.shape).astype(np.float32)
    base = np.zeros(occ.geometry.shape, np.uint8)
    guard = base.copy()
    guard[10:30, 20:45] = 1  # the cells the guard declared unobservable
    view = ViewSettings(max_range_m=3.0)
    core = CoreScorer(view, 1)
    poses = np.array([[1.0, 1.0, 0.0], [3.0, 2.0, 1.0], [5.0, 3.0, np.pi], [1.5, 3.0, -0.5]])

    def nodelet(pose_msgs):  # the pose_scorer nodelet: its own (semantic mapper's) grids
        p = np.array([[m.x, m.y, m.theta] for m in pose_msgs])
        r = core.score(occ, score, base, p)
        return SimpleNamespace(scores=r.mean, visible_counts=r.count, score_sums=r.total)

    s = ServiceScorer("score_poses", view)
    s._proxy = nodelet
    s.base_converged = base
    got = s.score(occ, score, guard, poses)
    want = core.score(occ, score, guard, poses)
    assert np.array_equal(np.asarray(got.count), np.asarray(want.count))
    assert np.allclose(got.total, want.total, rtol=1e-5, atol=1e-4)
    assert np.allclose(got.mean, np.nan_to_num(want.mean), rtol=1e-5, atol=1e-5)
    unguarded = np.asarray(core.score(occ, score, base, poses).count)
    assert (np.asarray(got.count) < unguarded).any()  # the guard did take cells out
    # without guard cells the service's answer passes unchanged
    same = s.score(occ, score, base, poses)
    assert np.array_equal(np.asarray(same.count), np.asarray(core.score(occ, score, base,
                                                                       poses).count))
