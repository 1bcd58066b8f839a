"""Table 3's protocol under sensor errors, one axis or several per run (docs/results.md,
"Sensing"): the models' numbers are data of the compiled program, so a run is one
compilation (the ``enabled`` flags are compiled in: the perfect camera is ``eval_paper.py``).

    python eval.py --config=configs/eval_sensing.py:noise    # stereo depth noise, RMS disparity error
    python eval.py --config=configs/eval_sensing.py:grow     # masks shrunk / grown by k pixels
    python eval.py --config=configs/eval_sensing.py:merge    # a neighbour merged into the mask
    python eval.py --config=configs/eval_sensing.py:miss     # small objects missed
    python eval.py --config=configs/eval_sensing.py:noise,grow,merge,miss   # all four, one compilation
    python eval.py --config=configs/eval_sensing.py:noise=0.2,grow=1           # single levels of axes

An item ``AXIS=LEVEL`` runs only that level of the axis (one of the axis's levels below);
items of one axis may repeat with different levels, a bare ``AXIS`` runs all its levels.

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
from idt_jax import camera

# Each axis: the model it enables and its levels (one sweep setting each).
AXES = {
    # RMS disparity error in pixels (Intel's D400 tuning guide: 0.08 typical, 0.05-0.1); the
    # rest of the D435 model (shadow, edge dropout, 1 mm units) stays at its defaults.
    "noise": ("depth_model", "subpixel", (0.0, 0.05, 0.08, 0.12, 0.2)),
    "grow": ("segmentation_model", "grow_px", (-2, -1, 0, 1, 2)),
    "merge": ("segmentation_model", "merge_prob", (0.0, 0.1, 0.25, 0.5, 1.0)),
    # Small objects (below SMALL_TOP_M, see small_object_area_px) missed with this probability.
    "miss": ("segmentation_model", "miss_prob", (0.0, 0.1, 0.25, 0.5)),
}

# An instance is "small" when its top covers fewer pixels than a square of this side lying on
# the table would (in the env's image: 560 px at 320 x 240 from 0.65 m). Of both object sets
# only the plum (a 52 mm sphere, 518 px) is that small; the next are the yellow duckie (632 px)
# and the red block (657 px). A threshold below every object's area misses nothing: the miss
# axis then measures the exact camera four times (as one kept run did, at 400 px).
SMALL_TOP_M = 0.05


def small_object_area_px(env_config, side_m: float = SMALL_TOP_M) -> int:
    """Pixels of a ``side_m`` x ``side_m`` square on the table (z = 0) in the image of an env
    with ``env_config`` (its camera height and image size; the D435 lens scaled to them)."""
    k = camera.Intrinsics().scaled(int(env_config.image_width), int(env_config.image_height))
    return round((side_m * k.fx / float(env_config.camera_height_m)) * (side_m * k.fy / float(env_config.camera_height_m)))


# The depth model's terms with every one off: exact depth through an enabled model.
DEPTH_OFF = {"subpixel": 0.0, "shadow": False, "edge_dropout": 0.0, "quantum_m": 0.0}


def _parse_axes(axes: str):
    """``"noise,grow=1,grow=2"`` -> [(axis, levels)], the levels of each item in its axis's order."""
    chosen = {}
    for item in axes.split(","):
        axis, has_level, level = item.partition("=")
        if axis not in AXES:
            raise ValueError(f"eval_sensing: an axis must be one of {tuple(AXES)}, got {item!r} in {axes!r}")
        levels = AXES[axis][2]
        if has_level:
            try:
                value = type(levels[0])(float(level))
            except ValueError:
                value = None
            if value not in levels or float(level) != value:
                raise ValueError(f"eval_sensing: level {level!r} of {axis} is not one of its levels {levels}")
            picked = {value}
        else:
            picked = set(levels)
        if axis in chosen and (not has_level or value in chosen[axis]):
            raise ValueError(f"eval_sensing: {axis} is asked for twice in {axes!r}")
        chosen[axis] = chosen.get(axis, set()) | picked
    return [(axis, tuple(v for v in AXES[axis][2] if v in picked)) for axis, picked in chosen.items()]


def get_config(axes: str = "noise"):
    chosen = _parse_axes(axes)
    names = [axis for axis, _ in chosen]
    groups = {AXES[a][0] for a in names}
    mixed = len(groups) > 1
    c = eval_paper.get_config()
    c.workdir = f"workdirs/eval_sensing_{'_'.join(names)}"
    c.scenes = 500
    for group in groups:
        c.env[group].enabled = True  # the group keeps its other fields: each can be set on the command line
    if "miss" in names:
        c.env.segmentation_model.miss_area_px = small_object_area_px(c.env)
    if mixed:
        c.env.depth_model.update(DEPTH_OFF)
    d435 = sensing.DepthModel()
    sweep = []
    for axis, levels in chosen:
        group, field, _ = AXES[axis]
        for level in levels:
            if mixed and group == "depth_model":
                sweep.append({group: {**{k: getattr(d435, k) for k in DEPTH_OFF}, field: level}})
            else:
                sweep.append({group: {field: level}})
    c.sweep = tuple(sweep)
    return c
