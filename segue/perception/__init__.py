"""Feature extractors (chosen by name) and the ADE20K linear head.

``EXTRACTORS.create(name, config)`` builds one: ``"simulated"`` (ground-truth labels and depth in,
model-like features out; the embedded default) or ``"dinov2"`` (ViT-S/B/L/g 14, with or without
registers, from the official checkpoint files). ``config`` is the extractor's Config dataclass, a
mapping of its fields, or None for the defaults. torch is imported only by ``"dinov2"``.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeVar

from segue.config import from_dict
from segue.perception.base import Extractor, PatchFeatures
from segue.perception.heads import LinearHead, load_ade20k_linear_head
from segue.registry import Registry

__all__ = [
    "EXTRACTORS",
    "Extractor",
    "LinearHead",
    "PatchFeatures",
    "create_extractor",
    "load_ade20k_linear_head",
]

EXTRACTORS: Registry[Extractor] = Registry("extractor")
C = TypeVar("C")


def _config(cls: type[C], config: Any, where: str) -> C:
    """``config`` as a ``cls``: None = the defaults, a mapping = its fields (errors name
    ``where``, the extractor's name, which is also the semantic mapper's parameter namespace)."""
    if config is None:
        return cls()
    if isinstance(config, cls):
        return config
    if isinstance(config, Mapping):
        return from_dict(cls, config, where=where)
    raise TypeError(f"expected {cls.__name__}, a mapping or None, got {type(config).__name__}")


@EXTRACTORS.register("simulated")
def _make_simulated(config: Any = None) -> Extractor:
    from segue.perception.simulated import SimulatedExtractor, SimulatedExtractorConfig

    return SimulatedExtractor(_config(SimulatedExtractorConfig, config, "simulated"))


@EXTRACTORS.register("dinov2")
def _make_dinov2(config: Any = None) -> Extractor:
    from segue.perception.dinov2 import Dinov2Config, Dinov2Extractor

    return Dinov2Extractor(_config(Dinov2Config, config, "dinov2"))


def create_extractor(name: str, config: Any = None) -> Extractor:
    """``EXTRACTORS.create(name, config)``; unknown names raise KeyError listing the valid ones."""
    return EXTRACTORS.create(name, config)
