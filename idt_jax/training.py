"""GPEM training with the data generator fused into the step (purejaxrl style).

Each step trains on a fresh batch drawn on the device (``datagen.generate``; the batches
of ``steps_per_draw`` steps in one call), runs the GPEM, computes the head's loss and
applies the optimiser. ``log_every`` steps run as one jitted ``lax.scan``; the host sees
the device only between such chunks (for logging, the NaN check and the per-epoch
checkpoint). The batch of step ``t`` is drawn with ``fold_in(data_key, t)``, so a resumed
run sees exactly the data an uninterrupted one would and ends with the same parameters.

Config fields (ml_collections ConfigDict, see ``configs/paper.py``) are checked by
:func:`validate_config`, which names the offending field.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import pathlib
import shutil
import time

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
import optax
from flax import struct

from idt_jax import datagen, gpem
from idt_jax import tiles as tiles_lib

OPTIMIZERS = ("rmsprop", "adam", "sgd")
LR_SCHEDULES = ("constant", "cosine")


@struct.dataclass
class TrainState:
    model: gpem.GPEM
    opt_state: optax.OptState
    step: jax.Array  # () int32, steps taken


def default_config() -> ml_collections.ConfigDict:
    """The paper's settings (Table 2) on IAF17; ``configs/*.py`` start from this."""
    c = ml_collections.ConfigDict()
    c.layout = "iaf17"
    c.model = ml_collections.ConfigDict(dict(head="scalar", features=(16, 32), kernel=3, dense=(256, 128), input_pool=5))
    c.optimizer = "rmsprop"
    c.learning_rate = 0.01
    # The paper gives neither the layer widths nor a schedule. Measured on the GPU with the
    # paper's 60M samples (experiments/sweep_gpem.py, docs/benchmarks.md): the scalar head reaches 0.64-0.80
    # exhaustive accuracy with a constant rate or narrower layers, 1.000 with these.
    c.lr_schedule = "cosine"
    c.epochs = 30
    c.steps_per_epoch = 2000
    c.batch_size = 1000
    c.log_every = 500
    # The generator draws the batches of this many steps in one call, outside the steps'
    # sequential loop (it must divide log_every). The data are the same at any value (each
    # batch still comes from fold_in(data_key, step)); a larger value trades device memory
    # (steps_per_draw x batch_size x 10 KB of IAF17 tiles) for fewer, larger generator calls.
    c.steps_per_draw = 1
    # Draws (of steps_per_draw steps each) written out in each iteration of the compiled
    # loop over them (``lax.scan(unroll=...)``): the same arithmetic in fewer iterations,
    # each of which costs a loop-condition check on a GPU. Measured on an H100 at 10: 4%
    # faster training for 22 s more compilation (docs/benchmarks.md), so 1.
    c.scan_unroll = 1
    c.seed = 0
    c.workdir = "workdirs/paper"
    c.resume = False
    # resume=True refuses a config that differs from the checkpoint's in a field that alters
    # the result (RESULT_FIELDS); True continues anyway (the run is then no longer the one
    # an uninterrupted run with either config would give).
    c.resume_despite_changes = False
    c.checkpoint = True
    c.heldout_samples = 10000
    c.exhaustive_every_epoch = True
    c.progress = True
    # Every field of datagen.GeneratorConfig, at its defaults (the paper's tiles:
    # reference "table"; "tip" for a tip-referenced GPEM, datagen's docstring).
    c.generator = ml_collections.ConfigDict(dataclasses.asdict(datagen.GeneratorConfig()))
    return c


# Fields whose change alters the trained parameters of a resumed run (``epochs`` only with
# the cosine schedule, which spans all steps; a constant rate may be trained for longer).
RESULT_FIELDS = ("layout", "model", "optimizer", "learning_rate", "lr_schedule", "steps_per_epoch", "batch_size",
                 "log_every", "seed", "generator")


def result_changes(saved: dict, c: ml_collections.ConfigDict) -> list[str]:
    """Fields of ``c`` that differ from a saved run's config (a dict) in ways that alter the
    result, as ``"name: saved -> now"`` strings."""
    now = json.loads(c.to_json())
    fields = list(RESULT_FIELDS) + (["epochs"] if now.get("lr_schedule") == "cosine" else [])
    return [f"{f}: {saved.get(f)!r} -> {now.get(f)!r}" for f in fields if saved.get(f) != now.get(f)]


