"""The generator against an independent plain-Python statement of the label rule."""

import jax
import numpy as np
import pytest

from idt_jax import datagen
from idt_jax.tiles import IAF17, MAF9

N = 40_000


def rule_label_deg(obstacle, n_ring):
    """DESIGN.md section 5, written out plainly. Returns the angle in degrees or None."""
    p = n_ring // 2
    free = [not o for o in obstacle]
    best = None
    for k in range(p):
        if not (free[k] and free[k + p]):
            continue
        clearance = sum(free[j % n_ring] for j in (k - 1, k + 1, k + p - 1, k + p + 1))
        angle = k * 180.0 / p
        if angle > 90:
            angle -= 180
        key = (-clearance, abs(angle), -angle)  # most clearance, then |angle|, then positive
        if best is None or key < best[0]:
            best = (key, angle)
    return None if best is None else best[1]


def bits(pattern, n):
    return [(pattern >> k) & 1 == 1 for k in range(n)]


@pytest.fixture(scope="module", params=[IAF17, MAF9], ids=lambda l: l.name)
def batch(request):
    layout = request.param
    gen = jax.jit(datagen.generate_with_patterns, static_argnums=(1, 2))
    out = [np.asarray(a) for a in gen(jax.random.PRNGKey(7), N, layout)]
    return layout, out


def test_exhaustive_set_size_and_labels(request):
    for layout in (IAF17, MAF9):
        patterns, labels = datagen.exhaustive_patterns(layout)
        r, p = layout.n_ring, layout.n_pairs
        assert len(patterns) == 2**r - 3**p  # a pair is blocked in 3 of its 4 states
        assert len(set(patterns.tolist())) == len(patterns)
        angles = datagen.class_angles_deg(layout)
        step = 1 if layout is MAF9 else 61  # every MAF9 pattern, a spread of IAF17 ones
        for pat, lab in zip(patterns[::step], labels[::step]):
            assert angles[lab] == rule_label_deg(bits(int(pat), r), r)
    assert len(datagen.exhaustive_patterns(IAF17)[0]) == 58975
    assert len(datagen.exhaustive_patterns(MAF9)[0]) == 175


def test_class_angles_match_table_1():
    np.testing.assert_array_equal(
        datagen.class_angles_deg(IAF17), [-67.5, -45, -22.5, 0, 22.5, 45, 67.5, 90]
    )
    np.testing.assert_array_equal(datagen.class_angles_deg(MAF9), [-45, 0, 45, 90])


