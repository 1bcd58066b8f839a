"""Evaluation protocols (DESIGN section 9) as pure per-scene episodes of the clutter env.

Each episode is a function of one scene key; ``eval.py`` maps it over thousands of scenes
and shards them over devices. Both return :class:`Attempts` with a leading attempt axis
of static length, and a ``counted`` flag that says which entries are real attempts.

- ``paper``: the scene's objects are attempted once each, in a random order; the policy
  sees a segmentation that holds only the object to attempt (depth shows everything;
  with the segmenter's errors on, the reported instance that covers the object);
  a success removes the object. An object that already left the table (knocked off by an
  earlier attempt) is not attempted (``counted = False``); nor is one still on the table
  that no pixel shows (buried under a neighbour that an earlier attempt tipped over):
  no method could be judged on it (``not_visible``, totalled in the summary).
- ``clear``: VGN-style clutter removal. The policy sees the whole segmentation and picks
  the object; attempts go on until the table is empty, the policy finds no valid grasp,
  or two attempts in a row fail (at most ``2 * num_objects + 1`` attempts). An attempt
  with no valid grasp ends the episode and is not counted as a trial.

In both, an attempt whose physics went NaN (``physics_error``) is undone and not counted;
it is written to ``trials.jsonl`` with ``counted: false`` and totalled in the summary.

Policies are chosen by a traced index into a tuple of policies (``lax.switch`` with an
unbatched index stays a real branch under ``vmap``), so one compiled program serves every
method of an evaluation.
"""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
from flax import struct

from envs import clutter

PROTOCOLS = ("paper", "clear")


@struct.dataclass
class Attempts:
    """Per-attempt records, leading axis = attempt number within the scene."""

    counted: jax.Array  # bool: a real attempt (see the module docstring)
    slot: jax.Array  # int32 slot attempted (1..num_objects), 0 = none
    object: jax.Array  # int32 index into env.object_names, -1 = none
    success: jax.Array  # bool
    reason: jax.Array  # int32 index into clutter.ENV_REASONS
    grasp_valid: jax.Array
    grasp_reason: jax.Array  # int32 index into planner.REASONS
    u: jax.Array
    v: jax.Array
    angle: jax.Array
    width: jax.Array
    quality: jax.Array
    branch: jax.Array
    physics_error: jax.Array  # bool: MJX returned NaN; the attempt was undone, not counted
    blocked_by: jax.Array  # int32 index into clutter.BLOCKED_BY
    tcp: jax.Array  # (3,) world TCP position commanded for the grasp, metres
    not_visible: jax.Array  # bool: the target was on the table but hidden (not attempted)
    pads_free: jax.Array  # bool: the pads at the commanded pose overlapped nothing (ground truth)
    pads_hit: jax.Array  # int32: what they overlapped, index into env.object_names (-1 none, -2 table)
    palm_free: jax.Array  # bool: the palm at that pose overlapped nothing either (ground truth)
    grasp_depth: jax.Array  # planned finger-tip depth along the camera axis, metres
    surface_depth: jax.Array  # depth of the target's top, where (u, v) is read, metres
    solver_limit_steps: jax.Array  # int32: physics steps with the solver at its iteration limit (-1: not measured)
    overflow_steps: jax.Array  # int32: physics steps that dropped contacts or rows past Warp's caps (-1: not measured)


@struct.dataclass
class Episode:
    attempts: Attempts
    slot_object: jax.Array  # (num_objects,) object index of each slot
    placement_ok: jax.Array  # bool: the scene sampler placed every object
    removed: jax.Array  # (num_objects,) bool: grasped and taken away
    first_qpos: jax.Array  # (nq,) the pose the scene was first observed in (after its reset)


def _choose(policies, method_index, depth, seg, key):
    if len(policies) == 1:
        return policies[0](depth, seg, key)
    return jax.lax.switch(method_index, policies, depth, seg, key)


def _record(attempted, slot, obj, info: clutter.StepInfo, grasp, not_visible=False) -> Attempts:
    physics_error = attempted & (info.reason == clutter.PHYSICS_ERROR)
    counted = attempted & ~physics_error
    named = attempted | not_visible
    return Attempts(
        counted=counted,
        # Kept for physics errors too (not counted, but worth knowing what was attempted).
        slot=jnp.where(named, slot, 0).astype(jnp.int32),
        object=jnp.where(named, obj, -1).astype(jnp.int32),
        success=counted & info.success,
        reason=info.reason,
        grasp_valid=grasp.valid,
        grasp_reason=grasp.reason,
        u=grasp.u,
        v=grasp.v,
        angle=grasp.angle,
        width=grasp.width,
        quality=grasp.quality,
        branch=grasp.branch,
        physics_error=physics_error,
        blocked_by=info.blocked_by,
        tcp=info.tcp,
        not_visible=jnp.asarray(not_visible),
        pads_free=info.pads_free,
        pads_hit=info.pads_hit,
        palm_free=info.palm_free,
        grasp_depth=grasp.depth,
        surface_depth=grasp.surface_depth,
        solver_limit_steps=info.solver_limit_steps,
        overflow_steps=info.overflow_steps,
    )


