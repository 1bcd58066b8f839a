"""UR5 (CB3) arm generated in code as MJCF from its published DH parameters.

Frames: the **base** frame is DH frame 0 (z up, at the base's mounting plate); link ``k``
(k = 1..6) is a body whose hinge turns about its local z axis, its frame at zero angle being
DH frame ``k - 1``; its child sits at ``Tz(d_k) Tx(a_k) Rx(alpha_k)``, so the **flange**
body is DH frame 6 and its pose is the DH product ``prod_k Rz(q_k) Tz(d_k) Tx(a_k)
Rx(alpha_k)``. Units: metres, radians, kilograms.

Inverse kinematics (:func:`inverse_kinematics`) is analytic: all eight branches of the
UR geometry (shoulder left/right x wrist flip x elbow up/down) in closed form, in JAX, the
branch nearest a reference configuration chosen. It is pure and vmap-able.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from idt_jax.numerics import full_precision

# Standard DH parameters of the UR5 (CB3), Universal Robots' published values.
DH_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
DH_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
# Link masses (kg) from Universal Robots' UR5 dynamics parameters.
LINK_MASS = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)
LINK_RADIUS = (0.06, 0.055, 0.045, 0.04, 0.04, 0.035)
JOINT_LIMIT = 2 * np.pi


def dh_transform(theta, d, a, alpha):
    """4 x 4 homogeneous transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def forward_kinematics(q) -> np.ndarray:
    """Flange pose in the base frame, 4 x 4, for joint angles q (6,)."""
    T = np.eye(4)
    for k in range(6):
        T = T @ dh_transform(q[k], DH_D[k], DH_A[k], DH_ALPHA[k])
    return T


def _quat_rx(alpha):
    return f"{np.cos(alpha / 2):.9f} {np.sin(alpha / 2):.9f} 0 0"


# Joint servo gains. Position actuators give the stiffness (N m / rad); the damping is joint
# damping, which MuJoCo's Euler integrator treats implicitly (stable at the 4 ms step where
# an explicit kv would not be); armature stands in for the reflected rotor inertia of the
# harmonic drives and keeps the wrist joints, whose links weigh ~1 kg, well conditioned.
# Gravity is compensated per body (``gravcomp``), as UR's controller does, so the servos
# hold a pose without steady-state error.
JOINT_KP = (6000.0, 6000.0, 4000.0, 1500.0, 1500.0, 1000.0)
# Damping = SERVO_LAG_S * kp on every joint, so each joint trails a moving target by the same
# SERVO_LAG_S (a PD servo's steady lag on a ramp is kd / kp); the grasp controller commands
# its path that far ahead. About critically damped for the shoulder and elbow.
SERVO_LAG_S = 0.04
JOINT_DAMPING = tuple(SERVO_LAG_S * kp for kp in JOINT_KP)
JOINT_ARMATURE = (1.0, 1.0, 0.5, 0.2, 0.2, 0.1)
ARM_GEOM_GROUP = 2


def arm_mjcf(base_pos=(0.0, 0.0, 0.0), flange_children: str = "") -> str:
    """MJCF ``<body>`` tree of the arm (to be placed inside ``<worldbody>``).

    Links are capsules from each frame's origin to its child's (primitive geoms only), with
    ``contype = conaffinity = 0``: the arm never collides with the scene. ``flange_children``
    (MJCF text, e.g. the gripper) is placed inside the flange body.
    """
    no_contact = f'contype="0" conaffinity="0" group="{ARM_GEOM_GROUP}"'
    lines = [f'<body name="ur5_base" pos="{base_pos[0]} {base_pos[1]} {base_pos[2]}">']
    lines.append(f'  <geom type="cylinder" size="0.075 0.04" pos="0 0 0.04" mass="4" {no_contact}/>')
    indent = "  "
    for k in range(6):
        d, a, alpha = DH_D[k], DH_A[k], DH_ALPHA[k]
        lines.append(f'{indent}<body name="ur5_link{k + 1}" gravcomp="1">')
        lines.append(
            f'{indent}  <joint name="ur5_joint{k + 1}" axis="0 0 1" range="{-JOINT_LIMIT} {JOINT_LIMIT}" '
            f'damping="{JOINT_DAMPING[k]}" armature="{JOINT_ARMATURE[k]}"/>'
        )
        r = LINK_RADIUS[k]
        if abs(a) + abs(d) > 1e-9:
            lines.append(f'{indent}  <geom type="capsule" fromto="0 0 0 {a} 0 {d}" size="{r}" mass="{LINK_MASS[k]}" {no_contact}/>')
        else:
            lines.append(f'{indent}  <geom type="sphere" size="{r}" mass="{LINK_MASS[k]}" {no_contact}/>')
        name = "ur5_flange" if k == 5 else f"ur5_frame{k + 1}"
        lines.append(f'{indent}  <body name="{name}" pos="{a} 0 {d}" quat="{_quat_rx(alpha)}">')
        indent += "    "
    if flange_children:
        lines += [indent + line for line in flange_children.splitlines()]
    # Close the frame and link bodies (two per joint) and the base.
    for k in range(6):
        indent = indent[:-4]
        lines += [f"{indent}  </body>", f"{indent}</body>"]
    lines.append("</body>")
    return "\n".join(lines)


