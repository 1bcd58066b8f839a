"""The 14 objects of the paper's Table 3, built from MJX-friendly primitives.

Each object is a single free body whose frame sits at the centre of its footprint on the
table, z up; its geoms are laid out so that, resting in its stable pose, the lowest point is
at z = 0. Shapes use boxes, spheres and capsules only: in MJX's JAX implementation a box
against an ellipsoid or a cylinder has no collision function, and the gripper's pads are
boxes. A standing can is a regular octagonal prism: the union of four flat boxes turned
0, 45, 90 and 135 degrees (each as wide as the octagon across its flats and as thick as
one of its sides).

Sizes and masses: YCB (Calli et al. 2015, the object set's published dimensions) where the
object is in YCB; otherwise a typical store-bought item, marked "assumed". The paper gives
neither sizes nor masses.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

# Collision bits (MuJoCo collides two geoms when contype of one & conaffinity of the other
# is non-zero): the table has TABLE_CONTACT_BIT only, so geoms without it skip the table.
CONTACT_BIT_OBJECTS = 1
TABLE_CONTACT_BIT = 2
CONTACT_BITS_ALL = CONTACT_BIT_OBJECTS | TABLE_CONTACT_BIT  # objects' geoms, pads, palm
CONTACT_BITS_NOT_TABLE = CONTACT_BIT_OBJECTS


@dataclasses.dataclass(frozen=True)
class Geom:
    """A primitive in the object frame (metres, degrees).

    ``box``: ``size`` = half extents (x, y, z). ``sphere``: (radius,). ``capsule``:
    (radius, half length), lying horizontally along the object-frame direction ``yaw_deg``.
    """

    kind: str
    size: tuple
    pos: tuple
    yaw_deg: float = 0.0
    # False: the geom never collides with the table (it still meets objects and the
    # gripper). For geoms whose every table contact another geom of the object already
    # makes: fewer contacts, same physics (see _can).
    table_contact: bool = True
    # A placeholder of the slot template (see :func:`slotted`): massless, 1 mm, hidden
    # inside the object's first geom.
    spare: bool = False

    @property
    def volume(self) -> float:
        if self.spare:
            return 0.0  # massless: object_mjcf shares the mass by volume
        if self.kind == "box":
            return 8 * math.prod(self.size)
        if self.kind == "sphere":
            return 4 / 3 * math.pi * self.size[0] ** 3
        r, h = self.size
        return math.pi * r * r * 2 * h + 4 / 3 * math.pi * r**3

    def quat(self) -> tuple:
        yaw = math.radians(self.yaw_deg)
        qz = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        if self.kind != "capsule":
            return qz
        # A capsule's axis is its local z: turn it onto local x (Ry 90 deg), then yaw.
        qy = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)
        return _quat_mul(qz, qy)

    def footprint_discs(self) -> np.ndarray:
        """Discs (k, 3) of (x, y, radius) in the object frame that together contain this
        geom's top view, a little generously (at most ~12% of the short half-side)."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        if self.kind == "sphere":
            return np.array([[self.pos[0], self.pos[1], self.size[0]]])
        if self.kind == "box":
            hx, hy = self.size[0], self.size[1]
            long_axis = (c, s) if hx >= hy else (-s, c)
            h_long, h_short = max(hx, hy), min(hx, hy)
        else:
            r, h = self.size
            long_axis, h_long, h_short = (c, s), h + r, r
        n = max(1, math.ceil(2 * h_long / h_short))
        step = 2 * h_long / n
        radius = math.hypot(h_short, step / 2)
        offsets = -h_long + step / 2 + step * np.arange(n)
        return np.stack(
            [self.pos[0] + offsets * long_axis[0], self.pos[1] + offsets * long_axis[1], np.full(n, radius)], -1
        )


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    )


