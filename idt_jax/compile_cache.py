"""JAX's persistent compilation cache for the command-line entry points.

Compiling is most of a short run's wall time (Table 3 on an H100: 225 of 402 s; an MJX
program on a CPU: 100-170 s), and a compiled program depends only on the code, the shapes
and the backend, not on the data. ``eval.py`` and ``train.py`` therefore keep compiled
programs on disk by default (``--compilation_cache``, default :data:`DEFAULT_DIR`; an
empty value turns it off): a second run of the same config loads them instead of
compiling. JAX keys each entry by the program, the jax/jaxlib versions and the device, so
a stale entry is never used; deleting the folder is always safe. The library itself never
turns the cache on (tests and notebooks decide for themselves).
"""

from __future__ import annotations

import os

DEFAULT_DIR = os.path.join(os.path.expanduser("~"), ".cache", "idt_jax", "jax_compilation_cache")


def define_flag():
    """The entry points' ``--compilation_cache`` flag (absl), defaulting to :data:`DEFAULT_DIR`;
    pass its ``.value`` to :func:`enable`."""
    from absl import flags

    return flags.DEFINE_string("compilation_cache", DEFAULT_DIR, "folder of JAX's persistent compilation cache ('' = off)")


def enable(path: str = DEFAULT_DIR, min_compile_time_s: float = 1.0) -> str | None:
    """Turns on the persistent cache in ``path`` (created if missing) for programs that took
    at least ``min_compile_time_s`` seconds to compile. ``path`` empty: does nothing.
    -> the absolute path in use, or None."""
    if not path:
        return None
    import jax

    path = os.path.abspath(os.path.expanduser(path))
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time_s))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path
