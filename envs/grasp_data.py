"""Self-supervised grasp data: grasps proposed in clutter-env scenes, executed by the UR5,
labelled by their outcome (the training data of the ``ggcnn`` network, idt_jax/dense.py).

Each scene is drawn and settled once (``ClutterEnv.reset``), seen by the exact depth camera,
and then ``attempts_per_scene`` grasps are executed, **each from the same settled scene**:
the attempts of a scene are independent samples, not a sequence (a success does not empty
the table for the next one). A grasp is one of (``mix``, the probabilities):

* ``planner``: the IDT planner's grasp of a random visible object (what works often);
* ``jittered``: that grasp moved by up to ``jitter_px`` pixels and turned by up to
  ``jitter_deg`` (the boundary between working and failing grasps);
* ``random``: a random pixel of a random visible object, a random angle and opening
  (``width_range_m``), the finger tips at the planner's insertion depth below that pixel.

The target is the object seen at the grasp's pixel (none: the attempt is labelled a
failure, reason ``no_target``). A record is the crop of the height image around the grasp
pixel (uint8 millimetres, :data:`idt_jax.dense.CROP_PX` square), the grasp and the outcome;
attempts whose physics went NaN are kept with ``physics_error`` set and left out of training.

One jitted program runs ``worlds_per_call`` scenes (``lax.map``, ``vmap_worlds`` at a time:
0 = all in one ``vmap``, the GPU setting; 1 = one by one, the CPU setting). Scene ``s`` is
drawn from ``fold_in(PRNGKey(seed), s)`` whatever the call size.
"""

from __future__ import annotations

import json
import math
import pathlib
import time

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from flax import struct

from envs import clutter, scene
from idt_jax import dense, dense_training, planner
from idt_jax import proposals as proposals_lib
from idt_jax.camera import wrap_half_pi

PROPOSALS = ("planner", "jittered", "random")


def default_config() -> ml_collections.ConfigDict:
    c = ml_collections.ConfigDict()
    # The clutter env's options, every one of them (envs.clutter.default_config), so that a
    # command line can set any (``--config.data.env.camera_caster=culled``).
    c.env = clutter.default_config()
    c.env.object_set = "exp2"
    c.scenes = 256
    c.attempts_per_scene = 4
    c.mix = (0.25, 0.25, 0.5)  # planner, jittered, random
    c.planner_method = "idt"
    c.jitter_px = 6.0
    c.jitter_deg = 30.0
    c.width_range_m = (0.03, 0.085)
    c.worlds_per_call = 64
    c.vmap_worlds = 1
    c.seed = 0
    return c


@struct.dataclass
class AttemptRecords:
    """Per attempt (leading axes: scene, attempt of the scene)."""

    crop: jax.Array  # (S, S) uint8 heights above the table, mm, grasp pixel at (S // 2, S // 2)
    u: jax.Array  # grasp centre, pixels (the crop is centred on its nearest pixel)
    v: jax.Array
    angle: jax.Array  # radians, planner convention
    width: jax.Array  # metres commanded
    depth: jax.Array  # finger-tip depth, metres
    surface_depth: jax.Array  # depth of the top the grasp is measured from, metres
    valid: jax.Array  # bool: the grasp was commanded (a visible object to grasp)
    proposal: jax.Array  # int32 index into PROPOSALS
    success: jax.Array  # bool
    reason: jax.Array  # int32 index into clutter.ENV_REASONS
    target_object: jax.Array  # int32 index into env.object_names, -1 none
    physics_error: jax.Array  # bool
    blocked_by: jax.Array  # int32 index into clutter.BLOCKED_BY
    pads_free: jax.Array  # bool: the pads at the commanded pose overlapped nothing (ground truth)
    target: jax.Array  # int32 slot the outcome is attributed to (seen at the grasp pixel; 0 = table)


