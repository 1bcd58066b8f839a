"""Automatic generation of labelled depth tiles (Section 3 of the paper, DESIGN.md section 5).

A *case* is an obstacle pattern of the ring: bit ``k`` of an integer pattern is 1 when ring
cell ``k`` is an obstacle. The label is a function of the pattern alone:

* pair ``k`` (cells ``k`` and ``k + R/2``, the closing direction ``k * 180 / (R/2)`` degrees)
  is *free* when both of its cells are free;
* its *clearance* is the number of free cells among the ring neighbours of its two cells,
  ``k - 1, k + 1, k + R/2 - 1, k + R/2 + 1`` (mod R);
* the label is the free pair of largest clearance; ties go to the smaller ``|angle|``
  (closer to the minor axis), then to the positive angle;
* a pattern with no free pair has no label and is never used.

Classes are numbered in increasing angle (Table 1 for IAF17: -67.5, -45, ..., 67.5, 90 deg;
MAF9: -45, 0, 45, 90), angles in (-90, 90] degrees in the object frame (0 = closing along the
minor axis, 90 = along the major axis).

Sampling sets the angle first, as the paper does: the class is drawn uniformly, then a
pattern uniformly among those whose label is that class (an index into a per-class table of
the exhaustive labelled set, so no rejection loop). Depths are then drawn in metres: a
background (free-space) level, obstacles 50-100 mm shallower than it per cell, free cells
within ``free_jitter_m`` (15 mm) of it, and an object of random height; the tile is
normalised exactly as the planner normalises a real one (:func:`idt_jax.tiles.normalise_areas`).

``reference="tip"`` draws *tip-referenced* tiles (:func:`idt_jax.tiles.normalise_to_level`)
for a GPEM that judges a neighbour by whether the pads would hit it: the finger tips go to
the depth the planner would send them to (the object's top plus its insertion depth, at
least ``tip_clearance_m`` above the table); an obstacle cell is a neighbour taller than the
tips (by at least ``tip_margin_m``, at most ``neighbour_height_m[1]``), a free cell is the
table or, with probability ``low_neighbour_fraction``, a neighbour lower than the tips (by at
least ``tip_margin_m``). The label rule is unchanged: it reads only the pattern.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from idt_jax import tiles as tiles_lib
from idt_jax.tiles import TileLayout


REFERENCES = ("table", "tip")
"""Tile references: the paper's free-space level, or the planned finger-tip depth."""


