"""The self-supervised grasp data generator (envs/grasp_data.py) in the real MJX clutter
env, and the dense network's training on its records. One scene, compiled once."""

import json
import math
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from configs import dense as dense_config
from envs import clutter, grasp_data
from idt_jax import dense, dense_training, planner

ROOT = pathlib.Path(__file__).resolve().parents[1]
K = 3  # attempts per scene


@pytest.fixture(scope="module")
def generated():
    c = dense_config.get_config("fast").data
    c.scenes, c.attempts_per_scene, c.worlds_per_call = 1, K, 1
    env = grasp_data.make_env(c)
    generate = grasp_data.make_generator(env, c, with_images=True)
    keys = grasp_data.scene_keys(c.seed, 0, 1)
    records, images = generate(keys)
    return c, env, generate, keys, records, images


@pytest.mark.slow
def test_labels_agree_with_single_executed_attempts(generated):
    """Each recorded grasp, executed again alone from the scene's settled state in another
    attempt slot (slot j replays record j + 1, through the same compiled program), ends as
    its record says: attempts do not leak into each other and each label belongs to its
    own grasp, not to the slot it was drawn in."""
    _, _, generate, keys, records, images = generated
    shifted = (np.arange(K) + 1) % K
    again, images_again = generate(keys, grasp_data.replay_of(records, shifted))
    for a, b in zip(images, images_again):  # the same settled scene
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    for field in ("success", "reason", "target_object", "pads_free", "blocked_by", "u", "v", "angle", "crop"):
        want = np.asarray(getattr(records, field))[0, shifted]
        got = np.asarray(getattr(again, field))[0]
        np.testing.assert_array_equal(got, want, err_msg=field)
    with pytest.raises(ValueError, match="attempt indices"):
        grasp_data.replay_of(records, K)


