"""Compiled kinematics of a chain: frames, primitive world poses, point-Jacobian rows.

- :func:`dh_frames`: world frames of one configuration (standard DH, UAIBot's convention):
  ``F[0] = htm @ htm_base_0``, ``F[i + 1] = F[i] @ Rz(theta_i) Tz(d_i) Rx(alpha_i) Tx(a_i)``.
- :func:`place_primitives`: world pose and exact AABB of every primitive a chain carries.
- :func:`add_normal_row`: ``n^T J_x`` for a point x fixed to a link, thesis (3.4)-(3.5):
  column j is ``n . (z_j x (x - o_j))`` for a revolute joint j and ``n . z_j`` for a
  prismatic one, zero for joints after the link.
- :func:`pose_task`: the thesis's task function (3.1) and its Jacobian (3.2).
"""

from __future__ import annotations

import math

import numpy as np

from ..._numba import njit
from ...collision.kernels.shapes import extent

@njit
def dh_frames(theta, d, cos_alpha, sin_alpha, a, revolute, base, q, out):
    """Frames (n + 1, 4, 4) of configuration q (n,) written to ``out``; ``base`` (4, 4) is
    ``htm @ htm_base_0``, the frame before joint 0."""
    n = q.shape[0]
    for r in range(4):
        for c in range(4):
            out[0, r, c] = base[r, c]
    for i in range(n):
        th = theta[i]
        di = d[i]
        if revolute[i]:
            th += q[i]
        else:
            di += q[i]
        ct = math.cos(th)
        st = math.sin(th)
        ca = cos_alpha[i]
        sa = sin_alpha[i]
        # T = Rz(th) Tz(d) Rx(alpha) Tx(a), rows 0..2 (row 3 is [0, 0, 0, 1])
        t00, t01, t02, t03 = ct, -st * ca, st * sa, a[i] * ct
        t10, t11, t12, t13 = st, ct * ca, -ct * sa, a[i] * st
        t20, t21, t22, t23 = 0.0, sa, ca, di
        for r in range(3):
            p0 = out[i, r, 0]
            p1 = out[i, r, 1]
            p2 = out[i, r, 2]
            out[i + 1, r, 0] = p0 * t00 + p1 * t10 + p2 * t20
            out[i + 1, r, 1] = p0 * t01 + p1 * t11 + p2 * t21
            out[i + 1, r, 2] = p0 * t02 + p1 * t12 + p2 * t22
            out[i + 1, r, 3] = p0 * t03 + p1 * t13 + p2 * t23 + out[i, r, 3]
        out[i + 1, 3, 0] = 0.0
        out[i + 1, 3, 1] = 0.0
        out[i + 1, 3, 2] = 0.0
        out[i + 1, 3, 3] = 1.0


@njit
def dh_frames_batch(theta, d, cos_alpha, sin_alpha, a, revolute, base, Q, out):
    """:func:`dh_frames` of every row of Q (B, n) into ``out`` (B, n + 1, 4, 4)."""
    for b in range(Q.shape[0]):
        dh_frames(theta, d, cos_alpha, sin_alpha, a, revolute, base, Q[b], out[b])


@njit(inline="always")
def place_one(F, link, local, kind, half, p, rot, pos, lo, hi, o, ext):
    """World rotation, centre and AABB of primitive p (on ``F[link[p] + 1]`` at pose
    ``local[p]``) written to row o of ``rot``, ``pos``, ``lo``, ``hi`` (``ext`` (3,): kept
    for the callers, unused). No array views and no array handed to a helper: it runs once
    per primitive per step, and each view or array argument costs reference counting (a
    cart's 118 primitives placed in 40 us that way, 11 us this way: the same numbers)."""
    w = link[p] + 1
    for r in range(3):
        w0, w1, w2 = F[w, r, 0], F[w, r, 1], F[w, r, 2]
        for c in range(3):
            rot[o, r, c] = w0 * local[p, 0, c] + w1 * local[p, 1, c] + w2 * local[p, 2, c]
        pos[o, r] = w0 * local[p, 0, 3] + w1 * local[p, 1, 3] + w2 * local[p, 2, 3] + F[w, r, 3]
    e = extent(kind[p], (half[p, 0], half[p, 1], half[p, 2]),
               (rot[o, 0, 0], rot[o, 0, 1], rot[o, 0, 2], rot[o, 1, 0], rot[o, 1, 1],
                rot[o, 1, 2], rot[o, 2, 0], rot[o, 2, 1], rot[o, 2, 2]))
    for r in range(3):
        lo[o, r] = pos[o, r] - e[r]
        hi[o, r] = pos[o, r] + e[r]


