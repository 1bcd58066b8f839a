"""Why geometry and physics trace under ``idt_jax.numerics.full_precision``: TF32 vs float32.

On an NVIDIA Ampere/Hopper GPU, JAX's default float32 matmuls take TF32 inputs. This runs
the UR5's top-down IK (pre-grasp, grasp and lift poses, as an attempt does) over random
workspace poses with the matrix products at TF32 and at float32, and counts poses reported
unreachable (every one of them is reachable: 0 at float32 on a CPU). On a CPU both rows are
the same (no TF32 there).

    python experiments/check_precision.py
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from envs import grasp_execution as ge
from idt_jax import numerics


def unreachable_fraction(precision: str, n: int = 100_000, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-0.2, 0.2, n), rng.uniform(-0.15, 0.15, n)
    z, yaw = rng.uniform(0.0, 0.12, n), rng.uniform(-np.pi, np.pi, n)

    def reachable(x, y, z, yaw):
        return ge.waypoints_ik(x, y, z, yaw)[1]

    old = numerics.PRECISION
    numerics.PRECISION = precision  # read when the decorated functions are traced
    try:
        ok = jax.jit(jax.vmap(reachable))(*[jnp.asarray(a, jnp.float32) for a in (x, y, z, yaw)])
        return float(1.0 - np.mean(np.asarray(ok)))
    finally:
        numerics.PRECISION = old


def main():
    print(f"{jax.devices()[0].device_kind}: top-down IK of 100,000 reachable workspace poses")
    print("| matmul precision | reported unreachable |\n|---|---:|")
    for p in ("tensorfloat32", "highest"):
        print(f"| {p} | {100 * unreachable_fraction(p):.2f}% |")


if __name__ == "__main__":
    main()