def _target_mask(env: clutter.ClutterEnv, seg_exact, seg, target):
    """The segmentation the ``paper`` protocol hands the policy: only the reported instance
    that covers most of ``target``'s exact pixels, under ``target``'s id. With the
    segmenter's errors on, that instance may hold a merged neighbour, a grown or shrunk
    rim, or nothing (a missed target: the policy finds an empty mask, the attempt fails)."""
    if not env.segmentation_model.enabled:
        return jnp.where(seg == target, seg, 0)
    ids = jnp.arange(1, int(env.config.num_objects) + 1)
    cover = jnp.sum((seg_exact == target)[None] & (seg[None] == ids[:, None, None]), axis=(1, 2))
    reported = jnp.where(jnp.any(cover > 0), jnp.argmax(cover) + 1, -1)
    return jnp.where(seg == reported, target, 0).astype(seg.dtype)


def _keep(flag, new, old):
    return clutter.where_state(flag, new, old)


def _episode_keys(protocol, key):
    """The keys an episode splits its scene key into; the first one resets the scene."""
    return jax.random.split(key, 3 if protocol == "paper" else 2)


def reset_key(protocol: str, key):
    """The key an episode of ``protocol`` resets its scene with (to redraw the same scene)."""
    return _episode_keys(protocol, key)[0]


def paper_episode(env: clutter.ClutterEnv, policies: Sequence, method_index, key, object_mask=None, arm=None,
                  gap_m=None, sensing=None, record=False):
    """One scene of the ``paper`` protocol; ``num_objects`` attempts -> :class:`Episode`.
    ``arm``: as in :meth:`ClutterEnv.execute_grasp`; ``gap_m``: as in
    :meth:`ClutterEnv.reset`; ``sensing``: as in :meth:`ClutterEnv.perceive`. ``record``
    (static): -> (Episode, (attempts, n_control, nq) qpos after every control step of
    every attempt entry), the motion a video is drawn from."""
    n = int(env.config.num_objects)
    k_reset, k_order, k_steps = _episode_keys("paper", key)
    state = env.reset(k_reset, object_mask, gap_m)
    first_qpos = state.data.qpos
    order = jax.random.permutation(k_order, n) + 1

    def attempt(state, inputs):
        target, k = inputs
        k_obs, k_policy = jax.random.split(k)
        present = state.present[target - 1]
        depth, seg_exact = env.observe(state)
        depth, seg = env.perceive(depth, seg_exact, k_obs, sensing)
        visible = jnp.any(seg_exact == target)
        attempted = present & visible
        grasp = _choose(policies, method_index, depth, _target_mask(env, seg_exact, seg, target), k_policy)
        new_state, info = env.execute_grasp(state, grasp, target_slot=target, arm=arm, record=record)
        entry = _record(attempted, target, state.slot_object[target - 1], info, grasp, present & ~visible)
        return _keep(attempted, new_state, state), (entry, info.qpos_trace)

    state, (attempts, qpos) = jax.lax.scan(attempt, state, (order, jax.random.split(k_steps, n)))
    episode = Episode(attempts, state.slot_object, state.placement_ok, _removed(attempts, n), first_qpos)
    return (episode, qpos) if record else episode


def clear_episode(env: clutter.ClutterEnv, policies: Sequence, method_index, key, object_mask=None, arm=None,
                  gap_m=None, sensing=None, record=False):
    """One scene of the ``clear`` protocol; ``2 * num_objects + 1`` attempt entries ->
    :class:`Episode`. ``arm``, ``gap_m``, ``sensing``, ``record``: as in
    :func:`paper_episode`."""
    n = int(env.config.num_objects)
    max_attempts = 2 * n + 1
    k_reset, k_steps = _episode_keys("clear", key)
    state = env.reset(k_reset, object_mask, gap_m)
    first_qpos = state.data.qpos

    def attempt(carry, k):
        state, failures, done = carry
        k_obs, k_policy = jax.random.split(k)
        depth, seg = env.perceive(*env.observe(state), k_obs, sensing)
        grasp = _choose(policies, method_index, depth, seg, k_policy)
        attempted = ~done & grasp.valid
        new_state, info = env.execute_grasp(state, grasp, arm=arm, record=record)
        entry = _record(attempted, info.target_slot, info.target_object, info, grasp)
        counted = entry.counted
        state = _keep(counted, new_state, state)
        # A physics error counts as a failure for the stopping rule (else it could repeat).
        failures = jnp.where(attempted, jnp.where(info.success, 0, failures + 1), failures)
        done = done | ~grasp.valid | (failures >= 2) | ~jnp.any(state.present)
        return (state, failures, done), (entry, info.qpos_trace)

    init = (state, jnp.int32(0), ~jnp.any(state.present))
    (state, _, _), (attempts, qpos) = jax.lax.scan(attempt, init, jax.random.split(k_steps, max_attempts))
    episode = Episode(attempts, state.slot_object, state.placement_ok, _removed(attempts, n), first_qpos)
    return (episode, qpos) if record else episode


def _removed(attempts: Attempts, n):
    slots = jnp.arange(1, n + 1)
    return jnp.any(attempts.success[:, None] & (attempts.slot[:, None] == slots[None]), axis=0)


EPISODES = {"paper": paper_episode, "clear": clear_episode}


def episode_fn(protocol: str):
    if protocol not in EPISODES:
        raise ValueError(f"unknown protocol {protocol!r}; known: {PROTOCOLS}")
    return EPISODES[protocol]
