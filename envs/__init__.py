"""MJX environments: the UR5 + gripper robot and the clutter grasping environment."""


def make(name: str, **overrides):
    """``envs.make("ur5_clutter", **config_overrides)`` -> :class:`envs.clutter.ClutterEnv`."""
    if name != "ur5_clutter":
        raise ValueError(f"unknown environment {name!r}; known: ['ur5_clutter']")
    from envs import clutter

    return clutter.make(**overrides)
