"""The paper's schedule (Table 2) on the MAF9 depth tile of reference [10] (4 angles)."""

from idt_jax import training


def get_config():
    c = training.default_config()
    c.layout = "maf9"
    c.workdir = "workdirs/maf"
    return c
