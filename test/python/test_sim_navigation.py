"""Planner and the in-process move_base on small synthetic maps and in the apartment."""
import numpy as np
import pytest

from segue.grid import FREE, OCCUPIED, UNKNOWN, GridGeometry, OccupancyGrid
from segue.navigation import GoalState, NavigationClient, Pose2D
from segue.sim.embedded import embedded_world
from segue.sim.navigation_server import (
    InProcessNavigationClient,
    NavigationConfig,
    NavigationServer,
)
from segue.sim.planner import PlannerConfig, build_costmap, path_blocked, plan
from segue.sim.robot import DiffDriveRobot, RobotConfig
from segue.sim.simulator import SimConfig, Simulator
from segue.testing.collision import PointObstacles
from segue.testing.dijkstra import dijkstra_search

RES = 0.05


def grid(h=80, w=120, fill=FREE):
    return OccupancyGrid(np.full((h, w), fill, np.int8), GridGeometry(w, h, RES, 0.0, 0.0))


def wall_with_gap(g, x_m, gap_y0_m, gap_y1_m):
    cx = int(x_m / RES)
    ys = np.arange(g.geometry.height)
    yc = (ys + 0.5) * RES
    rows = ys[(yc < gap_y0_m) | (yc > gap_y1_m)]
    g.data[rows, cx:cx + 2] = OCCUPIED
    return g


def path_length(p):
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def test_free_map_gives_a_near_straight_path():
    g = grid()
    r = plan(g, (0.5, 0.5), (5.5, 3.5), PlannerConfig())
    assert r.ok
    straight = np.hypot(5.0, 3.0)
    assert straight - 0.1 <= path_length(r.path_xy) <= straight * 1.09  # 8-connected detour
    np.testing.assert_allclose(r.path_xy[0], (0.525, 0.525))
    np.testing.assert_allclose(r.path_xy[-1], (5.525, 3.525))


def test_path_goes_through_the_gap_and_keeps_clearance():
    g = wall_with_gap(grid(), 3.0, 2.5, 3.5)
    cfg = PlannerConfig()
    r = plan(g, (1.0, 1.0), (5.0, 1.0), cfg)
    assert r.ok
    cm = build_costmap(g, cfg)
    cx, cy = g.geometry.world_to_cell(r.path_xy[:, 0], r.path_xy[:, 1])
    assert (cm.distance_m[cy, cx] > cfg.robot_radius_m).all()
    crossing = r.path_xy[np.argmin(np.abs(r.path_xy[:, 0] - 3.05))]
    assert 2.5 < crossing[1] < 3.5


def test_narrow_gap_is_lethal_and_goal_unreachable():
    g = wall_with_gap(grid(), 3.0, 2.9, 3.2)  # 0.3 m: narrower than the robot
    r = plan(g, (1.0, 1.0), (5.0, 1.0), PlannerConfig())
    assert not r.ok and "unreachable" in r.reason
    assert not plan(g, (1.0, 1.0), (50.0, 1.0), PlannerConfig()).ok


def test_unknown_space_is_allowed_at_a_cost():
    g = grid(h=200)
    g.data[:, 40:80] = UNKNOWN  # an unknown band, 2 m wide, between start and goal
    g.data[190:, 40:80] = FREE  # and a known free detour along the top, 18 m longer
    r = plan(g, (1.0, 1.0), (5.0, 1.0), PlannerConfig())
    assert r.ok
    assert r.path_xy[:, 1].max() < 2.0  # 40 unknown cells at 253 beat 360 free ones at 50
    r_far = plan(g, (1.0, 1.0), (5.0, 1.0), PlannerConfig(unknown_cost=2000.0))
    assert r_far.ok and r_far.path_xy[:, 1].max() > 9.4  # expensive unknown: take the detour
    r_no = plan(g, (1.0, 1.0), (5.0, 1.0), PlannerConfig(allow_unknown=False))
    assert r_no.ok and r_no.path_xy[:, 1].max() > 9.4
    g.data[190:, 40:80] = UNKNOWN
    assert not plan(g, (1.0, 1.0), (5.0, 1.0), PlannerConfig(allow_unknown=False)).ok


