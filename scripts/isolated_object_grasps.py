"""One object alone on the workbench, grasped by each method: is a method's failure on an
object its geometry, or the clutter around it?

    python scripts/isolated_object_grasps.py --object clamp --scenes 12 --methods idt pca

Each scene drops the object at a random position and yaw (the paper protocol with one
object); every method attempts the same scenes. Prints per method: success, failure
reasons, planner branch and the grasp width.
"""

from __future__ import annotations

import argparse
import collections

import jax
import numpy as np

import envs
from envs import clutter, protocols
from idt_jax import policies


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--object", default="clamp")
    p.add_argument("--scenes", type=int, default=12)
    p.add_argument("--methods", nargs="+", default=["idt", "maf", "pca"])
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--grasp_depth_offset_m", type=float, default=0.0, help="finger tips this much lower than planned")
    a = p.parse_args()
    env = envs.make(
        "ur5_clutter", object_set=[a.object], num_objects=1, image_width=a.width, image_height=a.height,
        grasp_depth_offset_m=a.grasp_depth_offset_m,
    )
    context = policies.PolicyContext(env.planner_config(), 1)
    chosen = tuple(policies.make(m, context) for m in a.methods)
    episode = jax.jit(lambda key, m: protocols.paper_episode(env, chosen, m, key))
    for m, name in enumerate(a.methods):
        reasons, outcomes = collections.Counter(), []
        for s in range(a.scenes):
            t = jax.tree_util.tree_map(lambda x: np.asarray(x)[0], episode(jax.random.PRNGKey(s), m).attempts)
            if not t.counted:
                reasons["not counted"] += 1
                continue
            reasons[clutter.ENV_REASONS[int(t.reason)]] += 1
            outcomes.append((bool(t.success), int(t.branch), float(t.width)))
        ok = [o[0] for o in outcomes]
        print(f"{a.object} {name}: {sum(ok)}/{len(ok)} succeeded; reasons {dict(reasons)}; "
              f"branches {dict(collections.Counter(o[1] for o in outcomes))}; "
              f"mean width {1000 * np.mean([o[2] for o in outcomes]):.0f} mm", flush=True)


if __name__ == "__main__":
    main()