@dataclasses.dataclass(frozen=True)
class ObjectSpec:
    name: str
    geoms: tuple
    mass_kg: float
    source: str
    rgba: tuple = (0.6, 0.6, 0.6, 1.0)
    footprint: tuple = ()  # ((x, y, radius), ...) covering the top view; () = from the geoms

    @property
    def height_m(self) -> float:
        tops = []
        for g in self.geoms:
            top = g.pos[2] + (g.size[2] if g.kind == "box" else g.size[0])
            tops.append(top)
        return max(tops)

    def footprint_discs(self) -> np.ndarray:
        if self.footprint:
            return np.asarray(self.footprint, float).reshape(-1, 3)
        return np.concatenate([g.footprint_discs() for g in self.geoms])

    @property
    def footprint_area_m2(self) -> float:
        """Area of the axis-aligned box around the footprint discs (a generous top-view area)."""
        d = self.footprint_discs()
        return float((np.max(d[:, 0] + d[:, 2]) - np.min(d[:, 0] - d[:, 2])) * (np.max(d[:, 1] + d[:, 2]) - np.min(d[:, 1] - d[:, 2])))


def _box(hx, hy, hz, x=0.0, y=0.0, yaw=0.0, table_contact=True):
    return Geom("box", (hx, hy, hz), (x, y, hz), yaw, table_contact)


def _octagon_half_width(radius):
    # Half the flat-to-flat width of the regular octagon with the disc's area:
    # 8 tan(22.5) a^2 = pi r^2.
    return radius * math.sqrt(math.pi / (8 * math.tan(math.pi / 8)))


def _can_footprint(radius):
    # The octagon's circumscribed disc (corners at a / cos(22.5 deg)).
    return ((0.0, 0.0, _octagon_half_width(radius) / math.cos(math.pi / 8)),)


def _can(radius, height):
    # A regular octagon with flat-to-flat width 2a is exactly the union of four 2a x 2a
    # tan(22.5) rectangles at 0/45/90/135 degrees (each covers the faces normal to its long
    # axis; a point at angle t <= 22.5 deg from that axis, inside the octagon, has
    # |y'| <= a tan t). (Two squares turned 45 degrees would make an 8-pointed star, not an
    # octagon.) a = 0.974 r keeps the area equal to the disc's: 8 tan(22.5) a^2 = pi r^2.
    # Only the 0 and 90 degree boxes touch the table: the octagon's eight vertices,
    # (+-a, +-b) and (+-b, +-a), are their corners, so the can rests on the same points
    # standing or lying on any face, with 8 box-table contacts instead of 16 (MJX keeps a
    # fixed number of contacts per world; see scene.py).
    a = _octagon_half_width(radius)
    b = a * math.tan(math.pi / 8)
    return tuple(_box(a, b, height / 2, yaw=yaw, table_contact=yaw in (0.0, 90.0)) for yaw in (0.0, 45.0, 90.0, 135.0))


def _sphere(r, x=0.0, y=0.0, z=None):
    return Geom("sphere", (r,), (x, y, r if z is None else z))


def _capsule(r, half_length, x=0.0, y=0.0, yaw=0.0, z=None):
    return Geom("capsule", (r, half_length), (x, y, r if z is None else z), yaw)


def _banana():
    # Three capsules on an arc (YCB banana: ~190 mm long, ~36 mm thick).
    r, seg, bend = 0.018, 0.032, 32.0
    mid = _capsule(r, seg)
    dx = seg * (1 + math.cos(math.radians(bend)))
    dy = seg * math.sin(math.radians(bend))
    return (_capsule(r, seg, -dx, dy, -bend), mid, _capsule(r, seg, dx, dy, bend))


def _dumbbell():
    # A 1 lb vinyl dumbbell lying down: two bells (spheres) and a handle between them,
    # raised off the table by the bells.
    R, r, half = 0.03, 0.012, 0.07
    return (_sphere(R, -half), _sphere(R, half), _capsule(r, half - R / 2, z=R))


def _clamp():
    # A spring clamp (YCB 050 medium clamp: ~ 90 x 120 mm, 59 g) seen from above: two
    # handles opening in a V from the jaw.
    spread, length, w, t = 18.0, 0.05, 0.009, 0.011
    c, s = math.cos(math.radians(spread)), math.sin(math.radians(spread))
    handles = tuple(
        _box(length, w, t, x=0.02 + length * c, y=sign * length * s, yaw=sign * spread) for sign in (1.0, -1.0)
    )
    return handles + (_box(0.02, 0.014, 0.014, x=0.0),)


def _duckie():
    # Body and head spheres on a flat 40 x 36 mm base: a duck's flat bottom. Without the
    # base the head's offset rolled the body sphere over during the settle.
    return (_sphere(0.027), _sphere(0.016, x=0.02, z=0.052), _box(0.02, 0.018, 0.004))


