"""Every shipped config loads; the arm sweep parses its arm list. No compilation: fast."""

import glob
import importlib
import os

import ml_collections
import numpy as np
import pytest

from envs import objects
from idt_jax import camera, config_check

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


def test_override_check_reads_a_config_argument():
    """``--config=path:argument`` (ml_collections' syntax) reaches get_config in the check
    that runs before the flags are parsed."""
    path = os.path.join(ROOT, "configs", "eval_paper_arms.py")
    c = config_check.load_config(f"{path}:force,none")
    assert [s["schedule"]["stop"] for s in c.sweep] == ["force", "none"]
    assert config_check.unknown_override([f"--config={path}:force", "--config.scenes=5"]) is None
    assert "nope" in config_check.unknown_override([f"--config={path}:force", "--config.nope=5"])


@pytest.mark.parametrize("path, group", [("eval_quick.py", "env"), ("dense.py:fast", "data.env")])
@pytest.mark.filterwarnings("ignore:the load_module:DeprecationWarning")  # ml_collections' config-file loader
def test_every_env_option_can_be_set_on_the_command_line(path, group):
    """ml_collections' flags set only the fields a config holds: an evaluation's and the
    generator's ``env`` hold every clutter option, so one that no config file sets
    (``camera_caster``), a nested one and the README's example parse and reach the env."""
    from absl import flags
    from ml_collections import config_flags

    from envs import clutter, evaluation

    options = set(clutter.default_config().keys())
    prefix = f"--config.{group}"
    argv = [f"--config={os.path.join(ROOT, 'configs', path)}", f"{prefix}.camera_caster=culled",
            f"{prefix}.depth_noise_std_m=0.002", f"{prefix}.schedule.hold_s=0.5"]
    assert config_check.unknown_override(argv) is None
    flag_values = flags.FlagValues()
    config_flags.DEFINE_config_file("config", None, "", flag_values=flag_values, lock_config=True, sys_argv=["test", *argv])
    flag_values(["test", *argv])
    c = flag_values.config
    env = c.env if group == "env" else c.data.env
    assert (env.camera_caster, env.depth_noise_std_m, env.schedule.hold_s) == ("culled", 0.002, 0.5)
    if group == "env":  # the run sets object_set from its experiments: not an option here
        assert set(env.keys()) == options - {"object_set"}
        assert "object_set" in config_check.unknown_override([argv[0], f"{prefix}.object_set=exp2"])
        made = evaluation.make_env(c).config
        assert (made.camera_caster, made.depth_noise_std_m, made.schedule.hold_s) == ("culled", 0.002, 0.5)
    else:
        assert set(env.keys()) == options


@pytest.mark.parametrize("path", ["eval_paper_realsense.py", "eval_sensing.py:miss", "eval_sensing.py:noise"])
def test_sensing_configs_keep_every_sensor_field_settable(path):
    """A config that turns a sensor model on keeps the model's other fields (the command
    line can set them) instead of replacing the group with the one it changes."""
    from envs import clutter

    full = clutter.default_config()
    c = config_check.load_config(os.path.join(ROOT, "configs", path))
    for group in ("depth_model", "segmentation_model"):
        assert set(c.env[group].keys()) == set(full[group].keys())
    assert c.env.depth_model.enabled or c.env.segmentation_model.enabled


def test_density_sweep_takes_the_levels_to_run():
    density = importlib.import_module("configs.eval_density")
    gaps = lambda c: [tuple(s["gap_m"]) for s in c.sweep]
    assert len(gaps(density.get_config())) == len(density.LEVELS_MM) >= 5
    assert gaps(density.get_config("0,3")) == [(0.002, 0.008), (0.02, 0.035)]
    assert density.get_config("0,3").workdir != density.get_config().workdir
    for bad in ("7", "a"):
        with pytest.raises(ValueError, match="indices into"):
            density.get_config(bad)


