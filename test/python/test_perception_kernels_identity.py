"""Speed rewrites of the per-frame kernels give the first formulations' results bit for bit.

Each rewritten kernel is compared with its first formulation (kept here, or as a reference
function / flag of the module) on seeded inputs that include the awkward cases: missing depth,
edges one pixel wide, labels out of range, points behind the camera or outside the image.
Equality is of the bytes, not to a tolerance: the committed episodes replay to the last bit.
"""
from __future__ import annotations

import numpy as np
import pytest

from segue.camera import PinholeCamera
from segue.frames import CameraFrame
from segue.mapping.projection import ProjectionConfig, project_points
from segue.perception import ade20k
from segue.perception.base import _core_module
from segue.perception.simulated import (
    SimulatedExtractor,
    SimulatedExtractorConfig,
    _rays,
    patch_sums_reference,
)
from segue.testing.perf_reference import (
    extract_reference,
    measure_reference,
    project_points_reference,
)
from segue.transforms import pose2d_to_T

core = _core_module()
needs_core = pytest.mark.skipif(core is None or not hasattr(core, "simulated_patch_sums"),
                                reason="segue._core without the perception kernels")


def same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def depth_image(rng, h, w, holes=0.05):
    """Smooth-ish depth (planes and steps, as a room gives) with NaN holes and a few zeros."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    d = (1.0 + 3.0 * rng.random() + 0.01 * rng.standard_normal() * u
         + 0.02 * rng.random() * v).astype(np.float32)
    step = rng.random((h, w)) < 0.02
    d = np.where(step, d + rng.uniform(0.1, 4.0, (h, w)).astype(np.float32), d)
    d = d + rng.normal(0, 0.003, (h, w)).astype(np.float32)
    d[rng.random((h, w)) < holes] = np.nan
    d[rng.random((h, w)) < 0.002] = 0.0
    return np.ascontiguousarray(d, np.float32)


SIZES = [(1, 1), (1, 7), (7, 1), (2, 3), (5, 9), (13, 17), (30, 41), (90, 160)]


@needs_core
@pytest.mark.parametrize("exponent", [0.25, 0.5, 0.7, 0.0])
def test_view_quality_matches_the_pixel_by_pixel_kernel(exponent):
    rng = np.random.default_rng(11)
    for h, w in SIZES:
        cam = PinholeCamera.from_hfov(w, h, np.radians(70.0))
        for _ in range(3):
            d = depth_image(rng, h, w)
            rays = _rays(cam)
            new = core.simulated_view_quality(d, rays, 3.5, exponent)
            old = core.simulated_view_quality(d, rays, 3.5, exponent, scalar_reference=True)
            assert same_bits(new, old), (h, w, exponent)


@needs_core
def test_view_quality_covers_the_whole_cosine_range():
    """Tilted planes at every angle: |cos| from about 0 to 1 goes through the x^(1/4) path."""
    cam = PinholeCamera.from_hfov(160, 90, np.radians(70.0))
    rays = _rays(cam)
    for slope in np.linspace(-30.0, 30.0, 25):
        v, u = np.mgrid[0:90, 0:160].astype(np.float32)
        d = np.ascontiguousarray(2.0 + slope * (u - 80) / 160.0 + 0.1 * (v - 45) / 90.0, np.float32)
        d[d <= 0] = np.nan
        new = core.simulated_view_quality(d, rays, 3.5, 0.25)
        old = core.simulated_view_quality(d, rays, 3.5, 0.25, scalar_reference=True)
        assert same_bits(new, old), slope


@needs_core
def test_patch_sums_match_numpys_bincount():
    rng = np.random.default_rng(5)
    m = ade20k.NUM_CLASSES
    for (h, w), s in zip(SIZES + [(360, 640)], [1, 2, 3, 14, 4, 14, 7, 14, 14]):
        labels = rng.integers(0, m + 1, (h, w)).astype(np.uint16)
        labels[rng.random((h, w)) < 0.05] = rng.integers(m + 1, 65535)  # out of range: void
        q = rng.random((h, w)).astype(np.float32)
        q[rng.random((h, w)) < 0.1] = 0.0
        d = depth_image(rng, h, w)
        d[rng.random((h, w)) < 0.01] = -1.0
        pw = -(-w // s)
        pid = (np.arange(h) // s)[:, None] * pw + (np.arange(w) // s)[None, :]
        new = core.simulated_patch_sums(labels, q, d, s, m)
        old = patch_sums_reference(labels, q, d, pid)
        for a, b in zip(new, old):
            assert same_bits(a, b), (h, w, s)


def room_frame(rng, cam):
    h, w = cam.height, cam.width
    labels = np.zeros((h, w), np.uint16)
    for _ in range(12):  # rectangles of classes (objects), some void
        v0, u0 = rng.integers(0, h), rng.integers(0, w)
        labels[v0:v0 + rng.integers(5, h), u0:u0 + rng.integers(5, w)] = rng.integers(0, 151)
    T = pose2d_to_T(rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3))
    T[2, 3] = 0.5
    return CameraFrame(np.zeros((h, w, 3), np.uint8), cam, 0.0, depth_image(rng, h, w), labels,
                       T_map_cam=T)


@pytest.mark.parametrize("config", [
    SimulatedExtractorConfig(),
    SimulatedExtractorConfig(seed=4, instance_size_m=0.5, wrong_instance_fraction=0.5,
                             hard_instance_fraction=0.5),
    SimulatedExtractorConfig(instance_size_m=0.0, stride_px=8),
])
def test_extract_matches_its_first_formulation(config):
    rng = np.random.default_rng(7)
    cam = PinholeCamera.from_hfov(160, 90, np.radians(70.0))
    new, old = SimulatedExtractor(config), SimulatedExtractor(config)
    for _ in range(4):
        frame = room_frame(rng, cam)
        pf = new.extract(frame)
        feats, logits = extract_reference(old, frame)
        assert same_bits(pf.features, feats) and same_bits(pf.logits, logits)


@pytest.mark.parametrize("config", [ProjectionConfig(),
                                    ProjectionConfig(zbuffer=False, image_margin_px=3.0),
                                    ProjectionConfig(min_range_m=0.0, max_range_m=50.0,
                                                     zbuffer_dilation_patches=1)])
def test_project_points_matches_its_first_formulation(config):
    rng = np.random.default_rng(3)
    cam = PinholeCamera.from_hfov(160, 90, np.radians(70.0))
    ex = SimulatedExtractor()
    T_cam_lidar = np.array([[0.0, -1.0, 0.0, 0.02], [0.0, 0.0, -1.0, 0.1],
                            [1.0, 0.0, 0.0, -0.05], [0.0, 0.0, 0.0, 1.0]])
    for k in range(5):
        pf = ex.extract(room_frame(rng, cam))
        n = 3000
        pts = rng.normal(0, 4, (n, 3)).astype(np.float32)
        if k % 2 == 0:  # NaN and out-of-range points (the second half: none, the fast paths)
            pts[rng.random(n) < 0.03] = np.nan
            pts[:5] = 0.0
        T_map = pose2d_to_T(rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3))
        T_map[2, 3] = 0.4
        T_ground = None if k < 3 else np.linalg.inv(T_map) @ T_map
        new = project_points(pts, cam, T_cam_lidar, T_map, pf, config, T_ground)
        old = project_points_reference(pts, cam, T_cam_lidar, T_map, pf, config, T_ground)
        for a, b in zip((new.points_map, new.features, new.logits, new.ranges_m, new.uv,
                         new.T_map_cam),
                        (old.points_map, old.features, old.logits, old.ranges_m, old.uv,
                         old.T_map_cam)):
            assert same_bits(a, b), k
        assert new.drops == old.drops


def test_lidar_measure_matches_its_first_formulation():
    from segue.sim.embedded import embedded_world
    from segue.sim.raycast import RayCaster
    from segue.sim.sensors import Lidar, LidarConfig

    world = embedded_world()
    caster = RayCaster(world)
    lidar = Lidar(LidarConfig())
    rng = np.random.default_rng(9)
    for k in range(3):
        T = pose2d_to_T(rng.uniform(-4, 0), rng.uniform(0.5, 3.5), rng.uniform(-3, 3))
        T[2, 3] = 0.4
        a = lidar.measure(caster, T, 0.1 * k, np.random.default_rng(k))
        b = measure_reference(lidar, caster, T, 0.1 * k, np.random.default_rng(k))
        for x, y in ((a.scan.points, b.scan.points), (a.scan.ring, b.scan.ring),
                     (a.labels, b.labels), (a.ranges_m, b.ranges_m),
                     (a.azimuth_index, b.azimuth_index), (a.scan.T_map_sensor,
                                                          b.scan.T_map_sensor)):
            assert same_bits(x, y), k
        assert len(a.scan.points) > 1000


@pytest.mark.skipif(core is None or not hasattr(core, "patch_minimum"),
                    reason="segue._core without patch_minimum")
def test_patch_minimum_is_numpys_minimum_at():
    """Bit for bit numpy's ``minimum.at`` on positive depths with ties and NaN (all that
    project_points passes: it keeps camera z > min_depth_m > 0). On signed zeros numpy's own
    tie rule changed between versions (numpy 1.17, the robot's, keeps the first of 0.0 and
    -0.0), so there the kernel is checked against its rule, ``(a < b or a is NaN) ? a : b``."""
    rng = np.random.default_rng(13)
    for n, size in ((0, 5), (1, 1), (50, 7), (7000, 1196)):
        pid = rng.integers(0, size, n).astype(np.int64)
        depth = rng.uniform(0.05, 10.0, n)
        depth[rng.random(n) < 0.05] = 1.5  # ties
        if n > 10:
            depth[3] = np.nan  # NaN propagates
            pid[3] = pid[6]
        ref = np.full(size, np.inf)
        np.minimum.at(ref, pid, depth)
        assert same_bits(core.patch_minimum(pid, depth, size), ref), n
        if n > 10:
            depth[4], depth[5] = 0.0, -0.0  # signed zeros: the kernel's rule, element by element
            pid[4] = pid[5]
            rule = np.full(size, np.inf)
            for i, d in zip(pid, depth):
                a = rule[i]
                rule[i] = a if (a < d or np.isnan(a)) else d
            assert same_bits(core.patch_minimum(pid, depth, size), rule), n
    with pytest.raises(IndexError):
        core.patch_minimum(np.array([0, 3], np.int64), np.array([1.0, 2.0]), 3)
