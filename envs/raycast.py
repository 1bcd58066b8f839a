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

import math
from typing import NamedTuple

import jax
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


def _frames(geom_xmat, geom_xpos, ids, origin):
    """Rotations (G, 3, 3) of the geoms ``ids`` and the ray origin in each one's frame (G, 3)."""
    R = geom_xmat[ids].reshape(-1, 3, 3)
    return R, jnp.einsum("gji,gj->gi", R, origin - geom_xpos[ids])  # R^T (origin - pos)


def _keep_nearer(best_t, best_id, t, geom):
    """The running nearest hit per ray, updated where ``t`` is nearer."""
    closer = t < best_t
    return jnp.where(closer, t, best_t), jnp.where(closer, geom, best_id)


def _nearest_of_type(geom_type, ids, geom_size, geom_xpos, geom_xmat, origin, dirs):
    """Rays ``dirs`` (R, 3) against the geoms ``ids``, all of ``geom_type`` -> (nearest t
    (R,), +inf where none is hit; its geom id (R,) int32)."""
    R, o = _frames(geom_xmat, geom_xpos, ids, origin)
    d = jnp.einsum("rj,gji->gri", dirs, R)  # R^T dir, for every ray
    t = _INTERSECT[geom_type](o, d, geom_size[ids])  # (G, R)
    return jnp.min(t, 0), jnp.asarray(ids, jnp.int32)[jnp.argmin(t, 0)]


def cast(cands: Candidates, geom_size, geom_xpos, geom_xmat, origin, dirs):
    """Rays from ``origin`` (3,) along ``dirs`` (R, 3) against the candidate geoms ->
    (distance (R,) in units of each direction's length, -1 for no hit; geom id (R,) int32,
    -1 for no hit). ``geom_size`` (ngeom, 3), ``geom_xpos`` (ngeom, 3) and ``geom_xmat``
    (ngeom, 9) or (ngeom, 3, 3) are the world's (an ``mjx.Model``'s and ``mjx.Data``'s
    fields). Pure; vmap it over worlds."""
    best_t = jnp.full(dirs.shape[:1], jnp.inf, dirs.dtype)
    best_id = jnp.full(dirs.shape[:1], -1, jnp.int32)
    for geom_type, ids in cands.ids.items():
        nearest = _nearest_of_type(geom_type, ids, geom_size, geom_xpos, geom_xmat, origin, dirs)
        best_t, best_id = _keep_nearer(best_t, best_id, *nearest)
    hit = jnp.isfinite(best_t)
    return jnp.where(hit, best_t, -1.0), jnp.where(hit, best_id, -1)


# ---------------------------------------------------------------------------- culling
#
# Most rays pass near few geoms. ``cast_culled`` groups the rays into tiles (a square of
# pixels), bounds each tile's rays by a cone and each geom by a sphere, and tests each ray
# only against the first ``k`` geoms of each type whose sphere meets its tile's cone.
# Shapes stay fixed (``k`` per type and tile), so a tile that meets more geoms of a type
# than ``k`` overflows; up to ``recast_tiles`` overflowed tiles per image are cast again
# against every candidate (the dense caster), and any beyond that come back as holes
# (distance -1, geom -1, as a depth camera's dropouts), counted, never wrong pixels.

SPARE_SIZE_M = 0.0011  # a slot's spare geom has every size 1 mm and sits inside its object
# Geoms tested per tile and type in the first pass. On 1024 dense five-object exp2 scenes
# at 320 x 240 with 8-pixel tiles (of 1200 per image) this budget overflowed in 826 tiles,
# at most 28 in one image (bench/results/2026-12-22_h100_bench_raycast/); raising it costs
# every tile, the recast below costs only a fixed few.
CULL_K = {SPHERE: 4, CAPSULE: 4, BOX: 8}
# Overflowed tiles per image cast again against every candidate: over twice the most seen
# in one image there. Its cost is fixed (shapes are static): in the exp2 env at 320 x 240
# 64 x 64 rays against all 51 candidates (209k ray-geom tests) beside the first pass's
# 76,800 rays against at most 17 each (1.31M), about a sixth more.
RECAST_TILES = 64


class Tiles(NamedTuple):
    """Rays grouped in square tiles (static): ``order`` (T * P,) indices into the image's
    row-major rays, tile by tile; ``axis`` (T, 3) unit cone axes; ``half_angle`` (T,)
    radians, the largest angle between a tile's axis and its rays."""

    order: np.ndarray
    axis: np.ndarray
    half_angle: np.ndarray
    pixels: int


