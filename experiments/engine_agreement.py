"""The same scenes and grasps on MJX's JAX implementation, MJX-Warp and C MuJoCo: which
engine does an attempt's outcome depend on?

Each scene is reset and settled once on MJX's JAX implementation, the policy plans on its
exact images (the paper protocol's target mask), and the one grasp is executed from that
same state by each engine: MJX-JAX (``ClutterEnv.execute_grasp``), MJX-Warp (the scene
carried over with ``ClutterEnv.restate``; Warp's CPU kernels here, its GPU kernels on a GPU)
and C MuJoCo (``envs.mujoco_reference``, the engine both MJX implementations port).
Prints one row per attempt (reason and lift per engine) and the agreement counts.

    python experiments/engine_agreement.py --object sprite_can --scenes 8
    python experiments/engine_agreement.py --object sprite_can --num_objects 5 --object_set exp1 --scenes 8
    # the first attempts of evaluation scenes (experiment:method:scene of configs/eval_paper.py's
    # trials, seed --seed), redrawn and planned as the evaluation does:
    python experiments/engine_agreement.py --eval_scenes exp1:maf:8 exp2:idt:31
    # and the pad-target contact points MJX-JAX's and C MuJoCo's collisions make at C MuJoCo's poses:
    python experiments/engine_agreement.py --eval_scenes exp1:maf:32 --engines mujoco --contact_points 75 144
"""

from __future__ import annotations

import argparse
import collections
import json

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

import envs
from envs import clutter
from envs import mujoco_reference, scene
from idt_jax import policies

