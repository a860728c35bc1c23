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
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Optional, Tuple

import numpy as np

from segue.grid import GridGeometry, OccupancyGrid, save_map_server
from segue.mapping.semantic_map import SemanticMap, SemanticMapConfig
from segue.perception import ade20k
from segue.perception.heads import LinearHead

if TYPE_CHECKING:
    import zipfile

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
             classes=cells["classes"], converged=cells["converged"],
             checkpoint_ref=cells["checkpoint_ref"], checkpoint_pending=cells["checkpoint_pending"])
    stem.with_suffix(".json").write_text(json.dumps(header, indent=2) + "\n")
    if occupancy is not None:
        save_map_server(occupancy, stem.parent / (stem.name + "_occupancy"))
        save_class_png(smap.class_map(), stem.parent / (stem.name + "_classes.png"))
    return npz


def _fail(path: Path, msg: str) -> MapFileError:
    return MapFileError(f"{path}: {msg}")


#: bounds on what a map file may ask for (checked before any array is read or allocated)
MAX_GRID_SIDE_CELLS = 100_000  #: width or height of the grid (5 km at 0.05 m)
MAX_GRID_CELLS = 64_000_000  #: width x height (the window's per-cell arrays)
MAX_LATTICE_COORD = 1_000_000  #: |lattice coordinate| of the window and of every stored cell
MAX_STORED_CELLS = 64_000_000
MAX_HEADER_CHARS = 1_000_000
MAX_EXPANSION = 64  #: a compressed array may expand at most this much
#: the arrays of a map file: dtype and shape (n = num_cells, d = feature_dim)
_ARRAYS = {"features": (np.float16, 2), "gx": (np.int32, 1), "gy": (np.int32, 1),
           "weight": (np.float32, 1), "score": (np.float32, 1), "classes": (np.int16, 1),
           "converged": (np.uint8, 1)}
#: the per-cell convergence-checkpoint state (score at the last checkpoint, NaN = none yet; updated
#: since): written since the mapper resumes from checkpoints, optional when reading (older files)
_STATE_ARRAYS = {"checkpoint_ref": (np.float32, 1), "checkpoint_pending": (np.uint8, 1)}
#: header keys load_semantic_map needs, with the JSON types they must have
_HEADER_KEYS = {"format": (str,), "version": (int,), "resolution_m": (int, float),
                "origin_x_m": (int, float), "origin_y_m": (int, float), "width": (int,),
                "height": (int,), "window_origin_gx": (int,), "window_origin_gy": (int,),
                "feature_dim": (int,), "num_classes": (int,), "head_checksum": (str, int),
                "num_cells": (int,)}

#: a check of an npy member's (dtype, shape) before its data is read: a message, or None if fine
_MemberCheck = Callable[[np.dtype, Tuple[int, ...]], Optional[str]]
#: numpy.lib.format: numpy's stubs leave its npy header readers untyped
_NPY: Any = np.lib.format


def _read_member(zf: zipfile.ZipFile, npz_path: Path, key: str, check: _MemberCheck
                 ) -> np.ndarray:
    """Array ``key`` of an open npz (a ZipFile), its npy header checked by ``check(dtype,
    shape)`` (a message or None) before the data is read, so that a header cannot make the
    reader allocate more than the map header allows."""
    import zipfile

    try:
        info = zf.getinfo(key + ".npy")
    except KeyError:
        raise _fail(npz_path, f"array {key!r} is missing") from None
    try:
        with zf.open(info) as f:
            version = _NPY.read_magic(f)
            if version == (1, 0):
                shape, fortran, dtype = _NPY.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, fortran, dtype = _NPY.read_array_header_2_0(f)
            else:
                raise _fail(npz_path, f"array {key!r}: unsupported npy version {version}")
            if dtype.hasobject:
                raise _fail(npz_path, f"array {key!r} holds Python objects")
            problem = check(dtype, tuple(shape))
            if problem:
                raise _fail(npz_path, f"array {key!r} {problem}")
            count = int(np.prod(shape, dtype=np.int64))
            nbytes = count * dtype.itemsize
            if nbytes > info.file_size:
                raise _fail(npz_path, f"array {key!r} claims {nbytes} bytes, its zip member "
                                      f"holds {info.file_size}")
            if info.compress_type != zipfile.ZIP_STORED and \
                    nbytes > MAX_EXPANSION * info.compress_size + 2 ** 20:
                raise _fail(npz_path, f"array {key!r} expands from {info.compress_size} to "
                                      f"{nbytes} bytes (more than {MAX_EXPANSION}x)")
            raw = f.read(nbytes)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        if isinstance(exc, MapFileError):
            raise
        raise _fail(npz_path, f"cannot read array {key!r}: {exc}") from exc
    if len(raw) != count * dtype.itemsize:
        raise _fail(npz_path, f"array {key!r} is truncated ({len(raw)} of "
                              f"{count * dtype.itemsize} bytes)")
    a = np.frombuffer(raw, dtype=dtype, count=count)
    return a.reshape(shape, order="F" if fortran else "C")


