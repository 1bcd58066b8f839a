"""The slot template an env builds for its object set: only the entries its objects use,
each object laid out on exactly the entries it takes on the full template. No MJX: fast."""

import pytest

from envs import objects


def layout(spec, template):
    """(kind, size, pos, yaw, touches the table) of the object's real geoms, in template order."""
    return [(g.kind, g.size, g.pos, g.yaw_deg, g.table_contact) for g in objects.slotted(spec, template).geoms if not g.spare]


@pytest.mark.parametrize("object_set", ["exp1", "exp2", "spoon", ("plum", "banana"), ("red_block",)])
def test_each_object_takes_the_same_entries_on_its_sets_template(object_set):
    specs = [objects.OBJECTS[n] for n in objects.resolve_object_set(object_set)]
    template = objects.slot_template(specs)
    assert len(template) <= len(objects.SLOT_TEMPLATE)
    for spec in specs:
        assert layout(spec, template) == layout(spec, objects.SLOT_TEMPLATE), spec.name
        assert sum(not g.spare for g in objects.slotted(spec, template).geoms) == len(spec.geoms)


def test_template_sizes():
    exp = lambda name: objects.slot_template([objects.OBJECTS[n] for n in objects.OBJECT_SETS[name]])
    assert exp("exp2") == objects.SLOT_TEMPLATE  # every entry is some exp2 object's
    # exp1: the cans' two table and two off-table boxes, the duckie's two spheres; no capsule.
    assert exp("exp1") == (("box", True), ("box", True), ("box", False), ("box", False), ("sphere", True), ("sphere", True))
    assert objects.slot_template([objects.OBJECTS["red_block"]]) == (("box", True),)
