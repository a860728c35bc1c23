"""segue.eval.contacts: still runs in contact, the necessary condition for a navigation stall."""
import numpy as np
import pytest

from segue.eval.contacts import ContactCheckConfig, still_runs
from segue.grid import FREE, OCCUPIED, GridGeometry, OccupancyGrid
from segue.navigation import GoalState, Pose2D
from segue.sim.navigation_server import NavigationConfig, NavigationServer
from segue.sim.robot import DiffDriveRobot, RobotConfig
from segue.testing.collision import PointObstacles


def test_still_runs_are_found_and_tested_for_contact():
    t = np.arange(0, 10, 0.25)
    x = np.where(t < 3, t * 0.1, 0.3)  # still from 3 s to 5 s
    x = np.where(t >= 5, 0.3 + (t - 5) * 0.1, x)
    x = np.where(t >= 8, 0.6, x)  # still from 8 s on
    traj = np.stack([t, x, np.zeros_like(t), np.zeros_like(t)], axis=1)
    runs = still_runs(traj, lambda px, py, yaw: px < 0.5)
    assert [(r.start_s, r.duration_s, r.contact) for r in runs] == [
        (3.0, 2.0, True), (8.0, 1.75, False)]
    # a pause shorter than min_still_s is not a still run
    assert still_runs(traj[:12], lambda *a: True, ContactCheckConfig(min_still_s=0.5)) == []
    with pytest.raises(Exception, match="trajectory"):
        still_runs(np.zeros((3, 3)), lambda *a: True)
    with pytest.raises(Exception, match="min_still_s"):
        ContactCheckConfig(min_still_s=0.0)


def _drive(wall, goal, start, g):
    robot = DiffDriveRobot(RobotConfig(), PointObstacles(wall), start)
    server = NavigationServer(NavigationConfig())
    server.send_goal(goal)
    t, traj = 0.0, []
    while t < 120 and server.state() in (GoalState.PENDING, GoalState.ACTIVE):
        robot.set_cmd_vel(*server.step(0.05, robot.pose, g))
        robot.step(0.05)
        t += 0.05
        traj.append((t, *robot.pose))
    return server, np.asarray(traj)[4::5]  # the evaluation's 0.25 s samples


def test_an_episode_that_stalled_has_a_still_run_in_contact():
    """The necessary condition holds where a stall happened, and a drive without contact has
    no still run in contact (so its stall counters are 0 as well)."""
    g = OccupancyGrid(np.full((80, 120), FREE, np.int8), GridGeometry(120, 80, 0.05, 0.0, 0.0))
    wall = [(2.0 - 0.264, 2.0 + y) for y in np.arange(0.05, 0.5, 0.01)]
    for x, y in wall:
        cx, cy = g.geometry.world_to_cell(x, y)
        g.data[int(cy), int(cx)] = OCCUPIED
    grown = PointObstacles(wall, margin_m=0.6 * RobotConfig().collision_resolution_m)
    server, traj = _drive(wall, Pose2D(2.05, 2.0, 0.5), (2.0, 2.0, 0.0), g)
    assert server.num_stalls >= 1
    runs = still_runs(traj, grown.collides)
    assert any(r.contact for r in runs), runs
    free, traj = _drive(wall, Pose2D(4.5, 2.0, 0.0), (3.0, 2.0, 0.0), g)
    assert free.state() == GoalState.SUCCEEDED and free.num_stalls == 0
    assert not any(r.contact for r in still_runs(traj, grown.collides))
