"""Whole-image statistics of every label of a segmentation (pixel counts per row and
column, depth sum), the numbers the planner sizes each object's window from. Pure and
jit-able; two implementations with the same result, chosen per backend."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from idt_jax import tiles as tiles_lib


@struct.dataclass
class LabelStats:
    """Whole-image statistics of one label of a label image (leading axes: one per label).

    Attributes:
      per_row: (H,) int32 pixels of the label in each row; per_col: (W,) in each column.
      with_depth: () int32 of them with a valid depth; depth_sum: () their depth sum, metres.
    """

    per_row: jax.Array
    per_col: jax.Array
    with_depth: jax.Array
    depth_sum: jax.Array


def label_stats(depth, labels, max_label) -> LabelStats:
    """:class:`LabelStats` of labels 1..max_label (leading axis ``max_label``); labels
    outside 1..max_label are ignored.

    Two implementations with the same result, picked by the backend: on a CPU two
    scatter-adds, one pass over the image (per-label reductions read it once per label:
    about 3.5x the time at 640 x 480 with 5 labels, profiled); elsewhere per-label masked
    reductions (on a GPU a scatter-add whose pixels mostly hit the same few bins serialises
    on atomics: pca planned 97,626 objects/s on an H100 with the scatter-adds, 564,220 on an
    H200 with per-label reductions)."""
    return jax.lax.platform_dependent(
        depth,
        labels,
        cpu=lambda d, l: one_pass(d, l, max_label),
        default=lambda d, l: per_label(d, l, max_label),
    )


def one_pass(depth, labels, max_label) -> LabelStats:
    h, w = labels.shape
    ok = tiles_lib.valid_depth(depth)
    lab = jnp.where((labels >= 1) & (labels <= max_label), labels, 0)
    rows = jnp.broadcast_to(jnp.arange(h)[:, None], (h, w))
    cols = jnp.broadcast_to(jnp.arange(w)[None, :], (h, w))
    values = jnp.stack([jnp.ones((h, w), jnp.float32), ok.astype(jnp.float32), jnp.where(ok, depth, 0.0)], -1)
    by_row = jax.ops.segment_sum(values.reshape(-1, 3), (lab * h + rows).reshape(-1), num_segments=(max_label + 1) * h)
    by_row = by_row.reshape(max_label + 1, h, 3)[1:]
    by_col = jax.ops.segment_sum(jnp.ones(h * w, jnp.int32), (lab * w + cols).reshape(-1), num_segments=(max_label + 1) * w)
    return LabelStats(
        per_row=jnp.round(by_row[..., 0]).astype(jnp.int32),
        per_col=by_col.reshape(max_label + 1, w)[1:],
        with_depth=jnp.round(jnp.sum(by_row[..., 1], -1)).astype(jnp.int32),
        depth_sum=jnp.sum(by_row[..., 2], -1),
    )


def per_label(depth, labels, max_label) -> LabelStats:
    mine = labels[None] == jnp.arange(1, max_label + 1)[:, None, None]  # (K, H, W)
    with_depth = mine & tiles_lib.valid_depth(depth)[None]
    return LabelStats(
        per_row=jnp.sum(mine, axis=2, dtype=jnp.int32),
        per_col=jnp.sum(mine, axis=1, dtype=jnp.int32),
        with_depth=jnp.sum(with_depth, axis=(1, 2), dtype=jnp.int32),
        depth_sum=jnp.sum(jnp.where(with_depth, depth[None], 0.0), axis=(1, 2)),
    )
