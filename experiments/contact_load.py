"""How many contacts does the constraint solver really need, and what does a smaller budget buy?

MJX hands the solver a fixed number of contacts per condim group (``max_contact_points``,
default 48; all contacts here are condim 3, so 48 x 4 pyramidal rows per world in every
step), the most penetrating first. Contacts that do not penetrate (dist >= 0, zero margin)
carry no force, so a budget at least as large as the number of penetrating contacts in every
step leaves the physics unchanged; only the solver's work shrinks. This script runs the
first idt grasp of each of ``--scenes`` exp2 scenes (one world at a time, jitted), records
the penetrating contacts per control step, and reruns the same attempts from the same states
with ``--budget`` contacts: outcome agreement, final-state difference and time per attempt
(this machine, one run, interleaved).

    python experiments/contact_load.py --scenes 24 --budget 32
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np
from mujoco import mjx

import envs
from envs import contacts
from envs import grasp_execution as ge
from idt_jax import planner


def make_attempt(env):
    """-> jitted attempt(data, slot_object, grasp) -> (final mjx.Data, GraspInfo with trace):
    the grasp on slot 1, as bench_clutter.py times it (no settle after it)."""
    execute = ge.make_grasp_executor(env.mx, env.handles, env.schedule, record=True)

    def attempt(data, slot_object, grasp):
        return execute(data, env.grasp_command(grasp), 0, model=env.world_model(slot_object))

    return jax.jit(attempt)


def transplant(data: mjx.Data, mx: mjx.Model) -> mjx.Data:
    """The same physical state in a model with a different contact budget (contact arrays
    are sized by the budget; the executor recomputes them before its first step)."""
    fresh = mjx.make_data(mx)
    fields = ("qpos", "qvel", "act", "ctrl", "xfrc_applied", "qacc_warmstart", "time")
    return fresh.replace(**{f: getattr(data, f) for f in fields})


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=24)
    ap.add_argument("--budget", type=int, default=32, help="the smaller max_contact_points to compare")
    ap.add_argument("--object_set", default="exp2")
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--height", type=int, default=120)
    a = ap.parse_args()
    common = dict(object_set=a.object_set, image_width=a.width, image_height=a.height)
    env = envs.make("ur5_clutter", **common)
    small = envs.make("ur5_clutter", **common, physics=dict(max_contact_points=a.budget))
    default_budget = int(env.config.physics.max_contact_points)
    params = planner.default_params("idt")
    reset, observe = jax.jit(env.reset), jax.jit(env.observe)
    plan = jax.jit(lambda depth, seg: planner.plan_grasp(depth, seg == 1, method="idt", params=params, config=env.planner_config()))
    attempt_default, attempt_small = make_attempt(env), make_attempt(small)

    settled_load, attempt_load, rows = [], [], []
    t_default, t_small = [], []
    for k in range(a.scenes):
        state = reset(jax.random.PRNGKey(1000 + k))
        settled_load.append(int(contacts.penetrating_count(state.data)))
        grasp = plan(*observe(state))
        if not bool(grasp.valid):
            continue
        small_data = transplant(state.data, small.mx)
        if not rows:  # compile both outside the timing
            jax.block_until_ready(attempt_default(state.data, state.slot_object, grasp))
            jax.block_until_ready(attempt_small(small_data, state.slot_object, grasp))
        t = time.perf_counter()
        d_a, info_a = jax.block_until_ready(attempt_default(state.data, state.slot_object, grasp))
        t_default.append(time.perf_counter() - t)
        t = time.perf_counter()
        d_b, info_b = jax.block_until_ready(attempt_small(small_data, state.slot_object, grasp))
        t_small.append(time.perf_counter() - t)
        load = np.asarray(info_a.trace[3])
        attempt_load.append(load)
        rows.append(
            dict(
                scene=k,
                reason=ge.REASONS[int(info_a.reason)],
                same_outcome=int(info_a.reason) == int(info_b.reason),
                max_load=int(load.max()),
                qpos_diff_mm=1000 * float(np.max(np.abs(np.asarray(d_a.qpos) - np.asarray(d_b.qpos)))),
            )
        )
        print(rows[-1], flush=True)

    loads = np.concatenate(attempt_load)
    print(f"\n{a.object_set}: {a.scenes} scenes, {len(rows)} attempts ({loads.size} control steps)")
    print(f"penetrating contacts, settled scenes: max {max(settled_load)}, median {np.median(settled_load):.0f}")
    print(
        f"penetrating contacts per control step of an attempt: max {loads.max()}, 99th percentile "
        f"{np.percentile(loads, 99):.0f}, median {np.median(loads):.0f}; steps above {a.budget}: "
        f"{np.mean(loads > a.budget):.2%}"
    )
    same = np.mean([r["same_outcome"] for r in rows])
    diffs = np.array([r["qpos_diff_mm"] for r in rows])
    print(f"budget {a.budget} vs {default_budget}: same outcome in {same:.0%} of attempts; final qpos max diff: "
          f"median {np.median(diffs):.3f} mm, max {diffs.max():.3f} mm")
    ratio = np.median(np.array(t_default) / np.array(t_small))
    print(f"time per attempt (this machine, same process, interleaved): {default_budget} / {a.budget} = {ratio:.2f}x "
          f"(median {1000 * np.median(t_default):.0f} vs {1000 * np.median(t_small):.0f} ms)")


if __name__ == "__main__":
    main()
