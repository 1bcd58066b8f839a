"""Throughput of the MJX clutter env in 5-object scenes (exp2 objects), vs number of worlds.

For each world count: scene resets/s, depth + segmentation images/s (``mjx.ray``), grasp
planning objects/s (idt, one object per world) and full grasp attempts/s
(``execute_grasp``: the 1.28 s attempt plus the settle after it), and where a full
observe -> plan -> attempt cycle spends its time. Reference in the same run: C MuJoCo
(``mj_step`` of the same model from a settled scene, one process per CPU core), as
attempts/s = steps/s / physics steps per attempt.

    python bench/bench_clutter.py                    # GPU: 1024 4096 worlds
    python bench/bench_clutter.py --worlds 8192 --config physics_impl=warp   # MJX's Warp implementation

GPU only: on XLA's CPU backend vmapped MJX runs pathologically slowly (jax 0.10.2, this
repo's CPU machine: a vmapped one-world ``reset`` ran > 5 min, the same function un-vmapped
0.6 s). On a CPU, ``bench/contact_load.py`` times attempts one world at a time.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import numpy as np

import c_mujoco  # bench/c_mujoco.py (this script's folder is on sys.path)
import envs
from envs import clutter, objects, scene
from idt_jax import numerics, planner


def compiled(fn, *shapes):
    """(AOT-compiled fn, compile seconds)."""
    t = time.perf_counter()
    c = jax.jit(fn).lower(*shapes).compile()
    return c, time.perf_counter() - t


def timed(fn, *args, repeats=2):
    """(best seconds of `repeats` calls after one warm-up call, output)."""
    out = jax.block_until_ready(fn(*args))
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best, out


def wait_for(paths, timeout_s):
    """Lets other jobs on the same machine finish first (compile in parallel, time alone):
    waits until every file in ``paths`` exists."""
    t = time.perf_counter()
    while not all(os.path.exists(p) for p in paths) and time.perf_counter() - t < timeout_s:
        time.sleep(1.0)
    return time.perf_counter() - t


def peak_memory_gb():
    """The device's peak allocation so far (GB), None where the backend does not say (CPU)."""
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use", 0) / 1e9 or None


def c_mujoco_steps_per_s(env, states, n_steps=5000):
    """C MuJoCo steps/s from world 0 of the batched ``states``, in a model of just that
    world's objects as fixed bodies (what one would simulate in C MuJoCo: no slot template,
    no spare geoms; the same bodies, joints and qpos layout as the env's model)."""
    specs = [objects.OBJECTS[env.object_names[int(o)]] for o in np.asarray(states.slot_object[0])]
    xml = scene.scene_xml(specs, scene.PhysicsOptions(**env.config.physics.to_dict()))
    data = states.data
    qpos, ctrl, xfrc = (np.asarray(x[0]) for x in (data.qpos, data.ctrl, data.xfrc_applied))
    return c_mujoco.steps_per_s(xml, qpos, ctrl, n_steps, xfrc=xfrc)


