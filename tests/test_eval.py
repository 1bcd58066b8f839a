"""eval.py's engine on CPU: tiny paper- and clear-protocol runs through the real MJX env,
summary invariants, determinism, and the same scenes and trials on 4 (forced) CPU devices
as on 1."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from envs import evaluation, report, video
from idt_jax import model_files

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def tiny_config(workdir, protocol="paper"):
    c = evaluation.default_config()
    c.workdir = str(workdir)
    c.protocol = protocol
    c.methods = ("pca",)
    c.experiments = ("exp1",)
    c.scenes = 2
    c.worlds_per_device = 1  # the same per-device batch on 1 and 4 devices
    c.vmap_worlds = 1
    c.figure_scenes = 0
    c.env.num_objects = 3  # dense enough for neighbours; every attempt costs seconds of CPU physics
    c.env.image_width = 64
    c.env.image_height = 48
    c.videos = 2  # every run here records its attempts' motion (one compiled runner for all)
    c.video_size = (64, 48)
    return c


FOUR_DEVICES = """
import json, sys
sys.path.insert(0, {root!r}); sys.path.insert(0, {tests!r})
import jax
from envs import evaluation
from test_eval import tiny_config
assert jax.device_count() == 4, jax.devices()
c = tiny_config({workdir!r})
# Two methods x 2 scenes = 4 worlds: one call, one world per device, two cells mixed in it.
c.methods = ("pca", "maf")
c.scenes = 2
c.videos = 0  # the in-process run films; this one records no motion and renders no clips (~35 s of CPU)
evaluation.run(c, progress_bar=False)
"""


@pytest.fixture(scope="module")
def four_device_run(tmp_path_factory):
    """Started first so it compiles on the second core while this process works. Its pca
    cell is the in-process run's (same keys); its maf cell shares the call."""
    workdir = tmp_path_factory.mktemp("four_devices")
    flags = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    env = dict(os.environ, XLA_FLAGS=flags.strip(), JAX_PLATFORMS="cpu")
    code = FOUR_DEVICES.format(root=ROOT, tests=os.path.join(ROOT, "tests"), workdir=str(workdir))
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    yield proc, workdir
    if proc.poll() is None:
        proc.kill()


def read_trials(workdir):
    with open(os.path.join(workdir, "trials.jsonl")) as f:
        return [json.loads(line) for line in f]


def check_rate(e):
    assert 0 <= e["successes"] <= e["trials"]
    assert 0.0 <= e["success_rate"] <= 1.0
    lo, hi = e["ci95"]
    assert 0.0 <= lo <= e["success_rate"] <= hi <= 1.0
    if e["trials"]:
        assert e["success_rate"] == pytest.approx(e["successes"] / e["trials"])


def assert_same_scenes(rows, reference):
    """The rows attempt the reference's scenes, each slot at most once, and a slot that both
    attempt holds the same object (the same scene was drawn)."""
    objects = {(r["scene"], r["slot"]): r["object"] for r in reference}
    assert {r["scene"] for r in rows} == {r["scene"] for r in reference}
    for scene in {r["scene"] for r in rows}:
        slots = [r["slot"] for r in rows if r["scene"] == scene]
        assert len(slots) == len(set(slots)), (scene, slots)
    for r in rows:
        assert objects.get((r["scene"], r["slot"]), r["object"]) == r["object"], r


FIRST_VIEWS = {}  # grasps.png's scenes of the paper run, as grasp_figure got them


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory, four_device_run):
    workdir = tmp_path_factory.mktemp("paper")
    c = tiny_config(workdir)
    c.figure_scenes = 2
    real = evaluation.grasp_figure

    def keeping_the_views(env, config, path, rows, first_views):
        FIRST_VIEWS.update(first_views)
        return real(env, config, path, rows, first_views)

    evaluation.grasp_figure = keeping_the_views
    try:
        return c, evaluation.run(c, progress_bar=False)
    finally:
        evaluation.grasp_figure = real


