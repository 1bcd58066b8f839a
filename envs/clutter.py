"""MJX clutter environment: dense scenes of Table 3 objects, a top-down depth camera, and
grasp execution with the UR5, all functional and batched (Playground / gymnax style).

    env = envs.make("ur5_clutter", object_set="exp2")
    state = env.reset(key)                     # jit- and vmap-able
    depth, seg = env.observe(state)            # (H, W) metres, (H, W) int32 slot ids
    grasp = planner.plan_grasp(depth, seg == 1, config=env.planner_config())
    state, info = env.execute_grasp(state, grasp)

Segmentation ids are **slots**: 1..num_objects in the order the objects were placed
(0 = table); ``state.slot_object[slot - 1]`` is the object's index in ``env.object_names``.
A success parks the object outside the workspace, so the next observation no longer shows it.

The model holds ``num_objects`` object slots, not every object of the set: each slot is a
free body with a fixed template of geoms (``objects.SLOT_TEMPLATE``), and each world gives
its slots the shapes, masses and inertias of the objects it drew (batched model fields,
:meth:`ClutterEnv.world_model`). Why: MJX's dense dynamics pays for every degree of freedom
in every world; a model with all 14 objects of exp2 (9 of them parked) has nv 92 against
38, and stepped about half as fast.

Scene sampling (``reset``): a packed layout (:mod:`envs.placement`: objects touching the pack
at 2-8 mm gaps by default, narrower than a 9 mm finger pad), then the physics settles.
"""

from __future__ import annotations

import dataclasses
import re

import jax
import jax.numpy as jnp
import ml_collections
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from envs import grasp_execution as ge
from envs import gripper, objects, placement, raycast, scene, sensing
from idt_jax import camera as camera_lib
from idt_jax import planner as planner_lib
from idt_jax.numerics import full_precision

ENV_REASONS = ge.REASONS + ("invalid_grasp", "no_target", "physics_error")
# What a ``blocked`` attempt's protective stop pressed into (StepInfo.blocked_by).
BLOCKED_BY = ("none", "table", "target", "other_object", "robot")
CAMERA_CASTERS = ("mjx", "slots", "culled")
CAMERA_GEOM_GROUPS = (scene.TABLE_GEOM_GROUP, scene.OBJECT_GEOM_GROUP)  # what the camera sees: not the robot
INVALID_GRASP, NO_TARGET, PHYSICS_ERROR = len(ge.REASONS), len(ge.REASONS) + 1, len(ge.REASONS) + 2


# Named scene densities: the gap range (metres) each object keeps to the neighbour it is
# placed against. "packed" (the default) is narrower than a 9 mm pad; the paper says only
# that the objects "were placed close to each other" (docs/results.md, "Density").
DENSITY_PRESETS = {"packed": (0.002, 0.008), "loose": (0.005, 0.020), "sparse": (0.020, 0.050)}


def gap_range(gap_m) -> tuple[float, float]:
    """A DENSITY_PRESETS name or (min, max) metres -> (min, max) metres, checked."""
    if isinstance(gap_m, str):
        if gap_m not in DENSITY_PRESETS:
            raise ValueError(f"unknown density preset gap_m={gap_m!r}; known: {tuple(DENSITY_PRESETS)} or (min, max) metres")
        return DENSITY_PRESETS[gap_m]
    try:
        lo, hi = (float(g) for g in gap_m)
    except (TypeError, ValueError):
        raise ValueError(f"gap_m must be a density preset name or (min, max) metres, got {gap_m!r}") from None
    if not 0 <= lo <= hi:
        raise ValueError(f"gap_m must satisfy 0 <= min <= max, got {gap_m!r}")
    return lo, hi


