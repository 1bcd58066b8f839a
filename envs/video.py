"""Short clips of grasp attempts, for looking at failures before reading tables.

The clips show the evaluated attempts themselves: with ``videos`` > 0 the evaluation's
compiled program records ``qpos`` after every control step of every attempt
(``record=True`` of the protocols' episode functions), :class:`TrialPicker` picks the
trials to film as their rows arrive, and each picked attempt's steps are set into a C
MuJoCo model of its world (:meth:`ClutterEnv.mj_model`) and rendered with MuJoCo's
offscreen renderer. Headless machines render through EGL: ``MUJOCO_GL=egl`` must be set
before ``mujoco`` is first imported (``envs`` sets it when no display is named).

Frame layout: two views side by side, both aimed at the tool centre point where the
fingers dwell before closing: across the closing line (both pads in view, the gap to the
target's sides) and along it from above (the neighbours a pad would land on).
"""

from __future__ import annotations

import numpy as np

# Reasons of commanded attempts that end without a grasp (the arm moved: worth filming).
FAILURES = ("blocked", "missed", "slipped", "no_target")
# Trial reasons of counted attempts whose arm never moved: no valid grasp, no IK solution,
# undone physics (also the trial rows' test for "commanded", envs/evaluation.py).
ARM_NEVER_MOVED = ("invalid_grasp", "unreachable", "physics_error")
# Nothing to film: those, and a target on the table that no pixel showed.
NOT_FILMED = ARM_NEVER_MOVED + ("not_visible",)


class TrialPicker:
    """Picks, from trial rows offered in order, each method's first ``k`` attempts and, per
    method, the first ``k`` of each failure reason (:data:`FAILURES`). Attempts where the
    arm never moved (:data:`NOT_FILMED`) are passed over."""

    def __init__(self, k: int):
        if isinstance(k, bool) or int(k) != k or k < 0:
            raise ValueError(f"videos must be an integer >= 0, got {k!r}")
        self.k = int(k)
        self._counts: dict = {}

    def offer(self, row) -> list:
        """-> the labels the row is picked under (``"first"`` and/or its reason), [] if none."""
        if not row["counted"] or row["reason"] in NOT_FILMED:
            return []
        labels = []
        for label in ("first", row["reason"] if row["reason"] in FAILURES else None):
            key = (row["method"], label)
            if label is not None and self._counts.get(key, 0) < self.k:
                self._counts[key] = self._counts.get(key, 0) + 1
                labels.append(label)
        return labels


def choose_trials(rows, k: int):
    """:class:`TrialPicker` over ``rows`` -> list of (labels, row), each picked row once."""
    picker = TrialPicker(k)
    return [(labels, r) for r in rows if (labels := picker.offer(r))]


def _views(model, data, site: int, tcp_dwell_qpos):
    """Two free cameras aimed at the TCP's dwell pose: across and along the closing line."""
    import mujoco

    data.qpos[:] = tcp_dwell_qpos
    mujoco.mj_forward(model, data)
    lookat = data.site_xpos[site].copy()
    closing = data.site_xmat[site].reshape(3, 3)[:, 0]  # the TCP frame's x: the closing direction
    yaw = np.degrees(np.arctan2(closing[1], closing[0]))
    cams = []
    for azimuth, elevation, distance in ((yaw + 90.0, -18.0, 0.42), (yaw, -55.0, 0.5)):
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = lookat
        cam.azimuth, cam.elevation, cam.distance = azimuth, elevation, distance
        cams.append(cam)
    return cams


def render_attempt(model, qpos, tcp_site: int, dwell_index: int, stride: int = 1, width: int = 320, height: int = 240,
                   caption: str = ""):
    """Frames of one recorded attempt.

    ``model``: the world's ``mujoco.MjModel`` (its qpos layout is the recording's);
    ``qpos``: (steps, nq) after each control step; ``tcp_site``: the TCP site id;
    ``dwell_index``: the step where the fingers dwell at the grasp depth (the cameras aim
    there); every ``stride``-th step is drawn. -> uint8 (frames, height, 2 * width, 3),
    frames = ceil(steps / stride): two views side by side, a progress bar along the
    bottom edge (time through the attempt) and ``caption`` in the top left corner.
    """
    import mujoco

    qpos = np.asarray(qpos, np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ValueError(f"qpos must be (steps, nq={model.nq}), got {qpos.shape}")
    if not np.all(np.isfinite(qpos)):
        raise ValueError("qpos holds NaN or inf: the attempt's physics failed, there is nothing to draw")
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    data = mujoco.MjData(model)
    cams = _views(model, data, tcp_site, qpos[min(max(dwell_index, 0), len(qpos) - 1)])
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # no GL context: name the fix, not the driver's message alone
        raise RuntimeError(
            f"MuJoCo's renderer could not start ({e}); on a machine without a display set MUJOCO_GL=egl "
            "(or osmesa) before mujoco is first imported"
        ) from e
    frames = []
    steps = range(0, len(qpos), stride)
    try:
        for n, i in enumerate(steps):
            data.qpos[:] = qpos[i]
            mujoco.mj_forward(model, data)
            views = []
            for cam in cams:
                renderer.update_scene(data, camera=cam)
                views.append(renderer.render())
            frame = np.concatenate(views, axis=1)
            bar = int(round(frame.shape[1] * (n + 1) / len(steps)))
            frame[-4:, :bar] = 255
            frames.append(frame)
    finally:
        renderer.close()
    frames = np.stack(frames)
    if caption:
        frames = _captioned(frames, caption)
    return frames


def _captioned(frames, text):
    from PIL import Image, ImageDraw

    out = []
    for f in frames:
        image = Image.fromarray(f)
        ImageDraw.Draw(image).text((6, 4), text, fill=(255, 255, 255))
        out.append(np.asarray(image))
    return np.stack(out)


def write_gif(path: str, frames, frame_s: float):
    """Writes ``frames`` (n, h, w, 3) uint8 as a looping GIF, ``frame_s`` seconds a frame
    (GIF counts in hundredths: rounded, at least 0.02 s). Pillow folds a frame identical
    to the one before it into that one (adding its time); :func:`render_attempt`'s progress
    bar keeps its frames distinct."""
    from PIL import Image

    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8 or len(frames) == 0:
        raise ValueError(f"frames must be (n >= 1, h, w, 3) uint8, got {frames.shape} {frames.dtype}")
    images = [Image.fromarray(f) for f in frames]
    duration_ms = max(20, int(round(frame_s * 100)) * 10)
    images[0].save(path, save_all=True, append_images=images[1:], duration=duration_ms, loop=0)


def gif_frames(path: str) -> int:
    """The number of frames a GIF decodes to."""
    from PIL import Image, ImageSequence

    with Image.open(path) as image:
        return sum(1 for _ in ImageSequence.Iterator(image))
