"""SemanticMapperNode's map following and loop-closure watch, on the node class without a ROS
master (issue 13 defect 2: one map off the first map's lattice stopped fusion for good)."""
import numpy as np
import pytest

rospy = pytest.importorskip("rospy")
tf2_ros = pytest.importorskip("tf2_ros")

from segue.grid import GridGeometry, OccupancyGrid  # noqa: E402
from segue.mapping import SemanticMap  # noqa: E402
from segue.perception.heads import LinearHead  # noqa: E402
from segue.ros import semantic_mapper_node as smn  # noqa: E402


@pytest.fixture(autouse=True)
def ros_time():
    """rospy's throttled loggers read ROS time; without a node it is wall time."""
    rospy.rostime.set_rostime_initialized(True)
    yield


class FakeTf:
    """tf2 buffer stand-in: map -> odom from a list, one per lookup."""

    def __init__(self, translations):
        self.translations = list(translations)

    def lookup_transform(self, target, source, stamp, timeout):
        from geometry_msgs.msg import TransformStamped

        if not self.translations:
            raise tf2_ros.LookupException(f"{target} <- {source}")
        x, y = self.translations.pop(0)
        t = TransformStamped()
        t.transform.translation.x, t.transform.translation.y = x, y
        t.transform.rotation.w = 1.0
        return t


def bare_node(rng, config=None):
    """A SemanticMapperNode without publishers/subscribers (no master needed)."""
    node = object.__new__(smn.SemanticMapperNode)
    node.config = config or smn.SemanticMapperNodeConfig()
    node.counters = smn._Counters()
    node.occupancy = None
    node._T_map_odom = None
    head = LinearHead(rng.standard_normal((10, 8)).astype(np.float32),
                      np.zeros(10, np.float32))
    g = GridGeometry(50, 40, 0.05, -5.0, -5.0)
    node.smap = SemanticMap(g, head)
    pts = np.c_[rng.uniform(-4.8, -3.2, 400), rng.uniform(-4.8, -3.2, 400), np.zeros(400)]
    node.smap.integrate(pts, rng.standard_normal((400, 8)).astype(np.float32))
    return node


def test_follow_resamples_an_off_lattice_map_and_metrics_work(rng):
    node = bare_node(rng)
    n = node.smap.num_observed_cells
    # the trigger: origin -5.013 on a 0.05 grid, then another resolution
    for g in (GridGeometry(52, 42, 0.05, -5.013, -5.013), GridGeometry(27, 22, 0.1, -5.063, -5.05)):
        occ = OccupancyGrid(np.zeros(g.shape, np.int8), g)
        node.occupancy = occ
        node._follow(occ)
        assert node.smap.geometry == g
        m = node.metrics()  # raised outside the worker's try before
        assert m["feature_cells"] > 0 and 0 < m["coverage"] <= 1
    assert node.counters.map_resamples == 2
    assert node.metrics()["map_resamples"] == 2
    assert node.smap.feature_mask().sum() == node.smap.num_observed_cells
    assert node.smap.num_observed_cells <= n
    # a grown map on the new lattice only re-indexes
    g = GridGeometry(40, 30, 0.1, -5.163, -5.15)
    node._follow(OccupancyGrid(np.zeros(g.shape, np.int8), g))
    assert node.counters.map_resamples == 2 and node.smap.geometry == g


def test_loop_closure_is_counted_past_the_threshold(rng, capsys):
    node = bare_node(rng, smn.SemanticMapperNodeConfig(loop_closure_jump_m=0.1))
    # drift of 1 cm per set (no closure), then a 0.3 m jump (closure), then no transform
    node.tf = FakeTf([(0.0, 0.0), (0.01, 0.0), (0.02, 0.005), (0.32, 0.005), (0.33, 0.0)])
    stamp = rospy.Time(10)
    for _ in range(5):
        node._watch_map_odom(stamp)
    assert node.counters.loop_closures == 1
    node._watch_map_odom(stamp)  # tf missing: not a closure, not an error
    assert node.counters.loop_closures == 1
    assert node.metrics()["loop_closures"] == 1
    off = bare_node(rng, smn.SemanticMapperNodeConfig(odom_frame=""))
    off.tf = FakeTf([(0.0, 0.0), (5.0, 0.0)])
    off._watch_map_odom(stamp)
    off._watch_map_odom(stamp)
    assert off.counters.loop_closures == 0


def test_config_checks_thresholds():
    from segue.config import ConfigError

    with pytest.raises(ConfigError):
        smn.SemanticMapperNodeConfig(loop_closure_jump_m=0.0)
    with pytest.raises(ConfigError):
        smn.SemanticMapperNodeConfig(loop_closure_jump_rad=-1.0)