OBJECTS: dict[str, ObjectSpec] = {
    o.name: o
    for o in (
        ObjectSpec("brown_brick", (_box(0.0375, 0.025, 0.025),), 0.028, "YCB 061 foam brick, 75 x 50 x 50 mm, 28 g", (0.55, 0.3, 0.15, 1)),
        ObjectSpec("sprite_can", _can(0.033, 0.122), 0.03, "355 ml can, 66 x 122 mm; empty, 30 g (assumed)", (0.2, 0.7, 0.3, 1), _can_footprint(0.033)),
        ObjectSpec("apple", (_sphere(0.0375),), 0.068, "YCB 013 apple, 75 mm, 68 g", (0.8, 0.1, 0.1, 1)),
        ObjectSpec("baseball", (_sphere(0.0365),), 0.148, "YCB 055 baseball, 73 mm, 148 g", (0.95, 0.95, 0.9, 1)),
        ObjectSpec("plum", (_sphere(0.026),), 0.025, "YCB 018 plum, 52 mm, 25 g", (0.4, 0.1, 0.4, 1)),
        ObjectSpec("red_block", (_box(0.025, 0.025, 0.025),), 0.075, "wooden toy block, 50 mm cube, 75 g (assumed)", (0.85, 0.1, 0.1, 1)),
        ObjectSpec("board_eraser", (_box(0.07, 0.0275, 0.0175),), 0.06, "whiteboard eraser, 140 x 55 x 35 mm, 60 g (assumed)", (0.2, 0.2, 0.6, 1)),
        ObjectSpec("tomato_soup_can", _can(0.033, 0.101), 0.349, "YCB 005 tomato soup can, 66 x 101 mm, 349 g", (0.8, 0.2, 0.1, 1), _can_footprint(0.033)),
        ObjectSpec("green_box", (_box(0.045, 0.03, 0.02),), 0.08, "small carton, 90 x 60 x 40 mm, 80 g (assumed)", (0.1, 0.6, 0.2, 1)),
        ObjectSpec("yellow_duckie", _duckie(), 0.03, "rubber duck, ~65 x 54 x 68 mm, 30 g (assumed)", (0.95, 0.85, 0.1, 1)),
        ObjectSpec(
            "spoon",
            (_box(0.065, 0.007, 0.005, x=-0.035), _box(0.035, 0.0225, 0.006, x=0.065)),
            0.032,
            "YCB 031 spoon, ~200 x 45 mm, 32 g; bowl and handle as flat boxes 10-12 mm thick",
            (0.7, 0.7, 0.75, 1),
        ),
        ObjectSpec("banana", _banana(), 0.066, "YCB 011 banana, ~190 x 36 mm, 66 g", (0.95, 0.85, 0.2, 1)),
        ObjectSpec("dumbbell", _dumbbell(), 0.45, "1 lb vinyl dumbbell, ~200 mm, 60 mm bells, 0.45 kg (assumed)", (0.3, 0.3, 0.8, 1)),
        ObjectSpec("clamp", _clamp(), 0.059, "YCB 050 medium clamp, ~120 x 60 mm, 59 g", (0.9, 0.5, 0.1, 1)),
    )
}

OBJECT_SETS = {
    "exp1": tuple(list(OBJECTS)[:10]),
    "exp2": tuple(OBJECTS),
}
HIGH_FREE_SPACE = ("spoon", "banana", "dumbbell", "clamp")


def resolve_object_set(names) -> tuple:
    """A named set (``exp1``, ``exp2``), one object's name (a set of one: the object atlas's
    experiments) or an explicit list -> tuple of object names."""
    if isinstance(names, str):
        if names in OBJECTS:
            return (names,)
        if names not in OBJECT_SETS:
            raise ValueError(f"unknown object set {names!r}; known: {sorted(OBJECT_SETS)}, an object of {list(OBJECTS)} or a list of them")
        return OBJECT_SETS[names]
    names = tuple(names)
    unknown = [n for n in names if n not in OBJECTS]
    if unknown:
        raise ValueError(f"unknown object(s) {unknown}; known: {list(OBJECTS)}")
    if len(set(names)) != len(names):
        raise ValueError(f"object list has duplicates: {names}")
    if not names:
        raise ValueError("object list is empty")
    return names


