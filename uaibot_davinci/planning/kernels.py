"""Compiled kernels of the planner: the inverse-kinematics solver (``planning.goals``).

Imported through :class:`~uaibot_davinci._lazy.LazyModule`; the forward kinematics and the
Jacobian are the robot kernels' own (``robots.kernels.dh_frames``, ``eef_jacobian``).
"""

from __future__ import annotations

import math

import numpy as np

from .._numba import njit
from ..collision.types import BALL, BOX, CAPSULE, CYLINDER
from ..robots.kernels import dh_frames, eef_jacobian

__all__ = ["pose_error_into", "lm_solve", "overlap_pairs", "closer_than"]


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


#: Balls per arm primitive of the overlap pre-check (along its longest axis).
MAX_BALLS = 8


@njit(inline="always")
def _point_gap(kind, R, c, h, x0, x1, x2):
    """Unsigned distance (0 inside) of the world point x to a primitive (type ``kind``,
    rotation R (3, 3), centre c (3,), packed half sizes h (3,))."""
    e0, e1, e2 = x0 - c[0], x1 - c[1], x2 - c[2]
    u0 = R[0, 0] * e0 + R[1, 0] * e1 + R[2, 0] * e2
    u1 = R[0, 1] * e0 + R[1, 1] * e1 + R[2, 1] * e2
    u2 = R[0, 2] * e0 + R[1, 2] * e1 + R[2, 2] * e2
    if kind == BOX:
        g0 = max(abs(u0) - h[0], 0.0)
        g1 = max(abs(u1) - h[1], 0.0)
        g2 = max(abs(u2) - h[2], 0.0)
        return math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    if kind == CYLINDER:                            # (axis local z)
        gr = max(math.sqrt(u0 * u0 + u1 * u1) - h[0], 0.0)
        gz = max(abs(u2) - h[2], 0.0)
        return math.sqrt(gr * gr + gz * gz)
    if kind == CAPSULE:                             # (segment along local z, half length h[2])
        z = min(max(u2, -h[2]), h[2])
        return max(math.sqrt(u0 * u0 + u1 * u1 + (u2 - z) * (u2 - z)) - h[0], 0.0)
    if kind == BALL:
        return max(math.sqrt(u0 * u0 + u1 * u1 + u2 * u2) - h[0], 0.0)
    raise ValueError("unknown primitive type code")


@njit(inline="always")
def _balls(W, kind, h0, h1, h2):
    """The balls inside one arm primitive (type ``kind``, packed half sizes h) placed at
    its world pose W (4, 4), along its longest axis: (axis column, radius, half length of
    the centres' segment, how many); a cylinder's radius, a box's smaller half sizes."""
    if kind == BALL:                                # a ball: itself
        ax, rad, length = 2, h0, 0.0
    elif kind == CYLINDER:                          # along its axis
        ax, rad = 2, h0
        length = max(h2 - h0, 0.0)
        rad = min(rad, h2) if h2 < h0 else rad
    else:                                           # box: along its longest side
        ax = 0
        if h1 > h0 and h1 >= h2:
            ax = 1
        elif h2 > h0 and h2 > h1:
            ax = 2
        hs = (h0, h1, h2)
        rad = min(hs[(ax + 1) % 3], hs[(ax + 2) % 3])
        length = max(hs[ax] - rad, 0.0)
    nb = 1 if length == 0.0 else min(MAX_BALLS, int(math.ceil(2.0 * length / rad)) + 1)
    return ax, rad, length, nb


@njit(inline="always")
def _world(L, local, p, W):
    """W (4, 4) = L @ local[p]: the world pose of arm primitive p on a link at L."""
    for r in range(4):
        for c in range(4):
            W[r, c] = (L[r, 0] * local[p, 0, c] + L[r, 1] * local[p, 1, c]
                       + L[r, 2] * local[p, 2, c] + L[r, 3] * local[p, 3, c])


@njit(internal=True)
def _ball_hits(F, link, local, kind, half, o_kind, o_rot, o_pos, o_half, below, hits, record):
    """Whether, at the frames F (n+1, 4, 4), some arm primitive p (``link``, ``local``,
    ``kind``, ``half``: ``arm.kernel_arrays``) is surely closer to an obstacle o (packed
    ``o_*``) than ``below[p, o]`` (m, n_o), m (-inf: the pair is not tested): a ball inside
    the primitive (along its longest axis; a cylinder's radius, a box's smaller half sizes)
    has its centre nearer to the obstacle than its radius + below[p, o]. The primitive holds
    the ball, so the pair's signed distance is at most that ball's gap: sound (a hit: the
    pair is truly closer than ``below``), a miss says nothing. With ``record`` every hit pair
    is written to ``hits`` (m, n_o) and the search goes on; else it stops at the first."""
    m = link.shape[0]
    n_o = o_kind.shape[0]
    any_hit = False
    W = np.empty((4, 4))
    for p in range(m):
        top = -np.inf
        for o in range(n_o):
            top = max(top, below[p, o])
        if top == -np.inf:
            continue
        _world(F[link[p] + 1], local, p, W)
        ax, rad, length, nb = _balls(W, kind[p], half[p, 0], half[p, 1], half[p, 2])
        for b in range(nb):
            s = 0.0 if nb == 1 else -length + 2.0 * length * b / (nb - 1)
            x0 = W[0, 3] + s * W[0, ax]
            x1 = W[1, 3] + s * W[1, ax]
            x2 = W[2, 3] + s * W[2, ax]
            for o in range(n_o):
                if below[p, o] == -np.inf:
                    continue
                if _point_gap(o_kind[o], o_rot[o], o_pos[o], o_half[o], x0, x1,
                              x2) < rad + below[p, o]:
                    any_hit = True
                    if not record:
                        return True
                    hits[p, o] = True
    return any_hit


@njit
def overlap_pairs(F, link, local, kind, half, o_kind, o_rot, o_pos, o_half, allowed, hits,
                  record):
    """Whether, at the frames F (n+1, 4, 4), some arm primitive surely overlaps an obstacle
    of an ``allowed`` (m, n_o) pair: :func:`_ball_hits` with ``below`` 0 on the allowed
    pairs (a ball inside the primitive reaches into the obstacle). Sound: a hit is an
    overlap (a state no pair target allows), a miss says nothing. With ``record`` every hit
    pair is written to ``hits`` (m, n_o) and the search goes on; else it stops at the
    first."""
    below = np.where(allowed, 0.0, -np.inf)
    return _ball_hits(F, link, local, kind, half, o_kind, o_rot, o_pos, o_half, below, hits,
                      record)


@njit
def closer_than(F, link, local, kind, half, o_kind, o_rot, o_pos, o_half, below):
    """Whether, at the frames F (n+1, 4, 4), some arm primitive p is surely closer to an
    obstacle o than ``below[p, o]`` (m, n_o), m (-inf: the pair is not tested): see
    :func:`_ball_hits` (sound: a hit is truly closer; a miss says nothing)."""
    return _ball_hits(F, link, local, kind, half, o_kind, o_rot, o_pos, o_half, below,
                      np.zeros((0, 0), dtype=np.bool_), False)
