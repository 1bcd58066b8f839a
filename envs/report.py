"""Evaluation statistics and reports: Wilson intervals, scene-clustered and paired bootstrap
intervals, ``summary.json``, ``summary.md`` (the paper's Table 3 layout, the paper's figures
beside every row) and the success-rate plot. NumPy, SciPy and matplotlib, no JAX.

Why two kinds of interval: the Wilson interval treats every attempt as an independent
Bernoulli trial, but the attempts of one scene share its clutter (a hard scene fails several
of them), so ``ci95_scenes`` resamples whole scenes (a cluster bootstrap). Methods are run on
the same scenes, so their difference is resampled scene-wise too (``paired``): the scene's
difficulty cancels, and the interval of a difference is narrower than the two intervals
suggest.
"""

from __future__ import annotations

import gzip
import json
import math
import os
from collections import Counter, OrderedDict

import numpy as np

# The paper's Table 3 (real UR5): per object 10 trials per method, success %, IDT / MAF / PCA.
PAPER_TABLE3 = {
    "brown_brick": {"idt": 100, "maf": 90, "pca": 70},
    "sprite_can": {"idt": 90, "maf": 80, "pca": 60},
    "apple": {"idt": 100, "maf": 100, "pca": 60},
    "baseball": {"idt": 100, "maf": 100, "pca": 70},
    "plum": {"idt": 100, "maf": 100, "pca": 80},
    "red_block": {"idt": 90, "maf": 70, "pca": 70},
    "board_eraser": {"idt": 100, "maf": 90, "pca": 70},
    "tomato_soup_can": {"idt": 90, "maf": 70, "pca": 70},
    "green_box": {"idt": 90, "maf": 90, "pca": 80},
    "yellow_duckie": {"idt": 90, "maf": 80, "pca": 60},
    "spoon": {"idt": 90, "maf": 60, "pca": 30},
    "banana": {"idt": 90, "maf": 40, "pca": 10},
    "dumbbell": {"idt": 100, "maf": 40, "pca": 30},
    "clamp": {"idt": 100, "maf": 50, "pca": 30},
}
PAPER_TRIALS_PER_OBJECT = 10
# The paper's totals (100 trials per experiment and method; DESIGN section 10).
PAPER_TOTALS = {"exp1": {"idt": 95, "maf": 87, "pca": 69}, "exp2": {"idt": 96, "maf": 72, "pca": 51}}
BOOTSTRAP_RESAMPLES = 2000


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a binomial rate; (0, 1) when there are no trials. The
    interval always holds the rate: at 0 successes its lower end is exactly 0 and at all
    successes its upper end exactly 1 (in floats the formula lands a rounding error away,
    e.g. 0.9999999999999999 for 10 of 10, which put the rate outside its own interval)."""
    if trials <= 0:
        return 0.0, 1.0
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    lo = 0.0 if successes <= 0 else min(p, max(0.0, centre - half))
    hi = 1.0 if successes >= trials else max(p, min(1.0, centre + half))
    return lo, hi


def _rate(successes, trials):
    lo, hi = wilson_interval(successes, trials)
    return {
        "trials": int(trials),
        "successes": int(successes),
        "success_rate": successes / trials if trials else 0.0,
        "ci95": [lo, hi],
    }


def _ratio_of_sums(*arrays, axis=-1):
    """sum(successes) / sum(trials) of (successes, trials) arrays; for a paired difference
    (s_a, t_a, s_b, t_b) the first rate minus the second. Vectorised along ``axis``."""
    rates = [np.sum(s, axis=axis) / np.maximum(np.sum(t, axis=axis), 1) for s, t in zip(arrays[::2], arrays[1::2])]
    return rates[0] if len(rates) == 1 else rates[0] - rates[1]


def scene_bootstrap_interval(per_scene, resamples=BOOTSTRAP_RESAMPLES, seed=0):
    """95% percentile interval of a success rate (or of a paired difference of two), resampling
    whole scenes with replacement.

    per_scene: a list of equal-length (n_scenes,) arrays: (successes, trials) for one rate,
    or (successes_a, trials_a, successes_b, trials_b) for the difference of rate a and rate b
    on the same scenes. Returns [lo, hi]; a single scene gives its own value twice (nothing
    to resample). Percentile, not BCa: BCa is undefined when every resample agrees (a method
    at 100% in every scene), which happens here."""
    arrays = [np.asarray(a, np.float64) for a in per_scene]
    value = float(_ratio_of_sums(*arrays))
    if arrays[0].size < 2:
        return [value, value]
    from scipy import stats

    res = stats.bootstrap(
        arrays, _ratio_of_sums, paired=True, vectorized=True, n_resamples=resamples,
        method="percentile", confidence_level=0.95, rng=np.random.default_rng(seed),
    )
    lo, hi = res.confidence_interval
    return [float(lo), float(hi)]


def _per_scene(rows, scenes):
    """(successes, trials) per scene of ``scenes`` (in that order) of counted rows."""
    index = {s: i for i, s in enumerate(scenes)}
    succ, trials = np.zeros(len(scenes)), np.zeros(len(scenes))
    for r in rows:
        i = index.get(r["scene"])
        if i is not None:
            succ[i] += bool(r["success"])
            trials[i] += 1
    return succ, trials


def _counted(rows):
    return [r for r in rows if r["placement_ok"] and r["counted"]]


def _pads_free(rows):
    """The ground-truth pad check of the counted attempts that ran it: rate and counts."""
    checked = [r for r in rows if r.get("pads_free") is not None]
    free = sum(bool(r["pads_free"]) for r in checked)
    return {"pads_free_rate": free / len(checked) if checked else None, "pads_checked": len(checked), "pads_free": free}


def steps_summary(rows, field: str, what: str):
    """Attempts whose rows count physics steps of a kind in ``field`` (None: not measured),
    or None where no row measured it: ``attempts_measured``, ``attempts_<what>`` (those with
    a step of the kind), ``steps_<what>`` and ``success_rate_<what>`` (None without such
    attempts)."""
    measured = [r for r in rows if r.get(field) is not None]
    if not measured:
        return None
    hit = [r for r in measured if r[field] > 0]
    return {
        "attempts_measured": len(measured),
        f"attempts_{what}": len(hit),
        f"steps_{what}": sum(r[field] for r in measured),
        f"success_rate_{what}": sum(r["success"] for r in hit) / len(hit) if hit else None,
    }


def solver_limit_summary(rows):
    """Attempts whose physics hit the solver's iteration limit, or None where no row carries
    the count (it comes from MJX-Warp only): ``attempts_measured``, ``attempts_at_limit``,
    ``steps_at_limit``, ``success_rate_at_limit`` (None without such attempts)."""
    return steps_summary(rows, "solver_limit_steps", "at_limit")


def overflow_summary(rows):
    """Attempts whose physics dropped contacts or constraint rows past MJX-Warp's caps, or
    None where no row carries the count (MJX-Warp only): ``attempts_measured``,
    ``attempts_overflowed``, ``steps_overflowed``, ``success_rate_overflowed``."""
    return steps_summary(rows, "overflow_steps", "overflowed")


def summarize(rows: list[dict], protocol: str, object_names) -> dict:
    """Trial rows (see ``evaluation.trial_rows``) -> ``{"experiments": {exp: {method: {...}}},
    "paired": {exp: {"a-b": {...}}}}``.

    Counts only attempts of scenes whose placement succeeded. Per method: ``success_rate``
    with its Wilson ``ci95`` (attempts as independent trials) and ``ci95_scenes`` (scene-
    clustered bootstrap), ``macro_success_rate`` (mean of the per-object rates, as the paper's
    totals are), per object the same, failure ``reasons``, ``blocked_by``, and where the rows
    carry the ground-truth pad check, ``pads_free_rate`` and ``blocked`` split by it; where
    they carry the solver's iteration count (MJX-Warp), ``solver_limit``: how many attempts
    had a physics step end at the iteration limit, and those attempts' success rate, and
    ``overflow``: the same for steps that dropped contacts or constraint rows past Warp's caps.
    ``paired[exp]["a-b"]`` (the first method against each other one) is the difference of
    the success rates on the scenes both ran, with a paired scene bootstrap ``ci95``. A
    method without counted attempts has ``macro_success_rate`` and ``ci95_scenes`` None, and
    a pair without a shared scene ``difference`` and ``ci95`` None (no figure, not 0).
    ``clear`` adds ``percent_cleared`` (objects removed / objects placed) and
    ``attempts_per_cleared`` (counted attempts / objects removed), each with a scene
    bootstrap interval (:func:`_clearing`).
    """
    out: dict = {"protocol": protocol, "experiments": OrderedDict(), "paired": OrderedDict()}
    groups: dict = OrderedDict()
    for r in rows:
        groups.setdefault(r["experiment"], OrderedDict()).setdefault(r["method"], []).append(r)
    for exp, by_method in groups.items():
        out["experiments"][exp] = OrderedDict()
        for method, rs in by_method.items():
            good = _counted(rs)
            entry = _rate(sum(r["success"] for r in good), len(good))
            scenes = sorted({r["scene"] for r in good})
            # No counted attempt: no rate to put an interval or a mean around (None, shown "-").
            entry["ci95_scenes"] = scene_bootstrap_interval(_per_scene(good, scenes)) if good else None
            per_object = OrderedDict()
            for name in object_names:
                of = [r for r in good if r["object"] == name]
                if of:
                    per_object[name] = _rate(sum(r["success"] for r in of), len(of))
                    per_object[name].update(_pads_free(of))
            entry["per_object"] = per_object
            entry["macro_success_rate"] = (
                float(np.mean([e["success_rate"] for e in per_object.values()])) if per_object else None
            )
            entry["reasons"] = dict(sorted(Counter(r["reason"] for r in good).items()))
            blocked = [r for r in good if r["reason"] == "blocked"]
            entry["blocked_by"] = dict(sorted(Counter(r["blocked_by"] for r in blocked).items()))
            entry.update(_pads_free(good))
            solver_limit = solver_limit_summary(good)
            if solver_limit:
                entry["solver_limit"] = solver_limit
            overflow = overflow_summary(good)
            if overflow:
                entry["overflow"] = overflow
            if entry["pads_checked"]:
                # Was the obstacle under a pad before the descent (planner or perception), under
                # the palm above free pads (a neighbour taller than the fingers reach: no pad
                # tile sees it), or did it arrive during the descent (pushed, physics)? Rows
                # without the palm check (runs before it) count their palm cases as arrived.
                entry["blocked_pads_free"] = {
                    "obstacle_there": sum(r.get("pads_free") is False for r in blocked),
                    "palm_obstacle_there": sum(r.get("pads_free") is True and r.get("palm_free") is False for r in blocked),
                    "obstacle_arrived": sum(r.get("pads_free") is True and r.get("palm_free") is not False for r in blocked),
                }
                entry["failures_pads_not_free"] = sum((not r["success"]) and r.get("pads_free") is False for r in good)
                hit = Counter(r.get("pads_hit") or "?" for r in good if r.get("pads_free") is False)
                entry["pads_hit"] = dict(hit.most_common())
            entry["physics_errors"] = sum(r["reason"] == "physics_error" for r in rs if r["placement_ok"])
            entry["not_visible"] = sum(r["reason"] == "not_visible" for r in rs if r["placement_ok"])
            all_scenes = {r["scene"]: r for r in rs}
            entry["scenes"] = len(all_scenes)
            entry["scenes_placement_failed"] = sum(not r["placement_ok"] for r in all_scenes.values())
            if protocol == "clear":
                entry.update(_clearing(all_scenes, good))
            out["experiments"][exp][method] = entry
        out["paired"][exp] = paired_differences(by_method)
    return out


def _clearing(all_scenes: dict, good) -> dict:
    """Clutter removal over the scenes placed: ``percent_cleared`` (objects removed /
    objects placed) and ``attempts_per_cleared`` (counted attempts / objects removed, None
    if none was), each with a scene bootstrap ``*_ci95``."""
    ok = sorted(s for s, r in all_scenes.items() if r["placement_ok"])
    placed = np.asarray([all_scenes[s]["scene_objects"] for s in ok], np.float64)
    removed = np.asarray([all_scenes[s]["scene_removed"] for s in ok], np.float64)
    attempts = _per_scene(good, ok)[1]
    out = {"percent_cleared": 100.0 * removed.sum() / placed.sum() if placed.sum() else 0.0}
    out["percent_cleared_ci95"] = [100.0 * x for x in scene_bootstrap_interval((removed, placed))] if ok else [0.0, 0.0]
    cleared = removed.sum() > 0
    out["attempts_per_cleared"] = float(attempts.sum() / removed.sum()) if cleared else None
    out["attempts_per_cleared_ci95"] = scene_bootstrap_interval((attempts, removed)) if cleared else None
    return out


def read_trials_file(path: str) -> list[dict]:
    """The trial rows of one ``trials.jsonl`` file, gzipped where its name ends in ``.gz``."""
    with (gzip.open if path.endswith(".gz") else open)(path, "rt") as f:
        return [json.loads(line) for line in f]


def read_trials(workdir: str) -> list[dict] | None:
    """An evaluation workdir's trial rows: ``trials.jsonl``, or ``trials.jsonl.gz`` (as
    ``bench/results`` keeps them); None where the run kept neither."""
    for name in ("trials.jsonl", "trials.jsonl.gz"):
        path = os.path.join(workdir, name)
        if os.path.exists(path):
            return read_trials_file(path)
    return None


AGREEMENT_FIELDS = ("object", "slot", "reason", "blocked_by", "pads_free")


def trial_agreement(rows: list[dict], reference: list[dict], fields=AGREEMENT_FIELDS) -> dict:
    """How two runs of the same scenes agree attempt by attempt (a CPU run against a GPU run,
    MJX-JAX against MJX-Warp, one device against four). Attempts are paired by (setting,
    experiment, method, scene, attempt) within the scenes both runs hold; a pair agrees
    when every one of ``fields`` is equal. Contact physics is chaotic, so once a scene's
    attempts part (an object pushed 1 mm further), its later attempts need not agree: the
    first attempts say whether the two runs simulate the same worlds.

    -> dict: ``pairs`` / ``agree`` (all attempts), ``first_pairs`` / ``first_agree``
    (attempt 0), ``unpaired`` (attempts of a shared scene only one run made: an object
    knocked off the table in one of them) and ``diverged``: ``(setting, experiment, method,
    scene, first attempt that differs)`` sorted."""
    scene_of = lambda r: (r.get("setting", 0), r["experiment"], r["method"], r["scene"])
    mine = {scene_of(r) + (r["attempt"],): r for r in rows}
    theirs = {scene_of(r) + (r["attempt"],): r for r in reference}
    shared = {k[:4] for k in mine} & {k[:4] for k in theirs}
    out = dict(pairs=0, agree=0, first_pairs=0, first_agree=0, unpaired=0)
    first_difference = {}
    for k in sorted(set(mine) | set(theirs)):
        if k[:4] not in shared:
            continue
        if k not in mine or k not in theirs:
            out["unpaired"] += 1
            first_difference.setdefault(k[:4], k[4])
            continue
        same = all(mine[k].get(f) == theirs[k].get(f) for f in fields)
        out["pairs"] += 1
        out["agree"] += same
        if k[4] == 0:
            out["first_pairs"] += 1
            out["first_agree"] += same
        if not same:
            first_difference.setdefault(k[:4], k[4])
    out["diverged"] = sorted(scene + (attempt,) for scene, attempt in first_difference.items())
    return out


def paired_differences(by_method: dict) -> dict:
    """``{"a-b": {"difference", "ci95", "scenes"}}`` for the first method ``a`` against each
    other method ``b``: success rate of a minus that of b over the scenes both attempted
    (placement ok, at least one counted attempt each), with a paired scene bootstrap."""
    methods = list(by_method)
    out = OrderedDict()
    for b in methods[1:]:
        a = methods[0]
        good_a, good_b = _counted(by_method[a]), _counted(by_method[b])
        scenes = sorted({r["scene"] for r in good_a} & {r["scene"] for r in good_b})
        arrays = _per_scene(good_a, scenes) + _per_scene(good_b, scenes)
        # No scene both attempted: nothing to compare (None, shown "-"), not a difference of 0.
        out[f"{a}-{b}"] = {
            "difference": float(_ratio_of_sums(*arrays)) if scenes else None,
            "ci95": scene_bootstrap_interval(arrays) if scenes else None,
            "scenes": len(scenes),
        }
    return out


def _cell(e):
    if not e or e["trials"] == 0:
        return "-"
    lo, hi = e["ci95"]
    return f"{100 * e['success_rate']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] ({e['trials']})"


def _paper_cell(values: dict, methods) -> str:
    return " / ".join(str(values[m]) if m in values else "-" for m in methods)


def markdown(summary: dict, title: str = "") -> str:
    """Table 3 layout: one table per experiment, objects x methods, success % with the 95%
    Wilson interval and the trial count, the paper's figures for the same object (methods in
    the table's order) in the last column, the totals (micro: all attempts; macro: the mean
    of the per-object rates, as the paper's totals are; the scene-clustered interval), and
    the paired differences."""
    lines = [f"# {title or 'Evaluation'} (protocol `{summary['protocol']}`)", ""]
    paper_protocol = summary["protocol"] == "paper"
    for exp, by_method in summary["experiments"].items():
        methods = list(by_method)
        paper_col = paper_protocol and any(m in PAPER_TOTALS["exp1"] for m in methods)
        head = "| object | " + " | ".join(methods) + " |"
        if paper_col:
            head += f" paper ({' / '.join(methods)}) |"
        lines += [f"## {exp}", "", head, "|---|" + "---|" * (len(methods) + paper_col)]
        objects = []
        for e in by_method.values():
            objects += [o for o in e["per_object"] if o not in objects]
        for o in objects:
            row = f"| {o} | " + " | ".join(_cell(by_method[m]["per_object"].get(o)) for m in methods) + " |"
            if paper_col:
                row += f" {_paper_cell(PAPER_TABLE3[o], methods) if o in PAPER_TABLE3 else '-'} |"
            lines.append(row)
        total = "| **total** | " + " | ".join(f"**{_cell(by_method[m])}**" for m in methods) + " |"
        macro = "| macro (mean of objects) | " + " | ".join(
            "-" if by_method[m]["macro_success_rate"] is None else f"{100 * by_method[m]['macro_success_rate']:.1f}"
            for m in methods
        ) + " |"
        scenes = "| scene-clustered 95% | " + " | ".join(
            "-" if by_method[m]["ci95_scenes"] is None else "[{:.1f}, {:.1f}]".format(*(100 * x for x in by_method[m]["ci95_scenes"]))
            for m in methods
        ) + " |"
        paper = PAPER_TOTALS.get(exp)
        if paper_col:
            total += f" **{_paper_cell(paper, methods)}** |" if paper else " - |"
            macro += " |"
            scenes += " |"
        lines += [total, macro, scenes]
        if any(by_method[m].get("pads_free_rate") is not None for m in methods):
            lines.append("| pads free before descent % | " + " | ".join(
                f"{100 * by_method[m]['pads_free_rate']:.1f}" if by_method[m].get("pads_free_rate") is not None else "-"
                for m in methods
            ) + " |" + (" |" if paper_col else ""))
        if summary["protocol"] == "clear":
            def cleared(e):
                lo, hi = e.get("percent_cleared_ci95", (e["percent_cleared"],) * 2)
                return f"{e['percent_cleared']:.1f} [{lo:.1f}, {hi:.1f}]"

            def per_cleared(e):
                if e.get("attempts_per_cleared") is None:
                    return "-"
                lo, hi = e["attempts_per_cleared_ci95"]
                return f"{e['attempts_per_cleared']:.2f} [{lo:.2f}, {hi:.2f}]"

            lines.append("| percent cleared [95%] | " + " | ".join(cleared(by_method[m]) for m in methods) + " |")
            lines.append("| attempts per cleared object [95%] | " + " | ".join(per_cleared(by_method[m]) for m in methods) + " |")
        lines.append("")
        pairs = summary.get("paired", {}).get(exp, {})
        if pairs:
            lines += ["| paired difference | points | 95% (paired scene bootstrap) | scenes |", "|---|---|---|---|"]
            for name, p in pairs.items():
                if p["difference"] is None:
                    lines.append(f"| {name} | - | - | 0 |")
                    continue
                lo, hi = p["ci95"]
                lines.append(f"| {name} | {100 * p['difference']:+.1f} | [{100 * lo:+.1f}, {100 * hi:+.1f}] | {p['scenes']} |")
            lines.append("")
    if paper_protocol:
        lines += [
            "Success % [95% Wilson interval] (trials). Paper: Table 3 of Kim, Jo, Song (2021), a real UR5,",
            f"{PAPER_TRIALS_PER_OBJECT} trials per object and method (totals: 100 per experiment and method).",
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


def _flat(setting: dict, prefix: str = "") -> dict:
    """{"schedule": {"stop": "none"}} -> {"schedule.stop": "none"}."""
    out = {}
    for k, v in setting.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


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
        setting = ", ".join(f"{k}={v}" for k, v in _flat(s["setting"]).items()) or "default"
        cells = []
        for e, m in cols:
            entry = s["experiments"].get(e, {}).get(m)
            cells.append(_cell(entry) if entry else "-")
        lines.append(f"| {setting} | " + " | ".join(cells) + " |")
    lines.append("")
    return "\n".join(lines)


ATLAS_GATE = 0.90
ATLAS_GATE_METHODS = ("idt", "pca")


def atlas_markdown(summary: dict, gate: float = ATLAS_GATE, gate_methods=ATLAS_GATE_METHODS) -> str:
    """The single-object atlas (``scripts/object_atlas.py``): one row per experiment (each a
    single object), success % [Wilson 95%] (trials) per method, the failure reasons, and
    whether the gate holds: every object at least ``gate`` for each of ``gate_methods``."""
    exps = summary["experiments"]
    methods = []
    for by_method in exps.values():
        methods += [m for m in by_method if m not in methods]
    lines = [
        f"# Single-object atlas (gate: every object >= {100 * gate:.0f}% for {', '.join(gate_methods)})",
        "",
        "| object | " + " | ".join(methods) + " | failures (" + " / ".join(methods) + ") | gate |",
        "|---|" + "---|" * (len(methods) + 2),
    ]
    failing = []
    for exp, by_method in exps.items():
        cells = [_cell(by_method.get(m)) for m in methods]
        fails = []
        for m in methods:
            e = by_method.get(m)
            bad = {k: v for k, v in (e["reasons"] if e else {}).items() if k != "ok"}
            fails.append(", ".join(f"{k} {v}" for k, v in bad.items()) or "-")
        ok = all(by_method.get(m) and by_method[m]["trials"] and by_method[m]["success_rate"] >= gate for m in gate_methods if m in by_method)
        if not ok:
            failing.append(exp)
        lines.append(f"| {exp} | " + " | ".join(cells) + " | " + " / ".join(fails) + f" | {'pass' if ok else 'FAIL'} |")
    lines += ["", f"Gate: {'PASS' if not failing else 'FAIL (' + ', '.join(failing) + ')'}.", ""]
    return "\n".join(lines)
