"""IAF / MAF against a deliberately slow pixel-loop NumPy reference."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from idt_jax import tiles
from idt_jax.tiles import IAF17, MAF9, ObjectArea


def reference_area_means(depth, center, half_extent, rotation, margin, layout, top_left=(0, 0), stride=1):
    """Loops over pixels; float64; returns (means, counts, min distance of a pixel to an edge).

    Pixel (v, u) of ``depth`` lies at image point ``top_left + stride * (u, v)``."""
    h, w = depth.shape
    g = layout.grid
    n = layout.inner_splits

    def edges(he):
        inner = [-he + 2 * he * j / n for j in range(n + 1)]
        return [-he - margin] + inner + [he + margin]

    ex, ey = edges(half_extent[0]), edges(half_extent[1])
    sums = np.zeros(layout.n_areas)
    counts = np.zeros(layout.n_areas, int)
    closest = math.inf
    c, s = math.cos(rotation), math.sin(rotation)
    for v in range(h):
        for u in range(w):
            du, dv = top_left[0] + stride * u - center[0], top_left[1] + stride * v - center[1]
            x = du * c - dv * s
            y = du * s + dv * c
            closest = min(closest, min(abs(x - e) for e in ex), min(abs(y - e) for e in ey))
            col = row = None
            for i in range(g):
                if ex[i] <= x < ex[i + 1]:
                    col = i
                if ey[i] <= y < ey[i + 1]:
                    row = i
            if col is None or row is None:
                continue
            d = depth[v, u]
            if not (math.isfinite(d) and d > 0):
                continue
            a = layout.cell_area[row, col]
            sums[a] += d
            counts[a] += 1
    means = np.where(counts > 0, sums / np.maximum(counts, 1), 0.0)
    return means, counts, closest


def random_case(rng, shape=(36, 48)):
    depth = rng.uniform(0.3, 0.9, shape)
    holes = rng.random(shape) < 0.1
    depth[holes] = rng.choice([0.0, np.nan], holes.sum())
    center = rng.uniform([10, 8], [shape[1] - 10, shape[0] - 8])
    half = rng.uniform([2.0, 3.0], [7.0, 10.0])
    rotation = rng.uniform(-math.pi, math.pi)
    margin = rng.uniform(2.0, 6.0)
    return depth.astype(np.float32), center, half, rotation, margin


@pytest.mark.parametrize("layout", [IAF17, MAF9], ids=lambda l: l.name)
def test_area_means_match_pixel_loop_reference(layout):
    rng = np.random.default_rng(0)
    done = 0
    while done < 6:
        depth, center, half, rot, margin = random_case(rng)
        ref_mean, ref_count, closest = reference_area_means(depth.astype(np.float64), center, half, rot, margin, layout)
        if closest < 1e-3:  # float32 vs float64 could place this pixel in either cell
            continue
        area = ObjectArea(jnp.asarray(center, jnp.float32), jnp.asarray(half, jnp.float32), jnp.float32(rot))
        mean, count = tiles.area_means(depth, area, margin, layout)
        np.testing.assert_array_equal(np.asarray(count), ref_count)
        idx = np.asarray(tiles.area_index_map(depth.shape, area, margin, layout))
        ok = np.isfinite(depth) & (depth > 0)
        np.testing.assert_array_equal(np.bincount(idx[ok], minlength=layout.n_areas + 1)[:-1], ref_count)
        np.testing.assert_allclose(np.asarray(mean), ref_mean, rtol=1e-5, atol=1e-6)
        done += 1



def reference_area_peaks(x, y, depth, center, half_extent, margin, layout, clearance=0.0):
    """Loops over samples at object-frame (x, y); float64; returns (least depth per area, 0
    where none; counts; min distance of a sample to an edge). With a clearance, samples
    inside the box grown by it are skipped."""
    g, n = layout.grid, layout.inner_splits

    def edges(he):
        return [-he - margin] + [-he + 2 * he * j / n for j in range(n + 1)] + [he + margin]

    ex, ey = edges(half_extent[0]), edges(half_extent[1])
    peaks = np.full(layout.n_areas, np.inf)
    counts = np.zeros(layout.n_areas, int)
    closest = math.inf
    for xi, yi, d in zip(x.ravel() - center[0], y.ravel() - center[1], depth.ravel()):
        grown = (half_extent[0] + clearance, half_extent[1] + clearance)
        closest = min(closest, min(abs(xi - e) for e in ex), min(abs(yi - e) for e in ey))
        if clearance > 0:
            closest = min(closest, abs(abs(xi) - grown[0]), abs(abs(yi) - grown[1]))
            if abs(xi) < grown[0] and abs(yi) < grown[1]:
                continue
        col = next((i for i in range(g) if ex[i] <= xi < ex[i + 1]), None)
        row = next((i for i in range(g) if ey[i] <= yi < ey[i + 1]), None)
        if col is None or row is None or not (math.isfinite(d) and d > 0):
            continue
        a = layout.cell_area[row, col]
        peaks[a] = min(peaks[a], d)
        counts[a] += 1
    return np.where(counts > 0, peaks, 0.0), counts, closest


@pytest.mark.parametrize("layout", [IAF17, MAF9], ids=lambda l: l.name)
def test_area_peaks_match_sample_loop_reference(layout):
    """tiles.area_peaks: the least valid depth of every area and its sample count, on random
    depth with holes, against a plain loop; the counts are area_means' on the same area."""
    rng = np.random.default_rng(3)
    done = 0
    while done < 8:
        depth, center, half, rot, margin = random_case(rng)
        clearance = 0.0 if done % 2 == 0 else float(rng.uniform(0.5, 2.5))
        v, u = np.meshgrid(np.arange(depth.shape[0]), np.arange(depth.shape[1]), indexing="ij")
        x, y = (np.asarray(a, np.float64) for a in tiles.to_object_frame(u, v, (0.0, 0.0), rot))
        ref_peak, ref_count, closest = reference_area_peaks(x, y, depth.astype(np.float64), center, half, margin, layout,
                                                            clearance)
        if closest < 1e-3:
            continue
        peak, count = tiles.area_peaks(jnp.asarray(x, jnp.float32), jnp.asarray(y, jnp.float32), depth,
                                       jnp.asarray(center, jnp.float32), jnp.asarray(half, jnp.float32), margin, layout,
                                       clearance)
        np.testing.assert_array_equal(np.asarray(count), ref_count)
        np.testing.assert_allclose(np.asarray(peak), ref_peak, rtol=0, atol=1e-7)
        done += 1