def test_goal_in_an_obstacle_is_replaced_within_tolerance():
    g = grid()
    g.data[38:42, 78:82] = OCCUPIED  # small block around (4.0, 2.0)
    cfg = PlannerConfig(robot_radius_m=0.1, goal_tolerance_m=0.3)
    r = plan(g, (1.0, 2.0), (4.0, 2.0), cfg)
    assert r.ok and np.hypot(r.goal_xy[0] - 4.0, r.goal_xy[1] - 2.0) <= 0.3
    assert not plan(g, (1.0, 2.0), (4.0, 2.0), PlannerConfig(robot_radius_m=0.1,
                                                            goal_tolerance_m=0.0)).ok


def test_path_blocked_detects_new_obstacles():
    g = grid()
    r = plan(g, (0.5, 2.0), (5.5, 2.0), PlannerConfig())
    assert not path_blocked(r.path_xy, g, 0.25)
    g.data[35:45, 60:62] = OCCUPIED
    assert path_blocked(r.path_xy, g, 0.25)


def drive(server, robot, occupancy_fn, max_s=120.0, dt=0.05):
    t = 0.0
    while t < max_s and server.state() in (GoalState.PENDING, GoalState.ACTIVE):
        v, w = server.step(dt, robot.pose, occupancy_fn(t))
        robot.set_cmd_vel(v, w)
        robot.step(dt)
        t += dt
    return t


def test_server_reaches_goal_with_tolerances():
    g = wall_with_gap(grid(), 3.0, 2.5, 3.5)
    server = NavigationServer()
    robot = DiffDriveRobot(RobotConfig(), None, (1.0, 1.0, 0.0))
    server.send_goal(Pose2D(5.0, 1.0, -1.0))
    drive(server, robot, lambda t: g)
    assert server.state() == GoalState.SUCCEEDED
    c = server.config
    x, y, yaw = robot.pose
    assert np.hypot(x - 5.0, y - 1.0) <= c.xy_goal_tolerance_m
    assert abs(np.angle(np.exp(1j * (yaw + 1.0)))) <= c.yaw_goal_tolerance_rad
    assert len(server.path) == 0 and server.plan_version >= 2  # published, then cleared


def test_server_aborts_an_unreachable_goal():
    g = wall_with_gap(grid(), 3.0, 2.9, 3.2)
    server = NavigationServer(NavigationConfig(planner_patience_s=2.0))
    robot = DiffDriveRobot(RobotConfig(), None, (1.0, 1.0, 0.0))
    server.send_goal(Pose2D(5.0, 1.0, 0.0))
    t = drive(server, robot, lambda t: g)
    assert server.state() == GoalState.ABORTED
    assert "valid plan" in server.status_text()
    assert 2.0 <= t <= 3.0
    assert np.hypot(robot.pose[0] - 1.0, robot.pose[1] - 1.0) < 1e-9  # never moved


def test_preempt_by_new_goal_and_cancel():
    g = grid()
    server = NavigationServer()
    robot = DiffDriveRobot(RobotConfig(), None, (1.0, 1.0, 0.0))
    first = server.send_goal(Pose2D(5.0, 1.0, 0.0))
    for _ in range(10):
        robot.set_cmd_vel(*server.step(0.05, robot.pose, g))
        robot.step(0.05)
    assert server.state() == GoalState.ACTIVE
    second = server.send_goal(Pose2D(1.0, 3.0, 0.0))
    assert server.state(first) == GoalState.PREEMPTED
    assert server.state() == GoalState.PENDING
    server.step(0.05, robot.pose, g)
    assert server.state(second) == GoalState.ACTIVE
    server.cancel()
    assert server.state() == GoalState.PREEMPTED
    assert server.step(0.05, robot.pose, g) == (0.0, 0.0)
    third = server.send_goal(Pose2D(2.0, 2.0, 0.0))
    server.cancel()  # before it ever started: actionlib's RECALLED
    assert server.state(third) == GoalState.RECALLED
    assert NavigationServer().state() == GoalState.LOST


