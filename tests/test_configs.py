"""Every shipped config loads; the arm sweep parses its arm list. No compilation: fast."""

import glob
import importlib
import os

import ml_collections
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NAMES = sorted(os.path.basename(p)[:-3] for p in glob.glob(os.path.join(ROOT, "configs", "*.py")) if not p.endswith("__init__.py"))


@pytest.mark.parametrize("name", NAMES)
def test_config_loads(name):
    c = importlib.import_module(f"configs.{name}").get_config()
    assert isinstance(c, ml_collections.ConfigDict) and "workdir" in c


def test_arm_sweep_takes_the_arms_to_run():
    arms = importlib.import_module("configs.eval_paper_arms")
    stops = lambda c: [s["schedule"]["stop"] for s in c.sweep]
    assert stops(arms.get_config()) == ["penetration", "none"]
    assert stops(arms.get_config("force, penetration,none")) == ["force", "penetration", "none"]
    with pytest.raises(ValueError, match="subset of"):
        arms.get_config("soft")
