"""Training of the dense grasp network (idt_jax/dense.py) on executed attempts.

The attempts (crops, grasps, outcomes; ``envs/grasp_data.py``) sit on the device as arrays;
``log_every`` steps run as one jitted ``lax.scan`` (on a CPU as one call per step), each
drawing its minibatch with ``fold_in(key, step)``, dequantising the uint8 crops and turning
and mirroring them at random (:func:`dense.augment`). Scenes are split, not attempts: the
held-out attempts come from scenes the network never saw (``heldout_fraction`` of them,
the last ones).
"""

from __future__ import annotations

import json
import math
import pathlib
import time

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
import optax
from flax import struct

from idt_jax import dense


def default_config() -> ml_collections.ConfigDict:
    c = ml_collections.ConfigDict()
    c.features = (32, 16, 8)
    c.kernels = (9, 5, 3)
    c.learning_rate = 1e-3
    c.batch_size = 256
    c.steps = 4000
    c.log_every = 200
    c.heldout_fraction = 0.1
    c.angle_weight = 1.0
    c.width_weight = 1.0
    c.stroke_m = 0.085
    c.seed = 0
    return c


def check_config(c) -> None:
    for f in ("batch_size", "steps", "log_every"):
        if not (isinstance(c[f], int) and c[f] >= 1):
            raise ValueError(f"config.train.{f}={c[f]!r}: must be an integer >= 1")
    if c.steps % c.log_every:
        raise ValueError(f"config.train.log_every={c.log_every}: must divide steps={c.steps}")
    if not (math.isfinite(c.learning_rate) and c.learning_rate > 0):
        raise ValueError(f"config.train.learning_rate={c.learning_rate!r}: must be a finite positive number")
    if not 0 < c.heldout_fraction < 1:
        raise ValueError(f"config.train.heldout_fraction={c.heldout_fraction!r}: must be in (0, 1)")


@struct.dataclass
class Attempts:
    """Training arrays on the device (N,)."""

    crops: jax.Array  # (N, S, S) uint8 mm
    labels: dense.AttemptLabels


def usable(arrays: dict) -> np.ndarray:
    """Attempts that teach something: commanded, physics finite."""
    return ~np.asarray(arrays["physics_error"], bool)


def split(arrays: dict, heldout_fraction: float) -> tuple[Attempts, Attempts]:
    """-> (train, held-out) by scene index; physics errors dropped."""
    keep = usable(arrays)
    scenes = np.asarray(arrays["scene"])
    cut = np.quantile(np.unique(scenes), 1.0 - heldout_fraction)
    parts = []
    for sel in (keep & (scenes < cut), keep & (scenes >= cut)):
        if not sel.any():
            raise ValueError(f"grasp data of {len(np.unique(scenes))} scenes is too small to hold out {heldout_fraction:.0%} of them")
        parts.append(Attempts(
            crops=jnp.asarray(arrays["crop"][sel]),
            labels=dense.AttemptLabels(
                success=jnp.asarray(arrays["success"][sel], jnp.float32),
                angle=jnp.asarray(arrays["angle"][sel], jnp.float32),
                width=jnp.asarray(arrays["width"][sel], jnp.float32),
            ),
        ))
    return parts[0], parts[1]


METRICS_BATCH = 4096  # held-out crops per network call: 1M attempts' held-out tenth at once
# would hold ~14 GB of first-layer activations


@jax.jit
def _centre_outputs_in_batches(model: dense.DenseModel, crops: jax.Array) -> jax.Array:
    """(N, S, S) uint8 crops -> (N, 4) centre outputs, METRICS_BATCH crops per network call."""
    return jax.lax.map(lambda crop: dense.apply_centre(model, dense.dequantise(crop[None]))[0], crops,
                       batch_size=METRICS_BATCH)


def metrics_of(model: dense.DenseModel, data: Attempts, c) -> dict:
    """Held-out loss, accuracy of the success prediction at 0.5, the base rate, and the
    success rate of the attempts the network ranks in its top decile."""
    out = _centre_outputs_in_batches(model, data.crops)
    loss = dense.loss_fn(out, data.labels, c.stroke_m, c.angle_weight, c.width_weight)
    p = jax.nn.sigmoid(out[:, 0])
    y = data.labels.success
    top = p >= jnp.quantile(p, 0.9)
    return dict(
        loss=float(loss),
        accuracy=float(jnp.mean((p > 0.5) == (y > 0.5))),
        base_rate=float(jnp.mean(y)),
        top_decile_success=float(jnp.sum(top * y) / jnp.maximum(jnp.sum(top), 1)),
    )


