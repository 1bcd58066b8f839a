"""Runs several evaluations at once on one machine (a GPU is shared: they compile on the
CPU cores in parallel and then share the card) and packs each workdir as one tarball.

    python scripts/run_evals.py --out OUT eval_paper atlas=scripts/object_atlas.py \\
        "eval_paper_no_stop:--config.scenes=400 --config.seed=1"

Each run is ``NAME[=SCRIPT][:FLAG ...]``: ``configs/NAME.py`` through ``eval.py`` (or through
SCRIPT, which takes the same ``--config``), its flags after the colon (split as a shell would).
Writes ``OUT/NAME.tgz`` only (one file per run: a device machine returns few files) holding
the workdir (written under ``--workroot``: summary.json, summary.md, trials.jsonl, plots,
the run's log with its wall time), and prints each run's summary table and wall time last.
Several processes share the card, so each allocates GPU memory on demand
(``XLA_PYTHON_CLIENT_PREALLOCATE=false``) and their wall times are upper bounds.
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
import tarfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def parse(spec: str):
    head, _, flags = spec.partition(":")
    name, _, script = head.partition("=")
    return name, script or "eval.py", shlex.split(flags)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="folder for the NAME.tgz files")
    p.add_argument("--workroot", default="/tmp/run_evals", help="where the workdirs are written before packing")
    p.add_argument("runs", nargs="+", help="NAME[=SCRIPT][:FLAGS]")
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    env = dict(os.environ, XLA_PYTHON_CLIENT_PREALLOCATE="false", PYTHONUNBUFFERED="1")
    procs = []
    for spec in a.runs:
        name, script, flags = parse(spec)
        workdir = os.path.join(a.workroot, name)
        os.makedirs(workdir, exist_ok=True)
        cmd = [sys.executable, os.path.join(ROOT, script), f"--config={os.path.join(ROOT, 'configs', name + '.py')}",
               f"--config.workdir={workdir}", *flags]
        log = open(os.path.join(workdir, "run.log"), "w")
        log.write(" ".join(cmd) + "\n")
        log.flush()
        procs.append((name, workdir, log, time.perf_counter(), subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)))
    report = {}
    pending = list(procs)
    while pending:  # pack each run as soon as it ends: a call cut off early still returns those
        for item in list(pending):
            name, workdir, log, t0, proc = item
            rc = proc.poll()
            if rc is None:
                continue
            pending.remove(item)
            wall = time.perf_counter() - t0
            log.write(f"{name} rc {rc} wall {wall:.0f} s\n")
            log.close()
            with tarfile.open(os.path.join(a.out, f"{name}.tgz"), "w:gz") as tar:
                tar.add(workdir, arcname=name)
            md = os.path.join(workdir, "atlas.md" if os.path.exists(os.path.join(workdir, "atlas.md")) else "summary.md")
            report[name] = f"== {name}: rc {rc}, wall {wall:.0f} s\n" + (open(md).read() if os.path.exists(md) else "(no summary)")
            print(f"{name} done: rc {rc}, {wall:.0f} s", flush=True)
        time.sleep(1.0)
    print("\n".join(report[name] for name, *_ in procs))


if __name__ == "__main__":
    main()
