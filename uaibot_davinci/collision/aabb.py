"""World axis-aligned bounding boxes (AABB) of primitives and distances between AABBs.

The AABB half extent of a centrally symmetric convex set along world axis e_i is its support
function in direction e_i, i.e. the local direction ``R^T e_i`` (row i of R). Hence, exactly:

- box:      ``|R| @ half``;
- cylinder: ``r * sqrt(1 - R[i, 2]^2) + (h/2) * |R[i, 2]|`` per world axis i;
- ball:     ``r``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..validation import as_finite_array
from ._checks import check_arrays
from ._kernels import RADIAL_MASK
from .primitives import PrimitiveArrays

__all__ = ["aabb", "aabb_distance", "aabb_distance_matrix"]


def aabb(arrays: PrimitiveArrays) -> tuple[np.ndarray, np.ndarray]:
    """Exact world AABBs of k primitives.

    Returns:
        ``(lo, hi)``, each (k, 3), world, m.
    """
    arrays = check_arrays(arrays, "arrays")
    ext = _extent(arrays)
    return arrays.pos - ext, arrays.pos + ext


def extent_consts(kind: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(3, 3, k) constants of :func:`extent_soa` for k primitives (type codes (k,), packed
    half sizes (k, 3)): [wc * half; w; r] per local axis j, with w the radial mask."""
    w = RADIAL_MASK[kind].T                                 # (3, k)
    h = half.T
    return np.stack(((1.0 - w) * h, w, np.broadcast_to(h[:1], h.shape)))


def extent_soa(rot: np.ndarray, cst: np.ndarray) -> np.ndarray:
    """(3, k) half extents of the world AABBs of k primitives, structure of arrays.

    ``rot`` (9, k): row-major world rotations (row 3 i + j is R_ij); ``cst`` from
    :func:`extent_consts`. Along world axis i the extent is the support function in the local
    direction R^T e_i: sum_j |R_ij| wc_j half_j + r sqrt(sum_j R_ij^2 w_j).
    """
    r3 = rot.reshape(3, 3, -1)
    m2 = np.empty((2,) + r3.shape)
    np.abs(r3, out=m2[0])
    np.multiply(r3, r3, out=m2[1])
    s = np.einsum("sijn,sjn->sin", m2, cst[:2])
    ext = np.sqrt(s[1])
    ext *= cst[2]
    ext += s[0]
    return ext


def _extent(arrays: PrimitiveArrays) -> np.ndarray:
    """(k, 3) half extents of the world AABBs (no checks)."""
    rot = arrays.rot.reshape(-1, 9).T
    return extent_soa(rot, extent_consts(arrays.kind, arrays.half)).T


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
