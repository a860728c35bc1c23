"""Helpers for the one-Config-dataclass-per-algorithm pattern.

Each algorithm owns a frozen dataclass whose field defaults are the only defaults; its
``__post_init__`` validates once (raising :class:`ConfigError` naming the field). Configs are built
from plain dicts (YAML files, rosparam) by :func:`from_dict`, which rejects unknown keys instead of
silently ignoring a typo.
"""
from __future__ import annotations

import dataclasses
import re
import sys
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
    hints = field_hints(cls)
    kwargs: dict[str, Any] = {}
    for name, value in values.items():
        hint = _unwrap_optional(hints.get(name))
        if isinstance(hint, type) and dataclasses.is_dataclass(hint) and isinstance(value, Mapping):
            kwargs[name] = from_dict(hint, value, f"{where}/{name}" if where else name)
        elif isinstance(value, list) and _is_tuple(hint):
            kwargs[name] = tuple(value)
        else:
            kwargs[name] = value
    try:
        return cls(**kwargs)
    except TypeError as exc:  # wrong types surfacing from __post_init__ comparisons
        raise ConfigError(f"{prefix}{cls.__name__}: {exc}") from exc


_OPTIONAL = re.compile(r"^(?:typing\.)?Optional\[(.*)\]$")
_TUPLE = re.compile(r"^(?:typing\.)?(?:tuple|Tuple)(?:\[.*\])?$")


def _unwrap_optional(hint: Any) -> Any:
    """X of ``Optional[X]`` / ``X | None``; other hints as they are."""
    if typing.get_origin(hint) is typing.Union or type(hint).__name__ == "UnionType":
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return hint


def _is_tuple(hint: Any) -> bool:
    hint = _unwrap_optional(hint)
    return hint is tuple or typing.get_origin(hint) is tuple


def _split_top_level(text: str, sep: str) -> list:
    """``text`` split at ``sep`` outside brackets."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        if ch in "[(":
            depth += 1
        elif ch in "])":
            depth -= 1
        elif ch == sep and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts]


def _hint_from_string(annotation: str, namespace: dict) -> Any:
    """What :func:`from_dict` needs of an annotation that the running Python cannot evaluate
    (``tuple[int, ...]`` or ``X | None`` on 3.8): ``tuple`` for a tuple, the class for a
    (possibly optional) class name, None when unknown."""
    text = annotation.strip()
    m = _OPTIONAL.match(text)
    if m:
        text = m.group(1).strip()
    parts = [p for p in _split_top_level(text, "|") if p != "None"]  # "X | None"
    if len(parts) == 1:
        text = parts[0]
    if _TUPLE.match(text):
        return tuple
    try:
        return eval(text, dict(namespace))  # a name in the defining module
    except Exception:
        return None


def field_hints(cls: type) -> dict[str, Any]:
    """The type hints of a dataclass's fields, also on Python 3.8 for PEP 585 / 604 annotations.

    ``typing.get_type_hints`` where it works; else each field's annotation string is read in the
    namespace of the class that declares it (see :func:`_hint_from_string`): tuples, nested
    config dataclasses and plain classes are told apart, which is all :func:`from_dict` needs.
    """
    try:
        return typing.get_type_hints(cls)
    except (TypeError, NameError, SyntaxError):  # 3.8: 'type' object is not subscriptable
        pass
    hints: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        ann = f.type
        if not isinstance(ann, str):
            hints[f.name] = ann
            continue
        owner = next((k for k in cls.__mro__ if f.name in vars(k).get("__annotations__", {})),
                     cls)
        module = sys.modules.get(owner.__module__)
        namespace = dict(vars(module)) if module is not None else {}
        namespace.update(vars(owner))
        hints[f.name] = _hint_from_string(ann, namespace)
    return hints


def to_dict(config: Any) -> dict[str, Any]:
    """Plain-dict view of a config dataclass (nested dataclasses become dicts)."""
    return dataclasses.asdict(config)
