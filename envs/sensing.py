"""What a real sensor stack reports instead of the ray caster's exact images: a
RealSense-like (active stereo, Intel D4xx) depth model and an instance segmenter's errors.

A stereo camera measures disparity ``d = f * B / z`` (focal length ``f`` in pixels,
baseline ``B``); its errors follow from that:

- **Axial noise** grows with distance squared: a disparity error of ``subpixel`` pixels
  (RMS) is a depth error of ``z^2 * subpixel / (f * B)``. Intel's tuning guide for the D400
  series (Grunnet-Jepsen, Sweetser, Woodfill, "Best-Known-Methods for Tuning Intel
  RealSense D400 Depth Cameras for Best Performance", 2018) gives this formula and a
  typical ``subpixel`` of 0.08 (0.05-0.1); the D435's baseline is 50 mm.
- **Shadow**: the second imager sits ``B`` to the side, so it cannot see the table next to
  a tall object on that side; those pixels have no match and read 0. A pixel at depth ``z``
  is shadowed when a nearer pixel ``k`` columns towards the second imager has a disparity at
  least ``k`` larger (``f B (1 / z_near - 1 / z) >= k``): the standard stereo occlusion test.
- **Edge dropout**: matching fails on depth discontinuities; pixels next to a jump larger
  than ``edge_jump_m`` drop out with probability ``edge_dropout``.
- **Quantisation**: depth is reported in units of ``quantum_m`` (the D435 default 1 mm).

``realsense_depth`` applies them in that order to a ray-cast depth image (0 = no return
stays 0). Everything is a jnp function of the image and a key, so it runs inside the
jitted ``observe``; ``DepthModel()`` defaults are the D435 values above, and the env uses
the model only when ``depth_model.enabled`` is set (off, its images are the ray caster's
bit for bit).

The segmentation model (:class:`SegmentationModel`, :func:`segmentation_errors`) stands
for an instance segmenter such as the paper's Mask R-CNN. It works on the label image
(0 = table, 1..n = objects) and makes the three errors such networks make in clutter, in
this order:

- **Missed small object**: an instance of fewer than ``miss_area_px`` pixels is not
  reported (its pixels read 0) with probability ``miss_prob``; its depth stays.
- **Merged neighbour**: with probability ``merge_prob`` an instance absorbs one of the
  instances at most ``merge_gap_px`` table pixels away (drawn uniformly): the two come back as
  one mask under the first's id, as two touching objects of one colour often do.
- **Boundary error**: every mask grows (``grow_px`` > 0) or shrinks (< 0) by that many
  pixels (3 x 3 square steps: Chebyshev distance). A grown mask takes table pixels only,
  since a label image holds one id per pixel (where two grown masks meet, the higher id
  takes the pixel); a shrunk mask gives its rim to the table.

The draws are per instance, from the key; the evaluation protocols apply the model to the
segmentation the policy sees and keep the exact one for bookkeeping (which object is on the
table, visible, attempted).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct


@dataclasses.dataclass(frozen=True)
class DepthModel:
    """Parameters of :func:`realsense_depth` (lengths in metres, angles none).

    Attributes:
      enabled: use the model in the env's ``observe``.
      subpixel: RMS disparity error, pixels (D400 tuning guide: 0.08 typical).
      baseline_m: stereo baseline (D435: 0.050).
      shadow: model the second imager's occlusion shadow (towards +u); data of the
        compiled program like the numbers (:class:`SensingParams`).
      max_shadow_px: the widest shadow searched, pixels (a static loop bound).
      edge_jump_m: a neighbour this much nearer or farther makes a pixel an edge pixel.
      edge_dropout: probability an edge pixel reads 0.
      quantum_m: reported depth unit (D435 default 0.001); 0 = not quantised.
    """

    enabled: bool = False
    subpixel: float = 0.08
    baseline_m: float = 0.050
    shadow: bool = True
    max_shadow_px: int = 12
    edge_jump_m: float = 0.01
    edge_dropout: float = 0.5
    quantum_m: float = 0.001

    def __post_init__(self):
        if not (self.subpixel >= 0 and self.baseline_m > 0 and self.edge_jump_m > 0 and self.quantum_m >= 0):
            raise ValueError("depth_model: subpixel and quantum_m must be >= 0, baseline_m and edge_jump_m > 0")
        if not 0 <= self.edge_dropout <= 1:
            raise ValueError(f"depth_model.edge_dropout must be in [0, 1], got {self.edge_dropout!r}")
        if int(self.max_shadow_px) < 1:
            raise ValueError(f"depth_model.max_shadow_px must be >= 1, got {self.max_shadow_px!r}")


def axial_noise_std(z, focal_px: float, model):
    """RMS depth error at depth ``z`` (metres): z^2 * subpixel / (f * B); ``model`` a
    :class:`DepthModel` or :class:`SensingParams` (traced)."""
    return z * z * model.subpixel / (focal_px * model.baseline_m)


def shadow_mask(depth, focal_px: float, model: DepthModel, baseline_m=None):
    """(H, W) bool: pixels the second imager (``baseline_m`` towards +u, default the
    model's; may be traced) cannot see."""
    baseline_m = model.baseline_m if baseline_m is None else baseline_m
    valid = depth > 0
    inv = jnp.where(valid, 1.0 / jnp.where(valid, depth, 1.0), 0.0)
    shadowed = jnp.zeros(depth.shape, bool)
    width = depth.shape[1]
    for k in range(1, int(model.max_shadow_px) + 1):
        if k >= width:
            break
        near = jnp.pad(inv[:, k:], ((0, 0), (0, k)))  # the pixel k columns towards +u
        shadowed |= valid & (focal_px * baseline_m * (near - inv) >= k)
    return shadowed


def edge_mask(depth, edge_jump_m):
    """(H, W) bool: pixels with a 4-neighbour more than ``edge_jump_m`` (metres; may be
    traced) away in depth."""
    p = jnp.pad(depth, 1, mode="edge")
    centre = p[1:-1, 1:-1]
    jumps = [jnp.abs(centre - p[1:-1, :-2]), jnp.abs(centre - p[1:-1, 2:]), jnp.abs(centre - p[:-2, 1:-1]),
             jnp.abs(centre - p[2:, 1:-1])]
    return (depth > 0) & (jnp.max(jnp.stack(jumps), 0) > edge_jump_m)


@struct.dataclass
class SensingParams:
    """The sensor models' numeric parameters as data (traced arrays under ``jit``): a sweep
    over them shares one compiled program. Same meaning and units as the fields of
    :class:`DepthModel` and :class:`SegmentationModel` of the same names (``shadow`` a bool
    array); the models' ``enabled`` flags and loop bounds (``max_shadow_px``,
    ``merge_gap_px``) stay static."""

    subpixel: jax.Array
    shadow: jax.Array
    baseline_m: jax.Array
    edge_jump_m: jax.Array
    edge_dropout: jax.Array
    quantum_m: jax.Array
    grow_px: jax.Array
    merge_prob: jax.Array
    miss_prob: jax.Array
    miss_area_px: jax.Array


def sensing_params(depth_model: DepthModel, segmentation_model=None) -> SensingParams:
    seg = SegmentationModel() if segmentation_model is None else segmentation_model
    f = lambda x: jnp.asarray(x, jnp.float32)
    i = lambda x: jnp.asarray(x, jnp.int32)
    return SensingParams(
        subpixel=f(depth_model.subpixel), shadow=jnp.asarray(bool(depth_model.shadow)), baseline_m=f(depth_model.baseline_m),
        edge_jump_m=f(depth_model.edge_jump_m), edge_dropout=f(depth_model.edge_dropout), quantum_m=f(depth_model.quantum_m), grow_px=i(seg.grow_px),
        merge_prob=f(seg.merge_prob), miss_prob=f(seg.miss_prob), miss_area_px=i(seg.miss_area_px),
    )


def realsense_depth(depth, key, focal_px: float, model: DepthModel = DepthModel(), params: SensingParams | None = None):
    """A ray-cast depth image (H, W) metres (0 = no return) -> what a D4xx would report:
    shadowed and dropped edge pixels 0, the rest with axial noise, quantised. ``params``
    (default: ``model``'s) may be traced; a term whose parameter is 0 leaves the image as
    it was."""
    p = sensing_params(model) if params is None else params
    k_edge, k_noise = jax.random.split(key)
    holes = depth <= 0
    # Data, not a compile-time branch: one compiled program serves runs with and without it.
    holes |= shadow_mask(depth, focal_px, model, p.baseline_m) & p.shadow
    holes |= edge_mask(depth, p.edge_jump_m) & (jax.random.uniform(k_edge, depth.shape) < p.edge_dropout)
    out = depth + axial_noise_std(depth, focal_px, p) * jax.random.normal(k_noise, depth.shape)
    q = jnp.where(p.quantum_m > 0, p.quantum_m, 1.0)
    out = jnp.where(p.quantum_m > 0, jnp.round(out / q) * q, out)
    return jnp.where(holes, 0.0, out).astype(depth.dtype)


@dataclasses.dataclass(frozen=True)
class SegmentationModel:
    """Parameters of :func:`segmentation_errors` (see the module docstring).

    Attributes:
      enabled: apply the model to the segmentation the policies see.
      grow_px: every mask grows (> 0) or shrinks (< 0) by this many pixels.
      merge_prob: probability an instance absorbs a neighbour (one is drawn among them).
      merge_gap_px: neighbours: at most this many table pixels away (Chebyshev; 0 = touching).
      miss_prob: probability a small instance is not reported.
      miss_area_px: instances of fewer pixels than this are small.
    """

    enabled: bool = False
    grow_px: int = 0
    merge_prob: float = 0.0
    merge_gap_px: int = 2
    miss_prob: float = 0.0
    miss_area_px: int = 0

    def __post_init__(self):
        if int(self.grow_px) != self.grow_px or int(self.merge_gap_px) != self.merge_gap_px or int(self.miss_area_px) != self.miss_area_px:
            raise ValueError("segmentation_model: grow_px, merge_gap_px and miss_area_px must be integers")
        for name in ("merge_prob", "miss_prob"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"segmentation_model.{name} must be in [0, 1], got {getattr(self, name)!r}")
        if self.merge_gap_px < 0 or self.miss_area_px < 0:
            raise ValueError("segmentation_model: merge_gap_px and miss_area_px must be >= 0")


def _shifts(image, fill):
    """The 8 neighbours' values of every pixel, (8, H, W), ``fill`` outside the image."""
    p = jnp.pad(image, 1, constant_values=fill)
    h, w = image.shape
    return jnp.stack([p[1 + dv:1 + dv + h, 1 + du:1 + du + w] for dv in (-1, 0, 1) for du in (-1, 0, 1) if dv or du])


def _grow_once(seg):
    return jnp.where(seg == 0, jnp.max(_shifts(seg, 0), axis=0), seg)


def _shrink_once(seg):
    # A pixel stays only when its 8 neighbours hold its label (the image edge counts as inside).
    around = _shifts(seg, -1)
    return jnp.where(jnp.all((around == seg) | (around == -1), axis=0), seg, 0)


def grow_labels(seg, steps):
    """Each mask grown by ``steps`` pixels into the table (label 0); negative shrinks.
    ``steps`` may be traced (a loop of that many 3 x 3 steps)."""
    steps = jnp.asarray(steps, jnp.int32)
    step = lambda _, s: jnp.where(steps > 0, _grow_once(s), _shrink_once(s))
    return jax.lax.fori_loop(0, jnp.abs(steps), step, seg)


def _near(mask, steps: int):
    """``mask`` grown by ``steps`` pixels (bool)."""
    for _ in range(steps):
        mask = mask | jnp.any(_shifts(mask, False), axis=0)
    return mask


def segmentation_errors(seg, key, max_label: int, model: SegmentationModel, params: SensingParams | None = None):
    """A label image (H, W) int32 (0 = table, 1..``max_label`` = instances) -> the one a
    segmenter with ``model``'s errors would report (same shape and ids). ``params``
    (default: ``model``'s) may be traced; an error whose parameter is 0 changes nothing."""
    p = sensing_params(DepthModel(), model) if params is None else params
    labels = jnp.arange(1, max_label + 1)
    k_miss, k_merge, k_pick = jax.random.split(key, 3)
    instances = seg[None] == labels[:, None, None]  # (max_label, H, W)
    area = jnp.sum(instances, axis=(1, 2))
    missed = (area > 0) & (area < p.miss_area_px) & (jax.random.uniform(k_miss, (max_label,)) < p.miss_prob)
    seg = jnp.where(jnp.any(missed[:, None, None] & instances, axis=0), 0, seg)
    merges = jax.random.uniform(k_merge, (max_label,)) < p.merge_prob
    picks = jax.random.uniform(k_pick, (max_label, max_label))
    for i in range(max_label):  # in id order: an absorbed instance absorbs nothing more
        own = seg == i + 1
        near = _near(own, int(model.merge_gap_px) + 1)
        touching = jnp.any((near[None] & (seg[None] == labels[:, None, None])), axis=(1, 2)) & (labels != i + 1)
        chosen = jnp.argmax(jnp.where(touching, picks[i], -1.0)) + 1
        absorb = merges[i] & jnp.any(own) & jnp.any(touching)
        seg = jnp.where(absorb & (seg == chosen), i + 1, seg)
    return grow_labels(seg, p.grow_px).astype(jnp.int32)
