"""Faults of the semantic mapper node (issue 13), on the node class with fakes (no master).

* the worker thread survives an exception outside the frame's own try (``_log_stats`` ->
  ``metrics()``), counts it and keeps fusing;
* periodic checkpoints keep coming after the clock jumps back (bag loops);
* a mapper restarted in the same launch resumes from its checkpoint, one from another launch
  starts empty, a broken checkpoint is skipped;
* the map-level convergence-checkpoint state survives save and load;
* shutdown (SIGINT and SIGTERM alike run rospy's hooks) writes the checkpoint and the map.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest
from ros_fakes import install

from segue.grid import GridGeometry, OccupancyGrid
from segue.transforms import make_T, rot_z

pytest.importorskip("segue.msg", reason="needs the built messages (source devel/setup.bash)")

from segue.mapping import SemanticMap  # noqa: E402
from segue.mapping.io import load_semantic_map, save_semantic_map  # noqa: E402
from segue.ros import semantic_mapper_node as smn  # noqa: E402

GEOMETRY = GridGeometry(40, 30, 0.05, -1.0, -0.5)


@pytest.fixture
def ros(monkeypatch, tmp_path):
    monkeypatch.setenv("ROS_HOME", str(tmp_path))
    return install(monkeypatch)


@pytest.fixture(scope="module")
def extractor():
    return smn.build_extractor(smn.SemanticMapperNodeConfig())


def fused_map(head, rng, n=200) -> SemanticMap:
    smap = SemanticMap(GEOMETRY, head)
    x0, x1, y0, y1 = GEOMETRY.extent_m
    pts = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), np.zeros(n)])
    smap.integrate(pts, rng.normal(size=(n, head.feature_dim)).astype(np.float32))
    return smap


def make_node(extractor, run_id="run-1", **params) -> smn.SemanticMapperNode:
    node = smn.SemanticMapperNode(smn.SemanticMapperNodeConfig(**params), extractor=extractor,
                                  run_id=run_id)
    return node


def wait_checkpoint(node) -> None:
    with node._checkpoint_busy:  # the writer thread releases it when done
        pass


def test_worker_survives_an_exception_outside_the_frame_and_counts_it(ros, extractor, rng,
                                                                     monkeypatch):
    node = make_node(extractor, stats_period_s=1e-6)
    node.smap = fused_map(extractor.head, rng)
    node.occupancy = OccupancyGrid(np.zeros(GEOMETRY.shape, np.int8), GEOMETRY)
    processed = []
    node.process = lambda msgs: processed.append(msgs) or True

    def broken_summary(*a, **k):  # e.g. a map off the first map's lattice
        raise ValueError("grid origin is not a whole number of cells")

    monkeypatch.setattr(smn.map_metrics, "summary", broken_summary)
    try:
        for k in range(3):
            node._last_stats = -np.inf
            node._on_set(k)
            deadline = time.monotonic() + 5.0
            while len(processed) <= k and time.monotonic() < deadline:
                time.sleep(0.01)
        time.sleep(0.05)
        assert processed == [(0,), (1,), (2,)]
        assert node._worker.is_alive()
        assert node.counters.failed_by.get("error: ValueError", 0) >= 2
    finally:
        node.shutdown()
        node._worker.join(2.0)


def test_work_once_counts_a_failing_frame_and_still_logs(ros, extractor, rng):
    node = make_node(extractor)
    node.shutdown()

    def bad(msgs):
        raise KeyError("image")

    node.process = bad
    node.work_once(("junk",))
    node.work_once(("junk",))
    assert node.counters.failed_by == {"error: KeyError": 2}


def test_checkpoints_keep_coming_after_the_clock_jumps_back(ros, extractor, rng, tmp_path):
    node = make_node(extractor, checkpoint_period_s=20.0, checkpoint_dir=str(tmp_path / "ck"))
    node.shutdown()
    node.smap = fused_map(extractor.head, rng)
    # a 60 s bag played in a loop five times (5 min), one frame per second
    for _loop in range(5):
        for t in range(60):
            node._checkpoint(float(t))
            wait_checkpoint(node)
    # 2 per loop (at 20 s and 40 s; each loop's start restarts the period)
    assert node.checkpoints_written >= 10
    meta = json.loads((tmp_path / "ck" / smn.CHECKPOINT_META).read_text())
    assert meta["run_id"] == "run-1" and meta["stamp_s"] == 40.0
    assert not (tmp_path / "ck.partial").exists()


def test_restarted_mapper_resumes_from_its_checkpoint(ros, extractor, rng, tmp_path):
    ck = str(tmp_path / "ck")
    first = make_node(extractor, checkpoint_period_s=20.0, checkpoint_dir=ck)
    first.shutdown()
    first.smap = fused_map(extractor.head, rng)
    assert first._safe_save(ck, 42.0)
    again = make_node(extractor, checkpoint_period_s=20.0, checkpoint_dir=ck)
    again.shutdown()
    assert again.resumed_from is not None
    assert again.smap.num_observed_cells == first.smap.num_observed_cells
    a, b = first.smap.cell_arrays(), again.smap.cell_arrays()
    for key in ("gx", "gy", "weight", "classes"):
        np.testing.assert_array_equal(a[key], b[key])
    other = make_node(extractor, run_id="run-2", checkpoint_period_s=20.0, checkpoint_dir=ck)
    other.shutdown()
    assert other.smap is None and other.resumed_from is None
    always = make_node(extractor, run_id="run-2", checkpoint_dir=ck, resume_checkpoint="always")
    always.shutdown()
    assert always.smap.num_observed_cells == first.smap.num_observed_cells
    (tmp_path / "ck" / smn.CHECKPOINT_META).write_text("[1, 2")  # broken: start empty
    broken = make_node(extractor, checkpoint_dir=ck)
    broken.shutdown()
    assert broken.smap is None


def test_convergence_checkpoint_state_is_saved(extractor, rng, tmp_path):
    smap = fused_map(extractor.head, rng)
    smap.observe_viewpoint(make_T(rot_z(0.0), [0.0, 0.0, 0.3]))
    assert smap.observe_viewpoint(make_T(rot_z(0.0), [1.5, 0.0, 0.3])) is not None
    save_semantic_map(smap, tmp_path / "m")
    loaded = load_semantic_map(tmp_path / "m", extractor.head)
    assert loaded.num_checkpoints == 1
    np.testing.assert_allclose(loaded._checkpoint_pose, smap._checkpoint_pose)
    # the next convergence checkpoint comes where it would have without the restart
    T = make_T(rot_z(0.0), [2.6, 0.0, 0.3])
    assert loaded.observe_viewpoint(T) is not None
    assert smap.observe_viewpoint(T) is not None


def test_shutdown_writes_the_checkpoint_and_the_map(ros, extractor, rng, tmp_path):
    node = make_node(extractor, checkpoint_period_s=20.0, checkpoint_dir=str(tmp_path / "ck"),
                     save_on_shutdown=str(tmp_path / "final"))
    assert node._save_at_shutdown in ros.shutdown_hooks
    node.smap = fused_map(extractor.head, rng)
    node._save_at_shutdown()
    assert not node._worker.is_alive()
    for d in ("ck", "final"):
        assert (tmp_path / d / "semantic_map.npz").is_file(), d
    assert (tmp_path / "ck" / smn.CHECKPOINT_META).is_file()


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_rospy_runs_the_shutdown_hooks_on_sigint_and_sigterm(sig, tmp_path):
    """What the nodes rely on: rospy's own handlers (installed by init_node) run the hooks for
    both signals that roslaunch sends (SIGINT, then SIGTERM after its timeout)."""
    marker = tmp_path / "hook_ran"
    code = f"""
import os, signal, time
import rospy, rospy.core
rospy.core.register_signals()  # what rospy.init_node installs
rospy.on_shutdown(lambda: open({str(marker)!r}, "w").write("ok"))
try:
    os.kill(os.getpid(), signal.{sig})
    time.sleep(1.0)
except KeyboardInterrupt:
    pass
print("shutdown:", rospy.is_shutdown())
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=30)
    assert marker.read_text() == "ok", out.stderr
    assert "shutdown: True" in out.stdout
