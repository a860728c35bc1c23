"""Projection of LiDAR points and depth pixels into patch features."""
import numpy as np
import pytest

from segue.camera import PinholeCamera
from segue.config import ConfigError
from segue.frames import CameraFrame
from segue.mapping.projection import (
    Projection,
    ProjectionConfig,
    camera_pose_in_map,
    project_depth,
    project_points,
)
from segue.perception.base import PatchFeatures
from segue.transforms import R_OPTICAL_BODY, invert, make_T, pose2d_to_T, transform_points

CAM = PinholeCamera.from_hfov(140, 98, np.pi / 2)  # 10 x 7 patches of 14 px


def ramp_features(cam=CAM, stride=14.0, n=3):
    """Features linear in the patch centre's pixel position: f = (u_c, v_c, 1)."""
    h, w = int(np.ceil(cam.height / stride)), int(np.ceil(cam.width / stride))
    i, j = np.mgrid[0:h, 0:w]
    uc = (j + 0.5) * stride - 0.5
    vc = (i + 0.5) * stride - 0.5
    f = np.stack([uc, vc, np.ones_like(uc)] + [uc * 0] * (n - 3), -1).astype(np.float32)
    logits = np.stack([uc, -vc], -1).astype(np.float32)
    return PatchFeatures(f, stride, (cam.height, cam.width), (0.0, 0.0), logits)


# LiDAR at the origin of the map, camera 0.1 m above it looking along +x (optical frame).
T_MAP_LIDAR = pose2d_to_T(1.0, 2.0, 0.3)
T_LIDAR_CAMBODY = make_T(np.eye(3), (0.0, 0.0, 0.1))
T_CAM_LIDAR = make_T(R_OPTICAL_BODY) @ invert(T_LIDAR_CAMBODY)


def lidar_point_at_pixel(u, v, depth):
    """A LiDAR-frame point that the camera sees at pixel (u, v) with optical depth ``depth``."""
    x = (u - CAM.cx) / CAM.fx * depth
    y = (v - CAM.cy) / CAM.fy * depth
    return transform_points(invert(T_CAM_LIDAR), np.array([[x, y, depth]]))[0]


def test_bilinear_sampling_reproduces_a_linear_field():
    pf = ramp_features()
    uv = np.array([[20.0, 30.0], [70.3, 50.9], [13.0, 13.0]])
    feats, logits = pf.sample(uv)
    np.testing.assert_allclose(feats[:, 0], uv[:, 0], atol=1e-4)
    np.testing.assert_allclose(feats[:, 1], uv[:, 1], atol=1e-4)
    np.testing.assert_allclose(feats[:, 2], 1.0, atol=1e-6)
    np.testing.assert_allclose(logits, np.stack([uv[:, 0], -uv[:, 1]], 1), atol=1e-4)
    # beyond the outermost patch centres the field is clamped
    edge, _ = pf.sample(np.array([[0.0, 0.0], [139.0, 97.0]]))
    np.testing.assert_allclose(edge[0, :2], [6.5, 6.5], atol=1e-5)
    np.testing.assert_allclose(edge[1, :2], [132.5, 90.5], atol=1e-5)


def test_pixel_to_patch_mapping_with_offset():
    f = np.zeros((3, 4, 2), np.float32)
    pf = PatchFeatures(f, 14.0, (30, 44), (-6.0, -6.0))
    rc = pf.patch_of_pixel(np.array([[0, 0], [7, 7], [8, 8], [43, 29], [21, 21], [22, 22]]))
    np.testing.assert_array_equal(rc, [[0, 0], [0, 0], [1, 1], [2, 3], [1, 1], [2, 2]])
    # patch column 1 spans edge coordinates [8, 22]: its centre is pixel 14.5
    pc = pf.patch_coords(np.array([[14.5, 14.5], [7.5, 21.5]]))
    np.testing.assert_allclose(pc, [[1.0, 1.0], [0.5, 1.5]], atol=1e-12)


