"""docs/ros_api.md lists every node parameter, and rviz/segue.rviz shows only documented topics.

The rospy nodes' parameters come from their Config dataclasses (segue.ros.api_doc flattens them),
the C++ shells' from the names their loadParams reads; a parameter added without documentation,
or an rviz display of a topic nobody publishes, fails here.
"""
import re
from pathlib import Path

import pytest
import yaml

from segue.ros.api_doc import node_configs, rows, unit_of

REPO = Path(__file__).resolve().parents[2]
DOC = (REPO / "docs" / "ros_api.md").read_text()


@pytest.mark.parametrize("node", sorted(node_configs()))
def test_every_rospy_parameter_is_documented(node):
    names = [r[0] for r in rows(node_configs()[node])]
    assert len(names) > 10
    missing = [n for n in names if f"`{n}`" not in DOC]
    assert not missing, f"{node}: undocumented parameters {missing}"


@pytest.mark.parametrize("source", ["occupancy_mapper_ros.cpp", "pose_scorer_ros.cpp"])
def test_every_cpp_parameter_is_documented(source):
    text = (REPO / "src" / "ros" / "lib" / source).read_text()
    names = re.findall(r'r\.get\("(\w+)"', text)
    assert len(names) >= 7
    missing = [n for n in names if f"`{n}`" not in DOC]
    assert not missing, f"{source}: undocumented parameters {missing}"


def test_rviz_topics_are_documented():
    cfg = yaml.safe_load((REPO / "rviz" / "segue.rviz").read_text())
    topics = [d.get("Topic") or d.get("Marker Topic")
              for d in cfg["Visualization Manager"]["Displays"]]
    topics = [t for t in topics if t]
    assert len(topics) >= 8
    for t in topics:
        name = t.lstrip("/")
        short = name.split("/", 1)[1] if name.split("/")[0] in ("explorer", "semantic_mapper") \
            else name
        assert f"`{name}`" in DOC or f"`~{short}`" in DOC or f"`{short}`" in DOC, t


def test_units_from_names():
    assert unit_of("max_range_m") == "m" and unit_of("step_s") == "s"
    assert unit_of("max_angular_radps") == "rad/s" and unit_of("rate_hz") == "Hz"
    assert unit_of("hfov_deg") == "deg" and unit_of("seed") == ""


def test_readme_lists_every_node_parameter():
    """The README's parameter section is docs/ros_api.md's tables (regenerate with
    ``python3 -m segue.ros.api_doc --readme``), one block per node."""
    from segue.ros.api_doc import readme_parameter_block

    readme = (REPO / "README.md").read_text()
    block = readme_parameter_block(DOC)
    assert block in readme, "README parameters are stale: python3 -m segue.ros.api_doc --readme"
    for node in ("occupancy_mapper", "pose_scorer", "sim", "semantic_mapper", "explorer"):
        assert f"<code>{node}</code>" in block
    for name in [r[0] for r in rows(node_configs()["explorer"])]:
        assert f"`{name}`" in block
