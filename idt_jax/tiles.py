"""Irregular average filter (IAF) and modified average filter (MAF): depth -> depth tile.

A *depth tile* summarises the depth around one object as a handful of constant areas
(Section 2 of the paper). The filter works in the **object frame**: image coordinates
rotated so that the object's major axis is vertical. In that frame the object area is an
axis-aligned box of half-extents ``(hw, hl)`` (pixels) around a centre ``(u, v)``; a context
margin ``m`` (pixels) grows it on every side. The grown box is cut into a ``G x G`` grid:

* columns ``[-hw-m, -hw]``, the box width split into ``inner_splits`` equal parts,
  ``[hw, hw+m]`` (rows likewise, with ``hl``);
* the inner cells merge into the single *object area*; the ``4 (G - 1)`` outer cells are the
  *ring* (surrounding areas).

Ring cell ``k`` is numbered counter-clockwise as the image is displayed, starting from the
cell right of centre, and stands for the direction ``k * 360 / R`` degrees (R ring cells).

Layouts shipped (DESIGN.md section 4):

* ``IAF17``: ``G = 5`` (box width split in three), 16 ring cells + object = 17 areas
  lettered a..q in reading order (``h`` the object), each drawn as a 10 x 10 cell: 50 x 50.
* ``MAF9``: ``G = 3`` (reference [10] of the paper), 8 ring cells + object, 20 x 20 cells:
  60 x 60.

Each area's value is the mean of its *valid* pixels (depth finite and > 0; 0 and NaN are
"no reading"). The filter never resamples the image: every pixel gets an area index from its
rotated coordinates and the means are segment sums, so it is jit-able, vmap-able over
objects and subareas, and resolution independent.

Conventions: depth in metres along the camera axis; ``u`` = column (right), ``v`` = row
(down); a rotation ``phi`` (radians) is the image-plane angle of the object frame's x axis
(the minor axis, angle 0 of Table 1), measured from +u towards -v (counter-clockwise as
displayed). A direction ``theta`` in the object frame is ``theta + phi`` in the image.

Tile normalisation (used identically by the data generator and the planner): the reference
level is the deepest valid ring area (the local free-space level, usually the table); each
area value becomes ``(depth - reference) / DEPTH_SCALE_M``, so free space reads 0,
obstacles 50-100 mm tall read -0.5..-1, and the object reads minus its height in units of
10 cm. Areas with no valid pixel take the reference (they look free) and are flagged in
``Tile.valid``. A *tip-referenced* tile (:func:`normalise_to_level`) measures from the
planned finger-tip depth instead: what a pad would hit reads negative, what it passes
above reads positive, whatever the neighbour's height.
"""

from __future__ import annotations

import dataclasses
import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

DEPTH_SCALE_M = 0.1
"""Depth differences are divided by this (metres) when a tile is normalised."""


