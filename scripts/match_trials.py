"""Two evaluations of the same scenes, attempt by attempt: do they simulate the same worlds?

    python scripts/match_trials.py bench/results/<cpu_run> bench/results/<gpu_run> [--method idt]

For a CPU run against a GPU run, MJX-JAX against MJX-Warp, or one device against four on
the same seed. Each argument is a workdir holding ``trials.jsonl[.gz]``. Attempts are paired
by (setting, experiment, method, scene, attempt) within the scenes both runs hold
(``report.trial_agreement``) and agree when object, slot, reason, what blocked the descent
and the pad check are all equal. Prints one Markdown row per experiment and method, and the
attempt where each diverging scene first differs.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from envs import report  # noqa: E402


def read_trials(workdir):
    rows = report.read_trials(workdir)
    if rows is None:
        raise SystemExit(f"{workdir} holds no trials.jsonl or trials.jsonl.gz")
    return rows


def agreement_table(rows, reference) -> str:
    cells = sorted({(r["experiment"], r["method"]) for r in rows})
    lines = ["| experiment | method | attempts paired | agree | first attempts agree | unpaired | diverged at (scene: attempt) |",
             "|---|---|---|---|---|---|---|"]
    for experiment, method in cells:
        pick = lambda rs: [r for r in rs if (r["experiment"], r["method"]) == (experiment, method)]
        a = report.trial_agreement(pick(rows), pick(reference))
        if not a["pairs"]:
            continue
        # (setting, experiment, method, scene, attempt); a sweep's settings are named.
        diverged = ", ".join(f"{f'setting {d[0]} ' if d[0] else ''}{d[3]}: {d[4]}" for d in a["diverged"]) or "none"
        lines.append(f"| {experiment} | {method} | {a['pairs']} | {a['agree']} ({100 * a['agree'] / a['pairs']:.1f}%) "
                     f"| {a['first_agree']} of {a['first_pairs']} | {a['unpaired']} | {diverged} |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("reference")
    ap.add_argument("--method", nargs="*", default=None, help="only these methods")
    a = ap.parse_args()
    rows, reference = read_trials(a.run), read_trials(a.reference)
    if a.method:
        rows = [r for r in rows if r["method"] in a.method]
    print(agreement_table(rows, reference))


if __name__ == "__main__":
    main()