def default_config() -> ml_collections.ConfigDict:
    # Not type-safe: object_set takes a set name or a list of object names.
    c = ml_collections.ConfigDict(type_safe=False)
    c.object_set = "exp1"  # "exp1", "exp2", or a list of object names
    c.num_objects = 5
    # Where objects are placed, around the world origin: holds five objects of either set at
    # every density preset (placement fails in < 3% of exp2 scenes at 35-50 mm gaps; 34% at
    # 20-50 mm with (0.2, 0.15)), stays in the camera's view for objects up to 12 cm tall and
    # in the UR5's reach (docs/results.md, "Density").
    c.workspace_half_extent_m = (0.25, 0.19)
    # Gaps between neighbours, (min, max) metres or a DENSITY_PRESETS name. It is data, not
    # part of the compiled programs: reset(key, gap_m=...) and the evaluation pass it in.
    c.gap_m = "packed"
    c.placement_candidates = 48
    c.settle_s = 0.4
    # The settle after an attempt and the arm's settle at the pre-grasp pose
    # (schedule.settle_s) are idle time: shortening them raises the attempt rate linearly in
    # steps. The hold after the lift (schedule.hold_s) is part of the success test: shortening
    # it let slow slips pass (docs/benchmarks.md, "Clutter env").
    c.after_attempt_settle_s = 0.2
    c.image_width = 320
    c.image_height = 240
    c.camera_height_m = 0.65
    c.ray_chunks = 1  # cast the image in this many sequential passes (memory at many worlds)
    # The depth camera's ray caster: "mjx" (mjx.ray, every geom of the model for every ray),
    # "slots" (envs/raycast.py: only the table and the slots' geoms, the origin mapped once
    # per geom) or "culled" (as "slots", each camera_tile x camera_tile pixel tile tested
    # only against the geoms whose bounding spheres meet it, raycast.CULL_K per type; up to
    # raycast.RECAST_TILES tiles per image that meet more are cast again against every
    # candidate, any beyond come back as holes). The same images to float rounding
    # (tests/test_raycast.py). "mjx" stays the default until Table 3 is re-measured on a
    # GPU with the others.
    c.camera_caster = "mjx"
    c.camera_tile = 8
    c.depth_noise_std_m = 0.0
    c.depth_hole_fraction = 0.0
    # A RealSense-like stereo depth model (envs/sensing.py: axial noise ~ z^2, the second
    # imager's shadow, edge dropout, 1 mm quantisation; D435 defaults), applied when
    # observe() gets a key and depth_model.enabled is set.
    c.depth_model = ml_collections.ConfigDict(dataclasses.asdict(sensing.DepthModel()))
    # An instance segmenter's errors (envs/sensing.py: missed small objects, merged
    # neighbours, masks grown or shrunk by k pixels), applied by perceive() when
    # segmentation_model.enabled is set; the exact segmentation stays the bookkeeping's.
    c.segmentation_model = ml_collections.ConfigDict(dataclasses.asdict(sensing.SegmentationModel()))
    c.grasp_depth_offset_m = 0.0  # added to the planner's finger-tip depth
    c.min_grasp_height_m = 0.004  # the finger tips never aim lower than this above the table
    # How the planner reads an object's top from its depths (planner.PlannerConfig.top_reading):
    # "min", as the paper's methods do, or "median3_min", less biased under depth noise.
    c.planner_top_reading = "min"
    c.physics = ml_collections.ConfigDict(dataclasses.asdict(scene.PhysicsOptions()))
    # MJX implementation: "jax" (any backend), "warp" (MJX's Warp implementation, for NVIDIA
    # GPUs; needs `pip install -e '.[warp]'`; envs/README.md) or "auto" (the default: "warp"
    # where JAX runs on a GPU, warp-lang and MJX's MuJoCo Warp import and warp_worlds is set, as
    # the evaluation sets it; else "jax". The env's config then holds the choice, and
    # evaluation summaries record it).
    # Warp pools the contacts of all worlds of a vmapped call in one list, so it must know
    # how many worlds each call vmaps over (warp_worlds) and how many contacts a world may
    # have (warp_contacts_per_world: contacts beyond the pool are dropped); warp_njmax caps
    # the constraint rows of a world, and a row past it drops its contact. 0 (the default):
    # room for warp_contacts_per_world contacts at the model's largest contact
    # dimensionality plus its joint-limit and equality rows (scene.max_constraint_rows: 585
    # for the default physics, where MJX's JAX implementation has 489 rows for its 96 contacts).
    c.physics_impl = "auto"
    c.warp_worlds = 0
    c.warp_contacts_per_world = 96
    c.warp_njmax = 0
    # The optimization level Warp compiles its CUDA kernels at (0-3; -1: Warp's own, -O3): a
    # cold start spends most of its time compiling them (docs/benchmarks.md), and the level
    # trades that against their speed. Warp's setting is process-wide and read when a kernel
    # module first loads, so the first Warp env of a process decides it.
    c.warp_optimization_level = -1
    c.schedule = ml_collections.ConfigDict(dataclasses.asdict(ge.GraspSchedule()))
    return c


@struct.dataclass
class State:
    data: mjx.Data
    slot_object: jax.Array  # (num_objects,) int32 index into env.object_names
    present: jax.Array  # (num_objects,) bool: on the table, inside the workspace
    placement_ok: jax.Array  # bool: every object found a collision-free spot
    key: jax.Array
    attempts: jax.Array  # int32


@struct.dataclass
class StepInfo:
    success: jax.Array
    reason: jax.Array  # index into ENV_REASONS
    target_slot: jax.Array  # 1..num_objects, 0 = none
    target_object: jax.Array  # index into env.object_names, -1 = none
    lift_m: jax.Array
    sim_time_s: jax.Array
    blocked_by: jax.Array  # index into BLOCKED_BY (0 = none: not blocked, or did not reach depth)
    tcp: jax.Array  # (3,) world TCP position commanded for the grasp, metres
    # Ground truth before the descent: both pads at the commanded pose and opening overlap
    # nothing in the scene (grasp_execution.make_pad_check).
    pads_free: jax.Array
    pads_hit: jax.Array  # what a pad overlapped: index into env.object_names, -1 none, -2 table/robot
    palm_free: jax.Array  # the palm at the same pose overlaps nothing either
    # Physics steps of the attempt that ended with the constraint solver at its iteration
    # limit, and those of the attempt and the settle after it that dropped contacts or
    # constraint rows past MJX-Warp's caps (MJX-Warp; -1 on MJX's JAX implementation, which
    # does not report them; 0 when no attempt ran).
    solver_limit_steps: jax.Array
    overflow_steps: jax.Array
    # ``execute_grasp(..., record=True)`` only: (n_control, nq) qpos after each control step
    # of the attempt (the arm's motion before it goes home; for videos).
    qpos_trace: jax.Array | tuple = ()


PHYSICS_IMPLS = ("auto", "jax", "warp")


WARP_MODULES = ("warp", "mujoco.mjx.third_party.mujoco_warp")


def warp_available() -> bool:
    """Whether MJX's Warp implementation can be imported: warp-lang and the copy of MuJoCo
    Warp that mujoco-mjx ships inside its package (mujoco-mjx 4.2 has no top-level
    ``mujoco_warp``). Looked up, not imported: importing warp costs seconds."""
    import importlib.util

    return all(importlib.util.find_spec(m) is not None for m in WARP_MODULES)


def resolve_physics_impl(requested: str, backend: str | None = None, warp: bool | None = None) -> str:
    """"auto" -> "warp" on a GPU backend with Warp importable, else "jax"; "jax" and "warp"
    as given. ``backend`` (default ``jax.default_backend()``) and ``warp`` (default
    :func:`warp_available`) are for tests."""
    if requested not in PHYSICS_IMPLS:
        raise ValueError(f"physics_impl must be one of {PHYSICS_IMPLS}, got {requested!r}")
    if requested != "auto":
        return requested
    backend = jax.default_backend() if backend is None else backend
    if backend != "gpu":
        return "jax"
    return "warp" if (warp_available() if warp is None else warp) else "jax"


