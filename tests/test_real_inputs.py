"""A real camera's habits and a user's mistakes: every one gets an error that names the
problem and the fix, or an invalid grasp with its own reason, never a valid wrong grasp.
Planner only (no MJX): fast."""

import math

import numpy as np
import pytest

from idt_jax import camera, planner
from idt_jax.planner import PlannerConfig

H, W = 480, 640
TABLE, TOP = 0.60, 0.55
VV, UU = np.mgrid[0:H, 0:W]


def box_mask(cu=320, cv=240, hw=20, hh=35):
    return (np.abs(UU - cu) < hw) & (np.abs(VV - cv) < hh)


def scene(mask, table=TABLE, top=TOP):
    depth = np.full((H, W), table, np.float32)
    depth[mask] = top
    return depth


# ---------------------------------------------------------------------------------------
# Depth units


@pytest.mark.slow
def test_raw_millimetre_depth_is_refused_naming_the_scale():
    mask = box_mask()
    raw = np.round(scene(mask) * 1000).astype(np.uint16)  # a RealSense's z16 stream
    with pytest.raises(ValueError, match="depth_scale"):
        planner.plan_grasp(raw, mask)
    with pytest.raises(ValueError, match="depth_scale"):
        planner.plan_scene(raw, mask.astype(np.int32))
    with pytest.raises(ValueError, match="millimetres"):  # converted to float but not scaled
        planner.plan_grasp(raw.astype(np.float32), mask)
    g = planner.plan_grasp(raw.astype(np.float32) * 0.001, mask)  # the fix
    assert bool(g.valid), g.reason_name()


# ---------------------------------------------------------------------------------------
# Camera consistency


@pytest.mark.slow
def test_an_image_of_another_size_than_the_config_is_refused():
    depth = np.full((720, 1280), TABLE, np.float32)
    mask = np.zeros((720, 1280), bool)
    mask[300:380, 600:640] = True
    depth[mask] = TOP
    with pytest.raises(ValueError, match=r"1280 x 720.*640 x 480"):
        planner.plan_grasp(depth, mask)
    with pytest.raises(ValueError, match=r"1280 x 720.*640 x 480"):
        planner.plan_scene(depth, mask.astype(np.int32))
    config = PlannerConfig().for_camera(camera.Intrinsics().scaled(1280, 720))
    assert bool(planner.plan_grasp(depth, mask, config=config).valid)


@pytest.mark.parametrize(
    "field, value, phrase",
    [("fx", 0.0, "intrinsics.fx"), ("fy", 0.0, "intrinsics.fy"), ("fx", math.nan, "intrinsics.fx"),
     ("fy", -600.0, "intrinsics.fy"), ("cx", 700.0, "intrinsics.cx"), ("cy", -20.0, "intrinsics.cy"),
     ("cx", math.nan, "intrinsics.cx")],
)
def test_bad_intrinsics_are_refused_naming_the_field(field, value, phrase):
    bad = camera.Intrinsics().replace(**{field: value})
    with pytest.raises(ValueError, match=phrase):
        PlannerConfig(intrinsics=bad)
    with pytest.raises(ValueError, match=phrase):
        PlannerConfig().for_camera(bad)


# ---------------------------------------------------------------------------------------
# Degenerate geometry is never valid


def check_invalid(g, reason):
    assert not bool(g.valid) and g.reason_name() == reason, g.reason_name()
    for name in ("u", "v", "angle", "width", "depth", "quality"):
        assert np.isfinite(float(getattr(g, name))), name


def test_no_object_sample_on_the_closing_line_is_zero_width():
    # Two small blobs far apart, one mask: PCA's centroid lies between them and the closing
    # line across the pair's axis meets neither.
    mask = (np.hypot(UU - 250, VV - 240) < 9) | (np.hypot(UU - 390, VV - 240) < 9)
    check_invalid(planner.plan_grasp(scene(mask), mask, method="pca"), "zero_width")


@pytest.mark.slow
def test_no_table_returns_around_the_object_is_no_background():
    mask = box_mask()
    depth = np.zeros((H, W), np.float32)  # a black table the camera returns nothing for
    depth[mask] = TOP
    for method in planner.METHODS:
        check_invalid(planner.plan_grasp(depth, mask, method=method), "no_background")


@pytest.mark.slow
def test_tips_that_cannot_go_below_the_top_are_depth_above_top():
    mask = box_mask()
    depth = scene(mask, top=TABLE - 0.003)  # a 3 mm thin card: tips 5 mm above the table
    for method in planner.METHODS:
        check_invalid(planner.plan_grasp(depth, mask, method=method), "depth_above_top")


@pytest.mark.slow
def test_window_samples_without_the_objects_depth_are_no_depth_in_window():
    # A long bar (planned on every 2nd pixel) whose valid readings all lie on one parity
    # class of pixels: three of the four classes are invisible to the sample grid.
    mask = box_mask(hw=14, hh=110)
    reasons = []
    for a in (0, 1):
        for b in (0, 1):
            depth = scene(mask)
            holes = mask & ~((VV % 2 == a) & (UU % 2 == b))
            depth[holes] = 0.0
            g = planner.plan_grasp(depth, mask, method="idt")
            reasons.append(g.reason_name())
            if not bool(g.valid):
                check_invalid(g, "no_depth_in_window")
    assert reasons.count("no_depth_in_window") == 3, reasons


