"""DINOv2 ViT backbones (S/B/L/g, patch 14, with or without 4 registers), the ``dinov2`` extractor.

The modules are written to the official architecture (facebookresearch/dinov2,
``dinov2/models/vision_transformer.py`` and ``dinov2/layers``, as built by ``dinov2/hub``:
``img_size=518``, ``patch_size=14``, ``init_values=1.0``, ``block_chunks=0``), so the official
checkpoints (``dinov2_vits14_pretrain.pth``, ``dinov2_vits14_reg4_pretrain.pth``, ...) load with
``strict=True``. Their key layout::

    cls_token (1, 1, D)   pos_embed (1, 1 + 37*37, D)   mask_token (1, D)
    register_tokens (1, 4, D)                                         (reg4 variants only)
    patch_embed.proj.weight (D, 3, 14, 14)   patch_embed.proj.bias (D,)
    blocks.{i}.norm1.{weight,bias} (D,)      blocks.{i}.attn.qkv.{weight (3D, D), bias (3D,)}
    blocks.{i}.attn.proj.{weight (D, D), bias (D,)}   blocks.{i}.ls1.gamma (D,)
    blocks.{i}.norm2.{weight,bias} (D,)      blocks.{i}.ls2.gamma (D,)
    blocks.{i}.mlp.fc1.{weight (4D, D), bias}  blocks.{i}.mlp.fc2.{weight (D, 4D), bias}    (MLP)
    blocks.{i}.mlp.w12.{weight (2H, D), bias}  blocks.{i}.mlp.w3.{weight (D, H), bias}      (ViT-g)
    norm.{weight,bias} (D,)

with D = 384/768/1024/1536, 12/12/24/40 blocks and 6/12/16/24 heads for S/B/L/g, and ViT-g's
SwiGLU hidden size H = 4096. Positional embeddings are interpolated bicubically for any input
whose sides are multiples of 14, as the official code does (a scale factor with the 0.1 offset
for the original models; an exact output size with antialiasing for the register models).

The map feature is the patch tokens after the final norm (``x_norm_patchtokens``), which is also
what the official ADE20K linear head reads.
"""
from __future__ import annotations

import hashlib
import math
import re
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from segue.config import check
from segue.frames import CameraFrame
from segue.perception.base import PatchFeatures
from segue.perception.heads import LinearHead, load_bn_conv_head

PATCH_SIZE = 14
#: The official models' training resolution: pos_embed holds (518 / 14)^2 = 37 x 37 patches.
OFFICIAL_IMG_SIZE = 518
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class WeightsError(ValueError):
    """A backbone checkpoint is missing, unreadable, or not in the expected layout."""


#: The launch-file argument behind each file parameter (``~dinov2/<field>`` of the semantic
#: mapper; mapping.launch and every launch file that includes it): errors name both.
LAUNCH_ARGS = {"weights_path": "dinov2_weights", "head_path": "dinov2_head",
               "weights_sha256": "dinov2_weights_sha256", "head_sha256": "dinov2_head_sha256",
               "input_size_px": "dinov2_input_size"}

_SHA256 = re.compile(r"^[0-9a-f]{64}$")


def param_name(field_name: str) -> str:
    """``dinov2/weights_path (launch argument dinov2_weights)``: how errors name a parameter."""
    arg = LAUNCH_ARGS.get(field_name)
    return f"dinov2/{field_name}" + (f" (launch argument {arg})" if arg else "")


