"""Grasp pose estimation model (GPEM, Section 3 and Table 2 of the paper).

Two convolution + max-pool pairs extract features from a depth tile, fully connected layers
map them to the grasp angle. Heads (``ModelConfig.head``):

* ``scalar``: the paper. One output regressing the Table 1 angle in units of 90 degrees
  (so the targets lie in [-0.75, 1]); MSE loss; decoded to the nearest class angle.
* ``bins``: one logit per class (8 for IAF17, 4 for MAF9); cross-entropy; argmax.
* ``doubled``: regresses ``(cos 2 theta, sin 2 theta)`` (GG-CNN style), so 90 and -67.5 are
  neighbours; MSE; decoded by ``atan2 / 2`` to the circularly nearest class.

Angles are in the object frame (DESIGN.md section 3), radians in the public API; classes
are numbered in increasing angle (:func:`idt_jax.datagen.class_angles_deg`).

A trained model is a :class:`GPEM` pytree (parameters plus static architecture), so it goes
through ``jit`` as an argument. :func:`load_pretrained` returns the shipped checkpoints.
"""

from __future__ import annotations

import functools
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from idt_jax import datagen, model_files
from idt_jax import tiles as tiles_lib
from idt_jax.tiles import TileLayout

HEADS = ("scalar", "bins", "doubled")
WEIGHTS_DIR = model_files.WEIGHTS_DIR


CheckpointError = model_files.CheckpointError


class GPEMNet(nn.Module):
    """The network: (N, S, S) tiles -> (N, n_out).

    Attributes:
      n_out: outputs of the head (1, n_classes or 2).
      features: channels of the two conv layers.
      kernel: conv kernel side, pixels.
      dense: widths of the hidden fully connected layers.
      input_pool: average-pool factor applied to the tile before the first conv. Every
        cell of a depth tile is a constant block (10 x 10 px in IAF17, 20 x 20 in MAF9), so a
        factor dividing the cell size loses no information; the default 5 makes the convs 25x
        cheaper (50 x 50 -> 10 x 10). 1 gives the full-resolution network.
    """

    n_out: int
    features: Sequence[int] = (8, 16)
    kernel: int = 3
    dense: Sequence[int] = (64,)
    input_pool: int = 5

    @nn.compact
    def __call__(self, tiles: jax.Array) -> jax.Array:
        x = tiles[..., None]
        if self.input_pool > 1:
            x = nn.avg_pool(x, (self.input_pool, self.input_pool), strides=(self.input_pool, self.input_pool))
        for f in self.features:
            x = nn.Conv(f, (self.kernel, self.kernel))(x)
            x = nn.relu(x)
            x = nn.max_pool(x, (2, 2), strides=(2, 2))
        x = x.reshape(x.shape[0], -1)
        for width in self.dense:
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(self.n_out)(x)


@struct.dataclass
class GPEM:
    """A GPEM with its parameters. A pytree: ``params`` are leaves, the rest is static."""

    params: dict
    layout_name: str = struct.field(pytree_node=False, default="iaf17")
    head: str = struct.field(pytree_node=False, default="scalar")
    features: tuple = struct.field(pytree_node=False, default=(8, 16))
    kernel: int = struct.field(pytree_node=False, default=3)
    dense: tuple = struct.field(pytree_node=False, default=(64,))
    input_pool: int = struct.field(pytree_node=False, default=5)

    @property
    def layout(self) -> TileLayout:
        return tiles_lib.get_layout(self.layout_name)

    @property
    def net(self) -> GPEMNet:
        return make_net(self.layout, self.head, self.features, self.kernel, self.dense, self.input_pool)

    def architecture(self) -> dict:
        return dict(
            layout=self.layout_name,
            head=self.head,
            features=list(self.features),
            kernel=self.kernel,
            dense=list(self.dense),
            input_pool=self.input_pool,
        )


