"""How far from its centre of mass an object can be gripped before it turns out of the grip.

A parallel-jaw grasp across an object's long axis, at a distance ``r`` from its centre of
mass along that axis, lifts the object by two contacts on the closing line. Gravity (and the
lift's acceleration) turns the object about that line with a torque ``m (g + a) r``; only
the pads' torsional friction (MuJoCo condim 4: ``mu_t`` times the normal force, per pad)
resists it, so a rigid grip holds while

    m (g + a) r  <=  2 mu_t F_pad.

This script grips one object alone on the table at a row of offsets along its long axis
(MJX's JAX implementation, the evaluation's grasp executor and default arm), at each
torsional coefficient asked for (every geom's, so the contact's, since MuJoCo mixes by the
maximum), and prints how each attempt ended, how far the object tilted about the closing
line and rose, beside the two bounds of the inequality: the offset past which the static
torque exceeds the pads' budget (``a = 0``) and the one past which the lift's peak
acceleration does. One compilation: the coefficient is model data.

    python experiments/offset_grasp.py                                  # dumbbell, 0-90 mm
    python experiments/offset_grasp.py --object clamp --z 0.005 --width 0.085 \\
        --offsets 0 0.02 0.04 0.05 0.06 --torsion 0.005
"""

from __future__ import annotations

import argparse
import json
import math
import time

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from envs import grasp_execution as ge
from envs import gripper, objects, scene

GRAVITY = 9.81
# Per pad, at the actuator's force limit: the position servo squeezes with half of it from
# each side (envs/gripper.py).
PAD_FORCE_N = gripper.GRIP_FORCE_N / 2


def lift_peak_acceleration(schedule: ge.GraspSchedule = ge.GraspSchedule()) -> float:
    """The lift's largest upward acceleration, m/s^2: the cosine profile of
    ``lift_height_m`` over the lift phase peaks at h pi^2 / (2 T^2)."""
    t = schedule.lift_s
    return schedule.lift_height_m * math.pi**2 / (2 * t**2)


def critical_offsets(mass_kg: float, torsion_m: float, schedule: ge.GraspSchedule = ge.GraspSchedule()):
    """-> (static, at the lift's peak acceleration): the offsets (metres) past which the
    turning torque exceeds the two pads' torsional friction at ``PAD_FORCE_N`` each."""
    budget = 2 * torsion_m * PAD_FORCE_N
    return budget / (mass_kg * GRAVITY), budget / (mass_kg * (GRAVITY + lift_peak_acceleration(schedule)))


def _pitch(quat):
    """Tilt (radians) of a body's x axis out of the table plane, from its (w, x, y, z) quaternion."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return np.arcsin(np.clip(2 * (x * z - w * y), -1.0, 1.0))


def run(object_name, offsets, torsions, z, width):
    spec = objects.OBJECTS[object_name]
    model, handles = scene.compile_scene([spec])
    mx = mjx.put_model(model)
    schedule = ge.GraspSchedule()
    execute = ge.make_grasp_executor(mx, handles, schedule, record=True)
    d0 = ge.place_arm(mjx.make_data(mx), handles, jnp.asarray(ge.home_configuration()), gripper.STROKE_M / 2)
    a = handles.object_qpos[0]

    def attempt(offset, torsion):
        m = mx.replace(geom_friction=mx.geom_friction.at[:, 1].set(torsion))
        d_init = jax.lax.optimization_barrier(d0)
        # The object's frame at the origin, its long axis along world x; the grasp closes
        # along world y (yaw pi/2), ``offset`` along +x from the frame.
        d = scene.forward(m, d_init.replace(qpos=d_init.qpos.at[a : a + 3].set(jnp.array([0.0, 0.0, 0.0005]))))
        d, _, _ = scene.steps_counting_limits(m, d, 100)  # 0.4 s: the object finds its rest
        cmd = ge.GraspCommand(offset, jnp.float32(0.0), jnp.float32(z), jnp.float32(math.pi / 2), jnp.float32(width))
        _, info = execute(d, cmd, 0, model=m)
        return info, d.qpos[a : a + 7], d.xipos[handles.object_body[0]]

    run_attempt = scene.jit(attempt)
    for torsion in torsions:
        for offset in offsets:
            t = time.perf_counter()
            info, rest, com = run_attempt(jnp.float32(offset), jnp.float32(torsion))
            pose = np.asarray(info.trace[5])
            tilt = np.degrees(np.abs(_pitch(pose[:, 3:]) - _pitch(np.asarray(rest)[3:])))
            static, peak = critical_offsets(spec.mass_kg, torsion, schedule)
            yield dict(
                object=object_name, mass_kg=spec.mass_kg, torsion_m=float(torsion), offset_m=float(offset),
                # the grasp's distance from the centre of mass along the long axis, as placed
                com_offset_m=float(abs(offset - float(com[0]))),
                reason=ge.REASONS[int(info.reason)], lift_m=float(info.lift_m), max_tilt_deg=float(tilt.max()),
                end_tilt_deg=float(tilt[-1]), critical_static_m=static, critical_lift_m=peak,
                seconds=time.perf_counter() - t,
            )


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--object", default="dumbbell")
    p.add_argument("--offsets", type=float, nargs="+", default=[0.0, 0.02, 0.04, 0.05, 0.055, 0.06, 0.07, 0.08, 0.09])
    p.add_argument("--torsion", type=float, nargs="+", default=[gripper.PAD_TORSIONAL_FRICTION_M],
                   help="torsional friction coefficients (metres) to run, every geom's")
    p.add_argument("--z", type=float, default=0.024, help="TCP height above the table, metres (the evaluation's for the dumbbell)")
    p.add_argument("--width", type=float, default=0.075, help="opening before closing, metres")
    p.add_argument("--json", help="also write the rows here")
    a = p.parse_args()
    print(f"lift's peak acceleration {lift_peak_acceleration():.2f} m/s^2; pad force {PAD_FORCE_N:.0f} N")
    print("| torsion mm | offset from the centre of mass mm | ended | lift mm | largest tilt deg | tilt at the end deg | bound static / at the lift's peak mm |")
    print("|---:|---:|---|---:|---:|---:|---|")
    rows = []
    for r in run(a.object, a.offsets, a.torsion, a.z, a.width):
        rows.append(r)
        print(f"| {1000 * r['torsion_m']:.1f} | {1000 * r['com_offset_m']:.0f} | {r['reason']} | {1000 * r['lift_m']:.0f} | "
              f"{r['max_tilt_deg']:.1f} | {r['end_tilt_deg']:.1f} | {1000 * r['critical_static_m']:.0f} / {1000 * r['critical_lift_m']:.0f} |",
              flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
