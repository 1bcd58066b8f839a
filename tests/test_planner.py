"""The grasp planner on synthetic depth scenes drawn here, against NumPy references."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from idt_jax import camera, datagen, label_stats, planner
from idt_jax.planner import PlannerConfig
from idt_jax.tiles import IAF17

H, W = 480, 640
TABLE, TOP, OBSTACLE = 0.60, 0.55, 0.52  # metres from the camera
CFG = PlannerConfig()
# Object slots of every plan_scene here: tests/test_planner_golden.py's, so that the same
# compiled planner programs (method, config, downsample at 640 x 480) are compiled once per
# test run and loaded from its compilation cache elsewhere (tests/conftest.py).
MAX_OBJECTS = 6
# Finger tips of a grasp on a TOP..TABLE object: insertion_fraction of its 5 cm height.
TIP_DEPTH = TOP + min(max(CFG.insertion_fraction * (TABLE - TOP), CFG.insertion_m), CFG.finger_length_m - CFG.palm_clearance_m)
VV, UU = np.mgrid[0:H, 0:W].astype(np.float64)


def frame(cu, cv, major_deg):
    """Pixel coordinates along (a) and across (b) a major axis at major_deg (image angle)."""
    a = math.radians(major_deg)
    du, dv = UU - cu, VV - cv
    along = du * math.cos(a) - dv * math.sin(a)
    across = du * math.sin(a) + dv * math.cos(a)
    return along, across


def rectangle(cu, cv, width, length, major_deg):
    along, across = frame(cu, cv, major_deg)
    return (np.abs(along) < length / 2) & (np.abs(across) < width / 2)


def disc(cu, cv, r):
    return (UU - cu) ** 2 + (VV - cv) ** 2 < r**2


def c_shape(cu, cv, size, thick, major_deg):
    """A C: spine of length ``size`` along the major axis, two arms of length size/2."""
    along, across = frame(cu, cv, major_deg)
    spine = (np.abs(along) < size / 2) & (across > -size / 4) & (across < -size / 4 + thick)
    arms = ((np.abs(along - (size / 2 - thick / 2)) < thick / 2) | (np.abs(along + (size / 2 - thick / 2)) < thick / 2)) & (
        np.abs(across) < size / 4
    )
    return spine | arms


def l_shape(cu, cv, a, b, thick, rot_deg):
    along, across = frame(cu, cv, rot_deg)
    return ((along >= 0) & (along < a) & (across >= 0) & (across < thick)) | (
        (along >= 0) & (along < thick) & (across >= 0) & (across < b)
    )


def banana(cu, cv, radius, thick, span_deg, rot_deg):
    """An arc of a ring (a banana seen from above)."""
    ang = np.degrees(np.arctan2(-(VV - cv), UU - cu)) - rot_deg
    ang = (ang + 180) % 360 - 180
    r = np.hypot(UU - cu, VV - cv)
    return (np.abs(r - radius) < thick / 2) & (np.abs(ang) < span_deg / 2)


def scene(mask, obstacles=None, table=TABLE):
    depth = np.full((H, W), table, np.float32)
    if obstacles is not None:
        depth[obstacles] = OBSTACLE
    depth[mask] = TOP
    return depth


def segmented_scene(masks):
    """Depth (every object TOP on the TABLE) and segmentation (mask i has id i + 1)."""
    seg = np.zeros((H, W), np.int32)
    for i, m in enumerate(masks):
        seg[m] = i + 1
    depth = np.full((H, W), TABLE, np.float32)
    depth[seg > 0] = TOP
    return depth, seg


def reference_geometry(mask):
    """NumPy reference: PCA major axis (image angle, degrees) and r_f (percent)."""
    v, u = np.nonzero(mask)
    pts = np.stack([u, v], 1).astype(np.float64)
    mean = pts.mean(0)
    cov = np.cov((pts - mean).T, bias=True)
    evals, evecs = np.linalg.eigh(cov)
    major = evecs[:, np.argmax(evals)]
    major_deg = math.degrees(math.atan2(-major[1], major[0]))
    a = math.radians(major_deg)
    along = (pts[:, 0] - mean[0]) * math.cos(a) - (pts[:, 1] - mean[1]) * math.sin(a)
    across = (pts[:, 0] - mean[0]) * math.sin(a) + (pts[:, 1] - mean[1]) * math.cos(a)
    box = (np.ptp(along) + 1) * (np.ptp(across) + 1)
    return major_deg, (box - len(pts)) / box * 100


def angle_diff_deg(a, b):
    return abs((a - b + 90) % 180 - 90)


def gdict(g):
    return {k: np.asarray(v) for k, v in vars(g).items()}


# ---------------------------------------------------------------------------------------
# Geometry


@pytest.mark.parametrize("rot", [0.0, 17.0, 45.0, 90.0, 133.0])
def test_free_ratio_and_pca_of_rectangles_and_discs(rot):
    rect = rectangle(320, 240, 40, 110, rot)
    geo = planner.mask_geometry(rect)
    major = math.degrees(float(geo.rotation)) + 90
    assert angle_diff_deg(major, rot) < 1.0
    assert float(geo.free_ratio) < 6.0  # ~0 up to pixelisation of a rotated rectangle
    assert abs(float(geo.free_ratio) - reference_geometry(rect)[1]) < 0.5
    d = planner.mask_geometry(disc(300 + rot / 10, 200, 45))
    assert abs(float(d.free_ratio) - (1 - math.pi / 4) * 100) < 2.0


@pytest.mark.parametrize("rot", [0.0, 30.0, 75.0])
def test_free_ratio_of_l_and_c_shapes(rot):
    c = c_shape(320, 240, 120, 20, rot)
    # A C is symmetric about an axis along its spine: the box is its outer rectangle.
    outer = 120 * 60
    area = 120 * 20 + 2 * 20 * 40
    expect_c = (outer - area) / outer * 100
    geo = planner.mask_geometry(c)
    assert abs(float(geo.free_ratio) - expect_c) < 2.0 + 1.0 * (rot % 90 != 0)
    ell = l_shape(260, 180, 140, 80, 20, rot)
    _, ref = reference_geometry(ell)
    assert abs(float(planner.mask_geometry(ell).free_ratio) - ref) < 2.0
    assert float(planner.mask_geometry(ell).free_ratio) > 30


# ---------------------------------------------------------------------------------------
# IDT decisions


def hemmed_in(k, rot_deg, cu=320.0, cv=240.0, width=34, length=56):
    """A rectangle whose ring is all obstacles except ring cells k and k+8 (object frame)."""
    mask = rectangle(cu, cv, width, length, rot_deg + 90)  # major axis at rot+90: frame x at rot
    margin = CFG.margin_m * CFG.intrinsics.fx / TOP
    phi = math.radians(rot_deg)
    du, dv = UU - cu, VV - cv
    x = du * math.cos(phi) - dv * math.sin(phi)
    y = du * math.sin(phi) + dv * math.cos(phi)
    # The planner's box: extents of the mask's pixel centres, plus half a pixel each side.
    hw = (x[mask].max() - x[mask].min() + 1) / 2
    hl = (y[mask].max() - y[mask].min() + 1) / 2
    ex = [-hw - margin, -hw, -hw / 3, hw / 3, hw, hw + margin]
    ey = [-hl - margin, -hl, -hl / 3, hl / 3, hl, hl + margin]
    col = np.digitize(x, ex) - 1
    row = np.digitize(y, ey) - 1
    free_cells = {IAF17.ring_cells[k], IAF17.ring_cells[(k + 8) % 16]}
    inside = (col >= 0) & (col < 5) & (row >= 0) & (row < 5)
    ring = inside & ~((col >= 1) & (col <= 3) & (row >= 1) & (row <= 3))
    cell_free = np.zeros_like(ring)
    for r, c in free_cells:
        cell_free |= (row == r) & (col == c)
    # Obstacles fill the blocked ring cells.
    obstacles = ring & ~cell_free & ~mask
    return mask, obstacles


@pytest.mark.parametrize("rot", [0.0, 25.0, -60.0])
@pytest.mark.slow
def test_single_free_direction_is_chosen_and_rotates_with_the_scene(rot):
    angles_deg = datagen.pair_angles_deg(IAF17)
    for k in range(8):
        mask, obstacles = hemmed_in(k, rot)
        g = planner.plan_grasp(scene(mask, obstacles), mask, method="idt")
        assert bool(g.valid), (k, rot, g.reason_name())
        assert int(g.branch) == planner.BRANCH_WHOLE
        expect = angles_deg[k] + rot
        got = math.degrees(float(g.angle))
        assert angle_diff_deg(got, expect) < 1.0, (k, rot, got, expect)
        assert -90 - 1e-4 <= got < 90  # float32 -pi/2 is -90.0000025 deg


@pytest.mark.slow
def test_isolated_elongated_object_closes_across_minor_axis():
    for rot in (0.0, 40.0, 110.0):
        mask = rectangle(330, 250, 36, 120, rot)
        for method in ("idt", "pca"):
            g = planner.plan_grasp(scene(mask), mask, method=method)
            assert bool(g.valid)
            assert angle_diff_deg(math.degrees(float(g.angle)), rot - 90) < 1.5, method
            assert abs(float(g.u) - 330) < 2 and abs(float(g.v) - 250) < 2
            # Width: 36 px across at the object's depth, plus clearance.
            expect = 36 * TOP / CFG.intrinsics.fx + CFG.width_clearance_m
            assert abs(float(g.width) - expect) < 0.004
            assert abs(float(g.depth) - TIP_DEPTH) < 1e-4


@pytest.mark.parametrize(
    "mask",
    [
        c_shape(320, 240, 140, 22, 20.0),
        l_shape(250, 170, 170, 110, 24, -15.0),
        banana(320, 300, 110, 28, 140, 90.0),
    ],
    ids=["C", "L", "banana"],
)
def test_large_free_space_shapes_are_divided_and_grasped_on_the_mask(mask):
    g = planner.plan_grasp(scene(mask), mask, method="idt")
    assert bool(g.valid), g.reason_name()
    assert int(g.branch) == planner.BRANCH_DIVIDED
    assert float(g.free_ratio) >= 30
    u, v = int(round(float(g.u))), int(round(float(g.v)))
    near = mask[v - 2 : v + 3, u - 2 : u + 3]
    assert near.any(), "grasp point is off the object"
    # The pca baseline closes on the line through the centroid (off the object for these
    # shapes), centred on the object's chord there.
    p = planner.plan_grasp(scene(mask), mask, method="pca")
    vs, us = np.nonzero(mask)
    cu, cv = us.mean(), vs.mean()
    assert not mask[int(round(cv)), int(round(cu))]
    a = float(p.angle)
    off_line = -(float(p.u) - cu) * math.sin(a) - (float(p.v) - cv) * math.cos(a)
    assert abs(off_line) < 0.5, off_line


def test_gq_prefers_deeper_surroundings():
    mask = banana(320, 300, 130, 26, 110, 90.0)
    depth = scene(mask)
    depth[:, 320:][~mask[:, 320:]] = 0.68  # the table drops away on the right
    g = planner.plan_grasp(depth, mask, method="idt")
    assert bool(g.valid) and int(g.branch) == planner.BRANCH_DIVIDED
    assert float(g.u) > 330, float(g.u)
    # Mirrored: the left side deeper.
    depth = scene(mask)
    depth[:, :320][~mask[:, :320]] = 0.68
    g = planner.plan_grasp(depth, mask, method="idt")
    assert float(g.u) < 310, float(g.u)


def test_grasp_quality_edge_discount():
    d_env = jnp.array([0.65, 0.65, 0.65, 0.65])
    d_obj = jnp.array([0.55, 0.55, 0.55, 0.55])
    gq = np.asarray(planner.grasp_quality(d_env, d_obj, jnp.arange(4), 4, 0.9))
    np.testing.assert_allclose(gq, [0.09, 0.1, 0.1, 0.09], rtol=1e-5)
    # An edge subarea with a larger depth difference still wins (the paper's reason for 0.9).
    gq = np.asarray(planner.grasp_quality(jnp.array([0.70, 0.65, 0.65]), d_obj[:3], jnp.arange(3), 3, 0.9))
    assert int(np.argmax(gq)) == 0


@pytest.mark.slow
def test_maf_baseline_grasps_the_box_centre():
    mask = banana(320, 300, 110, 28, 100, 90.0)
    g = planner.plan_grasp(scene(mask), mask, method="maf")
    v, u = np.nonzero(mask)
    assert int(g.branch) == planner.BRANCH_BASELINE
    # On the closing line through the box centre (moved along it to the middle of the chord).
    a = float(g.angle)
    du, dv = float(g.u) - (u.min() + u.max()) / 2, float(g.v) - (v.min() + v.max()) / 2
    assert abs(-du * math.sin(a) - dv * math.cos(a)) < 1
    assert min(abs(math.degrees(float(g.angle)) - a) for a in (-90, -45, 0, 45)) < 1e-3


def test_too_wide_object_is_invalid():
    mask = disc(320, 240, 80)  # 160 px at 0.55 m: 14 cm across in every direction
    g = planner.plan_grasp(scene(mask), mask, method="idt")
    assert not bool(g.valid) and g.reason_name() == "too_wide"
    assert float(g.width) <= CFG.gripper_stroke_m + 1e-6  # float32


def test_wide_along_model_angle_falls_back_to_a_free_direction():
    # A 12 cm x 4 cm bar, pinned on both long sides: the model says "along the bar" (too
    # wide); no other pair is free, so the grasp is invalid rather than silently clipped.
    mask, obstacles = hemmed_in(4, 0.0, width=40, length=130)
    g = planner.plan_grasp(scene(mask, obstacles), mask, method="idt")
    assert not bool(g.valid) and g.reason_name() == "too_wide"
    # Free all round: the across direction fits (GPEM regresses the angle, about 1 degree
    # off on this bar; every fallback direction is 22.5 degrees away).
    g = planner.plan_grasp(scene(mask), mask, method="idt")
    assert bool(g.valid) and angle_diff_deg(math.degrees(float(g.angle)), 0.0) < 2


# ---------------------------------------------------------------------------------------
# Scenes, batching, camera


@pytest.mark.slow
def test_plan_scene_matches_single_object_planning():
    masks = [rectangle(150, 140, 30, 90, 20), disc(460, 150, 28), c_shape(320, 340, 130, 22, 0)]
    depth, seg = segmented_scene(masks)
    grasps = planner.plan_scene(depth, seg, method="idt", max_objects=MAX_OBJECTS)
    assert grasps.u.shape == (MAX_OBJECTS,)
    assert list(np.asarray(grasps.valid)) == [True] * 3 + [False] * (MAX_OBJECTS - 3)
    assert grasps.reason_name()[3:] == ["empty_mask"] * (MAX_OBJECTS - 3)
    bg = planner.estimate_background(depth)
    for i, m in enumerate(masks):
        one = planner.plan_grasp(depth, m, method="idt", background=bg)
        for k, v in gdict(one).items():
            np.testing.assert_allclose(np.asarray(getattr(grasps, k))[i], v, atol=1e-4, err_msg=k)



@pytest.mark.slow  # many planner configs compiled
def test_downsampled_planning_agrees_with_full_resolution():
    """downsample=2 plans on every 2nd pixel and returns full-resolution pixels: the same
    objects valid, centres within a small pixel, metric widths within 3 mm."""
    masks = [rectangle(150, 140, 30, 90, 20), rectangle(470, 160, 36, 60, -35), banana(320, 330, 90, 24, 120, 10)]
    depth, seg = segmented_scene(masks)
    for method in ("pca", "idt"):
        full, half = (jax.tree.map(lambda x: x[:3], planner.plan_scene(depth, seg, method=method, max_objects=MAX_OBJECTS,
                                                                       downsample=f))
                      for f in (1, 2))
        np.testing.assert_array_equal(np.asarray(half.valid), np.asarray(full.valid))
        np.testing.assert_array_equal(np.asarray(half.branch), np.asarray(full.branch))
        np.testing.assert_allclose(np.asarray(half.width), np.asarray(full.width), atol=0.003)
        # Whole-box grasps (the two bars) land on the same spot; the banana's band may differ.
        for i in (0, 1):
            assert abs(float(half.u[i] - full.u[i])) <= 2.0 and abs(float(half.v[i] - full.v[i])) <= 2.0
            assert angle_diff_deg(math.degrees(half.angle[i]), math.degrees(full.angle[i])) < 3.0
    assert seg[int(round(float(half.v[2]))), int(round(float(half.u[2])))] == 3  # idt: on the banana
    with pytest.raises(ValueError, match="downsample"):
        planner.plan_scene(depth, seg, downsample=7)


@pytest.mark.slow
def test_vmap_over_scenes():
    masks = np.stack([rectangle(300, 240, 30, 90, r) for r in (0, 30, 60)])
    depths = np.stack([scene(m) for m in masks])
    f = jax.jit(jax.vmap(lambda d, m: planner.plan_grasp(d, m, method="pca", background=jnp.float32(TABLE))))
    g = f(depths, masks)
    np.testing.assert_allclose(np.degrees(np.asarray(g.angle)), [-90, -60, -30], atol=1.5)


def test_camera_round_trip_and_world_pose():
    k = camera.Intrinsics()
    p = camera.pixel_to_camera(100.0, 50.0, 0.7, k)
    u, v, z = camera.camera_to_pixel(p, k)
    np.testing.assert_allclose([float(u), float(v), float(z)], [100, 50, 0.7], atol=1e-5)
    T = camera.look_down_extrinsics(jnp.array([0.5, 0.0, 0.8]))
    # The principal point at depth 0.6 lies 0.6 m below the camera.
    pose = camera.grasp_to_world(k.cx, k.cy, 0.3, 0.6, k, T)
    np.testing.assert_allclose(np.asarray(pose.position), [0.5, 0.0, 0.2], atol=1e-6)
    assert float(pose.yaw) == pytest.approx(0.3, abs=1e-5)  # image +u = world +x, -v = +y
    half = k.scaled(320, 240)
    assert half.fx == pytest.approx(307.5) and half.cx == pytest.approx(159.75)


def test_for_camera_scales_pixel_quantities():
    c = CFG.for_camera(camera.Intrinsics().scaled(320, 240))
    assert c.n_div_px == pytest.approx(15.0) and c.window_px == 64


@pytest.mark.slow  # many planner configs compiled
def test_large_objects_are_sampled_sparser_with_the_same_grasp():
    """Objects larger than the 128-sample window are planned on every 2nd (4th) pixel: the
    same grasps as planning them on every pixel of a window twice as wide."""
    masks = [rectangle(170, 150, 40, 180, 20), banana(250, 300, 110, 26, 110, 10), c_shape(520, 330, 150, 24, -15)]
    depth, seg = segmented_scene(masks)
    every_pixel = PlannerConfig(window_px=256)
    for method in ("pca", "maf", "idt"):
        sparse, dense = (jax.tree.map(lambda x: x[:3], planner.plan_scene(depth, seg, method=method, max_objects=MAX_OBJECTS,
                                                                          config=config))
                         for config in (CFG, every_pixel))
        assert bool(np.all(sparse.valid)) and bool(np.all(dense.valid))
        np.testing.assert_array_equal(np.asarray(sparse.branch), np.asarray(dense.branch))
        np.testing.assert_allclose(np.asarray(sparse.width), np.asarray(dense.width), atol=0.003)
        np.testing.assert_allclose(np.asarray(sparse.free_ratio), np.asarray(dense.free_ratio), atol=3.0)
        if method == "idt":  # (pca and maf grasp the banana's and the C's centres, off the object)
            for i in range(3):
                assert seg[int(round(float(sparse.v[i]))), int(round(float(sparse.u[i])))] == i + 1, i
        # The bar's whole-box grasp lands on the same spot at the same angle.
        assert abs(float(sparse.u[0] - dense.u[0])) <= 2.0 and abs(float(sparse.v[0] - dense.v[0])) <= 2.0
        assert angle_diff_deg(math.degrees(sparse.angle[0]), math.degrees(dense.angle[0])) < 3.0


@pytest.mark.parametrize("impl", ["one_pass", "per_label"])
def test_label_statistics_match_numpy(impl):
    """Both backends' whole-image statistics per label (CPU: scatter-adds; GPU: per-label
    reductions) against NumPy, with labels outside 1..K and holes (0 and NaN)."""
    rng = np.random.default_rng(0)
    labels = rng.integers(-1, 8, (48, 64)).astype(np.int32)
    depth = rng.uniform(0.3, 1.0, (48, 64)).astype(np.float32)
    depth[rng.random((48, 64)) < 0.1] = 0.0
    depth[rng.random((48, 64)) < 0.1] = np.nan
    fn = {"one_pass": label_stats.one_pass, "per_label": label_stats.per_label}[impl]
    stats = jax.jit(fn, static_argnums=2)(jnp.asarray(depth), jnp.asarray(labels), 5)
    ok = np.isfinite(depth) & (depth > 0)
    for k in range(5):
        mine = labels == k + 1
        np.testing.assert_array_equal(np.asarray(stats.per_row[k]), mine.sum(1))
        np.testing.assert_array_equal(np.asarray(stats.per_col[k]), mine.sum(0))
        assert int(stats.with_depth[k]) == (mine & ok).sum()
        assert float(stats.depth_sum[k]) == pytest.approx(float(depth[mine & ok].sum()), rel=1e-5)


@pytest.mark.slow
def test_object_larger_than_the_widest_window_is_reported():
    mask = rectangle(320, 240, 30, 100, 0)
    one_stride = PlannerConfig(window_px=64, max_stride=1)
    g = planner.plan_grasp(scene(mask), mask, method="idt", config=one_stride)
    assert not bool(g.valid) and g.reason_name() == "larger_than_window"
    g = planner.plan_grasp(scene(mask), mask, method="idt", config=PlannerConfig(window_px=64, max_stride=2))
    assert bool(g.valid) and abs(float(g.v) - 240) < 2 and abs(float(g.u) - 320) < 2
    with pytest.raises(ValueError, match="max_stride"):
        PlannerConfig(max_stride=3)


# ---------------------------------------------------------------------------------------
# Bad input (DESIGN.md section 11)


def assert_finite(g):
    for k, v in gdict(g).items():
        assert np.all(np.isfinite(v.astype(np.float64))), k


@pytest.mark.parametrize("method", planner.METHODS)
@pytest.mark.slow
def test_bad_masks_give_invalid_with_reason(method):
    depth = np.full((H, W), TABLE, np.float32)
    cases = {
        "empty_mask": np.zeros((H, W), bool),
        "mask_too_small": np.zeros((H, W), bool),
        "touches_border": rectangle(15, 240, 30, 80, 90),
        "no_depth": rectangle(320, 240, 30, 80, 0),
    }
    cases["mask_too_small"][100, 100] = True
    d_holes = depth.copy()
    d_holes[cases["no_depth"]] = np.nan
    for reason, mask in cases.items():
        d = d_holes if reason == "no_depth" else depth
        g = planner.plan_grasp(d, mask, method=method)
        assert not bool(g.valid) and g.reason_name() == reason, (method, reason, g.reason_name())
        assert_finite(g)


@pytest.mark.slow
def test_holes_inside_the_object_and_around_it():
    mask = rectangle(320, 240, 36, 110, 0)
    depth = scene(mask)
    rng = np.random.default_rng(0)
    holes = rng.random((H, W)) < 0.2
    depth[holes] = rng.choice([0.0, np.nan], holes.sum())
    for method in planner.METHODS:
        g = planner.plan_grasp(depth, mask, method=method)
        assert bool(g.valid), (method, g.reason_name())
        assert_finite(g)
        assert abs(float(g.depth) - TIP_DEPTH) < 1e-3
        if method != "maf":  # maf works in image axes; its 0 deg runs along this bar
            assert angle_diff_deg(math.degrees(float(g.angle)), 90.0) < 1.5  # major axis along u


def test_all_obstacle_ring_has_no_free_space():
    mask = rectangle(320, 240, 36, 70, 0)
    around = rectangle(320, 240, 36 + 80, 70 + 80, 0) & ~mask
    g = planner.plan_grasp(scene(mask, around), mask, method="idt")
    assert not bool(g.valid) and g.reason_name() == "no_free_space"
    assert_finite(g)


def test_bad_arguments_raise_clear_errors():
    depth = np.full((H, W), TABLE, np.float32)
    with pytest.raises(ValueError, match="unknown grasp method"):
        planner.plan_grasp(depth, depth > 0, method="gqcnn")
    with pytest.raises(ValueError, match="shape"):
        planner.plan_grasp(depth, np.zeros((10, 10), bool))
    with pytest.raises(ValueError, match="depth must be"):
        planner.plan_grasp(depth[None], np.zeros((1, H, W), bool))
    with pytest.raises(ValueError, match="edge_discount"):
        PlannerConfig(edge_discount=1.5)
    for clearance in (-0.001, 0.02):
        with pytest.raises(ValueError, match="peak_clearance_m"):
            PlannerConfig(peak_clearance_m=clearance)


def tall_cylinder_depth(center_uv, radius_m, top, table=TABLE, k=CFG.intrinsics):
    """Ray-cast depth of an upright cylinder (axis along the optical axis) standing on the
    table, seen by a pinhole camera: its top disc and the side wall perspective shows."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    xn, yn = (u - k.cx) / k.fx, (v - k.cy) / k.fy
    x0 = (center_uv[0] - k.cx) / k.fx * top
    y0 = (center_uv[1] - k.cy) / k.fy * top
    depth = np.full((H, W), table)
    on_top = (top * xn - x0) ** 2 + (top * yn - y0) ** 2 <= radius_m**2
    # Wall: the nearest z in [top, table] with |z * (xn, yn) - (x0, y0)| = r.
    a = xn**2 + yn**2
    b = -2 * (xn * x0 + yn * y0)
    c = x0**2 + y0**2 - radius_m**2
    disc = b * b - 4 * a * c
    z_wall = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * np.maximum(a, 1e-12))
    wall = ~on_top & (disc >= 0) & (z_wall >= top) & (z_wall <= table)
    depth[wall] = z_wall[wall]
    depth[on_top] = top
    return depth.astype(np.float32), on_top | wall


