"""The per-method part of planning one object: each method proposes a grasp point, a
closing direction and a quality (Section 4 of the paper, DESIGN.md section 7); the planner's
shared finishing step (:func:`idt_jax.planner._finish`) sizes the opening, moves the point
to the middle of the chord, sets the depth and decides validity.

* :func:`propose_idt` (the paper): IAF17 tile of the rotated box, or, when the free-space
  ratio is at least the threshold, of the best subarea of the divided box by GQ.
* :func:`propose_maf` (reference [10]): MAF9 tile of the mask's axis-aligned box.
* :func:`propose_pca`: the centroid, closing across the minor axis.
* :func:`propose_idt_plus` (beyond the paper): :func:`propose_idt` with the tile measured
  from the planned finger-tip depth, so its GPEM judges neighbours by whether the pads
  would hit them.
* :func:`propose_idt_aimed` (beyond the paper): :func:`propose_idt` with each angle class
  aimed, in metres, at the ring cell it stands for (:func:`aim_at_ring_cells`).
* :func:`propose_idt_plus_peak` (beyond the paper): :func:`propose_idt_plus` with each ring
  cell read at its highest point, so a neighbour filling part of a cell reads its height.

Every proposal sees the object through a :class:`Window` of samples and returns one
:class:`Proposal`. Pure and jit-able.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from idt_jax import camera as camera_lib
from idt_jax import datagen, gpem
from idt_jax import tiles as tiles_lib
from idt_jax.mask_geometry import MaskGeometry, masked_min_max, to_image

BRANCH_WHOLE, BRANCH_DIVIDED, BRANCH_BASELINE = 0, 1, 2


@struct.dataclass
class Window:
    """An object seen through the planner's static window of (h, w) samples, ``pixel``
    image pixels apart.

    Attributes:
      depth: (h, w) metres (0 = no reading, also outside the image).
      mask: (h, w) bool, the object's samples.
      us, vs: (h, w) image pixel coordinates of each sample.
      origin: (2,) image (u, v) of sample (0, 0).
      pixel: () the stride, image pixels per sample.
      margin_px: () the context margin around the object area, image pixels.
      object_depth: () mean depth of the object on the whole image, metres.
      background: () table depth, metres.
      cut_off: () bool, the object reaches past the window's samples (``larger_than_window``).
      geometry: the mask's :class:`~idt_jax.mask_geometry.MaskGeometry` in this window.
    """

    depth: jax.Array
    mask: jax.Array
    us: jax.Array
    vs: jax.Array
    origin: jax.Array
    pixel: jax.Array
    margin_px: jax.Array
    object_depth: jax.Array
    background: jax.Array
    cut_off: jax.Array
    geometry: MaskGeometry


@struct.dataclass
class Proposal:
    """One method's grasp of one object, before the finishing step.

    Attributes:
      center: (2,) image (u, v) grasp point.
      angle: () closing direction, image radians in [-pi/2, pi/2).
      quality: () GQ (idt, maf: ring depth minus object depth) or height (pca), metres.
      tile_reference: () the chosen tile's free-space reference (pca: the background).
      member: (h, w) bool, the window samples of the chosen area (its top sets the depth).
      branch: () int32, ``BRANCH_WHOLE``, ``BRANCH_DIVIDED`` or ``BRANCH_BASELINE``.
      alt_angles: (K,) image angles the tile shows free (K = 0 for pca): where the planner
        may turn when the object is too wide along ``angle``.
      alt_free: (K,) bool, whether each of them is free.
    """

    center: jax.Array
    angle: jax.Array
    quality: jax.Array
    tile_reference: jax.Array
    member: jax.Array
    branch: jax.Array
    alt_angles: jax.Array
    alt_free: jax.Array


def _tile_alternatives(ring_free, layout, rotation, aim=None):
    """(image angles, free) of every class of ``layout``, in image radians, from which ring
    cells are free ((R,) bool); ``aim`` (optional) maps the object-frame class angles first."""
    cls = jnp.asarray(datagen.class_angles_rad(layout))
    cls = cls if aim is None else aim(cls)
    return camera_lib.wrap_half_pi(cls + rotation), _free_classes(ring_free, layout)


def aim_at_ring_cells(angle, half_width, half_length, margin):
    """IAF17 angle classes as metric directions: object-frame angle(s) (radians, 0 = across
    the minor axis, as the GPEM outputs them) -> the direction from the area's centre to the
    centre of the ring cell each class stands for, in the box's own proportions.

    In the tile every cell is the same square, so class k (k x 22.5 degrees) points at ring
    cell k. On the object the ring's columns are ``margin``, the width in thirds, ``margin``
    (rows likewise with the length): the 22.5-degree line of a 50 x 74 mm box leaves through
    the long side's middle third, not the outer third whose cell the GPEM found free. Class
    angles 0, 22.5, 45, 67.5 and 90 degrees map to the directions of the cells' centres
    (w/2 + m/2, 0), (w/2 + m/2, l/3), (w/2 + m/2, l/2 + m/2), (w/3, l/2 + m/2) and
    (0, l/2 + m/2); angles between them linearly, negative ones by symmetry. (Even in the
    square tile the cells' centres lie at 0, 26.6, 45, 63.4 and 90 degrees: the classes are
    nominal directions.) ``half_width``, ``half_length``, ``margin``: one length unit
    (pixels or metres), broadcastable."""
    side_x, side_y = half_width + margin / 2, half_length + margin / 2  # the ring's middle lines
    nodes = jnp.stack([
        jnp.zeros_like(side_x),
        jnp.arctan2(2 * half_length / 3, side_x),
        jnp.arctan2(side_y, side_x),
        jnp.arctan2(side_y, 2 * half_width / 3),
        jnp.full_like(side_x, np.pi / 2),
    ])
    wrapped = camera_lib.wrap_half_pi(angle)
    a = jnp.abs(wrapped)
    step = np.pi / 8
    k = jnp.clip(jnp.floor(a / step).astype(jnp.int32), 0, 3)
    t = a / step - k
    aimed = nodes[k] * (1 - t) + nodes[k + 1] * t
    return camera_lib.wrap_half_pi(jnp.sign(wrapped) * aimed)


def _ring_free_of_tile(tile, layout, threshold_m):
    """(R,) bool: ring cells less than ``threshold_m`` shallower than the tile's reference."""
    return tile.area_depth[jnp.asarray(layout.ring_area)] - tile.reference > -threshold_m


