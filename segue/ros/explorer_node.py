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
``exploration.json`` beside it (:mod:`segue.results`, the same writer and figure helpers as the
evaluation); with ``shutdown_when_done`` the node then exits (a launch that marks it required
ends).

Faults (docs/ros_api.md, explorer):

* A failing step never stops the step timer: it is logged and counted; after
  ``max_step_failures`` failures in a row the exploration fails with the last error as reason.
* ``scorer: service``: a failed ``score_poses`` call is retried with exponential backoff (1 s
  doubling to ``score_service_retry_max_s``, wall time); meanwhile the in-process core scorer
  answers (``scorer_fallback``), or, without it, the explorer waits and says so, and fails the
  exploration after ``score_service_give_up_s``.
* A semantic mapper that stops publishing (no ``score_grid`` for ``score_grid_timeout_s`` of ROS
  time after the first) pauses the exploration with that reason; it resumes when a score grid
  arrives again (unless paused through ``~pause``).
* move_base lost while a goal is active (status silent for ``move_base_status_timeout_s`` wall
  seconds, or disconnected): the goal is held and re-sent when the server is back.
* Every ``checkpoint_period_s`` (ROS time; a clock that jumps back restarts the period) the node
  writes ``checkpoint_path``: state, trajectory, goals, blacklist, counters, start pose, the active
  goal and its actionlib id. A node restarted in the same launch (``resume_checkpoint``) takes
  them up, cancels the previous instance's goal on move_base by id and re-sends it (adopts it).
