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
``_project``, ``_project_jac``, ``_support`` and ``_extent`` select them by type code; the
array-based ``project_local``, ``project_local_jac``, ``support_local`` and ``aabb_extent``
wrap those for the other modules.

Inside the kernels a 3-vector is a tuple of three floats and a 3x3 matrix a tuple of nine
(row-major, ``M[3 * i + j]``): numba keeps such values in registers, while every array view
(``x[0]`` of a 2-D array, a reshape, a row passed to a helper) costs reference counting and
an ``np.empty`` an allocation. The narrow phase therefore reads its arrays once into tuples,
works on values and writes its outputs once, so one sweep is its few hundred flops.

The narrow phase, :func:`pair_distance`, is alternating projections (METHOD.md "Distances",
thesis section 3.2.2) with a certified stopping rule and a safeguarded Newton acceleration;
its docstring states the method. :func:`distance_batch` is a loop over pairs calling it, so
a pair's answer never depends on the other pairs of its batch.
"""

# CHECKLIST: to add a primitive type (a capsule, say), touch every one of these places:
#   1. types.py: a new type code (CAPSULE = 3), N_TYPES and TYPE_NAMES.
#   2. this file: _capsule_project, _capsule_project_jac, _capsule_support,
#      _capsule_support_point, _capsule_support_jac, _capsule_signed_distance,
#      _capsule_extent (next to the other types, same signatures: tuples in, tuples out),
#      and a branch for the new code in each of _project, _project_jac, _support,
#      _support_point, _support_jac, _signed_distance and _extent (the array wrappers
#      project_local, project_local_jac, support_local, aabb_extent call those).
#   3. this file, _sat_candidate and _penetration: the separating-axis candidates of an
#      overlapping pair and the kink circles of its support function (the great circles
#      orthogonal to a box's axes, to a cylinder's axis). A capsule's axis is one of its
#      frame axes (already candidates; its support function has no kink); a type whose
#      faces are not normal to its frame axes (a prism, say) needs its face normals added.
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
#: The penetration search of a pair with a cylinder (see _penetration). Its local search on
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
#: Smallest length of a direction used as a normal (below it the direction is noise).
_TINY = 1e-300
#: Separating-axis candidates shorter than this (parallel axes' cross product, coincident
#: centres) are skipped.
_SAT_MIN = 1e-9


# --- box: clip each local coordinate to [-half, half] -----------------------------------------

@njit
def _box_project(h, x):
    """Closest point of the box to local ``x`` (tuples of 3)."""
    return (min(max(x[0], -h[0]), h[0]), min(max(x[1], -h[1]), h[1]),
            min(max(x[2], -h[2]), h[2]))


@njit
def _box_project_jac(h, x):
    """:func:`_box_project` and its Jacobian ``J[3 i + j] = d out_i / d x_j`` (diagonal: 1
    on the coordinates strictly inside their slab, 0 on the clipped ones)."""
    d0 = 1.0 if -h[0] < x[0] < h[0] else 0.0
    d1 = 1.0 if -h[1] < x[1] < h[1] else 0.0
    d2 = 1.0 if -h[2] < x[2] < h[2] else 0.0
    return _box_project(h, x), (d0, 0.0, 0.0, 0.0, d1, 0.0, 0.0, 0.0, d2)


@njit
def _box_support(h, n):
    """``max_{x in box} n . x = sum_i half_i |n_i|``."""
    return h[0] * abs(n[0]) + h[1] * abs(n[1]) + h[2] * abs(n[2])


@njit
def _box_support_point(h, n):
    """A point of the box where ``n . x`` is largest: ``half_i sign(n_i)`` (the centre of
    the face or edge where n has zero components)."""
    return (h[0] * _sign(n[0]), h[1] * _sign(n[1]), h[2] * _sign(n[2]))


@njit
def _box_support_jac(h, n):
    """Jacobian of :func:`_box_support_point` in n: zero (the point is piecewise constant;
    its jumps, where some n_i = 0, are the support function's kinks)."""
    return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@njit
def _box_signed_distance(h, x):
    """Signed distance of the local point ``x`` to the box (negative inside) and the outward
    unit normal at the box's nearest boundary point. Outside: ``|x - P(x)|``; inside: minus
    the smallest margin ``half_i - |x_i|`` (the nearest face), exact."""
    p = _box_project(h, x)
    d = (x[0] - p[0], x[1] - p[1], x[2] - p[2])
    length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if length > 0.0:
        return length, (d[0] / length, d[1] / length, d[2] / length)
    i = 0
    margin = h[0] - abs(x[0])
    for k in (1, 2):
        if h[k] - abs(x[k]) < margin:
            i, margin = k, h[k] - abs(x[k])
    s = -1.0 if x[i] < 0.0 else 1.0
    return -margin, (s if i == 0 else 0.0, s if i == 1 else 0.0, s if i == 2 else 0.0)


@njit
def _box_extent(h, R):
    """World AABB half extents of the box with world rotation ``R`` (9-tuple): along world
    axis i the support function in the local direction R^T e_i (row i of R)."""
    return (h[0] * abs(R[0]) + h[1] * abs(R[1]) + h[2] * abs(R[2]),
            h[0] * abs(R[3]) + h[1] * abs(R[4]) + h[2] * abs(R[5]),
            h[0] * abs(R[6]) + h[1] * abs(R[7]) + h[2] * abs(R[8]))


# --- cylinder (axis local z): scale the radial part to the radius, clip z --------------------

@njit
def _cylinder_project(h, x):
    """Closest point of the cylinder to local ``x``. A point on the axis has a zero radial
    part and keeps it (no 0/0)."""
    r = h[0]
    rho2 = x[0] * x[0] + x[1] * x[1]
    s = r / math.sqrt(rho2) if rho2 > r * r else 1.0
    return x[0] * s, x[1] * s, min(max(x[2], -h[2]), h[2])


@njit
def _cylinder_project_jac(h, x):
    """:func:`_cylinder_project` and its Jacobian: radially ``(r / rho)(I - x x^T / rho^2)``
    outside the radius, I inside; 1 or 0 along z."""
    r = h[0]
    rho2 = x[0] * x[0] + x[1] * x[1]
    z = min(max(x[2], -h[2]), h[2])
    dz = 1.0 if -h[2] < x[2] < h[2] else 0.0
    if rho2 > r * r:
        s = r / math.sqrt(rho2)
        j01 = -s * x[0] * x[1] / rho2
        j10 = -s * x[1] * x[0] / rho2
        return ((x[0] * s, x[1] * s, z),
                (-s * x[0] * x[0] / rho2 + s, j01, 0.0,
                 j10, -s * x[1] * x[1] / rho2 + s, 0.0,
                 0.0, 0.0, dz))
    return (x[0], x[1], z), (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, dz)


@njit
def _cylinder_support(h, n):
    """``r ||(n_x, n_y)|| + (h/2) |n_z|``."""
    return h[0] * math.sqrt(n[0] * n[0] + n[1] * n[1]) + h[2] * abs(n[2])


@njit
def _cylinder_support_point(h, n):
    """A point of the cylinder where ``n . x`` is largest: the rim point along the radial
    part of n (the axis when n has none), on the cap n points to (mid-height if n_z = 0)."""
    rho = math.sqrt(n[0] * n[0] + n[1] * n[1])
    s = h[0] / rho if rho > 0.0 else 0.0
    return (n[0] * s, n[1] * s, h[2] * _sign(n[2]))


@njit
def _cylinder_support_jac(h, n):
    """Jacobian of :func:`_cylinder_support_point` in n: the rim point turns with the radial
    part m = n_xy / |n_xy|, ``(r / |n_xy|) (I - m m^T)`` on the local xy block, zero along
    z (the cap it is on changes only at n_z = 0, a kink); zero on the axis (a kink)."""
    rho = math.sqrt(n[0] * n[0] + n[1] * n[1])
    if rho <= _TINY:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    s = h[0] / rho
    m0, m1 = n[0] / rho, n[1] / rho
    return (s * (1.0 - m0 * m0), -s * m0 * m1, 0.0,
            -s * m0 * m1, s * (1.0 - m1 * m1), 0.0,
            0.0, 0.0, 0.0)


@njit
def _cylinder_signed_distance(h, x):
    """Signed distance of the local point ``x`` to the cylinder (negative inside) and the
    outward unit normal at its nearest boundary point. Outside: ``|x - P(x)|``; inside:
    minus the smaller of the margins to the side, ``r - |x_xy|``, and to the nearer cap,
    ``h/2 - |x_z|``, exact (a point on the axis leaves the side along local x)."""
    p = _cylinder_project(h, x)
    d = (x[0] - p[0], x[1] - p[1], x[2] - p[2])
    length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if length > 0.0:
        return length, (d[0] / length, d[1] / length, d[2] / length)
    rho = math.sqrt(x[0] * x[0] + x[1] * x[1])
    side, cap = h[0] - rho, h[2] - abs(x[2])
    if side < cap:
        if rho > 0.0:
            return -side, (x[0] / rho, x[1] / rho, 0.0)
        return -side, (1.0, 0.0, 0.0)
    return -cap, (0.0, 0.0, -1.0 if x[2] < 0.0 else 1.0)


@njit
def _cylinder_extent(h, R):
    """World AABB half extents: ``r sqrt(R_i0^2 + R_i1^2) + (h/2) |R_i2|`` along axis i."""
    return (h[0] * math.sqrt(R[0] * R[0] + R[1] * R[1]) + h[2] * abs(R[2]),
            h[0] * math.sqrt(R[3] * R[3] + R[4] * R[4]) + h[2] * abs(R[5]),
            h[0] * math.sqrt(R[6] * R[6] + R[7] * R[7]) + h[2] * abs(R[8]))


# --- ball: scale the centre-to-point vector to the radius ------------------------------------

@njit
def _ball_project(h, x):
    """Closest point of the ball to local ``x`` (the centre projects to itself)."""
    r = h[0]
    rho2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    s = r / math.sqrt(rho2) if rho2 > r * r else 1.0
    return x[0] * s, x[1] * s, x[2] * s


@njit
def _ball_project_jac(h, x):
    """:func:`_ball_project` and its Jacobian ``(r / rho)(I - x x^T / rho^2)`` outside, I
    inside."""
    r = h[0]
    rho2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    if rho2 > r * r:
        s = r / math.sqrt(rho2)
        a0, a1, a2 = -s * x[0], -s * x[1], -s * x[2]
        return ((x[0] * s, x[1] * s, x[2] * s),
                (a0 * x[0] / rho2 + s, a0 * x[1] / rho2, a0 * x[2] / rho2,
                 a1 * x[0] / rho2, a1 * x[1] / rho2 + s, a1 * x[2] / rho2,
                 a2 * x[0] / rho2, a2 * x[1] / rho2, a2 * x[2] / rho2 + s))
    return (x[0], x[1], x[2]), (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@njit
def _ball_support(h, n):
    """``r ||n||``."""
    return h[0] * math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])


