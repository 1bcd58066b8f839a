"""Planning latency (one 640x480 scene of 5 objects) and batched throughput (objects/s).

    python bench/bench_planner.py            # both tables, sizes for a GPU
    python bench/bench_planner.py --small    # CPU: latency + small batches

Scenes are drawn here: 5 objects (bars, a C, a banana arc, a disc) on a table at 0.6 m.
Latency: ``plan_scene`` jitted, median of 20 calls after a warm-up, at full resolution and
with ``downsample=2`` (planning on every 2nd pixel, grasps returned in 640x480 pixels). Throughput:
``plan_scene`` over N device-resident scenes, vmapped in chunks of 64 scenes
(``lax.map(batch_size=64)``) so memory stays bounded, median of 5 calls.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from idt_jax import planner
from idt_jax.synthetic import draw_scene

H, W = 480, 640


def median_time(fn, reps):
    jax.block_until_ready(fn())
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--small", action="store_true")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    depth, seg = draw_scene(rng)
    rows = []
    for down in (1, 2):
        for method in planner.METHODS:
            f = jax.jit(lambda d, s, m=method, f=down: planner.plan_scene(d, s, method=m, max_objects=5, downsample=f))
            d, s = jnp.asarray(depth), jnp.asarray(seg)
            t = median_time(lambda: f(d, s), 20)
            rows.append(("latency" if down == 1 else "latency, downsample=2", method, 1, t * 1e3, 5 / t))
            print(rows[-1], flush=True)
    sizes = [1, 8] if args.small else [1, 64, 1024]
    scenes = [draw_scene(rng) for _ in range(8)]
    for n in sizes:
        dd = jnp.asarray(np.stack([scenes[i % 8][0] for i in range(n)]))
        ss = jnp.asarray(np.stack([scenes[i % 8][1] for i in range(n)]))
        for method in planner.METHODS:
            one = lambda ds, m=method: planner.plan_scene(ds[0], ds[1], method=m, max_objects=5)
            # Scenes in vmapped chunks of 64: memory stays bounded at any batch size.
            f = jax.jit(lambda d, s, one=one: jax.lax.map(one, (d, s), batch_size=min(64, d.shape[0])))
            t = median_time(lambda: f(dd, ss), 5)
            rows.append(("batched", method, n, t * 1e3, 5 * n / t))
            print(rows[-1], flush=True)
    print(f"\n{jax.devices()[0].device_kind}, jax {jax.__version__}; 640x480, 5 objects per scene")
    print("| what | method | scenes | ms per call | objects/s |\n|---|---|---|---|---|")
    for what, method, n, ms, ops in rows:
        print(f"| {what} | {method} | {n} | {ms:.1f} | {ops:,.0f} |")


if __name__ == "__main__":
    main()
