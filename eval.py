"""Evaluates grasp policies in the MJX clutter env:
``python eval.py --config configs/eval_quick.py [--config.field=value ...]``.

Writes ``trials.jsonl``, ``summary.json``, ``summary.md``, ``success.png`` and
``grasps.png`` to ``config.workdir`` (see ``envs/evaluation.py``).
"""

import time

_STARTED = time.perf_counter()  # the process's own seconds before the evaluation: imports, flags, JAX's backend

from absl import app, flags, logging  # noqa: E402
from ml_collections import config_flags  # noqa: E402

from idt_jax import compile_cache  # noqa: E402

_CONFIG = config_flags.DEFINE_config_file("config", None, "evaluation config (configs/eval_*.py)", lock_config=True)
_DISTRIBUTED = flags.DEFINE_bool("distributed", False, "call jax.distributed.initialize() first (multi-host)")
_COORDINATOR = flags.DEFINE_string("coordinator_address", None, "with --distributed off Slurm/Open MPI: host:port of process 0")
_NUM_PROCESSES = flags.DEFINE_integer("num_processes", None, "with --distributed off Slurm/Open MPI: how many processes")
_PROCESS_ID = flags.DEFINE_integer("process_id", None, "with --distributed off Slurm/Open MPI: this process, 0-based")
_CACHE = compile_cache.define_flag()


def main(argv):
    logging.set_verbosity(logging.WARNING)
    if len(argv) > 1:
        raise app.UsageError(f"unexpected arguments: {argv[1:]}")
    config = _CONFIG.value
    if config is None:
        raise app.UsageError("--config is required, e.g. --config configs/eval_quick.py")
    import jax

    compile_cache.enable(_CACHE.value)
    if _DISTRIBUTED.value:
        # Slurm and Open MPI give every argument; on a plain cluster each host passes them.
        jax.distributed.initialize(coordinator_address=_COORDINATOR.value, num_processes=_NUM_PROCESSES.value,
                                   process_id=_PROCESS_ID.value)
    from envs import evaluation

    jax.devices()  # the backend's start counts as the process's, not the evaluation's
    before = time.perf_counter() - _STARTED
    evaluation.run(config)
    if jax.process_index() == 0:
        print(open(f"{config.workdir}/summary.md").read())
        print(f"wrote {config.workdir}/summary.json, trials.jsonl, summary.md, success.png")
        # With summary.json's wall_s (the evaluation) and outputs_s (the files after it), what
        # a run's process wall is made of; the rest is the interpreter's start and exit.
        print(f"process: {before:.1f} s before the evaluation (imports, flags, JAX's backend), "
              f"{time.perf_counter() - _STARTED:.1f} s to here")


if __name__ == "__main__":
    from idt_jax import config_check

    config_check.exit_on_unknown_override()
    app.run(main)