def test_project_points_keeps_visible_points_and_counts_drops():
    pf = ramp_features()
    good = [lidar_point_at_pixel(30.0, 40.0, 2.0), lidar_point_at_pixel(100.0, 60.0, 3.0)]
    pts = np.array(good + [
        [np.nan, 0.0, 0.0],  # non-finite
        [-3.0, 0.0, 0.0],  # behind the camera
        [2.0, 5.0, 0.0],  # outside the image (far to the left)
        [50.0, 0.0, 0.0],  # beyond max range
        [0.05, 0.0, 0.0],  # nearer than min range
    ])
    cfg = ProjectionConfig(max_range_m=10.0)
    proj = project_points(pts, CAM, T_CAM_LIDAR, T_MAP_LIDAR, pf, cfg)
    points_map, features, drops = proj  # the contract's 3-tuple
    assert isinstance(proj, Projection)
    assert drops.points_in == 7 and drops.kept == 2
    assert drops.nonfinite == 1 and drops.behind_camera == 1 and drops.outside_image == 1
    assert drops.out_of_range == 2 and drops.occluded == 0
    assert drops.dropped == 5
    np.testing.assert_allclose(proj.uv, [[30.0, 40.0], [100.0, 60.0]], atol=1e-9)
    np.testing.assert_allclose(features[:, :2], proj.uv, atol=1e-3)
    np.testing.assert_allclose(points_map, transform_points(T_MAP_LIDAR, np.array(good)))
    np.testing.assert_allclose(proj.logits[:, 0], proj.uv[:, 0], atol=1e-3)
    cam_in_map = camera_pose_in_map(T_MAP_LIDAR, T_CAM_LIDAR)[:3, 3]
    np.testing.assert_allclose(proj.ranges_m, np.linalg.norm(points_map - cam_in_map, axis=1))


def test_zbuffer_drops_points_hidden_behind_a_nearer_surface():
    pf = ramp_features()
    near = lidar_point_at_pixel(30.0, 40.0, 1.5)
    hidden = lidar_point_at_pixel(33.0, 38.0, 4.0)  # same patch, far behind
    beside = lidar_point_at_pixel(60.0, 40.0, 4.0)  # other patch: visible
    close_behind = lidar_point_at_pixel(31.0, 41.0, 1.6)  # same surface, within tolerance
    pts = np.array([near, hidden, beside, close_behind])
    proj = project_points(pts, CAM, T_CAM_LIDAR, T_MAP_LIDAR, pf)
    assert proj.drops.occluded == 1 and proj.drops.kept == 3
    np.testing.assert_allclose(proj.uv[:, 0], [30.0, 60.0, 31.0], atol=1e-9)
    off = project_points(pts, CAM, T_CAM_LIDAR, T_MAP_LIDAR, pf, ProjectionConfig(zbuffer=False))
    assert off.drops.kept == 4
    # with dilation, a nearer point in the neighbouring patch hides it too
    near2 = lidar_point_at_pixel(45.0, 40.0, 1.5)
    proj2 = project_points(np.array([near2, beside]), CAM, T_CAM_LIDAR, T_MAP_LIDAR, pf,
                           ProjectionConfig(zbuffer_dilation_patches=0))
    assert proj2.drops.occluded == 0
    pts3 = np.array([near2, lidar_point_at_pixel(58.0, 40.0, 4.0)])
    proj3 = project_points(pts3, CAM, T_CAM_LIDAR, T_MAP_LIDAR, pf,
                           ProjectionConfig(zbuffer_dilation_patches=1))
    assert proj3.drops.occluded == 1


def test_project_points_applies_plumb_bob_distortion():
    cam = PinholeCamera(140, 98, 70.0, 70.0, 69.5, 48.5, (-0.2, 0.05, 0.001, -0.002, 0.0))
    pf = ramp_features(cam)
    p_cam = np.array([[0.6, -0.3, 2.0]])
    pts = transform_points(invert(T_CAM_LIDAR), p_cam)
    proj = project_points(pts, cam, T_CAM_LIDAR, T_MAP_LIDAR, pf)
    uv_expected, _ = cam.project(p_cam)
    np.testing.assert_allclose(proj.uv, uv_expected, atol=1e-9)
    # the undistortion used by project_depth inverts it
    xy = cam.undistort_pixels(uv_expected)
    np.testing.assert_allclose(xy, p_cam[:, :2] / p_cam[:, 2:], atol=1e-7)


def test_project_depth_back_projects_pixels():
    pf = ramp_features()
    depth = np.full((CAM.height, CAM.width), 2.0, np.float32)
    depth[:10] = np.nan
    depth[-5:] = 30.0  # beyond max range
    T_map_cam = camera_pose_in_map(T_MAP_LIDAR, T_CAM_LIDAR)
    frame = CameraFrame(np.zeros((CAM.height, CAM.width, 3), np.uint8), CAM, 0.0, depth,
                        T_map_cam=T_map_cam)
    cfg = ProjectionConfig(depth_stride_px=7, max_range_m=10.0)
    pts, feats, drops = project_depth(frame, pf, cfg)
    rows = np.arange(3, CAM.height, 7)
    cols = np.arange(3, CAM.width, 7)
    assert drops.points_in == rows.size * cols.size
    assert drops.nonfinite == (rows < 10).sum() * cols.size
    assert drops.out_of_range == (rows >= CAM.height - 5).sum() * cols.size
    assert drops.kept == len(pts) == len(feats)
    proj = project_depth(frame, pf, cfg)
    # every point lies at optical depth 2 and re-projects onto its pixel
    p_cam = transform_points(invert(T_map_cam), pts)
    np.testing.assert_allclose(p_cam[:, 2], 2.0, atol=1e-9)
    uv, _ = CAM.project(p_cam)
    np.testing.assert_allclose(uv, proj.uv, atol=1e-9)
    inner = ((proj.uv[:, 0] >= 6.5) & (proj.uv[:, 0] <= 132.5) & (proj.uv[:, 1] >= 6.5)
             & (proj.uv[:, 1] <= 90.5))
    assert inner.sum() > 100
    np.testing.assert_allclose(feats[inner, :2], proj.uv[inner], atol=1e-3)


