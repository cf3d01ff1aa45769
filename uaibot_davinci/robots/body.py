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
        self.htm = as_htm(htm, "htm")
        self.local_primitives = list(primitives)
        self.meshes = list(meshes)

    @property
    def primitives(self) -> list[Primitive]:
        """World primitives (Box / Cylinder / Ball objects)."""
        return [p.moved(self.htm) for p in self.local_primitives]

    def primitive_arrays(self) -> PrimitiveArrays:
        """World primitives, packed."""
        return pack(self.primitives)

    def mesh_poses(self) -> list[np.ndarray]:
        """World pose (4, 4) of each mesh."""
        return [self.htm @ m.htm for m in self.meshes]

    def __repr__(self) -> str:
        return f"RigidBody(name={self.name!r}, primitives={len(self.local_primitives)})"
