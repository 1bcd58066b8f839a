"""Table 3 (``eval_paper.py``: the same scenes, seeds and methods) seen through the
RealSense D435-like depth model at its defaults (envs/sensing.py: 0.08 px RMS disparity
error, 50 mm baseline and its shadow, edge dropout, 1 mm units), with ground-truth masks:
the segmentation errors stay off until a published characterisation of a Mask R-CNN's
errors on table-top clutter gives their numbers (docs/results.md, "Sensing").

Every method reads an object's top through a 3 x 3 median (``planner_top_reading =
"median3_min"``), chosen before this config's first run and without Table 3's outcomes:
under this depth model the mask's minimum reads the top a median 5 mm high
(experiments/top_depth_bias.py), and on the yellow duckie alone (24 scenes, 0.12 px) it
turned 23 of 24 grasps into slips where the filtered reading held 23 of 24; on exact depth
the two readings differ by 0.2 mm at most. A camera pipeline that takes a noisy image's
minimum as a surface is not a realistic one. The noise axis of configs/eval_sensing.py
keeps the paper's minimum, so both readings are measured."""

from configs import eval_paper


def get_config():
    c = eval_paper.get_config()
    c.workdir = "workdirs/eval_paper_realsense"
    c.env.depth_model.enabled = True  # the group keeps its other fields: each can be set on the command line
    c.env.planner_top_reading = "median3_min"
    return c