def test_projection_rejects_mismatched_inputs():
    pf = ramp_features()
    with pytest.raises(ValueError, match="image"):
        project_points(np.zeros((1, 3)), PinholeCamera.from_hfov(64, 48, 1.0), T_CAM_LIDAR,
                       T_MAP_LIDAR, pf)
    frame = CameraFrame(np.zeros((CAM.height, CAM.width, 3), np.uint8), CAM, 0.0)
    with pytest.raises(ValueError, match="depth"):
        project_depth(frame, pf)


def test_occluded_lidar_points_do_not_take_the_occluders_class():
    """A cabinet 2 m ahead of the camera in front of a wall 4 m ahead; the LiDAR, 0.6 m to the
    side, sees wall behind the cabinet that the camera cannot see. With the z-buffer those wall
    points are dropped instead of being fused as "cabinet" into the wall's cells."""
    from segue.grid import GridGeometry
    from segue.mapping import SemanticMap
    from segue.perception import ade20k
    from segue.perception.simulated import SimulatedExtractor, SimulatedExtractorConfig

    cam = PinholeCamera.from_hfov(320, 240, np.pi / 2)
    R_map_cam = np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])  # optical z = map x
    T_map_cam = make_T(R_map_cam, (0.0, 0.0, 0.5))
    rays = cam.pixel_rays() @ R_map_cam.T  # map-frame directions with unit x
    y2, z2 = 2.0 * rays[..., 1], 0.5 + 2.0 * rays[..., 2]
    box = (np.abs(y2) <= 0.3) & (z2 >= 0.0) & (z2 <= 1.0)
    depth = np.where(box, 2.0, 4.0).astype(np.float32)
    wall, cabinet = ade20k.class_index("wall"), ade20k.class_index("cabinet")
    labels = np.where(box, cabinet + 1, wall + 1).astype(np.uint16)
    frame = CameraFrame(np.zeros((cam.height, cam.width, 3), np.uint8), cam, 0.0, depth, labels,
                        T_map_cam=T_map_cam)
    ex = SimulatedExtractor(SimulatedExtractorConfig(noise_std=0.0, confidence_jitter=0.0))
    pf = ex.extract(frame)

    lidar = np.array([0.0, 0.6, 0.5])
    yy, zz = np.meshgrid(np.arange(-1.0, 1.0, 0.02), np.arange(0.05, 1.0, 0.05))
    wall_pts = np.stack([np.full(yy.size, 4.0), yy.ravel(), zz.ravel()], 1)
    cross = lidar + (wall_pts - lidar) * 0.5  # where the LiDAR ray crosses x = 2
    blocked = (np.abs(cross[:, 1]) <= 0.3) & (cross[:, 2] >= 0) & (cross[:, 2] <= 1)
    yb, zb = np.meshgrid(np.arange(-0.3, 0.3, 0.01), np.arange(0.0, 1.0, 0.02))
    box_pts = np.stack([np.full(yb.size, 2.0), yb.ravel(), zb.ravel()], 1)
    pts_map = np.concatenate([wall_pts[~blocked], box_pts])
    T_map_lidar = make_T(np.eye(3), lidar)
    pts_lidar = pts_map - lidar
    T_cam_lidar = invert(T_map_cam) @ T_map_lidar

    geo = GridGeometry(120, 60, 0.05, -1.0, -1.5)
    hidden_cells = geo.world_to_cell(np.full(9, 4.01), np.linspace(0.1, 0.5, 9))
    results = {}
    for zbuffer in (True, False):
        cfg = ProjectionConfig(zbuffer=zbuffer, zbuffer_dilation_patches=1)
        proj = project_points(pts_lidar, cam, T_cam_lidar, T_map_lidar, pf, cfg)
        smap = SemanticMap(geo, ex.head)
        smap.integrate_projection(proj)
        results[zbuffer] = (proj.drops, smap.class_map()[hidden_cells[1], hidden_cells[0]])
    drops, classes = results[True]
    assert drops.occluded > 50
    assert not (classes == cabinet).any()  # hidden wall cells: no feature or "wall"
    _, classes_without = results[False]
    assert (classes_without == cabinet).sum() >= 5  # what the z-buffer prevents


