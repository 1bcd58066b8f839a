"""Does a neighbour that only partly fills the tile's ring cells slip past the IDT?

A ring cell of the irregular depth tile is the mean depth over its pixels (20 mm wide, the
planner's ``margin_m``). A neighbour standing ``gap`` mm from the target fills at most
(20 - gap) / 20 of the cell's width, so the cell reads at most that fraction of the
neighbour's height above the free level, while the GPEM's generator draws obstacle cells
50-100 mm above it and free cells at most 15 mm. The hypothesis (docs/results.md, "What the
tile could not see"): such partly filled cells read as free, and IDT puts a pad on the
neighbour although the neighbour is taller than any training obstacle's minimum.

The scene: the target (default the brown brick, 74 x 50 x 50 mm) under the camera, its long
axis along world x, so PCA closes across its width with the pads beside its long sides; one
neighbour beside the +y long side at ``gap`` from it and ``offset`` along it, no other
object. Each method plans the target as the evaluation does (the target's mask, the shipped
GPEMs, the env's camera and planner config); the ground-truth pad check (``ClutterEnv.gripper_free``)
says whether the pads at the commanded pose overlap the neighbour. Per neighbour (height)
and gap: how many of the offsets put a pad on it, per method, beside the largest step a
fully covered cell could read, height x (20 - gap) / 20.

    python experiments/partial_cells.py                  # 6 neighbours x 3 gaps x 5 offsets
    python experiments/partial_cells.py --gaps 3 6 10 14 --offsets -40 -20 0 20 40 --out result.json
    python experiments/partial_cells.py --target green_box        # another box (90 x 60 x 40 mm)
    python experiments/partial_cells.py --methods idt_plus idt_plus_peak pca   # other policies
    python experiments/partial_cells.py --d435 --draws 5    # through the D435 depth model, 5 noise draws per case

With ``--d435`` each case's depth goes through the env's RealSense D435 model at its
defaults (envs/sensing.py: axial noise, the second imager's shadow, edge dropout, 1 mm
units; the target's mask stays exact, as in ``configs/eval_paper_realsense.py``), once per
draw; counts are then over offsets x draws, and the target alone is planned once per draw.

One compilation (the neighbour and the noise key are data), then one call per case and
draw; CPU-sized.
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs import objects
from idt_jax import policies as policies_lib

TARGET = "brown_brick"
NEIGHBOURS = ("board_eraser", "green_box", "red_block", "apple", "tomato_soup_can", "sprite_can")
METHODS = ("idt", "idt_aimed", "maf", "pca")
RING_WIDTH_MM = 20.0  # PlannerConfig.margin_m


def half_extent_y_m(name: str) -> float:
    """How far the object's geoms reach along its own +y at yaw 0, metres (boxes and
    spheres, the shapes of the objects used here)."""
    reach = []
    for g in objects.OBJECTS[name].geoms:
        if g.kind == "box":
            a = np.radians(g.yaw_deg)
            reach.append(g.pos[1] + g.size[0] * abs(np.sin(a)) + g.size[1] * abs(np.cos(a)))
        elif g.kind == "sphere":
            reach.append(g.pos[1] + g.size[0])
        else:
            raise ValueError(f"{name}: no half extent for a {g.kind} geom here")
    return float(max(reach))


def make_case_fn(env, methods=METHODS):
    context = policies_lib.PolicyContext(env.planner_config(), int(env.config.num_objects))
    policies = {m: policies_lib.make(m, context) for m in methods}

    @jax.jit
    def case(slot_object, poses, key):
        state = env.arrange(slot_object, poses)
        depth, seg = env.observe(state)
        if env.depth_model.enabled:  # the sensor's depth; the mask stays exact
            depth = env.perceive(depth, seg, key)[0]
        target_only = jnp.where(seg == 1, 1, 0).astype(seg.dtype)  # as the evaluation masks its target
        out = {}
        for m, policy in policies.items():
            grasp = policy(depth, target_only, jax.random.PRNGKey(0))
            free, hit, _ = env.gripper_free(state, env.grasp_command(grasp))
            out[m] = dict(valid=grasp.valid, angle=grasp.angle, width=grasp.width, pads_free=free, pads_hit=hit)
        return out

    return case


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--target", default=TARGET, help="a box-shaped object, its long axis along world x")
    ap.add_argument("--neighbours", nargs="+", default=list(NEIGHBOURS))
    ap.add_argument("--gaps", nargs="+", type=float, default=[3.0, 6.0, 10.0], help="mm from the target's long side")
    ap.add_argument("--offsets", nargs="+", type=float, default=[-40.0, -20.0, 0.0, 20.0, 40.0],
                    help="mm of the neighbour's centre along the target's long side")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), help="registered policies; the first one's angles are listed")
    ap.add_argument("--d435", action="store_true", help="depth through the D435 model at its defaults (envs/sensing.py)")
    ap.add_argument("--draws", type=int, default=1, help="noise draws per case (with --d435)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    unknown = [n for n in [args.target, *args.neighbours] if n not in objects.OBJECTS]
    if unknown:
        ap.error(f"unknown objects {unknown}")
    methods = tuple(args.methods)
    if set(methods) - set(policies_lib.names()):
        ap.error(f"unknown methods {sorted(set(methods) - set(policies_lib.names()))}; known: {policies_lib.names()}")
    if min(args.gaps) <= 0:
        ap.error("gaps must be > 0 mm (the objects may not touch)")
    if args.draws < 1 or (args.draws > 1 and not args.d435):
        ap.error("--draws must be >= 1, and above 1 only with --d435 (exact depth is the same every draw)")

    names = [args.target] + [n for n in args.neighbours if n != args.target]
    env = envs.make("ur5_clutter", object_set=names, num_objects=2, depth_model={"enabled": args.d435})
    case = make_case_fn(env, methods)
    target_half_y = half_extent_y_m(args.target)
    rows = []

    def plan(name, x, y, draw):
        poses = np.array([[0.0, 0.0, 0.0], [x, y, 0.0]], np.float32)
        return jax.device_get(case(np.array([0, names.index(name)], np.int32), poses, jax.random.PRNGKey(draw)))

    # The target alone (its neighbour 0.25 m away, outside every method's window): each
    # method's own choice, the reference the rows below move from (the first draw's; with
    # noise, how many draws kept both pads free).
    alone_draws = [plan(args.neighbours[0], 0.0, 0.25, draw) for draw in range(args.draws)]
    alone = {m: dict(angle_deg=round(float(np.degrees(alone_draws[0][m]["angle"])), 1),
                     width_mm=round(float(alone_draws[0][m]["width"]) * 1000, 1),
                     pads_free=bool(alone_draws[0][m]["pads_free"]),
                     pads_free_draws=sum(bool(a[m]["pads_free"]) for a in alone_draws)) for m in methods}
    for name in args.neighbours:
        for gap in args.gaps:
            for offset in args.offsets:
                for draw in range(args.draws):
                    out = plan(name, offset / 1000, target_half_y + gap / 1000 + half_extent_y_m(name), draw)
                    row = dict(neighbour=name, height_mm=round(objects.OBJECTS[name].height_m * 1000, 1), gap_mm=gap,
                               offset_mm=offset, draw=draw)
                    for m in methods:
                        o = out[m]
                        row[m] = dict(valid=bool(o["valid"]), angle_deg=round(float(np.degrees(o["angle"])), 1),
                                      width_mm=round(float(o["width"]) * 1000, 1), pads_free=bool(o["pads_free"]),
                                      on_neighbour=bool(o["pads_hit"] == names.index(name)))
                    rows.append(row)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(dict(args=vars(args), alone=alone, rows=rows), f, indent=1)

    n_cases = len(args.offsets) * args.draws
    sensor = f"D435 depth model, {args.draws} draws" if args.d435 else "exact depth"
    print(f"\n{sensor}. The {args.target} alone: " + "; ".join(
        f"{m} {a['angle_deg']:g} deg, {a['width_mm']:g} mm, pads free in {a['pads_free_draws']} of {args.draws}" for m, a in alone.items()))
    print(f"\nPads on the neighbour, of {n_cases} cases ({len(args.offsets)} offsets along the target's side x {args.draws} draws; "
          f"ground-truth pad check); step: the most a cell {RING_WIDTH_MM:.0f} mm wide can read, height x (20 - gap) / 20")
    print(f"| neighbour | height mm | gap mm | step mm | " + " | ".join(methods) + f" | {methods[0]} angles (deg) at offsets {args.offsets} mm{' (draw 0)' if args.draws > 1 else ''} |")
    print("|---|---:|---:|---:|" + "---:|" * len(methods) + "---|")
    for name in args.neighbours:
        for gap in args.gaps:
            sel = [r for r in rows if r["neighbour"] == name and r["gap_mm"] == gap]
            h = sel[0]["height_mm"]
            step = h * max(RING_WIDTH_MM - gap, 0.0) / RING_WIDTH_MM
            hits = [sum(r[m]["on_neighbour"] for r in sel) for m in methods]
            angles = ", ".join(f"{r[methods[0]]['angle_deg']:.0f}" for r in sel if r["draw"] == 0)
            print(f"| {name} | {h:.0f} | {gap:g} | {step:.0f} | " + " | ".join(str(x) for x in hits) + f" | {angles} |")


if __name__ == "__main__":
    main()
