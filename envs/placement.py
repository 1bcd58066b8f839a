"""Scene layout: which objects a scene holds and where they stand, before any physics.

``num_objects`` distinct objects of the set, placed one after another, each touching the
pack at a gap drawn from ``gap_m`` next to an object already placed, at a random yaw; the
candidate closest to the workspace centre among those that keep every gap >= ``gap_m[0]``
and stay inside the workspace wins. Objects are seen from above as their footprint discs
(``objects.ObjectSpec.footprint_discs``: discs that contain the top view, a little
generously), so the true gaps are at least the drawn ones. Pure JAX, jit- and vmap-able;
metres and radians in the world frame (z up, the workspace centred on the origin).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def footprints(specs):
    """Footprint discs of each object, padded to the largest count -> ((n, m, 3) float32
    x, y, radius in the object's frame; (n, m) bool, which are real)."""
    discs = [s.footprint_discs() for s in specs]
    m = max(len(x) for x in discs)
    padded = jnp.asarray(np.stack([np.pad(x, ((0, m - len(x)), (0, 0))) for x in discs]), jnp.float32)
    return padded, jnp.asarray(np.stack([np.arange(m) < len(x) for x in discs]))


def placed_discs(discs, x, y, yaw):
    """One object's (m, 3) footprint discs moved to (x, y) and turned ``yaw`` about z."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.stack([x + c * discs[:, 0] - s * discs[:, 1], y + s * discs[:, 0] + c * discs[:, 1], discs[:, 2]], -1)


def sample_layout(key, discs, disc_ok, *, num_objects, candidates, half_extent_m, gap_m, object_mask=None):
    """A random packed layout.

    Args:
      key: PRNG key.
      discs, disc_ok: :func:`footprints` of the object set (n objects).
      num_objects: objects in the scene (static).
      candidates: spots tried per object after the first (static).
      half_extent_m: (hx, hy) of the workspace rectangle; every disc stays inside.
      gap_m: (min, max) of the drawn gap to the neighbour, metres.
      object_mask: optional (n,) bool, which objects may be drawn.

    Returns:
      slot_object (num_objects,) int32 indices into the set, poses (num_objects, 3) x, y, yaw,
      and () bool: every object found a spot.
    """
    n, k_cand = num_objects, candidates
    hx, hy = half_extent_m
    key_objs, key_first, key_rest = jax.random.split(key, 3)
    # n distinct objects, uniformly among those the mask allows.
    draw = jax.random.uniform(key_objs, (discs.shape[0],))
    if object_mask is not None:
        draw = jnp.where(jnp.asarray(object_mask, bool), draw, 2.0)
    slot_object = jnp.argsort(draw)[:n].astype(jnp.int32)
    m = discs.shape[1]
    placed = jnp.zeros((n, m, 3))
    placed_ok = jnp.zeros((n, m), bool)

    def clearance(d, ok, placed, placed_ok):
        dist = jnp.linalg.norm(d[:, None, None, :2] - placed[None, :, :, :2], axis=-1)
        gap = dist - d[:, None, None, 2] - placed[None, :, :, 2]
        valid = ok[:, None, None] & placed_ok[None]
        return jnp.min(jnp.where(valid, gap, jnp.inf))

    def inside(d, ok):
        out = (jnp.abs(d[:, 0]) + d[:, 2] > hx) | (jnp.abs(d[:, 1]) + d[:, 2] > hy)
        return ~jnp.any(out & ok)

    kf = jax.random.split(key_first, 3)
    x0 = jax.random.uniform(kf[0], (), minval=-0.02, maxval=0.02)
    y0 = jax.random.uniform(kf[1], (), minval=-0.02, maxval=0.02)
    yaw0 = jax.random.uniform(kf[2], (), minval=-jnp.pi, maxval=jnp.pi)
    poses = jnp.zeros((n, 3)).at[0].set(jnp.stack([x0, y0, yaw0]))
    placed = placed.at[0].set(placed_discs(discs[slot_object[0]], x0, y0, yaw0))
    placed_ok = placed_ok.at[0].set(disc_ok[slot_object[0]])
    all_ok = inside(placed[0], placed_ok[0])

    for i in range(1, n):  # n is small and static
        ki = jax.random.split(jax.random.fold_in(key_rest, i), 4)
        obj = slot_object[i]
        anchor = jax.random.randint(ki[0], (k_cand,), 0, i)
        direction = jax.random.uniform(ki[1], (k_cand,), minval=-jnp.pi, maxval=jnp.pi)
        yaw = jax.random.uniform(ki[2], (k_cand,), minval=-jnp.pi, maxval=jnp.pi)
        gap = jax.random.uniform(ki[3], (k_cand,), minval=gap_m[0], maxval=gap_m[1])
        ok = disc_ok[obj]
        obj_discs = discs[obj]

        def candidate(anchor, direction, yaw, gap):
            ax, ay = poses[anchor, 0], poses[anchor, 1]
            ux, uy = jnp.cos(direction), jnp.sin(direction)

            def clear_at(r):
                return clearance(placed_discs(obj_discs, ax + r * ux, ay + r * uy, yaw), ok, placed, placed_ok)

            # Walk out from the anchor until the clearance reaches the drawn gap
            # (bisection on r; clearance grows with r once clear of the pack).
            lo, hi = jnp.float32(0.0), jnp.float32(0.6)

            def bisect(_, lh):
                lo, hi = lh
                mid = 0.5 * (lo + hi)
                far_enough = clear_at(mid) >= gap
                return jnp.where(far_enough, lo, mid), jnp.where(far_enough, mid, hi)

            lo, hi = jax.lax.fori_loop(0, 20, bisect, (lo, hi))
            x, y = ax + hi * ux, ay + hi * uy
            good = (clear_at(hi) >= gap_m[0] - 1e-4) & inside(placed_discs(obj_discs, x, y, yaw), ok)
            return jnp.stack([x, y, yaw]), good

        cand, good = jax.vmap(candidate)(anchor, direction, yaw, gap)
        score = jnp.where(good, jnp.hypot(cand[:, 0], cand[:, 1]), jnp.inf)
        best = jnp.argmin(score)
        pose = cand[best]
        all_ok = all_ok & good[best]
        poses = poses.at[i].set(pose)
        placed = placed.at[i].set(placed_discs(obj_discs, pose[0], pose[1], pose[2]))
        placed_ok = placed_ok.at[i].set(ok)
    return slot_object, poses, all_ok
