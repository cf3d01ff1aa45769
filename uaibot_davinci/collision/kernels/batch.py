"""The kernels' entries on arrays: batch loops over pairs and primitives, for the modules above.

Plain loops over rows that read each row into values once (``algebra.py``), call the
dispatchers of ``shapes.py`` or the narrow phase (``narrow.py``) and write their outputs
once. :func:`distance_batch` is a loop over pairs calling the narrow phase, so a pair's
answer never depends on the other pairs of its batch.
"""

from __future__ import annotations

import numpy as np

from ..._numba import njit
from .algebra import add, affine, mat9, mat9_at, mul_t, row3, store3, store_row3, sub, vec3
from .narrow import narrow_phase
from .shapes import extent, project, project_jac, support


# --- one primitive, on arrays ----------------------------------------------------------------

@njit
def project_local(kind, half, x, out):
    """Closest point of primitive (``kind``, ``half``) to the local point ``x`` (3,)."""
    store3(out, project(kind, vec3(half), vec3(x)))


@njit
def project_local_jac(kind, half, x, out, J):
    """:func:`project_local` and its Jacobian ``J`` (3, 3), ``J[i, j] = d out_i / d x_j``."""
    y, jac = project_jac(kind, vec3(half), vec3(x))
    store3(out, y)
    for i in range(3):
        for j in range(3):
            J[i, j] = jac[3 * i + j]


@njit
def support_local(kind, half, n):
    """Centred support function ``max_{x in P} n . x`` for a local direction ``n`` (3,)."""
    return support(kind, vec3(half), vec3(n))


@njit
def aabb_extent(kind, half, R, out):
    """Exact world AABB half extents (3,) of a primitive with world rotation ``R`` (3, 3)."""
    store3(out, extent(kind, vec3(half), mat9(R)))


@njit(internal=True)
def to_local(rot, pos, x, out):
    """Local coordinates ``R^T (x - pos)`` of the world point ``x`` in frame (rot, pos)."""
    store3(out, mul_t(mat9(rot), sub(vec3(x), vec3(pos))))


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
        start = row3(u0, i) if has_u0[i] else (0.0, 0.0, 0.0)
        d, g, it, conv, inter, pa, pb, nrm, la = narrow_phase(
            kind_a[i], row3(half_a, i), mat9_at(rot_a, i), row3(pos_a, i), kind_b[i],
            row3(half_b, i), mat9_at(rot_b, i), row3(pos_b, i), start, tol, max_iter)
        dist[i] = d
        gap[i] = g
        iterations[i] = it
        converged[i] = conv
        intersecting[i] = inter
        store_row3(point_a, i, pa)
        store_row3(point_b, i, pb)
        store_row3(normal, i, nrm)
        store_row3(local_a, i, la)


@njit
def to_local_batch(rot, pos, points, out):
    """Row-wise local coordinates ``R_i^T (points_i - pos_i)`` (all (k, 3) / (k, 3, 3))."""
    for i in range(points.shape[0]):
        store_row3(out, i, mul_t(mat9_at(rot, i), sub(row3(points, i), row3(pos, i))))


@njit
def distance_one(kind_a, half_a, htm_a, kind_b, half_b, htm_b, warm, has_warm, tol,
                 max_iter, out):
    """:func:`pair_distance` of one pair given by 4x4 poses ``htm_a``, ``htm_b`` (the user
    objects' own arrays) and an optional world warm start ``warm`` (3,) on A. The inputs
    are read into the same values :func:`distance_batch` reads, so the answer is
    bit-identical to that of the same pair in a batch. ``out`` (4, 3) receives point_a,
    point_b, normal and local_a."""
    rot_a, rot_b = mat9(htm_a), mat9(htm_b)
    pos_a = htm_a[0, 3], htm_a[1, 3], htm_a[2, 3]
    pos_b = htm_b[0, 3], htm_b[1, 3], htm_b[2, 3]
    start = mul_t(rot_a, sub(vec3(warm), pos_a)) if has_warm else (0.0, 0.0, 0.0)
    dist, gap, it, conv, inter, pa, pb, nrm, la = narrow_phase(
        kind_a, vec3(half_a), rot_a, pos_a, kind_b, vec3(half_b), rot_b, pos_b, start, tol,
        max_iter)
    store_row3(out, 0, pa)
    store_row3(out, 1, pb)
    store_row3(out, 2, nrm)
    store_row3(out, 3, la)
    return dist, gap, it, conv, inter


@njit
def project_batch(kind, half, rot, pos, points, out):
    """Closest point of primitive i to the world point ``points[i]``, written to ``out[i]``
    (kind (k,), half (k, 3), rot (k, 3, 3), pos (k, 3), points and out (k, 3))."""
    for r in range(kind.shape[0]):
        R, p = mat9_at(rot, r), row3(pos, r)
        x = mul_t(R, sub(row3(points, r), p))
        store_row3(out, r, affine(R, project(kind[r], row3(half, r), x), p))


@njit
def aabb_batch(kind, half, rot, pos, lo, hi):
    """Exact world AABBs ``[lo[i], hi[i]]`` (k, 3) of k primitives."""
    for r in range(kind.shape[0]):
        ext = extent(kind[r], row3(half, r), mat9_at(rot, r))
        p = row3(pos, r)
        store_row3(lo, r, sub(p, ext))
        store_row3(hi, r, add(p, ext))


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
