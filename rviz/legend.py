"""The class colours of rviz's "Class map (ADE20K palette)" display, for docs/rviz.md.

    python3 rviz/legend.py [world]   # prints the Markdown legend; writes docs/rviz_class_legend.png

``world``: ``embedded`` (default), ``small_house`` or ``bookstore``: the classes its models carry.
The colours are ``segue.perception.ade20k.palette()``, the semantic mapper's class_markers colours.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

DOCS = Path(__file__).resolve().parents[1] / "docs"


def world_classes(world: str = "embedded") -> list[int]:
    from segue.ros.sim_node import resolve_world

    w = resolve_world(world)
    return [int(c) for c in np.unique(w.tri_class) if c >= 0]


def legend_rows(classes) -> list[tuple[int, str, str]]:
    from segue.perception import ade20k

    names, pal = ade20k.class_names(), ade20k.palette()
    return [(c, names[c], "#{:02x}{:02x}{:02x}".format(*(int(v) for v in pal[c])))
            for c in classes]


def markdown(rows) -> str:
    lines = ["| ADE20K index | class | colour (rviz) |", "| --- | --- | --- |"]
    lines += [f"| {i} | {name} | `{hexc}` |" for i, name, hexc in rows]
    return "\n".join(lines)


def legend_png(rows, path: Path) -> Path:
    from PIL import Image, ImageDraw

    row_h, sw = 22, 36
    img = Image.new("RGB", (260, row_h * len(rows) + 8), (48, 48, 48))  # rviz's background
    d = ImageDraw.Draw(img)
    for k, (i, name, hexc) in enumerate(rows):
        y = 4 + k * row_h
        d.rectangle([6, y + 2, 6 + sw, y + row_h - 4], fill=hexc)
        d.text((sw + 14, y + 4), f"{name} ({i})", fill=(235, 235, 235))
    img.save(path, optimize=True)
    return path


if __name__ == "__main__":
    rows = legend_rows(world_classes(sys.argv[1] if len(sys.argv) > 1 else "embedded"))
    print(markdown(rows))
    legend_png(rows, DOCS / "rviz_class_legend.png")