class ClutterEnv:
    """See the module docstring. Construct with :func:`envs.make`."""

    def __init__(self, config: ml_collections.ConfigDict):
        c = config
        impl = resolve_physics_impl(c.physics_impl)
        if impl == "warp" and c.physics_impl == "auto" and int(c.warp_worlds) < 1:
            impl = "jax"  # Warp needs the vmapped world count (warp_worlds); the evaluation sets it
        if impl != c.physics_impl:
            c.physics_impl = impl
            if impl == "warp":
                print("physics_impl=auto: MJX-Warp (a GPU, and warp-lang with MJX's MuJoCo Warp import)")
        self.config = c
        self.object_names = objects.resolve_object_set(
            c.object_set if isinstance(c.object_set, str) else tuple(c.object_set)
        )
        self._validate(c)
        self.gap_m = gap_range(c.gap_m)  # (min, max) metres; raises on a bad preset or range
        specs = [objects.OBJECTS[n] for n in self.object_names]
        physics = scene.PhysicsOptions(**c.physics.to_dict())
        self.schedule = ge.GraspSchedule(**c.schedule.to_dict())
        self.depth_model = sensing.DepthModel(**c.depth_model.to_dict())
        self.segmentation_model = sensing.SegmentationModel(**c.segmentation_model.to_dict())
        n_slots = int(c.num_objects)
        self.slot_template = objects.slot_template(specs)
        slotted = [objects.slotted(s, self.slot_template) for s in specs]
        # The template model: slot i holds object i (mod the set) until a world says otherwise.
        template_objects = np.arange(n_slots) % len(specs)
        self.model, self.handles = scene.compile_scene(
            [slotted[o] for o in template_objects], physics, [f"slot{i + 1}" for i in range(n_slots)]
        )
        self.mx = mjx.put_model(self.model, impl=c.physics_impl)
        if c.physics_impl == "warp":  # its attempts count the solver's limit: no print of it
            self.mx = scene.without_solver_limit_warning(self.mx)
        self._shapes = {k: jnp.asarray(v) for k, v in scene.slot_shapes(slotted).items()}
        n_template = len(self.slot_template)
        self._slot_geoms = np.asarray(self.model.body_geomadr)[list(self.handles.object_body)][:, None] + np.arange(n_template)
        self._slot_dofs = np.asarray(self.handles.object_dof)[:, None] + np.arange(6)
        self._execute = ge.make_grasp_executor(self.mx, self.handles, self.schedule)
        self._execute_recorded = ge.make_grasp_executor(self.mx, self.handles, self.schedule, record="qpos")
        self._gripper_free = ge.make_pad_check(self.mx, self.handles, self.schedule)
        self.intrinsics = camera_lib.Intrinsics().scaled(c.image_width, c.image_height)
        self.T_world_camera = camera_lib.look_down_extrinsics(jnp.array([0.0, 0.0, c.camera_height_m]))
        self.q_home = jnp.asarray(ge.home_configuration())
        self._discs, self._disc_ok = placement.footprints(specs)
        self._geom_body = jnp.asarray(self.handles.geom_body)
        self._object_body = jnp.asarray(self.handles.object_body)
        # Each object's weight (N), for holding a parked slot up.
        self._weights = self._shapes["body_mass"] * float(np.linalg.norm(self.model.opt.gravity))
        # Constraint rows a world may have on MJX-Warp (make_data's njmax).
        self.warp_njmax = int(c.warp_njmax) or scene.max_constraint_rows(self.model, int(c.warp_contacts_per_world))
        if c.physics_impl == "warp":
            if int(c.warp_optimization_level) >= 0:
                import warp

                warp.config.optimization_level = int(c.warp_optimization_level)
            naconmax = int(c.warp_worlds) * int(c.warp_contacts_per_world)
            d0 = mjx.make_data(self.model, impl="warp", naconmax=naconmax, njmax=self.warp_njmax)
        else:
            d0 = mjx.make_data(self.mx)
        # One program, not some twenty eager ones each compiled on first use.
        at_home = lambda d: scene.hold_parked(
            ge.place_arm(d, self.handles, self.q_home, gripper.STROKE_M / 2),
            self.handles, self._weights[template_objects], np.ones(n_slots, bool),
        )
        self._d0 = jax.jit(at_home)(d0)
        self._rays = self._camera_rays()
        self._ray_geomgroup = tuple(int(g in CAMERA_GEOM_GROUPS) for g in range(6))  # mjx.ray's mask
        seen = np.isin(np.asarray(self.model.geom_group), CAMERA_GEOM_GROUPS)
        self._ray_candidates = raycast.candidates(self.model, np.flatnonzero(seen))
        if c.camera_caster == "culled":
            self._ray_tiles = raycast.make_tiles(np.asarray(self._rays), c.image_height, c.image_width, int(c.camera_tile))

    # ------------------------------------------------------------------ config checks
    def _validate(self, c):
        def integer(name):
            value = c[name]
            if isinstance(value, bool) or not float(value).is_integer():
                raise ValueError(f"{name} must be an integer, got {value!r}")
            return int(value)

        for name in ("num_objects", "placement_candidates", "image_width", "image_height", "ray_chunks", "camera_tile"):
            integer(name)
        for name in ("settle_s", "after_attempt_settle_s", "depth_noise_std_m", "min_grasp_height_m"):
            if not c[name] >= 0:
                raise ValueError(f"{name} must be >= 0 (seconds or metres), got {c[name]!r}")
        if int(c.ray_chunks) < 1 or int(c.placement_candidates) < 1:
            raise ValueError(f"ray_chunks and placement_candidates must be >= 1, got {c.ray_chunks} and {c.placement_candidates}")
        if c.planner_top_reading not in planner_lib.TOP_READINGS:
            raise ValueError(f"planner_top_reading must be one of {planner_lib.TOP_READINGS}, got {c.planner_top_reading!r}")
        if c.camera_caster not in CAMERA_CASTERS:
            raise ValueError(f"camera_caster must be one of {CAMERA_CASTERS}, got {c.camera_caster!r}")
        # Checked here, at config time, as well as where the rays are cast: the message
        # names the option.
        tile = int(c.camera_tile)
        tiled = c.camera_caster == "culled"
        if tiled and (tile < 1 or c.image_height % tile or c.image_width % tile):
            passes = 0  # raycast.make_tiles names the tile that does not fit
        elif tiled:
            passes, unit = (c.image_height // tile) * (c.image_width // tile), f"tiles ({tile} x {tile} px) of the culled caster"
        else:
            passes, unit = int(c.image_height) * int(c.image_width), "pixels of the image"
        if passes:
            try:
                raycast.checked_passes(int(c.ray_chunks), passes, unit)
            except ValueError as e:
                raise ValueError(f"ray_chunks = {c.ray_chunks}: {e}") from None
        if not c.camera_height_m > 0.3:
            raise ValueError(
                f"camera_height_m = {c.camera_height_m!r}: the camera looks down at the table (z = 0) and must be above "
                "the objects, > 0.3 m"
            )
        schedule = dataclasses.asdict(ge.GraspSchedule())
        for name, value in c.schedule.items():
            if isinstance(value, float) and name.endswith("_s") and value < 0:
                raise ValueError(f"schedule.{name} must be >= 0 seconds, got {value!r}")
        unknown = set(c.schedule.keys()) - set(schedule)
        if unknown:
            raise ValueError(f"unknown schedule option(s) {sorted(unknown)}; known: {sorted(schedule)}")
        n = int(c.num_objects)
        if n < 1:
            raise ValueError(f"num_objects must be >= 1, got {n}")
        if n > len(self.object_names):
            raise ValueError(f"num_objects={n} but the object set has only {len(self.object_names)} objects")
        hx, hy = c.workspace_half_extent_m
        areas = sorted((objects.OBJECTS[o].footprint_area_m2 for o in self.object_names), reverse=True)
        if sum(areas[:n]) > 0.8 * 4 * hx * hy:
            raise ValueError(
                f"{n} objects of {c.object_set!r} do not fit in a {2 * hx:.2f} x {2 * hy:.2f} m workspace; "
                "enlarge workspace_half_extent_m or use fewer objects"
            )
        if c.image_width < 8 or c.image_height < 8:
            raise ValueError("image_width and image_height must be >= 8")
        if not 0 <= c.depth_hole_fraction < 1 or c.depth_noise_std_m < 0:
            raise ValueError("depth_hole_fraction must be in [0, 1) and depth_noise_std_m >= 0")
        if c.physics_impl == "warp" and (int(c.warp_worlds) < 1 or int(c.warp_contacts_per_world) < 1):
            raise ValueError(
                "physics_impl='warp' needs warp_worlds >= 1 (the number of worlds each vmapped call "
                "holds: it sizes the contact pool they share) and warp_contacts_per_world >= 1"
            )
        if integer("warp_optimization_level") not in (-1, 0, 1, 2, 3):
            raise ValueError(f"warp_optimization_level must be -1 (Warp's default) or 0-3, got {c.warp_optimization_level!r}")
        if integer("warp_njmax") < 0:
            raise ValueError(f"warp_njmax must be an integer >= 0 (0: sized from warp_contacts_per_world), got {c.warp_njmax!r}")

    def planner_config(self, **overrides) -> planner_lib.PlannerConfig:
        """The planner's configuration for this env's camera.

        The window is twice the planner's default (256 reference pixels, 128 at the env's
        320 x 240): the env's images are small, so every object of the set, the 20 cm
        banana included, is planned on every pixel (at the default window the long ones would
        be sampled every 2nd pixel, ~4 mm apart, a spoon handle 2-3 samples wide). Table 3's
        figures were measured so. The gripper's dimensions come from :mod:`envs.gripper`, the
        model the env simulates."""
        overrides.setdefault("window_px", 256)
        overrides.setdefault("top_reading", self.config.planner_top_reading)
        for field, value in gripper.PLANNER_FIELDS.items():
            overrides.setdefault(field, value)
        return planner_lib.PlannerConfig(**overrides).for_camera(self.intrinsics)

    # ------------------------------------------------------------------ per-world model
    def world_model(self, slot_object) -> mjx.Model:
        """The MJX model of a world whose slots hold ``slot_object`` ((num_objects,) int32
        indices into ``object_names``): the template model with each slot's geom, body
        and dof fields (``scene.SLOT_*_FIELDS``) set to its object's. Call it inside the
        per-world (vmapped) function: the result's replaced fields are then batched."""
        mx, slots = self.mx, self._check_slots(slot_object)

        def put(field, index):
            # reshape: the Warp model lays some fields out differently (geom_aabb (ngeom, 2, 3), not (ngeom, 6)).
            x = getattr(mx, field)
            return x.at[index].set(self._shapes[field][slots].reshape(x[index].shape))

        new = {k: put(k, self._slot_geoms) for k in scene.SLOT_GEOM_FIELDS}
        bodies = np.asarray(self.handles.object_body)
        new.update({k: put(k, bodies) for k in scene.SLOT_BODY_FIELDS})
        new.update({k: put(k, self._slot_dofs) for k in scene.SLOT_DOF_FIELDS})
        # The world body's subtree holds every body.
        new["body_subtreemass"] = new["body_subtreemass"].at[0].set(jnp.sum(new["body_mass"]))
        return mx.tree_replace(new)

    def _check_slots(self, slot_object):
        slot_object = jnp.asarray(slot_object)
        n = int(self.config.num_objects)
        if slot_object.shape != (n,) or not jnp.issubdtype(slot_object.dtype, jnp.integer):
            raise ValueError(f"slot_object must be ({n},) integer indices into object_names, got {slot_object.shape} {slot_object.dtype}")
        return slot_object.astype(jnp.int32)

    def mj_model(self, slot_object) -> mujoco.MjModel:
        """A C MuJoCo model of a world whose slots hold ``slot_object`` (NumPy): the slot
        model compiled with those objects' shapes, so its bodies and geom ids are
        :meth:`world_model`'s (compiled, not copied: C MuJoCo's collision also needs each
        body's bounding-volume tree, which MJX does not use). For rendering and for checking
        MJX against C MuJoCo."""
        slot_object = np.asarray(self._check_slots(slot_object))
        if slot_object.min() < 0 or slot_object.max() >= len(self.object_names):
            raise ValueError(f"slot_object {slot_object} out of range for {len(self.object_names)} objects")
        specs = [objects.slotted(objects.OBJECTS[self.object_names[int(o)]], self.slot_template) for o in slot_object]
        names = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b) for b in self.handles.object_body]
        model, _ = scene.compile_scene(specs, scene.PhysicsOptions(**self.config.physics.to_dict()), names)
        return model

    def host_observe(self, slot_object, qpos) -> tuple[np.ndarray, np.ndarray]:
        """The exact images of :meth:`observe` for a world whose slots hold ``slot_object``
        in the pose ``qpos`` (nq,), cast on the host with C MuJoCo (``mj_multiRay``: the
        camera's rays and geom groups, no sensor model) -> depth (H, W) float32 metres
        along the optical axis (0 = no return) and segmentation (H, W) int32 slot ids (0 =
        table). Every slot counts as present. For figures and checks of one world: it
        compiles nothing (float64 rays: they agree with :meth:`observe` to its float32
        rounding, tested)."""
        model = self.mj_model(slot_object)
        data = mujoco.MjData(model)
        data.qpos[:] = np.asarray(qpos, np.float64)
        mujoco.mj_kinematics(model, data)
        rays = np.asarray(self._rays, np.float64)  # unit z in the camera frame: distance = depth
        n = rays.shape[0]
        geom, dist = np.zeros(n, np.int32), np.zeros(n, np.float64)
        origin = np.asarray(self.T_world_camera, np.float64)[:3, 3]
        mujoco.mj_multiRay(model, data, origin, rays.reshape(-1), np.asarray(self._ray_geomgroup, np.uint8), 1, -1, geom,
                           dist, None, n, mujoco.mjMAXVAL)
        k = self.intrinsics
        depth = np.where(dist >= 0, dist, 0.0).astype(np.float32).reshape(k.height, k.width)
        body = np.asarray(self.handles.geom_body)[np.maximum(geom, 0)]
        slot = np.zeros(n, np.int32)
        for i, b in enumerate(self.handles.object_body):
            slot[(geom >= 0) & (body == b)] = i + 1
        return depth, slot.reshape(k.height, k.width)

    # ------------------------------------------------------------------ reset
    def object_mask(self, names) -> np.ndarray:
        """(len(object_names),) bool: which of this env's objects ``names`` (a set name such
        as "exp1" or a list of object names) selects, for ``reset(key, object_mask)``."""
        chosen = objects.resolve_object_set(names if isinstance(names, str) else tuple(names))
        missing = [o for o in chosen if o not in self.object_names]
        if missing:
            raise ValueError(f"objects {missing} are not in this env's object set {self.object_names}")
        mask = np.isin(np.asarray(self.object_names), np.asarray(chosen))
        if mask.sum() < int(self.config.num_objects):
            raise ValueError(f"{names!r} selects {mask.sum()} objects, fewer than num_objects={self.config.num_objects}")
        return mask

    def _sample_layout(self, key, object_mask=None, gap_m=None):
        c = self.config
        return placement.sample_layout(
            key, self._discs, self._disc_ok, num_objects=int(c.num_objects), candidates=int(c.placement_candidates),
            half_extent_m=tuple(c.workspace_half_extent_m), gap_m=self.gap_m if gap_m is None else gap_m,
            object_mask=object_mask,
        )

    def _object_qpos(self, qpos, slot, x, y, z, yaw):
        """qpos with slot ``slot`` (0-based) at (x, y, z) and turned ``yaw`` about z."""
        a = jnp.asarray(self.handles.object_qpos)[slot]
        value = jnp.stack([x, y, z, jnp.cos(yaw / 2), 0.0 * yaw, 0.0 * yaw, jnp.sin(yaw / 2)])
        return jax.lax.dynamic_update_slice(qpos, value.astype(qpos.dtype), (a,))

    def _settle(self, model, d, seconds):
        """``seconds`` of physics -> ``(d, at_limit, overflowed)``, the step counts of
        :func:`scene.steps_counting_limits` (-1 on MJX's JAX implementation)."""
        n = max(1, int(round(seconds / float(self.model.opt.timestep))))
        return scene.steps_counting_limits(model, d, n)

    @full_precision
    def reset(self, key, object_mask=None, gap_m=None) -> State:
        """A new settled scene. ``object_mask`` ((len(object_names),) bool, see
        :meth:`object_mask`) restricts which objects are drawn; it must allow at least
        ``num_objects`` of them. ``gap_m``: (2,) min, max gap in metres (may be traced;
        default the config's). Jit- and vmap-able over keys."""
        key, k_layout = jax.random.split(key)
        slot_object, poses, ok = self._sample_layout(k_layout, object_mask, gap_m)
        # Dropped from 0.5 mm: the settle finds each object's resting contact.
        d, _, _ = self._settle(self.world_model(slot_object), self._placed(slot_object, poses, 0.0005), self.config.settle_s)
        return self._new_state(d, slot_object, ok, key)

    @full_precision
    def arrange(self, slot_object, poses) -> State:
        """A hand-made scene: slot i holds object ``slot_object[i]`` (index into
        ``object_names``) standing on the table at ``poses[i]`` = (x, y, yaw) (metres,
        radians). Not settled (kinematics only); the arm at home. Jit-able."""
        slot_object = self._check_slots(slot_object)
        poses = jnp.asarray(poses, jnp.float32)
        if poses.shape != (slot_object.shape[0], 3):
            raise ValueError(f"poses must be (num_objects, 3) = ({slot_object.shape[0]}, 3) rows of (x, y, yaw), got {poses.shape}")
        d = scene.forward(self.world_model(slot_object), self._placed(slot_object, poses, 0.0))
        return self._new_state(d, slot_object, jnp.array(True), jax.random.PRNGKey(0))

    # Data fields that define a world's mechanical state (everything else mjx.forward
    # recomputes from them): what carries a scene from one physics model to another.
    STATE_FIELDS = ("qpos", "qvel", "act", "ctrl", "mocap_pos", "mocap_quat", "qfrc_applied", "xfrc_applied", "qacc_warmstart", "time")

    @full_precision
    def restate(self, state: State) -> State:
        """``state`` (a scene of an env with the same robot, slots and object set, possibly
        other contact physics: condim, cone, MJX implementation) in this env's Data layout:
        its mechanical state (``STATE_FIELDS``) copied, contacts and constraint rows
        recomputed under this env's physics by one ``forward``. The same scene, so two
        contact models can be compared on identical starting configurations. Jit- and
        vmap-able; raises ValueError when a field's shape differs (another robot or scene)."""
        fields = {}
        for name in self.STATE_FIELDS:
            mine, theirs = getattr(self._d0, name), getattr(state.data, name)
            if jnp.shape(mine) != jnp.shape(theirs):
                raise ValueError(f"restate: Data.{name} has shape {jnp.shape(theirs)}, this env's is {jnp.shape(mine)}")
            fields[name] = jnp.asarray(theirs, jnp.asarray(mine).dtype)
        d = jax.lax.optimization_barrier(self._d0).replace(**fields)
        return state.replace(data=scene.forward(self.world_model(state.slot_object), d))

    def _placed(self, slot_object, poses, z):
        """The initial Data with slot i at (x, y, yaw) = poses[i], its frame ``z`` above the
        table, at rest, nothing parked."""
        # The barrier keeps the initial Data from being a compile-time constant: XLA's CPU
        # compiler spent minutes constant-folding the settle loop otherwise (25 s with it).
        d0 = jax.lax.optimization_barrier(self._d0)
        qpos = d0.qpos
        for i in range(int(self.config.num_objects)):
            qpos = self._object_qpos(qpos, i, poses[i, 0], poses[i, 1], jnp.float32(z), poses[i, 2])
        none_parked = jnp.zeros(int(self.config.num_objects), bool)
        return scene.hold_parked(d0.replace(qpos=qpos), self.handles, self._weights[slot_object], none_parked)

    def _new_state(self, d, slot_object, placement_ok, key):
        state = State(
            data=d,
            slot_object=slot_object,
            present=jnp.ones(int(self.config.num_objects), bool),
            placement_ok=placement_ok,
            key=key,
            attempts=jnp.int32(0),
        )
        return state.replace(present=self._present(state))

    def _present(self, state):
        hx, hy = self.config.workspace_half_extent_m
        pos = state.data.xpos[self._object_body]
        return (jnp.abs(pos[:, 0]) < hx + 0.1) & (jnp.abs(pos[:, 1]) < hy + 0.1) & (pos[:, 2] > -0.05) & (pos[:, 2] < 0.3)

    # ------------------------------------------------------------------ camera
    def _camera_rays(self):
        k = self.intrinsics
        v, u = np.mgrid[0 : k.height, 0 : k.width].astype(np.float32)
        # Directions with unit z in the camera frame: mjx.ray's distance is then the depth.
        dirs_cam = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], -1)
        R = np.asarray(self.T_world_camera)[:3, :3]
        return jnp.asarray(dirs_cam.reshape(-1, 3) @ R.T, jnp.float32)

    def _slot_of_geom(self, state, geom):
        body = self._geom_body[jnp.maximum(geom, 0)]
        match = (body[..., None] == self._object_body) & state.present
        slot = jnp.argmax(match, -1) + 1
        return jnp.where((geom >= 0) & jnp.any(match, -1), slot, 0).astype(jnp.int32)

    def _cast(self, state, dirs, chunks=1):
        """Rays from the camera centre along ``dirs`` (R, 3) -> distance (R,), geom id (R,).

        ``chunks`` > 1 casts the rays in that many sequential passes: ``mjx.ray`` tests every
        ray against every geom at once, so one pass over 76,800 pixels x thousands of worlds
        would hold tens of GB of intermediates."""
        origin = self.T_world_camera[:3, 3]
        model = self.world_model(state.slot_object)
        d = state.data
        if self.config.camera_caster == "culled" and dirs.shape[0] == self._rays.shape[0]:  # a whole image
            dist, geom, _ = raycast.cast_culled(
                self._ray_candidates, model.geom_size, d.geom_xpos, d.geom_xmat, origin, dirs, self._ray_tiles, raycast.CULL_K,
                chunks,
            )
            return dist, geom
        if self.config.camera_caster in ("slots", "culled"):
            cast = lambda v: raycast.cast(self._ray_candidates, model.geom_size, d.geom_xpos, d.geom_xmat, origin, v)
        else:
            cast = jax.vmap(lambda v: mjx.ray(model, d, origin, v, geomgroup=self._ray_geomgroup))
        chunks = raycast.checked_passes(int(chunks), dirs.shape[0], "rays")
        if chunks == 1:
            return cast(dirs)
        dist, geom = jax.lax.map(cast, dirs.reshape(chunks, -1, 3))
        return dist.reshape(-1), geom.reshape(-1)

    @full_precision
    def observe(self, state: State, key=None):
        """-> depth (H, W) float32 metres along the optical axis (0 = no return), and
        segmentation (H, W) int32 slot ids (0 = table). Without ``key`` the exact images;
        with it, what the sensors report (:meth:`perceive`)."""
        k, c = self.intrinsics, self.config
        dist, geom = self._cast(state, self._rays, int(c.ray_chunks))
        depth = jnp.where(dist >= 0, dist, 0.0).reshape(k.height, k.width).astype(jnp.float32)
        seg = self._slot_of_geom(state, geom).reshape(k.height, k.width)
        if key is None:
            return depth, seg
        return self.perceive(depth, seg, key)

    def sensing_params(self) -> sensing.SensingParams:
        """The sensor models' numeric parameters of this env's config, as data for
        :meth:`perceive` (the evaluation passes them to its compiled program)."""
        return sensing.sensing_params(self.depth_model, self.segmentation_model)

    def perceive(self, depth, seg, key, params: sensing.SensingParams | None = None):
        """Exact images (from :meth:`observe` without a key) -> what the sensors report: the
        depth noise and holes (``depth_noise_std_m``, ``depth_hole_fraction``), with
        ``depth_model.enabled`` the stereo camera model, with ``segmentation_model.enabled``
        the segmenter's errors (envs/sensing.py). Each off leaves its image as it was.
        ``params``: the models' numeric parameters (may be traced; default the config's)."""
        k, c = self.intrinsics, self.config
        params = self.sensing_params() if params is None else params
        if c.depth_noise_std_m > 0 or c.depth_hole_fraction > 0:
            kn, kh = jax.random.split(key)
            depth = depth + c.depth_noise_std_m * jax.random.normal(kn, depth.shape)
            depth = jnp.where(jax.random.uniform(kh, depth.shape) < c.depth_hole_fraction, 0.0, depth)
        if self.depth_model.enabled:
            depth = sensing.realsense_depth(depth, jax.random.fold_in(key, 1), float(k.fx), self.depth_model, params)
        if self.segmentation_model.enabled:
            seg = sensing.segmentation_errors(seg, jax.random.fold_in(key, 2), int(c.num_objects), self.segmentation_model, params)
        return depth.astype(jnp.float32), seg

    @full_precision
    def slot_at_pixel(self, state, u, v):
        """Slot id (0 = table / nothing) seen through pixel (u, v) (one ray)."""
        k = self.intrinsics
        d = jnp.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, jnp.ones_like(u)])
        R = self.T_world_camera[:3, :3]
        _, geom = self._cast(state, (R @ d)[None])
        return self._slot_of_geom(state, geom)[0]

    # ------------------------------------------------------------------ grasping
    def grasp_command(self, grasp: planner_lib.Grasp) -> ge.GraspCommand:
        """A planner grasp in this camera's pixels -> world-frame TCP command."""
        pose = camera_lib.grasp_to_world(
            grasp.u, grasp.v, grasp.angle, grasp.depth, self.intrinsics, self.T_world_camera, grasp.surface_depth
        )
        z = jnp.maximum(pose.position[2] - self.config.grasp_depth_offset_m, self.config.min_grasp_height_m)
        return ge.GraspCommand(pose.position[0], pose.position[1], z, pose.yaw, grasp.width)

    def gripper_free(self, state: State, command: ge.GraspCommand, model=None):
        """-> (pads_free, pads_hit, palm_free): whether both pads at ``command``'s pose and
        opening overlap nothing in ``state``'s scene (ground truth, before any motion;
        ``grasp_execution.make_pad_check``), what the deepest pad overlap is with (the
        object's index into ``object_names``, -1 for none, -2 for the table or the robot),
        and whether the palm above them overlaps nothing."""
        model = self.world_model(state.slot_object) if model is None else model
        free, body, palm_free = self._gripper_free(state.data, command, model=model)
        slot_match = body == self._object_body
        hit = jnp.where(jnp.any(slot_match), state.slot_object[jnp.argmax(slot_match)], -2)
        return free, jnp.where(free, -1, hit).astype(jnp.int32), palm_free

    def pads_free(self, state: State, command: ge.GraspCommand, model=None):
        """-> (pads_free, pads_hit) of :meth:`gripper_free`."""
        return self.gripper_free(state, command, model)[:2]

    @full_precision
    def execute_grasp(
        self, state: State, grasp: planner_lib.Grasp, target_slot=None, arm: ge.ArmModel | None = None, record: bool = False
    ):
        """Executes ``grasp``; target = the object under the grasp centre unless given.

        -> (new state, StepInfo). A success parks the target; the arm returns home and the
        scene settles for ``after_attempt_settle_s``. ``arm``: the arm model
        (:class:`grasp_execution.ArmModel`), default this env's ``schedule.arm()``; passed
        as an argument of a jitted function it switches the arm without recompiling.
        ``record`` (static): also return the attempt's qpos after every control step
        (``StepInfo.qpos_trace``, for videos).
        """
        if target_slot is None:
            target_slot = self.slot_at_pixel(state, grasp.u, grasp.v)
        target_slot = jnp.asarray(target_slot, jnp.int32)
        has_target = (target_slot > 0) & state.present[jnp.maximum(target_slot - 1, 0)]
        target = jnp.maximum(target_slot - 1, 0)  # 0-based slot
        target_obj = state.slot_object[target]
        command = self.grasp_command(grasp)
        model = self.world_model(state.slot_object)
        pads_free, pads_hit, palm_free = self.gripper_free(state, command, model)
        execute = self._execute_recorded if record else self._execute
        d_after, info = execute(state.data, command, target, model=model, arm=arm)
        attempted = grasp.valid
        # Data.where, not a tree_map: under MJX-Warp the contact pool is shared by all worlds.
        d = state.data.where(attempted, d_after)
        success = attempted & has_target & info.success
        # The attempt is over: the arm goes home open; a grasped target leaves the scene.
        d = ge.place_arm(d, self.handles, self.q_home, gripper.STROKE_M / 2)
        n_slots = state.present.shape[0]
        park = jnp.asarray([scene.parking_position(i) for i in range(n_slots)], jnp.float32)
        parked = self._object_qpos(d.qpos, target, park[target, 0], park[target, 1], park[target, 2], jnp.float32(0.0))
        dof = jnp.asarray(self.handles.object_dof)[target]
        parked_vel = jax.lax.dynamic_update_slice(d.qvel, jnp.zeros(6, d.qvel.dtype), (dof,))
        d = d.replace(qpos=jnp.where(success, parked, d.qpos), qvel=jnp.where(success, parked_vel, d.qvel))
        held = (d.xfrc_applied[self._object_body, 2] > 0) | (success & (jnp.arange(n_slots) == target))
        d = scene.hold_parked(d, self.handles, self._weights[state.slot_object], held)
        settled, _, settle_overflowed = self._settle(model, d, self.config.after_attempt_settle_s)
        d = d.where(attempted, settled)
        # MJX occasionally returns NaN mid-attempt (seen once in ~50 attempts on the CPU, a
        # pad resting on clutter after a protective stop). Such an attempt is undone and
        # reported as physics_error, never counted as a grasp outcome.
        # (Checked on the attempt's own end state too: teleporting the arm home overwrites
        # the arm's joints and could hide a NaN there.)
        physics_error = attempted & ~(_finite(d_after) & _finite(d))
        d = d.where(physics_error, state.data)
        success = success & ~physics_error
        new_state = state.replace(data=d, attempts=state.attempts + 1)
        new_state = new_state.replace(present=self._present(new_state) & ~(success & (jnp.arange(state.present.shape[0]) == target_slot - 1)))
        reason = jnp.where(
            ~attempted, INVALID_GRASP, jnp.where(~has_target & (info.reason != ge.UNREACHABLE), NO_TARGET, info.reason)
        )
        reason = jnp.where(success, ge.OK, jnp.where(reason == ge.OK, ge.MISSED, reason))
        reason = jnp.where(physics_error, PHYSICS_ERROR, reason).astype(jnp.int32)
        body = info.blocked_by
        is_object = jnp.any(body == self._object_body)
        blocked_by = jnp.select(
            [body < 0, body == 0, body == self._object_body[target], is_object],
            [0, 1, 2, 3],
            4,
        )
        blocked_by = jnp.where(attempted & ~physics_error & (reason == ge.BLOCKED), blocked_by, 0).astype(jnp.int32)
        step_info = StepInfo(
            success=success,
            reason=reason,
            target_slot=jnp.where(has_target, target_slot, 0),
            target_object=jnp.where(has_target, target_obj, -1),
            lift_m=jnp.where(attempted, info.lift_m, 0.0),
            sim_time_s=jnp.where(attempted, info.sim_time_s, 0.0),
            blocked_by=blocked_by,
            tcp=jnp.stack([command.x, command.y, command.z]),
            pads_free=pads_free,
            pads_hit=pads_hit,
            palm_free=palm_free,
            solver_limit_steps=jnp.where(attempted | (info.solver_limit_steps < 0), info.solver_limit_steps, 0),
            overflow_steps=jnp.where(
                info.overflow_steps < 0, info.overflow_steps, jnp.where(attempted, info.overflow_steps + settle_overflowed, 0)
            ),
            qpos_trace=info.trace if record else (),
        )
        return new_state, step_info


