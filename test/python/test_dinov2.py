"""DINOv2 backbones: official key layout, strict loading, pos-embed interpolation, the extractor.

No network: models get random weights, are saved in the official layout and loaded back.
"""
import pickle

import numpy as np
import pytest

torch = pytest.importorskip("torch")
import torch.nn.functional as F  # noqa: E402

from segue.camera import PinholeCamera  # noqa: E402
from segue.config import ConfigError  # noqa: E402
from segue.frames import CameraFrame  # noqa: E402
from segue.perception import create_extractor  # noqa: E402
from segue.perception import dinov2 as d2  # noqa: E402
from segue.perception.heads import make_bn_conv_head, save_head_checkpoint  # noqa: E402

TINY = d2.VitSpec(embed_dim=32, depth=2, num_heads=2, img_size=84)
TINY_REG = d2.VitSpec(32, 2, 2, num_register_tokens=4, interpolate_antialias=True,
                      interpolate_offset=0.0, img_size=84)
TINY_G = d2.VitSpec(48, 2, 3, ffn="swiglufused", img_size=84)


def frame(h, w, seed=0):
    rgb = np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)
    return CameraFrame(rgb, PinholeCamera.from_hfov(w, h, 1.2), 0.0)


def random_head(dim, seed=0):
    torch.manual_seed(seed)
    h = make_bn_conv_head(dim)
    with torch.no_grad():
        h.bn.weight.uniform_(0.5, 1.5)
        h.bn.bias.normal_()
        h.bn.running_mean.normal_()
        h.bn.running_var.uniform_(0.5, 2.0)
        h.conv_seg.weight.normal_(0, 0.2)
    return h.eval()


def test_official_variant_table():
    dims = {"s": (384, 12, 6), "b": (768, 12, 12), "l": (1024, 24, 16), "g": (1536, 40, 24)}
    for name, spec in d2.VARIANTS.items():
        d, depth, heads = dims[name[3]]
        got = (spec.embed_dim, spec.depth, spec.num_heads, spec.patch_size)
        assert got == (d, depth, heads, 14)
        shapes = d2.expected_state_dict_shapes(spec)
        assert shapes["pos_embed"] == (1, 37 * 37 + 1, d)
        assert shapes["mask_token"] == (1, d)
        assert shapes["patch_embed.proj.weight"] == (d, 3, 14, 14)
        assert shapes[f"blocks.{depth - 1}.ls2.gamma"] == (d,)
        if name.endswith("_reg"):
            assert shapes["register_tokens"] == (1, 4, d)
            assert spec.interpolate_antialias and spec.interpolate_offset == 0.0
        else:
            assert "register_tokens" not in shapes and spec.interpolate_offset == 0.1
        if name.startswith("vitg"):
            assert shapes["blocks.0.mlp.w12.weight"] == (8192, 1536)
            assert shapes["blocks.0.mlp.w3.weight"] == (1536, 4096)
            assert "blocks.0.mlp.fc1.weight" not in shapes
        else:
            assert shapes["blocks.0.mlp.fc1.weight"] == (4 * d, d)
    assert d2.checkpoint_file_name("vits14") == "dinov2_vits14_pretrain.pth"
    assert d2.checkpoint_file_name("vitl14_reg") == "dinov2_vitl14_reg4_pretrain.pth"
    assert d2.head_file_name("vitb14") == "dinov2_vitb14_ade20k_linear_head.pth"


@pytest.mark.parametrize("spec", [TINY, TINY_REG, TINY_G, d2.VARIANTS["vits14_reg"]],
                         ids=["tiny", "tiny_reg", "tiny_swiglu", "vits14_reg"])
def test_module_state_dict_is_the_official_layout(spec):
    model = d2.build_model(spec)
    got = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    assert got == d2.expected_state_dict_shapes(spec)


def test_vits14_saves_and_loads_strict(tmp_path):
    torch.manual_seed(1)
    model = d2.build_model("vits14")
    path = d2.save_backbone(model, tmp_path / "dinov2_vits14_pretrain.pth")
    loaded = d2.load_backbone(path, "vits14")
    for k, v in model.state_dict().items():
        assert torch.equal(v, loaded.state_dict()[k]), k
    x = torch.randn(1, 3, 28, 42)
    with torch.inference_mode():
        np.testing.assert_allclose(loaded.forward_patch_grid(x).numpy(),
                                   model.eval().forward_patch_grid(x).numpy(), atol=1e-5)


