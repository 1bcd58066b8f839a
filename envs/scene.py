"""The MJX world: workbench, UR5 with gripper, and free objects, assembled as MJCF in code.

World frame: z up, origin on the workbench top at the centre of the workspace (the table
is the plane z = 0). The UR5's base stands on the table at ``ROBOT_BASE`` with the same
orientation as the world. The free object bodies are the clutter env's object slots
(laid out on ``objects.SLOT_TEMPLATE``; :func:`slot_shapes` gives each object's fields for
them), or fixed objects for the robot's own tests. Objects that are not in the scene (a
grasped one) wait at parking spots far outside the workspace and the camera's view,
floating 1 m above the table: an upward force equal to their weight
(``Data.xfrc_applied``, see :func:`hold_parked`) keeps them there, touching nothing. Why
not let them rest on the table: every resting object makes contacts (a box 4, a can 8),
and MJX keeps only the ``max_contact_points`` deepest of all candidate contacts in a world;
when the model held every object of the set, 9 parked objects took 30-40 of the 48, and
the objects in the scene lost their table and neighbour contacts (they sank and jittered).

Physics choices (MJX's JAX implementation; all in :class:`PhysicsOptions`):
- 4 ms step, Euler with implicit joint damping: the servos' damping is joint damping, so
  the stiff arm servos stay stable at a step twice MuJoCo's default.
- Newton solver, 10 iterations / 10 line-search steps, pyramidal friction cones with
  impratio 10 (friction that does not creep inside its cone); condim 3 everywhere but at
  the gripper, whose rubber pads also resist spin about the contact normal (condim 4,
  ``envs/gripper.py``). Elliptic cones and condim 6 are options (``cone``, ``pad_condim``);
  the choice and its cost are in docs/physics.md.
- ``max_geom_pairs`` / ``max_contact_points`` cap the narrow phase and the constraint count
  (MJX pays for every candidate pair in every world, touching or not).
"""

from __future__ import annotations

import dataclasses
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from envs import contacts, gripper, objects, ur5

ROBOT_BASE = (-0.45, 0.0, 0.0)
PARKING_ORIGIN = (3.0, 3.0)  # object i parks at (3 + 0.5 i, 3, PARKING_HEIGHT_M)
PARKING_STEP_M = 0.5
PARKING_HEIGHT_M = 1.0
TABLE_GEOM_GROUP = 0
OBJECT_GEOM_GROUP = 1
# The arm's nominal posture (shoulder on the base's +y side, elbow up, wrist down), used to
# pick among the eight IK branches.
Q_NOMINAL = np.array([0.0, -1.98, -1.55, 1.96, -1.57, 1.57])


@dataclasses.dataclass(frozen=True)
class PhysicsOptions:
    timestep: float = 0.004
    # Newton iterations: with the pads' condim 4 and impratio 10 the solver needs more than
    # 6 to converge on a cube closed on diagonally (at 6 it flipped over in the fingers; at
    # 8, 10 and 12 the same outcomes as each other); 10 keeps a margin. docs/physics.md.
    iterations: int = 10
    ls_iterations: int = 10
    max_contact_points: int = 48
    max_geom_pairs: int = 32
    # Friction cones: "pyramidal" or "elliptic". Elliptic is the round Coulomb cone MuJoCo
    # documents impratio for, but a soft contact's give scales with load over mass: under the
    # arm it let a pad press a 28 g brick 34 mm into the table (3 mm at the stiffest time
    # constant the 4 ms step allows), where pyramidal with impratio 10 sinks any object by
    # 0.8 mm. docs/physics.md, "Cones"; experiments/press_light_object.py checks it.
    cone: str = "pyramidal"
    # Frictional over normal constraint impedance (MuJoCo's impratio). At 1, MuJoCo's soft
    # friction lets a grip creep under loads far inside its friction cone (a 30 g duck
    # squeezed with 35 N per pad slid out during the lift); real rubber does not creep
    # there. 10 makes friction that much stiffer, as MuJoCo Menagerie's Robotiq 2F-85 model
    # does ("impratio=10 for better noslip"). docs/physics.md.
    impratio: float = 10.0
    pad_condim: int = gripper.PAD_CONDIM  # contact dimensionality at the gripper (3, 4, 6)

    def __post_init__(self):
        if self.cone not in ("pyramidal", "elliptic"):
            raise ValueError(f"PhysicsOptions.cone must be 'pyramidal' or 'elliptic', got {self.cone!r}")


