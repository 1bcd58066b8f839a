"""envs/raycast.py against C MuJoCo's own ray caster (mj_ray, one ray at a time in plain
Python) on a world of rotated boxes, spheres and capsules over a plane. (The env's camera
with this caster against its mjx.ray camera: tests/test_clutter_env.py.)"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from envs import raycast

XML = """
<mujoco>
  <worldbody>
    <geom name="table" type="plane" size="0 0 0.05"/>
    <geom name="tile" type="plane" size="0.05 0.04 0.01" pos="-0.2 0.15 0.02" euler="0 0 30"/>
    <geom type="box" size="0.03 0.02 0.01" pos="0.05 0.02 0.01" euler="0 0 35"/>
    <geom type="box" size="0.04 0.01 0.02" pos="-0.08 -0.05 0.03" euler="20 10 -50"/>
    <geom type="sphere" size="0.026" pos="0.12 -0.1 0.026"/>
    <geom type="capsule" size="0.012 0.05" pos="-0.1 0.1 0.012" euler="90 0 20"/>
    <geom type="capsule" size="0.015 0.03" pos="0.15 0.12 0.045"/>
    <geom type="box" size="0.02 0.02 0.02" pos="0 0 0.9"/>
  </worldbody>
</mujoco>
"""
ORIGIN = np.array([0.01, -0.02, 0.65])


def directions(n=48):
    """A fan of directions from above: a grid over +-0.45 in x and y at z = -1, with
    axis-parallel ones (exact zeros) included."""
    g = np.linspace(-0.45, 0.45, n)
    x, y = np.meshgrid(g, g)
    d = np.stack([x.ravel(), y.ravel(), -np.ones(x.size)], -1)
    return np.concatenate([d, [[0.0, 0.0, -1.0], [0.1, 0.0, -1.0], [0.0, -0.2, -1.0], [0.3, 0.3, 0.2]]])


@pytest.fixture(scope="module")
def world():
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def mujoco_reference(model, data, dirs):
    """C MuJoCo, one ray at a time: distance (-1 = none) and geom id."""
    dist, ids = [], []
    geom = np.zeros(1, np.int32)
    for v in dirs:
        dist.append(mujoco.mj_ray(model, data, ORIGIN, v, None, 1, -1, geom))
        ids.append(int(geom[0]))
    return np.asarray(dist), np.asarray(ids)


def test_matches_mujoco_ray(world):
    model, data = world
    dirs = directions()
    cands = raycast.candidates(model, np.arange(model.ngeom))
    cast = jax.jit(lambda size, pos, mat, v: raycast.cast(cands, size, pos, mat, jnp.asarray(ORIGIN, jnp.float32), v))
    dist, ids = cast(model.geom_size, data.geom_xpos, data.geom_xmat, jnp.asarray(dirs, jnp.float32))
    want_dist, want_ids = mujoco_reference(model, data, dirs)
    hit = want_ids >= 0
    assert hit.sum() > 0.9 * len(dirs) and len(set(want_ids[hit])) == model.ngeom - 1  # the box above the camera: unseen
    assert not hit[-1]  # pointing up, away from everything: no hit
    np.testing.assert_array_equal(np.asarray(ids), want_ids)
    np.testing.assert_allclose(np.asarray(dist)[hit], want_dist[hit], atol=1e-5)
    assert np.all(np.asarray(dist)[~hit] == -1.0)


def test_refuses_unsupported_geoms():
    model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="ellipsoid" size="0.1 0.2 0.3"/></worldbody></mujoco>')
    with pytest.raises(ValueError, match="ELLIPSOID"):
        raycast.candidates(model, [0])


def image_directions(n=48):
    g = np.linspace(-0.45, 0.45, n)
    x, y = np.meshgrid(g, g)
    return np.stack([x.ravel(), y.ravel(), -np.ones(x.size)], -1).astype(np.float32)


@pytest.mark.parametrize("tile, chunks", [(8, 1), (4, 4)])
@pytest.mark.slow
def test_culled_matches_the_dense_caster(world, tile, chunks):
    """With enough candidates per tile the culled caster is the dense one, pixel for pixel
    (in one pass, and in passes over the tiles)."""
    model, data = world
    dirs = image_directions()
    cands = raycast.candidates(model, np.arange(model.ngeom))
    origin = jnp.asarray(ORIGIN, jnp.float32)
    dense_d, dense_g = raycast.cast(cands, model.geom_size, data.geom_xpos, data.geom_xmat, origin, jnp.asarray(dirs))
    tiles = raycast.make_tiles(dirs, 48, 48, tile)
    k = {raycast.SPHERE: 4, raycast.CAPSULE: 4, raycast.BOX: 8}
    culled = jax.jit(lambda size, pos, mat: raycast.cast_culled(cands, size, pos, mat, origin, jnp.asarray(dirs), tiles, k, chunks))
    dist, gid, overflowed = culled(model.geom_size, data.geom_xpos, data.geom_xmat)
    assert int(overflowed) == 0
    np.testing.assert_array_equal(np.asarray(gid), np.asarray(dense_g))
    # float32 rounding in another order (grazing hits on curved geoms: up to ~1e-5 m)
    np.testing.assert_allclose(np.asarray(dist), np.asarray(dense_d), atol=5e-5)


def clutter_xml():
    """A table with a 4 x 4 grid of small rotated boxes and a row of spheres and capsules
    between them, 2.5 cm apart: many geoms per 8-pixel tile of the test image."""
    geoms = ['<geom type="plane" size="0 0 0.05"/>']
    for i in range(4):
        for j in range(4):
            x, y = -0.0375 + 0.025 * i, -0.0375 + 0.025 * j
            geoms.append(f'<geom type="box" size="0.01 0.006 0.008" pos="{x} {y} 0.008" euler="0 0 {15 * (i + 2 * j)}"/>')
    for i in range(3):
        geoms.append(f'<geom type="sphere" size="0.007" pos="{-0.025 + 0.025 * i} 0.0125 0.03"/>')
        geoms.append(f'<geom type="capsule" size="0.004 0.01" pos="{-0.025 + 0.025 * i} -0.0125 0.03" euler="90 0 {40 * i}"/>')
    return "<mujoco><worldbody>" + "".join(geoms) + "</worldbody></mujoco>"


@pytest.fixture(scope="module")
def cluttered_world():
    model = mujoco.MjModel.from_xml_string(clutter_xml())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def culled_with_one_geom_per_type(world, recast_tiles, chunks=1):
    """The culled caster at k = 1 per type (many tiles overflow) on the 48 x 48 test image
    in 8-pixel tiles -> (dist, gid, holes count, dense dist, dense gid, tiles), numpy."""
    model, data = world
    dirs = image_directions()
    cands = raycast.candidates(model, np.arange(model.ngeom))
    origin = jnp.asarray(ORIGIN, jnp.float32)
    dense_d, dense_g = (np.asarray(x) for x in raycast.cast(cands, model.geom_size, data.geom_xpos, data.geom_xmat, origin,
                                                            jnp.asarray(dirs)))
    tiles = raycast.make_tiles(dirs, 48, 48, 8)
    k = {raycast.SPHERE: 1, raycast.CAPSULE: 1, raycast.BOX: 1}
    culled = jax.jit(lambda size, pos, mat: raycast.cast_culled(cands, size, pos, mat, origin, jnp.asarray(dirs), tiles, k,
                                                                chunks, recast_tiles=recast_tiles))
    dist, gid, holes = (np.asarray(x) for x in culled(model.geom_size, data.geom_xpos, data.geom_xmat))
    return dist, gid, int(holes), dense_d, dense_g, tiles


@pytest.mark.slow
def test_culled_overflow_gives_holes_not_wrong_pixels(cluttered_world):
    """One candidate per type, no recast: the tiles that meet more geoms of a type come
    back as holes (-1), counted; every other pixel is the dense caster's."""
    dist, gid, overflowed, dense_d, dense_g, _ = culled_with_one_geom_per_type(cluttered_world, recast_tiles=0)
    holes = (gid == -1) & (dense_g != -1)
    assert overflowed >= 3 and holes.sum() == 64 * overflowed
    assert np.all(dist[holes] == -1.0)
    kept = ~holes
    np.testing.assert_array_equal(gid[kept], dense_g[kept])
    np.testing.assert_allclose(dist[kept], dense_d[kept], atol=5e-5)