def test_load_errors_name_the_expected_layout(tmp_path):
    with pytest.raises(d2.WeightsError, match=r"pos_embed \(1, 1370, 384\)"):
        d2.load_backbone(tmp_path / "missing.pth", "vits14")
    bad = tmp_path / "corrupt.pth"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(d2.WeightsError, match="cannot read"):
        d2.load_backbone(bad, TINY)
    model = d2.build_model(TINY)
    sd = model.state_dict()
    wrong = dict(sd)
    wrong["pos_embed"] = torch.zeros(1, 10, 32)
    del wrong["norm.bias"]
    wrong["head.weight"] = torch.zeros(2)
    p = tmp_path / "wrong.pth"
    torch.save(wrong, p)
    with pytest.raises(d2.WeightsError) as err:
        d2.load_backbone(p, TINY)
    msg = str(err.value)
    assert "missing 1: ['norm.bias']" in msg and "head.weight" in msg
    assert "pos_embed has shape (1, 10, 32), expected (1, 37, 32)" in msg
    # a pickled module is refused by weights_only loading
    p2 = tmp_path / "module.pth"
    with open(p2, "wb") as fh:
        pickle.dump({"x": np.zeros(3)}, fh)
    with pytest.raises(d2.WeightsError):
        d2.load_backbone(p2, TINY)


def test_pos_embed_interpolation_follows_the_official_code():
    torch.manual_seed(0)
    model = d2.build_model(TINY).eval()
    with torch.no_grad():
        same = model.interpolate_pos_encoding(37, 84, 84, torch.float32)
        assert same is model.pos_embed
        pe = model.interpolate_pos_encoding(1 + 3 * 5, 42, 70, torch.float32)
        assert pe.shape == (1, 16, 32)
        grid = model.pos_embed[:, 1:].reshape(1, 6, 6, 32).permute(0, 3, 1, 2)
        want = F.interpolate(grid, scale_factor=(3.1 / 6, 5.1 / 6), mode="bicubic")
        np.testing.assert_allclose(pe[0, 1:].numpy(),
                                   want.permute(0, 2, 3, 1).reshape(15, 32).numpy(), atol=1e-6)
        np.testing.assert_array_equal(pe[0, 0].numpy(), model.pos_embed[0, 0].numpy())
        reg = d2.build_model(TINY_REG).eval()
        pe = reg.interpolate_pos_encoding(1 + 4 * 2, 56, 28, torch.float32)
        grid = reg.pos_embed[:, 1:].reshape(1, 6, 6, 32).permute(0, 3, 1, 2)
        want = F.interpolate(grid, size=(4, 2), mode="bicubic", antialias=True)
        np.testing.assert_allclose(pe[0, 1:].numpy(),
                                   want.permute(0, 2, 3, 1).reshape(8, 32).numpy(), atol=1e-6)


def test_register_tokens_sit_between_cls_and_patches():
    model = d2.build_model(TINY_REG).eval()
    with torch.inference_mode():
        out = model.forward_features(torch.randn(2, 3, 28, 42))
    assert out["x_norm_regtokens"].shape == (2, 4, 32)
    assert out["x_norm_patchtokens"].shape == (2, 6, 32)
    assert out["x_prenorm"].shape == (2, 1 + 4 + 6, 32)


def extractor(spec=TINY, **cfg):
    torch.manual_seed(0)
    model = d2.build_model(spec)
    return d2.Dinov2Extractor.from_modules(model, random_head(spec.embed_dim),
                                           d2.Dinov2Config(**cfg))


def test_extractor_padding_grid_and_logits():
    ex = extractor()
    pf = ex.extract(frame(30, 44))
    assert pf.features.shape == (3, 4, 32) and pf.features.dtype == np.float32
    assert pf.stride_px == 14.0 and pf.image_size == (30, 44)
    assert pf.offset_px == (-6.0, -6.0)  # 12 px of centre padding each way
    assert pf.logits.shape == (3, 4, 150)
    np.testing.assert_allclose(pf.logits, ex.head.logits(pf.features), atol=2e-4)
    assert ex.feature_dim == 32 and ex.head.feature_dim == 32 and ex.head.num_classes == 150