def test_points_above_max_height_are_dropped_and_counted():
    """The ceiling above a cell is not what stands on it: points higher than max_height_m (map
    frame) are dropped, by both projections."""
    pf = ramp_features()
    # T_MAP_LIDAR is planar, so a LiDAR-frame point's z is its map height (the camera sits 0.1 m up)
    low = lidar_point_at_pixel(70.0, 60.0, 3.0)
    high = lidar_point_at_pixel(70.0, 5.0, 3.0)
    assert transform_points(T_MAP_LIDAR, np.array([high]))[0, 2] > 1.0
    cfg = ProjectionConfig(max_height_m=1.0)
    proj = project_points(np.array([low, high]), CAM, T_CAM_LIDAR, T_MAP_LIDAR, pf, cfg)
    assert proj.drops.kept == 1 and proj.drops.above_height == 1 and proj.drops.dropped == 1
    np.testing.assert_allclose(proj.points_map, transform_points(T_MAP_LIDAR, np.array([low])))
    # all points kept without the limit
    inf = ProjectionConfig(max_height_m=np.inf)
    both = project_points(np.array([low, high]), CAM, T_CAM_LIDAR, T_MAP_LIDAR, pf, inf)
    assert both.drops.kept == 2
    depth = np.full((CAM.height, CAM.width), 3.0, np.float32)
    T_map_cam = camera_pose_in_map(T_MAP_LIDAR, T_CAM_LIDAR)
    frame = CameraFrame(np.zeros((CAM.height, CAM.width, 3), np.uint8), CAM, 0.0, depth,
                        T_map_cam=T_map_cam)
    d = project_depth(frame, pf, ProjectionConfig(depth_stride_px=7, max_height_m=1.0))
    assert d.drops.above_height > 0 and d.drops.kept + d.drops.above_height == d.drops.points_in
    assert (d.points_map[:, 2] <= 1.0).all()
    with pytest.raises(ConfigError):
        ProjectionConfig(max_height_m=0.0)


def test_heights_from_a_ground_frame_not_map_z():
    """With T_ground_map (the robot's base_footprint), the height band is measured in that
    frame: a 3D SLAM whose map z drifted by +1.5 m keeps the same points as without drift."""
    pf = ramp_features()
    low = lidar_point_at_pixel(70.0, 60.0, 3.0)
    high = lidar_point_at_pixel(70.0, 5.0, 3.0)
    pts = np.array([low, high])
    cfg = ProjectionConfig(max_height_m=1.0)
    drift = make_T(np.eye(3), (0.0, 0.0, 1.5))  # the SLAM's map z is 1.5 m off
    T_map_lidar = drift @ T_MAP_LIDAR
    T_map_ground = drift @ pose2d_to_T(1.0, 2.0, 0.3)  # base_footprint under the LiDAR
    # absolute map z drops both points (both now "above 1 m")
    assert project_points(pts, CAM, T_CAM_LIDAR, T_map_lidar, pf, cfg).drops.kept == 0
    proj = project_points(pts, CAM, T_CAM_LIDAR, T_map_lidar, pf, cfg,
                          T_ground_map=invert(T_map_ground))
    assert proj.drops.kept == 1 and proj.drops.above_height == 1
    # the kept point keeps its map coordinates (the ground frame only measures heights)
    np.testing.assert_allclose(proj.points_map, transform_points(T_map_lidar, np.array([low])))
    depth = np.full((CAM.height, CAM.width), 3.0, np.float32)
    frame = CameraFrame(np.zeros((CAM.height, CAM.width, 3), np.uint8), CAM, 0.0, depth,
                        T_map_cam=camera_pose_in_map(T_map_lidar, T_CAM_LIDAR))
    ref = CameraFrame(frame.rgb, CAM, 0.0, depth,
                      T_map_cam=camera_pose_in_map(T_MAP_LIDAR, T_CAM_LIDAR))
    c = ProjectionConfig(depth_stride_px=7, max_height_m=1.0)
    d = project_depth(frame, pf, c, T_ground_map=invert(T_map_ground))
    assert d.drops.kept == project_depth(ref, pf, c).drops.kept > 0
    with pytest.raises(ValueError, match="T_ground_map"):
        project_points(pts, CAM, T_CAM_LIDAR, T_map_lidar, pf, cfg, T_ground_map=np.eye(3))