@dataclasses.dataclass(frozen=True)
class TileLayout:
    """A tile layout as data: the grid, the ring order and the drawn cell size.

    Attributes:
      name: short identifier, used for checkpoints ("iaf17", "maf9").
      inner_splits: how many equal columns (and rows) the object box is cut into; the grid
        has ``inner_splits + 2`` cells per side.
      cell_px: side of each drawn cell of the output tile, pixels.
    """

    name: str
    inner_splits: int
    cell_px: int

    def __post_init__(self):
        if self.inner_splits < 1 or self.inner_splits % 2 == 0 or self.cell_px < 1:
            raise ValueError(
                f"TileLayout {self.name!r}: inner_splits must be odd and >= 1 (a ring cell must "
                f"sit right of centre), cell_px >= 1; got {self.inner_splits}, {self.cell_px}"
            )

    @property
    def grid(self) -> int:
        return self.inner_splits + 2

    @property
    def tile_px(self) -> int:
        """Side of the rendered tile, pixels."""
        return self.grid * self.cell_px

    @functools.cached_property
    def ring_cells(self) -> tuple[tuple[int, int], ...]:
        """(row, col) of ring cell k, counter-clockwise from the cell right of centre."""
        g = self.grid
        c = g // 2
        path = [(r, g - 1) for r in range(c, 0, -1)]  # up the right column
        path += [(0, col) for col in range(g - 1, 0, -1)]  # left along the top row
        path += [(r, 0) for r in range(0, g - 1)]  # down the left column
        path += [(g - 1, col) for col in range(0, g - 1)]  # right along the bottom row
        path += [(r, g - 1) for r in range(g - 1, c, -1)]  # up the right column to the start
        assert len(path) == 4 * (g - 1) and len(set(path)) == len(path)
        return tuple(path)

    @property
    def n_ring(self) -> int:
        return 4 * (self.grid - 1)

    @property
    def n_areas(self) -> int:
        return self.n_ring + 1

    @property
    def n_pairs(self) -> int:
        """Opposite ring cells (k, k + R/2) form a pair: one closing direction."""
        return self.n_ring // 2

    @functools.cached_property
    def cell_area(self) -> np.ndarray:
        """(G, G) int array: the area index of each grid cell.

        Areas are lettered in reading order; the object area takes its letter after the ring
        cells of the rows above it and the left/right ends of its first row (IAF17: a-e top
        row, f g, h = object, i-l, m-q bottom row).
        """
        g = self.grid
        out = np.full((g, g), -1, np.int64)
        nxt = 0
        for r in range(g):
            for col in (range(g) if r in (0, g - 1) else (0, g - 1)):
                out[r, col] = nxt
                nxt += 1
            if r == 1:  # the object's letter follows the ends of its first row
                out[1 : g - 1, 1 : g - 1] = nxt
                nxt += 1
        return out

    @property
    def object_area(self) -> int:
        return int(self.cell_area[1, 1])

    @functools.cached_property
    def ring_area(self) -> np.ndarray:
        """(R,) int array: area index of ring cell k."""
        return np.array([self.cell_area[r, c] for r, c in self.ring_cells], np.int64)

    @functools.cached_property
    def pixel_area(self) -> np.ndarray:
        """(S, S) int array: area index of every pixel of the rendered tile."""
        return np.kron(self.cell_area, np.ones((self.cell_px, self.cell_px), np.int64))

    def edges(self, half_extent: jax.Array, margin: jax.Array) -> jax.Array:
        """Cell boundaries along one axis, ``(G + 1,)``, for a half-extent and margin."""
        n = self.inner_splits
        inner = -half_extent + 2.0 * half_extent * jnp.arange(n + 1) / n
        return jnp.concatenate(
            [jnp.reshape(-half_extent - margin, (1,)), inner, jnp.reshape(half_extent + margin, (1,))]
        )

    def __hash__(self):
        return hash((self.name, self.inner_splits, self.cell_px))

    def __eq__(self, other):
        return isinstance(other, TileLayout) and (self.name, self.inner_splits, self.cell_px) == (
            other.name,
            other.inner_splits,
            other.cell_px,
        )


IAF17 = TileLayout(name="iaf17", inner_splits=3, cell_px=10)
MAF9 = TileLayout(name="maf9", inner_splits=1, cell_px=20)
LAYOUTS = {IAF17.name: IAF17, MAF9.name: MAF9}


def get_layout(name: str) -> TileLayout:
    """Looks a layout up by name; raises a ValueError naming the known ones."""
    try:
        return LAYOUTS[name]
    except KeyError:
        raise ValueError(f"unknown tile layout {name!r}; known: {sorted(LAYOUTS)}") from None


@struct.dataclass
class ObjectArea:
    """The object area ``h`` in the object frame.

    Attributes:
      center: (2,) pixel coordinates (u, v) of the box centre in the image.
      half_extent: (2,) half width (along the object frame's x, the minor axis) and half
        length (along its y, the major axis), pixels.
      rotation: () image-plane angle of the object frame's x axis, radians (see module doc).
    """

    center: jax.Array
    half_extent: jax.Array
    rotation: jax.Array


@struct.dataclass
class Tile:
    """A depth tile.

    Attributes:
      image: (S, S) float32 normalised tile (see module doc), the GPEM's input.
      area_depth: (A,) mean depth of each area, metres; empty areas hold the reference.
      valid: (A,) bool, whether each area had at least one valid pixel.
      reference: () the free-space level used for normalisation, metres.
    """

    image: jax.Array
    area_depth: jax.Array
    valid: jax.Array
    reference: jax.Array


