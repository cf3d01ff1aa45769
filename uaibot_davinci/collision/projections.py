"""Exact Euclidean projection of points onto primitives (Box, Cylinder, Ball, Capsule).

``project(arrays, points)`` projects point i onto primitive i, for mixed types, by the
compiled per-row loop ``kernels.project_batch`` (each type's formula sits in ``kernels``):

- box: clip the local coordinates to ``[-half, half]``;
- cylinder (axis local z): clip z to ``[-h/2, h/2]``; scale the radial part to the radius when
  it is outside. A point on the axis has a zero radial part and projects to itself radially
  (finite: no 0/0, unlike a normalise-then-scale formula);
- ball: scale the centre-to-point vector to the radius when outside;
- capsule (axis local z): the closest point of its axis segment (z clipped to
  ``[-h/2, h/2]``), then the ball of radius r about it.

Points inside (or on) a primitive project to themselves.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._lazy import LazyModule
from ._checks import check_arrays, check_points
from .primitives import PrimitiveArrays

kernels = LazyModule("uaibot_davinci.collision.kernels")

__all__ = ["project"]


def project(arrays: PrimitiveArrays, points: Any) -> np.ndarray:
    """Project point i onto primitive i, row-wise.

    Args:
        arrays: k primitives (:class:`PrimitiveArrays`).
        points: (k, 3) world points, m (a (3,) point is accepted when k = 1).

    Returns:
        (k, 3) the closest point of primitive i to point i (world, m).
    """
    arrays = check_arrays(arrays, "arrays")
    k = len(arrays)
    pts = check_points(points, "points", k)
    out = np.empty((k, 3))
    kernels.project_batch(arrays.kind, arrays.half, arrays.rot, arrays.pos, pts, out)
    return out
