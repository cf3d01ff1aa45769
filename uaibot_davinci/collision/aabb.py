"""World axis-aligned bounding boxes (AABB) of primitives and distances between AABBs.

The AABB half extent of a centrally symmetric convex set along world axis e_i is its support
function in direction e_i, i.e. the local direction ``R^T e_i`` (row i of R). Hence, exactly:

- box:      ``|R| @ half``;
- cylinder: ``r * sqrt(1 - R[i, 2]^2) + (h/2) * |R[i, 2]|`` per world axis i;
- ball:     ``r``;
- capsule:  ``r + (h/2) * |R[i, 2]|``

(``kernels/shapes.py``, each type's ``_extent``). The distances between boxes (the broad
phase's test) are numpy: they are not on the per-pair path.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._lazy import LazyModule
from ..validation import as_finite_array
from ._checks import check_arrays
from .primitives import PrimitiveArrays

kernels = LazyModule("uaibot_davinci.collision.kernels")

__all__ = ["aabb", "aabb_distance", "aabb_distance_matrix"]


def aabb(arrays: PrimitiveArrays) -> tuple[np.ndarray, np.ndarray]:
    """Exact world AABBs of k primitives (the compiled loop ``kernels.aabb_batch``).

    Returns:
        ``(lo, hi)``, each (k, 3), world, m.
    """
    arrays = check_arrays(arrays, "arrays")
    k = len(arrays)
    lo, hi = np.empty((k, 3)), np.empty((k, 3))
    kernels.aabb_batch(arrays.kind, arrays.half, arrays.rot, arrays.pos, lo, hi)
    return lo, hi


def _check_boxes(lo: Any, hi: Any, lo_name: str, hi_name: str) -> tuple[np.ndarray, np.ndarray]:
    lo = as_finite_array(lo, lo_name)
    hi = as_finite_array(hi, hi_name)
    if lo.shape == (3,):
        lo = lo.reshape(1, 3)
    if hi.shape == (3,):
        hi = hi.reshape(1, 3)
    if lo.ndim != 2 or lo.shape[1] != 3:
        raise ValueError(f"{lo_name} must have shape (k, 3), got shape {lo.shape}")
    if hi.shape != lo.shape:
        raise ValueError(f"{hi_name} must have shape {lo.shape} like {lo_name}, got shape {hi.shape}")
    if (hi < lo).any():
        raise ValueError(f"{hi_name} must be >= {lo_name} component-wise")
    return lo, hi


def aabb_distance(lo_a: Any, hi_a: Any, lo_b: Any, hi_b: Any) -> np.ndarray:
    """Row-wise Euclidean distance between boxes ``[lo_a[i], hi_a[i]]`` and ``[lo_b[i], hi_b[i]]``.

    All inputs (k, 3); returns (k,), 0 where the boxes overlap. It is a lower bound of the
    distance between any two sets contained in the boxes.
    """
    lo_a, hi_a = _check_boxes(lo_a, hi_a, "lo_a", "hi_a")
    lo_b, hi_b = _check_boxes(lo_b, hi_b, "lo_b", "hi_b")
    if lo_b.shape != lo_a.shape:
        raise ValueError(f"lo_b must have shape {lo_a.shape} like lo_a, got shape {lo_b.shape}")
    gap = np.maximum(np.maximum(lo_a - hi_b, lo_b - hi_a), 0.0)
    return np.sqrt((gap * gap).sum(1))


def aabb_distance_matrix(lo_a: Any, hi_a: Any, lo_b: Any, hi_b: Any) -> np.ndarray:
    """Distances between every box of set a (ka, 3) and every box of set b (kb, 3): (ka, kb)."""
    lo_a, hi_a = _check_boxes(lo_a, hi_a, "lo_a", "hi_a")
    lo_b, hi_b = _check_boxes(lo_b, hi_b, "lo_b", "hi_b")
    gap = np.maximum(np.maximum(lo_a[:, None, :] - hi_b[None, :, :],
                                lo_b[None, :, :] - hi_a[:, None, :]), 0.0)
    return np.sqrt((gap * gap).sum(2))
