"""Round trips of the ROS message conversions (segue.ros.conversions), through the wire format.

No ROS master is needed: messages are serialised and deserialised with their own genpy code (plain
and numpy_msg classes), so a field the converter fills wrongly shows up as a failed round trip.
"""
from io import BytesIO

import numpy as np
import pytest
import rospy
from geometry_msgs.msg import Pose, PoseStamped
from grid_reference import cellwise_resample
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Path
from rospy.numpy_msg import numpy_msg
from sensor_msgs import point_cloud2
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField
from std_msgs.msg import Header

from segue.camera import PinholeCamera
from segue.grid import GridGeometry, OccupancyGrid
from segue.msg import ScoreGrid
from segue.ros import conversions as cv
from segue.transforms import invert, make_T, pose_to_T, rpy_to_R, transform_points

STAMP = rospy.Time(12, 345000000)


def wire(msg, cls=None):
    """Serialise ``msg`` and read it back as ``cls`` (default: its own class; numpy_msg classes
    deserialise into numpy arrays)."""
    buf = BytesIO()
    msg.serialize(buf)
    return (cls or type(msg))().deserialize(buf.getvalue())


def random_grid(rng, w=37, h=23) -> OccupancyGrid:
    data = rng.choice(np.array([-1, 0, 100, 42], np.int8), size=(h, w))
    return OccupancyGrid(data, GridGeometry(w, h, 0.05, -1.25, 3.40))


# -- transforms -------------------------------------------------------------------------------

def test_quaternion_round_trip_covers_all_branches(rng):
    for _ in range(200):
        R = rpy_to_R(*rng.uniform(-np.pi, np.pi, 3))
        q = cv.quaternion_from_R(R)
        assert abs(np.linalg.norm(q) - 1.0) < 1e-12
        assert q[3] >= 0
        np.testing.assert_allclose(cv.R_from_quaternion(*q), R, atol=1e-12)
    # rotations by pi about each axis (trace -1: the non-w branches)
    for R in (np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])):
        np.testing.assert_allclose(cv.R_from_quaternion(*cv.quaternion_from_R(R)), R, atol=1e-12)
    with pytest.raises(ValueError):
        cv.R_from_quaternion(0.0, 0.0, 0.0, 0.0)


def test_transform_and_pose_round_trips(rng):
    T = pose_to_T(1.5, -2.0, 0.3, 0.1, -0.2, 2.9)
    ts = wire(cv.transform_stamped("map", "velodyne", T, STAMP))
    assert (ts.header.frame_id, ts.child_frame_id, ts.header.stamp) == ("map", "velodyne", STAMP)
    T2 = cv.transform_to_T(ts.transform)
    np.testing.assert_allclose(T2, T, atol=1e-12)
    # T_parent_child maps child points into the parent, as tf does
    p = rng.normal(size=(5, 3))
    np.testing.assert_allclose(transform_points(T2, p), transform_points(T, p), atol=1e-12)
    np.testing.assert_allclose(cv.pose_to_T(wire(cv.T_to_pose(invert(T)))), invert(T), atol=1e-12)
    x, y, yaw = cv.pose_to_pose2d(wire(cv.pose2d_to_pose(3.0, -1.0, -3.0)))
    assert (x, y) == (3.0, -1.0) and abs(yaw + 3.0) < 1e-12
    assert abs(cv.yaw_from_quaternion(cv.yaw_quaternion_msg(1.2)) - 1.2) < 1e-12


def test_path_round_trip_with_headings():
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    msg = wire(cv.path_msg(xy, "map", STAMP))
    assert isinstance(msg, Path) and msg.header.frame_id == "map" and len(msg.poses) == 3
    np.testing.assert_allclose(cv.path_from_msg(msg), xy)
    yaws = [cv.yaw_from_quaternion(p.pose.orientation) for p in msg.poses]
    np.testing.assert_allclose(yaws, [0.0, np.pi / 2, np.pi / 2], atol=1e-12)
    assert cv.path_from_msg(cv.path_msg(np.zeros((0, 2)), "map", STAMP)).shape == (0, 2)


# -- grids ------------------------------------------------------------------------------------