def arm_actuators() -> str:
    return "\n".join(
        f'<position name="ur5_act{k + 1}" joint="ur5_joint{k + 1}" kp="{JOINT_KP[k]}" ctrlrange="{-JOINT_LIMIT} {JOINT_LIMIT}"/>'
        for k in range(6)
    )


def arm_only_model_xml() -> str:
    """A complete MJCF of the arm alone on a floor (for kinematics tests and viewing)."""
    return f"""<mujoco model="ur5">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <asset><material name="grey" rgba="0.6 0.6 0.6 1"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" material="grey"/>
{arm_mjcf()}
  </worldbody>
  <actuator>
{arm_actuators()}
  </actuator>
</mujoco>"""


# ----------------------------------------------------------------------------------------
# Analytic inverse kinematics
# ----------------------------------------------------------------------------------------


def _dh_jnp(theta, d, a, alpha):
    ct, st = jnp.cos(theta), jnp.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    zero, one = jnp.zeros_like(ct), jnp.ones_like(ct)
    return jnp.stack(
        [
            jnp.stack([ct, -st * ca, st * sa, a * ct], -1),
            jnp.stack([st, ct * ca, -ct * sa, a * st], -1),
            jnp.stack([zero, zero + sa, zero + ca, zero + d], -1),
            jnp.stack([zero, zero, zero, one], -1),
        ],
        -2,
    )


@full_precision
def forward_kinematics_jnp(q):
    """:func:`forward_kinematics` in JAX: q (..., 6) -> flange pose (..., 4, 4)."""
    T = jnp.broadcast_to(jnp.eye(4), q.shape[:-1] + (4, 4))
    for k in range(6):
        T = T @ _dh_jnp(q[..., k], DH_D[k], DH_A[k], DH_ALPHA[k])
    return T


def _inv_T(T):
    R, p = T[..., :3, :3], T[..., :3, 3]
    Rt = jnp.swapaxes(R, -1, -2)
    top = jnp.concatenate([Rt, -(Rt @ p[..., None])], -1)
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0]), top.shape[:-2] + (1, 4))
    return jnp.concatenate([top, bottom], -2)


def _wrap_pi(a):
    return (a + jnp.pi) % (2 * jnp.pi) - jnp.pi