def to_object_frame(u, v, center, rotation) -> tuple[jax.Array, jax.Array]:
    """Object-frame ``(x, y)`` (pixels) of image points ``(u, v)`` (any matching shapes) for
    an object frame centred at image point ``center`` (u, v) and rotated by ``rotation``
    (radians). ``x`` runs along the object's minor axis, ``y`` along the major axis pointing
    down the displayed tile (the image's +v when the rotation is 0)."""
    du, dv = u - center[0], v - center[1]
    c, s = jnp.cos(rotation), jnp.sin(rotation)
    return du * c - dv * s, du * s + dv * c


def object_frame_coords(shape: tuple[int, int], area: ObjectArea) -> tuple[jax.Array, jax.Array]:
    """Object-frame coordinates (:func:`to_object_frame`) of every pixel centre, ``(x, y)``
    each ``(H, W)``, pixels."""
    h, w = shape
    v, u = jnp.meshgrid(jnp.arange(h, dtype=jnp.float32), jnp.arange(w, dtype=jnp.float32), indexing="ij")
    return to_object_frame(u, v, area.center, area.rotation)


def _cell_index(coord: jax.Array, edges: jax.Array) -> jax.Array:
    """Cell of each coordinate for half-open cells ``[e_i, e_{i+1})``; -1 or G outside."""
    return jnp.sum(coord[..., None] >= edges, axis=-1) - 1


def _cell_rows_cols(shape, area: ObjectArea, margin, layout: TileLayout) -> tuple[jax.Array, jax.Array]:
    """(H, W) grid row and column of every pixel (outside the grid: -1 or G)."""
    x, y = object_frame_coords(shape, area)
    margin = jnp.asarray(margin, jnp.float32)
    row = _cell_index(y, layout.edges(area.half_extent[1], margin))
    col = _cell_index(x, layout.edges(area.half_extent[0], margin))
    return row, col


def area_index_map(shape: tuple[int, int], area: ObjectArea, margin, layout: TileLayout) -> jax.Array:
    """(H, W) int32 area index of every pixel; ``layout.n_areas`` for pixels outside the tile.

    Cells are half-open intervals ``[e_i, e_{i+1})`` of the object-frame coordinates.
    """
    return _area_of_cells(*_cell_rows_cols(shape, area, margin, layout), layout)


def _area_of_cells(row, col, layout: TileLayout) -> jax.Array:
    """Area index of grid cells (row, col); ``layout.n_areas`` outside the grid."""
    g = layout.grid
    inside = (col >= 0) & (col < g) & (row >= 0) & (row < g)
    idx = jnp.asarray(layout.cell_area, jnp.int32)[jnp.clip(row, 0, g - 1), jnp.clip(col, 0, g - 1)]
    return jnp.where(inside, idx, layout.n_areas).astype(jnp.int32)


def valid_depth(depth: jax.Array) -> jax.Array:
    """Bool mask of pixels with a reading (finite and > 0)."""
    return jnp.isfinite(depth) & (depth > 0)


def area_means(depth: jax.Array, area: ObjectArea, margin, layout: TileLayout) -> tuple[jax.Array, jax.Array]:
    """Mean valid depth and valid-pixel count of every area.

    Args:
      depth: (H, W) metres; 0 / NaN / inf are holes and are never averaged in.
      area: the object area in the object frame.
      margin: context margin, pixels (scalar).
      layout: the tile layout.

    Returns:
      ``(mean, count)``: (A,) float32 mean depth (0 where count is 0) and (A,) int32 count.

    The grid is separable in the object frame, so the per-cell sums are one small matrix
    product ``rows^T @ diag(values) @ cols`` of one-hot row and column memberships (fast on
    CPU and GPU, and batched cleanly under vmap), then the cells merge into areas.
    """
    depth = jnp.asarray(depth, jnp.float32)
    chex.assert_rank(depth, 2)
    row, col = _cell_rows_cols(depth.shape, area, margin, layout)
    g = layout.grid
    cells = jnp.arange(g)
    col_hot = (col[..., None] == cells).reshape(-1, g)
    row_hot = (row[..., None] == cells).reshape(-1, g)
    ok = valid_depth(depth).reshape(-1)
    vals = jnp.where(ok, depth.reshape(-1), 0.0)
    rows = row_hot.astype(jnp.float32)
    # Explicit float32 products: TF32 (a GPU's default) would round the depths to ~1 mm
    # and the pixel counts above 2048.
    cell_sum = jnp.matmul((rows * vals[:, None]).T, col_hot.astype(jnp.float32), precision="highest")  # (G, G)
    cell_count = jnp.matmul((rows * ok[:, None]).T, col_hot.astype(jnp.float32), precision="highest")
    cell_area = jnp.asarray(layout.cell_area.reshape(-1))
    total = jax.ops.segment_sum(cell_sum.reshape(-1), cell_area, num_segments=layout.n_areas)
    count = jax.ops.segment_sum(cell_count.reshape(-1), cell_area, num_segments=layout.n_areas)
    count = jnp.round(count).astype(jnp.int32)
    mean = jnp.where(count > 0, total / jnp.maximum(count, 1), 0.0)
    return mean, count


