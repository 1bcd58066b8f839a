"""The RealSense-like depth model (envs/sensing.py) on known images: each term moves the
statistic it should, and the env's camera is unchanged with the model off. No MJX: fast."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import sensing

F = 307.5  # the env's 320 x 240 camera, pixels
KEY = jax.random.PRNGKey(0)


def only(**on):
    """A model with every term off but those given."""
    base = dict(enabled=True, subpixel=0.0, shadow=False, edge_dropout=0.0, quantum_m=0.0)
    return sensing.DepthModel(**{**base, **on})


def test_all_off_is_the_identity():
    depth = jnp.asarray(np.random.default_rng(0).uniform(0.4, 0.7, (24, 32)), jnp.float32)
    np.testing.assert_array_equal(np.asarray(sensing.realsense_depth(depth, KEY, F, only())), np.asarray(depth))


@pytest.mark.parametrize("z", [0.45, 0.65])
def test_axial_noise_is_unbiased_with_the_stereo_rms(z):
    depth = jnp.full((200, 200), z, jnp.float32)
    model = only(subpixel=0.08)
    out = np.asarray(sensing.realsense_depth(depth, KEY, F, model), np.float64)
    want = z * z * 0.08 / (F * 0.05)  # 1.0 mm at 0.45 m, 2.2 mm at 0.65 m
    assert abs(out.mean() - z) < 0.1 * want
    assert abs(out.std() / want - 1) < 0.05


def test_noise_grows_with_distance_squared():
    model = only(subpixel=0.08)
    near, far = (np.asarray(sensing.realsense_depth(jnp.full((200, 200), z, jnp.float32), KEY, F, model)).std()
                 for z in (0.4, 0.8))
    assert abs(far / near - 4.0) < 0.3


def test_quantisation_to_millimetres():
    depth = jnp.asarray(np.random.default_rng(1).uniform(0.4, 0.7, (16, 16)), jnp.float32)
    out = np.asarray(sensing.realsense_depth(depth, KEY, F, only(quantum_m=0.001)), np.float64)
    np.testing.assert_allclose(out * 1000, np.round(out * 1000), atol=1e-3)
    assert np.max(np.abs(out - np.asarray(depth))) <= 0.0005 + 1e-6


def box_on_table(z_table=0.65, z_top=0.55):
    depth = np.full((60, 80), z_table, np.float32)
    depth[20:40, 30:50] = z_top  # a 10 cm tall box
    return jnp.asarray(depth)


def test_shadow_falls_on_one_side_with_the_stereo_width():
    depth = box_on_table()
    out = np.asarray(sensing.realsense_depth(depth, KEY, F, only(shadow=True)))
    holes = out == 0
    # Disparity step f B (1/0.55 - 1/0.65) = 4.3 px: 4 table columns just left of the box
    # (the second imager's side is +u, so the table at smaller u hides behind the box).
    width = int(np.floor(F * 0.05 * (1 / 0.55 - 1 / 0.65)))
    assert width == 4
    rows = slice(20, 40)
    assert np.all(holes[rows, 30 - width : 30]) and not np.any(holes[rows, : 30 - width])
    assert not np.any(holes[rows, 30:])  # the box and the table beyond it are seen
    assert not np.any(holes[:20]) and not np.any(holes[40:])


def test_edge_dropout_only_near_depth_jumps():
    depth = box_on_table()
    model = only(edge_dropout=0.5)
    holes = np.mean([np.asarray(sensing.realsense_depth(depth, jax.random.PRNGKey(s), F, model)) == 0 for s in range(20)], 0)
    edges = np.asarray(sensing.edge_mask(depth, model.edge_jump_m))
    assert edges.sum() == (4 * 20 - 4) + 4 * 20  # the box's own outline and the table ring around it (no corners)
    assert abs(holes[edges].mean() - 0.5) < 0.05
    assert holes[~edges].max() == 0.0


def test_no_return_stays_zero_and_bad_parameters_are_refused():
    depth = jnp.zeros((8, 8), jnp.float32).at[2:4, 2:4].set(0.5)
    out = np.asarray(sensing.realsense_depth(depth, KEY, F, sensing.DepthModel(enabled=True)))
    assert np.all(out[np.asarray(depth) == 0] == 0) and np.all(np.isfinite(out))
    with pytest.raises(ValueError, match="edge_dropout"):
        sensing.DepthModel(edge_dropout=1.5)
    with pytest.raises(ValueError, match="max_shadow_px"):
        sensing.DepthModel(max_shadow_px=0)


def test_the_parameters_are_data_of_one_compiled_program():
    """The depth model's numbers passed in as data give the images of the model with those
    numbers compiled in, from one compilation."""
    rng = np.random.default_rng(1)
    depth = jnp.asarray(np.where(rng.random((24, 32)) < 0.3, 0.55, 0.65), jnp.float32)
    base = sensing.DepthModel(enabled=True)
    run = jax.jit(lambda p: sensing.realsense_depth(depth, KEY, F, base, p))
    for levels in (dict(), dict(subpixel=0.2), dict(edge_dropout=1.0, quantum_m=0.0), dict(baseline_m=0.1), dict(shadow=False)):
        fixed = sensing.DepthModel(enabled=True, **levels)
        got = run(sensing.sensing_params(fixed))
        np.testing.assert_allclose(np.asarray(got), np.asarray(sensing.realsense_depth(depth, KEY, F, fixed)), atol=1e-6)
    assert run._cache_size() == 1


def test_every_term_off_as_data_is_the_exact_image():
    """A run of several sensing axes keeps the depth model on and turns its terms off by
    data (configs/eval_sensing.py's DEPTH_OFF): the compiled model then returns the
    ray caster's image bit for bit, as the model switched off does."""
    from configs import eval_sensing

    rng = np.random.default_rng(2)
    depth = jnp.asarray(np.where(rng.random((24, 32)) < 0.3, 0.55, np.where(rng.random((24, 32)) < 0.1, 0.0, 0.65)),
                        jnp.float32)
    run = jax.jit(lambda p: sensing.realsense_depth(depth, KEY, F, sensing.DepthModel(enabled=True), p))
    off = sensing.DepthModel(enabled=True, **eval_sensing.DEPTH_OFF)
    np.testing.assert_array_equal(np.asarray(run(sensing.sensing_params(off))), np.asarray(depth))
    assert np.any(np.asarray(run(sensing.sensing_params(sensing.DepthModel(enabled=True)))) != np.asarray(depth))