@dataclasses.dataclass(frozen=True)
class GeneratorConfig:
    """Depth distributions of generated tiles, metres (uniform ranges ``(low, high)``).

    Attributes:
      background_m: free-space (table) depth from the camera.
      obstacle_gap_m: how much shallower an obstacle cell is than free space (the paper's
        50-100), drawn per cell.
      object_height_m: object top above free space.
      free_jitter_m: each free cell is up to this much shallower than the background
        (uniform, per cell). A real tile's free cells are never exactly equal (a sliver of a
        neighbour, a tilted table, sensor noise); without this the GPEM sees such tiles as
        out of distribution. 0 gives the paper's exact two-level tiles.
    """

    background_m: tuple[float, float] = (0.40, 0.90)
    obstacle_gap_m: tuple[float, float] = (0.05, 0.10)
    object_height_m: tuple[float, float] = (0.01, 0.15)
    free_jitter_m: float = 0.015
    # reference="tip" only (module docstring). The insertion rule's numbers are the
    # planner's defaults (PlannerConfig: insertion_fraction, insertion_m, finger_length_m -
    # palm_clearance_m, table_clearance_m; a test keeps them equal).
    reference: str = "table"
    neighbour_height_m: tuple[float, float] = (0.01, 0.15)
    low_neighbour_fraction: float = 0.3
    tip_margin_m: float = 0.005
    insertion_fraction: float = 0.6
    insertion_m: tuple[float, float] = (0.025, 0.04)
    tip_clearance_m: float = 0.005

    def __post_init__(self):
        if self.reference not in REFERENCES:
            raise ValueError(f"GeneratorConfig.reference must be one of {REFERENCES}, got {self.reference!r}")
        lo, hi = self.neighbour_height_m
        if not 0 < lo <= hi:
            raise ValueError(f"GeneratorConfig.neighbour_height_m must satisfy 0 < low <= high, got {(lo, hi)}")
        lo, hi = self.insertion_m
        if not 0 < lo <= hi or not 0 < self.insertion_fraction <= 1:
            raise ValueError("GeneratorConfig: insertion_m must satisfy 0 < low <= high, insertion_fraction in (0, 1]")
        if not 0 <= self.low_neighbour_fraction <= 1 or not self.tip_margin_m >= 0 or not self.tip_clearance_m >= 0:
            raise ValueError("GeneratorConfig: low_neighbour_fraction in [0, 1], tip_margin_m and tip_clearance_m >= 0")
        for name in ("background_m", "obstacle_gap_m", "object_height_m"):
            lo, hi = getattr(self, name)
            if not (0 < lo <= hi):
                raise ValueError(f"GeneratorConfig.{name} must satisfy 0 < low <= high, got {(lo, hi)}")
        if not 0 <= self.free_jitter_m < self.obstacle_gap_m[0]:
            raise ValueError(
                f"GeneratorConfig.free_jitter_m must be in [0, obstacle_gap_m[0]), got {self.free_jitter_m}"
            )
        if self.object_height_m[1] >= self.background_m[0] or self.obstacle_gap_m[1] >= self.background_m[0]:
            raise ValueError("GeneratorConfig: heights must stay below the nearest background depth")


# ---------------------------------------------------------------------------------------
# Classes and the label rule


def pair_angles_deg(layout: TileLayout) -> np.ndarray:
    """(P,) closing angle of pair k in degrees, wrapped to (-90, 90]."""
    a = np.arange(layout.n_pairs) * 180.0 / layout.n_pairs
    return np.where(a > 90.0, a - 180.0, a)


def class_angles_deg(layout: TileLayout) -> np.ndarray:
    """(P,) angle of each class, degrees, increasing (Table 1 order for IAF17)."""
    return np.sort(pair_angles_deg(layout))


def class_angles_rad(layout: TileLayout) -> np.ndarray:
    return np.deg2rad(class_angles_deg(layout)).astype(np.float32)


def class_of_pair(layout: TileLayout) -> np.ndarray:
    """(P,) class index of pair k."""
    return np.searchsorted(class_angles_deg(layout), pair_angles_deg(layout)).astype(np.int32)


def tie_rank_of_pair(layout: TileLayout) -> np.ndarray:
    """(P,) preference of pair k among equal clearances: 0 is preferred (smallest |angle|,
    then positive)."""
    a = pair_angles_deg(layout)
    order = sorted(range(len(a)), key=lambda k: (abs(a[k]), -a[k]))
    rank = np.empty(len(a), np.int32)
    rank[order] = np.arange(len(a))
    return rank


def pattern_bits(patterns: jax.Array, layout: TileLayout) -> jax.Array:
    """(...,) int patterns -> (..., R) bool, True where ring cell k is an obstacle."""
    k = jnp.arange(layout.n_ring)
    return ((jnp.asarray(patterns)[..., None] >> k) & 1).astype(bool)


def label_of_obstacles(obstacle: jax.Array, layout: TileLayout) -> jax.Array:
    """The label rule on (..., R) bool obstacle flags -> (...,) int32 class, -1 if none."""
    free = ~obstacle
    r, p = layout.n_ring, layout.n_pairs
    k = np.arange(p)
    pair_free = free[..., k] & free[..., k + p]
    neighbours = np.stack([(k - 1) % r, (k + 1) % r, (k + p - 1) % r, (k + p + 1) % r], -1)
    clearance = jnp.sum(free[..., neighbours], axis=-1)
    # Larger clearance first, then tie rank: a single integer score.
    score = jnp.where(pair_free, clearance * p + (p - 1 - jnp.asarray(tie_rank_of_pair(layout))), -1)
    best = jnp.argmax(score, axis=-1)
    cls = jnp.asarray(class_of_pair(layout))[best]
    return jnp.where(jnp.any(pair_free, axis=-1), cls, -1).astype(jnp.int32)