def test_replans_when_the_path_becomes_blocked():
    open_map = wall_with_gap(grid(), 3.0, 0.0, 3.5)  # wide opening at the bottom
    blocked = wall_with_gap(grid(), 3.0, 2.6, 3.6)  # later: only a gap at the top remains
    server = NavigationServer()
    robot = DiffDriveRobot(RobotConfig(), None, (1.0, 1.0, 0.0))
    server.send_goal(Pose2D(5.0, 1.0, 0.0))
    drive(server, robot, lambda t: open_map if t < 2.0 else blocked)
    assert server.state() == GoalState.SUCCEEDED
    assert server.num_replans_blocked >= 1 and server.num_plans >= 2


def test_in_process_client_follows_the_protocol():
    server = NavigationServer()
    client: NavigationClient = InProcessNavigationClient(server)
    assert client.server_ready() and client.state() == GoalState.LOST
    client.send(Pose2D(1.0, 1.0, 0.0))
    assert client.state() == GoalState.PENDING
    client.cancel()
    assert client.state() == GoalState.RECALLED


@pytest.mark.slow
def test_navigates_between_rooms_in_the_apartment_without_collisions():
    world = embedded_world()
    sim = Simulator(world, SimConfig(enable_camera=False, enable_lidar=False), seed=1)
    occupancy = world.slice_occupancy(0.05, 0.6, 0.05)  # a perfect map for this test
    server = NavigationServer()
    for goal in (Pose2D(3.5, 1.0, 1.57), Pose2D(3.0, -2.0, 0.0), Pose2D(-3.5, -2.8, 3.1)):
        server.send_goal(goal)
        while server.state() in (GoalState.PENDING, GoalState.ACTIVE) and sim.time_s < 300:
            sim.set_cmd_vel(*server.step(0.05, sim.robot_pose, occupancy))
            sim.step(0.05)
        assert server.state() == GoalState.SUCCEEDED, server.status_text()
    assert sim.robot.num_bumps == 0


def test_astar_matches_the_dijkstra_reference_on_random_maps(rng):
    cfg = PlannerConfig(goal_tolerance_m=0.3)
    for k in range(12):
        g = grid(50, 70)
        g.data[rng.random(g.data.shape) < 0.04] = OCCUPIED
        g.data[rng.random(g.data.shape) < 0.2] = UNKNOWN
        start = rng.uniform((0.2, 0.2), (3.3, 2.3))
        goal = rng.uniform((0.2, 0.2), (3.3, 2.3))
        fast = plan(g, start, goal, cfg)
        slow = plan(g, start, goal, cfg, search=dijkstra_search)
        assert fast.ok == slow.ok, k
        if fast.ok:
            assert fast.cost == pytest.approx(slow.cost, rel=1e-9)
            # the path's own cost, recomputed, is the reported one
            cm = build_costmap(g, cfg)
            cx, cy = g.geometry.world_to_cell(fast.path_xy[:, 0], fast.path_xy[:, 1])
            c = cm.cost[cy, cx]
            c = np.nan_to_num(c, posinf=50 + 0.8 * 252)  # only the cleared start disc is lethal
            away = np.hypot(cx - cx[0], cy - cy[0]) * RES > cfg.robot_radius_m + RES
            assert np.isfinite(cm.cost[cy[away], cx[away]]).all()
            steps = np.hypot(np.diff(cx), np.diff(cy))
            assert (steps <= np.sqrt(2) + 1e-9).all()
            assert np.sum(0.5 * (c[1:] + c[:-1]) * steps) == pytest.approx(fast.cost, rel=1e-6)


@pytest.mark.slow
def test_reaches_another_room_planning_on_its_own_lidar_map():
    """The whole loop: simulated VLP-16 -> segue.core.OccupancyMapper -> NavigationServer."""
    from segue.core import OccupancyMapper, OccupancyMapperConfig

    world = embedded_world()
    sim = Simulator(world, SimConfig(enable_camera=False), seed=2)
    mapper = OccupancyMapper(OccupancyMapperConfig(max_range_m=10.0))
    server = NavigationServer()
    server.send_goal(Pose2D(3.5, -2.0, 0.0))  # the study, behind a doorway
    grid = None
    while server.state() in (GoalState.PENDING, GoalState.ACTIVE) and sim.time_s < 240:
        for m in sim.poll_sensors():
            mapper.insert_scan(m.scan.points, m.scan.T_map_sensor)
            grid = mapper.grid()
        sim.set_cmd_vel(*server.step(0.05, sim.robot_pose, grid))
        sim.step(0.05)
    assert server.state() == GoalState.SUCCEEDED, server.status_text()
    assert sim.robot.num_bumps == 0
    assert np.hypot(sim.robot_pose[0] - 3.5, sim.robot_pose[1] + 2.0) <= 0.25


