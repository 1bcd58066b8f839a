"""UR5 (CB3) arm generated in code as MJCF from its published DH parameters.

Frames: the **base** frame is DH frame 0 (z up, at the base's mounting plate); link ``k``
(k = 1..6) is a body whose hinge turns about its local z axis, its frame at zero angle being
DH frame ``k - 1``; its child sits at ``Tz(d_k) Tx(a_k) Rx(alpha_k)``, so the **flange**
body is DH frame 6 and its pose is the DH product ``prod_k Rz(q_k) Tz(d_k) Tx(a_k)
Rx(alpha_k)``. Units: metres, radians, kilograms.

Work in progress for issue 4: the arm and its forward kinematics; the gripper, IK and the
grasp controller are not written yet.
"""

from __future__ import annotations

import numpy as np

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


def arm_mjcf(base_pos=(0.0, 0.0, 0.0), kp=(2000, 2000, 1500, 500, 500, 300)) -> str:
    """MJCF ``<body>`` tree of the arm (to be placed inside ``<worldbody>``).

    Links are capsules from each frame's origin to its child's (primitive geoms only), with
    ``contype = conaffinity = 0``: the arm never collides with the scene. Joints are driven
    by position actuators (gains ``kp``, N m / rad) declared by :func:`arm_actuators`.
    """
    lines = [f'<body name="ur5_base" pos="{base_pos[0]} {base_pos[1]} {base_pos[2]}">']
    lines.append('  <geom type="cylinder" size="0.075 0.04" pos="0 0 0.04" contype="0" conaffinity="0" mass="4"/>')
    indent = "  "
    for k in range(6):
        d, a, alpha = DH_D[k], DH_A[k], DH_ALPHA[k]
        lines.append(f'{indent}<body name="ur5_link{k + 1}">')
        lines.append(
            f'{indent}  <joint name="ur5_joint{k + 1}" axis="0 0 1" range="{-JOINT_LIMIT} {JOINT_LIMIT}" damping="2" armature="0.1"/>'
        )
        r = LINK_RADIUS[k]
        if abs(a) + abs(d) > 1e-9:
            lines.append(
                f'{indent}  <geom type="capsule" fromto="0 0 0 {a} 0 {d}" size="{r}" mass="{LINK_MASS[k]}" contype="0" conaffinity="0"/>'
            )
        else:
            lines.append(f'{indent}  <geom type="sphere" size="{r}" mass="{LINK_MASS[k]}" contype="0" conaffinity="0"/>')
        lines.append(f'{indent}  <body name="{"ur5_flange" if k == 5 else f"ur5_frame{k + 1}"}" pos="{a} 0 {d}" quat="{_quat_rx(alpha)}">')
        indent += "    "
    # Close the frame and link bodies (two per joint) and the base.
    closing = []
    for k in range(6):
        indent = indent[:-4]
        closing += [f"{indent}  </body>", f"{indent}</body>"]
    lines += closing
    lines.append("</body>")
    return "\n".join(lines)


def arm_actuators(kp=(2000, 2000, 1500, 500, 500, 300)) -> str:
    return "\n".join(
        f'<position name="ur5_act{k + 1}" joint="ur5_joint{k + 1}" kp="{kp[k]}" kv="{0.1 * kp[k]:.1f}" ctrlrange="{-JOINT_LIMIT} {JOINT_LIMIT}"/>'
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
