"""The simulated extractor: determinism, patch grid, and the calibration stated in its docs.

Calibration (docs/perception.md): one view at 1-2 m head-on gives a normalised entropy of about
0.05-0.3, 5 m and beyond 0.5 or more; fusing more close views lowers it; confusion-group classes
keep an entropy floor however often they are seen.
"""
import os

import numpy as np
import pytest

from segue.camera import PinholeCamera
from segue.config import ConfigError
from segue.frames import CameraFrame
from segue.grid import GridGeometry
from segue.mapping import SemanticMap
from segue.mapping.projection import ProjectionConfig, project_depth
from segue.perception import ade20k, create_extractor
from segue.perception.simulated import (
    SimulatedExtractor,
    SimulatedExtractorConfig,
    _orbit_frame,
    class_codes,
    viewpoint_table,
)

CAM = PinholeCamera.from_hfov(320, 240, np.pi / 2)
#: the per-frame model alone (no instance errors) at the logit scale its shape tests were written
#: for (12): what the distance / view / border tests see; the calibrated defaults are tested
#: below ("Calibration to the paper")
PLAIN = SimulatedExtractorConfig(instance_size_m=0.0, signal_logit=12.0)
H, W = CAM.height, CAM.width


def wall_frame(depth_m, cls="wall", labels=None, depth=None):
    lab = np.full((H, W), ade20k.class_index(cls) + 1, np.uint16) if labels is None else labels
    d = np.full((H, W), depth_m, np.float32) if depth is None else depth
    return CameraFrame(np.zeros((H, W, 3), np.uint8), CAM, 0.0, d, lab, T_map_cam=np.eye(4))


