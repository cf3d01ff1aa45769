"""Compiled kernels of the collision layer: projections, support functions, AABBs, distances.

Plain loops compiled by numba (``uaibot_davinci._numba.njit``); ``NUMBA_DISABLE_JIT=1`` runs
the same source as Python. Kernels take plain arrays and write into preallocated outputs;
input checks and friendly errors live in the public modules above (``projections``,
``aabb``, ``distance``), which import this module inside their functions so that
``import uaibot_davinci`` does not load numba.

Per primitive type (codes in ``types.py``), in its local frame, with the packed ``half`` (3,)
(box (w/2, d/2, h/2), cylinder (r, r, h/2), ball (r, r, r)), four functions sit together:
its Euclidean projection, the Jacobian of that projection, its (centred) support function
``h(n) = max_{x in P} n . x`` and its exact world AABB half extents. Dispatch functions
``project_local``, ``project_local_jac``, ``support_local`` and ``aabb_extent`` select them
by type code.

The narrow phase, :func:`pair_distance`, is alternating projections (METHOD.md "Distances",
thesis section 3.2.2) with a certified stopping rule and a safeguarded Newton acceleration;
its docstring states the method. :func:`distance_batch` is a loop over pairs calling it, so
a pair's answer never depends on the other pairs of its batch.
"""

# CHECKLIST: to add a primitive type (a capsule, say), touch every one of these places:
#   1. types.py: a new type code (CAPSULE = 3), N_TYPES and TYPE_NAMES.
#   2. this file: _capsule_project, _capsule_project_jac, _capsule_support, _capsule_extent
#      (next to the other types, same signatures), and a branch for the new code in each of
#      project_local, project_local_jac, support_local and aabb_extent.
#   3. this file, _sat_candidate: the separating-axis candidates of an overlapping pair. A
#      capsule's axis is one of its frame axes (already candidates); a type whose faces are
#      not normal to its frame axes (a prism, say) needs its face normals added there.
#   4. primitives.py: the user class (constructor, its packed ``half``, moved, repr), the
#      isinstance tuples, pack() and PrimitiveArrays.to_objects(); _checks.py takes any code
#      below N_TYPES.
#   5. render/scene.py: _KIND (the name of the page's unit shape) and _shape_size (its
#      scale), and assets/viewer.js: the unit shape's three.js geometry (unitGeom, edges).
#   6. tests: tests/test_collision_projections.py (cvxopt constraints of the new set in
#      cone_constraints, rand_prim, surface_samples), tests/test_collision_distance.py
#      (_constraints of the SOCP truth, make, the boundary check of the witness test).

from __future__ import annotations

import math

import numpy as np

from .._numba import njit
from .types import BALL, BOX, CYLINDER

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
#: Smallest length of a direction used as a normal (below it the direction is noise).
_TINY = 1e-300
#: Separating-axis candidates shorter than this (parallel axes' cross product, coincident
#: centres) are skipped.
_SAT_MIN = 1e-9


# --- box: clip each local coordinate to [-half, half] -----------------------------------------

@njit
def _box_project(half, x, out):
    """Closest point of the box to local ``x`` (3,), written to ``out``."""
    for i in range(3):
        out[i] = min(max(x[i], -half[i]), half[i])


@njit
def _box_project_jac(half, x, out, J):
    """:func:`_box_project` and its Jacobian ``J[i, j] = d out_i / d x_j`` (diagonal: 1 on
    the coordinates strictly inside their slab, 0 on the clipped ones)."""
    for i in range(3):
        out[i] = min(max(x[i], -half[i]), half[i])
        for j in range(3):
            J[i, j] = 0.0
        J[i, i] = 1.0 if -half[i] < x[i] < half[i] else 0.0


@njit
def _box_support(half, n):
    """``max_{x in box} n . x = sum_i half_i |n_i|``."""
    return half[0] * abs(n[0]) + half[1] * abs(n[1]) + half[2] * abs(n[2])