def _check_header(npz_path: Path, header: Any) -> dict[str, Any]:
    """The header as a dict, every key load_semantic_map uses present, typed and in bounds."""
    if not isinstance(header, dict):
        raise _fail(npz_path, f"header is a JSON {type(header).__name__}, not an object")
    missing = [k for k in _HEADER_KEYS if k not in header]
    if header.get("format") != FORMAT or header.get("version") != VERSION:
        raise _fail(npz_path, f"not a {FORMAT} v{VERSION} file (format "
                              f"{header.get('format')!r}, version {header.get('version')!r})")
    if missing:
        raise _fail(npz_path, f"header lacks {', '.join(missing)}")
    for key, types in _HEADER_KEYS.items():
        v = header[key]
        if isinstance(v, bool) or not isinstance(v, types):
            raise _fail(npz_path, f"header {key} = {v!r} is not a "
                                  f"{' or '.join(t.__name__ for t in types)}")
    for key in ("resolution_m", "origin_x_m", "origin_y_m"):
        if not math.isfinite(header[key]):
            raise _fail(npz_path, f"header {key} = {header[key]!r} is not finite")
    if not header["resolution_m"] > 0:
        raise _fail(npz_path, f"header resolution_m = {header['resolution_m']} is not > 0")
    w, h = header["width"], header["height"]
    if not (0 <= w <= MAX_GRID_SIDE_CELLS and 0 <= h <= MAX_GRID_SIDE_CELLS) \
            or w * h > MAX_GRID_CELLS:
        raise _fail(npz_path, f"grid of {w} x {h} cells is out of bounds (at most "
                              f"{MAX_GRID_SIDE_CELLS} a side and {MAX_GRID_CELLS} cells)")
    for key in ("window_origin_gx", "window_origin_gy"):
        if abs(header[key]) > MAX_LATTICE_COORD:
            raise _fail(npz_path, f"header {key} = {header[key]} is more than "
                                  f"{MAX_LATTICE_COORD} cells from the lattice origin")
    n = header["num_cells"]
    if not 0 <= n <= MAX_STORED_CELLS:
        raise _fail(npz_path, f"header num_cells = {n} is out of bounds (0..{MAX_STORED_CELLS})")
    if not 0 < header["feature_dim"] <= 65536:
        raise _fail(npz_path, f"header feature_dim = {header['feature_dim']} is out of bounds")
    return header