def test_width_of_a_tall_object_ignores_the_perspective_side_wall():
    # A 66 mm can, 10 cm tall, 12 cm off the optical axis: the camera sees its side wall,
    # which widens the mask by ~2 cm radially; the opening must follow the can's 66 mm.
    top = TABLE - 0.10
    cfg = PlannerConfig()
    for uv in ((320 + 130, 240), (320, 240 - 130), (320 - 100, 240 + 90)):
        depth, mask = tall_cylinder_depth(uv, 0.033, top)
        radial_px = np.hypot(*(np.argwhere(mask).mean(0)[::-1] - (320, 240)))
        assert radial_px > 80
        for method in ("pca", "idt"):
            g = planner.plan_grasp(depth, mask, method=method, config=cfg)
            assert bool(g.valid), (method, g.reason_name())
            assert abs(float(g.width) - (0.066 + cfg.width_clearance_m)) < 0.006, (method, uv, float(g.width))


# ---------------------------------------------------------------------------------------
# Pad clearance: a parallel gripper closes symmetrically about its grasp point


def two_pieces(cu, cv, r, gap):
    """Two discs side by side, one mask (a segmenter's object in two pieces)."""
    return disc(cu - r - gap / 2, cv, r) | disc(cu + r + gap / 2 + 6, cv + 8, r * 0.7)