def area_peaks(x, y, depth, center, half_extent, margin, layout: TileLayout, clearance=0.0) -> tuple[jax.Array, jax.Array]:
    """The shallowest valid reading (the highest point) of every area, and its sample count.

    Where :func:`area_means` averages, a neighbour that fills a third of a ring cell reads a
    third of its height; its highest point reads all of it.

    Args:
      x, y: (...) object-frame coordinates of the samples (the frame of ``center``), pixels.
      depth: (...) metres, same shape; holes (0 / NaN / inf) are never taken.
      center: (2,) the area's centre; half_extent: (2,) its half width and half length.
      margin: context margin, pixels (scalar).
      layout: the tile layout.
      clearance: samples inside the area's box grown by this many pixels are left out
        (the ring's inner band; with a clearance the object area has no sample).

    Returns:
      ``(peak, count)``: (A,) float32 least depth (0 where count is 0) and (A,) int32 count.
      Cells are half-open ``[e_i, e_{i+1})``, as in :func:`area_index_map`.
    """
    depth = jnp.asarray(depth, jnp.float32)
    margin = jnp.asarray(margin, jnp.float32)
    n = layout.n_areas
    dx, dy = x - center[0], y - center[1]
    idx = _area_of_cells(_cell_index(dy, layout.edges(half_extent[1], margin)),
                         _cell_index(dx, layout.edges(half_extent[0], margin)), layout).reshape(-1)
    near = (jnp.abs(dx) < half_extent[0] + clearance) & (jnp.abs(dy) < half_extent[1] + clearance)
    ok = (idx < n) & (valid_depth(depth) & ~(near & (clearance > 0))).reshape(-1)
    idx = jnp.where(ok, idx, n)
    peak = jax.ops.segment_min(jnp.where(ok, depth.reshape(-1), jnp.inf), idx, num_segments=n + 1)[:n]
    count = jax.ops.segment_sum(ok.astype(jnp.int32), idx, num_segments=n + 1)[:n]
    return jnp.where(count > 0, peak, 0.0), count


def normalise_areas(area_depth: jax.Array, valid: jax.Array, layout: TileLayout):
    """Fills empty areas and normalises area depths (module doc). Shared by generator and planner.

    Args:
      area_depth: (..., A) mean depth per area, metres.
      valid: (..., A) bool, areas that had a reading.

    Returns:
      ``(values, filled_depth, reference)``: normalised (..., A), metres (..., A) with empty
      areas filled by the reference, and the reference level (...,).
    """
    ring = jnp.asarray(layout.ring_area)
    ring_depth = area_depth[..., ring]
    ring_valid = valid[..., ring]
    ring_max = jnp.max(jnp.where(ring_valid, ring_depth, -jnp.inf), axis=-1)
    obj_depth = area_depth[..., layout.object_area]
    obj_valid = valid[..., layout.object_area]
    reference = jnp.where(
        jnp.any(ring_valid, axis=-1), ring_max, jnp.where(obj_valid, obj_depth, 0.0)
    )
    filled = jnp.where(valid, area_depth, reference[..., None])
    values = (filled - reference[..., None]) / DEPTH_SCALE_M
    return values, filled, reference


def normalise_to_level(area_depth: jax.Array, valid: jax.Array, level: jax.Array, layout: TileLayout):
    """Like :func:`normalise_areas` but measured from a given depth ``level`` (...,) metres
    (the planned finger-tip depth of a tip-referenced tile): areas deeper than the level
    read positive (a pad passes above them), shallower ones negative (a pad would hit them).
    Empty areas are filled as in :func:`normalise_areas` (with the free-space level).

    Returns ``(values, filled_depth, level)``, shaped as :func:`normalise_areas`' outputs."""
    _, filled, _ = normalise_areas(area_depth, valid, layout)
    level = jnp.asarray(level, jnp.float32)
    return (filled - level[..., None]) / DEPTH_SCALE_M, filled, level


