"""Top-down grasp execution on the MJX UR5: IK waypoints, one jitted ``lax.scan``.

A grasp command is a world-frame top-down pose of the **tool centre point** (TCP, between
the finger tips): ``x, y, z`` (metres), ``yaw`` (radians, the closing direction in the
table plane; the gripper is symmetric, so yaw and yaw + pi are the same grasp and the IK
takes whichever keeps the wrist nearer its current angle) and ``width`` (metres, opening
before closing, capped at the 85 mm stroke).

How a pose becomes joint targets: TCP pose -> flange pose (flange z straight down, flange x
along the closing direction, ``TCP_OFFSET_M`` above the TCP) -> base frame (the base is
translated by ``scene.ROBOT_BASE``, not rotated) -> analytic IK, the branch nearest the last
command -> position-servo targets.

An attempt: the arm is placed at the pre-grasp pose above the target, fingers open (it
reaches there through free space above the clutter: that transit is not simulated); then,
in simulated time, settle, descend along a straight vertical line (guarded, see the arm
models below), dwell, close, lift, hold.

Arm models (``GraspSchedule.stop``), a physical specification, chosen before any Table 3:

- ``"force"`` (the default): the UR5's protective stop. A UR estimates the force its tool
  exerts from its joint torques and stops when it exceeds the safety configuration's force
  limit. Here the same quantity is read from the simulation: the generalised constraint
  forces on the six arm joints (``qfrc_constraint``: the contacts on pads and palm as the
  joints feel them) mapped to a wrench at the TCP through the arm's Jacobian; the descent
  stops when its component against the approach (world +z) exceeds ``stop_force_n``,
  150 N, the force limit of the CB3 safety configuration's default preset (the value and
  its sources: docs/physics.md). Sideways contact (a pad brushing a light object aside)
  loads the TCP across the approach and does not stop it.
- ``"penetration"``: stops where a pad or the palm presses ``stop_penetration_m`` into
  anything, whatever the direction (a contact sensor on the fingers, not a UR feature).
- ``"none"``: a plain position-controlled arm that drives to the grasp depth whatever is
  under the fingers (the servos push as hard as their gains allow), then closes and lifts.

Failure reasons:

- ``unreachable``: no IK solution for the pre-grasp, grasp or lift pose (nothing moves);
- ``blocked`` (``force`` and ``penetration`` only): the guarded descent stopped, or after
  the dwell the TCP is still more than ``block_tolerance_m`` above the grasp depth; the
  gripper then lifts without closing;
- ``slipped``: both pads touched the target when closing ended, but not at the end;
- ``missed``: anything else that is not a success (closed on air or on another object).

Success: at the end the target is at least ``min_lift_m`` higher than before and both
pads touch it.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from envs import contacts, gripper, scene, ur5
from idt_jax.numerics import full_precision

REASONS = ("ok", "unreachable", "blocked", "missed", "slipped")
STOP_MODELS = ("force", "penetration", "none")
OK, UNREACHABLE, BLOCKED, MISSED, SLIPPED = range(len(REASONS))
HOME_TCP = (-0.25, -0.40, 0.40)  # world; outside the camera's view of the workspace


@dataclasses.dataclass(frozen=True)
class GraspSchedule:
    """Phase durations (seconds) and motion parameters of one attempt."""

    settle_s: float = 0.08
    descend_s: float = 0.32
    dwell_s: float = 0.12
    close_s: float = 0.28
    lift_s: float = 0.36
    hold_s: float = 0.12
    approach_height_m: float = 0.12  # pre-grasp TCP height above the grasp point
    lift_height_m: float = 0.18
    min_lift_m: float = 0.10
    block_tolerance_m: float = 0.008
    control_substeps: int = 2  # physics steps per IK / servo update
    # The arm model (module docstring): "force", "penetration" or "none".
    stop: str = "force"
    stop_force_n: float = 150.0  # "force": the TCP force limit, newtons
    stop_penetration_m: float = 0.002  # "penetration": the press depth that stops, metres

    def __post_init__(self):
        if self.stop not in STOP_MODELS:
            raise ValueError(f"GraspSchedule.stop must be one of {STOP_MODELS}, got {self.stop!r}")
        if not self.stop_force_n > 0 or not self.stop_penetration_m > 0:
            raise ValueError("GraspSchedule.stop_force_n and stop_penetration_m must be > 0")

    def arm(self) -> "ArmModel":
        """This schedule's arm model as data (see :class:`ArmModel`)."""
        return arm_model(self.stop, self.stop_force_n, self.stop_penetration_m)

    def phase_ends(self):
        """The end times of settle, descend, dwell, close, lift and hold, seconds from the start."""
        ends = np.cumsum([self.settle_s, self.descend_s, self.dwell_s, self.close_s, self.lift_s, self.hold_s])
        return tuple(float(e) for e in ends)

    def physics_steps(self, timestep: float) -> int:
        """Physics steps of one attempt at ``timestep`` seconds a step: whole control steps
        of ``control_substeps`` each, as the executor runs them."""
        return int(round(self.phase_ends()[-1] / (timestep * self.control_substeps))) * self.control_substeps

    def last_dwell_step(self, dt: float) -> int:
        """Index of the last control step (of ``dt`` seconds) before the fingers start to
        close: where the executor checks for a blocked descent, and the pose a clip aims at."""
        return int(round(self.phase_ends()[2] / dt)) - 1