def config_overrides(pairs):
    """["schedule.hold_s=0.06", "after_attempt_settle_s=0.1"] -> envs.make keyword arguments,
    each value cast to the type of the default it replaces (unknown keys: KeyError)."""
    defaults = clutter.default_config()
    out = {}
    for kv in pairs:
        key, value = kv.split("=", 1)
        *parents, leaf = key.split(".")
        node, target = defaults, out
        for part in parents:
            node, target = node[part], target.setdefault(part, {})
        target[leaf] = type(node[leaf])(value)
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--worlds", type=int, nargs="+", default=[1024, 4096])
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--ray_chunks", type=int, default=16)
    p.add_argument("--wait_for", nargs="*", default=[], help="time only once these files exist (other jobs done)")
    p.add_argument("--compiled_marker", default="", help="file to create once this world count is compiled")
    p.add_argument("--wait_timeout_s", type=float, default=600.0)
    p.add_argument("--out", default="")
    p.add_argument("--precision", default=numerics.PRECISION, help="matmul precision of geometry and physics (e.g. tensorfloat32)")
    p.add_argument("--object_set", default="exp2", help="exp1, exp2 or comma-separated names")
    p.add_argument("--physics", nargs="*", default=[], metavar="KEY=VALUE", help="scene.PhysicsOptions overrides, e.g. max_geom_pairs=24")
    p.add_argument(
        "--config", nargs="*", default=[], metavar="KEY=VALUE",
        help="other env config overrides, dotted, e.g. after_attempt_settle_s=0.1 schedule.hold_s=0.06",
    )
    a = p.parse_args()
    numerics.PRECISION = a.precision  # read when the env's functions are traced
    object_set = a.object_set if a.object_set in objects.OBJECT_SETS else a.object_set.split(",")
    physics = config_overrides([f"physics.{kv}" for kv in a.physics]).get("physics", {})
    overrides = config_overrides(a.config)
    if overrides.get("physics_impl") == "warp":  # e.g. --config physics_impl=warp
        if len(a.worlds) != 1:
            raise SystemExit("physics_impl=warp sizes its contact pool for one world count: give one --worlds")
        overrides.setdefault("warp_worlds", a.worlds[0])
    env = envs.make(
        "ur5_clutter", object_set=object_set, image_width=a.width, image_height=a.height, ray_chunks=a.ray_chunks,
        physics=physics, **overrides,
    )
    pcfg = env.planner_config()
    params = planner.default_params("idt")
    steps_per_attempt = int(round((env.schedule.phase_ends()[-1] + env.config.after_attempt_settle_s) / float(env.model.opt.timestep)))

    def plan_one(depth, seg):  # the object in slot 1, as the paper protocol does
        return planner.plan_grasp(depth, seg == 1, method="idt", params=params, config=pcfg)

    reset_v = jax.vmap(env.reset)
    observe_v = jax.vmap(env.observe)
    plan_v = jax.vmap(plan_one)
    attempt_v = jax.vmap(lambda s, g: env.execute_grasp(s, g, target_slot=1))

    device = jax.devices()[0].device_kind
    rows, c_rate, cores = [], None, None
    for n in a.worlds:
        keys = jax.random.split(jax.random.PRNGKey(0), n)
        s_shape = jax.eval_shape(reset_v, keys)
        img_shape = jax.eval_shape(observe_v, s_shape)
        g_shape = jax.eval_shape(plan_v, *img_shape)
        reset, c_reset = compiled(reset_v, keys)
        observe, c_obs = compiled(observe_v, s_shape)
        plan, c_plan = compiled(plan_v, *img_shape)
        attempt, c_att = compiled(attempt_v, s_shape, g_shape)
        print(f"{n} worlds compiled: reset {c_reset:.0f} s, observe {c_obs:.0f} s, plan {c_plan:.0f} s, attempt {c_att:.0f} s", flush=True)
        if a.compiled_marker:
            open(a.compiled_marker, "w").close()
        waited = wait_for(a.wait_for, a.wait_timeout_s)
        t_reset, states = timed(reset, keys, repeats=1)
        if c_rate is None:
            c_rate, cores = c_mujoco_steps_per_s(env, states)
            print(f"device: {device}; C MuJoCo: {c_rate:,.0f} steps/s on {cores} cores", flush=True)
        t_obs, (depth, seg) = timed(observe, states)
        t_plan, grasps = timed(plan, depth, seg)
        t_att, (_, info) = timed(attempt, states, grasps, repeats=1)
        cycle = t_obs + t_plan + t_att
        row = dict(
            worlds=n,
            resets_per_s=n / t_reset,
            images_per_s=n / t_obs,
            plans_per_s=n / t_plan,
            attempts_per_s=n / t_att,
            cycles_per_s=n / cycle,
            share=dict(rays=t_obs / cycle, planning=t_plan / cycle, physics=t_att / cycle),
            success_rate=float(np.mean(np.asarray(info.success))),
            valid_grasps=float(np.mean(np.asarray(grasps.valid))),
            placement_ok=float(np.mean(np.asarray(states.placement_ok))),
            compile_s=dict(reset=c_reset, observe=c_obs, plan=c_plan, attempt=c_att),
            waited_s=waited,
            c_mujoco_attempts_per_s=c_rate / steps_per_attempt,
            peak_gb=peak_memory_gb(),
        )
        rows.append(row)
        print(json.dumps(row), flush=True)
        if a.out:
            with open(a.out, "w") as f:
                json.dump(dict(device=device, precision=a.precision, object_set=a.object_set, physics=physics, config=overrides, nv=int(env.model.nv), c_mujoco_steps_per_s=c_rate, cores=cores, steps_per_attempt=steps_per_attempt, rows=rows), f, indent=1)
    print(f"{steps_per_attempt} physics steps per attempt (incl. the settle after it); {a.width}x{a.height} images")
    print("| worlds | resets/s | images/s | idt plans/s | attempts/s | C MuJoCo attempts/s | MJX / C | cycle: rays / plan / physics | success |")
    print("|---:|---:|---:|---:|---:|---:|---:|---|---:|")
    for r in rows:
        s = r["share"]
        print(
            f"| {r['worlds']} | {r['resets_per_s']:,.0f} | {r['images_per_s']:,.0f} | {r['plans_per_s']:,.0f} | "
            f"{r['attempts_per_s']:,.0f} | {r['c_mujoco_attempts_per_s']:,.0f} | {r['attempts_per_s'] / r['c_mujoco_attempts_per_s']:.2f}x | "
            f"{100 * s['rays']:.0f}% / {100 * s['planning']:.0f}% / {100 * s['physics']:.0f}% | {r['success_rate']:.2f} |"
        )


if __name__ == "__main__":
    main()