def check_config(c) -> None:
    """Raises ValueError naming the field for impossible settings."""
    mix = tuple(float(x) for x in c.mix)
    if len(mix) != len(PROPOSALS) or min(mix) < 0 or not sum(mix) > 0:
        raise ValueError(f"data.mix={c.mix!r}: {len(PROPOSALS)} non-negative weights for {PROPOSALS}, not all 0")
    for f in ("scenes", "attempts_per_scene", "worlds_per_call"):
        if not (isinstance(c[f], int) and c[f] >= 1):
            raise ValueError(f"data.{f}={c[f]!r}: must be an integer >= 1")
    if not (isinstance(c.vmap_worlds, int) and c.vmap_worlds >= 0):
        raise ValueError(f"data.vmap_worlds={c.vmap_worlds!r}: must be an integer >= 0")
    lo, hi = (float(x) for x in c.width_range_m)
    if not 0 < lo <= hi:
        raise ValueError(f"data.width_range_m={c.width_range_m!r}: must satisfy 0 < min <= max")
    if c.planner_method not in planner.METHODS:
        raise ValueError(f"data.planner_method={c.planner_method!r}: one of {planner.METHODS}")
    if float(c.jitter_px) < 0 or float(c.jitter_deg) < 0:
        raise ValueError("data.jitter_px and data.jitter_deg must be >= 0")


def make_env(c) -> clutter.ClutterEnv:
    overrides = c.env.to_dict() if hasattr(c.env, "to_dict") else dict(c.env)
    return clutter.make(**clutter.resolve_batched_overrides(overrides, int(c.vmap_worlds) or int(c.worlds_per_call)))


