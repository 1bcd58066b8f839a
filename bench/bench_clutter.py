"""Throughput of the MJX clutter env in 5-object scenes (exp2 objects), vs number of worlds.

For each world count: scene resets/s, depth + segmentation images/s (``mjx.ray``), grasp
planning objects/s (idt, one object per world) and full grasp attempts/s
(``execute_grasp``: the 1.28 s attempt plus the settle after it), and where a full
observe -> plan -> attempt cycle spends its time. Reference in the same run: C MuJoCo
(``mj_step`` of the same model from a settled scene, one process per CPU core), as
attempts/s = steps/s / physics steps per attempt.

    python bench/bench_clutter.py                    # GPU: 1024 4096 worlds
    python bench/bench_clutter.py --worlds 8192 --config physics_impl=warp   # MJX's Warp implementation
    python bench/bench_clutter.py --worlds 8192 --ray_chunks 256 \
        --variant condim3 physics.pad_condim=3 --variant elliptic physics.cone=elliptic
    # the contact variants' attempt cost alone, on the base row's scenes and grasps:
    python bench/bench_clutter.py --worlds 2048 --ray_chunks 64 --variants_attempt_only \
        --variant condim3 physics.pad_condim=3 --variant elliptic physics.cone=elliptic
    # MJX-Warp's solver budget, judged by the outcomes on the same scenes and grasps:
    python bench/bench_clutter.py --worlds 8192 --ray_chunks 256 --config physics_impl=warp --variants_attempt_only \
        --variant it15 physics.iterations=15 --variant it20 physics.iterations=20

Each row also gives its success rate; on MJX-Warp the share of the attempts' physics steps
whose solver stopped at its iteration limit (MJX's JAX solver does not report it); and for
every variant row the share of attempts that ended for the same reason as in the base row,
with the others counted by (base reason -> variant reason). An attempt-only row runs on the
base row's settled scenes and grasps: each scene's mechanical state is carried into the
variant's own Data layout by ``ClutterEnv.restate``, which recomputes contacts and
constraint rows under the variant's physics, so condim, cone and row-cap variants compare
on identical starting configurations. A full row runs on the same scenes settled by its
own physics.

Every (variant, world count) row is compiled first, all at once, then timed alone; all rows
draw the same scenes (the same keys).

GPU only for MJX's JAX implementation (``physics_impl=warp`` runs on a CPU at a few worlds):
on XLA's CPU backend vmapped MJX-JAX runs pathologically slowly (jax 0.10.2, this
repo's CPU machine: a vmapped one-world ``reset`` ran > 5 min, the same function un-vmapped
0.6 s). On a CPU, ``experiments/contact_load.py`` times attempts one world at a time.
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures
import json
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


def build(variant, a):
    """(env, the four batched functions, steps per attempt) of one variant: its KEY=VALUE
    env overrides on top of the command line's."""
    object_set = a.object_set if a.object_set in objects.OBJECT_SETS else a.object_set.split(",")
    overrides = config_overrides([f"physics.{kv}" for kv in a.physics] + a.config + variant)
    overrides.setdefault("physics_impl", "jax")  # rows name their implementation: never "auto" here
    if overrides.get("physics_impl") == "warp":  # e.g. --config physics_impl=warp
        if len(a.worlds) != 1:
            raise SystemExit("physics_impl=warp sizes its contact pool for one world count: give one --worlds")
        overrides.setdefault("warp_worlds", a.worlds[0])
    # A variant may set the image's fields too (a caster's own ray_chunks: they must divide its passes).
    env = envs.make("ur5_clutter", **{"object_set": object_set, "image_width": a.width, "image_height": a.height,
                                      "ray_chunks": a.ray_chunks, **overrides})
    pcfg = env.planner_config()
    params = planner.default_params("idt")

    def plan_one(depth, seg):  # the object in slot 1, as the paper protocol does
        return planner.plan_grasp(depth, seg == 1, method="idt", params=params, config=pcfg)

    fns = (
        jax.vmap(env.reset),
        jax.vmap(env.observe),
        jax.vmap(plan_one),
        jax.vmap(lambda s, g: env.execute_grasp(s, g, target_slot=1)),
    )
    dt = float(env.model.opt.timestep)
    attempt_steps = env.schedule.physics_steps(dt)
    steps = attempt_steps + int(round(env.config.after_attempt_settle_s / dt))
    return env, fns, steps, attempt_steps, overrides


