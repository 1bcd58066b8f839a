"""The idt_plus selection rule applied to a validation run: prints the chosen method's name.

    python scripts/select_variant.py workdirs/select_seed101 --reference idt

The workdir is ``eval.py``'s output on the validation scenes (``--config.seed=101``) with the
reference method first in ``--config.methods`` and every candidate after it. The rule,
fixed before the validation run (docs/results.md, "Beyond the paper: idt_plus"): each
candidate's paired difference against the reference on the same scenes (candidate -
reference, counted attempts, as ``eval.py``'s ``paired`` block computes it) is averaged over
the experiments with equal weight; the candidate with the largest mean wins, ties going to
the earlier candidate in the run's method order (the simpler variants come first). The
winner is chosen even if its mean is not above zero: the held-out run then reports that
the variants did not help, which is a result too.

Prints one line per candidate (mean and per-experiment differences, points) and the
winner's name last, alone on its line, so a shell can take it with ``tail -n 1``.
"""

import argparse
import json
import os
import sys


def paired_differences(summary: dict, reference: str) -> dict:
    """-> {candidate: {experiment: candidate - reference success rate}} from a summary's
    ``paired`` block (keys ``"<reference>-<candidate>"``, difference = reference - candidate);
    ValueError for a pair with no shared scene (``difference`` None: nothing to compare)."""
    out = {}
    for experiment, pairs in summary["paired"].items():
        for key, pair in pairs.items():
            first, _, candidate = key.partition("-")
            if first != reference or not candidate:
                continue
            if pair["difference"] is None:
                raise ValueError(f"{key} in {experiment} has no scene both methods attempted")
            out.setdefault(candidate, {})[experiment] = -float(pair["difference"])
    return out


def choose(summary: dict, reference: str) -> tuple[str, dict, dict]:
    """-> (winner, {candidate: mean difference}, :func:`paired_differences`) by the rule
    above; ValueError when the summary pairs no candidate with ``reference`` or a candidate
    misses an experiment."""
    diffs = paired_differences(summary, reference)
    if not diffs:
        raise ValueError(f"no paired differences against {reference!r} in the summary (is it the first method?)")
    experiments = sorted(summary["paired"])
    order = list(summary.get("config", {}).get("methods", [])) or sorted(diffs)
    means = {}
    for candidate in sorted(diffs, key=lambda m: order.index(m) if m in order else len(order)):
        missing = [e for e in experiments if e not in diffs[candidate]]
        if missing:
            raise ValueError(f"candidate {candidate!r} has no paired difference in {missing}")
        means[candidate] = sum(diffs[candidate][e] for e in experiments) / len(experiments)
    best = max(means.values())
    winner = next(m for m, v in means.items() if v == best)  # first in method order among ties
    return winner, means, diffs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("workdir")
    ap.add_argument("--reference", default="idt")
    a = ap.parse_args(argv)
    with open(os.path.join(a.workdir, "summary.json")) as f:
        summary = json.load(f)
    try:
        winner, means, diffs = choose(summary, a.reference)
    except ValueError as e:
        raise SystemExit(f"select_variant: {e}")
    for m, v in means.items():
        per = ", ".join(f"{e} {100 * d:+.1f}" for e, d in sorted(diffs[m].items()))
        print(f"{m}: mean {100 * v:+.2f} points against {a.reference} ({per})")
    print(winner)


if __name__ == "__main__":
    sys.exit(main())
