"""Multi-device scaling of ``eval.py`` on one host: strong (the same scenes on 1..N devices)
and weak (``--scenes`` per device), compile and run time, trials/s, efficiency against one
device, and whether the scenes' trials are the same as on one device.

    python bench/bench_eval_scaling.py --devices 1 2 4 8            # GPUs of one host
    python bench/bench_eval_scaling.py --platform cpu --devices 1 2 --config configs/eval_quick.py --scenes 2

Each row is its own ``eval.py`` process (its own compilation, no persistent cache) that sees
the first N GPUs (``CUDA_VISIBLE_DEVICES``), or N forced CPU devices with ``--platform
cpu``. Efficiency: strong = t(1) / (N t(N)) on the run part (compilation excluded), weak =
t(1) / t(N) at N times the scenes. Identity: per scene, the first attempt (object, slot,
reason) must equal the one-device run's; later attempts follow float rounding that contacts
can amplify, so the fraction that differ is reported. Prints one table last; ``--out
FILE`` writes the rows as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from envs import report  # noqa: E402


def run_eval(config, devices, scenes, platform, workdir, extra):
    env = dict(os.environ, XLA_PYTHON_CLIENT_PREALLOCATE="false")
    if platform == "cpu":
        env.update(JAX_PLATFORMS="cpu", XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    else:
        env["CUDA_VISIBLE_DEVICES"] = ",".join(str(i) for i in range(devices))
    cmd = [sys.executable, os.path.join(ROOT, "eval.py"), f"--config={config}", f"--config.scenes={scenes}",
           f"--config.workdir={workdir}", "--config.figure_scenes=0", "--compilation_cache=", *extra]
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"eval.py on {devices} device(s) failed:\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}")
    with open(os.path.join(workdir, "summary.json")) as f:
        summary = json.load(f)
    return summary, report.read_trials(workdir)


def timings(summary):
    t = summary["timings"] if "timings" in summary else summary["settings"][-1]["timings"]
    return t["compile_s"], t["device_s"] + t["gather_s"] + t["rows_s"]


def compare(rows, reference):
    """-> (every scene's first attempt identical, fraction of later attempts that differ)."""
    a = report.trial_agreement(rows, reference, fields=("object", "slot", "reason"))
    later_pairs, later_agree = a["pairs"] - a["first_pairs"], a["agree"] - a["first_agree"]
    return a["first_agree"] == a["first_pairs"], (later_pairs - later_agree) / max(later_pairs, 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--devices", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--scenes", type=int, default=1000, help="strong scaling's scenes; weak: per device")
    ap.add_argument("--config", default=os.path.join(ROOT, "configs", "eval_paper.py"))
    ap.add_argument("--platform", choices=("gpu", "cpu"), default="gpu")
    ap.add_argument("--out", default="")
    a, extra = ap.parse_known_args()  # the rest goes to eval.py, e.g. --config.env.ray_chunks=16
    a.extra = extra
    if a.devices[0] != 1:
        a.devices = [1] + a.devices
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base = {}
        for mode in ("strong", "weak"):
            for n in a.devices:
                scenes = a.scenes * (n if mode == "weak" else 1)
                if mode == "weak" and n == 1:
                    summary, trials = base["strong"]
                else:
                    summary, trials = run_eval(a.config, n, scenes, a.platform, os.path.join(tmp, f"{mode}{n}"), a.extra)
                if n == 1:
                    base[mode] = (summary, trials)
                compile_s, run_s = timings(summary)
                _, run_1 = timings(base[mode][0])
                efficiency = run_1 / (n * run_s) if mode == "strong" else run_1 / run_s
                firsts, later = compare(trials, base["strong"][1])
                rows.append(dict(mode=mode, devices=n, scenes=scenes, trials=summary["trials"], compile_s=compile_s,
                                 run_s=run_s, trials_per_s=summary["trials"] / run_s, efficiency=efficiency,
                                 device_kind=summary["device_kind"], first_attempts_identical=firsts,
                                 later_attempts_differing=later))
                print(f"{mode} {n}: {rows[-1]['run_s']:.1f} s run, efficiency {efficiency:.2f}", flush=True)
    if a.out:
        with open(a.out, "w") as f:
            json.dump(rows, f, indent=1)
    print(f"\n{rows[0]['device_kind']}, {os.path.basename(a.config)}")
    print("| scaling | devices | scenes | trials | compile s | run s | trials/s | efficiency | first attempts identical | later attempts differing |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['mode']} | {r['devices']} | {r['scenes']} | {r['trials']} | {r['compile_s']:.1f} | {r['run_s']:.1f} | "
              f"{r['trials_per_s']:.1f} | {r['efficiency']:.2f} | {r['first_attempts_identical']} | {100 * r['later_attempts_differing']:.1f}% |")


if __name__ == "__main__":
    main()
