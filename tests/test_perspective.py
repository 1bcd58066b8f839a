"""Objects far off the optical axis, seen in perspective: a perspective camera sees the side
of a tall object that faces the axis, and a pixel's ray moves outward with depth. The tool
centre point the planner commands must still land on the object's axis, with both pads
clear of it. Depth images come from an exact NumPy ray caster (no MJX): fast."""

import math

import numpy as np
import pytest

from idt_jax import camera, planner
from idt_jax.planner import PlannerConfig

K = camera.Intrinsics()
TABLE = 0.60  # camera height above the table, metres
T_WORLD_CAMERA = np.asarray(camera.look_down_extrinsics([0.0, 0.0, TABLE]))
VV, UU = np.mgrid[0 : K.height, 0 : K.width].astype(np.float64)
RAY_X, RAY_Y = (UU - K.cx) / K.fx, (VV - K.cy) / K.fy  # camera-frame ray per pixel, z = 1


def cylinder_depth(x0, y0, radius, height):
    """Depth (along z) and mask of an upright cylinder standing on the table, its axis at
    camera-frame (x0, y0): the nearest hit of the top disc or the side wall."""
    z_top = TABLE - height
    on_top = (RAY_X * z_top - x0) ** 2 + (RAY_Y * z_top - y0) ** 2 <= radius**2
    # Side wall: |ray(z) - axis| = radius, a quadratic in z; its nearer root within the wall.
    a = RAY_X**2 + RAY_Y**2
    b = -2 * (RAY_X * x0 + RAY_Y * y0)
    c = x0**2 + y0**2 - radius**2
    disc = b**2 - 4 * a * c
    z_wall = (-b - np.sqrt(np.maximum(disc, 0))) / np.maximum(2 * a, 1e-12)
    on_wall = (disc >= 0) & (z_wall >= z_top) & (z_wall <= TABLE)
    depth = np.full(RAY_X.shape, TABLE)
    depth = np.where(on_wall, z_wall, depth)
    depth = np.where(on_top, z_top, depth)
    return depth.astype(np.float32), on_top | on_wall


def box_depth(x0, y0, half_x, half_y, height, yaw):
    """Depth and mask of a box on the table, centre at camera-frame (x0, y0), rotated by
    ``yaw`` about the camera axis: the nearest slab entry of each pixel's ray."""
    c, s = math.cos(yaw), math.sin(yaw)
    # The ray in the box frame: origin (ox, oy, 0), direction (dx, dy, 1).
    ox, oy = -(c * x0 + s * y0), -(-s * x0 + c * y0)
    dx, dy = c * RAY_X + s * RAY_Y, -s * RAY_X + c * RAY_Y
    z_near = np.full(RAY_X.shape, TABLE - height)
    z_far = np.full(RAY_X.shape, TABLE)
    for o, d, h in ((ox, dx, half_x), (oy, dy, half_y)):
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-h - o) / d, (h - o) / d
        z_near = np.maximum(z_near, np.minimum(t1, t2))
        z_far = np.minimum(z_far, np.maximum(t1, t2))
    hit = z_near <= z_far
    return np.where(hit, z_near, TABLE).astype(np.float32), hit


def commanded(depth, mask, method):
    g = planner.plan_grasp(depth, mask, method=method)
    assert bool(g.valid), (method, g.reason_name())
    pose = planner.grasp_pose(g, PlannerConfig(), T_WORLD_CAMERA)
    return g, np.asarray(pose.position, np.float64), float(pose.yaw)


def world_xy(x_cam, y_cam):
    return (T_WORLD_CAMERA[:3, :3] @ np.array([x_cam, y_cam, TABLE]) + T_WORLD_CAMERA[:3, 3])[:2]


OFF_AXIS = [(0.15, 0.0), (0.0, -0.13), (-0.12, 0.10)]  # camera-frame metres


@pytest.mark.parametrize("method", planner.METHODS)
@pytest.mark.parametrize("x0, y0", OFF_AXIS)
@pytest.mark.slow
def test_tall_cylinder_off_axis_gets_its_axis_and_free_pads(method, x0, y0):
    radius, height = 0.033, 0.10  # a soup can
    depth, mask = cylinder_depth(x0, y0, radius, height)
    g, tcp, yaw = commanded(depth, mask, method)
    offset = tcp[:2] - world_xy(x0, y0)
    closing = np.array([math.cos(yaw), math.sin(yaw)])
    along, across = offset @ closing, offset @ np.array([-closing[1], closing[0]])
    assert np.hypot(along, across) < 0.003, (method, 1000 * along, 1000 * across)
    # The disc's extent along the closing line within the pad's breadth, about the TCP.
    half_pad = 0.5 * PlannerConfig().finger_width_m
    reach = radius if abs(across) <= half_pad else math.sqrt(radius**2 - (abs(across) - half_pad) ** 2)
    margin = 0.5 * float(g.width) - abs(along) - reach
    assert margin > 0.003, (method, 1000 * margin)  # most of the 5 mm clearance a side is left


@pytest.mark.parametrize("method", planner.METHODS)
@pytest.mark.parametrize("x0, y0", OFF_AXIS)
def test_flat_box_off_axis_keeps_the_clearance_on_both_sides(method, x0, y0):
    """A flat top read at its own depth: the finger tips go 25 mm deeper, where the pixel's
    ray lies farther out; the TCP must stay below the point the planner measured."""
    half_x, half_y, height, yaw = 0.02, 0.035, 0.06, 0.4
    depth, mask = box_depth(x0, y0, half_x, half_y, height, yaw)
    g, tcp, grip_yaw = commanded(depth, mask, method)
    offset = tcp[:2] - world_xy(x0, y0)
    assert np.hypot(*offset) < 0.003, (method, 1000 * offset)
    # The box's extent along the closing line within the pad's breadth, about the TCP.
    c, s = math.cos(yaw), math.sin(yaw)
    a, b = np.meshgrid(np.linspace(-half_x, half_x, 81), np.linspace(-half_y, half_y, 141))
    footprint = np.stack([world_xy(x0 + c * p - s * q, y0 + s * p + c * q) for p, q in zip(a.ravel(), b.ravel())])
    closing = np.array([math.cos(grip_yaw), math.sin(grip_yaw)])
    along = (footprint - tcp[:2]) @ closing
    across = (footprint - tcp[:2]) @ np.array([-closing[1], closing[0]])
    under_pads = np.abs(across) <= 0.5 * PlannerConfig().finger_width_m
    margin = 0.5 * float(g.width) - np.abs(along[under_pads]).max()
    assert margin > 0.003, (method, 1000 * margin)


def test_the_pixel_is_read_at_the_surface_depth():
    """grasp_to_world: with surface_depth, the TCP is straight below the point of (u, v) at
    that depth; without it, on the pixel's ray at the TCP's depth."""
    u, v, tip, top = K.cx + 200.0, K.cy - 50.0, 0.58, 0.53
    on_ray = camera.grasp_to_world(u, v, 0.2, tip, K, T_WORLD_CAMERA)
    below = camera.grasp_to_world(u, v, 0.2, tip, K, T_WORLD_CAMERA, top)
    expected = world_xy((u - K.cx) * top / K.fx, (v - K.cy) * top / K.fy)
    np.testing.assert_allclose(np.asarray(below.position)[:2], expected, atol=1e-6)
    np.testing.assert_allclose(float(below.position[2]), TABLE - tip, atol=1e-6)
    np.testing.assert_allclose(np.asarray(on_ray.position)[:2], expected * tip / top, atol=1e-6)
    np.testing.assert_allclose(float(below.yaw), float(on_ray.yaw), atol=1e-6)