# Every clutter-env world simulates the same model: ``num_objects`` object *slots*, each a free
# body with this fixed list of geoms (kind, touches the table). A world gives each slot the
# shapes of the object it holds (batched model fields, see envs/clutter.py); geoms an object
# does not use become spares. The list is the smallest that holds every object of Table 3:
# the cans' four boxes (two of them off the table, see _can), the clamp's three table boxes,
# the duckie's and the dumbbell's two spheres, the banana's three capsules.
SLOT_TEMPLATE = (
    ("box", True), ("box", True), ("box", True), ("box", False), ("box", False),
    ("sphere", True), ("sphere", True),
    ("capsule", True), ("capsule", True), ("capsule", True),
)
_SPARE_SIZE = {"box": (0.001, 0.001, 0.001), "sphere": (0.001,), "capsule": (0.001, 0.001)}


def slot_template(specs) -> tuple:
    """The entries of :data:`SLOT_TEMPLATE` that some object of ``specs`` uses, in its
    order: the smallest template on which every one of these objects is laid out exactly as
    on the full one (the same entries, hence the same physics), without the spares no object
    of the set needs. Fewer geoms per slot mean fewer collision pairs per world; an env of
    exp1's objects needs no capsule and no third table box (6 entries instead of 10)."""
    used = set()
    for spec in specs:
        used |= {t for t, g in enumerate(slotted(spec).geoms) if not g.spare}
    return tuple(entry for t, entry in enumerate(SLOT_TEMPLATE) if t in used)


def slotted(spec: ObjectSpec, template=SLOT_TEMPLATE) -> ObjectSpec:
    """``spec`` with its geoms laid out on the slot template, in the template's order.

    A geom takes the first free template entry of its kind whose table flag matches (a geom
    that skips the table may take a table entry: same physics, more contacts); unused entries
    become spares, 1 mm and massless, at the centre of the object's first geom, where they
    touch nothing another object does not touch first and no ray sees them. The footprint is
    kept from the original geoms. Raises ValueError if the object does not fit the template.
    """
    free = list(range(len(template)))
    assigned = {}
    # Geoms that must touch the table first, so that the off-table ones cannot take their entries.
    for gi in sorted(range(len(spec.geoms)), key=lambda i: not spec.geoms[i].table_contact):
        g = spec.geoms[gi]
        fits = [t for t in free if template[t][0] == g.kind and (template[t][1] or not g.table_contact)]
        # An off-table geom prefers an off-table entry.
        fits.sort(key=lambda t: template[t][1] != g.table_contact)
        if not fits:
            raise ValueError(f"object {spec.name!r} does not fit the slot template {template}: no free {g.kind} entry")
        assigned[fits[0]] = dataclasses.replace(g, table_contact=template[fits[0]][1])
        free.remove(fits[0])
    inside = spec.geoms[0].pos
    geoms = tuple(
        assigned.get(t, Geom(kind, _SPARE_SIZE[kind], inside, 0.0, table, spare=True)) for t, (kind, table) in enumerate(template)
    )
    return dataclasses.replace(spec, geoms=geoms, footprint=tuple(map(tuple, spec.footprint_discs())))


def object_mjcf(spec: ObjectSpec, body_name: str, pos, friction=0.6, geom_group=1) -> str:
    """A free ``<body>`` for ``spec``; its geoms share the mass in proportion to volume."""
    total = sum(g.volume for g in spec.geoms)
    lines = [f'<body name="{body_name}" pos="{pos[0]} {pos[1]} {pos[2]}">', f'  <freejoint name="{body_name}"/>']
    rgba = " ".join(str(c) for c in spec.rgba)
    for i, g in enumerate(spec.geoms):
        quat = " ".join(f"{v:.9f}" for v in g.quat())
        size = " ".join(str(v) for v in g.size)
        mass = spec.mass_kg * g.volume / total
        bits = CONTACT_BITS_ALL if g.table_contact else CONTACT_BITS_NOT_TABLE
        lines.append(
            f'  <geom name="{body_name}_g{i}" type="{g.kind}" size="{size}" pos="{g.pos[0]} {g.pos[1]} {g.pos[2]}" '
            f'quat="{quat}" mass="{mass:.6f}" friction="{friction} 0.005 0.0001" group="{geom_group}" rgba="{rgba}" '
            f'contype="{bits}" conaffinity="{bits}"/>'
        )
    lines.append("</body>")
    return "\n".join(lines)
