"""``eval_paper.py`` with a plain position-controlled arm (``schedule.stop = "none"``).

The default arm is a force-limited UR5: its protective stop ends the descent when the tool
force against the approach passes 150 N (``blocked``). A position-controlled arm without
that stop drives on to the grasp depth, pushing whatever is under a finger, then closes
and lifts. Comparing the runs says how much of the simulated success depends on the arm
model (the same scenes, seeds and methods); docs/results.md has the three arm models side
by side.
"""

import ml_collections

from configs import eval_paper


def get_config():
    c = eval_paper.get_config()
    c.workdir = "workdirs/eval_paper_no_stop"
    c.env.schedule = ml_collections.ConfigDict({"stop": "none"})
    return c
