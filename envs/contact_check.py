"""The contact budget's check against C MuJoCo: does MJX keep every contact C MuJoCo finds
in the same state? (Used by the tests and ``experiments/check_contact_budget.py``.) Kept out
of :mod:`envs.clutter`, which this module imports, and of :mod:`envs.contacts`, which
:mod:`envs.clutter` imports."""

from __future__ import annotations

import mujoco
import numpy as np

from envs.clutter import ClutterEnv, State


def kept_and_reference_contacts(env: ClutterEnv, state: State):
    """The contact budget's check: -> (geom pairs MJX kept in ``state``, touching or within
    1 mm; geom pairs C MuJoCo finds penetrating in the same state on the world's own model,
    ``env.mj_model``). Pairs are sorted (geom1, geom2) tuples; every reference pair should
    be kept. One world, NumPy (not jit-able); MJX's JAX implementation only."""
    if env.config.physics_impl != "jax":
        raise NotImplementedError("kept_and_reference_contacts reads the JAX implementation's per-world contact list")
    contact = state.data._impl.contact
    dist, g1, g2 = (np.asarray(x) for x in (contact.dist, contact.geom1, contact.geom2))
    kept = {tuple(sorted((int(a), int(b)))) for a, b, dd in zip(g1, g2, dist) if dd < 1e-3}
    m = env.mj_model(state.slot_object)
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(state.data.qpos)
    mujoco.mj_forward(m, d)
    reference = {tuple(sorted((int(c.geom1), int(c.geom2)))) for c in d.contact[: d.ncon] if c.dist < 0}
    return kept, reference