def file_sha256(path: str | Path, chunk_bytes: int = 1 << 20) -> str:
    """SHA-256 of a file, lowercase hex (what ``sha256sum`` prints)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(chunk_bytes), b""):
            h.update(block)
    return h.hexdigest()


def check_sha256(path: str | Path, expected: str, what: str = "file") -> None:
    """Raise :class:`WeightsError` unless ``path`` hashes to ``expected`` (no-op when "").

    Called before ``torch.load`` ever reads the file: a pinned hash keeps a swapped or tampered
    checkpoint from reaching the unpickler (see docs/perception.md on torch < 2.6)."""
    if not expected:
        return
    want = expected.strip().lower()
    got = file_sha256(path)
    if got != want:
        raise WeightsError(f"{what} {str(path)!r} has SHA-256 {got}, expected {want}: not the "
                           f"pinned file (re-download it, or fix the hash)")


def first_non_finite(tensors: Mapping[str, torch.Tensor]) -> str | None:
    """Name of the first floating-point tensor (in the mapping's order) holding NaN or Inf."""
    for name, t in tensors.items():
        if isinstance(t, torch.Tensor) and t.is_floating_point() and not bool(
                torch.isfinite(t).all()):
            return name
    return None


def _refuse_non_finite(tensors: Mapping[str, torch.Tensor], path: str | Path, what: str) -> None:
    bad = first_non_finite(tensors)
    if bad is not None:
        t = tensors[bad]
        n_nan = int(torch.isnan(t).sum())
        n_inf = int(torch.isinf(t).sum())
        raise WeightsError(f"{what} {str(path)!r}: tensor {bad!r} {tuple(t.shape)} holds "
                           f"{n_nan} NaN and {n_inf} Inf values; refusing it (a corrupt or "
                           f"diverged checkpoint)")


@dataclass(frozen=True)
class VitSpec:
    """Architecture of one DINOv2 backbone."""

    embed_dim: int
    depth: int
    num_heads: int
    ffn: str = "mlp"  #: "mlp" or "swiglufused"
    num_register_tokens: int = 0
    interpolate_antialias: bool = False
    interpolate_offset: float = 0.1
    mlp_ratio: float = 4.0
    patch_size: int = PATCH_SIZE
    img_size: int = OFFICIAL_IMG_SIZE

    def __post_init__(self) -> None:
        check(self.embed_dim % self.num_heads == 0, "embed_dim must be a multiple of num_heads")
        check(self.ffn in ("mlp", "swiglufused"), "ffn must be 'mlp' or 'swiglufused'")
        check(self.img_size % self.patch_size == 0, "img_size must be a multiple of patch_size")

    @property
    def ffn_hidden(self) -> int:
        hidden = int(self.embed_dim * self.mlp_ratio)
        if self.ffn == "swiglufused":  # SwiGLUFFNFused: 2/3 of the MLP width, multiple of 8
            hidden = (int(hidden * 2 / 3) + 7) // 8 * 8
        return hidden

    @property
    def num_patches(self) -> int:
        return (self.img_size // self.patch_size) ** 2


def _official(dim: int, depth: int, heads: int, ffn: str = "mlp", reg: bool = False) -> VitSpec:
    if reg:
        return VitSpec(dim, depth, heads, ffn, num_register_tokens=4, interpolate_antialias=True,
                       interpolate_offset=0.0)
    return VitSpec(dim, depth, heads, ffn)


#: The official backbones by name (file ``dinov2_<name>_pretrain.pth``; reg: ``..._reg4_...``).
VARIANTS: dict[str, VitSpec] = {
    "vits14": _official(384, 12, 6),
    "vitb14": _official(768, 12, 12),
    "vitl14": _official(1024, 24, 16),
    "vitg14": _official(1536, 40, 24, "swiglufused"),
    "vits14_reg": _official(384, 12, 6, reg=True),
    "vitb14_reg": _official(768, 12, 12, reg=True),
    "vitl14_reg": _official(1024, 24, 16, reg=True),
    "vitg14_reg": _official(1536, 40, 24, "swiglufused", reg=True),
}


def checkpoint_file_name(variant: str) -> str:
    """Official backbone file name, e.g. ``dinov2_vits14_pretrain.pth``."""
    base = variant.replace("_reg", "_reg4")
    return f"dinov2_{base}_pretrain.pth"


def head_file_name(variant: str) -> str:
    """Official ADE20K linear head file name, e.g. ``dinov2_vits14_ade20k_linear_head.pth``."""
    base = variant.replace("_reg", "_reg4")
    return f"dinov2_{base}_ade20k_linear_head.pth"


# ------------------------------------------------------------------------------------------------
# Modules (parameter names follow the official checkpoints)
# ------------------------------------------------------------------------------------------------
class PatchEmbed(nn.Module):
    """Non-overlapping patches -> tokens: (B, 3, H, W) -> (B, H/14 * W/14, D)."""

    def __init__(self, patch_size: int, embed_dim: int) -> None:
        super().__init__()
        self.patch_size = patch_size
        self.proj = nn.Conv2d(3, embed_dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        _, _, h, w = x.shape
        if h % self.patch_size or w % self.patch_size:
            raise ValueError(f"input {h}x{w} is not a multiple of the patch size {self.patch_size}")
        return self.proj(x).flatten(2).transpose(1, 2)


class Attention(nn.Module):
    def __init__(self, dim: int, num_heads: int) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.scale = (dim // num_heads) ** -0.5
        self.qkv = nn.Linear(dim, dim * 3, bias=True)
        self.proj = nn.Linear(dim, dim, bias=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, t, c = x.shape
        qkv = self.qkv(x).reshape(b, t, 3, self.num_heads, c // self.num_heads)
        qkv = qkv.permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]
        sdpa = getattr(F, "scaled_dot_product_attention", None)
        if sdpa is not None:
            out = sdpa(q, k, v)
        else:  # torch < 2.0
            attn = torch.softmax((q * self.scale) @ k.transpose(-2, -1), dim=-1)
            out = attn @ v
        return self.proj(out.transpose(1, 2).reshape(b, t, c))


class LayerScale(nn.Module):
    def __init__(self, dim: int, init_values: float = 1.0) -> None:
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), float(init_values)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.gamma


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(self.act(self.fc1(x)))


class SwiGLUFFNFused(nn.Module):
    """SwiGLU feed-forward with the two input projections fused in ``w12`` (ViT-g)."""

    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.w12 = nn.Linear(dim, 2 * hidden)
        self.w3 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x1, x2 = self.w12(x).chunk(2, dim=-1)
        return self.w3(F.silu(x1) * x2)


class Block(nn.Module):
    def __init__(self, spec: VitSpec) -> None:
        super().__init__()
        d = spec.embed_dim
        self.norm1 = nn.LayerNorm(d, eps=1e-6)
        self.attn = Attention(d, spec.num_heads)
        self.ls1 = LayerScale(d)
        self.norm2 = nn.LayerNorm(d, eps=1e-6)
        ffn: Callable[[int, int], nn.Module] = Mlp if spec.ffn == "mlp" else SwiGLUFFNFused
        self.mlp = ffn(d, spec.ffn_hidden)
        self.ls2 = LayerScale(d)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.ls1(self.attn(self.norm1(x)))
        return x + self.ls2(self.mlp(self.norm2(x)))


class DinoVisionTransformer(nn.Module):
    """A DINOv2 backbone; :meth:`forward_patch_grid` gives the normed patch tokens on their grid."""

    def __init__(self, spec: VitSpec) -> None:
        super().__init__()
        self.spec = spec
        d = spec.embed_dim
        self.patch_size = spec.patch_size
        self.num_register_tokens = spec.num_register_tokens
        self.patch_embed = PatchEmbed(spec.patch_size, d)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, d))
        self.pos_embed = nn.Parameter(torch.zeros(1, spec.num_patches + 1, d))
        if spec.num_register_tokens:
            self.register_tokens = nn.Parameter(torch.zeros(1, spec.num_register_tokens, d))
        else:
            self.register_tokens = None
        self.blocks = nn.ModuleList([Block(spec) for _ in range(spec.depth)])
        self.norm = nn.LayerNorm(d, eps=1e-6)
        self.mask_token = nn.Parameter(torch.zeros(1, d))
        nn.init.trunc_normal_(self.pos_embed, std=0.02)
        nn.init.normal_(self.cls_token, std=1e-6)
        if self.register_tokens is not None:
            nn.init.normal_(self.register_tokens, std=1e-6)

    def interpolate_pos_encoding(self, num_tokens: int, rows_px: int, cols_px: int,
                                 dtype: torch.dtype) -> torch.Tensor:
        """Positional embeddings (1, 1 + rows * cols, D) for an input of rows_px x cols_px."""
        n = self.pos_embed.shape[1] - 1
        if num_tokens - 1 == n and rows_px == cols_px:
            return self.pos_embed
        pos = self.pos_embed.float()
        cls_pos, patch_pos = pos[:, :1], pos[:, 1:]
        d = pos.shape[-1]
        m = int(math.sqrt(n))
        if m * m != n:
            raise ValueError(f"pos_embed holds {n} patch positions, not a square grid")
        rows, cols = rows_px // self.patch_size, cols_px // self.patch_size
        kwargs: dict = {}
        off = self.spec.interpolate_offset
        if off:
            # The official models' historical offset: a scale factor of (n + 0.1) / m.
            kwargs["scale_factor"] = (float(rows + off) / m, float(cols + off) / m)
        else:
            kwargs["size"] = (rows, cols)
        patch_pos = F.interpolate(
            patch_pos.reshape(1, m, m, d).permute(0, 3, 1, 2),
            mode="bicubic",
            antialias=self.spec.interpolate_antialias,
            **kwargs,
        )
        if tuple(patch_pos.shape[-2:]) != (rows, cols):
            raise RuntimeError(f"interpolated pos_embed {tuple(patch_pos.shape[-2:])} != "
                               f"{(rows, cols)}")
        patch_pos = patch_pos.permute(0, 2, 3, 1).reshape(1, rows * cols, d)
        return torch.cat((cls_pos, patch_pos), dim=1).to(dtype)

    def prepare_tokens(self, x: torch.Tensor) -> torch.Tensor:
        b, _, rows_px, cols_px = x.shape
        t = self.patch_embed(x)
        t = torch.cat((self.cls_token.expand(b, -1, -1).to(t.dtype), t), dim=1)
        t = t + self.interpolate_pos_encoding(t.shape[1], rows_px, cols_px, t.dtype)
        if self.register_tokens is not None:
            t = torch.cat((t[:, :1], self.register_tokens.expand(b, -1, -1).to(t.dtype), t[:, 1:]),
                          dim=1)
        return t

    def forward_features(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """As the official ``forward_features``: normed cls and patch tokens, and pre-norm."""
        t = self.prepare_tokens(x)
        for blk in self.blocks:
            t = blk(t)
        t_norm = self.norm(t)
        return {
            "x_norm_clstoken": t_norm[:, 0],
            "x_norm_regtokens": t_norm[:, 1:self.num_register_tokens + 1],
            "x_norm_patchtokens": t_norm[:, self.num_register_tokens + 1:],
            "x_prenorm": t,
        }

    def forward_patch_grid(self, x: torch.Tensor) -> torch.Tensor:
        """Normed patch tokens (B, H/14, W/14, D) of images (B, 3, H, W); H, W multiples of 14."""
        b, _, rows_px, cols_px = x.shape
        tokens = self.forward_features(x)["x_norm_patchtokens"]
        return tokens.reshape(b, rows_px // self.patch_size, cols_px // self.patch_size, -1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_features(x)["x_norm_clstoken"]


def build_model(spec: VitSpec | str) -> DinoVisionTransformer:
    """A backbone with freshly initialised (random) weights."""
    if isinstance(spec, str):
        spec = variant_spec(spec)
    return DinoVisionTransformer(spec)


def variant_spec(variant: str) -> VitSpec:
    try:
        return VARIANTS[variant]
    except KeyError:
        valid = ", ".join(VARIANTS)
        raise KeyError(f"unknown DINOv2 variant {variant!r}; valid: {valid}") from None


def expected_state_dict_shapes(spec: VitSpec) -> dict[str, tuple[int, ...]]:
    """Keys and shapes of an official checkpoint for ``spec`` (what strict loading requires)."""
    d, p = spec.embed_dim, spec.patch_size
    h = spec.ffn_hidden
    shapes: dict[str, tuple[int, ...]] = {
        "cls_token": (1, 1, d),
        "pos_embed": (1, spec.num_patches + 1, d),
    }
    if spec.num_register_tokens:
        shapes["register_tokens"] = (1, spec.num_register_tokens, d)
    shapes["mask_token"] = (1, d)
    shapes["patch_embed.proj.weight"] = (d, 3, p, p)
    shapes["patch_embed.proj.bias"] = (d,)
    for i in range(spec.depth):
        b = f"blocks.{i}."
        shapes[b + "norm1.weight"] = (d,)
        shapes[b + "norm1.bias"] = (d,)
        shapes[b + "attn.qkv.weight"] = (3 * d, d)
        shapes[b + "attn.qkv.bias"] = (3 * d,)
        shapes[b + "attn.proj.weight"] = (d, d)
        shapes[b + "attn.proj.bias"] = (d,)
        shapes[b + "ls1.gamma"] = (d,)
        shapes[b + "norm2.weight"] = (d,)
        shapes[b + "norm2.bias"] = (d,)
        if spec.ffn == "mlp":
            shapes[b + "mlp.fc1.weight"] = (h, d)
            shapes[b + "mlp.fc1.bias"] = (h,)
            shapes[b + "mlp.fc2.weight"] = (d, h)
            shapes[b + "mlp.fc2.bias"] = (d,)
        else:
            shapes[b + "mlp.w12.weight"] = (2 * h, d)
            shapes[b + "mlp.w12.bias"] = (2 * h,)
            shapes[b + "mlp.w3.weight"] = (d, h)
            shapes[b + "mlp.w3.bias"] = (d,)
        shapes[b + "ls2.gamma"] = (d,)
    shapes["norm.weight"] = (d,)
    shapes["norm.bias"] = (d,)
    return shapes


def _layout_summary(spec: VitSpec) -> str:
    shapes = expected_state_dict_shapes(spec)
    head = [k for k in shapes if not k.startswith("blocks.")]
    block0 = [k for k in shapes if k.startswith("blocks.0.")]
    parts = [f"{k} {shapes[k]}" for k in head] + [f"{k} {shapes[k]}" for k in block0]
    return (f"{len(shapes)} tensors: " + ", ".join(parts)
            + f", ... likewise for blocks.1..{spec.depth - 1}")


def load_backbone(path: str | Path, spec: VitSpec | str, sha256: str = ""
                  ) -> DinoVisionTransformer:
    """A backbone with the official checkpoint at ``path`` loaded with ``strict=True``.

    ``sha256`` (when given) is checked before ``torch.load`` reads the file; then
    ``torch.load(..., weights_only=True)``. Missing, unreadable or mismatched files, and tensors
    holding NaN or Inf, raise :class:`WeightsError` (naming the expected keys and shapes, or the
    first bad tensor).
    """
    if isinstance(spec, str):
        spec = variant_spec(spec)
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"DINOv2 checkpoint {str(path)!r} not found (weights cannot be "
                           f"downloaded here). Expected {_layout_summary(spec)}")
    check_sha256(path, sha256, "DINOv2 checkpoint")
    try:
        sd = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise WeightsError(f"cannot read DINOv2 checkpoint {str(path)!r}: {exc}. Expected a "
                           f"state dict with {_layout_summary(spec)}") from exc
    if isinstance(sd, dict) and "model" in sd and isinstance(sd["model"], dict):
        sd = sd["model"]
    if not isinstance(sd, dict) or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        raise WeightsError(f"{path}: expected a flat state dict of tensors. Expected "
                           f"{_layout_summary(spec)}")
    expected = expected_state_dict_shapes(spec)
    missing = [k for k in expected if k not in sd]
    unexpected = [k for k in sd if k not in expected]
    wrong = [k for k in expected if k in sd and tuple(sd[k].shape) != expected[k]]
    if missing or unexpected or wrong:
        details = []
        if missing:
            more = " ..." if len(missing) > 8 else ""
            details.append(f"missing {len(missing)}: {missing[:8]}{more}")
        if unexpected:
            details.append(f"unexpected {len(unexpected)}: {unexpected[:8]}"
                           f"{' ...' if len(unexpected) > 8 else ''}")
        for k in wrong[:8]:
            details.append(f"{k} has shape {tuple(sd[k].shape)}, expected {expected[k]}")
        raise WeightsError(f"{path}: does not match DINOv2 {spec}: " + "; ".join(details)
                           + f". Expected {_layout_summary(spec)}")
    _refuse_non_finite({k: sd[k] for k in expected}, path, "DINOv2 checkpoint")
    model = DinoVisionTransformer(spec)
    model.load_state_dict(sd, strict=True)
    return model.eval()


def save_backbone(model: DinoVisionTransformer, path: str | Path) -> Path:
    """Write a backbone's state dict in the official layout (a flat dict of tensors)."""
    path = Path(path)
    torch.save({k: v.detach().cpu() for k, v in model.state_dict().items()}, str(path))
    return path


# ------------------------------------------------------------------------------------------------
# The extractor
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Dinov2Config:
    """Configuration of the ``dinov2`` extractor."""

    variant: str = "vits14"  #: one of VARIANTS
    weights_path: str = ""  #: official backbone checkpoint (dinov2_<variant>_pretrain.pth)
    head_path: str = ""  #: official ADE20K linear head (dinov2_<variant>_ade20k_linear_head.pth)
    device: str = "cpu"  #: "cpu", "cuda" or "cuda:<i>"
    half_precision: bool = True  #: fp16 weights and activations on CUDA (ignored on CPU)
    input_scale: float = 1.0  #: images are resized by this factor before padding to 14 px
    #: short image side after resizing [px], a multiple of 14 (0 = ``input_scale`` applies);
    #: 224 makes a 640x360 frame 398x224 (16 x 29 patches), about 2.6x fewer than at full size
    input_size_px: int = 0
    batch_size: int = 8  #: frames per forward pass in extract_batch
    num_threads: int = 0  #: torch CPU threads (0 = leave torch's setting)
    #: SHA-256 (hex) the weights / head file must have, checked before torch.load; "" = no check
    weights_sha256: str = ""
    head_sha256: str = ""

    def __post_init__(self) -> None:
        check(self.variant in VARIANTS, f"variant must be one of {list(VARIANTS)}")
        check(self.device == "cpu" or self.device.startswith("cuda"),
              "device must be 'cpu' or 'cuda[:i]'")
        check(0.05 <= self.input_scale <= 8.0, "input_scale must be in [0.05, 8]")
        check(isinstance(self.input_size_px, int) and self.input_size_px >= 0
              and self.input_size_px % PATCH_SIZE == 0,
              f"{param_name('input_size_px')} must be 0 or a positive multiple of {PATCH_SIZE} "
              f"px, got {self.input_size_px!r}")
        check(not (self.input_size_px and self.input_scale != 1.0),
              "give dinov2/input_size_px or dinov2/input_scale, not both")
        for name in ("weights_sha256", "head_sha256"):
            value = getattr(self, name)
            check(isinstance(value, str) and (not value or bool(_SHA256.match(
                value.strip().lower()))),
                f"{param_name(name)} must be empty or 64 hex digits (sha256sum's output), got "
                f"{value!r}")
        check(self.batch_size >= 1, "batch_size must be >= 1")
        check(self.num_threads >= 0, "num_threads must be >= 0")


def centre_padding(size: int, multiple: int = PATCH_SIZE) -> tuple[int, int]:
    """(before, after) padding that makes ``size`` a multiple, split as the official code does."""
    pad = -size % multiple
    return pad // 2, pad - pad // 2


class Dinov2Extractor:
    """DINOv2 patch features (normed patch tokens) and the ADE20K linear head's patch logits.

    Images are normalised with ImageNet statistics, resized by ``input_scale``, centre-padded
    with zeros (in normalised units) to multiples of 14 and passed through the backbone on
    ``device`` (fp16 on CUDA when ``half_precision``).
    """

    name = "dinov2"

    def __init__(self, config: Dinov2Config, model: DinoVisionTransformer | None = None,
                 head_module: nn.Module | None = None) -> None:
        self.config = config
        spec = variant_spec(config.variant)
        if model is None:
            if not config.weights_path:
                raise WeightsError(
                    f"dinov2: {param_name('weights_path')} is empty; give the path of the "
                    f"official {checkpoint_file_name(config.variant)} (download: "
                    f"docs/perception.md)")
            try:
                model = load_backbone(config.weights_path, spec, config.weights_sha256)
            except WeightsError as exc:
                raise WeightsError(f"dinov2: {param_name('weights_path')}: {exc}") from exc
        if head_module is None:
            if not config.head_path:
                raise WeightsError(
                    f"dinov2: {param_name('head_path')} is empty; give the path of the official "
                    f"{head_file_name(config.variant)} (mmseg checkpoint with decode_head.bn.* "
                    f"and decode_head.conv_seg.*; download: docs/perception.md)")
            try:
                if Path(config.head_path).is_file():
                    check_sha256(config.head_path, config.head_sha256, "ADE20K head file")
                head_module = load_bn_conv_head(config.head_path, model.spec.embed_dim)
                _refuse_non_finite(dict(head_module.state_dict()), config.head_path,
                                   "ADE20K head file")
            except ValueError as exc:  # HeadFileError, WeightsError
                raise WeightsError(f"dinov2: {param_name('head_path')}: {exc}") from exc
        if model.spec.embed_dim != head_module.conv_seg.in_channels:
            raise WeightsError(f"dinov2: head expects {head_module.conv_seg.in_channels}-dim "
                               f"features, the backbone gives {model.spec.embed_dim}")
        if config.num_threads:
            torch.set_num_threads(config.num_threads)
        if config.device.startswith("cuda") and not torch.cuda.is_available():
            raise RuntimeError(f"dinov2: device {config.device!r} requested but CUDA is not "
                               "available")
        self.device = torch.device(config.device)
        self.dtype = (torch.float16 if self.device.type == "cuda" and config.half_precision
                      else torch.float32)
        head_name = Path(config.head_path).name if config.head_path else "in-memory head"
        self._head = head_module.eval().to("cpu", torch.float32).to_linear_head(name=head_name)
        self.model = model.eval().to(self.device, self.dtype)
        self.head_module = head_module.eval().to(self.device, self.dtype)
        self._mean = torch.tensor(IMAGENET_MEAN, device=self.device).view(1, 3, 1, 1) * 255.0
        self._std = torch.tensor(IMAGENET_STD, device=self.device).view(1, 3, 1, 1) * 255.0
        self._lock = threading.Lock()

    @classmethod
    def from_modules(cls, model: DinoVisionTransformer, head_module: nn.Module,
                     config: Dinov2Config | None = None) -> Dinov2Extractor:
        """An extractor around in-memory modules (tests, benchmarks); they are moved to the
        configured device and dtype in place."""
        return cls(config or Dinov2Config(), model=model, head_module=head_module)

    @property
    def head(self) -> LinearHead:
        return self._head

    @property
    def feature_dim(self) -> int:
        return self.model.spec.embed_dim

    def input_geometry(self, height: int, width: int) -> tuple[int, int, tuple[int, int, int, int]]:
        """(resized H, resized W, (pad_top, pad_bottom, pad_left, pad_right)) for an image."""
        short = self.config.input_size_px
        s = self.config.input_scale
        if short:  # the short side becomes exactly input_size_px (a multiple of 14)
            k = short / min(height, width)
            rh = short if height <= width else max(1, round(height * k))
            rw = short if width < height else max(1, round(width * k))
        elif s == 1.0:
            rh, rw = height, width
        else:
            rh, rw = max(1, round(height * s)), max(1, round(width * s))
        top, bottom = centre_padding(rh)
        left, right = centre_padding(rw)
        return rh, rw, (top, bottom, left, right)

    def preprocess(self, rgb: np.ndarray) -> torch.Tensor:
        """(B, H, W, 3) uint8 -> normalised, resized, padded (B, 3, H', W') on the device."""
        x = torch.from_numpy(np.ascontiguousarray(rgb)).to(self.device, non_blocking=True)
        x = x.permute(0, 3, 1, 2).float()
        x = (x - self._mean) / self._std
        rh, rw, (top, bottom, left, right) = self.input_geometry(rgb.shape[1], rgb.shape[2])
        if (rh, rw) != (rgb.shape[1], rgb.shape[2]):
            x = F.interpolate(x, size=(rh, rw), mode="bilinear", align_corners=False,
                              antialias=rh < rgb.shape[1])
        if top or bottom or left or right:
            x = F.pad(x, (left, right, top, bottom))
        return x.to(self.dtype)

    def _patch_features(self, x: torch.Tensor, image_size: tuple[int, int]) -> list[PatchFeatures]:
        grid = self.model.forward_patch_grid(x)  # (B, h, w, D)
        logits = self.head_module(grid.permute(0, 3, 1, 2)).permute(0, 2, 3, 1)
        feats_np = grid.float().cpu().numpy()
        logits_np = logits.float().cpu().numpy()
        h_img, w_img = image_size
        rh, rw, (top, _, left, _) = self.input_geometry(h_img, w_img)
        scale = rw / w_img
        stride = PATCH_SIZE / scale
        offset = (-left / scale, -top / scale)
        return [PatchFeatures(feats_np[i], stride, image_size, offset, logits_np[i])
                for i in range(feats_np.shape[0])]

    def extract(self, frame: CameraFrame) -> PatchFeatures:
        """Patch features (h, w, N) and patch logits (h, w, 150) of one frame."""
        return self.extract_batch([frame])[0]

    def extract_batch(self, frames: Sequence[CameraFrame]) -> list[PatchFeatures]:
        """Frames of equal size go through the backbone ``batch_size`` at a time."""
        out: list[PatchFeatures | None] = [None] * len(frames)
        by_size: dict[tuple[int, int], list[int]] = {}
        for i, f in enumerate(frames):
            rgb = np.asarray(f.rgb)
            if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
                raise ValueError(f"dinov2: frame {i}: rgb must be (H, W, 3) uint8, got "
                                 f"{rgb.shape} {rgb.dtype}")
            h, w = rgb.shape[:2]
            by_size.setdefault((h, w), []).append(i)
        with self._lock, torch.inference_mode():
            for size, idx in by_size.items():
                for s in range(0, len(idx), self.config.batch_size):
                    chunk = idx[s:s + self.config.batch_size]
                    rgb = np.stack([np.asarray(frames[i].rgb) for i in chunk])
                    pfs = self._patch_features(self.preprocess(rgb), size)
                    for i, pf in zip(chunk, pfs):
                        out[i] = pf
        return out  # type: ignore[return-value]