@njit
def _box_extent(half, R, out):
    """World AABB half extents of the box with world rotation ``R``: along world axis i the
    support function in the local direction R^T e_i (row i of R)."""
    for i in range(3):
        out[i] = half[0] * abs(R[i, 0]) + half[1] * abs(R[i, 1]) + half[2] * abs(R[i, 2])


# --- cylinder (axis local z): scale the radial part to the radius, clip z --------------------

@njit
def _cylinder_project(half, x, out):
    """Closest point of the cylinder to local ``x``. A point on the axis has a zero radial
    part and keeps it (no 0/0)."""
    r = half[0]
    rho2 = x[0] * x[0] + x[1] * x[1]
    s = r / math.sqrt(rho2) if rho2 > r * r else 1.0
    out[0] = x[0] * s
    out[1] = x[1] * s
    out[2] = min(max(x[2], -half[2]), half[2])


@njit
def _cylinder_project_jac(half, x, out, J):
    """:func:`_cylinder_project` and its Jacobian: radially ``(r / rho)(I - x x^T / rho^2)``
    outside the radius, I inside; 1 or 0 along z."""
    r = half[0]
    rho2 = x[0] * x[0] + x[1] * x[1]
    for i in range(3):
        for j in range(3):
            J[i, j] = 0.0
    if rho2 > r * r:
        s = r / math.sqrt(rho2)
        out[0] = x[0] * s
        out[1] = x[1] * s
        for i in range(2):
            for j in range(2):
                J[i, j] = -s * x[i] * x[j] / rho2
            J[i, i] += s
    else:
        out[0] = x[0]
        out[1] = x[1]
        J[0, 0] = 1.0
        J[1, 1] = 1.0
    out[2] = min(max(x[2], -half[2]), half[2])
    J[2, 2] = 1.0 if -half[2] < x[2] < half[2] else 0.0


@njit
def _cylinder_support(half, n):
    """``r ||(n_x, n_y)|| + (h/2) |n_z|``."""
    return half[0] * math.sqrt(n[0] * n[0] + n[1] * n[1]) + half[2] * abs(n[2])


@njit
def _cylinder_extent(half, R, out):
    """World AABB half extents: ``r sqrt(R_i0^2 + R_i1^2) + (h/2) |R_i2|`` along axis i."""
    for i in range(3):
        out[i] = half[0] * math.sqrt(R[i, 0] * R[i, 0] + R[i, 1] * R[i, 1]) \
            + half[2] * abs(R[i, 2])


# --- ball: scale the centre-to-point vector to the radius ------------------------------------

@njit
def _ball_project(half, x, out):
    """Closest point of the ball to local ``x`` (the centre projects to itself)."""
    r = half[0]
    rho2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    s = r / math.sqrt(rho2) if rho2 > r * r else 1.0
    for i in range(3):
        out[i] = x[i] * s


@njit
def _ball_project_jac(half, x, out, J):
    """:func:`_ball_project` and its Jacobian ``(r / rho)(I - x x^T / rho^2)`` outside, I
    inside."""
    r = half[0]
    rho2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    if rho2 > r * r:
        s = r / math.sqrt(rho2)
        for i in range(3):
            out[i] = x[i] * s
            for j in range(3):
                J[i, j] = -s * x[i] * x[j] / rho2
            J[i, i] += s
    else:
        for i in range(3):
            out[i] = x[i]
            for j in range(3):
                J[i, j] = 0.0
            J[i, i] = 1.0


@njit
def _ball_support(half, n):
    """``r ||n||``."""
    return half[0] * math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])


@njit
def _ball_extent(half, R, out):
    """World AABB half extents: the radius along every axis."""
    for i in range(3):
        out[i] = half[0]


# --- dispatch on the type code ----------------------------------------------------------------

@njit
def project_local(kind, half, x, out):
    """Closest point of primitive (``kind``, ``half``) to the local point ``x`` (3,)."""
    if kind == BOX:
        _box_project(half, x, out)
    elif kind == CYLINDER:
        _cylinder_project(half, x, out)
    else:
        _ball_project(half, x, out)