def compile_row(fns, n, attempt_only=False):
    """The four functions AOT-compiled for ``n`` worlds -> (compiled, compile seconds);
    ``attempt_only``: only the attempt (the others None)."""
    reset_v, observe_v, plan_v, attempt_v = fns
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    s_shape = jax.eval_shape(reset_v, keys)
    img_shape = jax.eval_shape(observe_v, s_shape)
    g_shape = jax.eval_shape(plan_v, *img_shape)
    if attempt_only:
        c, t = compiled(attempt_v, s_shape, g_shape)
        return [None, None, None, c], {"attempt": t}
    out = [compiled(reset_v, keys), compiled(observe_v, s_shape), compiled(plan_v, *img_shape), compiled(attempt_v, s_shape, g_shape)]
    return [c for c, _ in out], dict(zip(("reset", "observe", "plan", "attempt"), (t for _, t in out)))


def outcomes(info, attempt_steps, steps, base_reasons=None):
    """A row's grasp outcomes: success rate; the share of the attempts' physics steps
    (``attempt_steps`` each) that ended with the solver at its iteration limit, and of those
    and the settles after them (``steps`` each) that dropped contacts or constraint rows past
    Warp's caps (MJX-Warp; None where not measured); and,
    for a row run on the base row's scenes and grasps, the share of attempts that ended for
    the same reason as there (how much the variant changes outcomes, not just cost)."""
    share = lambda counts, per_attempt: float(np.mean(counts) / per_attempt) if np.all(counts >= 0) else None
    out = dict(
        success_rate=float(np.mean(np.asarray(info.success))),
        solver_limit_step_share=share(np.asarray(info.solver_limit_steps), attempt_steps),
        overflow_step_share=share(np.asarray(info.overflow_steps), steps),
    )
    if base_reasons is not None:
        reasons = np.asarray(info.reason)
        out["same_reason_as_base"] = float(np.mean(reasons == base_reasons))
        # Where the variant's outcomes differ, from which reason to which: what a physics
        # change does, not only how much.
        changed = reasons != base_reasons
        pairs = zip(base_reasons[changed].tolist(), reasons[changed].tolist())
        changes = collections.Counter(f"{clutter.ENV_REASONS[b]} -> {clutter.ENV_REASONS[v]}" for b, v in pairs)
        out["reason_changes"] = dict(changes.most_common())
    return out


def time_attempt_row(env, programs, n, states, grasps, base_reasons, attempt_steps, steps):
    """An attempt-only row: the attempt program on another row's scenes (carried into this
    variant's Data layout and contact model by ``env.restate``, untimed) and grasps."""
    states = jax.block_until_ready(jax.jit(jax.vmap(env.restate))(states))
    t_att, (_, info) = timed(programs[3], states, grasps, repeats=1)
    return dict(worlds=n, attempts_per_s=n / t_att, **outcomes(info, attempt_steps, steps, base_reasons))