def test_a_partly_filled_cell_reads_its_neighbours_height_at_its_peak():
    """A neighbour 10 cm above the table filling a third of one ring cell: the mean reads a
    third of its height, the peak all of it; the other cells read the table either way."""
    layout = IAF17
    half, margin = np.array([10.0, 10.0]), 9.0
    v, u = np.meshgrid(np.arange(60, dtype=np.float32) - 30, np.arange(60, dtype=np.float32) - 30, indexing="ij")
    depth = np.full((60, 60), 0.65, np.float32)
    depth[(np.abs(u) < 10) & (np.abs(v) < 10)] = 0.60  # the object itself, 5 cm tall, inside its box
    cell = (u >= 10 + 6) & (u < 10 + 9) & (np.abs(v) < 10 / 3)  # the outer third of ring cell 0 (right of centre)
    depth[cell] = 0.55
    peak, count = tiles.area_peaks(jnp.asarray(u), jnp.asarray(v), depth, jnp.zeros(2), jnp.asarray(half), margin, layout)
    mean, _ = tiles.area_means(depth, ObjectArea(jnp.asarray([30.0, 30.0]), jnp.asarray(half, jnp.float32), jnp.float32(0.0)),
                               margin, layout)
    cell0 = layout.ring_area[0]
    assert float(peak[cell0]) == pytest.approx(0.55) and float(mean[cell0]) == pytest.approx((2 * 0.65 + 0.55) / 3)
    others = [a for a in layout.ring_area if a != cell0]
    np.testing.assert_allclose(np.asarray(peak)[others], 0.65)
    np.testing.assert_allclose(np.asarray(mean)[others], 0.65, rtol=1e-6)
    assert float(peak[layout.object_area]) == pytest.approx(0.60) and np.all(np.asarray(count) > 0)
    # The target's own rim a pixel outside its box (a mask short of the object): its height
    # fills the peaks of every cell beside the box, unless the inner band is left out.
    rim = depth.copy()
    rim[((np.abs(u) == 10) & (np.abs(v) <= 10)) | ((np.abs(v) == 10) & (np.abs(u) <= 10))] = 0.60
    args = (jnp.asarray(u), jnp.asarray(v), rim, jnp.zeros(2), jnp.asarray(half), margin, layout)
    uncleared = np.asarray(tiles.area_peaks(*args)[0])[layout.ring_area]
    assert np.sum(np.isclose(uncleared, 0.60)) >= 3  # the cells along the box's +u and +v sides
    cleared, _ = tiles.area_peaks(*args, clearance=1.5)
    assert float(cleared[cell0]) == pytest.approx(0.55)
    np.testing.assert_allclose(np.asarray(cleared)[others], 0.65)


