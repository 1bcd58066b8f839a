"""The dense (GG-CNN-style) grasp network: shapes, encodings, crops, augmentation and loss
against plain NumPy statements; planning on the synthetic scene; bad inputs."""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from idt_jax import dense, gpem, model_files, planner, policies, synthetic


@pytest.fixture(scope="module")
def model():
    return dense.init(jax.random.PRNGKey(0))


def test_output_maps_have_the_input_size(model):
    for shape in [(3, dense.CROP_PX, dense.CROP_PX), (1, 240, 320), (2, 50, 70)]:
        out = dense.apply(model, jnp.zeros(shape))
        assert out.shape == shape + (len(dense.OUTPUTS),)
        assert np.all(np.isfinite(np.asarray(out)))


@pytest.mark.parametrize("features, kernels, side", [((32, 16, 8), (9, 5, 3), dense.CROP_PX), ((8, 8), (5, 7), 20),
                                                     ((4,), (3,), 9), ((32, 16, 8), (9, 5, 3), 61)])
def test_centre_outputs_alone_equal_the_full_maps_centre(features, kernels, side):
    """Training reads only the crop's centre pixel, through the last transposed convolution's
    window: the same numbers as the full maps there, for other kernels and for crops that
    are no multiple of the network's stride (padded) too. Parameters far from their
    initial scale make every input pixel the centre can see matter (a window one pixel
    too small moves the outputs by hundreds)."""
    m = dense.init(jax.random.PRNGKey(1), features, kernels)
    noise = jax.tree.map(lambda p: 0.3 * jax.random.normal(jax.random.PRNGKey(2), p.shape), m.params)
    m = m.replace(params=jax.tree.map(jnp.add, m.params, noise))
    crops = jax.random.uniform(jax.random.PRNGKey(3), (5, side, side))
    full = np.asarray(dense.centre_outputs(dense.apply(m, crops)))
    centre = np.asarray(dense.apply_centre(m, crops))
    assert centre.shape == (5, len(dense.OUTPUTS))
    np.testing.assert_allclose(centre, full, rtol=1e-5, atol=1e-5 * np.abs(full).max())
    with pytest.raises(ValueError, match="square"):
        dense.apply_centre(m, crops[:, :, :-1])


def test_angle_encoding_round_trips():
    t = np.linspace(-math.pi / 2, math.pi / 2, 181, endpoint=False)
    def circular_error(a):  # angles of closing lines: t and t + pi are the same line
        return np.abs((np.asarray(a, np.float64) - t + math.pi / 2) % math.pi - math.pi / 2)

    back = dense.decode_angle(jnp.cos(2 * t), jnp.sin(2 * t))
    assert np.all(np.asarray(back) >= -math.pi / 2) and np.all(np.asarray(back) <= math.pi / 2)
    assert circular_error(back).max() < 1e-5
    assert circular_error(dense.decode_angle(jnp.cos(2 * (t + math.pi)), jnp.sin(2 * (t + math.pi)))).max() < 1e-4


def test_crop_is_the_zero_padded_window():
    rng = np.random.default_rng(0)
    image = rng.uniform(0, 1, (30, 40)).astype(np.float32)
    s = 16
    for u, v in [(0, 0), (39, 29), (20.4, 10.6), (5, 25)]:
        ui, vi = int(round(u)), int(round(v))
        want = np.zeros((s, s), np.float32)
        for r in range(s):
            for c in range(s):
                y, x = vi - s // 2 + r, ui - s // 2 + c
                if 0 <= y < 30 and 0 <= x < 40:
                    want[r, c] = image[y, x]
        np.testing.assert_array_equal(np.asarray(dense.crop_at(jnp.asarray(image), u, v, s)), want)