def t_shape(cu, cv, bar, stem, thick, rot_deg):
    along, across = frame(cu, cv, rot_deg)
    return ((np.abs(along) < bar / 2) & (np.abs(across) < thick / 2)) | (
        (np.abs(along) < thick / 2) & (across >= 0) & (across < stem)
    )


def pad_overlaps(g, depth, mask, cfg=CFG):
    """NumPy reference: how many object pixels lie inside the two pad footprints of grasp
    ``g`` at its opening (each pad ``finger_thickness_m`` thick along the closing line,
    ``finger_width_m`` across it, its inner face at half the opening from the grasp point),
    with every pixel back-projected at its own depth."""
    k = cfg.intrinsics
    v, u = np.nonzero(mask)
    d = depth[v, u].astype(np.float64)
    x, y = (u - k.cx) * d / k.fx, (v - k.cy) * d / k.fy
    top = float(np.min(d))
    cx, cy = (float(g.u) - k.cx) * top / k.fx, (float(g.v) - k.cy) * top / k.fy
    a = float(g.angle)
    along = (x - cx) * math.cos(a) - (y - cy) * math.sin(a)
    across = (x - cx) * math.sin(a) + (y - cy) * math.cos(a)
    half = float(g.width) / 2
    in_strip = np.abs(across) <= cfg.finger_width_m / 2
    in_pad = (np.abs(along) >= half) & (np.abs(along) <= half + cfg.finger_thickness_m)
    return int(np.sum(in_strip & in_pad))


