"""Batched, sharded evaluation of grasp policies in the clutter env (``eval.py``'s engine).

Scenes are independent: scene ``s`` of experiment ``e`` is drawn from
``fold_in(fold_in(PRNGKey(seed), e), s)`` whatever the method, device count or batch
size, so every method sees the same scenes (a paired comparison). A rerun with the same
config on the same devices gives a bitwise identical ``trials.jsonl``. On another device
count or batch size the scenes, objects and attempt order are the same and each scene's
first attempt is bitwise the same, but XLA compiles the physics differently and the float
rounding, amplified by contacts, can change a later attempt (measured on CPU, 4 devices
against 1: 1 attempt in 20 in 5-object scenes; all 3 later attempts of two 3-object scenes
whose first attempts were blocked descents that shoved the pack). One compiled program runs all methods of a setting
(method = a traced ``lax.switch`` index) and all experiments (object sets = a traced
sampling mask over one env holding the union of the sets).

Scale-out: the scene keys of a chunk are sharded over a 1-D mesh of all local devices
(``jax.shard_map``); inside a device ``lax.map`` runs ``vmap_worlds`` worlds at a time
(0 = all of the device's worlds in one ``vmap``, the GPU setting; 1 = one by one, the CPU
setting, since XLA's CPU backend runs vmapped MJX very slowly: a vmapped one-world reset
took > 5 min against 0.6 s un-vmapped). Multi-host:
call ``jax.distributed.initialize()`` before ``run`` (``eval.py --distributed``); the mesh
then spans ``jax.devices()`` of all hosts, each host feeds its addressable shard, and
process 0 writes the outputs.
"""

from __future__ import annotations

import dataclasses
import importlib
import itertools
import json
import os
import time

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from envs import clutter, objects, protocols, report, scene, video
from envs import sensing as sensing_lib
from envs import grasp_execution as ge
from idt_jax import model_files, planner
from idt_jax import policies as policies_lib


def default_config() -> ml_collections.ConfigDict:
    c = ml_collections.ConfigDict()
    c.workdir = "workdirs/eval"
    c.protocol = "paper"  # "paper" or "clear"
    c.methods = ("idt", "maf", "pca")  # registered policy names
    c.policy_modules = ()  # modules to import first (they register more policies)
    c.experiments = ("exp1", "exp2")  # object set names (envs.objects.OBJECT_SETS)
    c.scenes = 1000  # per experiment, method and setting
    c.seed = 0
    # Worlds (one scene of one experiment and method each) per device per compiled call; a
    # call holds any mix of experiments and methods, so the whole run is
    # experiments x methods x scenes worlds in ceil(that / (worlds_per_device x devices)) calls.
    c.worlds_per_device = 1024
    c.vmap_worlds = 0  # worlds vmapped together inside a device (0 = all, 1 = one by one)
    c.figure_scenes = 3  # the first experiment's first scenes drawn in grasps.png (at most scenes; 0 = none)
    # Clips (videos/*.gif, envs/video.py) of each method's first K attempts and of its first
    # K per failure reason, in the last setting (0 = none; > 0 compiles a runner that records
    # every attempt's motion).
    c.videos = 0
    c.video_size = (320, 240)  # (width, height) pixels of each of a clip's two views
    # The clutter env's options (envs.clutter.default_config), every one of them, so that a
    # command line can set any (``--config.env.camera_caster=culled``): ml_collections'
    # flags only set fields the config holds. object_set is left out: the run sets it to the
    # union of the experiments' sets.
    c.env = clutter.default_config()
    del c.env["object_set"]
    # A sweep: a tuple of env-override dicts, one evaluation (and summary row) per entry.
    c.sweep = ()
    return ml_collections.ConfigDict(c, type_safe=False)


def _union_object_set(experiments):
    names = []
    for e in experiments:
        names += [o for o in objects.resolve_object_set(e) if o not in names]
    return [o for o in objects.OBJECTS if o in names]  # canonical (Table 3) order


