"""Table 3's protocol over five scene densities (``gap_m`` levels, docs/results.md,
"Density"): the gap range is data passed to the compiled program, so every level shares
one compilation (the program of ``eval_paper.py``). Name a subset of the levels (indices
into ``LEVELS_MM``) after a colon to split the sweep over several calls (a run stopped by a
time limit keeps the levels it finished: ``summary.json`` says ``"complete": false``):

    python eval.py --config configs/eval_density.py                  # all five levels
    python eval.py --config=configs/eval_density.py:0,1,2            # levels 0-2 only

About 150 s per level on an H100 at 1000 scenes, after one 225 s compilation.
"""

from configs import eval_paper

LEVELS_MM = ((2, 8), (8, 14), (14, 20), (20, 35), (35, 50))


def get_config(levels: str = ""):
    try:
        chosen = [int(x) for x in levels.split(",") if x.strip()] or list(range(len(LEVELS_MM)))
    except ValueError:
        chosen = None
    if chosen is None or any(not 0 <= i < len(LEVELS_MM) for i in chosen):
        raise ValueError(f"eval_density: levels must be comma-separated indices into {LEVELS_MM}, got {levels!r}")
    c = eval_paper.get_config()
    c.workdir = "workdirs/eval_density" + (f"_{'_'.join(map(str, chosen))}" if levels else "")
    c.sweep = tuple({"gap_m": (LEVELS_MM[i][0] / 1000, LEVELS_MM[i][1] / 1000)} for i in chosen)
    return c
