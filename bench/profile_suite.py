"""Where the test suite's time goes: runs pytest (the README's test command by default) with
JAX's compile log of every process written to files, then prints the seconds per test module
and the seconds spent tracing, lowering and compiling, per program.

    python bench/profile_suite.py --out /tmp/suite_profile            # the whole suite
    python bench/profile_suite.py --out /tmp/p -- tests/test_eval.py  # pytest arguments after --
    python bench/profile_suite.py --out /tmp/suite_profile --parse    # re-read an earlier run

Why a file per process: the suite runs in two xdist workers and their subprocesses, whose
output pytest does not show. The log is JAX's own (``jax._src.dispatch`` and friends, at
DEBUG level, which JAX uses when ``jax_log_compiles`` is off), picked up by a
``sitecustomize`` module on ``PYTHONPATH`` that every Python process of the run imports at
start. ``JAX_LOG_COMPILES`` is left off on purpose: at WARNING level JAX also prints every
compile to stderr, and a test subprocess whose pipe is read only at its end blocks on a full
pipe (seen: a 120 s stall in test_eval's four-device run).

The durations are pytest's (``--durations=0``): a worker's seconds in each module's setup,
calls and teardown, waits for subprocesses included.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SITECUSTOMIZE = '''
import logging, os
_handler = logging.FileHandler(os.path.join({logs!r}, f"{{os.getpid()}}.log"))
_handler.setFormatter(logging.Formatter("%(created).3f %(message)s"))
for _name in ("jax._src.dispatch", "jax._src.interpreters.pxla", "jax._src.compiler"):
    _logger = logging.getLogger(_name)
    _logger.addHandler(_handler)
    _logger.setLevel(logging.DEBUG)
'''

# "Finished tracing f for jit in 1.2 sec", "... jaxpr to MLIR module conversion jit(f) in ...",
# "Finished XLA compilation of jit(f) in ..."; a persistent-cache hit logs no compilation.
PHASES = {
    "tracing": re.compile(r"Finished tracing (\S+) for jit in ([\d.e-]+) sec"),
    "lowering": re.compile(r"Finished jaxpr to MLIR module conversion jit\((.*)\) in ([\d.e-]+) sec"),
    "compiling": re.compile(r"Finished XLA compilation of jit\((.*)\) in ([\d.e-]+) sec"),
}
DURATION = re.compile(r"^\s*([\d.]+)s (setup|call|teardown)\s+tests/(\w+)\.py")


def run(out: str, pytest_args: list[str]) -> int:
    logs = os.path.join(out, "jax_logs")
    os.makedirs(logs, exist_ok=True)
    site = os.path.join(out, "site")
    os.makedirs(site, exist_ok=True)
    with open(os.path.join(site, "sitecustomize.py"), "w") as f:
        f.write(SITECUSTOMIZE.format(logs=os.path.abspath(logs)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (site, os.environ.get("PYTHONPATH", "")) if p))
    with open(os.path.join(out, "pytest.log"), "w") as f:
        proc = subprocess.run([sys.executable, "-m", "pytest", "--durations=0", *pytest_args], cwd=ROOT, env=env,
                              stdout=f, stderr=subprocess.STDOUT)
    return proc.returncode


def parse(out: str, top: int = 25) -> str:
    modules = collections.Counter()
    summary_line = ""
    for line in open(os.path.join(out, "pytest.log")):
        m = DURATION.match(line)
        if m:
            modules[m.group(3)] += float(m.group(1))
        if re.search(r"\d+ (passed|failed)", line):
            summary_line = line.strip(" =\n")
    totals = collections.Counter()
    programs = collections.defaultdict(list)  # (phase, name) -> seconds of each occurrence
    logs = os.path.join(out, "jax_logs")
    processes = 0
    for name in sorted(os.listdir(logs)):
        lines = open(os.path.join(logs, name)).read().splitlines()
        processes += bool(lines)
        for line in lines:
            for phase, pattern in PHASES.items():
                m = pattern.search(line)
                if m:
                    seconds = float(m.group(2))
                    totals[phase] += seconds
                    programs[(phase, m.group(1))].append(seconds)
    rows = [f"pytest: {summary_line}", "", "| module | seconds |", "|---|---|"]
    rows += [f"| {k} | {v:.1f} |" for k, v in modules.most_common()]
    rows += [f"| all modules | {sum(modules.values()):.1f} |", ""]
    rows += [f"JAX in {processes} processes: " + ", ".join(f"{p} {totals[p]:.1f} s" for p in PHASES)
             + " (compiling: XLA, or a load from the persistent cache)", ""]
    small = [s for (phase, _), ss in programs.items() if phase == "compiling" for s in ss if s < 1.0]
    rows += [f"compilations under 1 s: {len(small)}, {sum(small):.1f} s in all", ""]
    rows += ["| program | compilations | compiling s | tracing s |", "|---|---|---|---|"]
    compiled = sorted(((sum(ss), n) for (phase, n), ss in programs.items() if phase == "compiling"), reverse=True)
    for seconds, n in compiled[:top]:
        rows.append(f"| {n} | {len(programs[('compiling', n)])} | {seconds:.1f} | {sum(programs.get(('tracing', n), [])):.1f} |")
    return "\n".join(rows)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="folder for pytest.log, jax_logs/ and profile.md")
    parser.add_argument("--parse", action="store_true", help="only read an earlier run's files in --out")
    parser.add_argument("pytest_args", nargs="*", help="after --: pytest's arguments (default: the whole suite)")
    args = parser.parse_args()
    rc = 0 if args.parse else run(args.out, args.pytest_args)
    report = parse(args.out)
    open(os.path.join(args.out, "profile.md"), "w").write(report + "\n")
    print(report)
    sys.exit(rc)


if __name__ == "__main__":
    main()
