"""How each primitive type is drawn: the one registry the viewer uses (Python and three.js).

Every primitive class names its shape (``shape_name``: ``"box"``, ``"cylinder"``, ``"ball"``,
``"capsule"``); :data:`SHAPES` maps that name to a :class:`ShapeDrawing`, which says both how
the page data describes one body of that shape (``scale`` and, for shapes whose proportions
cannot come from scaling one unit geometry, ``params``) and how the page builds its three.js
geometry from those parameters (``geometry_js``). Adding a primitive type to the viewer is one
:func:`register_shape` call (or one entry below); a body of an unregistered shape raises a
TypeError here, before a page is written, instead of being drawn as something else.

The page multiplies each body's pose by ``diag(scale)``; a shape with ``params`` gets its own
geometry per distinct parameter list (the page caches them), drawn at scale 1.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Callable

__all__ = ["ShapeDrawing", "SHAPES", "register_shape", "shape_entry", "shapes_js"]


@dataclass(frozen=True)
class ShapeDrawing:
    """How the viewer draws primitives whose ``shape_name`` is ``name``.

    Attributes:
        name: the primitives' ``shape_name``.
        scale: primitive -> (3,) scale the page applies to the geometry (local x, y, z).
        geometry_js: the body of a JavaScript ``function (d)`` returning a
            ``THREE.BufferGeometry`` in the primitive's local frame, centred on its origin
            (``d``: the ``params`` list, empty for unit shapes).
        params: primitive -> list of numbers the geometry is built from (m), or None: one unit
            geometry serves every body of the shape, sized by ``scale``.
        edges: the crease angle (deg) of the drawn outline (``THREE.EdgesGeometry``), or None
            for no outline (smooth shapes).
    """

    name: str
    scale: Callable[[Any], list[float]]
    geometry_js: str
    params: Callable[[Any], list[float]] | None = None
    edges: float | None = None


#: shape_name -> how it is drawn
SHAPES: dict[str, ShapeDrawing] = {}


def register_shape(drawing: ShapeDrawing) -> ShapeDrawing:
    """Add (or replace) the drawing of one shape; returns it."""
    if not isinstance(drawing, ShapeDrawing):
        raise TypeError(f"drawing must be a ShapeDrawing, got {type(drawing).__name__}")
    if not isinstance(drawing.name, str) or not drawing.name.isidentifier():
        raise ValueError(f"drawing.name must be an identifier such as 'capsule', got "
                         f"{drawing.name!r}")
    if not callable(drawing.scale) or (drawing.params is not None and not callable(drawing.params)):
        raise TypeError("drawing.scale (and drawing.params when given) must be callables "
                        "primitive -> list of numbers")
    if not isinstance(drawing.geometry_js, str) or "return" not in drawing.geometry_js:
        raise TypeError("drawing.geometry_js must be the body of a JavaScript function (d) that "
                        "returns a THREE.BufferGeometry")
    if drawing.edges is not None and not (isinstance(drawing.edges, (int, float))
                                          and 0 < drawing.edges < 180):
        raise ValueError(f"drawing.edges must be None or a crease angle in (0, 180) deg, got "
                         f"{drawing.edges!r}")
    if drawing.name in ("axes", "mesh"):
        raise ValueError(f"drawing.name {drawing.name!r} is kept for the page's own bodies")
    SHAPES[drawing.name] = drawing
    return drawing


def _numbers(values: Any) -> list[float]:
    return [float(x) for x in values]


# unit cube of side 1; cylinder of radius 1 and length 1 along z; ball of radius 1
register_shape(ShapeDrawing(
    "box", lambda p: _numbers([p.width, p.depth, p.height]),
    "return new THREE.BoxGeometry(1, 1, 1);", edges=1.0))
register_shape(ShapeDrawing(
    "cylinder", lambda p: _numbers([p.radius, p.radius, p.height]),
    "return new THREE.CylinderGeometry(1, 1, 1, 32, 1).rotateX(Math.PI / 2);", edges=30.0))
register_shape(ShapeDrawing(
    "ball", lambda p: _numbers([p.radius] * 3),
    "return new THREE.SphereGeometry(1, 24, 16);"))
# the points within radius of a segment of length height along z: its own geometry per size
# (a scaled unit capsule would squash its hemispheres); three.js r139+ has CapsuleGeometry,
# whose length is the straight part's (our height), along y
register_shape(ShapeDrawing(
    "capsule", lambda p: [1.0, 1.0, 1.0],
    "return new THREE.CapsuleGeometry(d[0], d[1], 8, 24).rotateX(Math.PI / 2);",
    params=lambda p: _numbers([p.radius, p.height])))


def shape_entry(prim: Any) -> dict[str, Any]:
    """The page's description of one primitive body: ``{"k": shape name, "s": scale (3,)}``
    and ``"d"`` (the geometry's parameters) for shapes that have them.

    Raises TypeError when ``prim`` has no ``shape_name`` or its shape is not registered."""
    name = getattr(prim, "shape_name", None)
    if not isinstance(name, str) or not name:
        raise TypeError(f"cannot draw a {type(prim).__name__}: it has no shape_name (a "
                        "primitive's shape, e.g. 'box')")
    drawing = SHAPES.get(name)
    if drawing is None:
        raise TypeError(f"cannot draw a {type(prim).__name__} of shape_name {name!r}: the viewer "
                        f"knows {', '.join(sorted(SHAPES))} (add it with "
                        "uaibot_davinci.render.shapes.register_shape)")
    entry: dict[str, Any] = {"k": name, "s": drawing.scale(prim)}
    if drawing.params is not None:
        entry["d"] = drawing.params(prim)
    return entry


def shapes_js() -> str:
    """The registry as a JavaScript object literal: name -> {geom: function (d), edges}."""
    items = [f"{json.dumps(d.name)}: {{geom: function (d) {{ {d.geometry_js} }}, "
             f"edges: {json.dumps(d.edges)}}}" for d in SHAPES.values()]
    return "{\n    " + ",\n    ".join(items) + "\n  }"