def test_pixel_to_patch_mapping_through_the_model():
    """With the blocks switched off (layer scale 0) and no positional embedding, a patch's token
    depends on its own pixels only: changing a few pixels changes exactly the patch that
    ``patch_of_pixel`` names, through centre padding and resizing."""
    cases = ((1.0, (30, 44), ((10, 16), (2, 2), (26, 40), (13, 21))),
             # resizing (antialiased) spreads a change by a few pixels: stay inside a patch
             (0.5, (60, 88), ((0, 28), (28, 56), (50, 2))))
    for scale, size, places in cases:
        ex = extractor(input_scale=scale)
        with torch.no_grad():
            ex.model.pos_embed.zero_()
            for blk in ex.model.blocks:
                blk.ls1.gamma.zero_()
                blk.ls2.gamma.zero_()
        base = frame(*size, seed=3)
        pf0 = ex.extract(base)
        for (v0, u0) in places:
            rgb = base.rgb.copy()
            k = int(round(2 / scale))
            rgb[v0:v0 + k, u0:u0 + k] = 255 - rgb[v0:v0 + k, u0:u0 + k]
            pf1 = ex.extract(CameraFrame(rgb, base.camera, 0.0))
            changed = np.argwhere(np.abs(pf1.features - pf0.features).max(-1) > 1e-4)
            want = np.unique(pf0.patch_of_pixel(np.array(
                [[u, v] for v in range(v0, v0 + k) for u in range(u0, u0 + k)])), axis=0)
            np.testing.assert_array_equal(changed, want)
        assert pf0.stride_px == pytest.approx(14 / scale)


def test_batches_equal_single_frames():
    ex = extractor(batch_size=2)
    frames = [frame(28, 42, s) for s in range(3)] + [frame(30, 44, 9)]
    batch = ex.extract_batch(frames)
    for f, pf in zip(frames, batch):
        np.testing.assert_allclose(pf.features, ex.extract(f).features, atol=1e-4)
    assert batch[3].features.shape == (3, 4, 32)


def test_extractor_from_files_via_the_registry(tmp_path):
    torch.manual_seed(2)
    model = d2.build_model("vits14")
    wpath = d2.save_backbone(model, tmp_path / "dinov2_vits14_pretrain.pth")
    hpath = save_head_checkpoint(random_head(384),
                                 tmp_path / "dinov2_vits14_ade20k_linear_head.pth")
    ex = create_extractor("dinov2", {"weights_path": str(wpath), "head_path": str(hpath)})
    pf = ex.extract(frame(28, 28))
    assert pf.features.shape == (2, 2, 384)
    assert ex.head.name == "dinov2_vits14_ade20k_linear_head.pth"
    with pytest.raises(d2.WeightsError, match="dinov2_vits14_pretrain.pth"):
        create_extractor("dinov2", {})
    with pytest.raises(d2.WeightsError, match="head_path"):
        create_extractor("dinov2", {"weights_path": str(wpath)})
    with pytest.raises(ConfigError, match="variant"):
        create_extractor("dinov2", {"variant": "vitx14"})
    with pytest.raises(ConfigError, match="unknown"):
        create_extractor("dinov2", {"weight_path": "typo"})
    small_head = save_head_checkpoint(random_head(32), tmp_path / "small_head.pth")
    with pytest.raises(ValueError, match="384-dim"):
        create_extractor("dinov2", {"weights_path": str(wpath), "head_path": str(small_head)})


@pytest.mark.skipif(not torch.cuda.is_available(),
                    reason="no CUDA device: torch.cuda.is_available() is False")
def test_cuda_fp16_matches_cpu_fp32():
    import copy

    cpu = extractor(d2.VitSpec(64, 2, 2, img_size=84))
    gpu = d2.Dinov2Extractor.from_modules(copy.deepcopy(cpu.model),
                                          copy.deepcopy(cpu.head_module),
                                          d2.Dinov2Config(device="cuda", batch_size=2))
    assert gpu.dtype == torch.float16
    frames = [frame(56, 84, s) for s in range(3)]
    for a, b in zip(cpu.extract_batch(frames), gpu.extract_batch(frames)):
        assert b.features.dtype == np.float32
        np.testing.assert_allclose(b.features, a.features, atol=5e-2)
        np.testing.assert_allclose(b.logits, a.logits, atol=0.2)


# ------------------------------------------------------------------------- files and checks
def _files(tmp_path, seed=2):
    torch.manual_seed(seed)
    wpath = d2.save_backbone(d2.build_model("vits14"), tmp_path / "dinov2_vits14_pretrain.pth")
    hpath = save_head_checkpoint(random_head(384),
                                 tmp_path / "dinov2_vits14_ade20k_linear_head.pth")
    return wpath, hpath


