"""The 14 Table 3 objects as the camera sees them: each rendered alone at the image centre
by the clutter env's ray caster, its top-view free-space ratio measured by the planner's
own r_f, and its height by the depth image."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import objects, scene
from idt_jax import planner

pytestmark = pytest.mark.slow  # MJX physics compiles

LARGE_RF = ("spoon", "banana", "dumbbell", "clamp")


@pytest.fixture(scope="module")
def renders():
    env = envs.make("ur5_clutter", object_set="exp2", num_objects=1, image_width=320, image_height=240)

    def render(obj, yaw):
        return env.observe(env.arrange(obj[None], jnp.stack([0.0, 0.0, yaw])[None]))

    render = scene.jit(render)
    out = {}
    for i, name in enumerate(env.object_names):
        depth, seg = render(jnp.int32(i), jnp.float32(0.3))
        out[name] = (np.asarray(depth), np.asarray(seg))
    return env, out


def test_free_space_ratio_of_rendered_objects(renders):
    env, out = renders
    ratios = {}
    for name, (depth, seg) in out.items():
        mask = seg == 1
        assert mask.sum() > 100, name
        ratios[name] = float(planner.mask_geometry(mask).free_ratio)
    for name, r in ratios.items():
        if name in LARGE_RF:
            assert r >= 30.0, (name, r)
        else:
            assert r < 30.0, (name, r)


def test_rendered_heights_match_the_object_table(renders):
    env, out = renders
    h_cam = env.config.camera_height_m
    for name, (depth, seg) in out.items():
        top = h_cam - depth[seg == 1].min()
        assert abs(top - objects.OBJECTS[name].height_m) < 2e-3, (name, top)
        np.testing.assert_allclose(depth[seg == 0], h_cam, atol=1e-3)  # the rest is table
