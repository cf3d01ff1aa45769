"""Convex collision primitives: Box, Cylinder and Ball, and their packed array form.

Conventions follow UAIBot: every primitive is centred on its frame ``htm`` (4, 4, world);
``Box(width, depth, height)`` has full side lengths along its local x, y, z; ``Cylinder`` has
its axis along local z and ``height`` is its full length; ``Ball`` is a sphere.

The objects are for users; the per-step code works on :class:`PrimitiveArrays`, one row per
primitive, so that projections and bounding boxes run over all primitives in one numpy call.
In the packed form every primitive has ``half`` (3,) with the shared meaning

- box:      (width/2, depth/2, height/2)
- cylinder: (radius, radius, height/2)
- ball:     (radius, radius, radius)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence, Union

import numpy as np

from ..validation import as_htm, as_positive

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

#: Type codes of the packed form.
BOX, CYLINDER, BALL = 0, 1, 2


class _PrimitiveBase:
    """What every primitive shares: a world pose ``htm`` (4, 4) and a type code."""

    kind: int = -1
    htm: np.ndarray

    @property
    def center(self) -> np.ndarray:
        """Centre (3,) in world coordinates, metres."""
        return self.htm[:3, 3].copy()

    @property
    def half(self) -> np.ndarray:  # pragma: no cover - defined by subclasses
        raise NotImplementedError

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
        from ..validation import as_points
        from .projections import _project

        pts = as_points(points, "points")
        single = np.asarray(points).shape == (3,)
        arr = self.to_arrays()
        k = pts.shape[0]
        rows = PrimitiveArrays(np.repeat(arr.kind, k), np.repeat(arr.rot, k, axis=0),
                               np.repeat(arr.pos, k, axis=0), np.repeat(arr.half, k, axis=0))
        out = _project(rows, pts)
        return out[0] if single else out

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact world axis-aligned bounding box ``(lo (3,), hi (3,))``, m."""
        from .aabb import _extent

        ext = _extent(self.to_arrays())[0]
        c = self.htm[:3, 3]
        return c - ext, c + ext


class Box(_PrimitiveBase):
    """Box centred on ``htm`` with full side lengths ``width`` (x), ``depth`` (y), ``height`` (z), m."""

    kind = BOX

    def __init__(self, htm: Any = None, width: float = 1.0, depth: float = 1.0,
                 height: float = 1.0, name: str = "") -> None:
        self.htm = np.eye(4) if htm is None else as_htm(htm, "htm")
        self.width = as_positive(width, "width")
        self.depth = as_positive(depth, "depth")
        self.height = as_positive(height, "height")
        self.name = str(name)

    @property
    def half(self) -> np.ndarray:
        """Half side lengths (3,) along local x, y, z."""
        return np.array([self.width, self.depth, self.height]) / 2.0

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
        self.htm = np.eye(4) if htm is None else as_htm(htm, "htm")
        self.radius = as_positive(radius, "radius")
        self.height = as_positive(height, "height")
        self.name = str(name)

    @property
    def half(self) -> np.ndarray:
        """(radius, radius, height/2)."""
        return np.array([self.radius, self.radius, self.height / 2.0])

    def moved(self, htm: Any) -> "Cylinder":
        return Cylinder(as_htm(htm, "htm") @ self.htm, self.radius, self.height, self.name)

    def __repr__(self) -> str:
        p = np.round(self.htm[:3, 3], 4).tolist()
        return f"Cylinder(center={p}, radius={self.radius}, height={self.height})"


class Ball(_PrimitiveBase):
    """Solid sphere of ``radius`` (m) centred on the origin of ``htm``."""

    kind = BALL

    def __init__(self, htm: Any = None, radius: float = 1.0, name: str = "") -> None:
        self.htm = np.eye(4) if htm is None else as_htm(htm, "htm")
        self.radius = as_positive(radius, "radius")
        self.name = str(name)

    @property
    def half(self) -> np.ndarray:
        """(radius, radius, radius)."""
        return np.full(3, self.radius)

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
    half = np.stack([p.half for p in prims])
    return PrimitiveArrays(kind, htm[:, :3, :3].copy(), htm[:, :3, 3].copy(), half)