@pytest.mark.slow
def test_paper_protocol_summary_and_trials(paper_run):
    c, result = paper_run
    summary = json.load(open(os.path.join(c.workdir, "summary.json")))
    rows = read_trials(c.workdir)
    e = summary["experiments"]["exp1"]["pca"]
    check_rate(e)
    # summary.json is written last and times the files before it (the figures included).
    assert 0 < summary["outputs_s"] < summary["wall_s"]
    # It names the shipped weights the learned policies ran with, by their SHA-256.
    assert summary["weights"]["iaf17"]["sha256"] == json.load(open(model_files.WEIGHTS_DIR / "iaf17.json"))["sha256"]
    assert os.path.getmtime(os.path.join(c.workdir, "summary.json")) >= os.path.getmtime(os.path.join(c.workdir, "success.png"))
    # Each of the 2 scenes' 3 objects is attempted at most once (never twice).
    assert e["scenes"] == 2
    per_scene = {}
    for r in rows:
        per_scene.setdefault(r["scene"], []).append(r["slot"])
    for slots in per_scene.values():
        assert len(slots) == len(set(slots)) <= 3
    counted = [r for r in rows if r["placement_ok"] and r["counted"]]
    assert e["trials"] == len(counted) >= 4  # an object knocked off the table is not attempted
    assert e["successes"] == sum(r["success"] for r in counted)
    assert sum(o["trials"] for o in e["per_object"].values()) == e["trials"]
    for o in e["per_object"].values():
        check_rate(o)
    assert sum(e["reasons"].values()) == e["trials"]
    # No NaN over these 6 attempts in dense scenes (0 here). MJX went NaN in ~1.7% of the
    # GPU evaluation's attempts; the env undoes those and reports physics_error, so a
    # different CPU's float rounding could produce one: allowed, but never a NaN in a row.
    assert e["physics_errors"] <= 1
    # A target on the table that no pixel shows is not attempted, only totalled.
    hidden = [r for r in rows if r["reason"] == "not_visible"]
    assert e["not_visible"] == len(hidden) and not any(r["counted"] for r in hidden)
    for r in rows:
        assert all(np.isfinite(v) for v in r["grasp"].values())
        assert len(r["tcp_xyz"]) == 3 and all(np.isfinite(r["tcp_xyz"]))
    assert {r["object"] for r in rows} <= set(evaluation.objects.OBJECT_SETS["exp1"])
    md = open(os.path.join(c.workdir, "summary.md")).read()
    assert "| **total** |" in md and "**69** |" in md  # the paper's exp1 PCA total beside ours
    # Statistics a reviewer asks for: the scene-clustered interval and the ground-truth pad
    # check of every commanded attempt.
    lo, hi = e["ci95_scenes"]
    assert 0.0 <= lo <= e["success_rate"] <= hi <= 1.0
    assert 0 <= e["macro_success_rate"] <= 1
    commanded = [r for r in counted if r["reason"] not in ("invalid_grasp", "unreachable")]
    assert all(isinstance(r["pads_free"], bool) for r in commanded)
    assert e["pads_checked"] == len(commanded)
    # MJX's JAX solver does not report its iterations: the trials say "not measured".
    assert all(r["solver_limit_steps"] is None for r in rows) and "solver_limit" not in e
    assert all(r["overflow_steps"] is None for r in rows) and "overflow" not in e
    assert os.path.getsize(os.path.join(c.workdir, "success.png")) > 1000
    # grasps.png draws each scene as first observed: the objects its trials name, at rest on
    # the table (the host's rays see them, no compiled observation).
    assert os.path.getsize(os.path.join(c.workdir, "grasps.png")) > 1000 and sorted(FIRST_VIEWS) == [0, 1]
    env = evaluation.make_env(c)
    for r in (r for r in rows if r["slot"] >= 1):
        slot_object, qpos = FIRST_VIEWS[r["scene"]]
        assert env.object_names[slot_object[r["slot"] - 1]] == r["object"] and np.all(np.isfinite(qpos))
    firsts = [r for r in rows if r["attempt"] == 0 and r["counted"]]  # their targets were in the first view
    for r in firsts:
        _, seg = env.host_observe(*FIRST_VIEWS[r["scene"]])
        assert r["slot"] in set(np.unique(seg)), r
    assert firsts
    # Where the wall time went: one compilation, then device calls, gathers and trial rows.
    t = summary["timings"]
    assert t["calls"] == 2 and t["compile_s"] > 0 and t["device_s"] > 0 and t["rows_s"] >= 0
    assert t["setup_s"] > 0
    assert t["setup_s"] + t["compile_s"] + t["device_s"] + t["gather_s"] + t["rows_s"] <= summary["wall_s"]
    assert "compiling" in md


