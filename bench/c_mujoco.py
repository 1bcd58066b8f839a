"""C MuJoCo reference for the MJX benchmarks: ``mujoco.mj_step`` of one model, one process
per CPU core (spawned, so each has its own interpreter), summed steps/s."""

from __future__ import annotations

import multiprocessing as mp
import os
import time

import mujoco


def _worker(args):
    xml, qpos, ctrl, xfrc, n_steps = args
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.qpos[:], data.ctrl[:] = qpos, ctrl
    if xfrc is not None:
        data.xfrc_applied[:] = xfrc
    t = time.perf_counter()
    for _ in range(n_steps):
        mujoco.mj_step(model, data)
    return n_steps / (time.perf_counter() - t)


def steps_per_s(xml, qpos, ctrl, n_steps, xfrc=None) -> tuple[float, int]:
    """-> (steps/s summed over all cores, number of cores), from state (qpos, ctrl and the
    applied body forces xfrc (nbody, 6), e.g. the clutter env's parked-object holds)."""
    n = os.cpu_count()
    with mp.get_context("spawn").Pool(n) as pool:
        rates = pool.map(_worker, [(xml, qpos, ctrl, xfrc, n_steps)] * n)
    return float(sum(rates)), n