OFF_CHORD_SHAPES = {
    "C": c_shape(320, 240, 90, 20, 20.0),
    "L": l_shape(280, 200, 80, 60, 22, -15.0),
    "banana": banana(320, 300, 110, 28, 110, 90.0),
    "two_pieces": two_pieces(320, 240, 18, 6),
    "T": t_shape(320, 230, 80, 50, 18, 30.0),
    "wedge": (np.abs(frame(320, 240, 10.0)[1]) < 0.5 * (frame(320, 240, 10.0)[0] + 30)) & (np.abs(frame(320, 240, 10.0)[0]) < 30),
}


@pytest.mark.parametrize("method", planner.METHODS)
@pytest.mark.parametrize("shape", sorted(OFF_CHORD_SHAPES))
def test_pads_clear_the_object_when_the_grasp_point_is_off_the_chord_middle(method, shape):
    mask = OFF_CHORD_SHAPES[shape]
    depth = scene(mask)
    g = planner.plan_grasp(depth, mask, method=method)
    if not bool(g.valid):  # e.g. too wide along every free direction: nothing is commanded
        assert g.reason_name() in ("too_wide", "no_free_space"), g.reason_name()
        return
    assert pad_overlaps(g, depth, mask) == 0
    # The opening is the chord plus the clearance: the pads are not opened wider than needed.
    assert float(g.width) <= CFG.gripper_stroke_m + 1e-6