def load_semantic_map(path: str | Path, head: LinearHead,
                      config: SemanticMapConfig | None = None) -> SemanticMap:
    """Read a map written by :func:`save_semantic_map` for ``head``.

    Raises :class:`MapFileError` (naming the problem) if the file is missing or malformed (a
    header that is not an object, lacks a key or has a value out of bounds; an array of the
    wrong dtype or shape; cell coordinates far off the lattice), or the header's feature dim or
    head checksum differs from ``head``'s. Only the known arrays are read, each after its npy
    header was checked against the map header, so a file cannot make the reader allocate more
    than the header's bounds allow.
    """
    import zipfile

    npz_path = _stem(path).with_suffix(".npz")
    if not npz_path.is_file():
        raise MapFileError(f"semantic map file {str(npz_path)!r} not found")
    try:
        zf = zipfile.ZipFile(npz_path)
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise _fail(npz_path, f"cannot read: {exc}") from exc
    with zf:
        if "header.npy" not in zf.namelist():
            raise _fail(npz_path, "no header")

        def header_ok(dtype: np.dtype, shape: tuple[int, ...]) -> str | None:
            if shape != () or dtype.kind not in "US":
                return f"should be a string, got {dtype} {shape}"
            if dtype.itemsize > 4 * MAX_HEADER_CHARS:
                return f"is longer than {MAX_HEADER_CHARS} characters"
            return None

        raw = _read_member(zf, npz_path, "header", header_ok)
        try:
            text = raw.reshape(()).item()
            text = text.decode("utf-8") if isinstance(text, bytes) else str(text)
            header = json.loads(text)
        except (ValueError, UnicodeDecodeError) as exc:
            raise _fail(npz_path, f"header is not JSON: {exc}") from exc
        header = _check_header(npz_path, header)
        if header["feature_dim"] != head.feature_dim:
            raise _fail(npz_path, f"made with {header['feature_dim']}-dim features "
                                  f"(extractor {header.get('extractor')!r}), the head takes "
                                  f"{head.feature_dim}")
        if header["num_classes"] != head.num_classes:
            raise _fail(npz_path, f"made with a {header['num_classes']}-class head, this one has "
                                  f"{head.num_classes}")
        if header["head_checksum"] != head.checksum:
            raise _fail(npz_path, f"made with another head ({header.get('head_name')!r}, "
                                  f"checksum {header['head_checksum']}) than the one given "
                                  f"({head.name!r}, checksum {head.checksum})")
        n = header["num_cells"]
        data = {}
        members = {name[:-4] for name in zf.namelist() if name.endswith(".npy")}
        state = [k for k in _STATE_ARRAYS if k in members]
        if state and len(state) != len(_STATE_ARRAYS):
            raise _fail(npz_path, f"holds {state[0]!r} without "
                                  f"{[k for k in _STATE_ARRAYS if k not in state][0]!r}")
        wanted = {**_ARRAYS, **({k: _STATE_ARRAYS[k] for k in state})}
        for key, (dtype, ndim) in wanted.items():
            shape = (n, head.feature_dim) if ndim == 2 else (n,)

            def ok(got_dtype: np.dtype, got_shape: tuple[int, ...], dtype: Any = dtype,
                   shape: tuple[int, ...] = shape) -> str | None:
                if got_dtype != np.dtype(dtype) or got_shape != shape:
                    return f"should be {np.dtype(dtype)} {shape}, got {got_dtype} {got_shape}"
                return None

            data[key] = np.ascontiguousarray(_read_member(zf, npz_path, key, ok))
    wx, wy = header["window_origin_gx"], header["window_origin_gy"]
    if n:
        for key, w0 in (("gx", wx), ("gy", wy)):
            far = np.abs(data[key].astype(np.int64) - w0)
            if int(far.max()) > MAX_LATTICE_COORD:
                i = int(np.argmax(far))
                raise _fail(npz_path, f"stored cell {i} has {key} = {int(data[key][i])}, more "
                                      f"than {MAX_LATTICE_COORD} cells from the window "
                                      f"({key[1]} = {w0})")
        keys = data["gx"].astype(np.int64) << 32 | (data["gy"].astype(np.int64) & 0xFFFFFFFF)
        if np.unique(keys).size != n:
            raise _fail(npz_path, "two stored cells share a lattice position")
        if not np.isfinite(data["features"].astype(np.float32)).all():
            raise _fail(npz_path, "features hold NaN/Inf")
        for key in ("weight", "score"):
            if not np.isfinite(data[key]).all():
                raise _fail(npz_path, f"{key} holds NaN/Inf")
    try:
        geometry = GridGeometry(header["width"], header["height"],
                                float(header["resolution_m"]), float(header["origin_x_m"]),
                                float(header["origin_y_m"]))
        smap = SemanticMap(geometry, head, config,
                           extractor_name=str(header.get("extractor", "")))
        smap._restore(data, (wx, wy), geometry)
    except (ValueError, MemoryError) as exc:
        raise _fail(npz_path, str(exc) or type(exc).__name__) from exc
    _restore_convergence_state(smap, header.get("convergence_checkpoint"), npz_path)
    return smap


def convergence_state(smap: SemanticMap) -> dict:
    """The map-level convergence-checkpoint state: ``T_map_cam`` of the last convergence
    checkpoint (row-major 4x4, None before the first frame) and ``num_checkpoints``."""
    T = smap._checkpoint_pose
    return {"T_map_cam": None if T is None else [float(v) for v in np.asarray(T).reshape(-1)],
            "num_checkpoints": int(smap.num_checkpoints)}


def _restore_convergence_state(smap: SemanticMap, state: Any, path: Path) -> None:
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