@njit
def _ball_support_point(h, n):
    """The point of the ball where ``n . x`` is largest: ``r n / |n|``."""
    rho = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    s = h[0] / rho if rho > 0.0 else 0.0
    return (n[0] * s, n[1] * s, n[2] * s)


@njit
def _ball_support_jac(h, n):
    """Jacobian of :func:`_ball_support_point` in n: ``(r / |n|) (I - m m^T)``, m = n / |n|."""
    rho = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    if rho <= _TINY:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    s = h[0] / rho
    m0, m1, m2 = n[0] / rho, n[1] / rho, n[2] / rho
    return (s * (1.0 - m0 * m0), -s * m0 * m1, -s * m0 * m2,
            -s * m1 * m0, s * (1.0 - m1 * m1), -s * m1 * m2,
            -s * m2 * m0, -s * m2 * m1, s * (1.0 - m2 * m2))


@njit
def _ball_signed_distance(h, x):
    """Signed distance of the local point ``x`` to the ball, ``|x| - r``, and the outward
    unit normal ``x / |x|`` (local z for the centre)."""
    rho = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    if rho > 0.0:
        return rho - h[0], (x[0] / rho, x[1] / rho, x[2] / rho)
    return -h[0], (0.0, 0.0, 1.0)


@njit
def _ball_extent(h, R):
    """World AABB half extents: the radius along every axis."""
    return h[0], h[0], h[0]


