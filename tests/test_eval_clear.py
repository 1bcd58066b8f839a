"""eval.py's clutter-removal protocol (``clear``) on CPU: a tiny run through the real MJX env
and its summary invariants. Its own module (and so its own xdist group): it compiles a
runner of its own, which the other worker can do while test_eval.py compiles the paper's."""

import pytest

from envs import evaluation
from test_eval import check_rate, read_trials, tiny_config


@pytest.mark.slow
def test_clear_protocol_summary(tmp_path):
    c = tiny_config(tmp_path, "clear")
    c.videos = 0  # clips are test_eval.py's; unfilmed, the run renders nothing (~15 s of CPU)
    result = evaluation.run(c, progress_bar=False)
    e = result["experiments"]["exp1"]["pca"]
    check_rate(e)
    assert 0.0 <= e["percent_cleared"] <= 100.0
    rows = read_trials(tmp_path)
    by_scene = {}
    for r in rows:
        by_scene.setdefault(r["scene"], []).append(r)
    removed = 0
    for rs in by_scene.values():
        rs.sort(key=lambda r: r["attempt"])
        # The episode stops after two failures in a row: no third in a row.
        streak = 0
        for r in rs:
            streak = 0 if r["success"] else streak + 1
            assert streak <= 2
        assert rs[0]["scene_removed"] == sum(r["success"] for r in rs) <= 3
        removed += rs[0]["scene_removed"]
    assert e["percent_cleared"] == pytest.approx(100.0 * removed / (3 * e["scenes"]))
    assert e["physics_errors"] <= 1