@full_precision
def ik_all_branches(T_flange):
    """All eight analytic IK solutions for a flange pose in the base frame.

    Derivation (frames as in the module docstring; joints 2, 3, 4 are parallel to z1):
    the wrist point ``p05 = p06 - d6 z6`` lies at height ``d4`` along z1, which fixes
    ``theta1`` (two roots); in frame 1 the last row of ``R16`` is
    ``(s5 c6, -s5 s6, c5)``, which fixes ``theta5`` (two roots) and ``theta6``; what is
    left is a planar 2R arm (``a2``, ``a3``) for ``theta2``, ``theta3`` (two roots) and
    ``theta4 = theta234 - theta2 - theta3``.

    Args:
      T_flange: (4, 4) flange pose in the base frame, metres.
    Returns:
      q: (8, 6) joint angles, radians, each wrapped to [-pi, pi).
      ok: (8,) bool, False where that branch has no solution (out of reach, or a wrist
        singularity ``|sin theta5| < 1e-6``).
    """
    d1, _, _, d4, d5, d6 = DH_D
    a2, a3 = DH_A[1], DH_A[2]
    p, z6 = T_flange[:3, 3], T_flange[:3, 2]
    p05 = p - d6 * z6
    r = jnp.hypot(p05[0], p05[1])
    ok_shoulder = r > d4 + 1e-9
    base_angle = jnp.arctan2(p05[1], p05[0])
    phi = jnp.arcsin(jnp.clip(d4 / jnp.maximum(r, 1e-9), -1.0, 1.0))
    theta1 = jnp.stack([base_angle + phi, base_angle + jnp.pi - phi])  # (2,)

    def per_shoulder(t1):
        T16 = _inv_T(_dh_jnp(t1, DH_D[0], DH_A[0], DH_ALPHA[0])) @ T_flange
        c5 = jnp.clip(T16[2, 2], -1.0, 1.0)
        s5_abs = jnp.sqrt(jnp.maximum(1.0 - c5 * c5, 0.0))

        def per_wrist(sign5):
            s5 = sign5 * s5_abs
            t5 = jnp.arctan2(s5, c5)
            safe = jnp.where(jnp.abs(s5) < 1e-6, 1.0, s5)
            t6 = jnp.arctan2(-T16[2, 1] / safe, T16[2, 0] / safe)
            T45 = _dh_jnp(t5, d5, 0.0, DH_ALPHA[4])
            T56 = _dh_jnp(t6, d6, 0.0, DH_ALPHA[5])
            T14 = T16 @ _inv_T(T45 @ T56)
            x, y = T14[0, 3], T14[1, 3]
            t234 = jnp.arctan2(T14[1, 0], T14[0, 0])
            c3 = (x * x + y * y - a2 * a2 - a3 * a3) / (2 * a2 * a3)
            ok_elbow = jnp.abs(c3) <= 1.0
            s3_abs = jnp.sqrt(jnp.maximum(1.0 - c3 * c3, 0.0))

            def per_elbow(sign3):
                t3 = jnp.arctan2(sign3 * s3_abs, jnp.clip(c3, -1.0, 1.0))
                t2 = jnp.arctan2(y, x) - jnp.arctan2(a3 * jnp.sin(t3), a2 + a3 * jnp.cos(t3))
                t4 = t234 - t2 - t3
                return jnp.stack([t1, t2, t3, t4, t5, t6]), ok_elbow & (jnp.abs(s5) >= 1e-6)

            return jax.vmap(per_elbow)(jnp.array([1.0, -1.0]))

        return jax.vmap(per_wrist)(jnp.array([1.0, -1.0]))

    q, ok = jax.vmap(per_shoulder)(theta1)  # (2, 2, 2, 6), (2, 2, 2)
    return _wrap_pi(q.reshape(8, 6)), ok.reshape(8) & ok_shoulder


@full_precision
def inverse_kinematics(T_flange, q_reference, tolerance_m=1e-4):
    """The analytic IK branch nearest ``q_reference``.

    Args:
      T_flange: (4, 4) flange pose in the base frame (metres).
      q_reference: (6,) joint angles the answer should stay close to (e.g. the current
        configuration); each returned angle is the 2 pi-equivalent nearest to it.
    Returns:
      q: (6,) radians; equals ``q_reference`` where no branch reaches the pose.
      reachable: bool; False where no branch reproduces the pose within ``tolerance_m``
        (the answer is then not clipped towards the target, it is just ``q_reference``).
    """
    q, ok = ik_all_branches(T_flange)
    q = q_reference + _wrap_pi(q - q_reference)
    err = jnp.linalg.norm(forward_kinematics_jnp(q)[:, :3, 3] - T_flange[:3, 3], axis=-1)
    ok = ok & (err < tolerance_m) & jnp.all(jnp.abs(q) <= JOINT_LIMIT, -1)
    cost = jnp.where(ok, jnp.sum((q - q_reference) ** 2, -1), jnp.inf)
    best = jnp.argmin(cost)
    reachable = jnp.any(ok)
    return jnp.where(reachable, q[best], q_reference), reachable
