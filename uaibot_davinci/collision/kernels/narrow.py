"""The narrow phase: the distance of two primitives by certified, accelerated alternating
projections.

:func:`pair_distance` is alternating projections (``docs/method.md`` "Distances", thesis
section 3.2.2) with a certified stopping rule and a safeguarded Newton acceleration; its
docstring states the method. :func:`narrow_phase` does the work on values (tuples: see
``algebra.py``; its iterations are :func:`approach`) and :func:`pair_distance_at` is its
entry for a compiled caller's loop over a pool of primitives. An overlapping pair's depth
comes from ``penetration.py``.
"""

from __future__ import annotations

import math

import numpy as np

from ..._numba import njit
from .algebra import (SAT_MIN, TINY, affine, affine_t, dot, mat9, mat9_at, mat_row,
                      matmul, minus_along, mul, mul_t, norm, row3, store3, sub, transpose, unit,
                      vec3)
from .penetration import overlap_later, overlap_result
from .shapes import project, project_jac, support

#: Rounding margin of a dual lower bound, in units of S^2 (S: size of the pair plus the
#: distance of its centres, see pair_distance): 4 eps.
ROUNDING = 4.0 * np.finfo(np.float64).eps
#: Levenberg-Marquardt damping of the Newton system ((1 + mu) I - J) delta = G(u) - u: start
#: (the first Jacobian is exact), floor and ceiling (mu = 1e3 is practically the plain step),
#: factors on acceptance and on rejection.
MU_START = 1e-6
MU_MIN = 1e-9
MU_MAX = 1e3
MU_DOWN = 0.25
MU_UP = 4.0
#: A pair whose best pair of points came from a Newton step stops only when its gap is at
#: most NEWTON_TOL * tol (a certified distance does not certify the witness direction).
NEWTON_TOL = 1e-2


# --- the narrow phase -------------------------------------------------------------------------
#
# The sweep's helpers (_lower_bound, _snap_normal, _is_flat and the dispatcher project_jac)
# are inlined into _sweep (@njit(inline="always")); the support function is called, compiled
# once (inlined, it was compiled again at every one of its call sites, many of them in the
# robots' path-check kernels; called, the step measured no slower).
# _sweep itself is not inlined (three copies in approach: compile time), and neither is
# approach, the iterations: it is compiled once, here, and called by every entry (the batch
# loops through narrow_phase, the robots' row kernels through pair_distance_at), instead of
# being compiled again inside each of them (numba's IR inlining repeats the whole
# compilation per caller: most of a cold start's time). What follows the iterations (a few
# lines: the distance, or an overlap's depth) is inlined: the row kernels reach the depth
# through Python (penetration.overlap_later) and so do not compile the depth search.

@njit(inline="always")
def _lower_bound(kind_a, half_a, kind_b, half_b, R, c, n, margin):
    """Dual lower bound of the distance from the direction ``n`` (A-local, pointing from B
    towards A, any length): with A centred at the origin and B at ``c`` (A-local),

        min_{a in A} n.a - max_{b in B} n.b = -h_A(n) - h_B(R n) - n.c      (weak duality),

    minus ``margin`` (what rounding can add for a normal whose own error is that of a
    coordinate) and divided by |n|. A normal that is rounding noise (|n| ~ eps S) certifies
    nothing: the margin then dominates."""
    length = norm(n)
    if length <= TINY:
        return -np.inf
    sep = -support(kind_a, half_a, n) - support(kind_b, half_b, mul(R, n)) - dot(n, c)
    return (sep - margin) / length


@njit(inline="always")
def _is_flat(J, ax):
    """Column ``ax`` of the projection Jacobian ``J`` is e_ax: the witness can slide along
    that local axis (see :func:`_snap_normal`)."""
    return (J[ax] == (1.0 if ax == 0 else 0.0) and J[3 + ax] == (1.0 if ax == 1 else 0.0)
            and J[6 + ax] == (1.0 if ax == 2 else 0.0))