@pytest.mark.slow
def test_clips_show_the_evaluated_attempts(paper_run):
    """videos=2: each method's first 2 attempts and first 2 of each failure reason, as GIFs of
    every 5th control step; the recorded motion is the evaluated attempt's own (the TCP
    dwells at the trial's commanded grasp point)."""
    import mujoco

    c, result = paper_run
    out = os.path.join(c.workdir, "videos")
    index = json.load(open(os.path.join(out, "index.json")))
    assert index == result["videos"] == json.load(open(os.path.join(c.workdir, "summary.json")))["videos"]
    rows = read_trials(c.workdir)
    expected = [(labels, r["scene"], r["attempt"]) for labels, r in video.choose_trials(rows, 2)]
    assert expected and [(e["labels"], e["scene"], e["attempt"]) for e in index] == expected
    env = evaluation.make_env(c)
    s = env.schedule
    dt = float(env.model.opt.timestep) * s.control_substeps
    n_control = int(round(s.phase_ends()[-1] / dt))
    dwell = s.last_dwell_step(dt)
    motion = np.load(os.path.join(out, "motion.npz"))
    for e in index:
        assert video.gif_frames(os.path.join(out, e["file"])) == e["frames"] == math.ceil(n_control / 5)
        qpos = motion[e["file"] + ":qpos"]
        assert qpos.shape == (n_control, env.model.nq) and np.all(np.isfinite(qpos))
        row = next(r for r in rows if (r["scene"], r["attempt"]) == (e["scene"], e["attempt"]))
        if row["reason"] != "blocked":  # a protective stop halts above the grasp point
            model = env.mj_model(motion[e["file"] + ":slot_object"])
            data = mujoco.MjData(model)
            data.qpos[:] = qpos[dwell]
            mujoco.mj_forward(model, data)
            err = np.linalg.norm(data.site_xpos[env.handles.tcp_site] - np.asarray(row["tcp_xyz"]))
            assert err < 0.003, (e, err)


@pytest.mark.slow
def test_sweep_reruns_the_same_trials_and_writes_one_summary_per_setting(paper_run, tmp_path):
    """A sweep of two settings: the same config again and another arm model (the arm is
    data, so both reuse the run above's compiled runner: no new compilation). The first
    setting's trials are the run's, row for row (one scene: scene 0's key is the same at any
    scene count); the position-controlled arm is never ``blocked``."""
    c, _ = paper_run
    sweep = tiny_config(tmp_path)
    sweep.scenes = 1
    sweep.videos = 1  # still the recording runner (compiled above); fewer clips drawn
    sweep.sweep = ({}, {"schedule": {"stop": "none"}})
    runners = len(evaluation._RUNNERS)
    result = evaluation.run(sweep, progress_bar=False)
    assert len(evaluation._RUNNERS) == runners  # nothing compiled
    assert [s["setting"] for s in result["settings"]] == [{}, {"schedule": {"stop": "none"}}]
    rows = read_trials(tmp_path)
    again = [r for r in rows if r["setting"] == 0]
    assert again and again == [r for r in read_trials(c.workdir) if r["scene"] == 0]
    no_stop = [r for r in rows if r["setting"] == 1]
    # The same scene and first target; the later attempts follow the first one's physics
    # (either arm can shove a target off the table, which then is not attempted), so they
    # are checked as the same scene's objects only.
    order = lambda rows: [(r["scene"], r["attempt"], r["slot"], r["object"]) for r in rows]
    assert order(no_stop)[0] == order(again)[0]
    assert_same_scenes(no_stop, again)
    assert all(r["reason"] != "blocked" for r in no_stop)
    md = open(os.path.join(tmp_path, "summary.md")).read()
    assert "## Sweep" in md and "schedule.stop=none" in md
    assert result["complete"] and json.load(open(os.path.join(tmp_path, "summary.json")))["complete"]


@pytest.mark.slow
def test_a_sweep_stopped_midway_keeps_its_finished_settings(paper_run, tmp_path, monkeypatch):
    """The second setting of three fails (as a time limit or a crash would stop it): the
    first setting's summary and trials are on disk, marked incomplete."""
    c, _ = paper_run
    sweep = tiny_config(tmp_path)
    sweep.scenes = 1
    sweep.videos = 1  # still the recording runner (compiled above); fewer clips drawn
    sweep.sweep = ({}, {"schedule": {"stop": "none"}}, {})
    real = evaluation.evaluate_setting

    def stops_at_the_second(config, setting, index, *args, **kwargs):
        if index == 1:
            raise RuntimeError("stopped")
        return real(config, setting, index, *args, **kwargs)

    monkeypatch.setattr(evaluation, "evaluate_setting", stops_at_the_second)
    with pytest.raises(RuntimeError, match="stopped"):
        evaluation.run(sweep, progress_bar=False)
    summary = json.load(open(os.path.join(tmp_path, "summary.json")))
    assert summary["complete"] is False
    assert [s["setting"] for s in summary["settings"]] == [{}]
    rows = read_trials(tmp_path)
    assert rows and {r["setting"] for r in rows} == {0}
    assert rows == [r for r in read_trials(c.workdir) if r["scene"] == 0]
    assert summary["trials"] == len(rows)
    assert "Incomplete" in open(os.path.join(tmp_path, "summary.md")).read()
    assert not os.path.exists(os.path.join(tmp_path, "success.png"))