def test_heights_and_their_storage():
    depth = np.array([[0.6, 0.55, 0.0], [np.nan, 0.62, 0.3]], np.float32)
    h = np.asarray(dense.heights_of_depth(jnp.asarray(depth), 0.6))
    want = np.array([[0.0, 0.5, 0.0], [0.0, 0.0, 2.55]], np.float32)  # 5 cm; no reading; below table; saturated
    np.testing.assert_allclose(h, want, atol=1e-6)
    q = np.asarray(dense.quantise(jnp.asarray(h)))
    assert q.dtype == np.uint8 and q.tolist() == [[0, 50, 0], [0, 0, 255]]
    np.testing.assert_allclose(np.asarray(dense.dequantise(jnp.asarray(q))), want, atol=1e-6)


def _bar(angle, s=dense.CROP_PX, length=20):
    """A one-pixel line through the centre along ``angle`` (from +u towards -v)."""
    img = np.zeros((s, s), np.float32)
    c = s // 2
    for r in range(-length, length + 1):
        img[c - round(r * math.sin(angle)), c + round(r * math.cos(angle))] = 1.0
    return img


@pytest.mark.parametrize("angle", [math.pi / 4, 0.3, -1.2])
def test_augment_turns_the_grasp_angle_with_the_crop(angle):
    n = 16
    crops = jnp.asarray(np.stack([_bar(angle)] * n))
    out, turned = dense.augment(crops, jnp.full((n,), angle), jax.random.PRNGKey(1))
    out, turned = np.asarray(out), np.asarray(turned)
    c = dense.CROP_PX // 2
    assert np.all(out[:, c, c] == 1.0)  # the grasp pixel stays the centre
    for img, t in zip(out, turned):
        assert -math.pi / 2 <= t < math.pi / 2
        np.testing.assert_array_equal(img, _bar(t))  # the line now runs along the turned angle
    assert len({round(float(t), 4) for t in turned}) > 1  # it did turn


def test_loss_is_bce_plus_angle_and_width_on_successes():
    rng = np.random.default_rng(2)
    out = rng.normal(size=(6, 4)).astype(np.float32)
    success = np.array([1, 0, 1, 0, 0, 1], np.float32)
    angle = rng.uniform(-1.5, 1.5, 6).astype(np.float32)
    width = rng.uniform(0.03, 0.08, 6).astype(np.float32)
    labels = dense.AttemptLabels(jnp.asarray(success), jnp.asarray(angle), jnp.asarray(width))
    got = float(dense.loss_fn(jnp.asarray(out), labels, 0.085, angle_weight=2.0, width_weight=0.5))
    p = 1 / (1 + np.exp(-out[:, 0]))
    bce = -np.mean(success * np.log(p) + (1 - success) * np.log(1 - p))
    ang = (out[:, 1] - np.cos(2 * angle)) ** 2 + (out[:, 2] - np.sin(2 * angle)) ** 2
    wid = (out[:, 3] - width / 0.085) ** 2
    want = bce + (2.0 * np.sum(success * ang) + 0.5 * np.sum(success * wid)) / success.sum()
    assert got == pytest.approx(want, rel=1e-5)


def test_plan_dense_grasps_an_object_pixel_of_the_synthetic_scene(model):
    depth, seg = synthetic.draw_scene(np.random.default_rng(0))
    config = planner.PlannerConfig()  # 640 x 480, fx 615: planned on every 2nd pixel
    assert dense.input_stride(model, config.intrinsics.fx) == 2
    g = jax.jit(lambda d, s: dense.plan_dense(model, d, s, config))(jnp.asarray(depth), jnp.asarray(seg))
    assert bool(g.valid) and g.reason_name() == "ok"
    u, v = int(g.u), int(g.v)
    assert seg[v, u] > 0 and float(g.surface_depth) == pytest.approx(float(depth[v, u]))
    height = synthetic.TABLE_DEPTH_M - float(depth[v, u])
    assert float(g.depth) == pytest.approx(float(depth[v, u]) + float(planner.insertion_depth(height, config)), abs=1e-6)
    assert -math.pi / 2 <= float(g.angle) < math.pi / 2 and 0 <= float(g.width) <= config.gripper_stroke_m
    # one object only: the grasp is on it; no object: invalid, not a crash
    only = np.where(seg == 3, seg, 0)
    g3 = dense.plan_dense(model, depth, only, config)
    assert only[int(g3.v), int(g3.u)] == 3
    g0 = dense.plan_dense(model, depth, np.zeros_like(seg), config)
    assert not bool(g0.valid) and g0.reason_name() == "empty_mask"


