"""How far a pad pressing down on an object's top pushes it into the table, per contact model.

A force-limited descent (the default arm: protective stop past 150 N against the approach)
with the right pad landing on the middle of an object's top: a real table does not give
way, so the arm stops. MuJoCo's soft contacts give way by an amount that depends on the
cone, the contact time constant and impedance, and on the object's mass (the contact's
stiffness scales with the effective mass). Prints, per variant and object, the deepest the
object went below its resting height during the attempt, the largest TCP force and how the
attempt ended. One compilation per variant (the objects share one scene).

    python experiments/press_light_object.py --variant elliptic cone=elliptic \\
        --variant elliptic_8ms cone=elliptic geom_solref=0.008
    # KEY=VALUE: scene.PhysicsOptions fields, or geom_solref=T (every geom's time constant,
    # seconds) and geom_solimp=DMIN,DMAX,WIDTH (every geom's impedance)
"""

import argparse

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from envs import grasp_execution as ge
from envs import objects, scene

FAR = 1.0  # metres: where the objects not being pressed wait
WIDTH_M, GRASP_Z_M = 0.075, 0.015
# The grasp point this far along -x from the object's centre puts the right pad (inner face
# at +WIDTH/2, 9 mm thick) over the middle of the object's top, the left pad over free table.
PAD_OVER_CENTRE_X = -(WIDTH_M / 2 + 0.0045)


def physics_and_geom_overrides(pairs):
    physics, geom, defaults = {}, {}, scene.PhysicsOptions()
    for kv in pairs:
        key, value = kv.split("=", 1)
        if key == "geom_solref":
            geom["solref"] = float(value)
        elif key == "geom_solimp":
            geom["solimp"] = tuple(float(x) for x in value.split(","))
        elif hasattr(defaults, key):
            physics[key] = type(getattr(defaults, key))(value)
        else:
            raise SystemExit(f"unknown option {key!r}: a scene.PhysicsOptions field, geom_solref or geom_solimp")
    return scene.PhysicsOptions(**physics), geom


def run_variant(pairs, names):
    physics, geom = physics_and_geom_overrides(pairs)
    specs = [objects.OBJECTS[n] for n in names]
    model, handles = scene.compile_scene(specs, physics=physics)
    if "solref" in geom:
        model.geom_solref[:, 0] = geom["solref"]
    if "solimp" in geom:
        model.geom_solimp[:, :3] = geom["solimp"]
    mx = mjx.put_model(model)
    d0 = ge.place_arm(mjx.make_data(mx), handles, jnp.asarray(ge.home_configuration()), 0.04)
    execute = ge.make_grasp_executor(mx, handles, record=True)

    def press(target):
        d_init = jax.lax.optimization_barrier(d0)
        qpos = d_init.qpos
        for i, a in enumerate(handles.object_qpos):
            here = target == i
            x = jnp.where(here, 0.0, FAR + 0.2 * i)
            qpos = qpos.at[a : a + 3].set(jnp.stack([x, jnp.where(here, 0.0, FAR), 0.0005]))
        d = scene.forward(mx, d_init.replace(qpos=qpos))
        cmd = ge.GraspCommand(jnp.float32(PAD_OVER_CENTRE_X), 0.0, jnp.float32(GRASP_Z_M), 0.0, jnp.float32(WIDTH_M))
        return execute(d, cmd, target, arm=ge.GraspSchedule().arm())

    run = scene.jit(press)
    rows = []
    for i, name in enumerate(names):
        _, info = run(jnp.int32(i))
        force, pose = np.asarray(info.trace[4]), np.asarray(info.trace[5])
        rows.append((name, specs[i].mass_kg, -1000 * min(0.0, float(pose[:, 2].min())), float(force.max()), ge.REASONS[int(info.reason)]))
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=["brown_brick", "red_block", "tomato_soup_can"])
    p.add_argument("--variant", nargs="+", action="append", default=[], metavar=("NAME", "KEY=VALUE"))
    p.add_argument("--no_base", action="store_true", help="only the --variant rows")
    a = p.parse_args()
    variants = ([] if a.no_base else [("default", [])]) + [(v[0], v[1:]) for v in a.variant]
    print("| contact model | object | mass | deepest below rest | largest TCP force | ended |")
    print("|---|---|---:|---:|---:|---|")
    for name, pairs in variants:
        for obj, mass, sink_mm, force_n, reason in run_variant(pairs, a.objects):
            print(f"| {name} {' '.join(pairs)} | {obj} | {1000 * mass:.0f} g | {sink_mm:.1f} mm | {force_n:.0f} N | {reason} |", flush=True)


if __name__ == "__main__":
    main()
