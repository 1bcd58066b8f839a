"""Synthetic top-down depth scenes for demos and benchmarks (not the MJX environment).

``draw_scene(rng)`` draws 5 objects on a table 0.6 m from a 640 x 480 camera: a bar, a
banana-like arc, a disc and a clamp-like shape, each 3-8 cm tall, at random yaws.
"""

from __future__ import annotations

import math

import numpy as np

H, W = 480, 640
TABLE_DEPTH_M = 0.6
SLOTS = [(140, 130), (330, 120), (510, 140), (200, 340), (460, 350)]


def draw_scene(rng: np.random.Generator, shape=(H, W)):
    """Returns ``(depth (H, W) float32 metres, segmentation (H, W) int32, 0 = table)``."""
    h, w = shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    seg = np.zeros((h, w), np.int32)
    depth = np.full((h, w), TABLE_DEPTH_M, np.float32)
    for i, (cu, cv) in enumerate(SLOTS):
        cu, cv = cu * w / W + rng.uniform(-15, 15), cv * h / H + rng.uniform(-15, 15)
        a = rng.uniform(0, math.pi)
        along = (uu - cu) * math.cos(a) - (vv - cv) * math.sin(a)
        across = (uu - cu) * math.sin(a) + (vv - cv) * math.cos(a)
        kind = i % 4
        if kind == 0:  # a bar
            m = (np.abs(along) < 55) & (np.abs(across) < 18)
        elif kind == 1:  # an arc
            r = np.hypot(uu - cu, vv - (cv + 40))
            m = (np.abs(r - 80) < 12) & (vv < cv + 25)
        elif kind == 2:  # a disc
            m = np.hypot(uu - cu, vv - cv) < 35
        else:  # a clamp-like C
            m = ((np.abs(along) < 50) & (np.abs(across + 25) < 10)) | (
                (np.abs(np.abs(along) - 40) < 10) & (np.abs(across) < 25)
            )
        seg[m & (seg == 0)] = i + 1
        depth[seg == i + 1] = TABLE_DEPTH_M - rng.uniform(0.03, 0.08)
    return depth, seg
