"""Convex collision primitives: Box, Cylinder and Ball, and their packed array form.

Conventions follow UAIBot: every primitive is centred on its frame ``htm`` (4, 4, world);
``Box(width, depth, height)`` has full side lengths along its local x, y, z; ``Cylinder`` has
its axis along local z and ``height`` is its full length; ``Ball`` is a sphere.

The objects are for users; the per-step code works on :class:`PrimitiveArrays`, one row per
primitive, so that the compiled kernels (``kernels.py``) run over all of them in one call.
In the packed form every primitive has ``half`` (3,) with the shared meaning

- box:      (width/2, depth/2, height/2)
- cylinder: (radius, radius, height/2)
- ball:     (radius, radius, radius)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence, Union

import numpy as np

from ..validation import as_htm, as_points, as_size
from .types import BALL, BOX, CYLINDER

__all__ = [
    "BOX",
    "CYLINDER",
    "BALL",
    "Box",
    "Cylinder",
    "Ball",
    "Primitive",
    "PrimitiveArrays",
    "pack",
]


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


class _PrimitiveBase:
    """What every primitive shares: a world pose ``htm`` (4, 4) and a type code.

    ``htm`` and the sizes are checked when set; the pose is kept as a read-only array and the
    packed half sizes (see the module docstring) are cached, so that the distance of two
    primitives reads them directly without packing.
    """

    kind: int = -1
    _htm: np.ndarray
    _half: np.ndarray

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

    def moved(self, htm: Any) -> "_PrimitiveBase":
        """A copy placed at ``htm @ self.htm`` (a rigid motion applied on the left)."""
        raise NotImplementedError  # pragma: no cover

    def to_arrays(self) -> "PrimitiveArrays":
        """This primitive alone in packed form (one row)."""
        return pack([self])  # type: ignore[list-item]

    def project(self, points: Any) -> np.ndarray:
        """Closest points of this primitive to ``points`` (3,) or (k, 3), world, m.

        Returns the same shape as ``points``; points inside project to themselves.
        """
        from . import kernels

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
        from . import kernels

        ext = np.empty(3)
        kernels.aabb_extent(self.kind, self._half, np.ascontiguousarray(self._htm[:3, :3]), ext)
        c = self._htm[:3, 3]
        return c - ext, c + ext


class Box(_PrimitiveBase):
    """Box centred on ``htm`` with full side lengths ``width`` (x), ``depth`` (y), ``height`` (z), m."""

    kind = BOX

    def __init__(self, htm: Any = None, width: float = 1.0, depth: float = 1.0,
                 height: float = 1.0, name: str = "") -> None:
        self.htm = htm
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

    def moved(self, htm: Any) -> "Box":
        return Box(as_htm(htm, "htm") @ self.htm, self.width, self.depth, self.height, self.name)

    def __repr__(self) -> str:
        p = np.round(self.htm[:3, 3], 4).tolist()
        return f"Box(center={p}, width={self.width}, depth={self.depth}, height={self.height})"


class Cylinder(_PrimitiveBase):
    """Solid cylinder centred on ``htm``, axis along local z, full length ``height``, m."""

    kind = CYLINDER

    def __init__(self, htm: Any = None, radius: float = 1.0, height: float = 1.0,
                 name: str = "") -> None:
        self.htm = htm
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
                      doc="Full length along local z, m.")

    def moved(self, htm: Any) -> "Cylinder":
        return Cylinder(as_htm(htm, "htm") @ self.htm, self.radius, self.height, self.name)

    def __repr__(self) -> str:
        p = np.round(self.htm[:3, 3], 4).tolist()
        return f"Cylinder(center={p}, radius={self.radius}, height={self.height})"


class Ball(_PrimitiveBase):
    """Solid sphere of ``radius`` (m) centred on the origin of ``htm``."""

    kind = BALL

    def __init__(self, htm: Any = None, radius: float = 1.0, name: str = "") -> None:
        self.htm = htm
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

    def moved(self, htm: Any) -> "Ball":
        return Ball(as_htm(htm, "htm") @ self.htm, self.radius, self.name)

    def __repr__(self) -> str:
        p = np.round(self.htm[:3, 3], 4).tolist()
        return f"Ball(center={p}, radius={self.radius})"


Primitive = Union[Box, Cylinder, Ball]


@dataclass(frozen=True)
class PrimitiveArrays:
    """k primitives packed into arrays (the hot-path form).

    Attributes:
        kind: (k,) int, ``BOX``, ``CYLINDER`` or ``BALL``.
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
        """The rows as Box / Cylinder / Ball objects (for users and plots, not for the hot path)."""
        out: list[Primitive] = []
        for kind, htm, half in zip(self.kind, self.htm, self.half):
            if kind == BOX:
                out.append(Box(htm, *(2.0 * half)))
            elif kind == CYLINDER:
                out.append(Cylinder(htm, half[0], 2.0 * half[2]))
            else:
                out.append(Ball(htm, half[0]))
        return out


def pack(primitives: Sequence[Primitive]) -> PrimitiveArrays:
    """Pack a sequence of primitives into :class:`PrimitiveArrays` (k rows, same order)."""
    prims = list(primitives)
    for i, p in enumerate(prims):
        if not isinstance(p, (Box, Cylinder, Ball)):
            raise TypeError(f"primitives[{i}] must be a Box, Cylinder or Ball, got {type(p).__name__}")
    if not prims:
        return PrimitiveArrays(np.zeros(0, dtype=np.int64), np.zeros((0, 3, 3)),
                               np.zeros((0, 3)), np.zeros((0, 3)))
    kind = np.array([p.kind for p in prims], dtype=np.int64)
    htm = np.stack([p.htm for p in prims])
    half = np.stack([p._half for p in prims])
    return PrimitiveArrays(kind, htm[:, :3, :3].copy(), htm[:, :3, 3].copy(), half)
