"""Training steps per second of the dense network (idt_jax/dense.py), the loss read from the
full output maps' centre pixel against `dense.apply_centre` (the same numbers, the last
transposed convolution on a window only), in one process, alternating.

    python bench/bench_dense_train.py [--batch 512] [--steps 200] [--repeats 5] [--loop scan|steps] [--out F.json]

Synthetic crops and labels (random heights and outcomes): the step's arithmetic does not
depend on the values. A step is drawing a minibatch from the device-resident set, the
augmentation, the loss and its gradient, and Adam's update, as `dense_training` runs it.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from idt_jax import dense


def make_chunk(centre: bool, batch: int, steps: int, loop: str):
    tx = optax.adam(1e-3)

    def outputs(model, crops):
        return dense.apply_centre(model, crops) if centre else dense.centre_outputs(dense.apply(model, crops))

    def step(carry, t):
        model, opt_state, key, crops, labels = carry
        kb, ka = jax.random.split(jax.random.fold_in(key, t))
        idx = jax.random.randint(kb, (batch,), 0, crops.shape[0])
        x, angles = dense.augment(dense.dequantise(crops[idx]), labels.angle[idx], ka)
        y = dense.AttemptLabels(success=labels.success[idx], angle=angles, width=labels.width[idx])
        loss, grads = jax.value_and_grad(
            lambda p: dense.loss_fn(outputs(model.replace(params=p), x), y, 0.085))(model.params)
        updates, opt_state = tx.update(grads, opt_state, model.params)
        model = model.replace(params=optax.apply_updates(model.params, updates))
        return (model, opt_state, key, crops, labels), loss

    @jax.jit
    def scanned(model, opt_state, key, crops, labels):
        (model, opt_state, *_), losses = jax.lax.scan(step, (model, opt_state, key, crops, labels), jnp.arange(steps))
        return model, opt_state, losses

    one_step = jax.jit(step)

    def stepped(model, opt_state, key, crops, labels):  # dense_training's loop on a CPU
        carry, losses = (model, opt_state, key, crops, labels), []
        for t in range(steps):
            carry, loss = one_step(carry, t)
            losses.append(loss)
        return carry[0], carry[1], jnp.stack(losses)

    return tx, (stepped if loop == "steps" else scanned)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--batch", type=int, default=512)
    p.add_argument("--steps", type=int, default=200, help="steps per timed call (one lax.scan)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--attempts", type=int, default=65536, help="size of the synthetic set on the device")
    p.add_argument("--loop", choices=("scan", "steps"), default=None,
                   help="one lax.scan per timed call, or one call per step; default: dense_training's for this backend")
    p.add_argument("--out", default="")
    a = p.parse_args()
    a.loop = a.loop or ("steps" if jax.default_backend() == "cpu" else "scan")
    rng = np.random.default_rng(0)
    crops = jnp.asarray(rng.integers(0, 120, (a.attempts, dense.CROP_PX, dense.CROP_PX), dtype=np.uint8))
    labels = dense.AttemptLabels(
        success=jnp.asarray(rng.random(a.attempts) < 0.3, jnp.float32),
        angle=jnp.asarray(rng.uniform(-1.5, 1.5, a.attempts), jnp.float32),
        width=jnp.asarray(rng.uniform(0.03, 0.085, a.attempts), jnp.float32),
    )
    model = dense.init(jax.random.PRNGKey(0))
    key = jax.random.PRNGKey(1)
    variants = {}
    for name, centre in (("full maps", False), ("centre window", True)):
        tx, chunk = make_chunk(centre, a.batch, a.steps, a.loop)
        opt_state = tx.init(model.params)
        t0 = time.perf_counter()
        jax.block_until_ready(chunk(model, opt_state, key, crops, labels))
        variants[name] = dict(chunk=chunk, opt_state=opt_state, first_call_s=time.perf_counter() - t0, times=[])
    for _ in range(a.repeats):  # alternating: both see the same machine state
        for v in variants.values():
            t0 = time.perf_counter()
            jax.block_until_ready(v["chunk"](model, v["opt_state"], key, crops, labels))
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
