"""The training loop: resume equivalence, NaN stop, config errors, the CLI."""

import json
import pathlib
import subprocess
import sys

import chex
import jax
import numpy as np
import pytest

from idt_jax import gpem, training

ROOT = pathlib.Path(__file__).resolve().parents[1]


def tiny_config(workdir, **overrides):
    c = training.default_config()
    c.layout = "maf9"  # 175 exhaustive patterns: the end-of-run evaluation is instant
    c.workdir = str(workdir)
    c.epochs, c.steps_per_epoch, c.log_every, c.batch_size = 3, 6, 3, 16
    c.heldout_samples = 64
    c.exhaustive_every_epoch = False
    c.progress = False
    for k, v in overrides.items():
        setattr(c, k, v)
    return c


class Interrupted(Exception):
    pass


def train_one_epoch_then_crash(c):
    """Trains ``c`` until its first epoch's checkpoint is written, then stops as a kill would."""

    def crash_after_first(epoch, state):
        if epoch == 0:
            raise Interrupted

    with pytest.raises(Interrupted):
        training.train(c, log=lambda *a: None, on_epoch_end=crash_after_first)


@pytest.mark.slow
def test_resume_ends_with_the_same_parameters(tmp_path):
    """Also with the batches drawn three steps at a time after the resume: steps_per_draw
    changes how the data are drawn, not which (so resume accepts it)."""
    full = training.train(tiny_config(tmp_path / "full"), log=lambda *a: None)
    c = tiny_config(tmp_path / "resumed")
    train_one_epoch_then_crash(c)
    messages = []
    c.resume = True
    c.steps_per_draw = 3
    resumed = training.train(c, log=messages.append)
    assert any("continuing after epoch 1" in m for m in messages)
    for a, b in zip(jax.tree.leaves(full["model"].params), jax.tree.leaves(resumed["model"].params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    rows = [json.loads(l) for l in (tmp_path / "resumed" / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "loss" in r] == [3, 6, 9, 12, 15, 18]
    # The exported model loads and matches.
    loaded, meta = gpem.load_model(tmp_path / "resumed" / "model")
    assert meta["samples"] == 18 * 16
    np.testing.assert_array_equal(
        np.asarray(jax.tree.leaves(loaded.params)[0]), np.asarray(jax.tree.leaves(resumed["model"].params)[0])
    )


def test_batches_drawn_for_several_steps_are_the_per_step_batches():
    """One generator call for several steps (config.steps_per_draw) draws each step's own
    batch: the reference is datagen.generate at fold_in(data_key, step), one step at a time."""
    from idt_jax import datagen, tiles

    layout, cfg, data_key = tiles.get_layout("maf9"), datagen.GeneratorConfig(), jax.random.PRNGKey(1)
    drawn = jax.jit(training.draw_batches, static_argnums=(2, 3, 4, 5))(data_key, 4, 3, 16, layout, cfg)
    generate = jax.jit(datagen.generate, static_argnums=(1, 2, 3))
    assert drawn[0].shape == (3, 16, layout.tile_px, layout.tile_px) and drawn[1].shape == (3, 16)
    for i, step in enumerate((4, 5, 6)):
        alone = generate(jax.random.fold_in(data_key, step), 16, layout, cfg)
        chex.assert_trees_all_equal((drawn[0][i], drawn[1][i]), alone)


def test_unrolled_loop_trains_the_same_steps():
    """config.scan_unroll writes loop iterations out, it does not change them: the same
    per-step metrics and parameters as the rolled loop, also where the unroll does not divide
    the draws (4 of 6) and with several steps per draw."""
    key, data_key = jax.random.PRNGKey(0), jax.random.PRNGKey(1)
    results = {}
    for unroll, per_draw in ((1, 1), (4, 1), (2, 2)):
        c = tiny_config("/unused", log_every=6, steps_per_epoch=6, scan_unroll=unroll, steps_per_draw=per_draw)
        training.validate_config(c)
        state, metrics = training.make_train_chunk(c)(training.init_state(c, key), data_key)
        results[unroll, per_draw] = (state.model.params, metrics, int(state.step))
    ref_params, ref_metrics, ref_step = results[1, 1]
    for params, metrics, step in results.values():
        assert step == ref_step == 6
        chex.assert_trees_all_close(metrics, ref_metrics, rtol=1e-5, atol=1e-6)
        chex.assert_trees_all_close(params, ref_params, rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_nan_loss_stops_training(tmp_path):
    c = tiny_config(tmp_path, optimizer="sgd", learning_rate=1e12, lr_schedule="constant")
    with pytest.raises(FloatingPointError, match="loss became"):
        training.train(c, log=lambda *a: None)


@pytest.mark.slow
def test_corrupt_training_checkpoint(tmp_path):
    c = tiny_config(tmp_path, epochs=1)
    training.train(c, log=lambda *a: None)
    for f in (tmp_path / "checkpoints").rglob("*"):
        if f.is_file() and f.stat().st_size > 0:
            f.write_bytes(b"corrupt")
    c.resume = True
    with pytest.raises(gpem.CheckpointError, match="cannot restore"):
        training.train(c, log=lambda *a: None)


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("batch_size", 0, "batch_size"),
        ("learning_rate", -1.0, "learning_rate"),
        ("learning_rate", float("nan"), "learning_rate"),
        ("layout", "iaf99", "layout"),
        ("optimizer", "lbfgs", "optimizer"),
        ("log_every", 4, "log_every"),
        ("lr_schedule", "linear", "lr_schedule"),
        ("steps_per_draw", 2, "steps_per_draw"),  # does not divide log_every=3
        ("steps_per_draw", 0, "steps_per_draw"),
        ("scan_unroll", 0, "scan_unroll"),
        ("scan_unroll", -1, "scan_unroll"),
    ],
)
def test_impossible_values_name_the_field(tmp_path, field, value, match):
    c = tiny_config(tmp_path)
    setattr(c, field, value)
    with pytest.raises(ValueError, match=match):
        training.validate_config(c)


def test_bad_nested_values(tmp_path):
    c = tiny_config(tmp_path)
    c.model.head = "regress"
    with pytest.raises(ValueError, match="model.head"):
        training.validate_config(c)
    c = tiny_config(tmp_path)
    c.generator.obstacle_gap_m = (0.1, 0.05)
    with pytest.raises(ValueError, match="obstacle_gap_m"):
        training.validate_config(c)
    c = tiny_config(tmp_path)
    c.model.input_pool = 3
    with pytest.raises(ValueError, match="input_pool"):
        training.validate_config(c)


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "train.py", "--config", "configs/fast.py", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.slow
def test_cli_unknown_key_and_bad_value():
    r = run_cli("--config.bogus_field=1")
    assert r.returncode != 0 and "bogus_field" in r.stderr
    r = run_cli("--config.batch_size=0")
    assert r.returncode != 0 and "batch_size" in r.stderr


@pytest.mark.slow
def test_cli_trains_and_prints_accuracy_last(tmp_path):
    r = run_cli(f"--config.workdir={tmp_path}")
    assert r.returncode == 0, r.stderr[-2000:]
    last = r.stdout.strip().splitlines()[-1]
    assert last.startswith("exhaustive_accuracy=")
    acc = float(last.split("=")[1])
    assert 0.0 <= acc <= 1.0
    assert (tmp_path / "model.msgpack").is_file() and (tmp_path / "metrics.jsonl").is_file()
    assert any((tmp_path / "checkpoints").iterdir())


@pytest.mark.slow
def test_resume_refuses_a_config_that_changes_the_result(tmp_path):
    train_one_epoch_then_crash(tiny_config(tmp_path / "run"))
    # A kill mid-epoch 2 left a row past the checkpoint (step 6) behind.
    with open(tmp_path / "run" / "metrics.jsonl", "a") as f:
        f.write(json.dumps(dict(epoch=2, step=9, loss=1.0)) + "\n")
    for field, value in (("batch_size", 32), ("seed", 1), ("learning_rate", 0.02), ("epochs", 4)):
        changed = tiny_config(tmp_path / "run", resume=True, **{field: value})
        with pytest.raises(ValueError, match=f"{field}:"):
            training.train(changed, log=lambda *a: None)
    # Said explicitly, a change is taken; and the resumed run writes each step once.
    forced = tiny_config(tmp_path / "run", resume=True, learning_rate=0.02, resume_despite_changes=True)
    result = training.train(forced, log=lambda *a: None)
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    steps = [r["step"] for r in rows if "loss" in r]
    assert steps == [3, 6, 9, 12, 15, 18], steps
    assert result["samples"] == 18 * 16
    # With a constant rate, training for longer is the same run continued: allowed.
    c = tiny_config(tmp_path / "const", lr_schedule="constant")
    training.train(c, log=lambda *a: None)
    longer = tiny_config(tmp_path / "const", lr_schedule="constant", epochs=4, resume=True)
    assert training.train(longer, log=lambda *a: None)["samples"] == 4 * 6 * 16


@pytest.mark.slow
def test_training_reports_where_its_time_went(tmp_path):
    """The wall time split: the first chunk (compiles), the other chunks, the per-epoch
    evaluation, the checkpoints; in the summary and in model.json."""
    result = training.train(tiny_config(tmp_path), log=lambda *a: None)
    t = result["timings"]
    assert set(t) == {"first_chunk_s", "train_s", "evaluation_s", "checkpoint_s"}
    assert t["first_chunk_s"] > 0 and t["train_s"] > 0 and t["evaluation_s"] > 0 and t["checkpoint_s"] > 0
    assert sum(t.values()) <= result["wall_s"]
    assert result["setup_s"] > 0 and result["save_s"] > 0  # before and after wall_s
    meta = json.loads((tmp_path / "model.json").read_text())
    assert meta["timings"] == pytest.approx(t) and meta["wall_s"] == pytest.approx(result["wall_s"])
