"""Model files: parameters as flax msgpack (``<path>.msgpack``) beside a JSON record
(``<path>.json``: the architecture, the training config and provenance, and the weights'
SHA-256). Shipped weights live in :data:`WEIGHTS_DIR`; the GPEM and the dense network
both read and write through here."""

from __future__ import annotations

import functools
import hashlib
import json
import pathlib
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

WEIGHTS_DIR = pathlib.Path(__file__).parent / "weights"


class CheckpointError(RuntimeError):
    """A model file is missing, unreadable or does not match the expected model."""


def save(path, params, architecture: dict, metadata: dict | None = None) -> None:
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = serialization.to_bytes(jax.device_get(params))
    path.with_suffix(".msgpack").write_bytes(blob)
    meta = {"architecture": architecture, **(metadata or {}), "sha256": hashlib.sha256(blob).hexdigest()}
    path.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n")


@functools.partial(jax.jit, static_argnums=0)
def init_params(net, key, example):
    """A flax network's freshly initialised parameters for an ``example`` input, as one
    compiled program per architecture (flax modules of equal fields are equal): flax's
    eager init compiles a small program per initialiser and parameter shape (a fresh CPU
    process: 5.9 s eager, 4.5 s compiled for the paper's GPEM); the values are the same
    (tested in test_gpem and test_dense)."""
    return net.init(key, example)["params"]


def load(path, template_of: Callable[[dict, jax.Array], Any], what: str = "model") -> tuple[Any, dict]:
    """-> (model, metadata). ``template_of(architecture, key)`` builds a model initialised from
    the PRNG ``key`` (with ``.params`` and ``.replace``) of the recorded architecture; it is
    evaluated for its parameters' shapes only (``jax.eval_shape`` with an abstract key:
    traced, neither compiled nor run, also inside ``jax.ensure_compile_time_eval``, where a
    concrete key would run the initialiser; running it cost a fresh process 1-2 s per GPEM,
    mostly compiling). Raises CheckpointError
    with the reason: a missing or corrupt file, weights whose SHA-256 differs from the one
    the JSON records, parameters of the wrong shapes, or parameters that are not all finite."""
    path = pathlib.Path(path)
    weights, meta_path = path.with_suffix(".msgpack"), path.with_suffix(".json")
    for f in (weights, meta_path):
        if not f.is_file():
            raise CheckpointError(f"{what} checkpoint file {f} does not exist")
    try:
        meta = json.loads(meta_path.read_text())
        arch = meta["architecture"]
        template = jax.eval_shape(lambda key: template_of(arch, key), jax.ShapeDtypeStruct((2,), jnp.uint32))
    except (ValueError, KeyError, TypeError) as e:
        raise CheckpointError(f"{what} checkpoint metadata {meta_path} is corrupt: {e!r}") from e
    blob = weights.read_bytes()
    if "sha256" in meta and hashlib.sha256(blob).hexdigest() != meta["sha256"]:
        raise CheckpointError(
            f"{what} checkpoint {weights} is corrupt or changed: its SHA-256 differs from the checksum {meta_path} "
            "records (truncated, edited, or another model's weights)"
        )
    try:
        params = serialization.from_bytes(template.params, blob)
    except Exception as e:  # msgpack raises several unrelated types on corrupt bytes
        raise CheckpointError(f"{what} checkpoint {weights} is corrupt or does not match its metadata: {e!r}") from e
    shapes_ok = jax.tree.map(lambda a, b: np.shape(a) == np.shape(b), template.params, params)
    if not all(jax.tree.leaves(shapes_ok)):
        raise CheckpointError(f"{what} checkpoint {weights}: parameter shapes do not match {arch}")
    finite = [bool(np.all(np.isfinite(np.asarray(x)))) for x in jax.tree.leaves(params)]
    if not all(finite):
        raise CheckpointError(f"{what} checkpoint {weights} holds non-finite parameters (NaN or inf): a diverged training run?")
    return template.replace(params=jax.tree.map(jnp.asarray, params)), meta


def shipped_records(weights_dir=None) -> dict:
    """{name: record} of the model files in ``weights_dir`` (default :data:`WEIGHTS_DIR`):
    each weights file's SHA-256 as its JSON records it, and, where the JSON has them, how far
    its training got (``steps_done``, ``complete``). What an evaluation ran with: a
    summary names the weights, not only the policies. Reads the JSON files only."""
    records = {}
    for meta_path in sorted(pathlib.Path(weights_dir or WEIGHTS_DIR).glob("*.json")):
        if not meta_path.with_suffix(".msgpack").is_file():
            continue
        meta = json.loads(meta_path.read_text())
        records[meta_path.stem] = {k: meta[k] for k in ("sha256", "steps_done", "complete") if k in meta}
    return records
