"""The GPEM of the ``idt_plus`` planner: IAF17 tiles referenced to the planned finger-tip
depth (``generator.reference="tip"``, idt_jax/datagen.py), so a neighbour reads as an
obstacle exactly when the pads would hit it, whatever its height (10-150 mm drawn).

    python train.py --config configs/idt_plus.py           # the paper's schedule, one GPU
    python train.py --config=configs/idt_plus.py:quick     # CPU-sized (bins head, 1M samples)
"""

from configs import paper, quick


def get_config(size: str = ""):
    if size not in ("", "quick"):
        raise ValueError(f"idt_plus: the argument is '' (paper-sized) or 'quick', got {size!r}")
    c = quick.get_config() if size == "quick" else paper.get_config()
    c.workdir = "workdirs/idt_plus" + ("_quick" if size else "")
    c.generator.reference = "tip"
    if size == "quick":
        c.epochs = 4
        c.batch_size = 256
        c.exhaustive_every_epoch = False
    return c
