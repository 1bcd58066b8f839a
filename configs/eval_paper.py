"""The paper's Table 3 on a GPU: protocol ``paper``, experiments 1 (``exp1``, the ten
small-r_f objects) and 2 (``exp2``, all fourteen), methods idt / maf / pca with the shipped
checkpoints, 1000 five-object scenes (5000 attempts) per experiment and method."""

from envs import evaluation


def get_config():
    c = evaluation.default_config()
    c.workdir = "workdirs/eval_paper"
    c.protocol = "paper"
    c.scenes = 1000
    c.worlds_per_device = 1000
    c.vmap_worlds = 0
    c.env.ray_chunks = 8  # bounded ray-cast memory at 1000 worlds
    return c
