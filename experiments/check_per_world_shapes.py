"""Does MJX give each world of a vmapped batch its own collision shapes? (The premise of a
5-slot clutter model whose slots take each world's objects' shapes; see envs/README.md.)

One free box on a plane; two worlds whose box half-size is 2 cm and 5 cm (geom_size,
geom_rbound, geom_aabb and body_mass replaced per world with ``Model.tree_replace`` inside the
vmapped function). After 0.8 s each box must rest at its own half-size.
On a 2-core CPU: 19.9 and 49.6 mm. ``--impl warp`` asks the same of MJX's Warp
implementation (needs ``pip install warp-lang``; runs on a CPU too).

    python experiments/check_per_world_shapes.py [--impl warp]
"""

import argparse

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

XML = """<mujoco><option timestep="0.004"/>
<worldbody><geom type="plane" size="0 0 0.05"/>
<body pos="0 0 0.2"><freejoint/><geom type="box" size="0.02 0.02 0.02" mass="0.1"/></body>
</worldbody></mujoco>"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--impl", default="jax", choices=["jax", "warp"])
    impl = ap.parse_args().impl
    m = mujoco.MjModel.from_xml_string(XML)
    mx = mjx.put_model(m, impl=impl)
    # Warp pools contacts over all worlds (naconmax) and sizes constraints per world (njmax).
    d0 = mjx.make_data(m, impl=impl) if impl == "jax" else mjx.make_data(m, impl=impl, naconmax=64, njmax=64)
    box = 1  # geom 0 is the plane

    def resting_height(half, mass):
        h3 = jnp.stack([half, half, half])
        world_model = mx.tree_replace(
            {
                "geom_size": mx.geom_size.at[box].set(h3),
                "geom_rbound": mx.geom_rbound.at[box].set(half * jnp.sqrt(3.0)),
                "geom_aabb": mx.geom_aabb.at[box, 3:].set(h3),
                "body_mass": mx.body_mass.at[1].set(mass),
            }
        )
        d = jax.lax.fori_loop(0, 200, lambda _, dd: mjx.step(world_model, dd), d0)
        return d.qpos[2]

    halves = jnp.array([0.02, 0.05])
    z = np.asarray(jax.jit(jax.vmap(resting_height))(halves, jnp.array([0.1, 0.5])))
    print("half-size (mm):", np.asarray(halves) * 1e3, " resting height (mm):", np.round(z * 1e3, 1))
    ok = np.allclose(z, np.asarray(halves), atol=1e-3)
    print(f"{impl}: per-world shapes honoured:", ok)
    raise SystemExit(0 if ok else 1)


if __name__ == "__main__":
    main()
