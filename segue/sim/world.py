"""Gazebo world import (SDF 1.4-1.7): collision geometry of every model, with an ADE20K class.

``load_world(path, model_paths)`` reads a ``.world`` (or a ``model.sdf``) and returns a
:class:`World`: one triangle soup in the world (= map) frame, with per-triangle class, model and
obstacle flag. What it understands:

* ``<model>`` with ``<link>``/``<collision>``/``<geometry>`` and nested ``<model>``;
* ``<include>`` (in the world or in a model) with ``<uri>``, ``<name>`` and ``<pose>`` overrides;
  ``model://NAME/...``, ``model:///NAME/...``, ``file://...`` (absolute or relative to the world,
  the model folder or a model path's parent), ``package://NAME/...`` and plain paths;
* geometry: ``mesh`` (COLLADA, STL, OBJ; ``<scale>``, ``<submesh>``), ``box``, ``cylinder``,
  ``sphere``, ``plane``; poses compose world <- model <- link <- collision (``frame=''`` only);
* blemishes Gazebo accepts: leading blank lines or a BOM before the XML declaration, stray text,
  broken XML that lxml's recovering parser can read.

Real worlds are messy: a missing mesh, an unresolvable URI, an unsupported geometry or a broken
triangle is a warning counted in :attr:`World.report`, never an exception. Only an unreadable
top-level file raises :class:`WorldError`.
"""
from __future__ import annotations

import logging
import os
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from segue.grid import FREE, OCCUPIED, GridGeometry, OccupancyGrid
from segue.sim import meshes
from segue.sim.classes import DATA_DIR, ClassTable, default_table, standing_triangles
from segue.transforms import make_T, pose_to_T

log = logging.getLogger(__name__)

MODEL_PATH_ENV = "GAZEBO_MODEL_PATH"
MAX_NESTING = 16  #: deeper model/include nesting is ignored (and warned about)
#: the most cells a slice of the world (the simulator's collision grid) may have: 100 M cells
#: are 200 m x 200 m at 0.02 m (about 200 MB while slicing); a world whose obstacles lie farther
#: apart raises WorldError with its extent instead of allocating gigabytes
MAX_SLICE_CELLS = 100_000_000


class WorldError(ValueError):
    """The world file itself cannot be read."""


@dataclass
class ImportReport:
    """Warnings of an import, counted by kind (``missing_mesh``, ``unresolved_uri``, ...)."""

    counts: Counter = field(default_factory=Counter)
    messages: list[str] = field(default_factory=list)
    max_messages: int = 200

    def warn(self, kind: str, message: str) -> None:
        self.counts[kind] += 1
        if len(self.messages) < self.max_messages:
            self.messages.append(f"{kind}: {message}")
        log.warning("world import: %s: %s", kind, message)

    def note(self, kind: str, n: int = 1) -> None:
        """Count something that is not worth a warning (e.g. meshes loaded)."""
        self.counts[kind] += n

    @property
    def num_warnings(self) -> int:
        return sum(v for k, v in self.counts.items() if not k.startswith("ok_"))


@dataclass
class ModelInfo:
    """One model instance of the world."""

    name: str  #: scoped instance name, e.g. ``Bed_01_001::aws_robomaker_residential_Bed_01``
    uri: str | None  #: the include URI it came from, if any
    T_world_model: np.ndarray
    num_triangles: int = 0
    class_names: tuple[str, ...] = ()  #: classes of its collisions
    default_class_used: bool = False  #: some collision got the table's default class


