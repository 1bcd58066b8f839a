"""Does MJX's contact budget lose contacts C MuJoCo finds? For a physics setting (e.g. a
smaller ``max_geom_pairs``, a candidate speed-up), settles exp2 scenes in MJX and checks,
scene by scene, that every geom pair C MuJoCo finds touching in the same state (on the
world's own model, ``env.mj_model``) is among the contacts MJX kept. Exits 1 if any scene
loses one. The test suite checks the default setting on three scenes
(``test_spare_geoms_touch_nothing_and_the_scene_keeps_its_contacts``).

    python bench/check_contact_budget.py --max_geom_pairs 24 --scenes 8
"""

import argparse

import jax
import mujoco
import numpy as np

import envs


def lost_pairs(env, state):
    """Geom pairs C MuJoCo finds penetrating that MJX did not keep (within 1 mm)."""
    contact = state.data._impl.contact
    dist, g1, g2 = (np.asarray(x) for x in (contact.dist, contact.geom1, contact.geom2))
    kept = {tuple(sorted((int(a), int(b)))) for a, b, d in zip(g1, g2, dist) if d < 1e-3}
    m = env.mj_model(state.slot_object)
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(state.data.qpos)
    mujoco.mj_forward(m, d)
    reference = {tuple(sorted((int(c.geom1), int(c.geom2)))) for c in d.contact[: d.ncon] if c.dist < 0}
    return reference - kept, len(reference)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max_geom_pairs", type=int, default=32)
    ap.add_argument("--max_contact_points", type=int, default=48)
    ap.add_argument("--scenes", type=int, default=8)
    a = ap.parse_args()
    physics = dict(max_geom_pairs=a.max_geom_pairs, max_contact_points=a.max_contact_points)
    env = envs.make("ur5_clutter", object_set="exp2", image_width=32, image_height=24, physics=physics)
    reset = jax.jit(env.reset)
    bad = 0
    for k in range(a.scenes):
        lost, n = lost_pairs(env, reset(jax.random.PRNGKey(100 + k)))
        bad += bool(lost)
        print(f"scene {k}: {n} touching pairs in C MuJoCo, {len(lost)} not kept by MJX {sorted(lost)}")
    print(f"{physics}: {bad} of {a.scenes} scenes lost contacts")
    raise SystemExit(1 if bad else 0)


if __name__ == "__main__":
    main()
