"""The clutter env on MJX's Warp implementation (``physics_impl="warp"``), on the CPU.

Warp pools the contacts of all worlds of a vmapped call in one unbatched list, so every
per-world contact question (``envs.contacts``) and every merge of two Data
(``mjx.Data.where``) must keep worlds apart. Three worlds of dense exp2 scenes, vmapped:
reset -> observe -> idt grasp of slot 1 -> execute. Warp's CPU kernels compile in about a
minute the first time (cached under ~/.cache/warp after that); here at -O0 instead of
Warp's -O2 for CPUs, which cut a cold run of this module from 83 to 69 s.
"""

import types

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import warp
from mujoco import mjx

import envs
from envs import clutter, contacts, mujoco_reference, scene
from idt_jax import planner

pytestmark = pytest.mark.slow  # MJX physics compiles

WORLDS = 3  # two dense exp2 scenes (a brick and an eraser in slot 1) and one with a Sprite can


@pytest.fixture(scope="module")
def warp_run():
    # Warp's -O0 (warp_optimization_level: process-wide, before the first kernel loads; no
    # other module runs Warp's kernels).
    env = envs.make("ur5_clutter", object_set="exp2", physics_impl="warp", warp_worlds=WORLDS, image_width=96, image_height=72,
                    warp_optimization_level=0)
    assert warp.config.optimization_level == 0
    params = planner.default_params("idt")
    pcfg = env.planner_config()

    def cycle(key):
        state = env.reset(key)
        d = state.data
        near = contacts.reduce_contacts(d, lambda g1, g2, dist: (dist < 1e-3).astype(jnp.int32), "sum")
        depth, seg = env.observe(state)
        grasp = planner.plan_grasp(depth, seg == 1, method="idt", params=params, config=pcfg)
        after, info = env.execute_grasp(state, grasp, target_slot=1)
        return state, near, contacts.penetrating_count(d), grasp, after, info, jnp.sum(env.observe(after)[1] == 1)

    # The can is where MJX-JAX's grip differs from C MuJoCo's and MJX-Warp's does not
    # (docs/physics.md, "Which engine"): its attempt guards that choice below.
    keys = jnp.concatenate([jax.random.split(jax.random.PRNGKey(3), 2), jax.random.PRNGKey(127)[None]])
    return env, scene.jit(jax.vmap(cycle))(keys)


def test_contact_questions_keep_worlds_apart(warp_run):
    env, (state, near, penetrating, *_) = warp_run
    pool = state.data._impl
    n = int(np.asarray(pool.nacon)[0])
    world, dist = np.asarray(pool.contact__worldid)[:n], np.asarray(pool.contact__dist)[:n]
    assert pool.contact__dist.shape == (WORLDS * env.config.warp_contacts_per_world,)  # still one shared pool
    expect_near = [int(np.sum((world == w) & (dist < 1e-3))) for w in range(WORLDS)]
    expect_pen = [int(np.sum((world == w) & (dist < 0))) for w in range(WORLDS)]
    assert expect_near[0] != expect_near[1]  # the scenes differ, so a mix-up would show
    np.testing.assert_array_equal(np.asarray(near), expect_near)
    np.testing.assert_array_equal(np.asarray(penetrating), expect_pen)


def test_warp_scenes_settle_on_the_table(warp_run):
    env, (state, *_) = warp_run
    pos = np.asarray(state.data.xpos)[:, np.asarray(env.handles.object_body)]
    assert np.all(np.abs(pos[..., 2]) < 0.003), pos  # resting on the table
    assert np.all(np.asarray(state.placement_ok)) and np.all(np.asarray(state.present))


