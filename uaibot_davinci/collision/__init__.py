"""Collision geometry: primitives, projections, bounding boxes and distances."""

from .primitives import BALL, BOX, CYLINDER, Ball, Box, Cylinder, PrimitiveArrays, pack
