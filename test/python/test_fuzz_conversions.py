"""Fuzzing of the message conversions (segue.ros.conversions) and the core scorer with
hypothesis: random PointCloud2 layouts, images, camera_info, OccupancyGrid / ScoreGrid /
ClassMap messages and ScorePoses requests.

The property is always the same: a conversion returns data of the promised shape and type, or
raises ValueError with a message; nothing else (no IndexError, TypeError, MemoryError, crash).
Examples are bounded (``max_examples``, small sizes) so that the whole file runs in seconds.
"""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField

from segue.camera import PinholeCamera
from segue.grid import GridGeometry, OccupancyGrid
from segue.msg import ClassMap, ScoreGrid
from segue.ros import conversions as cv

FUZZ = settings(max_examples=100, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

#: floats as they arrive on the wire, NaN and infinities included
wire_floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                        st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1.0]))
small_uint = st.integers(min_value=0, max_value=64)
uint32 = st.one_of(small_uint, st.sampled_from([2 ** 31 - 1, 2 ** 31, 2 ** 32 - 1, 10 ** 6]))

# -- PointCloud2 --------------------------------------------------------------------------------

FIELD_TYPES = [PointField.INT8, PointField.UINT8, PointField.INT16, PointField.UINT16,
               PointField.INT32, PointField.UINT32, PointField.FLOAT32, PointField.FLOAT64]


@st.composite
def point_fields(draw):
    names = draw(st.lists(st.sampled_from(["x", "y", "z", "ring", "intensity", "time", ""]),
                          min_size=0, max_size=7))
    return [PointField(n, draw(st.integers(0, 40)),
                       draw(st.one_of(st.sampled_from(FIELD_TYPES), st.integers(0, 12))),
                       draw(st.integers(0, 3))) for n in names]


@st.composite
def clouds(draw):
    msg = PointCloud2()
    msg.height = draw(uint32)
    msg.width = draw(uint32)
    msg.fields = draw(point_fields())
    msg.point_step = draw(st.one_of(st.integers(0, 48), st.sampled_from([2 ** 32 - 1])))
    msg.row_step = draw(st.one_of(st.integers(0, 600), uint32))
    msg.is_bigendian = draw(st.booleans())
    msg.data = draw(st.binary(min_size=0, max_size=800))
    return msg


@FUZZ
@given(clouds())
def test_fuzz_cloud_from_msg(msg):
    try:
        pts, ring = cv.cloud_from_msg(msg)
    except ValueError as exc:
        assert str(exc)
        return
    assert pts.dtype == np.float32 and pts.ndim == 2 and pts.shape[1] == 3
    assert len(pts) <= msg.width * msg.height
    assert np.isfinite(pts).all()
    assert ring is None or (ring.dtype == np.uint16 and len(ring) == len(pts))


@FUZZ
@given(st.lists(st.tuples(wire_floats, wire_floats, wire_floats), max_size=40),
       st.integers(0, 3))
