"""Clips of attempts (envs/video.py): which trials are filmed, the renderer on a small C MuJoCo
model (a box falling past a site), the GIF round trip and bad input. The evaluation's own
clips (the recorded MJX attempts) are checked in test_eval.py."""

import math

import mujoco
import numpy as np
import pytest

from envs import video

XML = """
<mujoco>
  <worldbody>
    <light pos="0 0 1"/>
    <geom type="plane" size="0.5 0.5 0.01" rgba="0.8 0.8 0.8 1"/>
    <site name="tcp" pos="0 0 0.1" size="0.01"/>
    <body name="box" pos="0 0 0.3"><freejoint/><geom type="box" size="0.03 0.03 0.03" rgba="0.8 0.2 0.1 1"/></body>
  </worldbody>
</mujoco>
"""


def row(method, reason, scene, attempt, counted=True):
    return dict(method=method, reason=reason, scene=scene, attempt=attempt, counted=counted, experiment="exp1")


def test_picker_takes_the_first_k_per_method_and_per_failure_reason():
    rows = [
        row("idt", "ok", 0, 0),
        row("idt", "invalid_grasp", 0, 1),  # the arm never moved: not filmed
        row("idt", "blocked", 0, 2),
        row("idt", "blocked", 1, 0),
        row("idt", "slipped", 1, 1),
        row("idt", "blocked", 1, 2),
        row("pca", "missed", 0, 0, counted=False),  # not counted: not filmed
        row("pca", "missed", 0, 1),
    ]
    chosen = video.choose_trials(rows, 2)
    got = [(labels, r["method"], r["scene"], r["attempt"]) for labels, r in chosen]
    assert got == [
        (["first"], "idt", 0, 0),
        (["first", "blocked"], "idt", 0, 2),
        (["blocked"], "idt", 1, 0),
        (["slipped"], "idt", 1, 1),
        (["first", "missed"], "pca", 0, 1),
    ]
    assert video.choose_trials(rows, 0) == []
    with pytest.raises(ValueError, match="videos"):
        video.TrialPicker(-1)
    with pytest.raises(ValueError, match="videos"):
        video.TrialPicker(1.5)


@pytest.fixture(scope="module")
def falling_box():
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    qpos = []
    for _ in range(24):
        for _ in range(10):
            mujoco.mj_step(model, data)
        qpos.append(data.qpos.copy())
    return model, np.stack(qpos)


def test_render_and_gif_round_trip(falling_box, tmp_path):
    model, qpos = falling_box
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    frames = video.render_attempt(model, qpos, site, dwell_index=5, stride=5, width=64, height=48, caption="box")
    assert frames.shape == (math.ceil(len(qpos) / 5), 48, 128, 3) and frames.dtype == np.uint8
    # The box falls: the views change over the clip (not one picture repeated).
    assert np.abs(frames[0, :-4].astype(int) - frames[-1, :-4].astype(int)).mean() > 1.0
    # The progress bar along the bottom grows to the full width.
    assert np.all(frames[-1, -4:] == 255) and not np.all(frames[0, -4:] == 255)
    path = str(tmp_path / "box.gif")
    video.write_gif(path, frames, 0.04)
    assert video.gif_frames(path) == len(frames)


def test_bad_input_is_refused(falling_box, tmp_path):
    model, qpos = falling_box
    with pytest.raises(ValueError, match="nq"):
        video.render_attempt(model, qpos[:, :3], 0, 0)
    bad = qpos.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        video.render_attempt(model, bad, 0, 0)
    with pytest.raises(ValueError, match="stride"):
        video.render_attempt(model, qpos, 0, 0, stride=0)
    with pytest.raises(ValueError, match="uint8"):
        video.write_gif(str(tmp_path / "x.gif"), np.zeros((2, 4, 4, 3), np.float32), 0.04)
