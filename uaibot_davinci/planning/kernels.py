"""Compiled kernels of the planner: the inverse-kinematics solver (``planning.goals``).

Imported through :class:`~uaibot_davinci._lazy.LazyModule`; the forward kinematics and the
Jacobian are the robot kernels' own (``robots.kernels.dh_frames``, ``eef_jacobian``).
"""

from __future__ import annotations

import math

import numpy as np

from .._numba import njit
from ..robots.kernels import dh_frames, eef_jacobian

__all__ = ["pose_error_into", "lm_solve"]


@njit(inline="always")
def pose_error_into(T, target, position_only, w_ang, e):
    """e (6,) = (target position - T's, w_ang times the rotation vector of target R T^R);
    only the first 3 entries when ``position_only``; returns the squared norm."""
    for r in range(3):
        e[r] = target[r, 3] - T[r, 3]
    cost = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    if position_only:
        return cost
    R = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            R[r, c] = (target[r, 0] * T[c, 0] + target[r, 1] * T[c, 1]
                       + target[r, 2] * T[c, 2])
    v0, v1, v2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    s = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    cth = max(-1.0, min(1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    ang = math.acos(cth)
    if s < 1e-12:
        if cth > 0.0:
            w0, w1, w2 = 0.5 * v0, 0.5 * v1, 0.5 * v2
        else:                            # a half turn: the axis from R + I
            k = 0
            if R[1, 1] > R[k, k]:
                k = 1
            if R[2, 2] > R[k, k]:
                k = 2
            a0, a1, a2 = R[0, k], R[1, k], R[2, k]
            if k == 0:
                a0 += 1.0
            elif k == 1:
                a1 += 1.0
            else:
                a2 += 1.0
            na = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
            w0, w1, w2 = math.pi * a0 / na, math.pi * a1 / na, math.pi * a2 / na
    else:
        w0, w1, w2 = ang * v0 / s, ang * v1 / s, ang * v2 / s
    e[3], e[4], e[5] = w_ang * w0, w_ang * w1, w_ang * w2
    return cost + e[3] * e[3] + e[4] * e[4] + e[5] * e[5]


@njit
def _spd_solve(A, b):
    """x with A x = b for a symmetric positive definite A (m, m) (Cholesky)."""
    m = b.shape[0]
    L = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(max(s, 1e-300))
            else:
                L[i, j] = s / L[j, j]
    y = np.empty(m)
    for i in range(m):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(m)
    for i in range(m - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, m):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@njit
def _evaluate(dh, base, eef, qbase, M, x, target, position_only, w_ang, F, T, J, q, e, Jx):
    """Pose error e and its Jacobian Jx (dim, k) in the planned joints at x; returns the
    squared error."""
    theta, d, ca, sa, a, rev = dh
    n = qbase.shape[0]
    k = x.shape[0]
    for j in range(n):
        s = qbase[j]
        for i in range(k):
            s += M[j, i] * x[i]
        q[j] = s
    dh_frames(theta, d, ca, sa, a, rev, base, q, F)
    eef_jacobian(F, rev, eef, T, J)
    cost = pose_error_into(T, target, position_only, w_ang, e)
    dim = Jx.shape[0]
    for r in range(dim):
        wr = w_ang if r >= 3 else 1.0
        for i in range(k):
            s = 0.0
            for j in range(n):
                s += J[r, j] * M[j, i]
            Jx[r, i] = wr * s
    return cost


@njit
def lm_solve(theta, d, ca, sa, a, rev, base, eef, qbase, M, x, target, lo, hi, weights,
             position_only, iters, damping, step_max, pos_tol, ang_tol, w_ang):
    """Levenberg-Marquardt for the tool pose ``target`` (4, 4) in the planned joints x (k,)
    (q = qbase + M x; the DH tables and base of ``arm.kernel_arrays.dh``, ``eef`` the
    tool's offset), in place; a step is kept when it lowers the error (the damping halves,
    else quadruples); a joint at a limit that the step would push past is left out of it.
    Returns (position error m, angle error rad)."""
    n = qbase.shape[0]
    k = x.shape[0]
    dim = 3 if position_only else 6
    F = np.empty((n + 1, 4, 4))
    T = np.empty((4, 4))
    J = np.empty((6, n))
    q = np.empty(n)
    e = np.zeros(6)
    Jx = np.empty((dim, k))
    en = np.zeros(6)
    Jn = np.empty((dim, k))
    xn = np.empty(k)
    dx = np.empty(k)
    free = np.empty(k, dtype=np.bool_)
    cost = _evaluate((theta, d, ca, sa, a, rev), base, eef, qbase, M, x, target,
                     position_only, w_ang, F, T, J, q, e, Jx)
    lam = damping
    pe = ae = 0.0
    for it in range(iters + 1):
        pe = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        ae = 0.0 if position_only else math.sqrt(e[3] * e[3] + e[4] * e[4]
                                                 + e[5] * e[5]) / w_ang
        if (pe < pos_tol and ae < ang_tol) or it == iters:
            break
        free[:] = True
        for _ in range(3):
            A = np.zeros((dim, dim))
            for r in range(dim):
                for c in range(dim):
                    s = 0.0
                    for i in range(k):
                        if free[i]:
                            s += Jx[r, i] * Jx[c, i]
                    A[r, c] = s
                A[r, r] += lam * lam
            y = _spd_solve(A, e[:dim].copy())
            stuck = False
            for i in range(k):
                s = 0.0
                if free[i]:
                    for r in range(dim):
                        s += Jx[r, i] * y[r]
                dx[i] = s
                if free[i] and ((x[i] <= lo[i] and s < 0.0) or (x[i] >= hi[i] and s > 0.0)):
                    free[i] = False
                    stuck = True
            if not stuck:
                break
        nrm = 0.0
        for i in range(k):
            nrm += (dx[i] * weights[i]) ** 2
        nrm = math.sqrt(nrm)
        scale = step_max / nrm if nrm > step_max else 1.0
        for i in range(k):
            xn[i] = min(hi[i], max(lo[i], x[i] + scale * dx[i]))
        cn = _evaluate((theta, d, ca, sa, a, rev), base, eef, qbase, M, xn, target,
                       position_only, w_ang, F, T, J, q, en, Jn)
        if cn < cost:
            cost = cn
            x[:] = xn
            e[:] = en
            Jx[:, :] = Jn
            lam = max(0.5 * lam, 1e-6)
        else:
            lam = min(4.0 * lam, 1e3)
    return pe, ae
