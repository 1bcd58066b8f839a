"""The deepest-contact query behind the descent's stop and the ground-truth pad check,
on a tiny MJX world, against C MuJoCo's own contact list read in plain Python."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from envs import grasp_execution as ge

# Two boxes sunk into the floor by 2 and 5 mm, a third resting on nothing (in the air).
XML = """
<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <body name="shallow" pos="0 0 0.018"><freejoint/><geom name="shallow" type="box" size="0.02 0.02 0.02"/></body>
    <body name="deep" pos="0.1 0 0.015"><freejoint/><geom name="deep" type="box" size="0.02 0.02 0.02"/></body>
    <body name="air" pos="0.3 0 0.5"><freejoint/><geom name="air" type="box" size="0.02 0.02 0.02"/></body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def world():
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    mx = mjx.put_model(model)
    d = jax.jit(mjx.forward)(mx, mjx.make_data(mx))
    geom_body = jnp.asarray(model.geom_bodyid)
    ids = {n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("floor", "shallow", "deep", "air")}

    def query(selected_geoms):
        selected_geoms = jnp.asarray(selected_geoms, jnp.int32)

        def dist_if_selected(g1, g2, dist):
            # Penetrating contacts only, as the stop and the pad check select: MJX also lists
            # candidate pairs that are apart (dist > 0).
            chosen = jnp.any(g1 == selected_geoms) | jnp.any(g2 == selected_geoms)
            return jnp.where(chosen & (dist < 0), dist, jnp.inf)

        def other(g1, g2):
            return jnp.where(jnp.any(g1 == selected_geoms), g2, g1)

        return ge._deepest_contact(d, dist_if_selected, other, geom_body)

    return model, data, ids, jax.jit(query)


def reference(model, data, selected):
    """Plain Python over C MuJoCo's contacts: (deepest dist, the other geom's body) or (inf, -1)."""
    best = (np.inf, -1)
    for c in data.contact[: data.ncon]:
        g1, g2 = int(c.geom[0]), int(c.geom[1])
        if (g1 in selected or g2 in selected) and c.dist < 0:
            other = g2 if g1 in selected else g1
            if c.dist < best[0]:
                best = (float(c.dist), int(model.geom_bodyid[other]))
    return best


@pytest.mark.slow
@pytest.mark.parametrize("names", [("floor",), ("shallow",), ("deep",), ("shallow", "deep")])
def test_deepest_contact_matches_mujoco(world, names):
    model, data, ids, query = world
    selected = [ids[n] for n in names]
    dist, body = query(selected)
    want_dist, want_body = reference(model, data, selected)
    assert want_body != -1  # every case here selects a real contact
    np.testing.assert_allclose(float(dist), want_dist, atol=1e-5)
    assert int(body) == want_body


@pytest.mark.slow
def test_nothing_selected_names_no_body(world):
    """A geom in no penetrating contact (the box in the air): +inf and body -1, not an
    arbitrary contact's body (every unselected contact's +inf equals the minimum +inf)."""
    model, data, ids, query = world
    dist, body = query([ids["air"]])
    assert reference(model, data, [ids["air"]]) == (np.inf, -1)
    assert float(dist) == np.inf and int(body) == -1