@njit(inline="always")
def _snap_normal(R, jac_b, jac_a, n):
    """``n`` (A-local) with its components along the pair's *flat* directions removed.

    A local axis along which a projection's Jacobian is the identity (column i of J equal
    to e_i: a box coordinate inside its slab, a cylinder's axis at a side point, its radial
    plane at a cap point) is a direction along which that witness can slide on a flat part
    of the surface; there the support function has a kink, and a normal with a component
    along it loses that component times the half size in the lower bound (first order in
    the normal's error: near-parallel faces certify slowly). The exact normal is orthogonal
    to every such direction of both witnesses (``jac_b`` = J_B(p), ``jac_a`` = J_A(q)), so
    the result is ``n`` projected onto their orthogonal complement (zero when they span
    space: nothing to snap). Only a candidate direction for :func:`_lower_bound`, which is
    valid for any.
    """
    b0 = b1 = (0.0, 0.0, 0.0)                    # the orthonormal basis kept (rank of them)
    rank = 0
    for side in range(2):
        for ax in range(3):
            if rank == 3 or not _is_flat(jac_b if side == 0 else jac_a, ax):
                continue
            a = mat_row(R, ax) if side == 0 else unit(ax)   # the axis in A's frame
            if rank > 0:                         # Gram-Schmidt against the ones kept
                a = minus_along(a, b0)
            if rank > 1:
                a = minus_along(a, b1)
            length = norm(a)
            if length > SAT_MIN:
                a = (a[0] / length, a[1] / length, a[2] / length)
                if rank == 0:
                    b0 = a
                elif rank == 1:
                    b1 = a
                rank += 1                        # (a third one spans space: nothing left)
    if rank == 3:
        return 0.0, 0.0, 0.0
    if rank > 0:
        n = minus_along(n, b0)
    if rank > 1:
        n = minus_along(n, b1)
    return n


@njit(internal=True)
def _sweep(kind_a, half_a, kind_b, half_b, R, t, c, margin, u):
    """One alternating-projection sweep of a pair, in A's local frame, from ``u``
    (A-local): ``p = R u + t`` (B-local), ``v = P_B(p)``, ``q`` (v in A-local, on B) and
    ``g = P_A(q)`` (on A).

    Returns ``(ub, lb, q, g, jac_b, jac_a)``: the upper bound ``|g - q|`` (the distance of
    the feasible pair (g, q)), the largest dual lower bound of the normals the sweep offers
    (``g - q``, ``u - q`` and ``g - q`` snapped to the witnesses' flat directions,
    :func:`_snap_normal`), the pair and the Jacobians of the two projections at their
    inputs, ``J_B(p)`` and ``J_A(q)``.
    """
    p = affine(R, u, t)
    v, jac_b = project_jac(kind_b, half_b, p)
    q = affine_t(R, v, c)
    g, jac_a = project_jac(kind_a, half_a, q)
    n = sub(g, q)
    ub = norm(n)
    lb = _lower_bound(kind_a, half_a, kind_b, half_b, R, c, n, margin)
    m = _snap_normal(R, jac_b, jac_a, n)
    lb = max(lb, _lower_bound(kind_a, half_a, kind_b, half_b, R, c, m, margin))
    lb = max(lb, _lower_bound(kind_a, half_a, kind_b, half_b, R, c, sub(u, q), margin))
    return ub, lb, q, g, jac_b, jac_a


@njit(internal=True)
def _sweep_jacobian(R, jac_b, jac_a):
    """Jacobian of the sweep map G(u) = P_A(R^T P_B(R u + t) + c) at a start whose sweep
    had the projection Jacobians ``jac_b``, ``jac_a``: ``J_A(q) R^T J_B(p) R``."""
    return matmul(jac_a, matmul(transpose(R), matmul(jac_b, R)))