# The GraspSchedule fields that make its arm model (``GraspSchedule.arm``): data of a
# compiled attempt, not part of the program.
ARM_FIELDS = ("stop", "stop_force_n", "stop_penetration_m")


@struct.dataclass
class ArmModel:
    """The descent's stop (module docstring) as arrays, so that one compiled attempt serves
    every arm model (pass it to ``execute``; vmap it to compare models in one batch).

    Attributes:
      stop: () int32 index into :data:`STOP_MODELS`.
      force_n: () the "force" stop's TCP force limit, newtons.
      penetration_m: () the "penetration" stop's press depth, metres.
    """

    stop: jax.Array
    force_n: jax.Array
    penetration_m: jax.Array


def arm_model(stop: str = "force", force_n: float = 150.0, penetration_m: float = 0.002) -> ArmModel:
    if stop not in STOP_MODELS:
        raise ValueError(f"stop must be one of {STOP_MODELS}, got {stop!r}")
    return ArmModel(jnp.int32(STOP_MODELS.index(stop)), jnp.float32(force_n), jnp.float32(penetration_m))


@struct.dataclass
class GraspCommand:
    """World-frame top-down TCP grasp; every field a scalar (or batched with vmap)."""

    x: jax.Array
    y: jax.Array
    z: jax.Array
    yaw: jax.Array
    width: jax.Array


@struct.dataclass
class GraspInfo:
    success: jax.Array  # bool
    reason: jax.Array  # int32 index into REASONS
    lift_m: jax.Array  # how far the target rose, metres
    sim_time_s: jax.Array
    # Body id (model.body) of what the descent's protective stop pressed into (the deepest
    # gripper contact's other body when it stopped), -1 = none (not blocked, or blocked by
    # not reaching the grasp depth).
    blocked_by: jax.Array
    # Physics steps of the attempt whose constraint solver stopped at its iteration limit, and
    # those in which the physics dropped contacts or constraint rows past MJX-Warp's caps
    # (int32; MJX-Warp only, -1 on MJX's JAX implementation: scene.steps_counting_limits).
    solver_limit_steps: jax.Array
    overflow_steps: jax.Array
    # With ``record=True``: per control step (TCP position (3,), TCP yaw, commanded z, number
    # of penetrating contacts (dist < 0) among those MJX kept: the solver's real load, the
    # TCP contact force against the approach (N, :func:`tcp_contact_wrench`'s z), the target's
    # pose (7,)). With ``record="qpos"``: only ``qpos`` after each control step, an array.
    trace: tuple | jax.Array = ()


