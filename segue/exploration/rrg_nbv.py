"""RRG-NBV: next-best-view exploration on a rapidly-exploring random graph, in 2D.

Equivalent in behaviour to RNE (``rrg_nbv_exploration``, Steinbrink et al.), on our occupancy grid:

* The graph lives across planning steps. Each step adds nodes RRG-style: a sample (uniform over
  the map, plus local samples within ``local_sampling_radius_m`` of the robot) is steered from
  its nearest node to at most ``max_edge_distance_m``; it is added if it is at least
  ``min_edge_distance_m`` from every node, its cell is reachable (free, with the robot's
  clearance, connected to the robot) and the straight edge to the nearest node stays in
  traversable cells; it is then connected to every node within ``max_edge_distance_m`` whose
  edge is clear. Nodes and edges that new obstacles invalidate are removed.
* A node's gain is the number of unknown cells seen from it by a 360-degree LiDAR model of range
  ``sensor_max_range_m`` (the C++ pose scorer with score 1 on unknown cells). A node whose gain
  falls below ``min_view_score`` times the maximum possible gain (the cells of the sensor's
  annulus) is *explored* for good.
* The utility of an active node is ``gain * exp(-distance_factor * cost)`` with ``cost`` its
  shortest path length along the graph from the robot's node (RNE's reward function); the goal is
  the node of highest utility, facing along the last graph edge. When no active node remains the
  graph is grown once more with ``idle_samples`` samples; if still none remain, exploration ends.
* The robot drives to each goal (RNE's "finish" mode); only a goal that the updated map has made
  unreachable is replaced while driving.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from segue.config import check
from segue.exploration.reachability import ReachabilityConfig, ReachableSet, compute_reachable
from segue.exploration.scores import ScorerFactory, ViewSettings, core_scorer_factory
from segue.exploration.types import Done, ExplorationInput, Goal, StrategyBase
from segue.grid import GridGeometry
from segue.navigation import Pose2D


@dataclass(frozen=True)
class RrgNbvConfig:
    """RRG-NBV parameters (names after RNE's where they exist)."""

    sensor_max_range_m: float = 5.0  #: LiDAR range for the gain [m] (RNE sensor_max_range)
    sensor_min_range_m: float = 0.0  #: LiDAR minimum range [m]
    min_view_score: float = 0.01  #: fraction of the max possible gain below which a node is done
    min_edge_distance_m: float = 0.5  #: no two nodes closer than this [m]
    max_edge_distance_m: float = 1.5  #: longest edge [m]
    local_sampling_radius_m: float = 3.0  #: local samples around the robot [m] (0 = none)
    samples_per_step: int = 60  #: uniform samples per planning step
    local_samples_per_step: int = 40  #: local samples per planning step
    idle_samples: int = 400  #: extra samples when no active node is left, before giving up
    distance_factor: float = 0.25  #: lambda of the reward gain * exp(-lambda * path length) [1/m]
    max_nodes: int = 3000  #: the graph stops growing here
    scorer_threads: int = 1  #: OpenMP threads of the C++ gain scorer (0 = all cores)
    #: while driving, replan when no reachable cell is left within this distance of the goal
    #: node (the map grew an obstacle around it); negative: never
    replan_unreachable_goal_m: float = 0.2
    reachability: ReachabilityConfig = field(default_factory=ReachabilityConfig)

    def __post_init__(self) -> None:
        check(self.sensor_max_range_m > self.sensor_min_range_m >= 0.0,
              "need sensor_max_range_m > sensor_min_range_m >= 0")
        check(0.0 <= self.min_view_score < 1.0, "min_view_score must be in [0, 1)")
        check(0.0 < self.min_edge_distance_m < self.max_edge_distance_m,
              "need 0 < min_edge_distance_m < max_edge_distance_m")
        check(self.local_sampling_radius_m >= 0.0, "local_sampling_radius_m must be >= 0")
        check(self.samples_per_step >= 0 and self.local_samples_per_step >= 0,
              "samples per step must be >= 0")
        check(self.samples_per_step + self.local_samples_per_step >= 1,
              "at least one sample per step is needed")
        check(self.idle_samples >= 0, "idle_samples must be >= 0")
        check(self.distance_factor >= 0.0, "distance_factor must be >= 0")
        check(self.max_nodes >= 2, "max_nodes must be >= 2")
        check(self.scorer_threads >= 0, "scorer_threads must be >= 0")


def segments_clear(
    traversable: np.ndarray, g: GridGeometry, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    """Whether every cell on each segment a_i-b_i (map frame [m], (E, 2) each) is traversable,
    checked at steps of at most half a cell; bool (E,)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    if len(a) == 0:
        return np.zeros(0, dtype=bool)
    longest = float(np.max(np.hypot(*(b - a).T)))
    n = max(2, int(np.ceil(longest / (0.5 * g.resolution_m))) + 1)
    t = np.linspace(0.0, 1.0, n)
    pts = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]  # (E, n, 2)
    cx, cy = g.world_to_cell(pts[..., 0], pts[..., 1])
    inside = g.contains(cx, cy)
    ok = np.zeros(cx.shape, dtype=bool)
    ok[inside] = traversable[cy[inside], cx[inside]]
    return np.all(ok, axis=1)


class RrgNbvStrategy(StrategyBase):
    """Next-best-view exploration on a persistent random graph."""

    def __init__(
        self,
        config: RrgNbvConfig | None = None,
        seed: int = 0,
        scorer_factory: ScorerFactory | None = None,
        name: str = "rrg-nbv",
    ) -> None:
        self.config = config or RrgNbvConfig()
        self.name = name
        self.rng = np.random.default_rng(seed)
        # RNE's gain: unknown cells seen through unknown space (optimistic), 360 degrees
        view = ViewSettings(hfov_rad=2.0 * np.pi, min_range_m=self.config.sensor_min_range_m,
                            max_range_m=self.config.sensor_max_range_m,
                            unknown_is_transparent=True)
        self.scorer = (scorer_factory or core_scorer_factory)(view, 1, self.config.scorer_threads)
        self.nodes = np.zeros((0, 2))  #: (N, 2) node positions [m]
        self.alive = np.zeros(0, dtype=bool)
        self.explored = np.zeros(0, dtype=bool)
        self.gain = np.zeros(0)
        self.edges: dict[int, set[int]] = {}

    # -- graph ---------------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return int(self.alive.sum())

    def max_gain(self, resolution_m: float) -> float:
        """Cells in the sensor's annulus: the largest possible gain."""
        c = self.config
        return float(np.pi * (c.sensor_max_range_m**2 - c.sensor_min_range_m**2) / resolution_m**2)

    def _add_node(self, xy: np.ndarray) -> int:
        i = len(self.nodes)
        self.nodes = np.vstack([self.nodes, xy[None, :]])
        self.alive = np.append(self.alive, True)
        self.explored = np.append(self.explored, False)
        self.gain = np.append(self.gain, np.nan)
        self.edges[i] = set()
        return i

    def _connect(self, i: int, reach: ReachableSet) -> None:
        c = self.config
        d = np.hypot(*(self.nodes - self.nodes[i]).T)
        near = np.nonzero(self.alive & (d <= c.max_edge_distance_m))[0]
        near = near[near != i]
        clear = segments_clear(reach.traversable, reach.geometry,
                               np.repeat(self.nodes[i][None, :], len(near), axis=0),
                               self.nodes[near])
        for j in near[clear]:
            self.edges[i].add(int(j))
            self.edges[int(j)].add(i)

    def _remove_node(self, i: int) -> None:
        self.alive[i] = False
        for j in self.edges.pop(i, set()):
            self.edges.get(j, set()).discard(i)
        self.edges[i] = set()

    def _prune(self, reach: ReachableSet) -> None:
        if len(self.nodes) == 0:
            return
        ok = reach.contains(self.nodes)
        for i in np.nonzero(self.alive & ~ok)[0]:
            self._remove_node(int(i))
        pairs = np.array([(i, j) for i, nb in self.edges.items() for j in nb if j > i],
                         dtype=np.int64).reshape(-1, 2)
        if len(pairs) == 0:
            return
        clear = segments_clear(reach.traversable, reach.geometry, self.nodes[pairs[:, 0]],
                               self.nodes[pairs[:, 1]])
        for i, j in pairs[~clear]:
            self.edges[int(i)].discard(int(j))
            self.edges[int(j)].discard(int(i))

    def _ensure_robot_node(self, robot_xy: np.ndarray, reach: ReachableSet) -> int:
        """Index of the node the robot stands at (adding it if needed)."""
        c = self.config
        start = reach.nearest(robot_xy[None, :])[0]
        alive = np.nonzero(self.alive)[0]
        if len(alive):
            d = np.hypot(*(self.nodes[alive] - start).T)
            k = int(np.argmin(d))
            if d[k] < c.min_edge_distance_m and segments_clear(
                reach.traversable, reach.geometry, start, self.nodes[alive[k]]
            )[0]:
                return int(alive[k])
        i = self._add_node(start)
        self._connect(i, reach)
        return i

    def _grow(self, n_global: int, n_local: int, robot_xy: np.ndarray,
              reach: ReachableSet) -> int:
        c = self.config
        x0, x1, y0, y1 = reach.geometry.extent_m
        samples = [np.column_stack([self.rng.uniform(x0, x1, n_global),
                                    self.rng.uniform(y0, y1, n_global)])]
        if n_local and c.local_sampling_radius_m > 0:
            r = c.local_sampling_radius_m * np.sqrt(self.rng.uniform(0, 1, n_local))
            a = self.rng.uniform(-np.pi, np.pi, n_local)
            samples.append(robot_xy + np.column_stack([r * np.cos(a), r * np.sin(a)]))
        added = 0
        for q in np.concatenate(samples):
            if self.n_nodes >= c.max_nodes:
                break
            alive = np.nonzero(self.alive)[0]
            d = np.hypot(*(self.nodes[alive] - q).T)
            k = int(np.argmin(d))
            near = self.nodes[alive[k]]
            if d[k] > c.max_edge_distance_m:
                q = near + (q - near) * (c.max_edge_distance_m / d[k])
                d = np.hypot(*(self.nodes[alive] - q).T)
            if d.min() < c.min_edge_distance_m or not reach.contains(q[None, :])[0]:
                continue
            if not segments_clear(reach.traversable, reach.geometry, near, q)[0]:
                continue
            i = self._add_node(q)
            self._connect(i, reach)
            added += 1
        return added

    def _update_gains(self, obs: ExplorationInput) -> None:
        todo = np.nonzero(self.alive & ~self.explored)[0]
        if len(todo) == 0:
            return
        occ = obs.occupancy
        unknown = np.ascontiguousarray((~occ.known_mask()).astype(np.float32))
        converged = np.zeros(occ.geometry.shape, dtype=np.uint8)
        poses = np.column_stack([self.nodes[todo], np.zeros(len(todo))])
        r = self.scorer.score(occ, unknown, converged, np.ascontiguousarray(poses))
        self.gain[todo] = np.asarray(r.total, dtype=np.float64)
        limit = self.config.min_view_score * self.max_gain(occ.resolution_m)
        self.explored[todo] = self.gain[todo] < limit

    def _graph_distances(self, source: int) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.nodes)
        rows, cols, w = [], [], []
        for i, nbrs in self.edges.items():
            for j in nbrs:
                rows.append(i)
                cols.append(j)
                w.append(float(np.hypot(*(self.nodes[i] - self.nodes[j]))))
        m = csr_matrix((w, (rows, cols)), shape=(n, n))
        dist, pred = dijkstra(m, directed=False, indices=source, return_predecessors=True)
        return dist, pred

    # -- strategy ------------------------------------------------------------------------
    def next_goal(self, obs: ExplorationInput) -> Goal | Done:
        c = self.config
        robot_xy = np.asarray(obs.robot_pose[:2], dtype=np.float64)
        reach = compute_reachable(obs.occupancy, obs.robot_pose[:2], c.reachability)
        if reach.empty:
            return Done("no reachable space around the robot", rule="no_reachable_pose")
        self._prune(reach)
        root = self._ensure_robot_node(robot_xy, reach)
        self._grow(c.samples_per_step, c.local_samples_per_step, robot_xy, reach)
        goal = self._choose(obs, root, reach)
        if goal is None and c.idle_samples > 0:
            n_local = c.idle_samples // 2 if c.local_sampling_radius_m > 0 else 0
            self._grow(c.idle_samples - n_local, n_local, robot_xy, reach)
            goal = self._choose(obs, root, reach)
        info = {"n_nodes": self.n_nodes,
                "n_active": int((self.alive & ~self.explored).sum())}
        if goal is None:
            return Done("no graph node with gain above min_view_score is left", info,
                        rule="no_gain")
        goal.info.update(info)
        return goal

    def reconsider(self, obs: ExplorationInput, goal: Goal) -> Goal | Done | None:
        tol = self.config.replan_unreachable_goal_m
        if tol < 0:
            return None
        reach = compute_reachable(obs.occupancy, obs.robot_pose[:2], self.config.reachability)
        if reach.empty:
            return None
        xy = np.array([[goal.pose.x, goal.pose.y]])
        if np.hypot(*(reach.nearest(xy)[0] - xy[0])) <= tol:
            return None
        return self.next_goal(obs)

    def _choose(self, obs: ExplorationInput, root: int, reach: ReachableSet) -> Goal | None:
        self._update_gains(obs)
        dist, pred = self._graph_distances(root)
        cand = self.alive & ~self.explored & np.isfinite(dist)
        if len(obs.blacklist):
            cand &= ~obs.blacklist.contains(self.nodes)
        cand[root] = False  # the robot is already there
        if not cand.any():
            return None
        utility = np.where(cand, self.gain * np.exp(-self.config.distance_factor * dist), -np.inf)
        k = int(np.argmax(utility))
        p = int(pred[k])
        prev = self.nodes[p] if p >= 0 else np.asarray(obs.robot_pose[:2])
        yaw = float(np.arctan2(*(self.nodes[k] - prev)[::-1]))
        x, y = self.nodes[k]
        return Goal(Pose2D(float(x), float(y), yaw), float(utility[k]),
                    {"gain_cells": float(self.gain[k]), "path_cost_m": float(dist[k]),
                     "node": k})

