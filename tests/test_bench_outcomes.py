"""bench/bench_clutter.py's outcome columns from hand-made attempt results (no physics)."""

import os
import sys
import types

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bench"))
import bench_clutter  # noqa: E402
from envs import clutter  # noqa: E402


def _info(reasons, limit_steps):
    reasons = np.asarray(reasons)
    return types.SimpleNamespace(
        success=reasons == clutter.ENV_REASONS.index("ok"),
        reason=reasons,
        solver_limit_steps=np.asarray(limit_steps),
        overflow_steps=np.zeros_like(reasons),
    )


def test_changed_attempts_are_counted_by_base_and_variant_reason():
    ok, blocked, missed = (clutter.ENV_REASONS.index(r) for r in ("ok", "blocked", "missed"))
    base = np.array([ok, blocked, blocked, missed, ok])
    out = bench_clutter.outcomes(_info([ok, ok, ok, missed, missed], [0, 10, 0, 0, 0]), 100, 200, base)
    assert out["success_rate"] == 0.6
    assert out["same_reason_as_base"] == 0.4
    assert out["reason_changes"] == {"blocked -> ok": 2, "ok -> missed": 1}
    assert out["solver_limit_step_share"] == 10 / 5 / 100
    assert out["overflow_step_share"] == 0.0


def test_unmeasured_counts_are_none_and_a_base_row_has_no_comparison():
    out = bench_clutter.outcomes(_info([0, 0], [-1, -1]), 100, 200)  # MJX's JAX implementation: -1
    assert out["solver_limit_step_share"] is None
    assert "same_reason_as_base" not in out and "reason_changes" not in out