# --- dispatch on the type code ----------------------------------------------------------------

@njit
def _project(kind, h, x):
    """Closest point of primitive (``kind``, ``h``) to the local point ``x`` (tuples)."""
    if kind == BOX:
        return _box_project(h, x)
    if kind == CYLINDER:
        return _cylinder_project(h, x)
    return _ball_project(h, x)


@njit(inline="always")
def _project_jac(kind, h, x):
    """:func:`_project` and its Jacobian (9-tuple, ``J[3 i + j] = d out_i / d x_j``)."""
    if kind == BOX:
        return _box_project_jac(h, x)
    if kind == CYLINDER:
        return _cylinder_project_jac(h, x)
    return _ball_project_jac(h, x)


@njit(inline="always")
def _support(kind, h, n):
    """Centred support function ``max_{x in P} n . x`` for a local direction ``n``."""
    if kind == BOX:
        return _box_support(h, n)
    if kind == CYLINDER:
        return _cylinder_support(h, n)
    return _ball_support(h, n)


@njit(inline="always")
def _support_point(kind, h, n):
    """A point of primitive (``kind``, ``h``) where ``n . x`` is largest (local, tuples)."""
    if kind == BOX:
        return _box_support_point(h, n)
    if kind == CYLINDER:
        return _cylinder_support_point(h, n)
    return _ball_support_point(h, n)


@njit
def _support_jac(kind, h, n):
    """Jacobian (9-tuple) of :func:`_support_point` in the local direction ``n``: the
    Hessian of the support function, where it is smooth."""
    if kind == BOX:
        return _box_support_jac(h, n)
    if kind == CYLINDER:
        return _cylinder_support_jac(h, n)
    return _ball_support_jac(h, n)


@njit
def _signed_distance(kind, h, x):
    """Signed distance (negative inside) of the local point ``x`` to primitive (``kind``,
    ``h``) and the outward unit normal at its nearest boundary point, both exact."""
    if kind == BOX:
        return _box_signed_distance(h, x)
    if kind == CYLINDER:
        return _cylinder_signed_distance(h, x)
    return _ball_signed_distance(h, x)


@njit
def _extent(kind, h, R):
    """Exact world AABB half extents of a primitive with world rotation ``R`` (9-tuple)."""
    if kind == BOX:
        return _box_extent(h, R)
    if kind == CYLINDER:
        return _cylinder_extent(h, R)
    return _ball_extent(h, R)


# --- array <-> tuple (the only places the kernels touch arrays) -------------------------------

@njit
def _vec(a):
    """Tuple of the 1-D array ``a`` (3,)."""
    return a[0], a[1], a[2]


@njit
def _mat(M):
    """Row-major 9-tuple of the 2-D array ``M`` (3, 3) (or the rotation of a 4x4 pose)."""
    return (M[0, 0], M[0, 1], M[0, 2], M[1, 0], M[1, 1], M[1, 2], M[2, 0], M[2, 1], M[2, 2])


