"""Trains a GPEM: ``python train.py --config configs/quick.py [--config.field=value ...]``.

Prints a progress bar, writes metrics, checkpoints and the final model to
``config.workdir``; the last line printed is ``exhaustive_accuracy=<float>``.

A config with ``kind = "dense"`` (``configs/dense.py``) instead generates executed grasps in
the clutter env and trains the dense ``ggcnn`` network on them (envs/grasp_data.py); its
last line gives the held-out figures.
"""

import time

_STARTED = time.perf_counter()  # before the imports: the wall time split names what they cost

from absl import app, logging  # noqa: E402
from ml_collections import config_flags  # noqa: E402

from idt_jax import compile_cache  # noqa: E402

_CONFIG = config_flags.DEFINE_config_file("config", None, "training config file (configs/*.py)", lock_config=True)
_CACHE = compile_cache.define_flag()


def main(argv):
    logging.set_verbosity(logging.WARNING)  # orbax logs every checkpoint step at INFO
    if len(argv) > 1:
        raise app.UsageError(f"unexpected arguments: {argv[1:]}")
    from idt_jax import training

    compile_cache.enable(_CACHE.value)
    config = _CONFIG.value
    if config is None:
        raise app.UsageError("--config is required, e.g. --config configs/quick.py")
    if config.get("kind") == "dense":
        from envs import grasp_data

        result = grasp_data.train_dense(config)
        h = result["final"]["heldout"]
        print(f"trained on {result['train_attempts']:,} attempts in {result['wall_s']:.1f} s; model in {config.workdir}/model.msgpack")
        print(f"heldout_top_decile_success={h['top_decile_success']:.4f} heldout_accuracy={h['accuracy']:.4f} "
              f"base_rate={h['base_rate']:.4f}")
        return
    result = training.train(config)
    print(
        f"trained {result['samples']:,} samples in {result['wall_s']:.1f} s; "
        f"held-out accuracy {result['heldout_accuracy']:.4f}; model in {config.workdir}/model.msgpack"
    )
    t = result["timings"]
    print(
        f"wall time: first chunk (compiles) {t['first_chunk_s']:.1f} s, training {t['train_s']:.1f} s, "
        f"evaluation {t['evaluation_s']:.1f} s, checkpoints {t['checkpoint_s']:.1f} s"
    )
    process_s = time.perf_counter() - _STARTED
    print(
        f"process so far {process_s:.1f} s: before training {result['setup_s']:.1f} s (config, device, network "
        f"initialisation), training {result['wall_s']:.1f} s, final model {result['save_s']:.1f} s, imports and the rest "
        f"{process_s - result['setup_s'] - result['wall_s'] - result['save_s']:.1f} s"
    )
    print(f"exhaustive_accuracy={result['exhaustive_accuracy']:.6f}")


if __name__ == "__main__":
    from idt_jax import config_check

    config_check.exit_on_unknown_override()
    app.run(main)
