"""The clutter env's ray-cast camera and config checks (the scene sampler's tests are in
test_clutter_env.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import scene


@pytest.fixture(scope="module")
def env():
    # Noise and holes apply only when observe() gets a key: the exact-depth tests pass none.
    return envs.make(
        "ur5_clutter",
        object_set=["red_block", "board_eraser"],
        num_objects=2,
        image_width=64,
        image_height=48,
        depth_noise_std_m=0.002,
        depth_hole_fraction=0.1,
    )


@pytest.fixture(scope="module")
def observe(env):
    return jax.jit(env.observe)


_ARRANGE = {}


def _state_with(env, poses):
    """A State with object i of the set at (x, y, yaw) resting on the table (slot i + 1)."""
    if id(env) not in _ARRANGE:  # compiled once for the module
        _ARRANGE[id(env)] = scene.jit(env.arrange)
    return _ARRANGE[id(env)](np.arange(len(poses)), np.asarray(poses, np.float32))


@pytest.mark.slow
def test_depth_and_segmentation_of_known_boxes(env, observe):
    state = _state_with(env, [(0.0, 0.0, 0.0), (0.1, -0.05, 0.5)])
    depth, seg = observe(state)
    depth, seg = np.asarray(depth), np.asarray(seg)
    k = env.intrinsics
    h_cam = env.config.camera_height_m
    # The centre pixel looks at the block's top (5 cm high): depth = camera height - 5 cm.
    u, v = int(round(k.cx)), int(round(k.cy))
    assert seg[v, u] == 1
    assert abs(depth[v, u] - (h_cam - 0.05)) < 1e-3
    # The eraser (slot 2, 35 mm high) around its centre's pixel.
    ue, ve = k.fx * 0.1 / h_cam + k.cx, k.fy * 0.05 / h_cam + k.cy  # world -y is image +v
    assert seg[int(round(ve)), int(round(ue))] == 2
    assert abs(depth[int(round(ve)), int(round(ue))] - (h_cam - 0.035)) < 1e-3
    # Pixels that see no object read the table, id 0.
    table = seg == 0
    assert table.sum() > 0.8 * seg.size
    np.testing.assert_allclose(depth[table], h_cam, atol=1e-3)
    # Slot masks have about the right area (block 50 x 50 mm seen from 0.6 m).
    px_m = (h_cam - 0.05) / k.fx
    assert abs((seg == 1).sum() * px_m**2 - 0.05 * 0.05) < 0.4 * 0.05 * 0.05


def test_grasp_command_maps_pixels_to_the_world(env):
    from idt_jax import planner

    k = env.intrinsics
    g = planner.Grasp(
        u=jnp.float32(k.cx), v=jnp.float32(k.cy), angle=jnp.float32(0.0), width=jnp.float32(0.07),
        depth=jnp.float32(env.config.camera_height_m - 0.02),
        surface_depth=jnp.float32(env.config.camera_height_m - 0.05), quality=jnp.float32(0), valid=jnp.array(True),
        branch=jnp.int32(0), reason=jnp.int32(0), free_ratio=jnp.float32(0),
    )
    c = env.grasp_command(g)
    np.testing.assert_allclose([float(c.x), float(c.y), float(c.z)], [0.0, 0.0, 0.02], atol=1e-4)
    assert abs(float(c.yaw)) < 1e-5  # image +u is world +x
    assert env.planner_config().intrinsics.width == 64


@pytest.mark.parametrize(
    "overrides, message",
    [
        (dict(object_set="exp3"), "unknown object set"),
        (dict(object_set=["apple", "pear"]), "unknown object"),
        (dict(num_objects=11), "only 10 objects"),
        (dict(object_set="exp2", num_objects=14, workspace_half_extent_m=(0.1, 0.1)), "do not fit"),
        (dict(colour="red"), "unknown ur5_clutter option"),
        (dict(physics_impl="mujoco"), "physics_impl must be"),
        (dict(physics_impl="warp"), "needs warp_worlds >= 1"),
    ],
)
def test_bad_configs_raise_clear_errors(overrides, message):
    with pytest.raises(ValueError, match=message):
        envs.make("ur5_clutter", **overrides)


def test_bad_hand_made_scenes_raise_clear_errors(env):
    with pytest.raises(ValueError, match=r"slot_object must be \(2,\)"):
        env.arrange(np.arange(3), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="integer indices"):
        env.world_model(np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match=r"poses must be \(num_objects, 3\)"):
        env.arrange(np.arange(2), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="out of range"):
        env.mj_model(np.array([0, 5]))


def test_unknown_env_name():
    with pytest.raises(ValueError, match="unknown environment"):
        envs.make("ur10_clutter")


@pytest.mark.slow
def test_depth_noise_and_holes(env, observe):
    state = _state_with(env, [(0.0, 0.0, 0.0), (0.1, -0.05, 0.5)])
    clean, seg = (np.asarray(x) for x in observe(state))  # no key: no noise
    noisy, seg_noisy = (np.asarray(x) for x in observe(state, jax.random.PRNGKey(3)))
    np.testing.assert_array_equal(seg, seg_noisy)  # segmentation stays exact
    holes = noisy == 0
    assert abs(holes.mean() - 0.1) < 0.03
    err = (noisy - clean)[~holes]
    assert abs(err.std() - 0.002) < 0.0004 and abs(err.mean()) < 0.0004
    again = np.asarray(observe(state, jax.random.PRNGKey(3))[0])
    np.testing.assert_array_equal(noisy, again)  # keyed: reproducible


def test_the_planner_plans_for_the_simulated_gripper(env):
    """One gripper: the planner's defaults and the env's planner config carry envs.gripper's
    stroke and pad dimensions; an explicit override still wins."""
    from envs import gripper
    from idt_jax import planner

    assert gripper.PLANNER_FIELDS and all(v > 0 for v in gripper.PLANNER_FIELDS.values())
    for field, value in gripper.PLANNER_FIELDS.items():
        assert getattr(planner.PlannerConfig(), field) == value, field
        assert getattr(env.planner_config(), field) == value, field
    assert env.planner_config(gripper_stroke_m=0.05).gripper_stroke_m == 0.05


def test_auto_physics_picks_warp_only_on_a_gpu_with_warp():
    from envs import clutter

    assert clutter.default_config().physics_impl == "auto"
    assert clutter.resolve_physics_impl("auto", backend="cpu", warp=True) == "jax"
    assert clutter.resolve_physics_impl("auto", backend="gpu", warp=False) == "jax"
    assert clutter.resolve_physics_impl("auto", backend="gpu", warp=True) == "warp"
    assert clutter.resolve_physics_impl("warp", backend="cpu", warp=False) == "warp"  # as asked: its own errors
    assert clutter.resolve_physics_impl("auto") == "jax"  # the CI and this machine: CPU
    with pytest.raises(ValueError, match="physics_impl must be one of"):
        clutter.resolve_physics_impl("mujoco")


def test_warp_available_agrees_with_importing_mjx_warp():
    """The lookup behind "auto" must find MJX's Warp where it imports (a lookup of a module
    name mujoco-mjx no longer ships sent every GPU run to the JAX implementation)."""
    import importlib

    from envs import clutter

    try:
        for name in clutter.WARP_MODULES:
            importlib.import_module(name)
        imports = True
    except ImportError:
        imports = False
    assert clutter.warp_available() == imports


@pytest.mark.slow
def test_depth_model_in_the_camera(env, observe):
    """depth_model and segmentation_model on: the same exact images without a key (the
    models are only drawn with one); with a key the table's noise at the stereo RMS, and
    the segmenter (told to miss every object) reports none."""
    stereo = envs.make("ur5_clutter", object_set=["red_block", "board_eraser"], num_objects=2, image_width=64,
                       image_height=48, depth_model={"enabled": True, "edge_dropout": 0.0},
                       segmentation_model={"enabled": True, "miss_prob": 1.0, "miss_area_px": 64 * 48})
    state = _state_with(env, [(0.0, 0.0, 0.0), (0.1, -0.05, 0.5)])
    exact, seg = observe(state)
    again, seg_again = jax.jit(stereo.observe)(state)
    np.testing.assert_array_equal(np.asarray(again), np.asarray(exact))
    np.testing.assert_array_equal(np.asarray(seg_again), np.asarray(seg))
    noisy, seg_reported = jax.jit(stereo.observe)(state, jax.random.PRNGKey(3))
    exact, noisy, seg = np.asarray(exact), np.asarray(noisy), np.asarray(seg)
    assert np.any(seg > 0) and not np.any(np.asarray(seg_reported))
    k, h = stereo.intrinsics, stereo.config.camera_height_m
    table = (seg == 0) & (noisy > 0)
    want = h * h * 0.08 / (k.fx * 0.05)
    assert abs(np.std(noisy[table] - exact[table]) / want - 1) < 0.3
    # No shadow at this resolution: the 5 cm block's disparity step, f B (1/0.60 - 1/0.65) =
    # 0.4 px, is under a pixel (tests/test_sensing.py has one at 320 x 240), so no holes.
    assert k.fx * 0.05 * (1 / (h - 0.05) - 1 / h) < 1
    assert np.all(noisy[exact > 0] > 0)


@pytest.mark.slow
def test_host_images_equal_the_compiled_observation(env, observe):
    """C MuJoCo's rays on the host see what observe() sees in the same world: the same
    slots in every pixel but a few on an edge, depth within float32 rounding."""
    state = _state_with(env, [(0.02, 0.01, 0.3), (0.11, -0.06, -0.7)])
    depth, seg = (np.asarray(x) for x in observe(state))
    host_depth, host_seg = env.host_observe(np.asarray(state.slot_object), np.asarray(state.data.qpos))
    assert host_depth.shape == depth.shape and host_depth.dtype == np.float32 and host_seg.dtype == np.int32
    assert np.mean(host_seg == seg) > 0.998 and set(np.unique(seg)) == {0, 1, 2}
    same = host_seg == seg
    np.testing.assert_allclose(host_depth[same], depth[same], atol=1e-5)
