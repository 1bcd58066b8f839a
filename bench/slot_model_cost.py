"""What would a 5-slot model save? CPU, one world, ms per mjx.step of the same 5-object scene in

  A. the exp2 model (14 objects, the 9 not in the scene parked: nv 92),
  B. a model of only the scene's 5 objects (nv 38),
  C. a 5-slot template model: each slot carries every geom type any object needs (5 boxes,
     2 spheres, 3 capsules), the ones its object does not use parked 10 m above it (nv 38).

C is what an env with per-world object shapes (batched model fields) would simulate;
``--iterations 4`` adds A and C with 4 Newton iterations instead of 6.
Measured 2026-12-13 on the 2-core dev machine, twice, nothing else running: A 1.39, B 0.77,
C 0.90-0.92 ms (a first run beside the test suite gave C 1.87: time it on an idle machine);
a third run (session 6): A 1.405, B 0.774, C 0.930 ms, and with 4 Newton iterations A 1.403,
C 0.893: the solver stops at its tolerance in fewer than 4 iterations most steps, so fewer
iterations save little.

    python bench/slot_model_cost.py                    # CPU, one world
    python bench/slot_model_cost.py --worlds 4096      # GPU: steps/s of 4096 different scenes
"""

import argparse

import dataclasses
import time

import jax
from mujoco import mjx

import envs
from envs import objects

SCENE = ["brown_brick", "sprite_can", "spoon", "banana", "clamp"]
TEMPLATE = {"box": 5, "sphere": 2, "capsule": 3}
SPARE_SIZE = {"box": (0.01, 0.01, 0.01), "sphere": (0.01,), "capsule": (0.01, 0.01)}


def slotted(name):
    """``name``'s ObjectSpec padded to the slot template with spare geoms far above it."""
    spec = objects.OBJECTS[name]
    spare = []
    for kind, n in TEMPLATE.items():
        for _ in range(n - sum(g.kind == kind for g in spec.geoms)):
            spare.append(objects.Geom(kind, SPARE_SIZE[kind], (0.0, 0.0, 10.0 + 0.1 * len(spare))))
    footprint = tuple(map(tuple, spec.footprint_discs()))
    return dataclasses.replace(spec, name="slot_" + name, geoms=spec.geoms + tuple(spare), footprint=footprint)


def ms_per_step(object_set, scene, worlds=1, steps=200, iterations=6):
    """-> (nv, ngeom, ms per step of one world, steps/s of all worlds)."""
    physics = dict(iterations=iterations, ls_iterations=iterations)
    env = envs.make("ur5_clutter", object_set=object_set, num_objects=5, image_width=32, image_height=24, physics=physics)
    mask = env.object_mask(scene)
    # One world without vmap: XLA's CPU compiler takes many minutes over a vmapped MJX step.
    batch = jax.vmap if worlds > 1 else (lambda f: f)
    keys = jax.random.split(jax.random.PRNGKey(3), worlds)
    data = jax.jit(batch(lambda k: env.reset(k, mask).data))(keys if worlds > 1 else keys[0])

    @jax.jit
    def run(d):
        d = jax.lax.optimization_barrier(d)  # not a compile-time constant (see envs/README.md)
        step = batch(lambda dd: mjx.step(env.mx, dd))
        return jax.lax.fori_loop(0, steps, lambda _, dd: step(dd), d)

    jax.block_until_ready(run(data))
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        jax.block_until_ready(run(data))
        best = min(best, time.perf_counter() - t)
    return env.model.nv, env.model.ngeom, best / steps * 1e3, worlds * steps / best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--worlds", type=int, default=1)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--iterations", type=int, nargs="*", default=[], help="extra rows with these solver iterations")
    a = ap.parse_args()
    for name in SCENE:
        spec = slotted(name)
        objects.OBJECTS[spec.name] = spec
    slots = ["slot_" + n for n in SCENE]
    cases = [("A exp2 model", "exp2", SCENE), ("B the 5 objects only", SCENE, SCENE), ("C 5 template slots", slots, slots)]
    rows = []
    for label, object_set, scene_objects in cases:
        for it in [6] + [i for i in a.iterations if i != 6]:
            if it != 6 and label.startswith("B"):
                continue
            rows.append((f"{label}, {it} iterations", *ms_per_step(object_set, scene_objects, a.worlds, a.steps, it)))
            print(rows[-1], flush=True)
    print(f"{jax.devices()[0].device_kind}, {a.worlds} worlds, {a.steps} steps")
    print("| model | nv | ngeom | ms per batched step | steps/s (all worlds) |\n|---|---:|---:|---:|---:|")
    for r in rows:
        print("| %s | %d | %d | %.3f | %.0f |" % r)


if __name__ == "__main__":
    main()
