"""The single-object atlas, the simulator's validity gate: every Table 3 object alone on the
table, grasped by each method on the same random poses.

    python scripts/object_atlas.py                      # configs/atlas.py: 200 poses per object (GPU)
    python scripts/object_atlas.py --config.scenes=4 --config.vmap_worlds=1   # a CPU smoke run

Writes the evaluation's usual outputs to ``config.workdir`` plus ``atlas.md``: one row per
object, success per method with its Wilson interval, and the gate (every object >= 90% for
idt and for pca; alone, a failure is the simulator's or the object model's, not the
method's). Exit status 0 whatever the gate says; the table says PASS or FAIL.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from absl import app  # noqa: E402
from ml_collections import config_flags  # noqa: E402

_CONFIG = config_flags.DEFINE_config_file(
    "config", os.path.join(os.path.dirname(__file__), "..", "configs", "atlas.py"), "atlas config", lock_config=True
)


def main(argv):
    del argv
    from envs import evaluation, report

    config = _CONFIG.value
    summary = evaluation.run(config)
    table = report.atlas_markdown(summary)
    with open(os.path.join(config.workdir, "atlas.md"), "w") as f:
        f.write(table)
    print(table)


if __name__ == "__main__":
    app.run(main)