def _drop_metrics_after(path: pathlib.Path, step: int) -> None:
    """Keeps the metrics rows up to ``step``: a run killed mid-epoch wrote rows past its last
    checkpoint, which the resumed run writes again."""
    if not path.exists():
        return
    rows = [line for line in path.read_text().splitlines() if line.strip()]
    kept = [line for line in rows if json.loads(line).get("step", 0) <= step]
    path.write_text("".join(line + "\n" for line in kept))


def validate_config(c: ml_collections.ConfigDict) -> None:
    """Raises ValueError naming the field for impossible or unknown settings."""
    known = set(default_config().keys())
    unknown = set(c.keys()) - known
    if unknown:
        raise ValueError(f"unknown config field(s): {sorted(unknown)}; known: {sorted(known)}")

    def need(cond, field, msg):
        if not cond:
            raise ValueError(f"config.{field}={c_get(field)!r}: {msg}")

    def c_get(field):
        v = c
        for part in field.split("."):
            v = v[part]
        return v

    need(c.layout in tiles_lib.LAYOUTS, "layout", f"must be one of {sorted(tiles_lib.LAYOUTS)}")
    need(c.model.head in gpem.HEADS, "model.head", f"must be one of {gpem.HEADS}")
    need(
        len(c.model.features) >= 1 and all(int(f) >= 1 for f in c.model.features),
        "model.features",
        "must be positive channel counts",
    )
    need(int(c.model.kernel) >= 1, "model.kernel", "must be >= 1")
    need(all(int(w) >= 1 for w in c.model.dense), "model.dense", "must be positive widths")
    need(c.optimizer in OPTIMIZERS, "optimizer", f"must be one of {OPTIMIZERS}")
    need(
        isinstance(c.learning_rate, (int, float)) and math.isfinite(c.learning_rate) and c.learning_rate > 0,
        "learning_rate",
        "must be a finite positive number",
    )
    need(c.lr_schedule in LR_SCHEDULES, "lr_schedule", f"must be one of {LR_SCHEDULES}")
    for f in ("epochs", "steps_per_epoch", "batch_size", "log_every"):
        need(isinstance(c[f], int) and c[f] >= 1, f, "must be an integer >= 1")
    need(c.steps_per_epoch % c.log_every == 0, "log_every", f"must divide steps_per_epoch={c.steps_per_epoch}")
    need(
        isinstance(c.steps_per_draw, int) and c.steps_per_draw >= 1 and c.log_every % c.steps_per_draw == 0,
        "steps_per_draw",
        f"must be an integer >= 1 dividing log_every={c.log_every}",
    )
    need(isinstance(c.scan_unroll, int) and c.scan_unroll >= 1, "scan_unroll", "must be an integer >= 1")
    need(isinstance(c.heldout_samples, int) and c.heldout_samples >= 1, "heldout_samples", "must be >= 1")
    extra_gen = set(c.generator.keys()) - set(default_config().generator.keys())
    if extra_gen:
        raise ValueError(f"unknown config field(s): {sorted('generator.' + k for k in extra_gen)}")
    try:
        generator_config(c)
    except (ValueError, TypeError) as e:
        raise ValueError(f"config.generator: {e}") from e
    layout = tiles_lib.get_layout(c.layout)
    need(
        isinstance(c.model.input_pool, int) and c.model.input_pool >= 1 and layout.cell_px % c.model.input_pool == 0,
        "model.input_pool",
        f"must be a positive divisor of the {c.layout} cell size {layout.cell_px}",
    )
    fc_in = layout.tile_px // c.model.input_pool // 2 ** len(c.model.features)
    need(fc_in >= 1, "model.features", f"{len(c.model.features)} pooling layers shrink the tile to nothing")


def generator_config(c) -> datagen.GeneratorConfig:
    """``config.generator`` as a :class:`datagen.GeneratorConfig`, each field cast to its
    default's type (ranges to tuples of floats: a config read back from JSON holds lists);
    a field a recorded config predates takes its default."""
    def cast(default, value):
        if isinstance(default, tuple):
            return tuple(float(x) for x in value)
        return type(default)(value)

    defaults = datagen.GeneratorConfig()
    return datagen.GeneratorConfig(
        **{f.name: cast(getattr(defaults, f.name), c.generator.get(f.name, getattr(defaults, f.name)))
           for f in dataclasses.fields(defaults)}
    )


