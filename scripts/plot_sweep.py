"""Success vs a swept setting, one line per method, one panel per experiment, with the
scene-clustered 95% intervals (docs/density.png, docs/sensing.png).

    python scripts/plot_sweep.py workdirs/eval_density_0_1_2 workdirs/eval_density_3_4 \\
        --key gap_m --label "gap to the neighbour, mm (middle of the drawn range)" --out docs/density.png

Each argument is a sweep's workdir (``summary.json``); their settings that set ``--key`` (a
dotted setting field, e.g. ``segmentation_model.grow_px``) are pooled and sorted by its value
(a run of several sensing axes holds other settings too: those are left out, and said so). A
value that is a (min, max) range is plotted at its middle; lengths named ``*_m`` in metres are
plotted in mm (a density preset's name as its range). ``--key`` repeated draws a row of
panels per key (a run of several axes: docs/sensing.png). Prints the tables it plots
(Markdown) as well.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from envs import clutter, report  # noqa: E402


def points(paths, key):
    """-> sorted [(x, label, summary of that setting)] over every setting of the runs."""
    out = []
    for path in paths:
        with open(os.path.join(path, "summary.json")) as f:
            summary = json.load(f)
        if summary.get("complete") is False:  # a sweep stopped midway: its later settings are missing
            print(f"{path}: incomplete sweep, {len(summary.get('settings', []))} settings written", file=sys.stderr)
        settings = summary.get("settings", [summary])
        # A run of several axes (configs/eval_sensing.py:noise,grow) plots one axis at a time:
        # its levels are the settings that set the key.
        flats = [(s, report._flat(s.get("setting", {}))) for s in settings]
        held = [(s, flat[key]) for s, flat in flats if key in flat]
        if not held:  # another run of the list may hold the key (one run per pair of axes)
            print(f"{path}: no setting sets {key!r}: left out", file=sys.stderr)
            continue
        if len(held) < len(settings):
            print(f"{path}: {len(settings) - len(held)} of {len(settings)} settings do not set {key!r}: left out", file=sys.stderr)
        for setting, value in held:
            if key == "gap_m" and isinstance(value, str):  # a density preset's name
                value = clutter.gap_range(value)
            x = sum(value) / len(value) if isinstance(value, (list, tuple)) else float(value)
            scale = 1000.0 if key.endswith("_m") else 1.0
            label = "-".join(f"{v * scale:g}" for v in value) if isinstance(value, (list, tuple)) else f"{value * scale:g}"
            out.append((x * scale, label, setting))
    if not out:
        raise SystemExit(f"{', '.join(paths)}: no setting sets {key!r}")
    return sorted(out, key=lambda p: p[0])


def table(pts, key):
    cols = []
    for _, _, s in pts:
        cols += [(e, m) for e, by in s["experiments"].items() for m in by if (e, m) not in cols]
    lines = [f"| {key} | " + " | ".join(f"{e} {m}" for e, m in cols) + " |", "|---|" + "---|" * len(cols)]
    for _, label, s in pts:
        cells = [report._cell(s["experiments"][e][m]) if m in s["experiments"].get(e, {}) else "-" for e, m in cols]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(rows, path):
    """``rows``: [(points, x label)], one row of panels (one per experiment) each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    exps = sorted({e for pts, _ in rows for _, _, s in pts for e in s["experiments"]})
    fig, axes = plt.subplots(len(rows), len(exps), figsize=(5 * len(exps), 3.8 * len(rows)), squeeze=False, sharey=True)
    for row, (pts, xlabel) in zip(axes, rows):
        for ax, exp in zip(row, exps):
            methods = sorted({m for _, _, s in pts for m in s["experiments"].get(exp, {})})
            for m in methods:
                xs, ys, lo, hi = [], [], [], []
                for x, _, s in pts:
                    e = s["experiments"].get(exp, {}).get(m)
                    if e and e["trials"]:  # a setting where the method counted no attempt has no point
                        ci = e.get("ci95_scenes") or e["ci95"]
                        xs.append(x), ys.append(100 * e["success_rate"]), lo.append(100 * ci[0]), hi.append(100 * ci[1])
                ax.plot(xs, ys, marker="o", label=m)
                ax.fill_between(xs, lo, hi, alpha=0.2)
            ax.set_title(exp)
            ax.set_xlabel(xlabel)
            ax.grid(alpha=0.3)
        row[0].set_ylabel("success % (95% scene-clustered interval)")
    axes[0][0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="sweep workdirs holding summary.json")
    p.add_argument("--key", required=True, action="append",
                   help="the swept setting, dotted (e.g. gap_m); repeat it for a row of panels per key")
    p.add_argument("--label", action="append", default=[], help="x axis label of each --key, in order (default: the key)")
    p.add_argument("--out", required=True, help="PNG to write")
    a = p.parse_args()
    if len(a.label) > len(a.key):
        p.error(f"{len(a.label)} --label for {len(a.key)} --key")
    rows = []
    for i, key in enumerate(a.key):
        pts = points(a.runs, key)
        rows.append((pts, a.label[i] if i < len(a.label) else key))
        print(table(pts, key))
    plot(rows, a.out)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