@njit
def project_local_jac(kind, half, x, out, J):
    """:func:`project_local` and its Jacobian ``J`` (3, 3), ``J[i, j] = d out_i / d x_j``."""
    if kind == BOX:
        _box_project_jac(half, x, out, J)
    elif kind == CYLINDER:
        _cylinder_project_jac(half, x, out, J)
    else:
        _ball_project_jac(half, x, out, J)


@njit
def support_local(kind, half, n):
    """Centred support function ``max_{x in P} n . x`` for a local direction ``n`` (3,)."""
    if kind == BOX:
        return _box_support(half, n)
    if kind == CYLINDER:
        return _cylinder_support(half, n)
    return _ball_support(half, n)


@njit
def aabb_extent(kind, half, R, out):
    """Exact world AABB half extents (3,) of a primitive with world rotation ``R`` (3, 3)."""
    if kind == BOX:
        _box_extent(half, R, out)
    elif kind == CYLINDER:
        _cylinder_extent(half, R, out)
    else:
        _ball_extent(half, R, out)


# --- small vector helpers ---------------------------------------------------------------------

@njit
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit
def _norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit
def _affine(M, x, t, out):
    """``out = M x + t`` (M (3, 3))."""
    for i in range(3):
        out[i] = M[i, 0] * x[0] + M[i, 1] * x[1] + M[i, 2] * x[2] + t[i]


@njit
def _affine_t(M, x, t, out):
    """``out = M^T x + t``."""
    for i in range(3):
        out[i] = M[0, i] * x[0] + M[1, i] * x[1] + M[2, i] * x[2] + t[i]


@njit
def to_local(rot, pos, x, out):
    """Local coordinates ``R^T (x - pos)`` of the world point ``x`` in frame (rot, pos)."""
    for i in range(3):
        out[i] = (rot[0, i] * (x[0] - pos[0]) + rot[1, i] * (x[1] - pos[1])
                  + rot[2, i] * (x[2] - pos[2]))


@njit
def _to_world(rot, pos, x, out):
    """World coordinates ``R x + pos`` of the local point ``x``."""
    _affine(rot, x, pos, out)


# --- the narrow phase -------------------------------------------------------------------------

@njit
def _lower_bound(kind_a, half_a, kind_b, half_b, R, c, n, nb, margin):
    """Dual lower bound of the distance from the direction ``n`` (A-local, pointing from B
    towards A, any length): with A centred at the origin and B at ``c`` (A-local),

        min_{a in A} n.a - max_{b in B} n.b = -h_A(n) - h_B(R n) - n.c      (weak duality),

    minus ``margin`` (what rounding can add for a normal whose own error is that of a
    coordinate) and divided by |n|. A normal that is rounding noise (|n| ~ eps S) certifies
    nothing: the margin then dominates. ``nb`` (3,) is work space (R n)."""
    length = _norm(n)
    if length <= _TINY:
        return -np.inf
    for i in range(3):
        nb[i] = R[i, 0] * n[0] + R[i, 1] * n[1] + R[i, 2] * n[2]
    sep = -support_local(kind_a, half_a, n) - support_local(kind_b, half_b, nb) - _dot(n, c)
    return (sep - margin) / length