def flange_pose_in_base(x, y, z, yaw):
    """(4, 4) flange pose in the robot's base frame for a top-down TCP pose in the world."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    # Columns: flange x = closing direction, y = z cross x, z = straight down.
    R = jnp.stack([jnp.stack([c, s, zero]), jnp.stack([s, -c, zero]), jnp.stack([zero, zero, -one])], 1)
    p = jnp.stack([x - scene.ROBOT_BASE[0], y - scene.ROBOT_BASE[1], z + gripper.TCP_OFFSET_M - scene.ROBOT_BASE[2]])
    return jnp.concatenate([jnp.concatenate([R, p[:, None]], 1), jnp.array([[0.0, 0.0, 0.0, 1.0]])], 0)


@full_precision
def topdown_ik(x, y, z, yaw, q_reference):
    """Joint angles (6,) for a top-down TCP pose (world), the solution for yaw or yaw + pi
    nearest ``q_reference``; and whether the pose is reachable."""
    qa, oka = ur5.inverse_kinematics(flange_pose_in_base(x, y, z, yaw), q_reference)
    qb, okb = ur5.inverse_kinematics(flange_pose_in_base(x, y, z, yaw + jnp.pi), q_reference)
    cost_a = jnp.where(oka, jnp.sum((qa - q_reference) ** 2), jnp.inf)
    cost_b = jnp.where(okb, jnp.sum((qb - q_reference) ** 2), jnp.inf)
    return jnp.where(cost_a <= cost_b, qa, qb), oka | okb


def waypoints_ik(x, y, z, yaw, schedule: GraspSchedule = GraspSchedule()):
    """IK of an attempt's three waypoints (pre-grasp, grasp, lift) from the nominal posture
    -> (pre-grasp joint angles (6,), whether all three are reachable)."""
    q_pre, ok_pre = pregrasp_ik(x, y, z, yaw, schedule)
    _, ok_grasp = topdown_ik(x, y, z, yaw, q_pre)
    _, ok_lift = topdown_ik(x, y, z + schedule.lift_height_m, yaw, q_pre)
    return q_pre, ok_pre & ok_grasp & ok_lift


def pregrasp_ik(x, y, z, yaw, schedule: GraspSchedule = GraspSchedule()):
    """IK of the pre-grasp pose (``approach_height_m`` above the grasp) from the nominal
    posture -> (joint angles (6,), reachable): the branch every later waypoint follows."""
    q_ref = jnp.asarray(scene.Q_NOMINAL, jnp.result_type(x, jnp.float32))
    return topdown_ik(x, y, z + schedule.approach_height_m, yaw, q_ref)


def _tcp_frame(q):
    """TCP position (3,) in the base frame and the flange's rotation (3, 3) for arm angles q."""
    T = ur5.forward_kinematics_jnp(q)
    return T[:3, 3] + gripper.TCP_OFFSET_M * T[:3, 2], T[:3, :3]


@full_precision
def tcp_pose(q):
    """World TCP position (3,) and closing-direction yaw for arm angles q (6,)."""
    p, R = _tcp_frame(q)
    return p + jnp.asarray(scene.ROBOT_BASE), jnp.arctan2(R[1, 0], R[0, 0])


@full_precision
def tcp_jacobian(q):
    """(6, 6) geometric Jacobian of the TCP for arm angles q (6,): rows 0-2 the TCP's linear
    velocity, rows 3-5 the tool's angular velocity, world axes (the base is not rotated)."""
    jp, dR = jax.jacfwd(_tcp_frame)(q)  # (3, 6), (3, 3, 6)
    R = _tcp_frame(q)[1]
    omega = jnp.einsum("ijk,lj->ilk", dR, R)  # dR/dq_k R^T: skew-symmetric per joint
    jr = jnp.stack([omega[2, 1], omega[0, 2], omega[1, 0]])
    return jnp.concatenate([jp, jr])


@full_precision
def tcp_contact_wrench(d: mjx.Data, handles: scene.SceneHandles):
    """(6,) force (N) and torque (N m) at the TCP, world axes, that the constraint forces on
    the six arm joints amount to: what the environment exerts on the tool, as a UR estimates
    it from its joint torques. Gravity and inertia are not in ``qfrc_constraint``, so at rest
    in free space it is zero. Positive z: the environment pushes the tool up."""
    arm = jnp.asarray(handles.arm_qpos)  # hinge joints: dof address = qpos address
    tau = d.qfrc_constraint[arm]
    return jnp.linalg.solve(tcp_jacobian(d.qpos[arm]).T, tau)


def home_configuration() -> np.ndarray:
    """Arm angles (6,) of the home pose (``HOME_TCP``, yaw 0), float32 radians (a fresh copy)."""
    return _home_configuration().copy()


@functools.cache
def _home_configuration() -> np.ndarray:
    # Once per process, as one compiled program on the host CPU where JAX has one (all but a
    # JAX_PLATFORMS without cpu): the same angles whatever the default device. Op by op it
    # took 5 s of eager dispatch on a 2-core CPU, compiled 0.8 s, and a load from the
    # persistent compilation cache after that.
    try:
        where = jax.devices("cpu")[0]
    except RuntimeError:  # no CPU backend
        where = jax.devices()[0]
    args = [np.float32(v) for v in HOME_TCP] + [np.float32(0.0), np.asarray(scene.Q_NOMINAL, np.float32)]
    q, ok = jax.jit(topdown_ik)(*jax.device_put(args, where))  # runs where its inputs are
    if not bool(ok):
        raise RuntimeError(f"the home pose {HOME_TCP} is out of the arm's reach")
    return np.asarray(q)


