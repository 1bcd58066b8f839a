"""The result scripts (compare_runs, analyze_trials, plot_sweep, match_trials,
select_variant) on hand-made trial rows: a sweep's settings come out as separate runs, the
obstacle table counts what a hand count gives, two runs' attempts pair within their shared
scenes; run_evals on a stand-in for eval.py. No JAX, no MJX: fast."""

import importlib.util
import json
import os
import subprocess
import sys
import tarfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def script(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "scripts", name + ".py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def row(setting, method, scene, success, pads_free=True, pads_hit=None, obj="apple"):
    return dict(setting=setting, experiment="exp2", method=method, scene=scene, attempt=0, object=obj, success=success,
                reason="ok" if success else "blocked", blocked_by="none" if success else "other_object", counted=True,
                placement_ok=True, scene_objects=1, scene_removed=int(success), pads_free=pads_free, pads_hit=pads_hit)


def write_run(path, rows):
    os.makedirs(path, exist_ok=True)
    with open(os.path.join(path, "summary.json"), "w") as f:
        json.dump({"protocol": "paper"}, f)
    with open(os.path.join(path, "trials.jsonl"), "w") as f:
        f.write("\n".join(json.dumps(r) for r in rows) + "\n")


def test_compare_runs_splits_a_sweep_by_setting(tmp_path):
    # Setting 0: idt 3 of 4; setting 1: idt 1 of 4 on the same scenes.
    rows = [row(0, "idt", s, s < 3) for s in range(4)] + [row(1, "idt", s, s < 1) for s in range(4)]
    write_run(tmp_path / "arms", rows)
    runs = script("compare_runs").load(f"{tmp_path / 'arms'}=arms")
    assert [label for label, _ in runs] == ["arms[0]", "arms[1]"]
    rates = [s["experiments"]["exp2"]["idt"]["success_rate"] for _, s in runs]
    assert rates == [0.75, 0.25]
    # One setting: one run under its own label.
    write_run(tmp_path / "one", rows[:4])
    assert [label for label, _ in script("compare_runs").load(str(tmp_path / "one"))] == ["one"]


def test_obstacle_table_counts_pad_hits_per_method_against_pca():
    analyze = script("analyze_trials")
    rows = (
        [row(0, "pca", s, False, False, "sprite_can") for s in range(4)]
        + [row(0, "idt", 0, False, False, "sprite_can")]
        + [row(0, "pca", 9, False, False, "board_eraser")] + [row(0, "idt", s, False, False, "board_eraser") for s in (1, 2)]
        + [row(0, "idt", 5, True)]  # pads free: not counted
        + [row(1, "idt", s, False, False, "sprite_can") for s in range(3)]  # another setting
    )
    lines = analyze.obstacle_table(rows, "exp2", setting=0)
    body = {line.split(" |")[0].lstrip("| "): line for line in lines[2:]}
    # Sorted by height: the 35 mm eraser (marked: lower than the generator's obstacles) first.
    assert list(body) == ["board_eraser (35) *", "sprite_can (122)"]
    assert body["board_eraser (35) *"].endswith("| 2 | 1 | 2.00 |")
    assert body["sprite_can (122)"].endswith("| 1 | 4 | 0.25 |")
    # maf's pads never met an object: its column is there, all zeros.
    rows += [row(0, "maf", s, True) for s in range(3)]
    lines = analyze.obstacle_table(rows, "exp2", setting=0)
    assert lines[0] == "| obstacle (height mm) | idt | maf | pca | idt/pca | maf/pca |"
    assert lines[-1].endswith("| 1 | 0 | 4 | 0.25 | 0.00 |")
    # Nothing blocked: one line, not an empty table.
    free = [row(0, "idt", s, True) for s in range(3)] + [row(0, "pca", s, True) for s in range(3)]
    assert analyze.obstacle_table(free, "exp2", setting=0) == [
        "no counted attempt's pads were on an object before the descent (6 attempts)"]


def test_solver_limit_and_overflow_lines_only_for_trials_that_carry_the_count():
    analyze = script("analyze_trials")
    rows = [row(0, "idt", s, s < 3) for s in range(5)]  # successes in scenes 0-2
    assert analyze.solver_limit_line(rows) is None  # JAX trials: no count
    for r, steps in zip(rows, (0, 4, 0, 2, None)):
        r["solver_limit_steps"] = steps
    # Measured: 4 attempts; at the limit scenes 1 (success) and 3 (failure); elsewhere 0 and 2 (both successes).
    assert analyze.solver_limit_line(rows) == (
        "solver at its iteration limit: 2 of 4 attempts (6 steps); success 50.0% there, 100.0% elsewhere")
    assert analyze.overflow_line(rows) is None  # the overflow count is its own field
    for r, steps in zip(rows, (1, 0, 0, 0, 0)):
        r["overflow_steps"] = steps
    assert analyze.overflow_line(rows) == (
        "contacts or constraint rows dropped: 1 of 5 attempts (1 steps); success 100.0% there, 50.0% elsewhere")


def test_plot_sweep_orders_settings_by_the_swept_value(tmp_path):
    """Two runs of a density sweep pooled: sorted by the gap's middle, presets resolved,
    metres shown in mm, the figure written."""
    entry = lambda rate: {"success_rate": rate, "successes": int(10 * rate), "trials": 10, "ci95": [0.0, 1.0],
                          "ci95_scenes": [max(0.0, rate - 0.1), min(1.0, rate + 0.1)]}
    setting = lambda gap, rate: {"setting": {"gap_m": gap}, "experiments": {"exp1": {"idt": entry(rate), "pca": entry(rate / 2)}}}
    for name, settings in (("a", [setting([0.02, 0.035], 0.9)]), ("b", [setting("packed", 0.5), setting([0.008, 0.014], 0.7)])):
        os.makedirs(tmp_path / name)
        with open(tmp_path / name / "summary.json", "w") as f:
            json.dump({"protocol": "paper", "settings": settings}, f)
    plot = script("plot_sweep")
    pts = plot.points([str(tmp_path / "a"), str(tmp_path / "b")], "gap_m")
    assert [label for _, label, _ in pts] == ["2-8", "8-14", "20-35"]
    assert [x for x, _, _ in pts] == pytest.approx([5.0, 11.0, 27.5])
    lines = plot.table(pts, "gap_m").splitlines()
    assert lines[0] == "| gap_m | exp1 idt | exp1 pca |" and lines[2].startswith("| 2-8 | 50.0")
    plot.plot([(pts, "gap, mm")], str(tmp_path / "d.png"))
    assert os.path.getsize(tmp_path / "d.png") > 1000


def test_plot_sweep_says_when_a_sweep_stopped_midway(tmp_path, capsys):
    entry = {"success_rate": 0.5, "successes": 5, "trials": 10, "ci95": [0.2, 0.8], "ci95_scenes": [0.2, 0.8]}
    os.makedirs(tmp_path / "a")
    with open(tmp_path / "a" / "summary.json", "w") as f:
        json.dump({"protocol": "paper", "complete": False,
                   "settings": [{"setting": {"gap_m": [0.002, 0.008]}, "experiments": {"exp1": {"idt": entry}}}]}, f)
    assert len(script("plot_sweep").points([str(tmp_path / "a")], "gap_m")) == 1
    assert "incomplete sweep, 1 settings written" in capsys.readouterr().err


def test_plot_sweep_picks_one_axis_of_a_run_of_several(tmp_path, capsys):
    """A run of two sensing axes: --key takes the settings that set it, says how many it left
    out, and refuses a key no setting sets."""
    entry = {"success_rate": 0.5, "successes": 5, "trials": 10, "ci95": [0.2, 0.8], "ci95_scenes": [0.2, 0.8]}
    level = lambda setting: {"setting": setting, "experiments": {"exp1": {"idt": entry}}}
    settings = [level({"depth_model": {"subpixel": x, "shadow": True}}) for x in (0.08, 0.0)]
    settings += [level({"segmentation_model": {"grow_px": k}}) for k in (1, -1, 0)]
    os.makedirs(tmp_path / "a")
    with open(tmp_path / "a" / "summary.json", "w") as f:
        json.dump({"protocol": "paper", "settings": settings}, f)
    plot = script("plot_sweep")
    assert [label for _, label, _ in plot.points([str(tmp_path / "a")], "segmentation_model.grow_px")] == ["-1", "0", "1"]
    assert "2 of 5 settings do not set 'segmentation_model.grow_px'" in capsys.readouterr().err
    assert [label for _, label, _ in plot.points([str(tmp_path / "a")], "depth_model.subpixel")] == ["0", "0.08"]
    with pytest.raises(SystemExit, match="no setting sets"):
        plot.points([str(tmp_path / "a")], "segmentation_model.merge_prob")
    # A second run holding that axis: the first is left out for it, and one figure has a
    # row of panels per axis.
    os.makedirs(tmp_path / "b")
    with open(tmp_path / "b" / "summary.json", "w") as f:
        json.dump({"protocol": "paper", "settings": [level({"segmentation_model": {"merge_prob": p}}) for p in (0.5, 0.0)]}, f)
    runs = [str(tmp_path / "a"), str(tmp_path / "b")]
    assert [label for _, label, _ in plot.points(runs, "segmentation_model.merge_prob")] == ["0", "0.5"]
    assert "a: no setting sets 'segmentation_model.merge_prob': left out" in capsys.readouterr().err
    noise, merge = (plot.points(runs, "depth_model.subpixel"), "noise"), (plot.points(runs, "segmentation_model.merge_prob"), "merge")
    plot.plot([noise], str(tmp_path / "one_row.png"))
    plot.plot([noise, merge], str(tmp_path / "two_rows.png"))
    import matplotlib.image

    height = lambda name: matplotlib.image.imread(str(tmp_path / name)).shape[0]
    assert height("two_rows.png") > 1.8 * height("one_row.png")


def test_match_trials_pairs_attempts_within_the_scenes_both_runs_hold():
    def attempt(scene, t, reason="ok", obj="apple"):
        r = row(0, "idt", scene, reason == "ok", obj=obj)
        return dict(r, attempt=t, slot=t + 1, reason=reason)

    reference = [attempt(0, 0), attempt(0, 1), attempt(1, 0), attempt(1, 1), attempt(1, 2), attempt(7, 0)]
    # Scene 0 the same; scene 1 parts at attempt 1 (another reason) and misses attempt 2
    # (knocked off the table); scene 7 was not run: not counted against the run.
    rows = [attempt(0, 0), attempt(0, 1), attempt(1, 0), attempt(1, 1, reason="slipped")]
    a = script("match_trials").report.trial_agreement(rows, reference)
    assert (a["pairs"], a["agree"], a["first_pairs"], a["first_agree"], a["unpaired"]) == (4, 3, 2, 2, 1)
    assert a["diverged"] == [(0, "exp2", "idt", 1, 1)]
    # Another object in a first attempt is a difference too; the table names the scene.
    rows[0] = attempt(0, 0, obj="plum")
    table = script("match_trials").agreement_table(rows, reference)
    assert "| exp2 | idt | 4 | 2 (50.0%) | 1 of 2 | 1 | 0: 0, 1: 1 |" in table, table


def test_compare_runs_shows_a_method_without_counted_attempts_as_missing(tmp_path):
    rows = [row(0, "idt", s, s < 1) for s in range(2)] + [dict(row(0, "pca", s, False), counted=False) for s in range(2)]
    write_run(tmp_path / "a", rows)
    compare = script("compare_runs")
    lines = compare.table(compare.load(str(tmp_path / "a")), "exp2").splitlines()
    body = {line.split(" |")[0].lstrip("| "): line for line in lines if line.startswith("| ")}
    assert body["**total**"].startswith("| **total** | 50.0 / - |")
    assert body["macro"].startswith("| macro | 50.0 / - |")
    assert body["paired"].startswith("| paired | idt-pca - |")


def selection_summary(pairs, methods):
    """A summary's ``paired`` block: pairs = {experiment: {candidate: candidate - idt}}."""
    paired = {e: {f"idt-{m}": {"difference": -d, "ci95": [0, 0], "scenes": 10} for m, d in cands.items()}
              for e, cands in pairs.items()}
    return {"paired": paired, "config": {"methods": ["idt", *methods]}}


def test_select_variant_takes_the_best_mean_over_experiments_and_the_earlier_on_ties():
    select = script("select_variant")
    # idt_plus: exp1 +0.10, exp2 -0.06 (mean +0.02); idt_palm +0.04, +0.04 (mean +0.04).
    s = selection_summary({"exp1": {"idt_plus": 0.10, "idt_palm": 0.04}, "exp2": {"idt_plus": -0.06, "idt_palm": 0.04}},
                          ["idt_plus", "idt_palm"])
    winner, means, _ = select.choose(s, "idt")
    assert winner == "idt_palm" and means["idt_plus"] == pytest.approx(0.02)
    # A tie goes to the candidate listed first; a winner below zero is still chosen.
    tie = selection_summary({"exp1": {"b": -0.01, "a": -0.01}}, ["a", "b"])
    assert select.choose(tie, "idt")[0] == "a"


def test_select_variant_refuses_a_run_without_the_reference_or_an_experiment():
    select = script("select_variant")
    with pytest.raises(ValueError, match="no paired differences"):
        select.choose(selection_summary({"exp1": {"a": 0.1}}, ["a"]), "pca")
    with pytest.raises(ValueError, match="exp2"):
        select.choose(selection_summary({"exp1": {"a": 0.1, "b": 0.0}, "exp2": {"b": 0.0}}, ["a", "b"]), "idt")
    # A pair with no shared scene (report writes difference None) is refused, not read as a number.
    empty = selection_summary({"exp1": {"a": 0.1}}, ["a"])
    empty["paired"]["exp1"]["idt-a"]["difference"] = None
    with pytest.raises(ValueError, match="no scene both methods attempted"):
        select.choose(empty, "idt")


FAKE_RUN = """
import os, sys, time
args = dict(a.split("=", 1) for a in sys.argv[1:])
workdir = args["--config.workdir"]
with open(os.path.join(workdir, "summary.md"), "w") as f:
    f.write("config " + args["--config"] + "\\n")
time.sleep(float(args.get("--sleep", "0")))
if "--big" in args:  # a data file over the packing limit, beside the summary
    with open(os.path.join(workdir, "attempts.npz"), "wb") as f:
        f.write(b"x" * int(args["--big"]))
"""


def test_run_evals_one_at_a_time_stops_a_run_at_the_deadline_and_skips_the_rest(tmp_path):
    """A run within the deadline ends with its rc; the one that outlasts it is stopped and
    still packed; the next, with under --min_run_s left, is skipped; a --config among the
    flags replaces configs/NAME.py."""
    fake = tmp_path / "fake_run.py"
    fake.write_text(FAKE_RUN)
    out, workroot = tmp_path / "out", tmp_path / "work"
    proc = subprocess.run(
        [sys.executable, os.path.join(ROOT, "scripts", "run_evals.py"), "--out", str(out), "--workroot", str(workroot),
         "--one_at_a_time", "--deadline_s", "6", "--min_run_s", "2",
         f"quick={fake}:--config=configs/eval_sensing.py:noise",
         f"slow={fake}:--sleep=60", f"never={fake}"],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert "quick done: rc 0" in proc.stdout
    assert "slow done: stopped at the deadline" in proc.stdout
    assert "never skipped" in proc.stdout
    assert sorted(os.listdir(out)) == ["quick.tgz", "slow.tgz"]
    with tarfile.open(out / "quick.tgz") as tar:
        summary = tar.extractfile("quick/summary.md").read().decode()
    assert summary == "config configs/eval_sensing.py:noise\n"
    with tarfile.open(out / "slow.tgz") as tar:
        assert "configs/slow.py" in tar.extractfile("slow/summary.md").read().decode()
        assert "stopped at the deadline" in tar.extractfile("slow/run.log").read().decode()


def test_run_evals_leaves_files_over_the_limit_out_of_the_tarball_and_names_them(tmp_path):
    """A device machine returns files of at most 16 MiB: a run's big data file stays behind,
    its summary and log are packed, and the output says what was left out."""
    fake = tmp_path / "fake_run.py"
    fake.write_text(FAKE_RUN)
    out = tmp_path / "out"
    limit = script("run_evals").PACK_FILE_LIMIT_BYTES
    proc = subprocess.run(
        [sys.executable, os.path.join(ROOT, "scripts", "run_evals.py"), "--out", str(out), "--workroot", str(tmp_path / "w"),
         "--one_at_a_time", f"data={fake}:--big={limit + 1}"],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert "data: left out of data.tgz" in proc.stdout and "data/attempts.npz" in proc.stdout
    with tarfile.open(out / "data.tgz") as tar:
        assert sorted(tar.getnames()) == ["data", "data/run.log", "data/summary.md"]
    assert (tmp_path / "w" / "data" / "attempts.npz").stat().st_size == limit + 1  # kept on the machine


def test_run_evals_refuses_two_runs_of_one_name(tmp_path):
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "run_evals.py"), "--out", str(tmp_path),
                           "eval_paper", "eval_paper:--config.seed=1"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "must differ" in proc.stderr


def test_run_evals_passes_a_runs_own_config_file_before_every_override():
    """ml_collections refuses ``--config.KEY`` before ``--config=FILE``: the run's own file
    goes first, then the workdir, then its other flags in their order."""
    run_evals = script("run_evals")
    name, workdir, argv = run_evals.command("t=train.py:--config.steps_per_draw=50 --config=configs/paper.py", "/w")
    assert (name, workdir) == ("t", "/w/t")
    assert argv[2:] == ["--config=configs/paper.py", "--config.workdir=/w/t", "--config.steps_per_draw=50"]
    _, _, argv = run_evals.command("eval_paper", "/w")
    assert argv[2:] == [f"--config={os.path.join(ROOT, 'configs', 'eval_paper.py')}", "--config.workdir=/w/eval_paper"]


def test_run_evals_check_parses_every_runs_flags_without_running_them(tmp_path):
    """--check: a misspelt field, a value of the wrong type and an unknown policy (here a
    methods tuple whose quotes a shell took off) are named per run before any run starts; a
    quoted tuple of registered names passes; nothing is written to --out."""
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, os.path.join(ROOT, "scripts", "run_evals.py"), "--out", str(out), "--check",
         "good=eval.py:--config=configs/eval_quick.py --config.env.camera_caster=culled",
         "typo=eval.py:--config=configs/eval_quick.py --config.env.camera_castr=culled",
         "type=eval.py:--config=configs/eval_quick.py --config.scenes=many",
         "unquoted=eval.py:--config=configs/eval_quick.py --config.methods=(idt,pca)",
         """quoted=eval.py:--config=configs/eval_quick.py '--config.methods=("idt","idt_plus")'"""],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 1, proc.stderr
    lines = proc.stdout.splitlines()
    assert [line.split(":")[0] for line in lines] == ["typo", "type", "unquoted"]
    assert "camera_castr" in lines[0] and "many" in lines[1] and "unknown policy" in lines[2]
    assert not os.listdir(out)


def test_the_device_queue_parses():
    """bench/device_queue.sh's runs are what the next device calls spend their minutes on:
    every run's flags parse against today's configs."""
    env = dict(os.environ, PATH=os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", ""))
    proc = subprocess.run(["bash", os.path.join(ROOT, "bench", "device_queue.sh"), "check"], capture_output=True, text=True,
                          timeout=300, env=env)
    assert proc.returncode == 0 and "runs' flags parse" in proc.stdout, proc.stdout + proc.stderr