@pytest.mark.slow
def test_best_of_reports_the_present_objects_reason():
    from idt_jax import policies

    seg = np.zeros((H, W), np.int32)
    seg[200:203, 300:302] = 3  # 6 pixels: too small to plan, and the only object
    depth = np.where(seg > 0, TOP, TABLE).astype(np.float32)
    g = policies.best_of(planner.plan_scene(depth, seg, method="pca", max_objects=MAX_OBJECTS))
    assert not bool(g.valid) and g.reason_name() == "mask_too_small"
    empty = policies.best_of(planner.plan_scene(depth, np.zeros_like(seg), method="pca", max_objects=MAX_OBJECTS))
    assert g.reason_name() != empty.reason_name() == "empty_mask"
    seg[100:160, 100:140] = 2  # a plannable object beside it: it wins
    depth = np.where(seg > 0, TOP, TABLE).astype(np.float32)
    g = policies.best_of(planner.plan_scene(depth, seg, method="pca", max_objects=MAX_OBJECTS))
    assert bool(g.valid) and 100 <= float(g.u) <= 140


@pytest.mark.parametrize("rot", [0.0, 25.0])
def test_idt_plus_judges_neighbours_by_the_finger_tips(rot):
    """A 100 mm object (tips planned 60 mm above the table) hemmed in except ring cells k
    and k + 8: neighbours 80 mm tall (above the tips) leave pair k the only free direction;
    30 mm tall (the pads pass above them), every direction is free and the grasp closes
    across the minor axis, as for an isolated object."""
    top, tall, low = TABLE - 0.10, TABLE - 0.08, TABLE - 0.03
    tip = top + min(max(CFG.insertion_fraction * 0.10, CFG.insertion_m), CFG.finger_length_m - CFG.palm_clearance_m)
    assert tall < tip < low  # the scene is what the docstring says
    angles_deg = datagen.pair_angles_deg(IAF17)
    for k in (1, 3, 6):
        mask, obstacles = hemmed_in(k, rot)
        for neighbour, expect in ((tall, angles_deg[k] + rot), (low, rot)):
            depth = np.full((H, W), TABLE, np.float32)
            depth[obstacles] = neighbour
            depth[mask] = top
            g = planner.plan_grasp(depth, mask, method="idt_plus")
            assert bool(g.valid), (k, neighbour, g.reason_name())
            assert abs(float(g.depth) - tip) < 1e-4
            assert angle_diff_deg(math.degrees(float(g.angle)), expect) < 1.0, (k, neighbour, math.degrees(float(g.angle)), expect)