def test_fuzz_cloud_round_trip_keeps_every_finite_point(points, pad):
    p = np.array(points, dtype=np.float64).reshape(-1, 3)
    with np.errstate(over="ignore", invalid="ignore"):
        msg = cv.cloud_to_msg(p, "velodyne", cv.to_time(1.0), ring=np.arange(len(p)) % 16)
        p32 = p.astype(np.float32)
    if pad:  # padded rows: the same points in a two-row layout with extra bytes per row
        n = len(p) // 2 * 2
        msg.height, msg.width = (2, n // 2) if n else (0, 0)
        raw = np.frombuffer(msg.data, np.uint8)[:n * msg.point_step]
        rows = raw.reshape(msg.height, -1) if n else raw.reshape(0, 0)
        msg.row_step = rows.shape[1] + pad if n else 0
        msg.data = np.concatenate([rows, np.zeros((len(rows), pad), np.uint8)], 1).tobytes()
        p32 = p32[:n]
    pts, ring = cv.cloud_from_msg(msg)
    ok = np.isfinite(p32).all(axis=1)
    np.testing.assert_array_equal(pts, p32[ok])
    np.testing.assert_array_equal(ring, (np.arange(len(p32)) % 16)[ok])


# -- images and camera_info ---------------------------------------------------------------------

ENCODINGS = ["rgb8", "bgr8", "rgba8", "bgra8", "mono8", "8UC1", "8UC3", "mono16", "16UC1",
             "32FC1", "", "yuv422", "jpeg", "64FC1"]


@st.composite
def images(draw):
    msg = Image()
    msg.height = draw(st.one_of(st.integers(0, 12), st.sampled_from([2 ** 31, 2 ** 32 - 1])))
    msg.width = draw(st.one_of(st.integers(0, 12), st.sampled_from([2 ** 31, 2 ** 32 - 1])))
    msg.encoding = draw(st.sampled_from(ENCODINGS))
    msg.is_bigendian = draw(st.booleans())
    msg.step = draw(st.one_of(st.integers(0, 60), uint32))
    msg.data = draw(st.binary(max_size=700))
    return msg


@FUZZ
@given(images())
def test_fuzz_image_conversions(msg):
    for convert in (cv.image_from_msg, cv.rgb_from_msg, cv.depth_from_msg):
        try:
            a = convert(msg)
        except ValueError as exc:
            assert str(exc)
            continue
        assert a.shape[:2] == (msg.height, msg.width)
        if convert is cv.rgb_from_msg:
            assert a.dtype == np.uint8 and a.shape[2] == 3
        if convert is cv.depth_from_msg:
            assert a.dtype == np.float32


@st.composite
def camera_infos(draw):
    msg = CameraInfo()
    msg.width = draw(st.one_of(st.integers(0, 4000), uint32))
    msg.height = draw(st.one_of(st.integers(0, 4000), uint32))
    good = [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0]
    k = list(good)
    for i in draw(st.lists(st.integers(0, 8), max_size=4)):
        k[i] = draw(wire_floats)
    msg.K = k if draw(st.booleans()) else k[:draw(st.integers(0, 9))]
    msg.D = draw(st.lists(st.one_of(st.just(0.0), wire_floats), max_size=14))
    msg.distortion_model = draw(st.sampled_from(["plumb_bob", "rational_polynomial", "",
                                                 "equidistant", "none"]))
    return msg


def _finite_camera(cam: PinholeCamera) -> bool:
    return all(math.isfinite(v) for v in (cam.fx, cam.fy, cam.cx, cam.cy) + cam.distortion)


@FUZZ
@given(camera_infos())
def test_fuzz_camera_from_msg_gives_a_finite_camera_or_value_error(msg):
    try:
        cam = cv.camera_from_msg(msg)
    except ValueError as exc:
        assert str(exc)
        return
    assert _finite_camera(cam) and cam.fx > 0 and cam.fy > 0
    assert (cam.width, cam.height) == (msg.width, msg.height)


@pytest.mark.parametrize("index, value, match", [
    (0, math.inf, "fx = inf"), (2, math.nan, "cx = nan"), (4, 0.0, "fy = 0.0"),
    (5, -math.inf, "cy = -inf")])
def test_camera_info_with_non_finite_intrinsics_is_refused(index, value, match):
    msg = cv.camera_info_to_msg(PinholeCamera.from_hfov(64, 48, 1.2), "cam", cv.to_time(0))
    k = list(msg.K)
    k[index] = value
    msg.K = k
    with pytest.raises(ValueError, match=match):
        cv.camera_from_msg(msg)
    msg = cv.camera_info_to_msg(PinholeCamera.from_hfov(64, 48, 1.2), "cam", cv.to_time(0))
    msg.D = [0.1, math.nan, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"D\[1\] = nan"):
        cv.camera_from_msg(msg)


def test_image_size_must_match_the_camera():
    cam = PinholeCamera.from_hfov(64, 48, 1.2)
    img = cv.image_to_msg(np.zeros((48, 64, 3), np.uint8), "rgb8", "cam", cv.to_time(0))
    cv.check_image_size(img, cam)
    img = cv.image_to_msg(np.zeros((48, 63, 3), np.uint8), "rgb8", "cam", cv.to_time(0))
    with pytest.raises(ValueError, match="image is 63 x 48 px, camera_info says 64 x 48"):
        cv.check_image_size(img, cam)


# -- grids --------------------------------------------------------------------------------------

@st.composite
def grid_infos(draw, msg):
    msg.info.width = draw(st.one_of(st.integers(0, 8), uint32))
    msg.info.height = draw(st.one_of(st.integers(0, 8), uint32))
    msg.info.resolution = draw(st.one_of(st.just(0.05), wire_floats.filter(
        lambda v: not math.isfinite(v) or abs(v) < 3e38)))
    msg.info.origin.position.x = draw(st.one_of(st.just(-1.0), wire_floats))
    msg.info.origin.position.y = draw(st.one_of(st.just(2.0), wire_floats))
    o = msg.info.origin.orientation
    o.x, o.y, o.z, o.w = draw(st.one_of(st.just((0.0, 0.0, 0.0, 1.0)),
                                        st.tuples(wire_floats, wire_floats, wire_floats,
                                                  wire_floats)))
    return msg


@FUZZ
@given(st.data())
def test_fuzz_grid_messages(data):
    msg = data.draw(grid_infos(OccupancyGridMsg()))
    n = min(data.draw(st.one_of(st.just(msg.info.width * msg.info.height),
                                st.integers(0, 100))), 100)
    msg.data = data.draw(st.binary(min_size=n, max_size=n))
    try:
        grid = cv.occupancy_from_msg(msg)
    except ValueError as exc:
        assert str(exc)
    else:
        assert isinstance(grid, OccupancyGrid) and grid.data.dtype == np.int8
        assert grid.data.min(initial=0) >= -1 and grid.data.max(initial=0) <= 100
    sg = data.draw(grid_infos(ScoreGrid()))
    size = min(sg.info.width * sg.info.height, 100)
    sg.score = np.frombuffer(data.draw(st.binary(min_size=4 * size, max_size=4 * size)),
                             np.float32)  # any bit pattern: NaN, Inf, denormals
    sg.converged = bytes(data.draw(st.integers(0, size)))
    sg.has_feature = bytes(data.draw(st.sampled_from([0, size])))
    try:
        grids = cv.score_grid_from_msg(sg)
    except ValueError as exc:
        assert str(exc)
    else:
        assert grids.score.shape == grids.geometry.shape
    cm = data.draw(grid_infos(ClassMap()))
    cm.classes = np.zeros(data.draw(st.integers(0, 100)), np.int16)
    try:
        classes, geometry = cv.class_map_from_msg(cm)
    except ValueError as exc:
        assert str(exc)
    else:
        assert classes.shape == geometry.shape


# -- ScorePoses requests (the core scorer the pose_scorer nodelet serves) --------------------

@FUZZ
@given(st.lists(st.tuples(wire_floats, wire_floats, wire_floats), max_size=20))
def test_fuzz_score_poses_requests(poses):
    from segue.core import PoseScorer, PoseScorerConfig, ViewMaskConfig

    g = GridGeometry(40, 30, 0.1, -2.0, -1.5)
    data = np.zeros(g.shape, np.int8)
    data[:, 25] = 100
    occ = OccupancyGrid(data, g)
    scorer = PoseScorer(PoseScorerConfig(view=ViewMaskConfig(max_range_m=2.0), num_threads=1))
    p = np.array(poses, dtype=np.float64).reshape(-1, 3)
    try:
        r = scorer.score(occ, np.full(g.shape, 0.5, np.float32), np.zeros(g.shape, np.uint8), p)
    except ValueError as exc:
        assert str(exc)
        return
    assert r.mean.shape == r.count.shape == r.total.shape == (len(p),)
    assert np.isfinite(r.mean).all() and (r.count >= 0).all()
    assert (r.count <= g.size).all()
    bad = ~np.isfinite(p).all(axis=1)
    assert (r.count[bad] == 0).all(), "a pose with a NaN/Inf coordinate sees nothing"


def test_a_field_past_the_point_step_is_refused():
    msg = cv.cloud_to_msg(np.ones((4, 3)), "velodyne", cv.to_time(1.0))
    msg.fields[2].offset = 20  # z would read 2 bytes of the next point
    with pytest.raises(ValueError, match="field 'z' .*does not fit a point of 22 bytes"):
        cv.cloud_from_msg(msg)
    msg.fields[2].offset, msg.fields[0].count = 8, 0
    with pytest.raises(ValueError, match="field 'x' .*count 0"):
        cv.cloud_from_msg(msg)