@njit
def _row(A, r):
    """Tuple of row ``r`` of the 2-D array ``A`` (k, 3), without a view."""
    return A[r, 0], A[r, 1], A[r, 2]


@njit
def _mat_at(A, r):
    """Row-major 9-tuple of ``A[r]`` of the 3-D array ``A`` (k, 3, 3), without a view."""
    return (A[r, 0, 0], A[r, 0, 1], A[r, 0, 2], A[r, 1, 0], A[r, 1, 1], A[r, 1, 2],
            A[r, 2, 0], A[r, 2, 1], A[r, 2, 2])


@njit
def _store(out, v):
    """``out[:] = v`` for a 1-D array (3,)."""
    out[0] = v[0]
    out[1] = v[1]
    out[2] = v[2]


@njit
def _store_row(out, r, v):
    """``out[r, :] = v`` for a 2-D array (k, 3), without a view."""
    out[r, 0] = v[0]
    out[r, 1] = v[1]
    out[r, 2] = v[2]


# --- dispatch on the type code, on arrays (for the other modules) -----------------------------

@njit
def project_local(kind, half, x, out):
    """Closest point of primitive (``kind``, ``half``) to the local point ``x`` (3,)."""
    _store(out, _project(kind, _vec(half), _vec(x)))


@njit
def project_local_jac(kind, half, x, out, J):
    """:func:`project_local` and its Jacobian ``J`` (3, 3), ``J[i, j] = d out_i / d x_j``."""
    y, jac = _project_jac(kind, _vec(half), _vec(x))
    _store(out, y)
    for i in range(3):
        for j in range(3):
            J[i, j] = jac[3 * i + j]


@njit(inline="always")
def support(kind, h, n):
    """Centred support function ``max_{x in P} n . x`` for a local direction ``n`` and the
    packed half sizes ``h`` (3-tuples: no array, for per-pair loops)."""
    return _support(kind, h, n)


@njit
def support_local(kind, half, n):
    """Centred support function ``max_{x in P} n . x`` for a local direction ``n`` (3,)."""
    return _support(kind, _vec(half), _vec(n))


@njit
def aabb_extent(kind, half, R, out):
    """Exact world AABB half extents (3,) of a primitive with world rotation ``R`` (3, 3)."""
    _store(out, _extent(kind, _vec(half), _mat(R)))


# --- small vector helpers (3-vectors and row-major 3x3 matrices as tuples) --------------------

@njit
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit
def _norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit
def _cross(a, b):
    """a x b."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit
def _tangent_basis(n):
    """Two unit vectors orthogonal to the unit vector n and to each other."""
    a = (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0)
    u = _cross(n, a)
    lu = _norm(u)
    u = (u[0] / lu, u[1] / lu, u[2] / lu)
    return u, _cross(n, u)


@njit
def _sign(x):
    """-1, 0 or 1."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit
def _add(a, b):
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]


@njit
def _sub(a, b):
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


@njit
def _mul(M, x):
    """``M x``."""
    return (M[0] * x[0] + M[1] * x[1] + M[2] * x[2],
            M[3] * x[0] + M[4] * x[1] + M[5] * x[2],
            M[6] * x[0] + M[7] * x[1] + M[8] * x[2])


@njit
def _mul_t(M, x):
    """``M^T x``."""
    return (M[0] * x[0] + M[3] * x[1] + M[6] * x[2],
            M[1] * x[0] + M[4] * x[1] + M[7] * x[2],
            M[2] * x[0] + M[5] * x[1] + M[8] * x[2])


@njit
def _affine(M, x, t):
    """``M x + t``."""
    return _add(_mul(M, x), t)


@njit
def _affine_t(M, x, t):
    """``M^T x + t``."""
    return _add(_mul_t(M, x), t)


@njit
def _transpose(A):
    return A[0], A[3], A[6], A[1], A[4], A[7], A[2], A[5], A[8]


@njit
def _matmul(A, B):
    """``A B``."""
    return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6],
            A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
            A[0] * B[2] + A[1] * B[5] + A[2] * B[8],
            A[3] * B[0] + A[4] * B[3] + A[5] * B[6],
            A[3] * B[1] + A[4] * B[4] + A[5] * B[7],
            A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[3] + A[8] * B[6],
            A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
            A[6] * B[2] + A[7] * B[5] + A[8] * B[8])


@njit
def _unit(i):
    """The unit vector e_i."""
    return 1.0 if i == 0 else 0.0, 1.0 if i == 1 else 0.0, 1.0 if i == 2 else 0.0


@njit
def _mat_row(M, i):
    """Row ``i`` of ``M``."""
    return M[3 * i], M[3 * i + 1], M[3 * i + 2]


@njit
def _minus_along(a, b):
    """``a - (a . b) b`` (b a unit vector): a Gram-Schmidt step."""
    d = _dot(a, b)
    return a[0] - d * b[0], a[1] - d * b[1], a[2] - d * b[2]


@njit
def to_local(rot, pos, x, out):
    """Local coordinates ``R^T (x - pos)`` of the world point ``x`` in frame (rot, pos)."""
    _store(out, _mul_t(_mat(rot), _sub(_vec(x), _vec(pos))))


