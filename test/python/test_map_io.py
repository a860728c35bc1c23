"""Map files: semantic map .npz + JSON round trips, head checks, PGM/YAML and class PNG."""
import json

import numpy as np
import pytest

from segue.grid import GridGeometry, OccupancyGrid, load_map_server
from segue.mapping import SemanticMap
from segue.mapping.io import (
    MapFileError,
    load_class_png,
    load_semantic_map,
    save_class_png,
    save_semantic_map,
)
from segue.perception.heads import LinearHead


def make_head(rng, n=12):
    return LinearHead((0.5 * rng.standard_normal((150, n))).astype(np.float32),
                      (0.1 * rng.standard_normal(150)).astype(np.float32), name="h")


@pytest.fixture
def filled(rng):
    geo = GridGeometry(30, 20, 0.1, -1.0, -1.0)
    head = make_head(rng)
    smap = SemanticMap(geo, head, extractor_name="simulated")
    for _ in range(4):
        pts = np.c_[rng.uniform(-1, 2, (300, 2)), np.zeros(300)]
        f = rng.standard_normal((300, head.feature_dim)).astype(np.float32)
        smap.integrate(pts, f, logits=head.logits(f))
    # grow then shrink so that some cells lie outside the current grid
    smap.align_to(GridGeometry(40, 30, 0.1, -2.0, -2.0))
    smap.align_to(GridGeometry(20, 15, 0.1, -0.5, -0.5))
    return smap, head


def test_round_trip_is_exact(tmp_path, filled):
    smap, head = filled
    path = smap.save(tmp_path / "maps" / "run1")
    assert path.name == "run1.npz" and (tmp_path / "maps" / "run1.json").is_file()
    with np.load(path, allow_pickle=False) as z:  # plain arrays only
        assert z["features"].dtype == np.float16
        header = json.loads(str(z["header"]))
    assert header["feature_dim"] == 12 and header["extractor"] == "simulated"
    assert header["head_checksum"] == head.checksum
    assert json.loads((tmp_path / "maps" / "run1.json").read_text()) == header
    back = SemanticMap.load(path, head)
    assert back.geometry == smap.geometry and back.extractor_name == "simulated"
    assert back.num_observed_cells == smap.num_observed_cells
    for k, v in smap.cell_arrays().items():
        np.testing.assert_array_equal(back.cell_arrays()[k], v, err_msg=k)
    np.testing.assert_array_equal(back.score_grid(), smap.score_grid())
    np.testing.assert_array_equal(back.converged_mask(), smap.converged_mask())
    np.testing.assert_array_equal(back.class_map(), smap.class_map())
    n = smap.num_observed_cells
    np.testing.assert_array_equal(back.features_fp16(np.arange(n)),
                                  smap.features_fp16(np.arange(n)))
    # hidden cells come back too, and the loaded map keeps fusing
    big = GridGeometry(40, 30, 0.1, -2.0, -2.0)
    smap.align_to(big)
    back.align_to(big)
    np.testing.assert_array_equal(back.score_grid(), smap.score_grid())
    p = np.array([[0.05, 0.05, 0.0]])
    f = np.ones((1, 12), np.float32)
    smap.integrate(p, f)
    back.integrate(p, f)
    np.testing.assert_allclose(back.score_grid(), smap.score_grid(), atol=1e-5)


def test_loading_with_another_head_or_dim_is_an_error(tmp_path, filled, rng):
    smap, head = filled
    path = save_semantic_map(smap, tmp_path / "m.npz")
    other = make_head(rng)
    with pytest.raises(MapFileError, match="another head"):
        load_semantic_map(path, other)
    with pytest.raises(MapFileError, match="12-dim features"):
        load_semantic_map(path, make_head(rng, n=16))
    with pytest.raises(MapFileError, match="not found"):
        load_semantic_map(tmp_path / "absent.npz", head)
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(MapFileError, match="cannot read"):
        load_semantic_map(tmp_path / "junk.npz", head)
    # a tampered file: wrong dtype
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    data["weight"] = data["weight"].astype(np.float64)
    np.savez(tmp_path / "bad.npz", **data)
    with pytest.raises(MapFileError, match="'weight' should be float32"):
        load_semantic_map(tmp_path / "bad.npz", head)


def test_occupancy_and_class_png_are_written(tmp_path, filled):
    smap, head = filled
    occ = np.full(smap.geometry.shape, -1, np.int8)
    occ[:5] = 0
    occ[5:7] = 100
    grid = OccupancyGrid(occ, smap.geometry)
    save_semantic_map(smap, tmp_path / "m", occupancy=grid)
    back = load_map_server(tmp_path / "m_occupancy.yaml")
    np.testing.assert_array_equal(back.data, grid.data)
    assert back.geometry == grid.geometry
    classes = load_class_png(tmp_path / "m_classes.png")
    np.testing.assert_array_equal(classes, smap.class_map())


def test_class_png_uses_the_ade20k_palette(tmp_path):
    from PIL import Image

    from segue.perception import ade20k

    cm = np.array([[0, 1, -1], [149, 10, 3]], np.int16)  # row 0 = lowest y
    path = save_class_png(cm, tmp_path / "c.png")
    rgb = np.asarray(Image.open(path).convert("RGB"))
    assert tuple(rgb[1, 0]) == tuple(ade20k.palette()[0])  # flipped: bottom image row = row 0
    assert tuple(rgb[0, 0]) == tuple(ade20k.palette()[149])
    assert tuple(rgb[1, 2]) == (0, 0, 0)
    np.testing.assert_array_equal(load_class_png(path), cm)