def place_arm(d: mjx.Data, handles: scene.SceneHandles, q, half_opening) -> mjx.Data:
    """Teleports the arm to ``q`` and the fingers to ``half_opening``, at rest, with the
    servos commanding that pose."""
    arm = jnp.asarray(handles.arm_qpos)
    fingers = jnp.asarray(handles.finger_qpos)
    qpos = d.qpos.at[arm].set(q).at[fingers].set(half_opening)
    # Arm and finger joints are hinges/slides: their dof addresses equal their qpos ones.
    qvel = d.qvel.at[arm].set(0.0).at[fingers].set(0.0)
    ctrl = d.ctrl.at[:6].set(q).at[handles.gripper_actuator].set(half_opening)
    return d.replace(qpos=qpos, qvel=qvel, ctrl=ctrl)


def _touching(d: mjx.Data, geom_body, pad, body):
    """Whether geom ``pad`` is in contact (within 1 mm) with any geom of ``body``."""

    def hit(g1, g2, dist, body):
        return (((g1 == pad) & (geom_body[g2] == body)) | ((g2 == pad) & (geom_body[g1] == body))) & (dist < 1e-3)

    return contacts.reduce_contacts(d, hit, "any", body)


def _site_yaw(d, site):
    R = d.site_xmat[site].reshape(3, 3)
    return jnp.arctan2(R[1, 0], R[0, 0])


def _deepest_contact(d, dist_if_selected, other_geom, geom_body, *world_args):
    """The deepest of the contacts that ``dist_if_selected(g1, g2, dist, *world_args)``
    selects (it returns the contact's dist, +inf for the others) -> (its dist, +inf when
    none; the body id of its other geom ``other_geom(g1, g2)``, -1 when none is selected).
    ``world_args`` reach the reductions as per-world arguments."""
    deepest = contacts.reduce_contacts(d, dist_if_selected, "min", *world_args)
    selected = deepest < jnp.inf

    def body_at(g1, g2, dist, deepest, *args):
        return jnp.where(dist_if_selected(g1, g2, dist, *args) == deepest, geom_body[other_geom(g1, g2)], -1)

    # Without the guard every unselected contact matches deepest == +inf and an arbitrary
    # body would be named (e.g. a force stop caused by a robot link, no gripper contact).
    body = contacts.reduce_contacts(d, body_at, "max", deepest, *world_args)
    return deepest, jnp.where(selected, body, -1)


def make_pad_check(mx: mjx.Model, handles: scene.SceneHandles, schedule: GraspSchedule = GraspSchedule()):
    """-> ``gripper_free(d, command, model=None) -> (pads_free, pads_hit, palm_free)``:
    with the gripper placed at the commanded grasp pose (TCP at ``command``'s x, y, z and
    yaw, fingers at its opening) in the world ``d`` as it is before the descent, whether both
    finger pads overlap nothing (no contact of a pad with a penetration, ``dist < 0``), the
    body id of the deepest pad overlap's other geom (-1 when free), and whether the palm
    overlaps nothing. The palm sits ``FINGER_LENGTH_M`` above the finger tips and is wider
    than any opening: a neighbour taller than that above the grasp height stands in its way
    though the pads are free, and the force stop reads the palm's contacts as it reads the
    pads'. Ground truth for "was there free space where the gripper goes": it reads the
    simulator's geometry, not the camera. ``d`` is not changed. Pure, jit- and vmap-able;
    ``model`` as in :func:`make_grasp_executor`."""
    pads = jnp.asarray(handles.pad_geoms)
    palm = jnp.asarray((handles.palm_geom,))
    gripper_geoms = jnp.asarray(handles.pad_geoms + (handles.palm_geom,))
    geom_body = jnp.asarray(handles.geom_body)

    def penetrates(geoms, g1, g2, dist):
        """A contact of one of ``geoms`` with a geom outside the gripper, penetrating."""
        first = jnp.any(g1 == geoms) & ~jnp.any(g2 == gripper_geoms)
        second = jnp.any(g2 == geoms) & ~jnp.any(g1 == gripper_geoms)
        return (first | second) & (dist < 0)

    def overlap_dist(g1, g2, dist):
        return jnp.where(penetrates(pads, g1, g2, dist), dist, jnp.inf)

    def palm_overlap(g1, g2, dist):
        return penetrates(palm, g1, g2, dist)

    def not_the_pad(g1, g2):
        return jnp.where(jnp.any(g1 == pads), g2, g1)

    @full_precision
    def gripper_free(d: mjx.Data, command: GraspCommand, model=None):
        m = mx if model is None else model
        q_pre, _ = pregrasp_ik(command.x, command.y, command.z, command.yaw, schedule)
        q, _ = topdown_ik(command.x, command.y, command.z, command.yaw, q_pre)
        half_open = jnp.clip(command.width / 2, 0.0, gripper.STROKE_M / 2)
        at_grasp = scene.forward(m, place_arm(d, handles, q, half_open))
        deepest, body = _deepest_contact(at_grasp, overlap_dist, not_the_pad, geom_body)
        free = deepest == jnp.inf
        palm_free = ~contacts.reduce_contacts(at_grasp, palm_overlap, "any")
        return free, jnp.where(free, -1, body).astype(jnp.int32), palm_free

    return gripper_free


