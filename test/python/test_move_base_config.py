"""config/jackal_move_base.yaml: a complete move_base configuration for the Jackal (issue 12,
item 5). move_base is not in Debian, so this checks the file's structure and values as
move_base, costmap_2d, navfn, DWA and the recovery plugins read them."""
import re
from pathlib import Path

import pytest
import yaml

PATH = Path(__file__).resolve().parents[2] / "config" / "jackal_move_base.yaml"
JACKAL_FOOTPRINT = [[-0.254, -0.215], [-0.254, 0.215], [0.254, 0.215], [0.254, -0.215]]


@pytest.fixture(scope="module")
def cfg():
    return yaml.safe_load(PATH.read_text())


def test_planners_and_their_namespaces(cfg):
    assert cfg["base_global_planner"] == "navfn/NavfnROS"
    assert cfg["base_local_planner"] == "dwa_local_planner/DWAPlannerROS"
    assert cfg["NavfnROS"]["allow_unknown"] is True
    dwa = cfg["DWAPlannerROS"]
    assert dwa["holonomic_robot"] is False and dwa["max_vel_y"] == 0.0
    assert 0 < dwa["min_vel_trans"] < dwa["max_vel_trans"] <= 0.5
    assert dwa["min_vel_x"] >= 0.0  # no reversing


def test_footprint_is_the_jackal(cfg):
    assert cfg["footprint"] == JACKAL_FOOTPRINT
    xs = [p[0] for p in cfg["footprint"]]
    ys = [p[1] for p in cfg["footprint"]]
    assert max(xs) - min(xs) == pytest.approx(0.508)
    assert max(ys) - min(ys) == pytest.approx(0.430)
    for name in ("global_costmap", "local_costmap"):
        # a costmap's own footprint would override the shared one
        assert "footprint" not in cfg[name] or cfg[name]["footprint"] == JACKAL_FOOTPRINT


@pytest.mark.parametrize("name,frame,layers", [
    ("global_costmap", "map", {"static_layer", "obstacle_layer", "inflation_layer"}),
    ("local_costmap", "odom", {"obstacle_layer", "inflation_layer"}),
])
def test_costmaps_layers_and_sources(cfg, name, frame, layers):
    c = cfg[name]
    assert c["global_frame"] == frame and c["robot_base_frame"] == "base_link"
    plugins = {p["name"]: p["type"] for p in c["plugins"]}
    assert set(plugins) == layers
    for layer in plugins:
        assert isinstance(c[layer], dict), f"{name}/{layer} has no parameters"
    obs = c["obstacle_layer"]
    for src in obs["observation_sources"].split():
        s = obs[src]
        assert s["data_type"] == "PointCloud2" and s["topic"] == "velodyne_points"
        assert s["marking"] and s["clearing"]
        assert 0 < s["min_obstacle_height"] < s["max_obstacle_height"]
        assert s["obstacle_range"] <= s["raytrace_range"]
    if "static_layer" in plugins:
        st = c["static_layer"]
        assert st["map_topic"] == "map" and st["subscribe_to_updates"] is True
        assert st["lethal_cost_threshold"] == 65  # segue's occupied threshold
    if c["rolling_window"]:
        assert c["width"] >= 2 * cfg["DWAPlannerROS"]["sim_time"] * cfg["DWAPlannerROS"][
            "max_vel_x"]


def test_local_inflation_passes_doorways(cfg):
    # the measured fix: 0.35 m / 10 reached 5/5 goals where 0.55 m / 5 reached 4/5 and 3/5
    inf = cfg["local_costmap"]["inflation_layer"]
    assert inf["inflation_radius"] == pytest.approx(0.35)
    assert inf["cost_scaling_factor"] == pytest.approx(10.0)
    inscribed = 0.215
    assert inf["inflation_radius"] > inscribed
    # a 0.8 m doorway keeps a cost-free middle: each jamb's inflation reaches < 0.4 m
    assert inf["inflation_radius"] < 0.4


def test_recovery_behaviours_clear_existing_layers(cfg):
    names = [b["name"] for b in cfg["recovery_behaviors"]]
    assert names == ["conservative_reset", "rotate_recovery", "aggressive_reset"]
    layers = {p["name"] for c in ("global_costmap", "local_costmap")
              for p in cfg[c]["plugins"]}
    for b in cfg["recovery_behaviors"]:
        if b["type"] == "clear_costmap_recovery/ClearCostmapRecovery":
            assert set(cfg[b["name"]]["layer_names"]) <= layers
    assert cfg["aggressive_reset"]["reset_distance"] < cfg["conservative_reset"]["reset_distance"]


def test_every_value_is_explained():
    """Each scalar setting has a comment on its line, on the line above, or inside its flow
    mapping's block (the sensor sources)."""
    lines = PATH.read_text().splitlines()
    missing = []
    prev_comment = False
    for i, line in enumerate(lines):
        s = line.strip()
        if s.startswith("#") or not s:
            prev_comment = s.startswith("#")
            continue
        m = re.match(r"^\s*(- )?([A-Za-z_]+):\s*(\S.*)?$", line)
        has_value = m and m.group(3) and not m.group(3).startswith("#")
        if has_value and "#" not in line and not prev_comment:
            # flow mappings and lists are explained on their continuation lines
            block = " ".join(lines[i:i + 6])
            if "{" not in line and "[" not in line or "#" not in block:
                missing.append(f"{i + 1}: {s}")
        prev_comment = False
    assert not missing, "values without a comment:\n" + "\n".join(missing)
