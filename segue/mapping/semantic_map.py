"""The 2D semantic feature map (VLMaps-style projection onto the occupancy grid).

A :class:`SemanticMap` lies on the occupancy grid's geometry (same resolution and origin). Each
observed cell holds its fused feature (N dims, stored fp16, accumulated in fp32), its observation
weight, the argmax class and score ``s = H(softmax(g(x))) / ln M`` of the linear head g, and a
convergence flag. Storage is sparse (slots in chunks allocated on demand, in the C++
``segue._core.FeatureStore``); the dense score grid and converged mask handed to the pose scorer
are updated incrementally, for the touched cells only.

Fusion is the running mean of all observations of a cell (the VLMaps default) or, with
``fusion="distance_weighted"``, the mean weighted by ``1 / (1 + (r / distance_weight_half_m)^2)``
of each observation's range r from the camera. g is affine, so the fused logits are the weighted
mean of the observations' logits; pass per-point logits (sampled from the extractor's patch
logits) to :meth:`SemanticMap.integrate` to avoid applying g per cell.

Convergence (the paper's ratio test, "a cell whose score stops falling"): ``s_prev / s_new <
convergence_ratio`` (1.1) converges a cell, which then leaves pose scoring (it keeps being
updated). With ``convergence_test="checkpoint"`` (the default) s_prev and s_new are the cell's
scores at two *convergence checkpoints*, i.e. after views from two distinct viewpoints: a
checkpoint is taken whenever the camera has moved ``checkpoint_distance_m`` from where the last
one was taken (:meth:`SemanticMap.observe_viewpoint`, called by :meth:`integrate` and
:meth:`integrate_projection` with the frame's camera pose), or when the owner calls
:meth:`SemanticMap.checkpoint`. Only cells updated since the last checkpoint are tested; a cell's
first checkpoint only records its score (its first feature never converges it). With
``convergence_test="update"`` the test runs on every update, against the score before that
frame: at camera rate two frames from nearly the same place barely differ, so nearly every cell
converged on its second frame, however far away it was seen (kept for comparison).

Cells live in a global lattice anchored at the first geometry; :meth:`SemanticMap.align_to`
re-indexes onto a grown or shifted grid without moving or losing any fused feature (cells that
fall outside a smaller grid are kept and reappear when the grid covers them again).

A grid off that lattice (an origin a fraction of a cell away, as cartographer or slam_toolbox
publish, or another resolution) makes :meth:`SemanticMap.align_to` *resample* the store onto the
new grid's lattice (:meth:`SemanticMap.resample_to`), losing no fused feature: every stored cell
goes to the new cells whose centres lie inside it (several when the new cells are finer, each
with the old cell's feature and weight), or, when it contains no new centre (coarser cells), to
the new cell under its own centre. A new cell fed by several old cells takes their
weight-weighted mean feature and the sum of their weights (the running mean of all their
observations), its score and class recomputed by the head, converged only if all of them were.
A new cell fed by one old cell keeps its stored fp16 feature, score, class and flag bit for bit.
Each resampling moves a feature by at most half a new cell; the convergence-checkpoint reference
of a resampled cell is its score at the resampling (as for a loaded map).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from segue.config import check
from segue.core import _core, core_geometry
from segue.grid import GridGeometry
from segue.perception.heads import LinearHead

FUSION_MODES = ("mean", "distance_weighted")
CONVERGENCE_TESTS = ("checkpoint", "update")


@dataclass(frozen=True)
class SemanticMapConfig:
    """Fusion and storage parameters of a :class:`SemanticMap`."""

    fusion: str = "mean"  #: "mean" (VLMaps) or "distance_weighted"
    distance_weight_half_m: float = 3.0  #: range at which an observation weighs 0.5 [m]
    convergence_ratio: float = 1.1  #: converged when s_prev / s_new < this
    #: "checkpoint": the ratio test compares a cell's scores at two convergence checkpoints
    #: (distinct viewpoints); "update": at every update, against the previous frame's score
    convergence_test: str = "checkpoint"
    #: a checkpoint is taken when the camera is this far (horizontally) from the last one [m]
    checkpoint_distance_m: float = 1.0
    #: ... or has turned this much since it [rad] (inf = never: turning on the spot shows the
    #: cells that stay in view from the same place)
    checkpoint_angle_rad: float = math.inf
    chunk_cells: int = 4096  #: slots allocated at a time
    logit_cache_cells: int = 16384  #: cells whose fp32 fused logits are cached

    def __post_init__(self) -> None:
        check(self.fusion in FUSION_MODES, f"fusion must be one of {FUSION_MODES}")
        check(self.distance_weight_half_m > 0, "distance_weight_half_m must be > 0")
        check(self.convergence_ratio > 1.0, "convergence_ratio must be > 1")
        check(self.convergence_test in CONVERGENCE_TESTS,
              f"convergence_test must be one of {CONVERGENCE_TESTS}")
        check(self.checkpoint_distance_m > 0, "checkpoint_distance_m must be > 0")
        check(self.checkpoint_angle_rad > 0, "checkpoint_angle_rad must be > 0")
        check(self.chunk_cells >= 1, "chunk_cells must be >= 1")
        check(self.logit_cache_cells >= 1, "logit_cache_cells must be >= 1")


@dataclass
class IntegrateStats:
    """Counts of one :meth:`SemanticMap.integrate` call."""

    points_in: int = 0
    points_fused: int = 0
    dropped_nonfinite_point: int = 0
    dropped_outside_map: int = 0
    dropped_bad_weight: int = 0
    dropped_nonfinite_feature: int = 0
    cells_touched: int = 0
    cells_new: int = 0
    cells_converged: int = 0
    logit_cache_misses: int = 0
    checkpoints: int = 0  #: convergence checkpoints taken (before fusing)

    @property
    def dropped(self) -> int:
        return (self.dropped_nonfinite_point + self.dropped_outside_map + self.dropped_bad_weight
                + self.dropped_nonfinite_feature)

    def __iadd__(self, other: IntegrateStats) -> IntegrateStats:
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))
        return self


class SemanticMap:
    """Sparse per-cell fused features with scores, classes and convergence (see module doc).

    Not thread-safe: one thread integrates (the C++ call releases the GIL while it runs).
    """

    def __init__(self, geometry: GridGeometry, head: LinearHead,
                 config: SemanticMapConfig | None = None, extractor_name: str = "") -> None:
        self.config = config or SemanticMapConfig()
        self.head = head
        self.extractor_name = extractor_name
        self._store = self._new_store()
        self._checkpoint_pose: np.ndarray | None = None  # T_map_cam of the last checkpoint
        self.num_checkpoints = 0  #: convergence checkpoints taken so far
        #: Cell (0, 0) of the global lattice is cell (0, 0) of the first geometry.
        self._anchor = GridGeometry(1, 1, geometry.resolution_m, geometry.origin_x_m,
                                    geometry.origin_y_m)
        self._set_window(geometry)

    def _new_store(self):
        c = self.config
        h = self.head
        return _core.FeatureStore(
            h.feature_dim, h.num_classes, h.weight, h.bias,
            convergence_ratio=c.convergence_ratio, chunk_cells=c.chunk_cells,
            logit_cache_cells=c.logit_cache_cells, convergence_test=c.convergence_test)

    # -- geometry -----------------------------------------------------------------------------
    @property
    def geometry(self) -> GridGeometry:
        return self._geometry

    @property
    def feature_dim(self) -> int:
        return self.head.feature_dim

    @property
    def num_classes(self) -> int:
        return self.head.num_classes

    @property
    def ln_num_classes(self) -> float:
        return math.log(self.head.num_classes)

    @property
    def window_origin(self) -> tuple[int, int]:
        """Global lattice coordinates of the current grid's cell (0, 0)."""
        return self._origin_g

    def _lattice_offset(self, geometry: GridGeometry) -> tuple[int, int]:
        res = self._anchor.resolution_m
        if abs(geometry.resolution_m - res) > 1e-9 * res:
            raise ValueError(f"semantic map resolution is {self._anchor.resolution_m} m, the new "
                             f"grid's {geometry.resolution_m} m: grids must share a resolution")
        try:
            return self._anchor.offset_of(geometry)
        except ValueError:
            a = self._anchor
            raise ValueError(f"grid origin ({geometry.origin_x_m}, {geometry.origin_y_m}) is not a "
                             f"whole number of {geometry.resolution_m} m cells from the semantic "
                             f"map's ({a.origin_x_m}, {a.origin_y_m})") from None

    def _set_window(self, geometry: GridGeometry) -> int:
        self._origin_g = self._lattice_offset(geometry)
        self._geometry = geometry
        self._core_geometry = core_geometry(geometry)
        self._slot = np.full(geometry.shape, -1, dtype=np.int32)
        self._score = np.ones(geometry.shape, dtype=np.float32)
        self._converged = np.zeros(geometry.shape, dtype=np.uint8)
        return int(self._store.fill_grids(self._slot, self._score, self._converged,
                                          self._core_geometry, *self._origin_g))

    def is_on_lattice(self, geometry: GridGeometry) -> bool:
        """Whether ``geometry`` has the map's resolution and an origin a whole number of cells
        (to 1e-3 cell) from the map's lattice: :meth:`align_to` then only re-indexes."""
        return self._anchor.is_aligned_with(geometry)

    def align_to(self, geometry: GridGeometry) -> int:
        """Follow ``geometry`` (the occupancy grid's: grown, shifted, rescaled); loses nothing.

        On the map's lattice (same resolution, origin a whole number of cells away) the cells
        are only re-indexed; otherwise the store is resampled onto the new lattice first
        (:meth:`resample_to`). Returns the number of stored cells that lie outside the new grid
        (kept, not shown).
        """
        if geometry == self._geometry:
            return self.num_observed_cells - int(np.count_nonzero(self._slot >= 0))
        if not self.is_on_lattice(geometry):
            self.resample_to(geometry)
            return self.num_observed_cells - int(np.count_nonzero(self._slot >= 0))
        inside = self._set_window(geometry)
        return self.num_observed_cells - inside

    #: new cells resampled per block (bounds the temporary feature arrays)
    _RESAMPLE_BLOCK = 65536

    def resample_to(self, geometry: GridGeometry) -> dict[str, int]:
        """Move every stored cell onto ``geometry``'s lattice (any resolution and origin) and
        make it the current grid (see the module doc for the rule). Returns cells_before,
        cells_after, merged (new cells fed by more than one old cell) and split (old cells that
        fed more than one new cell)."""
        old = self._store.cell_arrays()
        k = int(old["gx"].size)
        r0 = self._anchor.resolution_m
        r1 = geometry.resolution_m
        ox1, oy1 = geometry.origin_x_m, geometry.origin_y_m
        # each old cell's square [x0, x0 + r0) x [y0, y0 + r0) in the map frame
        x0 = self._anchor.origin_x_m + old["gx"].astype(np.float64) * r0
        y0 = self._anchor.origin_y_m + old["gy"].astype(np.float64) * r0

        def centre_range(lo, o):
            # new-lattice indices whose centres o + (i + 0.5) r1 lie in [lo, lo + r0)
            a = np.ceil((lo - o) / r1 - 0.5 - 1e-9).astype(np.int64)
            b = np.ceil((lo + r0 - o) / r1 - 0.5 - 1e-9).astype(np.int64)
            return a, np.maximum(b - a, 0)

        ix, nx = centre_range(x0, ox1)
        iy, ny = centre_range(y0, oy1)
        n = nx * ny
        none = n == 0  # a coarser new cell: the old cell goes to the cell under its centre
        if none.any():
            cx = np.floor((x0[none] + 0.5 * r0 - ox1) / r1).astype(np.int64)
            cy = np.floor((y0[none] + 0.5 * r0 - oy1) / r1).astype(np.int64)
            ix[none], iy[none] = cx, cy
            nx[none] = ny[none] = 1
            n = nx * ny
        # (source, new gx, new gy) pairs
        src = np.repeat(np.arange(k, dtype=np.int64), n)
        first = np.repeat(np.cumsum(n) - n, n)
        local = np.arange(src.size, dtype=np.int64) - first
        ngx = ix[src] + local % nx[src]
        ngy = iy[src] + local // nx[src]
        lim = np.iinfo(np.int32)
        if src.size and (min(ngx.min(), ngy.min()) < lim.min
                         or max(ngx.max(), ngy.max()) > lim.max):
            raise ValueError("resampled cell indices overflow int32")
        order = np.lexsort((ngx, ngy))
        src, ngx, ngy = src[order], ngx[order], ngy[order]
        new_cell = np.ones(src.size, dtype=bool)
        new_cell[1:] = (ngx[1:] != ngx[:-1]) | (ngy[1:] != ngy[:-1])
        starts = np.flatnonzero(new_cell)
        counts = np.diff(np.r_[starts, src.size])
        store = self._new_store()
        w_old = old["weight"].astype(np.float64)
        for b0 in range(0, starts.size, self._RESAMPLE_BLOCK):
            st = starts[b0:b0 + self._RESAMPLE_BLOCK]
            ct = counts[b0:b0 + self._RESAMPLE_BLOCK]
            single = ct == 1
            m = st.size
            gx = ngx[st].astype(np.int32)
            gy = ngy[st].astype(np.int32)
            first_src = src[st]
            weight = np.empty(m, np.float32)
            score = np.empty(m, np.float32)
            classes = np.empty(m, np.int16)
            conv = np.empty(m, np.uint8)
            feats = np.empty((m, self.feature_dim), np.float16)
            s1 = first_src[single]
            weight[single] = old["weight"][s1]
            score[single] = old["score"][s1]
            classes[single] = old["classes"][s1]
            conv[single] = old["converged"][s1]
            if s1.size:
                feats[single] = self._store.features_fp16(np.ascontiguousarray(s1))
            multi = np.flatnonzero(~single)
            if multi.size:
                # rows of the merged groups, in order, and their group within `multi`
                lens = ct[multi]
                rows = np.repeat(st[multi], lens) + (np.arange(lens.sum())
                                                      - np.repeat(np.cumsum(lens) - lens, lens))
                s = src[rows]
                w = w_old[s]
                f = self._store.features(np.ascontiguousarray(s)).astype(np.float64) * w[:, None]
                bounds = np.r_[0, np.cumsum(lens)[:-1]]
                wsum = np.add.reduceat(w, bounds)
                fmean = (np.add.reduceat(f, bounds, axis=0) / wsum[:, None]).astype(np.float32)
                f16 = fmean.astype(np.float16)
                sc, cl = _core.FeatureStore.normalized_entropy(
                    np.ascontiguousarray(self.head.logits(f16.astype(np.float32))))
                weight[multi] = wsum.astype(np.float32)
                score[multi] = np.clip(sc, 0.0, 1.0)
                classes[multi] = cl
                conv[multi] = np.minimum.reduceat(old["converged"][s], bounds)
                feats[multi] = f16
            store.add_cells(gx, gy, weight, score, classes, conv, feats)
        self._store = store
        self._anchor = GridGeometry(1, 1, r1, ox1, oy1)
        self._set_window(geometry)
        return {"cells_before": k, "cells_after": int(starts.size),
                "merged": int(np.count_nonzero(counts > 1)),
                "split": int(np.count_nonzero(n > 1))}

    # -- convergence checkpoints --------------------------------------------------------------
    def checkpoint(self) -> dict[str, int]:
        """Take a convergence checkpoint now: every cell updated since the last one is tested
        (s at the last checkpoint / s now < convergence_ratio converges it) or, at its first
        checkpoint, only recorded. Returns cells_tested, cells_converged, cells_registered. A
        no-op with ``convergence_test="update"``."""
        if self.config.convergence_test != "checkpoint":
            return {"cells_tested": 0, "cells_converged": 0, "cells_registered": 0}
        self.num_checkpoints += 1
        return dict(self._store.checkpoint(self._slot, self._score, self._converged,
                                           self._core_geometry, *self._origin_g))

    def observe_viewpoint(self, T_map_cam: np.ndarray) -> dict[str, int] | None:
        """Tell the map where the camera is (before fusing a frame taken there); takes a
        checkpoint when it is ``checkpoint_distance_m`` (horizontally) from the last checkpoint's
        camera position, or has turned ``checkpoint_angle_rad`` from its heading. Returns the
        checkpoint's counts, or None when none was taken. The first call only records the pose.
        """
        T = np.asarray(T_map_cam, dtype=np.float64)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ValueError("T_map_cam must be a finite 4x4 transform")
        if self.config.convergence_test != "checkpoint":
            return None
        last = self._checkpoint_pose
        if last is None:
            self._checkpoint_pose = T.copy()
            return None
        c = self.config
        moved = float(np.hypot(T[0, 3] - last[0, 3], T[1, 3] - last[1, 3]))
        turned = 0.0
        if math.isfinite(c.checkpoint_angle_rad):
            # heading of the optical axis (z) in the map's x-y plane
            a = math.atan2(T[1, 2], T[0, 2]) - math.atan2(last[1, 2], last[0, 2])
            turned = abs(math.atan2(math.sin(a), math.cos(a)))
        if moved < c.checkpoint_distance_m and turned < c.checkpoint_angle_rad:
            return None
        self._checkpoint_pose = T.copy()
        return self.checkpoint()

    @property
    def pending_checkpoint_cells(self) -> int:
        """Cells updated since the last checkpoint (tested at the next one)."""
        return int(self._store.pending_checkpoint_cells)

    # -- fusion -------------------------------------------------------------------------------
    def integrate(self, points_map: np.ndarray, features: np.ndarray,
                  weights: np.ndarray | None = None, logits: np.ndarray | None = None,
                  ranges_m: np.ndarray | None = None,
                  T_map_cam: np.ndarray | None = None) -> IntegrateStats:
        """Fuse K observations into the cells under ``points_map`` (K, 3) (x, y used) [m].

        ``features`` (K, N) float32 or float16; ``logits`` (K, M) the head's logits of those
        features (optional, much faster); ``weights`` (K,) extra positive weights; ``ranges_m``
        (K,) camera-to-point ranges, required by ``fusion="distance_weighted"``; ``T_map_cam``
        the camera pose of the frame, for the convergence checkpoints (:meth:`observe_viewpoint`
        runs first; without it only explicit :meth:`checkpoint` calls test convergence). Points
        with NaN/Inf, outside the grid, with bad weights or non-finite features are dropped and
        counted, never fused.
        """
        cp = None if T_map_cam is None else self.observe_viewpoint(T_map_cam)
        pts = np.ascontiguousarray(points_map, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] < 2:
            raise ValueError(f"points_map must be (K, 3), got shape {pts.shape}")
        k = pts.shape[0]
        feats = np.asarray(features)
        if feats.dtype not in (np.float32, np.float16):
            feats = feats.astype(np.float32)
        feats = np.ascontiguousarray(feats)
        if feats.shape != (k, self.feature_dim):
            raise ValueError(f"features must be ({k}, {self.feature_dim}), got {feats.shape}")
        lg = None
        if logits is not None:
            lg = np.ascontiguousarray(logits, dtype=np.float32)
            if lg.shape != (k, self.num_classes):
                raise ValueError(f"logits must be ({k}, {self.num_classes}), got {lg.shape}")
        w = None if weights is None else np.asarray(weights, dtype=np.float64)
        if self.config.fusion == "distance_weighted":
            if ranges_m is None:
                raise ValueError("fusion='distance_weighted' needs ranges_m (camera-to-point)")
            r = np.asarray(ranges_m, dtype=np.float64)
            dw = 1.0 / (1.0 + (r / self.config.distance_weight_half_m) ** 2)
            w = dw if w is None else w * dw
        if w is not None:
            if w.shape != (k,):
                raise ValueError(f"weights must be ({k},), got {w.shape}")
            w = np.ascontiguousarray(w, dtype=np.float32)
        raw = self._store.integrate(self._slot, self._score, self._converged, self._core_geometry,
                                    self._origin_g[0], self._origin_g[1], pts, feats, lg, w)
        stats = IntegrateStats(**raw)
        if cp is not None:
            stats.checkpoints = 1
            stats.cells_converged += int(cp["cells_converged"])
        return stats

    def integrate_projection(self, projection) -> IntegrateStats:
        """Fuse the output of :mod:`segue.mapping.projection` (uses its logits, ranges and
        camera pose)."""
        return self.integrate(projection.points_map, projection.features,
                              logits=projection.logits, ranges_m=projection.ranges_m,
                              T_map_cam=getattr(projection, "T_map_cam", None))

    # -- dense views (on the current grid) ----------------------------------------------------
    def score_grid(self, copy: bool = False) -> np.ndarray:
        """float32 (H, W): H(softmax(g(x))) / ln M per cell, 1 where no feature.

        A read-only view updated in place by later calls unless ``copy``.
        """
        return self._view(self._score, copy)

    def converged_mask(self, copy: bool = False) -> np.ndarray:
        """uint8 (H, W): 1 for converged cells (read-only view unless ``copy``)."""
        return self._view(self._converged, copy)

    def slot_grid(self, copy: bool = False) -> np.ndarray:
        """int32 (H, W): the store slot of each cell, -1 where no feature."""
        return self._view(self._slot, copy)

    @staticmethod
    def _view(a: np.ndarray, copy: bool) -> np.ndarray:
        if copy:
            return a.copy()
        v = a.view()
        v.setflags(write=False)
        return v

    def feature_mask(self) -> np.ndarray:
        """bool (H, W): cells holding a feature."""
        return self._slot >= 0

    def _per_slot(self, name: str) -> np.ndarray:
        return self._store.cell_arrays()[name]

    def _gather(self, values: np.ndarray, fill, dtype) -> np.ndarray:
        out = np.full(self._geometry.shape, fill, dtype=dtype)
        has = self._slot >= 0
        out[has] = values[self._slot[has]]
        return out

    def class_map(self) -> np.ndarray:
        """int16 (H, W): argmax class of each cell, -1 where no feature."""
        return self._gather(self._per_slot("classes"), -1, np.int16)

    def entropy_nats(self) -> np.ndarray:
        """float32 (H, W): prediction entropy [nats]; ln M (5.01 for 150) where no feature."""
        return (self._score * np.float32(self.ln_num_classes)).astype(np.float32)

    def weight_grid(self) -> np.ndarray:
        """float32 (H, W): fused observation weight (the count for plain mean fusion), 0 if none."""
        return self._gather(self._per_slot("weight"), 0.0, np.float32)

    def features_at(self, cx, cy) -> np.ndarray:
        """Fused features (k, N) float32 of cells (cx, cy) on the current grid; NaN rows where a
        cell holds no feature or lies outside the grid."""
        cx = np.atleast_1d(np.asarray(cx, dtype=np.int64))
        cy = np.atleast_1d(np.asarray(cy, dtype=np.int64))
        out = np.full((cx.size, self.feature_dim), np.nan, dtype=np.float32)
        inside = self._geometry.contains(cx, cy)
        slots = np.full(cx.size, -1, dtype=np.int64)
        slots[inside] = self._slot[cy[inside], cx[inside]]
        has = slots >= 0
        if has.any():
            out[has] = self._store.features(np.ascontiguousarray(slots[has]))
        return out

    def logits_at(self, cx, cy) -> np.ndarray:
        """Fused logits (k, M) float32 of cells (cx, cy); NaN rows where no feature."""
        cx = np.atleast_1d(np.asarray(cx, dtype=np.int64))
        cy = np.atleast_1d(np.asarray(cy, dtype=np.int64))
        out = np.full((cx.size, self.num_classes), np.nan, dtype=np.float32)
        inside = self._geometry.contains(cx, cy)
        slots = np.full(cx.size, -1, dtype=np.int64)
        slots[inside] = self._slot[cy[inside], cx[inside]]
        has = slots >= 0
        if has.any():
            out[has] = self._store.logits(np.ascontiguousarray(slots[has]))
        return out

    # -- on another aligned geometry (metrics) ------------------------------------------------
    def slots_on(self, geometry: GridGeometry) -> np.ndarray:
        """int64 (H, W) slots of every stored cell on another ``geometry`` (-1 none), including
        cells outside the map's current grid. On the map's lattice each stored cell lands in its
        own cell; on any other lattice each cell of ``geometry`` shows the stored cell under its
        centre (metrics on a grid the map has not followed yet never fail)."""
        cells = self._store.cell_arrays()
        out = np.full(geometry.shape, -1, dtype=np.int64)
        if not self.is_on_lattice(geometry):
            # another lattice: each cell of ``geometry`` takes the stored cell under its centre
            a = self._anchor
            cyy, cxx = np.mgrid[0:geometry.height, 0:geometry.width]
            x, y = geometry.cell_center(cxx.ravel(), cyy.ravel())
            gx = np.floor((x - a.origin_x_m) / a.resolution_m).astype(np.int64)
            gy = np.floor((y - a.origin_y_m) / a.resolution_m).astype(np.int64)
            sx = cells["gx"].astype(np.int64)
            sy = cells["gy"].astype(np.int64)
            if sx.size == 0:
                return out
            bx, by = min(sx.min(), gx.min()), min(sy.min(), gy.min())
            span = int(max(sx.max(), gx.max()) - bx) + 1
            skey = (sy - by) * span + (sx - bx)
            order = np.argsort(skey)
            skey = skey[order]
            qkey = (gy - by) * span + (gx - bx)
            pos = np.clip(np.searchsorted(skey, qkey), 0, skey.size - 1)
            hit = skey[pos] == qkey
            flat = out.reshape(-1)
            flat[hit] = order[pos[hit]]
            return out
        ox, oy = self._lattice_offset(geometry)
        cx = cells["gx"].astype(np.int64) - ox
        cy = cells["gy"].astype(np.int64) - oy
        inside = geometry.contains(cx, cy)
        out[cy[inside], cx[inside]] = np.nonzero(inside)[0]
        return out

    def cell_arrays(self) -> dict[str, np.ndarray]:
        """Per-slot copies: gx, gy (global lattice), weight, score, classes, converged."""
        return self._store.cell_arrays()

    # -- bookkeeping --------------------------------------------------------------------------
    @property
    def num_observed_cells(self) -> int:
        """Cells holding a feature (including any outside the current grid)."""
        return int(self._store.num_cells)

    def memory_bytes(self) -> int:
        """Bytes held: the sparse store (slots, logit cache, scratch) and the dense grids."""
        return int(self._store.memory_bytes() + self._slot.nbytes + self._score.nbytes
                   + self._converged.nbytes)

    def slot_bytes(self) -> int:
        """Bytes of the per-cell slot storage alone."""
        return int(self._store.slot_bytes())

    # -- files --------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write ``<path>.npz`` and ``<path>.json`` (see :mod:`segue.mapping.io`)."""
        from segue.mapping.io import save_semantic_map

        return save_semantic_map(self, path)

    @classmethod
    def load(cls, path: str | Path, head: LinearHead,
             config: SemanticMapConfig | None = None) -> SemanticMap:
        """Read a map written by :meth:`save`; a different head or feature dim is an error."""
        from segue.mapping.io import load_semantic_map

        return load_semantic_map(path, head, config)

    # used by io.load_semantic_map
    def _restore(self, arrays: dict[str, np.ndarray], origin_g: tuple[int, int],
                 geometry: GridGeometry) -> None:
        # the convergence-checkpoint state of each cell, where the file holds it
        self._store.add_cells(arrays["gx"], arrays["gy"], arrays["weight"], arrays["score"],
                              arrays["classes"], arrays["converged"], arrays["features"],
                              arrays.get("checkpoint_ref"), arrays.get("checkpoint_pending"))
        self._anchor = GridGeometry(
            1, 1, geometry.resolution_m,
            geometry.origin_x_m - origin_g[0] * geometry.resolution_m,
            geometry.origin_y_m - origin_g[1] * geometry.resolution_m)
        self._set_window(geometry)

    def features_fp16(self, slots: np.ndarray) -> np.ndarray:
        """Stored fp16 features (k, N) of slots (k,) (exact, for saving)."""
        return self._store.features_fp16(np.ascontiguousarray(slots, dtype=np.int64))