def n_outputs(head: str, layout: TileLayout) -> int:
    if head not in HEADS:
        raise ValueError(f"unknown GPEM head {head!r}; known: {HEADS}")
    return {"scalar": 1, "bins": layout.n_pairs, "doubled": 2}[head]


def make_net(layout: TileLayout, head: str, features=(8, 16), kernel=3, dense=(64,), input_pool=5) -> GPEMNet:
    if input_pool < 1 or layout.cell_px % input_pool:
        raise ValueError(f"input_pool={input_pool} must divide the layout's cell size {layout.cell_px}")
    return GPEMNet(
        n_out=n_outputs(head, layout),
        features=tuple(features),
        kernel=kernel,
        dense=tuple(dense),
        input_pool=input_pool,
    )


def init(
    key, layout: TileLayout, head: str = "scalar", features=(8, 16), kernel=3, dense=(64,), input_pool=5
) -> GPEM:
    """A freshly initialised GPEM (architecture as :class:`GPEMNet`)."""
    net = make_net(layout, head, features, kernel, dense, input_pool)
    params = model_files.init_params(net, key, jnp.zeros((1, layout.tile_px, layout.tile_px), jnp.float32))
    return GPEM(
        params=params,
        layout_name=layout.name,
        head=head,
        features=tuple(features),
        kernel=kernel,
        dense=tuple(dense),
        input_pool=input_pool,
    )


def apply(model: GPEM, tiles: jax.Array) -> jax.Array:
    """Raw head outputs, (N, n_out)."""
    return model.net.apply({"params": model.params}, tiles)


# ---------------------------------------------------------------------------------------
# Targets, losses and decoding


def loss_fn(head: str, layout: TileLayout, outputs: jax.Array, labels: jax.Array) -> jax.Array:
    """Mean loss of a batch of raw outputs (N, n_out) against class labels (N,)."""
    angles = jnp.asarray(datagen.class_angles_rad(layout))[labels]
    if head == "scalar":
        target = angles / (np.pi / 2)
        return jnp.mean((outputs[:, 0] - target) ** 2)
    if head == "bins":
        logp = jax.nn.log_softmax(outputs, axis=-1)
        return -jnp.mean(jnp.take_along_axis(logp, labels[:, None], axis=-1))
    if head == "doubled":
        target = jnp.stack([jnp.cos(2 * angles), jnp.sin(2 * angles)], -1)
        return jnp.mean(jnp.sum((outputs - target) ** 2, -1))
    raise ValueError(f"unknown GPEM head {head!r}; known: {HEADS}")


def decode(head: str, layout: TileLayout, outputs: jax.Array) -> jax.Array:
    """Raw outputs (N, n_out) -> (N,) int32 class index."""
    classes = jnp.asarray(datagen.class_angles_rad(layout))
    if head == "scalar":
        angle = outputs[:, 0] * (np.pi / 2)
        return jnp.argmin(jnp.abs(angle[:, None] - classes[None]), axis=-1).astype(jnp.int32)
    if head == "bins":
        return jnp.argmax(outputs, axis=-1).astype(jnp.int32)
    if head == "doubled":
        angle = 0.5 * jnp.arctan2(outputs[:, 1], outputs[:, 0])
        diff = jnp.angle(jnp.exp(2j * (angle[:, None] - classes[None])))  # circular, period pi
        return jnp.argmin(jnp.abs(diff), axis=-1).astype(jnp.int32)
    raise ValueError(f"unknown GPEM head {head!r}; known: {HEADS}")


def predict_class(model: GPEM, tiles: jax.Array) -> jax.Array:
    """(N, S, S) normalised tiles -> (N,) class index."""
    return decode(model.head, model.layout, apply(model, tiles))


def predict_angle(model: GPEM, tiles: jax.Array) -> jax.Array:
    """(N, S, S) normalised tiles -> (N,) grasp angle, radians, object frame, one of the
    layout's class angles (Table 1 for IAF17)."""
    return jnp.asarray(datagen.class_angles_rad(model.layout))[predict_class(model, tiles)]


