"""Table 3 (``eval_paper.py``: the same scenes, seeds and methods) seen through the
RealSense D435-like depth model at its defaults (envs/sensing.py: 0.08 px RMS disparity
error, 50 mm baseline and its shadow, edge dropout, 1 mm units), with ground-truth masks:
the segmentation errors stay off until a published characterisation of a Mask R-CNN's
errors on table-top clutter gives their numbers (docs/results.md, "Sensing")."""

from configs import eval_paper


def get_config():
    c = eval_paper.get_config()
    c.workdir = "workdirs/eval_paper_realsense"
    c.env.depth_model.enabled = True  # the group keeps its other fields: each can be set on the command line
    return c
