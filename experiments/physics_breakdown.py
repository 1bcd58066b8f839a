"""Where an MJX physics step of the clutter env spends its time, stage by stage.

From settled exp2 scenes (``env.reset``), times growing prefixes of ``mjx.step``: kinematics
+ inertia (``smooth``: kinematics, com_pos, crb, factor_m), + the collision pipeline, +
constraint assembly, + velocity, actuation and smooth acceleration, + the constraint solver
(= ``mjx.forward``), + Euler integration (= ``mjx.step``); a stage's cost is the difference
of two prefixes. Each timed loop nudges qpos and qvel by 1e-7 per iteration: with an
unchanged input XLA hoists a stage out of the loop and times nothing. The stages are MJX
internals (``mujoco.mjx._src``, mujoco-mjx 3.17).

    python experiments/physics_breakdown.py                 # CPU: one world
    python experiments/physics_breakdown.py --worlds 8192   # GPU
"""

import argparse
import time

import jax
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import collision_driver, constraint, forward, smooth, solver

import envs


def _smooth(m, d):
    for f in (smooth.kinematics, smooth.com_pos, smooth.crb, smooth.factor_m):
        d = f(m, d)
    return d


def _dynamics(m, d):
    return forward.fwd_acceleration(m, forward.fwd_actuation(m, forward.fwd_velocity(m, d)))


def _transmission(m, d):
    return smooth.transmission(m, constraint.make_constraint(m, d))


STAGES = (
    ("kinematics + inertia", _smooth),
    ("collision", collision_driver.collision),
    ("constraint assembly", _transmission),
    ("velocity, actuation", _dynamics),
    ("solver", solver.solve),
    ("integration", forward.euler),
)


def prefix(k):
    """mjx.step's first k stages as one function (m, d) -> d."""

    def run(m, d):
        for _, stage in STAGES[:k]:
            d = stage(m, d)
        return d

    return run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--worlds", type=int, default=1)
    ap.add_argument("--steps", type=int, default=50)
    a = ap.parse_args()
    env = envs.make("ur5_clutter", object_set="exp2", image_width=32, image_height=24)
    batch = jax.vmap if a.worlds > 1 else (lambda f: f)  # XLA's CPU compiler is slow on vmapped MJX
    keys = jax.random.split(jax.random.PRNGKey(1), a.worlds)
    states = jax.jit(batch(env.reset))(keys if a.worlds > 1 else keys[0])
    slots = states.slot_object

    def model_of(slot_object):
        return env.world_model(slot_object)

    def compiled(fn):
        def run(s, d):
            d = jax.lax.optimization_barrier(d)  # not a compile-time constant

            def body(i, dd):
                nudge = 1e-7 * jax.numpy.sin(i.astype(dd.qpos.dtype))
                dd = dd.replace(qpos=dd.qpos + nudge, qvel=dd.qvel + nudge)
                return batch(lambda ss, x: fn(model_of(ss), x))(s, dd)

            return jax.lax.fori_loop(0, a.steps, body, d)

        return jax.jit(run).lower(slots, states.data).compile()

    def timed(run):
        jax.block_until_ready(run(slots, states.data))
        best = np.inf
        for _ in range(3):
            t = time.perf_counter()
            jax.block_until_ready(run(slots, states.data))
            best = min(best, time.perf_counter() - t)
        return best / a.steps * 1e3

    runs = [compiled(prefix(k)) for k in range(1, len(STAGES) + 1)] + [compiled(mjx.step)]
    *prefixes, step = [timed(run) for run in runs]
    rows = [(name, t - (prefixes[i - 1] if i else 0.0)) for i, ((name, _), t) in enumerate(zip(STAGES, prefixes))]
    print(f"{jax.devices()[0].device_kind}, {a.worlds} worlds, nv {env.model.nv}, ngeom {env.model.ngeom}, "
          f"{env.config.num_objects} object slots")
    print("| stage | ms per batched call | share |\n|---|---:|---:|")
    for name, t in rows:
        print(f"| {name} | {t:.3f} | {100 * t / prefixes[-1]:.0f}% |")
    print(f"| whole mjx.step | {step:.3f} | steps/s {a.worlds / step * 1e3:,.0f} |")


if __name__ == "__main__":
    main()
