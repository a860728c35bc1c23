"""scipy's Dijkstra over the planner's 8-connected grid graph: the slow, independent reference
that ``segue.sim.planner.plan``'s C++ A* is checked against (``plan(..., search=dijkstra_search)``).

The graph is built from scratch here: cells with a finite cost are nodes; each cell links to its
8 neighbours with the edge cost ``0.5 * (c_a + c_b) * step length`` (1 or sqrt 2 cells).
"""
from __future__ import annotations

import numpy as np

#: (dy, dx) of four of the eight neighbours; the other four are their reverses
_HALF_NEIGHBOURHOOD = ((0, 1), (1, 0), (1, 1), (1, -1))


def dijkstra_search(cost: np.ndarray, start: int, targets: np.ndarray,
                    neutral_cost: float = 0.0) -> tuple[bool, np.ndarray, float]:
    """(ok, path cells (N,) flat indices from ``start``, total cost) to the cheapest target.

    Signature of ``segue.sim.planner.GridSearch``; ``neutral_cost`` (A*'s heuristic scale) is not
    needed by Dijkstra and ignored.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    H, W = cost.shape
    idx = np.arange(H * W).reshape(H, W)
    finite = np.isfinite(cost)
    rows, cols, weights = [], [], []
    for dy, dx in _HALF_NEIGHBOURHOOD:
        ya, yb = max(0, -dy), H - max(0, dy)
        xa, xb = max(0, -dx), W - max(0, dx)
        a = idx[ya:yb, xa:xb]
        b = idx[ya + dy:yb + dy, xa + dx:xb + dx]
        ok = finite[ya:yb, xa:xb] & finite[ya + dy:yb + dy, xa + dx:xb + dx]
        w = 0.5 * (cost[ya:yb, xa:xb] + cost[ya + dy:yb + dy, xa + dx:xb + dx]) * np.hypot(dx, dy)
        rows += [a[ok], b[ok]]
        cols += [b[ok], a[ok]]
        weights += [w[ok], w[ok]]
    graph = csr_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(H * W, H * W))
    dist, pred = dijkstra(graph, directed=True, indices=int(start), return_predecessors=True)
    tflat = np.flatnonzero(targets.ravel())
    tflat = tflat[np.isfinite(dist[tflat])]
    if len(tflat) == 0 or not np.isfinite(cost.ravel()[start]):
        return False, np.zeros(0, np.int64), np.inf
    node = int(tflat[np.argmin(dist[tflat])])
    total = float(dist[node])
    chain = [node]
    while node != start:
        node = int(pred[node])
        chain.append(node)
    return True, np.array(chain[::-1], np.int64), total
