"""Draws a synthetic depth scene with the IDT, MAF and PCA grasps of every object.

    python scripts/draw_grasps.py [--out docs/grasps.png] [--seed 0]

Each grasp is drawn as the closing line (finger to finger, the commanded width) with a dot
at its centre; IDT grasps of divided objects (r_f >= 30 %) are marked "div".
"""

import argparse
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from idt_jax import planner
from idt_jax.synthetic import draw_scene

COLOURS = {"idt": "tab:red", "maf": "tab:blue", "pca": "tab:green"}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="docs/grasps.png")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    depth, seg = draw_scene(np.random.default_rng(args.seed))
    cfg = planner.PlannerConfig()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    for ax, method in zip(axes, planner.PAPER_METHODS):
        g = planner.plan_scene(depth, seg, method=method, max_objects=5)
        ax.imshow(depth, cmap="viridis_r")
        for i in range(5):
            if not bool(g.valid[i]):
                continue
            u, v, a = float(g.u[i]), float(g.v[i]), float(g.angle[i])
            half_px = 0.5 * float(g.width[i]) * cfg.intrinsics.fx / float(g.depth[i])
            du, dv = half_px * math.cos(a), -half_px * math.sin(a)
            ax.plot([u - du, u + du], [v - dv, v + dv], "-", color=COLOURS[method], lw=3)
            ax.plot(u, v, "o", color="white", ms=4)
            if int(g.branch[i]) == planner.BRANCH_DIVIDED:
                ax.text(u + 6, v - 6, "div", color="white", fontsize=8)
        ax.set_title(f"{method}: {int(np.sum(np.asarray(g.valid)))}/5 valid grasps")
        ax.axis("off")
    fig.suptitle("Synthetic depth (0.6 m table), planned closing lines and opening widths")
    fig.tight_layout()
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
