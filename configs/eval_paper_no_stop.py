"""``eval_paper.py`` with a plain position-controlled arm: no protective stop on contact.

The default robot model stops its descent where a pad or the palm presses 2 mm into
anything (``blocked``), as a force-limited arm does. The paper does not say its UR5 did; a
position-controlled arm drives on to the grasp depth, pushing whatever is under a finger,
then closes and lifts. Comparing the two runs says how much of the simulated success
depends on that modelling choice (the same scenes, seeds and methods).
"""

import ml_collections

from configs import eval_paper


def get_config():
    c = eval_paper.get_config()
    c.workdir = "workdirs/eval_paper_no_stop"
    c.env.schedule = ml_collections.ConfigDict({"protective_stop": False})
    return c