def make_tiles(dirs, height: int, width: int, tile: int) -> Tiles:
    """``dirs`` (height * width, 3) row-major ray directions -> tiles of ``tile`` x ``tile``
    pixels; raises ValueError unless ``tile`` divides both sides."""
    if tile < 1 or height % tile or width % tile:
        raise ValueError(f"camera tile {tile} must divide the image {width} x {height}")
    idx = np.arange(height * width).reshape(height // tile, tile, width // tile, tile).transpose(0, 2, 1, 3)
    order = idx.reshape(-1, tile * tile)
    d = np.asarray(dirs, np.float64)[order]
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    axis = d.mean(1)
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    half = np.arccos(np.clip(np.einsum("tpi,ti->tp", d, axis), -1.0, 1.0)).max(1)
    return Tiles(order.reshape(-1), axis.astype(np.float32), (half + 1e-6).astype(np.float32), tile * tile)


def _bounding_radius(geom_type, size):
    if geom_type == SPHERE:
        return size[:, 0]
    if geom_type == CAPSULE:
        return size[:, 0] + size[:, 1]
    return jnp.linalg.norm(size, axis=-1)  # box


def _spare(geom_type, size):
    n = {SPHERE: 1, CAPSULE: 2, BOX: 3}[geom_type]
    return jnp.all(size[:, :n] <= SPARE_SIZE_M, -1)


def checked_passes(chunks: int, count: int, unit: str) -> int:
    """``chunks`` if it splits ``count`` items (``unit`` names them) into equal passes; else a
    ValueError naming the nearest counts that do. No fallback to one pass: that would cast
    every ray of every world at once, the memory the passes exist to bound."""
    if chunks < 1:
        raise ValueError(f"the number of passes must be >= 1, got {chunks}")
    if count % chunks:
        divisors = [d for d in range(1, count + 1) if count % d == 0]
        below = max(d for d in divisors if d <= chunks)
        above = min((d for d in divisors if d >= chunks), default=count)
        raise ValueError(f"{chunks} passes must divide the {count} {unit}; e.g. {below} or {above}")
    return chunks


def cast_culled(cands: Candidates, geom_size, geom_xpos, geom_xmat, origin, dirs, tiles: Tiles, k: dict, chunks: int = 1,
                recast_tiles: int = RECAST_TILES):
    """As :func:`cast`, with each tile's rays tested only against the geoms near it.

    ``dirs`` (R, 3) the image's row-major directions (those ``tiles`` was made from);
    ``k``: geoms tested per tile, per type (``{SPHERE: 4, CAPSULE: 4, BOX: 8}``; planes are
    always tested); ``chunks``: the tiles are cast in that many sequential passes (memory
    at many worlds; it must divide the tile count: a ValueError names the nearest that
    do); ``recast_tiles``: up to this many tiles that met more geoms than ``k`` are cast
    again against every candidate (the first ones in tile order; 0: none). -> (distance
    (R,), geom id (R,), tiles left as holes (int32 scalar): the overflowed tiles beyond
    ``recast_tiles``, whose pixels are -1 / -1)."""
    geom_size, geom_xpos, geom_xmat, dirs = (jnp.asarray(x) for x in (geom_size, geom_xpos, geom_xmat, dirs))
    n_tiles = tiles.axis.shape[0]
    chunks = checked_passes(int(chunks), n_tiles, "tiles")
    tile_dirs = dirs[tiles.order].reshape(n_tiles, tiles.pixels, 3)
    axis, half_angle = jnp.asarray(tiles.axis), jnp.asarray(tiles.half_angle)
    # Per geom, once per image: bounding sphere as seen from the origin, frame, spare flag.
    near = {}
    for geom_type, ids in cands.ids.items():
        if geom_type == PLANE:
            continue
        size = geom_size[ids]
        to_centre = geom_xpos[ids] - origin
        dist = jnp.linalg.norm(to_centre, axis=-1)
        radius = _bounding_radius(geom_type, size)
        angular = jnp.where(dist > radius, jnp.arcsin(jnp.clip(radius / jnp.maximum(dist, 1e-9), 0.0, 1.0)), jnp.pi)
        unit = to_centre / jnp.maximum(dist, 1e-9)[:, None]
        R, local_origin = _frames(geom_xmat, geom_xpos, ids, origin)
        near[geom_type] = (unit, angular, ~_spare(geom_type, size), R, local_origin, size)

    def one_pass(part):
        tdirs, taxis, thalf = part
        n = tdirs.shape[0]
        best_t = jnp.full((n, tiles.pixels), jnp.inf, dirs.dtype)
        best_id = jnp.full((n, tiles.pixels), -1, jnp.int32)
        overflow = jnp.zeros(n, bool)
        for geom_type, ids in cands.ids.items():
            if geom_type == PLANE:  # the table: every ray
                t, g = _nearest_of_type(PLANE, ids, geom_size, geom_xpos, geom_xmat, origin, tdirs.reshape(-1, 3))
                best_t, best_id = _keep_nearer(best_t, best_id, t.reshape(n, -1), g.reshape(n, -1))
                continue
            unit, angular, real, R, local_origin, size = near[geom_type]
            meets = jnp.arccos(jnp.clip(taxis @ unit.T, -1.0, 1.0)) <= thalf[:, None] + angular[None]
            meets &= real[None]
            g_count = len(ids)
            kk = min(int(k[geom_type]), g_count)
            overflow |= jnp.sum(meets, -1) > kk
            _, pick = jax.lax.top_k(jnp.where(meets, g_count - jnp.arange(g_count), 0), kk)  # the first kk that meet
            picked = jnp.take_along_axis(meets, pick, -1)
            d = jnp.einsum("tpj,tkji->tkpi", tdirs, R[pick])
            t = _INTERSECT[geom_type](local_origin[pick].reshape(-1, 3), d.reshape(-1, tiles.pixels, 3), size[pick].reshape(-1, 3))
            t = jnp.where(picked[..., None], t.reshape(n, kk, -1), jnp.inf)
            gid = jnp.take_along_axis(jnp.asarray(ids, jnp.int32)[pick], jnp.argmin(t, 1), 1)
            best_t, best_id = _keep_nearer(best_t, best_id, jnp.min(t, 1), gid)
        return best_t, best_id, overflow

    parts = (tile_dirs, axis, half_angle)
    if chunks > 1:
        split = lambda x: x.reshape(chunks, n_tiles // chunks, *x.shape[1:])
        best_t, best_id, overflow = jax.lax.map(one_pass, tuple(split(x) for x in parts))
        best_t, best_id, overflow = best_t.reshape(n_tiles, -1), best_id.reshape(n_tiles, -1), overflow.reshape(-1)
    else:
        best_t, best_id, overflow = one_pass(parts)
    if recast_tiles > 0:
        best_t, best_id, overflow = _recast_overflowed(cands, geom_size, geom_xpos, geom_xmat, origin, tile_dirs, best_t,
                                                       best_id, overflow, min(int(recast_tiles), n_tiles), chunks)
    hit = jnp.isfinite(best_t) & ~overflow[:, None]
    dist = jnp.where(hit, best_t, -1.0).reshape(-1)
    geom = jnp.where(hit, best_id, -1).reshape(-1)
    inverse = np.argsort(tiles.order)
    return dist[inverse], geom[inverse], jnp.sum(overflow).astype(jnp.int32)


def _recast_overflowed(cands, geom_size, geom_xpos, geom_xmat, origin, tile_dirs, best_t, best_id, overflow, m, chunks):
    """The first ``m`` overflowed tiles cast with :func:`cast` (every candidate), written
    over the first pass's; -> (best_t, best_id, overflow) with those tiles resolved."""
    n_tiles, pixels = best_t.shape
    # Unused entries point past the last tile: their gather clamps (values unused) and
    # their scatter is dropped, so no tile is written twice.
    idx = jnp.nonzero(overflow, size=m, fill_value=n_tiles)[0]
    rays = tile_dirs[jnp.minimum(idx, n_tiles - 1)]  # (m, P, 3)

    def dense(part):
        t, g = cast(cands, geom_size, geom_xpos, geom_xmat, origin, part.reshape(-1, 3))
        return jnp.where(g >= 0, t, jnp.inf).reshape(part.shape[:2]), g.reshape(part.shape[:2])

    passes = math.gcd(m, max(int(chunks), 1))  # as the first pass: bounded memory at many worlds
    if passes > 1:
        t, g = jax.lax.map(dense, rays.reshape(passes, m // passes, pixels, 3))
        t, g = t.reshape(m, pixels), g.reshape(m, pixels)
    else:
        t, g = dense(rays)
    return (best_t.at[idx].set(t, mode="drop"), best_id.at[idx].set(g, mode="drop"),
            overflow.at[idx].set(False, mode="drop"))
