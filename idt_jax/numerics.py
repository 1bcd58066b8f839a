"""Full float32 matrix products where geometry and physics need them.

By default JAX runs float32 dot products on recent NVIDIA GPUs (Ampere, Hopper) with TF32
inputs: a 10-bit mantissa, about 1e-3 relative error per product. That is harmless for the
GPEM network, but not for kinematics, contact dynamics or pixel geometry: on an H100 it made
the UR5's IK self-check (1e-4 m) fail at random and MJX's contact solve go NaN now and then.
(CPUs have no TF32, so this never shows in CPU runs.) Everything in this project that
computes poses, physics or tile areas is traced under :func:`full_precision`.
"""

from __future__ import annotations

import functools

import jax

PRECISION = "highest"
"""``jax.default_matmul_precision`` for geometry and physics (true float32)."""


def full_precision(fn):
    """Decorator: ``fn`` traces its matrix products at float32 precision on every backend.

    The setting is read when the function is traced, so it holds inside an outer ``jit``
    or ``vmap`` that is itself traced at the default precision."""

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        with jax.default_matmul_precision(PRECISION):
            return fn(*args, **kwargs)

    return wrapped
