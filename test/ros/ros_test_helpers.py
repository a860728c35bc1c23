"""What the rostest scripts of this folder share: waiting, tf, synthetic LiDAR rooms, grids and
the replay of a recorded drive.

Not a test itself. The scripts import it from beside them (rostest runs a script with the
script's own folder first on ``sys.path``); the heavier pieces (the simulator) are imported only
by the functions that need them.
"""
import math
import os
import subprocess
import time

import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import TransformStamped

#: the scripted drive through the embedded apartment's living room that the replay tests record
#: ((duration [s], linear [m/s], angular [rad/s]) commands: 16 s in all)
REPLAY_DRIVE = [(8.0, 0.0, 0.8), (4.0, 0.4, 0.0), (4.0, 0.0, -0.8)]


# -- waiting --------------------------------------------------------------------------------------

def wait_until(cond, timeout_s, period_s=0.05):
    """The first truthy value of ``cond()`` within ``timeout_s`` of wall time, polled every
    ``period_s`` (stopping early at ROS shutdown); else the value of a last call."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not rospy.is_shutdown():
        value = cond()
        if value:
            return value
        time.sleep(period_s)
    return cond()


# -- tf -------------------------------------------------------------------------------------------

def tf_buffer(cache_s=30.0):
    """(tf2 buffer, its listener): keep both (the listener feeds the buffer while it lives)."""
    buffer = tf2_ros.Buffer(cache_time=rospy.Duration(cache_s))
    return buffer, tf2_ros.TransformListener(buffer)


def transform(parent, child, x, y, z, stamp=None):
    """TransformStamped ``parent -> child``: a translation [m], no rotation; ``stamp`` a
    rospy.Time (default: time 0, the message's own default)."""
    t = TransformStamped()
    if stamp is not None:
        t.header.stamp = stamp
    t.header.frame_id = parent
    t.child_frame_id = child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = x, y, z
    t.transform.rotation.w = 1.0
    return t


# -- synthetic LiDAR and grids --------------------------------------------------------------------

def box_room_points(room, robot_xy, sensor_z, azimuth_step_deg, height_m=2.5):
    """(N, 3) sensor-frame points where a VLP-16's rays (16 rings from -15 to 15 degrees, one
    every ``azimuth_step_deg`` of azimuth) from ``robot_xy`` at ``sensor_z`` above the floor meet
    the walls, floor and ceiling of the box room ``room`` = (x_min, x_max, y_min, y_max) [m] of
    height ``height_m``. The sensor frame is the map frame moved to the sensor (no rotation)."""
    el = np.deg2rad(np.linspace(-15.0, 15.0, 16))
    az = np.deg2rad(np.arange(0.0, 360.0, azimuth_step_deg))
    el, az = np.meshgrid(el, az)
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
    d = d.reshape(-1, 3)
    o = np.array([robot_xy[0], robot_xy[1], sensor_z])
    t = np.full(len(d), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, (lo, hi) in enumerate([room[:2], room[2:], (0.0, height_m)]):
            s = np.where(d[:, axis] > 0, (hi - o[axis]) / d[:, axis], (lo - o[axis]) / d[:, axis])
            t = np.minimum(t, np.where(np.isfinite(s) & (s > 0), s, np.inf))
    return d * t[:, None]


def value_at(grid, x, y):
    """The value of a nav_msgs/OccupancyGrid at map (x, y) [m], None off the grid."""
    info = grid.info
    cx = int(math.floor((x - info.origin.position.x) / info.resolution))
    cy = int(math.floor((y - info.origin.position.y) / info.resolution))
    if not (0 <= cx < info.width and 0 <= cy < info.height):
        return None
    return grid.data[cy * info.width + cx]


# -- replay ---------------------------------------------------------------------------------------

def replay_sim_config():
    """The simulator configuration the replay bags are recorded with: LiDAR azimuth steps of 0.4
    degrees and a 320x180 camera keep the 16 s drive's bag near 60 MB."""
    from segue.sim.sensors import CameraConfig, LidarConfig
    from segue.sim.simulator import SimConfig

    return SimConfig(lidar=LidarConfig(azimuth_resolution_deg=0.4),
                     camera=CameraConfig(width=320, height=180))


def replay(bag, out, *args, timeout_s):
    """``roslaunch segue replay.launch`` of ``bag`` writing its map into ``out`` (extra
    ``name:=value`` arguments after them); the tails of its output, for failure messages."""
    proc = subprocess.run(
        ["roslaunch", "--wait", "segue", "replay.launch", f"bag:={bag}", f"output_dir:={out}",
         *args], env=dict(os.environ), timeout=timeout_s, capture_output=True, text=True)
    return proc.stdout[-4000:] + proc.stderr[-4000:]
