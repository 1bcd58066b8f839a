"""Failure analysis of an evaluation's ``trials.jsonl``: where and why attempts fail.

    python scripts/analyze_trials.py workdirs/eval_paper [--objects clamp yellow_duckie]   # or its trials.jsonl(.gz)

Prints, per experiment and method: failure reasons (% of counted attempts), what blocked
descents pressed into, attempts at the solver's iteration limit (MJX-Warp runs), physics
errors per object; for each object asked for: its reasons
and success per planner branch, and the mean commanded TCP height; and where
``unreachable`` attempts were commanded (x, y, z ranges).

Last, per experiment, *what the depth tile saw*: for every object, how often a method's pads
overlapped it before the descent (the ground-truth pad check), beside its height. PCA plans
from the mask alone, so its count measures how often an object stands in the way of a blind
grasp; a method's count divided by PCA's says how much of that obstacle its depth input
avoided (1.0: none; 0.0: all). Objects lower than the training generator's shallowest
obstacle (50 mm) are marked.
"""

from __future__ import annotations

import argparse
import collections

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from envs import objects, report  # noqa: E402


def pct(counter, total):
    return ", ".join(f"{k} {100 * v / max(total, 1):.1f}" for k, v in counter.most_common())


GENERATOR_MIN_OBSTACLE_MM = 50.0  # datagen.GeneratorConfig.obstacle_gap_m[0]


def _steps_line(counted, field, what, label):
    """One line on the attempts with a physics step of a kind (``report.steps_summary``), or
    None where the trials do not carry the count (MJX's JAX implementation does not)."""
    s = report.steps_summary(counted, field, what)
    if s is None:
        return None
    elsewhere = [r["success"] for r in counted if r.get(field) == 0]
    rate = lambda x: "-" if x is None else f"{100 * x:.1f}%"
    return (f"{label}: {s[f'attempts_{what}']} of {s['attempts_measured']} attempts "
            f"({s[f'steps_{what}']} steps); success {rate(s[f'success_rate_{what}'])} there, "
            f"{rate(float(np.mean(elsewhere)) if elsewhere else None)} elsewhere")


def solver_limit_line(counted):
    """The attempts whose physics hit the solver's iteration limit (MJX-Warp trials only)."""
    return _steps_line(counted, "solver_limit_steps", "at_limit", "solver at its iteration limit")


def overflow_line(counted):
    """The attempts whose physics dropped contacts or constraint rows past MJX-Warp's caps."""
    return _steps_line(counted, "overflow_steps", "overflowed", "contacts or constraint rows dropped")


def obstacle_table(rows, exp, setting=0):
    """Markdown lines: per obstacle object, pads-on-it counts per method (every method of the
    experiment, 0 where its pads never met that object) and the ratio to pca; one plain
    line where no attempt's pads met an object."""
    counted = [r for r in rows if r["counted"] and r["experiment"] == exp and r["setting"] == setting]
    methods = sorted({r["method"] for r in counted})
    blocked = [r for r in counted if r.get("pads_free") is False]
    if not blocked:
        return [f"no counted attempt's pads were on an object before the descent ({len(counted)} attempts)"]
    hits = collections.Counter((r["method"], r.get("pads_hit")) for r in blocked)
    names = sorted({o for _, o in hits if o in objects.OBJECTS}, key=lambda o: (objects.OBJECTS[o].height_m, o))  # by height, ties by name
    others = [m for m in methods if m != "pca"]
    lines = [f"| obstacle (height mm) | {' | '.join(methods)} | {' | '.join(m + '/pca' for m in others)} |",
             "|---|" + "---|" * (len(methods) + len(others))]
    for o in names:
        h = 1000 * objects.OBJECTS[o].height_m
        mark = " *" if h < GENERATOR_MIN_OBSTACLE_MM else ""
        ratios = [f"{hits[m, o] / hits['pca', o]:.2f}" if hits["pca", o] else "-" for m in others]
        lines.append(f"| {o} ({h:.0f}){mark} | {' | '.join(str(hits[m, o]) for m in methods)} | {' | '.join(ratios)} |")
    return lines