@pytest.mark.slow
def test_records_hold_the_crop_and_the_target_under_the_grasp(generated):
    c, env, generate, keys, records, images = generated
    depth, seg = (np.asarray(a)[0] for a in images)
    background = float(planner.estimate_background(jnp.asarray(depth), env.planner_config()))
    heights_mm = np.where(depth > 0, np.clip(np.round((background - depth) * 1000), 0, 255), 0)
    s = dense.CROP_PX
    padded = np.pad(heights_mm, s // 2)
    for k in range(K):
        u, v = int(round(float(records.u[0, k]))), int(round(float(records.v[0, k])))
        crop = np.asarray(records.crop[0, k]).astype(int)  # float32 heights: a .5 mm may round the other way
        assert np.abs(crop - padded[v : v + s, u : u + s]).max() <= 1 and np.mean(crop == padded[v : v + s, u : u + s]) > 0.99
        assert int(records.target[0, k]) == seg[v, u]
        assert seg[v, u] > 0 or not bool(records.success[0, k])  # nothing under the grasp: no success
        assert -math.pi / 2 <= float(records.angle[0, k]) < math.pi / 2
        assert 0 < float(records.width[0, k]) <= env.planner_config().gripper_stroke_m
        assert float(records.depth[0, k]) > float(depth[v, u]) - 1e-6  # the tips go below the top
    assert set(np.asarray(records.proposal).ravel()) <= set(range(len(grasp_data.PROPOSALS)))
    assert np.asarray(records.reason).max() < len(clutter.ENV_REASONS)


@pytest.mark.slow
def test_the_network_trains_on_the_records_and_train_py_retrains_from_a_file(generated, tmp_path):
    c, env, generate, keys, records, _ = generated
    records = jax.tree.map(np.asarray, records)
    arrays = {f: getattr(records, f).reshape((-1,) + getattr(records, f).shape[2:]) for f in grasp_data.AttemptRecords.__dataclass_fields__}
    arrays["scene"] = np.array([0, 0, 1])  # hold out the last attempt as if it were another scene
    summary = grasp_data.summarise(arrays)
    assert summary["attempts"] == K and sum(v["attempts"] for v in summary["by_proposal"].values()) == K - summary["physics_errors"]
    config = dense_config.get_config("fast")
    grasp_data.save_dataset(tmp_path / "attempts.npz", arrays, summary, config.data)
    assert json.loads((tmp_path / "attempts.json").read_text())["attempts"] == K
    loaded = grasp_data.load_dataset(tmp_path / "attempts.npz")
    for f, a in arrays.items():
        np.testing.assert_array_equal(loaded[f], a)
    result = dense_training.train(config.train, loaded, tmp_path / "run", log=lambda *_: None)
    assert result["train_attempts"] == 2 and result["heldout_attempts"] == 1
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [2, 4] and all(np.isfinite(r["loss"]) for r in rows)
    # train.py end to end on the saved file: no generation, a loadable model with provenance
    out = subprocess.run(
        [sys.executable, "train.py", "--config=configs/dense.py:fast", f"--config.data_path={tmp_path / 'attempts.npz'}",
         f"--config.workdir={tmp_path / 'cli'}"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "heldout_top_decile_success=" in out.stdout.splitlines()[-1]
    model, meta = dense.load_model(tmp_path / "cli" / "model")
    assert meta["data"]["attempts"] == K and meta["config"]["kind"] == "dense" and meta["train_attempts"] >= 1
    assert meta["steps_done"] == config.train.steps and meta["complete"] is True


@pytest.mark.slow
def test_a_dense_run_keeps_its_latest_model_after_every_chunk(generated, tmp_path, monkeypatch):
    """A run stopped before its last step (a device call's deadline) still leaves a loadable
    model, marked incomplete, with the steps it trained."""
    c, env, generate, keys, records, _ = generated
    records = jax.tree.map(np.asarray, records)
    arrays = {f: getattr(records, f).reshape((-1,) + getattr(records, f).shape[2:]) for f in grasp_data.AttemptRecords.__dataclass_fields__}
    arrays["scene"] = np.array([0, 0, 1])
    config = dense_config.get_config("fast")
    grasp_data.save_dataset(tmp_path / "attempts.npz", arrays, grasp_data.summarise(arrays), config.data)
    config.data_path = str(tmp_path / "attempts.npz")
    config.workdir = str(tmp_path / "run")
    seen = []
    real_train = dense_training.train

    def train_stopped_after_one_chunk(c_train, arrays, workdir, log, after_chunk):
        def then_stop(model, row):
            after_chunk(model, row)
            seen.append(row["step"])
            raise KeyboardInterrupt  # what a deadline's kill leaves: nothing after this chunk

        return real_train(c_train, arrays, workdir, log, after_chunk=then_stop)

    monkeypatch.setattr(dense_training, "train", train_stopped_after_one_chunk)
    with pytest.raises(KeyboardInterrupt):
        grasp_data.train_dense(config, log=lambda *_: None)
    assert seen == [config.train.log_every]
    model, meta = dense.load_model(tmp_path / "run" / "model")
    assert meta["steps_done"] == config.train.log_every < config.train.steps and meta["complete"] is False
    assert np.isfinite(meta["heldout"]["loss"])
    assert json.loads((tmp_path / "run" / "config.json").read_text())["kind"] == "dense"


def test_bad_generator_configs_are_refused():
    c = grasp_data.default_config()
    for field, value, match in [("mix", (1.0, 0.0), "mix"), ("mix", (0.0, 0.0, 0.0), "mix"), ("mix", (-1.0, 1.0, 1.0), "mix"),
                                ("width_range_m", (0.05, 0.02), "width_range_m"), ("attempts_per_scene", 0, "attempts_per_scene"),
                                ("planner_method", "vgn", "planner_method")]:
        bad = grasp_data.default_config()
        bad[field] = value
        with pytest.raises(ValueError, match=match):
            grasp_data.check_config(bad)
    grasp_data.check_config(c)
    for size in dense_config.SIZES:  # every shipped size is a valid config
        grasp_data.check_config(dense_config.get_config(size).data)
        dense_training.check_config(dense_config.get_config(size).train)
    with pytest.raises(ValueError, match="argument"):
        dense_config.get_config("huge")
    bad_train = dense_training.default_config()
    bad_train.log_every = 3
    with pytest.raises(ValueError, match="log_every"):
        dense_training.check_config(bad_train)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        grasp_data.load_dataset("/nonexistent/attempts.npz")
