"""Grasp execution on the MJX UR5 + gripper, real physics, one batched call for all cases.

Scenes: one 5 cm, 100 g block on the table (a second one parked far away, or placed beside
it). Every case runs through the same jitted attempt (compiled once for the module). The
cases run one by one, not vmapped: on XLA's CPU backend a vmapped MJX step of this model
compiled for more than 5 minutes (batched worlds are exercised on the GPU by
``bench/bench_grasp.py``).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx

from envs import grasp_execution as ge
from envs import objects, scene

BLOCK = objects.ObjectSpec("block", (objects._box(0.025, 0.025, 0.025),), 0.1, "test block 50 mm, 100 g")
FAR = (1.0, 1.0)  # the second block's spot when it is not in the scene

# (grasp x, y, yaw, block x, y, second block x, y, expected success, allowed reasons)
CASES = [
    (0.0, 0.0, 0.0, 0.0, 0.0, *FAR, True, ("ok",)),
    (0.12, 0.1, 0.7, 0.12, 0.1, *FAR, True, ("ok",)),
    (-0.12, -0.1, -1.2, -0.12, -0.1, *FAR, True, ("ok",)),
    (0.1, -0.12, 1.5, 0.1, -0.12, *FAR, True, ("ok",)),
    (0.1, 0.0, 0.0, 0.0, 0.0, *FAR, False, ("missed",)),  # 10 cm beside the block
    # A second block 5 mm beside the first, across the closing direction: the finger lands on it.
    (0.0, 0.0, 0.0, 0.0, 0.0, 0.055, 0.0, False, ("blocked", "missed")),
    (2.0, 0.0, 0.0, 0.0, 0.0, *FAR, False, ("unreachable",)),
]
GRASP_Z, WIDTH = 0.015, 0.075


@pytest.fixture(scope="module")
def outcome():
    model, handles = scene.compile_scene([BLOCK, BLOCK])
    mx = mjx.put_model(model)
    d0 = ge.place_arm(mjx.make_data(mx), handles, jnp.asarray(ge.home_configuration()), 0.04)
    execute = ge.make_grasp_executor(mx, handles, record=True)

    def attempt(case):
        x, y, yaw, bx, by, x2, y2 = case
        # Not a compile-time constant: XLA would spend minutes constant-folding physics on it.
        d_init = jax.lax.optimization_barrier(d0)
        qpos = d_init.qpos
        for i, (px, py) in enumerate(((bx, by), (x2, y2))):
            a = handles.object_qpos[i]
            qpos = qpos.at[a : a + 3].set(jnp.stack([px, py, 0.0005]))
        d = scene.forward(mx, d_init.replace(qpos=qpos))
        return execute(d, ge.GraspCommand(x, y, jnp.float32(GRASP_Z), yaw, jnp.float32(WIDTH)), 0)

    cases = jnp.asarray([c[:7] for c in CASES], jnp.float32)
    run = jax.jit(attempt)

    def run_all():
        outs = [run(c) for c in cases]
        return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *outs)

    d, info = run_all()
    d_again, info_again = run_all()
    return handles, cases, d, info, d_again, info_again


@pytest.mark.parametrize("i", range(len(CASES)))
def test_grasp_outcome(outcome, i):
    _, _, _, info, _, _ = outcome
    expect_success, allowed = CASES[i][7], CASES[i][8]
    reason = ge.REASONS[int(info.reason[i])]
    assert bool(info.success[i]) == expect_success, (i, reason, float(info.lift_m[i]))
    assert reason in allowed, (i, reason)
    if expect_success:
        assert float(info.lift_m[i]) >= 0.15  # lifted >= 15 cm
    handles = outcome[0]
    blocked_by = int(info.blocked_by[i])
    if reason == "blocked":  # the stop names what it pressed into: here the second block
        assert blocked_by in (-1, handles.object_body[1]), blocked_by
    else:
        assert blocked_by == -1


def test_waypoints_tracked_within_2mm_1deg(outcome):
    """At the end of the dwell (before closing) the TCP is at the grasp pose."""
    _, cases, _, info, _, _ = outcome
    s = ge.GraspSchedule()
    k = int(round((s.settle_s + s.descend_s + s.dwell_s) / (2 * 0.004))) - 1
    pos, yaw, _, _ = info.trace
    free = [i for i, c in enumerate(CASES) if c[7]]
    err_mm = 1000 * np.linalg.norm(np.asarray(pos[free, k]) - np.c_[np.asarray(cases[free, :2]), np.full(len(free), GRASP_Z)], axis=-1)
    assert np.max(err_mm) <= 2.0, err_mm
    yaw_err = np.angle(np.exp(2j * (np.asarray(yaw[free, k]) - np.asarray(cases[free, 2])))) / 2
    assert np.max(np.abs(np.degrees(yaw_err))) <= 1.0


def test_no_nan_and_deterministic(outcome):
    _, _, d, info, d_again, info_again = outcome
    assert np.all(np.isfinite(np.asarray(d.qpos))) and np.all(np.isfinite(np.asarray(d.qvel)))
    np.testing.assert_array_equal(np.asarray(d.qpos), np.asarray(d_again.qpos))
    np.testing.assert_array_equal(np.asarray(info.reason), np.asarray(info_again.reason))


def test_unreachable_leaves_the_world_untouched(outcome):
    handles, _, d, info, _, _ = outcome
    i = len(CASES) - 1
    assert ge.REASONS[int(info.reason[i])] == "unreachable"
    a = handles.object_qpos[0]
    np.testing.assert_allclose(np.asarray(d.qpos[i, a : a + 3]), [0.0, 0.0, 0.0005], atol=1e-6)
    assert float(info.sim_time_s[i]) == 0.0


def test_without_protective_stop_the_arm_drives_on():
    """protective_stop=False (a plain position-controlled arm): a finger landing on the
    neighbour is never ``blocked``; the arm presses on, closes and lifts; no NaN."""
    model, handles = scene.compile_scene([BLOCK, BLOCK])
    mx = mjx.put_model(model)
    d0 = ge.place_arm(mjx.make_data(mx), handles, jnp.asarray(ge.home_configuration()), 0.04)
    execute = ge.make_grasp_executor(mx, handles, ge.GraspSchedule(protective_stop=False))

    @jax.jit
    def attempt(d_init):
        qpos = d_init.qpos
        for i, px in enumerate((0.0, 0.055)):  # the "finger lands on it" case above
            a = handles.object_qpos[i]
            qpos = qpos.at[a : a + 3].set(jnp.stack([jnp.float32(px), 0.0, 0.0005]))
        d = scene.forward(mx, d_init.replace(qpos=qpos))
        return execute(d, ge.GraspCommand(0.0, 0.0, jnp.float32(GRASP_Z), 0.0, jnp.float32(WIDTH)), 0)

    d, info = attempt(jax.lax.optimization_barrier(d0))
    assert ge.REASONS[int(info.reason)] != "blocked"
    assert int(info.blocked_by) == -1
    assert bool(jnp.all(jnp.isfinite(d.qpos)))
