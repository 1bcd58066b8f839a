"""Grasp execution on the MJX UR5 + gripper, real physics, one batched call for all cases.

Scenes: one 5 cm, 100 g block on the table; a light 75 x 50 x 50 mm, 28 g foam brick and a
52 mm, 25 g ball (a plum) parked far away or placed beside it. Every case runs through the same jitted attempt (compiled once for the module). The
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
LIGHT = objects.ObjectSpec("light", (objects._box(0.0375, 0.025, 0.025),), 0.028, "foam brick 75 x 50 x 50 mm, 28 g")
BALL = objects.ObjectSpec("ball", (objects._sphere(0.026),), 0.025, "plum-sized ball, 52 mm, 25 g")
FAR = (1.0, 1.0)  # spot of an object that is not in the scene
FAR2 = (1.2, 1.0)
# The right pad's outer face at an opening of 75 mm: 37.5 mm + 9 mm from the grasp point.
PAD_OUTER_X = 0.0375 + 0.009
# The ball bulging 6 mm under that pad's footprint: the pad comes down on its curved upper
# side and pushes it aside.
BRUSH = (PAD_OUTER_X + 0.026 - 0.006, 0.0)
NEIGHBOUR = (0.025 + 0.005 + 0.0375, 0.0)  # the brick 5 mm beside the block, along +x

# (grasp x, y, yaw, block x, y, brick x, y, ball x, y, expected success, allowed reasons)
CASES = [
    (0.0, 0.0, 0.0, 0.0, 0.0, *FAR, *FAR2, True, ("ok",)),
    (0.12, 0.1, 0.7, 0.12, 0.1, *FAR, *FAR2, True, ("ok",)),
    (-0.12, -0.1, -1.2, -0.12, -0.1, *FAR, *FAR2, True, ("ok",)),
    (0.1, -0.12, 1.5, 0.1, -0.12, *FAR, *FAR2, True, ("ok",)),
    (0.1, 0.0, 0.0, 0.0, 0.0, *FAR, *FAR2, False, ("missed",)),  # 10 cm beside the block
    # The brick 5 mm beside the block, across the closing direction: a pad lands on it.
    (0.0, 0.0, 0.0, 0.0, 0.0, *NEIGHBOUR, *FAR2, False, ("blocked", "missed")),
    # A pad lands on the top of the block itself (grasp point 4 cm off): pressed into the
    # table, the force passes the limit: a protective stop.
    (0.04, 0.0, 0.0, 0.0, 0.0, *FAR, *FAR2, False, ("blocked",)),
    # A pad comes down on the ball's curved side: it is pushed aside, the descent goes on
    # (a force-limited arm).
    (0.0, 0.0, 0.0, 0.0, 0.0, *FAR, *BRUSH, True, ("ok",)),
    (2.0, 0.0, 0.0, 0.0, 0.0, *FAR, *FAR2, False, ("unreachable",)),
]
NEIGHBOUR_CASE, PAD_ON_BLOCK, BRUSH_CASE = 5, 6, 7
GRASP_Z, WIDTH = 0.015, 0.075


@pytest.fixture(scope="module")
def outcome():
    model, handles = scene.compile_scene([BLOCK, LIGHT, BALL])
    mx = mjx.put_model(model)
    d0 = ge.place_arm(mjx.make_data(mx), handles, jnp.asarray(ge.home_configuration()), 0.04)
    execute = ge.make_grasp_executor(mx, handles, record=True)
    assert ge.GraspSchedule().stop == "force"

    def attempt(case, arm):
        x, y, yaw, bx, by, x2, y2, x3, y3 = case
        # Not a compile-time constant: XLA would spend minutes constant-folding physics on it.
        d_init = jax.lax.optimization_barrier(d0)
        qpos = d_init.qpos
        for i, (px, py) in enumerate(((bx, by), (x2, y2), (x3, y3))):
            a = handles.object_qpos[i]
            qpos = qpos.at[a : a + 3].set(jnp.stack([px, py, 0.0005]))
        d = scene.forward(mx, d_init.replace(qpos=qpos))
        return execute(d, ge.GraspCommand(x, y, jnp.float32(GRASP_Z), yaw, jnp.float32(WIDTH)), 0, arm=arm)

    cases = jnp.asarray([c[:9] for c in CASES], jnp.float32)
    run = scene.jit(attempt)  # the arm model is an argument: one compilation serves all three

    def run_all():
        outs = [run(c, ge.GraspSchedule().arm()) for c in cases]
        return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *outs)

    d, info = run_all()
    d_again, info_again = run_all()
    return handles, cases, d, info, d_again, info_again, run


@pytest.mark.parametrize("i", range(len(CASES)))
@pytest.mark.slow
def test_grasp_outcome(outcome, i):
    _, _, _, info, _, _, _ = outcome
    expect_success, allowed = CASES[i][9], CASES[i][10]
    reason = ge.REASONS[int(info.reason[i])]
    assert bool(info.success[i]) == expect_success, (i, reason, float(info.lift_m[i]))
    assert reason in allowed, (i, reason)
    if expect_success:
        assert float(info.lift_m[i]) >= 0.15  # lifted >= 15 cm
    handles = outcome[0]
    blocked_by = int(info.blocked_by[i])
    if reason == "blocked":  # the stop names what it pressed into: the brick, or the block
        assert blocked_by in (-1, handles.object_body[1] if i != PAD_ON_BLOCK else handles.object_body[0]), blocked_by
    else:
        assert blocked_by == -1


@pytest.mark.slow
def test_waypoints_tracked_within_2mm_1deg(outcome):
    """At the end of the dwell (before closing) the TCP is at the grasp pose."""
    _, cases, _, info, _, _, _ = outcome
    s = ge.GraspSchedule()
    k = int(round((s.settle_s + s.descend_s + s.dwell_s) / (2 * 0.004))) - 1
    pos, yaw, _, _, _, _ = info.trace
    free = [i for i, c in enumerate(CASES) if c[9] and i != BRUSH_CASE]
    err_mm = 1000 * np.linalg.norm(np.asarray(pos[free, k]) - np.c_[np.asarray(cases[free, :2]), np.full(len(free), GRASP_Z)], axis=-1)
    assert np.max(err_mm) <= 2.0, err_mm
    yaw_err = np.angle(np.exp(2j * (np.asarray(yaw[free, k]) - np.asarray(cases[free, 2])))) / 2
    assert np.max(np.abs(np.degrees(yaw_err))) <= 1.0


@pytest.mark.slow
def test_no_nan_and_deterministic(outcome):
    _, _, d, info, d_again, info_again, _ = outcome
    assert np.all(np.isfinite(np.asarray(d.qpos))) and np.all(np.isfinite(np.asarray(d.qvel)))
    # MJX's JAX solver does not report its iterations: "not measured", never a made-up 0.
    np.testing.assert_array_equal(np.asarray(info.solver_limit_steps), -1)
    np.testing.assert_array_equal(np.asarray(info.overflow_steps), -1)  # its sizes are static: nothing to count
    np.testing.assert_array_equal(np.asarray(d.qpos), np.asarray(d_again.qpos))
    np.testing.assert_array_equal(np.asarray(info.reason), np.asarray(info_again.reason))


@pytest.mark.slow
def test_unreachable_leaves_the_world_untouched(outcome):
    handles, _, d, info, _, _, _ = outcome
    i = len(CASES) - 1
    assert ge.REASONS[int(info.reason[i])] == "unreachable"
    a = handles.object_qpos[0]
    np.testing.assert_allclose(np.asarray(d.qpos[i, a : a + 3]), [0.0, 0.0, 0.0005], atol=1e-6)
    assert float(info.sim_time_s[i]) == 0.0


@pytest.mark.slow
def test_contact_force_at_the_tcp(outcome):
    """The force reading (the trace's fifth entry): ~0 in free space, past the 150 N limit
    when a pad presses on the block, under it on the ball pushed aside."""
    _, _, _, info, _, _, _ = outcome
    fz = np.asarray(info.trace[4])
    s = ge.GraspSchedule()
    descent = slice(0, int(round((s.settle_s + s.descend_s) / (2 * 0.004))))
    assert np.max(np.abs(fz[0, descent])) < 5.0
    assert np.max(fz[PAD_ON_BLOCK, descent]) > s.stop_force_n
    assert 1.0 < np.max(fz[BRUSH_CASE, descent]) < s.stop_force_n  # it did touch the ball


@pytest.mark.slow
def test_penetration_stop_stops_on_a_brush(outcome):
    """stop="penetration": the pad coming down on the ball's side presses 2 mm into it and
    stops the descent (the force-limited default pushes the ball aside and succeeds)."""
    handles, cases, _, _, _, _, run = outcome
    _, info = run(cases[BRUSH_CASE], ge.GraspSchedule(stop="penetration").arm())
    assert ge.REASONS[int(info.reason)] == "blocked"
    assert int(info.blocked_by) == handles.object_body[2]


@pytest.mark.slow
def test_without_a_stop_the_arm_drives_on(outcome):
    """stop="none" (a plain position-controlled arm): a pad landing on the neighbour brick is
    never ``blocked``; the arm presses on, closes and lifts; no NaN."""
    _, cases, _, _, _, _, run = outcome
    d, info = run(cases[NEIGHBOUR_CASE], ge.arm_model("none"))
    assert ge.REASONS[int(info.reason)] != "blocked"
    assert int(info.blocked_by) == -1
    assert bool(jnp.all(jnp.isfinite(d.qpos)))


def test_arm_models_as_data():
    for stop in ge.STOP_MODELS:
        arm = ge.GraspSchedule(stop=stop, stop_force_n=120.0).arm()
        assert int(arm.stop) == ge.STOP_MODELS.index(stop) and float(arm.force_n) == 120.0
    with pytest.raises(ValueError, match="stop must be one of"):
        ge.arm_model("protective")


def test_last_dwell_step_is_the_step_before_closing():
    s = ge.GraspSchedule(settle_s=0.1, descend_s=0.3, dwell_s=0.12)
    # 0.52 s at 20 ms a step: steps 0..25 end at or before 0.52 s, step 26 is the first closing one
    assert s.last_dwell_step(0.02) == 25
    assert s.last_dwell_step(0.01) == 51


def test_physics_steps_are_whole_control_steps():
    assert ge.GraspSchedule().physics_steps(0.004) == 320  # 1.28 s = 160 control steps of 2 x 4 ms
    # 1.28 s at 3 substeps of 5 ms: 85.33 control steps round to 85, 255 physics steps (not 256).
    assert ge.GraspSchedule(control_substeps=3).physics_steps(0.005) == 255


def test_schedule_refuses_an_unknown_arm_model():
    with pytest.raises(ValueError, match="stop must be one of"):
        ge.GraspSchedule(stop="protective")


def test_tcp_jacobian_matches_finite_differences():
    q = jnp.asarray(scene.Q_NOMINAL, jnp.float32) + 0.1
    J = np.asarray(ge.tcp_jacobian(q), np.float64)
    p0 = np.asarray(ge._tcp_frame(q)[0], np.float64)
    for k in range(6):
        dq = np.zeros(6, np.float32)
        dq[k] = 1e-3
        p1 = np.asarray(ge._tcp_frame(q + dq)[0], np.float64)
        np.testing.assert_allclose((p1 - p0) / 1e-3, J[:3, k], atol=2e-3)
    # Revolute joints: every angular column is a unit joint axis.
    np.testing.assert_allclose(np.linalg.norm(J[3:], axis=0), 1.0, atol=1e-5)
