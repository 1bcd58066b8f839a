"""How far the planner's reading of an object's top moves under the D435 depth model, per estimator.

The planner measures a grasp's depth from the object's top, read as the shallowest valid
depth among the mask's samples (``proposals.member_top_depth``). The minimum of a few
hundred noisy readings lies above the true top, so under noise every grasp closes higher
than planned (docs/results.md, "Sensing"). This script draws Table 3's scenes (the
``configs/eval_paper.py`` env, seed 0, the evaluation's scene keys), casts each scene's
exact depth once, and compares estimators of each visible object's top with the exact
image's minimum over the same exact mask:

- ``min``: the shallowest reading (the planner's);
- ``q02``, ``q05``, ``q10``: that quantile of the mask's readings;
- ``med3_min``: the shallowest reading of a 3 x 3 median-filtered image (holes left out;
  the planner's ``top_reading="median3_min"``).

For each disparity error (the D435 model's other terms at their defaults) and for the exact
image itself (what an estimator costs a perfect camera: a quantile of a dome lies below its
apex), it prints the median error and its 10-90% range in millimetres (negative: towards
the camera, a grasp planned higher than the object's top says), over every object and noise
draw, then per object for the minimum and the best estimator.

    python experiments/top_depth_bias.py --scenes 6 --draws 4
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # configs/

from configs import eval_paper  # noqa: E402
from envs import evaluation, protocols  # noqa: E402
from idt_jax import proposals, tiles  # noqa: E402

ESTIMATORS = ("min", "q02", "q05", "q10", "med3_min")
LEVELS = (0.05, 0.08, 0.12)
MIN_PIXELS = 20  # the planner's smallest mask at 640 x 480 is 20 px; smaller objects are left out


def top_estimates(depth, mask):
    """(len(ESTIMATORS),) estimates of the top depth (metres) of the object under ``mask``."""
    ok = mask & tiles.valid_depth(depth)
    values = jnp.where(ok, depth, jnp.nan).ravel()
    filtered = proposals.median3(depth)  # the planner's "median3_min" filter
    return jnp.stack([
        jnp.nanmin(values),
        jnp.nanquantile(values, 0.02),
        jnp.nanquantile(values, 0.05),
        jnp.nanquantile(values, 0.10),
        jnp.nanmin(jnp.where(mask & jnp.isfinite(filtered), filtered, jnp.nan)),
    ])


def run(scenes: int, draws: int, seed: int = 0):
    config = eval_paper.get_config()
    config.env.depth_model.enabled = True
    env = evaluation.make_env(config)
    n_slots = int(env.config.num_objects)
    params = env.sensing_params()

    @jax.jit
    def scene(key, object_mask):
        state = env.reset(protocols.reset_key("paper", key), object_mask)
        depth, seg = env.observe(state)
        return depth, seg, state.slot_object

    slots = jnp.arange(1, n_slots + 1)
    per_slot = jax.jit(lambda depth, seg: jax.vmap(lambda s: top_estimates(depth, seg == s))(slots))

    @jax.jit
    def noisy_estimates(depth, seg, key, subpixel):
        noisy, _ = env.perceive(depth, seg, key, params.replace(subpixel=jnp.float32(subpixel)))
        return per_slot(noisy, seg)

    rows = []  # (object, level or "exact", estimator index, error m)
    for e, exp in enumerate(config.experiments):
        mask = np.asarray(env.object_mask(exp))
        for s, key in enumerate(evaluation.scene_keys(seed, e, 0, scenes)):
            depth, seg, slot_object = scene(key, mask)
            # Each slot's truth: the exact image's minimum over its exact mask, column 0.
            exact = np.asarray(per_slot(depth, seg))
            pixels = np.sum(np.asarray(seg)[None] == np.arange(1, n_slots + 1)[:, None, None], axis=(1, 2))
            seen = [i for i in range(n_slots) if pixels[i] >= MIN_PIXELS]
            for level in LEVELS:
                for k in range(draws):
                    draw_key = jax.random.fold_in(jax.random.fold_in(jnp.asarray(key), 1000 + k), int(level * 1000))
                    est = np.asarray(noisy_estimates(depth, seg, draw_key, level))
                    for i in seen:
                        name = env.object_names[int(slot_object[i])]
                        rows += [(name, level, j, float(est[i, j] - exact[i, 0])) for j in range(len(ESTIMATORS))]
            for i in seen:
                if np.isfinite(exact[i, 0]):
                    name = env.object_names[int(slot_object[i])]
                    rows += [(name, "exact", j, float(exact[i, j] - exact[i, 0])) for j in range(len(ESTIMATORS))]
    return rows


def summarise(rows):
    lines = ["| camera | " + " | ".join(ESTIMATORS) + " |", "|---|" + "---:|" * len(ESTIMATORS)]
    for level in ("exact",) + LEVELS:
        cells = []
        for j in range(len(ESTIMATORS)):
            err = 1000 * np.array([r[3] for r in rows if r[1] == level and r[2] == j])
            cells.append(f"{np.median(err):+.1f} [{np.percentile(err, 10):+.1f}, {np.percentile(err, 90):+.1f}]")
        label = "exact image" if level == "exact" else f"D435, {level} px"
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", "Per object, median mm (min / q05 / med3_min) on the exact image and at 0.08 px:", "",
              "| object | exact | 0.08 px | cases at 0.08 px |", "|---|---|---|---:|"]
    for name in sorted({r[0] for r in rows}):
        def med(level, j):
            err = [r[3] for r in rows if r[0] == name and r[1] == level and r[2] == j]
            return 1000 * float(np.median(err)) if err else float("nan"), len(err)
        picks = (0, ESTIMATORS.index("q05"), ESTIMATORS.index("med3_min"))
        exact = " / ".join(f"{med('exact', j)[0]:+.1f}" for j in picks)
        noisy = " / ".join(f"{med(0.08, j)[0]:+.1f}" for j in picks)
        lines.append(f"| {name} | {exact} | {noisy} | {med(0.08, 0)[1]} |")
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=6, help="scenes per experiment (the first of seed 0)")
    p.add_argument("--draws", type=int, default=4, help="noise draws per scene and level")
    p.add_argument("--json", help="also write the rows here")
    a = p.parse_args()
    rows = run(a.scenes, a.draws)
    print(summarise(rows))
    if a.json:
        with open(a.json, "w") as f:
            json.dump([dict(object=r[0], level=r[1], estimator=ESTIMATORS[r[2]], error_m=r[3]) for r in rows], f)


if __name__ == "__main__":
    main()