def make_optimizer(c) -> optax.GradientTransformation:
    """The configured optimiser; ``cosine`` decays the rate to 0 over the whole run."""
    lr = c.learning_rate
    if c.lr_schedule == "cosine":
        lr = optax.cosine_decay_schedule(c.learning_rate, c.epochs * c.steps_per_epoch)
    if c.optimizer == "rmsprop":
        # Keras' RMSprop (the paper's framework): rho 0.9, eps 1e-7.
        return optax.rmsprop(lr, decay=0.9, eps=1e-7)
    if c.optimizer == "adam":
        return optax.adam(lr)
    return optax.sgd(lr, momentum=0.9)


def init_state(c, key) -> TrainState:
    layout = tiles_lib.get_layout(c.layout)
    m = c.model
    tx = make_optimizer(c)

    def fresh(key):
        model = gpem.init(key, layout, m.head, tuple(m.features), int(m.kernel), tuple(m.dense), int(m.input_pool))
        return TrainState(model=model, opt_state=tx.init(model.params), step=jnp.int32(0))

    return jax.jit(fresh)(key)  # one program: the optimiser's init op by op was a dozen more


def draw_batches(data_key, first_step, n_steps: int, batch: int, layout, config: datagen.GeneratorConfig):
    """The training batches of steps ``first_step .. first_step + n_steps - 1`` in one
    vmapped generator call: tiles (n_steps, batch, S, S), labels (n_steps, batch). Step
    ``t``'s batch is ``datagen.generate(fold_in(data_key, t), batch)``, bit for bit."""
    keys = jax.vmap(jax.random.fold_in, (None, 0))(data_key, first_step + jnp.arange(n_steps))
    return jax.vmap(lambda k: datagen.generate(k, batch, layout, config))(keys)