def test_errors_name_the_parameter_and_the_launch_argument(tmp_path):
    wpath, hpath = _files(tmp_path)
    with pytest.raises(d2.WeightsError, match=r"dinov2/weights_path \(launch argument "
                                               r"dinov2_weights\) is empty"):
        create_extractor("dinov2", {"head_path": str(hpath)})
    with pytest.raises(d2.WeightsError, match=r"launch argument dinov2_weights\).*not found"):
        create_extractor("dinov2", {"weights_path": str(tmp_path / "nope.pth"),
                                    "head_path": str(hpath)})
    with pytest.raises(d2.WeightsError, match=r"launch argument dinov2_head\).*not found"):
        create_extractor("dinov2", {"weights_path": str(wpath),
                                    "head_path": str(tmp_path / "nope.pth")})
    # a wrong file: the head given as the weights
    with pytest.raises(d2.WeightsError, match=r"launch argument dinov2_weights\).*flat state dict"):
        create_extractor("dinov2", {"weights_path": str(hpath), "head_path": str(hpath)})


def test_sha256_is_checked_before_torch_load(tmp_path, monkeypatch):
    wpath, hpath = _files(tmp_path)
    good_w, good_h = d2.file_sha256(wpath), d2.file_sha256(hpath)
    import hashlib
    assert good_w == hashlib.sha256(wpath.read_bytes()).hexdigest()
    ex = create_extractor("dinov2", {"weights_path": str(wpath), "head_path": str(hpath),
                                     "weights_sha256": good_w.upper(), "head_sha256": good_h})
    assert ex.feature_dim == 384
    loads = []
    real_load = torch.load
    monkeypatch.setattr(torch, "load", lambda *a, **k: loads.append(a) or real_load(*a, **k))
    with pytest.raises(d2.WeightsError, match=r"dinov2_weights\).*SHA-256 .* expected 0{64}"):
        create_extractor("dinov2", {"weights_path": str(wpath), "head_path": str(hpath),
                                    "weights_sha256": "0" * 64})
    assert loads == []  # refused before the unpickler saw the file
    with pytest.raises(d2.WeightsError, match=r"dinov2_head\).*SHA-256"):
        create_extractor("dinov2", {"weights_path": str(wpath), "head_path": str(hpath),
                                    "head_sha256": "f" * 64})
    with pytest.raises(ConfigError, match="weights_sha256.*64 hex"):
        d2.Dinov2Config(weights_sha256="abc")


def test_weights_with_nan_or_inf_are_refused_naming_the_tensor(tmp_path):
    torch.manual_seed(0)
    model = d2.build_model(TINY)
    with torch.no_grad():
        model.blocks[1].attn.qkv.weight[3, 5] = float("nan")
        model.norm.bias[0] = float("inf")
    path = d2.save_backbone(model, tmp_path / "bad.pth")
    with pytest.raises(d2.WeightsError, match=r"'blocks.1.attn.qkv.weight' \(96, 32\) holds 1 "
                                               r"NaN and 0 Inf"):
        d2.load_backbone(path, TINY)
    head = random_head(384)
    with torch.no_grad():
        head.bn.running_var[7] = float("inf")
    hpath = save_head_checkpoint(head, tmp_path / "bad_head.pth")
    wpath, _ = _files(tmp_path)
    with pytest.raises(d2.WeightsError, match=r"dinov2_head\).*'bn.running_var'.*1 Inf"):
        create_extractor("dinov2", {"weights_path": str(wpath), "head_path": str(hpath)})


def test_input_size_sets_the_short_side_in_multiples_of_14():
    ex = extractor(input_size_px=28)
    assert ex.input_geometry(36, 64) == (28, 50, (0, 0, 3, 3))  # 50 -> 56 centre-padded
    assert ex.input_geometry(64, 36)[:2] == (50, 28)
    assert ex.input_geometry(28, 28) == (28, 28, (0, 0, 0, 0))
    pf = ex.extract(frame(36, 64))
    assert pf.features.shape == (2, 4, 32)
    assert pf.stride_px == pytest.approx(14 * 64 / 50)
    # a pixel maps into the patch grid of the resized image
    assert tuple(pf.patch_of_pixel(np.array([[0, 0]]))[0]) == (0, 0)
    assert tuple(pf.patch_of_pixel(np.array([[63, 35]]))[0]) == (1, 3)
    for bad in (20, -14):
        with pytest.raises(ConfigError, match="input_size_px.*multiple of 14"):
            d2.Dinov2Config(input_size_px=bad)
    with pytest.raises(ConfigError, match="not both"):
        d2.Dinov2Config(input_size_px=224, input_scale=0.5)
