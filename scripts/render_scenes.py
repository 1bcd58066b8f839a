"""Renders a few sampled clutter scenes: the env's depth and segmentation side by side,
and a MuJoCo render of the same scene where an offscreen OpenGL context is available.

    MUJOCO_GL=egl python scripts/render_scenes.py [--out docs/scenes.png] [--scenes 3]
        [--object_set exp2] [--seed 0]

Scenes come from ``env.reset`` (the MJX physics settles them); the render copies the MJX
state into C MuJoCo (``mujoco.Renderer``), so the picture shows exactly the simulated world.
"""

import argparse
import os

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import mujoco
import numpy as np

import envs


_NO_GL = []  # set once a context could not be made: a second try aborts the process


def mujoco_render(env, state, width=480, height=360):
    """An oblique view of the workspace, or None without an OpenGL context."""
    if _NO_GL:
        return None
    model = env.mj_model(np.asarray(state.slot_object))  # the world's own object shapes
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as e:  # no EGL/OSMesa/GLFW context on this machine
        print(f"no MuJoCo render ({type(e).__name__}: {e}); set MUJOCO_GL=egl where available")
        _NO_GL.append(True)
        return None
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(state.data.qpos)
    mujoco.mj_forward(model, data)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = (0.0, 0.0, 0.02)
    cam.distance, cam.azimuth, cam.elevation = 0.75, 135.0, -50.0
    renderer.update_scene(data, cam)
    image = renderer.render()
    renderer.close()
    return image


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="docs/scenes.png")
    ap.add_argument("--scenes", type=int, default=3)
    ap.add_argument("--object_set", default="exp2")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    env = envs.make("ur5_clutter", object_set=args.object_set)
    sample = jax.jit(lambda k: (lambda s: (s, env.observe(s)))(env.reset(k)))
    rows = []
    for i in range(args.scenes):
        state, (depth, seg) = sample(jax.random.fold_in(jax.random.PRNGKey(args.seed), i))
        names = [env.object_names[int(o)] for o in np.asarray(state.slot_object)]
        rows.append((np.asarray(depth), np.asarray(seg), mujoco_render(env, state), names))
    cols = 3 if any(r[2] is not None for r in rows) else 2
    fig, axes = plt.subplots(len(rows), cols, figsize=(4.2 * cols, 3.3 * len(rows)), squeeze=False)
    for i, (depth, seg, image, names) in enumerate(rows):
        ax = axes[i, 0]
        im = ax.imshow(depth, cmap="viridis")
        fig.colorbar(im, ax=ax, fraction=0.035, label="depth (m)")
        ax.set_title(f"scene {i}: depth")
        axes[i, 1].imshow(seg, cmap="tab10", vmin=0, vmax=9, interpolation="nearest")
        axes[i, 1].set_title("segmentation: " + ", ".join(f"{j + 1} {n}" for j, n in enumerate(names)), fontsize=7)
        if cols == 3 and image is not None:
            axes[i, 2].imshow(image)
            axes[i, 2].set_title("MuJoCo render")
        for ax in axes[i]:
            ax.axis("off")
    fig.tight_layout()
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
