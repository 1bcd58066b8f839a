"""The clutter env's scene sampler (dense, on the table, no interpenetration, keyed) and a
full reset -> observe -> plan -> grasp -> observe cycle, through the real MJX physics."""

import jax
import mujoco
import numpy as np
import pytest

import envs
from envs import clutter, contact_check, mujoco_reference, objects, scene
from envs import grasp_execution as ge
from idt_jax import planner


@pytest.fixture(scope="module")
def dense_env():
    return envs.make("ur5_clutter", object_set="exp2", num_objects=5, image_width=64, image_height=48)


@pytest.fixture(scope="module")
def scenes(dense_env):
    reset = scene.jit(dense_env.reset)
    everything = dense_env.object_mask("exp2")
    exp1_only = dense_env.object_mask("exp1")
    return {
        "a": reset(jax.random.PRNGKey(0), everything),
        "b": reset(jax.random.PRNGKey(1), everything),
        "a_again": reset(jax.random.PRNGKey(0), everything),
        "exp1": reset(jax.random.PRNGKey(2), exp1_only),
    }


def _slot_geoms(env, slot):
    return np.flatnonzero(env.model.geom_bodyid == env.handles.object_body[slot])


def _gaps(env, state):
    """Per slot: the smallest signed distance (m) from its object to any other scene object
    (C MuJoCo, mj_geomDistance, on the world's own model)."""
    m = env.mj_model(state.slot_object)
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(state.data.qpos)
    mujoco.mj_forward(m, d)
    n = len(env.handles.object_body)
    nearest = []
    for i in range(n):
        dists = [
            mujoco.mj_geomDistance(m, d, int(ga), int(gb), 0.2, None)
            for j in range(n)
            if j != i
            for ga in _slot_geoms(env, i)
            for gb in _slot_geoms(env, j)
        ]
        nearest.append(min(dists))
    return np.asarray(nearest)


@pytest.mark.slow
def test_scenes_are_dense_settled_and_inside_the_workspace(dense_env, scenes):
    env = dense_env
    hx, hy = env.config.workspace_half_extent_m
    for name in ("a", "b", "exp1"):
        s = scenes[name]
        assert bool(s.placement_ok)
        assert np.all(np.asarray(s.present))
        assert len(set(np.asarray(s.slot_object).tolist())) == 5  # 5 distinct objects
        pos = np.asarray(s.data.xpos)[np.asarray(env.handles.object_body)]
        assert np.all(np.abs(pos[:, 0]) < hx + 0.01) and np.all(np.abs(pos[:, 1]) < hy + 0.01), pos
        assert np.all(np.abs(pos[:, 2]) < 0.003), pos  # frames sit at the footprint: resting on the table
        # Settled: every object slower than 3 cm/s (a ball may still roll slowly).
        dof = np.asarray(env.handles.object_dof)
        speeds = np.linalg.norm(np.asarray(s.data.qvel)[dof[:, None] + np.arange(3)], axis=1)
        assert np.all(speeds < 0.03), speeds
        gaps = _gaps(env, s)
        assert gaps.min() > -0.002, gaps  # no interpenetration beyond contact softness
        # Dense: most objects have a neighbour closer than a finger pad (9 mm).
        assert np.sum(gaps < 0.009) >= 3, gaps


@pytest.mark.slow
def test_slot_caster_gives_the_images_of_mjx_ray(dense_env, scenes):
    """camera_caster="slots" and "culled" (envs/raycast.py) against the default mjx.ray
    camera on the settled scenes: the same segmentation (no culled tile overflowed), depth
    within 0.2 mm (float32 at grazing hits on curved geoms; both are within 0.1 mm of C
    MuJoCo's double-precision mj_ray there)."""
    common = dict(object_set="exp2", num_objects=5, image_width=64, image_height=48)
    slots = envs.make("ur5_clutter", camera_caster="slots", **common)
    # 2-pixel tiles at 64 x 48 cover what 8-pixel tiles cover at the default 320 x 240.
    culled = envs.make("ur5_clutter", camera_caster="culled", camera_tile=2, **common)
    three = jax.jit(lambda s: (dense_env.observe(s), slots.observe(s), culled.observe(s)))
    seen = set()
    for name in ("a", "b", "exp1"):
        (depth, seg), *others = three(scenes[name])
        seen |= set(np.unique(np.asarray(seg)).tolist())
        for depth2, seg2 in others:
            np.testing.assert_array_equal(np.asarray(seg2), np.asarray(seg))
            np.testing.assert_allclose(np.asarray(depth2), np.asarray(depth), atol=2e-4)
    assert seen == {0, 1, 2, 3, 4, 5}


@pytest.mark.slow
def test_same_key_same_scene_other_key_other_scene(scenes):
    np.testing.assert_array_equal(np.asarray(scenes["a"].data.qpos), np.asarray(scenes["a_again"].data.qpos))
    assert not np.allclose(np.asarray(scenes["a"].data.qpos), np.asarray(scenes["b"].data.qpos))


