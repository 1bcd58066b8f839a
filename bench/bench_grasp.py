"""Grasp-execution throughput of the MJX UR5 + gripper in the single-block scene.

Reports, for each number of worlds: MJX physics steps/s (a bare ``mjx.step`` loop) and
full grasp attempts/s (the jitted ``lax.scan`` controller, IK included), against C MuJoCo
(``mujoco.mj_step`` on the same model, one process per CPU core) measured in the same run.

    python bench/bench_grasp.py                 # GPU: 256 ... 4096 worlds
    python bench/bench_grasp.py --worlds 4 8    # a quick CPU check
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

import c_mujoco  # bench/c_mujoco.py (this script's folder is on sys.path)
from envs import grasp_execution as ge
from envs import objects, scene

BLOCK = objects.ObjectSpec("block", (objects._box(0.025, 0.025, 0.025),), 0.1, "bench block")


def build():
    model, handles = scene.compile_scene([BLOCK])
    mx = mjx.put_model(model)
    d0 = ge.place_arm(mjx.make_data(mx), handles, jnp.asarray(ge.home_configuration()), 0.04)
    a = handles.object_qpos[0]
    d0 = d0.replace(qpos=d0.qpos.at[a : a + 3].set(jnp.array([0.0, 0.0, 0.0005])))
    return model, handles, mx, d0


def best_time(fn, *args, repeats=3):
    """(best of `repeats` timed calls, seconds of the first call: compile + one run)."""
    t = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t)
    return min(times), first


def c_mujoco_steps_per_s(qpos, ctrl, n_steps=20000):
    return c_mujoco.steps_per_s(scene.scene_xml([BLOCK]), qpos, ctrl, n_steps)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--worlds", type=int, nargs="+", default=[256, 1024, 4096])
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--out", default="")
    a = p.parse_args()
    model, handles, mx, d0 = build()
    execute = ge.make_grasp_executor(mx, handles)
    schedule = ge.GraspSchedule()
    steps_per_attempt = schedule.physics_steps(model.opt.timestep)

    q_pre, _ = ge.topdown_ik(0.0, 0.0, 0.135, 0.0, jnp.asarray(scene.Q_NOMINAL, jnp.float32))
    d_pre = ge.place_arm(d0, handles, q_pre, 0.04)
    c_rate, cores = c_mujoco_steps_per_s(np.asarray(d_pre.qpos), np.asarray(d_pre.ctrl))

    device = jax.devices()[0].device_kind
    print(f"device: {device}; C MuJoCo: {c_rate:,.0f} steps/s on {cores} cores", flush=True)
    rows = []
    for n in a.worlds:
        batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), d_pre)
        stepper = jax.jit(jax.vmap(lambda d: jax.lax.fori_loop(0, a.steps, lambda _, x: mjx.step(mx, x), d)))
        t_steps, first_steps = best_time(stepper, batch)
        print(f"{n} worlds: {n * a.steps / t_steps:,.0f} MJX steps/s (first call {first_steps:.0f} s)", flush=True)
        yaw = jnp.linspace(-1.5, 1.5, n)
        cmd = ge.GraspCommand(jnp.zeros(n), jnp.zeros(n), jnp.full(n, 0.015), yaw, jnp.full(n, 0.075))
        attempt = jax.jit(jax.vmap(lambda d, c: execute(d, c, 0)))
        t_attempt, first_attempt = best_time(attempt, batch, cmd)
        _, info = attempt(batch, cmd)
        rows.append(
            dict(
                worlds=n,
                mjx_steps_per_s=n * a.steps / t_steps,
                attempts_per_s=n / t_attempt,
                attempt_steps_per_s=n * steps_per_attempt / t_attempt,
                success_rate=float(np.mean(np.asarray(info.success))),
                first_call_s=dict(steps=first_steps, attempt=first_attempt),
            )
        )
        print(f"{n} worlds: {n / t_attempt:,.1f} attempts/s (first call {first_attempt:.0f} s)", flush=True)
        if a.out:
            with open(a.out, "w") as f:
                json.dump(dict(device=device, c_mujoco_steps_per_s=c_rate, cores=cores, rows=rows), f, indent=1)
    print(f"{steps_per_attempt} physics steps per attempt")
    print("| worlds | MJX steps/s | attempts/s | steps/s in attempts | MJX / C MuJoCo | success |")
    print("|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['worlds']} | {r['mjx_steps_per_s']:,.0f} | {r['attempts_per_s']:,.0f} | {r['attempt_steps_per_s']:,.0f} | "
            f"{r['attempt_steps_per_s'] / c_rate:.2f}x | {r['success_rate']:.3f} |"
        )


if __name__ == "__main__":
    main()
