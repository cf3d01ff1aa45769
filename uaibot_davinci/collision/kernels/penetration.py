"""Penetration depth of an overlapping pair: the smallest translation that separates it.

:func:`penetration` is called by the narrow phase (``narrow.py``) for a pair whose
alternating projections met: closed forms with a ball and for two polytopes (the separating
axes), otherwise a search over directions on the sphere (the separating axes, the kink
circles of the support functions, Newton's method on the smooth parts). Every direction's
translation does separate the pair, so the depth found is never optimistic.
"""

from __future__ import annotations

import math

import numpy as np

from ..._numba import njit, objmode
from ..types import BALL
from .algebra import (SAT_MIN, TINY, add, dot, mat_row, matmul, mul, mul_t, norm, row3, sub,
                      tangent_basis, transpose, unit)
from .shapes import (has_kink, is_polytope, signed_distance, support, support_jac,
                     support_point)

#: The penetration search of a pair with a cylinder (see penetration). Its local search on
#: the sphere (_descend) takes steps of at most PENETRATION_STEP radians and stops when a
#: step falls below PENETRATION_STEP_MIN, or after PENETRATION_MAX_ITER steps.
PENETRATION_STEP = 0.25
PENETRATION_STEP_MIN = 1e-10
PENETRATION_MAX_ITER = 16
#: Directions spread evenly on the sphere (a Fibonacci lattice) where the penetration search
#: also starts, and how many of the best starts (among them and the separating axes) the
#: local search follows.
_K = np.arange(96) + 0.5
_Z = 1.0 - 2.0 * _K / 96
PENETRATION_SEEDS = np.column_stack((np.sqrt(1.0 - _Z * _Z) * np.cos(np.pi * (1 + 5 ** 0.5) * _K),
                                     np.sqrt(1.0 - _Z * _Z) * np.sin(np.pi * (1 + 5 ** 0.5) * _K),
                                     _Z))
PENETRATION_STARTS = 2
#: Along each kink circle (_kink_circle): evenly spaced samples, how many of the best are
#: refined by a golden-section search, and the arc (radians) at which that search stops.
CIRCLE_SAMPLES = 24
CIRCLE_STARTS = 2
CIRCLE_ANGLE_TOL = 1e-9


@njit(internal=True)
def _sat_candidate(k, R, c):
    """Separating-axis candidate ``k`` (0..15), A-local, not normalised: A's axes (0-2), B's
    axes (3-5: row j of R is B's axis j in A's frame), their cross products e_i x b_j
    (6-14) and the direction from B's centre to A's (15)."""
    if k < 3:
        return unit(k)
    if k < 6:
        return mat_row(R, k - 3)
    if k < 15:
        i, j = (k - 6) // 3, (k - 6) % 3           # e_i x b_j, b_j = row j of R
        b = mat_row(R, j)
        if i == 0:                                  # e_x x b = (0, -b_z, b_y)
            return 0.0, -b[2], b[1]
        if i == 1:                                  # e_y x b = (b_z, 0, -b_x)
            return b[2], 0.0, -b[0]
        return -b[1], b[0], 0.0                     # e_z x b = (-b_y, b_x, 0)
    return -c[0], -c[1], -c[2]


@njit(internal=True)
def _separation(kind_a, half_a, kind_b, half_b, R, c, n):
    """How far A (at the origin) must move along the unit direction ``n`` (A-local) to
    stop overlapping B (centre ``c``, axes R): ``t(n) = h_A(n) + h_B(R n) + n . c``. Every
    direction gives an upper bound of the penetration depth (the least such move)."""
    return support(kind_a, half_a, n) + support(kind_b, half_b, mul(R, n)) + dot(n, c)


@njit(internal=True)
def _on_arc(p, q, a):
    """``cos(a) p + sin(a) q``: the point at angle ``a`` of the great circle through the
    orthonormal p, q."""
    ca, sa = math.cos(a), math.sin(a)
    return ca * p[0] + sa * q[0], ca * p[1] + sa * q[1], ca * p[2] + sa * q[2]