@njit(internal=True)
def _solve3(A, b):
    """``A^{-1} b`` for a 3x3 ``A`` by Cramer's rule (the Newton matrix ``(1 + mu) I - J``
    has eigenvalues >= mu > 0; a determinant below 1e-200 is clamped)."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = A
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    if abs(det) < 1e-200:
        det = 1e-200
    c10 = a02 * a21 - a01 * a22
    c11 = a00 * a22 - a02 * a20
    c12 = a01 * a20 - a00 * a21
    c20 = a01 * a12 - a02 * a11
    c21 = a02 * a10 - a00 * a12
    c22 = a00 * a11 - a01 * a10
    # inverse = adjugate / det, adjugate[i, j] = cofactor[j, i]
    return ((c00 * b[0] + c10 * b[1] + c20 * b[2]) / det,
            (c01 * b[0] + c11 * b[1] + c21 * b[2]) / det,
            (c02 * b[0] + c12 * b[1] + c22 * b[2]) / det)


@njit(internal=True)
def _newton_start(kind_a, half_a, R, u, g, jac_b, jac_a, mu, max_len):
    """Start of the Newton candidate from a state (start u, sweep result g = G(u), its
    projection Jacobians ``jac_b``, ``jac_a``): the damped step solving
    ``((1 + mu) I - J) delta = G(u) - u`` with ``J = dG/du``, cut to length ``max_len``,
    projected onto A: ``P_A(u + delta)``."""
    J = _sweep_jacobian(R, jac_b, jac_a)
    d = 1.0 + mu
    M = (d - J[0], -J[1], -J[2], -J[3], d - J[4], -J[5], -J[6], -J[7], d - J[8])
    delta = _solve3(M, sub(g, u))
    length = norm(delta)
    scale = max_len / length if length > max_len else 1.0
    return project(kind_a, half_a, (u[0] + scale * delta[0], u[1] + scale * delta[1],
                                     u[2] + scale * delta[2]))


@njit(internal=True)
def _settled(ub, lb, tol, by_newton):
    """The stopping rule: the pair is closer than tol (intersecting), or its certified gap
    ``ub - max(lb, 0)`` is <= tol, <= NEWTON_TOL * tol when the best pair came from a
    Newton step (a certified distance does not certify the witness direction: at distance
    d a gap g leaves the normal uncertain by about sqrt(2 g / d))."""
    if ub <= tol:
        return True
    return ub - max(lb, 0.0) <= (NEWTON_TOL * tol if by_newton else tol)


@njit(inline="always")
def narrow_phase(kind_a, half_a, rot_a, pos_a, kind_b, half_b, rot_b, pos_b, u0, tol, max_iter):
    """:func:`pair_distance` on values: half sizes, centres and the start ``u0`` 3-tuples,
    rotations 9-tuples. Returns ``(dist, gap, iterations, converged, intersecting,
    point_a, point_b, normal, local_a)``: :func:`approach`, then the pair's distance and
    witnesses (:func:`clear_result`) or, for a pair closer than tol, its penetration depth
    (signed: minus the depth, exact with a ball or for two boxes, an upper bound of it
    otherwise, so never an optimistic distance; the witness points are A's deepest point
    along -n and B's along +n: ``penetration.overlap_result``). ``local_a`` is the point
    the projections reached on A (the next call's warm start)."""
    R, c, ub, lb0, g, q, it = approach(kind_a, half_a, rot_a, pos_a, kind_b, half_b, rot_b,
                                       pos_b, u0, tol, max_iter)
    if ub <= tol:
        dist, gap, n, pa, pb = overlap_result(kind_a, half_a, kind_b, half_b, R, c, g)
    else:
        dist, gap, n, pa, pb = clear_result(ub, lb0, g, q)
    return (dist, gap, it, ub - lb0 <= tol, ub <= tol, affine(rot_a, pa, pos_a),
            affine(rot_a, pb, pos_a), mul(rot_a, n), g)


@njit(internal=True)
def clear_result(ub, lb0, g, q):
    """``(dist, gap, n, point_a, point_b)`` (A-local) of a pair the projections left apart:
    its best pair (g, q) at distance ``ub``, certified to ``ub - lb0``, the unit normal
    from q to g."""
    return ub, ub - lb0, ((g[0] - q[0]) / ub, (g[1] - q[1]) / ub, (g[2] - q[2]) / ub), g, q


@njit(internal=True)
def approach(kind_a, half_a, rot_a, pos_a, kind_b, half_b, rot_b, pos_b, u0, tol, max_iter):
    """The iterations of :func:`pair_distance` (its docstring states the method), on
    values. Returns ``(R, c, best_ub, lb0, best_g, best_q, iterations)``: B's rotation
    relative to A and its centre in A's frame, the closest pair's distance, the largest
    lower bound (clipped at 0), the closest pair (g on A, q on B, A-local) and the
    iterations used. Compiled once: the narrow phase's entries (:func:`narrow_phase`,
    :func:`pair_distance_at`) call it."""
    # relative pose: x_B = R x_A + t; B's centre in A's frame c = -R^T t
    R = matmul(transpose(rot_b), rot_a)
    t = mul_t(rot_b, sub(pos_a, pos_b))
    c = mul_t(rot_a, sub(pos_b, pos_a))
    # coordinates of this pair are at most about S in A's frame, so a normal built from two
    # of them carries an error of a few eps S, which moves -h_A(n) - h_B(R n) - n.c by a
    # few eps S^2: the rounding margin of the lower bounds
    diag = 2.0 * math.sqrt(dot(half_a, half_a) + dot(half_b, half_b))
    size = norm(c) + diag
    margin = ROUNDING * size * size
    max_len = diag                               # longest Newton step

    # the current state: start u, its sweep's pair (q, g) and projection Jacobians
    u = u0
    ub, lb, q, g, jac_b, jac_a = _sweep(kind_a, half_a, kind_b, half_b, R, t, c, margin, u)
    best_ub = ub
    best_g, best_q = g, q                        # the closest pair so far
    by_newton = False                            # did the closest pair come from Newton?
    iterations = 1
    mu = MU_START
    while iterations < max_iter and not _settled(best_ub, lb, tol, by_newton):
        iterations += 1
        # plain step: sweep from the current g
        u_p = g
        ub_p, lb_p, q_p, g_p, jb_p, ja_p = _sweep(kind_a, half_a, kind_b, half_b, R, t, c,
                                                  margin, u_p)
        lb = max(lb, lb_p)
        if ub_p <= best_ub:
            best_ub = ub_p
            by_newton = False
            best_g, best_q = g_p, q_p
        if _settled(best_ub, lb, tol, by_newton) or ub_p - max(lb, 0.0) <= tol:
            break
        # creeping: the safeguarded Newton candidate from the current state
        u_n = _newton_start(kind_a, half_a, R, u, g, jac_b, jac_a, mu, max_len)
        ub_n, lb_n, q_n, g_n, jb_n, ja_n = _sweep(kind_a, half_a, kind_b, half_b, R, t, c,
                                                  margin, u_n)
        lb = max(lb, lb_n)
        if ub_n < ub_p:                          # closer: keep it, trust the model more
            u, g, jac_b, jac_a = u_n, g_n, jb_n, ja_n
            mu = max(MU_DOWN * mu, MU_MIN)
            if ub_n < best_ub:
                best_ub = ub_n
                by_newton = True
                best_g, best_q = g_n, q_n
        else:                                    # the plain step wins: damp the Newton step
            u, g, jac_b, jac_a = u_p, g_p, jb_p, ja_p
            mu = min(MU_UP * mu, MU_MAX)

    return R, c, best_ub, max(lb, 0.0), best_g, best_q, iterations


@njit
def pair_distance(kind_a, half_a, rot_a, pos_a, kind_b, half_b, rot_b, pos_b, u0, has_u0,
                  tol, max_iter, point_a, point_b, normal, local_a):
    """Minimum distance between two primitives by certified, accelerated alternating
    projections.

    Method (METHOD.md "Distances"): in A's local frame (B's relative pose computed once),
    from a point u project onto B, back onto A: ``q = P_B(u)``, ``g = P_A(q)`` (one sweep,
    ``g = G(u)``). Every pair (g, q) is feasible, so ``|g - q|`` is an upper bound of the
    distance; the support functions along the sweep's normals give dual lower bounds
    (:func:`_lower_bound`, with the rounding margin ``4 eps S^2``, S = |c_B| plus twice the
    diagonal of the pair's half sizes). The closest pair and the largest lower bound seen
    so far are kept (the upper bound never increases; a max of valid lower bounds is valid)
    and the pair stops when certified (:func:`_settled`): its distance is then within
    ``tol`` of the exact one.

    Iteration 1 is a sweep from the start. Each later iteration sweeps from the last g (the
    plain step); when that does not certify the pair, the points are creeping (shallow
    angles between near-parallel faces, a witness sliding along an edge) and a second
    candidate is swept: the Levenberg-Marquardt-damped Newton step on ``G(u) - u = 0`` with
    ``J = J_A(q) R^T J_B(p) R`` from the closed-form projection Jacobians, cut to twice the
    pair's diagonal and projected onto A (:func:`_newton_start`). The Newton candidate is
    kept only when its pair is closer than the plain one's; the damping shrinks when it is
    kept and grows when it is not. A pair whose best pair came from a Newton step stops
    only when its gap is <= ``NEWTON_TOL * tol`` or when a following plain sweep certifies
    it (always within ``max_iter``).

    The work is done on values by :func:`narrow_phase` (no array views, no allocations): this
    function reads its arrays once and writes its outputs once.

    Args:
        kind_a, kind_b: type codes (int). half_a, half_b: (3,) packed half sizes.
        rot_a, rot_b: (3, 3) world rotations. pos_a, pos_b: (3,) world centres.
        u0: (3,) start point in A's local frame, used when ``has_u0`` (else A's centre).
        tol: certified accuracy, m (> 0). max_iter: iterations allowed (>= 1).
        point_a, point_b, normal, local_a: (3,) outputs: world witness points, the unit
            normal from point_b to point_a (moving A along it increases the distance), and
            point_a in A's local frame (the next call's warm start). For an intersecting
            pair: the direction A leaves along (:func:`penetration`), A's deepest point
            along -normal and B's along +normal; local_a is then the common point the
            projections found (a better warm start than the deepest point).

    Returns:
        ``(dist, gap, iterations, converged, intersecting)``: the signed distance (minus
        the penetration depth for an intersecting pair: exact with a ball or for two boxes,
        else an upper bound of the depth, so the distance is never optimistic), a certified
        bound on its error (0 for an exact depth, inf for an overlap with a cylinder),
        the iterations used, whether the gap reached tol, whether the pair overlaps (is
        closer than tol).
    """
    start = vec3(u0) if has_u0 else (0.0, 0.0, 0.0)
    dist, gap, it, conv, inter, pa, pb, nrm, la = narrow_phase(
        kind_a, vec3(half_a), mat9(rot_a), vec3(pos_a), kind_b, vec3(half_b), mat9(rot_b),
        vec3(pos_b), start, tol, max_iter)
    store3(point_a, pa)
    store3(point_b, pb)
    store3(normal, nrm)
    store3(local_a, la)
    return dist, gap, it, conv, inter


@njit(inline="always")
def pair_distance_at(kind, half, rot, pos, a, b, u0, row, has_u0, tol, max_iter):
    """:func:`pair_distance` of rows ``a`` and ``b`` of one pool of primitives (kind (N,),
    half, pos (N, 3), rot (N, 3, 3)), started from ``u0[row]`` (A-local) when ``has_u0``,
    for a compiled caller's loop: no array views (each would cost reference counting) and
    inlined into the caller. Returns ``(dist, gap, iterations, converged, intersecting,
    point_a, point_b, normal, local_a)``, the last four 3-tuples (see pair_distance).

    :func:`narrow_phase` but for the depth of a pair closer than tol, which comes from
    ``penetration.overlap_later``: the same numbers, computed by a kernel called through
    Python, so that the row kernels (this function's callers) do not compile the depth
    search; their pairs overlap only when an arm is inside something, and it is compiled
    the first time that happens."""
    start = row3(u0, row) if has_u0 else (0.0, 0.0, 0.0)
    rot_a, pos_a = mat9_at(rot, a), row3(pos, a)
    R, c, ub, lb0, g, q, it = approach(kind[a], row3(half, a), rot_a, pos_a, kind[b],
                                       row3(half, b), mat9_at(rot, b), row3(pos, b), start,
                                       tol, max_iter)
    if ub <= tol:              # (the depth through Python: see the docstring)
        dist, gap, n, pa, pb = overlap_later(kind[a], row3(half, a), kind[b], row3(half, b),
                                             R, c, g)
    else:
        dist, gap, n, pa, pb = clear_result(ub, lb0, g, q)
    return (dist, gap, it, ub - lb0 <= tol, ub <= tol, affine(rot_a, pa, pos_a),
            affine(rot_a, pb, pos_a), mul(rot_a, n), g)
