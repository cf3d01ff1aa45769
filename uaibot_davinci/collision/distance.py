"""Minimum distance between pairs of convex primitives by alternating projections.

Method (METHOD.md "Distances", thesis section 3.2.2): from a point on A project onto B, back
onto A, and so on (von Neumann / Cheney-Goldstein). For disjoint convex sets the pair
converges to witness points whose distance is the minimum distance. Every pair
(x_a in A, x_b in B) the iteration produces is feasible, so ``||x_a - x_b||`` is an *upper*
bound of the distance; the closest pair seen is kept, so it never increases.

Two additions make it exact and fast (both in ``kernels.pair_distance``, ``kernels/narrow.py``,
one plain loop per pair; this module checks the input and packs the output):

* **Certified stopping rule.** With ``n = (x_a - x_b) / ||x_a - x_b||`` the support functions
  give the *lower* bound ``sep(n) = min_{a in A} n.a - max_{b in B} n.b`` (weak duality). A
  pair stops when ``upper - lower <= tol``; its returned distance is then within ``tol`` of
  the exact one, however slowly the plain iteration would have crept (near-parallel faces,
  near-touching curved surfaces). The lower bound is reduced by what rounding can do to it,
  ``4 eps S^2`` before the division by ``|n|`` (S: the pair's size plus the distance of its
  centres): a normal that is itself rounding noise (a start point on the other primitive)
  would otherwise certify any distance. "The points stopped moving" is *not* used: linear
  convergence at a shallow angle moves the points by less than ``tol`` per step while still
  far from the answer.
* **Safeguarded Newton acceleration.** Alternating projections are a fixed-point iteration
  ``u <- G(u) = P_A(P_B(u))``; when the sets meet at a shallow angle or the witness slides
  along an edge, G is close to a map with an eigenvalue near 1 and the points creep (plain
  sweeps alone take ~16,000 sweeps on some parallel-face pairs). An iteration whose plain
  sweep does not certify the pair also sweeps from a damped (Levenberg-Marquardt) Newton
  step on ``G(u) - u = 0``, with ``dG/du = J_A(q) R^T J_B(p) R`` from the closed-form
  Jacobians of the two projections, projected back onto A; it is kept only if its pair is
  closer (the damping shrinks when it is kept, grows when not). A pair whose best pair came
  from a Newton step stops only when its gap is below ``tol / 100`` or a following plain
  sweep certifies it: a certified distance does not certify the witness direction (for a
  gap g at distance d the normal is only known to within about ``sqrt(2 g / d)``).

Each pair is computed in the local frame of A (the relative pose of B once per pair) and
stops when it is itself certified: a pair's answer does not depend on the other pairs of its
batch, and one hard pair does not keep the others iterating.

Intersecting pairs (alternating projections reach a common point, upper bound <= tol) get
``intersecting = True``, a signed ``dist``, minus the penetration depth (the shortest
translation of A that separates the pair), and the direction of that translation as
``normal`` (``kernels.penetration``): exact for a pair with a ball (the ball's radius minus
the signed distance of its centre to the other primitive) and for two boxes (the separating
axes); for a pair with a cylinder the smallest translation a search over directions finds,
an upper bound of the depth (so ``dist`` is never optimistic) that ``docs/method.md``
measures against an independent certified search.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._lazy import LazyModule
from ._checks import check_arrays, check_points
from .options import DEFAULT_MAX_ITER, DEFAULT_TOL, check_options
from .primitives import KINDS_TEXT, Primitive, PrimitiveArrays
from .uaibot_objects import accept_uaibot

__all__ = ["PairDistances", "DistanceResult", "distance_pairs", "distance"]

kernels = LazyModule("uaibot_davinci.collision.kernels")
_NO_WARM = np.zeros(3)
_NO_WARM.flags.writeable = False


@dataclass(frozen=True)
class PairDistances:
    """Distances of k pairs (row i is pair i). All world coordinates, metres.

    Attributes:
        dist: (k,) signed distance: >= 0 for separated pairs, minus the penetration depth
            for intersecting ones.
        point_a: (k, 3) witness point on primitive a (for an intersecting pair: a's deepest
            point along -normal).
        point_b: (k, 3) witness point on primitive b (``dist = ||point_a - point_b||`` for
            separated pairs; for an intersecting pair b's deepest point along +normal, so
            ``normal . (point_b - point_a)`` is the depth).
        normal: (k, 3) unit vector from point_b to point_a: moving a along it increases the
            distance (the gradient of ``dist`` w.r.t. point_a). For intersecting pairs the
            direction a leaves b along (exact with a ball or for two boxes, the best found
            otherwise).
        iterations: (k,) iterations used: each one B-then-A sweep, plus the sweep of a
            Newton candidate when the plain sweep did not certify the pair.
        converged: (k,) True when the certified error bound reached ``tol``.
        intersecting: (k,) True when the primitives overlap (or are closer than ``tol``).
        gap: (k,) certified bound on the error of ``dist`` (upper minus lower bound), m; for
            an intersecting pair 0 when its depth is exact (a pair with a ball, two boxes)
            and inf for a pair with a cylinder (its depth is the best found, an upper
            bound, so ``dist`` is never optimistic).
    """

    dist: np.ndarray
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    intersecting: np.ndarray
    gap: np.ndarray

    def __len__(self) -> int:
        return int(self.dist.shape[0])


@dataclass(frozen=True)
class DistanceResult:
    """Distance between two primitives (see :class:`PairDistances` for the fields)."""

    distance: float
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    iterations: int
    converged: bool
    intersecting: bool
    gap: float


def distance_pairs(a: PrimitiveArrays, b: PrimitiveArrays, warm_a: Any = None,
                   warm_b: Any = None, tol: float = DEFAULT_TOL,
                   max_iter: int = DEFAULT_MAX_ITER) -> PairDistances:
    """Minimum distances of k pairs of primitives: row i of ``a`` against row i of ``b``.

    Args:
        a, b: k primitives each (:class:`PrimitiveArrays`); build pair batches from two
            packed sets and index arrays with ``set_a.take(ia)``, ``set_b.take(ib)``.
        warm_a: optional (k, 3) start points, typically ``point_a`` of the previous call
            (the last witness on a). Default: the centre of a.
        warm_b: optional (k, 3), used only when ``warm_a`` is None: the iteration then
            starts from this point (typically the previous ``point_b``).
        tol: certified accuracy, m (see ``options``): a pair stops when the gap between its
            upper bound (the distance of its closest feasible pair) and its dual lower
            bound is <= tol, so ``|dist - exact| <= tol`` for converged pairs. Pairs closer
            than tol count as intersecting. In [``options.TOL_FLOOR``, ``options.TOL_CEIL``]
            (1e-12 to 1e-3 m).
        max_iter: maximum number of iterations (1 to ``options.MAX_ITER_CEIL``); pairs not
            certified by then have ``converged = False`` and their best (upper-bound)
            answer.

    Returns:
        :class:`PairDistances`.
    """
    a = check_arrays(a, "a")
    k = len(a)
    b = check_arrays(b, "b", k)
    tol, max_iter = check_options(tol, max_iter)
    start = None
    if warm_a is not None:
        start = check_points(warm_a, "warm_a", k)
    elif warm_b is not None:
        start = check_points(warm_b, "warm_b", k)
    if warm_a is not None and warm_b is not None:
        check_points(warm_b, "warm_b", k)
    u0 = np.zeros((k, 3))
    if start is not None:
        kernels.to_local_batch(a.rot, a.pos, start, u0)
    has_u0 = np.full(k, start is not None)
    dist, gap = np.empty(k), np.empty(k)
    point_a, point_b, normal, local_a = (np.empty((k, 3)) for _ in range(4))
    iterations = np.empty(k, dtype=np.int64)
    converged, intersecting = np.empty(k, dtype=bool), np.empty(k, dtype=bool)
    kernels.distance_batch(a.kind, a.half, a.rot, a.pos, b.kind, b.half, b.rot, b.pos, u0,
                           has_u0, tol, max_iter, dist, point_a, point_b, normal, local_a, gap,
                           iterations, converged, intersecting)
    return PairDistances(dist, point_a, point_b, normal, iterations, converged, intersecting,
                         gap)


def distance(prim_a: Any, prim_b: Any, tol: float = DEFAULT_TOL,
             max_iter: int = DEFAULT_MAX_ITER, warm_start: Any = None) -> DistanceResult:
    """Minimum distance between two primitives (any :class:`Primitive`).

    The same kernel as :func:`distance_pairs` (bit-identical answers), reading the
    primitives' poses and cached half sizes directly (no packing).

    Args:
        prim_a, prim_b: the primitives.
        tol, max_iter: see :func:`distance_pairs`.
        warm_start: optional start point on ``prim_a`` (3,), or a previous
            :class:`DistanceResult` (its ``point_a`` is used).

    Returns:
        :class:`DistanceResult`; ``normal`` points from ``point_b`` to ``point_a``.
    """
    prim_a, prim_b = accept_uaibot(prim_a, "prim_a"), accept_uaibot(prim_b, "prim_b")
    if not isinstance(prim_a, Primitive):
        raise TypeError(f"prim_a must be a Primitive ({KINDS_TEXT}), got {type(prim_a).__name__}")
    if not isinstance(prim_b, Primitive):
        raise TypeError(f"prim_b must be a Primitive ({KINDS_TEXT}), got {type(prim_b).__name__}")
    tol, max_iter = check_options(tol, max_iter)
    if isinstance(warm_start, DistanceResult):
        warm_start = warm_start.point_a
    warm = _NO_WARM
    if warm_start is not None:
        warm = check_points(warm_start, "warm_start", 1)[0]
    out = np.empty((4, 3))
    d, gap, it, conv, inter = kernels.distance_one(
        prim_a.kind, prim_a.packed_half, prim_a.htm, prim_b.kind, prim_b.packed_half,
        prim_b.htm, warm, warm_start is not None, tol, max_iter, out)
    return DistanceResult(d, out[0], out[1], out[2], it, conv, inter, gap)

