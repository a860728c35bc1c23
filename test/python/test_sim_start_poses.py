"""Documented start poses of the shared worlds, and the fallback search's demand for open space."""
import numpy as np
import pytest
import yaml

from segue.sim.embedded import SPAWN_POSE, embedded_world
from segue.sim.robot import CollisionModel, RobotConfig
from segue.sim.simulator import SimConfig, Simulator, find_free_pose
from segue.sim.world import START_POSES_PATH, default_start_pose, load_world

WORLDS = ("small_house", "bookstore")
LIDAR_MIN_RANGE_M = 0.4


@pytest.fixture(scope="module")
def shared(shared_worlds):
    return {n: load_world(shared_worlds / n / f"{n}.world") for n in WORLDS}


def test_table_lists_the_shared_worlds():
    table = yaml.safe_load(START_POSES_PATH.read_text())
    assert set(WORLDS) <= set(table)
    for name in WORLDS:
        assert default_start_pose(name) == tuple(float(v) for v in table[name]["pose"])
    assert default_start_pose("no_such_world") is None


@pytest.mark.parametrize("name", WORLDS)
def test_start_pose_is_in_open_space(shared, name):
    world = shared[name]
    assert world.spawn_pose == default_start_pose(name)
    col = CollisionModel(world, RobotConfig())
    x, y, yaw = world.spawn_pose
    clearance = col.clearance_m(x, y)
    documented = yaml.safe_load(START_POSES_PATH.read_text())[name]["clearance_m"]
    assert clearance == pytest.approx(documented, abs=0.05)
    # turns on the spot without touching anything, and its first scan sees all around it
    assert clearance > RobotConfig().circumscribed_radius_m + LIDAR_MIN_RANGE_M + 0.2
    assert not any(col.collides(x, y, a) for a in np.linspace(-np.pi, np.pi, 24))
    # inside the building: obstacles in every direction within 20 m
    for a in np.linspace(-np.pi, np.pi, 16, endpoint=False):
        d = np.arange(0.1, 20.0, 0.05)
        px, py = x + d * np.cos(a), y + d * np.sin(a)
        assert min(col.clearance_m(u, v) for u, v in zip(px, py)) < 0.05, a


def test_simulator_starts_there(shared):
    sim = Simulator(shared["small_house"], SimConfig(enable_camera=False, enable_lidar=False))
    assert sim.robot_pose == pytest.approx(default_start_pose("small_house"))
    override = SimConfig(start_pose=(1.5, 2.5, 1.0), enable_camera=False, enable_lidar=False)
    assert Simulator(shared["small_house"], override).robot_pose == pytest.approx((1.5, 2.5, 1.0))


def test_fallback_search_demands_real_clearance():
    world = embedded_world()
    col = CollisionModel(world, RobotConfig())
    near = (-3.5, 3.45)  # inside the living-room sofa
    for need in (0.5, 1.0):
        x, y, yaw = find_free_pose(col, near, min_clearance_m=need)
        assert col.clearance_m(x, y) >= need
        assert not col.collides(x, y, yaw)
    # never less than the footprint's circumscribed radius, whatever is asked
    x, y, _ = find_free_pose(col, near, min_clearance_m=0.0)
    assert col.clearance_m(x, y) >= col.radius
    with pytest.raises(ValueError, match="clearance"):
        find_free_pose(col, near, min_clearance_m=50.0, max_radius_m=1.0)
    assert world.spawn_pose == SPAWN_POSE