@dataclass
class World:
    """Triangles of all collision geometry in the world frame, with an ADE20K class each."""

    vertices: np.ndarray  #: (V, 3) float32 [m], world (= map) frame
    triangles: np.ndarray  #: (T, 3) int32
    tri_class: np.ndarray  #: (T,) int16 ADE20K class index 0..149
    tri_model: np.ndarray  #: (T,) int32 index into ``models``
    tri_obstacle: np.ndarray  #: (T,) bool; False for floor/ceiling/rug-like surfaces
    models: list[ModelInfo]
    report: ImportReport
    name: str = "world"
    #: a collision-free start pose (x, y, yaw) for the robot, when the world suggests one
    spawn_pose: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32).reshape(-1, 3)
        self.triangles = np.ascontiguousarray(self.triangles, dtype=np.int32).reshape(-1, 3)
        n = len(self.triangles)
        self.tri_class = np.ascontiguousarray(self.tri_class, dtype=np.int16).reshape(n)
        self.tri_model = np.ascontiguousarray(self.tri_model, dtype=np.int32).reshape(n)
        self.tri_obstacle = np.ascontiguousarray(self.tri_obstacle, dtype=bool).reshape(n)

    @property
    def num_triangles(self) -> int:
        return int(len(self.triangles))

    def triangle_vertices(self, mask: np.ndarray | None = None) -> np.ndarray:
        """(T, 3, 3) float64 corners (of the triangles in ``mask``)."""
        tris = self.triangles if mask is None else self.triangles[mask]
        return self.vertices[tris].astype(np.float64)

    def bounds(self, obstacles_only: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) corners [m] of all triangles (or of the obstacle triangles)."""
        tris = self.triangles[self.tri_obstacle] if obstacles_only else self.triangles
        if len(tris) == 0:
            return np.zeros(3), np.zeros(3)
        v = self.vertices[np.unique(tris)].astype(np.float64)
        return v.min(axis=0), v.max(axis=0)

    def class_histogram(self) -> dict[str, int]:
        """Number of triangles per ADE20K class name."""
        from segue.sim.classes import ade20k_classes

        names = ade20k_classes()
        ids, counts = np.unique(self.tri_class, return_counts=True)
        return {names[i]: int(c) for i, c in zip(ids, counts)}

    def slice_occupancy(self, z_min_m: float = 0.05, z_max_m: float = 0.4,
                        resolution_m: float = 0.05, padding_m: float = 0.5,
                        geometry: GridGeometry | None = None,
                        obstacles_only: bool = True) -> OccupancyGrid:
        """2D occupancy of the geometry between two heights (floor/ceiling-like excluded).

        A cell is occupied when any obstacle surface passes through it within
        ``[z_min_m, z_max_m]``; all other cells are free. The grid covers the obstacle bounds
        plus ``padding_m`` unless ``geometry`` is given.
        """
        from segue.sim.native import slice_mask

        mask = self.tri_obstacle if obstacles_only else np.ones(self.num_triangles, bool)
        if geometry is None:
            geometry = _band_geometry(self.triangle_vertices(mask), z_min_m, z_max_m,
                                      resolution_m, padding_m)
        if geometry.size > MAX_SLICE_CELLS:
            raise WorldError(self._too_large(geometry, mask, z_min_m, z_max_m))
        occ = slice_mask(self.vertices, self.triangles, mask, z_min_m, z_max_m, geometry)
        return OccupancyGrid(np.where(occ, np.int8(OCCUPIED), np.int8(FREE)), geometry)

    def _too_large(self, geometry: GridGeometry, mask: np.ndarray, z_min_m: float,
                   z_max_m: float) -> str:
        """Why a slice grid is refused: its extent, its size, and the models at its edges."""
        g = geometry
        w_m, h_m = g.width * g.resolution_m, g.height * g.resolution_m
        tris = self.triangle_vertices(mask)
        band = (tris[:, :, 2].max(axis=1) >= z_min_m) & (tris[:, :, 2].min(axis=1) <= z_max_m)
        idx = np.flatnonzero(mask)[band]
        edge_models = []
        if len(idx):
            centre = tris[band][:, :, :2].mean(axis=1)
            for k in (np.argmin(centre[:, 0]), np.argmax(centre[:, 0]),
                      np.argmin(centre[:, 1]), np.argmax(centre[:, 1])):
                name = self.models[int(self.tri_model[idx[k]])].name if self.models else "?"
                if name not in edge_models:
                    edge_models.append(name)
        return (f"world {self.name!r}: the obstacles between z = {z_min_m} and {z_max_m} m span "
                f"{w_m:.1f} m x {h_m:.1f} m (x {g.origin_x_m:.1f}..{g.origin_x_m + w_m:.1f}, "
                f"y {g.origin_y_m:.1f}..{g.origin_y_m + h_m:.1f}); a {g.resolution_m} m grid "
                f"of them would have {g.width} x {g.height} = {g.size} cells, more than "
                f"{MAX_SLICE_CELLS}. Models at the edges: {', '.join(edge_models)}. Remove "
                f"far-off models or use a coarser resolution.")


# ----------------------------------------------------------------------------------------------
# Slicing
# ----------------------------------------------------------------------------------------------
def _clip_polygons_z(tri: np.ndarray, z0: float, z1: float) -> list[np.ndarray]:
    """Clip one triangle (3, 3) to z0 <= z <= z1; returns the clipped convex polygon (or [])."""
    poly = [p for p in tri]
    for keep_above, zc in ((True, z0), (False, z1)):
        out = []
        n = len(poly)
        for i in range(n):
            a, b = poly[i], poly[(i + 1) % n]
            ina = a[2] >= zc if keep_above else a[2] <= zc
            inb = b[2] >= zc if keep_above else b[2] <= zc
            if ina:
                out.append(a)
            if ina != inb:
                t = (zc - a[2]) / (b[2] - a[2])
                out.append(a + t * (b - a))
        poly = out
        if len(poly) < 3:
            if len(poly) == 0:
                return []
            break
    return [np.array(poly)]


def _band_geometry(tris: np.ndarray, z_min_m: float, z_max_m: float, resolution_m: float,
                   padding_m: float) -> GridGeometry:
    """Grid covering the triangles that reach into a height band, plus padding."""
    zmin = tris[:, :, 2].min(axis=1) if len(tris) else np.zeros(0)
    zmax = tris[:, :, 2].max(axis=1) if len(tris) else np.zeros(0)
    tris = tris[(zmax >= z_min_m) & (zmin <= z_max_m)]
    if len(tris):
        lo = tris[:, :, :2].reshape(-1, 2).min(axis=0) - padding_m
        hi = tris[:, :, :2].reshape(-1, 2).max(axis=0) + padding_m
    else:
        lo, hi = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    lo = np.floor(lo / resolution_m) * resolution_m
    w = max(1, int(np.ceil((hi[0] - lo[0]) / resolution_m)))
    h = max(1, int(np.ceil((hi[1] - lo[1]) / resolution_m)))
    return GridGeometry(w, h, resolution_m, float(lo[0]), float(lo[1]))


def slice_triangles_reference(tris: np.ndarray, z_min_m: float, z_max_m: float,
                              geometry: GridGeometry) -> np.ndarray:
    """Slow reference of the C++ slice (for tests): (H, W) bool of cells touched by samples.

    Each clipped piece is sampled densely (a quarter cell apart, edges included); this marks
    the cells the surface passes through, except where it only grazes a cell's corner.
    """
    tris = np.asarray(tris, dtype=np.float64).reshape(-1, 3, 3)
    out = np.zeros(geometry.shape, dtype=bool)
    step = geometry.resolution_m / 4.0
    pts_all = []
    for tri in tris:
        for poly in _clip_polygons_z(tri, z_min_m, z_max_m):
            p2 = poly[:, :2]
            for k in range(1, len(p2) - 1):
                pts_all.append(_sample_triangle_2d(p2[0], p2[k], p2[k + 1], step))
            if len(p2) <= 2:
                pts_all.append(_sample_segment_2d(p2[0], p2[-1], step))
    if pts_all:
        pts = np.concatenate(pts_all)
        cx, cy = geometry.world_to_cell(pts[:, 0], pts[:, 1])
        ok = geometry.contains(cx, cy)
        out[cy[ok], cx[ok]] = True
    return out


def _sample_segment_2d(a: np.ndarray, b: np.ndarray, step: float) -> np.ndarray:
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return a + t * (b - a)


def _sample_triangle_2d(a: np.ndarray, b: np.ndarray, c: np.ndarray, step: float) -> np.ndarray:
    """Points covering a 2D triangle (possibly degenerate, e.g. a vertical wall's projection)."""
    n = int(np.ceil(max(np.linalg.norm(b - a), np.linalg.norm(c - a), np.linalg.norm(c - b))
                    / step)) + 1
    n = max(n, 2)
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = (i + j) <= n
    u = (i[keep] / n)[:, None]
    v = (j[keep] / n)[:, None]
    return a + u * (b - a) + v * (c - a)


# ----------------------------------------------------------------------------------------------
# SDF parsing
# ----------------------------------------------------------------------------------------------
def _parse_xml(path: Path, report: ImportReport) -> ET.Element:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise WorldError(f"cannot read world file {path}: {exc}") from exc
    text = raw.decode("utf-8", errors="replace")
    stripped = text.lstrip("\ufeff \t\r\n")
    if not stripped.strip():
        raise WorldError(f"{path}: the file is empty ({len(raw)} bytes, no XML)")
    if stripped != text:
        report.warn("xml_leading_whitespace", f"{path.name}: blank lines/BOM before the XML")
    try:
        return ET.fromstring(stripped)
    except ET.ParseError as exc:
        first_error = exc
    try:
        from lxml import etree

        parser = etree.XMLParser(recover=True, remove_comments=True)
        try:
            root = etree.fromstring(stripped.encode("utf-8"), parser)
        except etree.XMLSyntaxError as exc:
            raise WorldError(f"{path}: not XML ({first_error}; {exc})") from exc
        if root is None:
            raise WorldError(f"{path}: not XML ({first_error})")
        report.warn("xml_recovered", f"{path.name}: broken XML read in recovery mode "
                    f"({first_error})")
        return ET.fromstring(etree.tostring(root))
    except ImportError:
        raise WorldError(f"{path}: XML error {first_error} (lxml not available to recover)"
                         ) from first_error


def _floats(text: str | None, n: int, what: str, report: ImportReport,
            default: list[float]) -> list[float]:
    if text is None:
        return default
    try:
        vals = [float(v) for v in text.split()]
    except ValueError:
        report.warn("bad_value", f"{what}: {text!r} is not a list of numbers")
        return default
    if len(vals) != n:
        report.warn("bad_value", f"{what}: expected {n} numbers, got {text!r}")
        return default
    return vals


def _pose(elem: ET.Element | None, report: ImportReport, what: str) -> np.ndarray:
    """4x4 transform of an SDF ``<pose>`` child of ``elem`` (identity when absent)."""
    if elem is None:
        return np.eye(4)
    pe = elem.find("pose")
    if pe is None or pe.text is None or not pe.text.strip():
        return np.eye(4)
    frame = pe.get("relative_to", pe.get("frame", ""))
    if frame not in ("", None, "world", "__model__"):
        report.warn("pose_frame_ignored", f"{what}: pose relative to {frame!r} taken as parent")
    vals = pe.text.split()
    try:
        nums = [float(v) for v in vals]
    except ValueError:
        report.warn("bad_pose", f"{what}: {pe.text!r}")
        return np.eye(4)
    if pe.get("rotation_format") == "quat_xyzw" and len(nums) == 7:
        from scipy.spatial.transform import Rotation

        return make_T(Rotation.from_quat(nums[3:]).as_matrix(), nums[:3])
    if pe.get("degrees", "false").lower() in ("true", "1") and len(nums) == 6:
        nums[3:] = list(np.radians(nums[3:]))
    if len(nums) != 6:
        report.warn("bad_pose", f"{what}: expected 6 numbers, got {pe.text!r}")
        return np.eye(4)
    return pose_to_T(*nums)


class _Importer:
    def __init__(self, world_path: Path, model_paths: list[Path], table: ClassTable,
                 report: ImportReport, primitive_segments: int) -> None:
        self.world_dir = world_path.parent
        self.model_paths = model_paths
        self.table = table
        self.report = report
        self.segments = primitive_segments
        self.mesh_cache: dict[tuple[str, str | None], meshes.Mesh | None] = {}
        self.pieces: list[tuple[meshes.Mesh, int, bool, int]] = []  # mesh, class, obstacle, model
        self.models: list[ModelInfo] = []

    # -- URIs ------------------------------------------------------------------------------
    def _model_dir(self, name: str) -> Path | None:
        for base in self.model_paths:
            d = base / name
            if d.is_dir():
                return d
        return None

    def resolve(self, uri: str, context_dir: Path | None) -> Path | None:
        """File (or model folder) a URI names; None when it cannot be found."""
        uri = uri.strip()
        if uri.startswith("model://"):
            rest = uri[len("model://"):].lstrip("/")
            name, _, sub = rest.partition("/")
            d = self._model_dir(name)
            if d is None:
                return None
            p = d / sub if sub else d
            return p if p.exists() else None
        if uri.startswith("package://"):
            rest = uri[len("package://"):]
            name, _, sub = rest.partition("/")
            d = self._model_dir(name)
            if d is not None and (d / sub).exists():
                return d / sub
            return self._relative(rest, context_dir)
        if uri.startswith("file://"):
            rest = uri[len("file://"):]
            if rest.startswith("/") and Path(rest).exists():
                return Path(rest)
            return self._relative(rest.lstrip("/"), context_dir)
        if "://" in uri:
            return None
        p = Path(uri)
        if p.is_absolute():
            return p if p.exists() else None
        return self._relative(uri, context_dir)

    def _relative(self, rel: str, context_dir: Path | None) -> Path | None:
        bases = []
        if context_dir is not None:
            bases += [context_dir, context_dir.parent]
        bases.append(self.world_dir)
        for mp in self.model_paths:
            bases += [mp, mp.parent]
        for b in bases:
            p = b / rel
            if p.exists():
                return p
        # "models/NAME/meshes/x.dae" style: look NAME up on the model path
        parts = Path(rel).parts
        for i in range(len(parts) - 1):
            d = self._model_dir(parts[i])
            if d is not None:
                p = d.joinpath(*parts[i + 1:])
                if p.exists():
                    return p
        return None

    def _model_sdf(self, model_dir: Path) -> Path | None:
        cfg = model_dir / "model.config"
        if cfg.is_file():
            try:
                root = ET.fromstring(cfg.read_text(errors="replace").lstrip())
                best = None
                for s in root.findall("sdf"):
                    if s.text and (model_dir / s.text.strip()).is_file():
                        ver = tuple(float(x) for x in s.get("version", "0").split(".")[:2]
                                    if x.replace(".", "").isdigit())
                        if best is None or ver > best[0]:
                            best = (ver, model_dir / s.text.strip())
                if best is not None:
                    return best[1]
            except (ET.ParseError, ValueError):
                self.report.warn("bad_model_config", f"{cfg}")
        for name in ("model.sdf", "model-1_4.sdf", "model-1_5.sdf", "model-1_6.sdf"):
            if (model_dir / name).is_file():
                return model_dir / name
        sdfs = sorted(model_dir.glob("*.sdf"))
        return sdfs[0] if sdfs else None

    # -- elements --------------------------------------------------------------------------
    def world(self, root: ET.Element) -> None:
        world = root.find("world") if root.tag == "sdf" else root
        if world is None:
            # a model file given as world
            m = root.find("model") if root.tag == "sdf" else None
            if m is None:
                raise WorldError("no <world> or <model> element under <sdf>")
            self.model(m, np.eye(4), [], None, self.world_dir)
            return
        if world.tag == "model":
            self.model(world, np.eye(4), [], None, self.world_dir)
            return
        for child in world:
            if child.tag == "model":
                self.model(child, np.eye(4), [], None, self.world_dir)
            elif child.tag == "include":
                self.include(child, np.eye(4), [], self.world_dir)

    def include(self, inc: ET.Element, T_parent: np.ndarray, scope: list[str],
                context_dir: Path) -> None:
        if len(scope) > MAX_NESTING:
            self.report.warn("nesting_too_deep", f"{'::'.join(scope)}: include ignored "
                             f"(more than {MAX_NESTING} levels: a model including itself?)")
            return
        uri_e = inc.find("uri")
        uri = uri_e.text.strip() if uri_e is not None and uri_e.text else ""
        if not uri:
            self.report.warn("include_without_uri", "/".join(scope) or "world")
            return
        target = self.resolve(uri, context_dir)
        if target is None:
            self.report.warn("unresolved_uri", f"include {uri!r} (model path: "
                             f"{[str(p) for p in self.model_paths]})")
            return
        sdf_path = self._model_sdf(target) if target.is_dir() else target
        if sdf_path is None:
            self.report.warn("missing_model_sdf", f"{target}")
            return
        try:
            root = _parse_xml(sdf_path, self.report)
        except WorldError as exc:
            self.report.warn("bad_model_sdf", str(exc))
            return
        model = root.find("model") if root.tag == "sdf" else (root if root.tag == "model" else None)
        if model is None:
            self.report.warn("bad_model_sdf", f"{sdf_path}: no <model>")
            return
        name_e = inc.find("name")
        name_override = name_e.text.strip() if name_e is not None and name_e.text else None
        pose_e = inc.find("pose")
        pose_override = pose_e is not None and bool((pose_e.text or "").strip())
        T_override = _pose(inc, self.report, f"include {uri}") if pose_override else None
        self.model(model, T_parent, scope, uri, sdf_path.parent, name_override, T_override)

    def model(self, m: ET.Element, T_parent: np.ndarray, scope: list[str], uri: str | None,
              context_dir: Path, name_override: str | None = None,
              T_override: np.ndarray | None = None) -> None:
        name = name_override if name_override else m.get("name", "model")
        what = "::".join(scope + [name])
        if len(scope) > MAX_NESTING:
            self.report.warn("nesting_too_deep", f"{what}: model ignored")
            return
        T_model = T_parent @ (T_override if T_override is not None else _pose(m, self.report, what))
        # names from most to least specific: the model's own file name comes before the instance
        names = [m.get("name", "")] + ([name] if name != m.get("name") else []) + scope[::-1]
        info = ModelInfo(what, uri, T_model)
        index = len(self.models)
        self.models.append(info)
        n_before = len(self.pieces)
        for child in m:
            if child.tag == "link":
                self.link(child, T_model, names, index, context_dir, what)
            elif child.tag == "model":
                self.model(child, T_model, scope + [name], uri, context_dir)
            elif child.tag == "include":
                self.include(child, T_model, scope + [name], context_dir)
        own = self.pieces[n_before:]
        info.num_triangles = sum(p[0].num_triangles for p in own if p[3] == index)

    def link(self, link: ET.Element, T_model: np.ndarray, model_names: list[str], index: int,
             context_dir: Path, what: str) -> None:
        lname = link.get("name", "link")
        T_link = T_model @ _pose(link, self.report, f"{what}::{lname}")
        for col in link.findall("collision"):
            cname = col.get("name", "collision")
            where = f"{what}::{lname}::{cname}"
            T_col = T_link @ _pose(col, self.report, where)
            geom = col.find("geometry")
            if geom is None:
                self.report.warn("collision_without_geometry", where)
                continue
            mesh = self.geometry(geom, context_dir, where)
            if mesh is None or mesh.num_triangles == 0:
                continue
            match = self.table.lookup([cname, lname] + model_names)
            info = self.models[index]
            if match.class_name not in info.class_names:
                info.class_names = info.class_names + (match.class_name,)
            if match.is_default:
                info.default_class_used = True
                self.report.warn("default_class", f"{where}: no class rule matches, using "
                                 f"{match.class_name!r}")
            world_mesh, stats = meshes.clean(mesh.transformed(T_col))
            if stats.total:
                self.report.note("dropped_triangles", stats.total)
            if not match.obstacle:
                # floor, ceiling or rug by name: the geometry decides whether it stands up
                standing = standing_triangles(world_mesh.triangle_vertices())
                if standing.any():
                    wall = self.table.lookup([cname, lname] + model_names, obstacles_only=True)
                    if wall.is_default:
                        wall = self.table.lookup(["wall"], obstacles_only=True)
                    z = world_mesh.triangle_vertices()[standing][:, :, 2]
                    self.report.warn(
                        "class_geometry_conflict",
                        f"{where}: named like {match.class_name!r} ({match.matched_name!r}), but "
                        f"{int(standing.sum())} of its {world_mesh.num_triangles} triangles "
                        f"stand up {z.max() - z.min():.2f} m high: those are {wall.class_name!r} "
                        f"obstacles")
                    if wall.class_name not in info.class_names:
                        info.class_names = info.class_names + (wall.class_name,)
                    self.pieces.append((_sub_mesh(world_mesh, standing), wall.class_index,
                                        True, index))
                    if standing.all():
                        continue
                    world_mesh = _sub_mesh(world_mesh, ~standing)
            self.pieces.append((world_mesh, match.class_index, match.obstacle, index))

    def geometry(self, geom: ET.Element, context_dir: Path, where: str) -> meshes.Mesh | None:
        rep = self.report
        for g in geom:
            tag = g.tag
            if tag == "box":
                size = _floats(g.findtext("size"), 3, f"{where} box size", rep, [1.0, 1.0, 1.0])
                return meshes.box(size)
            if tag == "cylinder":
                r = _floats(g.findtext("radius"), 1, f"{where} radius", rep, [0.5])[0]
                length = _floats(g.findtext("length"), 1, f"{where} length", rep, [1.0])[0]
                return meshes.cylinder(r, length, self.segments)
            if tag == "sphere":
                r = _floats(g.findtext("radius"), 1, f"{where} radius", rep, [0.5])[0]
                return meshes.sphere(r, max(6, self.segments // 2), self.segments)
            if tag == "plane":
                n = _floats(g.findtext("normal"), 3, f"{where} normal", rep, [0.0, 0.0, 1.0])
                size = _floats(g.findtext("size"), 2, f"{where} size", rep, [100.0, 100.0])
                return meshes.plane(n, size)
            if tag == "mesh":
                return self.mesh(g, context_dir, where)
            if tag in ("empty",):
                return None
            rep.warn("unsupported_geometry", f"{where}: <{tag}>")
            return None
        rep.warn("collision_without_geometry", where)
        return None

    def mesh(self, g: ET.Element, context_dir: Path, where: str) -> meshes.Mesh | None:
        uri = (g.findtext("uri") or "").strip()
        scale = _floats(g.findtext("scale"), 3, f"{where} scale", self.report, [1.0, 1.0, 1.0])
        sub = g.find("submesh")
        submesh = (sub.findtext("name") or "").strip() or None if sub is not None else None
        if not uri:
            self.report.warn("mesh_without_uri", where)
            return None
        path = self.resolve(uri, context_dir)
        if path is None or not path.is_file():
            self.report.warn("missing_mesh", f"{where}: {uri}")
            return None
        key = (str(path), submesh)
        if key not in self.mesh_cache:
            try:
                self.mesh_cache[key] = meshes.load_mesh(path, submesh)
                self.report.note("ok_meshes_loaded")
            except meshes.MeshError as exc:
                self.report.warn("bad_mesh", f"{where}: {exc}")
                self.mesh_cache[key] = None
        mesh = self.mesh_cache[key]
        if mesh is None:
            return None
        if scale != [1.0, 1.0, 1.0]:
            return mesh.transformed(np.eye(4), scale)
        return mesh


def _sub_mesh(mesh: meshes.Mesh, keep: np.ndarray) -> meshes.Mesh:
    """The triangles ``keep`` of ``mesh`` (vertices shared, unused ones harmless)."""
    return meshes.Mesh(mesh.vertices, mesh.triangles[keep])


def default_model_paths(world_path: Path) -> list[Path]:
    """``<world dir>/models``, the world's folder, ``$GAZEBO_MODEL_PATH``, ``~/.gazebo/models``."""
    paths = [world_path.parent / "models", world_path.parent]
    for p in os.environ.get(MODEL_PATH_ENV, "").split(":"):
        if p:
            paths.append(Path(p))
    paths.append(Path.home() / ".gazebo" / "models")
    return paths


START_POSES_PATH = DATA_DIR / "start_poses.yaml"


@lru_cache(maxsize=4)
def _start_pose_table(path: Path) -> dict[str, tuple[float, float, float]]:
    import yaml

    raw = yaml.safe_load(Path(path).read_text()) or {}
    table = {}
    for name, entry in raw.items():
        pose = entry.get("pose") if isinstance(entry, dict) else None
        if pose is None or len(pose) != 3 or not all(np.isfinite(np.asarray(pose, float))):
            raise WorldError(f"{path}: start pose of {name!r} must be [x_m, y_m, yaw_rad]")
        table[str(name)] = (float(pose[0]), float(pose[1]), float(pose[2]))
    return table


def default_start_pose(name: str, path: str | Path = START_POSES_PATH
                       ) -> tuple[float, float, float] | None:
    """The documented start pose (x [m], y [m], yaw [rad]) of a shared world by its name (the
    .world file's stem), from ``segue/sim/data/start_poses.yaml``; None when it is not listed."""
    return _start_pose_table(Path(path)).get(name)


def load_world(path: str | Path, model_paths: list[str | Path] | None = None,
               class_table: ClassTable | None = None, default_class: str | None = None,
               primitive_segments: int = 24, name: str | None = None) -> World:
    """Import a Gazebo world (or model) file.

    ``model_paths`` plays GAZEBO_MODEL_PATH (searched in order for ``model://NAME``); when None,
    :func:`default_model_paths` is used. ``default_class`` overrides the class table's class for
    surfaces no rule matches. Problems inside the world are counted warnings (``report``).
    """
    path = Path(path)
    if not path.is_file():
        raise WorldError(f"world file not found: {path}")
    mp = [Path(p) for p in model_paths] if model_paths is not None else default_model_paths(path)
    table = class_table or default_table()
    if default_class is not None:
        table = table.with_default(default_class)
    report = ImportReport()
    root = _parse_xml(path, report)
    imp = _Importer(path, mp, table, report, primitive_segments)
    imp.world(root)
    world = _assemble(imp.pieces, imp.models, report, name or path.stem)
    # Gazebo worlds carry no robot: the shared worlds' start poses come from the package's table
    world.spawn_pose = default_start_pose(world.name)
    return world


def _assemble(pieces, models, report, name) -> World:
    if not pieces:
        report.warn("empty_world", "no collision geometry was imported")
    mesh = meshes.concatenate([p[0] for p in pieces])
    counts = [p[0].num_triangles for p in pieces]
    tri_class = np.repeat([p[1] for p in pieces], counts) if pieces else np.zeros(0)
    tri_obst = np.repeat([p[2] for p in pieces], counts) if pieces else np.zeros(0, bool)
    tri_model = np.repeat([p[3] for p in pieces], counts) if pieces else np.zeros(0)
    return World(mesh.vertices, mesh.triangles, tri_class, tri_model, tri_obst, models, report,
                 name)