GH, GW = int(np.ceil(H / 14)), int(np.ceil(W / 14))
CENTRE = (slice(GH // 2 - 2, GH // 2 + 3), slice(GW // 2 - 2, GW // 2 + 3))  # 5 x 5 patches


def centre_entropy(ex, frame):
    pf = ex.extract(frame)
    return float(ex.head.normalized_entropy(pf.features[GH // 2, GW // 2]))


def mean_entropy(ex, depth_m, cls="wall", views=1, frames=24):
    """Mean normalised entropy of the central 5 x 5 patches, each fused over ``views`` frames."""
    f = np.stack([ex.extract(wall_frame(depth_m, cls)).features[CENTRE] for _ in range(frames)])
    f = f[:(frames // views) * views].reshape(frames // views, views, 5, 5, -1).mean(axis=1)
    return float(ex.head.normalized_entropy(f).mean())


def test_registry_builds_it_with_its_config():
    ex = create_extractor("simulated", {"feature_dim": 32, "seed": 3})
    assert isinstance(ex, SimulatedExtractor) and ex.feature_dim == 32
    assert ex.head.feature_dim == 32 and ex.head.num_classes == 150
    with pytest.raises(ConfigError):
        create_extractor("simulated", {"confusion_groups": [["cabinet", "spaceship"]]})
    with pytest.raises(ConfigError):
        create_extractor("simulated", {"confusion_groups": [["chair", "sofa"], ["sofa", "bed"]]})
    with pytest.raises(KeyError, match="valid: dinov2, simulated"):
        create_extractor("clip")


def test_seeded_and_deterministic():
    a = SimulatedExtractor(SimulatedExtractorConfig(seed=5))
    b = SimulatedExtractor(SimulatedExtractorConfig(seed=5))
    f = wall_frame(2.0)
    pa, pb = a.extract(f), b.extract(f)
    np.testing.assert_array_equal(pa.features, pb.features)
    assert not np.array_equal(a.extract(f).features, pa.features)  # new noise each frame
    a.reset()
    np.testing.assert_array_equal(a.extract(f).features, pa.features)
    c = SimulatedExtractor(SimulatedExtractorConfig(seed=6))
    assert c.head.checksum != a.head.checksum


def test_patch_grid_and_logits():
    ex = SimulatedExtractor(PLAIN)
    pf = ex.extract(wall_frame(2.0))
    assert pf.grid_shape == (int(np.ceil(H / 14)), int(np.ceil(W / 14)))
    assert pf.stride_px == 14.0 and pf.offset_px == (0.0, 0.0) and pf.image_size == (H, W)
    np.testing.assert_allclose(pf.logits, ex.head.logits(pf.features), atol=1e-4)
    inner = pf.logits[2:-2, 2:-2].argmax(-1)
    assert (inner == ade20k.class_index("wall")).mean() > 0.95


def test_class_codes_and_confusion_structure():
    cfg = SimulatedExtractorConfig(feature_dim=64, confusion_similarity=0.8)
    codes = class_codes(cfg)
    np.testing.assert_allclose(np.linalg.norm(codes, axis=1), 1.0, atol=1e-5)
    cab, war, shelf = (ade20k.class_index(n) for n in ("cabinet", "wardrobe", "shelf"))
    assert codes[cab] @ codes[war] > 0.7 and codes[cab] @ codes[shelf] > 0.7
    assert abs(codes[ade20k.class_index("wall")] @ codes[ade20k.class_index("floor")]) < 0.5


def test_calibration_single_views():
    ex = SimulatedExtractor(PLAIN)
    for d in (1.0, 1.5, 2.0):
        assert 0.05 <= mean_entropy(ex, d) <= 0.3, d
    for d in (5.0, 7.0, 10.0):
        assert mean_entropy(ex, d) >= 0.5, d
    means = [mean_entropy(ex, d) for d in (1.0, 2.0, 3.0, 5.0)]
    assert means == sorted(means)  # monotone in distance
    pf = ex.extract(wall_frame(2.0))
    assert (pf.logits[CENTRE].argmax(-1) == ade20k.class_index("wall")).mean() > 0.85


def test_calibration_fused_close_views_keep_falling():
    ex = SimulatedExtractor(PLAIN)
    e1, e2, e4, e8 = (mean_entropy(ex, 1.5, views=n, frames=32) for n in (1, 2, 4, 8))
    assert e1 > e2 > e4 > e8 and e8 < 0.6 * e2
    # a confusion-group class never gets certain
    c8 = mean_entropy(ex, 1.5, "cabinet", views=8, frames=32)
    assert c8 > 0.12 and c8 > 3 * e8


def test_grazing_angles_and_borders_lower_confidence():
    ex = SimulatedExtractor(PLAIN)

    def centre_mean(frame, frames=12):
        return float(np.mean([ex.head.normalized_entropy(ex.extract(frame).features[CENTRE])
                              for _ in range(frames)]))

    # a plane whose normal is 80 deg off the optical axis, 2 m ahead at the image centre
    rays = CAM.pixel_rays()
    tilt = np.deg2rad(80)
    normal = np.array([0.0, -np.sin(tilt), np.cos(tilt)])
    with np.errstate(divide="ignore"):
        depth = 2.0 * np.cos(tilt) / (rays @ normal)
    depth = np.where((depth > 0) & (depth < 50), depth, np.nan).astype(np.float32)
    grazing = centre_mean(wall_frame(0, depth=depth))
    head_on = centre_mean(wall_frame(2.0))
    assert grazing > head_on + 0.2
    ent = np.mean([ex.head.normalized_entropy(ex.extract(wall_frame(2.0)).features)
                   for _ in range(12)], axis=0)
    corners = ent[[0, 0, -1, -1], [0, -1, 0, -1]].mean()
    assert corners > ent[CENTRE].mean() + 0.15


def test_object_boundaries_blur_across_a_patch():
    ex = SimulatedExtractor(SimulatedExtractorConfig(noise_std=0.0, confidence_jitter=0.0,
                                                     instance_size_m=0.0, signal_logit=12.0))
    lab = np.full((H, W), ade20k.class_index("wall") + 1, np.uint16)
    lab[:, 7 * 14 + 7:] = ade20k.class_index("door") + 1  # boundary through patch column 7
    pf = ex.extract(wall_frame(1.5, labels=lab))
    row = pf.grid_shape[0] // 2
    p = ex.head.probabilities(pf.features[row])
    wall, door = ade20k.class_index("wall"), ade20k.class_index("door")
    assert p[5].argmax() == wall and p[9].argmax() == door
    assert 0.2 < p[7, wall] < 0.8 and 0.2 < p[7, door] < 0.8  # mixed patch
    ent = ex.head.normalized_entropy(pf.features[row])
    assert ent[7] > ent[5] + 0.2


def test_noise_averages_out():
    quiet = SimulatedExtractor(SimulatedExtractorConfig(noise_std=0.0, confidence_jitter=0.0,
                                                        signal_logit=12.0))
    noisy = SimulatedExtractor(SimulatedExtractorConfig(signal_logit=12.0))
    f = wall_frame(3.0)
    mean = np.mean([noisy.extract(f).features for _ in range(200)], axis=0)
    # the per-frame noise averages out, to the features *with* this viewpoint's instance errors
    ref = quiet.extract(f).features
    # noise: 1.0 / sqrt(200) = 0.07 per dim; jitter: 0.35 / sqrt(200) = 2.5 % of the signal
    err = np.abs(mean - ref)
    assert err.mean() < 0.08 and err.max() < 0.6


def test_missing_inputs_are_errors():
    ex = SimulatedExtractor()
    f = wall_frame(2.0)
    with pytest.raises(ValueError, match="labels"):
        ex.extract(CameraFrame(f.rgb, CAM, 0.0, f.depth_m, None))
    with pytest.raises(ValueError, match="depth"):
        ex.extract(CameraFrame(f.rgb, CAM, 0.0, None, f.labels))


def test_end_to_end_cells_seen_once_at_close_range():
    """Through projection and the map: cells seen once from 1.5 m score in 0.05-0.3 on average,
    from 6 m at least 0.5, and more close views lower the mean cell score."""
    ex = SimulatedExtractor(PLAIN)
    geo = GridGeometry(300, 200, 0.05, -5.0, -5.0)
    # camera looking along +x (optical z) at a wall 1.5 m (or 6 m) ahead
    T_map_cam = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0.5], [0, 0, 0, 1.0]])

    def score_after(depth, views):
        smap = SemanticMap(geo, ex.head)
        for _ in range(views):
            f = wall_frame(depth)
            f.T_map_cam = T_map_cam
            proj = project_depth(f, ex.extract(f), ProjectionConfig(depth_stride_px=2))
            smap.integrate_projection(proj)
        # the wall's cells near the image centre (within +-0.3 m of the optical axis)
        cx, cy = geo.world_to_cell(depth + 0.01, np.linspace(-0.3, 0.3, 13))
        return float(smap.score_grid()[cy, cx].mean())

    near1 = score_after(1.5, 1)
    assert 0.05 <= near1 <= 0.3
    assert score_after(6.0, 1) >= 0.5
    assert score_after(1.5, 6) < near1


def test_surface_cosines_of_a_plane():
    from segue.perception.simulated import surface_cosines

    rays = CAM.pixel_rays()
    normal = np.array([0.0, -np.sin(np.deg2rad(60)), np.cos(np.deg2rad(60))])
    with np.errstate(divide="ignore"):
        depth = 1.0 / (rays @ normal)
    depth = np.where((depth > 0) & (depth < 100), depth, np.nan).astype(np.float32)
    got = surface_cosines(depth, CAM)
    want = np.abs(rays @ normal) / np.linalg.norm(rays, axis=-1)
    inner = np.isfinite(depth)
    inner[1:] &= inner[:-1]
    inner[:-1] &= inner[1:]
    np.testing.assert_allclose(got[inner], want[inner], atol=1e-3)
    assert (got[~np.isfinite(depth)] == 1.0).all()


# ---------------------------------------------------------------------------------------------
# Errors that do not average away from one viewpoint (docs/perception.md, "Calibration")
# ---------------------------------------------------------------------------------------------

QUIET = dict(noise_std=0.0, confidence_jitter=0.0)


def orbit(ex, azimuth_deg, centre=(0.5, 0.5), depth=1.5, cls="wall"):
    lab = np.full((H, W), ade20k.class_index(cls) + 1, np.uint16)
    return ex.extract(_orbit_frame(CAM, lab, depth, np.deg2rad(azimuth_deg), centre)).features


def test_instance_bias_stays_with_the_viewpoint_and_decorrelates_as_it_moves():
    vt = viewpoint_table(frames=8, views=(1, 16))
    c = vt["bias_correlation"]
    assert c[0] == pytest.approx(1.0)
    assert c[5] > c[20] > c[45] and c[5] > 0.7
    assert abs(c[90]) < 0.15 and abs(c[180]) < 0.15  # a new side of the object: a new bias
    # 16 views from one viewpoint keep their bias; 16 over a half turn average it away
    assert vt["spread_viewpoints"][16] < vt["same_viewpoint"][16]
    # from one viewpoint, fusing more frames stops helping: the bias does not average away
    ex = SimulatedExtractor(SimulatedExtractorConfig(**QUIET))
    nob = SimulatedExtractor(SimulatedExtractorConfig(**QUIET, bias_std=0.0))
    assert np.abs(orbit(ex, 0) - orbit(nob, 0))[CENTRE].mean() > 0.3
    np.testing.assert_array_equal(orbit(ex, 0), orbit(ex, 0))  # the same viewpoint, the same


def _instances(cfg, n=400):
    """The central patch of n different wall instances (one per instance cell), one quiet view."""
    ex = SimulatedExtractor(cfg)
    lab = np.full((H, W), ade20k.class_index("wall") + 1, np.uint16)
    out = []
    for k in range(n):
        f = _orbit_frame(CAM, lab, 1.5, 0.0, (k + 0.5, 0.5))
        out.append(ex.extract(f).features[GH // 2, GW // 2])
    return ex, np.stack(out)


def test_some_instances_are_confidently_wrong():
    cfg = SimulatedExtractorConfig(**QUIET, bias_std=0.0, hard_instance_fraction=0.0)
    ex, f = _instances(cfg)
    wrong = ex.head.logits(f).argmax(-1) != ade20k.class_index("wall")
    assert 0.02 <= wrong.mean() <= 0.09  # wrong_instance_fraction = 0.05
    ent = ex.head.entropy_nats(f)
    # overconfident: as certain as the right ones (no number of views changes that)
    assert np.median(ent[wrong]) < 1.5 * np.median(ent[~wrong]) + 0.05
    # a confusion-group class is taken for a member of its group
    ex2 = SimulatedExtractor(dataclass_replace(cfg, wrong_instance_fraction=1.0))
    lab = np.full((H, W), ade20k.class_index("cabinet") + 1, np.uint16)
    got = ex2.head.logits(ex2.extract(_orbit_frame(CAM, lab, 1.5, 0.0)).features[CENTRE])
    group = {ade20k.class_index(n) for n in ("wardrobe", "shelf", "chest of drawers", "bookcase")}
    assert set(np.unique(got.argmax(-1))) <= group


def dataclass_replace(cfg, **kw):
    import dataclasses

    return dataclasses.replace(cfg, **kw)


def test_hard_instances_keep_an_entropy_floor():
    cfg = SimulatedExtractorConfig(**QUIET, bias_std=0.0, wrong_instance_fraction=0.0)
    ex, f = _instances(cfg)
    ent = ex.head.entropy_nats(f)  # noise-free: what any number of fused views converges to
    floor = ent > 2 * np.median(ent) + 0.2
    assert 0.05 <= floor.mean() <= 0.16  # hard_instance_fraction = 0.1
    assert ent[floor].min() > 1.5  # capped at 6 logits: about 1.9 nats however often seen
    assert np.median(ent) < 0.3


def test_instance_errors_can_be_switched_off_and_are_validated():
    a = SimulatedExtractor(SimulatedExtractorConfig(instance_size_m=0.0))
    b = SimulatedExtractor(SimulatedExtractorConfig(instance_size_m=0.0, bias_std=5.0,
                                                    wrong_instance_fraction=1.0))
    f = wall_frame(2.0)
    np.testing.assert_array_equal(a.extract(f).features, b.extract(f).features)
    for bad in ({"instance_size_m": -1.0}, {"wrong_instance_fraction": 1.5},
                {"hard_max_logit": -1.0}, {"bias_distance_factor": 1.0}):
        with pytest.raises(ConfigError):
            SimulatedExtractorConfig(**bad)


def test_calibrated_scale_near_views_are_confident_far_ones_not():
    """At the calibrated logit scale (docs/perception.md): a head-on view at 1-2 m of an instance
    without errors is below 0.4 nats, at 10 m above 2 nats."""
    ex = SimulatedExtractor(SimulatedExtractorConfig(instance_size_m=0.0))
    ln = np.log(150)
    for d in (1.0, 1.5, 2.0):
        assert mean_entropy(ex, d, frames=8) * ln < 0.4, d
    assert mean_entropy(ex, 10.0, frames=8) * ln > 2.0


@pytest.mark.skipif(os.environ.get("SEGUE_SLOW_TESTS") != "1",
                    reason="a full exploration of the embedded apartment takes minutes; "
                           "SEGUE_SLOW_TESTS=1 runs it")
def test_calibration_target_after_a_full_segue_exploration():
    """The calibration target: after a full SeGuE US exploration of the embedded apartment
    (LiDAR projection), the fused feature cells average 0.3-0.6 nats (the paper's level)."""
    from segue.perception.simulated import calibration_episode

    r = calibration_episode(seed=0)
    assert 0.3 <= r["feature_entropy_nats"] <= 0.6, r
