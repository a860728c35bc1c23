"""Reachable pose samplers: uniform (US) and iterative importance sampling (IS).

Both draw poses (x [m], y [m], yaw [rad]) and keep only those whose cell is in a
:class:`~segue.exploration.reachability.ReachableSet`. Both are seeded through the
``numpy.random.Generator`` passed in, so a planning step is deterministic for a seed.

Uniform: positions uniform over the grid's extent, yaw uniform in [-pi, pi); unreachable draws
are rejected until ``n`` poses are kept or ``max_draws_per_sample * n`` draws have been made
(then ``exhausted`` is set and fewer poses are returned). The result is uniform over the
reachable area.

Importance (particle-filter style optimisation): iteration 1 draws ``samples_per_iteration``
uniform poses and scores them; each further iteration fits a :class:`~segue.exploration.gmm.
PoseMixture` to the previous iteration's poses with weights proportional to their scores
(weighted EM, von Mises yaw), draws the same number of new poses from it under the same
reachability test (topping up with uniform poses if the mixture's draws run out of budget), and
scores them. After the last iteration a final mixture is fitted to the last scored set; each
component mean is moved to the nearest reachable cell if needed and scored; the answer is the
component mean with the highest score. (If every component mean scores 0, for instance because
each sees fewer than the minimum number of cells, while some sample scored higher, that sample
is the answer.) ``iterations`` counts sampling rounds including the uniform one: the paper's
"2 iterations of 50" scores 50 uniform poses, then 50 mixture poses, then the K means.

Samplers are chosen by name from :data:`SAMPLERS` (``"uniform"``, ``"importance"``): the factory
registered as ``name`` takes that sampler's Config (``SegueConfig.<name>``) and returns a
:data:`PoseSampler`, ``(reachable set, score function, rng) -> SamplerResult``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable  # subscripted at run time (aliases): collections.abc on 3.9+ only

import numpy as np

from segue.config import check
from segue.exploration.gmm import PoseMixture, fit_pose_mixture
from segue.exploration.reachability import ReachableSet
from segue.registry import Registry

#: ``score_fn(poses (K, 3)) -> scores (K,)``
ScoreFn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class UniformSamplerConfig:
    """Uniform sampling (US)."""

    #: reachable poses to score per planning step (the paper's Table I: 200, the row of its
    #: Table II that its Table I repeats)
    num_samples: int = 200
    max_draws_per_sample: float = 50.0  #: budget: at most this many draws per requested pose

    def __post_init__(self) -> None:
        check(self.num_samples >= 1, "num_samples must be >= 1")
        check(self.max_draws_per_sample >= 1.0, "max_draws_per_sample must be >= 1")


@dataclass(frozen=True)
class ImportanceSamplerConfig:
    """Iterative importance sampling (IS) with a pose Gaussian mixture."""

    samples_per_iteration: int = 50  #: poses scored per iteration (paper's best: 50)
    iterations: int = 2  #: sampling rounds including the first, uniform one (paper's best: 2)
    n_components: int = 3  #: mixture components
    min_std_m: float = 0.1  #: covariance floor of each component's position [m]
    em_max_iter: int = 30  #: EM iterations per fit
    max_kappa: float = 50.0  #: cap on the von Mises concentration of the yaw
    max_draws_per_sample: float = 50.0  #: draw budget per requested pose (mixture and uniform)

    def __post_init__(self) -> None:
        check(self.samples_per_iteration >= 2, "samples_per_iteration must be >= 2")
        check(self.iterations >= 1, "iterations must be >= 1")
        check(self.n_components >= 1, "n_components must be >= 1")
        check(self.min_std_m > 0.0, "min_std_m must be > 0")
        check(self.em_max_iter >= 1, "em_max_iter must be >= 1")
        check(self.max_kappa > 0.0, "max_kappa must be > 0")
        check(self.max_draws_per_sample >= 1.0, "max_draws_per_sample must be >= 1")


@dataclass
class SampleSet:
    """Poses (K, 3) kept out of ``n_drawn`` draws for ``n_requested`` wanted."""

    poses: np.ndarray
    n_requested: int
    n_drawn: int

    @property
    def exhausted(self) -> bool:
        """True when the draw budget ran out before ``n_requested`` poses were found."""
        return len(self.poses) < self.n_requested


def sample_uniform(
    reach: ReachableSet, n: int, rng: np.random.Generator, max_draws_per_sample: float = 50.0
) -> SampleSet:
    """Up to ``n`` reachable poses drawn uniformly over the grid extent (rejection sampling)."""
    budget = int(np.ceil(max_draws_per_sample * n))
    if n <= 0 or reach.empty:
        return SampleSet(np.zeros((0, 3)), max(n, 0), 0)
    x0, x1, y0, y1 = reach.geometry.extent_m
    p_accept = reach.count / reach.geometry.size
    kept: list[np.ndarray] = []
    got = drawn = 0
    while got < n and drawn < budget:
        batch = int(min(budget - drawn, max(16, np.ceil(1.25 * (n - got) / p_accept))))
        draws = np.column_stack(
            [
                rng.uniform(x0, x1, batch),
                rng.uniform(y0, y1, batch),
                rng.uniform(-np.pi, np.pi, batch),
            ]
        )
        okmask = reach.contains(draws[:, :2])
        take = draws[okmask][: n - got]
        # Count draws only up to the last one kept, as a one-at-a-time sampler would.
        if len(take) == n - got:
            used = int(np.nonzero(okmask)[0][len(take) - 1]) + 1
        else:
            used = batch
        kept.append(take)
        got += len(take)
        drawn += used
    poses = np.concatenate(kept) if kept else np.zeros((0, 3))
    return SampleSet(poses, n, drawn)


def sample_mixture(
    reach: ReachableSet,
    mixture: PoseMixture,
    n: int,
    rng: np.random.Generator,
    max_draws_per_sample: float = 50.0,
) -> SampleSet:
    """Up to ``n`` reachable poses drawn from ``mixture`` (rejection of unreachable draws)."""
    budget = int(np.ceil(max_draws_per_sample * n))
    kept: list[np.ndarray] = []
    got = drawn = 0
    batch = max(16, 2 * n)
    while got < n and drawn < budget:
        b = min(batch, budget - drawn)
        draws = mixture.sample(b, rng)
        ok = draws[reach.contains(draws[:, :2])]
        kept.append(ok[: n - got])
        got += len(kept[-1])
        drawn += b
    poses = np.concatenate(kept) if kept else np.zeros((0, 3))
    return SampleSet(poses, n, drawn)


@dataclass
class ImportanceResult:
    """Everything an importance-sampling step produced."""

    best_pose: np.ndarray | None  #: (3,) the answer, None when nothing reachable was sampled
    best_score: float
    poses: np.ndarray  #: (N, 3) every scored sample, in order
    scores: np.ndarray  #: (N,)
    iteration: np.ndarray  #: (N,) the round (0 = uniform) each sample came from
    mixture: PoseMixture | None = None
    component_poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    component_scores: np.ndarray = field(default_factory=lambda: np.zeros(0))
    n_drawn: int = 0
    n_uniform_fallback: int = 0  #: poses that came from uniform top-ups
    exhausted: bool = False  #: some round could not find its poses within the budget
    answer: str = "none"  #: "component_mean", "best_sample" or "none"

    @property
    def max_score(self) -> float:
        """Highest score of any scored pose (samples and component means); 0 if none."""
        vals = [self.scores.max()] if len(self.scores) else []
        if len(self.component_scores):
            vals.append(self.component_scores.max())
        return float(max(vals)) if vals else 0.0


def importance_sample(
    reach: ReachableSet,
    score_fn: ScoreFn,
    rng: np.random.Generator,
    config: ImportanceSamplerConfig,
) -> ImportanceResult:
    """One IS planning step (see the module docstring). ``score_fn(poses (K, 3)) -> (K,)``."""
    m = config.samples_per_iteration
    first = sample_uniform(reach, m, rng, config.max_draws_per_sample)
    n_drawn = first.n_drawn
    exhausted = first.exhausted
    if len(first.poses) == 0:
        empty = np.zeros((0, 3))
        return ImportanceResult(None, 0.0, empty, np.zeros(0), np.zeros(0, int), n_drawn=n_drawn,
                                exhausted=True)
    cur_poses = first.poses
    cur_scores = np.asarray(score_fn(cur_poses), dtype=np.float64)
    all_poses, all_scores, all_iter = [cur_poses], [cur_scores], [np.zeros(len(cur_poses), int)]
    n_fallback = 0

    def fit(poses: np.ndarray, scores: np.ndarray) -> PoseMixture:
        return fit_pose_mixture(poses, np.clip(scores, 0.0, None), config.n_components, rng,
                                max_iter=config.em_max_iter, min_std_m=config.min_std_m,
                                max_kappa=config.max_kappa)

    for it in range(1, config.iterations):
        mix = fit(cur_poses, cur_scores)
        drawn = sample_mixture(reach, mix, m, rng, config.max_draws_per_sample)
        n_drawn += drawn.n_drawn
        new = drawn.poses
        if len(new) < m:
            top = sample_uniform(reach, m - len(new), rng, config.max_draws_per_sample)
            n_drawn += top.n_drawn
            n_fallback += len(top.poses)
            exhausted |= top.exhausted
            new = np.concatenate([new, top.poses])
        cur_poses = new
        cur_scores = np.asarray(score_fn(cur_poses), dtype=np.float64)
        all_poses.append(cur_poses)
        all_scores.append(cur_scores)
        all_iter.append(np.full(len(cur_poses), it))

    mix = fit(cur_poses, cur_scores)
    comp = mix.means.copy()
    comp[:, :2] = reach.nearest(comp[:, :2])
    comp_scores = np.asarray(score_fn(comp), dtype=np.float64)
    poses = np.concatenate(all_poses)
    scores = np.concatenate(all_scores)
    k = int(np.argmax(comp_scores))
    best_pose, best_score, answer = comp[k], float(comp_scores[k]), "component_mean"
    if best_score <= 0.0 and len(scores) and scores.max() > 0.0:
        j = int(np.argmax(scores))
        best_pose, best_score, answer = poses[j], float(scores[j]), "best_sample"
    return ImportanceResult(
        best_pose=np.asarray(best_pose, dtype=np.float64),
        best_score=best_score,
        poses=poses,
        scores=scores,
        iteration=np.concatenate(all_iter),
        mixture=mix,
        component_poses=comp,
        component_scores=comp_scores,
        n_drawn=n_drawn,
        n_uniform_fallback=n_fallback,
        exhausted=exhausted,
        answer=answer,
    )


# ---------------------------------------------------------------------------------------------
# the samplers by name
# ---------------------------------------------------------------------------------------------


@dataclass
class SamplerResult:
    """What one sampler run answers to a planning step."""

    best_pose: np.ndarray | None  #: (3,) the answer; None when no reachable pose was drawn
    best_score: float  #: the answer's score
    max_score: float  #: the highest score of any pose scored (the termination test reads it)
    n_drawn: int  #: draws made (reachable or not)
    #: the sampler's counters for the planning step's info (n_sampled, exhausted, ...)
    info: dict[str, Any] = field(default_factory=dict)


#: ``sampler(reach, score_fn, rng) -> SamplerResult``
PoseSampler = Callable[[ReachableSet, ScoreFn, np.random.Generator], SamplerResult]
SAMPLERS: Registry[PoseSampler] = Registry("pose sampler")


@SAMPLERS.register("uniform")
def uniform_sampler(config: UniformSamplerConfig | None = None) -> PoseSampler:
    """US: ``num_samples`` uniform reachable poses, the best one is the answer."""
    cfg = config or UniformSamplerConfig()

    def run(reach: ReachableSet, score_fn: ScoreFn, rng: np.random.Generator) -> SamplerResult:
        s = sample_uniform(reach, cfg.num_samples, rng, cfg.max_draws_per_sample)
        info: dict[str, Any] = {"n_requested": s.n_requested, "n_sampled": len(s.poses),
                                "n_drawn": s.n_drawn, "exhausted": s.exhausted}
        if len(s.poses) == 0:
            return SamplerResult(None, 0.0, 0.0, s.n_drawn, info)
        scores = np.asarray(score_fn(s.poses))
        k = int(np.argmax(scores))
        return SamplerResult(s.poses[k], float(scores[k]), float(scores[k]), s.n_drawn, info)

    return run


@SAMPLERS.register("importance")
def importance_sampler(config: ImportanceSamplerConfig | None = None) -> PoseSampler:
    """IS: :func:`importance_sample`."""
    cfg = config or ImportanceSamplerConfig()

    def run(reach: ReachableSet, score_fn: ScoreFn, rng: np.random.Generator) -> SamplerResult:
        r = importance_sample(reach, score_fn, rng, cfg)
        info: dict[str, Any] = {"n_sampled": len(r.poses), "n_drawn": r.n_drawn,
                                "exhausted": r.exhausted,
                                "n_uniform_fallback": r.n_uniform_fallback, "answer": r.answer,
                                "component_scores": r.component_scores.tolist()}
        return SamplerResult(r.best_pose, r.best_score, r.max_score, r.n_drawn, info)

    return run