@njit(internal=True)
def _arc_min(kind_a, half_a, kind_b, half_b, R, c, p, q, lo, hi):
    """Golden-section search for the smallest :func:`_separation` on the arc
    ``_on_arc(p, q, a)``, a in [lo, hi], down to CIRCLE_ANGLE_TOL radians. Returns (t, n)
    at the best direction it evaluated (a separating translation, whatever the arc's
    shape)."""
    g = 0.6180339887498949                        # (sqrt(5) - 1) / 2
    a1, a2 = hi - g * (hi - lo), lo + g * (hi - lo)
    n1, n2 = _on_arc(p, q, a1), _on_arc(p, q, a2)
    t1 = _separation(kind_a, half_a, kind_b, half_b, R, c, n1)
    t2 = _separation(kind_a, half_a, kind_b, half_b, R, c, n2)
    while hi - lo > CIRCLE_ANGLE_TOL:
        if t1 < t2:                               # the minimum is in [lo, a2]
            hi, a2, n2, t2 = a2, a1, n1, t1
            a1 = hi - g * (hi - lo)
            n1 = _on_arc(p, q, a1)
            t1 = _separation(kind_a, half_a, kind_b, half_b, R, c, n1)
        else:                                     # in [a1, hi]
            lo, a1, n1, t1 = a1, a2, n2, t2
            a2 = lo + g * (hi - lo)
            n2 = _on_arc(p, q, a2)
            t2 = _separation(kind_a, half_a, kind_b, half_b, R, c, n2)
    if t1 < t2:
        return t1, n1
    return t2, n2


@njit(internal=True)
def _smallest(ts, k):
    """Indices (k,) of the k smallest entries of ``ts`` (k <= its length), ascending, ties
    in index order, NaNs never: a partial insertion sort (the searches need only their best
    few starts, and numba's full sort costs compile time)."""
    order = np.empty(k, dtype=np.int64)
    n = 0
    for i in range(ts.shape[0]):
        v = ts[i]
        if v != v or n == k and not v < ts[order[k - 1]]:
            continue
        j = min(n, k - 1)
        while j > 0 and v < ts[order[j - 1]]:
            order[j] = order[j - 1]
            j -= 1
        order[j] = i
        n = min(n + 1, k)
    for j in range(n, k):                         # fewer entries than k (NaNs): repeat
        order[j] = order[n - 1] if n > 0 else 0
    return order


@njit(internal=True)
def _kink_circle(kind_a, half_a, kind_b, half_b, R, c, axis):
    """Smallest :func:`_separation` on the great circle of the directions orthogonal to the
    unit ``axis`` (A-local): a box's support function has a kink where n is orthogonal to
    one of its axes, a cylinder's where n is orthogonal to its axis, and the way out of a
    pair often lies on such a circle (a face of the Minkowski difference that is flat in
    one direction: a box edge against a cylinder's side, say). CIRCLE_SAMPLES evenly spaced
    directions, then a golden-section search (:func:`_arc_min`) between the neighbours of
    each of the best CIRCLE_STARTS. Returns (t, n)."""
    p, q = tangent_basis(axis)
    step = 2.0 * math.pi / CIRCLE_SAMPLES
    ts = np.empty(CIRCLE_SAMPLES)
    for k in range(CIRCLE_SAMPLES):
        ts[k] = _separation(kind_a, half_a, kind_b, half_b, R, c, _on_arc(p, q, k * step))
    order = _smallest(ts, CIRCLE_STARTS)
    best, n_best = np.inf, axis
    for s in range(CIRCLE_STARTS):
        a = order[s] * step
        t, n = _arc_min(kind_a, half_a, kind_b, half_b, R, c, p, q, a - step, a + step)
        if t < best:
            best, n_best = t, n
    return best, n_best


