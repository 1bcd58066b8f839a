"""Runs several evaluations on one machine, at once (a GPU is shared: they compile on the
CPU cores in parallel and then share the card) or one after another within a deadline, and
packs each workdir as one tarball.

    python scripts/run_evals.py --out OUT eval_paper atlas=scripts/object_atlas.py \\
        "eval_paper_no_stop:--config.scenes=400 --config.seed=1"
    python scripts/run_evals.py --out OUT --one_at_a_time --deadline_s 550 \\
        eval_paper eval_paper_warm=eval.py:--config=configs/eval_paper.py \\
        "sensing_noise:--config=configs/eval_sensing.py:noise --config.figure_scenes=0"

Each run is ``NAME[=SCRIPT][:FLAG ...]``: ``configs/NAME.py`` through ``eval.py`` (or through
SCRIPT, which takes the same ``--config``), its flags after the colon (split as a shell would);
a ``--config=...`` among the flags replaces ``configs/NAME.py``. With ``--one_at_a_time``
(timings that must not share the card) each run gets what is left of ``--deadline_s``
(counted from this script's start) and is stopped when that is spent; a run that would get
less than ``--min_run_s`` is skipped. A stopped run is packed like a finished one, so a
device call that runs out of time still returns what its runs wrote.
``--check`` only parses every run's flags as its script would (the config file, then each
override; an ``eval.py`` run's config also through the evaluation's own validation: policy
names, protocol, sizes) and names the runs that fail: run it here before a device call.
Writes ``OUT/NAME.tgz`` only (one file per run: a device machine returns few files) holding
the workdir (written under ``--workroot``: summary.json, summary.md, trials.jsonl, plots,
the run's log with its wall time; files over 4 MiB, such as a dense run's attempts.npz, are
left out and named), and prints each run's summary table and wall time last.
Side by side, the processes share the card, so each allocates GPU memory on demand
(``XLA_PYTHON_CLIENT_PREALLOCATE=false``) and their wall times are upper bounds.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import subprocess
import sys
import tarfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACK_FILE_LIMIT_BYTES = 4 * 2**20  # larger files (a dense run's attempts.npz) are not packed


def parse(spec: str):
    head, _, flags = spec.partition(":")
    name, _, script = head.partition("=")
    return name, script or "eval.py", shlex.split(flags)


def command(spec, workroot):
    """(name, workdir, argv) of one run spec."""
    name, script, flags = parse(spec)
    workdir = os.path.join(workroot, name)
    # ml_collections needs the config file's flag before any --config.KEY override.
    own = [f for f in flags if f.startswith("--config=")]
    if "--config" in flags:
        raise SystemExit(f"{spec}: write --config=FILE as one word")
    config = own[-1:] or [f"--config={os.path.join(ROOT, 'configs', name + '.py')}"]
    rest = [f for f in flags if not f.startswith("--config=")]
    return name, workdir, [sys.executable, os.path.join(ROOT, script), *config, f"--config.workdir={workdir}", *rest]


def start(name, workdir, cmd, env):
    os.makedirs(workdir, exist_ok=True)
    log = open(os.path.join(workdir, "run.log"), "w")
    log.write(" ".join(cmd) + "\n")
    log.flush()
    return name, workdir, log, time.perf_counter(), subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)


def finish(item, out, rc_text):
    """Writes the run's last log line, packs its workdir as OUT/NAME.tgz; returns its report."""
    name, workdir, log, t0, proc = item
    wall = time.perf_counter() - t0
    log.write(f"{name} {rc_text} wall {wall:.0f} s\n")
    log.close()
    left_out = []

    def small_only(info):  # a machine returns files of at most 16 MiB: big data stays behind
        if info.isfile() and info.size > PACK_FILE_LIMIT_BYTES:
            left_out.append(f"{info.name} ({info.size / 2**20:.0f} MiB)")
            return None
        return info

    with tarfile.open(os.path.join(out, f"{name}.tgz"), "w:gz") as tar:
        tar.add(workdir, arcname=name, filter=small_only)
    if left_out:
        print(f"{name}: left out of {name}.tgz, over {PACK_FILE_LIMIT_BYTES // 2**20} MiB: {', '.join(left_out)}", flush=True)
    md = os.path.join(workdir, "atlas.md" if os.path.exists(os.path.join(workdir, "atlas.md")) else "summary.md")
    print(f"{name} done: {rc_text}, {wall:.0f} s", flush=True)
    return f"== {name}: {rc_text}, wall {wall:.0f} s\n" + (open(md).read() if os.path.exists(md) else "(no summary)")


