"""The explorer node: the exploration strategies over ROS, sending goals to ``move_base``.

Every ``step_period_s`` (ROS time: sim time in simulation) it builds an
:class:`segue.exploration.ExplorationInput` from the newest ``map`` (OccupancyGrid),
``score_grid`` (segue/ScoreGrid, moved onto the map's geometry) and the robot pose (tf2,
``map_frame`` <- ``base_frame``), and steps the :class:`segue.exploration.Explorer` state machine,
which sends goals through :class:`segue.ros.navigation.ActionlibNavigationClient` (it waits for
move_base without blocking). Pose scoring runs in process (``scorer: core``, the C++ core through
its Python binding) or through the pose_scorer nodelet's ``score_poses`` service
(``scorer: service``; SeGuE's semantic score only, since the nodelet scores its own score grid).

Published: ``~status`` (segue/ExplorationStatus, every record of the explorer's status stream,
latched); only while someone subscribes: ``~candidates`` (MarkerArray: the poses scored by the
last planning call, coloured by score), ``~goal`` (MarkerArray: the chosen goal),
``~goal_view_mask`` (OccupancyGrid, 100 = seen from the goal) and ``~trajectory``
(nav_msgs/Path). Services ``~start``,
``~stop``, ``~pause``, ``~resume`` (std_srvs/Trigger). When exploration ends it asks the semantic
mapper to save the map into ``output_dir`` and writes ``trajectory.csv``, ``trajectory.png`` and
``exploration.json`` beside it; with ``shutdown_when_done`` the node then exits (a launch that
marks it required ends).
"""
from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Path as PathMsg
from rospy.numpy_msg import numpy_msg
from std_msgs.msg import ColorRGBA
from std_srvs.srv import Trigger, TriggerResponse
from visualization_msgs.msg import Marker, MarkerArray

from segue.config import ConfigError, check
from segue.grid import OccupancyGrid
from segue.msg import ExplorationStatus, MapMetrics, ScoreGrid
from segue.ros.conversions import (
    SemanticGrids,
    json_safe,
    map_metadata,
    occupancy_from_msg,
    pose2d_to_pose,
    score_grid_from_msg,
    to_time,
    transform_to_T,
)
from segue.ros.navigation import ActionlibNavigationClient
from segue.transforms import T_to_pose2d

SCORERS = ("core", "service")
#: strategies with a camera view model (SegueConfig.view)
_VIEW_METHODS = ("segue-us", "segue-is", "noscore-us", "noscore-is")
#: which strategy parameter ``samples`` sets
_SAMPLES_KEY = {
    "segue-us": ("uniform", "num_samples"), "noscore-us": ("uniform", "num_samples"),
    "segue-is": ("importance", "samples_per_iteration"),
    "noscore-is": ("importance", "samples_per_iteration"),
    "rrg-nbv": (None, "samples_per_step"),
}


def _explorer_config_type():
    from segue.exploration import ExplorerConfig

    return ExplorerConfig


