"""A ray caster for the clutter env's camera that tests only the geoms a camera ray can see.

``mjx.ray`` is general: for every ray it maps the ray into the frame of every geom of the
model (the robot's included, which the camera's geom groups then discard) and tests each
kept geom. The clutter env's camera sees the table and the objects' slot geoms only, and
all of its rays start at one point. This caster therefore

- maps the shared origin into each candidate geom's frame once per image, not once per ray;
- maps all ray directions into a geom's frame with one (R, 3) x (3, 3) product;
- tests only the candidates (the table plane and the slots' template geoms), grouped by
  their static type (plane, sphere, capsule, box), with closed-form intersections.

Distances are along each direction vector (the env's directions have unit z in the
camera frame, so the distance is the depth), -1 where nothing is hit, as ``mjx.ray``
returns them. Geometry follows MuJoCo's conventions: a plane is z = 0 of its frame,
infinite where its size is 0, seen from its front (+z) side only; a sphere has radius ``size[0]``; a
capsule runs along its z axis with radius ``size[0]`` and half-length ``size[1]``; a box has
half-sizes ``size[:3]``. A ray starting inside a geom does not see that geom (the camera is
outside every geom). ``tests/test_raycast.py`` compares it with ``mjx.ray`` image by image.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import mujoco
import numpy as np

PLANE, SPHERE, CAPSULE, BOX = (int(t) for t in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_SPHERE,
                                               mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_BOX))
SUPPORTED = (PLANE, SPHERE, CAPSULE, BOX)
_TINY = 1e-12


class Candidates(NamedTuple):
    """The geoms a caster tests, grouped by type: ``ids[t]`` (static numpy int arrays of
    geom ids) for each supported type ``t`` that has any."""

    ids: dict


def candidates(model: mujoco.MjModel, geom_ids) -> Candidates:
    """Groups ``geom_ids`` by type; raises ValueError on a type this caster cannot test."""
    geom_ids = np.asarray(geom_ids, int)
    types = np.asarray(model.geom_type)[geom_ids]
    unknown = sorted(set(types.tolist()) - set(SUPPORTED))
    if unknown:
        names = [mujoco.mjtGeom(t).name for t in unknown]
        raise ValueError(f"raycast supports plane, sphere, capsule and box geoms, not {names}")
    return Candidates({t: geom_ids[types == t] for t in SUPPORTED if np.any(types == t)})


def _plane(o, d, size):
    """o (G, 3) local origins, d (G, R, 3) local directions, size (G, 3) -> t (G, R)."""
    toward = d[..., 2] <= -_TINY  # only the front face (+z side) is seen
    t = -o[:, None, 2] / jnp.where(toward, d[..., 2], -1.0)
    p = o[:, None, :2] + t[..., None] * d[..., :2]
    half = size[:, None, :2]
    inside = jnp.all((half <= 0) | (jnp.abs(p) <= half), -1)
    return jnp.where(toward & (t >= 0) & inside, t, jnp.inf)


def _sphere_t(o, d, r):
    """Nearest t >= 0 where o + t d meets the sphere of radius r about the origin (inf if none).
    o (..., 3), d (..., 3), r (...)."""
    a = jnp.sum(d * d, -1)
    b = jnp.sum(o * d, -1)
    c = jnp.sum(o * o, -1) - r * r
    disc = b * b - a * c
    t = (-b - jnp.sqrt(jnp.maximum(disc, 0.0))) / a
    return jnp.where((disc >= 0) & (c > 0) & (t >= 0), t, jnp.inf)


def _sphere(o, d, size):
    return _sphere_t(o[:, None], d, size[:, None, 0])


def _capsule(o, d, size):
    r, h = size[:, None, 0], size[:, None, 1]
    o = jnp.broadcast_to(o[:, None], d.shape)
    # The side: the infinite cylinder x^2 + y^2 = r^2, kept where |z| <= h.
    a = d[..., 0] ** 2 + d[..., 1] ** 2
    b = o[..., 0] * d[..., 0] + o[..., 1] * d[..., 1]
    c = o[..., 0] ** 2 + o[..., 1] ** 2 - r * r
    disc = b * b - a * c
    t_side = (-b - jnp.sqrt(jnp.maximum(disc, 0.0))) / jnp.where(a < _TINY, 1.0, a)
    z = o[..., 2] + t_side * d[..., 2]
    side = jnp.where((a >= _TINY) & (disc >= 0) & (c > 0) & (t_side >= 0) & (jnp.abs(z) <= h), t_side, jnp.inf)
    # The two end caps: spheres of radius r at z = +-h.
    cap = jnp.stack([jnp.zeros_like(h), jnp.zeros_like(h), h], -1)
    top = _sphere_t(o - cap, d, r)
    bottom = _sphere_t(o + cap, d, r)
    return jnp.minimum(side, jnp.minimum(top, bottom))


def _box(o, d, size):
    half = size[:, None, :3]
    o = o[:, None]
    safe = jnp.where(jnp.abs(d) < _TINY, jnp.where(d < 0, -_TINY, _TINY), d)
    t1, t2 = (-half - o) / safe, (half - o) / safe
    # A direction parallel to a slab: inside the slab, any t; outside, none.
    parallel = jnp.abs(d) < _TINY
    in_slab = jnp.abs(o) <= half
    t_lo = jnp.where(parallel, jnp.where(in_slab, -jnp.inf, jnp.inf), jnp.minimum(t1, t2))
    t_hi = jnp.where(parallel, jnp.where(in_slab, jnp.inf, -jnp.inf), jnp.maximum(t1, t2))
    near, far = jnp.max(t_lo, -1), jnp.min(t_hi, -1)
    return jnp.where((near <= far) & (near >= 0), near, jnp.inf)


_INTERSECT = {PLANE: _plane, SPHERE: _sphere, CAPSULE: _capsule, BOX: _box}


def cast(cands: Candidates, geom_size, geom_xpos, geom_xmat, origin, dirs):
    """Rays from ``origin`` (3,) along ``dirs`` (R, 3) against the candidate geoms ->
    (distance (R,) in units of each direction's length, -1 for no hit; geom id (R,) int32,
    -1 for no hit). ``geom_size`` (ngeom, 3), ``geom_xpos`` (ngeom, 3) and ``geom_xmat``
    (ngeom, 9) or (ngeom, 3, 3) are the world's (an ``mjx.Model``'s and ``mjx.Data``'s
    fields). Pure; vmap it over worlds."""
    best_t = jnp.full(dirs.shape[:1], jnp.inf, dirs.dtype)
    best_id = jnp.full(dirs.shape[:1], -1, jnp.int32)
    for geom_type, ids in cands.ids.items():
        R = geom_xmat[ids].reshape(-1, 3, 3)
        o = jnp.einsum("gji,gj->gi", R, origin[None] - geom_xpos[ids])  # R^T (origin - pos)
        d = jnp.einsum("rj,gji->gri", dirs, R)  # R^T dir, for every ray
        t = _INTERSECT[geom_type](o, d, geom_size[ids])  # (G, R)
        k = jnp.argmin(t, 0)
        t_min = jnp.min(t, 0)
        closer = t_min < best_t
        best_t = jnp.where(closer, t_min, best_t)
        best_id = jnp.where(closer, jnp.asarray(ids, jnp.int32)[k], best_id)
    hit = jnp.isfinite(best_t)
    return jnp.where(hit, best_t, -1.0), jnp.where(hit, best_id, -1)
