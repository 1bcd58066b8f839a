"""Grasp planning for one segmented object (Section 4 of the paper, DESIGN.md section 7).

``plan_grasp(depth, mask, method=...)`` returns a :class:`Grasp` in image coordinates:

* ``idt`` (the paper): PCA of the mask pixels gives the major axis; in the rotated (object)
  frame the box gives the free-space ratio ``r_f = (A_box - A_obj) / A_box * 100``.
  ``r_f < 30``: the box is the object area, IAF17 -> IDT -> GPEM -> angle, grasp at the box
  centre (branch 0). ``r_f >= 30``: the box is cut along the major axis into
  ``s = round(N_major / N_div)`` bands; inside a band the mask pixels may fall into separate
  pieces (the two arms of a C), and each piece is a subarea whose width is the min..max of
  its pixels; IAF17 + GPEM on each; ``GQ(i) = d_env(i) - d_obj(i)`` (mean depth of the ring
  minus mean depth of the subarea), times ``r = 0.9`` for the first and last band; the
  subarea of largest GQ wins (branch 1).
* ``maf`` (reference [10]): MAF9 tile of the mask's axis-aligned box, its own GPEM, grasp at
  the box centre, no free-space handling (branch 2).
* ``pca``: mask centroid, closing across the minor axis (branch 2).

Then, for every method: the width is the object's extent along the closing line (mask
pixels within half a finger pad of that line) plus clearance, capped at the stroke, and the
grasp point moves along the closing line to the middle of that chord (a parallel gripper
closes symmetrically about its tool centre point: about any other point one pad would land
on the object); when the
object is wider than the stroke along the chosen angle, the planner takes the nearest other
direction its tile shows free (pca: none) and otherwise returns ``valid=False`` with reason
``too_wide``; extents are measured on the pixels back-projected with their own depths, so
the side walls a perspective camera sees do not widen tall objects. The grasp point is
metric too: a method's image point moves by the offset from the mask's image centroid to
its top-view footprint's centroid (a tall object's visible wall pulls the former towards
the optical axis), and ``(u, v)`` is read at the top's depth (``surface_depth``), with the
tool centre point straight below it (:func:`idt_jax.camera.grasp_to_world`). The grasp depth is the
object's top plus the insertion depth (:func:`insertion_depth`), never deeper
than the table minus a clearance. Invalid grasps keep finite numbers and carry a reason code
(:data:`REASONS`); nothing in here raises on bad data inside ``jit``.

Everything runs on a static window of ``window_px`` x ``window_px`` samples around the mask's
centroid, so the cost per object is the same for every object and every image size: an object
whose box and margin fit ``window_px`` pixels is sampled at every pixel; a larger one at every
2nd (4th, ... up to ``max_stride``) pixel of each row and column, real readings, never blends
(an image pyramid without the filtering). An object that does not fit even then is reported
(``larger_than_window``).
Pure and jit-able; ``jax.vmap`` over objects or scenes; :func:`plan_scene` plans every id of
a segmentation at once.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from idt_jax import camera as camera_lib
from idt_jax import gpem
from idt_jax import tiles as tiles_lib
from idt_jax.camera import Intrinsics
from idt_jax.label_stats import LabelStats, label_stats
from idt_jax.mask_geometry import MaskGeometry, mask_geometry, masked_min_max, window_geometry  # noqa: F401 (API)
from idt_jax.numerics import full_precision
from idt_jax.proposals import BRANCH_BASELINE, BRANCH_DIVIDED, BRANCH_WHOLE, PROPOSALS, Proposal, Window  # noqa: F401
from idt_jax import proposals as proposals_lib
from idt_jax.proposals import TOP_READINGS, finger_tip_depth, grasp_quality, member_top_depth  # noqa: F401 (API)

METHODS = ("idt", "maf", "pca", "idt_plus", "idt_aimed", "idt_plus_peak")
"""The paper's three methods, then beyond the paper: ``idt_plus`` (tip-referenced tiles),
``idt_aimed`` (angle classes aimed at their ring cells in metres) and ``idt_plus_peak``
(idt_plus with ring cells read at their highest point)."""
PAPER_METHODS = METHODS[:3]
REASONS = (
    "ok",
    "empty_mask",
    "mask_too_small",
    "no_depth",
    "touches_border",
    "larger_than_window",
    "too_wide",
    "no_free_space",
    "no_depth_in_window",  # the object's window samples hold no valid depth of it
    "no_background",  # the table estimate is not below the object's top (no table returns)
    "zero_width",  # no object sample along the closing line: no opening to size
    "depth_above_top",  # the finger tips would not reach below the object's top
)
# Depths a table-top scene in metres cannot have (a median over 10 m): millimetres, most likely.
MAX_PLAUSIBLE_DEPTH_M = 10.0
REASON = {name: i for i, name in enumerate(REASONS)}


@struct.dataclass
class Grasp:
    """A planned parallel-jaw grasp in image coordinates (all fields are arrays).

    Attributes:
      u, v: grasp centre, pixels (float): the image point of the method's grasp point,
        moved along the closing line to the middle of the object's chord there, on the
        object's top (at ``surface_depth``). The tool centre point lies straight below it
        along the camera axis, at ``depth`` (:func:`idt_jax.camera.grasp_to_world`).
      angle: closing direction, radians from +u towards -v, wrapped to [-pi/2, pi/2).
      width: opening to command, metres (extent along the closing line + clearance, capped
        at the stroke).
      depth: depth of the finger tips along the camera axis, metres.
      surface_depth: depth of the object's top, where (u, v) is read, metres.
      quality: GQ = d_env - d_obj of the chosen area, metres (pca: object height).
      valid: bool.
      branch: 0 whole box (r_f < 30), 1 divided (r_f >= 30), 2 baseline.
      reason: index into :data:`REASONS` (0 = ok).
      free_ratio: r_f of the object, percent.
    """

    u: jax.Array
    v: jax.Array
    angle: jax.Array
    width: jax.Array
    depth: jax.Array
    surface_depth: jax.Array
    quality: jax.Array
    valid: jax.Array
    branch: jax.Array
    reason: jax.Array
    free_ratio: jax.Array

    def reason_name(self) -> str | list:
        """The reason code(s) as names."""
        r = np.asarray(self.reason)
        return REASONS[int(r)] if r.ndim == 0 else [REASONS[int(x)] for x in r.ravel()]


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """Planner and gripper parameters. Pixel quantities are for ``intrinsics``' resolution;
    :meth:`for_camera` rescales them for another camera.

    Attributes:
      intrinsics: the camera (default RealSense D435 colour, 640 x 480, fx = fy = 615).
      n_div_px: subarea height N_div, pixels (the paper's 30 at 640 x 480).
      free_ratio_threshold: r_f (percent) from which the object is divided (30).
      edge_discount: r, GQ factor of the first and last subarea (0.9).
      max_subareas: static maximum of bands s.
      pieces_per_band: static maximum of separate mask pieces kept per band (largest first).
      piece_gap_px: bin width, pixels, of the piece search; gaps of about 2 bins split pieces.
      margin_m: context margin around the object area (the finger landing zone: pad
        thickness + clearance), metres; converted to pixels at the object's depth.
      gripper_stroke_m, finger_width_m, finger_thickness_m, finger_length_m: the
        gripper (Robotiq 2F-85-like: 85 mm stroke, 22 mm pads).
      width_clearance_m: added to the object's extent to get the opening.
      insertion_m, insertion_fraction, palm_clearance_m: how far below the object's top
        the finger tips go (see :func:`insertion_depth`).
      table_clearance_m: finger tips stay this far above the table.
      obstacle_threshold_m: a ring area this much shallower than free space is an obstacle
        (half of the generator's smallest gap).
      min_mask_px: smaller masks are rejected (``mask_too_small``).
      window_px: side of the static window the planner works in, samples. Objects up to
        about ``window_px`` pixels (box plus margins) are sampled at every pixel, larger ones
        at a stride of 2, 4, ... pixels; cost per object grows with ``window_px**2``.
      max_stride: the largest sampling stride (a power of two); an object that does not fit
        ``window_px * max_stride`` pixels is ``larger_than_window``.
      background_quantile: quantile of the valid depths taken as the table depth.
      palm_check: beyond the paper (off for its methods): the finishing step also keeps the
        gripper's palm clear. The palm (``palm_length_m`` along the closing line,
        ``palm_width_m`` across, centred on the grasp point) hangs ``finger_length_m`` above
        the finger tips; a closing direction whose palm footprint holds a window sample
        taller than that is avoided when another candidate direction fits (the tile's free
        alternatives), and kept when none does. Samples outside the planner's window are
        not seen.
      palm_length_m, palm_width_m: the palm's footprint (Robotiq 2F-85-like: 110 x 60 mm).
      peak_clearance_m: ``idt_plus_peak`` reads a ring cell's highest point over the samples
        at least this far outside the area's box, metres: the target's own rim (a mask a
        pixel or two short of the object) and the mixed depths at its edge stay out.
      top_reading: how the object's top, the grasp depth's reference, is read from the
        mask's depths (:func:`idt_jax.proposals.member_top_depth`): ``"min"`` (the
        shallowest reading, as the paper's methods read it) or ``"median3_min"`` (the
        shallowest of a 3 x 3 median-filtered image: less biased by depth noise).
    """

    intrinsics: Intrinsics = Intrinsics()
    n_div_px: float = 30.0
    free_ratio_threshold: float = 30.0
    edge_discount: float = 0.9
    max_subareas: int = 10
    pieces_per_band: int = 2
    piece_gap_px: float = 3.0
    margin_m: float = 0.02
    gripper_stroke_m: float = 0.085
    finger_width_m: float = 0.022
    finger_thickness_m: float = 0.009
    finger_length_m: float = 0.045
    width_clearance_m: float = 0.01
    insertion_m: float = 0.025
    insertion_fraction: float = 0.6
    palm_clearance_m: float = 0.005
    table_clearance_m: float = 0.005
    obstacle_threshold_m: float = 0.025
    min_mask_px: int = 20
    window_px: int = 128
    max_stride: int = 4
    background_quantile: float = 0.9
    palm_check: bool = False
    palm_length_m: float = 0.11
    palm_width_m: float = 0.06
    peak_clearance_m: float = 0.004
    top_reading: str = "min"

    def __post_init__(self):
        _check_intrinsics(self.intrinsics)
        positive = ("n_div_px", "piece_gap_px", "margin_m", "gripper_stroke_m", "finger_width_m", "window_px",
                    "palm_length_m", "palm_width_m")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"PlannerConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 <= self.edge_discount <= 1:
            raise ValueError(f"PlannerConfig.edge_discount must be in [0, 1], got {self.edge_discount}")
        if not 0 <= self.free_ratio_threshold <= 100:
            raise ValueError(f"PlannerConfig.free_ratio_threshold must be in [0, 100], got {self.free_ratio_threshold}")
        if self.max_stride < 1 or self.max_stride & (self.max_stride - 1):
            raise ValueError(f"PlannerConfig.max_stride must be a power of two >= 1, got {self.max_stride}")
        if self.max_subareas < 1 or self.pieces_per_band < 1:
            raise ValueError("PlannerConfig.max_subareas and pieces_per_band must be >= 1")
        if not 0 < self.background_quantile <= 1:
            raise ValueError("PlannerConfig.background_quantile must be in (0, 1]")
        if self.top_reading not in proposals_lib.TOP_READINGS:
            raise ValueError(f"PlannerConfig.top_reading must be one of {proposals_lib.TOP_READINGS}, got {self.top_reading!r}")
        if not 0 <= self.peak_clearance_m < self.margin_m:
            raise ValueError(f"PlannerConfig.peak_clearance_m must be in [0, margin_m), got {self.peak_clearance_m!r}")

    def for_camera(self, intrinsics: Intrinsics) -> "PlannerConfig":
        """This config for another camera: pixel quantities scale with fx / 615 (the paper's
        N_div = 30 px at 640 x 480)."""
        _check_intrinsics(intrinsics)
        s = intrinsics.fx / self.intrinsics.fx
        return dataclasses.replace(
            self,
            intrinsics=intrinsics,
            n_div_px=self.n_div_px * s,
            piece_gap_px=max(1.0, self.piece_gap_px * s),
            min_mask_px=max(4, int(round(self.min_mask_px * s * s))),
            window_px=max(32, int(round(self.window_px * s))),
        )


def _check_intrinsics(k: Intrinsics):
    for name in ("fx", "fy"):
        value = getattr(k, name)
        if not (math.isfinite(float(value)) and float(value) > 0):
            raise ValueError(f"PlannerConfig.intrinsics.{name} must be a finite focal length > 0 (pixels), got {value!r}")
    if not (int(k.width) >= 1 and int(k.height) >= 1):
        raise ValueError(f"PlannerConfig.intrinsics width and height must be >= 1, got {k.width} x {k.height}")
    for name, size in (("cx", k.width), ("cy", k.height)):
        value = float(getattr(k, name))
        if not (math.isfinite(value) and -0.5 <= value <= size - 0.5):
            raise ValueError(
                f"PlannerConfig.intrinsics.{name} = {value!r} is outside the {k.width} x {k.height} image "
                f"(the principal point must lie on it, -0.5 .. {size - 0.5})"
            )


# ---------------------------------------------------------------------------------------
# Public API


@functools.lru_cache(maxsize=None)
def _shipped(name: str) -> gpem.GPEM:
    with jax.ensure_compile_time_eval():  # may first be called while tracing; cache concrete arrays
        return gpem.load_pretrained(name)


def default_params(method: str):
    """The shipped GPEM a method uses (None for pca)."""
    _check_method(method)
    shipped = {"idt": "iaf17", "maf": "maf9", "idt_plus": "iaf17_tip", "idt_aimed": "iaf17", "idt_plus_peak": "iaf17_tip"}
    return _shipped(shipped[method]) if method in shipped else None


METHOD_LAYOUT = {"idt": "iaf17", "maf": "maf9", "idt_plus": "iaf17", "idt_aimed": "iaf17", "idt_plus_peak": "iaf17"}


def _check_method(method, params=None):
    if method not in METHODS:
        raise ValueError(f"unknown grasp method {method!r}; known: {METHODS}")
    layout = getattr(params, "layout_name", None)
    if method in METHOD_LAYOUT and layout is not None and layout != METHOD_LAYOUT[method]:
        raise ValueError(
            f"method {method!r} needs a GPEM trained on {METHOD_LAYOUT[method]} tiles, got one for {layout} tiles "
            f"(method for {layout}: {[m for m, l in METHOD_LAYOUT.items() if l == layout]})"
        )


def _check_images(depth, mask_or_seg, what, config: PlannerConfig):
    if jnp.ndim(depth) != 2:
        raise ValueError(f"depth must be (H, W) metres, got shape {jnp.shape(depth)}")
    if jnp.shape(mask_or_seg) != jnp.shape(depth):
        raise ValueError(f"{what} shape {jnp.shape(mask_or_seg)} differs from depth shape {jnp.shape(depth)}")
    k = config.intrinsics
    if tuple(jnp.shape(depth)) != (k.height, k.width):
        h, w = jnp.shape(depth)
        raise ValueError(
            f"depth is {w} x {h} pixels but the planner config is for a {k.width} x {k.height} camera; "
            f"build it for this image: PlannerConfig(...).for_camera(Intrinsics(fx, fy, cx, cy, width={w}, height={h}))"
        )
    _check_depth_units(depth)


def _check_depth_units(depth):
    """Refuses depth that cannot be metres: an integer image (a RealSense's raw uint16 in
    depth units, usually millimetres) or one whose valid readings have a median over
    ``MAX_PLAUSIBLE_DEPTH_M``. Only concrete arrays are checked (not inside ``jit``)."""
    dtype = jnp.result_type(depth)
    if jnp.issubdtype(dtype, jnp.integer) or dtype == jnp.bool_:
        raise ValueError(
            f"depth has dtype {dtype}: the planner takes float depth in metres; convert the camera's raw depth "
            "with its depth_scale first, e.g. depth_m = raw.astype(np.float32) * depth_scale (a RealSense D4xx: 0.001)"
        )
    if isinstance(depth, jax.core.Tracer):
        return
    d = np.asarray(depth, np.float32)
    valid = d[np.isfinite(d) & (d > 0)]
    if valid.size and float(np.median(valid)) > MAX_PLAUSIBLE_DEPTH_M:
        raise ValueError(
            f"depth readings have a median of {float(np.median(valid)):.1f}: not metres for a table-top scene "
            f"(over {MAX_PLAUSIBLE_DEPTH_M:.0f} m); millimetres? multiply by the camera's depth_scale (0.001 for mm)"
        )


def plan_grasp(
    depth, mask, *, method="idt", params=None, config=PlannerConfig(), background=None, downsample=1
) -> Grasp:
    """Plans one grasp for one object.

    Args:
      depth: (H, W) float metres (NumPy or JAX), 0 / NaN = no reading.
      mask: (H, W) bool, the object's pixels.
      method: ``idt``, ``maf`` or ``pca``.
      params: a :class:`idt_jax.gpem.GPEM` for the method's layout; None = the shipped one.
      config: :class:`PlannerConfig` for this camera (at the resolution of ``depth``).
      background: () table depth, metres; None = estimated from ``depth``.
      downsample: plan on an image ``downsample`` times smaller per side (see
        :func:`plan_scene`); ``u``, ``v`` come back in the pixels of ``depth``.
    """
    _check_method(method, params)
    _check_images(depth, mask, "mask", config)
    _check_downsample(depth, downsample)
    if params is None:
        params = default_params(method)
    if background is None:
        background = estimate_background(depth, config)
    return _plan_jit(
        jnp.asarray(depth, jnp.float32), jnp.asarray(mask, bool), params, background, method, config, downsample
    )


def plan_scene(
    depth, segmentation, *, method="idt", params=None, config=PlannerConfig(), max_objects=8, downsample=1
) -> Grasp:
    """Plans a grasp for every object id 1..max_objects of a segmentation (0 = background).

    Returns a Grasp whose fields have a leading axis of ``max_objects``: entry i is object
    id ``i + 1`` (``reason == empty_mask`` where that id is absent).

    ``downsample=f`` plans on every f-th pixel of each row and column (real readings, no
    blending of object edges with the table), with ``config.for_camera`` of that smaller
    image, and returns ``u``, ``v`` in the pixels of ``depth``. The work is about f^2
    times less (``bench/bench_planner.py``) for grasps about one small pixel less precise.
    H and W must be multiples of f.
    """
    _check_method(method, params)
    _check_images(depth, segmentation, "segmentation", config)
    _check_downsample(depth, downsample)
    if params is None:
        params = default_params(method)
    return _plan_scene_jit(
        jnp.asarray(depth, jnp.float32),
        jnp.asarray(segmentation, jnp.int32),
        params,
        method,
        config,
        max_objects,
        downsample,
    )


def _check_downsample(depth, factor):
    h, w = jnp.shape(depth)
    if not isinstance(factor, int) or factor < 1 or h % factor or w % factor:
        raise ValueError(f"downsample must be an int >= 1 dividing the image shape {(h, w)}, got {factor!r}")


def _subsample(image, f):
    """Every f-th pixel per axis, starting at f // 2: real readings, never a blend of an
    object's edge with the table behind it (a blended depth back-projects to the wrong place)."""
    return image[f // 2 :: f, f // 2 :: f]


def _small_config(config: PlannerConfig, f: int) -> PlannerConfig:
    """``config`` for the subsampled image: small pixel i is full pixel f * i + f // 2."""
    if f == 1:
        return config
    k, o = config.intrinsics, f // 2
    small = k.replace(fx=k.fx / f, fy=k.fy / f, cx=(k.cx - o) / f, cy=(k.cy - o) / f, width=k.width // f, height=k.height // f)
    return config.for_camera(small)


def _to_full_pixels(grasp: Grasp, f: int) -> Grasp:
    return grasp.replace(u=grasp.u * f + f // 2, v=grasp.v * f + f // 2)


def estimate_background(depth, config=PlannerConfig()):
    """Table depth: a high quantile of the valid depths, metres; 0 if none.

    Sampled on a regular grid of about 4,800 pixels (every 4th pixel per axis at 320 x 240,
    every 8th at 640 x 480): a quantile needs a sort, and more samples do not move it."""
    depth = jnp.asarray(depth, jnp.float32)
    stride = max(1, round(math.sqrt(depth.size / 4800)))
    d = depth[::stride, ::stride].reshape(-1)
    ok = tiles_lib.valid_depth(d)
    q = jnp.nanquantile(jnp.where(ok, d, jnp.nan), config.background_quantile)
    return jnp.where(jnp.any(ok), q, 0.0)


@functools.partial(jax.jit, static_argnames=("method", "config", "downsample"))
def _plan_jit(depth, mask, params, background, method, config, downsample):
    small = _small_config(config, downsample)
    depth, labels = _subsample(depth, downsample), _subsample(mask, downsample).astype(jnp.int32)
    stats = jax.tree.map(lambda a: a[0], label_stats(depth, labels, 1))
    grasp = _plan(depth, labels, 1, stats, params, background, method, small)
    return _to_full_pixels(grasp, downsample)


@functools.partial(jax.jit, static_argnames=("method", "config", "max_objects", "downsample"))
def _plan_scene_jit(depth, segmentation, params, method, config, max_objects, downsample):
    background = estimate_background(depth, config)
    ids = jnp.arange(1, max_objects + 1)
    small = _small_config(config, downsample)
    small_depth, small_seg = _subsample(depth, downsample), _subsample(segmentation, downsample)
    stats = label_stats(small_depth, small_seg, max_objects)
    plan = lambda i, st: _to_full_pixels(_plan(small_depth, small_seg, i, st, params, background, method, small), downsample)
    return jax.vmap(plan)(ids, stats)


# ---------------------------------------------------------------------------------------
# The planner: the object's window, the method's proposal, the shared finishing step


def _window(depth, labels, label, stats: LabelStats, background, config: PlannerConfig) -> Window:
    """The object ``labels == label`` through a static window of samples around its
    centroid (the smallest stride whose window holds its box and margin), with its geometry."""
    h, w = depth.shape
    k = config.intrinsics
    per_col, per_row = stats.per_col, stats.per_row
    n = jnp.sum(per_row)
    n_depth = stats.with_depth

    # The mask's centroid, box and mean depth on the whole image decide the window.
    nn = jnp.maximum(n, 1)
    cu_full = per_col @ jnp.arange(w, dtype=jnp.float32) / nn
    cv_full = per_row @ jnp.arange(h, dtype=jnp.float32) / nn
    umin, umax = masked_min_max(jnp.arange(w, dtype=jnp.float32), per_col > 0)
    vmin, vmax = masked_min_max(jnp.arange(h, dtype=jnp.float32), per_row > 0)
    d_obj_mean = stats.depth_sum / jnp.maximum(n_depth, 1)
    d_obj_mean = jnp.where(n_depth > 0, d_obj_mean, jnp.maximum(background, 0.5))
    px_per_m = k.fx / d_obj_mean
    margin_px = config.margin_m * px_per_m

    # Static window of wh x ww samples, `stride` pixels apart: the smallest stride whose
    # window holds the mask and its margin ring around the centroid.
    wh, ww = min(config.window_px, h), min(config.window_px, w)
    reach = jnp.max(jnp.stack([cu_full - umin, umax - cu_full, cv_full - vmin, vmax - cv_full])) + margin_px + 1.0
    strides = jnp.asarray(2 ** np.arange(int(math.log2(config.max_stride)) + 1))
    fits_window = reach <= strides * (min(wh, ww) // 2)
    stride = strides[jnp.where(jnp.any(fits_window), jnp.argmax(fits_window), len(strides) - 1)]

    def window_start(center, size, image_size):
        span = stride * size
        start = jnp.clip(jnp.round(center).astype(jnp.int32) - span // 2, 0, image_size - span)
        return jnp.where(span <= image_size, start, (image_size - span) // 2)  # wider than the image: centred

    top, left = window_start(cv_full, wh, h), window_start(cu_full, ww, w)
    rows = top + stride * jnp.arange(wh)
    cols = left + stride * jnp.arange(ww)
    d_w = depth.at[rows[:, None], cols[None, :]].get(mode="fill", fill_value=0.0)  # outside the image: a hole
    m_w = labels.at[rows[:, None], cols[None, :]].get(mode="fill", fill_value=0) == label
    pixel = stride.astype(jnp.float32)
    vs, us = jnp.meshgrid(rows.astype(jnp.float32), cols.astype(jnp.float32), indexing="ij")  # image pixels
    return Window(
        depth=d_w,
        mask=m_w,
        us=us,
        vs=vs,
        origin=jnp.stack([cols[0], rows[0]]),
        pixel=pixel,
        margin_px=margin_px,
        object_depth=d_obj_mean,
        background=background,
        cut_off=(n > 0) & ((umin < cols[0]) | (umax > cols[-1]) | (vmin < rows[0]) | (vmax > rows[-1])),
        geometry=window_geometry(us, vs, m_w, pixel),
    )


@full_precision
def _plan(depth, labels, label, stats: LabelStats, model, background, method, config: PlannerConfig) -> Grasp:
    """Plans the object ``labels == label``; ``stats`` are its :func:`label_stats`."""
    win = _window(depth, labels, label, stats, background, config)
    proposal = PROPOSALS[method](win, model, config)
    return _finish(win, proposal, stats, config)


def _finish(win: Window, p: Proposal, stats: LabelStats, config: PlannerConfig) -> Grasp:
    """Every method's finishing step: the opening from the chord along the closing line
    (turning to a free direction of the tile when the object is wider than the stroke), the
    grasp point moved to the chord's middle, the finger-tip depth, and the reason code."""
    k = config.intrinsics
    per_col, per_row = stats.per_col, stats.per_row
    n, n_depth = jnp.sum(per_row), stats.with_depth
    touches_border = (per_row[0] > 0) | (per_row[-1] > 0) | (per_col[0] > 0) | (per_col[-1] > 0)
    d_w, m_w, us, vs, pixel, background = win.depth, win.mask, win.us, win.vs, win.pixel, win.background
    ok_w = tiles_lib.valid_depth(d_w)
    center, angle = p.center, p.angle

    # Angle, with a fallback to another free direction when the object is too wide.
    top_depth = member_top_depth(win, p.member, config.top_reading)
    m_per_sample = top_depth / k.fx * pixel
    # Metric extents: back-project every window pixel with its own depth (holes: the top's).
    d_metric = jnp.where(ok_w, d_w, top_depth)
    xs = (us - k.cx) * d_metric / k.fx
    ys = (vs - k.cy) * d_metric / k.fy
    # The proposal's point is an image point; the chord and the pads are metric. A tall or
    # round object's mask also holds the side it shows the camera, which pulls its image
    # centroid towards the optical axis: the point moves by the offset from that centroid
    # to the centroid of the object's footprint seen from straight above.
    f, c = jnp.stack([k.fx, k.fy]), jnp.stack([k.cx, k.cy])
    offset_px = jnp.where(jnp.any(m_w), _footprint_centroid(win, xs, ys, top_depth, k) - win.geometry.centroid, 0.0)
    center_m = (center + offset_px - c) * top_depth / f
    candidates = jnp.concatenate([angle[None], p.alt_angles])
    allowed = jnp.concatenate([jnp.ones(1, bool), p.alt_free])
    half_pad_m = 0.5 * config.finger_width_m
    chord_lo, chord_hi = jax.vmap(lambda a: _strip_chord(xs, ys, m_w, center_m, a, half_pad_m, m_per_sample))(candidates)
    extents = chord_hi - chord_lo
    fits = allowed & (extents < config.gripper_stroke_m)
    grasp_depth = finger_tip_depth(top_depth, background, config)
    if config.palm_check:  # static: the paper's methods compile without it
        palm_free = jax.vmap(
            lambda a, lo, hi: _palm_free(xs, ys, d_w, ok_w, center_m, a, 0.5 * (lo + hi), grasp_depth, config)
        )(candidates, chord_lo, chord_hi)
        fits = jnp.where(jnp.any(fits & palm_free), fits & palm_free, fits)
    turn = jnp.abs(camera_lib.wrap_half_pi(candidates - angle))
    choice = jnp.argmin(jnp.where(fits, turn, jnp.inf))
    angle = candidates[choice]
    extent_m = extents[choice]
    width = jnp.minimum(extent_m + config.width_clearance_m, config.gripper_stroke_m)
    # The pads close symmetrically about the grasp point: it moves along the closing line to
    # the middle of the chord, so that each pad lands clearance / 2 outside the object. (An
    # opening of extent + clearance about a point off that middle puts a pad on the object.)
    shift_m = 0.5 * (chord_lo[choice] + chord_hi[choice])
    center = c + (center_m + shift_m * _closing_direction(angle)) * f / top_depth

    no_free = (background - p.tile_reference) > config.obstacle_threshold_m  # pca: reference = background
    no_window_depth = ~jnp.any(p.member & ok_w)
    no_background = ~(background > top_depth)  # no table estimate, or one not below the object
    zero_width = ~(extent_m > 0)
    above_top = ~(grasp_depth > top_depth)
    reason = jnp.select(
        [
            n == 0,
            n < config.min_mask_px,
            n_depth == 0,
            touches_border,
            win.cut_off,
            ~jnp.any(fits),
            no_free,
            no_window_depth,
            no_background,
            zero_width,
            above_top,
        ],
        [REASON[r] for r in REASONS[1:]],
        REASON["ok"],
    ).astype(jnp.int32)
    valid = reason == REASON["ok"]

    def finite(a, fill=0.0):
        return jnp.where(jnp.isfinite(a), a, fill).astype(jnp.float32)

    return Grasp(
        u=finite(center[0]),
        v=finite(center[1]),
        angle=finite(angle),
        width=finite(width),
        depth=finite(grasp_depth),
        surface_depth=finite(top_depth),
        quality=finite(jnp.where(valid, p.quality, 0.0)),
        valid=valid,
        branch=p.branch,
        reason=reason,
        free_ratio=finite(win.geometry.free_ratio),
    )


def _palm_free(xs, ys, depth, ok, center_m, angle, shift_m, grasp_depth, config: PlannerConfig):
    """Whether no valid window sample inside the palm's footprint stands above the palm's
    underside, ``finger_length_m`` above the finger tips (``grasp_depth`` along the camera
    axis), with the grasp point ``shift_m`` along the closing line from ``center_m``
    (camera x, y at the top's depth, metres). ``xs``, ``ys``: every sample back-projected
    with its own depth; ``angle``: the closing direction in the image (u right, v down)."""
    along, across = _line_frame(xs, ys, center_m + shift_m * _closing_direction(angle), angle)
    under = (jnp.abs(along) <= 0.5 * config.palm_length_m) & (jnp.abs(across) <= 0.5 * config.palm_width_m)
    taller = depth < grasp_depth - config.finger_length_m
    return ~jnp.any(ok & under & taller)


def _footprint_centroid(win: Window, xs, ys, top_depth, k: Intrinsics):
    """Image point (pixels, read at ``top_depth``) of the centroid of the object's footprint
    seen from straight above: the window's mask samples, each back-projected with its own
    depth (``xs``, ``ys``: camera x, y, metres), marked on the window's grid laid at the
    top's depth. Side walls land on the footprint's edge instead of adding area of their own."""
    cols = jnp.round((xs * k.fx / top_depth + k.cx - win.us[0, 0]) / win.pixel).astype(jnp.int32)
    rows = jnp.round((ys * k.fy / top_depth + k.cy - win.vs[0, 0]) / win.pixel).astype(jnp.int32)
    inside = (rows >= 0) & (rows < win.mask.shape[0]) & (cols >= 0) & (cols < win.mask.shape[1])
    marked = jnp.zeros(win.mask.shape, bool).at[rows, cols].max(win.mask & inside, mode="drop")
    n = jnp.maximum(jnp.sum(marked), 1)
    return jnp.stack([jnp.sum(jnp.where(marked, win.us, 0.0)), jnp.sum(jnp.where(marked, win.vs, 0.0))]) / n


def _closing_direction(angle):
    """(2,) unit vector of the closing line at image ``angle`` (u right, v down)."""
    return jnp.stack([jnp.cos(angle), -jnp.sin(angle)])


def _line_frame(xs, ys, point, angle):
    """Coordinates of the points (``xs``, ``ys``) along and across the closing line through
    ``point`` at image ``angle`` (same units as the inputs)."""
    d = _closing_direction(angle)
    du, dv = xs - point[0], ys - point[1]
    return du * d[0] + dv * d[1], -du * d[1] + dv * d[0]


def _strip_chord(xs, ys, mask, center, angle, half_width, pixel_size):
    """The object's chord along the line through ``center`` at image ``angle``: where its
    mask points within ``half_width`` of that line (the finger pads' footprint) begin and
    end along it, metres from ``center`` -> (lo, hi), lo <= hi; (0, 0) when none is.

    ``xs``, ``ys`` are the pixels back-projected onto the camera's x-y plane (metres, from
    each pixel's own depth), so the side walls a perspective camera sees of a tall object
    land where the walls are instead of widening the object; half of ``pixel_size``
    (metres) is added at each end for the width of the end pixels."""
    along, across = _line_frame(xs, ys, center, angle)
    sel = mask & (jnp.abs(across) <= half_width)
    lo, hi = masked_min_max(along, sel)
    some = jnp.any(sel)
    return jnp.where(some, lo - 0.5 * pixel_size, 0.0), jnp.where(some, hi + 0.5 * pixel_size, 0.0)




def insertion_depth(height_m, config: PlannerConfig = PlannerConfig()):
    """How far below an object's top (metres) the finger tips go for an object ``height_m``
    tall (:func:`idt_jax.proposals.insertion_depth`, which the planner uses)."""
    return proposals_lib.insertion_depth(height_m, config)


@full_precision
def grasp_pose(grasp: Grasp, config: PlannerConfig, T_world_camera) -> camera_lib.GripperPose:
    """World-frame top-down gripper pose of a planned grasp (see :mod:`idt_jax.camera`)."""
    return camera_lib.grasp_to_world(
        grasp.u, grasp.v, grasp.angle, grasp.depth, config.intrinsics, T_world_camera, grasp.surface_depth
    )