@pytest.mark.slow
def test_object_mask_restricts_the_drawn_objects(dense_env, scenes):
    names = {dense_env.object_names[int(o)] for o in np.asarray(scenes["exp1"].slot_object)}
    assert names <= set(envs.objects.OBJECT_SETS["exp1"])
    with pytest.raises(ValueError, match="not in this env"):
        envs.make("ur5_clutter", num_objects=1, image_width=16, image_height=12).object_mask(["spoon"])
    with pytest.raises(ValueError, match="fewer than num_objects"):
        dense_env.object_mask(["spoon", "banana"])


@pytest.fixture(scope="module")
def cycle_results():
    """One isolated object per scene: reset -> observe -> PCA grasp -> observe again."""
    env = envs.make("ur5_clutter", object_set="exp1", num_objects=1, image_width=160, image_height=120)
    pcfg = env.planner_config()
    params = planner.default_params("pca")

    def cycle(key):
        state = env.reset(key)
        depth, seg = env.observe(state)
        grasp = planner.plan_grasp(depth, seg == 1, method="pca", params=params, config=pcfg)
        after, info = env.execute_grasp(state, grasp)
        _, seg_after = env.observe(after)
        return state, grasp, info, after, (seg == 1).sum(), (seg_after == 1).sum()

    cycle = scene.jit(cycle)
    return env, [cycle(jax.random.PRNGKey(k)) for k in range(3)]


@pytest.mark.slow
def test_spare_geoms_touch_nothing_and_the_scene_keeps_its_contacts(dense_env, scenes):
    """MJX keeps only the deepest max_contact_points contacts of a world: the slot template's
    spare geoms (hidden inside each object) must not take any of them, and every contact C
    MuJoCo finds in the settled scene (on the world's own model) must be among those MJX kept."""
    env = dense_env
    for name in ("a", "b", "exp1"):
        state = scenes[name]
        spares = set()
        for slot, obj in enumerate(np.asarray(state.slot_object)):
            layout = objects.slotted(objects.OBJECTS[env.object_names[int(obj)]], env.slot_template)
            spares |= {int(g) for g, geom in zip(_slot_geoms(env, slot), layout.geoms) if geom.spare}
        assert len(spares) >= 5 * (len(env.slot_template) - 4)  # no object uses more than 4 entries
        kept, reference = contact_check.kept_and_reference_contacts(env, state)
        assert not {g for pair in kept for g in pair} & spares
        assert reference, "a settled scene rests on the table"
        assert not {g for pair in reference for g in pair} & spares
        assert reference <= kept, reference - kept


def test_world_model_gives_each_slot_its_objects_fields(dense_env):
    """A world's model equals, slot by slot, a model compiled with its objects in fixed
    bodies (mass, inertia, inverse weights: what the contact solver's softness uses); the
    JAX and the C MuJoCo copies agree."""
    env = dense_env
    slot_object = np.array([7, 10, 12, 0, 9])  # tomato soup can, spoon, dumbbell, brick, duckie
    fixed, handles = scene.compile_scene([objects.OBJECTS[env.object_names[o]] for o in slot_object])
    m = env.mj_model(slot_object)
    mx = jax.jit(env.world_model)(slot_object)
    for k in scene.SLOT_GEOM_FIELDS + scene.SLOT_BODY_FIELDS + scene.SLOT_DOF_FIELDS:
        np.testing.assert_allclose(np.asarray(getattr(mx, k)), getattr(m, k), rtol=1e-5, atol=1e-6, err_msg=k)
    for k in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_invweight0", "body_subtreemass"):
        np.testing.assert_allclose(getattr(m, k)[list(env.handles.object_body)], getattr(fixed, k)[list(handles.object_body)], rtol=1e-5, atol=1e-7, err_msg=k)
    np.testing.assert_allclose(m.body_subtreemass[0], fixed.body_subtreemass[0], rtol=1e-6)
    dofs = np.asarray(env.handles.object_dof)[:, None] + np.arange(6)
    fixed_dofs = np.asarray(handles.object_dof)[:, None] + np.arange(6)
    np.testing.assert_allclose(m.dof_invweight0[dofs], fixed.dof_invweight0[fixed_dofs], rtol=1e-5)
    for slot, o in enumerate(slot_object):  # each real geom sits at its template entry
        spec = objects.OBJECTS[env.object_names[o]]
        layout = [(g.kind, g.size, g.pos, g.yaw_deg) if not g.spare else None for g in objects.slotted(spec, env.slot_template).geoms]
        fixed_geoms = np.flatnonzero(fixed.geom_bodyid == handles.object_body[slot])
        for g, fixed_geom in zip(spec.geoms, fixed_geoms):
            entry = _slot_geoms(env, slot)[layout.index((g.kind, g.size, g.pos, g.yaw_deg))]
            for k in ("geom_type", "geom_size", "geom_pos", "geom_quat", "geom_rbound"):
                np.testing.assert_allclose(getattr(m, k)[entry], getattr(fixed, k)[fixed_geom], atol=1e-7, err_msg=k)