# --- the narrow phase -------------------------------------------------------------------------
#
# The sweep's helpers (_lower_bound, _snap_normal, _is_flat and the dispatchers _project_jac,
# _support) are inlined into _sweep, and _pair into its callers (@njit(inline="always")):
# a one-sweep pair then makes a single call (to _sweep). A call between separately compiled
# functions costs more than its arguments: numba resolves it to the callee's own copy in
# another library, which measured up to 1.5x slower than the same code inlined. _sweep
# itself is not inlined (three copies in _pair, in each caller: compile time).

@njit(inline="always")
def _lower_bound(kind_a, half_a, kind_b, half_b, R, c, n, margin):
    """Dual lower bound of the distance from the direction ``n`` (A-local, pointing from B
    towards A, any length): with A centred at the origin and B at ``c`` (A-local),

        min_{a in A} n.a - max_{b in B} n.b = -h_A(n) - h_B(R n) - n.c      (weak duality),

    minus ``margin`` (what rounding can add for a normal whose own error is that of a
    coordinate) and divided by |n|. A normal that is rounding noise (|n| ~ eps S) certifies
    nothing: the margin then dominates."""
    length = _norm(n)
    if length <= _TINY:
        return -np.inf
    sep = -_support(kind_a, half_a, n) - _support(kind_b, half_b, _mul(R, n)) - _dot(n, c)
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
            a = _mat_row(R, ax) if side == 0 else _unit(ax)   # the axis in A's frame
            if rank > 0:                         # Gram-Schmidt against the ones kept
                a = _minus_along(a, b0)
            if rank > 1:
                a = _minus_along(a, b1)
            length = _norm(a)
            if length > _SAT_MIN:
                a = (a[0] / length, a[1] / length, a[2] / length)
                if rank == 0:
                    b0 = a
                elif rank == 1:
                    b1 = a
                rank += 1                        # (a third one spans space: nothing left)
    if rank == 3:
        return 0.0, 0.0, 0.0
    if rank > 0:
        n = _minus_along(n, b0)
    if rank > 1:
        n = _minus_along(n, b1)
    return n


@njit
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
    p = _affine(R, u, t)
    v, jac_b = _project_jac(kind_b, half_b, p)
    q = _affine_t(R, v, c)
    g, jac_a = _project_jac(kind_a, half_a, q)
    n = _sub(g, q)
    ub = _norm(n)
    lb = _lower_bound(kind_a, half_a, kind_b, half_b, R, c, n, margin)
    m = _snap_normal(R, jac_b, jac_a, n)
    lb = max(lb, _lower_bound(kind_a, half_a, kind_b, half_b, R, c, m, margin))
    lb = max(lb, _lower_bound(kind_a, half_a, kind_b, half_b, R, c, _sub(u, q), margin))
    return ub, lb, q, g, jac_b, jac_a


@njit
def _sweep_jacobian(R, jac_b, jac_a):
    """Jacobian of the sweep map G(u) = P_A(R^T P_B(R u + t) + c) at a start whose sweep
    had the projection Jacobians ``jac_b``, ``jac_a``: ``J_A(q) R^T J_B(p) R``."""
    return _matmul(jac_a, _matmul(_transpose(R), _matmul(jac_b, R)))


@njit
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


@njit
def _newton_start(kind_a, half_a, R, u, g, jac_b, jac_a, mu, max_len):
    """Start of the Newton candidate from a state (start u, sweep result g = G(u), its
    projection Jacobians ``jac_b``, ``jac_a``): the damped step solving
    ``((1 + mu) I - J) delta = G(u) - u`` with ``J = dG/du``, cut to length ``max_len``,
    projected onto A: ``P_A(u + delta)``."""
    J = _sweep_jacobian(R, jac_b, jac_a)
    d = 1.0 + mu
    M = (d - J[0], -J[1], -J[2], -J[3], d - J[4], -J[5], -J[6], -J[7], d - J[8])
    delta = _solve3(M, _sub(g, u))
    length = _norm(delta)
    scale = max_len / length if length > max_len else 1.0
    return _project(kind_a, half_a, (u[0] + scale * delta[0], u[1] + scale * delta[1],
                                     u[2] + scale * delta[2]))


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
def _sat_candidate(k, R, c):
    """Separating-axis candidate ``k`` (0..15), A-local, not normalised: A's axes (0-2), B's
    axes (3-5: row j of R is B's axis j in A's frame), their cross products e_i x b_j
    (6-14) and the direction from B's centre to A's (15)."""
    if k < 3:
        return _unit(k)
    if k < 6:
        return _mat_row(R, k - 3)
    if k < 15:
        i, j = (k - 6) // 3, (k - 6) % 3           # e_i x b_j, b_j = row j of R
        b = _mat_row(R, j)
        if i == 0:                                  # e_x x b = (0, -b_z, b_y)
            return 0.0, -b[2], b[1]
        if i == 1:                                  # e_y x b = (b_z, 0, -b_x)
            return b[2], 0.0, -b[0]
        return -b[1], b[0], 0.0                     # e_z x b = (-b_y, b_x, 0)
    return -c[0], -c[1], -c[2]


