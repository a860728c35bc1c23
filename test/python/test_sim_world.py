"""World import: geometry types, pose composition, URIs, blemishes, class table."""
import textwrap

import numpy as np
import pytest

from segue.config import ConfigError
from segue.sim import meshes
from segue.sim.classes import ClassTable, ade20k_classes, class_index, default_table
from segue.sim.world import WorldError, load_world, slice_triangles_reference

WORLD_HEAD = '<?xml version="1.0"?>\n<sdf version="1.6"><world name="w">\n'
WORLD_TAIL = "\n</world></sdf>\n"


def write_world(tmp_path, body, name="t.world", head=WORLD_HEAD):
    p = tmp_path / name
    p.write_text(head + textwrap.dedent(body) + WORLD_TAIL)
    return p


def model(name, geom, pose="0 0 0 0 0 0", link_pose="0 0 0 0 0 0", col_pose="0 0 0 0 0 0"):
    return f"""
    <model name="{name}"><static>1</static><pose>{pose}</pose>
      <link name="link"><pose>{link_pose}</pose>
        <collision name="collision"><pose>{col_pose}</pose><geometry>{geom}</geometry></collision>
        <visual name="v"><geometry><box><size>9 9 9</size></box></geometry></visual>
      </link>
    </model>"""


def bounds(w):
    lo, hi = w.bounds()
    return np.round(lo, 4), np.round(hi, 4)


def test_box_cylinder_sphere_plane_sizes(tmp_path):
    for geom, lo, hi in [
        ("<box><size>1 2 3</size></box>", (-0.5, -1, -1.5), (0.5, 1, 1.5)),
        ("<cylinder><radius>0.5</radius><length>2</length></cylinder>", (-0.5, -0.5, -1),
         (0.5, 0.5, 1)),
        ("<sphere><radius>0.3</radius></sphere>", (-0.3, -0.3, -0.3), (0.3, 0.3, 0.3)),
        ("<plane><normal>0 0 1</normal><size>4 6</size></plane>", (-2, -3, 0), (2, 3, 0)),
    ]:
        w = load_world(write_world(tmp_path, model("box_m", geom)), model_paths=[])
        got_lo, got_hi = bounds(w)
        np.testing.assert_allclose(got_lo, lo, atol=0.02)
        np.testing.assert_allclose(got_hi, hi, atol=0.02)
        assert w.report.num_warnings == 0
    # visuals are ignored: only the collision geometry is imported
    assert w.num_triangles == 2


def test_model_link_collision_poses_compose(tmp_path):
    # model at x=1 rotated 90 deg about z; link at +1 along the model's x (-> world +y);
    # collision lifted by 0.5
    geom = "<box><size>0.2 0.2 0.2</size></box>"
    w = load_world(write_world(tmp_path, model("box_m", geom, pose="1 0 0 0 0 1.5707963267948966",
                                               link_pose="1 0 0 0 0 0", col_pose="0 0 0.5 0 0 0")),
                   model_paths=[])
    centre = w.vertices.mean(axis=0)
    np.testing.assert_allclose(centre, (1.0, 1.0, 0.5), atol=1e-5)


