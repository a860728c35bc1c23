"""The ``simulated`` extractor: model-like features from ground-truth labels and depth.

For the simulator and tests: it reads a :class:`~segue.frames.CameraFrame`'s ADE20K label image
and depth and emits N-dim features on a stride-14 patch grid (as DINOv2) together with its own
:class:`~segue.perception.heads.LinearHead`, such that the head's predictions behave like a real
model's. The model (documented with its calibration in docs/perception.md):

* Every class k has a unit *code* ``c_k`` in R^N (seeded). Classes in a confusion group (e.g.
  cabinet / wardrobe / shelf / chest of drawers / bookcase) share a group direction: the cosine
  between their codes is ``confusion_similarity``, so their logits never separate by more than
  ``signal_logit * (1 - similarity)`` and their entropy cannot fall to zero however often they
  are seen. The head is ``g(x) = C x`` (C stacks the codes; no bias).
* A pixel of class c seen with *view quality* q in [0, 1] contributes ``signal_logit * q * c_c``.
  ``q = q_distance * q_angle * q_border`` with ``q_distance = 1 / (1 + (d / distance_half_m)^2)``
  (d the depth along the optical axis), ``q_angle = cos(incidence)^angle_exponent`` (incidence
  between the viewing ray and the surface normal estimated from the depth image) and
  ``q_border`` rising from ``border_min_quality`` at the image edge to 1 at ``border_fraction``
  of the shorter image side inside. Void pixels and pixels without depth contribute nothing.
* A patch's feature is the mean contribution of its pixels (so object boundaries blur across a
  patch, as with a ViT), scaled by ``1 + confidence_jitter * eta`` and plus ``noise_std * eps``,
  with eta ~ N(0, 1) and eps ~ N(0, I_N) drawn anew for every patch of every frame. Both are
  zero-mean, so they average out when views are fused; the entropy is convex in the signal's
  amplitude, so a single view is on average less certain than the fused mean of several.

Since the codes have unit norm, the true class's logit is ``signal_logit * q * (1 + jitter)`` and
the noise adds ``N(0, noise_std^2)`` to every logit.

Instance errors: errors that do not average away from one viewpoint. The camera frame carries no
instance ids, so an *instance* is a class in a ``instance_size_m`` cell of the map's (x, y) plane
(the patch's dominant class and the cell of its mean-depth point); every instance is hashed from
(class, cell, seed), the same in every frame:

* a *viewpoint bias* per instance: unit-variance random feature vectors at anchor viewpoints
  (every ``bias_azimuth_spacing_rad`` of viewing direction around the object and every factor
  ``bias_distance_factor`` of distance), blended with the square roots of bilinear weights and
  scaled by ``bias_std``: the same from one viewpoint (fusing frames from there does not remove
  it), decorrelated after one anchor spacing (fusing views from around the object does);
* *wrong instances* (``wrong_instance_fraction``): the instance's class is replaced by another
  one (of its confusion group if it has one), with the true class's confidence, from every view;
* *hard instances* (``hard_instance_fraction``): the true-class logit is capped at
  ``hard_max_logit``, an entropy floor that no number of views lowers.

The calibration (docs/perception.md, "Calibration to the paper") sets ``signal_logit`` on the
embedded apartment so that a full SeGuE exploration ends with fused feature cells near 0.4 nats,
the level every row of the paper's tables implies; test/python/test_simulated_extractor.py
checks the calibration targets.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Tuple

import numpy as np

from segue.camera import PinholeCamera
from segue.config import check
from segue.frames import CameraFrame
from segue.perception import ade20k
from segue.perception.base import PatchFeatures
from segue.perception.heads import LinearHead

if TYPE_CHECKING:  # numpy.typing needs numpy >= 1.20 at runtime; annotations only
    import numpy.typing as npt

#: Groups of ADE20K classes a real model confuses (a class belongs to at most one group).
DEFAULT_CONFUSION_GROUPS: tuple[tuple[str, ...], ...] = (
    ("cabinet", "wardrobe", "shelf", "chest of drawers", "bookcase"),
    ("chair", "armchair", "seat", "swivel chair", "stool"),
    ("table", "desk", "coffee table", "counter", "countertop", "kitchen island"),
    ("sofa", "bench", "ottoman"),
    ("painting", "poster", "bulletin board", "signboard"),
    ("curtain", "blind"),
    ("door", "screen door"),
    ("lamp", "light", "chandelier", "sconce"),
    ("television receiver", "computer", "monitor", "screen", "crt screen"),
    ("plant", "flower"),
    ("stove", "oven", "microwave", "dishwasher"),
    ("pillow", "cushion"),
)


@dataclass(frozen=True)
class SimulatedExtractorConfig:
    """Parameters of the simulated perception model (see the module docstring)."""

    feature_dim: int = 64  #: N
    seed: int = 0  #: class codes (hence the head) and the noise sequence
    stride_px: int = 14  #: patch edge [px]
    #: true-class logit of a perfect view (q = 1): the model's logit scale, the one parameter
    #: calibrated on data (the embedded apartment, LiDAR projection: fused feature cells near
    #: 0.4 nats, the paper's level; docs/perception.md). 12 gave 2.56 nats, 30 gave 0.51, 45 0.26
    signal_logit: float = 35.0
    confidence_jitter: float = 0.35  #: relative std of the signal amplitude per patch and frame
    noise_std: float = 1.0  #: per-dimension feature noise per patch and frame [logit units]
    distance_half_m: float = 3.5  #: depth at which q_distance = 0.5 [m]
    #: q_angle = cos(incidence) ** angle_exponent. 0.25: a floor 1.5 m ahead of the camera (0.55 m
    #: up, incidence 70 deg) keeps q_angle = 0.77; with 0.5 (0.59) the fused floor cells of every
    #: method stayed near 3.9 nats (a real model labels floors confidently at such angles)
    angle_exponent: float = 0.25
    border_fraction: float = 0.15  #: width of the border band, fraction of min(H, W)
    border_min_quality: float = 0.4  #: q_border at the image edge
    confusion_similarity: float = 0.8  #: cosine between codes of classes in one group
    confusion_groups: Tuple[Tuple[str, ...], ...] = DEFAULT_CONFUSION_GROUPS
    # --- errors that do not average away from one viewpoint (see "Instance errors" above) ---
    #: edge of the map-frame (x, y) cells that stand in for object instances [m]: an instance is
    #: (class, cell); 1 m is the footprint of the embedded apartment's furniture (beds, sofas,
    #: tables, cabinets are 0.5-2 m); 0 turns every instance error off
    instance_size_m: float = 1.0
    #: std of the per-instance viewpoint bias, in logit units per class (the same scale as
    #: ``noise_std``): a real model's errors on one object are correlated across frames from
    #: one viewpoint (the same crop, the same light), so they do not average away there
    bias_std: float = 1.0
    #: azimuth spacing of the bias's viewpoint anchors [rad]: the bias decorrelates fully over one
    #: spacing of viewing direction around the object (45 deg: an object's visible faces and
    #: silhouette change over about an eighth of a turn)
    bias_azimuth_spacing_rad: float = 0.7853981633974483
    #: ... and over this factor of distance (2: the object's patch count quarters; a new scale)
    bias_distance_factor: float = 2.0
    #: share of instances labelled wrong with full confidence (another class's code, from the
    #: instance's confusion group if it has one): DINOv2 ViT-S/14 + linear head reaches about
    #: 80 % pixel accuracy on ADE20K; part of the error is whole objects taken for a similar class
    wrong_instance_fraction: float = 0.05
    #: share of instances that are hard for the model (textureless, dark, reflective, clutter):
    #: their true-class logit never exceeds ``hard_max_logit``, however close and often they are
    #: seen, so their fused entropy has a floor (regions with aleatoric uncertainty, which the
    #: paper's convergence test exists for)
    hard_instance_fraction: float = 0.1
    #: 6 logits over 149 others at 0: p(true) = 0.73 at best, an entropy floor of about 1.9 nats
    hard_max_logit: float = 6.0
    compute_logits: bool = True  #: also return the head's logits on the patch grid

    def __post_init__(self) -> None:
        check(self.feature_dim >= 8, "feature_dim must be >= 8")
        check(self.stride_px >= 1, "stride_px must be >= 1")
        check(self.signal_logit > 0, "signal_logit must be > 0")
        check(self.noise_std >= 0, "noise_std must be >= 0")
        check(0 <= self.confidence_jitter < 1, "confidence_jitter must be in [0, 1)")
        check(self.distance_half_m > 0, "distance_half_m must be > 0")
        check(self.angle_exponent >= 0, "angle_exponent must be >= 0")
        check(0 <= self.border_fraction < 0.5, "border_fraction must be in [0, 0.5)")
        check(0 <= self.border_min_quality <= 1, "border_min_quality must be in [0, 1]")
        check(0 <= self.confusion_similarity < 1, "confusion_similarity must be in [0, 1)")
        check(self.instance_size_m >= 0, "instance_size_m must be >= 0 (0 = no instance errors)")
        check(self.bias_std >= 0, "bias_std must be >= 0")
        check(0 < self.bias_azimuth_spacing_rad <= 2 * np.pi,
              "bias_azimuth_spacing_rad must be in (0, 2 pi]")
        check(self.bias_distance_factor > 1, "bias_distance_factor must be > 1")
        check(0 <= self.wrong_instance_fraction <= 1, "wrong_instance_fraction must be in [0, 1]")
        check(0 <= self.hard_instance_fraction <= 1, "hard_instance_fraction must be in [0, 1]")
        check(self.hard_max_logit >= 0, "hard_max_logit must be >= 0")
        groups = tuple(tuple(g) for g in self.confusion_groups)
        seen: set[str] = set()
        names = set(ade20k.class_names())
        for g in groups:
            for name in g:
                check(name in names, f"confusion_groups: unknown ADE20K class {name!r}")
                check(name not in seen, f"confusion_groups: {name!r} is in two groups")
                seen.add(name)
        object.__setattr__(self, "confusion_groups", groups)


def class_codes(config: SimulatedExtractorConfig) -> np.ndarray:
    """The (150, N) unit class codes (seeded): the head's weight."""
    rng = np.random.default_rng([config.seed, 0])
    n, m = config.feature_dim, ade20k.NUM_CLASSES
    own = rng.standard_normal((m, n))
    own /= np.linalg.norm(own, axis=1, keepdims=True)
    codes = own.copy()
    rho = config.confusion_similarity
    for group in config.confusion_groups:
        shared = rng.standard_normal(n)
        shared /= np.linalg.norm(shared)
        for name in group:
            k = ade20k.class_index(name)
            codes[k] = np.sqrt(rho) * shared + np.sqrt(1.0 - rho) * own[k]
    codes /= np.linalg.norm(codes, axis=1, keepdims=True)
    return codes.astype(np.float32)