@njit
def _separation(kind_a, half_a, kind_b, half_b, R, c, n):
    """How far A (at the origin) must move along the unit direction ``n`` (A-local) to
    stop overlapping B (centre ``c``, axes R): ``t(n) = h_A(n) + h_B(R n) + n . c``. Every
    direction gives an upper bound of the penetration depth (the least such move)."""
    return _support(kind_a, half_a, n) + _support(kind_b, half_b, _mul(R, n)) + _dot(n, c)


@njit
def _on_arc(p, q, a):
    """``cos(a) p + sin(a) q``: the point at angle ``a`` of the great circle through the
    orthonormal p, q."""
    ca, sa = math.cos(a), math.sin(a)
    return ca * p[0] + sa * q[0], ca * p[1] + sa * q[1], ca * p[2] + sa * q[2]


@njit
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


@njit
def _kink_circle(kind_a, half_a, kind_b, half_b, R, c, axis):
    """Smallest :func:`_separation` on the great circle of the directions orthogonal to the
    unit ``axis`` (A-local): a box's support function has a kink where n is orthogonal to
    one of its axes, a cylinder's where n is orthogonal to its axis, and the way out of a
    pair often lies on such a circle (a face of the Minkowski difference that is flat in
    one direction: a box edge against a cylinder's side, say). CIRCLE_SAMPLES evenly spaced
    directions, then a golden-section search (:func:`_arc_min`) between the neighbours of
    each of the best CIRCLE_STARTS. Returns (t, n)."""
    p, q = _tangent_basis(axis)
    step = 2.0 * math.pi / CIRCLE_SAMPLES
    ts = np.empty(CIRCLE_SAMPLES)
    for k in range(CIRCLE_SAMPLES):
        ts[k] = _separation(kind_a, half_a, kind_b, half_b, R, c, _on_arc(p, q, k * step))
    order = np.argsort(ts)
    best, n_best = np.inf, axis
    for s in range(CIRCLE_STARTS):
        a = order[s] * step
        t, n = _arc_min(kind_a, half_a, kind_b, half_b, R, c, p, q, a - step, a + step)
        if t < best:
            best, n_best = t, n
    return best, n_best


