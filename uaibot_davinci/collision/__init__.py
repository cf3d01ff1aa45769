"""Collision geometry: convex primitives, projections, bounding boxes and distances.

Pure geometry: nothing here knows about robots or controllers. The per-pair work runs in the
compiled kernels of the ``kernels`` package (numba), which the public functions import on
first use (``LazyModule``).

Dependencies only point one way: ``types`` (the registry of the primitive types) <-
``kernels``; ``types`` <- ``primitives`` <- ``projections``, ``aabb``, ``distance`` (which
call ``kernels``). The submodule
``collision.distance`` is the module; its function is :func:`uaibot_davinci.distance`
(``collision.distance.distance``).
"""

from . import distance
from .aabb import aabb, aabb_distance, aabb_distance_matrix
from .distance import DistanceResult, PairDistances, distance_pairs
from .moving import MovingObstacle
from .options import DEFAULT_MAX_ITER, DEFAULT_TOL
from .primitives import (BALL, BOX, CAPSULE, CYLINDER, Ball, Box, Capsule, Cylinder, Primitive,
                         PrimitiveArrays, pack, primitive_class)
from .projections import project

__all__ = [
    "BOX",
    "CYLINDER",
    "BALL",
    "CAPSULE",
    "Box",
    "Cylinder",
    "Ball",
    "Capsule",
    "MovingObstacle",
    "Primitive",
    "PrimitiveArrays",
    "pack",
    "primitive_class",
    "project",
    "aabb",
    "aabb_distance",
    "aabb_distance_matrix",
    "distance_pairs",
    "PairDistances",
    "DistanceResult",
    "DEFAULT_TOL",
    "DEFAULT_MAX_ITER",
]