def default_loop() -> str:
    """The training loop that is faster on this backend (see :func:`make_train_chunk`)."""
    # XLA's CPU backend runs these convolutions ~8x slower inside a loop than in a program
    # of their own (a 64-crop step: 1.8 s in a scan, 0.22 s jitted alone, on 2 cores;
    # docs/benchmarks.md), so on a CPU each step is its own call, with the same keys.
    return "steps" if jax.default_backend() == "cpu" else "scan"


def make_train_chunk(c, loop: str | None = None, outputs=dense.apply_centre):
    """-> (optimiser, chunk): ``chunk(model, opt_state, t, key, data)`` runs ``c.log_every``
    steps -> (model, opt_state, t, losses (log_every,)). ``loop``: "scan" (one program),
    "steps" (one call per step) or None, :func:`default_loop`. ``outputs(model, crops)`` ->
    (N, 4) centre outputs the loss reads (bench/bench_dense_train.py passes the full maps'
    centre to time against)."""
    if loop not in (None, "scan", "steps"):
        raise ValueError(f"loop must be 'scan', 'steps' or None, got {loop!r}")
    tx = optax.adam(c.learning_rate)

    def step(carry, key_and_data):
        model, opt_state, t = carry
        key, data = key_and_data
        kb, ka = jax.random.split(jax.random.fold_in(key, t))
        idx = jax.random.randint(kb, (c.batch_size,), 0, data.crops.shape[0])
        crops, angles = dense.augment(dense.dequantise(data.crops[idx]), data.labels.angle[idx], ka)
        labels = dense.AttemptLabels(success=data.labels.success[idx], angle=angles, width=data.labels.width[idx])

        def loss_of(params):
            out = outputs(model.replace(params=params), crops)
            return dense.loss_fn(out, labels, c.stroke_m, c.angle_weight, c.width_weight)

        loss, grads = jax.value_and_grad(loss_of)(model.params)
        updates, opt_state = tx.update(grads, opt_state, model.params)
        return (model.replace(params=optax.apply_updates(model.params, updates)), opt_state, t + 1), loss

    @jax.jit
    def scanned(model, opt_state, t, key, data):
        (model, opt_state, t), losses = jax.lax.scan(
            lambda carry, _: step(carry, (key, data)), (model, opt_state, t), None, length=c.log_every
        )
        return model, opt_state, t, losses

    @jax.jit
    def one_step(model, opt_state, t, key, data):
        (model, opt_state, t), loss = step((model, opt_state, t), (key, data))
        return model, opt_state, t, loss

    def stepped(model, opt_state, t, key, data):
        losses = []
        for _ in range(c.log_every):
            model, opt_state, t, loss = one_step(model, opt_state, t, key, data)
            losses.append(loss)
        return model, opt_state, t, jnp.stack(losses)

    return tx, (stepped if (loop or default_loop()) == "steps" else scanned)


def train(c, arrays: dict, workdir, log=print, after_chunk=None) -> dict:
    """Trains on ``arrays`` (``envs.grasp_data`` records) -> summary with the model.

    Writes ``metrics.jsonl`` to ``workdir``; ``after_chunk(model, row)``, if given, is called
    after every ``log_every`` steps with that chunk's metrics row (``step``, ``loss``,
    ``wall_s``, ``heldout``)."""
    check_config(c)
    workdir = pathlib.Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    train_data, heldout = split(arrays, c.heldout_fraction)
    k_init, k_data = jax.random.split(jax.random.PRNGKey(c.seed))
    model = dense.init(k_init, tuple(c.features), tuple(c.kernels))
    tx, chunk = make_train_chunk(c)
    opt_state = tx.init(model.params)
    t = jnp.int32(0)
    rows = []
    t_start = time.perf_counter()
    with open(workdir / "metrics.jsonl", "w") as f:
        for _ in range(c.steps // c.log_every):
            model, opt_state, t, losses = chunk(model, opt_state, t, k_data, train_data)
            losses = np.asarray(losses)
            if not np.all(np.isfinite(losses)):
                raise FloatingPointError(f"loss became {losses[~np.isfinite(losses)][0]} by step {int(t)}; "
                                         f"lower config.train.learning_rate (now {c.learning_rate})")
            row = dict(step=int(t), loss=float(losses.mean()), wall_s=time.perf_counter() - t_start,
                       heldout=metrics_of(model, heldout, c))
            rows.append(row)
            f.write(json.dumps(row) + "\n")
            f.flush()
            h = row["heldout"]
            log(f"step {row['step']}: loss {row['loss']:.4f}, held-out loss {h['loss']:.4f}, "
                f"accuracy {h['accuracy']:.3f} (base rate {h['base_rate']:.3f}), top-decile success {h['top_decile_success']:.3f}")
            if after_chunk is not None:
                after_chunk(model, row)
    return dict(model=model, final=rows[-1], train_attempts=int(train_data.crops.shape[0]),
                heldout_attempts=int(heldout.crops.shape[0]), wall_s=time.perf_counter() - t_start)