def propose_pca(win: Window, model, config) -> Proposal:
    """The mask centroid, closing across the minor axis; quality = object height."""
    del model
    geo = win.geometry
    return Proposal(
        center=geo.centroid,
        angle=camera_lib.wrap_half_pi(jnp.float32(0.0) + geo.rotation),
        quality=win.background - win.object_depth,
        tile_reference=win.background,
        member=win.mask,
        branch=jnp.int32(BRANCH_BASELINE),
        alt_angles=jnp.zeros(0, jnp.float32),
        alt_free=jnp.zeros(0, bool),
    )


def propose_maf(win: Window, model, config) -> Proposal:
    """MAF9 tile of the mask's axis-aligned box (on the samples), its GPEM's angle in image
    axes (MAF's 0 is +u), grasp at the box centre."""
    layout = tiles_lib.MAF9
    us, vs, m_w, pixel = win.us, win.vs, win.mask, win.pixel
    umin, umax = masked_min_max(us, m_w)
    vmin, vmax = masked_min_max(vs, m_w)
    area = tiles_lib.ObjectArea(
        jnp.stack([(umin + umax) / 2, (vmin + vmax) / 2]),
        jnp.stack([(umax - umin + pixel) / 2, (vmax - vmin + pixel) / 2]),
        jnp.float32(0.0),
    )
    image_frame = tiles_lib.grid_frame(jnp.zeros(2), jnp.float32(0.0), (win.origin[0], win.origin[1]), pixel)  # x = u, y = v
    mean, count = tiles_lib.shared_frame_area_means(
        win.depth, image_frame, area.center[None], area.half_extent[None], win.margin_px, layout
    )
    tile = jax.tree.map(lambda a: a[0], tiles_lib.tile_from_means(mean, count, layout))
    angle_obj = gpem.predict_angle(model, tile.image[None])[0]
    rot = jnp.float32(0.0)
    d_env, d_obj = ring_stats(tile.area_depth, tile.valid, layout)
    alt_angles, alt_free = _tile_alternatives(_ring_free_of_tile(tile, layout, config.obstacle_threshold_m), layout, rot)
    return Proposal(
        center=area.center,
        angle=camera_lib.wrap_half_pi(angle_obj + rot),
        quality=d_env - d_obj,
        tile_reference=tile.reference,
        member=m_w,
        branch=jnp.int32(BRANCH_BASELINE),
        alt_angles=alt_angles,
        alt_free=alt_free,
    )


