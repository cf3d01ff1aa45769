"""Type-free numpy kernels shared by projections, bounding boxes and distances (private).

All three primitive types are handled by one formula so that a batch of mixed types costs
the same few numpy calls as a batch of one type. In a primitive's local frame, with the
packed ``half`` (3,) and ``r = half[0]``:

- projection: ``y = clip(q * scale, -half, half)``, where ``scale`` is 1 on the components
  that are clipped only (box: all; cylinder: z) and ``s = r / max(rho, r)`` on the "radial"
  components (cylinder: x, y; ball: x, y, z), ``rho`` being the norm of those components.
  A point on the axis / at the centre has ``rho = 0`` and ``s = 1`` (no 0/0).
- support function (centred, all primitives are centrally symmetric):
  ``h(n) = sum_i wc_i half_i |n_i| + r * ||w * n||``, with ``w`` the radial mask and
  ``wc = 1 - w``.

The hot paths use a "structure of arrays" layout: points are (3, k), rotations (3, 3, k),
per-row scalars (k,). Small-array numpy calls cost about a microsecond each whatever their
size, and in this layout a row-wise dot product is one multiply plus one ``sum(0)`` and a
row-wise rotation one broadcast multiply plus one ``sum(1)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: Radial mask ``w`` per type code BOX, CYLINDER, BALL.
RADIAL_MASK = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 1.0]])


class Consts(NamedTuple):
    """Per-row constants of k primitives, structure-of-arrays layout."""

    w: np.ndarray     # (3, k) radial mask
    wc: np.ndarray    # (3, k) 1 - w
    h: np.ndarray     # (3, k) half sizes
    nh: np.ndarray    # (3, k) -half
    r: np.ndarray     # (k,) radius (half[0])
    r2: np.ndarray    # (k,) radius squared
    wch: np.ndarray   # (3, k) wc * half (support function, clipped part)


def consts(kind: np.ndarray, half: np.ndarray) -> Consts:
    """Constants of k primitives from their type codes (k,) and packed half sizes (k, 3)."""
    w = RADIAL_MASK[kind].T
    h = half.T
    wc = 1.0 - w
    r = h[0].copy()
    return Consts(w, wc, h, -h, r, r * r, wc * h)


def project_local(q: np.ndarray, c: Consts) -> np.ndarray:
    """Projection of local points ``q`` (3, k) onto their primitives (local frame)."""
    qw = q * c.w
    rho2 = (qw * qw).sum(0)
    s = np.sqrt(c.r2 / np.maximum(rho2, c.r2))
    return np.maximum(np.minimum(q * c.wc + qw * s, c.h), c.nh)


def support_local(n: np.ndarray, c: Consts) -> np.ndarray:
    """Centred support function ``max_{x in P} n . x`` (k,) for local directions ``n`` (3, k)."""
    nw = n * c.w
    return (np.abs(n) * c.wch).sum(0) + c.r * np.sqrt((nw * nw).sum(0))
