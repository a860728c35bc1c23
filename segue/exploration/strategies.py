"""Exploration strategies chosen by name.

====================  =========================================================================
name                  strategy
====================  =========================================================================
``segue-us``          SeGuE, semantic score, uniform sampling
``segue-is``          SeGuE, semantic score, importance sampling
``noscore-us``        No Score (unseen 1, seen 0), uniform sampling
``noscore-is``        No Score, importance sampling
``frontier``          explore_lite's frontier exploration
``rrg-nbv``           next-best-view on a rapidly-exploring random graph
====================  =========================================================================

``make_strategy(name, params, seed, scorer_factory)`` builds one: ``params`` is a plain mapping
(YAML, rosparam) of that strategy's Config fields (unknown keys are errors); ``sampler`` and
``score`` of the SeGuE family are fixed by the name.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from segue.config import ConfigError, from_dict
from segue.exploration.frontier import FrontierConfig, FrontierStrategy
from segue.exploration.rrg_nbv import RrgNbvConfig, RrgNbvStrategy
from segue.exploration.scores import ScorerFactory
from segue.exploration.segue_strategy import SegueConfig, SegueStrategy
from segue.exploration.types import Strategy
from segue.registry import Registry

STRATEGIES: Registry[Strategy] = Registry("exploration strategy")


def _segue_factory(name: str, sampler: str, score: str) -> Callable[..., Strategy]:
    def factory(params: Mapping[str, Any] | None = None, seed: int = 0,
                scorer_factory: ScorerFactory | None = None) -> Strategy:
        values = dict(params or {})
        for key, fixed in (("sampler", sampler), ("score", score)):
            if key in values and values[key] != fixed:
                raise ConfigError(f"{name}: {key} is fixed to {fixed!r} by the strategy name")
            values[key] = fixed
        config = from_dict(SegueConfig, values, where=name)
        return SegueStrategy(config, seed=seed, scorer_factory=scorer_factory, name=name)

    return factory


for _name, _sampler, _score in (
    ("segue-us", "uniform", "semantic"),
    ("segue-is", "importance", "semantic"),
    ("noscore-us", "uniform", "noscore"),
    ("noscore-is", "importance", "noscore"),
):
    STRATEGIES.register(_name)(_segue_factory(_name, _sampler, _score))


@STRATEGIES.register("frontier")
def _frontier(params: Mapping[str, Any] | None = None, seed: int = 0,
              scorer_factory: ScorerFactory | None = None) -> Strategy:
    return FrontierStrategy(from_dict(FrontierConfig, params, where="frontier"), seed=seed)


@STRATEGIES.register("rrg-nbv")
def _rrg(params: Mapping[str, Any] | None = None, seed: int = 0,
         scorer_factory: ScorerFactory | None = None) -> Strategy:
    return RrgNbvStrategy(from_dict(RrgNbvConfig, params, where="rrg-nbv"), seed=seed,
                          scorer_factory=scorer_factory)


def make_strategy(name: str, params: Mapping[str, Any] | None = None, seed: int = 0,
                  scorer_factory: ScorerFactory | None = None) -> Strategy:
    """Build the strategy registered as ``name`` (KeyError listing the valid names otherwise)."""
    return STRATEGIES.create(name, params, seed=seed, scorer_factory=scorer_factory)


def strategy_names() -> list[str]:
    return STRATEGIES.names()