@pytest.mark.parametrize("numpy_class", [False, True])
def test_occupancy_grid_round_trip(rng, numpy_class):
    grid = random_grid(rng)
    msg = cv.occupancy_to_msg(grid, "map", STAMP)
    back = wire(msg, numpy_msg(OccupancyGridMsg) if numpy_class else OccupancyGridMsg)
    assert back.header.frame_id == "map" and back.info.width == 37 and back.info.height == 23
    got = cv.occupancy_from_msg(back)
    assert got.geometry == grid.geometry
    np.testing.assert_array_equal(got.data, grid.data)
    # nav_msgs layout: data[cy * width + cx], row 0 = lowest y
    assert back.data[5 * 37 + 7] == grid.data[5, 7]


def test_occupancy_grid_rejects_rotation_and_size_mismatch(rng):
    msg = cv.occupancy_to_msg(random_grid(rng), "map", STAMP)
    msg.info.origin.orientation = cv.yaw_quaternion_msg(0.3)
    with pytest.raises(ValueError, match="rotated"):
        cv.occupancy_from_msg(msg)
    msg = cv.occupancy_to_msg(random_grid(rng), "map", STAMP)
    msg.data = msg.data[:-1]
    with pytest.raises(ValueError, match="cells"):
        cv.occupancy_from_msg(msg)


def test_empty_occupancy_grid_round_trip():
    grid = OccupancyGrid.unknown(GridGeometry(0, 0))
    got = cv.occupancy_from_msg(wire(cv.occupancy_to_msg(grid, "map", STAMP)))
    assert got.geometry.shape == (0, 0)


@pytest.mark.parametrize("numpy_class", [False, True])
def test_score_grid_round_trip(rng, numpy_class):
    g = GridGeometry(19, 11, 0.05, 2.0, -3.0)
    score = rng.uniform(0, 1, g.shape).astype(np.float32)
    has = rng.uniform(size=g.shape) < 0.5
    score[~has] = 1.0
    converged = ((rng.uniform(size=g.shape) < 0.3) & has).astype(np.uint8)
    msg = cv.score_grid_to_msg(cv.SemanticGrids(g, score, converged, has), "map", STAMP)
    back = wire(msg, numpy_msg(ScoreGrid) if numpy_class else ScoreGrid)
    got = cv.score_grid_from_msg(back)
    assert got.geometry == g
    np.testing.assert_array_equal(got.score, score)
    np.testing.assert_array_equal(got.converged, converged)
    np.testing.assert_array_equal(got.has_feature, has)
    # a publisher without feature flags (the C++ tests): derived from score < 1
    back.has_feature = b""
    np.testing.assert_array_equal(cv.score_grid_from_msg(back).has_feature, score < 1.0)
    with pytest.raises(ValueError, match="does not match"):
        cv.SemanticGrids(g, score[:-1], converged, has)


def test_class_map_round_trip(rng):
    g = GridGeometry(13, 7, 0.05, -1.0, 0.5)
    classes = rng.integers(-1, 150, g.shape).astype(np.int16)
    back = wire(cv.class_map_to_msg(classes, g, "map", STAMP))
    got, g2 = cv.class_map_from_msg(back)
    assert g2 == g
    np.testing.assert_array_equal(got, classes)


def test_resample_aligned_against_a_cellwise_reference(rng):
    src = GridGeometry(9, 6, 0.05, 0.10, -0.20)
    values = rng.uniform(size=src.shape).astype(np.float32)
    for dst in (GridGeometry(20, 15, 0.05, -0.20, -0.40),  # grown on every side
                GridGeometry(5, 4, 0.05, 0.25, -0.10),  # a window inside
                GridGeometry(6, 6, 0.05, 0.40, 0.0),  # partly overlapping
                GridGeometry(3, 3, 0.05, 5.0, 5.0)):  # disjoint
        got = cv.resample_aligned(values, src, dst, -1.0)
        np.testing.assert_array_equal(got, cellwise_resample(values, src, dst, -1.0))
    with pytest.raises(ValueError, match="not aligned"):
        cv.resample_aligned(values, src, GridGeometry(5, 5, 0.05, 0.12, 0.0), 0.0)
    grids = cv.SemanticGrids(src, values, np.ones(src.shape, np.uint8), np.ones(src.shape, bool))
    big = grids.aligned_to(GridGeometry(20, 15, 0.05, -0.20, -0.40))
    assert big.score[0, 0] == 1.0 and big.converged[0, 0] == 0 and not big.has_feature[0, 0]
    assert big.has_feature.sum() == src.size
    # off the lattice (an external SLAM's map before the semantic mapper followed it): each
    # cell takes the cell under its centre, the same rule as above
    for dst in (GridGeometry(5, 5, 0.05, 0.013, -0.02), GridGeometry(4, 3, 0.1, -0.03, 0.011)):
        off = grids.aligned_to(dst)
        inside = cellwise_resample(np.ones(src.shape, bool), src, dst, False)
        np.testing.assert_array_equal(off.has_feature, inside)
        np.testing.assert_array_equal(off.score, cellwise_resample(values, src, dst, 1.0))


