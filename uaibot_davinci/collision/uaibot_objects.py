"""UAIBot's primitives in: the converters every public entry that takes obstacles calls.

:func:`is_uaibot_object`, :func:`from_uaibot` and :func:`accept_uaibot` (re-exported by
:mod:`uaibot_davinci.interop`, where the rest of the UAIBot interop lives) need nothing but our
primitives, so the collision, robots and control entries convert where a user's object comes
in, without importing the interop module (which imports the robots) and without an import
cycle. UAIBot objects are recognised by the module of their class; ``uaibot`` is never
imported here.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from .primitives import Ball, Box, Cylinder

__all__ = ["is_uaibot_object", "from_uaibot", "accept_uaibot", "UAIBOT_PRIMITIVES",
           "UAIBOT_DEFAULT_COLOR"]

#: The uaibot classes that :func:`from_uaibot` converts.
UAIBOT_PRIMITIVES = ("Box", "Cylinder", "Ball")

# uaibot puts its own folder on sys.path, so some of its objects come from these modules
_UAIBOT_INTERNAL = ("simobjects", "robot", "simulation", "graphics", "utils")


def is_uaibot_object(obj: Any) -> bool:
    """True when ``obj`` is an instance of a class of the ``uaibot`` package (no import)."""
    mod = getattr(type(obj), "__module__", None) or ""
    root = mod.split(".")[0]
    if root == "uaibot":
        return True
    if root not in _UAIBOT_INTERNAL:
        return False
    file = getattr(sys.modules.get(mod), "__file__", None)
    return file is not None and "uaibot" in Path(file).parts


def _uaibot_kind(obj: Any) -> str | None:
    """"Box", "Cylinder" or "Ball" for a uaibot primitive, else None."""
    if not is_uaibot_object(obj):
        return None
    name = type(obj).__name__
    return name if name in UAIBOT_PRIMITIVES else None


def from_uaibot(obj: Any, name: str = "obj") -> Any:
    """Our :class:`Box` / :class:`Cylinder` / :class:`Ball` from a uaibot one.

    The pose (``np.matrix``) becomes a float64 (4, 4) array, the sizes and the name are kept,
    and the colour and opacity are set as the ``color`` and ``opacity`` attributes of the
    returned primitive (uaibot's default colour, red, is left out: red marks penetration in
    the animation). ``TypeError`` (naming ``name``) for anything else.
    """
    kind = _uaibot_kind(obj)
    if kind is None:
        what = f"uaibot.{type(obj).__name__}" if is_uaibot_object(obj) else type(obj).__name__
        raise TypeError(f"{name} must be a uaibot Box, Cylinder or Ball, got {what}")
    htm = np.asarray(obj.htm, dtype=np.float64)
    label = str(getattr(obj, "name", "") or "")
    if kind == "Box":
        prim: Any = Box(htm, obj.width, obj.depth, obj.height, name=label)
    elif kind == "Cylinder":
        prim = Cylinder(htm, obj.radius, obj.height, name=label)
    else:
        prim = Ball(htm, obj.radius, name=label)
    material = getattr(obj, "mesh_material", None)
    color = getattr(material, "color", None)
    # uaibot colours every object red unless told otherwise; in our pages red marks a pair in
    # penetration, so uaibot's default is not carried over (any other colour is)
    prim.color = None if color == UAIBOT_DEFAULT_COLOR else color
    prim.opacity = getattr(material, "opacity", None)
    return prim


#: The colour uaibot gives an object when none is asked for (not carried over by
#: :func:`from_uaibot`: red marks penetration in the animation).
UAIBOT_DEFAULT_COLOR = "red"


def accept_uaibot(value: Any, name: str = "obstacles") -> Any:
    """``value`` with every uaibot Box / Cylinder / Ball in it replaced by ours.

    A single uaibot primitive gives ours; a list or tuple gives a list in which only the
    uaibot primitives are converted; anything else is returned unchanged (for the caller's
    own checks). Never imports ``uaibot``.
    """
    if _uaibot_kind(value) is not None:
        return from_uaibot(value, name)
    if isinstance(value, (list, tuple)) and any(_uaibot_kind(v) for v in value):
        return [from_uaibot(v, f"{name}[{i}]") if _uaibot_kind(v) else v
                for i, v in enumerate(value)]
    return value
