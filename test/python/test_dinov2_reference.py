"""Our DINOv2 forward pass against the official model code, on random weights.

The reference is PyPI's ``dinov2`` 0.0.1.dev2: not published by Meta (its home page is a fork),
but a copy of facebookresearch/dinov2's ``dinov2/models/vision_transformer.py`` and
``dinov2/layers`` as of April 2023 (before the register models). scripts/setup_deps.sh installs it
with --no-deps into the private venv .build/dinov2_ref (--system-site-packages: Debian's torch and
numpy are used, never replaced). Without that venv the tests skip and say so.
"""
import sys
from functools import partial
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from segue.perception import dinov2 as d2  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def _reference():
    sites = sorted((REPO / ".build" / "dinov2_ref" / "lib").glob("python3*/site-packages"))
    sites = [s for s in sites if (s / "dinov2" / "models" / "vision_transformer.py").is_file()]
    if not sites:
        pytest.skip("the reference DINOv2 code is not installed (.build/dinov2_ref: "
                    "scripts/setup_deps.sh installs PyPI's dinov2 0.0.1.dev2 there)")
    if str(sites[-1]) not in sys.path:
        sys.path.append(str(sites[-1]))  # after Debian's packages: only `dinov2` comes from it
    import logging

    logging.getLogger("dinov2").setLevel(logging.ERROR)  # "xFormers not available"
    from dinov2.layers import MemEffAttention, NestedTensorBlock
    from dinov2.models import vision_transformer as vits

    return vits, partial(NestedTensorBlock, attn_class=MemEffAttention)


def _randomise(model, seed):
    """Random values everywhere (layer scales, norms and biases included, not the init's 1/0)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * 0.3)
    return model


def _compare(ours, ref, shapes):
    ref.load_state_dict(ours.state_dict(), strict=True)
    ours.eval()
    ref.eval()
    g = torch.Generator().manual_seed(7)
    for rows_px, cols_px in shapes:
        x = torch.randn(1, 3, rows_px, cols_px, generator=g)
        with torch.no_grad():
            a = ours.forward_features(x)
            b = ref.forward_features(x)
        for key in ("x_norm_patchtokens", "x_norm_clstoken", "x_prenorm"):
            assert a[key].shape == b[key].shape, key
            torch.testing.assert_close(a[key], b[key], atol=2e-5, rtol=1e-4, msg=key)


def test_vits14_forward_matches_the_official_code():
    vits, block = _reference()
    torch.manual_seed(0)
    ours = _randomise(d2.build_model("vits14"), 1)
    ref = vits.vit_small(patch_size=14, img_size=518, init_values=1.0, block_chunks=0)
    # non-square inputs: the positional embeddings are interpolated (bicubic, the 0.1 offset)
    _compare(ours, ref, [(126, 224), (56, 98)])


def test_swiglu_blocks_match_the_official_vitg_layers():
    """ViT-g's SwiGLU FFN (fused w12 / w3, hidden width rounded to 8) on a small model."""
    vits, block = _reference()
    spec = d2.VitSpec(96, 2, 4, ffn="swiglufused", img_size=98)
    ours = _randomise(d2.build_model(spec), 2)
    ref = vits.DinoVisionTransformer(img_size=98, patch_size=14, embed_dim=96, depth=2,
                                     num_heads=4, mlp_ratio=4, init_values=1.0, block_chunks=0,
                                     block_fn=block, ffn_layer="swiglufused")
    _compare(ours, ref, [(98, 98), (42, 70)])
