"""Where an evaluation's host time goes before its first compilation: importing the
evaluation module (JAX, MuJoCo, MJX), building the clutter env (``make_env``) and its
policies (the shipped GPEMs), each in a fresh process, as ``eval.py`` pays them.

    python bench/bench_eval_setup.py                                  # configs/eval_paper.py, 3 runs
    python bench/bench_eval_setup.py --vs /path/to/other/checkout     # alternated with another tree

Every run is its own Python process with no persistent compilation cache (the cold case);
with ``--vs`` the two trees alternate run by run, so a noisy host slows both alike. Prints
medians per phase and tree last; ``--out FILE`` writes every run as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PHASES = ("import_s", "make_env_s", "policies_s")

# Run inside the tree under test (its path first on sys.path); prints one JSON line.
_PROBE = """
import json, sys, time
t0 = time.perf_counter()
from envs import evaluation
t1 = time.perf_counter()
import importlib.util
spec = importlib.util.spec_from_file_location("config", sys.argv[1])
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
config = module.get_config()
t2 = time.perf_counter()
env = evaluation.make_env(config, None)
t3 = time.perf_counter()
evaluation._policies(env, config)
t4 = time.perf_counter()
print(json.dumps(dict(import_s=t1 - t0, make_env_s=t3 - t2, policies_s=t4 - t3)))
"""


def probe(tree: str, config: str) -> dict:
    env = dict(os.environ, PYTHONPATH=tree, XLA_PYTHON_CLIENT_PREALLOCATE="false", JAX_COMPILATION_CACHE_DIR="")
    out = subprocess.run([sys.executable, "-c", _PROBE, os.path.join(tree, config)], cwd=tree, env=env,
                         capture_output=True, text=True)
    if out.returncode:
        raise RuntimeError(f"setup probe failed in {tree}:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="configs/eval_paper.py", help="eval config, relative to each tree")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--vs", default=None, help="another checkout to alternate with (the baseline)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    trees = {"this": ROOT} | ({"vs": os.path.abspath(args.vs)} if args.vs else {})
    runs = {name: [] for name in trees}
    for _ in range(args.repeat):
        for name, tree in trees.items():
            runs[name].append(probe(tree, args.config))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(dict(config=args.config, trees=trees, runs=runs), f, indent=1)
    print(f"\n{args.config}, medians of {args.repeat} fresh processes (s)")
    print("| tree | " + " | ".join(PHASES) + " | env + policies |")
    print("|---|" + "---|" * (len(PHASES) + 1))
    for name, rows in runs.items():
        med = {p: statistics.median(r[p] for r in rows) for p in PHASES}
        both = statistics.median(r["make_env_s"] + r["policies_s"] for r in rows)
        print(f"| {name} | " + " | ".join(f"{med[p]:.2f}" for p in PHASES) + f" | {both:.2f} |")


if __name__ == "__main__":
    main()
