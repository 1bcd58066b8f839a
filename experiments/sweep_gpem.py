"""Trains GPEM variants with the paper's schedule and prints exhaustive accuracy per variant.

Used to choose the architecture and schedule of configs/paper.py where the paper is silent
(network widths, learning-rate schedule). Run on the GPU:
    python experiments/sweep_gpem.py
"""

import time

import jax

from idt_jax import training

VARIANTS = {
    "base (8,16)/(64,) constant": {},
    "(16,32)/(128,) constant": {"model.features": (16, 32), "model.dense": (128,)},
    "base cosine": {"lr_schedule": "cosine"},
    "(16,32)/(128,) cosine": {"model.features": (16, 32), "model.dense": (128,), "lr_schedule": "cosine"},
    "(16,32)/(256,128) cosine": {"model.features": (16, 32), "model.dense": (256, 128), "lr_schedule": "cosine"},
}


def main():
    rows = []
    for name, overrides in VARIANTS.items():
        c = training.default_config()
        c.workdir = "/tmp/sweep"
        c.checkpoint = False
        c.progress = False
        c.exhaustive_every_epoch = False
        for k, v in overrides.items():
            tgt = c
            *parents, leaf = k.split(".")
            for p in parents:
                tgt = tgt[p]
            tgt[leaf] = v
        t = time.perf_counter()
        r = training.train(c, log=lambda *a: None)
        rows.append((name, r["exhaustive_accuracy"], r["heldout_accuracy"], time.perf_counter() - t))
        print(rows[-1], flush=True)
    print(f"\nGPEM sweep, IAF17 scalar head, 60M samples, {jax.devices()[0].device_kind}, jax {jax.__version__}")
    print(f"| variant | exhaustive acc | held-out acc | wall s |\n|---|---|---|---|")
    for name, ex, held, wall in rows:
        print(f"| {name} | {ex:.4f} | {held:.4f} | {wall:.1f} |")


if __name__ == "__main__":
    main()