# Every physics call of a program goes through ``step`` and ``forward``. With
# IDT_JAX_SHARED_PHYSICS=1 in the environment when this module is imported (the test suite
# sets it) they are nested jits, and programs built with :func:`jit` ask XLA to keep their
# calls (a reset, grasp and settle cycle: ~30% less compile time on a CPU, although XLA
# still clones a called computation for each call site; envs/README.md). Off by default: a
# nested jit passes the model's arrays as arguments instead of constants and so rounds a few
# operations differently (a grasp's lift moved by 1e-8 m on this CPU), which the chaotic
# contact physics of later attempts would amplify; the default programs stay the ones the
# kept benchmark and Table 3 runs used.
SHARED_PHYSICS = os.environ.get("IDT_JAX_SHARED_PHYSICS") == "1"
if SHARED_PHYSICS:
    step, _forward = jax.jit(mjx.step), jax.jit(mjx.forward)
else:
    step, _forward = mjx.step, mjx.forward
# Compile options for the programs :func:`jit` builds with shared physics on (options of
# one compilation, not process-wide flags):
# - XLA's call inliner off: programs without physics, such as the planner's, whose nested
#   jits are JAX's own small functions, compile ~30% slower with their calls kept.
# - LLVM at -O0 (XLA's backend level; the default is 2): the test suite compiles far more
#   than it simulates. On a 2-core CPU, one process each: the evaluation test's program
#   compiled in 68 s instead of 80 s and ran its attempts in 7.6 s instead of 3.3 s (124 ->
#   107 CPU-s); tests/test_clutter_env.py took 153 instead of 174 CPU-s; the grasp-data
#   module, which simulates more, broke even (149 vs 152 s). Code generation only: the same
#   operations, rounded as the machine code rounds them.
_SHARED_PHYSICS_OPTIONS = {"xla_disable_hlo_passes": "call-inliner", "xla_backend_optimization_level": 0}


def jit(fun, **jit_kwargs):
    """``jax.jit`` for a program that calls the physics (``step`` / ``forward``).

    With shared physics on (the test suite), the program keeps its calls and is compiled
    for compile speed (``_SHARED_PHYSICS_OPTIONS``); otherwise (the default) exactly
    ``jax.jit(fun, **jit_kwargs)``."""
    if SHARED_PHYSICS:
        jit_kwargs["compiler_options"] = {**_SHARED_PHYSICS_OPTIONS, **jit_kwargs.get("compiler_options", {})}
    return jax.jit(fun, **jit_kwargs)


def forward(mx, d):
    """``mjx.forward`` inside a one-trip loop whose trip count XLA cannot see.

    Why: on XLA's CPU backend a lone ``mjx.forward`` / ``mjx.step`` at the top level of a
    jitted function ran ~1000x slower (3.5 s) than the same call inside a loop (2 ms)
    (mujoco-mjx 3.17, jax 0.10; measured in this repo). Harmless on GPU. Not for MJX-Warp
    Data: under vmap the trip count (read from the batched ``d.time``) is per world, which
    would copy Warp's shared contact pool into every world.
    """
    if contacts.is_warp(d):
        return _forward(mx, d)
    one = 1 + (d.time < -1.0).astype(jnp.int32)  # always 1, but not a compile-time constant
    return jax.lax.fori_loop(0, one, lambda _, dd: _forward(mx, dd), d)


def steps_counting_limits(mx, d, n: int):
    """``n`` physics steps -> ``(d, at_limit, overflowed)``, two int32 counts of those steps,
    -1 where not measured:

    * ``at_limit``: the steps that ended with the constraint solver stopped by its iteration
      limit (``mx.opt.iterations``) rather than by its tolerance;
    * ``overflowed``: the steps in which MJX-Warp dropped contacts or constraint rows: the
      contact pool that all worlds of the call share was over its size (``naconmax``; then
      every world of the call counts the step, the pool does not say whose contacts went),
      or this world needed more constraint rows than it has (``njmax``). Warp counts both
      past their caps (``nacon``, ``nefc``) and keeps only what fits.

    MJX-Warp records each world's iteration count (``Data._impl.solver_niter``); MJX's JAX
    solver keeps its count inside its loop and never writes it back (it stays 0), and its
    contacts and rows are sized statically, so on the JAX implementation the steps are plain
    and both counts are -1."""
    if not contacts.is_warp(d):
        return jax.lax.fori_loop(0, n, lambda _, dd: step(mx, dd), d), jnp.int32(-1), jnp.int32(-1)
    limit = int(mx.opt.iterations)

    def one(_, carry):
        dd, at_limit, overflowed = carry
        dd = step(mx, dd)
        w = dd._impl
        over = jnp.any(w.nacon > w.naconmax) | jnp.any(w.nefc > w.njmax)
        return dd, at_limit + jnp.sum(w.solver_niter >= limit).astype(jnp.int32), overflowed + over.astype(jnp.int32)

    return jax.lax.fori_loop(0, n, one, (d, jnp.int32(0), jnp.int32(0)))