class _InvisibleWall:
    """A collision model with a box x >= x_m (up to x_max_m), y in y_range, that the robot's map
    does not show (as an obstacle inside the LiDAR's minimum range would be): the footprint's
    corners may not enter it."""

    def __init__(self, x_m, y_range=(-np.inf, np.inf), x_max_m=np.inf):
        self.x_m = x_m
        self.x_max_m = x_max_m
        self.y_range = y_range
        cfg = RobotConfig()
        self.corners = np.array([[sx * cfg.length_m / 2, sy * cfg.width_m / 2]
                                 for sx in (-1, 1) for sy in (-1, 1)])

    def collides(self, x, y, yaw):
        c, s = np.cos(yaw), np.sin(yaw)
        px = x + c * self.corners[:, 0] - s * self.corners[:, 1]
        py = y + s * self.corners[:, 0] + c * self.corners[:, 1]
        lo, hi = self.y_range
        return bool(np.any((px >= self.x_m) & (px <= self.x_max_m) & (py >= lo) & (py <= hi)))


def test_jackal_sized_defaults():
    cfg = NavigationConfig()
    assert cfg.planner.robot_radius_m == pytest.approx(RobotConfig().circumscribed_radius_m,
                                                       abs=1e-3)
    assert cfg.planner.robot_radius_m > 0.33 and cfg.lookahead_m <= 0.3
    assert cfg.recovery_behaviors[0] == "clear" and "back_up" in cfg.recovery_behaviors
    with pytest.raises(Exception, match="recovery_behaviors"):
        NavigationConfig(recovery_behaviors=("dance",))


def test_wedged_robot_runs_recovery_then_aborts():
    """Blocked by something its map never shows: clear, back up, rotate, ..., then ABORTED."""
    g = grid()
    robot = DiffDriveRobot(RobotConfig(), _InvisibleWall(3.0), (1.0, 2.0, 0.0))
    server = NavigationServer()
    server.send_goal(Pose2D(5.0, 2.0, 0.0))
    xs = []
    t = 0.0
    while t < 200 and server.state() in (GoalState.PENDING, GoalState.ACTIVE):
        robot.set_cmd_vel(*server.step(0.05, robot.pose, g))
        robot.step(0.05)
        xs.append(robot.pose[0])
        t += 0.05
    assert server.state() == GoalState.ABORTED
    assert "no progress after recovery" in server.status_text()
    done = [b for _, b, why in server.recovery_log if not why.startswith("skipped")]
    assert done == list(server.config.recovery_behaviors)
    assert "not moving" in server.recovery_log[0][2]
    xs = np.array(xs)
    front = 3.0 - RobotConfig().length_m / 2
    assert xs.max() <= front + 1e-6  # never through the wall
    # it backed up at least once by about backup_distance_m from the wall
    assert xs[np.argmax(xs):].min() <= xs.max() - 0.25
    assert t < 90.0  # gave up in bounded time, not at the 200 s cap


def test_recovery_lets_the_robot_go_around_what_it_finally_sees():
    """The robot wedges against an obstacle, backs up, and once the map shows it (as the LiDAR
    would past its minimum range) replans around it and reaches the goal."""
    blocker = (1.6, 2.4)  # an obstacle strip x in [3, 3.3], y in [1.6, 2.4]
    seen = grid()
    cy0, cy1 = int(blocker[0] / RES), int(blocker[1] / RES)
    seen.data[cy0:cy1, 60:66] = OCCUPIED
    robot = DiffDriveRobot(RobotConfig(), _InvisibleWall(3.0, blocker, 3.3), (1.0, 2.0, 0.0))
    server = NavigationServer()
    server.send_goal(Pose2D(5.0, 2.0, 0.0))
    state = {"backed": False}

    def occupancy(_t):
        if server.recovering == "back_up":
            state["backed"] = True
        return seen if state["backed"] else grid()

    drive(server, robot, occupancy, max_s=120)
    assert server.state() == GoalState.SUCCEEDED, server.status_text()
    assert server.num_recoveries >= 2  # clear, then back up
    assert [b for _, b, _ in server.recovery_log][:2] == ["clear", "back_up"]


