"""The persistent compilation cache of the entry points: a second process loads what the
first compiled (JAX's own cache events), and an empty path leaves the cache off."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PROGRAM = """
import sys
sys.path.insert(0, {root!r})
import jax, jax.numpy as jnp
from idt_jax import compile_cache
events = []
jax.monitoring.register_event_listener(lambda name, **kw: events.append(name))
print("path", compile_cache.enable({path!r}, 0.0))
jax.jit(lambda x: jnp.sin(x) @ x.T + 1.0)(jnp.ones((8, 8))).block_until_ready()
print("hits", events.count("/jax/compilation_cache/cache_hits"), "misses", events.count("/jax/compilation_cache/cache_misses"))
"""


def run(path):
    code = PROGRAM.format(root=ROOT, path=path)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env=dict(os.environ, JAX_PLATFORMS="cpu"))
    assert out.returncode == 0, out.stderr[-2000:]
    lines = dict(line.split(" ", 1) for line in out.stdout.splitlines())
    hits, _, misses = lines["hits"].split()  # "<hits> misses <misses>"
    return lines["path"], int(hits), int(misses)


@pytest.mark.slow
def test_second_process_loads_the_compiled_program(tmp_path):
    cache = str(tmp_path / "cache")
    path, hits, misses = run(cache)
    assert path == cache and hits == 0 and misses >= 1
    assert os.listdir(cache)  # entries written
    _, hits, misses = run(cache)
    assert hits >= 1 and misses == 0


def test_empty_path_leaves_the_cache_off(tmp_path):
    path, hits, misses = run("")
    assert path == "None" and hits == 0 and misses == 0
