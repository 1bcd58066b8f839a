"""Depth + segmentation images per second of the clutter env's three ray casters on the same
settled scenes: ``camera_caster="mjx"`` (``mjx.ray``), ``"slots"`` and ``"culled"``
(``envs/raycast.py``).

    python bench/bench_raycast.py                        # GPU sizes: 1024 worlds, 320 x 240
    python bench/bench_raycast.py --worlds 8 --width 160 --height 120    # a CPU run

Scenes: ``--worlds`` five-object exp2 scenes, reset ``--reset_batch`` at a time
(``lax.map`` over vmapped batches; default all at once on a GPU, one after another on a CPU,
where a vmapped MJX reset compiles for minutes; on an H100, 1024 worlds reset one at a
time had printed nothing after 110 s), then every caster renders all of them in
one vmapped ``observe`` call, ``--ray_chunks`` passes each (8 by default: 1024 worlds x
76,800 rays against every seen geom in one pass would ask for ~57 GB). Each phase prints a
line as it ends, so a run stopped by a time limit still says how far it came. Timing: the
casters alternate, ``--reps`` times each, and the table gives medians and the median of the paired
ratios (a shared machine's load hits both alike). The images are compared too: the largest
depth difference, the pixels whose depth differs by more than 1 mm and the segmentation
pixels that differ; and the culled caster's tiles that overflowed its first pass and those
left as holes after its recast. Prints one table last;
``--out FILE`` also writes it as JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs import raycast


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=1024)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--ray_chunks", type=int, default=8)
    ap.add_argument("--reset_batch", type=int, default=0, help="worlds reset per vmapped batch (0: all on a GPU, 1 on a CPU)")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--out", default="")
    a = ap.parse_args()
    common = dict(object_set="exp2", num_objects=5, image_width=a.width, image_height=a.height, ray_chunks=a.ray_chunks)
    casters = {name: envs.make("ur5_clutter", camera_caster=name, **common) for name in ("mjx", "slots", "culled")}
    env = casters["mjx"]
    mask = env.object_mask("exp2")
    keys = jax.random.split(jax.random.PRNGKey(0), a.worlds)
    batch = a.reset_batch or (a.worlds if jax.default_backend() == "gpu" else 1)
    if a.worlds % batch:
        raise SystemExit(f"--reset_batch {batch} must divide --worlds {a.worlds}")

    def reset_all(keys):
        if batch == 1:  # no vmap at all: a vmapped reset compiles slowly on a CPU
            return jax.lax.map(lambda k: env.reset(k, mask), keys)
        # lax.map's own batch_size reshapes with -1, which fails on the Data's empty leaves.
        batched = jax.lax.map(jax.vmap(lambda k: env.reset(k, mask)), keys.reshape((-1, batch) + keys.shape[1:]))
        return jax.tree.map(lambda x: x.reshape((a.worlds,) + x.shape[2:]), batched)

    t = time.perf_counter()
    states = jax.block_until_ready(jax.jit(reset_all)(keys))
    reset_s = time.perf_counter() - t
    print(f"reset {a.worlds} scenes ({batch} per batch): {reset_s:.1f} s, compilation included", flush=True)

    observe, compile_s, images = {}, {}, {}
    for name, e in casters.items():
        f = jax.jit(jax.vmap(e.observe))
        t = time.perf_counter()
        observe[name] = f.lower(states).compile()
        compile_s[name] = time.perf_counter() - t
        images[name] = jax.block_until_ready(observe[name](states))
        print(f"{name}: compiled in {compile_s[name]:.1f} s", flush=True)

    times = {name: [] for name in casters}
    for _ in range(a.reps):
        for name in casters:
            t = time.perf_counter()
            jax.block_until_ready(observe[name](states))
            times[name].append(time.perf_counter() - t)
    # The culled caster's first-pass overflows (tiles recast) and the holes left after the
    # recast, per world, from the caster itself.
    c = casters["culled"]

    def left_as_holes(state, recast_tiles):
        model = c.world_model(state.slot_object)
        d = state.data
        return raycast.cast_culled(c._ray_candidates, model.geom_size, d.geom_xpos, d.geom_xmat, c.T_world_camera[:3, 3],
                                   c._rays, c._ray_tiles, raycast.CULL_K, a.ray_chunks, recast_tiles=recast_tiles)[2]

    overflowed = np.asarray(jax.jit(jax.vmap(lambda s: left_as_holes(s, 0)))(states))
    holes = np.asarray(jax.jit(jax.vmap(lambda s: left_as_holes(s, raycast.RECAST_TILES)))(states))
    ratios = {name: statistics.median([m / s for m, s in zip(times["mjx"], times[name])]) for name in ("slots", "culled")}
    depth_diff = {name: float(jnp.max(jnp.abs(images["mjx"][0] - images[name][0]))) for name in ("slots", "culled")}
    # Single pixels on a silhouette flip between object and table with float32 rounding;
    # a count says whether differences are such edges or whole regions.
    off_1mm = {name: int(jnp.sum(jnp.abs(images["mjx"][0] - images[name][0]) > 1e-3)) for name in ("slots", "culled")}
    seg_diff = {name: int(jnp.sum(images["mjx"][1] != images[name][1])) for name in ("slots", "culled")}
    result = {
        "device": jax.devices()[0].device_kind,
        "worlds": a.worlds, "width": a.width, "height": a.height, "ray_chunks": a.ray_chunks, "reps": a.reps,
        "reset_s": reset_s,
        "casters": {
            name: {"compile_s": compile_s[name], "median_s": statistics.median(times[name]),
                   "images_per_s": a.worlds / statistics.median(times[name])}
            for name in casters
        },
        "speedup_over_mjx_paired_median": ratios,
        "max_depth_difference_m": depth_diff,
        "depth_pixels_off_by_over_1mm": off_1mm,
        "segmentation_pixels_differing": seg_diff,
        "culled_overflowed_tiles_per_world": overflowed.tolist(),
        "culled_holes_per_world": holes.tolist(),
        "culled_k": {str(k): v for k, v in raycast.CULL_K.items()},
        "culled_recast_tiles": raycast.RECAST_TILES,
        "camera_tile": int(c.config.camera_tile),
        "pixels": a.worlds * a.width * a.height,
    }
    if a.out:
        with open(a.out, "w") as f:
            json.dump(result, f, indent=1)
    print(f"{a.worlds} worlds, {a.width} x {a.height}, {a.ray_chunks} ray chunk(s), {result['device']}")
    print("| caster | compile s | median s per call | images/s |")
    print("|---|---|---|---|")
    for name, r in result["casters"].items():
        print(f"| {name} | {r['compile_s']:.1f} | {r['median_s']:.4f} | {r['images_per_s']:.1f} |")
    for name in ("slots", "culled"):
        print(f"{name} / mjx speed (median of {a.reps} paired ratios): {ratios[name]:.2f}x; largest depth difference "
              f"{1000 * depth_diff[name]:.4f} mm, {off_1mm[name]} pixels off by > 1 mm; segmentation pixels differing: "
              f"{seg_diff[name]} of {result['pixels']}")
    print(f"culled: first-pass overflowed tiles (recast) per world: max {overflowed.max()}, total {overflowed.sum()}; "
          f"left as holes after recasting up to {raycast.RECAST_TILES}: max {holes.max()}, total {holes.sum()}")


if __name__ == "__main__":
    main()