def _merged(base: dict, update: dict) -> dict:
    """``base`` updated by ``update``, groups (dicts) merged key by key: a setting
    ``{"schedule": {"stop": "none"}}`` keeps the config's other schedule fields."""
    out = dict(base)
    for k, v in update.items():
        v = v.to_dict() if hasattr(v, "to_dict") else v
        out[k] = _merged(dict(out[k]), v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def make_env(config, setting=None) -> clutter.ClutterEnv:
    overrides = dict(config.env.to_dict()) if hasattr(config.env, "to_dict") else dict(config.env)
    overrides = _merged(overrides, dict(setting or {}))
    overrides["object_set"] = _union_object_set(config.experiments)
    # Warp's contact pool is sized for the worlds one vmap holds (see make_runner).
    overrides = clutter.resolve_batched_overrides(overrides, int(config.vmap_worlds) or int(config.worlds_per_device))
    return clutter.make(**overrides)


def _films(config) -> bool:
    """Whether the runner records every attempt's motion (for ``config.videos`` clips)."""
    return int(config.get("videos", 0)) > 0


def _policies(env: clutter.ClutterEnv, config) -> tuple:
    """The config's methods as policies of ``env`` (index = the method index of a world)."""
    for m in config.policy_modules:
        importlib.import_module(m)
    context = policies_lib.PolicyContext(env.planner_config(), int(env.config.num_objects))
    return tuple(policies_lib.make(m, context) for m in config.methods)


def make_runner(env: clutter.ClutterEnv, config):
    """-> run_chunk(keys (B, 2) uint32, method_index (B,) int, object_mask (B, n_objects)
    bool, arm, gap_m, sensing) -> Episode with leading B (with ``config.videos`` > 0:
    (Episode, (B, attempts, n_control, nq) qpos of every control step, the clips' source:
    the evaluated attempts themselves, not a replay)). Each world has its own method and
    object set, so one call can hold the scenes of every (experiment, method) cell. ``arm``:
    a :class:`grasp_execution.ArmModel`; ``gap_m``: (2,) the scenes' gap range, metres;
    ``sensing``: the sensor models' numeric parameters (:class:`sensing.SensingParams`).
    All three are data, not part of the compiled program: one compilation serves every arm
    model, density and sensor-error level.

    B must be a multiple of the local device count."""
    policies = _policies(env, config)
    episode = protocols.episode_fn(config.protocol)
    mesh = Mesh(np.asarray(jax.devices()), ("worlds",))
    vmap_worlds = int(config.vmap_worlds)
    record = _films(config)

    def local(keys, method_index, object_mask, arm, gap_m, sensing):
        one = lambda world: episode(env, policies, world[1], world[0], world[2], arm, gap_m, sensing, record=record)
        worlds = (keys, method_index, object_mask)
        if vmap_worlds == 1:
            return jax.lax.map(one, worlds)
        return jax.lax.map(one, worlds, batch_size=vmap_worlds or keys.shape[0])

    worlds = P("worlds")
    sharded = jax.shard_map(local, mesh=mesh, in_specs=(worlds, worlds, worlds, P(), P(), P()), out_specs=worlds, check_vma=False)
    run = scene.jit(sharded)
    world_sharding = NamedSharding(mesh, worlds)
    compiled = []
    # Seconds spent compiling (ahead of time, once), on the devices, and gathering results.
    timings = {"compile_s": 0.0, "device_s": 0.0, "gather_s": 0.0, "calls": 0}

    def put(x):
        x = np.asarray(x)
        if jax.process_count() > 1:
            return jax.make_array_from_process_local_data(world_sharding, x)
        return jax.device_put(x, world_sharding)

    def run_chunk(keys, method_index, object_mask, arm, gap_m, sensing):
        args = (put(keys), put(np.asarray(method_index, np.int32)), put(np.asarray(object_mask, bool)), arm,
                jnp.asarray(gap_m, jnp.float32), sensing)
        t = time.perf_counter()
        if not compiled:
            compiled.append(run.lower(*args).compile())
            timings["compile_s"] += time.perf_counter() - t
            t = time.perf_counter()
        out = jax.block_until_ready(compiled[0](*args))
        timings["device_s"] += time.perf_counter() - t
        t = time.perf_counter()
        out = jax.tree_util.tree_map(lambda x: np.asarray(multihost_utils.process_allgather(x, tiled=True)), out)
        timings["gather_s"] += time.perf_counter() - t
        timings["calls"] += 1
        return out

    run_chunk.timings = timings
    return run_chunk


def scene_keys(seed, experiment_index, start, count):
    base = jax.random.fold_in(jax.random.PRNGKey(seed), experiment_index)
    return np.asarray(jax.vmap(lambda s: jax.random.fold_in(base, s))(jnp.arange(start, start + count)))


def trial_rows(episode, env, *, experiment, method, first_scene, seed, setting_index=0):
    """Episode arrays (leading scene axis) -> one dict per counted attempt."""
    a = episode.attempts
    names = env.object_names
    rows = []
    counted = np.asarray(a.counted)
    physics_error = np.asarray(a.physics_error)
    not_visible = np.asarray(a.not_visible)
    removed = np.asarray(episode.removed)
    for s in range(counted.shape[0]):
        for t in np.flatnonzero(counted[s] | physics_error[s] | not_visible[s]):
            commanded = _commanded(a.reason[s, t], counted[s, t])
            rows.append(
                dict(
                    setting=setting_index,
                    experiment=experiment,
                    method=method,
                    seed=int(seed),
                    scene=int(first_scene + s),
                    attempt=int(t),
                    object=names[int(a.object[s, t])] if a.object[s, t] >= 0 else None,
                    slot=int(a.slot[s, t]),
                    success=bool(a.success[s, t]),
                    reason="not_visible" if not_visible[s, t] else clutter.ENV_REASONS[int(a.reason[s, t])],
                    planner_reason=planner.REASONS[int(a.grasp_reason[s, t])],
                    blocked_by=clutter.BLOCKED_BY[int(a.blocked_by[s, t])],
                    counted=bool(counted[s, t]),
                    placement_ok=bool(episode.placement_ok[s]),
                    scene_objects=int(removed.shape[1]),
                    scene_removed=int(removed[s].sum()),
                    grasp=dict(
                        u=round(float(a.u[s, t]), 2),
                        v=round(float(a.v[s, t]), 2),
                        angle=round(float(a.angle[s, t]), 4),
                        width=round(float(a.width[s, t]), 4),
                        depth=round(float(a.grasp_depth[s, t]), 4),
                        surface_depth=round(float(a.surface_depth[s, t]), 4),
                        quality=round(float(a.quality[s, t]), 4),
                        branch=int(a.branch[s, t]),
                    ),
                    tcp_xyz=[round(float(x), 4) for x in np.asarray(a.tcp[s, t])],
                    # Ground-truth pad check of an attempt that was commanded (None where the
                    # arm never moved: no valid grasp, no IK solution, undone physics).
                    pads_free=bool(a.pads_free[s, t]) if commanded else None,
                    pads_hit=_object_name(names, a.pads_hit[s, t]) if commanded else None,
                    palm_free=bool(a.palm_free[s, t]) if commanded else None,
                    # Physics steps whose solver stopped at its iteration limit (MJX-Warp; None
                    # on MJX's JAX implementation, which does not report it).
                    solver_limit_steps=int(a.solver_limit_steps[s, t]) if commanded and a.solver_limit_steps[s, t] >= 0 else None,
                    # Physics steps that dropped contacts or constraint rows past MJX-Warp's
                    # caps (None on MJX's JAX implementation, whose sizes are static).
                    overflow_steps=int(a.overflow_steps[s, t]) if commanded and a.overflow_steps[s, t] >= 0 else None,
                )
            )
    return rows


_NOT_COMMANDED = {clutter.ENV_REASONS.index(r) for r in video.ARM_NEVER_MOVED}


def _object_name(names, index):
    """Object index -> name; -1 -> None (nothing), -2 -> "table" (the table or the robot)."""
    i = int(index)
    return names[i] if i >= 0 else (None if i == -1 else "table")


def _commanded(reason, counted) -> bool:
    return bool(counted) and int(reason) not in _NOT_COMMANDED


_RUNNERS: dict = {}


def _without_runtime_data(env_config) -> str:
    """The env config as JSON without what the compiled runner takes as data: the arm
    model's fields, the scenes' gap range and the sensor models' numeric parameters."""
    c = json.loads(env_config.to_json())
    for name in ge.ARM_FIELDS:
        c["schedule"].pop(name, None)
    c.pop("gap_m", None)
    for group in ("depth_model", "segmentation_model"):
        for name in SENSING_FIELDS:
            c.get(group, {}).pop(name, None)
    return json.dumps(c, sort_keys=True)


SENSING_FIELDS = tuple(f.name for f in dataclasses.fields(sensing_lib.SensingParams))


@dataclasses.dataclass
class SettingRun:
    """What :func:`evaluate_setting` returns for one setting.

    timings: seconds building the env and policies, compiling, on the devices, gathering
    results and building trial rows. clips: (labels, row, slot_object, qpos (n_control,
    nq)) per trial :class:`video.TrialPicker` picked (empty unless filmed). first_views:
    scene index -> (slot_object (num_objects,), qpos (nq,)) of the first experiment's
    scenes below ``config.figure_scenes`` as first observed (for ``grasps.png``)."""

    env: clutter.ClutterEnv
    rows: list
    scenes_per_s: float
    timings: dict
    clips: list
    first_views: dict


def evaluate_setting(config, setting=None, setting_index=0, progress=None, cache=None, film=False) -> SettingRun:
    """Runs every experiment x method of one setting.

    ``film`` (with ``config.videos`` > 0): the clips of the trials
    :class:`video.TrialPicker` picks.

    ``cache`` (a dict; default: this module's) reuses the compiled runner of an
    earlier setting or run that resolves to the same env and runner config, so a process
    compiles each distinct setting once. The arm model (``schedule.stop`` and its limits)
    is an argument of the compiled runner, not part of it: settings that differ only there
    (``configs/eval_paper_arms.py``) share one compilation; so do settings that differ only
    in the scenes' gap range (``gap_m``, ``configs/eval_density.py``) or in the sensor
    models' numbers (``SENSING_FIELDS``; the models' ``enabled`` flags are compiled in)."""
    cache = _RUNNERS if cache is None else cache
    t_setup = time.perf_counter()
    env = make_env(config, setting)
    arm = env.schedule.arm()
    signature = (
        _without_runtime_data(env.config),
        tuple(config.methods),
        tuple(config.policy_modules),
        config.protocol,
        int(config.vmap_worlds),
        _films(config),
        jax.device_count(),
    )
    if signature not in cache:
        cache[signature] = make_runner(env, config)
    run_chunk = cache[signature]
    setup_s = time.perf_counter() - t_setup
    n_dev = jax.device_count()
    scenes = int(config.scenes)
    # Every (experiment, method, scene) is one world; a call holds worlds_per_device worlds
    # per device of any cells (cell-major order, so a cell's scenes are consecutive).
    cells = [(e, exp, m, method) for e, exp in enumerate(config.experiments) for m, method in enumerate(config.methods)]
    work = [(c, s) for c in range(len(cells)) for s in range(scenes)]
    chunk = max(1, int(config.worlds_per_device)) * n_dev
    chunk = min(chunk, -(-len(work) // n_dev) * n_dev)  # no more padding than needed
    masks = {exp: np.asarray(env.object_mask(exp)) for exp in config.experiments}
    keys_of = {e: scene_keys(config.seed, e, 0, scenes) for e in range(len(config.experiments))}
    rows, t0, scenes_done, host_s = [], time.perf_counter(), 0, 0.0
    picker = video.TrialPicker(int(config.videos)) if film and _films(config) else None
    clips, first_views, figure_scenes = [], {}, int(config.figure_scenes)
    for start in range(0, len(work), chunk):
        items = work[start : start + chunk]
        padded = items + [items[-1]] * (chunk - len(items))  # to the compiled size; dropped below
        keys = np.stack([keys_of[cells[c][0]][s] for c, s in padded])
        methods = np.asarray([cells[c][2] for c, _ in padded], np.int32)
        object_masks = np.stack([masks[cells[c][1]] for c, _ in padded])
        out = run_chunk(keys, methods, object_masks, arm, env.gap_m, env.sensing_params())
        episode, qpos = out if _films(config) else (out, None)
        t_host = time.perf_counter()
        i = 0
        for c, run in itertools.groupby(items, key=lambda item: item[0]):  # consecutive worlds of one cell
            n = len(list(run))
            _, exp, _, method = cells[c]
            part = jax.tree_util.tree_map(lambda x, i=i, n=n: x[i : i + n], episode)
            new_rows = trial_rows(part, env, experiment=exp, method=method, first_scene=items[i][1], seed=config.seed,
                                  setting_index=setting_index)
            for j in range(n) if c == 0 else ():  # the first experiment's scenes (all methods see them alike)
                if items[i + j][1] < figure_scenes:
                    first_views[items[i + j][1]] = (np.asarray(episode.slot_object[i + j]), np.asarray(episode.first_qpos[i + j]))
            for r in new_rows if picker is not None else ():
                labels = picker.offer(r)
                if labels:
                    world = i + r["scene"] - items[i][1]
                    clips.append((labels, r, np.asarray(episode.slot_object[world]), np.asarray(qpos[world, r["attempt"]])))
            rows += new_rows
            i += n
        host_s += time.perf_counter() - t_host
        scenes_done += len(items)
        if progress is not None:
            progress.update(len(items))
    # compile, device and gather seconds are cumulative over the settings sharing this
    # runner; setup (the env, and the policies where this setting built the runner) and
    # trial rows are this setting's.
    timings = dict(run_chunk.timings, rows_s=host_s, setup_s=setup_s)
    return SettingRun(env, rows, scenes_done / (time.perf_counter() - t0), timings, clips, first_views)


def validate_config(config):
    """Refuses evaluation settings it cannot honour, naming the field."""
    for name in ("scenes", "worlds_per_device"):
        value = config[name]
        if isinstance(value, bool) or not float(value).is_integer() or int(value) < 1:
            raise ValueError(f"eval config {name} must be an integer >= 1, got {value!r}")
    video.TrialPicker(config.get("videos", 0))  # the picker refuses a bad clip count
    size = tuple(config.get("video_size", (320, 240)))
    if len(size) != 2 or not all(isinstance(x, int) and 16 <= x for x in size) or size[0] > 640 or size[1] > 480:
        # 640 x 480: MuJoCo's default offscreen buffer (the scene sets no larger one); checked
        # here, not after the evaluation's minutes of physics.
        raise ValueError(f"eval config video_size must be (width, height) integers, 16-640 x 16-480, got {size!r}")
    if isinstance(config.vmap_worlds, bool) or int(config.vmap_worlds) < 0:
        raise ValueError(f"eval config vmap_worlds must be >= 0 (0 = all of a device's worlds), got {config.vmap_worlds!r}")
    if config.protocol not in protocols.PROTOCOLS:
        raise ValueError(f"unknown protocol {config.protocol!r} in the eval config; known: {protocols.PROTOCOLS}")
    if not config.methods:
        raise ValueError("eval config methods is empty")
    if isinstance(config.methods, str):
        # A command line's tuple whose quotes a shell took off arrives as one string.
        raise ValueError(f"eval config methods must be a tuple of policy names, got the string {config.methods!r} "
                         "(on a command line: '--config.methods=(\"idt\",\"pca\")')")
    for module in config.get("policy_modules", ()):
        importlib.import_module(module)  # registers its policies
    unknown = [m for m in config.methods if m not in policies_lib.names()]
    if unknown:
        raise ValueError(f"eval config methods: unknown policy name(s) {unknown}; registered: {policies_lib.names()}")


def run(config, progress_bar=True) -> dict:
    """Evaluates, writes the workdir's outputs, returns the summary dict."""
    from tqdm import tqdm

    validate_config(config)

    settings = list(config.sweep) or [None]
    total = len(settings) * len(config.experiments) * len(config.methods) * int(config.scenes)
    is_main = jax.process_index() == 0
    os.makedirs(config.workdir, exist_ok=True)
    t0 = time.perf_counter()
    all_rows, summaries = [], []
    with tqdm(total=total, unit="scene", disable=not (progress_bar and is_main), desc="eval") as bar:
        for i, setting in enumerate(settings):
            # Clips come from the last setting (the one ``grasps.png`` draws).
            done = evaluate_setting(config, setting, i, bar, film=i == len(settings) - 1)
            env, rows = done.env, done.rows
            summary = report.summarize(rows, config.protocol, env.object_names)
            summary["setting"] = dict(setting or {})
            summary["scenes_per_s"] = done.scenes_per_s
            summary["timings"] = done.timings
            summaries.append(summary)
            all_rows += rows
            if is_main and i < len(settings) - 1:
                # A sweep's finished settings are on disk before the next one starts: a run
                # stopped by a time limit or a crash keeps them ("complete": false).
                partial = _result(config, env, summaries, all_rows, time.perf_counter() - t0, complete=False)
                _write_outputs(config, env, partial, summaries, all_rows, figures=False)
    result = _result(config, env, summaries, all_rows, time.perf_counter() - t0, complete=True)
    if is_main:
        if done.clips:
            result["videos"] = write_videos(env, done.clips, os.path.join(config.workdir, "videos"), tuple(config.video_size))
        _write_outputs(config, env, result, summaries, all_rows, first_views=done.first_views)
    return result


def _result(config, env, summaries, rows, wall, complete) -> dict:
    """summary.json's content: one setting's summary, or a sweep's settings, and the run's
    facts; ``complete`` is false while a sweep's later settings are still to run."""
    result = dict(summaries[0]) if len(config.sweep) <= 1 else {"protocol": config.protocol, "settings": summaries}
    result.update(
        complete=complete,
        physics_impl=env.config.physics_impl,  # "auto" resolved: the implementation that ran
        weights=model_files.shipped_records(),  # the learned policies' weights, by SHA-256
        wall_s=wall,
        trials=len(rows),
        trials_per_s=len(rows) / wall,
        devices=jax.device_count(),
        device_kind=jax.devices()[0].device_kind,
        config=json.loads(config.to_json()),
    )
    return result


def _write_outputs(config, env, result, summaries, rows, figures=True, first_views=None):
    """trials.jsonl, summary.md and summary.json; with ``figures``, also success.png and
    (with ``first_views``, :class:`SettingRun`'s) grasps.png. summary.json comes last, with
    ``outputs_s``: the seconds the others took (host time after the evaluation's wall)."""
    t0 = time.perf_counter()
    w = config.workdir
    with open(os.path.join(w, "trials.jsonl"), "w") as f:
        for r in rows:
            f.write(json.dumps(r, sort_keys=True) + "\n")
    md = [] if result["complete"] else [f"**Incomplete**: {len(summaries)} of {len(config.sweep)} settings so far.\n"]
    for i, s in enumerate(summaries):
        title = "Evaluation" if len(config.sweep) <= 1 else f"Setting {i}: {s['setting']}"
        md.append(report.markdown(s, title))
    if len(config.sweep) > 1:
        md.append(report.sweep_markdown(summaries))
    t = summaries[-1]["timings"]
    md.append(
        f"{result['trials']} trials in {result['wall_s']:.1f} s ({result['trials_per_s']:.1f} trials/s, compilation "
        f"included) on {result['devices']} x {result['device_kind']} (MJX-{dict(jax='JAX', warp='Warp')[result['physics_impl']]}): env and policies "
        f"{t['setup_s']:.1f} s, compiling {t['compile_s']:.1f} s, on the devices "
        f"{t['device_s']:.1f} s, gathering {t['gather_s']:.1f} s, trial rows {t['rows_s']:.1f} s."
    )
    with open(os.path.join(w, "summary.md"), "w") as f:
        f.write("\n".join(md) + "\n")
    if figures:
        report.success_plot(summaries[-1], os.path.join(w, "success.png"))
        if first_views:
            last = len(summaries) - 1  # the setting ``env`` and the views belong to
            grasp_figure(env, config, os.path.join(w, "grasps.png"), [r for r in rows if r["setting"] == last], first_views)
    result["outputs_s"] = time.perf_counter() - t0
    with open(os.path.join(w, "summary.json"), "w") as f:
        json.dump(result, f, indent=1)


def write_videos(env, clips, out_dir, size=(320, 240), frame_stride=5):
    """Renders ``clips`` (:func:`evaluate_setting`'s) as
    ``out_dir/<method>_<labels>_<experiment>_s<scene>_a<attempt>.gif`` (every
    ``frame_stride``-th control step, real time; ``size``: (width, height) of each of the two
    views), ``out_dir/index.json`` and ``out_dir/motion.npz`` (per clip ``<file>:qpos``,
    (n_control, nq) after every control step, and ``<file>:slot_object``: to replay an
    attempt in another viewer, with :meth:`ClutterEnv.mj_model`). -> the index entries
    (file, labels, frames, the trial)."""
    os.makedirs(out_dir, exist_ok=True)
    dt = float(env.model.opt.timestep) * env.schedule.control_substeps
    dwell = env.schedule.last_dwell_step(dt)
    index, motion = [], {}
    for labels, r, slot_object, qpos in clips:
        name = f"{r['method']}_{'+'.join(labels)}_{r['experiment']}_s{r['scene']}_a{r['attempt']}.gif"
        caption = f"{r['method']} | {r['object']} | {r['reason']}"
        frames = video.render_attempt(env.mj_model(slot_object), qpos, env.handles.tcp_site, dwell, stride=frame_stride,
                                      width=int(size[0]), height=int(size[1]), caption=caption)
        video.write_gif(os.path.join(out_dir, name), frames, frame_stride * dt)
        motion[f"{name}:qpos"], motion[f"{name}:slot_object"] = qpos, slot_object
        index.append(dict(file=name, labels=labels, frames=len(frames), frame_s=frame_stride * dt,
                          **{k: r[k] for k in ("experiment", "method", "scene", "attempt", "object", "reason")}))
    with open(os.path.join(out_dir, "index.json"), "w") as f:
        json.dump(index, f, indent=1)
    np.savez_compressed(os.path.join(out_dir, "motion.npz"), **motion)
    return index


OUTCOME_COLOURS = {"ok": "lime", "blocked": "red", "missed": "orange", "slipped": "yellow"}


def pad_footprints(grasp: dict, pcfg: planner.PlannerConfig):
    """The two pad rectangles of a trial row's grasp in image pixels, each (4, 2) (u, v)
    corners: ``finger_thickness_m`` thick along the closing line from half the opening
    outwards, ``finger_width_m`` across it, where the finger tips are (straight below the
    grasp point read at the top's depth; rows without ``surface_depth``: at the point)."""
    k = pcfg.intrinsics
    tips = max(float(grasp["depth"]), 1e-3)
    px = k.fx / tips  # pixels per metre at the tips
    a = float(grasp["angle"])
    along = np.array([np.cos(a), -np.sin(a)])
    across = np.array([np.sin(a), np.cos(a)])
    principal = np.array([k.cx, k.cy])
    scale = float(grasp.get("surface_depth", tips)) / tips
    centre = principal + (np.array([grasp["u"], grasp["v"]], float) - principal) * scale
    half, t, w = grasp["width"] / 2 * px, pcfg.finger_thickness_m * px, pcfg.finger_width_m / 2 * px
    pads = []
    for side in (1.0, -1.0):
        inner, outer = centre + side * half * along, centre + side * (half + t) * along
        pads.append(np.stack([inner + w * across, outer + w * across, outer - w * across, inner - w * across]))
    return pads


def grasp_figure(env, config, path, rows, first_views):
    """Where the fingers went: for the first experiment's scenes in ``first_views`` (one
    column each; :class:`SettingRun`'s) and every method (one row each), the scene's exact
    depth image as first observed, cast on the host (:meth:`ClutterEnv.host_observe`: no
    compilation), with each attempt's two pad footprints at the commanded opening, coloured
    by outcome (ok, blocked, missed, slipped; grey: other) and numbered in attempt order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    scenes = sorted(first_views)
    n = len(scenes)
    exp = config.experiments[0]
    pcfg = env.planner_config()
    methods = list(config.methods)
    fig, axes = plt.subplots(len(methods), n, figsize=(3.6 * n, 2.9 * len(methods)), squeeze=False)
    for i, s in enumerate(scenes):
        depth, _ = env.host_observe(*first_views[s])
        for j, m in enumerate(methods):
            ax = axes[j, i]
            ax.imshow(np.where(depth > 0, depth, np.nan), cmap="gray_r")
            tried = [r for r in rows if r["experiment"] == exp and r["method"] == m and r["scene"] == s and r["counted"]]
            for r in tried:
                if r["reason"] == "invalid_grasp":
                    continue
                colour = OUTCOME_COLOURS.get(r["reason"], "0.6")
                for pad in pad_footprints(r["grasp"], pcfg):
                    ax.add_patch(Polygon(pad, closed=True, fill=False, edgecolor=colour, lw=1.4))
                ax.text(r["grasp"]["u"], r["grasp"]["v"], str(r["attempt"] + 1), color=colour, fontsize=7, ha="center", va="center")
            ax.set_title(f"{m}, scene {s}", fontsize=9)
            ax.axis("off")
    handles = [plt.Line2D([], [], color=c, label=k) for k, c in OUTCOME_COLOURS.items()]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