@dataclass(frozen=True)
class ExplorerNodeConfig:
    """Private parameters of the explorer node (``~name``)."""

    method: str = "segue-us"  #: segue-us, segue-is, noscore-us, noscore-is, frontier, rrg-nbv
    seed: int = 0  #: seeds the strategy's sampling
    #: candidate poses per planning call (uniform.num_samples, importance.samples_per_iteration,
    #: rrg-nbv samples_per_step); 0 = the strategy's own default
    samples: int = 0
    #: per-method strategy parameters: ``strategies/<method with _ for ->/<field>``
    strategies: dict = field(default_factory=dict)
    #: the explorer state machine's parameters (segue.exploration.ExplorerConfig fields)
    explorer: dict = field(default_factory=dict)
    #: the camera's view model (ViewSettings fields: hfov_rad, min_range_m, max_range_m,
    #: unknown_is_transparent, seal_wall_gaps) for every strategy that scores views (SeGuE,
    #: No Score); a strategy's own ``view`` entries win
    view: dict = field(default_factory=dict)
    scorer: str = "core"  #: "core" (in process) or "service" (the pose_scorer's score_poses)
    score_poses_service: str = "score_poses"
    action_ns: str = "move_base"  #: the move_base action
    map_frame: str = "map"
    base_frame: str = "base_link"
    step_period_s: float = 0.5  #: explorer step period [s, ROS time]
    autostart: bool = True  #: start at once (else on ~start)
    max_duration_s: float = 0.0  #: stop after this long since the start [s, ROS time]; 0 = none
    output_dir: str = ""  #: where results go when done ("" = nowhere; relative: ROS_HOME)
    save_map_service: str = "semantic_mapper/save_map"
    save_map_timeout_s: float = 30.0  #: wall time to wait for the semantic mapper's service [s]
    shutdown_when_done: bool = False  #: exit the node once done (and results are written)

    def __post_init__(self) -> None:
        check(self.scorer in SCORERS, f"scorer must be one of {list(SCORERS)}")
        check(self.samples >= 0, "samples must be >= 0 (0 = the strategy's default)")
        check(self.step_period_s > 0, "step_period_s must be > 0")
        check(self.max_duration_s >= 0, "max_duration_s must be >= 0")
        check(self.save_map_timeout_s >= 0, "save_map_timeout_s must be >= 0")
        check(bool(self.map_frame) and bool(self.base_frame), "frames must not be empty")
        for name in ("strategies", "explorer", "view"):
            check(isinstance(getattr(self, name), dict), f"{name} must be a mapping")
        if self.scorer == "service":
            check(self.method in ("segue-us", "segue-is"),
                  "scorer 'service' scores the pose_scorer's semantic score grid: only for "
                  "segue-us and segue-is")

    def strategy_params(self) -> dict:
        """The chosen method's parameters, with ``samples`` applied."""
        key = self.method.replace("-", "_")
        unknown = sorted(set(self.strategies) - {m.replace("-", "_") for m in _all_methods()})
        if unknown:
            raise ConfigError(f"strategies: unknown method(s) {unknown}; valid: "
                              f"{sorted(m.replace('-', '_') for m in _all_methods())}")
        params = _deep_copy(self.strategies.get(key, {}))
        if self.view and self.method in _VIEW_METHODS:
            view = dict(self.view)
            view.update(params.get("view", {}))
            params["view"] = view
        if self.samples:
            if self.method not in _SAMPLES_KEY:
                raise ConfigError(f"samples: {self.method} does not sample poses")
            section, name = _SAMPLES_KEY[self.method]
            target = params.setdefault(section, {}) if section else params
            target[name] = int(self.samples)
        return params


def _all_methods() -> list[str]:
    from segue.exploration import strategy_names

    return strategy_names()


def _deep_copy(d):
    return {k: _deep_copy(v) if isinstance(v, dict) else v for k, v in d.items()}


