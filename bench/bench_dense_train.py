"""Training steps per second of the dense network (idt_jax/dense.py), the loss read from the
full output maps' centre pixel against `dense.apply_centre` (the same numbers, the last
transposed convolution on a window only), in one process, alternating.

    python bench/bench_dense_train.py [--batch 512] [--steps 200] [--repeats 5] [--loop scan|steps] [--out F.json]

Synthetic crops and labels (random heights and outcomes): the step's arithmetic does not
depend on the values. A step is `dense_training`'s own (its chunk, with the loss reading one or
the other): drawing a minibatch from the device-resident set, the augmentation, the loss
and its gradient, and Adam's update.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from idt_jax import dense, dense_training


def full_maps_centre(model, crops):
    """The loss's input as it was read before the centre window: the full maps' centre."""
    return dense.centre_outputs(dense.apply(model, crops))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--batch", type=int, default=512)
    p.add_argument("--steps", type=int, default=200, help="steps per timed call")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--attempts", type=int, default=65536, help="size of the synthetic set on the device")
    p.add_argument("--loop", choices=("scan", "steps"), default=None,
                   help="one lax.scan per timed call, or one call per step; default: dense_training's for this backend")
    p.add_argument("--out", default="")
    a = p.parse_args()
    a.loop = a.loop or dense_training.default_loop()
    rng = np.random.default_rng(0)
    data = dense_training.Attempts(
        crops=jnp.asarray(rng.integers(0, 120, (a.attempts, dense.CROP_PX, dense.CROP_PX), dtype=np.uint8)),
        labels=dense.AttemptLabels(
            success=jnp.asarray(rng.random(a.attempts) < 0.3, jnp.float32),
            angle=jnp.asarray(rng.uniform(-1.5, 1.5, a.attempts), jnp.float32),
            width=jnp.asarray(rng.uniform(0.03, 0.085, a.attempts), jnp.float32),
        ),
    )
    c = dense_training.default_config()
    c.batch_size, c.log_every = a.batch, a.steps
    model = dense.init(jax.random.PRNGKey(0))
    key, t = jax.random.PRNGKey(1), jnp.int32(0)
    variants = {}
    for name, outputs in (("full maps", full_maps_centre), ("centre window", dense.apply_centre)):
        tx, chunk = dense_training.make_train_chunk(c, a.loop, outputs)
        opt_state = tx.init(model.params)
        t0 = time.perf_counter()
        jax.block_until_ready(chunk(model, opt_state, t, key, data))
        variants[name] = dict(chunk=chunk, opt_state=opt_state, first_call_s=time.perf_counter() - t0, times=[])
    for _ in range(a.repeats):  # alternating: both see the same machine state
        for v in variants.values():
            t0 = time.perf_counter()
            jax.block_until_ready(v["chunk"](model, v["opt_state"], t, key, data))
            v["times"].append(time.perf_counter() - t0)
    device = jax.devices()[0].device_kind
    rows = {}
    print(f"dense training step, batch {a.batch}, {a.steps} steps per timed call ({a.loop}), median of {a.repeats}; {device}")
    print("| loss read from | steps/s | crops/s | first call s |")
    print("| --- | --- | --- | --- |")
    for name, v in variants.items():
        rate = a.steps / float(np.median(v["times"]))
        rows[name] = dict(steps_per_s=rate, crops_per_s=rate * a.batch, first_call_s=v["first_call_s"], times_s=v["times"])
        print(f"| {name} | {rate:,.1f} | {rate * a.batch:,.0f} | {v['first_call_s']:.1f} |")
    ratio = rows["centre window"]["steps_per_s"] / rows["full maps"]["steps_per_s"]
    print(f"centre window / full maps: {ratio:.2f}x")
    if a.out:
        with open(a.out, "w") as f:
            json.dump(dict(device=device, jax_version=jax.__version__, args=vars(a), rows=rows, ratio=ratio), f, indent=2)


if __name__ == "__main__":
    main()