def test_clear_protocol_sweeps_the_density_presets():
    clear = importlib.import_module("configs.eval_clear")
    from envs import clutter

    assert clear.get_config().sweep == () and clear.get_config().protocol == "clear"
    presets = clear.get_config("presets")
    assert [s["gap_m"] for s in presets.sweep] == list(clutter.DENSITY_PRESETS) == ["packed", "loose", "sparse"]
    assert presets.workdir != clear.get_config().workdir
    with pytest.raises(ValueError, match="presets"):
        clear.get_config("dense")


def test_sweeps_over_runtime_data_share_one_compiled_runner():
    """The arm model, the gap range and the sensor models' numbers are data of the compiled
    evaluation runner: env configs that differ only there have one signature; an enabled
    flag or an image size makes another."""
    from envs import evaluation

    sig = lambda **kw: evaluation._without_runtime_data(_env_config(**kw))
    base = sig()
    assert sig(gap_m="sparse") == base
    assert sig(schedule={"stop": "none"}) == base
    assert sig(depth_model={"subpixel": 0.2}, segmentation_model={"grow_px": 2, "merge_prob": 0.5}) == base
    assert sig(segmentation_model={"enabled": True}) != base
    assert sig(image_width=64) != base


def _env_config(**overrides):
    from envs import clutter

    c = clutter.default_config()
    for k, v in overrides.items():
        if isinstance(v, dict):
            for kk, vv in v.items():
                c[k][kk] = vv
        else:
            c[k] = v
    return c


def test_the_miss_axis_threshold_makes_the_plum_small_and_the_boxes_not():
    # Each object's top in the env's image, by its geometry: a sphere's silhouette at its
    # equator's height, a single box's top face at its top; a threshold below every object would
    # make the miss axis miss nothing.
    sensing = importlib.import_module("configs.eval_sensing")
    env = sensing.get_config("miss").env
    threshold = env.segmentation_model["miss_area_px"]
    fx = camera.Intrinsics().scaled(env.image_width, env.image_height).fx
    scale = lambda z: (fx / (env.camera_height_m - z)) ** 2  # pixels per square metre at height z
    plum = objects.OBJECTS["plum"].geoms[0]
    assert np.pi * plum.size[0] ** 2 * scale(plum.size[0]) < threshold
    for spec in objects.OBJECTS.values():
        if len(spec.geoms) == 1 and spec.geoms[0].kind == "box":
            (box,) = spec.geoms
            assert 4 * box.size[0] * box.size[1] * scale(box.pos[2] + box.size[2]) > threshold, spec.name


def test_sensing_sweep_enables_its_model_and_sweeps_one_field():
    sensing = importlib.import_module("configs.eval_sensing")
    c = sensing.get_config("grow")
    assert c.env.segmentation_model["enabled"] and [s["segmentation_model"]["grow_px"] for s in c.sweep] == [-2, -1, 0, 1, 2]
    assert sensing.get_config("miss").env.segmentation_model["miss_area_px"] == sensing.small_object_area_px(c.env) == 560
    for bad in ("blur", "noise,"):
        with pytest.raises(ValueError, match="axis must be one of"):
            sensing.get_config(bad)
    for bad in ("grow,grow", "grow=1,grow=1", "grow,grow=1"):
        with pytest.raises(ValueError, match="asked for twice"):
            sensing.get_config(bad)
    for bad in ("grow=3", "grow=0.5", "noise=x", "noise=0.3"):
        with pytest.raises(ValueError, match="is not one of its levels"):
            sensing.get_config(bad)


def test_sensing_single_levels_keep_their_axis_order_and_the_mixed_run_rule():
    """``AXIS=LEVEL`` items run those levels only (a stopped run's remainder), in the axis's
    order, with the same settings as the full run's entries for those levels."""
    sensing = importlib.import_module("configs.eval_sensing")
    rest, full = sensing.get_config("noise=0.2,grow=2,grow=0"), sensing.get_config("noise,grow")
    want = [full.sweep[4], full.sweep[7], full.sweep[9]]  # noise 0.2, grow 0, grow 2
    assert list(rest.sweep) == want
    assert rest.env.depth_model.to_dict() == full.env.depth_model.to_dict()
    assert [s["segmentation_model"]["grow_px"] for s in sensing.get_config("grow=-1").sweep] == [-1]


