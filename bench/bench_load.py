#!/usr/bin/python3
"""Load benchmark (issue 13): the whole ROS graph under sustained sensor load.

The simulator (10 Hz LiDAR, a 5-15 Hz camera), the mapping nodes (occupancy mapper and pose
scorer nodelets, the semantic mapper) and the explorer run for a stated simulated time (30 min by
default) on their own ROS master, bound to loopback. A monitor node beside them records:

* memory per node process: resident set (VmRSS) sampled over the run, its peak (VmHWM), and its
  growth over the second half of the run (after the exploration has built most of the map, a
  bounded node levels off). The nodelets run inside ``/segue_manager``: the rows named
  ``/occupancy_mapper`` and ``/pose_scorer`` are their ``nodelet load`` client processes;
* queues: no ROS API exposes a subscriber's queue depth, so the bench watches what a growing
  queue causes, the age of what comes out: the semantic mapper's lag (simulated time now minus
  the stamp of the frame its latest metrics describe) and the occupancy grid's lag (now minus
  the stamp of the latest ``map``). A growing queue makes the lag grow without bound; a bounded
  one keeps the second half's lag at the first half's;
* the semantic mapper's per-frame processing time (``last_processing_s`` of every
  ``~metrics`` message) as percentiles;
* the drop rate: frame sets dropped as "busy" (a newer set replaced a waiting one) over the sets
  received, and the failed sets.

    python3 bench/bench_load.py                                  # 30 min at 5, 10, 15 Hz camera
    python3 bench/bench_load.py --sim-duration-s 300 --camera-hz 5 --real-time-factor 3

(inside the workspace environment: ``source .build/ws/devel/setup.bash``; it starts masters, so
on a shared machine wrap it in ``flock /work/wt/ros.lock``). The shortened version with
assertions is the rostest ``test/ros/load.test``. ``--attached`` runs only the monitor, inside a
graph that is already running (what the rostest and the standalone runs use).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

LAUNCH = """<launch>
  <env name="ROS_IP" value="127.0.0.1"/>
  <param name="use_sim_time" value="true"/>
  <node pkg="segue" type="sim" name="sim" output="log" required="true">
    <rosparam command="load" file="$(find segue)/config/sim.yaml"/>
    <param name="world" value="{world}"/>
    <param name="max_real_time_factor" value="{rtf}"/>
    <param name="sim/lidar/rate_hz" value="{lidar_hz}"/>
    <param name="sim/camera/rate_hz" value="{camera_hz}"/>
  </node>
  <include file="$(find segue)/launch/mapping.launch">
    <arg name="projection_source" value="depth"/>
    <arg name="clear_max_z_m" value="0.45"/>
  </include>
  <node pkg="segue" type="explorer" name="explorer" output="log" required="true">
    <rosparam command="load" file="$(find segue)/config/explorer.yaml"/>
    <rosparam command="load" file="$(find segue)/config/view.yaml" ns="view"/>
    <param name="method" value="segue-us"/>
    <param name="output_dir" value=""/>
    <!-- done exploring, the robot stands; the sensors and the mappers keep running -->
    <param name="shutdown_when_done" value="false"/>
  </node>
