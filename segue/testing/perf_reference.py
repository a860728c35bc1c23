"""The first formulations of the per-frame kernels that were rewritten for speed.

Each rewrite (segue.perception.simulated.SimulatedExtractor.extract, segue.mapping.projection.
project_points, segue.sim.sensors.Lidar.measure) must give these functions' results bit for bit:
test/python/test_perception_kernels_identity.py checks it, bench/bench_episode.py times both
side by side. Tests and benchmarks only.
"""
from __future__ import annotations

import numpy as np

from segue.frames import CameraFrame, LidarScan
from segue.mapping.projection import (
    Projection,
    ProjectionConfig,
    ProjectionDrops,
    _check_image,
    _height,
    _in_image,
    camera_pose_in_map,
    zbuffer_visible,
)
from segue.perception import ade20k
from segue.sim.sensors import LidarMeasurement
from segue.transforms import transform_points


def view_quality_reference(ex, frame: CameraFrame) -> np.ndarray:
    """``ex`` a SimulatedExtractor: its view quality with the first, pixel-by-pixel C++ kernel
    (``simulated_view_quality(..., scalar_reference=True)``) and the border factor."""
    from segue.core import _core
    from segue.perception.simulated import _border_factor, _rays

    c = ex.config
    depth = ex._depth(frame)
    h, w = depth.shape
    q = _core.simulated_view_quality(np.ascontiguousarray(depth), _rays(frame.camera),
                                     float(c.distance_half_m), float(c.angle_exponent),
                                     scalar_reference=True)
    if c.border_fraction > 0 and c.border_min_quality < 1:
        q *= _border_factor(h, w, c.border_fraction, c.border_min_quality)
    return q


def extract_reference(ex, frame: CameraFrame):
    """``ex`` a SimulatedExtractor: the first formulation of its extract (numpy bincounts per
    frame); returns (features, logits) and advances ``ex``'s noise sequence like extract."""
    c = ex.config
    labels = np.asarray(frame.labels)
    h, w = frame.camera.height, frame.camera.width
    m = ade20k.NUM_CLASSES
    cls = labels.astype(np.int64)
    bad = (cls < 0) | (cls > m)
    cls[bad] = 0
    q = view_quality_reference(ex, frame)
    s = c.stride_px
    ph, pw = -(-h // s), -(-w // s)
    pid = (np.arange(h) // s)[:, None] * pw + (np.arange(w) // s)[None, :]
    hist = np.bincount((pid * (m + 1) + cls).ravel(), weights=q.ravel(),
                       minlength=ph * pw * (m + 1)).reshape(ph * pw, m + 1)[:, 1:]
    npix = np.bincount(pid.ravel(), minlength=ph * pw).astype(np.float64)
    hist = hist * (c.signal_logit / npix)[:, None]
    inst = ex._instances(frame, q, pid, ph * pw, hist) if c.instance_size_m > 0 else None
    if inst is not None:
        ex._instance_labels(hist, inst)
    feats = hist.astype(np.float32) @ ex.codes
    if inst is not None and c.bias_std > 0:
        feats[inst.patches] += ex._viewpoint_bias(inst)
    rng = np.random.default_rng([c.seed, 1, ex._frames])
    ex._frames += 1
    if c.confidence_jitter > 0:
        jitter = 1.0 + c.confidence_jitter * rng.standard_normal(feats.shape[0])
        feats *= jitter.astype(np.float32)[:, None]
    if c.noise_std > 0:
        feats += (c.noise_std * rng.standard_normal(feats.shape)).astype(np.float32)
    feats = feats.reshape(ph, pw, c.feature_dim)
    return feats, ex.head.logits(feats)


def project_points_reference(points_sensor, camera, T_cam_sensor, T_map_sensor, patch_features,
                             config=None, T_ground_map=None) -> Projection:
    """project_points' first formulation: every stage copies all its arrays by boolean masks."""
    config = config or ProjectionConfig()
    _check_image(camera, patch_features)
    pts = np.asarray(points_sensor, dtype=np.float64)
    drops = ProjectionDrops(points_in=len(pts))
    finite = np.isfinite(pts).all(axis=1)
    drops.nonfinite = int((~finite).sum())
    idx = np.flatnonzero(finite)
    p = pts[idx]
    r = np.linalg.norm(p, axis=1)
    ok = (r >= config.min_range_m) & (r <= config.max_range_m)
    drops.out_of_range = int((~ok).sum())
    idx, p = idx[ok], p[ok]
    p_cam = transform_points(T_cam_sensor, p)
    front = p_cam[:, 2] > config.min_depth_m
    drops.behind_camera = int((~front).sum())
    idx, p, p_cam = idx[front], p[front], p_cam[front]
    uv, _ = camera.project(p_cam)
    inside = _in_image(camera, uv, config.image_margin_px)
    drops.outside_image = int((~inside).sum())
    idx, p, p_cam, uv = idx[inside], p[inside], p_cam[inside], uv[inside]
    if config.zbuffer and len(idx):
        vis = zbuffer_visible(patch_features, uv, p_cam[:, 2], config)
        drops.occluded = int((~vis).sum())
        idx, p, p_cam, uv = idx[vis], p[vis], p_cam[vis], uv[vis]
    points_map = transform_points(T_map_sensor, p)
    low = _height(points_map, T_ground_map) <= config.max_height_m
    drops.above_height = int((~low).sum())
    points_map, p_cam, uv = points_map[low], p_cam[low], uv[low]
    drops.kept = len(points_map)
    feats, logits = patch_features.sample(uv)
    ranges = np.linalg.norm(p_cam, axis=1)
    return Projection(points_map, feats, drops, logits, ranges, uv,
                      camera_pose_in_map(T_map_sensor, T_cam_sensor))


def measure_reference(lidar, caster, T_map_sensor, stamp_s, rng) -> LidarMeasurement:
    """Lidar.measure's first formulation (boolean-mask gathers)."""
    c = lidar.config
    hits = caster.cast_from(T_map_sensor[:3, 3], lidar.directions, T_map_sensor[:3, :3],
                            tnear=0.0, tfar=c.max_range_m)
    r = hits.t.astype(np.float32, copy=True)
    if c.range_noise_std_m > 0 and rng is not None:
        r += rng.normal(0.0, c.range_noise_std_m, size=r.shape).astype(np.float32)
    ok = hits.hit & (r >= c.min_range_m) & (r <= c.max_range_m)
    pts = lidar.directions[ok] * r[ok, None]
    labels = (caster.world.tri_class[hits.triangle[ok]].astype(np.uint16) + 1)
    organised = np.where(ok, r, np.nan).reshape(c.num_azimuths, c.num_beams)
    scan = LidarScan(np.ascontiguousarray(pts, np.float32), lidar.ring[ok].copy(), stamp_s,
                     c.frame_id, T_map_sensor.copy())
    return LidarMeasurement(scan, labels, organised.astype(np.float32), lidar.azimuth[ok])