@functools.lru_cache(maxsize=None)
def exhaustive_patterns(layout: TileLayout) -> tuple[np.ndarray, np.ndarray]:
    """Every labelled obstacle pattern and its label, sorted by (label, pattern).

    Returns:
      ``(patterns, labels)``: (N,) int32 each. N = 2^R - 3^(R/2) (a pattern is unlabelled
      when none of the R/2 pairs is free: 3 of the 4 states of each pair).
    """
    all_patterns = np.arange(2**layout.n_ring, dtype=np.int64)
    with jax.ensure_compile_time_eval():  # may be first called while tracing a jitted step
        labels = np.asarray(label_of_obstacles(pattern_bits(all_patterns, layout), layout))
    keep = labels >= 0
    order = np.lexsort((all_patterns[keep], labels[keep]))
    return all_patterns[keep][order].astype(np.int32), labels[keep][order].astype(np.int32)


@functools.lru_cache(maxsize=None)
def _class_table(layout: TileLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Patterns sorted by class, the first index of each class and each class's count."""
    patterns, labels = exhaustive_patterns(layout)
    counts = np.bincount(labels, minlength=layout.n_pairs)
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return patterns, offsets.astype(np.int32), counts.astype(np.int32)


# ---------------------------------------------------------------------------------------
# Depths and tiles


def area_depths_of_patterns(key, patterns, layout: TileLayout, config: GeneratorConfig = GeneratorConfig()):
    """Random area depths (metres) for given obstacle patterns: (N,) -> (N, A)."""
    n = patterns.shape[0]
    k_bg, k_gap, k_obj, k_jit = jax.random.split(key, 4)
    background = jax.random.uniform(k_bg, (n, 1), minval=config.background_m[0], maxval=config.background_m[1])
    gap = jax.random.uniform(
        k_gap, (n, layout.n_ring), minval=config.obstacle_gap_m[0], maxval=config.obstacle_gap_m[1]
    )
    height = jax.random.uniform(
        k_obj, (n,), minval=config.object_height_m[0], maxval=config.object_height_m[1]
    )
    jitter = jax.random.uniform(k_jit, (n, layout.n_ring), maxval=config.free_jitter_m)
    ring = background - jnp.where(pattern_bits(patterns, layout), gap, jitter)
    depth = jnp.zeros((n, layout.n_areas), jnp.float32)
    depth = depth.at[:, jnp.asarray(layout.ring_area)].set(ring)
    return depth.at[:, layout.object_area].set(background[:, 0] - height)


def tip_height(object_height, config: GeneratorConfig = GeneratorConfig()):
    """Height of the finger tips above the table (metres) for an object ``object_height``
    tall, by the planner's insertion rule (:func:`idt_jax.planner.insertion_depth`)."""
    insertion = jnp.clip(config.insertion_fraction * object_height, *config.insertion_m)
    return jnp.maximum(object_height - insertion, config.tip_clearance_m)


def tip_area_depths_of_patterns(key, patterns, layout: TileLayout, config: GeneratorConfig = GeneratorConfig()):
    """Random area depths for obstacle patterns, tip-referenced (module docstring):
    (N,) -> ((N, A) metres, (N,) finger-tip depth, metres)."""
    n, r = patterns.shape[0], layout.n_ring
    k_bg, k_obj, k_tall, k_low, k_which, k_jit = jax.random.split(key, 6)
    background = jax.random.uniform(k_bg, (n,), minval=config.background_m[0], maxval=config.background_m[1])
    height = jax.random.uniform(k_obj, (n,), minval=config.object_height_m[0], maxval=config.object_height_m[1])
    tip = tip_height(height, config)[:, None]
    lo, hi = config.neighbour_height_m
    tall_lo = jnp.maximum(lo, tip + config.tip_margin_m)
    tall = tall_lo + jax.random.uniform(k_tall, (n, r)) * jnp.maximum(hi - tall_lo, 0.0)
    low = jax.random.uniform(k_low, (n, r)) * jnp.maximum(tip - config.tip_margin_m, 0.0)
    table = jnp.minimum(jax.random.uniform(k_jit, (n, r), maxval=config.free_jitter_m),
                        jnp.maximum(tip - config.tip_margin_m, 0.0))
    free = jnp.where(jax.random.uniform(k_which, (n, r)) < config.low_neighbour_fraction, low, table)
    ring = background[:, None] - jnp.where(pattern_bits(patterns, layout), tall, free)
    depth = jnp.zeros((n, layout.n_areas), jnp.float32)
    depth = depth.at[:, jnp.asarray(layout.ring_area)].set(ring)
    depth = depth.at[:, layout.object_area].set(background - height)
    return depth, background - tip[:, 0]


def render_area_depths(depth, layout: TileLayout):
    """(N, A) area depths, metres, every area valid -> normalised tiles (N, S, S)."""
    values, _, _ = tiles_lib.normalise_areas(depth, jnp.ones_like(depth, bool), layout)
    return tiles_lib.render_tile(values, layout)


def _tiles_and_depths(key, patterns, layout: TileLayout, config: GeneratorConfig):
    """(N,) obstacle patterns -> (rendered tiles (N, S, S), their area depths (N, A) metres),
    referenced as ``config.reference`` says."""
    if config.reference == "tip":
        depth, tip_depth = tip_area_depths_of_patterns(key, patterns, layout, config)
        values, _, _ = tiles_lib.normalise_to_level(depth, jnp.ones_like(depth, bool), tip_depth, layout)
        return tiles_lib.render_tile(values, layout), depth
    depth = area_depths_of_patterns(key, patterns, layout, config)
    return render_area_depths(depth, layout), depth


def tiles_of_patterns(key, patterns, layout: TileLayout, config: GeneratorConfig = GeneratorConfig()):
    """Rendered, normalised tiles (N, S, S) for (N,) obstacle patterns, random depths
    (referenced as ``config.reference`` says)."""
    return _tiles_and_depths(key, patterns, layout, config)[0]


def sample_patterns(key, n: int, layout: TileLayout) -> tuple[jax.Array, jax.Array]:
    """Class first (uniform), then a pattern uniformly among that class's: (N,), (N,)."""
    table, offsets, counts = (jnp.asarray(a) for a in _class_table(layout))
    k_cls, k_idx = jax.random.split(key)
    labels = jax.random.randint(k_cls, (n,), 0, layout.n_pairs)
    u = jax.random.uniform(k_idx, (n,))
    within = jnp.minimum((u * counts[labels]).astype(jnp.int32), counts[labels] - 1)
    return table[offsets[labels] + within], labels.astype(jnp.int32)


def generate(key, n: int, layout: TileLayout, config: GeneratorConfig = GeneratorConfig()):
    """One labelled batch drawn on the device: ``(key, n) -> (tiles (n, S, S), labels (n,))``.

    Pure and jit-able with ``n`` and ``layout`` static; fused into the training step.
    """
    k_pat, k_depth = jax.random.split(key)
    patterns, labels = sample_patterns(k_pat, n, layout)
    return tiles_of_patterns(k_depth, patterns, layout, config), labels


def generate_with_patterns(key, n: int, layout: TileLayout, config: GeneratorConfig = GeneratorConfig()):
    """Like :func:`generate` but also returns the (n,) patterns and (n, A) area depths."""
    k_pat, k_depth = jax.random.split(key)
    patterns, labels = sample_patterns(k_pat, n, layout)
    tiles, depth = _tiles_and_depths(k_depth, patterns, layout, config)
    return tiles, labels, patterns, depth
