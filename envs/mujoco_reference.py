"""One grasp attempt in C MuJoCo: the reference MJX's two implementations are checked against.

MJX's JAX implementation and MJX-Warp each have their own collision functions, contact
budgets and solver code; C MuJoCo is the engine both port. Where the two disagree on the
same scene and grasp, :func:`execute_in_mujoco` runs the attempt once more with
``mujoco.mj_step``: the same world (:meth:`ClutterEnv.mj_model`, same bodies and geom ids),
the same starting state (the scene's ``Data`` mechanical fields) and the same control law as
``grasp_execution.make_grasp_executor`` (waypoint IK, guarded descent with the arm model's
stop, dwell, close, lift, hold; the same success and failure rules), step by step on the
host in float64. C MuJoCo keeps every contact its collision functions find (no per-world
cap), so it also tells whether a cap changed an outcome.

Not a fast path: one attempt takes a few seconds of Python (two jitted IK calls per control
step). For arbitration on a handful of attempts (``experiments/engine_agreement.py``).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import mujoco
import numpy as np

from envs import grasp_execution as ge
from envs import gripper, ur5


@dataclasses.dataclass(frozen=True)
class ReferenceOutcome:
    """How the attempt ended in C MuJoCo (fields as ``grasp_execution.GraspInfo``'s)."""

    reason: str  # one of grasp_execution.REASONS
    success: bool
    lift_m: float  # how far the target rose, metres
    held_after_close: bool  # both pads touched the target when closing ended
    blocked_by: int  # body id the protective stop pressed into, -1 none
    target_pose: np.ndarray  # (7,) the target's final free-joint qpos
    qpos_trace: np.ndarray | None = None  # with record=True: (n_control, nq) qpos after each control step


@functools.cache
def _ik_functions():
    return jax.jit(ge.topdown_ik), jax.jit(ge.tcp_jacobian), jax.jit(ge.waypoints_ik, static_argnames="schedule")


def _smooth(t, start, end):
    s = np.clip((t - start) / (end - start), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * s)


def _contacts(data):
    """-> (geom1, geom2, dist) arrays of the current contacts."""
    n = data.ncon
    c = data.contact
    return np.asarray(c.geom1[:n]), np.asarray(c.geom2[:n]), np.asarray(c.dist[:n])


def _touching(data, geom_body, pad, body):
    g1, g2, dist = _contacts(data)
    hit = ((g1 == pad) & (geom_body[g2] == body)) | ((g2 == pad) & (geom_body[g1] == body))
    return bool(np.any(hit & (dist < 1e-3)))


def _held(data, geom_body, pads, body):
    """Both pads touch ``body`` (grasp_execution's ``held``)."""
    return all(_touching(data, geom_body, pad, body) for pad in pads)


def _deepest_gripper_contact(data, geom_body, gripper_geoms, depth):
    """-> (whether a gripper geom presses deeper than ``depth``, the body id of the deepest
    such contact's other geom, -1 when none)."""
    g1, g2, dist = _contacts(data)
    first, second = np.isin(g1, gripper_geoms), np.isin(g2, gripper_geoms)
    selected = (first | second) & (dist < -depth)
    if not np.any(selected):
        return False, -1
    i = np.flatnonzero(selected)[np.argmin(dist[selected])]
    other = g2[i] if first[i] else g1[i]
    return True, int(geom_body[other])


def execute_in_mujoco(env, state, command, target: int, arm: ge.ArmModel | None = None,
                      record: bool = False) -> ReferenceOutcome:
    """Runs ``command`` (a :class:`grasp_execution.GraspCommand` of scalars) on the one
    world ``state`` (an unbatched ``ClutterEnv`` State) in C MuJoCo, for the object in slot
    ``target`` (0-based). ``arm``: default the env's schedule's arm model. ``record``: also
    keep qpos after every control step (``ReferenceOutcome.qpos_trace``). The state is not
    changed."""
    schedule, handles = env.schedule, env.handles
    if isinstance(target, bool) or int(target) != target or not 0 <= target < len(handles.object_body):
        raise ValueError(f"target must be a 0-based slot index in [0, {len(handles.object_body)}), got {target!r}")
    target = int(target)
    arm = schedule.arm() if arm is None else arm
    stop = ge.STOP_MODELS[int(arm.stop)]
    topdown_ik, tcp_jacobian, waypoints_ik = _ik_functions()
    model = env.mj_model(np.asarray(state.slot_object))
    data = mujoco.MjData(model)
    for name in env.STATE_FIELDS:
        value = np.asarray(getattr(state.data, name), np.float64)
        target_field = getattr(data, name)
        if np.shape(target_field) != np.shape(value):
            raise ValueError(f"Data.{name}: the state's shape {np.shape(value)} is not the C model's {np.shape(target_field)}")
        if np.ndim(target_field) == 0:
            data.time = float(value)
        else:
            target_field[...] = value

    dt = float(model.opt.timestep) * schedule.control_substeps
    t_settle, t_descend, t_dwell, t_close, t_lift, t_end = schedule.phase_ends()
    n_control = int(round(t_end / dt))
    k_check = schedule.last_dwell_step(dt)
    k_closed = int(round(t_close / dt)) - 1
    geom_body = np.asarray(handles.geom_body)
    gripper_geoms = np.asarray(handles.pad_geoms + (handles.palm_geom,))
    arm_q = np.asarray(handles.arm_qpos)
    fingers = np.asarray(handles.finger_qpos)
    body = int(handles.object_body[target])
    qadr = int(handles.object_qpos[target])

    x, y, z, yaw = (float(v) for v in (command.x, command.y, command.z, command.yaw))
    half_open = float(np.clip(float(command.width) / 2, 0.0, gripper.STROKE_M / 2))
    z_pre, z_lift = z + schedule.approach_height_m, z + schedule.lift_height_m
    f32 = np.float32
    q_pre, reachable = waypoints_ik(f32(x), f32(y), f32(z), f32(yaw), schedule=schedule)
    q_pre, reachable = np.asarray(q_pre, np.float64), bool(reachable)
    target_z0 = float(data.qpos[qadr + 2])
    if not reachable:
        return ReferenceOutcome("unreachable", False, 0.0, False, -1, data.qpos[qadr:qadr + 7].copy())

    # The pre-grasp placement (grasp_execution.place_arm).
    data.qpos[arm_q], data.qpos[fingers] = q_pre, half_open
    data.qvel[arm_q], data.qvel[fingers] = 0.0, 0.0
    data.ctrl[:6], data.ctrl[handles.gripper_actuator] = q_pre, half_open
    mujoco.mj_forward(model, data)

    press_depth = float(arm.penetration_m) if stop == "penetration" else 0.0
    q_cmd, blocked, z_stop, held_after_close, blocked_by = q_pre, False, z_pre, False, -1
    trace = [] if record else None
    for k in range(n_control):
        t = k * dt
        tcp_z = float(data.site_xpos[handles.tcp_site, 2])
        ahead = t + ur5.SERVO_LAG_S
        if ahead < t_dwell:
            z_nominal = z_pre + (z - z_pre) * _smooth(ahead, t_settle, t_descend)
        else:
            z_nominal = z + (z_lift - z) * _smooth(ahead, t_close, t_lift)
        jac = np.asarray(tcp_jacobian(data.qpos[arm_q].astype(f32)), np.float64)
        force_z = float(np.linalg.solve(jac.T, data.qfrc_constraint[arm_q])[2])
        pressing_deep, pressed_body = _deepest_gripper_contact(data, geom_body, gripper_geoms, press_depth)
        pressing = force_z > float(arm.force_n) if stop == "force" else (stop == "penetration" and pressing_deep)
        pressed = stop != "none" and t < t_dwell and not blocked and pressing
        if pressed:
            z_stop, blocked_by = tcp_z, pressed_body
        short = stop != "none" and k == k_check and tcp_z - z > schedule.block_tolerance_m
        blocked = blocked or pressed or short
        z_cmd = max(z_nominal, z_stop) if blocked else z_nominal
        closing = t >= t_dwell and not blocked
        grip = half_open + (gripper.CLOSED_TARGET_M - half_open) * _smooth(t, t_dwell, t_close) if closing else half_open
        q_new, ok = topdown_ik(f32(x), f32(y), f32(z_cmd), f32(yaw), q_cmd.astype(f32))
        if bool(ok):
            q_cmd = np.asarray(q_new, np.float64)
        data.ctrl[:6], data.ctrl[handles.gripper_actuator] = q_cmd, grip
        for _ in range(schedule.control_substeps):
            mujoco.mj_step(model, data)
        if record:
            trace.append(data.qpos.copy())
        if k == k_closed:
            held_after_close = _held(data, geom_body, handles.pad_geoms, body)

    lift = float(data.qpos[qadr + 2]) - target_z0
    holding = _held(data, geom_body, handles.pad_geoms, body)
    success = not blocked and holding and lift >= schedule.min_lift_m
    if blocked:
        reason = "blocked"
    elif success:
        reason = "ok"
    else:
        reason = "slipped" if held_after_close else "missed"
    return ReferenceOutcome(reason, success, lift, held_after_close, blocked_by if blocked else -1,
                            data.qpos[qadr:qadr + 7].copy(), np.stack(trace) if record else None)
