"""GPEM heads, decoding, shipped weights and model files."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from idt_jax import datagen, gpem, model_files
from idt_jax.tiles import IAF17, MAF9


@pytest.mark.parametrize("head", gpem.HEADS)
@pytest.mark.parametrize("layout", [IAF17, MAF9], ids=lambda l: l.name)
def test_targets_decode_to_their_labels(head, layout):
    """Outputs equal to a head's training target decode to the label and give zero loss."""
    labels = jnp.arange(layout.n_pairs)
    angles = jnp.asarray(datagen.class_angles_rad(layout))[labels]
    if head == "scalar":
        out = (angles / (np.pi / 2))[:, None]
    elif head == "bins":
        out = 50.0 * jax.nn.one_hot(labels, layout.n_pairs)
    else:
        out = jnp.stack([jnp.cos(2 * angles), jnp.sin(2 * angles)], -1)
    np.testing.assert_array_equal(np.asarray(gpem.decode(head, layout, out)), np.asarray(labels))
    assert float(gpem.loss_fn(head, layout, out, labels)) < 1e-6
    # A small perturbation keeps the decoded class.
    noisy = out + 0.02 * jax.random.normal(jax.random.PRNGKey(0), out.shape)
    np.testing.assert_array_equal(np.asarray(gpem.decode(head, layout, noisy)), np.asarray(labels))


def test_doubled_head_wraps_90_to_minus_90():
    # theta slightly past 90 degrees reads as -89: nearest class is 90 (not -67.5).
    theta = np.deg2rad(-88.0)
    out = jnp.array([[np.cos(2 * theta), np.sin(2 * theta)]])
    assert datagen.class_angles_deg(IAF17)[int(gpem.decode("doubled", IAF17, out)[0])] == 90


@pytest.mark.slow  # the exhaustive accuracy runs the network on every labelled tile pattern
@pytest.mark.parametrize("layout", [IAF17, MAF9], ids=lambda l: l.name)
def test_shipped_weights_accuracy(layout):
    model = gpem.load_pretrained(layout)
    assert model.layout == layout
    acc = gpem.exhaustive_accuracy(model, layout)
    assert acc >= 0.995, acc
    meta = gpem.pretrained_metadata(layout)
    assert meta["exhaustive_accuracy"] >= 0.995 and meta["samples"] == 60_000_000
    tiles, labels = datagen.generate(jax.random.PRNGKey(11), 512, layout)
    ang = np.asarray(gpem.predict_angle(model, tiles))
    np.testing.assert_allclose(ang, datagen.class_angles_rad(layout)[np.asarray(labels)], atol=1e-6)


@pytest.mark.slow  # the exhaustive accuracy, as above
def test_shipped_tip_referenced_weights():
    """The idt_plus GPEM: trained on tip-referenced IAF17 tiles (its recorded config says so
    and rebuilds the generator), right on every labelled pattern drawn that way."""
    import ml_collections

    from idt_jax import training

    model = gpem.load_pretrained("iaf17_tip")
    meta = gpem.pretrained_metadata("iaf17_tip")
    assert model.layout == IAF17 and meta["config"]["generator"]["reference"] == "tip"
    generator = training.generator_config(ml_collections.ConfigDict(meta["config"]))
    acc = gpem.exhaustive_accuracy(model, IAF17, config=generator)
    assert acc >= 0.99 and meta["exhaustive_accuracy"] >= 0.99, acc


def test_unknown_shipped_model_is_named():
    with pytest.raises(ValueError, match="no shipped GPEM named 'iaf9'"):
        gpem.load_pretrained("iaf9")


@pytest.mark.slow
def test_exhaustive_accuracy_rejects_other_layout():
    with pytest.raises(ValueError, match="layout"):
        gpem.exhaustive_accuracy(gpem.load_pretrained(MAF9), IAF17)


@pytest.mark.slow
def test_model_file_round_trip_and_errors(tmp_path):
    model = gpem.init(jax.random.PRNGKey(0), MAF9, "bins", (4, 8), 3, (16,), 5)
    gpem.save_model(tmp_path / "m", model, {"note": "test"})
    loaded, meta = gpem.load_model(tmp_path / "m")
    assert meta["note"] == "test" and loaded.head == "bins" and loaded.features == (4, 8)
    x = datagen.generate(jax.random.PRNGKey(1), 8, MAF9)[0]
    np.testing.assert_allclose(np.asarray(gpem.apply(loaded, x)), np.asarray(gpem.apply(model, x)), rtol=1e-6)

    with pytest.raises(gpem.CheckpointError, match="does not exist"):
        gpem.load_model(tmp_path / "missing")
    (tmp_path / "m.msgpack").write_bytes(b"\x00garbage" * 10)
    with pytest.raises(gpem.CheckpointError, match="corrupt"):
        gpem.load_model(tmp_path / "m")
    # Valid bytes of another architecture.
    other = gpem.init(jax.random.PRNGKey(0), MAF9, "bins", (4, 16), 3, (16,), 5)
    gpem.save_model(tmp_path / "o", other)
    (tmp_path / "m.msgpack").write_bytes((tmp_path / "o.msgpack").read_bytes())
    with pytest.raises(gpem.CheckpointError):
        gpem.load_model(tmp_path / "m")
    (tmp_path / "m.json").write_text("{not json")
    with pytest.raises(gpem.CheckpointError, match="metadata"):
        gpem.load_model(tmp_path / "m")


def test_bad_architecture():
    with pytest.raises(ValueError, match="head"):
        gpem.init(jax.random.PRNGKey(0), IAF17, "regress")
    with pytest.raises(ValueError, match="input_pool"):
        gpem.init(jax.random.PRNGKey(0), IAF17, "scalar", input_pool=3)


@pytest.mark.parametrize("layout", [IAF17, MAF9], ids=lambda l: l.name)
def test_compiled_init_gives_flax_eager_init(layout):
    """gpem.init runs flax's init as one compiled program: the same parameters as the eager
    init, which compiles a program per parameter shape."""
    key = jax.random.PRNGKey(5)
    arch = dict(head="doubled", features=(2, 3), kernel=3, dense=(4,), input_pool=5)
    model = gpem.init(key, layout, **arch)
    net = gpem.make_net(layout, arch["head"], arch["features"], arch["kernel"], arch["dense"], arch["input_pool"])
    eager = net.init(key, jnp.zeros((1, layout.tile_px, layout.tile_px), jnp.float32))["params"]
    chex.assert_trees_all_equal(model.params, eager)  # structure and every value, exactly


def test_shipped_records_name_each_weights_file_by_its_checksum(tmp_path):
    """What an evaluation's summary records of the weights: every shipped model file's
    SHA-256 (the JSON's, which loading checks against the bytes) and, where given, how far
    its training got; a JSON without its weights file is no shipped model."""
    import hashlib
    import json

    records = model_files.shipped_records()
    assert {"iaf17", "maf9", "iaf17_tip"} <= set(records)
    for name, record in records.items():
        blob = (model_files.WEIGHTS_DIR / f"{name}.msgpack").read_bytes()
        assert record["sha256"] == hashlib.sha256(blob).hexdigest()
    model_files.save(tmp_path / "partial", {"w": np.ones(3)}, {"kind": "test"}, {"steps_done": 1000, "complete": False})
    (tmp_path / "orphan.json").write_text(json.dumps({"sha256": "0" * 64}))
    assert model_files.shipped_records(tmp_path) == {
        "partial": {"sha256": hashlib.sha256((tmp_path / "partial.msgpack").read_bytes()).hexdigest(),
                    "steps_done": 1000, "complete": False}}