def insertion_depth(height_m, config):
    """How far below an object's top (metres) the finger tips go, for an object standing
    ``height_m`` above the table: ``insertion_fraction`` of its height (at or below the
    equator of round objects, where a squeeze does not push them out), at least
    ``insertion_m``, and at most the finger length less ``palm_clearance_m`` (the palm
    stays off the top). :func:`finger_tip_depth` also keeps the tips ``table_clearance_m``
    above the table."""
    return jnp.clip(
        config.insertion_fraction * height_m, config.insertion_m, config.finger_length_m - config.palm_clearance_m
    )


def finger_tip_depth(top_depth, background, config):
    """The planned finger-tip depth (metres along the camera axis) below an object whose top
    is at ``top_depth`` over a table at ``background`` (0 = no table estimate: the insertion
    of an object of height 0, no table limit)."""
    tip = top_depth + insertion_depth(jnp.where(background > 0, background - top_depth, 0.0), config)
    return jnp.where(background > 0, jnp.minimum(tip, background - config.table_clearance_m), tip)


TOP_READINGS = ("min", "median3_min")


def median3(depth):
    """(H, W) 3 x 3 median of each sample's valid neighbours (itself included; NaN where
    none has a reading). On a strided window the neighbours are the adjacent samples."""
    d = jnp.where(tiles_lib.valid_depth(depth), depth, jnp.nan)
    padded = jnp.pad(d, 1, constant_values=jnp.nan)
    h, w = depth.shape
    return jnp.nanmedian(jnp.stack([padded[i : i + h, j : j + w] for i in range(3) for j in range(3)]), axis=0)


def member_top_depth(win: Window, member, reading: str = "min"):
    """The top the grasp depth is measured from (the object's mean depth when the
    ``member`` samples hold no reading): ``"min"``, their shallowest reading; or
    ``"median3_min"``, their shallowest after a 3 x 3 median of the window's readings. The
    minimum of many noisy readings lies above the true top (under the D435 model at 0.08 px
    by a median 5 mm; the median's minimum 2 mm, and 0.2 mm or less on an exact image:
    docs/results.md, "Sensing")."""
    if reading not in TOP_READINGS:
        raise ValueError(f"top reading must be one of {TOP_READINGS}, got {reading!r}")
    depth = win.depth if reading == "min" else median3(win.depth)
    top = jnp.min(jnp.where(member & tiles_lib.valid_depth(depth), depth, jnp.inf))
    return jnp.where(jnp.isfinite(top), top, win.object_depth)


def propose_idt(win: Window, model, config) -> Proposal:
    """IAF17 of the rotated box (branch 0) or, when ``r_f >= free_ratio_threshold``, of the
    subarea of the divided box with the largest GQ (branch 1); the GPEM's angle in the PCA
    frame."""
    return _propose_iaf17(win, model, config, tip_referenced=False)


def propose_idt_aimed(win: Window, model, config) -> Proposal:
    """:func:`propose_idt` with the GPEM's angle, and the too-wide fallback's free classes,
    aimed at the ring cells they stand for in the chosen area's proportions
    (:func:`aim_at_ring_cells`); the same tile and the same GPEM."""
    return _propose_iaf17(win, model, config, tip_referenced=False, aimed=True)


def propose_idt_plus(win: Window, model, config) -> Proposal:
    """:func:`propose_idt` with a tip-referenced tile (:func:`idt_jax.tiles.normalise_to_level`
    at the planned finger-tip depth below the chosen area's top): its GPEM (trained on
    ``generator.reference="tip"`` tiles, configs/idt_plus.py) sees a neighbour as an
    obstacle exactly when the pads would hit it, and the too-wide fallback turns only to
    directions whose ring cells lie below the tips."""
    return _propose_iaf17(win, model, config, tip_referenced=True)


def propose_idt_plus_peak(win: Window, model, config) -> Proposal:
    """:func:`propose_idt_plus` with each ring cell read at its highest point instead of its
    mean (:func:`idt_jax.tiles.area_peaks`): a neighbour that fills part of a cell reads its
    full height, as the generator's obstacle cells do (each cell one height), so a pad's
    footprint over a cell is judged by what stands tallest in it. The samples within
    ``peak_clearance_m`` of the area's box are left out (the target's own rim when its mask
    falls short, mixed edge depths); a cell with none left keeps its mean. The same GPEM;
    GQ and the choice of area stay on the means."""
    return _propose_iaf17(win, model, config, tip_referenced=True, peak=True)