def test_sensing_axes_in_one_run_measure_what_their_own_runs_would():
    """noise,grow in one run (one compilation): both models on, the depth model's terms off
    in the config, each noise level setting all four of them (the D435 defaults beside its
    disparity error), each grow level setting only its own field: the seg axis sees exact
    depth, the noise axis exact masks (grow 0). Every level's env differs from the
    single-axis run's only in runtime data."""
    from envs import clutter, evaluation, sensing as sensing_lib

    sensing = importlib.import_module("configs.eval_sensing")
    both, alone = sensing.get_config("noise,grow"), {a: sensing.get_config(a) for a in ("noise", "grow")}
    assert both.env.depth_model.enabled and both.env.segmentation_model.enabled
    assert len(both.sweep) == len(alone["noise"].sweep) + len(alone["grow"].sweep)
    assert both.workdir != alone["noise"].workdir
    d435 = sensing_lib.DepthModel()
    for setting, own in zip(both.sweep, alone["noise"].sweep + alone["grow"].sweep):
        merged = evaluation._merged(both.env.to_dict(), setting)
        single = evaluation._merged((alone["noise"] if "depth_model" in own else alone["grow"]).env.to_dict(), own)
        params = lambda d: sensing_lib.sensing_params(sensing_lib.DepthModel(**d["depth_model"]),
                                                      sensing_lib.SegmentationModel(**d["segmentation_model"]))
        got, want = params(merged), params(single)
        if "segmentation_model" in own:  # the single grow run has its depth model off: exact depth
            assert (float(got.subpixel), bool(got.shadow), float(got.edge_dropout), float(got.quantum_m)) == (0, False, 0, 0)
            assert int(got.grow_px) == int(want.grow_px)
        else:  # the single noise run has its masks exact
            assert float(got.subpixel) == float(want.subpixel) and bool(got.shadow) == d435.shadow
            assert (float(got.edge_dropout), float(got.quantum_m)) == pytest.approx((d435.edge_dropout, d435.quantum_m))
            assert (int(got.grow_px), float(got.merge_prob), float(got.miss_prob)) == (0, 0.0, 0.0)
    sig = lambda s: evaluation._without_runtime_data(_env_config(**evaluation._merged(both.env.to_dict(), s)))
    assert len({sig(s) for s in both.sweep}) == 1
    assert clutter.default_config().depth_model.shadow is True


# Rays one vmapped call casts in one pass (worlds x pixels / ray_chunks): each is tested
# against every geom the camera sees, so this sets the caster's memory. The most that ran
# on one H100: eval_paper.py, 1000 worlds x 320 x 240 / 8 passes.
MOST_RAYS_PER_PASS = 1000 * 320 * 240 // 8


def _batched_env_configs(c):
    """(worlds per vmapped call, env overrides) of a config that runs the clutter env batched."""
    if "data" in c and "env" in c.data:  # grasp-data generation (configs/dense.py)
        yield int(c.data.vmap_worlds) or int(c.data.worlds_per_call), c.data.env
    if "env" in c and "worlds_per_device" in c:  # evaluations
        yield int(c.vmap_worlds) or int(c.worlds_per_device), c.env


@pytest.mark.parametrize("name", NAMES)
def test_ray_cast_passes_stay_within_what_ran(name):
    from envs import clutter

    defaults = clutter.default_config()
    for worlds, env in _batched_env_configs(importlib.import_module(f"configs.{name}").get_config()):
        get = lambda k: env[k] if k in env else defaults[k]
        rays = worlds * int(get("image_width")) * int(get("image_height")) // int(get("ray_chunks"))
        assert rays <= MOST_RAYS_PER_PASS, f"{name}: {worlds} worlds cast {rays:,} rays per pass; raise env.ray_chunks"
