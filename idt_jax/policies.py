"""Grasp policies for evaluation: registered functions ``(depth, segmentation, key) -> Grasp``.

A policy sees one depth image (H, W) metres and its segmentation (H, W) int32 (0 =
background, 1..max_objects = objects) and returns one :class:`~idt_jax.planner.Grasp`:
which object to grasp is its own choice (the ``paper`` protocol hands it a segmentation
that holds only the object to attempt). It must be pure and jit-able; ``key`` is a PRNG
key for policies that draw.

Policies are registered as factories, since most need the camera's planner configuration:

    from idt_jax import planner, policies

    @policies.register("centroid")
    def centroid(context: policies.PolicyContext):
        def policy(depth, segmentation, key):
            g = planner.plan_scene(depth, segmentation, method="pca",
                                   config=context.planner_config,
                                   max_objects=context.max_objects)
            return policies.best_of(g)          # or your own choice of object and grasp
        return policy

then ``python eval.py --config configs/eval_quick.py --config.methods='("centroid",)'``
(``--config.policy_modules='("my_module",)'`` imports the module that registers it).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp

from idt_jax import dense, planner

Policy = Callable[[jax.Array, jax.Array, jax.Array], planner.Grasp]


@dataclasses.dataclass(frozen=True)
class PolicyContext:
    """What a policy factory is told about the camera and the scene size."""

    planner_config: planner.PlannerConfig
    max_objects: int


_REGISTRY: dict[str, Callable[[PolicyContext], Policy]] = {}


def register(name: str):
    """Decorator: registers ``factory(context) -> policy`` under ``name``."""

    def add(factory):
        if name in _REGISTRY and _REGISTRY[name] is not factory:
            raise ValueError(f"a policy named {name!r} is already registered")
        _REGISTRY[name] = factory
        return factory

    return add


def names() -> tuple[str, ...]:
    return tuple(sorted(_REGISTRY))


def make(name: str, context: PolicyContext) -> Policy:
    if name not in _REGISTRY:
        raise ValueError(f"unknown policy {name!r}; registered: {names()}")
    return _REGISTRY[name](context)


def best_of(grasps: planner.Grasp) -> planner.Grasp:
    """The valid grasp of highest quality among a leading axis of candidates.

    When none is valid, the first candidate whose object is present (reason other than
    ``empty_mask``), so the reported reason is that object's, not an absent id's; the first
    candidate when every mask is empty."""
    score = jnp.where(grasps.valid, grasps.quality, -jnp.inf)
    present = grasps.reason != planner.REASON["empty_mask"]
    i = jnp.where(
        jnp.any(grasps.valid), jnp.argmax(score), jnp.where(jnp.any(present), jnp.argmax(present), 0)
    )
    return jax.tree_util.tree_map(lambda x: x[i], grasps)


def planner_policy(method: str, context: PolicyContext, params=None) -> Policy:
    """Plans every object with ``method`` and grasps the one of highest GQ."""
    if params is None:
        params = planner.default_params(method)

    def policy(depth, segmentation, key):
        del key  # deterministic
        grasps = planner.plan_scene(
            depth, segmentation, method=method, params=params, config=context.planner_config, max_objects=context.max_objects
        )
        return best_of(grasps)

    return policy


for _method in planner.METHODS:
    register(_method)(lambda context, _m=_method: planner_policy(_m, context))


def _with_palm_check(context: PolicyContext) -> PolicyContext:
    return dataclasses.replace(context, planner_config=dataclasses.replace(context.planner_config, palm_check=True))


# Beyond the paper: the same planners keeping the gripper's palm clear of taller neighbours
# (planner.PlannerConfig.palm_check), candidates for idt_plus's selection (docs/results.md).
for _method in ("idt", "idt_plus"):
    register(f"{_method}_palm")(lambda context, _m=_method: planner_policy(_m, _with_palm_check(context)))


@register("ggcnn")
def dense_policy(context: PolicyContext, model: dense.DenseModel | None = None) -> Policy:
    """The dense network (``idt_jax/dense.py``, shipped weights unless ``model`` is given):
    the object pixel of highest predicted success, its predicted angle and opening."""
    model = dense.load_pretrained() if model is None else model

    def policy(depth, segmentation, key):
        del key  # deterministic
        return dense.plan_dense(model, depth, segmentation, context.planner_config)

    return policy
