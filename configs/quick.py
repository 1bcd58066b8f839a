"""CPU-sized IAF17 training: the README's main command (about 2 minutes on 2 cores).

Uses the ``bins`` head (8-way softmax): on a CPU budget of ~400k samples it reaches >= 0.99
exhaustive accuracy, where the paper's ``scalar`` head needs the full 60M-sample schedule
(configs/paper.py, under a minute on one H100) to get there.
"""

from idt_jax import training


def get_config():
    c = training.default_config()
    c.workdir = "workdirs/quick"
    c.model.head = "bins"
    c.epochs = 3
    c.steps_per_epoch = 1000
    c.log_every = 250
    c.batch_size = 128
    c.exhaustive_every_epoch = False
    return c