def make_grasp_executor(
    mx: mjx.Model, handles: scene.SceneHandles, schedule: GraspSchedule = GraspSchedule(), record: bool | str = False
):
    """-> ``execute(d, command, target, model=None, arm=None) -> (d, GraspInfo)``; pure,
    jit- and vmap-able.

    ``record``: False; True (``GraspInfo.trace`` holds every per-step quantity it lists);
    or ``"qpos"`` (the trace is only ``qpos`` after each control step, shape (n_control, nq):
    what a video needs, without the contact reductions of the full trace).

    ``target`` is the index (into ``handles.object_body``) of the object the grasp is for.
    ``model``: the world's own mjx.Model where worlds differ in model fields (the clutter
    env's object slots); default ``mx``. Timing comes from ``mx`` either way. ``arm``: an
    :class:`ArmModel`, default ``schedule.arm()``; as an argument of a jitted function it
    switches the arm model without recompiling.
    """
    dt = float(mx.opt.timestep) * schedule.control_substeps
    ends = schedule.phase_ends()
    t_settle, t_descend, t_dwell, t_close, t_lift, _ = ends
    n_control = int(round(ends[-1] / dt))
    k_check = schedule.last_dwell_step(dt)
    k_closed = int(round(t_close / dt)) - 1
    geom_body = jnp.asarray(handles.geom_body)
    object_qpos = jnp.asarray(handles.object_qpos)
    object_body = jnp.asarray(handles.object_body)
    pad_l, pad_r = handles.pad_geoms
    gripper_geoms = jnp.asarray(handles.pad_geoms + (handles.palm_geom,))

    def _gripper_pressing(d, depth):
        """-> (any gripper geom pressed deeper than ``depth``, body id of the deepest
        such contact's other geom). ``depth`` may be traced: it goes to the contact
        reductions as a per-world argument (a traced closure would not survive MJX-Warp's
        pooled contacts)."""

        def pressing_dist(g1, g2, dist, depth):
            is_gripper = jnp.any(g1 == gripper_geoms) | jnp.any(g2 == gripper_geoms)
            return jnp.where(is_gripper & (dist < -depth), dist, jnp.inf)

        def not_the_gripper(g1, g2):
            return jnp.where(jnp.any(g1 == gripper_geoms), g2, g1)

        deepest, body = _deepest_contact(d, pressing_dist, not_the_gripper, geom_body, jnp.asarray(depth, jnp.float32))
        return deepest < jnp.inf, body

    def held(d, body):
        return _touching(d, geom_body, pad_l, body) & _touching(d, geom_body, pad_r, body)

    def smooth(t, start, end):
        s = jnp.clip((t - start) / (end - start), 0.0, 1.0)
        return 0.5 - 0.5 * jnp.cos(jnp.pi * s)

    @full_precision
    def execute(d: mjx.Data, command: GraspCommand, target, model=None, arm: ArmModel | None = None):
        m = mx if model is None else model
        arm = schedule.arm() if arm is None else arm
        by_force, by_penetration = arm.stop == STOP_MODELS.index("force"), arm.stop == STOP_MODELS.index("penetration")
        guarded = arm.stop != STOP_MODELS.index("none")
        # The contacts pressed deeper than this are the penetration stop's; the force stop
        # names the deepest gripper contact's body.
        press_depth = jnp.where(by_penetration, arm.penetration_m, 0.0)
        x, y, z, yaw = command.x, command.y, command.z, command.yaw
        half_open = jnp.clip(command.width / 2, 0.0, gripper.STROKE_M / 2)
        z_pre = z + schedule.approach_height_m
        z_lift = z + schedule.lift_height_m
        q_pre, reachable = waypoints_ik(x, y, z, yaw, schedule)
        body = object_body[target]
        target_z0 = d.qpos[object_qpos[target] + 2]
        d_start = scene.forward(m, place_arm(d, handles, q_pre, half_open))

        def control_step(carry, k):
            d, q_cmd, blocked, z_stop, held_after_close, blocked_by, at_limit, overflowed = carry
            t = k * dt
            tcp_z = d.site_xpos[handles.tcp_site, 2]
            ahead = t + ur5.SERVO_LAG_S
            z_nominal = jnp.where(
                ahead < t_dwell,
                z_pre + (z - z_pre) * smooth(ahead, t_settle, t_descend),
                z + (z_lift - z) * smooth(ahead, t_close, t_lift),
            )
            # The tool force against the approach: the force stop's reading (and the trace's).
            force_z = tcp_contact_wrench(d, handles)[2]
            pressing_deep, pressed_body = _gripper_pressing(d, press_depth)
            pressing = jnp.where(by_force, force_z > arm.force_n, by_penetration & pressing_deep)
            pressed = guarded & (t < t_dwell) & ~blocked & pressing
            z_stop = jnp.where(pressed, tcp_z, z_stop)
            blocked_by = jnp.where(pressed, pressed_body, blocked_by)
            short = guarded & (k == k_check) & (tcp_z - z > schedule.block_tolerance_m)
            blocked = blocked | pressed | short
            z_cmd = jnp.where(blocked, jnp.maximum(z_nominal, z_stop), z_nominal)
            closing = (t >= t_dwell) & ~blocked
            grip = jnp.where(
                closing,
                half_open + (gripper.CLOSED_TARGET_M - half_open) * smooth(t, t_dwell, t_close),
                half_open,
            )
            q_new, ok = topdown_ik(x, y, z_cmd, yaw, q_cmd)
            q_cmd = jnp.where(ok, q_new, q_cmd)
            d = d.replace(ctrl=d.ctrl.at[:6].set(q_cmd).at[handles.gripper_actuator].set(grip))
            d, at_limit_now, overflowed_now = scene.steps_counting_limits(m, d, schedule.control_substeps)
            if counting:
                at_limit, overflowed = at_limit + at_limit_now, overflowed + overflowed_now
            holding = held(d, body)
            held_after_close = jnp.where(k == k_closed, holding, held_after_close)
            carry = (d, q_cmd, blocked, z_stop, held_after_close, blocked_by, at_limit, overflowed)
            if not record:
                return carry, None
            if record == "qpos":
                return carry, d.qpos
            trace = (d.site_xpos[handles.tcp_site], _site_yaw(d, handles.tcp_site), z_cmd, contacts.penetrating_count(d))
            target_pose = jax.lax.dynamic_slice(d.qpos, (object_qpos[target],), (7,))
            return carry, trace + (force_z, target_pose)

        counting = contacts.is_warp(d_start)  # MJX's JAX solver does not report its iterations
        no_steps_yet = jnp.int32(0 if counting else -1)  # -1: not measured
        init = (d_start, q_pre, jnp.array(False), z_pre, jnp.array(False), jnp.int32(-1), no_steps_yet, no_steps_yet)
        (d_end, _, blocked, _, held_after_close, blocked_by, at_limit, overflowed), trace = jax.lax.scan(
            control_step, init, jnp.arange(n_control)
        )
        lift = d_end.qpos[object_qpos[target] + 2] - target_z0
        holding = held(d_end, body)
        success = reachable & ~blocked & holding & (lift >= schedule.min_lift_m)
        reason = jnp.where(
            ~reachable,
            UNREACHABLE,
            jnp.where(blocked, BLOCKED, jnp.where(success, OK, jnp.where(held_after_close, SLIPPED, MISSED))),
        ).astype(jnp.int32)
        d_out = d.where(reachable, d_end)  # Data.where: under MJX-Warp the contact pool is shared, not per world
        info = GraspInfo(
            success=success,
            reason=reason,
            lift_m=jnp.where(reachable, lift, 0.0),
            sim_time_s=jnp.where(reachable, n_control * dt, 0.0),
            blocked_by=jnp.where(reachable & blocked, blocked_by, -1).astype(jnp.int32),
            solver_limit_steps=jnp.where(reachable | (not counting), at_limit, 0),
            overflow_steps=jnp.where(reachable | (not counting), overflowed, 0),
            trace=trace if record else (),
        )
        return d_out, info

    return execute