ENGINES = ("jax", "warp", "mujoco")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--object", default="sprite_can", help="the target object")
    p.add_argument("--num_objects", type=int, default=1)
    p.add_argument("--object_set", default=None, help="with --num_objects > 1: the set the scene is drawn from")
    p.add_argument("--scenes", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--method", default="idt")
    p.add_argument("--engines", nargs="+", default=list(ENGINES), choices=ENGINES)
    p.add_argument("--eval_scenes", nargs="+", default=None, metavar="EXP:METHOD:SCENE",
                   help="first attempts of configs/eval_paper.py's scenes instead of --object's scenes")
    p.add_argument("--contact_points", type=int, nargs="+", default=None, metavar="STEP",
                   help="with --eval_scenes: at these control steps of C MuJoCo's attempt, the contact points "
                        "between the pads and the target that MJX-JAX's collision and C MuJoCo's make in that pose")
    p.add_argument("--json", default=None, help="also write the rows here")
    a = p.parse_args()
    if a.eval_scenes:
        return eval_scene_attempts(a)
    object_set = [a.object] if a.num_objects == 1 else (a.object_set or "exp1")
    common = dict(object_set=object_set, num_objects=a.num_objects)
    env = envs.make("ur5_clutter", physics_impl="jax", **common)
    warp_env = envs.make("ur5_clutter", physics_impl="warp", warp_worlds=1, **common) if "warp" in a.engines else None
    policy = policies.make(a.method, policies.PolicyContext(env.planner_config(), 1))
    wanted = env.object_names.index(a.object)
    mask = env.object_mask(object_set)

    @jax.jit
    def scene_and_grasp(key):
        state = env.reset(key, mask)
        slot = jnp.argmax(state.slot_object == wanted) + 1  # 1-based, as the segmentation's ids
        has_target = jnp.any(state.slot_object == wanted)
        depth, seg = env.observe(state)
        grasp = policy(depth, jnp.where(seg == slot, seg, 0), key)
        return state, slot, has_target, grasp, env.grasp_command(grasp)

    outcomes = engine_runner(env, warp_env, a.engines)
    rows = []
    key = jax.random.PRNGKey(a.seed)
    for s in range(a.scenes * 4):
        if len(rows) == a.scenes:
            break
        state, slot, has_target, grasp, command = scene_and_grasp(jax.random.fold_in(key, s))
        if not bool(has_target) or not bool(grasp.valid) or not bool(state.placement_ok):
            continue
        row = {"scene": s, "width_mm": round(1000 * float(grasp.width), 1), "depth_below_top_mm":
               round(1000 * float(grasp.depth - grasp.surface_depth), 1)}
        row.update(outcomes(state, grasp, command, slot)[0])
        rows.append(row)
        print(json.dumps(row), flush=True)
    summarise(a, rows, f"{a.object}, {a.num_objects} object(s), {a.method}: {len(rows)} attempts")


def mjx_outcome(info):
    """(reason, lift in metres) of an MJX ``StepInfo``."""
    return clutter.ENV_REASONS[int(info.reason)], round(float(info.lift_m), 3)


def engine_runner(env, warp_env, engines):
    """-> ``outcomes(state, grasp, command, slot, record=False)`` -> ({engine: (reason, lift
    m)}, C MuJoCo's ``ReferenceOutcome`` or None): the grasp executed from ``state`` (a scene
    of the MJX-JAX ``env``) on each of ``engines``. ``slot`` is 1-based; C MuJoCo runs only
    a valid grasp (MJX reports an invalid one as ``invalid_grasp`` without moving)."""
    run_jax = jax.jit(lambda s, g, slot: env.execute_grasp(s, g, target_slot=slot)[1])
    if warp_env is not None:
        run_warp = jax.jit(lambda s, g, slot: warp_env.execute_grasp(warp_env.restate(s), g, target_slot=slot)[1])

    def outcomes(state, grasp, command, slot, record=False):
        row, reference = {}, None
        if "jax" in engines:
            row["jax"] = mjx_outcome(run_jax(state, grasp, slot))
        if "warp" in engines:
            row["warp"] = mjx_outcome(run_warp(state, grasp, slot))
        if "mujoco" in engines and bool(grasp.valid):
            reference = mujoco_reference.execute_in_mujoco(env, state, command, int(slot) - 1, record=record)
            row["mujoco"] = (reference.reason, round(reference.lift_m, 3))
        return row, reference

    return outcomes


def summarise(a, rows, heading):
    """Prints how often each combination of the engines' reasons occurred; writes --json."""
    tally = collections.Counter(tuple(row.get(e, ("-",))[0] for e in a.engines) for row in rows)
    print(f"\n{heading}; reasons ({', '.join(a.engines)}):")
    for reasons, n in tally.most_common():
        print(f"  {' / '.join(reasons)}: {n}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"args": vars(a), "rows": rows}, f, indent=1)


def eval_scene_attempts(a):
    """The first attempt of each named evaluation scene, on every engine."""
    from envs import evaluation, protocols

    def paper_config(impl="jax"):  # configs/eval_paper.py's env, methods and experiments, one world at a time
        c = evaluation.default_config()
        c.protocol, c.seed, c.vmap_worlds = "paper", a.seed, 1
        c.env.physics_impl = impl
        return c

    config = paper_config()

    def env_for(impl):
        return evaluation.make_env(paper_config(impl))

    env = env_for("jax")
    warp_env = env_for("warp") if "warp" in a.engines else None
    chosen = evaluation._policies(env, config)
    n = int(env.config.num_objects)

    @jax.jit
    def first_attempt_inputs(key, method_index, object_mask):
        # protocols.paper_episode's first attempt, step for step.
        k_reset, k_order, k_steps = protocols._episode_keys("paper", key)
        state = env.reset(k_reset, object_mask)
        target = jax.random.permutation(k_order, n)[0] + 1
        k_obs, k_policy = jax.random.split(jax.random.split(k_steps, n)[0])
        depth, seg_exact = env.observe(state)
        depth, seg = env.perceive(depth, seg_exact, k_obs)
        grasp = protocols._choose(chosen, method_index, depth, protocols._target_mask(env, seg_exact, seg, target), k_policy)
        return state, target, grasp, env.grasp_command(grasp)

    outcomes = engine_runner(env, warp_env, a.engines)
    at_pose = jax.jit(lambda s, q: scene.forward(env.world_model(s.slot_object), s.data.replace(qpos=q)))

    def pad_points(state, qpos, target):
        """-> {engine: [(pad geom, target geom, dist mm, x, y, z m), ...]} in the pose ``qpos``:
        MJX-JAX's contacts (its per-world list, touching or within 1 mm) and C MuJoCo's."""
        geom_body = np.asarray(env.handles.geom_body)
        body, pads = env.handles.object_body[target], env.handles.pad_geoms

        def select(g1, g2, dist, pos):
            out = []
            for a1, a2, dd, pp in zip(g1, g2, dist, pos):
                if dd < 1e-3 and ((a1 in pads and geom_body[a2] == body) or (a2 in pads and geom_body[a1] == body)):
                    pad, other = (a1, a2) if a1 in pads else (a2, a1)
                    out.append((int(pad), int(other), round(1000 * float(dd), 2)) + tuple(round(float(x), 4) for x in pp))
            return sorted(out)

        c = at_pose(state, jnp.asarray(qpos, jnp.float32))._impl.contact
        jax_points = select(*(np.asarray(x) for x in (c.geom1, c.geom2, c.dist, c.pos)))
        model = env.mj_model(np.asarray(state.slot_object))
        data = mujoco.MjData(model)
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        cc = data.contact[: data.ncon]
        return {"jax": jax_points, "mujoco": select(cc.geom1, cc.geom2, cc.dist, cc.pos)}

    rows = []
    for spec in a.eval_scenes:
        exp, method, scene_index = spec.split(":")
        e, m = list(config.experiments).index(exp), list(config.methods).index(method)
        key = evaluation.scene_keys(a.seed, e, int(scene_index), 1)[0]
        state, target, grasp, command = first_attempt_inputs(key, m, np.asarray(env.object_mask(exp)))
        obj = env.object_names[int(state.slot_object[int(target) - 1])]
        row = {"scene": spec, "object": obj, "valid": bool(grasp.valid), "width_mm": round(1000 * float(grasp.width), 1)}
        found, reference = outcomes(state, grasp, command, target, record=bool(a.contact_points))
        row.update(found)
        if reference is not None:
            for k in a.contact_points or ():
                row[f"pad_points_at_step_{k}"] = pad_points(state, reference.qpos_trace[k], int(target) - 1)
        rows.append(row)
        print(json.dumps(row), flush=True)
    summarise(a, rows, f"first attempts of {len(rows)} evaluation scenes")


if __name__ == "__main__":
    main()