@njit(internal=True)
def _descend(kind_a, half_a, kind_b, half_b, R, c, n, t):
    """Local search for a smaller :func:`_separation` t from the unit direction n (t = t(n)):
    Newton's method on the sphere, for the smooth parts of t (two cylinders' rims, say).

    In the tangent basis (u, v) of n, the gradient of t is the tangent part of
    ``x = s_A(n) + R^T s_B(R n) + c`` (support points s), and its Hessian the tangent block of
    ``D_A(n) + R^T D_B(R n) R - t I`` (D: the support points' Jacobians, :func:`support_jac`;
    ``- t I``: the sphere's curvature). Where that Hessian is not positive definite (a
    direction in which t is flat or concave: its minimum there lies on a kink, which
    :func:`_kink_circle` searches) the step goes down the gradient instead, starting at twice
    the length of the last step taken. A step is at most PENETRATION_STEP radians and is
    halved until t decreases; the search stops when it falls
    below PENETRATION_STEP_MIN (converged, or nothing better nearby) or after
    PENETRATION_MAX_ITER steps. Returns (t, n, steps)."""
    it = 0
    step = PENETRATION_STEP                      # the next gradient step's length
    while it < PENETRATION_MAX_ITER:
        it += 1
        m = mul(R, n)
        sa, sb = support_point(kind_a, half_a, n), mul_t(R, support_point(kind_b, half_b, m))
        x = (sa[0] + sb[0] + c[0], sa[1] + sb[1] + c[1], sa[2] + sb[2] + c[2])
        ja = support_jac(kind_a, half_a, n)
        jb = matmul(transpose(R), matmul(support_jac(kind_b, half_b, m), R))
        D = (ja[0] + jb[0], ja[1] + jb[1], ja[2] + jb[2], ja[3] + jb[3], ja[4] + jb[4],
             ja[5] + jb[5], ja[6] + jb[6], ja[7] + jb[7], ja[8] + jb[8])
        u, v = tangent_basis(n)
        gu, gv = dot(u, x), dot(v, x)
        du, dv = mul(D, u), mul(D, v)
        huu, huv, hvv = dot(u, du) - t, dot(u, dv), dot(v, dv) - t
        det = huu * hvv - huv * huv
        if huu > 0.0 and det > 0.0:               # Newton: w = -H^-1 g
            wu, wv = -(hvv * gu - huv * gv) / det, -(huu * gv - huv * gu) / det
        else:                                     # down the gradient
            gl = math.sqrt(gu * gu + gv * gv)
            if gl <= TINY:
                break
            wu, wv = -step * gu / gl, -step * gv / gl
        wl = math.sqrt(wu * wu + wv * wv)
        if wl > PENETRATION_STEP:
            wu, wv, wl = wu * PENETRATION_STEP / wl, wv * PENETRATION_STEP / wl, PENETRATION_STEP
        moved = False
        while wl > PENETRATION_STEP_MIN:
            trial = (n[0] + wu * u[0] + wv * v[0], n[1] + wu * u[1] + wv * v[1],
                     n[2] + wu * u[2] + wv * v[2])
            tl = norm(trial)
            trial = (trial[0] / tl, trial[1] / tl, trial[2] / tl)
            tt = _separation(kind_a, half_a, kind_b, half_b, R, c, trial)
            if tt < t:
                t, n, moved = tt, trial, True
                step = min(2.0 * wl, PENETRATION_STEP)
                break
            wu, wv, wl = 0.5 * wu, 0.5 * wv, 0.5 * wl
        if not moved:
            break
    return t, n, it