@njit
def _descend(kind_a, half_a, kind_b, half_b, R, c, n, t):
    """Local search for a smaller :func:`_separation` t from the unit direction n (t = t(n)):
    Newton's method on the sphere, for the smooth parts of t (two cylinders' rims, say).

    In the tangent basis (u, v) of n, the gradient of t is the tangent part of
    ``x = s_A(n) + R^T s_B(R n) + c`` (support points s), and its Hessian the tangent block of
    ``D_A(n) + R^T D_B(R n) R - t I`` (D: the support points' Jacobians, :func:`_support_jac`;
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
        m = _mul(R, n)
        sa, sb = _support_point(kind_a, half_a, n), _mul_t(R, _support_point(kind_b, half_b, m))
        x = (sa[0] + sb[0] + c[0], sa[1] + sb[1] + c[1], sa[2] + sb[2] + c[2])
        ja = _support_jac(kind_a, half_a, n)
        jb = _matmul(_transpose(R), _matmul(_support_jac(kind_b, half_b, m), R))
        D = (ja[0] + jb[0], ja[1] + jb[1], ja[2] + jb[2], ja[3] + jb[3], ja[4] + jb[4],
             ja[5] + jb[5], ja[6] + jb[6], ja[7] + jb[7], ja[8] + jb[8])
        u, v = _tangent_basis(n)
        gu, gv = _dot(u, x), _dot(v, x)
        du, dv = _mul(D, u), _mul(D, v)
        huu, huv, hvv = _dot(u, du) - t, _dot(u, dv), _dot(v, dv) - t
        det = huu * hvv - huv * huv
        if huu > 0.0 and det > 0.0:               # Newton: w = -H^-1 g
            wu, wv = -(hvv * gu - huv * gv) / det, -(huu * gv - huv * gu) / det
        else:                                     # down the gradient
            gl = math.sqrt(gu * gu + gv * gv)
            if gl <= _TINY:
                break
            wu, wv = -step * gu / gl, -step * gv / gl
        wl = math.sqrt(wu * wu + wv * wv)
        if wl > PENETRATION_STEP:
            wu, wv, wl = wu * PENETRATION_STEP / wl, wv * PENETRATION_STEP / wl, PENETRATION_STEP
        moved = False
        while wl > PENETRATION_STEP_MIN:
            trial = (n[0] + wu * u[0] + wv * v[0], n[1] + wu * u[1] + wv * v[1],
                     n[2] + wu * u[2] + wv * v[2])
            tl = _norm(trial)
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
def _penetration(kind_a, half_a, kind_b, half_b, R, c, common):
    """Penetration depth of an overlapping pair and the direction A leaves along: the
    smallest translation ``t(n)`` (:func:`_separation`) over unit directions n.

    - With a ball, in closed form: A ball of radius r and centre o clears a convex set C
      exactly when the distance of o to C reaches r, so the depth is ``r - sd_C(o)`` with
      sd_C the signed distance (negative inside, :func:`_signed_distance`, exact for every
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
        mc = _mul(R, c)
        sd, out = _signed_distance(kind_b, half_b, (-mc[0], -mc[1], -mc[2]))
        return half_a[0] - sd, _mul_t(R, out), True
    if kind_b == BALL:
        # B's centre is c; A leaves opposite to its own outward normal there
        sd, out = _signed_distance(kind_a, half_a, c)
        return half_b[0] - sd, (-out[0], -out[1], -out[2]), True
    boxes = kind_a == BOX and kind_b == BOX
    n_seed = PENETRATION_SEEDS.shape[0]
    m = 32 + (0 if boxes else n_seed)
    ts = np.full(m, np.inf)
    ns = np.zeros((m, 3))
    for k in range(16):
        n = _sat_candidate(k, R, c)
        length = _norm(n)
        if length <= _SAT_MIN:
            continue
        n = (n[0] / length, n[1] / length, n[2] / length)
        for side in range(2):
            sign = 1.0 - 2.0 * side
            j = 2 * k + side
            ns[j, 0], ns[j, 1], ns[j, 2] = sign * n[0], sign * n[1], sign * n[2]
            ts[j] = _separation(kind_a, half_a, kind_b, half_b, R, c, _row(ns, j))
    for j in range(32, m):
        ns[j] = PENETRATION_SEEDS[j - 32]
        ts[j] = _separation(kind_a, half_a, kind_b, half_b, R, c, _row(ns, j))
    order = np.argsort(ts)
    best, n_best = ts[order[0]], _row(ns, order[0])
    if boxes:
        return best, n_best, True
    # the kink circles: a box's three axes, a cylinder's own (B's axes are the rows of R)
    for side in range(2):
        kind = kind_a if side == 0 else kind_b
        for ax in range(3):
            if kind == CYLINDER and ax != 2:
                continue
            axis = _unit(ax) if side == 0 else _mat_row(R, ax)
            t, n = _kink_circle(kind_a, half_a, kind_b, half_b, R, c, axis)
            if t < best:
                best, n_best = t, n
    # the smooth parts: Newton from the best starts and from the normals at the common point
    mb = _mul(R, _sub(common, c))                 # the common point in B's frame
    n_out_b = _mul_t(R, _signed_distance(kind_b, half_b, mb)[1])
    n_out_a = _signed_distance(kind_a, half_a, common)[1]
    for s in range(PENETRATION_STARTS + 2):
        if s < PENETRATION_STARTS:
            n0 = _row(ns, order[s])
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


@njit(inline="always")
def _pair(kind_a, half_a, rot_a, pos_a, kind_b, half_b, rot_b, pos_b, u0, tol, max_iter):
    """:func:`pair_distance` on values: half sizes, centres and the start ``u0`` 3-tuples,
    rotations 9-tuples. Returns ``(dist, gap, iterations, converged, intersecting,
    point_a, point_b, normal, local_a)``."""
    # relative pose: x_B = R x_A + t; B's centre in A's frame c = -R^T t
    R = _matmul(_transpose(rot_b), rot_a)
    t = _mul_t(rot_b, _sub(pos_a, pos_b))
    c = _mul_t(rot_a, _sub(pos_b, pos_a))
    # coordinates of this pair are at most about S in A's frame, so a normal built from two
    # of them carries an error of a few eps S, which moves -h_A(n) - h_B(R n) - n.c by a
    # few eps S^2: the rounding margin of the lower bounds
    diag = 2.0 * math.sqrt(_dot(half_a, half_a) + _dot(half_b, half_b))
    size = _norm(c) + diag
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

    # results
    lb0 = max(lb, 0.0)
    intersecting = best_ub <= tol
    converged = best_ub - lb0 <= tol
    if intersecting:
        # signed: minus the penetration depth (exact with a ball or for two boxes, an upper
        # bound of the depth otherwise, so never an optimistic distance); the witness points
        # are A's deepest point along -n and B's along +n: n . (point_b - point_a) = depth
        depth, n, exact = _penetration(kind_a, half_a, kind_b, half_b, R, c, best_g)
        dist = -max(depth, 0.0)
        gap = 0.0 if exact else np.inf
        common = best_g                          # the next call's warm start
        best_g = _support_point(kind_a, half_a, (-n[0], -n[1], -n[2]))
        best_q = _add(c, _mul_t(R, _support_point(kind_b, half_b, _mul(R, n))))
    else:
        dist = best_ub
        gap = best_ub - lb0
        n = ((best_g[0] - best_q[0]) / best_ub, (best_g[1] - best_q[1]) / best_ub,
             (best_g[2] - best_q[2]) / best_ub)
        common = best_g
    return (dist, gap, iterations, converged, intersecting, _affine(rot_a, best_g, pos_a),
            _affine(rot_a, best_q, pos_a), _mul(rot_a, n), common)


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

    The work is done on values by :func:`_pair` (no array views, no allocations): this
    function reads its arrays once and writes its outputs once.

    Args:
        kind_a, kind_b: type codes (int). half_a, half_b: (3,) packed half sizes.
        rot_a, rot_b: (3, 3) world rotations. pos_a, pos_b: (3,) world centres.
        u0: (3,) start point in A's local frame, used when ``has_u0`` (else A's centre).
        tol: certified accuracy, m (> 0). max_iter: iterations allowed (>= 1).
        point_a, point_b, normal, local_a: (3,) outputs: world witness points, the unit
            normal from point_b to point_a (moving A along it increases the distance), and
            point_a in A's local frame (the next call's warm start). For an intersecting
            pair: the direction A leaves along (:func:`_penetration`), A's deepest point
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
    start = _vec(u0) if has_u0 else (0.0, 0.0, 0.0)
    dist, gap, it, conv, inter, pa, pb, nrm, la = _pair(
        kind_a, _vec(half_a), _mat(rot_a), _vec(pos_a), kind_b, _vec(half_b), _mat(rot_b),
        _vec(pos_b), start, tol, max_iter)
    _store(point_a, pa)
    _store(point_b, pb)
    _store(normal, nrm)
    _store(local_a, la)
    return dist, gap, it, conv, inter


