"""Map files: the semantic map (.npz + JSON header), the occupancy grid (map_server PGM + YAML)
and the class map (palette PNG in the ADE20K colours).

``<stem>.npz`` holds plain arrays only (``np.load(..., allow_pickle=False)`` reads it): per
stored cell its global lattice coordinates ``gx, gy`` (int32), ``weight`` and ``score``
(float32), ``classes`` (int16), ``converged`` (uint8) and ``features`` (float16, N per cell),
plus ``header`` (the JSON header as a string). The same header is written beside it as
``<stem>.json``: format and version, grid geometry (resolution, origin, size) and the lattice
position of its cell (0, 0), feature dim, class count, extractor name, head name and checksum,
and the map's convergence-checkpoint state (``convergence_checkpoint``: the camera pose of the
last convergence checkpoint and how many were taken; a map loaded from a checkpoint takes its
next convergence checkpoint where the saved one would have).
Loading checks the head's checksum and feature dim against the header and refuses a mismatch.

The class map PNG is palette-indexed (mode "P"): index 0 = no feature (black), index k + 1 =
ADE20K class k in the mmseg palette; rows are flipped as in map_server images (top row = highest
y), so it overlays the PGM.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from segue.grid import GridGeometry, OccupancyGrid, save_map_server
from segue.mapping.semantic_map import SemanticMap, SemanticMapConfig
from segue.perception import ade20k
from segue.perception.heads import LinearHead

FORMAT = "segue.semantic_map"
VERSION = 1


class MapFileError(ValueError):
    """A map file is missing, malformed, or was made with another head or feature dim."""


def _stem(path: str | Path) -> Path:
    p = Path(path)
    return p.with_suffix("") if p.suffix in (".npz", ".json") else p


def header_of(smap: SemanticMap) -> dict:
    g = smap.geometry
    return {
        "format": FORMAT,
        "version": VERSION,
        "resolution_m": g.resolution_m,
        "origin_x_m": g.origin_x_m,
        "origin_y_m": g.origin_y_m,
        "width": g.width,
        "height": g.height,
        "window_origin_gx": smap.window_origin[0],
        "window_origin_gy": smap.window_origin[1],
        "feature_dim": smap.feature_dim,
        "num_classes": smap.num_classes,
        "extractor": smap.extractor_name,
        "head_name": smap.head.name,
        "head_checksum": smap.head.checksum,
        "fusion": smap.config.fusion,
        "convergence_ratio": smap.config.convergence_ratio,
        "convergence_test": smap.config.convergence_test,
        "num_cells": smap.num_observed_cells,
        "convergence_checkpoint": convergence_state(smap),
    }


def save_semantic_map(smap: SemanticMap, path: str | Path,
                      occupancy: OccupancyGrid | None = None) -> Path:
    """Write ``<stem>.npz`` and ``<stem>.json``; with ``occupancy`` also ``<stem>_occupancy``
    (.pgm + .yaml) and ``<stem>_classes.png``. Returns the .npz path."""
    stem = _stem(path)
    stem.parent.mkdir(parents=True, exist_ok=True)
    header = header_of(smap)
    cells = smap.cell_arrays()
    n = smap.num_observed_cells
    feats = smap.features_fp16(np.arange(n, dtype=np.int64))
    npz = stem.with_suffix(".npz")
    np.savez(npz, header=np.array(json.dumps(header)), features=feats, gx=cells["gx"],
             gy=cells["gy"], weight=cells["weight"], score=cells["score"],
             classes=cells["classes"], converged=cells["converged"])
    stem.with_suffix(".json").write_text(json.dumps(header, indent=2) + "\n")
    if occupancy is not None:
        save_map_server(occupancy, stem.parent / (stem.name + "_occupancy"))
        save_class_png(smap.class_map(), stem.parent / (stem.name + "_classes.png"))
    return npz


def _fail(path: Path, msg: str) -> MapFileError:
    return MapFileError(f"{path}: {msg}")


def load_semantic_map(path: str | Path, head: LinearHead,
                      config: SemanticMapConfig | None = None) -> SemanticMap:
    """Read a map written by :func:`save_semantic_map` for ``head``.

    Raises :class:`MapFileError` if the file is missing or malformed, or the header's feature dim
    or head checksum differs from ``head``'s.
    """
    npz_path = _stem(path).with_suffix(".npz")
    if not npz_path.is_file():
        raise MapFileError(f"semantic map file {str(npz_path)!r} not found")
    try:
        with np.load(npz_path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as exc:
        raise _fail(npz_path, f"cannot read: {exc}") from exc
    if "header" not in data:
        raise _fail(npz_path, "no header")
    try:
        header = json.loads(str(data["header"]))
    except json.JSONDecodeError as exc:
        raise _fail(npz_path, f"header is not JSON: {exc}") from exc
    if header.get("format") != FORMAT or header.get("version") != VERSION:
        raise _fail(npz_path, f"not a {FORMAT} v{VERSION} file (format "
                              f"{header.get('format')!r}, version {header.get('version')!r})")
    if header["feature_dim"] != head.feature_dim:
        raise _fail(npz_path, f"made with {header['feature_dim']}-dim features "
                              f"(extractor {header.get('extractor')!r}), the head takes "
                              f"{head.feature_dim}")
    if header["num_classes"] != head.num_classes:
        raise _fail(npz_path, f"made with a {header['num_classes']}-class head, this one has "
                              f"{head.num_classes}")
    if header["head_checksum"] != head.checksum:
        raise _fail(npz_path, f"made with another head ({header.get('head_name')!r}, checksum "
                              f"{header['head_checksum']}) than the one given ({head.name!r}, "
                              f"checksum {head.checksum})")
    n = int(header["num_cells"])
    want = {"features": (np.float16, (n, head.feature_dim)), "gx": (np.int32, (n,)),
            "gy": (np.int32, (n,)), "weight": (np.float32, (n,)), "score": (np.float32, (n,)),
            "classes": (np.int16, (n,)), "converged": (np.uint8, (n,))}
    for key, (dtype, shape) in want.items():
        a = data.get(key)
        if a is None or a.dtype != dtype or a.shape != shape:
            got = "missing" if a is None else f"{a.dtype} {a.shape}"
            raise _fail(npz_path, f"array {key!r} should be {np.dtype(dtype)} {shape}, got {got}")
        data[key] = np.ascontiguousarray(a)
    if n:
        keys = data["gx"].astype(np.int64) << 32 | (data["gy"].astype(np.int64) & 0xFFFFFFFF)
        if np.unique(keys).size != n:
            raise _fail(npz_path, "two stored cells share a lattice position")
        if not np.isfinite(data["features"].astype(np.float32)).all():
            raise _fail(npz_path, "features hold NaN/Inf")
    geometry = GridGeometry(int(header["width"]), int(header["height"]),
                            float(header["resolution_m"]), float(header["origin_x_m"]),
                            float(header["origin_y_m"]))
    smap = SemanticMap(geometry, head, config, extractor_name=header.get("extractor", ""))
    try:
        smap._restore(data, (int(header["window_origin_gx"]), int(header["window_origin_gy"])),
                      geometry)
    except ValueError as exc:
        raise _fail(npz_path, str(exc)) from exc
    _restore_convergence_state(smap, header.get("convergence_checkpoint"), npz_path)
    return smap


def convergence_state(smap: SemanticMap) -> dict:
    """The map-level convergence-checkpoint state: ``T_map_cam`` of the last convergence
    checkpoint (row-major 4x4, None before the first frame) and ``num_checkpoints``."""
    T = smap._checkpoint_pose
    return {"T_map_cam": None if T is None else [float(v) for v in np.asarray(T).reshape(-1)],
            "num_checkpoints": int(smap.num_checkpoints)}


def _restore_convergence_state(smap: SemanticMap, state, path: Path) -> None:
    if state is None:  # a file written before the state was saved
        return
    if not isinstance(state, dict):
        raise _fail(path, "convergence_checkpoint must be an object")
    T = state.get("T_map_cam")
    if T is not None:
        try:
            T = np.asarray(T, dtype=np.float64).reshape(4, 4)
        except (TypeError, ValueError) as exc:
            raise _fail(path, f"convergence_checkpoint.T_map_cam is not a 4x4 matrix: {exc}"
                        ) from exc
        if not np.isfinite(T).all():
            raise _fail(path, "convergence_checkpoint.T_map_cam holds NaN/Inf")
        smap._checkpoint_pose = T
    n = state.get("num_checkpoints", 0)
    if not isinstance(n, int) or n < 0:
        raise _fail(path, f"convergence_checkpoint.num_checkpoints must be an int >= 0, got {n!r}")
    smap.num_checkpoints = n


def save_class_png(class_map: np.ndarray, path: str | Path) -> Path:
    """Palette PNG of a class map (H, W) (-1 = no feature); top row = highest y."""
    from PIL import Image

    cm = np.asarray(class_map)
    idx = np.where((cm >= 0) & (cm < ade20k.NUM_CLASSES), cm + 1, 0).astype(np.uint8)
    img = Image.fromarray(np.flipud(idx), mode="P")
    pal = np.zeros((256, 3), dtype=np.uint8)
    pal[1:ade20k.NUM_CLASSES + 1] = ade20k.palette()
    img.putpalette(pal.ravel().tolist())
    path = Path(path)
    img.save(path)
    return path


def load_class_png(path: str | Path) -> np.ndarray:
    """The class map int16 (H, W) of a PNG written by :func:`save_class_png` (-1 = none)."""
    from PIL import Image

    img = Image.open(path)
    if img.mode != "P":
        raise MapFileError(f"{path}: expected a palette (mode P) PNG, got mode {img.mode}")
    idx = np.flipud(np.asarray(img)).astype(np.int16)
    return idx - 1