def test_back_up_is_skipped_when_the_map_shows_an_obstacle_behind():
    g = grid()
    g.data[:, 25:27] = OCCUPIED  # a wall at x = 1.25..1.35, within 0.3 m of the back edge
    robot = DiffDriveRobot(RobotConfig(), _InvisibleWall(2.0), (1.6, 2.0, 0.0))
    server = NavigationServer(NavigationConfig(recovery_behaviors=("back_up", "rotate")))
    server.send_goal(Pose2D(4.0, 2.0, 0.0))
    drive(server, robot, lambda t: g, max_s=120)
    assert server.state() == GoalState.ABORTED
    assert server.recovery_log[0][1] == "back_up" and "skipped" in server.recovery_log[0][2]
    assert server.recovery_log[1][1] == "rotate"


def test_front_check_turns_instead_of_driving_a_corner_into_a_wall():
    """Pure pursuit alone would drive the footprint's front corner into the wall the path runs
    along; the front check turns the robot on the spot towards the path first."""
    g = grid()
    g.data[:, 60:62] = OCCUPIED  # a wall at x = 3.0 m
    x0 = 3.0 - 0.36  # the robot's centre 0.36 m from the wall: clear of it, facing 45 deg at it
    server = NavigationServer()
    server.send_goal(Pose2D(x0, 3.5, np.pi / 2))
    pose = (x0, 1.0, np.pi / 4)
    server.path = np.array([[x0, 1.0 + 0.05 * k] for k in range(51)])  # north, along the wall
    v, w = server._follow(*pose, 2.5, g)
    assert v == 0.0 and w > 0.0  # turns left (towards north, away from the wall), does not drive
    assert server.num_front_blocks == 1
    # facing along the path, the strip ahead is free: it drives
    v, w = server._follow(x0, 1.0, np.pi / 2, 2.5, g)
    assert v > 0.0
    # without the check it would have driven towards the wall
    off = NavigationServer(NavigationConfig(front_check_m=0.0))
    off.send_goal(Pose2D(x0, 3.5, np.pi / 2))
    off.path = server.path
    assert off._follow(*pose, 2.5, g)[0] > 0.0


def _wedged_at_a_post(config=None):
    """The robot at its goal's position, a wall segment 1 cm behind the left half of its rear
    edge: the turn to the goal's yaw (left, +0.5 rad) swings the rear-left corner into it after
    0.04 rad, the map shows the wall (so "back_up" is skipped) and the rotate recovery turns the
    same way. As in the Small House's seed 7 (a rear corner at a diagonal wall)."""
    wall = [(2.0 - 0.264, 2.0 + y) for y in np.arange(0.05, 0.5, 0.01)]
    g = grid()
    for x, y in wall:
        cx, cy = g.geometry.world_to_cell(x, y)
        g.data[int(cy), int(cx)] = OCCUPIED
    robot = DiffDriveRobot(RobotConfig(), PointObstacles(wall), (2.0, 2.0, 0.0))
    server = NavigationServer(config)
    server.send_goal(Pose2D(2.05, 2.0, 0.5))
    drive(server, robot, lambda t: g, max_s=120)
    return server, robot


def test_a_stalled_turn_is_nudged_free_and_the_goal_reached():
    server, robot = _wedged_at_a_post()
    assert server.state() == GoalState.SUCCEEDED, server.status_text()
    assert server.num_stalls >= 1 and server.num_nudges >= 1
    assert "nudge forwards" in server.stall_log[0][4]  # the strip behind holds the post
    assert server.num_recoveries == 0
    assert abs(np.angle(np.exp(1j * (robot.pose[2] - 0.5)))) <= server.config.yaw_goal_tolerance_rad
    # without stall handling the same wedge runs the recovery list out and aborts
    off, _ = _wedged_at_a_post(NavigationConfig(stall_timeout_s=0.0))
    assert off.state() == GoalState.ABORTED and off.num_stalls == 0
    assert "no progress after recovery" in off.status_text()