# ---------------------------------------------------------------------------------------
# Accuracy on the exhaustive case set


def exhaustive_accuracy(
    model: GPEM,
    layout: TileLayout | None = None,
    *,
    seed: int = 0,
    chunk: int = 8192,
    config: datagen.GeneratorConfig = datagen.GeneratorConfig(),
) -> float:
    """Fraction of the exhaustive labelled pattern set classified right.

    Each pattern is rendered once with random depths (``seed``) drawn from the generator's
    distributions; a prediction is right when its nearest class equals the label.
    """
    layout = model.layout if layout is None else layout
    if layout != model.layout:
        raise ValueError(f"model was trained on layout {model.layout_name!r}, asked for {layout.name!r}")
    patterns, labels = datagen.exhaustive_patterns(layout)
    n = len(patterns)
    n_chunks = -(-n // chunk)
    pad = n_chunks * chunk - n
    patterns = np.concatenate([patterns, np.zeros(pad, np.int32)]).reshape(n_chunks, chunk)
    labels = np.concatenate([labels, np.full(pad, -1, np.int32)]).reshape(n_chunks, chunk)
    return float(_count_correct(model, jnp.asarray(patterns), jnp.asarray(labels), seed, config)) / n


@functools.partial(jax.jit, static_argnames=("config",))
def _count_correct(model, patterns, labels, seed, config):
    layout = model.layout

    def body(total, inputs):
        i, pat, lab = inputs
        key = jax.random.fold_in(jax.random.PRNGKey(seed), i)
        pred = predict_class(model, datagen.tiles_of_patterns(key, pat, layout, config))
        return total + jnp.sum((pred == lab) & (lab >= 0)), None

    total, _ = jax.lax.scan(body, jnp.int32(0), (jnp.arange(patterns.shape[0]), patterns, labels))
    return total


# ---------------------------------------------------------------------------------------
# Model files (shipped weights and exported models): params as flax msgpack + JSON metadata


def save_model(path, model: GPEM, metadata: dict | None = None) -> None:
    """Writes ``<path>.msgpack`` (parameters) and ``<path>.json`` (architecture + metadata)."""
    model_files.save(path, model.params, model.architecture(), metadata)


def _template(arch: dict, key) -> GPEM:
    return init(
        key,
        tiles_lib.get_layout(arch["layout"]),
        arch["head"],
        tuple(arch["features"]),
        int(arch["kernel"]),
        tuple(arch["dense"]),
        int(arch.get("input_pool", 1)),
    )


def load_model(path) -> tuple[GPEM, dict]:
    """Reads a model written by :func:`save_model`; raises CheckpointError with the reason:
    a missing or corrupt file, weights whose SHA-256 differs from the one the JSON records,
    parameters of the wrong shapes, or parameters that are not all finite."""
    return model_files.load(path, _template, what="GPEM")


SHIPPED = ("iaf17", "maf9", "iaf17_tip")
"""The GPEMs in ``idt_jax/weights``: the paper's IAF17 and MAF9 tiles (named by layout), and
``iaf17_tip``, IAF17 tiles referenced to the finger-tip depth (the ``idt_plus`` planner)."""


def _shipped_name(name: TileLayout | str) -> str:
    name = name if isinstance(name, str) else name.name
    if name not in SHIPPED:
        raise ValueError(f"no shipped GPEM named {name!r}; shipped: {SHIPPED}")
    return name


def load_pretrained(name: TileLayout | str = tiles_lib.IAF17) -> GPEM:
    """A GPEM shipped inside the package, by layout (IAF17, MAF9) or by name (:data:`SHIPPED`)."""
    model, _ = load_model(WEIGHTS_DIR / _shipped_name(name))
    return model


def pretrained_metadata(name: TileLayout | str = tiles_lib.IAF17) -> dict:
    """Training config, accuracy and provenance recorded with a shipped checkpoint."""
    _, meta = load_model(WEIGHTS_DIR / _shipped_name(name))
    return meta