@pytest.mark.parametrize("layout", [IAF17, MAF9], ids=lambda l: l.name)
@pytest.mark.parametrize(
    "rotation, top_left, stride",
    [(None, (0.0, 0.0), 1), (0.0, (0.0, 0.0), 1), (math.pi / 2, (0.0, 0.0), 1), (-2.0, (-7.0, 5.0), 2), (None, (3.0, -4.0), 4)],
    ids=["random", "axis_aligned", "quarter_turn", "strided_2", "strided_4"],
)
@pytest.mark.slow
def test_shared_frame_means_match_pixel_loop_reference(layout, rotation, top_left, stride):
    """Many areas in one frame (the planner's whole box + subareas), one pass, same means;
    also on strided, offset pixel grids (the planner's windows) and at the rotations where
    one axis's coordinate is constant along rows (0 and 90 degrees)."""
    rng = np.random.default_rng(1)
    # Overlapping areas, one sharing edges with another, one partly off the image.
    centers = np.array([[0.0, 0.0], [1.5, -4.0], [1.5, 2.0], [-6.0, 9.0], [14.0, 0.0]]) * stride
    halves = np.array([[4.0, 8.0], [2.5, 3.0], [2.5, 3.0], [3.0, 2.0], [5.0, 5.0]]) * stride
    while True:  # a case with no pixel on an edge: float32 and float64 agree on every cell
        depth, center, _, rot, margin = random_case(rng)
        rot = rot if rotation is None else rotation
        center = np.asarray(top_left) + stride * center
        ex, ey = np.array([math.cos(rot), -math.sin(rot)]), np.array([math.sin(rot), math.cos(rot)])
        refs = [
            reference_area_means(
                depth.astype(np.float64), center + c[0] * ex + c[1] * ey, h, rot, margin, layout, top_left, stride
            )
            for c, h in zip(centers, halves)
        ]
        if min(r[2] for r in refs) > 1e-3:
            break
    frame = tiles.grid_frame(jnp.asarray(center, jnp.float32), jnp.float32(rot), top_left, stride)
    mean, count = tiles.shared_frame_area_means(depth, frame, jnp.asarray(centers), jnp.asarray(halves), margin, layout)
    for i, (ref_mean, ref_count, _) in enumerate(refs):
        np.testing.assert_array_equal(np.asarray(count[i]), ref_count)
        np.testing.assert_allclose(np.asarray(mean[i]), ref_mean, rtol=1e-5, atol=1e-6)


def test_grid_frame_coords_match_object_frame_coords():
    area = ObjectArea(jnp.array([20.5, 13.0]), jnp.ones(2), jnp.float32(0.7))
    x, y = tiles.object_frame_coords((30, 40), area)
    gx, gy = tiles.grid_frame(area.center, area.rotation).coords((30, 40))
    np.testing.assert_allclose(np.asarray(gx), np.asarray(x), atol=1e-4)
    np.testing.assert_allclose(np.asarray(gy), np.asarray(y), atol=1e-4)
    sx, sy = tiles.grid_frame(area.center, area.rotation, (2.0, 1.0), 3).coords((10, 13))
    np.testing.assert_allclose(np.asarray(sx), np.asarray(x)[1::3, 2::3], atol=1e-4)
    np.testing.assert_allclose(np.asarray(sy), np.asarray(y)[1::3, 2::3], atol=1e-4)


