"""VGN-style clutter removal (protocol ``clear``: 5 objects, attempts until the table is
empty or two consecutive failures) on a GPU, both object sets, the three methods, 1000
scenes each; success rate, percent cleared and attempts per cleared object, each with a
scene bootstrap interval.

    python eval.py --config configs/eval_clear.py                  # the default density
    python eval.py --config=configs/eval_clear.py:presets          # packed, loose and sparse

With ``presets`` the sweep runs each of ``clutter.DENSITY_PRESETS`` in turn; the gap range
is data of the compiled program, so the three share one compilation.
"""

from envs import clutter, evaluation


def get_config(sweep: str = ""):
    if sweep not in ("", "presets"):
        raise ValueError(f"eval_clear: the argument must be empty or 'presets', got {sweep!r}")
    c = evaluation.default_config()
    c.workdir = "workdirs/eval_clear" + ("_presets" if sweep else "")
    c.protocol = "clear"
    c.scenes = 1000
    c.worlds_per_device = 1000
    c.vmap_worlds = 0
    c.env.ray_chunks = 8  # bounded ray-cast memory at 1000 worlds
    if sweep:
        c.sweep = tuple({"gap_m": name} for name in clutter.DENSITY_PRESETS)
    return c
