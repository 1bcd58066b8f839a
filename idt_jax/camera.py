"""Pinhole camera helpers: pixel + depth -> camera frame -> world frame gripper pose.

Camera frame (OpenCV convention): x right (+u), y down (+v), z forward along the optical
axis; depth is the z coordinate, metres. Extrinsics are a 4 x 4 homogeneous transform
``T_world_camera`` (camera frame -> world frame).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from idt_jax.numerics import full_precision


@struct.dataclass
class Intrinsics:
    """Pinhole intrinsics, pixels. Default: a RealSense D435 colour stream at 640 x 480."""

    fx: float = 615.0
    fy: float = 615.0
    cx: float = 320.0
    cy: float = 240.0
    width: int = struct.field(pytree_node=False, default=640)
    height: int = struct.field(pytree_node=False, default=480)

    def scaled(self, width: int, height: int) -> "Intrinsics":
        """The same lens at another resolution (pixel quantities scale with the image)."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
            width=width,
            height=height,
        )


def pixel_to_camera(u, v, depth, k: Intrinsics):
    """Back-projects pixel (u, v) at ``depth`` (metres along z): (...,) -> (..., 3)."""
    x = (jnp.asarray(u) - k.cx) * depth / k.fx
    y = (jnp.asarray(v) - k.cy) * depth / k.fy
    return jnp.stack([x, y, jnp.broadcast_to(depth, jnp.shape(x))], -1)


def camera_to_pixel(p_cam, k: Intrinsics):
    """Projects camera-frame points (..., 3) -> (u, v, depth)."""
    z = p_cam[..., 2]
    return k.fx * p_cam[..., 0] / z + k.cx, k.fy * p_cam[..., 1] / z + k.cy, z


@full_precision
def transform(T, p):
    """Applies a 4 x 4 homogeneous transform to points (..., 3)."""
    return p @ T[:3, :3].T + T[:3, 3]


@jax.jit  # one program, not a dozen eager ones (each compiled on first use)
def look_down_extrinsics(position, yaw=0.0):
    """``T_world_camera`` (4, 4) float32 of a camera at ``position`` (3,) (world, metres)
    looking straight down (-z world), its image +u along world (cos yaw, sin yaw, 0)."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    x_axis = jnp.array([c, s, 0.0])  # image +u
    z_axis = jnp.array([0.0, 0.0, -1.0])  # optical axis
    y_axis = jnp.cross(z_axis, x_axis)  # image +v
    T = jnp.eye(4)
    T = T.at[:3, :3].set(jnp.stack([x_axis, y_axis, z_axis], 1))
    return T.at[:3, 3].set(jnp.asarray(position, jnp.float32))


@struct.dataclass
class GripperPose:
    """A top-down parallel-jaw grasp in the world frame.

    Attributes:
      position: (3,) tool centre point (between the finger tips), metres.
      closing_direction: (3,) unit vector from one finger to the other, world frame.
      yaw: () angle of the closing direction about world +z from world +x, radians, wrapped
        to [-pi/2, pi/2) (a parallel-jaw grasp is symmetric).
    """

    position: jnp.ndarray
    closing_direction: jnp.ndarray
    yaw: jnp.ndarray


def wrap_half_pi(a):
    """Wraps angles to [-pi/2, pi/2)."""
    return (a + jnp.pi / 2) % jnp.pi - jnp.pi / 2


@full_precision
def grasp_to_world(u, v, angle, depth, k: Intrinsics, T_world_camera, surface_depth=None) -> GripperPose:
    """Image-plane grasp -> world gripper pose.

    Args:
      u, v: grasp centre, pixels.
      angle: closing direction in the image, radians from +u towards -v.
      depth: depth of the tool centre point along the camera axis, metres.
      k: intrinsics; T_world_camera: (4, 4) extrinsics.
      surface_depth: depth (metres) at which (u, v) was read: the tool centre point lies
        straight below that point along the camera axis (the planner's grasp point is
        metric at the object's top; reading the pixel at the deeper finger-tip depth
        would slide the tool centre point away from the optical axis by
        off-axis distance x insertion / top depth). ``None``: on the pixel's ray at ``depth``.
    """
    read_at = depth if surface_depth is None else surface_depth
    on_top = pixel_to_camera(u, v, read_at, k)
    centre = jnp.stack([on_top[0], on_top[1], jnp.asarray(depth, on_top.dtype)])
    # A step one pixel along the closing line, at the same depth.
    du, dv = jnp.cos(angle), -jnp.sin(angle)
    other = centre + (pixel_to_camera(u + du, v + dv, read_at, k) - on_top)
    p_world = transform(T_world_camera, centre)
    d_world = transform(T_world_camera, other) - p_world
    d_world = d_world / jnp.maximum(jnp.linalg.norm(d_world), 1e-12)
    yaw = wrap_half_pi(jnp.arctan2(d_world[1], d_world[0]))
    return GripperPose(position=p_world, closing_direction=d_world, yaw=yaw)
