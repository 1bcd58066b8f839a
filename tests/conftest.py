"""Shared test setup.

* The ``slow`` marker: tests that compile MJX physics (minutes of XLA compilation on a
  CPU), run a training or a CLI process, or compile many planner configurations.
  ``python -m pytest -m "not slow"`` is the quick tier (no MJX physics).
* Workers: pytest-xdist distributes by ``xdist_group``; every test without a group gets
  its module's name, so a module's fixtures (compiled once) stay on one worker, and modules
  that share a session fixture can name one group and one worker.
"""

import pytest

import envs  # noqa: F401  (first: it picks MuJoCo's headless GL back end before any test imports mujoco)


def pytest_collection_modifyitems(config, items):
    if not config.pluginmanager.hasplugin("xdist"):  # -p no:xdist: one process, no groups
        return
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
