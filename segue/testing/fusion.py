"""A straightforward numpy implementation of the semantic map's fusion, for cross-checks.

Dense storage over one fixed grid (no growth, no sparse slots, no logit cache); the same
arithmetic as the C++ store: per cell ``x_new = (w_old * x_old + sum w_i x_i) / (w_old + sum w_i)``
with ``x_old`` the stored fp16 feature, fused logits the same weighted mean of the observations'
logits (or ``g(x_new)`` when no logits are given), score ``H(softmax(l)) / ln M`` and the ratio
convergence test, on every update (``convergence_test="update"``) or at :meth:`checkpoint`
calls over the cells updated since the last one (``"checkpoint"``). Used by the tests and by
bench/bench_fusion.py as the side-by-side baseline.
"""
from __future__ import annotations

import numpy as np

from segue.grid import GridGeometry
from segue.perception.heads import LinearHead


def normalized_entropy(logits: np.ndarray) -> np.ndarray:
    """H(softmax(l)) / ln M over the last axis (float64 internally, float32 out)."""
    z = logits.astype(np.float64)
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    s = e.sum(axis=-1)
    h = np.log(s) - (e * z).sum(axis=-1) / s
    return np.clip(h / np.log(logits.shape[-1]), 0.0, 1.0).astype(np.float32)


class ReferenceFusion:
    """Dense numpy semantic fusion on one grid."""

    def __init__(self, geometry: GridGeometry, head: LinearHead,
                 convergence_ratio: float = 1.1, convergence_test: str = "update") -> None:
        if convergence_test not in ("update", "checkpoint"):
            raise ValueError(f"convergence_test must be 'update' or 'checkpoint', not "
                             f"{convergence_test!r}")
        self.geometry = geometry
        self.head = head
        self.ratio = convergence_ratio
        self.convergence_test = convergence_test
        n, m, c = head.feature_dim, head.num_classes, geometry.size
        self.features = np.zeros((c, n), dtype=np.float16)
        self.logits = np.zeros((c, m), dtype=np.float32)
        self.weight = np.zeros(c, dtype=np.float32)
        self.score = np.ones(c, dtype=np.float32)
        self.classes = np.full(c, -1, dtype=np.int16)
        self.converged = np.zeros(c, dtype=np.uint8)
        self.reference_score = np.full(c, np.nan, dtype=np.float32)  # at the last checkpoint
        self.dirty = np.zeros(c, dtype=bool)  # updated since the last checkpoint

    def integrate(self, points_map: np.ndarray, features: np.ndarray,
                  logits: np.ndarray | None = None, weights: np.ndarray | None = None) -> int:
        """Fuse K observations; returns the number of touched cells."""
        g = self.geometry
        pts = np.asarray(points_map, dtype=np.float64)
        feats = np.asarray(features, dtype=np.float32)
        w = (np.ones(len(pts), np.float32) if weights is None
             else np.asarray(weights, dtype=np.float32))
        cx, cy = g.world_to_cell(pts[:, 0], pts[:, 1])
        ok = np.isfinite(pts[:, :2]).all(axis=1) & g.contains(cx, cy) & np.isfinite(w) & (w > 0)
        ok &= np.isfinite(feats).all(axis=1)
        if logits is not None:
            logits = np.asarray(logits, dtype=np.float32)
            ok &= np.isfinite(logits).all(axis=1)
        cell = (cy * g.width + cx)[ok]
        if cell.size == 0:
            return 0
        order = np.argsort(cell, kind="stable")
        cell_sorted = cell[order]
        starts = np.flatnonzero(np.r_[True, cell_sorted[1:] != cell_sorted[:-1]])
        cells = cell_sorted[starts]
        wk = w[ok][order]
        fsum = np.add.reduceat(feats[ok][order] * wk[:, None], starts, axis=0)
        wsum = np.add.reduceat(wk, starts)

        w_old = self.weight[cells]
        w_new = w_old + wsum
        a = (w_old / w_new)[:, None]
        b = (1.0 / w_new)[:, None]
        x_new = a * self.features[cells].astype(np.float32) + b * fsum
        self.features[cells] = x_new.astype(np.float16)
        if logits is not None:
            lsum = np.add.reduceat(logits[ok][order] * wk[:, None], starts, axis=0)
            l_new = a * self.logits[cells] + b * lsum
        else:
            l_new = self.head.logits(x_new)
        self.logits[cells] = l_new
        s1 = normalized_entropy(l_new)
        s0 = self.score[cells]
        old = w_old > 0
        if self.convergence_test == "update":
            newly = old & (self.converged[cells] == 0) & (s0 < self.ratio * s1)
            self.converged[cells[newly]] = 1
        else:
            self.dirty[cells] = True
        self.score[cells] = s1
        self.classes[cells] = np.argmax(l_new, axis=1).astype(np.int16)
        self.weight[cells] = w_new
        return int(cells.size)

    def checkpoint(self) -> int:
        """The checkpoint test over the cells updated since the last checkpoint (see
        segue.mapping.semantic_map); returns how many converged."""
        if self.convergence_test != "checkpoint":
            return 0
        cells = np.flatnonzero(self.dirty)
        s0 = self.reference_score[cells]
        s1 = self.score[cells]
        newly = ~np.isnan(s0) & (self.converged[cells] == 0) & (s0 < self.ratio * s1)
        self.converged[cells[newly]] = 1
        self.reference_score[cells] = s1
        self.dirty[:] = False
        return int(newly.sum())

    def score_grid(self) -> np.ndarray:
        return self.score.reshape(self.geometry.shape)

    def converged_mask(self) -> np.ndarray:
        return self.converged.reshape(self.geometry.shape)

    def feature_mask(self) -> np.ndarray:
        return (self.weight > 0).reshape(self.geometry.shape)

    def class_map(self) -> np.ndarray:
        return self.classes.reshape(self.geometry.shape)