def test_objects_that_do_not_fit_the_slot_template_are_refused():
    four_balls = objects.ObjectSpec("balls", tuple(objects.Geom("sphere", (0.01,), (0.03 * i, 0.0, 0.01)) for i in range(4)), 0.1, "test")
    with pytest.raises(ValueError, match="does not fit the slot template"):
        objects.slotted(four_balls)


@pytest.mark.slow
def test_full_cycle_success_removes_the_object(cycle_results):
    env, results = cycle_results
    successes = 0
    for state, grasp, info, after, seen_before, seen_after in results:
        assert bool(grasp.valid) and int(seen_before) > 50
        assert int(info.target_slot) == 1  # the object under the grasp centre
        assert int(info.target_object) == int(state.slot_object[0])
        assert np.all(np.isfinite(np.asarray(after.data.qpos)))
        if bool(info.success):
            successes += 1
            assert clutter.ENV_REASONS[int(info.reason)] == "ok" and float(info.lift_m) > 0.1
            assert int(seen_after) == 0 and not bool(after.present[0])  # gone from the next image
            # Parked: floating at its parking spot after the settle, not falling.
            z = float(after.data.qpos[env.handles.object_qpos[0] + 2])
            assert abs(z - scene.PARKING_HEIGHT_M) < 1e-3, z
        else:
            assert clutter.ENV_REASONS[int(info.reason)] != "ok"
            assert int(seen_after) > 0 and bool(after.present[0])
    assert successes >= 2, [(env.object_names[int(s.slot_object[0])], clutter.ENV_REASONS[int(i.reason)]) for s, _, i, *_ in results]


@pytest.mark.slow
def test_c_mujoco_reference_ends_the_attempts_as_mjx_does(cycle_results):
    """The same isolated-object attempts run again in C MuJoCo (envs.mujoco_reference, the
    arbiter between MJX's implementations) from the same settled state: same reason, and the
    lifted object as high to 5 mm."""
    env, results = cycle_results
    for state, grasp, info, *_ in results:
        out = mujoco_reference.execute_in_mujoco(env, state, env.grasp_command(grasp), 0)
        assert out.reason == clutter.ENV_REASONS[int(info.reason)], (env.object_names[int(state.slot_object[0])], out)
        assert abs(out.lift_m - float(info.lift_m)) < 0.005, (out.lift_m, float(info.lift_m))
    with pytest.raises(ValueError, match="0-based slot"):
        mujoco_reference.execute_in_mujoco(env, state, env.grasp_command(grasp), 1)


@pytest.mark.slow
def test_pads_free_sees_a_known_obstacle_under_one_pad():
    """A 50 mm red block at the origin, a green box 12 mm beside it along +x. Closing along
    x at a 70 mm opening, the right pad (37-44 mm out) lands in the box; closing along y
    both pads land on the table. A 101 mm soup can 50 mm beside the block along +y is clear
    of both pads but stands under the palm (110 x 60 mm, its underside 45 mm above the
    finger tips) when the tips are 20 mm high, not when they are 70 mm high. (An exp1 env:
    its slots carry fewer template geoms, so the collision program compiles faster.)"""
    env = envs.make("ur5_clutter", object_set="exp1", num_objects=5, image_width=64, image_height=48)
    names = list(env.object_names)
    slot_object = np.array([names.index(n) for n in ("red_block", "green_box", "apple", "plum", "tomato_soup_can")])
    poses = np.array([[0.0, 0.0, 0.0], [0.025 + 0.012 + 0.045, 0.0, 0.0], [-0.15, 0.1, 0.0], [-0.15, -0.1, 0.0], [0.1, -0.11, 0.0]])
    # One program for every question (arranging and checking both run MJX's collision
    # detection: compiled together, it is compiled once).
    check = scene.jit(
        lambda p, yaw, z: env.gripper_free(env.arrange(slot_object, p), ge.GraspCommand(0.0, 0.0, z, yaw, 0.07))
    )
    free, hit, palm_free = check(poses, 0.0, 0.02)
    assert not bool(free) and names[int(hit)] == "green_box" and bool(palm_free)
    free, hit, palm_free = check(poses, np.pi / 2, 0.02)
    assert bool(free) and int(hit) == -1 and bool(palm_free)
    # Without the box the same x grasp is free: it was the box, not the block or the table.
    away = poses.copy()
    away[1] = [0.1, 0.11, 0.0]
    assert bool(check(away, 0.0, 0.02)[0])
    # The can beside the block: pads free, the palm on the can; 50 mm higher the palm clears it.
    can_beside = away.copy()
    can_beside[4] = [0.0, 0.05, 0.0]
    free, hit, palm_free = check(can_beside, 0.0, 0.02)
    assert bool(free) and int(hit) == -1 and not bool(palm_free)
    free, _, palm_free = check(can_beside, 0.0, 0.07)
    assert bool(free) and bool(palm_free)
