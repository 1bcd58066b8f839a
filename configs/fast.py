"""A tiny config for tests: seconds on a CPU, proves the loop, not the accuracy."""

from idt_jax import training


def get_config():
    c = training.default_config()
    c.workdir = "workdirs/fast"
    c.epochs = 2
    c.steps_per_epoch = 10
    c.log_every = 5
    c.batch_size = 32
    c.heldout_samples = 256
    c.exhaustive_every_epoch = False
    c.progress = False
    return c
