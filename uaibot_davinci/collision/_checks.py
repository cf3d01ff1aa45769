"""Input checks of the collision layer's public array functions (private)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._lazy import LazyModule
from ..validation import HTM_TOL, MAX_SIZE, MIN_SIZE, as_finite_array
from .primitives import PrimitiveArrays
from .types import N_TYPES, TYPE_NAMES

kernels = LazyModule("uaibot_davinci.collision.kernels")

_CODES = ", ".join(f"{n.upper()}={i}" for i, n in enumerate(TYPE_NAMES))


def check_arrays(arrays: Any, name: str, k: int | None = None) -> PrimitiveArrays:
    """Check a :class:`PrimitiveArrays` (types, shapes, values, rigid rotations).

    Returns it unchanged, or with its arrays made contiguous and ``kind`` int64 when they
    were not (what the compiled kernels read). Raises ``TypeError`` if it is not a
    PrimitiveArrays and ``ValueError`` naming ``name`` and the expected shape otherwise.
    """
    if not isinstance(arrays, PrimitiveArrays):
        raise TypeError(f"{name} must be a PrimitiveArrays (see collision.pack), "
                        f"got {type(arrays).__name__}")
    kind, rot, pos, half = arrays.kind, arrays.rot, arrays.pos, arrays.half
    if not all(isinstance(x, np.ndarray) for x in (kind, rot, pos, half)):
        raise TypeError(f"{name}: kind, rot, pos and half must be numpy arrays")
    if kind.ndim != 1:
        raise ValueError(f"{name}.kind must have shape (k,), got shape {kind.shape}")
    n = kind.shape[0]
    if k is not None and n != k:
        raise ValueError(f"{name} must have {k} rows (one per pair), got {n}")
    if rot.shape != (n, 3, 3):
        raise ValueError(f"{name}.rot must have shape ({n}, 3, 3), got shape {rot.shape}")
    if pos.shape != (n, 3):
        raise ValueError(f"{name}.pos must have shape ({n}, 3), got shape {pos.shape}")
    if half.shape != (n, 3):
        raise ValueError(f"{name}.half must have shape ({n}, 3), got shape {half.shape}")
    if n:
        if kind.dtype.kind not in "iu" or kind.min() < 0 or kind.max() >= N_TYPES:
            raise ValueError(f"{name}.kind must hold integer type codes {_CODES}")
        if rot.dtype != np.float64 or pos.dtype != np.float64 or half.dtype != np.float64:
            raise ValueError(f"{name}: rot, pos and half must be float64 arrays")
        # one reduction each: a NaN or inf anywhere makes the sum non-finite
        if not np.isfinite(rot.sum() + pos.sum()):
            raise ValueError(f"{name}: rot and pos must contain only finite numbers")
        if not (half.min() >= MIN_SIZE / 2 and half.max() <= MAX_SIZE / 2):
            raise ValueError(f"{name}.half must hold half sizes in [{MIN_SIZE / 2:g}, "
                             f"{MAX_SIZE / 2:g}] m (sizes float64 distances cannot handle are "
                             "refused)")
        rot = np.ascontiguousarray(rot)
        if kernels.rotation_error(rot) > HTM_TOL:
            raise ValueError(f"{name}.rot must hold rotation matrices (orthonormal, "
                             f"determinant +1, tolerance {HTM_TOL})")
    if not (kind.dtype == np.int64 and all(x.flags.c_contiguous for x in (kind, rot, pos, half))):
        arrays = PrimitiveArrays(np.ascontiguousarray(kind, dtype=np.int64),
                                 np.ascontiguousarray(rot), np.ascontiguousarray(pos),
                                 np.ascontiguousarray(half))
    return arrays


def check_points(value: Any, name: str, k: int) -> np.ndarray:
    """``value`` as finite float64 points of shape (k, 3) (a (3,) point is accepted for k=1),
    C-contiguous."""
    arr = as_finite_array(value, name)
    if arr.shape == (3,) and k == 1:
        arr = arr.reshape(1, 3)
    if arr.shape != (k, 3):
        raise ValueError(f"{name} must have shape ({k}, 3), got shape {arr.shape}")
    return np.ascontiguousarray(arr)
