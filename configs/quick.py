"""CPU-sized IAF17 training for the quickstart and CI (a few minutes on 2 cores)."""

from idt_jax import training


def get_config():
    c = training.default_config()
    c.workdir = "workdirs/quick"
    c.epochs = 3
    c.steps_per_epoch = 400
    c.log_every = 100
    c.batch_size = 128
    c.exhaustive_every_epoch = False
    return c
