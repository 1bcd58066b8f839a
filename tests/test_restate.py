"""ClutterEnv.restate: a scene carried into another contact model's Data layout is that
model's own view of the same scene (what bench_clutter's attempt-only variant rows rely on)."""

import jax
import numpy as np
import pytest

import envs
from envs import scene

POSES = np.array([(0.0, 0.0, 0.3), (0.07, -0.02, 1.1)], np.float32)  # block and eraser, 1-2 cm apart
COMMON = dict(object_set=["red_block", "board_eraser"], num_objects=2, image_width=16, image_height=12, ray_chunks=1)


@pytest.fixture(scope="module")
def pyramidal():
    return envs.make("ur5_clutter", physics={"cone": "pyramidal"}, **COMMON)


@pytest.fixture(scope="module")
def elliptic():
    # Elliptic cones give a contact condim rows, pyramidal ones 2 (condim - 1): other array sizes.
    return envs.make("ur5_clutter", physics={"cone": "elliptic"}, **COMMON)


def _arranged(env):
    return scene.jit(env.arrange)(np.arange(2), POSES)


@pytest.mark.slow
def test_restated_scene_is_the_other_models_own_view_of_it(pyramidal, elliptic):
    src = _arranged(pyramidal)
    own = _arranged(elliptic)
    moved = scene.jit(elliptic.restate)(src)
    assert src.data._impl.efc_J.shape != own.data._impl.efc_J.shape  # the layouts really differ
    for a, b in zip(jax.tree.leaves(moved), jax.tree.leaves(own)):
        assert np.shape(a) == np.shape(b)
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(moved.slot_object), np.asarray(src.slot_object))


def test_a_scene_of_another_robot_or_slot_count_is_refused(pyramidal):
    three = envs.make("ur5_clutter", **{**COMMON, "object_set": ["red_block", "board_eraser", "apple"], "num_objects": 3})
    other = jax.eval_shape(three.arrange, np.arange(3), np.zeros((3, 3), np.float32))
    with pytest.raises(ValueError, match="restate: Data.qpos has shape"):
        jax.eval_shape(pyramidal.restate, other)