# ---------------------------------------------------------------------------------------
# Weights


@pytest.mark.slow
def test_non_finite_or_altered_weights_are_refused_at_load(tmp_path):
    import jax
    import jax.numpy as jnp

    from idt_jax import gpem, tiles

    model = gpem.init(jax.random.PRNGKey(0), tiles.IAF17, "scalar")
    gpem.save_model(tmp_path / "good", model)
    loaded, meta = gpem.load_model(tmp_path / "good")
    assert len(meta["sha256"]) == 64
    nan = model.replace(params=jax.tree.map(lambda a: a.at[(0,) * a.ndim].set(jnp.nan), model.params))
    gpem.save_model(tmp_path / "nan", nan)
    with pytest.raises(gpem.CheckpointError, match="non-finite"):
        gpem.load_model(tmp_path / "nan")
    # Weights swapped under the JSON (a valid file of another model): the checksum says so.
    other = gpem.init(jax.random.PRNGKey(1), tiles.IAF17, "scalar")
    gpem.save_model(tmp_path / "other", other)
    (tmp_path / "good.msgpack").write_bytes((tmp_path / "other.msgpack").read_bytes())
    with pytest.raises(gpem.CheckpointError, match="checksum"):
        gpem.load_model(tmp_path / "good")
    # The shipped weights carry and pass their checksums.
    for name in gpem.SHIPPED:
        assert len(gpem.pretrained_metadata(name)["sha256"]) == 64


def test_a_model_of_the_wrong_layout_names_both_layouts():
    mask = box_mask()
    with pytest.raises(ValueError, match=r"iaf17.*maf9"):
        planner.plan_grasp(scene(mask), mask, method="idt", params=planner.default_params("maf"))
    with pytest.raises(ValueError, match=r"maf9.*iaf17"):
        planner.plan_scene(scene(mask), mask.astype(np.int32), method="maf", params=planner.default_params("idt"))


# ---------------------------------------------------------------------------------------
# Configs


@pytest.mark.parametrize(
    "override, phrase",
    [
        (dict(num_objects=2.5), "num_objects must be an integer"),
        (dict(image_width=100.5), "image_width must be an integer"),
        (dict(settle_s=-0.1), "settle_s must be >= 0"),
        (dict(ray_chunks=0), "ray_chunks and placement_candidates must be >= 1"),
        (dict(placement_candidates=0), "ray_chunks and placement_candidates must be >= 1"),
        (dict(camera_height_m=0.05), "camera_height_m"),
        # One pass over every tile of every world: the bench's out-of-memory at 8,192 worlds.
        (dict(camera_caster="culled", ray_chunks=256), r"ray_chunks = 256: 256 passes must divide the 1200 tiles \(8 x 8 px\) of the culled caster.*240 or 300"),
        (dict(ray_chunks=7), r"must divide the 76800 pixels of the image.*6 or 8"),
        (dict(warp_optimization_level=4), "warp_optimization_level must be -1"),
        (dict(physics={"conee": "elliptic"}), "unknown ur5_clutter physics option"),
        (dict(schedule={"descend_s": -0.2}), "schedule.descend_s must be >= 0"),
        (dict(schedule={"stop": "protective"}), "stop must be one of"),
    ],
)
def test_clutter_env_refuses_what_it_cannot_honour(override, phrase):
    import envs

    with pytest.raises(ValueError, match=phrase):
        envs.make("ur5_clutter", **override)


def test_eval_config_refuses_empty_or_negative_counts():
    from envs import evaluation

    for name, value in (("scenes", 0), ("worlds_per_device", -1)):
        c = evaluation.default_config()
        c[name] = value
        with pytest.raises(ValueError, match=f"{name} must be an integer >= 1"):
            evaluation.validate_config(c)


def test_eval_config_refuses_unknown_policies_before_any_compilation():
    """A misspelt method, or a methods tuple that a shell flattened into one string, is named
    by the config check, not by the policy registry after the env was built."""
    from envs import evaluation

    import ml_collections

    for methods, phrase in ((("idt", "idt_pluss"), "unknown policy name\\(s\\) \\['idt_pluss'\\]"), ("idt,pca", "must be a tuple")):
        c = ml_collections.ConfigDict(dict(evaluation.default_config().to_dict(), methods=methods))
        with pytest.raises(ValueError, match=phrase):
            evaluation.validate_config(c)
    c = evaluation.default_config()
    c.methods = ("idt", "idt_plus_peak", "ggcnn")
    evaluation.validate_config(c)


@pytest.mark.parametrize("cli, config", [("eval.py", "configs/eval_quick.py"), ("train.py", "configs/fast.py")])
@pytest.mark.slow
def test_unknown_config_field_is_one_line_naming_it(cli, config):
    import os
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run(
        [sys.executable, cli, f"--config={config}", "--config.foo=1"], cwd=root, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 2
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "'foo'" in lines[0] and "workdir" in lines[0], out.stderr
