"""scene.max_constraint_rows, the constraint-row room MJX-Warp is given per world (njmax),
against the rows C MuJoCo actually makes."""

import mujoco
import numpy as np
import pytest

from envs import objects, scene

BOX_ON_PLANE = """
<mujoco>
  <option cone="{cone}"/>
  <worldbody>
    <geom type="plane" size="1 1 0.1" condim="{condim}"/>
    <body pos="0 0 0.049"><freejoint/><geom type="box" size="0.05 0.05 0.05" condim="{condim}"/></body>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize("cone, condim, rows_per_contact", [
    ("pyramidal", 1, 1), ("pyramidal", 3, 4), ("pyramidal", 4, 6), ("pyramidal", 6, 10),
    ("elliptic", 3, 3), ("elliptic", 4, 4), ("elliptic", 6, 6),
])
def test_a_resting_box_fills_exactly_its_contacts_rows(cone, condim, rows_per_contact):
    m = mujoco.MjModel.from_xml_string(BOX_ON_PLANE.format(cone=cone, condim=condim))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.ncon == 4  # the box's four bottom corners
    assert d.nefc == scene.max_constraint_rows(m, d.ncon) == 4 * rows_per_contact


def test_limits_friction_loss_and_equalities_are_counted():
    xml = """
    <mujoco>
      <worldbody>
        <body name="a"><joint name="h" type="hinge" range="-1 1" frictionloss="0.1"/><geom size="0.1"/>
          <body name="b" pos="0 0 0.3"><joint name="s" type="slide" range="-0.1 0.1"/><geom size="0.1"/></body>
        </body>
        <body name="c" pos="1 0 0"><freejoint/><geom size="0.1"/></body>
      </worldbody>
      <equality><weld body1="c"/><connect body1="b" anchor="0 0 0"/><joint joint1="h" joint2="s"/></equality>
    </mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    # 2 limited joints + 1 friction-loss DOF + weld 6 + connect 3 + joint coupling 1, and
    # 10 contacts at condim 3 under MuJoCo's default pyramidal cone (4 rows each).
    assert scene.max_constraint_rows(m, 10) == 2 + 1 + 6 + 3 + 1 + 40


def test_a_pile_of_table_objects_never_needs_more_rows_than_the_bound():
    """Five exp2 objects dropped onto each other beside the UR5 (condim 4 at the gripper,
    3 elsewhere): at every step C MuJoCo's rows fit the bound for that step's contacts."""
    names = ("banana", "tomato_soup_can", "yellow_duckie", "spoon", "dumbbell")
    model, handles = scene.compile_scene([objects.OBJECTS[n] for n in names])
    d = mujoco.MjData(model)
    for i, a in enumerate(handles.object_qpos):
        d.qpos[a : a + 3] = (0.01 * i, 0.005 * i, 0.05 + 0.06 * i)  # stacked, falling onto each other
    most = 0
    for _ in range(300):
        mujoco.mj_step(model, d)
        assert d.nefc <= scene.max_constraint_rows(model, d.ncon), (d.nefc, d.ncon)
        most = max(most, d.ncon)
    assert most >= 10  # the pile was dense enough to count
