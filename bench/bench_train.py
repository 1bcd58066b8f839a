"""Generator and training-step throughput, with NumPy and PyTorch references in the same run.

    python bench/bench_train.py            # GPU machine: full sizes
    python bench/bench_train.py --small    # CPU smoke run

Measures, per batch size:
* JAX generator (``datagen.generate``, jitted, device-resident output): tiles/s;
* a straightforward vectorised NumPy generator of the same distribution (CPU): tiles/s;
* JAX train step (fresh batch drawn on the device + GPEM forward/backward + RMSprop), the
  production ``training.make_train_chunk``: samples/s;
* the same train step at the paper's batch (1000) with the batches of ``steps_per_draw``
  steps drawn by one generator call before those steps run (``--draws``; 1 is the default
  config: one draw per step); the data are the same at every value;
* a plain PyTorch training loop of the same network and optimiser on the same device, fed a
  batch pre-generated once on the device (no data generation charged to it): samples/s.
Timing: warm-up call first (compilation excluded), then the median of several timed calls,
each closed by a device sync. Prints one Markdown table last.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import numpy as np

from idt_jax import datagen, tiles, training


def median_time(fn, reps):
    fn()  # warm-up
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def numpy_generate(rng, n, layout=tiles.IAF17, cfg=datagen.GeneratorConfig()):
    """The generator written plainly in NumPy (reference for speed, same distribution)."""
    patterns, labels = datagen.exhaustive_patterns(layout)
    counts = np.bincount(labels, minlength=layout.n_pairs)
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
    cls = rng.integers(0, layout.n_pairs, n)
    pat = patterns[offsets[cls] + (rng.random(n) * counts[cls]).astype(int)]
    obstacle = (pat[:, None] >> np.arange(layout.n_ring)) & 1
    bg = rng.uniform(*cfg.background_m, (n, 1))
    gap = rng.uniform(*cfg.obstacle_gap_m, (n, layout.n_ring))
    height = rng.uniform(*cfg.object_height_m, n)
    depth = np.zeros((n, layout.n_areas), np.float32)
    jitter = rng.uniform(0, cfg.free_jitter_m, (n, layout.n_ring))
    depth[:, layout.ring_area] = bg - np.where(obstacle, gap, jitter)
    depth[:, layout.object_area] = bg[:, 0] - height
    ref = depth[:, layout.ring_area].max(1, keepdims=True)
    values = (depth - ref) / tiles.DEPTH_SCALE_M
    return values[:, layout.pixel_area].astype(np.float32), cls


def jax_generator_rate(n, reps):
    gen = jax.jit(lambda k: datagen.generate(k, n, tiles.IAF17))
    keys = iter(jax.random.split(jax.random.PRNGKey(0), reps + 1))
    return n / median_time(lambda: jax.block_until_ready(gen(next(keys))), reps)


def jax_train_rate(batch, steps, reps, steps_per_draw=1):
    c = training.default_config()
    c.batch_size, c.log_every, c.steps_per_epoch = batch, steps, steps
    c.steps_per_draw = steps_per_draw
    chunk = training.make_train_chunk(c)
    state = [training.init_state(c, jax.random.PRNGKey(0))]
    key = jax.random.PRNGKey(1)

    def run():
        state[0], m = chunk(state[0], key)
        jax.block_until_ready(m["loss"])

    return batch * steps / median_time(run, reps)


def torch_train_rate(batch, steps, reps):
    import torch
    import torch.nn as tnn

    dev = "cuda" if torch.cuda.is_available() else "cpu"
    c = training.default_config()
    f1, f2 = c.model.features
    side = tiles.IAF17.tile_px // c.model.input_pool // 4
    layers = [tnn.AvgPool2d(c.model.input_pool)]
    for c_in, c_out in zip((1, f1), (f1, f2)):
        layers += [tnn.Conv2d(c_in, c_out, 3, padding=1), tnn.ReLU(), tnn.MaxPool2d(2)]
    layers.append(tnn.Flatten())
    width = f2 * side * side
    for w in c.model.dense:
        layers += [tnn.Linear(width, w), tnn.ReLU()]
        width = w
    net = tnn.Sequential(*layers, tnn.Linear(width, 1)).to(dev)
    # Same optimiser without the schedule (constant rate: a cheaper step for the reference).
    opt = torch.optim.RMSprop(net.parameters(), lr=c.learning_rate, alpha=0.9, eps=1e-7)
    x_np, y_np = numpy_generate(np.random.default_rng(0), batch)
    x = torch.tensor(x_np, device=dev).unsqueeze(1)
    y = torch.tensor(datagen.class_angles_rad(tiles.IAF17)[y_np] / (np.pi / 2), device=dev)
    loss_fn = tnn.MSELoss()

    def run():
        for _ in range(steps):
            opt.zero_grad()
            loss = loss_fn(net(x)[:, 0], y)
            loss.backward()
            opt.step()
        if dev == "cuda":
            torch.cuda.synchronize()

    return batch * steps / median_time(run, reps), dev


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--small", action="store_true", help="CPU-sized smoke run")
    ap.add_argument("--draws", type=int, nargs="*", default=None,
                    help="steps_per_draw values timed at batch 1000 against 1 (each must divide the chunk's 200 steps; 20 with --small)")
    args = ap.parse_args()
    gen_sizes = [1_000, 10_000] if args.small else [10_000, 100_000, 1_000_000]
    train_sizes = [256, 1000] if args.small else [256, 1000, 4096, 16384]
    steps, reps = (20, 3) if args.small else (200, 5)
    draws = args.draws if args.draws is not None else ([5, 20] if args.small else [10, 50, 200])

    rows = []
    rng = np.random.default_rng(0)
    for n in gen_sizes:
        j = jax_generator_rate(n, reps)
        npy = min(n, 100_000)
        r = npy / median_time(lambda: numpy_generate(rng, npy), 3)
        rows.append(("generator", n, j, r, "NumPy (CPU)"))
        print(rows[-1], flush=True)
    for b in train_sizes:
        j = jax_train_rate(b, steps, reps)
        try:
            t, dev = torch_train_rate(b, steps, reps)
            ref = f"PyTorch ({dev})"
        except ImportError:
            t, ref = float("nan"), "PyTorch (not installed)"
        rows.append(("train step", b, j, t, ref))
        print(rows[-1], flush=True)
    # Batches drawn for several steps at once, against one draw per step in the same run.
    one_per_step = jax_train_rate(1000, steps, reps, steps_per_draw=1)
    for d in draws:
        j = one_per_step if d == 1 else jax_train_rate(1000, steps, reps, steps_per_draw=d)
        rows.append((f"train step, steps_per_draw={d}", 1000, j, one_per_step, "steps_per_draw=1"))
        print(rows[-1], flush=True)

    print(f"\n{jax.devices()[0].device_kind}, jax {jax.__version__}")
    print("| what | batch | JAX per s | reference per s | reference | JAX / reference |")
    print("|---|---|---|---|---|---|")
    for what, n, j, r, ref in rows:
        print(f"| {what} | {n:,} | {j:,.0f} | {r:,.0f} | {ref} | {j / r:.1f}x |")


if __name__ == "__main__":
    main()
