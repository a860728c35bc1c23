"""The simulator's entry into the C++ core (``segue._core``, through the :mod:`segue.core`
facade): Embree ray casting, the z-buffer camera rasteriser, 2D slicing of meshes, and the
A* of the navigation server's global planner."""
from __future__ import annotations

import numpy as np

from segue.core import _core, core_geometry
from segue.grid import GridGeometry

#: The Embree ray caster, or None when the core was built without Embree (segue_sim's Embree
#: part is optional, so that a robot installs without it).
EmbreeScene = getattr(_core, "EmbreeScene", None)
Rasterizer = _core.Rasterizer
shade_frame = _core.shade_frame
grid_astar = _core.grid_astar


def slice_mask(vertices: np.ndarray, triangles: np.ndarray, triangle_mask: np.ndarray | None,
               z0_m: float, z1_m: float, geometry: GridGeometry) -> np.ndarray:
    """(H, W) bool: cells overlapped by the (masked) triangles' parts within [z0_m, z1_m]."""
    mask = None if triangle_mask is None else np.ascontiguousarray(triangle_mask, np.uint8)
    out = _core.slice_triangles(np.ascontiguousarray(vertices, np.float32),
                                np.ascontiguousarray(triangles, np.uint32), mask, float(z0_m),
                                float(z1_m), core_geometry(geometry))
    return out.astype(bool)
