"""``eval_paper.py`` under the two named arm variants in one run: a sweep over
``schedule.stop`` = "penetration" (stop where a pad or the palm presses 2 mm into anything)
and "none" (a plain position-controlled arm). The default arm ("force", the UR5's
protective stop at 150 N against the approach) is ``eval_paper.py`` itself.

The arm model is data passed to the compiled program, so both settings share one
compilation, and it is the same program as ``eval_paper.py``'s (same scenes per call): with
JAX's persistent compilation cache warm from that run, this one compiles nothing. Scenes,
seeds and methods are the same as ``eval_paper.py``'s; about 150 s on an H100 per setting.
``scripts/compare_runs.py workdirs/eval_paper=force workdirs/eval_paper_arms=arms`` puts
the three arms side by side (docs/results.md).
"""

from configs import eval_paper


def get_config():
    c = eval_paper.get_config()
    c.workdir = "workdirs/eval_paper_arms"
    c.sweep = tuple({"schedule": {"stop": stop}} for stop in ("penetration", "none"))
    return c