def _random_grasp(key, depth, seg, slot, background, pc: planner.PlannerConfig, width_range):
    """A random pixel of ``slot``, angle and opening; tips at the planner's insertion depth."""
    kp, ka, kw = jax.random.split(key, 3)
    h, w = depth.shape
    pixel = jax.random.categorical(kp, jnp.where((seg == slot).reshape(-1), 0.0, -jnp.inf))
    v, u = (pixel // w).astype(jnp.float32), (pixel % w).astype(jnp.float32)
    angle = jax.random.uniform(ka, (), minval=-math.pi / 2, maxval=math.pi / 2)
    width = jax.random.uniform(kw, (), minval=width_range[0], maxval=width_range[1])
    return _grasp_at(u, v, angle, width, depth, background, pc)


def _grasp_at(u, v, angle, width, depth, background, pc):
    h, w = depth.shape
    ui = jnp.clip(jnp.round(u).astype(jnp.int32), 0, w - 1)
    vi = jnp.clip(jnp.round(v).astype(jnp.int32), 0, h - 1)
    top = depth[vi, ui]
    return planner.Grasp(
        u=ui.astype(jnp.float32), v=vi.astype(jnp.float32), angle=wrap_half_pi(angle),
        width=jnp.clip(width, 0.0, pc.gripper_stroke_m), depth=proposals_lib.finger_tip_depth(top, background, pc),
        surface_depth=top, quality=jnp.float32(0.0), valid=top > 0, branch=jnp.int32(2),
        reason=jnp.int32(planner.REASON["ok"]), free_ratio=jnp.float32(0.0),
    )


@struct.dataclass
class Replay:
    """Grasps to execute instead of the drawn ones (for checks), per scene (leading axis B)."""

    grasp: planner.Grasp  # (B, K) fields
    target: jax.Array  # (B, K) int32 slot to attribute the outcome to
    enabled: jax.Array  # (B,) bool: replay these (else the drawn grasps run)


def no_replay(n_scenes: int, attempts_per_scene: int) -> Replay:
    z = jnp.zeros((n_scenes, attempts_per_scene), jnp.float32)
    zi = jnp.zeros((n_scenes, attempts_per_scene), jnp.int32)
    grasp = planner.Grasp(u=z, v=z, angle=z, width=z, depth=z, surface_depth=z, quality=z,
                          valid=jnp.zeros_like(z, bool), branch=zi, reason=zi, free_ratio=z)
    return Replay(grasp=grasp, target=zi, enabled=jnp.zeros(n_scenes, bool))


def make_generator(env: clutter.ClutterEnv, c, with_images: bool = False):
    """-> jitted ``generate(keys (B, 2), replay=None) -> AttemptRecords`` (B, K).

    Each scene is reset and settled, observed, and ``attempts_per_scene`` grasps are drawn
    (``mix``) and executed from its settled state, all in one compiled program. ``replay``
    (:class:`Replay`, data) executes given grasps instead, in the same program: how the
    labels are checked against attempts executed alone, without a second compilation.
    ``with_images``: ``generate`` returns ``(records, (depth (B, H, W) m, seg (B, H, W)))``,
    the images each scene's grasps were planned and cropped on (for checking the records;
    a dataset run leaves them out: at GPU batch sizes they would outweigh the records)."""
    check_config(c)
    pc = env.planner_config()
    n = int(env.config.num_objects)
    params = planner.default_params(c.planner_method)
    log_mix = jnp.log(jnp.asarray([float(x) for x in c.mix], jnp.float32))
    width_range = tuple(float(x) for x in c.width_range_m)
    jitter_px, jitter_rad = float(c.jitter_px), math.radians(float(c.jitter_deg))
    k_attempts = int(c.attempts_per_scene)

    def one_scene(args):
        key, replay = args
        k_reset, k_attempts_key = jax.random.split(key)
        state = env.reset(k_reset)
        depth, seg = env.observe(state)
        background = planner.estimate_background(depth, pc)
        heights = dense.heights_of_depth(depth, background)
        plans = planner.plan_scene(depth, seg, method=c.planner_method, params=params, config=pc, max_objects=n)
        slots = jnp.arange(1, n + 1)
        visible = state.present & jnp.any(seg[None] == slots[:, None, None], axis=(1, 2))
        h, w = depth.shape

        def attempt(inputs):
            k, replay_grasp, replay_target = inputs
            k_kind, k_slot, k_rand, k_jit = jax.random.split(k, 4)
            slot = jax.random.categorical(k_slot, jnp.where(visible, 0.0, -jnp.inf)) + 1
            plan = jax.tree.map(lambda x: x[slot - 1], plans)
            kind = jax.random.categorical(k_kind, log_mix)
            kind = jnp.where((kind < 2) & ~plan.valid, 2, kind)  # no plan for this object: a random grasp
            ju, jv, ja = jax.random.uniform(k_jit, (3,), minval=-1.0, maxval=1.0)
            jittered = _grasp_at(plan.u + jitter_px * ju, plan.v + jitter_px * jv, plan.angle + jitter_rad * ja,
                                 plan.width, depth, background, pc)
            random = _random_grasp(k_rand, depth, seg, slot, background, pc, width_range)
            exact = plan.replace(quality=jnp.float32(0.0))
            grasp = jax.tree.map(lambda a, b, r: jnp.select([kind == 0, kind == 1], [a, b], r), exact, jittered, random)
            grasp = grasp.replace(valid=grasp.valid & jnp.any(visible))
            ui = jnp.clip(jnp.round(grasp.u).astype(jnp.int32), 0, w - 1)
            vi = jnp.clip(jnp.round(grasp.v).astype(jnp.int32), 0, h - 1)
            target = seg[vi, ui]
            grasp = jax.tree.map(lambda r, g: jnp.where(replay.enabled, r, g), replay_grasp, grasp)
            target = jnp.where(replay.enabled, replay_target, target)
            _, info = env.execute_grasp(state, grasp, target_slot=target)
            return AttemptRecords(
                crop=dense.quantise(dense.crop_at(heights, grasp.u, grasp.v)),
                u=grasp.u, v=grasp.v, angle=grasp.angle, width=grasp.width, depth=grasp.depth,
                surface_depth=grasp.surface_depth, valid=grasp.valid, proposal=kind.astype(jnp.int32), success=info.success, reason=info.reason,
                target_object=info.target_object, physics_error=info.reason == clutter.PHYSICS_ERROR,
                blocked_by=info.blocked_by, pads_free=info.pads_free, target=target.astype(jnp.int32),
            )

        records = jax.lax.map(attempt, (jax.random.split(k_attempts_key, k_attempts), replay.grasp, replay.target))
        return (records, (depth, seg)) if with_images else records

    batch = int(c.vmap_worlds)

    @scene.jit
    def run(keys, replay):
        xs = (keys, replay)
        if batch == 1:
            return jax.lax.map(one_scene, xs)
        return jax.lax.map(one_scene, xs, batch_size=batch or keys.shape[0])

    def generate(keys, replay: Replay | None = None) -> AttemptRecords:
        keys = jnp.asarray(keys)
        return run(keys, no_replay(keys.shape[0], k_attempts) if replay is None else replay)

    return generate


def replay_of(records: AttemptRecords, attempts) -> Replay:
    """A :class:`Replay` that executes, in attempt slot ``j`` of each scene, the recorded
    attempt ``attempts[j]`` of that scene (each alone from the settled scene). ``attempts``:
    one index for every slot, or one per slot (a permutation checks that each record's
    outcome belongs to its own grasp and not to its slot)."""
    k = records.u.shape[1]
    index = np.broadcast_to(np.asarray(attempts, np.int32), (k,))
    if index.min() < 0 or index.max() >= k:
        raise ValueError(f"replay_of: attempt indices must be in [0, {k}), got {np.asarray(attempts).tolist()}")
    take = lambda x: jnp.asarray(x)[:, index]
    zeros = jnp.zeros_like(take(records.u))
    grasp = planner.Grasp(
        u=take(records.u), v=take(records.v), angle=take(records.angle), width=take(records.width),
        depth=take(records.depth), surface_depth=take(records.surface_depth), quality=zeros,
        valid=take(records.valid), branch=jnp.full(zeros.shape, 2, jnp.int32),
        reason=jnp.zeros(zeros.shape, jnp.int32), free_ratio=zeros,
    )
    return Replay(grasp=grasp, target=take(records.target), enabled=jnp.ones(records.u.shape[0], bool))


def scene_keys(seed: int, start: int, count: int) -> np.ndarray:
    base = jax.random.PRNGKey(seed)
    return np.asarray(jax.vmap(lambda s: jax.random.fold_in(base, s))(jnp.arange(start, start + count)))


def generate_dataset(c, log=print) -> tuple[dict, dict]:
    """Runs the generator over ``c.scenes`` scenes -> (arrays, summary).

    ``arrays``: numpy arrays of every attempt (flattened, scene-major) plus ``scene``, the
    scene index of each; ``summary``: counts, success rate per proposal, timings."""
    env = make_env(c)
    generator = make_generator(env, c)
    chunks, timings = [], dict(first_call_s=0.0, other_calls_s=0.0)
    t_start = time.perf_counter()
    for start in range(0, int(c.scenes), int(c.worlds_per_call)):
        count = min(int(c.worlds_per_call), int(c.scenes) - start)
        keys = scene_keys(int(c.seed), start, int(c.worlds_per_call))  # one static shape: one compilation
        t0 = time.perf_counter()
        out = jax.tree.map(lambda x: np.asarray(x)[:count], generator(keys))
        timings["other_calls_s" if chunks else "first_call_s"] += time.perf_counter() - t0
        chunks.append(out)
        log(f"grasp data: {start + count}/{c.scenes} scenes, {time.perf_counter() - t_start:.0f} s")
    records = jax.tree.map(lambda *xs: np.concatenate(xs), *chunks)
    k = int(c.attempts_per_scene)
    arrays = {f: np.asarray(getattr(records, f)).reshape((-1,) + np.shape(getattr(records, f))[2:])
              for f in AttemptRecords.__dataclass_fields__}
    arrays["scene"] = np.repeat(np.arange(int(c.scenes)), k)
    summary = summarise(arrays)
    steady = timings["other_calls_s"]
    steady_attempts = (int(c.scenes) - min(int(c.worlds_per_call), int(c.scenes))) * k
    summary.update(
        timings=timings, wall_s=time.perf_counter() - t_start, device=str(jax.devices()[0].device_kind),
        attempts_per_s_after_compile=steady_attempts / steady if steady > 0 else None,
        object_names=list(env.object_names),
    )
    return arrays, summary


def summarise(arrays: dict) -> dict:
    ok = ~arrays["physics_error"]
    by_proposal = {}
    for i, name in enumerate(PROPOSALS):
        sel = ok & (arrays["proposal"] == i)
        by_proposal[name] = dict(attempts=int(sel.sum()), success_rate=float(arrays["success"][sel].mean()) if sel.any() else None)
    reasons = {clutter.ENV_REASONS[r]: int(np.sum(arrays["reason"] == r)) for r in np.unique(arrays["reason"])}
    return dict(attempts=int(arrays["success"].size), physics_errors=int((~ok).sum()),
                success_rate=float(arrays["success"][ok].mean()) if ok.any() else None,
                by_proposal=by_proposal, reasons=reasons)


def save_dataset(path, arrays: dict, summary: dict, config) -> None:
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)
    meta = dict(summary, config=json.loads(config.to_json()) if hasattr(config, "to_json") else config)
    path.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n")


