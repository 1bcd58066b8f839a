"""``eval_paper.py`` on MJX's Warp implementation (``physics_impl="warp"``; needs
``pip install -e '.[warp]'`` and an NVIDIA GPU to be fast). On an H100 the clutter bench ran
5.7x the attempts/s of MJX's JAX implementation (docs/benchmarks.md, "Clutter env"); success on the
bench's 8,192 scenes came out 46.5% against JAX's 47.8%, so this is the run that says what
Warp does to Table 3. The contact pool is sized for ``worlds_per_device`` worlds per vmap
(``evaluation.make_env``). Checked end to end on a CPU at ``eval_quick`` size; not yet run
on a GPU."""

from configs import eval_paper


def get_config():
    c = eval_paper.get_config()
    c.workdir = "workdirs/eval_paper_warp"
    c.env.physics_impl = "warp"
    return c
