"""``eval_paper.py`` with the penetration-stop arm (``schedule.stop = "penetration"``): the
descent stops where a pad or the palm presses 2 mm into anything, in any direction (a
contact sensor on the fingers; sideways brushes stop it too, unlike the default
force-limited arm). A named variant for comparison (docs/results.md)."""

import ml_collections

from configs import eval_paper


def get_config():
    c = eval_paper.get_config()
    c.workdir = "workdirs/eval_paper_penetration_stop"
    c.env.schedule = ml_collections.ConfigDict({"stop": "penetration"})
    return c
