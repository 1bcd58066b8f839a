"""The generated UR5: loads in MuJoCo and MJX; MJX forward kinematics equals the DH product."""

import jax
import mujoco
import numpy as np
from mujoco import mjx

from envs import ur5


def test_model_loads_and_fk_matches_dh():
    model = mujoco.MjModel.from_xml_string(ur5.arm_only_model_xml())
    assert model.nu == 6 and model.njnt == 6
    mx = mjx.put_model(model)
    flange = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "ur5_flange")
    rng = np.random.default_rng(0)
    qs = rng.uniform(-np.pi, np.pi, (8, 6)).astype(np.float32)

    def fk(q):
        d = mjx.make_data(mx).replace(qpos=q)
        d = mjx.kinematics(mx, d)
        return d.xpos[flange], d.xmat[flange]

    pos, mat = jax.jit(jax.vmap(fk))(qs)
    for q, p, r in zip(qs, np.asarray(pos), np.asarray(mat)):
        T = ur5.forward_kinematics(q.astype(np.float64))
        np.testing.assert_allclose(p, T[:3, 3], atol=1e-3)  # within 1 mm
        np.testing.assert_allclose(r.reshape(3, 3), T[:3, :3], atol=1e-4)
    # The zero pose of the UR5 stretches the arm along -x: a2 + a3 = 0.81725 m.
    T0 = ur5.forward_kinematics(np.zeros(6))
    np.testing.assert_allclose(T0[:3, 3], [-0.81725, -0.19145, -0.005491], atol=1e-5)
