"""The primitive-type registry: the one list of the collision primitives' types.

Each row of :data:`PRIMITIVE_TYPES` is a type: its code (what a row of
:class:`~uaibot_davinci.collision.primitives.PrimitiveArrays` carries, and the compiled
kernels dispatch on), its ``shape_name`` (what the viewer and the messages call it), the name
of its user class in ``primitives.py`` (which checks, when it is defined, that it matches its
row) and the meaning of its packed half sizes ``half`` (3,). No imports: the kernels and the
user classes share it. The checklist of everything a new type touches is at the top of
``kernels/shapes.py``.
"""

from typing import NamedTuple

__all__ = ["PrimitiveType", "PRIMITIVE_TYPES", "BOX", "CYLINDER", "BALL", "CAPSULE",
           "N_TYPES", "TYPE_NAMES", "SHAPE_NAMES"]


class PrimitiveType(NamedTuple):
    """One registered primitive type."""

    code: int
    shape_name: str
    class_name: str
    packed: str


#: Type codes of the packed form.
BOX, CYLINDER, BALL, CAPSULE = 0, 1, 2, 3

#: The registry, indexed by code.
PRIMITIVE_TYPES = (
    PrimitiveType(BOX, "box", "Box", "(width/2, depth/2, height/2)"),
    PrimitiveType(CYLINDER, "cylinder", "Cylinder", "(radius, radius, height/2)"),
    PrimitiveType(BALL, "ball", "Ball", "(radius, radius, radius)"),
    PrimitiveType(CAPSULE, "capsule", "Capsule", "(radius, radius, height/2)"),
)
#: Number of primitive types (valid codes are 0 .. N_TYPES - 1).
N_TYPES = len(PRIMITIVE_TYPES)
#: Names of the user classes, indexed by code (for messages).
TYPE_NAMES = tuple(t.class_name for t in PRIMITIVE_TYPES)
#: Shape names, indexed by code.
SHAPE_NAMES = tuple(t.shape_name for t in PRIMITIVE_TYPES)

assert all(t.code == i for i, t in enumerate(PRIMITIVE_TYPES)), "codes must be 0 .. N_TYPES - 1"