def test_idt_plus_tile_is_measured_from_the_finger_tips():
    """The tip-referenced normalisation against a NumPy statement: (area depth - tip depth)
    / 0.1 m, an empty area filled with free space; the tip 40 mm below a 100 mm object's top."""
    from idt_jax import proposals, tiles

    top = TABLE - 0.10
    tip = float(proposals.finger_tip_depth(jnp.float32(top), jnp.float32(TABLE), CFG))
    area_depth = np.array([TABLE, 0.0, TABLE - 0.08])  # a free cell, an empty one, a blocked one
    values, filled, level = tiles.normalise_to_level(
        jnp.asarray([*area_depth, *([TABLE] * (IAF17.n_areas - 3))], jnp.float32),
        jnp.asarray([True, False, True] + [True] * (IAF17.n_areas - 3)), jnp.float32(tip), IAF17)
    v = np.asarray(values)
    np.testing.assert_allclose(v[:3], [(TABLE - tip) / 0.1, (TABLE - tip) / 0.1, (TABLE - 0.08 - tip) / 0.1], atol=1e-5)
    assert v[0] > 0 > v[2] and float(level) == pytest.approx(tip)
    assert tip == pytest.approx(top + 0.04, abs=1e-6)  # 60% of 100 mm, capped at 40 mm


