"""Table 3's protocol under sensor errors, one axis per run (docs/results.md, "Sensing"):
the models' numbers are data of the compiled program, so each axis is one compilation
(the ``enabled`` flags are compiled in: the perfect camera is ``eval_paper.py``).

    python eval.py --config=configs/eval_sensing.py:noise    # stereo depth noise, RMS disparity error
    python eval.py --config=configs/eval_sensing.py:grow     # masks shrunk / grown by k pixels
    python eval.py --config=configs/eval_sensing.py:merge    # a neighbour merged into the mask
    python eval.py --config=configs/eval_sensing.py:miss     # small objects missed

Scenes and seeds are ``eval_paper.py``'s (500 scenes per level: the same first 500).
"""

from configs import eval_paper

# Each axis: the model it enables and its levels (one sweep setting each).
AXES = {
    # RMS disparity error in pixels (Intel's D400 tuning guide: 0.08 typical, 0.05-0.1); the
    # rest of the D435 model (shadow, edge dropout, 1 mm units) stays at its defaults.
    "noise": ("depth_model", "subpixel", (0.0, 0.05, 0.08, 0.12, 0.2)),
    "grow": ("segmentation_model", "grow_px", (-2, -1, 0, 1, 2)),
    "merge": ("segmentation_model", "merge_prob", (0.0, 0.1, 0.25, 0.5, 1.0)),
    # Objects under 400 pixels at 320 x 240 (about a 5 x 5 cm top from 0.6 m) are "small".
    "miss": ("segmentation_model", "miss_prob", (0.0, 0.1, 0.25, 0.5)),
}


def get_config(axis: str = "noise"):
    if axis not in AXES:
        raise ValueError(f"eval_sensing: the axis must be one of {tuple(AXES)}, got {axis!r}")
    group, field, levels = AXES[axis]
    c = eval_paper.get_config()
    c.workdir = f"workdirs/eval_sensing_{axis}"
    c.scenes = 500
    c.env[group].enabled = True  # the group keeps its other fields: each can be set on the command line
    if axis == "miss":
        c.env[group].miss_area_px = 400
    c.sweep = tuple({group: {field: level}} for level in levels)
    return c
