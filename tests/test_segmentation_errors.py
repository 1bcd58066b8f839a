"""The segmenter's error model (envs/sensing.py: missed small objects, merged neighbours,
grown or shrunk masks) on known label images, against plain NumPy references, and the
``paper`` protocol's target mask under it. No MJX: fast."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import protocols, sensing
from idt_jax import camera, planner

KEY = jax.random.PRNGKey(0)


def model(**on):
    return sensing.SegmentationModel(enabled=True, **on)


def boxes(shape=(40, 60), *rects):
    """A label image: rectangle i (v0, v1, u0, u1) holds id i + 1."""
    seg = np.zeros(shape, np.int32)
    for i, (v0, v1, u0, u1) in enumerate(rects):
        seg[v0:v1, u0:u1] = i + 1
    return seg


def grow_reference(seg, steps):
    """Plain loops: each step, a table pixel takes the highest id among its 8 neighbours
    (growing), or an object pixel with a neighbour of another id becomes table (shrinking;
    outside the image counts as the pixel's own id)."""
    seg = seg.copy()
    h, w = seg.shape
    for _ in range(abs(steps)):
        new = seg.copy()
        for v in range(h):
            for u in range(w):
                around = [seg[v + dv, u + du] for dv in (-1, 0, 1) for du in (-1, 0, 1)
                          if (dv or du) and 0 <= v + dv < h and 0 <= u + du < w]
                if steps > 0 and seg[v, u] == 0:
                    new[v, u] = max(around)
                if steps < 0 and seg[v, u] != 0 and any(a != seg[v, u] for a in around):
                    new[v, u] = 0
        seg = new
    return seg


@pytest.mark.parametrize("steps", [-2, -1, 1, 3])
def test_grow_and_shrink_match_the_reference(steps):
    seg = boxes((30, 40), (4, 14, 3, 15), (6, 20, 18, 30), (22, 27, 5, 9))
    seg[0:3, 36:40] = 4  # touches the image edge
    out = np.asarray(sensing.segmentation_errors(jnp.asarray(seg), KEY, 4, model(grow_px=steps)))
    np.testing.assert_array_equal(out, grow_reference(seg, steps))


def test_a_square_grows_and_shrinks_by_whole_pixels():
    seg = boxes((30, 30), (10, 20, 10, 20))
    grown = np.asarray(sensing.segmentation_errors(jnp.asarray(seg), KEY, 1, model(grow_px=2)))
    shrunk = np.asarray(sensing.segmentation_errors(jnp.asarray(seg), KEY, 1, model(grow_px=-2)))
    assert (grown == 1).sum() == 14 * 14 and (shrunk == 1).sum() == 6 * 6


def test_a_grown_mask_takes_table_pixels_only():
    seg = boxes((20, 30), (5, 15, 2, 12), (5, 15, 12, 22))  # touching
    out = np.asarray(sensing.segmentation_errors(jnp.asarray(seg), KEY, 2, model(grow_px=3)))
    assert np.all(out[seg == 2] == 2) and np.all(out[seg == 1] == 1)


def test_merge_joins_a_near_neighbour_and_not_a_far_one():
    seg = boxes((30, 70), (5, 20, 2, 14), (5, 20, 16, 28), (5, 20, 50, 62))  # 2 and 22 table pixels between
    out = np.asarray(sensing.segmentation_errors(jnp.asarray(seg), KEY, 3, model(merge_prob=1.0, merge_gap_px=2)))
    assert set(np.unique(out)) == {0, 1, 3}
    np.testing.assert_array_equal(out == 1, (seg == 1) | (seg == 2))
    np.testing.assert_array_equal(out == 3, seg == 3)
    never = sensing.segmentation_errors(jnp.asarray(seg), KEY, 3, model(merge_prob=0.0))
    np.testing.assert_array_equal(np.asarray(never), seg)


@pytest.mark.slow  # 1,000 draws under vmap
def test_merge_rate_follows_its_probability():
    seg = jnp.asarray(boxes((20, 30), (5, 15, 2, 12), (5, 15, 13, 24)))
    run = jax.jit(jax.vmap(lambda k: sensing.segmentation_errors(seg, k, 2, model(merge_prob=0.3))))
    out = np.asarray(run(jax.random.split(KEY, 1000)))
    merged = np.mean([len(np.unique(o)) == 2 for o in out])
    assert abs(merged - (1 - 0.7 ** 2)) < 0.05  # either of the two may absorb the other (3 sigma)


def test_a_small_object_is_missed_and_a_large_one_is_not():
    seg = boxes((30, 40), (2, 22, 2, 22), (25, 29, 30, 34))  # 400 px and 16 px
    out = np.asarray(sensing.segmentation_errors(jnp.asarray(seg), KEY, 2, model(miss_prob=1.0, miss_area_px=50)))
    np.testing.assert_array_equal(out, np.where(seg == 2, 0, seg))
    run = jax.jit(jax.vmap(lambda k: sensing.segmentation_errors(jnp.asarray(seg), k, 2, model(miss_prob=0.25, miss_area_px=50))))
    missed = np.mean([not np.any(o == 2) for o in np.asarray(run(jax.random.split(KEY, 2000)))])
    assert abs(missed - 0.25) < 0.04


def test_off_leaves_the_labels():
    seg = boxes((20, 30), (5, 15, 2, 12), (5, 15, 13, 24))
    out = sensing.segmentation_errors(jnp.asarray(seg), KEY, 2, model())
    np.testing.assert_array_equal(np.asarray(out), seg)


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="merge_prob"):
        sensing.SegmentationModel(merge_prob=1.5)
    with pytest.raises(ValueError, match="integers"):
        sensing.SegmentationModel(grow_px=1.5)
    with pytest.raises(ValueError, match="merge_gap_px"):
        sensing.SegmentationModel(merge_gap_px=-1)