def surface_cosines(depth_m: np.ndarray, camera: PinholeCamera) -> np.ndarray:
    """|cos| of the angle between each pixel's viewing ray and the surface normal, from depth.

    Normals are the cross product of central differences of the back-projected points (one-sided
    at the image edge); pixels where they cannot be formed (missing depth around) get 1.
    """
    rays = _rays(camera)
    d = np.asarray(depth_m, dtype=np.float32)
    rx, ry = rays[..., 0], rays[..., 1]
    comps = [np.pad(c, 1, mode="edge") for c in (rx * d, ry * d, d)]
    du = [c[1:-1, 2:] - c[1:-1, :-2] for c in comps]
    dv = [c[2:, 1:-1] - c[:-2, 1:-1] for c in comps]
    nx = du[1] * dv[2] - du[2] * dv[1]
    ny = du[2] * dv[0] - du[0] * dv[2]
    nz = du[0] * dv[1] - du[1] * dv[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.abs(nx * rx + ny * ry + nz) / np.sqrt(
            (nx * nx + ny * ny + nz * nz) * (rx * rx + ry * ry + 1.0))
    return np.where(np.isfinite(cos), np.minimum(cos, 1.0), 1.0).astype(np.float32)


_RAY_CACHE: dict[PinholeCamera, np.ndarray] = {}
_BORDER_CACHE: dict[tuple, np.ndarray] = {}


def _border_factor(h: int, w: int, fraction: float, min_quality: float) -> np.ndarray:
    """(H, W) float32: min_quality at the image edge rising smoothly to 1 at ``fraction`` of the
    shorter side (cached per image size and parameters)."""
    key = (h, w, fraction, min_quality)
    f = _BORDER_CACHE.get(key)
    if f is None:
        band = fraction * min(h, w)
        u = np.arange(w, dtype=np.float32)
        v = np.arange(h, dtype=np.float32)
        du = np.minimum(u + 0.5, w - 0.5 - u)
        dv = np.minimum(v + 0.5, h - 0.5 - v)
        dist = np.minimum(du[None, :], dv[:, None])
        t = np.clip(dist / band, 0.0, 1.0)
        smooth = t * t * (3.0 - 2.0 * t)
        f = (min_quality + (1.0 - min_quality) * smooth).astype(np.float32)
        if len(_BORDER_CACHE) > 8:
            _BORDER_CACHE.clear()
        _BORDER_CACHE[key] = f
    return f


def _rays(camera: PinholeCamera) -> np.ndarray:
    """Unit-z rays (H, W, 3) float32 through the pixel centres, distortion removed."""
    rays = _RAY_CACHE.get(camera)
    if rays is None:
        if camera.has_distortion and hasattr(camera, "undistort_pixels"):
            u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
            xy = camera.undistort_pixels(np.stack([u.ravel(), v.ravel()], axis=1))
            rays = np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1)
            rays = rays.reshape(camera.height, camera.width, 3)
        else:
            rays = camera.pixel_rays()
        rays = rays.astype(np.float32)
        if len(_RAY_CACHE) > 8:
            _RAY_CACHE.clear()
        _RAY_CACHE[camera] = rays
    return rays