def test_ggcnn_is_a_registered_policy(model):
    assert "ggcnn" in policies.names()
    policy = policies.dense_policy(policies.PolicyContext(planner.PlannerConfig(), max_objects=5), model=model)
    depth, seg = synthetic.draw_scene(np.random.default_rng(1))
    g = policy(jnp.asarray(depth), jnp.asarray(seg), jax.random.PRNGKey(0))
    assert bool(g.valid) and seg[int(g.v), int(g.u)] > 0


@pytest.mark.slow
def test_model_files_round_trip_and_refuse_others(model, tmp_path):
    dense.save_model(tmp_path / "m", model, {"note": "test"})
    back, meta = dense.load_model(tmp_path / "m")
    assert meta["note"] == "test" and meta["architecture"]["kind"] == "dense"
    x = jnp.asarray(np.random.default_rng(3).uniform(0, 1, (1, 64, 64)), jnp.float32)
    np.testing.assert_array_equal(np.asarray(dense.apply(back, x)), np.asarray(dense.apply(model, x)))
    gpem.save_model(tmp_path / "g", gpem.init(jax.random.PRNGKey(0), gpem.tiles_lib.IAF17))
    with pytest.raises(model_files.CheckpointError, match="metadata"):
        dense.load_model(tmp_path / "g")
    with pytest.raises(model_files.CheckpointError, match="does not exist"):
        dense.load_model(tmp_path / "nothing")


def test_inputs_the_planner_refuses_are_refused(model):
    depth, seg = synthetic.draw_scene(np.random.default_rng(0))
    config = planner.PlannerConfig()
    with pytest.raises(ValueError, match="uint16"):
        dense.plan_dense(model, (depth * 1000).astype(np.uint16), seg, config)
    with pytest.raises(ValueError, match="millimetres"):
        dense.plan_dense(model, depth * 1000, seg, config)
    with pytest.raises(ValueError, match="differs from depth shape"):
        dense.plan_dense(model, depth, seg[:-2], config)
    with pytest.raises(ValueError, match="for_camera"):
        dense.plan_dense(model, depth[::2, ::2], seg[::2, ::2], config)


def test_bad_architectures_and_names_are_refused():
    with pytest.raises(ValueError, match="one length"):
        dense.init(jax.random.PRNGKey(0), features=(8, 8), kernels=(3,))
    with pytest.raises(ValueError, match="positive"):
        dense.init(jax.random.PRNGKey(0), features=(8, 0), kernels=(3, 3))
    with pytest.raises(ValueError, match="no shipped dense network"):
        dense.load_pretrained("gqcnn")


def test_missing_shipped_weights_say_how_to_train_them(monkeypatch, tmp_path):
    monkeypatch.setattr(model_files, "WEIGHTS_DIR", tmp_path)
    with pytest.raises(model_files.CheckpointError, match="configs/dense.py"):
        dense.load_pretrained("ggcnn")
    with pytest.raises(model_files.CheckpointError, match="not in this checkout"):
        policies.make("ggcnn", policies.PolicyContext(planner.PlannerConfig(), max_objects=5))


def test_compiled_init_gives_flax_eager_init():
    """dense.init runs flax's init as one compiled program: the same parameters as the eager
    init, which compiles a program per parameter shape."""
    key = jax.random.PRNGKey(5)
    model = dense.init(key, features=(2, 3), kernels=(3, 3))
    eager = model.net.init(key, jnp.zeros((1, dense.CROP_PX, dense.CROP_PX), jnp.float32))["params"]
    chex.assert_trees_all_equal(model.params, eager)  # structure and every value, exactly