class _Env:
    """What protocols._target_mask reads of an env."""

    def __init__(self, segmentation_model, num_objects):
        self.segmentation_model = segmentation_model
        self.config = type("C", (), {"num_objects": num_objects})()


def test_the_paper_protocol_hands_over_the_instance_that_covers_the_target():
    exact = jnp.asarray(boxes((30, 40), (5, 20, 2, 14), (5, 20, 15, 27)))
    merged = jnp.where(exact == 2, 1, exact)  # the segmenter reported both under id 1
    env = _Env(model(merge_prob=1.0), 2)
    mask = np.asarray(protocols._target_mask(env, exact, merged, 2))
    np.testing.assert_array_equal(mask, np.where(np.asarray(exact) > 0, 2, 0))
    missed = jnp.where(exact == 2, 0, exact)
    assert not np.any(np.asarray(protocols._target_mask(env, exact, missed, 2)))
    off = _Env(sensing.SegmentationModel(), 2)
    np.testing.assert_array_equal(np.asarray(protocols._target_mask(off, exact, exact, 2)), np.where(np.asarray(exact) == 2, 2, 0))


@pytest.mark.slow  # two planner compilations
def test_a_merged_mask_plans_on_the_merged_blob():
    """Two touching blocks, the segmenter merges them: the policy's mask for the absorbed
    one is the blob, and the planner's grasp is the one planned on the union of the two."""
    exact = boxes((120, 160), (40, 80, 30, 70), (45, 75, 71, 95))
    depth = np.where(exact == 1, 0.55, np.where(exact == 2, 0.57, 0.6)).astype(np.float32)
    seg = sensing.segmentation_errors(jnp.asarray(exact), KEY, 2, model(merge_prob=1.0))
    mask = protocols._target_mask(_Env(model(merge_prob=1.0), 2), jnp.asarray(exact), seg, 2)
    np.testing.assert_array_equal(np.asarray(mask) > 0, exact > 0)
    config = planner.PlannerConfig().for_camera(camera.Intrinsics().scaled(160, 120))
    for method in ("idt", "pca"):
        got = planner.plan_grasp(depth, np.asarray(mask) > 0, method=method, config=config)
        want = planner.plan_grasp(depth, exact > 0, method=method, config=config)
        alone = planner.plan_grasp(depth, exact == 2, method=method, config=config)
        assert bool(got.valid) == bool(want.valid)
        np.testing.assert_allclose([got.u, got.v, got.angle, got.width], [want.u, want.v, want.angle, want.width])
        assert abs(float(got.u) - float(alone.u)) > 10  # the blob's grasp, not the block's own


def test_the_parameters_are_data_of_one_compiled_program():
    """One jitted function, the error levels passed in as data: each level gives the image
    that the model with those numbers compiled in gives."""
    seg = jnp.asarray(boxes((30, 40), (4, 14, 3, 15), (6, 20, 16, 30), (22, 25, 5, 8)))
    base = model(merge_gap_px=2)
    run = jax.jit(lambda p: sensing.segmentation_errors(seg, KEY, 3, base, p))
    for levels in (dict(grow_px=2), dict(grow_px=-1), dict(merge_prob=1.0), dict(miss_prob=1.0, miss_area_px=20)):
        fixed = model(merge_gap_px=2, **levels)
        got = run(sensing.sensing_params(sensing.DepthModel(), fixed))
        np.testing.assert_array_equal(np.asarray(got), np.asarray(sensing.segmentation_errors(seg, KEY, 3, fixed)))
    assert run._cache_size() == 1