@pytest.mark.slow
def test_idt_plus_is_a_policy_that_plans_on_the_synthetic_scene():
    from idt_jax import policies
    from idt_jax.synthetic import draw_scene

    depth, seg = draw_scene(np.random.default_rng(0))
    assert "idt_plus" in policies.names()
    policy = policies.make("idt_plus", policies.PolicyContext(planner.PlannerConfig(), max_objects=5))
    g = jax.jit(policy)(jnp.asarray(depth), jnp.asarray(seg), jax.random.PRNGKey(0))
    assert bool(g.valid) and int(seg[int(round(float(g.v))), int(round(float(g.u)))]) > 0


def palm_holds_taller_sample(depth, grasp, cfg):
    """NumPy reference of the palm check: back-project every pixel with its own depth, put
    the palm's footprint (cfg.palm_length_m along the closing line, palm_width_m across) on
    the grasp point at the top's depth, and ask whether a pixel inside stands above the
    palm's underside (finger_length_m above the finger tips)."""
    k = cfg.intrinsics
    x = (UU - k.cx) * depth / k.fx
    y = (VV - k.cy) * depth / k.fy
    gx = (float(grasp.u) - k.cx) * float(grasp.surface_depth) / k.fx
    gy = (float(grasp.v) - k.cy) * float(grasp.surface_depth) / k.fy
    a = float(grasp.angle)
    along = (x - gx) * math.cos(a) - (y - gy) * math.sin(a)
    across = (x - gx) * math.sin(a) + (y - gy) * math.cos(a)
    under = (np.abs(along) <= cfg.palm_length_m / 2) & (np.abs(across) <= cfg.palm_width_m / 2)
    return bool(np.any(under & (depth > 0) & (depth < float(grasp.depth) - cfg.finger_length_m)))


@pytest.mark.parametrize("method", ["idt", "idt_plus"])
def test_palm_check_turns_the_gripper_away_from_a_taller_neighbour(method):
    """A 50 mm box, 39 x 72 mm (closed across its 39 mm), and a 100 mm neighbour 45 mm
    from its axis along the closing line: beyond the tile's ring and the pads, inside the
    110 mm palm. Without the palm check the planner closes towards the neighbour and the
    palm would land on it; with it, the planner turns 90 degrees (the 72 mm chord fits the
    stroke) and the palm is clear. Without the neighbour both plan the same grasp."""
    import dataclasses

    target = (np.abs(UU - 320) < 22) & (np.abs(VV - 240) < 40)
    scene = np.full((H, W), TABLE)
    scene[target] = TOP
    crowded = scene.copy()
    crowded[(UU >= 320 + 56) & (UU < 320 + 110) & (np.abs(VV - 240) < 60)] = TABLE - 0.10
    checked = dataclasses.replace(CFG, palm_check=True)
    plain_g = planner.plan_grasp(crowded, target, method=method, config=CFG)
    palm_g = planner.plan_grasp(crowded, target, method=method, config=checked)
    assert bool(plain_g.valid) and bool(palm_g.valid)
    assert abs(math.degrees(float(plain_g.angle))) < 1.0 and palm_holds_taller_sample(crowded, plain_g, CFG)
    assert abs(abs(math.degrees(float(palm_g.angle))) - 90.0) < 1.0 and not palm_holds_taller_sample(crowded, palm_g, CFG)
    assert float(palm_g.width) > 0.072 and float(palm_g.depth) == pytest.approx(float(plain_g.depth))
    alone_plain = planner.plan_grasp(scene, target, method=method, config=CFG)
    alone_palm = planner.plan_grasp(scene, target, method=method, config=checked)
    for field in ("u", "v", "angle", "width", "depth", "valid", "reason"):
        assert np.asarray(getattr(alone_palm, field)) == np.asarray(getattr(alone_plain, field)), field


def test_palm_policies_are_registered_and_turn_the_palm_check_on():
    from idt_jax import policies

    assert {"idt_palm", "idt_plus_palm"} <= set(policies.names())
    context = policies.PolicyContext(CFG, max_objects=5)
    assert policies._with_palm_check(context).planner_config.palm_check and not context.planner_config.palm_check
    with pytest.raises(ValueError, match="palm_width_m must be > 0"):
        PlannerConfig(palm_width_m=0.0)


def ring_cell_centre(k, half_w, half_l, m):
    """NumPy statement of DESIGN.md's IAF17 ring: the metric centre (x across the minor
    axis, y along the major) of ring cell k (counter-clockwise from right of centre), from
    the grid's column and row edges (margin, the width or length in thirds, margin)."""
    xs = np.array([-half_w - m, -half_w, -half_w / 3, half_w / 3, half_w, half_w + m])
    ys = np.array([-half_l - m, -half_l, -half_l / 3, half_l / 3, half_l, half_l + m])
    # The ring's 16 cells in counter-clockwise order as (column, row) of the 5 x 5 grid,
    # rows counted upwards from the bottom, starting at the cell right of centre.
    ring = [(4, 2), (4, 3), (4, 4), (3, 4), (2, 4), (1, 4), (0, 4), (0, 3), (0, 2), (0, 1), (0, 0), (1, 0), (2, 0),
            (3, 0), (4, 0), (4, 1)]
    c, r = ring[k]
    return (xs[c] + xs[c + 1]) / 2, (ys[r] + ys[r + 1]) / 2