def test_every_sample_obeys_the_label_rule(batch):
    layout, (tiles, labels, patterns, depth) = batch
    angles = datagen.class_angles_deg(layout)
    for i in range(0, N, 97):
        assert angles[labels[i]] == rule_label_deg(bits(int(patterns[i]), layout.n_ring), layout.n_ring)
    # The label is a function of the tile: the obstacle pattern can be read back from it.
    cell = layout.cell_px
    ring_vals = np.stack([tiles[:, r * cell + cell // 2, c * cell + cell // 2] for r, c in layout.ring_cells], 1)
    read_back = ring_vals < -0.25  # free cells read -0.15..0, obstacles -0.35..-1
    expect = (patterns[:, None] >> np.arange(layout.n_ring)) & 1
    np.testing.assert_array_equal(read_back, expect.astype(bool))


def test_classes_balanced(batch):
    layout, (_, labels, _, _) = batch
    counts = np.bincount(labels, minlength=layout.n_pairs)
    expected = N / layout.n_pairs
    sigma = np.sqrt(N * (1 / layout.n_pairs) * (1 - 1 / layout.n_pairs))
    assert np.all(np.abs(counts - expected) < 5 * sigma), counts


def test_depth_gaps_in_range(batch):
    layout, (tiles, labels, patterns, depth) = batch
    cfg = datagen.GeneratorConfig()
    ring = depth[:, layout.ring_area]
    obstacle = ((patterns[:, None] >> np.arange(layout.n_ring)) & 1).astype(bool)
    free_level = np.where(obstacle, -np.inf, ring).max(1)  # the deepest free cell
    free_low = np.where(obstacle, np.inf, ring).min(1)  # the shallowest free cell
    assert np.all((free_level >= cfg.background_m[0] - cfg.free_jitter_m - 1e-6) & (free_level <= cfg.background_m[1] + 1e-6))
    # Free cells lie within the jitter of each other; every obstacle is 50-100 mm shallower
    # than the background, so at least 35 mm shallower than any free cell.
    assert np.all(free_level - free_low <= cfg.free_jitter_m + 1e-5)
    gap_to_deepest = (free_level[:, None] - ring)[obstacle]
    gap_to_shallowest = (free_low[:, None] - ring)[obstacle]
    assert gap_to_deepest.max() <= 0.10 + 1e-5
    assert gap_to_shallowest.min() >= 0.05 - cfg.free_jitter_m - 1e-5
    assert gap_to_deepest.min() >= 0.05 - cfg.free_jitter_m - 1e-5
    height = free_level - depth[:, layout.object_area]
    assert height.min() >= cfg.object_height_m[0] - cfg.free_jitter_m - 1e-5
    assert height.max() <= cfg.object_height_m[1] + 1e-5
    assert np.all(np.isfinite(tiles))


def test_patterns_uniform_within_class():
    n = 200_000
    pats, labels = jax.jit(datagen.sample_patterns, static_argnums=(1, 2))(jax.random.PRNGKey(1), n, MAF9)
    pats, labels = np.asarray(pats), np.asarray(labels)
    all_p, all_l = datagen.exhaustive_patterns(MAF9)
    for c in range(MAF9.n_pairs):
        members = all_p[all_l == c]
        counts = np.array([(pats[labels == c] == m).sum() for m in members])
        expected = (labels == c).sum() / len(members)
        assert np.all(np.abs(counts - expected) < 6 * np.sqrt(expected)), (c, counts.min(), counts.max(), expected)
        assert set(np.unique(pats[labels == c])) <= set(members)


def test_isolated_and_boxed_in_objects():
    # All free: close across the minor axis (0 deg).
    assert rule_label_deg([False] * 16, 16) == 0
    lab = datagen.label_of_obstacles(datagen.pattern_bits(np.int32(0), IAF17), IAF17)
    assert datagen.class_angles_deg(IAF17)[int(lab)] == 0
    # Left and right columns blocked (cells 14..2 and 6..10): along the major axis (90).
    blocked = [14, 15, 0, 1, 2, 6, 7, 8, 9, 10]
    pattern = sum(1 << k for k in blocked)
    lab = datagen.label_of_obstacles(datagen.pattern_bits(np.int32(pattern), IAF17), IAF17)
    assert datagen.class_angles_deg(IAF17)[int(lab)] == 90
    # Everything blocked: no label.
    assert int(datagen.label_of_obstacles(datagen.pattern_bits(np.int32(0xFFFF), IAF17), IAF17)) == -1


def test_bad_generator_config():
    with pytest.raises(ValueError, match="obstacle_gap_m"):
        datagen.GeneratorConfig(obstacle_gap_m=(0.1, 0.05))
    with pytest.raises(ValueError, match="background"):
        datagen.GeneratorConfig(background_m=(0.05, 0.1))


def np_tip_height(object_height, fraction=0.6, insertion=(0.025, 0.04), clearance=0.005):
    """The planner's insertion rule, written out: tips go ``fraction`` of the height below
    the top, between ``insertion`` limits, and stay ``clearance`` above the table."""
    return max(object_height - min(max(fraction * object_height, insertion[0]), insertion[1]), clearance)


def test_tip_rule_is_the_planners():
    from idt_jax import planner

    g, p = datagen.GeneratorConfig(), planner.PlannerConfig()
    assert g.insertion_fraction == p.insertion_fraction and g.tip_clearance_m == p.table_clearance_m
    assert g.insertion_m == (p.insertion_m, p.finger_length_m - p.palm_clearance_m)
    for h in (0.01, 0.03, 0.05, 0.08, 0.15):
        top, table = 0.5, 0.5 + h
        planned = min(top + float(planner.insertion_depth(h, p)), table - p.table_clearance_m)
        assert float(datagen.tip_height(h, g)) == pytest.approx(table - planned, abs=1e-7)
        assert float(datagen.tip_height(h, g)) == pytest.approx(np_tip_height(h), abs=1e-7)


def test_tip_referenced_tiles_read_what_the_pads_would_hit():
    """With the table at a fixed 0.6 m: the tips at the planner's height for the drawn
    object; every obstacle cell a neighbour taller than the tips by the margin (within the
    configured heights), every free one lower by the margin; the tile reads (tip depth -
    cell depth) / 0.1 m per area, so negative exactly where the pattern says obstacle; the
    labels are the rule's for the pattern."""
    cfg = datagen.GeneratorConfig(reference="tip", background_m=(0.6, 0.6))
    layout, n = IAF17, 4000
    tiles, labels, patterns, depth = (np.asarray(a) for a in jax.jit(
        datagen.generate_with_patterns, static_argnums=(1, 2, 3))(jax.random.PRNGKey(3), n, layout, cfg))
    ring = np.asarray(layout.ring_area)
    obstacle = np.array([bits(int(p), layout.n_ring) for p in patterns])
    height = 0.6 - depth  # every area's height above the table
    obj = height[:, layout.object_area]
    tip = np.array([np_tip_height(h) for h in obj])
    assert np.all((obj >= 0.01 - 1e-6) & (obj <= 0.15 + 1e-6))
    cell = height[:, ring]
    tall, free = cell[obstacle], cell[~obstacle]
    tip_of_tall, tip_of_free = np.broadcast_to(tip[:, None], cell.shape)[obstacle], np.broadcast_to(tip[:, None], cell.shape)[~obstacle]
    assert np.all(tall >= np.maximum(0.01, tip_of_tall + 0.005) - 1e-5)
    assert np.all(tall <= np.maximum(0.15, tip_of_tall + 0.005) + 1e-5)
    assert np.all((free >= -1e-6) & (free <= tip_of_free - 0.005 + 1e-5))
    assert np.mean(free > 0.015 + 1e-4) > 0.1  # some free cells are low neighbours, not the table
    # The tile, area by area, against (tip depth - depth) / 0.1.
    px = np.asarray(layout.pixel_area)
    first_pixel = {a: tuple(np.argwhere(px == a)[0]) for a in range(layout.n_areas)}
    expected = (depth - (0.6 - tip)[:, None]) / 0.1
    for a, (r, c) in first_pixel.items():
        np.testing.assert_allclose(tiles[:, r, c], expected[:, a], atol=1e-5)
    for k, a in enumerate(ring):
        r, c = first_pixel[int(a)]
        assert np.all(tiles[obstacle[:, k], r, c] < 0) and np.all(tiles[~obstacle[:, k], r, c] > 0)
    ref = [rule_label_deg(list(o), layout.n_ring) for o in obstacle[:300]]
    assert list(datagen.class_angles_deg(layout)[labels[:300]]) == ref


def test_tip_referenced_tiles_do_not_depend_on_the_table_depth():
    """Measured from the tips, the same heights at another camera distance give the same
    tile: a near and a far background draw the same values (up to float rounding)."""
    layout = IAF17
    patterns = np.array([0, 0x00FF, 0x0F0F], np.int32)
    near = datagen.GeneratorConfig(reference="tip", background_m=(0.45, 0.45))
    far = datagen.GeneratorConfig(reference="tip", background_m=(0.85, 0.85))
    a = np.asarray(datagen.tiles_of_patterns(jax.random.PRNGKey(0), patterns, layout, near))
    b = np.asarray(datagen.tiles_of_patterns(jax.random.PRNGKey(0), patterns, layout, far))
    np.testing.assert_allclose(a, b, atol=2e-5)


def test_bad_tip_generator_config():
    with pytest.raises(ValueError, match="reference"):
        datagen.GeneratorConfig(reference="floor")
    with pytest.raises(ValueError, match="neighbour_height_m"):
        datagen.GeneratorConfig(neighbour_height_m=(0.1, 0.05))
    with pytest.raises(ValueError, match="insertion"):
        datagen.GeneratorConfig(insertion_m=(0.0, 0.04))
    with pytest.raises(ValueError, match="low_neighbour_fraction"):
        datagen.GeneratorConfig(low_neighbour_fraction=1.5)