def test_include_with_pose_and_name_override_and_uri_styles(tmp_path):
    models = tmp_path / "models"
    for name in ("chair_a", "chair_b", "chair_c"):
        d = models / name
        (d / "meshes").mkdir(parents=True)
        (d / "model.config").write_text(
            f"<model><name>{name}</name><sdf version='1.6'>model.sdf</sdf></model>")
    # three mesh URI styles, one per model
    uris = {"chair_a": "model://chair_a/meshes/m.obj", "chair_b": "model:///chair_b/meshes/m.obj",
            "chair_c": "file://models/chair_c/meshes/m.obj"}
    for name, uri in uris.items():
        (models / name / "meshes" / "m.obj").write_text(
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
        (models / name / "model.sdf").write_text(f"""<?xml version="1.0"?>
<sdf version="1.6"><model name="{name}"><pose>5 5 5 0 0 0</pose><link name="link">
<collision name="c"><geometry><mesh><uri>{uri}</uri><scale>2 2 2</scale></mesh></geometry>
</collision></link></model></sdf>""")
    body = """
    <include><uri>model://chair_a</uri><pose>10 0 0 0 0 0</pose><name>A</name></include>
    <include><uri>model://chair_b</uri></include>
    <model name="wrapper"><pose>0 20 0 0 0 0</pose>
      <include><uri>model://chair_c</uri></include>
    </model>"""
    w = load_world(write_world(tmp_path, body), model_paths=[models])
    assert w.report.num_warnings == 0, w.report.messages
    assert w.num_triangles == 6  # three quads, two triangles each
    per_model = {w.models[i].name: w.vertices[w.triangles[w.tri_model == i]].reshape(-1, 3)
                 for i in np.unique(w.tri_model)}
    # include <pose> overrides the model's own pose; OBJ quad scaled by 2
    np.testing.assert_allclose(per_model["A"].min(axis=0), (10, 0, 0), atol=1e-6)
    np.testing.assert_allclose(per_model["A"].max(axis=0), (12, 2, 0), atol=1e-6)
    # without an override the model's own pose applies
    np.testing.assert_allclose(per_model["chair_b"].min(axis=0), (5, 5, 5), atol=1e-6)
    # nested include: parent pose composed with the included model's own pose
    np.testing.assert_allclose(per_model["wrapper::chair_c"].min(axis=0), (5, 25, 5), atol=1e-6)


def test_blemishes_leading_blank_lines_stray_text_missing_mesh_odd_uri(tmp_path):
    body = (model("good", "<box><size>1 1 1</size></box>") + "`  stray text\n"
            + model("missing", "<mesh><uri>model://nowhere/meshes/x.dae</uri></mesh>")
            + model("odd", "<mesh><uri>http://example.invalid/x.dae</uri></mesh>")
            + model("weird", "<heightmap><uri>x.png</uri></heightmap>")
            + '<include><uri>model://no_such_model</uri></include>')
    p = write_world(tmp_path, body, head="\n\n   " + WORLD_HEAD)
    w = load_world(p, model_paths=[tmp_path])
    assert w.num_triangles == 12  # the good box survives
    counts = w.report.counts
    assert counts["xml_leading_whitespace"] == 1
    assert counts["missing_mesh"] == 2
    assert counts["unsupported_geometry"] == 1
    assert counts["unresolved_uri"] == 1


def test_broken_xml_is_recovered_and_unreadable_world_raises(tmp_path):
    body = model("good", "<box><size>1 1 1</size></box>") + "<oops>"  # unclosed element
    w = load_world(write_world(tmp_path, body), model_paths=[])
    assert w.num_triangles == 12
    assert w.report.counts["xml_recovered"] == 1
    with pytest.raises(WorldError):
        load_world(tmp_path / "does_not_exist.world")


def _dae(unit=0.01, up="Z_UP", prim="polylist"):
    # a unit-square quad (100 x 100 units) under a node translated by (100, 0, 0) units
    if prim == "polylist":
        prim_xml = ('<polylist count="1"><input semantic="VERTEX" source="#v" offset="0"/>'
                    '<vcount>4</vcount><p>0 1 2 3</p></polylist>')
    else:
        prim_xml = ('<triangles count="2"><input semantic="VERTEX" source="#v" offset="0"/>'
                    '<p>0 1 2 0 2 3</p></triangles>')
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
<asset><unit meter="{unit}" name="u"/><up_axis>{up}</up_axis></asset>
<library_geometries><geometry id="g" name="g"><mesh>
<source id="p"><float_array id="pa" count="12">0 0 0 100 0 0 100 100 0 0 100 0</float_array>
<technique_common><accessor source="#pa" count="4" stride="3"><param name="X" type="float"/>
<param name="Y" type="float"/><param name="Z" type="float"/></accessor></technique_common>
</source>
<vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
{prim_xml}
</mesh></geometry></library_geometries>
<library_visual_scenes><visual_scene id="s"><node id="n" name="n">
<translate>100 0 0</translate><instance_geometry url="#g"/></node></visual_scene>
</library_visual_scenes><scene><instance_visual_scene url="#s"/></scene></COLLADA>"""


def test_collada_units_node_transforms_polylists_and_up_axis_ignored(tmp_path):
    results = []
    for up, prim in (("Z_UP", "polylist"), ("Y_UP", "triangles")):
        p = tmp_path / f"q_{up}.dae"
        p.write_text(_dae(0.01, up, prim))
        m = meshes.load_mesh(p)
        assert m.num_triangles == 2
        results.append(m.bounds())
    for lo, hi in results:  # centimetres -> metres, node translation applied, no axis swap
        np.testing.assert_allclose(lo, (1, 0, 0), atol=1e-9)
        np.testing.assert_allclose(hi, (2, 1, 0), atol=1e-9)


def test_stl_binary_and_ascii_and_bad_files(tmp_path):
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    rec = np.zeros(1, dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"][0] = tri
    (tmp_path / "b.stl").write_bytes(b"\0" * 80 + np.uint32(1).tobytes() + rec.tobytes())
    (tmp_path / "a.stl").write_text("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
                                    "vertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid x\n")
    for name in ("a.stl", "b.stl"):
        m = meshes.load_mesh(tmp_path / name)
        np.testing.assert_allclose(m.triangle_vertices()[0], tri)
    (tmp_path / "bad.stl").write_text("not a mesh")
    with pytest.raises(meshes.MeshError):
        meshes.load_mesh(tmp_path / "bad.stl")
    with pytest.raises(meshes.MeshError):
        meshes.load_mesh(tmp_path / "none.dae")


def test_clean_drops_broken_and_far_triangles():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 0], [1e6, 0, 0], [5, 5, 5]], float)
    t = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4], [0, 0, 1], [0, 1, 9]])
    m, stats = meshes.clean(meshes.Mesh(v, t))
    assert m.num_triangles == 1
    assert (stats.nonfinite, stats.far, stats.degenerate, stats.out_of_range) == (1, 1, 1, 1)
    assert len(m.vertices) == 3  # the stray vertex (5, 5, 5) is gone


def test_class_table_rules_order_links_first_and_default(tmp_path):
    t = default_table()
    assert t.lookup(["collision", "link", "aws_robomaker_residential_DeskPortraitA_01"]
                    ).class_name == "painting"
    assert t.lookup(["c", "link", "aws_robomaker_residential_TVCabinet_01"]).class_name == \
        "cabinet"
    assert t.lookup(["c", "link", "TV_01_001"]).class_name == "television receiver"
    assert t.lookup(["c", "link", "aws_robomaker_residential_CoffeeTable_01"]).class_name == \
        "coffee table"
    # the link name is more specific than the model name
    assert t.lookup(["c", "fridge_door_handle", "kitchen"]).class_name == "door"
    floor = t.lookup(["c", "l", "aws_robomaker_retail_RetailShopFloor_01"])
    assert floor.class_name == "floor" and not floor.obstacle
    unknown = t.lookup(["c", "l", "zzz_mystery"])
    assert unknown.is_default and unknown.class_name == "box"
    assert t.with_default("wall").lookup(["zzz"]).class_index == class_index("wall") == 0
    # a world loaded with another default class uses it (and counts the fallback)
    w = load_world(write_world(tmp_path, model("zzz_mystery", "<box><size>1 1 1</size></box>")),
                   model_paths=[], default_class="person")
    assert set(w.tri_class) == {class_index("person")}
    assert w.report.counts["default_class"] == 1
    assert len(ade20k_classes()) == 150
    with pytest.raises(ConfigError, match="unknown ADE20K class"):
        class_index("spaceship")


def test_class_table_file_errors(tmp_path):
    bad = tmp_path / "t.yaml"
    bad.write_text("rules:\n  - {match: 'x', class: nope}\n")
    with pytest.raises(ConfigError):
        ClassTable.load(bad)
    bad.write_text("rules:\n  - {match: '(', class: wall}\n")
    with pytest.raises(ConfigError, match="bad regex"):
        ClassTable.load(bad)


def test_slice_matches_python_reference_and_skips_floor_like(tmp_path, rng):
    body = "".join(
        model(f"box_{i}", f"<box><size>{s[0]:.3f} {s[1]:.3f} {s[2]:.3f}</size></box>",
              pose=f"{p[0]:.3f} {p[1]:.3f} {p[2]:.3f} 0.1 0.2 {p[3]:.3f}")
        for i, (s, p) in enumerate(zip(rng.uniform(0.1, 1.5, (12, 3)),
                                       np.c_[rng.uniform(-3, 3, (12, 2)),
                                             rng.uniform(0.0, 0.6, 12),
                                             rng.uniform(-3, 3, 12)])))
    body += model("floor", "<box><size>10 10 0.1</size></box>", pose="0 0 0.2 0 0 0")
    w = load_world(write_world(tmp_path, body), model_paths=[])
    grid = w.slice_occupancy(0.05, 0.4, 0.05)
    ref = slice_triangles_reference(w.triangle_vertices(w.tri_obstacle), 0.05, 0.4, grid.geometry)
    fast = grid.occupied_mask()
    assert ref.sum() > 100
    # the exact C++ slice contains the sampled reference (up to cells on a boundary)
    assert (ref & ~fast).sum() <= 0.01 * ref.sum()
    assert (fast & ~ref).sum() <= 0.05 * fast.sum()
    # the floor slab at 0.2 m crosses the band but is not an obstacle
    assert fast.mean() < 0.5
    everything = w.slice_occupancy(0.05, 0.4, 0.05, geometry=grid.geometry, obstacles_only=False)
    assert everything.occupied_mask().mean() > 0.9


def test_broken_mesh_files_and_self_including_models_are_warnings(tmp_path):
    models = tmp_path / "models"
    d = models / "loop_chair"
    d.mkdir(parents=True)
    (d / "model.sdf").write_text("""<sdf version="1.6"><model name="loop_chair">
<include><uri>model://loop_chair</uri></include>
<link name="link"><collision name="c"><geometry><box><size>1 1 1</size></box></geometry>
</collision></link></model></sdf>""")
    (tmp_path / "bad.obj").write_text("v 0 0 0\nf a b c\n")
    (tmp_path / "bad.dae").write_text("<COLLADA><library_geometries><geometry id='g'><mesh>"
                                      "<triangles count='1'><p>0 1 2</p></triangles>")
    (tmp_path / "idx.obj").write_text("v 0 0 0\nv 1 0 0\nf 1 2 7\n")
    body = ('<include><uri>model://loop_chair</uri></include>'
            + model("box_obj", "<mesh><uri>bad.obj</uri></mesh>")
            + model("box_dae", "<mesh><uri>bad.dae</uri></mesh>")
            + model("box_idx", "<mesh><uri>idx.obj</uri></mesh>"))
    w = load_world(write_world(tmp_path, body), model_paths=[models])
    assert w.report.counts["bad_mesh"] == 3
    assert w.report.counts["nesting_too_deep"] >= 1
    assert w.num_triangles == 12 * (16 + 1)  # one box per nesting level that was read


# -- issue 13: bad worlds raise WorldError; geometry, not the name, decides floor vs wall --------

def test_an_empty_world_file_is_a_world_error(tmp_path):
    for text in ("", "\n\n  \t\n", "\ufeff"):
        p = tmp_path / "empty.world"
        p.write_text(text)
        with pytest.raises(WorldError, match="empty"):
            load_world(p, model_paths=[])
    p.write_bytes(b"\x00\x01\x02 not xml at all <<<")
    with pytest.raises(WorldError):
        load_world(p, model_paths=[])


def test_obstacles_far_apart_raise_world_error_with_the_extent(tmp_path):
    import time

    from segue.sim.robot import CollisionModel, RobotConfig

    box = "<box><size>1 1 1</size></box>"
    body = model("near_box", box, pose="0 0 0.5 0 0 0") + model("far_box", box,
                                                                 pose="850 850 0.5 0 0 0")
    w = load_world(write_world(tmp_path, body), model_paths=[])
    t0 = time.perf_counter()
    with pytest.raises(WorldError, match=r"span 8\d\d\.\d m x 8\d\d\.\d m") as err:
        CollisionModel(w, RobotConfig())
    assert time.perf_counter() - t0 < 5.0  # refused before anything is allocated
    assert "near_box" in str(err.value) and "far_box" in str(err.value)
    # near each other, the same models make a small collision grid
    body = model("near_box", box, pose="0 0 0.5 0 0 0") + model("far_box", box,
                                                                 pose="8 8 0.5 0 0 0")
    cm = CollisionModel(load_world(write_world(tmp_path, body), model_paths=[]), RobotConfig())
    assert cm.collides(8.7, 8.0, 0.0) and not cm.collides(4.0, 4.0, 0.0)


def test_a_storey_named_floor_whose_geometry_stands_up_is_a_wall(tmp_path):
    """AWS names a storey's walls ``..._floor_01_walls``: the `floor` rule matches first, but
    3 m high vertical faces are walls, obstacles to the robot and labelled wall."""
    from segue.sim.robot import CollisionModel, RobotConfig

    wall_idx, floor_idx = class_index("wall"), class_index("floor")
    walls = model("aws_robomaker_residential_House_floor_01_walls",
                  "<box><size>0.2 6 3</size></box>", pose="2 0 1.5 0 0 0")
    floor = model("aws_robomaker_residential_FloorB_01", "<box><size>8 8 0.1</size></box>",
                  pose="0 0 -0.05 0 0 0")
    plane = model("ground_plane", "<plane><normal>0 0 1</normal><size>20 20</size></plane>")
    w = load_world(write_world(tmp_path, walls + floor + plane), model_paths=[])
    assert w.report.counts["class_geometry_conflict"] == 1
    assert any("House_floor_01_walls" in m and "'wall' obstacles" in m
               for m in w.report.messages)
    tris = w.triangle_vertices()
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    steep = np.abs(n[:, 2]) < 0.5 * np.linalg.norm(n, axis=1)
    walls_model = [i for i, m in enumerate(w.models) if "walls" in m.name][0]
    of_walls = w.tri_model == walls_model
    assert (w.tri_class[of_walls & steep] == wall_idx).all()
    assert w.tri_obstacle[of_walls & steep].all()
    assert (w.tri_class[of_walls & ~steep] == floor_idx).all()  # its flat top and bottom
    assert "wall" in w.models[walls_model].class_names
    # the floor slab and the ground plane stay non-obstacle floor: their edges are 0.1 m high
    flat = ~of_walls
    assert (w.tri_class[flat] == floor_idx).all() and not w.tri_obstacle[flat].any()
    # the robot cannot drive through the walls, but drives on the floor
    cm = CollisionModel(w, RobotConfig())
    assert cm.collides(2.0, 0.0, 0.0) and not cm.collides(0.0, 0.0, 0.0)
    # a lookup restricted to obstacle rules skips floor/ceiling/rug
    assert default_table().lookup(["house_floor_01_walls"]).class_name == "floor"
    assert default_table().lookup(["house_floor_01_walls"],
                                  obstacles_only=True).class_name == "wall"
