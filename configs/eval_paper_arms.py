"""``eval_paper.py`` under the named arm variants in one run: a sweep over
``schedule.stop`` = "penetration" (stop where a pad or the palm presses 2 mm into anything)
and "none" (a plain position-controlled arm). The default arm ("force", the UR5's
protective stop at 150 N against the approach) is ``eval_paper.py`` itself; name the arms
to sweep after a colon to include it:

    python eval.py --config configs/eval_paper_arms.py                       # penetration, none
    python eval.py --config=configs/eval_paper_arms.py:force,penetration,none --config.scenes=500

The arm model is data passed to the compiled program, so every setting shares one
compilation, and it is the same program as ``eval_paper.py``'s (same scenes per call): with
JAX's persistent compilation cache warm from that run, this one compiles nothing. Scenes,
seeds and methods are the same as ``eval_paper.py``'s; about 150 s on an H100 per setting
at 1000 scenes. ``scripts/compare_runs.py workdirs/eval_paper=force
workdirs/eval_paper_arms=arms`` puts the arms side by side (docs/results.md).
"""

from configs import eval_paper
from envs import grasp_execution


def get_config(stops: str = "penetration,none"):
    names = tuple(s.strip() for s in stops.split(",") if s.strip())
    unknown = [s for s in names if s not in grasp_execution.STOP_MODELS]
    if not names or unknown:
        raise ValueError(f"eval_paper_arms: arms must be a comma-separated subset of {grasp_execution.STOP_MODELS}, got {stops!r}")
    c = eval_paper.get_config()
    c.workdir = "workdirs/eval_paper_arms"
    c.sweep = tuple({"schedule": {"stop": stop}} for stop in names)
    return c
