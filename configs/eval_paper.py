"""The paper's Table 3 on a GPU: protocol ``paper``, experiments 1 (``exp1``, the ten
small-r_f objects) and 2 (``exp2``, all fourteen), methods idt / maf / pca with the shipped
checkpoints, 1000 five-object scenes (5000 attempts) per experiment and method.

All 6,000 worlds (2 experiments x 3 methods x 1000 scenes) go to the device in one call,
and the camera is the culled caster (each ray tested only against the geoms whose boxes it
can meet; pixel for pixel the ``mjx.ray`` image, tests/test_raycast.py). On one H200 with
MJX-Warp: 31.2 s with the compilation caches warm, 170 s on a fresh machine
(docs/benchmarks.md, "Evaluation wall time")."""

from envs import evaluation


def get_config():
    c = evaluation.default_config()
    c.workdir = "workdirs/eval_paper"
    c.protocol = "paper"
    c.scenes = 1000
    c.worlds_per_device = 6000
    c.vmap_worlds = 0
    c.env.ray_chunks = 48  # rays per pass as 1000 worlds at 8 chunks: bounded ray-cast memory
    c.env.camera_caster = "culled"
    return c
