"""ADE20K classes of simulated surfaces: the class table (model/link names -> class) and colours.

The table is package data (``segue/sim/data/class_table.yaml``; format documented there and in
docs/simulator.md). Class indices are ADE20K's 150 classes in mmseg order, 0..149 (0 = wall);
label images store index + 1 (see :mod:`segue.frames`).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from segue.config import ConfigError

DATA_DIR = Path(__file__).resolve().parent / "data"
DEFAULT_TABLE_PATH = DATA_DIR / "class_table.yaml"


@lru_cache(maxsize=1)
def ade20k_classes() -> tuple[str, ...]:
    """The 150 ADE20K class names (first synonym), index = class id."""
    names = tuple(
        line.strip() for line in (DATA_DIR / "ade20k_classes.txt").read_text().splitlines()
        if line.strip()
    )
    if len(names) != 150:
        raise RuntimeError(f"ade20k_classes.txt lists {len(names)} classes, expected 150")
    return names


def class_index(name: str) -> int:
    """Index of an ADE20K class name (case-insensitive); ConfigError listing near names."""
    names = ade20k_classes()
    key = name.strip().lower()
    for i, n in enumerate(names):
        if n == key:
            return i
    near = [n for n in names if key[:3] in n][:8]
    hint = f"; did you mean {near}?" if near else ""
    raise ConfigError(f"unknown ADE20K class {name!r}{hint}")


@dataclass(frozen=True)
class ClassRule:
    """One table row: a regex on names and the class it gives."""

    pattern: str
    class_name: str
    class_index: int
    obstacle: bool = True

    def matches(self, name: str) -> bool:
        return _compiled(self.pattern).search(name) is not None


@lru_cache(maxsize=512)
def _compiled(pattern: str) -> re.Pattern:
    return re.compile(pattern, re.IGNORECASE)


@dataclass(frozen=True)
class ClassMatch:
    """Result of a lookup: the class, whether it blocks the robot, and which rule gave it."""

    class_index: int
    class_name: str
    obstacle: bool
    rule: str | None  #: the matching pattern; None when the default was used
    matched_name: str | None = None

    @property
    def is_default(self) -> bool:
        return self.rule is None


@dataclass(frozen=True)
class ClassTable:
    """Ordered regex rules from Gazebo names to ADE20K classes, with a default."""

    rules: tuple[ClassRule, ...]
    default: ClassRule

    @classmethod
    def load(cls, path: str | Path | None = None, default_class: str | None = None) -> ClassTable:
        """Read a table (the package's own when ``path`` is None).

        ``default_class`` overrides the table's default for names no rule matches.
        """
        import yaml

        path = Path(path) if path is not None else DEFAULT_TABLE_PATH
        try:
            doc = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"cannot read class table {path}: {exc}") from exc
        if not isinstance(doc, dict) or not isinstance(doc.get("rules"), list):
            raise ConfigError(f"class table {path}: expected a mapping with a 'rules' list")
        rules = []
        for i, row in enumerate(doc["rules"]):
            if not isinstance(row, dict) or "match" not in row or "class" not in row:
                raise ConfigError(f"class table {path}: rule {i} needs 'match' and 'class'")
            unknown = set(row) - {"match", "class", "obstacle"}
            if unknown:
                raise ConfigError(
                    f"class table {path}: rule {i} has unknown keys {sorted(unknown)}")
            try:
                _compiled(str(row["match"]))
            except re.error as exc:
                raise ConfigError(f"class table {path}: rule {i} bad regex: {exc}") from exc
            rules.append(_rule(str(row["match"]), str(row["class"]),
                               bool(row.get("obstacle", True))))
        d = doc.get("default") or {"class": "box"}
        default = _rule("", default_class or str(d.get("class", "box")),
                        bool(d.get("obstacle", True)))
        return cls(tuple(rules), default)

    def with_default(self, class_name: str, obstacle: bool = True) -> ClassTable:
        """The same rules with another default class."""
        return ClassTable(self.rules, _rule("", class_name, obstacle))

    def lookup(self, names: list[str] | tuple[str, ...],
               obstacles_only: bool = False) -> ClassMatch:
        """Class for a surface whose names are given from most to least specific.

        ``obstacles_only`` skips the non-obstacle rules (floor, ceiling, rug): the class of a
        surface whose geometry says it stands up (:func:`standing_triangles`) although its name
        matched a floor-like rule first (AWS's ``..._floor_01_walls``)."""
        for name in names:
            if not name:
                continue
            for rule in self.rules:
                if obstacles_only and not rule.obstacle:
                    continue
                if rule.matches(name):
                    return ClassMatch(rule.class_index, rule.class_name, rule.obstacle,
                                      rule.pattern, name)
        d = self.default
        return ClassMatch(d.class_index, d.class_name, d.obstacle, None, None)


def _rule(pattern: str, class_name: str, obstacle: bool) -> ClassRule:
    idx = class_index(class_name)
    return ClassRule(pattern, ade20k_classes()[idx], idx, obstacle)


@lru_cache(maxsize=1)
def default_table() -> ClassTable:
    """The package's class table (cached)."""
    return ClassTable.load()


@lru_cache(maxsize=1)
def class_colors() -> np.ndarray:
    """(150, 3) uint8 distinct, deterministic colours (golden-ratio hues), one per class."""
    import colorsys

    out = np.zeros((150, 3), dtype=np.uint8)
    for i in range(150):
        h = (i * 0.618033988749895) % 1.0
        s = 0.45 + 0.4 * ((i * 7) % 5) / 4.0
        v = 0.65 + 0.3 * ((i * 3) % 4) / 3.0
        out[i] = np.round(np.array(colorsys.hsv_to_rgb(h, s, v)) * 255.0)
    return out


#: a triangle whose unit normal has |n_z| below this stands up (a wall face, 60+ degrees steep)
STANDING_MAX_ABS_NZ = 0.5
#: standing triangles of one surface that together span at least this height [m] are a wall (or
#: another obstacle), whatever the surface is called; lower ones (a slab's or a rug's edges,
#: a step in a floor) keep the name's class
STANDING_MIN_HEIGHT_M = 0.5


def standing_triangles(tris: np.ndarray, min_height_m: float = STANDING_MIN_HEIGHT_M,
                       max_abs_nz: float = STANDING_MAX_ABS_NZ) -> np.ndarray:
    """(T,) bool: the triangles (T, 3, 3) [m, z up] that stand up as walls do: steep faces
    (|n_z| < ``max_abs_nz``) when the steep faces together span ``min_height_m`` or more in z.
    All False for a flat or thin surface (a floor plane, a slab, a rug)."""
    tris = np.asarray(tris, dtype=np.float64).reshape(-1, 3, 3)
    if len(tris) == 0:
        return np.zeros(0, dtype=bool)
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    norm = np.linalg.norm(n, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        nz = np.abs(n[:, 2]) / norm
    steep = (norm > 0) & (nz < max_abs_nz)
    if not steep.any():
        return steep
    z = tris[steep][:, :, 2]
    if float(z.max() - z.min()) < min_height_m:
        return np.zeros(len(tris), dtype=bool)
    return steep
