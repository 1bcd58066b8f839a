"""Does MJX-Warp's constraint-row cap change the ground-truth pad check? The check is a
``forward`` with the arm placed at the grasp pose, where pads that overlap an object make
many contacts at once and can pass a small cap ("nefc overflow"). It reads the contacts,
which stay in the pool when their rows are dropped, so its answer should not move. Resets
the same exp2 scenes, plans one idt grasp of slot 1 each, and runs the pad check at a small
cap and at the derived one (``warp_njmax = 0``); prints how often each printed the overflow
and the share of worlds whose answer (pads free, what a pad overlapped) agrees. Exits 1 if
any world differs. Runs on a CPU (Warp's CPU kernels; 512 worlds: ~3 minutes per cap).

    python experiments/check_pad_check_caps.py --worlds 512 --small_njmax 256
"""

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

PROGRAM = """
import sys
import jax, numpy as np
import envs
from idt_jax import planner
worlds, njmax, path = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
env = envs.make("ur5_clutter", object_set="exp2", image_width=96, image_height=72, ray_chunks=1,
                physics_impl="warp", warp_worlds=worlds, warp_njmax=njmax)
pcfg, params = env.planner_config(), planner.default_params("idt")
states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), worlds))
depth, seg = jax.jit(jax.vmap(env.observe))(states)
grasps = jax.jit(jax.vmap(lambda d, s: planner.plan_grasp(d, s == 1, method="idt", params=params, config=pcfg)))(depth, seg)
jax.block_until_ready(grasps)
print("CHECK", flush=True)  # overflow prints after this line are the pad check's
free, hit = jax.jit(jax.vmap(lambda s, g: env.pads_free(s, env.grasp_command(g))))(states, grasps)
np.save(path, np.stack([np.asarray(free).astype(np.int32), np.asarray(hit)]))
"""


def pad_check(worlds, njmax):
    """(answers (2, worlds) int32: pads free, what a pad overlapped; overflow prints)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "answers.npy")
        out = subprocess.run([sys.executable, "-c", PROGRAM, str(worlds), str(njmax), path], check=True,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        return np.load(path), out.stdout.split("CHECK")[-1].count("nefc overflow")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--worlds", type=int, default=512)
    ap.add_argument("--small_njmax", type=int, default=256)
    a = ap.parse_args()
    small, small_prints = pad_check(a.worlds, a.small_njmax)
    derived, derived_prints = pad_check(a.worlds, 0)
    same = np.all(small == derived, axis=0)
    print(f"njmax {a.small_njmax}: {small_prints} 'nefc overflow' prints; derived cap: {derived_prints}")
    print(f"pads free in {derived[0].mean():.1%} of worlds; answer the same at both caps in {same.mean():.1%} "
          f"({int((~same).sum())} of {a.worlds} differ)")
    raise SystemExit(0 if same.all() else 1)


if __name__ == "__main__":
    main()
