"""Evaluation statistics and reports: Wilson intervals, ``summary.json``, ``summary.md``
(the paper's Table 3 layout) and the success-rate plot. Pure NumPy/matplotlib, no JAX."""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

# The paper's Table 3 totals (real UR5, 100 trials per experiment and method; DESIGN section 10).
PAPER_TOTALS = {"exp1": {"idt": 95, "maf": 87, "pca": 69}, "exp2": {"idt": 96, "maf": 72, "pca": 51}}
# Per-object figures are given in the paper only as ranges for the large-r_f objects.
PAPER_LARGE_RF_RANGES = {"idt": "90-100", "maf": "40-60", "pca": "10-30"}
LARGE_RF_OBJECTS = ("spoon", "banana", "dumbbell", "clamp")


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a binomial rate; (0, 1) when there are no trials."""
    if trials <= 0:
        return 0.0, 1.0
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def _rate(successes, trials):
    lo, hi = wilson_interval(successes, trials)
    return {
        "trials": int(trials),
        "successes": int(successes),
        "success_rate": successes / trials if trials else 0.0,
        "ci95": [lo, hi],
    }


def summarize(rows: list[dict], protocol: str, object_names) -> dict:
    """Trial rows (see ``evaluation.trial_rows``) -> ``{"experiments": {exp: {method: {...}}}}``.

    Counts only attempts of scenes whose placement succeeded. ``clear`` adds
    ``percent_cleared`` (objects removed / objects placed, over all scenes) and ``scenes``.
    """
    out: dict = {"protocol": protocol, "experiments": OrderedDict()}
    groups: dict = OrderedDict()
    for r in rows:
        groups.setdefault(r["experiment"], OrderedDict()).setdefault(r["method"], []).append(r)
    for exp, by_method in groups.items():
        out["experiments"][exp] = OrderedDict()
        for method, rs in by_method.items():
            good = [r for r in rs if r["placement_ok"] and r["counted"]]
            entry = _rate(sum(r["success"] for r in good), len(good))
            per_object = OrderedDict()
            for name in object_names:
                of = [r for r in good if r["object"] == name]
                if of:
                    per_object[name] = _rate(sum(r["success"] for r in of), len(of))
            entry["per_object"] = per_object
            reasons: dict = {}
            for r in good:
                reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
            entry["reasons"] = dict(sorted(reasons.items()))
            blocked_by: dict = {}
            for r in good:
                if r["reason"] == "blocked":
                    blocked_by[r["blocked_by"]] = blocked_by.get(r["blocked_by"], 0) + 1
            entry["blocked_by"] = dict(sorted(blocked_by.items()))
            entry["physics_errors"] = sum(r["reason"] == "physics_error" for r in rs if r["placement_ok"])
            entry["not_visible"] = sum(r["reason"] == "not_visible" for r in rs if r["placement_ok"])
            scenes = {r["scene"]: r for r in rs}
            entry["scenes"] = len(scenes)
            entry["scenes_placement_failed"] = sum(not r["placement_ok"] for r in scenes.values())
            if protocol == "clear":
                ok_scenes = [r for r in scenes.values() if r["placement_ok"]]
                placed = sum(r["scene_objects"] for r in ok_scenes)
                removed = sum(r["scene_removed"] for r in ok_scenes)
                entry["percent_cleared"] = 100.0 * removed / placed if placed else 0.0
            out["experiments"][exp][method] = entry
    return out


def _cell(e):
    if not e or e["trials"] == 0:
        return "-"
    lo, hi = e["ci95"]
    return f"{100 * e['success_rate']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] ({e['trials']})"


def markdown(summary: dict, title: str = "") -> str:
    """Table 3 layout: one table per experiment, objects x methods, success % with the 95%
    Wilson interval and the trial count, the totals row, and the paper's totals beside."""
    lines = [f"# {title or 'Evaluation'} (protocol `{summary['protocol']}`)", ""]
    for exp, by_method in summary["experiments"].items():
        methods = list(by_method)
        lines += [f"## {exp}", "", "| object | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
        objects = []
        for e in by_method.values():
            objects += [o for o in e["per_object"] if o not in objects]
        for o in objects:
            lines.append(f"| {o} | " + " | ".join(_cell(by_method[m]["per_object"].get(o)) for m in methods) + " |")
        lines.append("| **total** | " + " | ".join(f"**{_cell(by_method[m])}**" for m in methods) + " |")
        if summary["protocol"] == "clear":
            lines.append("| percent cleared | " + " | ".join(f"{by_method[m]['percent_cleared']:.1f}" for m in methods) + " |")
        paper = PAPER_TOTALS.get(exp)
        if paper and summary["protocol"] == "paper":
            lines.append("| paper (real UR5, 100 trials) | " + " | ".join(str(paper.get(m, "-")) for m in methods) + " |")
        lines.append("")
    if summary["protocol"] == "paper":
        lines += [
            "Success % [95% Wilson interval] (trials). The paper gives per-object figures only as",
            "ranges for " + ", ".join(LARGE_RF_OBJECTS) + ": "
            + ", ".join(f"{m} {r}%" for m, r in PAPER_LARGE_RF_RANGES.items()) + ".",
            "",
        ]
    return "\n".join(lines)


def success_plot(summary: dict, path: str):
    """Bars of the total success rate per experiment and method, with Wilson intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    exps = list(summary["experiments"])
    methods = []
    for e in exps:
        methods += [m for m in summary["experiments"][e] if m not in methods]
    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(exps) * len(methods) / 3, 3.2))
    w = 0.8 / max(len(methods), 1)
    for j, m in enumerate(methods):
        xs, ys, err = [], [], [[], []]
        for i, e in enumerate(exps):
            s = summary["experiments"][e].get(m)
            if s is None:
                continue
            xs.append(i + (j - (len(methods) - 1) / 2) * w)
            ys.append(100 * s["success_rate"])
            err[0].append(100 * (s["success_rate"] - s["ci95"][0]))
            err[1].append(100 * (s["ci95"][1] - s["success_rate"]))
        ax.bar(xs, ys, w, yerr=np.asarray(err), capsize=3, label=m)
    ax.set_xticks(range(len(exps)), exps)
    ax.set_ylim(0, 100)
    ax.set_ylabel("grasp success %")
    ax.set_title(f"protocol {summary['protocol']} (95% Wilson intervals)")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def sweep_markdown(summaries: list[dict]) -> str:
    """One row per sweep setting: the total success per experiment and method."""
    cols = []
    for s in summaries:
        for exp, by_method in s["experiments"].items():
            cols += [(exp, m) for m in by_method if (exp, m) not in cols]
    lines = [
        "## Sweep",
        "",
        "| setting | " + " | ".join(f"{e} {m}" for e, m in cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for s in summaries:
        setting = ", ".join(f"{k}={v}" for k, v in s["setting"].items()) or "default"
        cells = []
        for e, m in cols:
            entry = s["experiments"].get(e, {}).get(m)
            cells.append(_cell(entry) if entry else "-")
        lines.append(f"| {setting} | " + " | ".join(cells) + " |")
    lines.append("")
    return "\n".join(lines)