@njit
def _snap_normal(R, jac, n, basis, out):
    """``n`` (A-local) with its components along the pair's *flat* directions removed.

    A local axis along which a projection's Jacobian is the identity (column i of J equal
    to e_i: a box coordinate inside its slab, a cylinder's axis at a side point, its radial
    plane at a cap point) is a direction along which that witness can slide on a flat part
    of the surface; there the support function has a kink, and a normal with a component
    along it loses that component times the half size in the lower bound (first order in
    the normal's error: near-parallel faces certify slowly). The exact normal is orthogonal
    to every such direction of both witnesses, so ``out`` is ``n`` projected onto their
    orthogonal complement (zero when they span space: nothing to snap). ``basis`` (3, 3) is
    work space. Only a candidate direction for :func:`_lower_bound`, which is valid for any.
    """
    # (indexing, not row views: a view costs a reference count in a compiled loop)
    rank = 0
    for side in range(2):
        for ax in range(3):
            flat = True
            for i in range(3):
                if jac[side, i, ax] != (1.0 if i == ax else 0.0):
                    flat = False
            if not flat or rank == 3:
                continue
            for i in range(3):                   # the axis in A's frame (B: row ax of R)
                basis[rank, i] = R[ax, i] if side == 0 else (1.0 if i == ax else 0.0)
            for k in range(rank):                # Gram-Schmidt against the ones kept
                d = basis[rank, 0] * basis[k, 0] + basis[rank, 1] * basis[k, 1] \
                    + basis[rank, 2] * basis[k, 2]
                for i in range(3):
                    basis[rank, i] -= d * basis[k, i]
            length = math.sqrt(basis[rank, 0] ** 2 + basis[rank, 1] ** 2 + basis[rank, 2] ** 2)
            if length > _SAT_MIN:
                for i in range(3):
                    basis[rank, i] /= length
                rank += 1
    for i in range(3):
        out[i] = n[i] if rank < 3 else 0.0
    for k in range(rank if rank < 3 else 0):
        d = out[0] * basis[k, 0] + out[1] * basis[k, 1] + out[2] * basis[k, 2]
        for i in range(3):
            out[i] -= d * basis[k, i]


@njit
def _sweep(kind_a, half_a, kind_b, half_b, R, t, c, margin, st, jac, work, basis):
    """One alternating-projection sweep of a pair, in A's local frame.

    ``st`` (5, 3) holds the start ``u = st[0]`` (A-local) on input; writes ``p = R u + t``
    (B-local), ``v = P_B(p)``, ``q`` (v in A-local, on B) and ``g = P_A(q)`` (on A) to rows
    1..4, and the Jacobians of the two projections at their inputs, ``J_B(p)`` and
    ``J_A(q)``, to ``jac[0]`` and ``jac[1]``. Returns the upper bound ``|g - q|`` (the
    distance of the feasible pair (g, q)) and the largest dual lower bound of the normals
    the sweep offers: ``g - q``, ``u - q`` and ``g - q`` snapped to the witnesses' flat
    directions (:func:`_snap_normal`). ``work`` (3, 3) and ``basis`` (3, 3) are work space.
    """
    u, p, v, q, g = st[0], st[1], st[2], st[3], st[4]
    _affine(R, u, t, p)
    project_local_jac(kind_b, half_b, p, v, jac[0])
    _affine_t(R, v, c, q)
    project_local_jac(kind_a, half_a, q, g, jac[1])
    n, m = work[0], work[2]
    for i in range(3):
        n[i] = g[i] - q[i]
    ub = _norm(n)
    lb = _lower_bound(kind_a, half_a, kind_b, half_b, R, c, n, work[1], margin)
    _snap_normal(R, jac, n, basis, m)
    lb = max(lb, _lower_bound(kind_a, half_a, kind_b, half_b, R, c, m, work[1], margin))
    for i in range(3):
        n[i] = u[i] - q[i]
    lb = max(lb, _lower_bound(kind_a, half_a, kind_b, half_b, R, c, n, work[1], margin))
    return ub, lb


@njit
def _sweep_jacobian(R, jac, M, out):
    """Jacobian of the sweep map G(u) = P_A(R^T P_B(R u + t) + c) at its last start:
    ``out = J_A(q) R^T J_B(p) R`` from the projection Jacobians ``jac`` (2, 3, 3); ``M``
    (3, 3) is work space."""
    jb, ja = jac[0], jac[1]
    for i in range(3):                          # M = J_B R
        for j in range(3):
            M[i, j] = jb[i, 0] * R[0, j] + jb[i, 1] * R[1, j] + jb[i, 2] * R[2, j]
    for i in range(3):                          # out = R^T M
        for j in range(3):
            out[i, j] = R[0, i] * M[0, j] + R[1, i] * M[1, j] + R[2, i] * M[2, j]
    for i in range(3):                          # M = J_A out
        for j in range(3):
            M[i, j] = ja[i, 0] * out[0, j] + ja[i, 1] * out[1, j] + ja[i, 2] * out[2, j]
    for i in range(3):
        for j in range(3):
            out[i, j] = M[i, j]