class RecordingScorer:
    """Wraps a pose scorer and keeps the poses and scores of the current planning call (for the
    candidate markers); scores below ``min_visible_cells`` count as 0, as the strategies do."""

    def __init__(self, inner, min_visible_cells: int) -> None:
        self.inner = inner
        self.min_visible_cells = int(min_visible_cells)
        self.poses: list[np.ndarray] = []
        self.scores: list[np.ndarray] = []

    def clear(self) -> None:
        self.poses.clear()
        self.scores.clear()

    def _keep(self, poses, result) -> None:
        mean = np.asarray(result.mean, dtype=np.float64).reshape(-1)
        count = np.asarray(result.count).reshape(-1)
        self.poses.append(np.asarray(poses, dtype=np.float64).reshape(-1, 3))
        self.scores.append(np.where(count >= self.min_visible_cells, mean, 0.0))

    def score(self, occupancy, score_grid, converged, poses):
        r = self.inner.score(occupancy, score_grid, converged, poses)
        self._keep(poses, r)
        return r

    def score_headings(self, occupancy, score_grid, converged, positions, yaws):
        r = self.inner.score_headings(occupancy, score_grid, converged, positions, yaws)
        p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        y = np.asarray(yaws, dtype=np.float64).reshape(-1)
        poses = np.concatenate([np.repeat(p, len(y), axis=0), np.tile(y, len(p))[:, None]], 1)
        self._keep(poses, r)
        return r

    def view_mask(self, occupancy, pose):
        return self.inner.view_mask(occupancy, pose)

    def candidates(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.poses:
            return np.zeros((0, 3)), np.zeros(0)
        return np.concatenate(self.poses), np.concatenate(self.scores)


class ServiceScorer:
    """Pose scores from the pose_scorer nodelet's ``score_poses`` (segue/ScorePoses); view masks
    in process. The nodelet scores its own latest grids. Cells that the strategy treats as
    converged on top of the semantic mapper's converged mask (``base_converged``, set by the
    node for each observation: the unobservable guard's cells) are taken out of the service's
    answer here, from the in-process view mask of each pose, so that the guard holds with
    ``scorer: service`` as with ``core``."""

    def __init__(self, service: str, view) -> None:
        from segue.core import ViewMaskConfig
        from segue.srv import ScorePoses

        self.view_config = ViewMaskConfig(hfov_rad=view.hfov_rad, min_range_m=view.min_range_m,
                                          max_range_m=view.max_range_m,
                                          unknown_is_transparent=view.unknown_is_transparent)
        self.seal = bool(getattr(view, "seal_wall_gaps", True))
        self.service = service
        self._proxy = rospy.ServiceProxy(service, ScorePoses)
        self.calls = 0
        self.base_converged: np.ndarray | None = None  #: the semantic mapper's converged mask

    def score(self, occupancy, score_grid, converged, poses):
        from geometry_msgs.msg import Pose2D as Pose2DMsg

        from segue.core import ScoreResult

        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        res = self._proxy([Pose2DMsg(float(x), float(y), float(t)) for x, y, t in poses])
        self.calls += 1
        mean = np.asarray(res.scores, np.float64)
        count = np.asarray(res.visible_counts, np.int64)
        total = np.asarray(res.score_sums, np.float64)
        extra = self._extra_converged(converged)
        if extra is not None:
            grid = occupancy
            if self.seal:
                from segue.exploration.scores import seal_wall_gaps

                grid = seal_wall_gaps(occupancy)
            sg = np.asarray(score_grid, np.float64)
            for k, pose in enumerate(poses):
                cut = self.view_mask(grid, pose, sealed=True) & extra
                n = int(cut.sum())
                if n:
                    count[k] -= n
                    total[k] -= float(sg[cut].sum())
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = np.where(count > 0, total / np.maximum(count, 1), 0.0)
        return ScoreResult(mean.astype(np.float32), count.astype(np.int32),
                           total.astype(np.float32))

    def _extra_converged(self, converged) -> np.ndarray | None:
        """Cells converged for the strategy but not for the semantic mapper, or None."""
        base = self.base_converged
        if converged is None or base is None or np.shape(base) != np.shape(converged):
            return None
        extra = (np.asarray(converged) != 0) & (np.asarray(base) == 0)
        return extra if extra.any() else None

    def score_headings(self, occupancy, score_grid, converged, positions, yaws):
        from segue.core import ScoreResult

        p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        y = np.asarray(yaws, dtype=np.float64).reshape(-1)
        poses = np.concatenate([np.repeat(p, len(y), axis=0), np.tile(y, len(p))[:, None]], 1)
        r = self.score(occupancy, score_grid, converged, poses)
        shape = (len(p), len(y))
        return ScoreResult(r.mean.reshape(shape), r.count.reshape(shape), r.total.reshape(shape))

    def view_mask(self, occupancy, pose, sealed: bool = False):
        """The cells visible from ``pose`` on ``occupancy`` (sealed like the nodelet's grid
        unless ``sealed`` says it already is)."""
        from segue.core import view_mask

        if self.seal and not sealed:
            from segue.exploration.scores import seal_wall_gaps

            occupancy = seal_wall_gaps(occupancy)
        return np.asarray(view_mask(occupancy, tuple(float(v) for v in pose), self.view_config),
                          dtype=bool)


def _score_colour(s: float) -> ColorRGBA:
    """Blue (0) -> green -> red (1)."""
    s = float(np.clip(s, 0.0, 1.0))
    return ColorRGBA(float(np.clip(2 * s - 1, 0, 1)), float(1 - abs(2 * s - 1)),
                     float(np.clip(1 - 2 * s, 0, 1)), 1.0)


class ExplorerNode:
    """See the module docstring."""

    def __init__(self, config: ExplorerNodeConfig) -> None:
        from segue.config import from_dict
        from segue.exploration import Explorer, make_strategy
        from segue.exploration.scores import core_scorer_factory

        self.config = c = config
        self._lock = threading.RLock()
        self.recorder: RecordingScorer | None = None
        self.service_scorer: ServiceScorer | None = None

        def factory(view, min_visible_cells, num_threads):
            if c.scorer == "service":
                inner = self.service_scorer = ServiceScorer(c.score_poses_service, view)
            else:
                inner = core_scorer_factory(view, min_visible_cells, num_threads)
            self.recorder = RecordingScorer(inner, min_visible_cells)
            return self.recorder

        self.strategy = make_strategy(c.method, c.strategy_params(), seed=c.seed,
                                      scorer_factory=factory)
        self.client = ActionlibNavigationClient(c.action_ns, c.map_frame)
        explorer_config = from_dict(_explorer_config_type(), c.explorer, where="explorer")
        self.explorer = Explorer(self.strategy, self.client, explorer_config,
                                 on_status=self._on_status)
        self.tf = tf2_ros.Buffer(cache_time=rospy.Duration(30.0))
        self._tf_listener = tf2_ros.TransformListener(self.tf)
        self._occ_msg = self._score_msg = None
        self._occupancy: OccupancyGrid | None = None
        self._grids: SemanticGrids | None = None
        self.metrics: MapMetrics | None = None
        self.trajectory: list[tuple[float, float, float, float]] = []  # t, x, y, yaw
        self.goals: list[tuple[float, float, float, float]] = []  # x, y, yaw, score
        self.coverage_history: list[tuple[float, float, float]] = []  # t, coverage, entropy
        self.start_time_s: float | None = None
        self.finished_written = False
        self.results_dir: Path | None = None
        self._stamp = rospy.Time(0)

        self._status_pub = rospy.Publisher("~status", ExplorationStatus, queue_size=20,
                                           latch=True)
        self._cand_pub = rospy.Publisher("~candidates", MarkerArray, queue_size=1, latch=True)
        self._goal_pub = rospy.Publisher("~goal", MarkerArray, queue_size=1, latch=True)
        self._mask_pub = rospy.Publisher("~goal_view_mask", OccupancyGridMsg, queue_size=1,
                                         latch=True)
        self._traj_pub = rospy.Publisher("~trajectory", PathMsg, queue_size=1)
        rospy.Subscriber("map", numpy_msg(OccupancyGridMsg), self._on_map, queue_size=1,
                         buff_size=2 ** 24)
        rospy.Subscriber("score_grid", numpy_msg(ScoreGrid), self._on_score, queue_size=1,
                         buff_size=2 ** 24)
        rospy.Subscriber("semantic_mapper/metrics", MapMetrics, self._on_metrics, queue_size=5)
        self._services = [rospy.Service(f"~{name}", Trigger, getattr(self, f"_srv_{name}"))
                          for name in ("start", "stop", "pause", "resume")]
        self._timer = rospy.Timer(rospy.Duration(c.step_period_s), self._on_timer)
        if c.autostart:
            self.explorer.start()
        rospy.loginfo("explorer: method %s (seed %d), scorer %s, move_base action '%s'%s",
                      c.method, c.seed, c.scorer, c.action_ns,
                      "" if c.autostart else "; waiting for ~start")

    # -- inputs -------------------------------------------------------------------------------
    def _on_map(self, msg) -> None:
        self._occ_msg = msg

    def _on_score(self, msg) -> None:
        self._score_msg = msg

    def _on_metrics(self, msg: MapMetrics) -> None:
        self.metrics = msg

    def _observation(self):
        from segue.exploration import ExplorationInput

        msg, self._occ_msg = self._occ_msg, None
        if msg is not None:
            try:
                self._occupancy = occupancy_from_msg(msg)
            except ValueError as exc:
                rospy.logwarn_throttle(10.0, f"explorer: map dropped: {exc}")
        smsg, self._score_msg = self._score_msg, None
        if smsg is not None:
            try:
                self._grids = score_grid_from_msg(smsg)
            except ValueError as exc:
                rospy.logwarn_throttle(10.0, f"explorer: score grid dropped: {exc}")
        occ = self._occupancy
        if occ is None or occ.geometry.size == 0:
            return None, "no map yet"
        try:
            t = self.tf.lookup_transform(self.config.map_frame, self.config.base_frame,
                                         rospy.Time(0))
        except tf2_ros.TransformException as exc:
            return None, f"no robot pose: {exc}"
        pose = T_to_pose2d(transform_to_T(t.transform))
        g = occ.geometry
        if self._grids is not None:
            try:
                grids = self._grids.aligned_to(g)
            except ValueError as exc:
                rospy.logwarn_throttle(10.0, f"explorer: score grid ignored: {exc}")
                grids = None
        else:
            grids = None
        if grids is None:  # nothing fused yet: every cell scores 1 (no feature)
            grids = SemanticGrids(g, np.ones(g.shape, np.float32), np.zeros(g.shape, np.uint8),
                                  np.zeros(g.shape, bool))
        now = rospy.Time.now().to_sec()
        if self.service_scorer is not None:
            self.service_scorer.base_converged = grids.converged
        return ExplorationInput(occ, grids.score, grids.converged, grids.has_feature, pose,
                                now), ""

    # -- the loop -----------------------------------------------------------------------------
    def _on_timer(self, _event) -> None:
        with self._lock:
            try:
                self._step()
            except Exception as exc:  # a failing step must not kill the timer thread silently
                rospy.logerr(f"explorer: step failed: {exc!r}")
                raise

    def _step(self) -> None:
        c = self.config
        if self.explorer.finished:
            self._finish()
            return
        obs, why = self._observation()
        if obs is None:
            rospy.loginfo_throttle(10.0, f"explorer: waiting ({why})")
            return
        self._stamp = to_time(obs.time_s)
        if self.explorer.state.value != "idle":
            if self.start_time_s is None:
                self.start_time_s = obs.time_s
            self.trajectory.append((obs.time_s, *obs.robot_pose))
        if self.metrics is not None:
            self.explorer.set_metrics(coverage=self.metrics.coverage,
                                      average_entropy=self.metrics.average_entropy_nats)
            self.coverage_history.append((obs.time_s, self.metrics.coverage,
                                          self.metrics.average_entropy_nats))
        if (c.max_duration_s > 0 and self.start_time_s is not None
                and obs.time_s - self.start_time_s >= c.max_duration_s):
            self.explorer.stop(f"time limit of {c.max_duration_s:g} s reached", rule="budget")
        else:
            if self.recorder is not None:
                self.recorder.clear()
            goal_before = self.explorer.goal
            self.explorer.step(obs)
            if self.explorer.goal is not None and self.explorer.goal is not goal_before:
                self._on_new_goal(obs)
        self._publish_trajectory()
        if self.explorer.finished:
            self._finish()

    def _on_new_goal(self, obs) -> None:
        g = self.explorer.goal
        self.goals.append((g.pose.x, g.pose.y, g.pose.yaw, float(g.score)))
        if self.recorder is not None and self._cand_pub.get_num_connections():
            self._cand_pub.publish(self._candidate_markers(*self.recorder.candidates()))
        if self._goal_pub.get_num_connections():
            self._goal_pub.publish(self._goal_markers(g))
        if self._mask_pub.get_num_connections() and self.recorder is not None:
            mask = self.recorder.view_mask(obs.occupancy, (g.pose.x, g.pose.y, g.pose.yaw))
            msg = OccupancyGridMsg()
            msg.header.frame_id = self.config.map_frame
            msg.header.stamp = self._stamp
            msg.info = map_metadata(obs.occupancy.geometry, self._stamp)
            msg.data = np.where(mask, 100, 0).astype(np.int8).reshape(-1)
            self._mask_pub.publish(msg)

    # -- outputs ------------------------------------------------------------------------------
    def _on_status(self, s) -> None:
        msg = ExplorationStatus()
        msg.header.stamp = to_time(s.time_s)
        msg.header.frame_id = self.config.map_frame
        msg.method = self.config.method
        msg.state = s.state
        msg.reason = s.reason
        msg.goals_sent, msg.goals_reached, msg.goals_failed = (s.goals_sent, s.goals_reached,
                                                               s.goals_failed)
        msg.path_length_m = s.path_length_m
        msg.coverage = s.coverage
        msg.average_entropy_nats = s.average_entropy
        msg.last_planning_time_s = s.planning_time_s
        msg.best_score = s.goal_score
        msg.has_goal = s.goal is not None
        if s.goal is not None:
            msg.goal.header = msg.header
            msg.goal.pose = pose2d_to_pose(*s.goal)
        self._status_pub.publish(msg)
        if s.event != "progress":
            rospy.loginfo("explorer: [%s] %s", s.state, s.reason)

    def _candidate_markers(self, poses: np.ndarray, scores: np.ndarray) -> MarkerArray:
        top = float(scores.max()) if len(scores) and scores.max() > 0 else 1.0
        pts = Marker()
        pts.header.frame_id = self.config.map_frame
        pts.header.stamp = self._stamp
        pts.ns = "candidates"
        pts.type = Marker.SPHERE_LIST
        pts.pose.orientation.w = 1.0
        pts.scale.x = pts.scale.y = pts.scale.z = 0.06
        heads = Marker()
        heads.header = pts.header
        heads.ns = "candidate_headings"
        heads.id = 1
        heads.type = Marker.LINE_LIST
        heads.pose.orientation.w = 1.0
        heads.scale.x = 0.01
        for (x, y, yaw), s in zip(poses, scores):
            col = _score_colour(s / top)
            pts.points.append(Point(x, y, 0.05))
            pts.colors.append(col)
            heads.points += [Point(x, y, 0.05),
                             Point(x + 0.15 * math.cos(yaw), y + 0.15 * math.sin(yaw), 0.05)]
            heads.colors += [col, col]
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = self.config.map_frame
        return MarkerArray(markers=[clear, pts, heads])

    def _goal_markers(self, goal) -> MarkerArray:
        arrow = Marker()
        arrow.header.frame_id = self.config.map_frame
        arrow.header.stamp = self._stamp
        arrow.ns = "goal"
        arrow.type = Marker.ARROW
        arrow.pose = pose2d_to_pose(goal.pose.x, goal.pose.y, goal.pose.yaw)
        arrow.pose.position.z = 0.1
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.5, 0.08, 0.08
        arrow.color = ColorRGBA(1.0, 0.2, 0.8, 1.0)
        text = Marker()
        text.header = arrow.header
        text.ns = "goal_score"
        text.id = 1
        text.type = Marker.TEXT_VIEW_FACING
        text.pose = pose2d_to_pose(goal.pose.x, goal.pose.y, 0.0)
        text.pose.position.z = 0.5
        text.scale.z = 0.25
        text.color = ColorRGBA(1.0, 1.0, 1.0, 1.0)
        text.text = f"{goal.score:.3f}"
        return MarkerArray(markers=[arrow, text])

    def _publish_trajectory(self) -> None:
        if not self._traj_pub.get_num_connections() or not self.trajectory:
            return
        msg = PathMsg()
        msg.header.frame_id = self.config.map_frame
        msg.header.stamp = self._stamp
        for t, x, y, yaw in self.trajectory:
            ps = PoseStamped()
            ps.header.frame_id = self.config.map_frame
            ps.header.stamp = to_time(t)
            ps.pose = pose2d_to_pose(x, y, yaw)
            msg.poses.append(ps)
        self._traj_pub.publish(msg)

    def summary(self) -> dict:
        """What exploration.json holds."""
        e = self.explorer
        t = e.tracker
        end = self.trajectory[-1][0] if self.trajectory else float("nan")
        m = self.metrics
        return {
            "method": self.config.method, "seed": self.config.seed, "scorer": self.config.scorer,
            "state": e.state.value, "reason": e.reason, "ending_rule": e.ending_rule,
            "goals_sent": t.goals_sent, "goals_reached": t.goals_reached,
            "goals_failed": t.goals_failed, "path_length_m": e.path_length_m,
            "start_time_s": self.start_time_s, "end_time_s": end,
            "duration_s": (end - self.start_time_s) if self.start_time_s is not None else None,
            "coverage": m.coverage if m is not None else None,
            "average_entropy_nats": m.average_entropy_nats if m is not None else None,
            "planning_times_s": list(e.planning_times_s),
            "goals": [{"x": x, "y": y, "yaw": yaw, "score": s} for x, y, yaw, s in self.goals],
            "coverage_history": [{"time_s": a, "coverage": b, "average_entropy_nats": c}
                                 for a, b, c in self.coverage_history],
        }

    def _finish(self) -> None:
        if self.finished_written:
            return
        self.finished_written = True
        c = self.config
        e = self.explorer
        rospy.loginfo("explorer: %s (%s); %d goals sent, %d reached, %d failed, %.1f m driven",
                      e.state.value, e.reason, e.tracker.goals_sent, e.tracker.goals_reached,
                      e.tracker.goals_failed, e.path_length_m)
        if c.output_dir:
            try:
                self.results_dir = self.write_results(c.output_dir)
                print(f"explorer: results written to {self.results_dir}", flush=True)
            except Exception as exc:
                rospy.logerr(f"explorer: writing results failed: {exc!r}")
        if c.shutdown_when_done:
            rospy.signal_shutdown("exploration finished")

    def write_results(self, output_dir: str) -> Path:
        """Save the semantic map (through the mapper's service), the trajectory and the summary."""
        from segue.ros.semantic_mapper_node import resolve_dir
        from segue.srv import SaveMap

        d = resolve_dir(output_dir)
        d.mkdir(parents=True, exist_ok=True)
        summary = self.summary()
        try:
            rospy.wait_for_service(self.config.save_map_service,
                                   timeout=self.config.save_map_timeout_s)
            res = rospy.ServiceProxy(self.config.save_map_service, SaveMap)(str(d))
            summary["map_files"] = list(res.files)
            if not res.success:
                rospy.logwarn(f"explorer: the semantic mapper did not save: {res.message}")
        except (rospy.ROSException, rospy.ServiceException) as exc:
            rospy.logwarn(f"explorer: no map saved: {exc}")
            summary["map_files"] = []
        traj = np.array(self.trajectory, dtype=np.float64).reshape(-1, 4)
        np.savetxt(d / "trajectory.csv", traj, delimiter=",", header="time_s,x_m,y_m,yaw_rad",
                   comments="", fmt="%.4f")
        self._plot(d / "trajectory.png", traj)
        (d / "exploration.json").write_text(json.dumps(json_safe(summary), indent=2) + "\n")
        return d

    def _plot(self, path: Path, traj: np.ndarray) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 6), dpi=120)
        occ = self._occupancy
        if occ is not None and occ.geometry.size:
            img = np.full(occ.geometry.shape, 0.75)
            img[occ.free_mask()] = 1.0
            img[occ.occupied_mask()] = 0.0
            x0, x1, y0, y1 = occ.geometry.extent_m
            ax.imshow(img, origin="lower", extent=(x0, x1, y0, y1), cmap="gray", vmin=0, vmax=1)
            rows, cols = np.nonzero(occ.known_mask())
            if len(rows):  # frame the known part of the map, with a margin
                g, pad = occ.geometry, 0.5
                xs, ys = g.cell_center(cols, rows)
                ax.set_xlim(xs.min() - pad, xs.max() + pad)
                ax.set_ylim(ys.min() - pad, ys.max() + pad)
        if len(traj):
            ax.plot(traj[:, 1], traj[:, 2], "-", color="tab:blue", lw=1.5, label="trajectory")
            ax.plot(traj[0, 1], traj[0, 2], "o", color="tab:green", label="start")
        if self.goals:
            g = np.array(self.goals)
            ax.plot(g[:, 0], g[:, 1], "x", color="tab:red", label="goals")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        cov = self.metrics.coverage if self.metrics is not None else float("nan")
        ax.set_title(f"{self.config.method}: {len(self.goals)} goals, "
                     f"{self.explorer.path_length_m:.1f} m, coverage {cov:.2f}")
        ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)

    # -- lifecycle services -------------------------------------------------------------------
    def _srv_start(self, _req) -> TriggerResponse:
        with self._lock:
            if self.explorer.state.value != "idle":
                return TriggerResponse(False, f"not idle ({self.explorer.state.value})")
            self.explorer.start()
        return TriggerResponse(True, "started")

    def _srv_stop(self, _req) -> TriggerResponse:
        with self._lock:
            if self.explorer.finished:
                return TriggerResponse(False, f"already {self.explorer.state.value}")
            self.explorer.stop("stopped on request (~stop)")
        return TriggerResponse(True, "stopped")

    def _srv_pause(self, _req) -> TriggerResponse:
        with self._lock:
            before = self.explorer.state.value
            self.explorer.pause()
            ok = self.explorer.state.value == "paused" and before != "paused"
        return TriggerResponse(ok, "paused" if ok else f"cannot pause in state {before}")

    def _srv_resume(self, _req) -> TriggerResponse:
        with self._lock:
            before = self.explorer.state.value
            self.explorer.resume()
            ok = before == "paused"
        return TriggerResponse(ok, "resumed" if ok else f"not paused ({before})")


def main() -> None:
    """Entry point of ``scripts/explorer``."""
    from segue.ros.params import exit_after_shutdown, load_private_config

    rospy.init_node("explorer")
    try:
        node = ExplorerNode(load_private_config(ExplorerNodeConfig))
    except (ConfigError, KeyError, ValueError) as exc:
        rospy.logfatal(f"explorer: {exc}")
        raise SystemExit(1) from exc
    rospy.spin()
    del node
    exit_after_shutdown()