def render_tile(values: jax.Array, layout: TileLayout) -> jax.Array:
    """Draws per-area values as the tile image: (..., A) -> (..., S, S)."""
    return values[..., jnp.asarray(layout.pixel_area)]


@struct.dataclass
class GridFrame:
    """Object-frame coordinates of a regular grid of pixels: pixel (row r, column c) of the
    depth array lies at ``origin + r * per_row + c * per_col`` (each (2,) = (x, y), pixels).

    Built by :func:`grid_frame`; the planner's strided windows are such grids."""

    origin: jax.Array
    per_row: jax.Array
    per_col: jax.Array

    def coords(self, shape: tuple[int, int]) -> tuple[jax.Array, jax.Array]:
        """(x, y), each (H, W): object-frame coordinates of every pixel of the grid."""
        r = jnp.arange(shape[0], dtype=jnp.float32)[:, None]
        c = jnp.arange(shape[1], dtype=jnp.float32)[None, :]
        return tuple(self.origin[i] + r * self.per_row[i] + c * self.per_col[i] for i in range(2))


def grid_frame(center, rotation, top_left=(0.0, 0.0), stride=1.0) -> GridFrame:
    """The :class:`GridFrame` of the image pixels ``(u, v) = top_left + stride * (c, r)`` in
    the object frame centred at image point ``center`` (u, v) with ``rotation`` (radians)."""
    c, s = jnp.cos(rotation), jnp.sin(rotation)
    origin = jnp.stack(to_object_frame(top_left[0], top_left[1], center, rotation))
    return GridFrame(origin, stride * jnp.stack([-s, c]), stride * jnp.stack([c, s]))


def _grid_count_at_or_below(breaks: jax.Array, q0, dq_row, dq_col, shape) -> jax.Array:
    """``#{breaks <= q(r, c)}`` for every pixel of an (H, W) grid whose coordinate is affine,
    ``q(r, c) = q0 + r * dq_row + c * dq_col`` (``searchsorted(breaks, q, "right")``).

    Along a row q is monotone in c, so each breakpoint is crossed at one column: scatter a 1
    at every (row, crossing column), then a prefix sum along the row counts them. That is
    H x N crossings instead of H x W binary searches (a few times faster on a CPU). Pixels
    within float32 rounding (~1e-5 px) of a breakpoint may land on either side."""
    h, w = shape
    n = breaks.shape[0]
    along_row = q0 + dq_row * jnp.arange(h, dtype=jnp.float32)  # q at column 0
    step = jnp.where(dq_col == 0, 1e-20, dq_col)  # a constant row: every crossing off the grid
    t = (breaks[None, :] - along_row[:, None]) / step  # (H, N): where q(r, t) = break
    # step > 0: counted from column ceil(t); step < 0: counted up to floor(t), i.e. all but
    # those counted from floor(t) + 1.
    first = jnp.where(step > 0, jnp.ceil(t), jnp.floor(t) + 1.0)
    first = jnp.clip(first, 0, w).astype(jnp.int32)  # w: never on the grid
    rows = jnp.broadcast_to(jnp.arange(h)[:, None], first.shape)
    hits = jnp.zeros((h, w + 1), jnp.int32).at[rows, first].add(1)
    from_left = jnp.cumsum(hits[:, :w], axis=1)
    return jnp.where(step > 0, from_left, n - from_left)