@njit
def penetration(kind_a, half_a, kind_b, half_b, R, c, common):
    """Penetration depth of an overlapping pair and the direction A leaves along: the
    smallest translation ``t(n)`` (:func:`_separation`) over unit directions n.

    - With a ball, in closed form: A ball of radius r and centre o clears a convex set C
      exactly when the distance of o to C reaches r, so the depth is ``r - sd_C(o)`` with
      sd_C the signed distance (negative inside, :func:`signed_distance`, exact for every
      type), along C's outward normal at o's nearest boundary point. Exact.
    - Two boxes: the separating-axis candidates (:func:`_sat_candidate`, both signs): the
      faces of their Minkowski difference are normal to those, so their minimum is exact.
    - With a cylinder: t is smooth but for kinks on the great circles orthogonal to a box
      axis or a cylinder axis, so its minimum lies at a point where two kink circles cross
      (the separating axes again: face normals, cross products, the cylinders' axes), on a
      kink circle (:func:`_kink_circle`: a 1-D search on each) or where t is smooth
      (:func:`_descend`, Newton's method, from the best PENETRATION_STARTS of the axes and
      PENETRATION_SEEDS directions, and from the two primitives' outward normals at the
      common point the projections found, ``common`` (A-local): in a shallow overlap they
      are close to the way out). The smallest t found is the depth.

    Every direction gives a translation that does separate the pair, so the result is an
    upper bound of the depth whatever the search finds (never an optimistic distance);
    ``docs/method.md`` gives its measured accuracy. Returns ``(depth, n, exact)``, n an
    A-local unit vector (pointing from B towards A), ``exact`` True for the closed forms
    (a ball, two boxes)."""
    if kind_a == BALL:
        # A's centre in B's frame is -R c; A leaves along B's outward normal there
        mc = mul(R, c)
        sd, out = signed_distance(kind_b, half_b, (-mc[0], -mc[1], -mc[2]))
        return half_a[0] - sd, mul_t(R, out), True
    if kind_b == BALL:
        # B's centre is c; A leaves opposite to its own outward normal there
        sd, out = signed_distance(kind_a, half_a, c)
        return half_b[0] - sd, (-out[0], -out[1], -out[2]), True
    boxes = is_polytope(kind_a) and is_polytope(kind_b)
    n_seed = PENETRATION_SEEDS.shape[0]
    m = 32 + (0 if boxes else n_seed)
    ts = np.full(m, np.inf)
    ns = np.zeros((m, 3))
    for k in range(16):
        n = _sat_candidate(k, R, c)
        length = norm(n)
        if length <= SAT_MIN:
            continue
        n = (n[0] / length, n[1] / length, n[2] / length)
        for side in range(2):
            sign = 1.0 - 2.0 * side
            j = 2 * k + side
            ns[j, 0], ns[j, 1], ns[j, 2] = sign * n[0], sign * n[1], sign * n[2]
            ts[j] = _separation(kind_a, half_a, kind_b, half_b, R, c, row3(ns, j))
    for j in range(32, m):
        for r in range(3):         # element stores: a row store compiles numba's shape-error path
            ns[j, r] = PENETRATION_SEEDS[j - 32, r]
        ts[j] = _separation(kind_a, half_a, kind_b, half_b, R, c, row3(ns, j))
    order = _smallest(ts, max(PENETRATION_STARTS, 1))
    best, n_best = ts[order[0]], row3(ns, order[0])
    if boxes:
        return best, n_best, True
    # the kink circles (shapes.has_kink: a box's three axes, a cylinder's own; B's axes are
    # the rows of R)
    for side in range(2):
        kind = kind_a if side == 0 else kind_b
        for ax in range(3):
            if not has_kink(kind, ax):
                continue
            axis = unit(ax) if side == 0 else mat_row(R, ax)
            t, n = _kink_circle(kind_a, half_a, kind_b, half_b, R, c, axis)
            if t < best:
                best, n_best = t, n
    # the smooth parts: Newton from the best starts and from the normals at the common point
    mb = mul(R, sub(common, c))                 # the common point in B's frame
    n_out_b = mul_t(R, signed_distance(kind_b, half_b, mb)[1])
    n_out_a = signed_distance(kind_a, half_a, common)[1]
    for s in range(PENETRATION_STARTS + 2):
        if s < PENETRATION_STARTS:
            n0 = row3(ns, order[s])
        elif s == PENETRATION_STARTS:
            n0 = n_out_b
        else:
            n0 = (-n_out_a[0], -n_out_a[1], -n_out_a[2])
        t0 = _separation(kind_a, half_a, kind_b, half_b, R, c, n0)
        if not t0 < np.inf:
            continue
        t, n, _ = _descend(kind_a, half_a, kind_b, half_b, R, c, n0, t0)
        if t < best:
            best, n_best = t, n
    return best, n_best, False


@njit
def overlap_result(kind_a, half_a, kind_b, half_b, R, c, common):
    """What the narrow phase reports for a pair whose projections met at ``common``
    (A-local; B at ``c`` with axes R, as in :func:`penetration`): ``(dist, gap, n, point_a,
    point_b)``, the signed distance minus the depth (exact with a ball or for two boxes, an
    upper bound of the depth otherwise, so never an optimistic distance), its certified gap
    (0 for an exact depth, else inf), the A-local unit direction A leaves along, and A's
    deepest point along -n and B's along +n (A-local): n . (point_b - point_a) = depth."""
    depth, n, exact = penetration(kind_a, half_a, kind_b, half_b, R, c, common)
    point_a = support_point(kind_a, half_a, (-n[0], -n[1], -n[2]))
    point_b = add(c, mul_t(R, support_point(kind_b, half_b, mul(R, n))))
    return -max(depth, 0.0), 0.0 if exact else np.inf, n, point_a, point_b


@njit(internal=True)
def overlap_later(kind_a, half_a, kind_b, half_b, R, c, common):
    """:func:`overlap_result` called from Python (numba's ``objmode``): a kernel calling this
    one does not compile the depth search; it is compiled the first time a pair overlaps.
    The same numbers (the same compiled code), a Python call's cost per overlapping pair."""
    with objmode(dist="float64", gap="float64", n="UniTuple(float64, 3)",
                 point_a="UniTuple(float64, 3)", point_b="UniTuple(float64, 3)"):
        dist, gap, n, point_a, point_b = overlap_result(kind_a, half_a, kind_b, half_b, R, c,
                                                        common)
    return dist, gap, n, point_a, point_b