def _propose_iaf17(win: Window, model, config, tip_referenced: bool, aimed: bool = False, peak: bool = False) -> Proposal:
    layout = tiles_lib.IAF17
    geo, pixel = win.geometry, win.pixel
    xmin, xmax, ymin, ymax = geo.box
    box_w, box_l = xmax - xmin + pixel, ymax - ymin + pixel
    centroid, phi = geo.centroid, geo.rotation
    s = jnp.clip(jnp.round(box_l / config.n_div_px), 1, config.max_subareas).astype(jnp.int32)
    c_xy, c_half, c_band, c_valid, c_of_pixel = divided_candidates(geo.x, geo.y, win.mask, (xmin, xmax, ymin, ymax), config, s, pixel)
    c_center = jax.vmap(lambda p: to_image(centroid, p, phi))(c_xy)
    # The whole box first, then every subarea: all share the PCA frame, so one pass.
    box_xy = jnp.stack([(xmin + xmax) / 2, (ymin + ymax) / 2])
    centers_xy = jnp.concatenate([box_xy[None], c_xy])
    halves = jnp.concatenate([jnp.stack([box_w / 2, box_l / 2])[None], c_half])
    window_frame = tiles_lib.grid_frame(centroid, phi, (win.origin[0], win.origin[1]), pixel)
    mean, count = tiles_lib.shared_frame_area_means(win.depth, window_frame, centers_xy, halves, win.margin_px, layout)
    # GQ needs only the area depths; the tile image and GPEM only for the winner.
    _, filled, _ = tiles_lib.normalise_areas(mean, count > 0, layout)
    d_env, d_obj = ring_stats(filled, count > 0, layout)
    gq = d_env - d_obj
    c_gq = grasp_quality(d_env[1:], d_obj[1:], c_band, s, config.edge_discount)
    c_gq = jnp.where(c_valid & jnp.isfinite(c_gq), c_gq, -jnp.inf)
    best = jnp.argmax(c_gq)
    divided = (geo.free_ratio >= config.free_ratio_threshold) & jnp.any(c_valid)
    pick = jnp.where(divided, best + 1, 0)
    member = jnp.where(divided, c_of_pixel == best, win.mask)
    tile = tiles_lib.tile_from_means(mean[pick], count[pick], layout)
    area_depth = tile.area_depth
    if peak:  # ring cells at their highest point; the object area keeps its mean
        clearance = config.peak_clearance_m * win.margin_px / config.margin_m  # pixels at the object's depth
        top, n_top = tiles_lib.area_peaks(geo.x, geo.y, win.depth, centers_xy[pick], halves[pick], win.margin_px, layout,
                                          clearance)
        is_ring = jnp.zeros(layout.n_areas, bool).at[jnp.asarray(layout.ring_area)].set(True)
        area_depth = jnp.where(is_ring & (n_top > 0), top, area_depth)
    if tip_referenced:
        tip = finger_tip_depth(member_top_depth(win, member, config.top_reading), win.background, config)
        values, _, _ = tiles_lib.normalise_to_level(area_depth, tile.valid, tip, layout)
        image = tiles_lib.render_tile(values, layout)
        ring_free = area_depth[jnp.asarray(layout.ring_area)] > tip  # the pads pass above
    else:
        image = tile.image
        ring_free = _ring_free_of_tile(tile, layout, config.obstacle_threshold_m)
    aim = (lambda a: aim_at_ring_cells(a, halves[pick, 0], halves[pick, 1], win.margin_px)) if aimed else None
    alt_angles, alt_free = _tile_alternatives(ring_free, layout, phi, aim)
    angle_obj = gpem.predict_angle(model, image[None])[0]
    angle_obj = angle_obj if aim is None else aim(angle_obj)
    return Proposal(
        center=jnp.concatenate([geo.box_center[None], c_center])[pick],
        angle=camera_lib.wrap_half_pi(angle_obj + phi),
        quality=jnp.where(divided, c_gq[best], gq[0]),
        tile_reference=tile.reference,
        member=member,
        branch=jnp.where(divided, BRANCH_DIVIDED, BRANCH_WHOLE).astype(jnp.int32),
        alt_angles=alt_angles,
        alt_free=alt_free,
    )


PROPOSALS = {"idt": propose_idt, "maf": propose_maf, "pca": propose_pca, "idt_plus": propose_idt_plus,
             "idt_aimed": propose_idt_aimed, "idt_plus_peak": propose_idt_plus_peak}


def grasp_quality(d_env, d_obj, band, n_bands, edge_discount):
    """The paper's GQ (eq. 4-5): ``d_env - d_obj``, times ``edge_discount`` for the first and
    last band. All arrays broadcast; metres."""
    edge = (band == 0) | (band == n_bands - 1)
    return jnp.where(edge, edge_discount, 1.0) * (d_env - d_obj)