def test_heldout_figures_match_a_numpy_statement_of_them(monkeypatch):
    """dense_training.metrics_of in batches of crops (here 7, so the last batch is partial)
    against the figures written out from the network's full maps."""
    from idt_jax import dense_training

    monkeypatch.setattr(dense_training, "METRICS_BATCH", 7)
    dense_training._centre_outputs_in_batches.clear_cache()
    rng = np.random.default_rng(4)
    n = 30
    crops = rng.integers(0, 90, (n, 16, 16), dtype=np.uint8)
    success = (rng.random(n) < 0.4).astype(np.float32)
    angle = rng.uniform(-1.5, 1.5, n).astype(np.float32)
    width = rng.uniform(0.03, 0.085, n).astype(np.float32)
    data = dense_training.Attempts(crops=jnp.asarray(crops), labels=dense.AttemptLabels(
        success=jnp.asarray(success), angle=jnp.asarray(angle), width=jnp.asarray(width)))
    m = dense.init(jax.random.PRNGKey(5), (8, 8), (5, 3))
    m = m.replace(params=jax.tree.map(lambda p: p + 0.2 * jax.random.normal(jax.random.PRNGKey(6), p.shape), m.params))
    c = dense_training.default_config()
    got = dense_training.metrics_of(m, data, c)
    dense_training._centre_outputs_in_batches.clear_cache()

    out = np.asarray(dense.centre_outputs(dense.apply(m, dense.dequantise(jnp.asarray(crops)))), np.float64)
    logit, c2, s2, w = out.T
    p = 1 / (1 + np.exp(-logit))
    bce = np.mean(np.maximum(logit, 0) - logit * success + np.log1p(np.exp(-np.abs(logit))))
    err = success * ((c2 - np.cos(2 * angle)) ** 2 + (s2 - np.sin(2 * angle)) ** 2 + (w - width / c.stroke_m) ** 2)
    top = p >= np.quantile(p, 0.9)
    assert got["loss"] == pytest.approx(bce + err.sum() / max(success.sum(), 1), rel=1e-4)
    assert got["accuracy"] == pytest.approx(np.mean((p > 0.5) == (success > 0.5)))
    assert got["base_rate"] == pytest.approx(success.mean())
    assert got["top_decile_success"] == pytest.approx(success[top].sum() / top.sum())


def test_training_one_call_per_step_equals_the_scanned_chunk():
    """On a CPU each training step is its own call (XLA runs these convolutions far slower
    inside a loop); the steps, their minibatches and their keys are the scan's."""
    from idt_jax import dense_training

    rng = np.random.default_rng(7)
    n = 24
    data = dense_training.Attempts(crops=jnp.asarray(rng.integers(0, 90, (n, 16, 16), dtype=np.uint8)),
                                   labels=dense.AttemptLabels(success=jnp.asarray(rng.random(n) < 0.5, jnp.float32),
                                                              angle=jnp.asarray(rng.uniform(-1.5, 1.5, n), jnp.float32),
                                                              width=jnp.full(n, 0.05, jnp.float32)))
    c = dense_training.default_config()
    c.batch_size, c.log_every = 6, 3
    m = dense.init(jax.random.PRNGKey(8), (4, 4), (3, 3))
    results = {}
    for loop in ("scan", "steps"):
        tx, chunk = dense_training.make_train_chunk(c, loop)
        results[loop] = chunk(m, tx.init(m.params), jnp.int32(0), jax.random.PRNGKey(9), data)
    (m_scan, _, t_scan, loss_scan), (m_steps, _, t_steps, loss_steps) = results["scan"], results["steps"]
    assert int(t_scan) == int(t_steps) == 3 and loss_steps.shape == (3,)
    np.testing.assert_allclose(np.asarray(loss_steps), np.asarray(loss_scan), rtol=1e-5)
    chex.assert_trees_all_close(m_steps.params, m_scan.params, rtol=1e-5, atol=1e-6)
    assert not np.allclose(np.asarray(m_steps.params["Conv_0"]["kernel"]), np.asarray(m.params["Conv_0"]["kernel"]))
    with pytest.raises(ValueError, match="loop"):
        dense_training.make_train_chunk(c, "while")
