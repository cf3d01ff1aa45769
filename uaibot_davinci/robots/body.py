"""A rigid object that carries collision primitives and meshes (the da Vinci's chest)."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..collision.primitives import Primitive, PrimitiveArrays, pack
from ..validation import as_htm
from .mesh import MeshRef

__all__ = ["RigidBody"]


class RigidBody:
    """A rigid object (the chest): world pose ``htm``, primitives and meshes relative to it."""

    def __init__(self, name: str, htm: Any, primitives: Sequence[Primitive] = (),
                 meshes: Sequence[MeshRef] = ()) -> None:
        self.name = str(name)
        self.htm = htm
        self.local_primitives = list(primitives)
        self.meshes = list(meshes)

    @property
    def htm(self) -> np.ndarray:
        """(4, 4) world pose (read-only array; assign a new pose to move the body)."""
        return self._htm

    @htm.setter
    def htm(self, value: Any) -> None:
        htm = as_htm(value, "htm")
        htm.setflags(write=False)
        self._htm = htm
        self._packed: tuple | None = None

    @property
    def primitives(self) -> list[Primitive]:
        """World primitives (Box / Cylinder / Ball objects)."""
        return [p.moved(self.htm) for p in self.local_primitives]

    def primitive_arrays(self) -> PrimitiveArrays:
        """World primitives, packed; kept until the pose or the primitive list changes
        (primitives themselves are immutable), so a per-step call costs nothing."""
        prims = self.local_primitives
        cached = self._packed
        if cached is None or len(cached[0]) != len(prims) \
                or any(a is not b for a, b in zip(cached[0], prims)):
            cached = self._packed = (tuple(prims), pack(self.primitives))
        return cached[1]

    def mesh_poses(self) -> list[np.ndarray]:
        """World pose (4, 4) of each mesh."""
        return [self.htm @ m.htm for m in self.meshes]

    def __repr__(self) -> str:
        return f"RigidBody(name={self.name!r}, primitives={len(self.local_primitives)})"