# -- point clouds -----------------------------------------------------------------------------

def test_cloud_round_trip_keeps_ring_and_velodyne_layout(rng):
    pts = rng.normal(size=(500, 3)).astype(np.float32) * 5
    ring = rng.integers(0, 16, 500).astype(np.uint16)
    msg = wire(cv.cloud_to_msg(pts, "velodyne", STAMP, ring=ring))
    assert [f.name for f in msg.fields] == ["x", "y", "z", "intensity", "ring", "time"]
    ring_field = [f for f in msg.fields if f.name == "ring"][0]
    assert ring_field.datatype == PointField.UINT16 and ring_field.offset == 16
    assert msg.point_step == 22 and msg.row_step == 22 * 500 and msg.height == 1
    p2, r2 = cv.cloud_from_msg(msg)
    np.testing.assert_array_equal(p2, pts)
    np.testing.assert_array_equal(r2, ring)
    # the ROS reference reader agrees
    ref = np.array(list(point_cloud2.read_points(msg, ("x", "y", "z", "ring"))))
    np.testing.assert_allclose(ref[:, :3], pts, rtol=0, atol=0)
    np.testing.assert_array_equal(ref[:, 3].astype(np.uint16), ring)


def test_cloud_from_foreign_layouts(rng):
    pts = rng.normal(size=(40, 3))
    # PCL-style padded float64 cloud written by the ROS reference, organised 4 x 10, no ring
    fields = [PointField("x", 0, PointField.FLOAT64, 1), PointField("y", 8, PointField.FLOAT64, 1),
              PointField("z", 16, PointField.FLOAT64, 1)]
    msg = point_cloud2.create_cloud(Header(frame_id="lidar"), fields, pts.tolist())
    msg.height, msg.width, msg.row_step = 4, 10, 10 * msg.point_step
    p2, ring = cv.cloud_from_msg(msg)
    assert ring is None
    np.testing.assert_allclose(p2, pts.astype(np.float32))
    # NaNs dropped (with their rings) unless asked to keep them
    bad = pts.astype(np.float32).copy()
    bad[[3, 7]] = np.nan
    m = cv.cloud_to_msg(bad, "velodyne", STAMP, ring=np.arange(40, dtype=np.uint16))
    assert not m.is_dense
    p3, r3 = cv.cloud_from_msg(m)
    assert len(p3) == 38 and 3 not in r3 and 7 not in r3
    assert len(cv.cloud_from_msg(m, finite_only=False)[0]) == 40
    # big-endian cloud
    be = PointCloud2(height=1, width=40, fields=fields, is_bigendian=True, point_step=24,
                     row_step=24 * 40, data=pts.astype(">f8").tobytes(), is_dense=True)
    np.testing.assert_allclose(cv.cloud_from_msg(be)[0], pts.astype(np.float32))
    with pytest.raises(ValueError, match="'z'"):
        cv.cloud_from_msg(PointCloud2(fields=fields[:2], width=1, height=1, point_step=16,
                                      row_step=16, data=bytes(16)))
    with pytest.raises(ValueError, match="bytes"):
        cv.cloud_from_msg(PointCloud2(fields=fields, width=2, height=1, point_step=24,
                                      row_step=48, data=bytes(30)))
    assert cv.cloud_from_msg(cv.cloud_to_msg(np.zeros((0, 3)), "v", STAMP))[0].shape == (0, 3)


# -- images -----------------------------------------------------------------------------------

