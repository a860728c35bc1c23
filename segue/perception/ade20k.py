"""ADE20K (SceneParsing, 150 classes): names and colour palette, from package data.

Class indices are 0..149 in mmsegmentation order (0 = wall). Label *images* store index + 1 with
0 = void (see :mod:`segue.frames`). The palette is mmsegmentation's (two classes, road and
skyscraper, share a colour there; class maps are saved as palette-indexed PNGs, so indices
survive a round trip regardless).
"""
from __future__ import annotations

import csv
import functools
import math

import numpy as np

from segue.paths import DATA_DIR

NUM_CLASSES = 150
#: ln(150) = 5.0106: the entropy [nats] of a uniform prediction, and of a cell without a feature.
LN_NUM_CLASSES = math.log(NUM_CLASSES)
DATA_FILE = DATA_DIR / "ade20k_classes.csv"


@functools.lru_cache(maxsize=1)
def _table() -> tuple[tuple[str, ...], np.ndarray]:
    names: list[str] = []
    colours: list[tuple[int, int, int]] = []
    with open(DATA_FILE, newline="") as fh:
        rows = (line for line in fh if not line.startswith("#"))
        for i, row in enumerate(csv.DictReader(rows)):
            if int(row["index"]) != i:
                raise ValueError(f"{DATA_FILE}: row {i} has index {row['index']}")
            names.append(row["name"])
            colours.append((int(row["r"]), int(row["g"]), int(row["b"])))
    if len(names) != NUM_CLASSES:
        raise ValueError(f"{DATA_FILE}: expected {NUM_CLASSES} classes, found {len(names)}")
    palette = np.array(colours, dtype=np.uint8)
    palette.setflags(write=False)
    return tuple(names), palette


def class_names() -> tuple[str, ...]:
    """The 150 class names, index 0..149."""
    return _table()[0]


def palette() -> np.ndarray:
    """(150, 3) uint8 RGB colours (read-only)."""
    return _table()[1]


def class_index(name: str) -> int:
    """Index 0..149 of a class name (exact match, e.g. ``"chest of drawers"``)."""
    try:
        return class_names().index(name)
    except ValueError:
        raise KeyError(f"unknown ADE20K class {name!r}") from None


def colorize(class_map: np.ndarray, void_rgb: tuple[int, int, int] = (0, 0, 0)) -> np.ndarray:
    """RGB image (H, W, 3) uint8 of a class map (indices 0..149; -1 or out of range = void)."""
    cm = np.asarray(class_map)
    out = np.empty(cm.shape + (3,), dtype=np.uint8)
    out[...] = np.asarray(void_rgb, dtype=np.uint8)
    ok = (cm >= 0) & (cm < NUM_CLASSES)
    out[ok] = palette()[cm[ok]]
    return out