def without_solver_limit_warning(mx):
    """The MJX-Warp model ``mx`` without Warp's print when a step's solver reaches its
    iteration limit. Warp prints it from every world at every such step, which floods a GPU
    run's log with one line per event; the attempts count those steps instead
    (:func:`steps_counting_limits`, ``solver_limit`` in summary.json). Every other
    overflow warning (contact and constraint pools, line search, bad accelerations) stays."""
    from mujoco.mjx.third_party import mujoco_warp  # Warp's model only; needs warp-lang

    options = mx.opt._impl
    quiet = int(options.warn_overflow) & ~int(mujoco_warp.OverflowType.ITERATIONS)
    return mx.replace(opt=mx.opt.replace(_impl=options.replace(warn_overflow=quiet)))


def max_constraint_rows(model: mujoco.MjModel, contacts: int) -> int:
    """The most constraint rows a world of ``model`` can have with ``contacts`` contacts:
    each contact at the model's largest contact dimensionality under its friction cone
    (a pyramidal cone gives 2 (condim - 1) rows, an elliptic one condim; a frictionless
    contact 1), plus one row for every limited joint and tendon, every DOF and tendon with
    friction loss, and every equality constraint's rows (connect 3, weld 6, others 1).

    MJX-Warp sizes its constraint arrays with this (``njmax``): rows past the cap are
    dropped, and so is the contact they belong to, while the contact pool still holds it."""
    condims = [int(c) for c in model.geom_condim] + [int(c) for c in model.pair_dim]
    pyramidal = int(model.opt.cone) == mujoco.mjtCone.mjCONE_PYRAMIDAL
    rows_per_contact = max(1 if c == 1 else (2 * (c - 1) if pyramidal else c) for c in condims)
    eq_rows = {int(mujoco.mjtEq.mjEQ_CONNECT): 3, int(mujoco.mjtEq.mjEQ_WELD): 6}
    other = (
        int(np.sum(model.jnt_limited)) + int(np.sum(model.tendon_limited))
        + int(np.sum(model.dof_frictionloss > 0)) + int(np.sum(model.tendon_frictionloss > 0))
        + sum(eq_rows.get(int(t), 1) for t in model.eq_type)
    )
    return int(contacts) * rows_per_contact + other


def parking_position(i: int) -> tuple:
    return (PARKING_ORIGIN[0] + PARKING_STEP_M * i, PARKING_ORIGIN[1], PARKING_HEIGHT_M)


def hold_parked(d, handles: "SceneHandles", weights, held):
    """Sets the upward force on each object's body: its weight where ``held`` (parked:
    weightless, it stays where it was put), zero otherwise (gravity acts).

    d: mjx.Data (or anything with an ``xfrc_applied`` (nbody, 6) array); weights: (n_objects,)
    newtons (mass x |gravity|); held: (n_objects,) bool. xfrc_applied acts at the
    body's centre of mass, so the force cancels gravity exactly and adds no torque."""
    bodies = jnp.asarray(handles.object_body)
    lift = jnp.where(jnp.asarray(held), jnp.asarray(weights), 0.0).astype(d.xfrc_applied.dtype)
    return d.replace(xfrc_applied=d.xfrc_applied.at[bodies, 2].set(lift))


def _body_names(object_specs, body_names):
    return tuple(body_names) if body_names else tuple(f"obj{i}_{spec.name}" for i, spec in enumerate(object_specs))


def scene_xml(object_specs, physics: PhysicsOptions = PhysicsOptions(), body_names=None) -> str:
    """Complete MJCF of the workbench, robot and ``object_specs`` (all parked); object i's
    body is ``body_names[i]`` (default ``obj{i}_{name}``)."""
    contact, equality, grip_actuator = gripper.gripper_equality_and_actuator()
    bodies = "\n".join(
        objects.object_mjcf(spec, name, parking_position(i), geom_group=OBJECT_GEOM_GROUP)
        for i, (spec, name) in enumerate(zip(object_specs, _body_names(object_specs, body_names)))
    )
    return f"""<mujoco model="idt_ur5_clutter">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{physics.timestep}" iterations="{physics.iterations}" ls_iterations="{physics.ls_iterations}"
          solver="Newton" integrator="Euler" cone="{physics.cone}" impratio="{physics.impratio}" jacobian="dense" gravity="0 0 -9.81"/>
  <custom>
    <numeric name="max_contact_points" data="{physics.max_contact_points}"/>
    <numeric name="max_geom_pairs" data="{physics.max_geom_pairs}"/>
  </custom>
  <asset>
    <!-- mjx.ray needs at least one material in the model (see DESIGN section 8). -->
    <material name="table" rgba="0.75 0.7 0.6 1"/>
  </asset>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" directional="true"/>
    <geom name="table" type="plane" size="0 0 0.05" material="table" group="{TABLE_GEOM_GROUP}" friction="0.5 0.005 0.0001"
          contype="{objects.TABLE_CONTACT_BIT}" conaffinity="{objects.TABLE_CONTACT_BIT}"/>
{ur5.arm_mjcf(ROBOT_BASE, gripper.gripper_mjcf(pad_condim=physics.pad_condim))}
{bodies}
  </worldbody>
  <contact>
    {contact}
  </contact>
  <equality>
    {equality}
  </equality>
  <actuator>
{ur5.arm_actuators()}
    {grip_actuator}
  </actuator>
</mujoco>"""


