"""MJX environments: the UR5 + gripper robot and the clutter grasping environment."""

import os

# MuJoCo picks its OpenGL back end when it is first imported; without a display (a server,
# CI) the default GLFW cannot open a context, EGL renders offscreen (envs/video.py).
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")


def make(name: str, **overrides):
    """``envs.make("ur5_clutter", **config_overrides)`` -> :class:`envs.clutter.ClutterEnv`."""
    if name != "ur5_clutter":
        raise ValueError(f"unknown environment {name!r}; known: ['ur5_clutter']")
    from envs import clutter

    return clutter.make(**overrides)
