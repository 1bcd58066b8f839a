"""VGN-style clutter removal (protocol ``clear``) on a GPU, both object sets, the three
methods, 1000 scenes each; plus a depth-noise sweep when run with
``--config.sweep='({"depth_noise_std_m": 0.0}, {"depth_noise_std_m": 0.002})'``."""

from envs import evaluation


def get_config():
    c = evaluation.default_config()
    c.workdir = "workdirs/eval_clear"
    c.protocol = "clear"
    c.scenes = 1000
    c.worlds_per_device = 1000
    c.vmap_worlds = 0
    c.env.ray_chunks = 8  # bounded ray-cast memory at 1000 worlds
    return c
