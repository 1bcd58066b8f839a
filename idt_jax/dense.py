"""A GG-CNN-style dense grasp network (Morrison et al., RSS 2018) learned from executed grasps.

The network maps a height image to four maps of the same size: the grasp-success logit,
``cos 2t`` and ``sin 2t`` of the closing angle ``t`` and the opening as a fraction of the
stroke. It is fully convolutional, so the same parameters read a training crop (a
``CROP_PX`` square around an attempted grasp) and a whole camera image (the ``ggcnn``
policy, :func:`plan_dense`).

Conventions:
  * Input: heights above the table, ``(background - depth) / HEIGHT_SCALE_M`` (table = 0,
    10 cm = 1), 0 where the camera has no reading. ``background`` is the planner's table
    estimate (:func:`idt_jax.planner.estimate_background`), so a real camera's depth goes
    in as it comes.
  * Angles as the planner's: the closing direction, radians from +u towards -v, wrapped to
    [-pi/2, pi/2) (:class:`idt_jax.planner.Grasp`). The network regresses ``(cos 2t, sin 2t)``
    so that t and t + pi, the same grasp, share one target.
  * Pixel scale: trained on the clutter env's camera (``train_fx`` in the model, 307.5 px
    at 320 x 240, about 2 mm per pixel at the table). A camera with a larger focal length
    is subsampled by the nearest integer factor first.

Training data are executed attempts (``envs/grasp_data.py``): one grasp per crop, at the
crop's centre pixel. Only that pixel is supervised: the success logit always (binary cross
entropy against the outcome), the angle and opening only where the grasp succeeded (so the
maps learn a grasp that worked). The quality map therefore estimates the success of a grasp
at that pixel with the angle the data tried there, not the best angle; the generator's
proposal mix (planner grasps and random ones) sets which angles those are.
"""

from __future__ import annotations

import math
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from idt_jax import model_files, planner
from idt_jax import proposals as proposals_lib
from idt_jax.camera import wrap_half_pi
from idt_jax.tiles import valid_depth

HEIGHT_SCALE_M = 0.1  # a height of 10 cm reads 1
CROP_PX = 64  # side of a training crop, pixels (about 13 cm at the table in the env's camera)
HEIGHT_QUANTUM_M = 0.001  # stored crops are heights in whole millimetres (uint8)
MAX_HEIGHT_M = 0.255  # heights saturate here (uint8 millimetres; the tallest object is 12 cm)
TRAIN_FX = 307.5  # the clutter env camera's focal length, pixels (RealSense colour at 320 x 240)
OUTPUTS = ("quality_logit", "cos2t", "sin2t", "width")


class DenseGraspNet(nn.Module):
    """(N, H, W) heights -> (N, H, W, 4) maps (:data:`OUTPUTS`); H and W multiples of
    ``2 ** len(features)`` (:func:`apply` pads any image to that).

    Attributes:
      features: channels of the strided encoder convolutions (each halves the resolution);
        the decoder mirrors them with transposed convolutions.
      kernels: their kernel sides, pixels (GG-CNN: 9, 5, 3).
    """

    features: Sequence[int] = (32, 16, 8)
    kernels: Sequence[int] = (9, 5, 3)

    @nn.compact
    def __call__(self, heights: jax.Array, centre: int | None = None) -> jax.Array:
        """``centre``: a pixel index c; given, returns only the (N, 4) outputs at (c, c).
        The same numbers as the full maps there: the last transposed convolution, most of
        the network's arithmetic (85% of it on 64 x 64 crops), runs on the window of its
        input that output pixel depends on, not on the whole image."""
        x = heights[..., None]
        for f, k in zip(self.features, self.kernels):
            x = nn.relu(nn.Conv(f, (k, k), strides=(2, 2))(x))
        decoder = list(zip(reversed(self.features), reversed(self.kernels)))
        for i, (f, k) in enumerate(decoder):
            if centre is not None and i == len(decoder) - 1:
                x, centre = _window_around(x, centre, k)
            x = nn.relu(nn.ConvTranspose(f, (k, k), strides=(2, 2))(x))
        out = nn.Conv(len(OUTPUTS), (1, 1))(x)
        return out if centre is None else out[:, centre, centre]