def test_warp_attempt_outcomes_are_consistent(warp_run):
    env, (state, _, _, grasp, after, info, seen_after) = warp_run
    assert np.all(np.asarray(grasp.valid))
    assert np.all(np.isfinite(np.asarray(after.data.qpos)))
    assert after.data._impl.contact__dist.shape == state.data._impl.contact__dist.shape  # merges kept the pool shared
    # Room for every contact of the world's budget at the pads' 6 rows.
    assert int(after.data._impl.njmax) == scene.max_constraint_rows(env.model, env.config.warp_contacts_per_world) == 585
    # Warp reports its solver's iterations: a count per world, at most one per physics step;
    # counted, so Warp's own print of it is off, and its other overflow warnings stay on.
    from mujoco.mjx.third_party import mujoco_warp

    assert int(env.mx.opt._impl.warn_overflow) == int(mujoco_warp.OverflowType.ALL) & ~int(mujoco_warp.OverflowType.ITERATIONS)
    attempt_steps = env.schedule.physics_steps(float(env.model.opt.timestep))
    limit_steps = np.asarray(info.solver_limit_steps)
    assert limit_steps.shape == (WORLDS,) and np.all((0 <= limit_steps) & (limit_steps <= attempt_steps)), limit_steps
    # The caps hold every contact and row of these dense worlds: no step dropped any.
    np.testing.assert_array_equal(np.asarray(info.overflow_steps), 0)
    for w in range(WORLDS):
        reason = clutter.ENV_REASONS[int(info.reason[w])]
        assert bool(info.success[w]) == (reason == "ok")
        if bool(info.success[w]):
            assert float(info.lift_m[w]) > 0.1 and not bool(after.present[w, 0]) and int(seen_after[w]) == 0
        else:
            assert bool(after.present[w, 0]) and int(seen_after[w]) > 0
    assert np.any(np.asarray(info.success)), [clutter.ENV_REASONS[int(r)] for r in np.asarray(info.reason)]


def test_warp_attempts_end_as_in_c_mujoco(warp_run):
    """C MuJoCo, the engine MJX-Warp ports (and the arbiter where MJX's implementations
    differ: docs/physics.md, "Which engine"), runs each world's attempt again from the same
    settled state (envs.mujoco_reference): the same reason, the target lifted as high to 1 cm."""
    env, (state, _, _, grasp, _, info, _) = warp_run
    # The third world's target is the can, held and lifted on both engines (MJX-JAX let cans
    # slide out of grips that held in C MuJoCo).
    assert env.object_names[int(np.asarray(state.slot_object)[2, 0])] == "sprite_can"
    assert clutter.ENV_REASONS[int(info.reason[2])] == "ok" and float(info.lift_m[2]) > 0.15
    for w in range(WORLDS):
        world = types.SimpleNamespace(slot_object=np.asarray(state.slot_object)[w], data=types.SimpleNamespace(
            **{f: np.asarray(getattr(state.data, f))[w] for f in env.STATE_FIELDS}))
        command = env.grasp_command(jax.tree_util.tree_map(lambda x: x[w], grasp))
        out = mujoco_reference.execute_in_mujoco(env, world, command, 0)
        assert out.reason == clutter.ENV_REASONS[int(info.reason[w])], (w, out)
        assert abs(out.lift_m - float(info.lift_m[w])) < 0.01, (w, out.lift_m, float(info.lift_m[w]))


def test_steps_past_the_contact_pool_or_the_row_cap_are_counted():
    """A 10 cm box resting on a plane makes 4 contacts (condim 4: 6 rows each). With room for
    them every step is clean; a pool of 2 contacts or a cap of 8 rows drops some at every step."""
    xml = """<mujoco><worldbody><geom type="plane" size="1 1 .1"/>
      <body pos="0 0 .049"><freejoint/><geom type="box" size=".05 .05 .05" condim="4"/></body>
    </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    mx = mjx.put_model(model, impl="warp")
    run = jax.jit(lambda d: scene.steps_counting_limits(mx, d, 2)[1:])
    for naconmax, njmax, dropped in ((8, 64, 0), (2, 64, 2), (8, 8, 2)):
        d = mjx.make_data(model, impl="warp", naconmax=naconmax, njmax=njmax)
        at_limit, overflowed = (int(x) for x in run(d))
        assert overflowed == dropped and 0 <= at_limit <= 2, (naconmax, njmax, overflowed)
