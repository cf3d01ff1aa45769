"""Compiled kernels of the collision layer: projections, support functions, AABBs, distances.

Plain loops compiled by numba (``uaibot_davinci._numba.njit``); ``NUMBA_DISABLE_JIT=1`` runs
the same source as Python. Kernels take plain arrays and write into preallocated outputs;
input checks and friendly errors live in the public modules above (``projections``,
``aabb``, ``distance``), which reach this package through ``LazyModule`` so that
``import uaibot_davinci`` does not load numba.

The package, by job:

- ``shapes``: each primitive type's formulas (projection and its Jacobian, support function,
  support point and its Jacobian, signed distance, AABB extent) and the dispatch on the type
  code: the one kernel file a new type touches (its checklist names every other place);
- ``algebra``: 3-vectors and 3x3 matrices as tuples, and the array <-> tuple helpers;
- ``narrow``: the narrow phase, :func:`pair_distance` (certified, accelerated alternating
  projections);
- ``penetration``: the depth of an overlapping pair;
- ``batch``: the entries on arrays the other modules call (batch loops over pairs and rows).

The names the rest of the package uses are re-exported here.
"""

from .batch import (aabb_batch, aabb_extent, distance_batch, distance_one, project_batch,
                    project_local, project_local_jac, rotation_error, support_local, to_local,
                    to_local_batch)
from .narrow import narrow_phase, pair_distance, pair_distance_at
from .penetration import penetration
from .shapes import bounding_radius, support

__all__ = [
    "aabb_batch", "aabb_extent", "distance_batch", "distance_one", "project_batch",
    "project_local", "project_local_jac", "rotation_error", "support_local", "to_local",
    "to_local_batch", "narrow_phase", "pair_distance", "pair_distance_at", "penetration",
    "support", "bounding_radius",
]