@dataclasses.dataclass(frozen=True)
class SceneHandles:
    """Static indices into the compiled model (Python ints / tuples; safe to close over)."""

    arm_qpos: tuple
    finger_qpos: tuple  # (left, right)
    object_qpos: tuple  # qpos address of each object's free joint (7 values: pos, quat)
    object_dof: tuple  # qvel address of each object's free joint (6 values)
    object_body: tuple
    geom_body: tuple  # body id of every geom
    pad_geoms: tuple  # (left pad, right pad)
    palm_geom: int
    tcp_site: int
    gripper_actuator: int
    object_names: tuple


def compile_scene(object_specs, physics: PhysicsOptions = PhysicsOptions(), body_names=None):
    """-> (mujoco.MjModel, SceneHandles)."""
    names = _body_names(object_specs, body_names)
    model = mujoco.MjModel.from_xml_string(scene_xml(object_specs, physics, names))

    def jid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    handles = SceneHandles(
        arm_qpos=tuple(int(model.jnt_qposadr[jid(f"ur5_joint{k + 1}")]) for k in range(6)),
        finger_qpos=(int(model.jnt_qposadr[jid("finger_l")]), int(model.jnt_qposadr[jid("finger_r")])),
        object_qpos=tuple(int(model.jnt_qposadr[jid(n)]) for n in names),
        object_dof=tuple(int(model.jnt_dofadr[jid(n)]) for n in names),
        object_body=tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in names),
        geom_body=tuple(int(b) for b in model.geom_bodyid),
        pad_geoms=tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("pad_l", "pad_r")),
        palm_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "palm"),
        tcp_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tcp"),
        gripper_actuator=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "gripper"),
        object_names=tuple(spec.name for spec in object_specs),
    )
    return model, handles


# Model fields that differ between the objects a slot can hold: per geom of the template,
# and per body (the slot's free body) or per dof (its free joint's 6).
SLOT_GEOM_FIELDS = ("geom_size", "geom_pos", "geom_quat", "geom_rbound", "geom_aabb", "geom_rgba")
SLOT_BODY_FIELDS = ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_invweight0", "body_subtreemass")
SLOT_DOF_FIELDS = ("dof_invweight0",)


def slot_shapes(slotted_specs) -> dict:
    """Per object (each laid out on the slot template, ``objects.slotted``), the model fields
    a slot takes when it holds that object, as MuJoCo's compiler computes them: a
    one-body model per object -> {field: (n_objects, ...) float32 array}; geom fields are
    (n_objects, n_template, ...), dof fields (n_objects, 6, ...).

    A free body's inertial frame, inverse weights and geom bounds depend on that body
    alone, so the one-body model's values are the scene model's."""
    out = {k: [] for k in SLOT_GEOM_FIELDS + SLOT_BODY_FIELDS + SLOT_DOF_FIELDS}
    for spec in slotted_specs:
        xml = (
            '<mujoco><compiler angle="radian" autolimits="true"/><worldbody>'
            + objects.object_mjcf(spec, "slot", (0.0, 0.0, 0.0), geom_group=OBJECT_GEOM_GROUP)
            + "</worldbody></mujoco>"
        )
        m = mujoco.MjModel.from_xml_string(xml)
        for k in SLOT_GEOM_FIELDS:
            out[k].append(np.asarray(getattr(m, k))[: len(spec.geoms)])
        for k in SLOT_BODY_FIELDS:
            out[k].append(np.asarray(getattr(m, k))[1])
        for k in SLOT_DOF_FIELDS:
            out[k].append(np.asarray(getattr(m, k))[:6])
    return {k: np.stack(v).astype(np.float32) for k, v in out.items()}
