"""The semantic mapper node's callbacks fed bad and random input, without a ROS master.

The node class is built with fake publishers, subscribers, services and tf (only the ROS
plumbing is faked; conversions, validation, extractor, projection and fusion are the real ones).
A camera_info that cannot be a camera and an image whose size is not the camera's are dropped,
counted by reason and logged; random sets never raise out of ``process`` and every set is
counted once (fused or failed by a reason). ``save``/``_load`` refuse relative paths that leave
ROS_HOME.
"""
import math
from unittest import mock

import numpy as np
import pytest
import rospy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from segue.camera import PinholeCamera
from segue.grid import GridGeometry, OccupancyGrid
from segue.ros import conversions as cv
from segue.transforms import make_T

STAMP = rospy.Time(5, 0)
CAM = PinholeCamera.from_hfov(48, 32, 1.4)
#: optical frame (z forward, x right, y down) looking along map +x from 0.5 m up
T_MAP_CAM = make_T(np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]),
                   (0.0, 0.0, 0.5))


class _Fake:
    def __init__(self, *args, **kwargs):
        self.published = []

    def publish(self, msg):
        self.published.append(msg)

    def get_num_connections(self):
        return 0

    def registerCallback(self, cb):
        self.cb = cb


class _FakeTf:
    def __init__(self, *args, **kwargs):
        pass

    def lookup_transform(self, target, source, stamp, timeout):
        return cv.transform_stamped(target, source, T_MAP_CAM, stamp)


@pytest.fixture(scope="module")
def node_factory():
    from segue.ros import semantic_mapper_node as smn

    rospy.rostime.set_rostime_initialized(True)  # throttled logs read the (wall) clock
    made = []

    def make(**overrides):
        config = smn.SemanticMapperNodeConfig(extractor="simulated", projection_source="depth",
                                              **overrides)
        with mock.patch.object(rospy, "Publisher", _Fake), \
                mock.patch.object(rospy, "Subscriber", _Fake), \
                mock.patch.object(rospy, "Service", _Fake), \
                mock.patch.object(smn.tf2_ros, "Buffer", _FakeTf), \
                mock.patch.object(smn.tf2_ros, "TransformListener", _Fake), \
                mock.patch.object(smn.message_filters, "Subscriber", _Fake), \
                mock.patch.object(smn.message_filters, "ApproximateTimeSynchronizer", _Fake):
            node = smn.SemanticMapperNode(config, run_id="fuzz")  # no master: no /run_id
        grid = OccupancyGrid(np.zeros((60, 60), np.int8), GridGeometry(60, 60, 0.1, -1.0, -3.0))
        node._on_map(cv.occupancy_to_msg(grid, "map", STAMP))
        made.append(node)
        return node

    yield make
    for node in made:
        node.shutdown()


def good_set(w=CAM.width, h=CAM.height, camera=CAM):
    """(image, info, depth, labels) of a wall 2 m in front, all class 1 (wall + 1)."""
    info = cv.camera_info_to_msg(camera, "cam", STAMP)
    img = cv.image_to_msg(np.full((h, w, 3), 120, np.uint8), "rgb8", "cam", STAMP)
    depth = cv.image_to_msg(np.full((h, w), 2.0, np.float32), "32FC1", "cam", STAMP)
    labels = cv.image_to_msg(np.ones((h, w), np.uint16), "16UC1", "cam", STAMP)
    return [img, info, depth, labels]


def test_bad_camera_info_and_image_size_are_counted_drops(node_factory):
    node = node_factory()
    assert node._input_keys == ["image", "info", "depth", "labels"]
    assert node.process(good_set()) is True
    assert node.counters.fused == 1 and node.smap.num_observed_cells > 0
    for index, value in ((0, math.inf), (2, math.nan), (4, -1.0)):
        msgs = good_set()
        k = list(msgs[1].K)
        k[index] = value
        msgs[1].K = k
        assert node.process(msgs) is False
    msgs = good_set()
    msgs[1].D = [0.0, math.inf, 0.0, 0.0, 0.0]
    assert node.process(msgs) is False
    assert node.counters.failed_by == {"bad camera_info": 4}
    # an image (or depth, or labels) whose size differs from camera_info, whatever the extractor
    msgs = good_set()
    msgs[0] = good_set(w=40)[0]
    assert node.process(msgs) is False
    msgs = good_set()
    msgs[3] = good_set(h=31)[3]
    assert node.process(msgs) is False
    assert node.counters.failed_by["image size"] == 2
    assert node.counters.fused == 1
    m = node.metrics()
    assert m["frames_failed"] == 6 and m["failed_by"]["image size"] == 2


ENCODINGS = ["rgb8", "bgr8", "mono8", "16UC1", "32FC1", "yuv422"]


@st.composite
def sets(draw):
    msgs = good_set()
    info = msgs[1]
    if draw(st.booleans()):
        info.width, info.height = draw(st.sampled_from([(48, 32), (47, 32), (0, 32),
                                                        (2 ** 32 - 1, 32)]))
    k = list(info.K)
    for i in draw(st.lists(st.integers(0, 8), max_size=2)):
        k[i] = draw(st.floats(allow_nan=True, allow_infinity=True))
    info.K = k
    if draw(st.booleans()):
        info.D = draw(st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=8))
    for i in (0, 2, 3):
        if draw(st.integers(0, 3)) == 0:  # a random image in place of the real one
            m = msgs[i]
            m.encoding = draw(st.sampled_from(ENCODINGS))
            m.width = draw(st.sampled_from([48, 47, 0]))
            m.height = draw(st.sampled_from([32, 31, 0]))
            m.step = draw(st.integers(0, 200))
            m.data = draw(st.binary(max_size=300))
    return msgs


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(sets())
def test_fuzz_semantic_mapper_process_never_raises_and_counts_every_set(node_factory, msgs):
    node = node_factory() if not hasattr(node_factory, "node") else node_factory.node
    node_factory.node = node
    before = node.counters.fused + node.counters.failed
    ok = node.process(msgs)
    assert isinstance(ok, bool)
    assert node.counters.fused + node.counters.failed == before + 1
    assert set(node.counters.failed_by) <= {"bad camera_info", "image size", "bad data"}