def shared_frame_area_means(
    depth: jax.Array, frame: GridFrame, centers: jax.Array, half_extents: jax.Array, margin, layout: TileLayout
) -> tuple[jax.Array, jax.Array]:
    """:func:`area_means` of many object areas that share one rotation, in one pass.

    The planner tiles the whole box and every subarea of an object in the same object
    frame. Computing each tile on its own visits every pixel once per tile and multiplies
    (pixels x grid x grid); here every pixel is visited once: the cell edges of all tiles are
    merged into sorted breakpoints per axis, each pixel falls into one strip cell of that
    breakpoint grid (one scatter-add of its depth and validity), and a summed-area table of
    the strip grid gives every tile cell as four look-ups. Cell membership is the same
    half-open ``[e_i, e_{i+1})`` test as :func:`area_index_map` (the strips between two
    breakpoints lie wholly inside or outside each cell), so the result equals
    :func:`area_means` up to float rounding of the pixel coordinates.

    Args:
      depth: (H, W) metres; holes (0 / NaN / inf) are never averaged in.
      frame: where every pixel of ``depth`` lies in the object frame (:func:`grid_frame`).
      centers: (C, 2) area centres in that frame; half_extents: (C, 2).
      margin: context margin, pixels (scalar).
      layout: the tile layout.

    Returns:
      ``(mean, count)``: (C, A) float32 mean depth (0 where count is 0) and (C, A) int32.
    """
    depth = jnp.asarray(depth, jnp.float32)
    margin = jnp.asarray(margin, jnp.float32)
    row_edges = centers[:, 1:2] + jax.vmap(lambda h: layout.edges(h, margin))(half_extents[:, 1])  # (C, G+1)
    col_edges = centers[:, 0:1] + jax.vmap(lambda h: layout.edges(h, margin))(half_extents[:, 0])
    by, bx = jnp.sort(row_edges.reshape(-1)), jnp.sort(col_edges.reshape(-1))
    ny, nx = by.size + 1, bx.size + 1
    # Strip of each pixel: how many breakpoints lie at or below its coordinate.
    o, dr, dc = frame.origin, frame.per_row, frame.per_col
    strip_x = _grid_count_at_or_below(bx, o[0], dr[0], dc[0], depth.shape).reshape(-1)
    strip_y = _grid_count_at_or_below(by, o[1], dr[1], dc[1], depth.shape).reshape(-1)
    ok = valid_depth(depth).reshape(-1)
    # Depths relative to one level keep the float32 prefix sums precise to well under 0.1 mm.
    level = jnp.sum(jnp.where(ok, depth.reshape(-1), 0.0)) / jnp.maximum(jnp.sum(ok), 1)
    weights = jnp.stack([jnp.where(ok, depth.reshape(-1) - level, 0.0), ok.astype(jnp.float32)], -1)
    hist = jax.ops.segment_sum(weights, strip_y * nx + strip_x, num_segments=ny * nx).reshape(ny, nx, 2)
    table = jnp.pad(jnp.cumsum(jnp.cumsum(hist, 0), 1), ((1, 0), (1, 0), (0, 0)))  # table[i, j] = sum over a < i, b < j
    # Cell [e_i, e_{i+1}) holds the strips s with #(B < e_i) < s <= #(B < e_{i+1}).
    ry = jnp.searchsorted(by, row_edges, side="left") + 1  # (C, G+1)
    rx = jnp.searchsorted(bx, col_edges, side="left") + 1
    y0, y1 = ry[:, :-1, None], ry[:, 1:, None]  # (C, G, 1)
    x0, x1 = rx[:, None, :-1], rx[:, None, 1:]  # (C, 1, G)
    cells = table[y1, x1] - table[y0, x1] - table[y1, x0] + table[y0, x0]  # (C, G, G, 2)
    to_area = jnp.asarray(np.eye(layout.n_areas, dtype=np.float32)[layout.cell_area.reshape(-1)])  # (G*G, A)
    sums = jnp.einsum("cgk,ga->cak", cells.reshape(cells.shape[0], -1, 2), to_area, precision="highest")
    count = jnp.round(sums[..., 1]).astype(jnp.int32)
    mean = jnp.where(count > 0, sums[..., 0] / jnp.maximum(count, 1) + level, 0.0)
    return mean, count


def tile_from_means(mean: jax.Array, count: jax.Array, layout: TileLayout) -> Tile:
    """Tile(s) from per-area means and counts ((..., A) each): fill, normalise, draw."""
    valid = count > 0
    values, filled, reference = normalise_areas(mean, valid, layout)
    return Tile(image=render_tile(values, layout), area_depth=filled, valid=valid, reference=reference)


def make_tile(depth: jax.Array, area: ObjectArea, margin, layout: TileLayout) -> Tile:
    """The irregular (or modified) average filter: depth image + object area -> Tile.

    Args:
      depth: (H, W) float metres, holes as 0 or NaN.
      area: object area in the object frame (pixels, radians).
      margin: context margin around the area, pixels.
      layout: ``IAF17``, ``MAF9`` or another TileLayout.
    """
    mean, count = area_means(depth, area, margin, layout)
    return tile_from_means(mean, count, layout)
