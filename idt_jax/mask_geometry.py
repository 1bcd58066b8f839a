"""Geometry of an object mask: PCA major axis, rotated box, free-space ratio (Section 4.1
of the paper, DESIGN.md section 7).

The object frame's x axis is the minor axis, y the major axis; its ``rotation`` is the image
angle of x (radians from +u towards -v). Pixel coordinates are image (u, v) unless stated.
Pure and jit-able.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from idt_jax import tiles as tiles_lib


def frame_axes(rotation):
    """Image-plane (u, v) unit vectors of the object frame's x and y axes."""
    c, s = jnp.cos(rotation), jnp.sin(rotation)
    return jnp.stack([c, -s]), jnp.stack([s, c])


def to_image(center, xy, rotation):
    ex, ey = frame_axes(rotation)
    return center + xy[0] * ex + xy[1] * ey


def masked_min_max(values, mask):
    big = jnp.float32(1e9)
    return jnp.min(jnp.where(mask, values, big)), jnp.max(jnp.where(mask, values, -big))


def pca_rotation(us, vs, mask, n):
    """Mask centroid (u, v) and the rotation whose frame x axis is the minor axis."""
    w = mask.astype(jnp.float32)
    nn = jnp.maximum(n, 1).astype(jnp.float32)
    cu, cv = jnp.sum(w * us) / nn, jnp.sum(w * vs) / nn
    du, dv = us - cu, vs - cv
    cov = jnp.array(
        [[jnp.sum(w * du * du), jnp.sum(w * du * dv)], [jnp.sum(w * du * dv), jnp.sum(w * dv * dv)]]
    ) / nn
    # Closed-form major axis of a 2x2 symmetric matrix (stable for equal eigenvalues).
    major_uv = 0.5 * jnp.arctan2(2 * cov[0, 1], cov[0, 0] - cov[1, 1])  # angle in (u, v) axes
    major = -major_uv  # image convention: from +u towards -v
    # 0 for an isotropic spread (square, disc, octagon: no major axis), 1 for a line.
    anisotropy = jnp.sqrt((cov[0, 0] - cov[1, 1]) ** 2 + 4 * cov[0, 1] ** 2) / jnp.maximum(cov[0, 0] + cov[1, 1], 1e-9)
    return jnp.stack([cu, cv]), major - jnp.pi / 2, anisotropy


# Below this anisotropy (a rectangle's aspect ratio under ~1.16) PCA's axes are numerically
# arbitrary: a square's box could come out at 45 degrees with r_f = 50%. There the box is
# instead the smallest of ISOTROPIC_CANDIDATES orientations (7.5 degree steps).
ISOTROPY_THRESHOLD = 0.15
ISOTROPIC_CANDIDATES = 12


@struct.dataclass
class MaskGeometry:
    """PCA frame and box of a mask (pixels unless stated).

    Attributes:
      centroid: (2,) mask centroid (u, v).
      rotation: () image angle of the minor axis (the object frame's x axis), radians;
        the major axis is at ``rotation + pi/2``. For a nearly isotropic mask (no PCA
        axis; see ``ISOTROPY_THRESHOLD``) the orientation of its smallest box instead.
      box: (4,) xmin, xmax, ymin, ymax of mask pixel centres in the object frame.
      box_center: (2,) image (u, v) of the box centre.
      free_ratio: () r_f = (A_box - A_obj) / A_box * 100, A_box counting whole pixels.
      x, y: (H, W) object-frame coordinates of every pixel.
    """

    centroid: jax.Array
    rotation: jax.Array
    box: jax.Array
    box_center: jax.Array
    free_ratio: jax.Array
    x: jax.Array
    y: jax.Array


def hull_candidates(us, vs, mask):
    """Each row's leftmost and rightmost mask pixel: (2H, 2) points and (2H,) validity.

    Every vertex of the mask's convex hull is one of them, so the extent of the mask along
    any direction (a linear function of (u, v)) is the extent of these 2H points."""
    has = jnp.any(mask, axis=1)
    big = jnp.float32(1e9)
    u_lo = jnp.min(jnp.where(mask, us, big), axis=1)
    u_hi = jnp.max(jnp.where(mask, us, -big), axis=1)
    rows = vs[:, 0]
    points = jnp.concatenate([jnp.stack([u_lo, rows], -1), jnp.stack([u_hi, rows], -1)])
    return points, jnp.concatenate([has, has])


def box_of_points(points, ok, centroid, phi, pixel):
    """Object-frame box (xmin, xmax, ymin, ymax) of points, and its area in whole samples
    (each sample covers ``pixel`` x ``pixel`` image pixels)."""
    x, y = tiles_lib.to_object_frame(points[:, 0], points[:, 1], centroid, phi)
    xmin, xmax = masked_min_max(x, ok)
    ymin, ymax = masked_min_max(y, ok)
    return (xmin, xmax, ymin, ymax), jnp.maximum((xmax - xmin + pixel) * (ymax - ymin + pixel), 1.0)


def window_geometry(us, vs, mask, pixel=1.0) -> MaskGeometry:
    """Geometry of the mask samples at image coordinates (us, vs), ``pixel`` pixels apart."""
    n = jnp.sum(mask)
    centroid, phi, anisotropy = pca_rotation(us, vs, mask, n)
    points, ok = hull_candidates(us, vs, mask)
    steps = phi + jnp.arange(ISOTROPIC_CANDIDATES) * (0.5 * jnp.pi / ISOTROPIC_CANDIDATES)
    areas = jax.vmap(lambda p: box_of_points(points, ok, centroid, p, pixel)[1])(steps)
    phi = jnp.where(anisotropy < ISOTROPY_THRESHOLD, steps[jnp.argmin(areas)], phi)
    (xmin, xmax, ymin, ymax), a_box = box_of_points(points, ok, centroid, phi, pixel)
    x, y = tiles_lib.to_object_frame(us, vs, centroid, phi)
    free_ratio = jnp.clip((a_box - n * pixel * pixel) / a_box * 100.0, 0.0, 100.0)
    box_center = to_image(centroid, jnp.stack([(xmin + xmax) / 2, (ymin + ymax) / 2]), phi)
    return MaskGeometry(centroid, phi, jnp.stack([xmin, xmax, ymin, ymax]), box_center, free_ratio, x, y)


def mask_geometry(mask) -> MaskGeometry:
    """PCA major axis, rotated box and free-space ratio of an (H, W) bool mask."""
    mask = jnp.asarray(mask, bool)
    vs, us = jnp.meshgrid(
        jnp.arange(mask.shape[0], dtype=jnp.float32), jnp.arange(mask.shape[1], dtype=jnp.float32), indexing="ij"
    )
    return window_geometry(us, vs, mask)
