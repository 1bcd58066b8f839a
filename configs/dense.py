"""The ``ggcnn`` network trained on grasps executed in the clutter env (envs/grasp_data.py,
idt_jax/dense.py): first the attempts are generated (on the device; written to
``<workdir>/attempts.npz``), then the network trains on them.

    python train.py --config configs/dense.py            # 1M attempts, one GPU
    python train.py --config=configs/dense.py:quick      # CPU-sized (~11 minutes on 2 cores; a weak network)
    python train.py --config configs/dense.py --config.data_path=workdirs/dense/attempts.npz  # retrain only
"""

import ml_collections

from envs import grasp_data
from idt_jax import dense_training

SIZES = ("", "quick", "fast")


def get_config(size: str = ""):
    if size not in SIZES:
        raise ValueError(f"dense: the argument is one of {SIZES} ('' = GPU-sized), got {size!r}")
    c = ml_collections.ConfigDict()
    c.kind = "dense"  # train.py: the dense network, not a GPEM
    c.workdir = "workdirs/dense" + (f"_{size}" if size else "")
    c.data = grasp_data.default_config()
    c.data_path = ""  # an attempts.npz of an earlier run: train on it, generate nothing
    c.train = dense_training.default_config()
    if size == "":
        # 262,144 scenes x 4 attempts = 1,048,576 attempts; 4,096 worlds per vmapped call.
        c.data.scenes = 262144
        c.data.worlds_per_call = 4096
        c.data.vmap_worlds = 0
        # 4,096 worlds x 76,800 rays tested against every seen geom at once asked XLA for
        # 214 GiB on an H100; the culled caster (eval_paper.py's: each 8 x 8 px tile tested
        # only against the geoms it can hit, the same images within 1 mm) in 40 passes of its
        # 1,200 tiles casts fewer rays per pass than eval_paper.py (tests/test_configs.py).
        c.data.env.camera_caster = "culled"
        c.data.env.ray_chunks = 40
        c.train.batch_size = 512
        c.train.steps = 20000
        c.train.log_every = 1000
    elif size == "quick":
        # 128 attempts: about 8.5 minutes of MJX-JAX physics and compilation on 2 CPU cores
        # (~4 s an attempt), then 500 steps of ~0.24 s (bench/results/2026-12-25_cpu_dense_quick/); proves the pipeline, not the network.
        c.data.scenes = 32
        c.data.worlds_per_call = 16
        c.train.batch_size = 64
        c.train.steps = 500
        c.train.log_every = 100
        c.train.heldout_fraction = 0.25
    else:  # fast: the tests' size
        c.data.scenes = 2
        c.data.attempts_per_scene = 2
        c.data.worlds_per_call = 2
        c.train.batch_size = 4
        c.train.steps = 4
        c.train.log_every = 2
        c.train.heldout_fraction = 0.5
    return c
