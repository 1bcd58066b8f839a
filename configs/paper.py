"""The paper's training (Table 2): IAF17, scalar head (MSE on the angle), RMSprop, lr 0.01,
30 epochs x 2000 steps x batch 1000 = 60M fresh samples. Sized for one GPU."""

from idt_jax import training


def get_config():
    return training.default_config()
