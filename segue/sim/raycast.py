"""Ray casting against a world's triangles with Embree 3 (C++ ``segue._core.EmbreeScene``).

Open3D's ``RaycastingScene`` wraps the same library, but the Debian build of Open3D 0.16 that
this project uses returns no hit for any ray (it reports every ``t_hit`` as inf, even for a ray
straight at a triangle), so the simulator calls Embree directly from its C++ core.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from segue.sim.world import World

#: Triangle id of rays that hit nothing.
NO_HIT = -1
BATCHINGS = ("packet16", "single")


@dataclass
class RayHits:
    """First hits of a batch of rays."""

    t: np.ndarray  #: (N,) float32 distance along the direction (unit directions: [m]); inf = none
    triangle: np.ndarray  #: (N,) int32 world triangle index, NO_HIT = none

    @property
    def hit(self) -> np.ndarray:
        return self.triangle >= 0


class RayCaster:
    """Embree BVH over all triangles of a :class:`World` (obstacles and floors alike).

    ``batching``: ``"packet16"`` (rtcIntersect16, coherent rays; the default, fastest for LiDAR
    sweeps and images) or ``"single"`` (rtcIntersect1). ``num_threads`` 0 = OpenMP's default.
    """

    def __init__(self, world: World, num_threads: int = 0, batching: str = "packet16",
                 robust: bool = False) -> None:
        from segue.sim.native import EmbreeScene

        if EmbreeScene is None:
            raise RuntimeError(
                "segue was built without Embree 3 (libembree-dev), so the simulator cannot ray "
                "cast (LiDAR, sim/camera/backend 'raycast'): install libembree-dev and rebuild")
        if batching not in BATCHINGS:
            raise ValueError(f"batching must be one of {BATCHINGS}, got {batching!r}")
        self.world = world
        self.num_threads = int(num_threads)
        self.batching = batching
        self._scene = EmbreeScene(
            np.ascontiguousarray(world.vertices, np.float32),
            np.ascontiguousarray(world.triangles, np.uint32), robust)
        self.rays_cast = 0  #: running count of rays, for throughput reports

    def cast(self, rays: np.ndarray, tnear: float = 0.0, tfar: float = 1e30) -> RayHits:
        """Cast (N, 6) float32 rays ``[ox, oy, oz, dx, dy, dz]`` in the world frame."""
        rays = np.ascontiguousarray(rays, dtype=np.float32).reshape(-1, 6)
        self.rays_cast += len(rays)
        t, tri = self._scene.cast(rays, tnear, tfar, self.num_threads, self.batching)
        return RayHits(t, tri)

    def cast_from(self, origin: np.ndarray, directions: np.ndarray,
                  R_world_sensor: np.ndarray | None = None, tnear: float = 0.0,
                  tfar: float = 1e30) -> RayHits:
        """Rays from one world origin (3,) along (N, 3) directions given in a sensor frame.

        The directions are rotated into the world by ``R_world_sensor`` (identity when None) in
        C++, so a sensor keeps one constant direction table.
        """
        d = np.ascontiguousarray(directions, dtype=np.float32).reshape(-1, 3)
        R = np.eye(3) if R_world_sensor is None else np.ascontiguousarray(R_world_sensor,
                                                                           np.float64)
        o = np.ascontiguousarray(origin, dtype=np.float64).reshape(3)
        self.rays_cast += len(d)
        t, tri = self._scene.cast_from(o, R, d, tnear, tfar, self.num_threads, self.batching)
        return RayHits(t, tri)