def ring_stats(area_depth, valid, layout):
    """Mean ring depth over valid ring areas (d_env) and the object-area depth (d_obj), from
    a tile's (..., A) filled area depths and validity."""
    ring = jnp.asarray(layout.ring_area)
    rv = valid[..., ring]
    d_env = jnp.sum(jnp.where(rv, area_depth[..., ring], 0.0), -1) / jnp.maximum(jnp.sum(rv, -1), 1)
    return d_env, area_depth[..., layout.object_area]


def _free_classes(ring_free, layout):
    """(R,) bool free ring cells -> (P,) bool: classes whose two ring cells are both free."""
    p = layout.n_pairs
    pair_free = ring_free[:p] & ring_free[p:]
    cls = datagen.class_of_pair(layout)
    return jnp.zeros(p, bool).at[jnp.asarray(cls)].set(pair_free)


def divided_candidates(x, y, mask, box, config, s, pixel):
    """Subareas of the divided branch: bands along the major axis, pieces within a band.

    ``x``, ``y``: object-frame coordinates (image pixels) of samples ``pixel`` pixels apart.

    Returns per candidate (C = max_subareas * pieces_per_band): centre (C, 2) and half
    extents (C, 2) in the object frame, band index (C,), validity (C,), and the (H, W)
    candidate id of every pixel (C for pixels in none).
    """
    xmin, xmax, ymin, ymax = box
    s_max, k = config.max_subareas, config.pieces_per_band
    length = ymax - ymin + pixel
    band_h = length / s
    band = jnp.clip(jnp.floor((y - (ymin - 0.5 * pixel)) / band_h), 0, s - 1).astype(jnp.int32)
    gap = config.piece_gap_px * pixel  # samples `pixel` apart: a gap of 1 bin is no gap
    n_bins = int(np.ceil(1.5 * config.window_px / config.piece_gap_px)) + 2
    bin_ = jnp.clip(jnp.floor((x - (xmin - 0.5 * pixel)) / gap), 0, n_bins - 1).astype(jnp.int32)
    flat = jnp.where(mask, band * n_bins + bin_, s_max * n_bins).reshape(-1)
    occ = jax.ops.segment_sum(jnp.ones_like(flat), flat, num_segments=s_max * n_bins + 1)[:-1]
    occ = occ.reshape(s_max, n_bins) > 0
    start = occ & ~jnp.pad(occ, ((0, 0), (1, 0)))[:, :-1]
    run_of_bin = jnp.where(occ, jnp.cumsum(start, axis=1) - 1, -1)  # (S, B)
    max_runs = n_bins // 2 + 1
    pix_run = run_of_bin[band, bin_]  # (H, W)
    seg = jnp.where(mask & (pix_run >= 0), band * max_runs + pix_run, s_max * max_runs).reshape(-1)
    run_count = jax.ops.segment_sum(jnp.ones_like(seg), seg, num_segments=s_max * max_runs + 1)[:-1]
    run_count = run_count.reshape(s_max, max_runs)
    top_count, top_run = jax.lax.top_k(run_count, k)  # (S, K), largest pieces first
    # Candidate id of every mask pixel (C when it is in no kept piece).
    match = (pix_run[..., None] == top_run[band]) & (top_count[band] > 0) & mask[..., None]  # (H, W, K)
    piece = jnp.argmax(match, axis=-1)
    n_cand = s_max * k
    cand = jnp.where(jnp.any(match, -1), band * k + piece, n_cand)
    flat_cand, flat_x = cand.reshape(-1), x.reshape(-1)
    cx_min = jax.ops.segment_min(flat_x, flat_cand, num_segments=n_cand + 1)[:-1]
    cx_max = jax.ops.segment_max(flat_x, flat_cand, num_segments=n_cand + 1)[:-1]
    band_of = jnp.arange(s_max * k) // k
    valid = (top_count.reshape(-1) > 0) & (band_of < s)
    y_lo = ymin - 0.5 * pixel + band_of * band_h
    center = jnp.stack([(cx_min + cx_max) / 2, y_lo + band_h / 2], -1)
    half = jnp.stack([(cx_max - cx_min + pixel) / 2, jnp.broadcast_to(band_h / 2, cx_min.shape)], -1)
    center = jnp.where(valid[:, None], center, 0.0)
    half = jnp.where(valid[:, None], half, 1.0)
    return center, half, band_of, valid, cand