@pytest.mark.parametrize("encoding, dtype, shape", [
    ("rgb8", np.uint8, (7, 9, 3)), ("bgra8", np.uint8, (7, 9, 4)), ("mono8", np.uint8, (7, 9)),
    ("16UC1", np.uint16, (7, 9)), ("32FC1", np.float32, (7, 9)),
])
def test_image_round_trip(rng, encoding, dtype, shape):
    if dtype == np.float32:
        a = rng.uniform(0.3, 10, shape).astype(np.float32)
        a[2, 3] = np.nan
    else:
        a = rng.integers(0, np.iinfo(dtype).max, shape, endpoint=True).astype(dtype)
    msg = wire(cv.image_to_msg(a, encoding, "camera_optical_frame", STAMP))
    assert (msg.height, msg.width, msg.encoding) == (7, 9, encoding)
    np.testing.assert_array_equal(cv.image_from_msg(msg), a)


def test_image_padding_endianness_and_colour_orders(rng):
    rgb = rng.integers(0, 256, (5, 6, 3)).astype(np.uint8)
    bgr = cv.image_to_msg(np.ascontiguousarray(rgb[:, :, ::-1]), "bgr8", "c", STAMP)
    np.testing.assert_array_equal(cv.rgb_from_msg(bgr), rgb)
    bgra = np.concatenate([rgb[:, :, ::-1], np.full((5, 6, 1), 255, np.uint8)], axis=2)
    np.testing.assert_array_equal(cv.rgb_from_msg(cv.image_to_msg(bgra, "bgra8", "c", STAMP)),
                                  rgb)
    # rows padded to 32 bytes (as some drivers send)
    padded = np.zeros((5, 32), np.uint8)
    padded[:, :18] = rgb.reshape(5, 18)
    msg = Image(height=5, width=6, encoding="rgb8", step=32, data=padded.tobytes())
    np.testing.assert_array_equal(cv.image_from_msg(msg), rgb)
    depth = rng.uniform(0, 5, (4, 3)).astype(np.float32)
    be = Image(height=4, width=3, encoding="32FC1", is_bigendian=1, step=12,
               data=depth.astype(">f4").tobytes())
    np.testing.assert_array_equal(cv.depth_from_msg(be), depth)
    mm = np.array([[0, 1500], [2000, 65535]], np.uint16)
    d = cv.depth_from_msg(cv.image_to_msg(mm, "16UC1", "c", STAMP))
    assert np.isnan(d[0, 0]) and d[0, 1] == pytest.approx(1.5) and d[1, 0] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="unsupported encoding"):
        cv.image_from_msg(Image(height=1, width=1, encoding="yuv422", step=2, data=bytes(2)))
    with pytest.raises(ValueError, match="needs uint8"):
        cv.image_to_msg(depth, "rgb8", "c", STAMP)
    with pytest.raises(ValueError, match="bytes"):
        cv.image_from_msg(Image(height=2, width=2, encoding="mono8", step=2, data=bytes(3)))


def test_camera_info_round_trip():
    cam = PinholeCamera(640, 360, 258.1, 259.0, 319.5, 179.5, (0.1, -0.02, 0.001, 0.0005, 0.003))
    msg = wire(cv.camera_info_to_msg(cam, "camera_optical_frame", STAMP))
    assert isinstance(msg, CameraInfo) and msg.distortion_model == "plumb_bob"
    np.testing.assert_allclose(np.reshape(msg.P, (3, 4))[:, :3], cam.K)
    assert cv.camera_from_msg(msg) == cam
    plain = PinholeCamera.from_hfov(64, 48, np.radians(90))
    assert cv.camera_from_msg(wire(cv.camera_info_to_msg(plain, "c", STAMP))).K.tolist() == \
        plain.K.tolist()
    with pytest.raises(ValueError):
        cv.camera_from_msg(CameraInfo(width=64, height=48, K=[0.0] * 9))


def test_pose_stamped_is_plain_message():
    # guards the helpers' use of message classes (no hidden numpy types leak into plain msgs)
    ps = PoseStamped(pose=cv.pose2d_to_pose(1, 2, 0.5))
    assert isinstance(wire(ps).pose, Pose)
    T = make_T(t=(1.0, 2.0, 0.0))
    assert cv.pose_to_pose2d(cv.T_to_pose(T))[:2] == (1.0, 2.0)