* On shutdown before the end (SIGINT, SIGTERM, a required node's death) it writes its results
  with ``"interrupted": true`` (the map is written by the semantic mapper's own
  ``save_on_shutdown``).
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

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
from segue.results import write_json, write_run_results
from segue.ros.conversions import (
    SemanticGrids,
    map_metadata,
    occupancy_from_msg,
    pose2d_to_pose,
    score_grid_from_msg,
    to_time,
    transform_to_T,
)
from segue.ros.navigation import ActionlibNavigationClient
from segue.transforms import T_to_pose2d

if TYPE_CHECKING:  # annotations only: segue.exploration is imported where it is used
    from segue.exploration import ExplorationInput
    from segue.exploration.scores import PoseScorerLike

SCORERS = ("core", "service")
RESUME_MODES = ("never", "same_run", "always")
CHECKPOINT_FORMAT = "segue.explorer_checkpoint"
#: explorer states in which a silent semantic mapper pauses the exploration
_ACTIVE_STATES = ("waiting", "planning", "navigating", "returning")
#: strategies with a camera view model (SegueConfig.view)
_VIEW_METHODS = ("segue-us", "segue-is", "noscore-us", "noscore-is")
#: which strategy parameter ``samples`` sets
_SAMPLES_KEY = {
    "segue-us": ("uniform", "num_samples"), "noscore-us": ("uniform", "num_samples"),
    "segue-is": ("importance", "samples_per_iteration"),
    "noscore-is": ("importance", "samples_per_iteration"),
    "rrg-nbv": (None, "samples_per_step"),
}


def _float_or_nan(v: Any) -> float:
    """A checkpoint's number (strict JSON writes NaN as null)."""
    return float("nan") if v is None else float(v)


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
    #: SeGuE / No Score with the package's termination gates on top of the paper's tau (the
    #: visible-cells gate and the unobservable guard: segue.exploration.segue_strategy.GATED_SEGUE,
    #: as ``segue.episode --gates``); ``strategies`` entries win over them; false: tau alone
    gates: bool = False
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
    #: failed steps in a row (exceptions other than a score_poses outage) before the exploration
    #: fails with the last error as its reason
    max_step_failures: int = 5
    #: scorer service: answer with the in-process core scorer while score_poses is down
    scorer_fallback: bool = True
    score_service_retry_max_s: float = 30.0  #: longest wait between score_poses retries [s, wall]
    #: scorer service without fallback: fail the exploration after score_poses has been down
    #: this long [s, wall]
    score_service_give_up_s: float = 120.0
    #: pause while no score grid arrived for this long (after the first) [s, ROS time]; 0 = off
    score_grid_timeout_s: float = 15.0
    #: move_base counts as lost when its status is older than this [s, wall]; 0 = connections only
    move_base_status_timeout_s: float = 3.0
    #: write the explorer checkpoint this often [s, ROS time]; 0 = off
    checkpoint_period_s: float = 5.0
    checkpoint_path: str = "segue_explorer_checkpoint.json"  #: relative: under ROS_HOME
    #: take up the checkpoint at start: "same_run" (written in this launch, its /run_id: a
    #: respawned explorer), "always", "never"
    resume_checkpoint: str = "same_run"

    def __post_init__(self) -> None:
        check(self.scorer in SCORERS, f"scorer must be one of {list(SCORERS)}")
        check(self.samples >= 0, "samples must be >= 0 (0 = the strategy's default)")
        check(self.step_period_s > 0, "step_period_s must be > 0")
        check(self.max_duration_s >= 0, "max_duration_s must be >= 0")
        check(self.save_map_timeout_s >= 0, "save_map_timeout_s must be >= 0")
        check(self.max_step_failures >= 1, "max_step_failures must be >= 1")
        check(self.score_service_retry_max_s >= 1.0, "score_service_retry_max_s must be >= 1")
        check(self.score_service_give_up_s > 0, "score_service_give_up_s must be > 0")
        check(self.score_grid_timeout_s >= 0, "score_grid_timeout_s must be >= 0 (0 = off)")
        check(self.move_base_status_timeout_s >= 0, "move_base_status_timeout_s must be >= 0")
        check(self.checkpoint_period_s >= 0, "checkpoint_period_s must be >= 0 (0 = off)")
        check(self.resume_checkpoint in RESUME_MODES,
              f"resume_checkpoint must be one of {list(RESUME_MODES)}")
        check(bool(self.checkpoint_path), "checkpoint_path must not be empty")
        check(bool(self.map_frame) and bool(self.base_frame), "frames must not be empty")
        for name in ("strategies", "explorer", "view"):
            check(isinstance(getattr(self, name), dict), f"{name} must be a mapping")
        check(not self.gates or self.method.split("-")[0] in ("segue", "noscore"),
              f"gates: only SeGuE and No Score have termination gates, not {self.method}")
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
        if self.gates:
            from segue.exploration.segue_strategy import GATED_SEGUE

            params = {**GATED_SEGUE, **params}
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
        if not getattr(res, "success", True):  # the scorer says why (ScorePoses success/message)
            raise rospy.ServiceException(f"{self.service}: {res.message}")
        if not (len(res.scores) == len(res.visible_counts) == len(res.score_sums) == len(poses)):
            raise ValueError(f"score_poses answered {len(res.scores)} scores for {len(poses)} "
                             "poses")
        mean = np.asarray(res.scores, np.float64)
        count = np.asarray(res.visible_counts, np.int64)
        total = np.asarray(res.score_sums, np.float64)
        extra = self._extra_converged(converged)
        if extra is not None:
            grid = occupancy
            if self.seal:
                from segue.core import seal_wall_gaps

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
            from segue.core import seal_wall_gaps

            occupancy = seal_wall_gaps(occupancy)
        return np.asarray(view_mask(occupancy, tuple(float(v) for v in pose), self.view_config),
                          dtype=bool)


class ScorerUnavailable(RuntimeError):
    """score_poses is down and no fallback scorer answers."""


#: what a failed score_poses call raises (ROSException covers "unavailable" and shutdown;
#: ValueError a response of the wrong length)
_SERVICE_ERRORS = (rospy.ServiceException, rospy.ROSException, OSError, ValueError)


class ResilientScorer:
    """The ``score_poses`` service scorer, retried with exponential backoff.

    A failed call is logged and counted; the next try waits ``retry_min_s`` doubling up to
    ``retry_max_s`` (``clock``: wall seconds). Until then (and for the failed call itself) the
    fallback scorer, built on first use by ``fallback_factory()``, answers; without a factory
    :class:`ScorerUnavailable` says why and when the next try is.
    """

    def __init__(self, primary, fallback_factory=None, retry_min_s: float = 1.0,
                 retry_max_s: float = 30.0, clock=time.monotonic) -> None:
        self.primary = primary
        self._fallback_factory = fallback_factory
        self._fallback = None
        self.retry_min_s = float(retry_min_s)
        self.retry_max_s = float(retry_max_s)
        self.clock = clock
        self.failures = 0  #: failed calls in a row
        self.total_failures = 0
        self.fallback_calls = 0
        self.down_since: float | None = None  #: clock time of the first failure in a row
        self.retry_at = -math.inf
        self.last_error = ""

    def _call(self, method: str, *args):
        now = self.clock()
        if now >= self.retry_at:
            try:
                result = getattr(self.primary, method)(*args)
            except _SERVICE_ERRORS as exc:
                self.failures += 1
                self.total_failures += 1
                if self.down_since is None:
                    self.down_since = now
                delay = min(self.retry_min_s * 2.0 ** (self.failures - 1), self.retry_max_s)
                self.retry_at = now + delay
                self.last_error = str(exc) or type(exc).__name__
                rospy.logwarn(f"explorer: score_poses failed ({self.failures} in a row: "
                              f"{self.last_error}); next try in {delay:.0f} s"
                              + ("; the in-process scorer answers meanwhile"
                                 if self._fallback_factory is not None else ""))
            else:
                if self.failures:
                    rospy.loginfo(f"explorer: score_poses answers again after {self.failures} "
                                  "failed calls")
                self.failures = 0
                self.down_since = None
                self.retry_at = -math.inf
                return result
        if self._fallback_factory is None:
            raise ScorerUnavailable(
                f"score_poses unavailable for {now - (self.down_since or now):.0f} s "
                f"({self.last_error}); next try in {max(self.retry_at - now, 0.0):.0f} s")
        if self._fallback is None:
            self._fallback = self._fallback_factory()
        self.fallback_calls += 1
        return getattr(self._fallback, method)(*args)

    def score(self, occupancy, score_grid, converged, poses):
        return self._call("score", occupancy, score_grid, converged, poses)

    def score_headings(self, occupancy, score_grid, converged, positions, yaws):
        return self._call("score_headings", occupancy, score_grid, converged, positions, yaws)

    def view_mask(self, occupancy, pose):
        return self.primary.view_mask(occupancy, pose)


def _score_colour(s: float) -> ColorRGBA:
    """Blue (0) -> green -> red (1)."""
    s = float(np.clip(s, 0.0, 1.0))
    return ColorRGBA(float(np.clip(2 * s - 1, 0, 1)), float(1 - abs(2 * s - 1)),
                     float(np.clip(1 - 2 * s, 0, 1)), 1.0)


def status_log_line(s) -> str | None:
    """The INFO line of an explorer status, or None: only transitions are logged. A plan is
    recorded twice, as its "plan" record and as the transition that follows it with the same
    reason; logging both printed every decision twice."""
    if s.event != "transition":
        return None
    return f"explorer: [{s.state}] {s.reason}"


class ExplorerNode:
    """See the module docstring."""

    def __init__(self, config: ExplorerNodeConfig, client=None, run_id: str | None = None
                 ) -> None:
        """``client`` (a NavigationClient) and ``run_id`` (default: the launch's ``/run_id``)
        may be given (tests); else they are built."""
        from segue.config import from_dict
        from segue.exploration import Explorer, make_strategy
        from segue.exploration.scores import core_scorer_factory

        self.config = c = config
        self.run_id = run_id if run_id is not None else str(rospy.get_param("/run_id", ""))
        self._lock = threading.RLock()
        self.recorder: RecordingScorer | None = None
        self.service_scorer: ResilientScorer | None = None

        def factory(view, min_visible_cells, num_threads):
            inner: PoseScorerLike
            if c.scorer == "service":
                fallback = ((lambda: core_scorer_factory(view, min_visible_cells, num_threads))
                            if c.scorer_fallback else None)
                inner = self.service_scorer = ResilientScorer(
                    ServiceScorer(c.score_poses_service, view), fallback,
                    retry_max_s=c.score_service_retry_max_s)
            else:
                inner = core_scorer_factory(view, min_visible_cells, num_threads)
            self.recorder = RecordingScorer(inner, min_visible_cells)
            return self.recorder

        self.strategy = make_strategy(c.method, c.strategy_params(), seed=c.seed,
                                      scorer_factory=factory)
        self.client = client if client is not None else ActionlibNavigationClient(
            c.action_ns, c.map_frame, status_timeout_s=c.move_base_status_timeout_s)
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
        # faults
        self.step_failures = 0  #: failed steps in a row
        self.step_errors = 0  #: failed steps in all
        self.last_step_error = ""
        self._score_rx_s: float | None = None  # ROS time the last score grid arrived
        self.mapper_stale = ""  #: why the exploration is paused for the mapper ("" = it is not)
        self._auto_paused = False
        self.mapper_stale_pauses = 0
        self._last_checkpoint_s: float | None = None
        self.checkpoints_written = 0
        self.resumed_from: Path | None = None
        self._adopt: tuple | None = None  # (Goal or None, action goal id, state) to take over
        self.interrupted = False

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
        restored = c.resume_checkpoint != "never" and self._resume()
        self._timer = rospy.Timer(rospy.Duration(c.step_period_s), self._on_timer)
        rospy.on_shutdown(self._on_shutdown)
        if c.autostart and not restored:
            self.explorer.start()
        rospy.loginfo("explorer: method %s (seed %d), scorer %s, move_base action '%s'%s",
                      c.method, c.seed, c.scorer, c.action_ns,
                      "" if c.autostart else "; waiting for ~start")

    # -- inputs -------------------------------------------------------------------------------
    def _on_map(self, msg) -> None:
        self._occ_msg = msg

    def _on_score(self, msg) -> None:
        self._score_msg = msg
        try:
            self._score_rx_s = rospy.Time.now().to_sec()
        except rospy.ROSException:  # time not initialised (never in a running node)
            self._score_rx_s = None

    def _on_metrics(self, msg: MapMetrics) -> None:
        self.metrics = msg

    def _observation(self) -> tuple[ExplorationInput | None, str]:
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
        if self.service_scorer is not None:  # the nodelet's own converged grid, for the guard
            self.service_scorer.primary.base_converged = grids.converged
        return ExplorationInput(occ, grids.score, grids.converged, grids.has_feature, pose,
                                now), ""

    # -- the loop -----------------------------------------------------------------------------
    def _on_timer(self, _event) -> None:
        """The step timer's callback: nothing raised here may end rospy's Timer thread (it
        would never fire again while the process and ``~status`` live on)."""
        with self._lock:
            try:
                self._step()
                self.step_failures = 0
            except ScorerUnavailable as exc:
                self._scorer_unavailable(exc)
            except Exception as exc:
                self._step_failed(exc)

    def _step_failed(self, exc: Exception) -> None:
        import traceback

        self.step_failures += 1
        self.step_errors += 1
        self.last_step_error = repr(exc)
        n, limit = self.step_failures, self.config.max_step_failures
        rospy.logerr(f"explorer: step failed ({n} in a row, the exploration fails at {limit}): "
                     f"{exc!r}\n{traceback.format_exc(limit=4)}")
        if n >= limit:
            self._fail_now(f"{n} explorer steps failed in a row (last: {exc!r})")

    def _scorer_unavailable(self, exc: ScorerUnavailable) -> None:
        sc = self.service_scorer
        down = 0.0 if sc is None or sc.down_since is None else sc.clock() - sc.down_since
        if down >= self.config.score_service_give_up_s:
            self._fail_now(f"the pose scorer service is unavailable: {exc}")
        else:
            rospy.logwarn_throttle(5.0, f"explorer: waiting for the pose scorer: {exc}")

    def _fail_now(self, reason: str) -> None:
        """Fail the exploration with ``reason`` and write the results; never raises."""
        try:
            self.explorer.fail(reason)
        except Exception as exc:  # cancelling the goal may fail too (move_base gone)
            rospy.logerr(f"explorer: failing the exploration: {exc!r}")
            self.explorer.state = type(self.explorer.state)("failed")
            self.explorer.reason = reason
        try:
            self._finish()
        except Exception as exc:
            rospy.logerr(f"explorer: finishing failed: {exc!r}")

    def _mapper_silence(self, now_s: float) -> str:
        """Why the semantic mapper counts as stopped ("" while it publishes)."""
        timeout = self.config.score_grid_timeout_s
        rx = self._score_rx_s
        if timeout <= 0 or rx is None:
            return ""
        if now_s < rx:  # the clock jumped back: count from now
            self._score_rx_s = now_s
            return ""
        if now_s - rx <= timeout:
            return ""
        return (f"the semantic mapper stopped publishing: no score grid for {now_s - rx:.0f} s "
                f"(score_grid_timeout_s {timeout:g} s); paused until it publishes again")

    def _watch_mapper(self, now_s: float) -> bool:
        """Pause while the mapper is silent, resume when it is back. True while paused for it."""
        e = self.explorer
        why = self._mapper_silence(now_s)
        if why:
            if e.state.value in _ACTIVE_STATES:
                e.pause(why)
                self._auto_paused = True
                self.mapper_stale_pauses += 1
            elif self._auto_paused and e.state.value == "paused":
                e.reason = why
            self.mapper_stale = why if self._auto_paused else ""
            return self._auto_paused
        self.mapper_stale = ""
        if self._auto_paused:
            self._auto_paused = False
            if e.state.value == "paused":
                e.resume("the semantic mapper publishes again; resumed")
        return False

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
        elif self._watch_mapper(obs.time_s):
            rospy.logwarn_throttle(10.0, f"explorer: {self.mapper_stale}")
            self.explorer.step(obs)  # paused: only records progress
        else:
            self._take_over(obs)
            if self.recorder is not None:
                self.recorder.clear()
            goal_before = self.explorer.goal
            self.explorer.step(obs)
            if self.explorer.goal is not None and self.explorer.goal is not goal_before:
                self._on_new_goal(obs)
        self._publish_trajectory()
        self._maybe_checkpoint(obs.time_s)
        if self.explorer.finished:
            self._finish()

    def _on_new_goal(self, obs: ExplorationInput) -> None:
        g = self.explorer.goal
        assert g is not None  # called when the explorer took a new goal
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
        line = status_log_line(s)
        if line is not None:
            rospy.loginfo(line)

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
            "interrupted": self.interrupted,
            "faults": self.fault_counts(),
        }

    def fault_counts(self) -> dict:
        """What went wrong on the way, and how often."""
        t = self.explorer.tracker
        sc = self.service_scorer
        return {
            "step_errors": self.step_errors, "last_step_error": self.last_step_error,
            "score_service_failures": sc.total_failures if sc is not None else 0,
            "score_fallback_calls": sc.fallback_calls if sc is not None else 0,
            "move_base_lost": t.server_losses, "goals_resent": t.goals_resent,
            "mapper_stale_pauses": self.mapper_stale_pauses,
            "resumed_from_checkpoint": str(self.resumed_from) if self.resumed_from else None,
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
        self._write_checkpoint()
        if c.output_dir:
            try:
                self.results_dir = self.write_results(c.output_dir)
                print(f"explorer: results written to {self.results_dir}", flush=True)
            except Exception as exc:
                rospy.logerr(f"explorer: writing results failed: {exc!r}")
        if c.shutdown_when_done:
            rospy.signal_shutdown("exploration finished")

    def write_results(self, output_dir: str, save_map: bool = True) -> Path:
        """Save the semantic map (through the mapper's service, unless ``save_map`` is false),
        the trajectory and the summary (:func:`segue.results.write_run_results`)."""
        from segue.ros.semantic_mapper_node import resolve_dir
        from segue.srv import SaveMap

        d = resolve_dir(output_dir)
        d.mkdir(parents=True, exist_ok=True)
        summary = self.summary()
        summary["map_files"] = []
        if save_map:
            try:
                rospy.wait_for_service(self.config.save_map_service,
                                       timeout=self.config.save_map_timeout_s)
                res = rospy.ServiceProxy(self.config.save_map_service, SaveMap)(str(d))
                summary["map_files"] = list(res.files)
                if not res.success:
                    rospy.logwarn(f"explorer: the semantic mapper did not save: {res.message}")
            except (rospy.ROSException, rospy.ServiceException) as exc:
                rospy.logwarn(f"explorer: no map saved: {exc}")
        cov = self.metrics.coverage if self.metrics is not None else float("nan")
        title = (f"{self.config.method}: {len(self.goals)} goals, "
                 f"{self.explorer.path_length_m:.1f} m, coverage {cov:.2f}")
        write_run_results(d, summary, self.trajectory, self._occupancy,
                          [g[:2] for g in self.goals], title)
        return d

    # -- the node's own checkpoint -----------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """Everything a restarted explorer takes up (see the module docstring)."""
        e = self.explorer
        t = e.tracker
        g = e.goal
        sp = e.start_pose
        goal_id = getattr(self.client, "goal_id", "")
        return {
            "format": CHECKPOINT_FORMAT, "version": 1, "run_id": self.run_id,
            "method": self.config.method, "seed": self.config.seed,
            "time_s": self.trajectory[-1][0] if self.trajectory else None,
            "state": e.state.value, "reason": e.reason, "done_reason": e.done_reason,
            "start_pose": None if sp is None else [sp.x, sp.y, sp.yaw],
            "start_time_s": self.start_time_s, "path_length_m": e.path_length_m,
            "goals_sent": t.goals_sent, "goals_reached": t.goals_reached,
            "goals_failed": t.goals_failed, "consecutive_failures": t.consecutive_failures,
            "last_failure": t.last_failure,
            "blacklist": [list(b) for b in t.blacklist.entries],
            "goal": (None if g is None else
                     {"x": g.pose.x, "y": g.pose.y, "yaw": g.pose.yaw, "score": g.score}),
            "action_goal_id": goal_id if t.active else "",
            "planning_times_s": list(e.planning_times_s),
            "trajectory": [list(r) for r in self.trajectory],
            "goals": [list(r) for r in self.goals],
            "coverage_history": [list(r) for r in self.coverage_history],
        }

    def _checkpoint_file(self) -> Path:
        from segue.ros.semantic_mapper_node import resolve_dir

        return resolve_dir(self.config.checkpoint_path)

    def _write_checkpoint(self) -> bool:
        if self.config.checkpoint_period_s <= 0 or self.explorer.state.value == "idle":
            return False
        try:
            write_json(self._checkpoint_file(), self.checkpoint_state())
        except (OSError, TypeError, ValueError) as exc:
            rospy.logwarn_throttle(30.0, f"explorer: checkpoint failed: {exc}")
            return False
        self.checkpoints_written += 1
        return True

    def _maybe_checkpoint(self, now_s: float) -> None:
        period = self.config.checkpoint_period_s
        last = self._last_checkpoint_s
        if period <= 0:
            return
        if last is not None and last <= now_s < last + period:
            return
        # first, due, or the clock jumped back (a bag loop, a sim restart): write now
        self._last_checkpoint_s = now_s
        self._write_checkpoint()

    def _resume(self) -> bool:
        """Take up the checkpoint if ``resume_checkpoint`` allows it; True when it did."""
        import json

        from segue.exploration.explorer import ExplorerState
        from segue.exploration.types import Goal
        from segue.navigation import Pose2D

        c = self.config
        path = self._checkpoint_file()
        if not path.is_file():
            return False
        try:
            d = json.loads(path.read_text())
            if not isinstance(d, dict) or d.get("format") != CHECKPOINT_FORMAT:
                raise ValueError(f"not a {CHECKPOINT_FORMAT} file")
        except (OSError, ValueError) as exc:
            rospy.logwarn(f"explorer: checkpoint {path} ignored: {exc}")
            return False
        if c.resume_checkpoint == "same_run" and (not self.run_id
                                                  or d.get("run_id") != self.run_id):
            rospy.loginfo("explorer: checkpoint %s is from another run; starting afresh", path)
            return False
        if d.get("state") in ("done", "failed"):
            rospy.loginfo("explorer: checkpoint %s is of a finished exploration; starting afresh",
                          path)
            return False
        if d.get("method") != c.method:
            rospy.logwarn(f"explorer: checkpoint {path} ignored: it is of method "
                          f"{d.get('method')!r}, this node runs {c.method!r}")
            return False
        e = self.explorer
        t = e.tracker
        try:
            self.trajectory = [(float(ts), float(x), float(y), float(yaw))
                               for ts, x, y, yaw in d["trajectory"]]
            self.goals = [(float(x), float(y), float(yaw), float(score))
                          for x, y, yaw, score in d["goals"]]
            self.coverage_history = [(_float_or_nan(ts), _float_or_nan(cov), _float_or_nan(ent))
                                     for ts, cov, ent in d["coverage_history"]]
            self.start_time_s = d.get("start_time_s")
            sp = d.get("start_pose")
            e.start_pose = None if sp is None else Pose2D(*(float(v) for v in sp))
            e.path_length_m = float(d.get("path_length_m") or 0.0)
            e.planning_times_s = [float(v) for v in d.get("planning_times_s", [])]
            e.done_reason = str(d.get("done_reason", ""))
            for name in ("goals_sent", "goals_reached", "goals_failed", "consecutive_failures"):
                setattr(t, name, int(d.get(name, 0)))
            t.last_failure = str(d.get("last_failure", ""))
            for x, y, r in d.get("blacklist", []):
                t.blacklist.add(float(x), float(y), float(r))
            g = d.get("goal")
            goal = None if g is None else Goal(Pose2D(float(g["x"]), float(g["y"]),
                                                      float(g["yaw"])),
                                               float(g["score"] if g["score"] is not None
                                                     else "nan"))
            state = ExplorerState(d["state"])
        except (KeyError, TypeError, ValueError) as exc:
            rospy.logwarn(f"explorer: checkpoint {path} ignored: malformed ({exc!r})")
            return False
        self.resumed_from = path
        reason = (f"restarted from the checkpoint {path.name} (state {state.value}, "
                  f"{t.goals_sent} goals sent, {len(t.blacklist)} blacklisted)")
        if state != ExplorerState.IDLE:
            e.start()
            self._adopt = (goal if state == ExplorerState.NAVIGATING else None,
                           str(d.get("action_goal_id", "")), state)
            if state == ExplorerState.PAUSED:
                e.pause(f"{reason}; it was paused")
        rospy.logwarn(f"explorer: {reason}")
        return True

    def _take_over(self, obs) -> None:
        """Once move_base is up after a restart: cancel the previous instance's goal by its id,
        and re-send it if the explorer was driving to it (and it is not blacklisted since)."""
        if self._adopt is None or not self.client.server_ready():
            return
        goal, goal_id, _state = self._adopt
        self._adopt = None
        cancel = getattr(self.client, "cancel_goal_id", None)
        if goal_id and cancel is not None:
            cancel(goal_id)
        e = self.explorer
        if goal is None or e.state.value != "waiting":
            return
        if e.tracker.blacklist.contains(np.array([[goal.pose.x, goal.pose.y]]))[0]:
            return
        p = goal.pose
        e.adopt(goal, obs.robot_pose, obs.time_s,
                f"restarted: adopted the goal ({p.x:.2f}, {p.y:.2f}, {p.yaw:.2f}) that was "
                "active on move_base")

    def _on_shutdown(self) -> None:
        """rospy's shutdown hook (SIGINT, SIGTERM, roslaunch ending a required node): write the
        checkpoint and, if the exploration did not finish, the results marked interrupted."""
        if not self._lock.acquire(timeout=20.0):
            print("explorer: a step is still running; results not written at shutdown",
                  flush=True)
            return
        try:
            if self.finished_written or self.explorer.state.value == "idle":
                return
            self.interrupted = True
            self._write_checkpoint()
            if self.config.output_dir:
                self.results_dir = self.write_results(self.config.output_dir, save_map=False)
                print(f"explorer: interrupted ({self.explorer.state.value}); results written to "
                      f"{self.results_dir}", flush=True)
        except Exception as exc:
            print(f"explorer: writing results at shutdown failed: {exc!r}", flush=True)
        finally:
            self._lock.release()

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
            self._auto_paused = False  # the user's pause: a mapper that is back does not lift it
            before = self.explorer.state.value
            self.explorer.pause()
            ok = self.explorer.state.value == "paused" and before != "paused"
        return TriggerResponse(ok, "paused" if ok else f"cannot pause in state {before}")

    def _srv_resume(self, _req) -> TriggerResponse:
        with self._lock:
            self._auto_paused = False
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
