"""Convex collision primitives: Box, Cylinder, Ball and Capsule, and their packed array form.

Conventions follow UAIBot: every primitive is centred on its frame ``htm`` (4, 4, world);
``Box(width, depth, height)`` has full side lengths along its local x, y, z; ``Cylinder`` has
its axis along local z and ``height`` is its full length; ``Ball`` is a sphere; ``Capsule``
is the set of points within ``radius`` of the segment of length ``height`` along local z
(total length ``height + 2 radius``: an instrument shaft).

The objects are for users; the per-step code works on :class:`PrimitiveArrays`, one row per
primitive, so that the compiled kernels (``kernels/``) run over all of them in one call.
In the packed form every primitive has ``half`` (3,) with the shared meaning

- box:      (width/2, depth/2, height/2)
- cylinder: (radius, radius, height/2)
- ball:     (radius, radius, radius)
- capsule:  (radius, radius, height/2)

(the registry of the types, ``types.PRIMITIVE_TYPES``, lists them). Every class derives from
:class:`Primitive`: ``isinstance(x, Primitive)`` is the test for "a collision primitive", and
``shape_name`` names its shape.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .._lazy import LazyModule
from ..validation import as_htm, as_points, as_size
from .types import BALL, BOX, CAPSULE, CYLINDER, N_TYPES, PRIMITIVE_TYPES, TYPE_NAMES

kernels = LazyModule("uaibot_davinci.collision.kernels")

__all__ = [
    "BOX",
    "CYLINDER",
    "BALL",
    "CAPSULE",
    "Box",
    "Cylinder",
    "Ball",
    "Capsule",
    "Primitive",
    "PrimitiveArrays",
    "pack",
    "primitive_class",
    "check_color",
    "check_opacity",
]

# the CSS named colours (CSS Color Module Level 4), which UAIBot and three.js both understand
_CSS_NAMES = frozenset("""
aliceblue antiquewhite aqua aquamarine azure beige bisque black blanchedalmond blue blueviolet
brown burlywood cadetblue chartreuse chocolate coral cornflowerblue cornsilk crimson cyan
darkblue darkcyan darkgoldenrod darkgray darkgreen darkgrey darkkhaki darkmagenta
darkolivegreen darkorange darkorchid darkred darksalmon darkseagreen darkslateblue
darkslategray darkslategrey darkturquoise darkviolet deeppink deepskyblue dimgray dimgrey
dodgerblue firebrick floralwhite forestgreen fuchsia gainsboro ghostwhite gold goldenrod gray
green greenyellow grey honeydew hotpink indianred indigo ivory khaki lavender lavenderblush
lawngreen lemonchiffon lightblue lightcoral lightcyan lightgoldenrodyellow lightgray
lightgreen lightgrey lightpink lightsalmon lightseagreen lightskyblue lightslategray
lightslategrey lightsteelblue lightyellow lime limegreen linen magenta maroon
mediumaquamarine mediumblue mediumorchid mediumpurple mediumseagreen mediumslateblue
mediumspringgreen mediumturquoise mediumvioletred midnightblue mintcream mistyrose moccasin
navajowhite navy oldlace olive olivedrab orange orangered orchid palegoldenrod palegreen
paleturquoise palevioletred papayawhip peachpuff peru pink plum powderblue purple
rebeccapurple red rosybrown royalblue saddlebrown salmon sandybrown seagreen seashell sienna
silver skyblue slateblue slategray slategrey snow springgreen steelblue tan teal thistle
tomato turquoise violet wheat white whitesmoke yellow yellowgreen""".split())
_HEX = re.compile(r"#(?:[0-9a-fA-F]{3}|[0-9a-fA-F]{6})")


def check_color(value: Any, name: str = "color") -> str | None:
    """A colour for drawing: ``None`` (the viewer's default), ``"#rgb"`` / ``"#rrggbb"`` or a
    CSS colour name (``"steelblue"``, case-insensitive; returned in lower case).

    Raises:
        TypeError: ``value`` is not a string (or None); ValueError: not a colour we know.
    """
    if value is None:
        return None
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a colour string ('#rrggbb', '#rgb' or a CSS name), "
                        f"got {type(value).__name__}")
    text = value.strip()
    if _HEX.fullmatch(text):
        return text
    if text.lower() in _CSS_NAMES:
        return text.lower()
    raise ValueError(f"{name} must be '#rrggbb', '#rgb' or a CSS colour name, got {value!r}")


def check_opacity(value: Any, name: str = "opacity") -> float | None:
    """``None`` (the viewer's default) or a finite opacity in [0, 1] (0 invisible, 1 opaque).

    Raises:
        TypeError: not a real number; ValueError: not finite or outside [0, 1].
    """
    if value is None:
        return None
    if isinstance(value, (bool, str)) or not isinstance(value, (int, float)) and \
            not (hasattr(value, "dtype") and getattr(value, "ndim", 1) == 0
                 and value.dtype.kind in "iuf"):
        raise TypeError(f"{name} must be a number in [0, 1], got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v) or not 0.0 <= v <= 1.0:
        raise ValueError(f"{name} must be a finite number in [0, 1], got {value!r}")
    return v


def _fmt(x: float) -> str:
    """A length or angle with at most 4 significant decimals, no trailing zeros."""
    text = f"{float(x):.4f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _rpy_deg(rot: np.ndarray) -> list[float]:
    """Roll, pitch, yaw (deg) of a rotation ``rot`` (3, 3) = rotz(yaw) @ roty(pitch) @ rotx(roll)."""
    pitch = math.asin(max(-1.0, min(1.0, -float(rot[2, 0]))))
    if abs(rot[2, 0]) < 1.0 - 1e-9:
        roll = math.atan2(rot[2, 1], rot[2, 2])
        yaw = math.atan2(rot[1, 0], rot[0, 0])
    else:  # gimbal lock: yaw carries the whole rotation about z
        roll = 0.0
        yaw = math.atan2(-rot[0, 1], rot[1, 1])
    return [math.degrees(a) for a in (roll, pitch, yaw)]


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


#: The user class of each type code (filled as the classes are defined, checked at the end).
_CLASSES: dict[int, type] = {}
#: "Box, Cylinder or Ball" (for messages).
KINDS_TEXT = ", ".join(TYPE_NAMES[:-1]) + " or " + TYPE_NAMES[-1]


class Primitive:
    """The base class of the collision primitives: a world pose ``htm`` (4, 4) and a type.

    ``isinstance(x, Primitive)`` tells a collision primitive (any registered type). A
    subclass sets ``kind`` (its code in ``types.PRIMITIVE_TYPES``) and ``shape_name`` (the
    registry's name for that code, checked when the class is defined) and implements
    ``from_packed``, ``moved``, ``bounding_radii`` and ``_size_text``.

    ``htm`` and the sizes are checked when set; the pose is kept as a read-only array and the
    packed half sizes (see the module docstring) are cached, so that the distance of two
    primitives reads them directly without packing (:attr:`packed_half`).
    """

    kind: int = -1
    #: The shape's name ("box", "cylinder", "ball"): what the viewer and the messages call it.
    shape_name: str = ""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.kind < 0:                       # an abstract intermediate class
            return
        if not 0 <= cls.kind < N_TYPES or cls.kind in _CLASSES:
            raise TypeError(f"{cls.__name__}.kind = {cls.kind} is not a free code of "
                            "types.PRIMITIVE_TYPES")
        entry = PRIMITIVE_TYPES[cls.kind]
        if (cls.__name__, cls.shape_name) != (entry.class_name, entry.shape_name):
            raise TypeError(f"{cls.__name__} (shape_name {cls.shape_name!r}) does not match "
                            f"its registry entry {entry}")
        _CLASSES[cls.kind] = cls
    _htm: np.ndarray
    _half: np.ndarray
    _color: str | None = None
    _opacity: float | None = None

    @property
    def color(self) -> str | None:
        """Drawing colour (``"#rrggbb"``, ``"#rgb"`` or a CSS name) or None (the viewer's
        default); used by :class:`~uaibot_davinci.render.Simulation` and kept by ``moved``."""
        return self._color

    @color.setter
    def color(self, value: Any) -> None:
        self._color = check_color(value, "color")

    @property
    def opacity(self) -> float | None:
        """Drawing opacity in [0, 1] (1 opaque) or None (the viewer's default)."""
        return self._opacity

    @opacity.setter
    def opacity(self, value: Any) -> None:
        self._opacity = check_opacity(value, "opacity")

    def _style_from(self, other: "Primitive") -> "Primitive":
        self._color, self._opacity = other._color, other._opacity
        return self

    def _size_text(self) -> str:  # pragma: no cover - every subclass has its own
        raise NotImplementedError

    def __repr__(self) -> str:
        """One short line: type, name, size, centre (m), roll-pitch-yaw (deg) and the colour /
        opacity when set. rpy: ``R = rotz(yaw) @ roty(pitch) @ rotx(roll)``."""
        parts = ([repr(self.name)] if self.name else []) + [self._size_text()]
        parts.append("at [" + ", ".join(_fmt(x) for x in self._htm[:3, 3]) + "] m")
        parts.append("rpy [" + ", ".join(_fmt(round(a, 2)) for a in _rpy_deg(self._htm[:3, :3]))
                     + "] deg")
        if self._color:
            parts.append(f"color {self._color}")
        if self._opacity is not None:
            parts.append(f"opacity {_fmt(self._opacity)}")
        return f"{type(self).__name__}({', '.join(parts)})"

    @property
    def htm(self) -> np.ndarray:
        """World pose (4, 4), read-only (assign a new pose to move the primitive)."""
        return self._htm

    @htm.setter
    def htm(self, value: Any) -> None:
        self._htm = _frozen(np.eye(4) if value is None else as_htm(value, "htm"))

    @property
    def center(self) -> np.ndarray:
        """Centre (3,) in world coordinates, metres."""
        return self._htm[:3, 3].copy()

    @property
    def half(self) -> np.ndarray:
        """Packed half sizes (3,), see the module docstring (a copy)."""
        return self._half.copy()

    @property
    def packed_half(self) -> np.ndarray:
        """Packed half sizes (3,), read-only and not copied (for per-pair calls)."""
        return self._half

    @classmethod
    def from_packed(cls, htm: Any, half: np.ndarray) -> "Primitive":
        """The primitive of this type at ``htm`` (4, 4) with packed half sizes ``half`` (3,)."""
        raise NotImplementedError  # pragma: no cover - every subclass has its own

    @staticmethod
    def bounding_radii(half: np.ndarray) -> np.ndarray:
        """(k,) radius of the ball about the centre that holds each of k primitives of this
        type with packed half sizes ``half`` (k, 3)."""
        raise NotImplementedError  # pragma: no cover - every subclass has its own

    def moved(self, htm: Any) -> "Primitive":
        """A copy placed at ``htm @ self.htm`` (a rigid motion applied on the left)."""
        raise NotImplementedError  # pragma: no cover

    def to_arrays(self) -> "PrimitiveArrays":
        """This primitive alone in packed form (one row)."""
        return pack([self])  # type: ignore[list-item]

    def project(self, points: Any) -> np.ndarray:
        """Closest points of this primitive to ``points`` (3,) or (k, 3), world, m.

        Returns the same shape as ``points``; points inside project to themselves.
        """
        pts = as_points(points, "points")
        k = pts.shape[0]
        out = np.empty((k, 3))
        kernels.project_batch(np.full(k, self.kind, dtype=np.int64),
                              np.repeat(self._half[None], k, axis=0),
                              np.repeat(self._htm[None, :3, :3], k, axis=0),
                              np.repeat(self._htm[None, :3, 3], k, axis=0), pts, out)
        return out[0] if np.shape(points) == (3,) else out

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact world axis-aligned bounding box ``(lo (3,), hi (3,))``, m."""
        ext = np.empty(3)
        kernels.aabb_extent(self.kind, self._half, np.ascontiguousarray(self._htm[:3, :3]), ext)
        c = self._htm[:3, 3]
        return c - ext, c + ext


class Box(Primitive):
    """Box centred on ``htm`` with full side lengths ``width`` (x), ``depth`` (y), ``height`` (z), m."""

    kind = BOX
    shape_name = "box"

    def __init__(self, htm: Any = None, width: float | None = None, depth: float | None = None,
                 height: float | None = None, name: str = "", *, color: str | None = None,
                 opacity: float | None = None) -> None:
        self.htm = htm
        self.color, self.opacity = color, opacity
        self._size = (as_size(width, "width"), as_size(depth, "depth"),
                      as_size(height, "height"))
        self._half = _frozen(np.array(self._size) / 2.0)
        self.name = str(name)

    def _resize(self, i: int, value: Any, name: str) -> None:
        size = list(self._size)
        size[i] = as_size(value, name)
        self._size = tuple(size)
        self._half = _frozen(np.array(self._size) / 2.0)

    width = property(lambda self: self._size[0], lambda self, v: self._resize(0, v, "width"),
                     doc="Full side length along local x, m.")
    depth = property(lambda self: self._size[1], lambda self, v: self._resize(1, v, "depth"),
                     doc="Full side length along local y, m.")
    height = property(lambda self: self._size[2], lambda self, v: self._resize(2, v, "height"),
                      doc="Full side length along local z, m.")

    @classmethod
    def from_packed(cls, htm: Any, half: np.ndarray) -> "Box":
        return cls(htm, *(2.0 * np.asarray(half)))

    @staticmethod
    def bounding_radii(half: np.ndarray) -> np.ndarray:
        return np.sqrt((half * half).sum(axis=1))

    def moved(self, htm: Any) -> "Box":
        return Box(as_htm(htm, "htm") @ self.htm, self.width, self.depth, self.height,
                   self.name)._style_from(self)  # type: ignore[return-value]

    def _size_text(self) -> str:
        return f"{_fmt(self.width)} x {_fmt(self.depth)} x {_fmt(self.height)} m"


class _RoundShape(Primitive):
    """A primitive sized by a ``radius`` and a ``height`` along local z, centred on ``htm``
    (the cylinder and the capsule): one constructor, one resize, one copy."""

    kind = -1                                  # abstract: not a registered type

    def __init__(self, htm: Any = None, radius: float | None = None, height: float | None = None,
                 name: str = "", *, color: str | None = None,
                 opacity: float | None = None) -> None:
        self.htm = htm
        self.color, self.opacity = color, opacity
        self._size = (as_size(radius, "radius"), as_size(height, "height"))
        self._half = _frozen(np.array([self._size[0], self._size[0], self._size[1] / 2.0]))
        self.name = str(name)

    def _resize(self, i: int, value: Any, name: str) -> None:
        size = list(self._size)
        size[i] = as_size(value, name)
        self._size = tuple(size)
        self._half = _frozen(np.array([self._size[0], self._size[0], self._size[1] / 2.0]))

    radius = property(lambda self: self._size[0], lambda self, v: self._resize(0, v, "radius"),
                      doc="Radius, m.")
    height = property(lambda self: self._size[1], lambda self, v: self._resize(1, v, "height"),
                      doc="Length along local z, m (the cylinder's full length; the capsule's "
                          "axis segment, its total length being height + 2 radius).")

    @classmethod
    def from_packed(cls, htm: Any, half: np.ndarray) -> "_RoundShape":
        return cls(htm, half[0], 2.0 * half[2])

    def moved(self, htm: Any) -> "_RoundShape":
        return type(self)(as_htm(htm, "htm") @ self.htm, self.radius, self.height,
                          self.name)._style_from(self)  # type: ignore[return-value]

    def _size_text(self) -> str:
        return f"r {_fmt(self.radius)} m, h {_fmt(self.height)} m"


class Cylinder(_RoundShape):
    """Solid cylinder centred on ``htm``, axis along local z, full length ``height``, m."""

    kind = CYLINDER
    shape_name = "cylinder"

    @staticmethod
    def bounding_radii(half: np.ndarray) -> np.ndarray:
        return np.sqrt(half[:, 0] ** 2 + half[:, 2] ** 2)


class Ball(Primitive):
    """Solid sphere of ``radius`` (m) centred on the origin of ``htm``."""

    kind = BALL
    shape_name = "ball"

    def __init__(self, htm: Any = None, radius: float | None = None, name: str = "", *,
                 color: str | None = None, opacity: float | None = None) -> None:
        self.htm = htm
        self.color, self.opacity = color, opacity
        self.radius = radius
        self.name = str(name)

    @property
    def radius(self) -> float:
        """Radius, m."""
        return self._radius

    @radius.setter
    def radius(self, value: Any) -> None:
        self._radius = as_size(value, "radius")
        self._half = _frozen(np.full(3, self._radius))

    @classmethod
    def from_packed(cls, htm: Any, half: np.ndarray) -> "Ball":
        return cls(htm, half[0])

    @staticmethod
    def bounding_radii(half: np.ndarray) -> np.ndarray:
        return np.asarray(half)[:, 0].copy()

    def moved(self, htm: Any) -> "Ball":
        return Ball(as_htm(htm, "htm") @ self.htm, self.radius,
                    self.name)._style_from(self)  # type: ignore[return-value]

    def _size_text(self) -> str:
        return f"r {_fmt(self.radius)} m"


class Capsule(_RoundShape):
    """Capsule centred on ``htm``: the points within ``radius`` of the segment of length
    ``height`` along local z centred at the origin (total length ``height + 2 radius``), m."""

    kind = CAPSULE
    shape_name = "capsule"

    @staticmethod
    def bounding_radii(half: np.ndarray) -> np.ndarray:
        return half[:, 0] + half[:, 2]


assert sorted(_CLASSES) == list(range(N_TYPES)), "every registered type needs its class"


def primitive_class(code: int) -> type:
    """The user class of the type ``code`` (see ``types.PRIMITIVE_TYPES``).

    Raises:
        ValueError: not a registered code.
    """
    try:
        return _CLASSES[int(code)]
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"code must be a primitive type code 0 .. {N_TYPES - 1}, "
                         f"got {code!r}") from None


@dataclass(frozen=True)
class PrimitiveArrays:
    """k primitives packed into arrays (the hot-path form).

    Attributes:
        kind: (k,) int, a type code (``BOX``, ``CYLINDER``, ``BALL``: ``types``).
        rot: (k, 3, 3) world rotation of each primitive frame.
        pos: (k, 3) world centre, m.
        half: (k, 3) half sizes, see the module docstring.
    """

    kind: np.ndarray
    rot: np.ndarray
    pos: np.ndarray
    half: np.ndarray

    def __len__(self) -> int:
        return int(self.kind.shape[0])

    @property
    def htm(self) -> np.ndarray:
        """(k, 4, 4) world poses."""
        out = np.zeros((len(self), 4, 4))
        out[:, :3, :3] = self.rot
        out[:, :3, 3] = self.pos
        out[:, 3, 3] = 1.0
        return out

    def take(self, index: Any) -> "PrimitiveArrays":
        """Rows ``index`` (an int array or boolean mask) as a new packed set."""
        return PrimitiveArrays(self.kind[index], self.rot[index], self.pos[index], self.half[index])

    def to_objects(self) -> list[Primitive]:
        """The rows as primitive objects (for users and plots, not for the hot path)."""
        return [primitive_class(kind).from_packed(htm, half)
                for kind, htm, half in zip(self.kind, self.htm, self.half)]

    def bounding_radii(self) -> np.ndarray:
        """(k,) radius of a ball about each row's centre that holds it."""
        out = np.empty(len(self))
        for code, cls in _CLASSES.items():
            rows = self.kind == code
            if rows.any():
                out[rows] = cls.bounding_radii(self.half[rows])
        return out


def pack(primitives: Sequence[Primitive]) -> PrimitiveArrays:
    """Pack a sequence of primitives into :class:`PrimitiveArrays` (k rows, same order)."""
    prims = list(primitives)
    for i, p in enumerate(prims):
        if not isinstance(p, Primitive):
            raise TypeError(f"primitives[{i}] must be a Primitive ({KINDS_TEXT}), got "
                            f"{type(p).__name__}")
    if not prims:
        return PrimitiveArrays(np.zeros(0, dtype=np.int64), np.zeros((0, 3, 3)),
                               np.zeros((0, 3)), np.zeros((0, 3)))
    kind = np.array([p.kind for p in prims], dtype=np.int64)
    htm = np.stack([p.htm for p in prims])
    half = np.stack([p._half for p in prims])
    return PrimitiveArrays(kind, htm[:, :3, :3].copy(), htm[:, :3, 3].copy(), half)
