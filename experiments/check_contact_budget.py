"""Does MJX's contact budget lose contacts C MuJoCo finds? For a physics setting (e.g. a
smaller ``max_geom_pairs``, a candidate speed-up), settles exp2 scenes in MJX and checks,
scene by scene, that every geom pair C MuJoCo finds touching in the same state (on the
world's own model, ``env.mj_model``) is among the contacts MJX kept. Exits 1 if any scene
loses one. The test suite checks the default setting on three scenes
(``test_spare_geoms_touch_nothing_and_the_scene_keeps_its_contacts``).

    python experiments/check_contact_budget.py --max_geom_pairs 24 --scenes 8
"""

import argparse

import jax

import envs
from envs import contact_check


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
        kept, reference = contact_check.kept_and_reference_contacts(env, reset(jax.random.PRNGKey(100 + k)))
        lost = reference - kept
        bad += bool(lost)
        print(f"scene {k}: {len(reference)} touching pairs in C MuJoCo, {len(lost)} not kept by MJX {sorted(lost)}")
    print(f"{physics}: {bad} of {a.scenes} scenes lost contacts")
    raise SystemExit(1 if bad else 0)


if __name__ == "__main__":
    main()
