"""What tests/conftest.py hands the processes the tests start (xdist's workers and the
subprocesses): XLA's fast-compile preset, shared physics, and jemalloc where the system has
it. These are set in the environment, so a change in conftest's order could silently drop
them; each one here is read back from a child process."""

import ctypes.util
import os
import subprocess
import sys

PROGRAM = """
import os
maps = open("/proc/self/maps").read() if os.path.exists("/proc/self/maps") else ""
print("jemalloc", int("libjemalloc" in maps))
print("fast_compile", int("CPU_OPT_PRESET_FAST_COMPILE" in os.environ.get("XLA_FLAGS", "")))
print("shared_physics", os.environ.get("IDT_JAX_SHARED_PHYSICS", ""))
"""


def child():
    out = subprocess.run([sys.executable, "-c", PROGRAM], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and not out.stderr, out.stderr  # ld.so complains on stderr about a bad preload
    return dict(line.split(" ", 1) for line in out.stdout.splitlines())


def test_child_processes_get_the_suites_settings():
    got = child()
    assert got["fast_compile"] == "1" and got["shared_physics"] == "1"
    has_jemalloc = sys.platform == "linux" and ctypes.util.find_library("jemalloc") is not None
    assert got["jemalloc"] == str(int(has_jemalloc)), (os.environ.get("LD_PRELOAD"), got)