@njit
def _solve3(A, b, out):
    """``out = A^{-1} b`` for a 3x3 ``A`` by Cramer's rule (the Newton matrix
    ``(1 + mu) I - J`` has eigenvalues >= mu > 0; a determinant below 1e-200 is clamped)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    if abs(det) < 1e-200:
        det = 1e-200
    c10 = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    c11 = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    c12 = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    c20 = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    c21 = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    c22 = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    # inverse = adjugate / det, adjugate[i, j] = cofactor[j, i]
    out[0] = (c00 * b[0] + c10 * b[1] + c20 * b[2]) / det
    out[1] = (c01 * b[0] + c11 * b[1] + c21 * b[2]) / det
    out[2] = (c02 * b[0] + c12 * b[1] + c22 * b[2]) / det


@njit
def _newton_start(kind_a, half_a, R, st, jac, mu, max_len, M, J, rhs, out):
    """Start of the Newton candidate from a state ``st`` (start u, sweep result g = G(u))
    with its projection Jacobians ``jac``: the damped step solving
    ``((1 + mu) I - J) delta = G(u) - u`` with ``J = dG/du``, cut to length ``max_len``,
    projected onto A: ``out = P_A(u + delta)``. ``M``, ``J`` (3, 3), ``rhs`` (3,) work."""
    u, g = st[0], st[4]
    _sweep_jacobian(R, jac, M, J)
    for i in range(3):
        for j in range(3):
            M[i, j] = -J[i, j]
        M[i, i] += 1.0 + mu
        rhs[i] = g[i] - u[i]
    _solve3(M, rhs, out)
    length = _norm(out)
    scale = max_len / length if length > max_len else 1.0
    for i in range(3):
        rhs[i] = u[i] + scale * out[i]
    project_local(kind_a, half_a, rhs, out)


@njit
def _settled(ub, lb, tol, by_newton):
    """The stopping rule: the pair is closer than tol (intersecting), or its certified gap
    ``ub - max(lb, 0)`` is <= tol, <= NEWTON_TOL * tol when the best pair came from a
    Newton step (a certified distance does not certify the witness direction: at distance
    d a gap g leaves the normal uncertain by about sqrt(2 g / d))."""
    if ub <= tol:
        return True
    return ub - max(lb, 0.0) <= (NEWTON_TOL * tol if by_newton else tol)


@njit
def _sat_candidate(k, R, c, out):
    """Separating-axis candidate ``k`` (0..15), A-local, not normalised: A's axes (0-2), B's
    axes (3-5: row j of R is B's axis j in A's frame), their cross products e_i x b_j
    (6-14) and the direction from B's centre to A's (15)."""
    if k < 3:
        for i in range(3):
            out[i] = 0.0
        out[k] = 1.0
    elif k < 6:
        for i in range(3):
            out[i] = R[k - 3, i]
    elif k < 15:
        i, j = (k - 6) // 3, (k - 6) % 3           # e_i x b_j, b_j = row j of R
        if i == 0:                                  # e_x x b = (0, -b_z, b_y)
            out[0], out[1], out[2] = 0.0, -R[j, 2], R[j, 1]
        elif i == 1:                                # e_y x b = (b_z, 0, -b_x)
            out[0], out[1], out[2] = R[j, 2], 0.0, -R[j, 0]
        else:                                       # e_z x b = (-b_y, b_x, 0)
            out[0], out[1], out[2] = -R[j, 1], R[j, 0], 0.0
    else:
        for i in range(3):
            out[i] = -c[i]


@njit
def _penetration_normal(kind_a, half_a, kind_b, half_b, R, c, out, work):
    """Separating-axis estimate (A-local unit vector) of the direction along which A must
    move least to stop overlapping B: among the candidates of :func:`_sat_candidate`, both
    signs, the one with the smallest depth ``h_A(n) + h_B(R n) + n . c``. Exact for two
    boxes, an estimate otherwise; always finite (A's axes never degenerate). ``work``
    (2, 3)."""
    n, nb = work[0], work[1]
    best = np.inf
    for k in range(16):
        _sat_candidate(k, R, c, n)
        length = _norm(n)
        if length <= _SAT_MIN:
            continue
        for i in range(3):
            n[i] /= length
        for i in range(3):
            nb[i] = R[i, 0] * n[0] + R[i, 1] * n[1] + R[i, 2] * n[2]
        # the primitives are centrally symmetric: h(-n) = h(n)
        supp = support_local(kind_a, half_a, n) + support_local(kind_b, half_b, nb)
        proj = _dot(n, c)
        for side in range(2):
            sign = 1.0 - 2.0 * side
            depth = supp + sign * proj
            if depth < best:
                best = depth
                for i in range(3):
                    out[i] = sign * n[i]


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

    Args:
        kind_a, kind_b: type codes (int). half_a, half_b: (3,) packed half sizes.
        rot_a, rot_b: (3, 3) world rotations. pos_a, pos_b: (3,) world centres.
        u0: (3,) start point in A's local frame, used when ``has_u0`` (else A's centre).
        tol: certified accuracy, m (> 0). max_iter: iterations allowed (>= 1).
        point_a, point_b, normal, local_a: (3,) outputs: world witness points, the unit
            normal from point_b to point_a (for intersecting pairs the separating-axis
            penetration-direction estimate, :func:`_penetration_normal`), and point_a in
            A's local frame (the next call's warm start).

    Returns:
        ``(dist, gap, iterations, converged, intersecting)``: the distance (>= 0, 0 for an
        intersecting pair), a certified bound on its error, the iterations used, whether
        the gap reached tol, whether the pair is closer than tol.
    """
    # work space: two allocations, named views
    vec = np.empty((24, 3))
    mat = np.empty((10, 3, 3))
    t, c, rhs, step = vec[0], vec[1], vec[2], vec[3]
    work = vec[4:7]
    states = vec[7:22].reshape((3, 5, 3))       # three sweep states: current, plain, Newton
    keep = vec[22:24]                            # the closest pair so far: (g, q)
    R, M, J, basis = mat[0], mat[1], mat[2], mat[3]
    jacs = mat[4:10].reshape((3, 2, 3, 3))      # their projection Jacobians J_B(p), J_A(q)

    # relative pose: x_B = R x_A + t; B's centre in A's frame c = -R^T t
    for i in range(3):
        for j in range(3):
            R[i, j] = rot_b[0, i] * rot_a[0, j] + rot_b[1, i] * rot_a[1, j] \
                + rot_b[2, i] * rot_a[2, j]
        t[i] = rot_b[0, i] * (pos_a[0] - pos_b[0]) + rot_b[1, i] * (pos_a[1] - pos_b[1]) \
            + rot_b[2, i] * (pos_a[2] - pos_b[2])
        c[i] = rot_a[0, i] * (pos_b[0] - pos_a[0]) + rot_a[1, i] * (pos_b[1] - pos_a[1]) \
            + rot_a[2, i] * (pos_b[2] - pos_a[2])
    # coordinates of this pair are at most about S in A's frame, so a normal built from two
    # of them carries an error of a few eps S, which moves -h_A(n) - h_B(R n) - n.c by a
    # few eps S^2: the rounding margin of the lower bounds
    diag = 2.0 * math.sqrt(_dot(half_a, half_a) + _dot(half_b, half_b))
    size = _norm(c) + diag
    margin = ROUNDING * size * size
    max_len = diag                               # longest Newton step

    cur, plain, newt = 0, 1, 2
    st = states[cur]
    for i in range(3):
        st[0, i] = u0[i] if has_u0 else 0.0
    ub, lb = _sweep(kind_a, half_a, kind_b, half_b, R, t, c, margin, st, jacs[cur], work, basis)
    best_ub = ub
    by_newton = False                            # did the closest pair come from Newton?
    iterations = 1
    mu = MU_START
    for i in range(3):
        keep[0, i] = st[4, i]
        keep[1, i] = st[3, i]
    while iterations < max_iter and not _settled(best_ub, lb, tol, by_newton):
        iterations += 1
        # plain step: sweep from the current g
        sp = states[plain]
        for i in range(3):
            sp[0, i] = states[cur, 4, i]
        ub_p, lb_p = _sweep(kind_a, half_a, kind_b, half_b, R, t, c, margin, sp,
                            jacs[plain], work, basis)
        lb = max(lb, lb_p)
        if ub_p <= best_ub:
            best_ub = ub_p
            by_newton = False
            for i in range(3):
                keep[0, i] = sp[4, i]
                keep[1, i] = sp[3, i]
        if _settled(best_ub, lb, tol, by_newton) or ub_p - max(lb, 0.0) <= tol:
            break
        # creeping: the safeguarded Newton candidate from the current state
        sn = states[newt]
        _newton_start(kind_a, half_a, R, states[cur], jacs[cur], mu, max_len, M, J, rhs,
                      step)
        for i in range(3):
            sn[0, i] = step[i]
        ub_n, lb_n = _sweep(kind_a, half_a, kind_b, half_b, R, t, c, margin, sn,
                            jacs[newt], work, basis)
        lb = max(lb, lb_n)
        if ub_n < ub_p:                          # closer: keep it, trust the model more
            cur, newt = newt, cur
            mu = max(MU_DOWN * mu, MU_MIN)
            if ub_n < best_ub:
                best_ub = ub_n
                by_newton = True
                for i in range(3):
                    keep[0, i] = sn[4, i]
                    keep[1, i] = sn[3, i]
        else:                                    # the plain step wins: damp the Newton step
            cur, plain = plain, cur
            mu = min(MU_UP * mu, MU_MAX)
    best_g, best_q = keep[0], keep[1]

    # results
    lb0 = max(lb, 0.0)
    intersecting = best_ub <= tol
    converged = best_ub - lb0 <= tol
    _to_world(rot_a, pos_a, best_g, point_a)
    _to_world(rot_a, pos_a, best_q, point_b)
    for i in range(3):
        local_a[i] = best_g[i]
    if intersecting:
        dist = 0.0
        gap = best_ub                            # |0 - exact| <= ub
        _penetration_normal(kind_a, half_a, kind_b, half_b, R, c, step, work)
    else:
        dist = best_ub
        gap = best_ub - lb0
        for i in range(3):
            step[i] = (best_g[i] - best_q[i]) / best_ub
    for i in range(3):
        normal[i] = rot_a[i, 0] * step[0] + rot_a[i, 1] * step[1] + rot_a[i, 2] * step[2]
    return dist, gap, iterations, converged, intersecting


# --- batch drivers (plain loops over rows) ----------------------------------------------------

@njit
def distance_batch(kind_a, half_a, rot_a, pos_a, kind_b, half_b, rot_b, pos_b, u0, has_u0,
                   tol, max_iter, dist, point_a, point_b, normal, local_a, gap, iterations,
                   converged, intersecting):
    """:func:`pair_distance` of k pairs, row i of the a-arrays against row i of the
    b-arrays (kind (k,), half (k, 3), rot (k, 3, 3), pos (k, 3); u0 (k, 3) A-local starts
    used where has_u0 (k,) is True); results written to the preallocated outputs dist,
    gap (k,), point_a, point_b, normal, local_a (k, 3), iterations (k,) int64, converged,
    intersecting (k,) bool. Each pair stops when it is certified, whatever the others do."""
    for i in range(kind_a.shape[0]):
        d, g, it, conv, inter = pair_distance(
            kind_a[i], half_a[i], rot_a[i], pos_a[i], kind_b[i], half_b[i], rot_b[i],
            pos_b[i], u0[i], has_u0[i], tol, max_iter, point_a[i], point_b[i], normal[i],
            local_a[i])
        dist[i] = d
        gap[i] = g
        iterations[i] = it
        converged[i] = conv
        intersecting[i] = inter


@njit
def to_local_batch(rot, pos, points, out):
    """Row-wise local coordinates ``R_i^T (points_i - pos_i)`` (all (k, 3) / (k, 3, 3))."""
    for i in range(points.shape[0]):
        to_local(rot[i], pos[i], points[i], out[i])


@njit
def distance_one(kind_a, half_a, htm_a, kind_b, half_b, htm_b, warm, has_warm, tol,
                 max_iter, out):
    """:func:`pair_distance` of one pair given by 4x4 poses ``htm_a``, ``htm_b`` (the user
    objects' own arrays) and an optional world warm start ``warm`` (3,) on A. The inputs
    are copied into the same contiguous layout :func:`distance_batch` reads, so the answer
    is bit-identical to that of the same pair in a batch. ``out`` (4, 3) receives point_a,
    point_b, normal and local_a."""
    rot = np.empty((2, 3, 3))
    vec = np.empty((6, 3))
    for i in range(3):
        for j in range(3):
            rot[0, i, j] = htm_a[i, j]
            rot[1, i, j] = htm_b[i, j]
        vec[0, i] = htm_a[i, 3]
        vec[1, i] = htm_b[i, 3]
        vec[2, i] = half_a[i]
        vec[3, i] = half_b[i]
        vec[5, i] = warm[i]
    to_local(rot[0], vec[0], vec[5], vec[4])
    return pair_distance(kind_a, vec[2], rot[0], vec[0], kind_b, vec[3], rot[1], vec[1],
                         vec[4], has_warm, tol, max_iter, out[0], out[1], out[2], out[3])


@njit
def project_batch(kind, half, rot, pos, points, out):
    """Closest point of primitive i to the world point ``points[i]``, written to ``out[i]``
    (kind (k,), half (k, 3), rot (k, 3, 3), pos (k, 3), points and out (k, 3))."""
    x = np.empty((2, 3))
    for r in range(kind.shape[0]):
        to_local(rot[r], pos[r], points[r], x[0])
        project_local(kind[r], half[r], x[0], x[1])
        _to_world(rot[r], pos[r], x[1], out[r])


@njit
def aabb_batch(kind, half, rot, pos, lo, hi):
    """Exact world AABBs ``[lo[i], hi[i]]`` (k, 3) of k primitives."""
    ext = np.empty(3)
    for r in range(kind.shape[0]):
        aabb_extent(kind[r], half[r], rot[r], ext)
        for i in range(3):
            lo[r, i] = pos[r, i] - ext[i]
            hi[r, i] = pos[r, i] + ext[i]


@njit
def rotation_error(rot):
    """Largest deviation of k rotations (k, 3, 3) from orthonormal with determinant +1:
    ``max(|R^T R - I|_max, |det R - 1|)`` over the rows; 0 for k = 0."""
    worst = 0.0
    for r in range(rot.shape[0]):
        R = rot[r]
        for i in range(3):
            for j in range(3):
                e = R[0, i] * R[0, j] + R[1, i] * R[1, j] + R[2, i] * R[2, j]
                if i == j:
                    e -= 1.0
                worst = max(worst, abs(e))
        det = (R[0, 0] * (R[1, 1] * R[2, 2] - R[1, 2] * R[2, 1])
               - R[0, 1] * (R[1, 0] * R[2, 2] - R[1, 2] * R[2, 0])
               + R[0, 2] * (R[1, 0] * R[2, 1] - R[1, 1] * R[2, 0]))
        worst = max(worst, abs(det - 1.0))
        if not worst == worst:                    # NaN: report it as inf
            return np.inf
    return worst
