"""Collision geometry: convex primitives, projections, bounding boxes and distances.

Pure geometry (numpy only): nothing here knows about robots or controllers.
"""

from .aabb import aabb, aabb_distance, aabb_distance_matrix
from .distance import DistanceResult, PairDistances, distance, distance_pairs
from .primitives import BALL, BOX, CYLINDER, Ball, Box, Cylinder, Primitive, PrimitiveArrays, pack
from .projections import project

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
    "project",
    "aabb",
    "aabb_distance",
    "aabb_distance_matrix",
    "distance",
    "distance_pairs",
    "PairDistances",
    "DistanceResult",
]
