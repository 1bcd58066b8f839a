"""``eval_paper.py`` under the three arm models in one run: a sweep over
``schedule.stop`` = "force" (the default, the UR5's protective stop at 150 N against the
approach), "penetration" (stop where a pad or the palm presses 2 mm into anything) and
"none" (a plain position-controlled arm).

The arm model is data passed to the compiled program, so the three settings share one
compilation; the scenes, seeds and methods are the same in each. 600 scenes per experiment
and method keep the run inside one 10-minute device call on an H100 (one compilation of
about 200 s, then about 90 s on the device per setting); ``--config.scenes=1000`` matches
``eval_paper.py``. Results: one summary per setting and a sweep table in ``summary.md``;
docs/results.md compares them.
"""

from configs import eval_paper


def get_config():
    c = eval_paper.get_config()
    c.workdir = "workdirs/eval_paper_arms"
    c.scenes = 600
    c.worlds_per_device = 600
    c.sweep = tuple({"schedule": {"stop": stop}} for stop in ("force", "penetration", "none"))
    return c