@pytest.mark.slow
def test_four_devices_give_the_same_trials(paper_run, four_device_run):
    """4 devices, one call holding the pca and maf cells' scenes: each scene's first pca
    attempt is the 1-device run's; both methods attempt the same scenes' objects, first
    targets alike."""
    c, _ = paper_run
    proc, workdir = four_device_run
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out[-3000:]
    summary = json.load(open(os.path.join(workdir, "summary.json")))
    assert summary["timings"]["calls"] == 1  # 2 cells x 2 scenes on 4 devices: one call
    one = read_trials(c.workdir)
    rows = read_trials(workdir)
    four = [r for r in rows if r["method"] == "pca"]
    maf = [r for r in rows if r["method"] == "maf"]
    # The same scenes and first targets, for both methods.
    firsts = lambda rows: sorted((r for r in rows if r["attempt"] == 0), key=lambda r: r["scene"])
    target = lambda rows: [(r["scene"], r["slot"], r["object"]) for r in firsts(rows)]
    assert target(four) == target(one) == target(maf)
    # Every scene's first attempt sees the same settled scene up to float rounding (XLA
    # compiles the 4-device program differently), so plans the same grasp and ends the same
    # way. Later attempts follow physics that contacts make chaotic: the rounding can change
    # their outcomes and even which targets are left (a shoved object may leave the table:
    # on one CPU model all 3 later attempts of these 3-object scenes ended differently, on
    # another one target was not attempted at all), so they are checked as the same
    # scenes' objects only.
    assert_same_scenes(four, one)
    assert_same_scenes(maf, one)
    for a, b in zip(firsts(four), firsts(one), strict=True):
        assert abs(a["grasp"]["u"] - b["grasp"]["u"]) < 0.5 and abs(a["grasp"]["v"] - b["grasp"]["v"]) < 0.5, (a, b)
        assert abs(a["grasp"]["width"] - b["grasp"]["width"]) < 0.002, (a, b)
        assert (a["success"], a["reason"]) == (b["success"], b["reason"]), (a, b)


def test_wilson_interval_reference():
    # Reference values: 95% Wilson interval of 95/100 and 0/10 (z = 1.96).
    lo, hi = report.wilson_interval(95, 100)
    assert (lo, hi) == pytest.approx((0.8882, 0.9785), abs=5e-4)
    assert report.wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=5e-4)
    assert report.wilson_interval(0, 0) == (0.0, 1.0)


@pytest.mark.slow
def test_bad_eval_configs(tmp_path):
    c = tiny_config(tmp_path)
    c.methods = ("no_such_policy",)
    with pytest.raises(ValueError, match="unknown policy"):
        evaluation.run(c, progress_bar=False)
    for bad in ({"videos": -1}, {"videos": True}, {"video_size": (1280, 720)}, {"video_size": (64,)}):
        c = tiny_config(tmp_path)
        c.update(bad)
        with pytest.raises(ValueError, match="video"):
            evaluation.run(c, progress_bar=False)
    c = tiny_config(tmp_path)
    c.protocol = "marathon"
    with pytest.raises(ValueError, match="unknown protocol"):
        evaluation.run(c, progress_bar=False)
    c = tiny_config(tmp_path)
    c.experiments = ("exp9",)
    with pytest.raises(ValueError, match="unknown object set"):
        evaluation.run(c, progress_bar=False)


def test_a_registered_policy_plans_on_a_depth_image(tmp_path, monkeypatch):
    # The README's example policy, imported the way eval.py's policy_modules does.
    (tmp_path / "my_policies_for_test.py").write_text(
        "from idt_jax import planner, policies\n"
        "@policies.register('tallest_pca')\n"
        "def tallest_pca(context):\n"
        "    def policy(depth, segmentation, key):\n"
        "        g = planner.plan_scene(depth, segmentation, method='pca', config=context.planner_config,\n"
        "                               max_objects=context.max_objects)\n"
        "        return policies.best_of(g.replace(quality=-g.depth))\n"
        "    return policy\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    import jax

    from idt_jax import planner, policies

    importlib.import_module("my_policies_for_test")
    assert "tallest_pca" in policies.names() and {"idt", "maf", "pca"} <= set(policies.names())
    cfg = planner.PlannerConfig().for_camera(planner.Intrinsics().scaled(160, 120))
    policy = policies.make("tallest_pca", policies.PolicyContext(cfg, 3))
    depth = np.full((120, 160), 0.65, np.float32)
    seg = np.zeros((120, 160), np.int32)
    depth[50:70, 30:45], seg[50:70, 30:45] = 0.60, 1  # 5 cm tall
    depth[40:60, 100:112], seg[40:60, 100:112] = 0.57, 2  # 8 cm tall: chosen
    g = jax.jit(policy)(depth, seg, jax.random.PRNGKey(0))
    assert bool(g.valid) and 100 <= float(g.u) <= 112 and 40 <= float(g.v) <= 60
    with pytest.raises(ValueError, match="already registered"):
        policies.register("pca")(lambda context: None)
