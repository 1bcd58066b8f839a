"""Table 3's protocol under sensor errors, one axis or several per run (docs/results.md,
"Sensing"): the models' numbers are data of the compiled program, so a run is one
compilation (the ``enabled`` flags are compiled in: the perfect camera is ``eval_paper.py``).

    python eval.py --config=configs/eval_sensing.py:noise    # stereo depth noise, RMS disparity error
    python eval.py --config=configs/eval_sensing.py:grow     # masks shrunk / grown by k pixels
    python eval.py --config=configs/eval_sensing.py:merge    # a neighbour merged into the mask
    python eval.py --config=configs/eval_sensing.py:miss     # small objects missed
    python eval.py --config=configs/eval_sensing.py:noise,grow,merge,miss   # all four, one compilation

Several axes run one after another in one process and share its compiled program; each
axis measures what its own run would. A segmentation axis in a run that also has the depth
model on sees exact depth: the run's depth model starts with every term off (a term whose
parameter is 0, or ``shadow`` false, leaves the image as it was) and each ``noise`` level
sets all four of its terms (the D435 defaults beside the swept disparity error).
``scripts/plot_sweep.py --key`` picks each axis's levels by their field.

Scenes and seeds are ``eval_paper.py``'s (500 scenes per level: the same first 500).
"""

from configs import eval_paper
from envs import sensing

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

# The depth model's terms with every one off: exact depth through an enabled model.
DEPTH_OFF = {"subpixel": 0.0, "shadow": False, "edge_dropout": 0.0, "quantum_m": 0.0}


def get_config(axes: str = "noise"):
    names = axes.split(",")
    unknown = [a for a in names if a not in AXES]
    if unknown or len(set(names)) != len(names):
        raise ValueError(f"eval_sensing: the axis must be one of {tuple(AXES)} (comma-separated, each once), got {axes!r}")
    groups = {AXES[a][0] for a in names}
    mixed = len(groups) > 1
    c = eval_paper.get_config()
    c.workdir = f"workdirs/eval_sensing_{'_'.join(names)}"
    c.scenes = 500
    for group in groups:
        c.env[group].enabled = True  # the group keeps its other fields: each can be set on the command line
    if "miss" in names:
        c.env.segmentation_model.miss_area_px = 400
    if mixed:
        c.env.depth_model.update(DEPTH_OFF)
    d435 = sensing.DepthModel()
    sweep = []
    for axis in names:
        group, field, levels = AXES[axis]
        for level in levels:
            if mixed and group == "depth_model":
                sweep.append({group: {**{k: getattr(d435, k) for k in DEPTH_OFF}, field: level}})
            else:
                sweep.append({group: {field: level}})
    c.sweep = tuple(sweep)
    return c