def load_dataset(path) -> dict:
    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"grasp data file {path} does not exist (write one with a dense training run)")
    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files}
    missing = set(AttemptRecords.__dataclass_fields__) - set(arrays)
    if missing:
        raise ValueError(f"grasp data file {path} lacks {sorted(missing)}")
    return arrays


def train_dense(config, log=print) -> dict:
    """``train.py``'s dense run: generates ``config.data`` attempts (or reads
    ``config.data_path``), trains ``config.train`` on them, writes the model with its
    config and provenance to ``<workdir>/model``: after every ``log_every`` steps
    (``steps_done``, ``complete`` in its metadata say how far it got), and at the end."""
    workdir = pathlib.Path(config.workdir)
    if config.data_path:
        arrays = load_dataset(config.data_path)
        data_summary = dict(summarise(arrays), source=str(config.data_path))
        log(f"grasp data: {arrays['success'].size:,} attempts from {config.data_path}")
    else:
        check_config(config.data)
        arrays, data_summary = generate_dataset(config.data, log)
        save_dataset(workdir / "attempts.npz", arrays, data_summary, config.data)
        rate = data_summary["attempts_per_s_after_compile"]
        log(f"grasp data: {data_summary['attempts']:,} attempts in {data_summary['wall_s']:.1f} s"
            + (f" ({rate:,.0f} attempts/s after the first call)" if rate and rate >= 10 else
               f" ({rate:.2f} attempts/s after the first call)" if rate else "")
            + f", success rate {data_summary['success_rate']:.3f}; written to {workdir / 'attempts.npz'}")
    dense_training.check_config(config.train)
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "config.json").write_text(config.to_json(indent=2) + "\n")
    provenance = {
        "config": json.loads(config.to_json()),
        "data": {k: v for k, v in data_summary.items() if k != "object_names"},
        "device": str(jax.devices()[0].device_kind),
        "jax_version": jax.__version__,
    }

    def save_so_far(model, row):  # a run stopped early (a device call's deadline) keeps its latest model
        if row["step"] < config.train.steps:  # the last chunk's model is written below, complete
            dense.save_model(workdir / "model", model, dict(
                provenance, heldout=row["heldout"], steps_done=row["step"], complete=False, train_wall_s=row["wall_s"]))

    result = dense_training.train(config.train, arrays, workdir, log, after_chunk=save_so_far)
    dense.save_model(workdir / "model", result["model"], dict(
        provenance, heldout=result["final"]["heldout"], steps_done=result["final"]["step"], complete=True,
        train_attempts=result["train_attempts"], heldout_attempts=result["heldout_attempts"], train_wall_s=result["wall_s"]))
    result["data"] = data_summary
    return result