def make_train_chunk(c):
    """A jitted ``(state, data_key) -> (state, metrics)`` running ``c.log_every`` steps.

    ``metrics`` holds per-step ``loss`` and ``accuracy`` (on the step's own batch), (n,).
    The batches of ``c.steps_per_draw`` consecutive steps are drawn by one vmapped generator
    call before those steps run; the data do not depend on it.
    """
    layout = tiles_lib.get_layout(c.layout)
    tx = make_optimizer(c)
    gen_cfg = generator_config(c)
    batch, n_steps, head, per_draw = c.batch_size, c.log_every, c.model.head, c.steps_per_draw

    def learn(state: TrainState, data):
        tiles, labels = data

        def loss_of(params):
            out = gpem.apply(state.model.replace(params=params), tiles)
            return gpem.loss_fn(head, layout, out, labels), out

        (loss, out), grads = jax.value_and_grad(loss_of, has_aux=True)(state.model.params)
        updates, opt_state = tx.update(grads, state.opt_state, state.model.params)
        params = optax.apply_updates(state.model.params, updates)
        acc = jnp.mean(gpem.decode(head, layout, out) == labels)
        new = TrainState(model=state.model.replace(params=params), opt_state=opt_state, step=state.step + 1)
        return new, {"loss": loss, "accuracy": acc}

    def steps_of_one_draw(state: TrainState, data_key):
        return jax.lax.scan(learn, state, draw_batches(data_key, state.step, per_draw, batch, layout, gen_cfg))

    @jax.jit
    def chunk(state, data_key):
        state, metrics = jax.lax.scan(lambda s, _: steps_of_one_draw(s, data_key), state, None,
                                      length=n_steps // per_draw, unroll=c.scan_unroll)
        return state, jax.tree.map(lambda m: m.reshape(n_steps), metrics)

    return chunk


@functools.partial(jax.jit, static_argnames=("n", "config"))
def heldout_accuracy(model: gpem.GPEM, key, n: int, config: datagen.GeneratorConfig) -> jax.Array:
    tiles, labels = datagen.generate(key, n, model.layout, config)
    return jnp.mean(gpem.predict_class(model, tiles) == labels)


# ---------------------------------------------------------------------------------------
# Checkpoints of the training state (orbax), one per epoch


def _checkpoint_manager(workdir: pathlib.Path):
    import orbax.checkpoint as ocp  # imported here: only training with checkpoints needs it

    return ocp, ocp.CheckpointManager(
        (workdir / "checkpoints").absolute(), options=ocp.CheckpointManagerOptions(max_to_keep=2, create=True)
    )


class _EpochCheckpoints:
    """One orbax manager for a whole run, saving in the background: ``save`` returns once
    the state is on the host and the files are written while the next epoch trains (on an
    H100 the paper's 30 synchronous saves, each with its own manager, took 4.6 s of a 28 s
    run). orbax writes a step into a temporary folder and renames it when complete, so a
    run killed mid-save keeps the previous epoch. ``close`` waits for the last save."""

    def __init__(self, workdir):
        self._ocp, self._mgr = _checkpoint_manager(workdir)

    def save(self, epoch, state):
        self._mgr.save(epoch, args=self._ocp.args.StandardSave(jax.device_get(state)))

    def close(self):
        self._mgr.wait_until_finished()
        self._mgr.close()


def _restore_latest(workdir, template: TrainState):
    ocp, mgr = _checkpoint_manager(workdir)
    try:
        epoch = mgr.latest_step()
        if epoch is None:
            return None, template
        try:
            state = mgr.restore(epoch, args=ocp.args.StandardRestore(jax.device_get(template)))
        except Exception as e:
            raise gpem.CheckpointError(
                f"cannot restore training checkpoint {workdir / 'checkpoints' / str(epoch)}: {e!r}"
            ) from e
        return epoch, jax.tree.map(jnp.asarray, state)
    finally:
        mgr.close()


# ---------------------------------------------------------------------------------------
# The loop


def train(c: ml_collections.ConfigDict, log=print, on_epoch_end=None) -> dict:
    """Trains a GPEM as configured; returns a summary with the final model and accuracies.

    ``on_epoch_end(epoch, state)`` (optional) is called after each epoch's checkpoint has
    been started (it is complete on disk once ``train`` returns or raises).

    Writes to ``c.workdir``: ``metrics.jsonl`` (one row per chunk and per epoch),
    ``checkpoints/<epoch>`` (orbax, when ``c.checkpoint``) and ``model.msgpack/json``
    (the final model, loadable with :func:`idt_jax.gpem.load_model`).
    """
    t_entry = time.perf_counter()
    validate_config(c)
    workdir = pathlib.Path(c.workdir)
    layout = tiles_lib.get_layout(c.layout)
    gen_cfg = generator_config(c)
    init_key, data_key, eval_key = jax.random.split(jax.random.PRNGKey(c.seed), 3)
    state = init_state(c, init_key)
    start_epoch = 0
    config_file = workdir / "config.json"
    if c.resume:
        if not c.checkpoint:
            raise ValueError("config.resume=True needs config.checkpoint=True")
        if config_file.exists():
            changed = result_changes(json.loads(config_file.read_text()), c)
            if changed and not c.resume_despite_changes:
                raise ValueError(
                    f"config.resume=True with a config that changes the result of the run in {workdir}: "
                    + "; ".join(changed)
                    + ". Start a fresh run (another workdir), or pass --config.resume_despite_changes=True"
                )
        done, state = _restore_latest(workdir, state)
        if done is None:
            log(f"resume: no checkpoint in {workdir / 'checkpoints'}, starting from scratch")
        else:
            start_epoch = done + 1
            log(f"resume: continuing after epoch {done + 1} (step {int(state.step)})")
            _drop_metrics_after(workdir / "metrics.jsonl", int(state.step))
    elif workdir.exists():
        for stale in ("checkpoints", "metrics.jsonl"):
            p = workdir / stale
            if p.exists():
                log(f"fresh run: removing {p} (pass --config.resume=True to continue instead)")
                shutil.rmtree(p) if p.is_dir() else p.unlink()
    workdir.mkdir(parents=True, exist_ok=True)
    config_file.write_text(c.to_json(indent=2) + "\n")

    chunk = make_train_chunk(c)
    chunks_per_epoch = c.steps_per_epoch // c.log_every
    metrics_file = open(workdir / "metrics.jsonl", "a")
    t_start = time.perf_counter()
    summary = {}
    # Where the wall time goes: the first chunk (it compiles), the other chunks, the
    # per-epoch evaluation, the checkpoints; seconds.
    timings = dict(first_chunk_s=0.0, train_s=0.0, evaluation_s=0.0, checkpoint_s=0.0)

    def write(row):
        metrics_file.write(json.dumps(row) + "\n")
        metrics_file.flush()

    checkpoints = _EpochCheckpoints(workdir) if c.checkpoint else None
    try:
        from tqdm import tqdm

        bar = tqdm(
            total=(c.epochs - start_epoch) * c.steps_per_epoch,
            disable=not c.progress,
            unit="step",
            dynamic_ncols=True,
        )
        for epoch in range(start_epoch, c.epochs):
            for _ in range(chunks_per_epoch):
                t0 = time.perf_counter()
                state, m = chunk(state, data_key)
                loss = np.asarray(m["loss"])  # the host sync of this chunk
                dt = time.perf_counter() - t0
                timings["train_s" if timings["first_chunk_s"] else "first_chunk_s"] += dt
                step = int(state.step)
                if not np.all(np.isfinite(loss)):
                    bad = step - c.log_every + int(np.argmin(np.isfinite(loss)))
                    raise FloatingPointError(
                        f"loss became {loss[~np.isfinite(loss)][0]} at step {bad} (epoch {epoch + 1}); "
                        f"training stopped. Lower config.learning_rate (now {c.learning_rate})."
                    )
                row = dict(
                    epoch=epoch + 1,
                    step=step,
                    loss=float(loss.mean()),
                    train_accuracy=float(np.mean(m["accuracy"])),
                    samples_per_s=c.log_every * c.batch_size / dt,
                    wall_s=time.perf_counter() - t_start,
                )
                write(row)
                bar.update(c.log_every)
                bar.set_postfix(epoch=epoch + 1, loss=f"{row['loss']:.4f}", acc=f"{row['train_accuracy']:.3f}")
            t0 = time.perf_counter()
            held = float(heldout_accuracy(state.model, eval_key, c.heldout_samples, gen_cfg))
            row = dict(epoch=epoch + 1, step=int(state.step), heldout_accuracy=held)
            if c.exhaustive_every_epoch or epoch == c.epochs - 1:
                row["exhaustive_accuracy"] = gpem.exhaustive_accuracy(state.model, layout, config=gen_cfg)
            timings["evaluation_s"] += time.perf_counter() - t0
            row["wall_s"] = time.perf_counter() - t_start
            write(row)
            summary.update(row)
            if checkpoints is not None:
                t0 = time.perf_counter()
                checkpoints.save(epoch, state)
                timings["checkpoint_s"] += time.perf_counter() - t0
            if on_epoch_end is not None:
                on_epoch_end(epoch, state)
        bar.close()
    finally:
        metrics_file.close()
        if checkpoints is not None:
            t0 = time.perf_counter()
            checkpoints.close()
            timings["checkpoint_s"] += time.perf_counter() - t0

    if "exhaustive_accuracy" not in summary:  # resumed after the last epoch: nothing ran
        summary["exhaustive_accuracy"] = gpem.exhaustive_accuracy(state.model, layout, config=gen_cfg)
        summary["heldout_accuracy"] = float(heldout_accuracy(state.model, eval_key, c.heldout_samples, gen_cfg))
    summary["samples"] = int(state.step) * c.batch_size
    summary["wall_s"] = time.perf_counter() - t_start
    summary["timings"] = timings
    # Before the first chunk: the config, the device's start, the network's initialisation
    # and the train chunk's construction; seconds, outside wall_s.
    summary["setup_s"] = t_start - t_entry
    t_save = time.perf_counter()
    gpem.save_model(
        workdir / "model",
        state.model,
        {
            "config": json.loads(c.to_json()),
            "exhaustive_accuracy": summary["exhaustive_accuracy"],
            "heldout_accuracy": summary["heldout_accuracy"],
            "samples": summary["samples"],
            "device": str(jax.devices()[0].device_kind),
            "jax_version": jax.__version__,
            "wall_s": summary["wall_s"],
            "timings": timings,
        },
    )
    summary["save_s"] = time.perf_counter() - t_save  # the final model's files, after wall_s
    summary["model"] = state.model
    return summary