def _wedged_between_walls(config=None, server_cls=NavigationServer):
    """The robot at its goal's position, a wall 1 cm in front of the right half of its front
    edge (the turn to the goal's yaw, left, swings the front-right corner into it at once), and
    a second wall behind the right half of the rear, 0.146-0.15 m behind the rear edge: its map
    cell reaches into the 0.1 m strip behind, so a full nudge is refused, yet 0.075 m of it is
    free. As in the Bookstore's No Score IS seed 4 (a front corner at a shelf, a wall behind)."""
    front = [(2.0 + 0.264, 2.0 + y) for y in np.arange(-0.5, -0.04, 0.01)]
    rear = [(1.60, 2.0 + y) for y in np.arange(-0.5, -0.09, 0.01)]
    g = grid()
    for x, y in front + rear:
        cx, cy = g.geometry.world_to_cell(x, y)
        g.data[int(cy), int(cx)] = OCCUPIED
    robot = DiffDriveRobot(RobotConfig(), PointObstacles(front + rear), (2.0, 2.0, 0.0))
    server = server_cls(config)
    server.send_goal(Pose2D(2.0, 2.0, 0.5))
    drive(server, robot, lambda t: g, max_s=120)
    return server, robot, g


def test_a_nudge_is_as_long_as_the_map_shows_free():
    server, robot, g = _wedged_between_walls()
    assert server.state() == GoalState.SUCCEEDED, server.status_text()
    assert server.num_recoveries == 0
    # forwards holds the front wall at once; backwards, the full 0.1 m strip holds the rear
    # wall's cell, 0.075 m (three half-cell steps) does not
    assert server.stall_log[0][4] == "stalled; nudge backwards 0.075 m", server.stall_log
    assert abs(np.angle(np.exp(1j * (robot.pose[2] - 0.5)))) <= server.config.yaw_goal_tolerance_rad
    # the lengths themselves: the full one where the strip is free, none where a wall touches
    probe = NavigationServer()
    assert probe._nudge_length(2.0, 2.0, 0.0, -1, g) == pytest.approx(0.075)
    assert probe._nudge_length(2.0, 2.0, 0.0, 1, g) == 0.0
    assert probe._nudge_length(3.0, 2.0, 0.0, 1, g) == probe.config.nudge_distance_m
    # with nudges of the full length only (the rule before), the same wedge aborts

    class FullLengthOnly(NavigationServer):
        def _nudge_length(self, x, y, yaw, d, occupancy):
            length = super()._nudge_length(x, y, yaw, d, occupancy)
            return length if length >= self.config.nudge_distance_m else 0.0

    full_only, _, _ = _wedged_between_walls(server_cls=FullLengthOnly)
    assert full_only.num_nudges == 0 and full_only.num_stalls >= 1
    assert full_only.state() == GoalState.ABORTED, full_only.status_text()


def test_free_driving_never_stalls():
    """Stall handling only acts on contact: a drive without any leaves its counters at 0 (so an
    episode without contact drives exactly as with ``stall_timeout_s`` 0)."""
    g = wall_with_gap(grid(), 3.0, 2.0, 3.5)
    paths = []
    for cfg in (NavigationConfig(), NavigationConfig(stall_timeout_s=0.0)):
        server = NavigationServer(cfg)
        robot = DiffDriveRobot(RobotConfig(), None, (1.0, 1.0, 0.0))
        poses = []
        for goal in (Pose2D(5.0, 1.0, -1.0), Pose2D(1.0, 3.0, 3.0)):
            server.send_goal(goal)
            t = 0.0
            while t < 120 and server.state() in (GoalState.PENDING, GoalState.ACTIVE):
                robot.set_cmd_vel(*server.step(0.05, robot.pose, g))
                robot.step(0.05)
                poses.append(robot.pose)
                t += 0.05
            assert server.state() == GoalState.SUCCEEDED
        assert server.num_stalls == 0 and not server.stall_log
        paths.append(np.array(poses))
    assert paths[0].shape == paths[1].shape and np.array_equal(paths[0], paths[1])


def test_stall_config_is_checked():
    for bad in (dict(stall_timeout_s=-1.0), dict(nudge_distance_m=0.0),
                dict(max_nudges_per_goal=-1), dict(stall_clearance_m=-0.1)):
        with pytest.raises(Exception, match=next(iter(bad))):
            NavigationConfig(**bad)
