"""The generated UR5: loads in MuJoCo and MJX; MJX forward kinematics equals the DH product."""

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from envs import ur5


@pytest.mark.slow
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


def _random_topdown_targets(n, seed):
    rng = np.random.default_rng(seed)
    # Inside the workspace the env uses (table around the world origin), TCP 1-30 cm up.
    return np.stack(
        [rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, n), rng.uniform(0.01, 0.3, n), rng.uniform(-np.pi, np.pi, n)],
        -1,
    ).astype(np.float32)


@pytest.mark.slow
def test_analytic_ik_all_branches_reproduce_the_pose():
    rng = np.random.default_rng(1)
    n_checked = 0
    for _ in range(40):
        q = rng.uniform(-np.pi, np.pi, 6)
        if abs(np.sin(q[4])) < 0.1 or abs(np.sin(q[2])) < 0.1:
            continue  # keep off the wrist and elbow singularities
        T = ur5.forward_kinematics(q)
        qs, ok = ur5.ik_all_branches(np.asarray(T, np.float32))
        qs, ok = np.asarray(qs), np.asarray(ok)
        # The configuration the pose came from is one of the branches (mod 2 pi) ...
        diff = np.angle(np.exp(1j * (qs - q)))
        assert np.any(ok & np.all(np.abs(diff) < 1e-3, -1))
        # ... and every branch reported as a solution reproduces the pose.
        for branch in qs[ok]:
            np.testing.assert_allclose(ur5.forward_kinematics(branch.astype(np.float64)), T, atol=2e-5)
            n_checked += 1
    assert n_checked >= 4 * 20


def test_topdown_ik_round_trip_and_unreachable_flagged():
    from envs import grasp_execution as ge
    from envs import scene

    targets = _random_topdown_targets(64, seed=2)
    q_ref = np.asarray(scene.Q_NOMINAL, np.float32)
    q, ok = jax.jit(jax.vmap(lambda t: ge.topdown_ik(t[0], t[1], t[2], t[3], q_ref)))(targets)
    assert bool(np.all(ok))
    pos, yaw = jax.vmap(ge.tcp_pose)(q)
    np.testing.assert_allclose(np.asarray(pos), targets[:, :3], atol=1e-3)
    yaw_err = np.angle(np.exp(2j * (np.asarray(yaw) - targets[:, 3]))) / 2  # the gripper is symmetric
    assert np.max(np.abs(np.degrees(yaw_err))) < 0.1
    # Out of reach (2 m away; right above the base's axis inside the wrist radius).
    far = ge.topdown_ik(np.float32(2.0), np.float32(0.0), np.float32(0.1), np.float32(0.0), q_ref)
    assert not bool(far[1])
    np.testing.assert_array_equal(np.asarray(far[0]), q_ref)  # not clipped towards the target
    inside = ge.topdown_ik(np.float32(scene.ROBOT_BASE[0]), np.float32(0.0), np.float32(0.3), np.float32(0.0), q_ref)
    assert not bool(inside[1])


@pytest.mark.slow
def test_servos_settle_on_ik_targets_within_2mm_1deg():
    """The generated arm + gripper, driven by its position servos to IK joint targets at
    random top-down poses, settles within 2 mm and 1 degree (MJX physics, gravity on)."""
    from envs import grasp_execution as ge
    from envs import scene

    model, handles = scene.compile_scene([])
    mx = mjx.put_model(model)
    targets = _random_topdown_targets(4, seed=3)
    q_ref = np.asarray(scene.Q_NOMINAL, np.float32)
    home = jax.numpy.asarray(ge.home_configuration())

    def settle(target):
        q, _ = ge.topdown_ik(target[0], target[1], target[2], target[3], q_ref)
        d = ge.place_arm(mjx.make_data(mx), handles, home, 0.02)
        d = jax.lax.optimization_barrier(d)  # else XLA constant-folds physics on it (slow compile)
        d = d.replace(ctrl=d.ctrl.at[:6].set(q))
        d = jax.lax.fori_loop(0, 250, lambda _, dd: mjx.step(mx, dd), d)  # 1 s
        return d.site_xpos[handles.tcp_site], d.site_xmat[handles.tcp_site].reshape(3, 3)

    run = jax.jit(settle)  # one by one: vmapped MJX steps compile very slowly on XLA's CPU backend
    pos, mat = (np.stack(x) for x in zip(*[[np.asarray(a) for a in run(t)] for t in targets]))
    err_mm = 1000 * np.linalg.norm(np.asarray(pos) - targets[:, :3], axis=-1)
    assert np.max(err_mm) <= 2.0, err_mm
    closing = np.asarray(mat)[:, :, 0]  # TCP x axis = closing direction
    yaw_err = np.angle(np.exp(2j * (np.arctan2(closing[:, 1], closing[:, 0]) - targets[:, 3]))) / 2
    assert np.max(np.abs(np.degrees(yaw_err))) <= 1.0
    down = np.asarray(mat)[:, 2, 2]  # TCP z axis points down
    assert np.all(down < -np.cos(np.radians(1.0)))