def where_state(flag, new: State, old: State) -> State:
    """``new`` where ``flag`` (a per-world bool), else ``old``. The physics state merges with
    ``mjx.Data.where``: under MJX-Warp the contact pool is shared by all worlds of a batch
    and must not be copied per world."""
    rest = jax.tree_util.tree_map(lambda a, b: jnp.where(flag, a, b), new.replace(data=None), old.replace(data=None))
    return rest.replace(data=old.data.where(flag, new.data))


def _finite(d: mjx.Data):
    return jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))


def resolve_batched_overrides(overrides: dict, worlds_per_vmap: int) -> dict:
    """``overrides`` with ``physics_impl`` resolved ("auto" -> "jax" or "warp") and, under
    Warp, ``warp_worlds`` set to the worlds one vmapped call holds (Warp sizes its shared
    contact pool for them) unless given: what a batched runner builds its env from."""
    out = dict(overrides)
    out["physics_impl"] = resolve_physics_impl(out.get("physics_impl", default_config().physics_impl))
    if out["physics_impl"] == "warp" and not out.get("warp_worlds"):
        out["warp_worlds"] = int(worlds_per_vmap)
    return out


def make(**overrides) -> ClutterEnv:
    """A :class:`ClutterEnv` from :func:`default_config` updated with ``overrides`` (nested
    groups such as ``physics={"impratio": 5}`` update only the fields they name). The config
    is locked first, so ConfigDict's own update refuses a field it does not have."""
    defaults = default_config()
    c = default_config()
    c.lock()
    try:
        c.update(overrides)
    except KeyError as e:  # ConfigDict names the key and every value; say the key and the known names
        key = re.search(r'Key "([^"]*)"', str(e))
        key = key.group(1) if key else str(e)
        group = next((k for k, v in overrides.items() if isinstance(v, dict) and key in v and k in c), None)
        known = sorted(c[group].keys() if group else c.keys())
        raise ValueError(f"unknown ur5_clutter {group + ' ' if group else ''}option {key!r}; known: {known}") from None
    for k, v in c.items():  # a list from a command line where the default is a tuple
        if isinstance(v, list) and isinstance(defaults[k], tuple):
            c[k] = tuple(v)
    return ClutterEnv(c)
