"""Questions about one world's contacts that work under both of MJX's implementations.

MJX's JAX implementation gives each world a fixed-size contact list (``d._impl.contact``:
``ncon`` rows, unused ones far apart), so inside the per-world (vmapped) function a
question about "this world's contacts" is a reduction over that list. MJX's Warp
implementation instead pools the contacts of every world of the batch in one list
(``contact__*`` fields of ``naconmax`` rows, ``contact__worldid`` saying whose each is,
``nacon`` rows in use) that stays unbatched under ``vmap``: every world would see all of
them. :func:`reduce_contacts` hides the difference: under Warp it is a
``jax.custom_batching.custom_vmap`` whose batched rule reduces the pool once, per world
(``segment_*`` over ``contact__worldid``), instead of once per world over the whole pool.

Limits of the Warp path: one level of ``vmap`` over worlds (nested vmaps would number the
worlds differently from ``contact__worldid``; the rule refuses a batched pool), and the
values computed per contact may use only the contact's geoms, its distance and per-world
scalars (``world_args``), not per-world tables.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
from mujoco import mjx

REDUCTIONS = ("any", "sum", "min", "max")


def is_warp(d: mjx.Data) -> bool:
    return hasattr(d._impl, "contact__dist")


def _identity(reduction, dtype):
    """What a world without contacts gets: False, 0, the dtype's largest / smallest value."""
    if reduction in ("any", "sum"):
        return jnp.zeros((), dtype)
    big = jnp.inf if jnp.issubdtype(dtype, jnp.floating) else jnp.iinfo(dtype).max
    return jnp.asarray(big if reduction == "min" else -big, dtype)


def _reduce(values, valid, reduction):
    values = jnp.where(valid, values, _identity(reduction, values.dtype))
    return {"any": jnp.any, "sum": jnp.sum, "min": jnp.min, "max": jnp.max}[reduction](values, axis=0)


def _segment_reduce(values, valid, segment, n, reduction):
    values = jnp.where(valid, values, _identity(reduction, values.dtype))
    segment = jnp.where(valid, segment, n)  # unused rows go to a discarded extra segment
    if reduction == "any":
        return jax.ops.segment_max(values.astype(jnp.int32), segment, n + 1)[:n] > 0
    op = {"sum": jax.ops.segment_sum, "min": jax.ops.segment_min, "max": jax.ops.segment_max}[reduction]
    return op(values, segment, n + 1)[:n]


def reduce_contacts(d: mjx.Data, value: Callable, reduction: str, *world_args):
    """Reduces ``value(geom1, geom2, dist, *world_args)`` over the contacts of this world.

    ``value`` is elementwise: it gets one contact's geom ids (int32 scalars), its signed
    distance (metres, < 0 = penetrating) and this world's ``world_args`` (scalars), and
    returns a scalar (bool for ``"any"``). ``reduction``: one of :data:`REDUCTIONS`; a
    world without contacts gets False / 0 / the dtype's largest (min) or smallest (max)
    value (+-inf for floats). Call it inside the per-world function (vmapped over worlds,
    or on one world)."""
    if reduction not in REDUCTIONS:
        raise ValueError(f"reduction must be one of {REDUCTIONS}, got {reduction!r}")
    per_contact = jax.vmap(value, in_axes=(0, 0, 0) + (None,) * len(world_args))
    if not is_warp(d):
        c = d._impl.contact
        values = per_contact(c.geom[:, 0], c.geom[:, 1], c.dist, *world_args)
        return _reduce(values, jnp.ones(values.shape[:1], bool), reduction)

    impl = d._impl
    n_pool = impl.contact__dist.shape[0]

    # ``d.time`` goes in unused: JAX calls a custom_vmap rule only where some input is
    # batched, and the pool never is (without it a question with no per-world arguments
    # gave every world world 0's answer).
    @jax.custom_batching.custom_vmap
    def pooled(time, geom, dist, worldid, nacon, *args):  # one world: the pool is world 0's
        del time
        valid = (jnp.arange(n_pool) < nacon[0]) & (worldid == 0)
        return _reduce(per_contact(geom[:, 0], geom[:, 1], dist, *args), valid, reduction)

    @pooled.def_vmap
    def _batched(axis_size, in_batched, time, geom, dist, worldid, nacon, *args):
        del time
        if any(in_batched[1:5]):
            raise NotImplementedError(
                "envs.contacts under MJX-Warp: the contact pool is batched here, i.e. the "
                "function is vmapped more than once; vmap the per-world function once, over worlds"
            )
        args = [a if b else jnp.broadcast_to(a, (axis_size,) + jnp.shape(a)) for a, b in zip(args, in_batched[5:])]
        world = jnp.clip(worldid, 0, axis_size - 1)
        values = jax.vmap(value)(geom[:, 0], geom[:, 1], dist, *[a[world] for a in args])
        valid = (jnp.arange(n_pool) < nacon[0]) & (worldid < axis_size)
        return _segment_reduce(values, valid, worldid, axis_size, reduction), True

    return pooled(d.time, impl.contact__geom, impl.contact__dist, impl.contact__worldid, impl.nacon, *world_args)


def penetrating_count(d: mjx.Data) -> jax.Array:
    """int32: how many of this world's contacts penetrate (dist < 0): the ones that carry force."""
    return reduce_contacts(d, lambda g1, g2, dist: (dist < 0).astype(jnp.int32), "sum")