def run_side_by_side(runs, out, env):
    procs = [start(*run, env) for run in runs]
    report = {}
    pending = list(procs)
    while pending:  # pack each run as soon as it ends: a call cut off early still returns those
        for item in list(pending):
            rc = item[-1].poll()
            if rc is not None:
                pending.remove(item)
                report[item[0]] = finish(item, out, f"rc {rc}")
        time.sleep(1.0)
    return [report[name] for name, *_ in procs]


def run_one_at_a_time(runs, out, env, deadline, min_run_s):
    reports = []
    for name, workdir, cmd in runs:
        left = deadline - time.perf_counter()
        if left < min_run_s:
            print(f"{name} skipped: {max(left, 0):.0f} s left of the deadline (< {min_run_s:.0f} s)", flush=True)
            reports.append(f"== {name}: skipped, {max(left, 0):.0f} s left")
            continue
        item = start(name, workdir, cmd, env)
        try:
            rc_text = f"rc {item[-1].wait(timeout=left)}"
        except subprocess.TimeoutExpired:
            item[-1].kill()
            item[-1].wait()
            rc_text = f"stopped at the deadline after {left:.0f} s"
        reports.append(finish(item, out, rc_text))
    return reports


# Parses each run's flags as its script does (absl and ml_collections' config flag, the
# overrides applied to the loaded config; eval.py's validation of the result and the env it
# builds, compiling nothing) and stops there: an override before its file, an unknown field,
# a value of the wrong type or an unknown policy fails here, not after a device call started.
# One process for all runs, each with its own flag registry (the config flag finds its
# overrides in the argv it is given): the imports are paid once.
_PARSE_ONLY = """
import json, sys
sys.path.insert(0, sys.argv[1])
from absl import flags
from ml_collections import config_flags
for script, argv in json.load(sys.stdin):
    argv = ["run"] + argv
    registry = flags.FlagValues()
    config = config_flags.DEFINE_config_file("config", None, flag_values=registry, lock_config=True, sys_argv=argv)
    try:
        registry(argv, known_only=True)
        config.value.workdir
        if script == "eval.py":
            from envs import evaluation
            evaluation.validate_config(config.value)
            evaluation.make_env(config.value)  # the env's own checks (ray_chunks, caster, arm, ...)
        answer = None
    except BaseException as e:  # absl's parse errors, a config file that raises, SystemExit
        answer = f"{type(e).__name__}: {e}".splitlines()[0][:300]
    print(json.dumps(answer), flush=True)
"""


def check(runs) -> list:
    """-> an error line per run whose flags do not parse (empty: all parse)."""
    argvs = [(os.path.basename(cmd[1]), cmd[2:]) for _, _, cmd in runs]
    proc = subprocess.run([sys.executable, "-c", _PARSE_ONLY, ROOT], input=json.dumps(argvs),
                          cwd=ROOT, capture_output=True, text=True)
    answers = [json.loads(line) for line in proc.stdout.splitlines()]
    if proc.returncode != 0 or len(answers) != len(runs):
        return [f"the flag check itself failed: {(proc.stderr.strip().splitlines() or ['(no message)'])[-1]}"]
    return [f"{name}: {error}" for (name, _, _), error in zip(runs, answers) if error]


def main():
    t_start = time.perf_counter()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="folder for the NAME.tgz files")
    p.add_argument("--workroot", default="/tmp/run_evals", help="where the workdirs are written before packing")
    p.add_argument("--one_at_a_time", action="store_true", help="run in order, each alone, within --deadline_s")
    p.add_argument("--deadline_s", type=float, default=math.inf, help="seconds from start after which runs stop")
    p.add_argument("--min_run_s", type=float, default=60.0, help="skip a run that would get less than this")
    p.add_argument("--check", action="store_true", help="only parse every run's flags (a few seconds each); exit 1 if any fails")
    p.add_argument("runs", nargs="+", help="NAME[=SCRIPT][:FLAGS]")
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    runs = [command(spec, a.workroot) for spec in a.runs]
    names = [name for name, *_ in runs]
    if len(set(names)) != len(names):
        p.error(f"run names must differ (each names its workdir and tarball): {names}")
    if a.check:
        errors = check(runs)
        print("\n".join(errors) if errors else f"all {len(runs)} runs' flags parse")
        sys.exit(1 if errors else 0)
    if a.one_at_a_time:
        reports = run_one_at_a_time(runs, a.out, env, t_start + a.deadline_s, a.min_run_s)
    else:
        if math.isfinite(a.deadline_s):
            p.error("--deadline_s needs --one_at_a_time")
        reports = run_side_by_side(runs, a.out, dict(env, XLA_PYTHON_CLIENT_PREALLOCATE="false"))
    print("\n".join(reports))


if __name__ == "__main__":
    main()
