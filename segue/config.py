"""Helpers for the one-Config-dataclass-per-algorithm pattern.

Each algorithm owns a frozen dataclass whose field defaults are the only defaults; its
``__post_init__`` validates once (raising :class:`ConfigError` naming the field). Configs are built
from plain dicts (YAML files, rosparam) by :func:`from_dict`, which rejects unknown keys instead of
silently ignoring a typo.
"""
from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value is missing, unknown or out of range."""


def check(condition: bool, message: str) -> None:
    """Raise :class:`ConfigError` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise ConfigError(message)


def field_names(cls: type) -> list[str]:
    """Names of a dataclass's init fields, in declaration order."""
    return [f.name for f in dataclasses.fields(cls) if f.init]


def from_dict(cls: type[T], values: Mapping[str, Any] | None, where: str = "") -> T:
    """Build dataclass ``cls`` from ``values``; fields not given keep the dataclass defaults.

    Nested dataclass fields accept nested mappings. Unknown keys raise :class:`ConfigError`
    listing the valid names; ``where`` prefixes messages (for example a rosparam namespace).
    """
    values = dict(values or {})
    prefix = f"{where}: " if where else ""
    valid = field_names(cls)
    unknown = sorted(set(values) - set(valid))
    if unknown:
        raise ConfigError(
            f"{prefix}unknown {cls.__name__} parameter(s) {unknown}; valid: {sorted(valid)}"
        )
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for name, value in values.items():
        hint = hints.get(name)
        if isinstance(hint, type) and dataclasses.is_dataclass(hint) and isinstance(value, Mapping):
            kwargs[name] = from_dict(hint, value, f"{where}/{name}" if where else name)
        elif isinstance(value, list) and (hint is tuple or typing.get_origin(hint) is tuple):
            kwargs[name] = tuple(value)
        else:
            kwargs[name] = value
    try:
        return cls(**kwargs)
    except TypeError as exc:  # wrong types surfacing from __post_init__ comparisons
        raise ConfigError(f"{prefix}{cls.__name__}: {exc}") from exc


def to_dict(config: Any) -> dict[str, Any]:
    """Plain-dict view of a config dataclass (nested dataclasses become dicts)."""
    return dataclasses.asdict(config)