def test_map_paths_may_not_leave_ros_home(node_factory, tmp_path, monkeypatch):
    home = tmp_path / "ros_home"
    home.mkdir()
    monkeypatch.setenv("ROS_HOME", str(home))
    node = node_factory()
    assert node.process(good_set())
    files = node.save("maps/run1")
    assert files[0] == (home / "maps" / "run1" / "semantic_map.npz").resolve()
    res = node._on_save(mock.Mock(directory="../../escaped"))
    assert not res.success and "outside ROS_HOME" in res.message
    assert not (tmp_path.parent / "escaped").exists()
    res = node._on_save(mock.Mock(directory="maps/../../x"))
    assert not res.success and "allow_paths_outside_ros_home" in res.message
    res = node._on_load(mock.Mock(path="../ros_home/maps/run1"))  # leaves, comes back: fine
    assert res.success, res.message
    res = node._on_load(mock.Mock(path="../elsewhere"))
    assert not res.success and "outside ROS_HOME" in res.message
    # absolute paths are taken as given; the parameter lets relative ones out
    assert node._on_save(mock.Mock(directory=str(tmp_path / "abs"))).success
    free = node_factory(allow_paths_outside_ros_home=True)
    assert free.process(good_set())
    assert free._on_save(mock.Mock(directory="../outside")).success
    assert (tmp_path / "outside" / "semantic_map.npz").is_file()


@st.composite
def occupancy_msgs(draw):
    from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg

    msg = OccupancyGridMsg()
    msg.info.width = draw(st.sampled_from([0, 1, 7, 60, 2 ** 32 - 1]))
    msg.info.height = draw(st.sampled_from([0, 1, 5, 60, 2 ** 32 - 1]))
    # valid grids stay on the first grid's lattice (0.1 m, whole cells apart): a grid that
    # leaves it is issue 13's defect 2 (test_a_map_off_the_lattice_is_followed below)
    msg.info.resolution = draw(st.sampled_from([0.1, 0.0, -0.1, math.nan, math.inf]))
    msg.info.origin.position.x = draw(st.sampled_from([-1.0, -2.0, math.nan, 1e300]))
    msg.info.origin.position.y = draw(st.sampled_from([-3.0, math.inf]))
    msg.info.origin.orientation.w = draw(st.sampled_from([1.0, 0.0, 0.7]))
    n = min(msg.info.width * msg.info.height, 4000)
    msg.data = draw(st.binary(min_size=n, max_size=n)) if draw(st.booleans()) else b"\x00" * 3
    return msg


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(occupancy_msgs())
def test_fuzz_map_callback_never_breaks_the_mapper(node_factory, msg):
    """A bad ``map`` is dropped with a log line; the last good grid stays in use."""
    node = getattr(node_factory, "map_node", None) or node_factory()
    node_factory.map_node = node
    good = node.occupancy
    node._on_map(msg)
    before = node.counters.fused + node.counters.failed
    ok = node.process(good_set())
    assert isinstance(ok, bool)
    assert node.counters.fused + node.counters.failed == before + 1
    assert node.occupancy is not None and node.occupancy.geometry.size > 0 or not ok
    if good is not None and not ok:
        assert node.counters.failed_by  # counted with a reason


@pytest.mark.parametrize("resolution, origin_x", [(0.05, -1.0), (0.1, -1.013)])
def test_a_map_off_the_lattice_is_followed(node_factory, resolution, origin_x):
    node = node_factory()
    assert node.process(good_set())
    grid = OccupancyGrid(np.zeros((60, 60), np.int8),
                         GridGeometry(60, 60, resolution, origin_x, -3.0))
    node._on_map(cv.occupancy_to_msg(grid, "map", STAMP))
    assert node.process(good_set()) is True
    assert node.smap.geometry == grid.geometry


def test_compressed_images_are_fused_and_their_size_checked_once_decoded(node_factory):
    """A CompressedImage carries no width or height: its size is checked on the decoded pixels
    (before the merge of both features, every compressed set failed with an AttributeError)."""
    node = node_factory()
    msgs = good_set()
    msgs[0] = cv.compressed_image_to_msg(np.full((CAM.height, CAM.width, 3), 120, np.uint8),
                                         "rgb8", "cam", STAMP)
    msgs[2] = cv.compressed_depth_to_msg(np.full((CAM.height, CAM.width), 2.0, np.float32),
                                         "cam", STAMP)
    assert node.process(msgs) is True
    assert node.counters.fused == 1 and not node.counters.failed_by
    small = good_set()
    small[0] = cv.compressed_image_to_msg(np.full((CAM.height, 40, 3), 120, np.uint8),
                                          "rgb8", "cam", STAMP)
    assert node.process(small) is False
    assert node.counters.failed_by == {"image size": 1}