@njit
def place_primitives(F, link, local, kind, half, rot, pos, lo, hi, offset):
    """World rotation, centre and AABB of a chain's m primitives, written to rows
    ``offset .. offset + m`` of ``rot`` (N, 3, 3), ``pos``, ``lo``, ``hi`` (N, 3).

    F (n + 1, 4, 4): frames; primitive p rides on ``F[link[p] + 1]`` at pose ``local[p]``.
    """
    ext = np.empty(3)
    for p in range(link.shape[0]):
        place_one(F, link, local, kind, half, p, rot, pos, lo, hi, offset + p, ext)


@njit(inline="always")
def add_normal_row(F, revolute, link, x, nrm, sign, out, row, col):
    """Add ``sign * n^T J_x`` to ``out[row, col:col + link + 1]``: x a world point fixed to
    ``link``, nrm a world direction (3-tuples or (3,) arrays); column j is
    ``n . (z_j x (x - o_j))`` for a revolute joint, ``n . z_j`` for a prismatic one (3.5),
    and joints after ``link`` add nothing. No array views: it runs in the per-pair loop."""
    for j in range(link + 1):
        z0 = F[j, 0, 2]
        z1 = F[j, 1, 2]
        z2 = F[j, 2, 2]
        if revolute[j]:
            r0 = x[0] - F[j, 0, 3]
            r1 = x[1] - F[j, 1, 3]
            r2 = x[2] - F[j, 2, 3]
            v = (nrm[0] * (z1 * r2 - z2 * r1) + nrm[1] * (z2 * r0 - z0 * r2)
                 + nrm[2] * (z0 * r1 - z1 * r0))
        else:
            v = nrm[0] * z0 + nrm[1] * z1 + nrm[2] * z2
        out[row, col + j] += sign * v


@njit
def eef_jacobian(F, revolute, eef, T, J):
    """End-effector pose ``T = F[n] @ eef`` (4, 4) and geometric Jacobian J (6, n)
    [linear; angular], world frame."""
    n = revolute.shape[0]
    for r in range(4):
        for c in range(4):
            T[r, c] = (F[n, r, 0] * eef[0, c] + F[n, r, 1] * eef[1, c]
                       + F[n, r, 2] * eef[2, c] + F[n, r, 3] * eef[3, c])
    for j in range(n):
        z0 = F[j, 0, 2]
        z1 = F[j, 1, 2]
        z2 = F[j, 2, 2]
        if revolute[j]:
            r0 = T[0, 3] - F[j, 0, 3]
            r1 = T[1, 3] - F[j, 1, 3]
            r2 = T[2, 3] - F[j, 2, 3]
            J[0, j] = z1 * r2 - z2 * r1
            J[1, j] = z2 * r0 - z0 * r2
            J[2, j] = z0 * r1 - z1 * r0
            J[3, j] = z0
            J[4, j] = z1
            J[5, j] = z2
        else:
            J[0, j] = z0
            J[1, j] = z1
            J[2, j] = z2
            J[3, j] = 0.0
            J[4, j] = 0.0
            J[5, j] = 0.0


@njit
def pose_task(F, revolute, eef, target, T, J, r, Jr):
    """Task (3.1) r (6,) = [p_e - p_tg; 1 - x_tg.x_e; 1 - y_tg.y_e; 1 - z_tg.z_e] and its
    Jacobian (3.2) Jr (6, n): row 3 + i is (a_tg,i x a_e,i)^T J_w. T (4, 4) and J (6, n)
    receive the end-effector pose and Jacobian."""
    eef_jacobian(F, revolute, eef, T, J)
    n = revolute.shape[0]
    for i in range(3):
        r[i] = T[i, 3] - target[i, 3]
        for j in range(n):
            Jr[i, j] = J[i, j]
    for i in range(3):
        # column i of the rotations: the x, y or z axis
        a0, a1, a2 = target[0, i], target[1, i], target[2, i]
        e0, e1, e2 = T[0, i], T[1, i], T[2, i]
        r[3 + i] = 1.0 - (a0 * e0 + a1 * e1 + a2 * e2)
        c0 = a1 * e2 - a2 * e1
        c1 = a2 * e0 - a0 * e2
        c2 = a0 * e1 - a1 * e0
        for j in range(n):
            Jr[3 + i, j] = c0 * J[3, j] + c1 * J[4, j] + c2 * J[5, j]

