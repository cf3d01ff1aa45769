"""A reference to a visual mesh file (never shipped with the package)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MeshRef"]


@dataclass(frozen=True)
class MeshRef:
    """A visual mesh: a public ``url`` (OBJ), its ``htm`` (4, 4) relative to its parent frame and
    a uniform ``scale``. No mesh file ships with the package."""

    url: str
    htm: np.ndarray
    scale: float = 1.0
