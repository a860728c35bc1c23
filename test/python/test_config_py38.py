"""segue.config.from_dict on Python 3.8: PEP 585 / 604 annotations (``tuple[...]``, ``X | None``)
cannot be evaluated there, so the field hints are read from the annotation strings instead.

This file runs under Debian's Python and under the Python 3.8 venv of scripts/py38_tests.sh; on
3.8 the fallback path is the one taken, here it is forced by making get_type_hints fail as 3.8's
does."""
from __future__ import annotations

import dataclasses
import importlib
import pkgutil
import sys
import typing
from dataclasses import dataclass, field
from typing import Optional

import pytest

import segue
from segue import config as config_mod
from segue.config import field_hints, from_dict


@dataclass(frozen=True)
class Part:
    gain: float = 1.0


@dataclass(frozen=True)
class Whole:
    groups: tuple[tuple[str, ...], ...] = (("a", "b"),)
    pose: tuple[float, ...] | None = None
    part: Part = field(default_factory=Part)
    maybe_part: Optional[Part] = None  # noqa: UP045 - the typing spelling is tested too
    plain: int = 3


@pytest.fixture
def like_py38(monkeypatch):
    """get_type_hints raises as Python 3.8's does on ``tuple[...]``."""
    def fail(*_args, **_kwargs):
        raise TypeError("'type' object is not subscriptable")

    monkeypatch.setattr(config_mod.typing, "get_type_hints", fail)


def test_fallback_hints_tell_tuples_and_nested_configs_apart(like_py38):
    hints = field_hints(Whole)
    assert hints["groups"] is tuple
    assert hints["pose"] is tuple
    assert hints["part"] is Part
    assert hints["maybe_part"] is Part
    assert hints["plain"] is int


def test_from_dict_with_fallback_hints_builds_tuples_and_nested(like_py38):
    cfg = from_dict(Whole, {"groups": [["x", "y"]], "pose": [1.0, 2.0, 0.5],
                            "part": {"gain": 2.5}})
    assert cfg.groups == (["x", "y"],)
    assert cfg.pose == (1.0, 2.0, 0.5)
    assert cfg.part == Part(2.5)


def test_the_configs_named_in_the_issue_parse(like_py38):
    from segue.perception.simulated import SimulatedExtractorConfig
    from segue.sim.simulator import SimConfig

    sim = from_dict(SimulatedExtractorConfig, {"confusion_groups": [["wall", "floor"]]})
    assert sim.confusion_groups == (("wall", "floor"),)
    s = from_dict(SimConfig, {"start_pose": [0.5, -1.0, 0.0]})
    assert s.start_pose == (0.5, -1.0, 0.0)


def _ros_free_modules():
    """Every segue module that imports without ROS or torch (those are left out on 3.8)."""
    names = []
    for info in pkgutil.walk_packages(segue.__path__, "segue."):
        if info.name.startswith(("segue.ros", "segue.eval.__main__")) or "dinov2" in info.name:
            continue
        names.append(info.name)
    return sorted(set(names))


def test_every_config_dataclass_resolves_on_this_python():
    """On 3.8 (the py38 venv) without the forced failure: the real interpreter's behaviour."""
    seen = 0
    for name in _ros_free_modules():
        try:
            mod = importlib.import_module(name)
        except ImportError as exc:  # an optional dependency (torch, collada) is absent
            if "segue" in str(exc):
                raise
            continue
        for obj in vars(mod).values():
            if not (isinstance(obj, type) and dataclasses.is_dataclass(obj)
                    and obj.__module__ == name and obj.__name__.endswith("Config")):
                continue
            hints = field_hints(obj)
            for f in dataclasses.fields(obj):
                default = (f.default if f.default is not dataclasses.MISSING
                           else f.default_factory() if f.default_factory is not dataclasses.MISSING
                           else None)
                if dataclasses.is_dataclass(default) and hints[f.name] is not typing.Any:
                    assert hints[f.name] is type(default), f"{obj.__name__}.{f.name}"
                elif isinstance(default, tuple):
                    h = hints[f.name]
                    assert h is tuple or typing.get_origin(h) is tuple, f"{obj.__name__}.{f.name}"
            required = [f.name for f in dataclasses.fields(obj) if f.init
                        and f.default is dataclasses.MISSING
                        and f.default_factory is dataclasses.MISSING]
            if not required:
                from_dict(obj, {})  # the defaults are valid
            seen += 1
    assert seen >= 10, f"only {seen} Config dataclasses found"


def test_running_python_is_at_least_the_declared_minimum():
    assert sys.version_info >= (3, 8)
