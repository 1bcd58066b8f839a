"""Scene density: the gap presets, their checks, and the layouts the sampler draws at each
(envs/placement.py, pure JAX: no physics), measured on the footprint discs with NumPy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import clutter, objects, placement

SET = objects.resolve_object_set("exp2")
DISCS, DISC_OK = placement.footprints([objects.OBJECTS[n] for n in SET])
HALF = clutter.default_config().workspace_half_extent_m


def _one(key, gap_m):
    return placement.sample_layout(key, DISCS, DISC_OK, num_objects=5, candidates=48, half_extent_m=HALF, gap_m=gap_m)


_DRAW = jax.jit(jax.vmap(_one, in_axes=(0, None)))  # the gap is data: one compilation serves every preset
COUNT = 32


def layouts(gap_m):
    keys = jax.random.split(jax.random.PRNGKey(7), COUNT)
    return [np.asarray(x) for x in _DRAW(keys, jnp.asarray(gap_m, jnp.float32))]


def nearest_clearance(discs, ok, slot_object, poses):
    """Per object i >= 1: the smallest disc-to-disc clearance to the objects placed before it."""
    placed = []
    for obj, (x, y, yaw) in zip(slot_object, poses):
        c, s = np.cos(yaw), np.sin(yaw)
        d = discs[obj][ok[obj]]
        placed.append(np.stack([x + c * d[:, 0] - s * d[:, 1], y + s * d[:, 0] + c * d[:, 1], d[:, 2]], -1))
    out = []
    for i in range(1, len(placed)):
        gaps = [np.hypot(a[0] - b[0], a[1] - b[1]) - a[2] - b[2] for j in range(i) for a in placed[i] for b in placed[j]]
        out.append(min(gaps))
    return np.asarray(out)


def test_presets_and_ranges_resolve():
    assert clutter.gap_range("packed") == (0.002, 0.008)
    assert clutter.default_config().gap_m == "packed"
    assert clutter.gap_range((0.01, 0.02)) == (0.01, 0.02)
    assert set(clutter.DENSITY_PRESETS) >= {"packed", "loose", "sparse"}
    lows = [clutter.DENSITY_PRESETS[n][0] for n in ("packed", "loose", "sparse")]
    assert lows == sorted(lows)


@pytest.mark.parametrize("bad", ["dense", (0.02, 0.01), (-0.001, 0.01), 0.01, ("a", "b")])
def test_bad_gaps_are_refused(bad):
    with pytest.raises(ValueError, match="gap_m"):
        clutter.gap_range(bad)


@pytest.mark.slow  # compiles the vmapped sampler (~10 s)
@pytest.mark.parametrize("preset", ["packed", "loose", "sparse"])
def test_each_object_keeps_a_gap_in_the_preset_range(preset):
    lo, hi = clutter.DENSITY_PRESETS[preset]
    slot_object, poses, ok = layouts((lo, hi))
    discs, disc_ok = np.asarray(DISCS), np.asarray(DISC_OK)
    near = np.stack([nearest_clearance(discs, disc_ok, s, p) for s, p in zip(slot_object, poses)])
    good = near[ok]
    assert ok.mean() > 0.9  # the workspace holds five objects at this density
    assert good.min() >= lo - 2e-4  # never closer than the preset's minimum
    assert good.max() <= hi + 2e-3  # placed against its anchor at the drawn gap (bisection)
    assert abs(np.median(good) - (lo + hi) / 2) < (hi - lo) / 2 + 2e-3


@pytest.mark.slow
def test_the_gap_is_data_of_one_compiled_sampler():
    """The compiled sampler given the gap range as data draws the layouts that the range
    given as constants draws."""
    key = jax.random.split(jax.random.PRNGKey(7), COUNT)[0]
    fixed = jax.jit(lambda k: _one(k, (0.005, 0.02)))(key)
    traced = layouts((0.005, 0.02))
    np.testing.assert_array_equal(traced[0][0], np.asarray(fixed[0]))
    np.testing.assert_allclose(traced[1][0], np.asarray(fixed[1]), atol=1e-6)
