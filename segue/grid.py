"""2D grids with the conventions of ``nav_msgs/OccupancyGrid``.

* Storage is row-major, ``data[row, col] == data[cy, cx]``; row 0 is the lowest y.
* The origin is the map-frame position of the lower-left corner of cell (0, 0); cells are
  ``resolution_m`` metres square; cell (cx, cy) spans
  ``[origin_x_m + cx * res, origin_x_m + (cx + 1) * res)`` in x (likewise y).
* Occupancy values: -1 unknown, 0..100 occupancy probability in percent; a cell is occupied at or
  above ``occupied_threshold`` (default 65, map_server's ``occupied_thresh: 0.65``), free below.
* map_server files (PGM + YAML) store the top row (highest y) first; :func:`load_map_server` and
  :func:`save_map_server` flip accordingly.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # numpy.typing needs numpy >= 1.20 at runtime; annotations only
    import numpy.typing as npt

from segue.config import check

UNKNOWN = -1
FREE = 0
OCCUPIED = 100
DEFAULT_OCCUPIED_THRESHOLD = 65


@dataclass(frozen=True)
class GridGeometry:
    """Placement of a grid in the map frame (no rotation: the grid's axes are the map's)."""

    width: int  #: cells along x
    height: int  #: cells along y
    resolution_m: float = 0.05  #: cell edge [m]
    origin_x_m: float = 0.0  #: x of the lower-left corner of cell (0, 0) [m]
    origin_y_m: float = 0.0  #: y of the lower-left corner of cell (0, 0) [m]

    def __post_init__(self) -> None:
        check(int(self.width) == self.width and self.width >= 0, "width must be an int >= 0")
        check(int(self.height) == self.height and self.height >= 0, "height must be an int >= 0")
        check(np.isfinite(self.resolution_m) and self.resolution_m > 0, "resolution_m must be > 0")
        check(
            np.isfinite(self.origin_x_m) and np.isfinite(self.origin_y_m), "origin must be finite"
        )
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        object.__setattr__(self, "resolution_m", float(self.resolution_m))
        object.__setattr__(self, "origin_x_m", float(self.origin_x_m))
        object.__setattr__(self, "origin_y_m", float(self.origin_y_m))

    @property
    def shape(self) -> tuple[int, int]:
        """numpy shape of an array on this grid: (height, width)."""
        return (self.height, self.width)

    @property
    def size(self) -> int:
        return self.width * self.height

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid's outer edges [m]."""
        r = self.resolution_m
        return (
            self.origin_x_m,
            self.origin_x_m + self.width * r,
            self.origin_y_m,
            self.origin_y_m + self.height * r,
        )

    def world_to_cell(self, x_m: npt.ArrayLike, y_m: npt.ArrayLike
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Integer cell indices (cx, cy) of map-frame points (not clipped to the grid)."""
        cx = np.floor((np.asarray(x_m, dtype=np.float64) - self.origin_x_m) / self.resolution_m)
        cy = np.floor((np.asarray(y_m, dtype=np.float64) - self.origin_y_m) / self.resolution_m)
        return cx.astype(np.int64), cy.astype(np.int64)

    def cell_center(self, cx: npt.ArrayLike, cy: npt.ArrayLike
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Map-frame centre (x, y) [m] of cells."""
        r = self.resolution_m
        x = self.origin_x_m + (np.asarray(cx, dtype=np.float64) + 0.5) * r
        y = self.origin_y_m + (np.asarray(cy, dtype=np.float64) + 0.5) * r
        return x, y

    def contains(self, cx: npt.ArrayLike, cy: npt.ArrayLike) -> np.ndarray:
        """Whether cell indices lie on the grid."""
        cx = np.asarray(cx)
        cy = np.asarray(cy)
        return (cx >= 0) & (cy >= 0) & (cx < self.width) & (cy < self.height)

    def is_aligned_with(self, other: GridGeometry, tol: float = 1e-6) -> bool:
        """Same resolution and origins an integer number of cells apart."""
        if abs(self.resolution_m - other.resolution_m) > tol * self.resolution_m:
            return False
        dx = (other.origin_x_m - self.origin_x_m) / self.resolution_m
        dy = (other.origin_y_m - self.origin_y_m) / self.resolution_m
        return abs(dx - round(dx)) < 1e-3 and abs(dy - round(dy)) < 1e-3

    def offset_of(self, other: GridGeometry) -> tuple[int, int]:
        """Cell offset (dx, dy) such that cell (i, j) of ``other`` is cell (i + dx, j + dy) here.

        Raises ValueError if the grids are not aligned (see :meth:`is_aligned_with`).
        """
        if not self.is_aligned_with(other):
            raise ValueError(f"grids are not aligned: {self} vs {other}")
        dx = round((other.origin_x_m - self.origin_x_m) / self.resolution_m)
        dy = round((other.origin_y_m - self.origin_y_m) / self.resolution_m)
        return int(dx), int(dy)

    def replace(self, **changes: Any) -> GridGeometry:
        return dataclasses.replace(self, **changes)


@dataclass
class OccupancyGrid:
    """An occupancy grid: int8 values (-1 unknown, 0..100) on a :class:`GridGeometry`."""

    data: np.ndarray
    geometry: GridGeometry
    occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD

    def __post_init__(self) -> None:
        data = np.asarray(self.data)
        if data.dtype != np.int8:
            if data.size and (data.min() < -1 or data.max() > 100):
                raise ValueError("OccupancyGrid.data: values must be -1 or 0..100")
            data = data.astype(np.int8)
        if data.shape != self.geometry.shape:
            raise ValueError(
                f"OccupancyGrid.data: shape {data.shape} does not match geometry "
                f"{self.geometry.shape} (height, width)"
            )
        self.data = np.ascontiguousarray(data)
        check(1 <= self.occupied_threshold <= 100, "occupied_threshold must be in [1, 100]")

    @classmethod
    def unknown(cls, geometry: GridGeometry, **kw: Any) -> OccupancyGrid:
        return cls(np.full(geometry.shape, UNKNOWN, dtype=np.int8), geometry, **kw)

    @property
    def resolution_m(self) -> float:
        return self.geometry.resolution_m

    def known_mask(self) -> np.ndarray:
        """Cells that are free or occupied (not unknown)."""
        return (self.data >= 0) & (self.data <= 100)

    def occupied_mask(self) -> np.ndarray:
        return (self.data >= self.occupied_threshold) & (self.data <= 100)

    def free_mask(self) -> np.ndarray:
        return (self.data >= 0) & (self.data < self.occupied_threshold)

    def copy(self) -> OccupancyGrid:
        return OccupancyGrid(self.data.copy(), self.geometry, self.occupied_threshold)


def resample_aligned(values: np.ndarray, src: GridGeometry, dst: GridGeometry,
                     fill: Any) -> np.ndarray:
    """``values`` (an array on ``src``) copied onto the aligned grid ``dst``, ``fill`` elsewhere.

    The one grid-window copy of the package: a grown, shrunk, shifted or disjoint ``dst`` gets
    every cell it shares with ``src`` (same dtype as ``values``; trailing axes are kept, so
    ``(H, W, N)`` arrays work too). ValueError if ``values`` is not ``src``-shaped, or if the
    grids do not share a resolution or their origins are not a whole number of cells apart
    (:meth:`GridGeometry.offset_of`).
    """
    values = np.asarray(values)
    if values.shape[:2] != src.shape:
        raise ValueError(f"resample_aligned: values of shape {values.shape} are not on the "
                         f"source grid {src.shape} (height, width)")
    out = np.full(dst.shape + values.shape[2:], fill, dtype=values.dtype)
    if src.size == 0 or dst.size == 0:
        return out
    dx, dy = dst.offset_of(src)  # src cell (i, j) is dst cell (i + dx, j + dy)
    x0, y0 = max(0, dx), max(0, dy)
    x1, y1 = min(dst.width, dx + src.width), min(dst.height, dy + src.height)
    if x1 > x0 and y1 > y0:
        out[y0:y1, x0:x1] = values[y0 - dy:y1 - dy, x0 - dx:x1 - dx]
    return out


def load_map_server(yaml_path: str | Path) -> OccupancyGrid:
    """Read a map_server map (YAML + PGM/PNG, trinary mode) into an :class:`OccupancyGrid`.

    Follows map_server: ``p = (255 - pixel) / 255`` (``1 - p`` if ``negate``), occupied above
    ``occupied_thresh``, free below ``free_thresh``, unknown between. The origin's yaw must be 0.
    """
    import yaml  # local: yaml is only needed for map files
    from PIL import Image

    yaml_path = Path(yaml_path)
    with open(yaml_path) as fh:
        meta = yaml.safe_load(fh)
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise ValueError(f"{yaml_path}: map YAML lacks {key!r}")
    origin = [float(v) for v in meta["origin"]]
    if len(origin) < 2:
        raise ValueError(f"{yaml_path}: origin must be [x, y, yaw]")
    if len(origin) > 2 and abs(origin[2]) > 1e-9:
        raise ValueError(f"{yaml_path}: rotated map origins (yaw != 0) are not supported")
    image_path = Path(meta["image"])
    if not image_path.is_absolute():
        image_path = yaml_path.parent / image_path
    img = np.asarray(Image.open(image_path).convert("L"), dtype=np.float64)
    p = (255.0 - img) / 255.0
    if int(meta.get("negate", 0)):
        p = 1.0 - p
    occ_t = float(meta.get("occupied_thresh", 0.65))
    free_t = float(meta.get("free_thresh", 0.196))
    data = np.full(img.shape, UNKNOWN, dtype=np.int8)
    data[p > occ_t] = OCCUPIED
    data[p < free_t] = FREE
    data = np.flipud(data)  # image top row is the highest y
    geometry = GridGeometry(
        width=data.shape[1],
        height=data.shape[0],
        resolution_m=float(meta["resolution"]),
        origin_x_m=origin[0],
        origin_y_m=origin[1],
    )
    return OccupancyGrid(np.ascontiguousarray(data), geometry, int(round(occ_t * 100)))


def save_map_server(grid: OccupancyGrid, path_stem: str | Path) -> tuple[Path, Path]:
    """Write ``<stem>.pgm`` and ``<stem>.yaml`` as map_saver does.

    Free cells are 254, occupied 0, unknown 205.
    """
    import yaml
    from PIL import Image

    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    pgm = stem.with_suffix(".pgm")
    yml = stem.with_suffix(".yaml")
    img = np.full(grid.data.shape, 205, dtype=np.uint8)
    img[grid.free_mask()] = 254
    img[grid.occupied_mask()] = 0
    Image.fromarray(np.flipud(img)).save(pgm)
    meta = {
        "image": pgm.name,
        "resolution": grid.geometry.resolution_m,
        "origin": [grid.geometry.origin_x_m, grid.geometry.origin_y_m, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    with open(yml, "w") as fh:
        yaml.safe_dump(meta, fh, default_flow_style=None, sort_keys=False)
    return pgm, yml