_BIAS_TABLE_ROWS = 8192  #: random vectors the viewpoint biases are drawn from (hashed)
_M1, _M2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


def _mix(x: npt.ArrayLike) -> np.ndarray:
    """splitmix64's finaliser on uint64 arrays (wrapping arithmetic): a seeded hash."""
    u = np.asarray(x, np.uint64)
    with np.errstate(over="ignore"):
        u = (u ^ (u >> np.uint64(30))) * _M1
        u = (u ^ (u >> np.uint64(27))) * _M2
    return u ^ (u >> np.uint64(31))


def _uniform(keys: np.ndarray, stream: int) -> np.ndarray:
    """A uniform [0, 1) number per key and stream."""
    return (_mix(keys ^ _mix(np.uint64(stream))) >> np.uint64(11)).astype(np.float64) / 2.0 ** 53


@dataclass
class _PatchLayout:
    """The stride-s patch grid of one image size (the same for every frame)."""

    pid: np.ndarray  #: (H, W) int64 patch index of each pixel (row-major patches)
    bins: np.ndarray  #: (H, W) int64 pid * (M + 1): the first class bin of each pixel's patch
    scale: np.ndarray  #: (P,) float64 signal_logit / pixels per patch


def patch_sums_reference(labels: np.ndarray, q: np.ndarray, depth: np.ndarray, pid: np.ndarray,
                         bins: np.ndarray | None = None
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The numpy formulation of the extractor's per-patch sums (what
    ``segue._core.simulated_patch_sums`` matches bit for bit): per patch, the sum of q per
    label (labels outside 0..M count as 0, void) as (P, M + 1) float64, and over the pixels with
    finite depth > 0 and q > 0 their count (P,) int64 and depth sum (P,) float64."""
    m = ade20k.NUM_CLASSES
    num_patches = int(pid.max()) + 1 if pid.size else 0
    cls = np.asarray(labels).astype(np.int64)
    bad = (cls < 0) | (cls > m)
    cls[bad] = 0  # out-of-range labels count as void
    if bins is None:
        bins = pid * (m + 1)
    sums = np.bincount((bins + cls).ravel(), weights=q.ravel(),
                       minlength=num_patches * (m + 1)).reshape(num_patches, m + 1)
    ok = np.isfinite(depth) & (depth > 0) & (q > 0)
    count = np.bincount(pid[ok], minlength=num_patches)
    dsum = np.bincount(pid[ok], weights=depth[ok], minlength=num_patches)
    return sums, count, dsum


@dataclass
class _Instances:
    """The instance of each patch of a frame that sees a class."""

    patches: np.ndarray  #: flat patch indices
    classes: np.ndarray  #: dominant (true) class of each
    keys: np.ndarray  #: uint64 instance hash (class, map cell, seed)
    azimuth_rad: np.ndarray  #: direction from the patch's point to the camera, map frame
    distance_m: np.ndarray  #: horizontal distance from the point to the camera


class SimulatedExtractor:
    """Seeded, model-like patch features from ground-truth labels and depth."""

    name = "simulated"

    def __init__(self, config: SimulatedExtractorConfig | None = None) -> None:
        self.config = config or SimulatedExtractorConfig()
        c = self.config
        self.codes = class_codes(c)
        self._head = LinearHead(self.codes, np.zeros(ade20k.NUM_CLASSES, np.float32),
                                name=f"simulated(seed={c.seed}, N={c.feature_dim})")
        self._frames = 0
        self._wrong: list[list[int]] | None = None
        self._layouts: dict[tuple, _PatchLayout] = {}
        self._bias_table = np.random.default_rng([c.seed, 2]).standard_normal(
            (_BIAS_TABLE_ROWS, c.feature_dim)).astype(np.float32)

    @property
    def head(self) -> LinearHead:
        return self._head

    @property
    def feature_dim(self) -> int:
        return self.config.feature_dim

    def reset(self) -> None:
        """Restart the noise sequence (the next frame gets the first frame's noise)."""
        self._frames = 0

    def view_quality(self, frame: CameraFrame, reference: bool = False) -> np.ndarray:
        """q in [0, 1] per pixel (H, W) float32; 0 where there is no depth.

        Distance and incidence terms in C++ (``segue._core.simulated_view_quality``); with
        ``reference`` the numpy formulation (the same numbers to float rounding, tested).
        """
        c = self.config
        depth = self._depth(frame)
        h, w = depth.shape
        from segue.perception.base import _core_module

        core = None if reference else _core_module()
        if core is not None:
            q = core.simulated_view_quality(np.ascontiguousarray(depth), _rays(frame.camera),
                                            float(c.distance_half_m), float(c.angle_exponent))
        else:
            with np.errstate(invalid="ignore"):
                q = 1.0 / (1.0 + (depth / c.distance_half_m) ** 2)
            q = np.where(np.isfinite(depth) & (depth > 0), q, 0.0).astype(np.float32)
            if c.angle_exponent > 0:
                q *= surface_cosines(depth, frame.camera) ** c.angle_exponent
        if c.border_fraction > 0 and c.border_min_quality < 1:
            q *= _border_factor(h, w, c.border_fraction, c.border_min_quality)
        return q

    def _depth(self, frame: CameraFrame) -> np.ndarray:
        if frame.depth_m is None:
            raise ValueError("simulated extractor: the frame has no depth_m")
        depth = np.asarray(frame.depth_m, dtype=np.float32)
        if depth.shape != (frame.camera.height, frame.camera.width):
            raise ValueError(f"simulated extractor: depth shape {depth.shape} does not match the "
                             f"camera ({frame.camera.height}, {frame.camera.width})")
        return depth

    def extract(self, frame: CameraFrame) -> PatchFeatures:
        """Patch features (h, w, N) (and logits (h, w, 150)) of one frame; needs labels + depth."""
        c = self.config
        if frame.labels is None:
            raise ValueError("simulated extractor: the frame has no ground-truth labels")
        labels = np.asarray(frame.labels)
        h, w = frame.camera.height, frame.camera.width
        if labels.shape != (h, w):
            raise ValueError(f"simulated extractor: labels shape {labels.shape} does not match "
                             f"the camera ({h}, {w})")
        q = self.view_quality(frame)
        s = c.stride_px
        ph, pw = -(-h // s), -(-w // s)
        layout = self._layout(h, w)
        # Per patch: sum over its pixels of q per class (column 0 = void, dropped), and the
        # count and depth sum of its pixels with depth and q > 0 (the instances' mean depth)
        sums, depth_count, depth_sum = self._patch_sums(labels, q, self._depth(frame), layout)
        hist = sums[:, 1:] * layout.scale[:, None]
        inst = (self._instances(frame, q, layout.pid, ph * pw, hist, depth_count, depth_sum)
                if c.instance_size_m > 0 else None)
        if inst is not None:
            self._instance_labels(hist, inst)
        feats = hist.astype(np.float32) @ self.codes
        if inst is not None and c.bias_std > 0:
            feats[inst.patches] += self._viewpoint_bias(inst)
        rng = np.random.default_rng([c.seed, 1, self._frames])
        self._frames += 1
        if c.confidence_jitter > 0:
            jitter = 1.0 + c.confidence_jitter * rng.standard_normal(feats.shape[0])
            feats *= jitter.astype(np.float32)[:, None]
        if c.noise_std > 0:
            feats += (c.noise_std * rng.standard_normal(feats.shape)).astype(np.float32)
        feats = feats.reshape(ph, pw, c.feature_dim)
        logits = self._head.logits(feats) if c.compute_logits else None
        return PatchFeatures(feats, float(s), (h, w), (0.0, 0.0), logits)

    # --- instance errors ---------------------------------------------------------------------

    def _layout(self, h: int, w: int) -> _PatchLayout:
        """The patch layout of an h x w image (cached: the same for every frame of a camera)."""
        c = self.config
        key = (h, w, c.stride_px, c.signal_logit)
        layout = self._layouts.get(key)
        if layout is None:
            s = c.stride_px
            ph, pw = -(-h // s), -(-w // s)
            pid = (np.arange(h) // s)[:, None] * pw + (np.arange(w) // s)[None, :]
            npix = np.bincount(pid.ravel(), minlength=ph * pw).astype(np.float64)
            layout = _PatchLayout(pid, pid * (ade20k.NUM_CLASSES + 1), c.signal_logit / npix)
            if len(self._layouts) > 8:
                self._layouts.clear()
            self._layouts[key] = layout
        return layout

    def _patch_sums(self, labels: np.ndarray, q: np.ndarray, depth: np.ndarray,
                    layout: _PatchLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(class sums (P, 151) float64, depth count (P,) int64, depth sum (P,) float64): one C++
        pass (``segue._core.simulated_patch_sums``) for uint16 labels, else
        :func:`patch_sums_reference` (the same bits: numpy's bincount)."""
        from segue.perception.base import _core_module

        core = _core_module() if labels.dtype == np.uint16 else None
        if core is None or not hasattr(core, "simulated_patch_sums"):
            return patch_sums_reference(labels, q, depth, layout.pid, layout.bins)
        return core.simulated_patch_sums(np.ascontiguousarray(labels), np.ascontiguousarray(q),
                                         np.ascontiguousarray(depth), int(self.config.stride_px),
                                         ade20k.NUM_CLASSES)

    def _instances(self, frame: CameraFrame, q: np.ndarray, pid: np.ndarray, num_patches: int,
                   hist: np.ndarray, depth_count: np.ndarray | None = None,
                   depth_sum: np.ndarray | None = None) -> _Instances | None:
        """The instance of each patch that sees something: its dominant class and the map-frame
        (x, y) cell of the patch's mean depth point (camera frame = map frame without a pose).
        ``depth_count`` / ``depth_sum``: per patch, the count and depth sum of its pixels with
        depth and q > 0 (computed here when not given)."""
        c = self.config
        patches = np.flatnonzero(hist.max(axis=1) > 0)
        if patches.size == 0:
            return None
        if depth_count is None or depth_sum is None:
            depth = self._depth(frame)
            ok = np.isfinite(depth) & (depth > 0) & (q > 0)
            depth_count = np.bincount(pid[ok], minlength=num_patches)
            depth_sum = np.bincount(pid[ok], weights=depth[ok], minlength=num_patches)
        cnt = depth_count[patches]
        dsum = depth_sum[patches]
        d = dsum / np.maximum(cnt, 1)
        rays = _rays(frame.camera)
        s = c.stride_px
        h, w = frame.camera.height, frame.camera.width
        pw = -(-w // s)
        v = np.minimum((patches // pw) * s + s // 2, h - 1)
        u = np.minimum((patches % pw) * s + s // 2, w - 1)
        p_cam = rays[v, u].astype(np.float64) * d[:, None]
        T = np.eye(4) if frame.T_map_cam is None else np.asarray(frame.T_map_cam, np.float64)
        p_map = p_cam @ T[:3, :3].T + T[:3, 3]
        cls = hist[patches].argmax(axis=1)
        cell = np.floor(p_map[:, :2] / c.instance_size_m).astype(np.int64)
        with np.errstate(over="ignore"):  # wrapping uint64 arithmetic is the hash
            key = _mix(_mix(cell[:, 0].astype(np.uint64) * np.uint64(0x9E3779B1)
                            ^ cell[:, 1].astype(np.uint64))
                       ^ (cls.astype(np.uint64) + np.uint64(1)) * np.uint64(0x85EBCA77)
                       ^ _mix(np.uint64(c.seed & 0xFFFFFFFF)))
        to_cam = T[:3, 3][None, :2] - p_map[:, :2]
        return _Instances(patches, cls, key, np.arctan2(to_cam[:, 1], to_cam[:, 0]),
                          np.maximum(np.hypot(to_cam[:, 0], to_cam[:, 1]), 0.05))

    def _instance_labels(self, hist: np.ndarray, inst: _Instances) -> None:
        """Wrong instances: their class's share of the patch moves to their wrong class; hard
        instances: their class's share is capped at ``hard_max_logit`` (in place)."""
        c = self.config
        rows, cls = inst.patches, inst.classes
        share = hist[rows, cls]
        wrong = _uniform(inst.keys, 1) < c.wrong_instance_fraction
        hard = _uniform(inst.keys, 2) < c.hard_instance_fraction
        if hard.any():
            hist[rows[hard], cls[hard]] = np.minimum(share[hard], c.hard_max_logit)
        if wrong.any():
            r, k = rows[wrong], cls[wrong]
            pick = _mix(inst.keys[wrong] ^ np.uint64(3))
            choices = self._wrong_choices
            other = np.array([choices[kk][int(pp % np.uint64(len(choices[kk])))]
                              for kk, pp in zip(k, pick)], np.int64)
            moved = hist[r, k].copy()
            hist[r, k] = 0.0
            hist[r, other] += moved

    @property
    def _wrong_choices(self) -> list[list[int]]:
        """Per class, the classes a wrong instance of it is taken for: the rest of its
        confusion group, else every other class."""
        if self._wrong is None:
            m = ade20k.NUM_CLASSES
            table = [[j for j in range(m) if j != k] for k in range(m)]
            for g in self.config.confusion_groups:
                idx = [ade20k.class_index(n) for n in g]
                for k in idx:
                    table[k] = [j for j in idx if j != k]
            self._wrong = table
        return self._wrong

    def _viewpoint_bias(self, inst: _Instances) -> np.ndarray:
        """(P, N) float32 per-instance bias that is the same from one viewpoint and decorrelates
        as the viewpoint moves: unit-variance random vectors at anchor viewpoints (azimuth every
        ``bias_azimuth_spacing_rad`` around the object, distance every factor
        ``bias_distance_factor``), blended with the square roots of bilinear weights (so the
        variance stays ``bias_std^2`` everywhere in between)."""
        c = self.config
        k = max(1, int(round(2 * np.pi / c.bias_azimuth_spacing_rad)))
        a = np.mod(inst.azimuth_rad, 2 * np.pi) * (k / (2 * np.pi))
        b = np.log(inst.distance_m) / np.log(c.bias_distance_factor)
        a0, b0 = np.floor(a), np.floor(b)
        ta, tb = a - a0, b - b0
        a0 = a0.astype(np.int64)
        b0 = b0.astype(np.int64)
        out = np.zeros((inst.patches.size, self.config.feature_dim), np.float32)
        for da, db, wgt in ((0, 0, (1 - ta) * (1 - tb)), (1, 0, ta * (1 - tb)),
                            (0, 1, (1 - ta) * tb), (1, 1, ta * tb)):
            anchor = (np.mod(a0 + da, k).astype(np.uint64) * np.uint64(0x27D4EB2F)
                      ^ (b0 + db + 64).astype(np.uint64) * np.uint64(0x165667B1))
            row = _mix(inst.keys ^ _mix(anchor)) % np.uint64(_BIAS_TABLE_ROWS)
            out += np.sqrt(wgt).astype(np.float32)[:, None] * self._bias_table[row.astype(np.int64)]
        return c.bias_std * out

    def extract_batch(self, frames: Sequence[CameraFrame]) -> list[PatchFeatures]:
        """One after another (the noise sequence follows the order given)."""
        return [self.extract(f) for f in frames]


def calibration_table(config: SimulatedExtractorConfig | None = None, frames: int = 32,
                      depths=(1.0, 1.5, 2.0, 3.0, 5.0, 7.0, 10.0), views=(1, 2, 4, 8),
                      classes=("wall", "cabinet")) -> dict:
    """Mean normalised entropy of the central 5 x 5 patches of a head-on wall, 320 x 240 camera
    with a 90 deg field of view: per class and depth for single views, and at 1.5 m for the
    mean of ``views`` fused frames. Also the share of central patches whose argmax is right."""
    cam = PinholeCamera.from_hfov(320, 240, np.pi / 2)
    gh, gw = -(-cam.height // 14), -(-cam.width // 14)
    centre = (slice(gh // 2 - 2, gh // 2 + 3), slice(gw // 2 - 2, gw // 2 + 3))
    out: dict = {"single": {}, "fused_1.5m": {}, "accuracy": {}}
    for cls in classes:
        ex = SimulatedExtractor(config)
        label = np.full((cam.height, cam.width), ade20k.class_index(cls) + 1, np.uint16)
        for d in depths:
            f = _centre_features(ex, cam, label, d, frames, centre)
            out["single"][(cls, d)] = float(ex.head.normalized_entropy(f).mean())
            out["accuracy"][(cls, d)] = float(
                (ex.head.logits(f).argmax(-1) == ade20k.class_index(cls)).mean())
        f = _centre_features(ex, cam, label, 1.5, frames, centre)
        for n in views:
            fused = f[:(frames // n) * n].reshape(frames // n, n, *f.shape[1:]).mean(axis=1)
            out["fused_1.5m"][(cls, n)] = float(ex.head.normalized_entropy(fused).mean())
    return out


def _centre_features(ex, cam, label, depth, frames, centre) -> np.ndarray:
    f = CameraFrame(np.zeros((cam.height, cam.width, 3), np.uint8), cam, 0.0,
                    np.full((cam.height, cam.width), depth, np.float32), label)
    return np.stack([ex.extract(f).features[centre] for _ in range(frames)])


def _orbit_frame(cam: PinholeCamera, label: np.ndarray, depth_m: float, azimuth_rad: float,
                 centre_xy=(0.5, 0.5)) -> CameraFrame:
    """A head-on view of a surface at ``centre_xy`` (map frame) from ``depth_m`` away at
    ``azimuth_rad`` around it (the optical axis points at it; the depth image is that of a
    surface facing the camera, so only the viewpoint changes, not the incidence)."""
    cx = centre_xy[0] + depth_m * np.cos(azimuth_rad)
    cy = centre_xy[1] + depth_m * np.sin(azimuth_rad)
    z = -np.array([np.cos(azimuth_rad), np.sin(azimuth_rad), 0.0])  # optical axis, to origin
    y = np.array([0.0, 0.0, -1.0])  # image down = map down
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, (cx, cy, 0.5)
    return CameraFrame(np.zeros((cam.height, cam.width, 3), np.uint8), cam, 0.0,
                       np.full((cam.height, cam.width), depth_m, np.float32), label,
                       T_map_cam=T)


def viewpoint_table(config: SimulatedExtractorConfig | None = None, depth_m: float = 1.5,
                    changes_deg=(0, 5, 10, 20, 30, 45, 60, 90, 180), views=(1, 2, 4, 8, 16),
                    cls: str = "wall", frames: int = 24) -> dict:
    """How the instance errors behave with the viewpoint (central 5 x 5 patches of a surface
    orbited at ``depth_m``):

    * ``bias_correlation[deg]``: correlation of the bias part of the features between two views
      ``deg`` apart (noise and jitter off);
    * ``same_viewpoint[n]`` / ``spread_viewpoints[n]``: mean entropy [nats] of the fused mean of
      n views all from one viewpoint, or n views spread evenly over a half turn (45 deg or
      more apart where n <= 4);
    * ``single_view``: the mean entropy [nats] of one view (all instances: right, wrong, hard).
    """
    import dataclasses

    cfg = config or SimulatedExtractorConfig()
    cam = PinholeCamera.from_hfov(320, 240, np.pi / 2)
    label = np.full((cam.height, cam.width), ade20k.class_index(cls) + 1, np.uint16)
    gh, gw = -(-cam.height // 14), -(-cam.width // 14)
    centre = (slice(gh // 2 - 2, gh // 2 + 3), slice(gw // 2 - 2, gw // 2 + 3))
    quiet = dataclasses.replace(cfg, noise_std=0.0, confidence_jitter=0.0,
                                wrong_instance_fraction=0.0, hard_instance_fraction=0.0)
    qb = SimulatedExtractor(quiet)
    nob = SimulatedExtractor(dataclasses.replace(quiet, bias_std=0.0))
    out: dict = {"bias_correlation": {}, "same_viewpoint": {}, "spread_viewpoints": {},
                 "single_view": 0.0}

    # object k sits at the centre of instance cell (k, 0): every start is another instance
    def at(k):
        return (k * cfg.instance_size_m + 0.5 * cfg.instance_size_m,
                0.5 * cfg.instance_size_m)

    def bias(az, k):
        f = _orbit_frame(cam, label, depth_m, az, at(k))
        return (qb.extract(f).features[centre] - nob.extract(f).features[centre]).reshape(-1)

    starts = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    base = [bias(a, k) for k, a in enumerate(starts)]
    for deg in changes_deg:
        moved = [bias(a + np.deg2rad(deg), k) for k, a in enumerate(starts)]
        a, b = np.concatenate(base), np.concatenate(moved)
        out["bias_correlation"][deg] = float(np.corrcoef(a, b)[0, 1])
    ex = SimulatedExtractor(cfg)
    starts = np.linspace(0, 2 * np.pi, frames, endpoint=False)
    for n in views:
        same, spread = [], []
        for k, a0 in enumerate(starts):
            fs = [ex.extract(_orbit_frame(cam, label, depth_m, a0, at(k))).features[centre]
                  for _ in range(n)]
            same.append(ex.head.entropy_nats(np.mean(fs, axis=0)).mean())
            fs = [ex.extract(_orbit_frame(cam, label, depth_m, a0 + j * np.pi / n, at(k)))
                  .features[centre] for j in range(n)]
            spread.append(ex.head.entropy_nats(np.mean(fs, axis=0)).mean())
        out["same_viewpoint"][n] = float(np.mean(same))
        out["spread_viewpoints"][n] = float(np.mean(spread))
    out["single_view"] = out["same_viewpoint"].get(1, float("nan"))
    return out


def calibration_episode(config: SimulatedExtractorConfig | None = None, seed: int = 0,
                        method: str = "segue-us", projection: str = "lidar",
                        max_sim_time_s: float = 900.0, keep: dict | None = None) -> dict:
    """The calibration target's measurement: a full exploration of the embedded apartment
    (never the paper's worlds) and the mean entropy [nats] of its fused feature cells, h.
    Also the share of feature cells whose argmax is wrong is not known here (no ground truth
    per cell); reported: C, E, h, per-cell entropy quantiles, the ending and the episode's
    length."""
    import dataclasses

    from segue.episode import EpisodeConfig, run_episode
    from segue.mapping.metrics import summary

    params = {} if config is None else {f.name: getattr(config, f.name)
                                        for f in dataclasses.fields(config)
                                        if f.name != "seed"}
    cfg = EpisodeConfig(max_sim_time_s=max_sim_time_s, projection=projection,
                        extractor_params=params)
    r = run_episode("embedded", method, cfg, seed=seed)
    if keep is not None:
        keep["trajectory"], keep["occupancy"] = r.trajectory, r.occupancy
    r.semantic_map.align_to(r.occupancy.geometry)
    m = summary(r.semantic_map, r.occupancy)
    known = r.occupancy.known_mask()
    has = r.semantic_map.feature_mask() & known
    ent = r.semantic_map.entropy_nats()[has].astype(np.float64)
    return {"method": method, "seed": seed, "projection": projection,
            "coverage": m["coverage"], "average_entropy_nats": m["average_entropy_nats"],
            "feature_entropy_nats": float(ent.mean()) if ent.size else float("nan"),
            "feature_entropy_quantiles_nats": [float(v) for v in
                                               np.quantile(ent, (0.1, 0.5, 0.9))]
            if ent.size else [],
            "termination": r.termination, "sim_time_s": r.sim_time_s,
            "path_length_m": r.path_length_m, "wall_s": r.timings_s.get("total")}


def replay_feature_entropy(trajectory: np.ndarray, occupancy, configs: dict, seed: int = 0,
                           camera_period_s: float = 0.2, world=None) -> dict:
    """h (the mean entropy [nats] of the known cells holding a feature) of several sensor
    configurations on one fixed exploration: the camera and the LiDAR are rendered again along
    ``trajectory`` ((T, 4) time, x, y, yaw, e.g. a SeGuE episode's) every ``camera_period_s``,
    every configuration's extractor sees the same frames, its features go through the LiDAR
    points (the paper's projection) into its own map, and h is measured on ``occupancy`` (the
    episode's final grid). For calibrating in one run what would take one exploration per
    candidate; the chosen configuration is then checked with a real exploration
    (:func:`calibration_episode`), whose trajectory depends on the sensor."""
    import dataclasses

    from segue.mapping.metrics import summary
    from segue.mapping.projection import ProjectionConfig, project_points
    from segue.mapping.semantic_map import SemanticMap
    from segue.sim.embedded import embedded_world
    from segue.sim.simulator import SimConfig, Simulator
    from segue.transforms import invert, pose2d_to_T

    sim = Simulator(world or embedded_world(), SimConfig(), seed=seed)
    T_cam_lidar = invert(sim.T_base_cam) @ sim.T_base_lidar
    exs = {k: SimulatedExtractor(dataclasses.replace(c, seed=seed)) for k, c in configs.items()}
    maps = {k: SemanticMap(occupancy.geometry, e.head) for k, e in exs.items()}
    pc = ProjectionConfig()
    traj = np.asarray(trajectory, np.float64).reshape(-1, 4)
    next_t = -1.0
    frames = 0
    for t, x, y, yaw in traj:
        if t + 1e-9 < next_t:
            continue
        next_t = t + camera_period_s
        T_base = pose2d_to_T(x, y, yaw)
        frame = sim.camera.capture(T_base @ sim.T_base_cam, float(t))
        scan = sim.lidar.measure(sim.caster, T_base @ sim.T_base_lidar, float(t), sim.rng).scan
        frames += 1
        for k, e in exs.items():
            proj = project_points(scan.points, frame.camera, T_cam_lidar,
                                  scan.require_T_map_sensor(),
                                  e.extract(frame), pc)
            maps[k].integrate_projection(proj)
    out: dict[str, Any] = {"frames": frames}
    for k, m in maps.items():
        s = summary(m, occupancy)
        from segue.eval.paper import feature_entropy

        out[k] = {"coverage": s["coverage"], "average_entropy_nats": s["average_entropy_nats"],
                  "feature_entropy_nats": feature_entropy(s["coverage"],
                                                          s["average_entropy_nats"])}
    return out


def calibration_figure(path, config: SimulatedExtractorConfig | None = None):
    """The calibration figure (docs/perception.md): entropy against distance, the number of
    views, and viewpoint change. Returns (path, numbers)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ln_m = np.log(ade20k.NUM_CLASSES)
    depths = (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 7.0, 10.0)
    table = calibration_table(config, frames=8, depths=depths)
    vt = viewpoint_table(config, frames=12)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    for cls, style in (("wall", "o-"), ("cabinet", "s--")):
        ax[0].plot(depths, [table["single"][(cls, d)] * ln_m for d in depths], style,
                   label=f"{cls}{' (confusion group)' if cls == 'cabinet' else ''}")
    ax[0].set_xlabel("distance [m] (head-on, image centre)")
    ax[0].set_ylabel("entropy of one view [nats]")
    ax[0].set_title("against distance")
    n = sorted(vt["same_viewpoint"])
    ax[1].plot(n, [vt["same_viewpoint"][k] for k in n], "o-", label="all from one viewpoint")
    ax[1].plot(n, [vt["spread_viewpoints"][k] for k in n], "s-",
               label="spread over a half turn")
    ax[1].set_xscale("log", base=2)
    ax[1].set_xlabel("fused views at 1.5 m")
    ax[1].set_ylabel("fused entropy [nats]")
    ax[1].set_title("against the number of views")
    d = sorted(vt["bias_correlation"])
    ax[2].plot(d, [vt["bias_correlation"][k] for k in d], "o-")
    ax[2].set_xlabel("viewpoint change around the object [deg]")
    ax[2].set_ylabel("correlation of the instance bias")
    ax[2].set_title("against viewpoint change")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path, {"calibration": table, "viewpoint": vt}


def _main(argv=None) -> int:
    import argparse
    import json

    ap = argparse.ArgumentParser(prog="python3 -m segue.perception.simulated",
                                 description="The simulated sensor's calibration.")
    ap.add_argument("--episode", action="store_true",
                    help="also run full SeGuE explorations of the embedded apartment (LiDAR "
                         "projection) and print h, the mean entropy of the fused feature cells")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--figure", default=None, help="write the calibration figure here")
    ap.add_argument("--set", nargs=2, action="append", default=[], metavar=("FIELD", "VALUE"),
                    help="override a SimulatedExtractorConfig field (float)")
    ap.add_argument("--replay", nargs="+", default=None, metavar="FIELD=V1,V2",
                    help="with --episode: replay its trajectory with these configurations "
                         "(each FIELD=values, a grid over all given fields) and print h of each")
    ap.add_argument("--no-tables", action="store_true", help="skip the synthetic tables")
    args = ap.parse_args(argv)
    over: dict[str, Any] = {k: float(v) for k, v in args.set}  # fields named on the CLI
    cfg = SimulatedExtractorConfig(**over) if over else None
    if args.no_tables:
        return _episodes(args, cfg)
    table = calibration_table(cfg)
    ln_m = np.log(ade20k.NUM_CLASSES)
    print("entropy of one view [nats], head-on, image centre (argmax right):")
    for (cls, d), v in table["single"].items():
        print(f"  {cls:8s} {d:5.1f} m: {v * ln_m:.3f}  ({100 * table['accuracy'][(cls, d)]:.0f} %)")
    print("fused mean of n views at 1.5 m, one viewpoint [nats]:")
    for (cls, n), v in table["fused_1.5m"].items():
        print(f"  {cls:8s} n = {n:2d}: {v * ln_m:.3f}")
    vt = viewpoint_table(cfg)
    print("viewpoint:", json.dumps(vt))
    if args.figure:
        calibration_figure(args.figure, cfg)
    return _episodes(args, cfg)


def _episodes(args, cfg) -> int:
    import dataclasses
    import itertools
    import json

    if not args.episode:
        return 0
    base = cfg or SimulatedExtractorConfig()
    for s in args.seeds:
        keep: dict = {}
        print(json.dumps(calibration_episode(cfg, seed=s, keep=keep)), flush=True)
        if args.replay:
            fields = [a.split("=", 1) for a in args.replay]
            grid = {}
            for combo in itertools.product(*[[float(v) for v in vs.split(",")]
                                             for _, vs in fields]):
                kw = {f: v for (f, _), v in zip(fields, combo)}
                grid[json.dumps(kw)] = dataclasses.replace(base, **kw)
            print(json.dumps(replay_feature_entropy(keep["trajectory"], keep["occupancy"], grid,
                                                    seed=s)), flush=True)
    return 0


if __name__ == "__main__":  # python3 -m segue.perception.simulated: print the calibration
    raise SystemExit(_main())
