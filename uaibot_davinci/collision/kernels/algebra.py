"""Vector algebra of the collision kernels: 3-vectors and 3x3 matrices as tuples.

Inside the kernels a 3-vector is a tuple of three floats and a 3x3 matrix a tuple of nine
(row-major, ``M[3 * i + j]``): numba keeps such values in registers, while every array view
(``x[0]`` of a 2-D array, a reshape, a row passed to a helper) costs reference counting and
an ``np.empty`` an allocation. The array <-> tuple helpers (``vec3``, ``mat9``, ``row3``,
``mat9_at``, ``store3``, ``store_row3``) are the only places the kernels touch arrays.
"""

from __future__ import annotations

import math

from ..._numba import njit

#: Smallest length of a direction used as a normal (below it the direction is noise).
TINY = 1e-300
#: Separating-axis candidates (and snapped normals' axes) shorter than this (parallel axes'
#: cross product, coincident centres) are skipped.
SAT_MIN = 1e-9


# --- array <-> tuple --------------------------------------------------------------------------

@njit(internal=True)
def vec3(a):
    """Tuple of the 1-D array ``a`` (3,)."""
    return a[0], a[1], a[2]


@njit(internal=True)
def mat9(M):
    """Row-major 9-tuple of the 2-D array ``M`` (3, 3) (or the rotation of a 4x4 pose)."""
    return (M[0, 0], M[0, 1], M[0, 2], M[1, 0], M[1, 1], M[1, 2], M[2, 0], M[2, 1], M[2, 2])


@njit(internal=True)
def row3(A, r):
    """Tuple of row ``r`` of the 2-D array ``A`` (k, 3), without a view."""
    return A[r, 0], A[r, 1], A[r, 2]


@njit(internal=True)
def mat9_at(A, r):
    """Row-major 9-tuple of ``A[r]`` of the 3-D array ``A`` (k, 3, 3), without a view."""
    return (A[r, 0, 0], A[r, 0, 1], A[r, 0, 2], A[r, 1, 0], A[r, 1, 1], A[r, 1, 2],
            A[r, 2, 0], A[r, 2, 1], A[r, 2, 2])


@njit(internal=True)
def store3(out, v):
    """``out[:] = v`` for a 1-D array (3,)."""
    out[0] = v[0]
    out[1] = v[1]
    out[2] = v[2]


@njit(internal=True)
def store_row3(out, r, v):
    """``out[r, :] = v`` for a 2-D array (k, 3), without a view."""
    out[r, 0] = v[0]
    out[r, 1] = v[1]
    out[r, 2] = v[2]


# --- 3-vectors and row-major 3x3 matrices ---------------------------------------------------

@njit(internal=True)
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(internal=True)
def norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit(internal=True)
def cross(a, b):
    """a x b."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(internal=True)
def tangent_basis(n):
    """Two unit vectors orthogonal to the unit vector n and to each other."""
    a = (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0)
    u = cross(n, a)
    lu = norm(u)
    u = (u[0] / lu, u[1] / lu, u[2] / lu)
    return u, cross(n, u)


@njit(internal=True)
def sign(x):
    """-1, 0 or 1."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit
def add(a, b):
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]


@njit(internal=True)
def sub(a, b):
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


@njit(internal=True)
def mul(M, x):
    """``M x``."""
    return (M[0] * x[0] + M[1] * x[1] + M[2] * x[2],
            M[3] * x[0] + M[4] * x[1] + M[5] * x[2],
            M[6] * x[0] + M[7] * x[1] + M[8] * x[2])


@njit(internal=True)
def mul_t(M, x):
    """``M^T x``."""
    return (M[0] * x[0] + M[3] * x[1] + M[6] * x[2],
            M[1] * x[0] + M[4] * x[1] + M[7] * x[2],
            M[2] * x[0] + M[5] * x[1] + M[8] * x[2])


@njit(internal=True)
def affine(M, x, t):
    """``M x + t``."""
    return add(mul(M, x), t)


@njit(internal=True)
def affine_t(M, x, t):
    """``M^T x + t``."""
    return add(mul_t(M, x), t)


@njit(internal=True)
def transpose(A):
    return A[0], A[3], A[6], A[1], A[4], A[7], A[2], A[5], A[8]


@njit(internal=True)
def matmul(A, B):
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


@njit(internal=True)
def unit(i):
    """The unit vector e_i."""
    return 1.0 if i == 0 else 0.0, 1.0 if i == 1 else 0.0, 1.0 if i == 2 else 0.0


@njit(internal=True)
def mat_row(M, i):
    """Row ``i`` of ``M``."""
    return M[3 * i], M[3 * i + 1], M[3 * i + 2]


@njit(internal=True)
def minus_along(a, b):
    """``a - (a . b) b`` (b a unit vector): a Gram-Schmidt step."""
    d = dot(a, b)
    return a[0] - d * b[0], a[1] - d * b[1], a[2] - d * b[2]