</launch>
"""

MiB = 2.0 ** 20


# -------------------------------------------------------------------------------------------
# the monitor (a rospy node inside the graph)
# -------------------------------------------------------------------------------------------
def _proc_kib(pid: int, key: str) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return float(line.split()[1])
    except OSError:
        pass
    return float("nan")


def node_pids(skip: tuple[str, ...] = ()) -> dict[int, list[str]]:
    """PID -> the node names in that process (nodelets share their manager's), by asking every
    node's XML-RPC API for its PID."""
    import xmlrpc.client

    import rosgraph
    import rosnode

    out: dict[int, list[str]] = {}
    for name in rosnode.get_node_names():
        if name in skip:
            continue
        try:
            uri = rosnode.get_api_uri(rosgraph.Master("/load_monitor"), name, skip_cache=True)
            code, _, pid = xmlrpc.client.ServerProxy(uri).getPid("/load_monitor")
        except Exception:  # a node that went away meanwhile
            continue
        if code == 1:
            out.setdefault(int(pid), []).append(name)
    return out


class LoadMonitor:
    """Records memory, lags, processing times and counters until ``duration_s`` of sim time."""

    def __init__(self, sample_period_s: float = 2.0) -> None:
        import rospy
        from nav_msgs.msg import OccupancyGrid

        from segue.msg import MapMetrics

        self.sample_period_s = sample_period_s
        self.metrics: list[tuple[float, float, float, int, int, int, int]] = []
        self.map_lags: list[tuple[float, float]] = []
        self.rss: dict[int, list[tuple[float, float]]] = {}
        self.names: dict[int, list[str]] = {}
        self._lock = threading.Lock()
        rospy.Subscriber("semantic_mapper/metrics", MapMetrics, self._on_metrics, queue_size=200)
        rospy.Subscriber("map", OccupancyGrid, self._on_map, queue_size=5, buff_size=2 ** 24)

    def _on_metrics(self, m) -> None:
        import rospy

        now = rospy.get_time()
        with self._lock:
            self.metrics.append((now, now - m.header.stamp.to_sec(), m.last_processing_s,
                                 m.frames_received, m.frames_fused, m.frames_dropped,
                                 m.frames_failed))

    def _on_map(self, m) -> None:
        import rospy

        now = rospy.get_time()
        with self._lock:
            self.map_lags.append((now, now - m.header.stamp.to_sec()))

    def run(self, duration_s: float, wall_limit_s: float) -> dict:
        import rospy

        t0 = time.monotonic()
        last_pids = -1e9
        while not rospy.is_shutdown():
            sim = rospy.get_time()
            wall = time.monotonic() - t0
            if sim >= duration_s or wall > wall_limit_s:
                break
            if wall - last_pids > 30.0 or not self.names:  # nodes (re)appear while starting
                self.names = node_pids(skip=(rospy.get_name(),))
                last_pids = wall
            if sim > 0:
                for pid in self.names:
                    self.rss.setdefault(pid, []).append((sim, _proc_kib(pid, "VmRSS") / 1024))
            time.sleep(self.sample_period_s)
        return self.summary(duration_s, time.monotonic() - t0, rospy.get_time())

    def summary(self, duration_s: float, wall_s: float, sim_end_s: float) -> dict:
        with self._lock:
            metrics = np.array(self.metrics, dtype=np.float64).reshape(-1, 7)
            map_lags = np.array(self.map_lags, dtype=np.float64).reshape(-1, 2)
        half = 0.5 * sim_end_s
        out = {"sim_duration_s": sim_end_s, "wall_s": wall_s,
               "real_time_factor": sim_end_s / wall_s if wall_s > 0 else float("nan"),
               "reached_duration": bool(sim_end_s >= duration_s), "nodes": {}}
        for pid, samples in self.rss.items():
            s = np.array(samples).reshape(-1, 2)
            s = s[np.isfinite(s[:, 1])]
            if not len(s):
                continue
            first, second = s[s[:, 0] < half], s[s[:, 0] >= half]
            slope = float("nan")
            if len(second) >= 3 and np.ptp(second[:, 0]) > 0:
                slope = float(np.polyfit(second[:, 0], second[:, 1], 1)[0]) * 3600.0
            out["nodes"][" + ".join(sorted(self.names.get(pid, [str(pid)])))] = {
                "pid": pid,
                "rss_mib_at_half": float(first[-1, 1]) if len(first) else float("nan"),
                "rss_mib_end": float(s[-1, 1]),
                "peak_rss_mib": max(float(s[:, 1].max()), _proc_kib(pid, "VmHWM") / 1024),
                "growth_mib_second_half": float(second[-1, 1] - second[0, 1])
                if len(second) else float("nan"),
                "slope_mib_per_sim_hour_second_half": slope,
            }
        if len(metrics):
            received, fused, dropped, failed = (int(v) for v in metrics[-1, 3:7])
            proc = metrics[:, 2][np.isfinite(metrics[:, 2])]
            out["semantic_mapper"] = {
                "frames_received": received, "frames_fused": fused,
                "frames_dropped_busy": dropped, "frames_failed": failed,
                "drop_rate": dropped / received if received else float("nan"),
                "processing_ms": _percentiles(1e3 * proc),
                "lag_s_first_half": _percentiles(metrics[metrics[:, 0] < half, 1]),
                "lag_s_second_half": _percentiles(metrics[metrics[:, 0] >= half, 1]),
            }
        if len(map_lags):
            out["occupancy_map"] = {
                "maps": int(len(map_lags)),
                "lag_s_first_half": _percentiles(map_lags[map_lags[:, 0] < half, 1]),
                "lag_s_second_half": _percentiles(map_lags[map_lags[:, 0] >= half, 1]),
            }
        return out


def _percentiles(x: np.ndarray) -> dict:
    x = np.asarray(x, dtype=np.float64)
    if not len(x):
        return {"n": 0}
    p = np.percentile(x, [50, 90, 95, 99])
    return {"n": int(len(x)), "p50": float(p[0]), "p90": float(p[1]), "p95": float(p[2]),
            "p99": float(p[3]), "max": float(x.max())}


def check(summary: dict, max_growth_mib: float = 64.0, max_lag_growth_s: float = 2.0) -> list[str]:
    """What is wrong with a run: a node whose memory grew by more than ``max_growth_mib`` over
    the second half, a lag whose second-half p95 exceeds the first half's by more than
    ``max_lag_growth_s`` (a growing queue), no frames or maps at all."""
    problems = []
    if not summary.get("nodes"):
        problems.append("no node memory was sampled")
    for name, n in summary.get("nodes", {}).items():
        if n["growth_mib_second_half"] > max_growth_mib:
            problems.append(f"{name}: RSS grew {n['growth_mib_second_half']:.1f} MiB over the "
                            f"second half (limit {max_growth_mib})")
    for key in ("semantic_mapper", "occupancy_map"):
        part = summary.get(key)
        if part is None:
            problems.append(f"no {key} output was received")
            continue
        a, b = part["lag_s_first_half"], part["lag_s_second_half"]
        if a.get("n", 0) and b.get("n", 0) and b["p95"] > a["p95"] + max_lag_growth_s:
            problems.append(f"{key}: lag p95 grew from {a['p95']:.2f} s to {b['p95']:.2f} s "
                            f"(a queue grows)")
    return problems


def attached_main(args) -> int:
    import rosgraph
    import rospy

    # use_sim_time is read once, at init: wait for the launch to have set it
    master, deadline = rosgraph.Master("/load_monitor"), time.monotonic() + 300.0
    while time.monotonic() < deadline:
        try:
            if master.hasParam("/use_sim_time"):
                break
        except OSError:  # the master is not up yet
            pass
        time.sleep(0.5)
    rospy.init_node("load_monitor")
    while not rospy.is_shutdown() and rospy.get_time() <= 0:  # /clock starts with the sim
        time.sleep(0.2)
    summary = LoadMonitor(args.sample_period_s).run(args.sim_duration_s, args.wall_limit_s)
    text = json.dumps(summary, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
    else:
        print(text)
    return 0


# -------------------------------------------------------------------------------------------
# standalone: a master, the graph and the monitor per camera rate
# -------------------------------------------------------------------------------------------
def _free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def run_one(camera_hz: float, args, workdir: Path) -> dict:
    port = _free_port()
    env = dict(os.environ, ROS_IP="127.0.0.1", ROS_MASTER_URI=f"http://127.0.0.1:{port}",
               ROS_HOME=str(workdir / f"ros_home_{port}"))
    env.pop("ROS_HOSTNAME", None)
    launch = workdir / f"load_{camera_hz:g}hz.launch"
    launch.write_text(LAUNCH.format(world=args.world, rtf=args.real_time_factor,
                                    lidar_hz=args.lidar_hz, camera_hz=camera_hz))
    log = open(workdir / f"roslaunch_{camera_hz:g}hz.log", "w")
    graph = subprocess.Popen(["roslaunch", "-p", str(port), str(launch)], env=env, stdout=log,
                             stderr=subprocess.STDOUT, start_new_session=True)
    out = workdir / f"load_{camera_hz:g}hz.json"
    try:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--attached",
               "--sim-duration-s", str(args.sim_duration_s), "--wall-limit-s",
               str(args.wall_limit_s), "--sample-period-s", str(args.sample_period_s),
               "--json", str(out)]
        subprocess.run(cmd, env=env, check=True, timeout=args.wall_limit_s + 300)
    finally:
        os.killpg(graph.pid, signal.SIGINT)
        try:
            graph.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(graph.pid, signal.SIGKILL)
        log.close()
    summary = json.loads(out.read_text())
    summary["camera_hz"] = camera_hz
    summary["lidar_hz"] = args.lidar_hz
    return summary


def print_table(results: list[dict]) -> None:
    print("\n== load: per run (simulated time, achieved real-time factor)")
    print(f"{'camera':>7} {'sim s':>7} {'RTF':>5} {'received':>8} {'busy':>6} {'drop':>6} "
          f"{'failed':>6} {'proc p50/p95/p99 ms':>21} {'lag p95 1st/2nd s':>18} "
          f"{'map lag p95 s':>14}")
    for r in results:
        m = r.get("semantic_mapper", {})
        o = r.get("occupancy_map", {})
        pm = m.get("processing_ms", {})
        la, lb = m.get("lag_s_first_half", {}), m.get("lag_s_second_half", {})
        oa, ob = o.get("lag_s_first_half", {}), o.get("lag_s_second_half", {})
        print(f"{r['camera_hz']:>5g}Hz {r['sim_duration_s']:>7.0f} {r['real_time_factor']:>5.2f} "
              f"{m.get('frames_received', 0):>8} {m.get('frames_dropped_busy', 0):>6} "
              f"{100 * m.get('drop_rate', float('nan')):>5.1f}% {m.get('frames_failed', 0):>6} "
              f"{pm.get('p50', float('nan')):>6.0f}/{pm.get('p95', float('nan')):>5.0f}/"
              f"{pm.get('p99', float('nan')):>5.0f}     "
              f"{la.get('p95', float('nan')):>6.2f}/{lb.get('p95', float('nan')):<6.2f}    "
              f"{oa.get('p95', float('nan')):>5.2f}/{ob.get('p95', float('nan')):<5.2f}")
    print("\n== memory per node process (RSS MiB: at half time, at the end, peak; growth over "
          "the second half)")
    for r in results:
        print(f"-- camera {r['camera_hz']:g} Hz")
        for name, n in sorted(r["nodes"].items()):
            print(f"   {name[:60]:<60} {n['rss_mib_at_half']:>7.1f} {n['rss_mib_end']:>7.1f} "
                  f"{n['peak_rss_mib']:>7.1f}  {n['growth_mib_second_half']:>+6.1f}")
        problems = check(r)
        print("   check: " + ("ok" if not problems else "; ".join(problems)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim-duration-s", type=float, default=1800.0)
    ap.add_argument("--camera-hz", type=float, nargs="+", default=[5.0, 10.0, 15.0])
    ap.add_argument("--lidar-hz", type=float, default=10.0)
    ap.add_argument("--real-time-factor", type=float, default=1.0,
                    help="the simulator's cap (0: as fast as it can; the demo uses 3)")
    ap.add_argument("--world", default="embedded")
    ap.add_argument("--sample-period-s", type=float, default=2.0, help="wall s between samples")
    ap.add_argument("--wall-limit-s", type=float, default=4 * 3600.0)
    ap.add_argument("--json", default="", help="write the results here")
    ap.add_argument("--attached", action="store_true",
                    help="only the monitor, inside a running graph")
    args = ap.parse_args()
    if args.attached:
        return attached_main(args)
    results = []
    with tempfile.TemporaryDirectory(prefix="segue_load_") as tmp:
        for hz in args.camera_hz:
            print(f"== load: camera {hz:g} Hz, LiDAR {args.lidar_hz:g} Hz, "
                  f"{args.sim_duration_s:g} s of simulated time, real-time cap "
                  f"{args.real_time_factor:g}", flush=True)
            results.append(run_one(hz, args, Path(tmp)))
    print_table(results)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 1 if any(check(r) for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
