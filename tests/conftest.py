"""Shared test setup.

* The ``slow`` marker: tests that compile MJX physics (minutes of XLA compilation on a
  CPU), run a training or a CLI process, or compile the planner or a network for several
  methods or shapes (5-40 s each on a CPU). ``python -m pytest -m "not slow"`` is the
  quick tier (no MJX physics; each planner method compiled about once).
* Workers: pytest-xdist distributes by ``xdist_group``; every test without a group gets
  its module's name, so a module's fixtures (compiled once) stay on one worker, and modules
  that share a session fixture can name one group and one worker. The longest modules are
  handed out first (``_LONGEST_FIRST``, with xdist's own reordering off in pyproject.toml).
* One compilation per program per run: the run keeps a persistent compilation cache in a
  fresh temporary folder (deleted at the end), shared by both workers and every subprocess,
  so a program that several modules compile (the planner at the default camera, for each
  method) is compiled once and loaded elsewhere. Every program is kept, however quick to
  compile: the tests' eager operations are thousands of small programs (a few hundredths
  of a second each, about a tenth of the suite's CPU time), mostly the same ones in each
  process. A fresh folder each run: the suite always compiles everything once, and never
  trusts an entry from another version of the code.
* XLA's fast-compile preset (``--xla_cpu_opt_preset``) for every test process: the
  grasp-execution program compiled with ~9% less CPU time (four paired compiles), ran as
  fast and ended in bit-identical states. Compiling is most of the suite's time on a CPU.
* jemalloc for the workers and subprocesses, where the system has it (Debian's
  ``libjemalloc2``; ``.ci/run`` installs it): XLA's compiler allocates and frees millions of
  small objects, and with jemalloc preloaded a test module that compiles MJX physics took
  ~12% less wall and CPU time than with glibc's malloc (three pairs of
  ``tests/test_grasp_execution.py`` alone: 118-119 s against 132-147 s; tcmalloc 123-134 s;
  jemalloc's transparent huge pages no better). The allocator changes no result. The
  controller process, which only collects, keeps the allocator it started with; xdist starts
  the workers after this file has run, so they inherit the variable.
* Physics kept as calls: ``IDT_JAX_SHARED_PHYSICS=1`` makes the env's physics a nested
  jit (``envs.scene.step`` and ``forward``), and programs built with ``envs.scene.jit`` keep
  their calls (XLA's call inliner off for them alone) and are compiled at LLVM -O0
  (``envs/scene.py`` gives the measured trade). Compiling, not running, is most of
  the suite's time on a CPU: a reset, grasp and settle cycle compiles in ~30% less time
  (XLA still clones the physics for each call site: see envs/README.md); attempts run ~30%
  slower. Every other program (the planner's, the networks') compiles as usual. Results
  round differently (see ``envs/scene.py``).
"""

import ctypes.util
import os
import shutil
import sys
import tempfile

# Before envs is imported (it reads the variable); subprocesses inherit it.
os.environ["IDT_JAX_SHARED_PHYSICS"] = "1"
# Before JAX starts its CPU client (it reads XLA_FLAGS once); subprocesses inherit it, and
# xdist's workers, which run this file again, find it already there.
_FAST_COMPILE = "--xla_cpu_opt_preset=CPU_OPT_PRESET_FAST_COMPILE"
if _FAST_COMPILE not in os.environ.get("XLA_FLAGS", "").split():
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _FAST_COMPILE).strip()

# Before xdist starts the workers; the variable reaches every process started after this.
_JEMALLOC = ctypes.util.find_library("jemalloc") if sys.platform == "linux" else None  # a soname: ld.so finds it
if _JEMALLOC and _JEMALLOC not in os.environ.get("LD_PRELOAD", "").split(":"):
    os.environ["LD_PRELOAD"] = ":".join(p for p in (os.environ.get("LD_PRELOAD", ""), _JEMALLOC) if p)

import pytest  # noqa: E402

import envs  # noqa: F401, E402  (first: it picks MuJoCo's headless GL back end before any test imports mujoco)
from envs import scene  # noqa: E402
from idt_jax import compile_cache  # noqa: E402

if not scene.SHARED_PHYSICS:  # envs came in before this file set the variable
    raise RuntimeError("envs was imported before tests/conftest.py set IDT_JAX_SHARED_PHYSICS")

_CACHE_VARIABLE = "IDT_JAX_TEST_COMPILATION_CACHE"


def pytest_configure(config):
    # The controller (or a run without workers) makes the folder; xdist's workers, started
    # after this, inherit the variable and so share it.
    if _CACHE_VARIABLE not in os.environ:
        os.environ[_CACHE_VARIABLE] = tempfile.mkdtemp(prefix="idt-jax-test-xla-")
        config._idt_jax_cache_owner = True
    compile_cache.enable(os.environ[_CACHE_VARIABLE], min_compile_time_s=0.0)


def pytest_unconfigure(config):
    if getattr(config, "_idt_jax_cache_owner", False):
        shutil.rmtree(os.environ.pop(_CACHE_VARIABLE), ignore_errors=True)


# Modules by measured wall time in one run of the suite on 2 cores, longest first (seconds:
# eval 219, grasp_data 121, clutter_env 113, planner 106, grasp_execution 68, real_inputs 61,
# restate 55, warp_impl 55, eval_clear 53, training 52, gpem 43; bench/profile_suite.py); the
# rest follow in collection order. xdist hands a worker the next module while its current
# one still runs, so a long module queued late keeps one worker busy while the other has
# nothing left: longest first is the classic remedy. xdist would otherwise order the groups
# by their number of tests (pyproject.toml turns that off), which started the heavy MJX
# modules (few tests each) last: the two workers' last compilations came 65 s apart, with
# this order 5 s. The suite's time stayed (668 s in both runs): the two cores are busy
# throughout, so only less CPU work shortens it. A stale order costs only balance.
_LONGEST_FIRST = (
    "test_eval", "test_grasp_data", "test_clutter_env", "test_planner", "test_grasp_execution", "test_real_inputs",
    "test_restate", "test_warp_impl", "test_eval_clear", "test_training", "test_gpem",
)


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.module.__name__.rpartition(".")[2], len(rank)))  # stable: a module keeps its order
    if not config.pluginmanager.hasplugin("xdist"):  # -p no:xdist: one process, no groups
        return
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