# -- hostile and broken files (issue 13): MapFileError naming the problem, bounded reads --------

def _arrays(path):
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _with_header(tmp_path, data, header, name="h.npz"):
    out = dict(data)
    out["header"] = np.array(json.dumps(header))
    np.savez(tmp_path / name, **out)
    return tmp_path / name


@pytest.mark.parametrize("change, match", [
    (lambda h: h.pop("width"), "header lacks width"),
    (lambda h: (h.pop("num_cells"), h.pop("window_origin_gx")), "lacks window_origin_gx, num"),
    (lambda h: h.update(width=200000, height=200000), "200000 x 200000 cells is out of bounds"),
    (lambda h: h.update(width=-3), "out of bounds"),
    (lambda h: h.update(width="30"), "width = '30' is not a int"),
    (lambda h: h.update(resolution_m=0.0), "resolution_m = 0.0 is not > 0"),
    (lambda h: h.update(num_cells=10 ** 12), "num_cells = 1000000000000 is out of bounds"),
    (lambda h: h.update(window_origin_gx=2_000_000_000), "window_origin_gx = 2000000000"),
    (lambda h: h.update(num_cells=h["num_cells"] + 1), "should be float16"),
])
def test_a_bad_header_is_a_map_file_error(tmp_path, filled, change, match):
    smap, head = filled
    data = _arrays(save_semantic_map(smap, tmp_path / "m"))
    header = json.loads(str(data["header"]))
    change(header)
    with pytest.raises(MapFileError, match=match):
        load_semantic_map(_with_header(tmp_path, data, header), head)


def test_a_header_that_is_not_an_object_is_a_map_file_error(tmp_path, filled):
    smap, head = filled
    data = _arrays(save_semantic_map(smap, tmp_path / "m"))
    for text, match in (("[1, 2, 3]", "header is a JSON list"), ("42", "JSON int"),
                        ("{", "not JSON")):
        data["header"] = np.array(text)
        np.savez(tmp_path / "x.npz", **data)
        with pytest.raises(MapFileError, match=match):
            load_semantic_map(tmp_path / "x.npz", head)
    data["header"] = np.zeros(3)
    np.savez(tmp_path / "x.npz", **data)
    with pytest.raises(MapFileError, match="'header' should be a string"):
        load_semantic_map(tmp_path / "x.npz", head)


def test_cells_far_off_the_lattice_are_refused(tmp_path, filled):
    smap, head = filled
    data = _arrays(save_semantic_map(smap, tmp_path / "m"))
    header = json.loads(str(data["header"]))
    data["gx"] = data["gx"].copy()
    data["gx"][3] = 2_000_000_000
    with pytest.raises(MapFileError, match="stored cell 3 has gx = 2000000000"):
        load_semantic_map(_with_header(tmp_path, data, header), head)


def test_unknown_arrays_are_not_read_and_sizes_are_bounded(tmp_path, filled):
    import tracemalloc
    import zipfile

    smap, head = filled
    path = save_semantic_map(smap, tmp_path / "m")
    # an unknown array of 64 MB that compresses to about 60 kB
    with zipfile.ZipFile(path, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("junk.npy", "w") as f:
            np.lib.format.write_array(f, np.zeros(64 * 2 ** 20, np.uint8))
    assert path.stat().st_size < 2 ** 20
    tracemalloc.start()
    try:
        back = load_semantic_map(path, head)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert back.num_observed_cells == smap.num_observed_cells
    assert peak < 16 * 2 ** 20, f"loading took {peak / 2 ** 20:.0f} MiB"
    # a known array whose npy header claims far more than the map header allows is never read
    data = _arrays(path)
    data.pop("junk")
    header = json.loads(str(data["header"]))
    n = header["num_cells"] = 10_000_000
    data["header"] = np.array(json.dumps(header))
    big = tmp_path / "big.npz"
    np.savez(big, **{k: v for k, v in data.items() if k != "features"})
    with zipfile.ZipFile(big, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("features.npy", "w") as f:  # only the npy header: the data is missing
            np.lib.format.write_array_header_1_0(
                f, {"descr": "<f2", "fortran_order": False, "shape": (n, head.feature_dim)})
    with pytest.raises(MapFileError, match="'features' claims 240000000 bytes"):
        load_semantic_map(big, head)


def test_a_compressed_bomb_is_refused_before_it_is_inflated(tmp_path, filled):
    import zipfile

    smap, head = filled
    data = _arrays(save_semantic_map(smap, tmp_path / "m"))
    n = 2_000_000
    header = json.loads(str(data["header"]))
    header["num_cells"] = n
    zeros = {"gx": np.arange(n, dtype=np.int32) % 1000, "gy": np.arange(n, dtype=np.int32) // 1000}
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("header.npy", "w") as f:
            np.lib.format.write_array(f, np.array(json.dumps(header)))
        with zf.open("features.npy", "w") as f:
            np.lib.format.write_array(f, np.zeros((n, head.feature_dim), np.float16))
        for key, dt in (("gx", np.int32), ("gy", np.int32), ("weight", np.float32),
                        ("score", np.float32), ("classes", np.int16), ("converged", np.uint8)):
            with zf.open(key + ".npy", "w") as f:
                np.lib.format.write_array(f, zeros.get(key, np.zeros(n, dt)))
    with pytest.raises(MapFileError, match="'features' expands from"):
        load_semantic_map(path, head)