def _window_around(x: jax.Array, centre: int, kernel: int) -> tuple[jax.Array, int]:
    """The square window of a stride-2 transposed convolution's input (N, n, n, C) that its
    output pixel (centre, centre) reads, with a margin, and that pixel's index in the
    window's output. A transposed convolution's padding depends only on its kernel and
    stride, so cutting its input at row a shifts its output by 2a and changes nothing
    farther than the kernel's reach from the cut."""
    n = x.shape[1]
    half = kernel // 2 + 1  # input pixels either side of centre / 2 (each reaches kernel / 2 outputs)
    a = min(max(centre // 2 - half, 0), max(n - 2 * half, 0))
    size = min(2 * half, n)
    return x[:, a:a + size, a:a + size], centre - 2 * a


@struct.dataclass
class DenseModel:
    """A dense grasp network with its parameters (a pytree: ``params`` are the leaves)."""

    params: dict
    features: tuple = struct.field(pytree_node=False, default=(32, 16, 8))
    kernels: tuple = struct.field(pytree_node=False, default=(9, 5, 3))
    train_fx: float = struct.field(pytree_node=False, default=TRAIN_FX)

    @property
    def net(self) -> DenseGraspNet:
        return DenseGraspNet(features=tuple(self.features), kernels=tuple(self.kernels))

    @property
    def multiple(self) -> int:
        return 2 ** len(self.features)

    def architecture(self) -> dict:
        return dict(kind="dense", features=list(self.features), kernels=list(self.kernels), train_fx=self.train_fx)


def init(key, features=(32, 16, 8), kernels=(9, 5, 3), train_fx: float = TRAIN_FX) -> DenseModel:
    if len(features) != len(kernels) or not features:
        raise ValueError(f"features {features} and kernels {kernels} must be non-empty and of one length")
    if any(int(f) < 1 for f in features) or any(int(k) < 1 for k in kernels):
        raise ValueError(f"features {features} and kernels {kernels} must be positive")
    if not train_fx > 0:
        raise ValueError(f"train_fx must be > 0, got {train_fx}")
    model = DenseModel(params={}, features=tuple(int(f) for f in features), kernels=tuple(int(k) for k in kernels),
                       train_fx=float(train_fx))
    params = model_files.init_params(model.net, key, jnp.zeros((1, CROP_PX, CROP_PX), jnp.float32))
    return model.replace(params=params)


def apply(model: DenseModel, heights: jax.Array) -> jax.Array:
    """(N, H, W) heights -> (N, H, W, 4) maps; any H, W (zero-padded to the network's
    multiple at the bottom and right, the padding cut off again)."""
    n, h, w = heights.shape
    m = model.multiple
    padded = jnp.pad(heights, ((0, 0), (0, -h % m), (0, -w % m)))
    return model.net.apply({"params": model.params}, padded)[:, :h, :w]


# ---------------------------------------------------------------------------------------
# Inputs


def heights_of_depth(depth: jax.Array, background) -> jax.Array:
    """Depth (H, W) metres and the table depth -> the network's input (H, W): heights above
    the table in units of :data:`HEIGHT_SCALE_M`, 0 where there is no reading, below the
    table clipped to 0."""
    ok = valid_depth(depth)
    return jnp.where(ok, jnp.clip((background - depth) / HEIGHT_SCALE_M, 0.0, MAX_HEIGHT_M / HEIGHT_SCALE_M), 0.0)


def quantise(heights: jax.Array) -> jax.Array:
    """Heights (network units) -> uint8 millimetres (0..255 mm), how crops are stored."""
    mm = jnp.round(heights * (HEIGHT_SCALE_M / HEIGHT_QUANTUM_M))
    return jnp.clip(mm, 0, 255).astype(jnp.uint8)


def dequantise(crops: jax.Array) -> jax.Array:
    """uint8 millimetres -> heights in network units (float32)."""
    return crops.astype(jnp.float32) * (HEIGHT_QUANTUM_M / HEIGHT_SCALE_M)


def crop_at(image: jax.Array, u, v, size: int = CROP_PX) -> jax.Array:
    """The ``size`` x ``size`` window of ``image`` (H, W) whose pixel (size // 2, size // 2)
    is (u, v) (rounded to the nearest pixel); zero outside the image."""
    half = size // 2
    padded = jnp.pad(image, ((half, half), (half, half)))
    ui = jnp.clip(jnp.round(u).astype(jnp.int32), 0, image.shape[1] - 1)
    vi = jnp.clip(jnp.round(v).astype(jnp.int32), 0, image.shape[0] - 1)
    return jax.lax.dynamic_slice(padded, (vi, ui), (size, size))


def augment(crops: jax.Array, angles: jax.Array, key) -> tuple[jax.Array, jax.Array]:
    """Random quarter turns and mirror images of (N, S, S) crops centred on their grasp, with
    the grasp angles (N,) radians turned alike; the centre pixel stays the centre.

    With v pointing down, ``rot90`` turns the picture a quarter counter-clockwise: a closing
    direction at angle t (from +u towards -v) goes to t + pi/2. Mirroring u sends t to -t."""
    s = crops.shape[-1]
    kq, kf = jax.random.split(key)
    turns = jax.random.randint(kq, angles.shape, 0, 4)
    flip = jax.random.bernoulli(kf, 0.5, angles.shape)
    # Odd-sized working copy so that turns and mirrors keep the centre pixel (s // 2, s // 2).
    odd = jnp.pad(crops, ((0, 0), (0, 1), (0, 1)))

    def one(c, k, f):
        c = jax.lax.switch(k, [lambda x, q=q: jnp.rot90(x, q) for q in range(4)], c)
        return jnp.where(f, c[:, ::-1], c)[:s, :s]

    out = jax.vmap(one)(odd, turns, flip)
    turned = angles + turns * (math.pi / 2)
    return out, wrap_half_pi(jnp.where(flip, -turned, turned))


# ---------------------------------------------------------------------------------------
# Loss and decoding


@struct.dataclass
class AttemptLabels:
    """What an executed attempt teaches, per crop (N,)."""

    success: jax.Array  # float 0/1
    angle: jax.Array  # radians, planner convention
    width: jax.Array  # metres commanded


def centre_outputs(maps: jax.Array) -> jax.Array:
    """(N, S, S, 4) maps -> (N, 4) at the crops' centre pixel (the attempted grasp)."""
    c = maps.shape[1] // 2
    return maps[:, c, c, :]


def apply_centre(model: DenseModel, crops: jax.Array) -> jax.Array:
    """(N, S, S) square height crops -> (N, 4): ``centre_outputs(apply(model, crops))``
    (the same numbers to float rounding), at about a fifth of the arithmetic: what
    training and its held-out figures read."""
    n, h, w = crops.shape
    if h != w:
        raise ValueError(f"apply_centre takes square crops, got {h} x {w}")
    m = model.multiple
    padded = jnp.pad(crops, ((0, 0), (0, -h % m), (0, -w % m)))
    return model.net.apply({"params": model.params}, padded, centre=h // 2)


def loss_fn(outputs: jax.Array, labels: AttemptLabels, stroke_m: float, angle_weight=1.0, width_weight=1.0) -> jax.Array:
    """Mean loss of (N, 4) centre outputs: BCE of the success logit on every attempt; squared
    errors of (cos 2t, sin 2t) and of the opening fraction on the successful ones."""
    logit, c2, s2, w = (outputs[:, i] for i in range(4))
    bce = jnp.mean(optax.sigmoid_binary_cross_entropy(logit, labels.success))
    ok = labels.success
    n_ok = jnp.maximum(jnp.sum(ok), 1.0)
    angle_err = (c2 - jnp.cos(2 * labels.angle)) ** 2 + (s2 - jnp.sin(2 * labels.angle)) ** 2
    width_err = (w - labels.width / stroke_m) ** 2
    return bce + (angle_weight * jnp.sum(ok * angle_err) + width_weight * jnp.sum(ok * width_err)) / n_ok


def decode_angle(cos2t, sin2t):
    """(cos 2t, sin 2t) -> t, radians in [-pi/2, pi/2)."""
    return wrap_half_pi(0.5 * jnp.arctan2(sin2t, cos2t))


def input_stride(model: DenseModel, fx: float) -> int:
    """Integer subsampling that brings a camera of focal length ``fx`` (pixels) closest to
    the training camera's pixel scale."""
    return max(1, int(round(float(fx) / model.train_fx)))


def plan_dense(model: DenseModel, depth, segmentation, config, min_height_m: float = 0.005):
    """The grasp of highest predicted success on any object pixel of one image.

    Args:
      model: a trained :class:`DenseModel`.
      depth: (H, W) metres along the optical axis (0 or non-finite = no reading).
      segmentation: (H, W) int, 0 = background; only pixels with a label > 0 standing at
        least ``min_height_m`` above the table are candidates.
      config: the :class:`idt_jax.planner.PlannerConfig` of the camera (intrinsics, stroke,
        insertion and clearances).

    Returns a :class:`idt_jax.planner.Grasp` (branch 2, free_ratio 0; ``quality`` is the
    predicted success probability). ``valid`` is False, reason ``empty_mask``, when no
    pixel is a candidate. Raises ValueError for the inputs the planner refuses (an image
    of another size than the config's camera, integer or millimetre depth).
    """
    # The planner's input checks: shapes, the config's camera, depth in metres.
    planner._check_images(depth, segmentation, "segmentation", config)
    stride = input_stride(model, config.intrinsics.fx)
    depth = jnp.asarray(depth, jnp.float32)
    background = planner.estimate_background(depth, config)
    d, seg = depth[::stride, ::stride], jnp.asarray(segmentation)[::stride, ::stride]
    heights = heights_of_depth(d, background)
    maps = apply(model, heights[None])[0]
    candidate = (seg > 0) & valid_depth(d) & (heights >= min_height_m / HEIGHT_SCALE_M)
    score = jnp.where(candidate, maps[..., 0], -jnp.inf)
    flat = jnp.argmax(score.reshape(-1))
    vi, ui = flat // d.shape[1], flat % d.shape[1]
    out = maps[vi, ui]
    top = d[vi, ui]
    tip = proposals_lib.finger_tip_depth(top, background, config)
    valid = jnp.any(candidate)
    f = jnp.float32(stride)
    return planner.Grasp(
        u=ui.astype(jnp.float32) * f,
        v=vi.astype(jnp.float32) * f,
        angle=decode_angle(out[1], out[2]),
        width=jnp.clip(out[3], 0.0, 1.0) * config.gripper_stroke_m,
        depth=tip,
        surface_depth=top,
        quality=jax.nn.sigmoid(out[0]),
        valid=valid,
        branch=jnp.int32(2),
        reason=jnp.where(valid, planner.REASON["ok"], planner.REASON["empty_mask"]).astype(jnp.int32),
        free_ratio=jnp.float32(0.0),
    )


# ---------------------------------------------------------------------------------------
# Model files


def save_model(path, model: DenseModel, metadata: dict | None = None) -> None:
    """Writes ``<path>.msgpack`` and ``<path>.json`` (architecture, metadata, SHA-256)."""
    model_files.save(path, model.params, model.architecture(), metadata)


def load_model(path) -> tuple[DenseModel, dict]:
    """Reads a model written by :func:`save_model` (errors as :func:`model_files.load`)."""

    def template(arch, key):
        if arch.get("kind") != "dense":
            raise ValueError(f"not a dense grasp network: architecture {arch}")
        return init(key, tuple(arch["features"]), tuple(arch["kernels"]), float(arch["train_fx"]))

    return model_files.load(path, template, what="dense grasp network")


SHIPPED = ("ggcnn",)


def load_pretrained(name: str = "ggcnn") -> DenseModel:
    """The dense network shipped in ``idt_jax/weights`` (trained by ``configs/dense.py``)."""
    model, _ = _load_shipped(name)
    return model


def pretrained_metadata(name: str = "ggcnn") -> dict:
    """Training config, data summary, held-out figures and provenance of the shipped weights."""
    return _load_shipped(name)[1]


def _load_shipped(name: str):
    if name not in SHIPPED:
        raise ValueError(f"no shipped dense network named {name!r}; shipped: {SHIPPED}")
    path = model_files.WEIGHTS_DIR / name
    if not path.with_suffix(".msgpack").is_file():
        raise model_files.CheckpointError(
            f"the {name!r} weights are not in this checkout ({path}.msgpack): train them with "
            "`python train.py --config configs/dense.py` and pass the model in "
            "(policies.dense_policy(context, model=dense.load_model(workdir + '/model')[0]))"
        )
    return load_model(path)