@njit(inline="always")
def pair_distance_at(kind, half, rot, pos, a, b, u0, row, has_u0, tol, max_iter):
    """:func:`pair_distance` of rows ``a`` and ``b`` of one pool of primitives (kind (N,),
    half, pos (N, 3), rot (N, 3, 3)), started from ``u0[row]`` (A-local) when ``has_u0``,
    for a compiled caller's loop: no array views (each would cost reference counting) and
    inlined into the caller. Returns ``(dist, gap, iterations, converged, intersecting,
    point_a, point_b, normal, local_a)``, the last four 3-tuples (see pair_distance)."""
    start = _row(u0, row) if has_u0 else (0.0, 0.0, 0.0)
    return _pair(kind[a], _row(half, a), _mat_at(rot, a), _row(pos, a), kind[b], _row(half, b),
                 _mat_at(rot, b), _row(pos, b), start, tol, max_iter)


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
        start = _row(u0, i) if has_u0[i] else (0.0, 0.0, 0.0)
        d, g, it, conv, inter, pa, pb, nrm, la = _pair(
            kind_a[i], _row(half_a, i), _mat_at(rot_a, i), _row(pos_a, i), kind_b[i],
            _row(half_b, i), _mat_at(rot_b, i), _row(pos_b, i), start, tol, max_iter)
        dist[i] = d
        gap[i] = g
        iterations[i] = it
        converged[i] = conv
        intersecting[i] = inter
        _store_row(point_a, i, pa)
        _store_row(point_b, i, pb)
        _store_row(normal, i, nrm)
        _store_row(local_a, i, la)


@njit
def to_local_batch(rot, pos, points, out):
    """Row-wise local coordinates ``R_i^T (points_i - pos_i)`` (all (k, 3) / (k, 3, 3))."""
    for i in range(points.shape[0]):
        _store_row(out, i, _mul_t(_mat_at(rot, i), _sub(_row(points, i), _row(pos, i))))


@njit
def distance_one(kind_a, half_a, htm_a, kind_b, half_b, htm_b, warm, has_warm, tol,
                 max_iter, out):
    """:func:`pair_distance` of one pair given by 4x4 poses ``htm_a``, ``htm_b`` (the user
    objects' own arrays) and an optional world warm start ``warm`` (3,) on A. The inputs
    are read into the same values :func:`distance_batch` reads, so the answer is
    bit-identical to that of the same pair in a batch. ``out`` (4, 3) receives point_a,
    point_b, normal and local_a."""
    rot_a, rot_b = _mat(htm_a), _mat(htm_b)
    pos_a = htm_a[0, 3], htm_a[1, 3], htm_a[2, 3]
    pos_b = htm_b[0, 3], htm_b[1, 3], htm_b[2, 3]
    start = _mul_t(rot_a, _sub(_vec(warm), pos_a)) if has_warm else (0.0, 0.0, 0.0)
    dist, gap, it, conv, inter, pa, pb, nrm, la = _pair(
        kind_a, _vec(half_a), rot_a, pos_a, kind_b, _vec(half_b), rot_b, pos_b, start, tol,
        max_iter)
    _store_row(out, 0, pa)
    _store_row(out, 1, pb)
    _store_row(out, 2, nrm)
    _store_row(out, 3, la)
    return dist, gap, it, conv, inter


@njit
def project_batch(kind, half, rot, pos, points, out):
    """Closest point of primitive i to the world point ``points[i]``, written to ``out[i]``
    (kind (k,), half (k, 3), rot (k, 3, 3), pos (k, 3), points and out (k, 3))."""
    for r in range(kind.shape[0]):
        R, p = _mat_at(rot, r), _row(pos, r)
        x = _mul_t(R, _sub(_row(points, r), p))
        _store_row(out, r, _affine(R, _project(kind[r], _row(half, r), x), p))


@njit
def aabb_batch(kind, half, rot, pos, lo, hi):
    """Exact world AABBs ``[lo[i], hi[i]]`` (k, 3) of k primitives."""
    for r in range(kind.shape[0]):
        ext = _extent(kind[r], _row(half, r), _mat_at(rot, r))
        p = _row(pos, r)
        _store_row(lo, r, _sub(p, ext))
        _store_row(hi, r, _add(p, ext))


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
