#!/usr/bin/python3
"""rostest of rviz.test: rviz with rviz/segue.rviz under Xvfb while the sim explores.

For every display of the layout with a topic: some node publishes it, with the message type the
display reads (rviz/Map: nav_msgs/OccupancyGrid, rviz/MarkerArray: visualization_msgs/
MarkerArray, ...), and rviz subscribes to it when the display is enabled. The class map, the
goal's view mask and the candidate poses are enabled in the default layout and carry data
(rviz's subscription is what makes the semantic mapper and the explorer publish them). Then a
screenshot of the X display, which must show more than a blank window.
"""
import os
import shutil
import subprocess
import time
import unittest
from pathlib import Path

import rosgraph
import rospkg
import rospy
import rostest
import yaml
from nav_msgs.msg import OccupancyGrid
from visualization_msgs.msg import MarkerArray

#: the message type each rviz display class reads
DISPLAY_TYPES = {
    "rviz/Map": "nav_msgs/OccupancyGrid",
    "rviz/MarkerArray": "visualization_msgs/MarkerArray",
    "rviz/Marker": "visualization_msgs/Marker",
    "rviz/Path": "nav_msgs/Path",
    "rviz/PointCloud2": "sensor_msgs/PointCloud2",
    "rviz/Odometry": "nav_msgs/Odometry",
    "rviz/Image": "sensor_msgs/Image",
    "rviz/PoseArray": "geometry_msgs/PoseArray",
}
#: displays that must be on in the default layout (issue 12, item 6)
MUST_BE_ENABLED = ("/semantic_mapper/class_markers", "/explorer/goal_view_mask",
                   "/explorer/candidates")


def layout_displays(path):
    """(class, topic, enabled, name) of every display with a topic in an .rviz file."""
    doc = yaml.safe_load(Path(path).read_text())
    out = []

    def walk(displays):
        for d in displays:
            if d.get("Class") == "rviz/Group":
                walk(d.get("Displays", []))
                continue
            topic = d.get("Topic") or d.get("Marker Topic")
            if topic:
                out.append((d["Class"], topic, bool(d.get("Enabled")), d.get("Name", "")))

    walk(doc["Visualization Manager"]["Displays"])
    return out


def start_xvfb():
    """Xvfb on the first free display from :90; returns (process, ':N')."""
    for n in range(90, 200):
        if os.path.exists(f"/tmp/.X{n}-lock") or os.path.exists(f"/tmp/.X11-unix/X{n}"):
            continue
        proc = subprocess.Popen(["Xvfb", f":{n}", "-screen", "0", "1500x900x24", "+extension",
                                 "GLX", "-nolisten", "tcp"], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and proc.poll() is None:
            if os.path.exists(f"/tmp/.X11-unix/X{n}"):
                return proc, f":{n}"
            time.sleep(0.1)
        proc.kill()
    raise RuntimeError("Xvfb did not start on any display :90..:199")


class RvizUnderXvfb(unittest.TestCase):
    def test_rviz_layout_and_screenshot(self):
        rospy.init_node("rviz_test")
        layout = Path(rospkg.RosPack().get_path("segue")) / "rviz" / "segue.rviz"
        displays = layout_displays(layout)
        self.assertGreater(len(displays), 5)
        for cls, _, _, name in displays:
            self.assertIn(cls, DISPLAY_TYPES, f"display {name!r}: unknown class {cls}")
        enabled = {t for _, t, e, _ in displays if e}
        for t in MUST_BE_ENABLED:
            self.assertIn(t, enabled, f"{t} is not shown in the default layout")

        self.assertTrue(shutil.which("rviz") and shutil.which("Xvfb"),
                        "rviz and xvfb must be installed (scripts/setup_deps.sh)")
        xvfb, display = start_xvfb()
        env = dict(os.environ, DISPLAY=display, LIBGL_ALWAYS_SOFTWARE="1")
        rviz = subprocess.Popen(["rviz", "-d", str(layout), "__name:=rviz"], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            self._check(displays, display, rviz)
        finally:
            rviz.terminate()
            try:
                rviz.wait(10.0)
            except subprocess.TimeoutExpired:
                rviz.kill()
            xvfb.terminate()
            xvfb.wait(10.0)

    def _check(self, displays, display, rviz):
        master = rosgraph.Master("/rviz_test")

        def state():
            pubs, subs, _ = master.getSystemState()
            return dict(pubs), dict(subs), dict(master.getTopicTypes())

        def wait_for(cond, timeout_s):
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline and not rospy.is_shutdown():
                if cond():
                    return True
                self.assertIsNone(rviz.poll(), "rviz exited")
                time.sleep(0.5)
            return cond()

        enabled = [t for _, t, e, _ in displays if e]
        self.assertTrue(wait_for(lambda: all("/rviz" in state()[1].get(t, []) for t in enabled),
                                 90.0), f"rviz does not subscribe to all of {enabled}")
        # the sim's move_base publishes its plan with the first goal; everything else at start
        self.assertTrue(wait_for(lambda: all(state()[0].get(t) for _, t, _, _ in displays),
                                 120.0),
                        "unpublished: " + str([t for _, t, _, _ in displays
                                               if not state()[0].get(t)]))
        _, _, types = state()
        for cls, topic, _, name in displays:
            self.assertEqual(types.get(topic), DISPLAY_TYPES[cls], f"display {name!r} ({topic})")

        # what the default layout must show carries data
        classes = rospy.wait_for_message("/semantic_mapper/class_markers", MarkerArray, 60.0)
        self.assertTrue(any(len(m.points) > 50 for m in classes.markers))
        rospy.wait_for_message("/explorer/candidates", MarkerArray, 60.0)
        mask = rospy.wait_for_message("/explorer/goal_view_mask", OccupancyGrid, 60.0)
        self.assertTrue(any(v == 100 for v in mask.data))
        time.sleep(3.0)  # let rviz draw the latest messages

        from PIL import ImageGrab, ImageStat

        img = ImageGrab.grab(xdisplay=display)
        out = Path(os.environ.get("ROS_HOME", str(Path.home() / ".ros"))) / "segue_rviz_test"
        out.mkdir(parents=True, exist_ok=True)
        img.save(out / "segue_rviz.png")
        extra = os.environ.get("SEGUE_SCREENSHOT_DIR")
        if extra:
            small = img.convert("RGB")
            small.thumbnail((960, 960))
            small.quantize(colors=128).save(Path(extra) / "rviz_segue.png", optimize=True)
        colours = img.convert("RGB").getcolors(maxcolors=1 << 20) or []
        self.assertGreater(len(colours), 50, "the screenshot is (nearly) blank")
        self.assertGreater(max(ImageStat.Stat(img.convert("L")).stddev), 10.0)
        print(f"rviz: screenshot {out / 'segue_rviz.png'} ({img.size[0]}x{img.size[1]}, "
              f"{len(colours)} colours)", flush=True)


if __name__ == "__main__":
    rostest.rosrun("segue", "rviz_under_xvfb", RvizUnderXvfb)