@pytest.mark.parametrize("half_w,half_l,m", [(25.0, 37.0, 20.0), (12.0, 40.0, 9.0), (30.0, 30.0, 20.0)])
def test_aimed_classes_point_at_their_ring_cells(half_w, half_l, m):
    """idt_aimed's mapping: every IAF17 class angle k x 22.5 degrees becomes the direction of
    ring cell k's centre in the box's proportions (the cell the GPEM judged), continuous in
    between, odd in the angle."""
    from idt_jax.proposals import aim_at_ring_cells

    classes = np.deg2rad(np.arange(-3, 5) * 22.5).astype(np.float32)  # -67.5 .. 90
    aimed = np.asarray(aim_at_ring_cells(jnp.asarray(classes), half_w, half_l, m))
    for k, a in zip(np.arange(-3, 5) % 16, aimed):
        x, y = ring_cell_centre(int(k), half_w, half_l, m)
        expected = math.atan2(y, x)
        diff = (a - expected + math.pi / 2) % math.pi - math.pi / 2  # the same closing line
        assert abs(diff) < 1e-5, (k, math.degrees(a), math.degrees(expected))
    fine = np.deg2rad(np.linspace(-89.0, 89.0, 357)).astype(np.float32)
    mapped = np.asarray(aim_at_ring_cells(jnp.asarray(fine), half_w, half_l, m))
    np.testing.assert_allclose(mapped, -mapped[::-1], atol=1e-6)
    assert np.all(np.diff(mapped) > 0)  # monotone: no two classes swap sides


def _plans_every_object_its_reference_plans(variant, reference):
    """On the synthetic scene ``variant`` is a registered policy, plans every object
    ``reference`` plans (at least 3) and puts each grasp on its own object."""
    from idt_jax import policies
    from idt_jax.synthetic import draw_scene

    depth, seg = draw_scene(np.random.default_rng(0))
    assert variant in policies.names()
    base = planner.plan_scene(depth, seg, method=reference, max_objects=5)
    got = planner.plan_scene(depth, seg, method=variant, max_objects=5)
    np.testing.assert_array_equal(np.asarray(got.valid), np.asarray(base.valid))
    assert int(np.sum(np.asarray(got.valid))) >= 3
    for i in np.flatnonzero(np.asarray(got.valid)):
        assert int(seg[int(round(float(got.v[i]))), int(round(float(got.u[i])))]) == i + 1
    return depth, seg


@pytest.mark.slow
def test_idt_aimed_plans_idt_grasps_aimed_at_their_cells():
    """idt_aimed plans what idt plans on the synthetic scene, and runs as a jitted policy."""
    from idt_jax import policies

    depth, seg = _plans_every_object_its_reference_plans("idt_aimed", "idt")
    policy = policies.make("idt_aimed", policies.PolicyContext(planner.PlannerConfig(), max_objects=5))
    g = jax.jit(policy)(jnp.asarray(depth), jnp.asarray(seg), jax.random.PRNGKey(0))
    assert bool(g.valid)


@pytest.mark.slow
def test_idt_plus_peak_plans_the_synthetic_scene_and_reads_ring_cells_at_their_peaks():
    """idt_plus_peak plans what idt_plus plans on the synthetic scene; with every ring cell
    uniform (one height per cell, as the generator draws them) its grasp is idt_plus's,
    since a cell's peak is then its mean."""
    _plans_every_object_its_reference_plans("idt_plus_peak", "idt_plus")
    lone = np.full((480, 640), 0.65, np.float32)  # one box alone on the table
    lone_seg = np.zeros((480, 640), np.int32)
    lone[200:280, 280:400], lone_seg[200:280, 280:400] = 0.60, 1
    a = planner.plan_scene(lone, lone_seg, method="idt_plus", max_objects=1)
    b = planner.plan_scene(lone, lone_seg, method="idt_plus_peak", max_objects=1)
    np.testing.assert_allclose([float(b.angle[0]), float(b.u[0]), float(b.v[0])], [float(a.angle[0]), float(a.u[0]), float(a.v[0])])


def test_median3_matches_a_pixel_loop_reference():
    """proposals.median3: each sample's median over its valid 3 x 3 neighbours (holes and
    the outside left out), NaN where none is valid."""
    from idt_jax import proposals

    rng = np.random.default_rng(3)
    depth = rng.uniform(0.5, 0.6, (7, 9)).astype(np.float32)
    depth[rng.uniform(size=depth.shape) < 0.3] = 0.0
    depth[0:3, 0:3] = 0.0  # a pixel whose neighbours are all holes
    want = np.full(depth.shape, np.nan, np.float32)
    for i in range(depth.shape[0]):
        for j in range(depth.shape[1]):
            block = depth[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2]
            valid = block[block > 0]
            if valid.size:
                want[i, j] = np.median(valid)
    got = np.asarray(proposals.median3(jnp.asarray(depth)))
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_allclose(got[~np.isnan(want)], want[~np.isnan(want)], rtol=0, atol=1e-7)


def test_median3_top_reading_is_less_biased_by_depth_noise():
    """A flat top under 3 mm of Gaussian depth noise: the mask's minimum reads it well above
    the true top (the grasp planned high), the 3 x 3 median's minimum less than half as far;
    on the exact image both read the top exactly."""
    mask = rectangle(320, 240, 40, 70, 20.0)
    exact = scene(mask)
    noisy = exact.copy()
    noisy[mask] += np.random.default_rng(0).normal(0.0, 0.003, int(mask.sum())).astype(np.float32)
    smooth = PlannerConfig(top_reading="median3_min")
    tops = {}
    for name, config in (("min", CFG), ("median3_min", smooth)):
        for image, depth in (("exact", exact), ("noisy", noisy)):
            g = planner.plan_grasp(depth, mask, method="pca", config=config, background=jnp.float32(TABLE))
            assert bool(g.valid), (name, image)
            tops[name, image] = float(g.surface_depth)
    assert tops["min", "exact"] == pytest.approx(TOP, abs=1e-6)
    assert tops["median3_min", "exact"] == pytest.approx(TOP, abs=1e-6)
    bias_min, bias_median = TOP - tops["min", "noisy"], TOP - tops["median3_min", "noisy"]
    assert bias_min > 0.006  # the least of ~2,800 readings: here 3.9 sigma above the top
    assert 0 < bias_median < 0.5 * bias_min
    with pytest.raises(ValueError, match="top_reading"):
        PlannerConfig(top_reading="mean")