@pytest.mark.slow
def test_overflowed_tiles_are_recast_against_every_geom(cluttered_world):
    """The same overflowing budget with a recast: with room for every overflowed tile the
    image is the dense caster's and no hole is left; with room for two (in one pass and
    in two), the first two overflowed tiles in tile order are resolved and the rest stay
    holes, counted."""
    world = cluttered_world
    _, first_pass, overflowed, *_ = culled_with_one_geom_per_type(world, recast_tiles=0)
    dist, gid, holes, dense_d, dense_g, _ = culled_with_one_geom_per_type(world, recast_tiles=36)
    assert holes == 0
    np.testing.assert_array_equal(gid, dense_g)
    np.testing.assert_allclose(dist, dense_d, atol=5e-5)
    for chunks in (1, 2):
        dist, gid, holes, dense_d, dense_g, tiles = culled_with_one_geom_per_type(world, recast_tiles=2, chunks=chunks)
        assert holes == overflowed - 2
        per_tile = lambda x: x[tiles.order].reshape(-1, tiles.pixels)
        hole_tiles = np.flatnonzero(np.all(per_tile(first_pass) == -1, 1) & np.any(per_tile(dense_g) != -1, 1))
        left = np.flatnonzero(np.all(per_tile(gid) == -1, 1) & np.any(per_tile(dense_g) != -1, 1))
        np.testing.assert_array_equal(left, hole_tiles[2:])
        resolved = np.isin(np.arange(len(tiles.axis)), hole_tiles[:2])
        np.testing.assert_array_equal(per_tile(gid)[resolved], per_tile(dense_g)[resolved])


def test_tiles_must_divide_the_image():
    with pytest.raises(ValueError, match="must divide"):
        raycast.make_tiles(image_directions(), 48, 48, 5)


def test_culled_passes_must_divide_the_tiles(cluttered_world):
    """36 tiles in 5 passes: refused before anything is traced (no silent single pass)."""
    with pytest.raises(ValueError, match=r"5 passes must divide the 36 tiles; e.g. 4 or 6"):
        culled_with_one_geom_per_type(cluttered_world, recast_tiles=0, chunks=5)
    assert raycast.checked_passes(6, 36, "tiles") == 6