def main():
    p = argparse.ArgumentParser()
    p.add_argument("trials", help="an evaluation's trials.jsonl (or .jsonl.gz), or its workdir")
    p.add_argument("--objects", nargs="*", default=["clamp", "yellow_duckie", "spoon", "banana", "dumbbell"])
    a = p.parse_args()
    if os.path.isdir(a.trials):
        rows = report.read_trials(a.trials)
        if rows is None:
            p.error(f"{a.trials} holds no trials.jsonl or trials.jsonl.gz")
    else:
        rows = report.read_trials_file(a.trials)
    groups = collections.defaultdict(list)
    for r in rows:
        groups[(r["setting"], r["experiment"], r["method"])].append(r)
    for (setting, exp, method), rs in sorted(groups.items()):
        counted = [r for r in rs if r["counted"]]
        n = len(counted)
        print(f"\n== setting {setting} {exp} {method}: {n} counted, success {100 * np.mean([r['success'] for r in counted]):.1f}%")
        print("   reasons %:", pct(collections.Counter(r["reason"] for r in counted), n))
        blocked = [r for r in counted if r["reason"] == "blocked"]
        print("   blocked by (% of blocked):", pct(collections.Counter(r.get("blocked_by", "?") for r in blocked), len(blocked)))
        for line in (solver_limit_line(counted), overflow_line(counted)):
            if line:
                print("  ", line)
        errors = [r for r in rs if not r["counted"]]
        if errors:
            print(f"   physics errors: {len(errors)};", dict(collections.Counter(r["object"] for r in errors)))
        unreachable = [r for r in counted if r["reason"] == "unreachable" and "tcp_xyz" in r]
        if unreachable:
            xyz = np.array([r["tcp_xyz"] for r in unreachable])
            print(f"   unreachable at x {xyz[:, 0].min():.3f}..{xyz[:, 0].max():.3f}, y {xyz[:, 1].min():.3f}..{xyz[:, 1].max():.3f}, "
                  f"z {xyz[:, 2].min():.3f}..{xyz[:, 2].max():.3f} (median z {np.median(xyz[:, 2]):.3f})")
        checked = [r for r in counted if r.get("pads_free") is not None]
        if checked:
            fails = [r for r in checked if not r["success"]]
            occupied = [r for r in fails if r["pads_free"] is False]
            pads_free_blocked = [r for r in checked if r["reason"] == "blocked" and r["pads_free"]]
            palm = [r for r in pads_free_blocked if r.get("palm_free") is False]
            hit = collections.Counter(r.get("pads_hit") or "?" for r in occupied)
            heights = {o: 1000 * objects.OBJECTS[o].height_m for o in hit if o in objects.OBJECTS}
            print(f"   pads free before the descent: {100 * np.mean([r['pads_free'] for r in checked]):.1f}% of {len(checked)}; "
                  f"failures with a pad on something: {len(occupied)} of {len(fails)} "
                  f"({100 * len(occupied) / max(len(fails), 1):.0f}%); blocked with pads free: {len(pads_free_blocked)}, "
                  f"{len(palm)} of them with the palm on something")
            print("   a pad overlapped (count, object height mm):",
                  ", ".join(f"{o} {c}" + (f" ({heights[o]:.0f})" if o in heights else "") for o, c in hit.most_common()))
        for obj in a.objects:
            ro = [r for r in counted if r["object"] == obj]
            if not ro:
                continue
            by_branch = collections.defaultdict(list)
            for r in ro:
                by_branch[r["grasp"]["branch"]].append(r["success"])
            branches = ", ".join(f"branch {b}: {100 * np.mean(v):.0f}% of {len(v)}" for b, v in sorted(by_branch.items()))
            z = np.mean([r["tcp_xyz"][2] for r in ro]) if "tcp_xyz" in ro[0] else float("nan")
            widths = np.mean([r["grasp"]["width"] for r in ro])
            print(f"   {obj}: {100 * np.mean([r['success'] for r in ro]):.0f}% of {len(ro)}; {branches}; mean width {1000 * widths:.0f} mm, "
                  f"mean tcp z {1000 * z:.0f} mm; reasons: {pct(collections.Counter(r['reason'] for r in ro), len(ro))}")
    if any(r.get("pads_free") is not None for r in rows) and any(r["method"] == "pca" for r in rows):
        for setting, exp in sorted({(r["setting"], r["experiment"]) for r in rows}):
            print(f"\n== setting {setting} {exp}: pads on an object before the descent (* lower than the generator's "
                  f"{GENERATOR_MIN_OBSTACLE_MM:.0f} mm obstacles)")
            print("\n".join(obstacle_table(rows, exp, setting)))


if __name__ == "__main__":
    main()