def time_row(env, programs, n, attempt_steps, steps, base_reasons=None):
    reset, observe, plan, attempt = programs
    keys = jax.random.split(jax.random.PRNGKey(0), n)  # the same scenes in every row
    t_reset, states = timed(reset, keys, repeats=1)
    t_obs, (depth, seg) = timed(observe, states)
    t_plan, grasps = timed(plan, depth, seg)
    t_att, (_, info) = timed(attempt, states, grasps, repeats=1)
    cycle = t_obs + t_plan + t_att
    return states, np.asarray(info.reason), dict(
        worlds=n,
        resets_per_s=n / t_reset,
        images_per_s=n / t_obs,
        plans_per_s=n / t_plan,
        attempts_per_s=n / t_att,
        cycles_per_s=n / cycle,
        share=dict(rays=t_obs / cycle, planning=t_plan / cycle, physics=t_att / cycle),
        **outcomes(info, attempt_steps, steps, base_reasons),
        valid_grasps=float(np.mean(np.asarray(grasps.valid))),
        placement_ok=float(np.mean(np.asarray(states.placement_ok))),
    )


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, nargs="+", default=[1024, 4096])
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--ray_chunks", type=int, default=16)
    p.add_argument("--out", default="", help="JSON file for every row")
    p.add_argument("--precision", default=numerics.PRECISION, help="matmul precision of geometry and physics (e.g. tensorfloat32)")
    p.add_argument("--object_set", default="exp2", help="exp1, exp2 or comma-separated names")
    p.add_argument("--physics", nargs="*", default=[], metavar="KEY=VALUE", help="scene.PhysicsOptions overrides, e.g. max_geom_pairs=24")
    p.add_argument(
        "--config", nargs="*", default=[], metavar="KEY=VALUE",
        help="other env config overrides, dotted, e.g. after_attempt_settle_s=0.1 schedule.hold_s=0.06",
    )
    p.add_argument(
        "--variant", nargs="+", action="append", default=[], metavar=("NAME", "KEY=VALUE"),
        help="a named row set with more dotted env overrides, e.g. --variant condim3 physics.pad_condim=3 "
        "(repeatable; the command line's own settings form the variant 'base', timed first)",
    )
    p.add_argument("--no_base", action="store_true", help="time only the --variant rows")
    p.add_argument(
        "--variants_attempt_only", action="store_true",
        help="compile and time only the attempt of each --variant, on the base row's settled scenes and grasps "
        "(for variants that change only the contact physics: half the programs to compile)",
    )
    a = p.parse_args()
    if a.variants_attempt_only and (a.no_base or not a.variant):
        raise SystemExit("--variants_attempt_only needs the base row and at least one --variant")
    numerics.PRECISION = a.precision  # read when the env's functions are traced
    variants = ([] if a.no_base else [("base", [])]) + [(v[0], v[1:]) for v in a.variant]
    built = {name: build(extra, a) for name, extra in variants}
    device = jax.devices()[0].device_kind

    # Compile every (variant, world count) at once (XLA compiles on the host's cores, outside
    # Python's lock), then time them one after another, each alone on the card.
    jobs = [(name, n) for name, _ in variants for n in a.worlds]
    t = time.perf_counter()
    with concurrent.futures.ThreadPoolExecutor(max_workers=len(jobs)) as pool:
        attempt_only = lambda name: a.variants_attempt_only and name != "base"
        futures = {job: pool.submit(compile_row, built[job[0]][1], job[1], attempt_only(job[0])) for job in jobs}
        programs = {job: f.result() for job, f in futures.items()}
    print(f"{len(jobs)} rows compiled in {time.perf_counter() - t:.0f} s", flush=True)

    rows, c_rates, base_inputs, base_reasons = [], {}, {}, {}
    for name, n in jobs:
        env, _, steps, attempt_steps, overrides = built[name]
        if attempt_only(name):
            states = base_inputs[n][0]
            row = time_attempt_row(env, programs[(name, n)][0], n, *base_inputs[n], base_reasons[n], attempt_steps, steps)
        else:
            # A full variant row draws the base row's scenes (the same keys) and settles them with its own physics.
            states, reasons, row = time_row(env, programs[(name, n)][0], n, attempt_steps, steps, base_reasons.get(n))
            if name == "base":
                base_reasons[n] = reasons
            if a.variants_attempt_only:  # the variants' attempts start from these scenes and grasps
                _, observe, plan, _ = programs[(name, n)][0]
                base_inputs[n] = (states, plan(*observe(states)))
        if name not in c_rates:  # the variant's own physics, same scene
            c_rates[name] = c_mujoco_steps_per_s(env, states)
            print(f"device: {device}; {name}: C MuJoCo {c_rates[name][0]:,.0f} steps/s on {c_rates[name][1]} cores", flush=True)
        c_rate, cores = c_rates[name]
        row.update(
            variant=name, overrides=overrides, steps_per_attempt=steps, compile_s=programs[(name, n)][1],
            c_mujoco_steps_per_s=c_rate, c_mujoco_attempts_per_s=c_rate / steps, peak_gb=peak_memory_gb(),
        )
        rows.append(row)
        print(json.dumps(row), flush=True)
        if a.out:
            with open(a.out, "w") as f:
                json.dump(dict(device=device, precision=a.precision, object_set=a.object_set, nv=int(env.model.nv),
                               cores=cores, rows=rows), f, indent=1)
    print(f"{a.width}x{a.height} images; C MuJoCo attempts/s = its steps/s / the row's physics steps per attempt")
    print("| variant | worlds | resets/s | images/s | idt plans/s | attempts/s | C MuJoCo attempts/s | MJX / C "
          "| cycle: rays / plan / physics | success | solver at limit | contacts or rows dropped | same reason as base |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|")
    share = lambda x: "-" if x is None else f"{100 * x:.2f}%"
    for r in rows:
        s = r.get("share")  # None: an attempt-only row
        cycle = "-" if s is None else f"{100 * s['rays']:.0f}% / {100 * s['planning']:.0f}% / {100 * s['physics']:.0f}%"
        rates = ("-", "-", "-") if s is None else tuple(f"{r[k]:,.0f}" for k in ("resets_per_s", "images_per_s", "plans_per_s"))
        print(
            f"| {r['variant']} | {r['worlds']} | {' | '.join(rates)} | {r['attempts_per_s']:,.0f} | {r['c_mujoco_attempts_per_s']:,.0f} | "
            f"{r['attempts_per_s'] / r['c_mujoco_attempts_per_s']:.2f}x | {cycle} | {r['success_rate']:.3f} | "
            f"{share(r['solver_limit_step_share'])} | {share(r.get('overflow_step_share'))} | {share(r.get('same_reason_as_base'))} |"
        )


if __name__ == "__main__":
    main()