def test_holes_never_averaged_and_empty_areas_flagged():
    depth = np.full((40, 40), 0.8, np.float32)
    depth[:, :18] = np.nan  # the left column of cells (u in [12, 18)) has no reading
    depth[18:22, 18:22] = 0.7
    area = ObjectArea(jnp.array([20.0, 20.0]), jnp.array([2.0, 2.0]), jnp.float32(0.0))
    tile = tiles.make_tile(depth, area, 6.0, IAF17)
    assert np.all(np.isfinite(np.asarray(tile.image)))
    valid = np.asarray(tile.valid)
    left = [IAF17.cell_area[r, 0] for r in range(5)]
    assert not valid[left].any()
    assert valid[IAF17.object_area]
    np.testing.assert_allclose(float(tile.reference), 0.8, atol=1e-6)
    # Empty areas read as the reference (free), the object as its height in 10 cm units.
    img = np.asarray(tile.image)
    np.testing.assert_allclose(img[25, 2], 0.0, atol=1e-6)
    np.testing.assert_allclose(img[25, 25], -1.0, atol=1e-5)


def test_all_holes_gives_finite_zero_tile():
    depth = np.zeros((30, 30), np.float32)
    area = ObjectArea(jnp.array([15.0, 15.0]), jnp.array([3.0, 3.0]), jnp.float32(0.3))
    tile = tiles.make_tile(depth, area, 4.0, IAF17)
    assert not np.asarray(tile.valid).any()
    np.testing.assert_array_equal(np.asarray(tile.image), 0.0)


def test_layout_lettering_and_ring_order():
    letters = "abcdefghijklmnopq"
    grid = IAF17.cell_area
    assert "".join(letters[i] for i in grid[0]) == "abcde"
    assert letters[grid[1, 0]] + letters[grid[1, 4]] == "fg"
    assert letters[grid[2, 2]] == "h" and IAF17.object_area == 7
    assert "".join(letters[i] for i in grid[4]) == "mnopq"
    ring = IAF17.ring_cells
    assert ring[0] == (2, 4) and ring[4] == (0, 2) and ring[8] == (2, 0) and ring[12] == (4, 2)
    assert MAF9.ring_cells[0] == (1, 2) and MAF9.ring_cells[2] == (0, 1)
    assert IAF17.tile_px == 50 and MAF9.tile_px == 60
    with pytest.raises(ValueError, match="odd"):
        tiles.TileLayout("bad", inner_splits=2, cell_px=4)
    with pytest.raises(ValueError, match="unknown tile layout"):
        tiles.get_layout("iaf99")


def test_ring_direction_matches_image_direction_under_rotation():
    """A block placed in direction alpha (image) lands in ring cell (alpha - phi) / 22.5."""
    for phi_deg in (0.0, 30.0, -75.0):
        for k in (0, 3, 4, 9):
            depth = np.full((80, 80), 0.8, np.float32)
            alpha = math.radians(phi_deg + k * 22.5)
            # A 3x3 block 10 px out in the image direction alpha (CCW from +u towards -v).
            bu, bv = 40 + 10 * math.cos(alpha), 40 - 10 * math.sin(alpha)
            depth[int(round(bv)) - 1 : int(round(bv)) + 2, int(round(bu)) - 1 : int(round(bu)) + 2] = 0.7
            area = ObjectArea(jnp.array([40.0, 40.0]), jnp.array([6.0, 6.0]), jnp.float32(math.radians(phi_deg)))
            tile = tiles.make_tile(depth, area, 8.0, IAF17)
            ring_vals = np.asarray(tile.area_depth)[IAF17.ring_area]
            assert int(np.argmin(ring_vals)) == k, (phi_deg, k, ring_vals)


def test_jit_and_vmap_over_objects_equal_loop():
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.4, 0.8, (40, 50)).astype(np.float32)
    centers = jnp.asarray(rng.uniform(10, 30, (5, 2)), jnp.float32)
    halves = jnp.asarray(rng.uniform(2, 6, (5, 2)), jnp.float32)
    rots = jnp.asarray(rng.uniform(-3, 3, 5), jnp.float32)
    areas = ObjectArea(centers, halves, rots)
    batched = jax.jit(jax.vmap(lambda a: tiles.make_tile(depth, a, 4.0, IAF17)))(areas)
    for i in range(5):
        one = tiles.make_tile(depth, jax.tree.map(lambda x: x[i], areas), 4.0, IAF17)
        np.testing.assert_allclose(np.asarray(batched.image[i]), np.asarray(one.image), atol=2e-5)
    assert batched.image.shape == (5, 50, 50)
