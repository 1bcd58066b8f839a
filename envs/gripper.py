"""A parallel-jaw gripper like the Robotiq 2F-85, as MJCF, for the UR5's flange.

Frames: the gripper body coincides with the UR5 flange (DH frame 6): local z points out of
the flange (straight down in a top-down grasp), local x is the **closing direction** (the
two pads move along +-x). The **tool centre point** (site ``tcp``) lies on the z axis
between the finger tips, ``TCP_OFFSET_M`` from the flange.

Both fingers are slide joints, range ``0 .. STROKE_M / 2`` each (the joint value is half
the opening); an equality constraint ties the right finger to the left one, so one position
actuator (``gripper``, control = half the opening, metres) drives them symmetrically and
squeezes an object with half its force limit from each side, the way the 2F-85's linkage
centres what it holds. Primitive geoms only: two box pads and a box palm.
"""

from __future__ import annotations

from envs import objects  # the collision bits

STROKE_M = 0.085
PAD_WIDTH_M = 0.022  # across the closing direction
PAD_THICKNESS_M = 0.009  # along the closing direction
FINGER_LENGTH_M = 0.045  # along the approach axis
TCP_OFFSET_M = 0.15  # flange -> between the finger tips
# What the planner needs to know of this gripper (planner.PlannerConfig's field names): its
# defaults are these values, so a planner used without the env plans for the same gripper.
PALM_HALF_SIZE = (0.055, 0.03, (TCP_OFFSET_M - FINGER_LENGTH_M) / 2)
PLANNER_FIELDS = dict(
    gripper_stroke_m=STROKE_M, finger_width_m=PAD_WIDTH_M, finger_thickness_m=PAD_THICKNESS_M, finger_length_m=FINGER_LENGTH_M,
    palm_length_m=2 * PALM_HALF_SIZE[0], palm_width_m=2 * PALM_HALF_SIZE[1],
)
PALM_MASS_KG = 0.9  # the 2F-85 weighs about 0.9 kg
FINGER_MASS_KG = 0.05
# Commanded half-opening when closing: past fully closed, so a thin object is still
# squeezed by ``GRIP_KP * (q - CLOSED_TARGET_M)``, capped at ``GRIP_FORCE_N``.
CLOSED_TARGET_M = -0.012
GRIP_KP = 3000.0  # N / m
GRIP_FORCE_N = 70.0  # actuator force limit: about 35 N per pad
PAD_FRICTION = 1.0  # rubber pads

GEOM_GROUP = 2  # robot geoms; the camera's rays see groups 0 (table) and 1 (objects)


# Rubber pads touch over a patch, not a point: the patch resists spinning about the contact
# normal (torsional friction, MuJoCo condim 4). Without it the two pad contacts of a grasp
# lie on the closing line and cannot resist the object turning about that line, the way an
# object held off its centre of mass swings out of a real grip only past the patch's
# torque. The torsional coefficient is a length: about 2/3 of the patch radius times the
# sliding friction for a uniformly loaded disc (5 mm for a ~7.5 mm patch radius and
# friction 1). Rolling friction (condim 6) is left out: a pad's resistance to an object
# rolling between the fingers is small next to the grip's. docs/physics.md has the choice
# and its measured cost.
PAD_CONDIM = 4
PAD_TORSIONAL_FRICTION_M = 0.005
PAD_ROLLING_FRICTION_M = 0.0001


def gripper_mjcf(indent: str = "", pad_condim: int = PAD_CONDIM) -> str:
    """``<body>`` of the gripper, to be placed inside the flange body. ``pad_condim``: the
    contact dimensionality of the pads and palm (3, 4 or 6; a contact takes the larger of
    its two geoms' condim, so the objects' 3 becomes this at the gripper)."""
    if pad_condim not in (3, 4, 6):
        raise ValueError(f"pad_condim must be 3, 4 or 6, got {pad_condim!r}")
    t, w, L, tcp = PAD_THICKNESS_M, PAD_WIDTH_M, FINGER_LENGTH_M, TCP_OFFSET_M
    hx, hy, hz = PALM_HALF_SIZE
    pad_z = tcp - L / 2
    # Stiffer contacts than MuJoCo's default (time constant 8 ms = 2 steps, the stiffest
    # that stays stable) so a 35 N squeeze sinks the pads ~1 mm, not ~2.5.
    common = (
        f'contype="{objects.CONTACT_BITS_ALL}" conaffinity="{objects.CONTACT_BITS_ALL}" group="{GEOM_GROUP}" '
        f'condim="{pad_condim}" friction="{PAD_FRICTION} {PAD_TORSIONAL_FRICTION_M} {PAD_ROLLING_FRICTION_M}" '
        'solref="0.008 1" solimp="0.95 0.99 0.001"'
    )
    finger_joint = 'type="slide" range="0 {r}" damping="20" armature="0.05" limited="true"'.format(r=STROKE_M / 2)
    lines = [
        '<body name="gripper" gravcomp="1">',
        f'  <geom name="palm" type="box" size="{hx} {hy} {hz}" pos="0 0 {hz}" mass="{PALM_MASS_KG}" {common} rgba="0.2 0.2 0.2 1"/>',
        f'  <site name="tcp" pos="0 0 {tcp}" size="0.004"/>',
        '  <body name="finger_l" gravcomp="1">',
        f'    <joint name="finger_l" axis="1 0 0" {finger_joint}/>',
        f'    <geom name="pad_l" type="box" size="{t / 2} {w / 2} {L / 2}" pos="{t / 2} 0 {pad_z}" mass="{FINGER_MASS_KG}" {common} rgba="0.1 0.1 0.1 1"/>',
        "  </body>",
        '  <body name="finger_r" gravcomp="1">',
        f'    <joint name="finger_r" axis="-1 0 0" {finger_joint}/>',
        f'    <geom name="pad_r" type="box" size="{t / 2} {w / 2} {L / 2}" pos="{-t / 2} 0 {pad_z}" mass="{FINGER_MASS_KG}" {common} rgba="0.1 0.1 0.1 1"/>',
        "  </body>",
        "</body>",
    ]
    return "\n".join(indent + line for line in lines)


def gripper_equality_and_actuator() -> tuple[str, str, str]:
    """(``<contact>``, ``<equality>``, ``<actuator>``) children for the gripper."""
    contact = '<exclude body1="finger_l" body2="finger_r"/>'
    equality = '<joint joint1="finger_r" joint2="finger_l" polycoef="0 1 0 0 0" solref="0.008 1"/>'
    actuator = (
        f'<position name="gripper" joint="finger_l" kp="{GRIP_KP}" ctrlrange="{CLOSED_TARGET_M} {STROKE_M / 2}" '
        f'forcelimited="true" forcerange="{-GRIP_FORCE_N} {GRIP_FORCE_N}"/>'
    )
    return contact, equality, actuator
