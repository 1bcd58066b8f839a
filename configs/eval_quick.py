"""A CPU-sized evaluation (the README's evaluation command): a few small scenes per
experiment, the three shipped methods, protocol ``paper``. Worlds run one by one
(``vmap_worlds = 1``): XLA's CPU backend compiles vmapped MJX steps very slowly."""

from envs import evaluation


def get_config():
    c = evaluation.default_config()
    c.workdir = "workdirs/eval_quick"
    c.scenes = 2
    c.worlds_per_device = 2
    c.vmap_worlds = 1
    c.figure_scenes = 2
    c.env.num_objects = 3
    c.env.image_width = 160
    c.env.image_height = 120
    return c
