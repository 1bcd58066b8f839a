"""The planner's outputs on fixed synthetic scenes stay what they were recorded as
(``tests/data/planner_golden.npz``): a refactor must not move a grasp. Integer fields
(validity, reason, branch) must match exactly, float fields to 1e-5 (the recording machine
matched bit for bit; another CPU may round differently). After an intended change of the
planner's output, record again and say why in CHANGELOG.md:

    python tests/test_planner_golden.py --write
"""

import os
import sys

import numpy as np
import pytest

from idt_jax import planner
from idt_jax.synthetic import draw_scene

GOLDEN = os.path.join(os.path.dirname(__file__), "data", "planner_golden.npz")


def scenes():
    """Four synthetic 640 x 480 scenes of 5 objects; the last with 2 mm depth noise and 5% holes."""
    rng = np.random.default_rng(7)
    out = [draw_scene(rng) for _ in range(3)]
    depth, seg = draw_scene(rng)
    depth = depth + rng.normal(0, 0.002, depth.shape).astype(np.float32)
    depth[rng.uniform(size=depth.shape) < 0.05] = 0.0
    return out + [(depth, seg)]


def planned():
    """{"scene/method/downsample/field": array} of plan_scene on every scene."""
    out = {}
    for i, (depth, seg) in enumerate(scenes()):
        for method in planner.METHODS:
            for f in (1, 2):
                g = planner.plan_scene(depth, seg, method=method, max_objects=6, downsample=f)
                out.update({f"{i}/{method}/{f}/{k}": np.asarray(v) for k, v in vars(g).items()})
    return out


@pytest.mark.slow  # 24 planner compilations
def test_planner_outputs_match_the_recording():
    golden = np.load(GOLDEN)
    now = planned()
    assert sorted(now) == sorted(golden.files)
    assert sum(int(now[k].sum()) for k in now if k.endswith("/valid")) > 50  # the scenes are not all invalid
    for k, v in now.items():
        if v.dtype.kind in "biu":
            np.testing.assert_array_equal(v, golden[k], err_msg=k)
        else:
            np.testing.assert_allclose(v, golden[k], rtol=0, atol=1e-5, err_msg=k)


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit(__doc__)
    np.savez_compressed(GOLDEN, **planned())
    print("wrote", GOLDEN)
