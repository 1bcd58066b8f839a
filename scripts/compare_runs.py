"""Evaluations side by side, per object: one column group per run, the paper's Table 3 last.

    python scripts/compare_runs.py bench/results/<old>=before bench/results/<new>=after

Each argument is a workdir holding ``summary.json`` (``eval.py``'s output) and, where kept,
``trials.jsonl[.gz]`` (then the statistics are recomputed from the trials), optionally
``=label``; a sweep gives one column group per setting (``label[i]``, in the sweep's order).
Prints one Markdown table per experiment: success % per object and method
(methods in the first run's order), the totals, macro rates and paired differences.
"""

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from envs import objects, report  # noqa: E402


def load(arg):
    """-> [(label, summary)], one per setting of a sweep (``label[i]``), else one. Where the
    run kept its trials, the summaries are recomputed from them with today's statistics
    (macro rates, scene-clustered and paired intervals)."""
    path, _, label = arg.partition("=")
    label = label or os.path.basename(os.path.normpath(path))
    with open(os.path.join(path, "summary.json")) as f:
        summary = json.load(f)
    protocol = summary.get("protocol", "paper")
    rows = report.read_trials(path)
    if rows is not None:
        settings = sorted({r.get("setting", 0) for r in rows})
        names = lambda i: label if len(settings) == 1 else f"{label}[{i}]"
        return [(names(i), report.summarize([r for r in rows if r.get("setting", 0) == i], protocol, tuple(objects.OBJECTS)))
                for i in settings]
    if "settings" in summary:
        return [(f"{label}[{i}]", s) for i, s in enumerate(summary["settings"])]
    return [(label, summary)]


def table(runs, exp):
    methods = list(runs[0][1]["experiments"][exp])
    head = "| object | " + " | ".join(f"{label} ({' / '.join(methods)})" for label, _ in runs) + " | paper |"
    lines = [f"## {exp}", "", head, "|---|" + "---|" * (len(runs) + 1)]

    def cell(entries):
        return " / ".join(f"{100 * e['success_rate']:.1f}" if e and e["trials"] else "-" for e in entries)

    objects = []
    for _, s in runs:
        for m in methods:
            objects += [o for o in s["experiments"].get(exp, {}).get(m, {}).get("per_object", {}) if o not in objects]
    for o in objects:
        cells = [cell([s["experiments"].get(exp, {}).get(m, {}).get("per_object", {}).get(o) for m in methods]) for _, s in runs]
        paper = report.PAPER_TABLE3.get(o, {})
        lines.append(f"| {o} | " + " | ".join(cells) + " | " + " / ".join(str(paper.get(m, "-")) for m in methods) + " |")
    totals = [cell([s["experiments"].get(exp, {}).get(m) for m in methods]) for _, s in runs]
    paper = report.PAPER_TOTALS.get(exp, {})
    lines.append("| **total** | " + " | ".join(totals) + " | " + " / ".join(str(paper.get(m, "-")) for m in methods) + " |")
    macro = []
    for _, s in runs:
        es = [s["experiments"].get(exp, {}).get(m) for m in methods]
        macro.append(" / ".join(f"{100 * e['macro_success_rate']:.1f}" if e and e.get("macro_success_rate") is not None else "-" for e in es))
    lines.append("| macro | " + " | ".join(macro) + " | |")
    pairs = []
    for _, s in runs:
        p = s.get("paired", {}).get(exp, {})
        pairs.append(", ".join(
            f"{k} -" if v["difference"] is None else f"{k} {100 * v['difference']:+.1f} [{100 * v['ci95'][0]:+.1f}, {100 * v['ci95'][1]:+.1f}]"
            for k, v in p.items()
        ) or "-")
    lines.append("| paired | " + " | ".join(pairs) + " | |")
    return "\n".join(lines + [""])


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="workdir[=label] holding summary.json")
    runs = [run for a in p.parse_args().runs for run in load(a)]
    exps = list(runs[0][1]["experiments"])
    print("\n".join(table(runs, e) for e in exps))


if __name__ == "__main__":
    main()
