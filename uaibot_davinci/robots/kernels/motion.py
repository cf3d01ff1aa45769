"""How a chain's primitives move along a straight joint path, and the per-pair bounds of the
path check (conservative advancement: ``sweep``).

These helpers are called, not inlined by numba (``@njit(inline="always")``): the per-pair
ones take numbers and tuples (no array, so a call costs no reference counting; chain_motion
takes arrays and runs once per arm), LLVM still inlines what is worth it when it links them
into their caller, and numba compiles each once instead of once per call site (inlined,
the path check's kernel took 3 s more to compile).
"""

from __future__ import annotations

import math

import numpy as np

from ..._numba import njit
from ...collision.kernels import support
from ...collision.types import BALL, BOX, CAPSULE, CYLINDER
from .bounds import check_target

@njit(internal=True)
def chain_motion(q, dq, dh_d, dh_a, revolute, F, arm_link, arm_local, arm_radius, kind, half,
                 c_arm, r_arm, v_arm, w_arm, acc, reach, radius):
    """How each of an arm's m primitives moves along the joint path q + t dq, t in [0, 1],
    seen from the frames F at q (the path check, ``sweep``): its centre ``c_arm`` (m, 3) and
    rotation ``r_arm`` (m, 3, 3) at q and ``radius`` (m,) of a ball about its centre that
    holds it; and, for the motion the joints i .. n - 1 give it (the motion relative to link
    i - 1; i = 0: the whole motion), the velocity of its centre ``v_arm[:, i]`` and its
    angular velocity ``w_arm[:, i]`` (m, n + 1, 3) per unit t, a bound ``acc[:, i]``
    (m, n + 1) on the second derivative of any of its points along the path and
    ``reach[:, i]`` on how far any of them moves (``kind``, ``half``: the primitives' types
    and sizes; ``arm_radius``: their reach from their link's frame). The tables may be wider
    than n + 1: only i <= n is written.

    With W_i^j = sum of |dq_k| over revolute joints i <= k < j and rho_j >= |a - o_j|:
    |a''| <= sum_{j >= i} |dq_j| (2 W_i^j rho_j + V_j) over revolute joints, + |dq_j| W_i^j
    over prismatic ones, V_j = sum_{k >= j} |dq_k| (rho_k, or 1 for a prismatic joint)."""
    n = q.shape[0]
    m = arm_link.shape[0]
    # an arm that does not move (dq = 0: no task) needs only its primitives' poses and
    # radii: every motion table is zero (what the sums below give)
    still = True
    for j in range(n):
        if dq[j] != 0.0:
            still = False
            break
    # per-joint prefix of the turning speeds and the links' lengths along the path
    scratch = np.empty(2 * n + 1)  # (one allocation, of the one signature the kernels use)
    w_pre = scratch[:n + 1]
    seg = scratch[n + 1:]
    w_pre[0] = 0.0
    for j in range(n):
        w_pre[j + 1] = w_pre[j] + (abs(dq[j]) if revolute[j] else 0.0)
        if revolute[j]:
            seg[j] = abs(dh_a[j]) + abs(dh_d[j])
        else:
            seg[j] = abs(dh_a[j]) + abs(dh_d[j] + q[j]) + abs(dq[j])
    for p in range(m):
        L = arm_link[p]
        W = F[L + 1]
        Lp = arm_local[p]
        for r in range(3):
            for c in range(3):
                r_arm[p, r, c] = W[r, 0] * Lp[0, c] + W[r, 1] * Lp[1, c] + W[r, 2] * Lp[2, c]
            c_arm[p, r] = W[r, 0] * Lp[0, 3] + W[r, 1] * Lp[1, 3] + W[r, 2] * Lp[2, 3] + W[r, 3]
        r_p = ball_radius(kind[p], half[p, 0], half[p, 1], half[p, 2])
        radius[p] = r_p
        for i in range(0 if still else L + 1, n + 1):   # joints after the link: no motion
            acc[p, i] = 0.0
            reach[p, i] = 0.0
            for r in range(3):
                v_arm[p, i, r] = 0.0
                w_arm[p, i, r] = 0.0
        if still:
            continue
        # rho_j >= |a - o_j| along the path for every point a of the primitive: the links'
        # lengths from joint j on (any configuration), or, tighter, the distance now plus
        # how far a can move about o_j along the path (|a' - o_j'| <= W_0^j rho_j + V_j)
        # (rho_any: those lengths, v_any: V_j; both suffixes over j = L .. 0, summed below)
        rho_any = arm_radius[p]
        v_any = 0.0
        v_suf = 0.0
        s1 = 0.0                       # suffix sums: acc[p, i] = s1 - W_0^i s2
        s2 = 0.0
        v0 = v1 = v2 = 0.0
        w0 = w1 = w2 = 0.0
        cp0, cp1, cp2 = c_arm[p, 0], c_arm[p, 1], c_arm[p, 2]   # (locals: not reloaded)
        for j in range(L, -1, -1):
            z0, z1, z2 = F[j, 0, 2], F[j, 1, 2], F[j, 2, 2]
            e0 = cp0 - F[j, 0, 3]
            e1 = cp1 - F[j, 1, 3]
            e2 = cp2 - F[j, 2, 3]
            s = abs(dq[j])
            rho_any += seg[j]
            v_any += s * (rho_any if revolute[j] else 1.0)
            rho = min(rho_any, math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) + r_p
                      + w_pre[j] * rho_any + v_any)
            if revolute[j]:
                v_suf += s * rho
                s1 += s * (2.0 * w_pre[j] * rho + v_suf)
                s2 += 2.0 * s * rho
                v0 += dq[j] * (z1 * e2 - z2 * e1)
                v1 += dq[j] * (z2 * e0 - z0 * e2)
                v2 += dq[j] * (z0 * e1 - z1 * e0)
                w0 += dq[j] * z0
                w1 += dq[j] * z1
                w2 += dq[j] * z2
            else:
                v_suf += s
                s1 += s * w_pre[j]
                s2 += s
                v0 += dq[j] * z0
                v1 += dq[j] * z1
                v2 += dq[j] * z2
            acc[p, j] = s1 - w_pre[j] * s2
            reach[p, j] = v_suf
            v_arm[p, j, 0], v_arm[p, j, 1], v_arm[p, j, 2] = v0, v1, v2
            w_arm[p, j, 0], w_arm[p, j, 1], w_arm[p, j, 2] = w0, w1, w2


#: A witness normal within this (sine of an angle) of a primitive's axis, or of the plane
#: normal to it, is also tried snapped onto it (the path check, ``sweep``).
SNAP = 1e-2


@njit(internal=True)
def world_support(kind, h, R, u0, u1, u2):
    """max over the centred primitive (type ``kind``, half sizes h, world rotation R, a
    row-major 9-tuple) of u . x for the world direction u: its local support at R^T u."""
    return support(kind, h, (R[0] * u0 + R[3] * u1 + R[6] * u2,
                             R[1] * u0 + R[4] * u1 + R[7] * u2,
                             R[2] * u0 + R[5] * u1 + R[8] * u2))


@njit(internal=True)
def sweep_gap(n, ca, va, wa, Ra, kind_a, ha, cb, vb, wb, Rb, kind_b, hb):
    """(sep(0), min(sep(0), sep(1))) along the unit direction n of two primitives (centres
    c, rotations R, half sizes h, moved by v and turned by w to first order over the path;
    all tuples): sep(t) = min of n . x over side a - max of n . x over side b, the
    primitives moved to first order (the path check, ``sweep``)."""
    n0, n1, n2 = n
    lo0 = n0 * ca[0] + n1 * ca[1] + n2 * ca[2]
    lo1 = lo0 + n0 * va[0] + n1 * va[1] + n2 * va[2]
    lo0 -= world_support(kind_a, ha, Ra, -n0, -n1, -n2)
    lo1 -= world_support(kind_a, ha, Ra, -(n0 + n1 * wa[2] - n2 * wa[1]),
                          -(n1 + n2 * wa[0] - n0 * wa[2]), -(n2 + n0 * wa[1] - n1 * wa[0]))
    hi0 = n0 * cb[0] + n1 * cb[1] + n2 * cb[2]
    hi1 = hi0 + n0 * vb[0] + n1 * vb[1] + n2 * vb[2]
    hi0 += world_support(kind_b, hb, Rb, n0, n1, n2)
    hi1 += world_support(kind_b, hb, Rb, n0 + n1 * wb[2] - n2 * wb[1],
                          n1 + n2 * wb[0] - n0 * wb[2], n2 + n0 * wb[1] - n1 * wb[0])
    return lo0 - hi0, min(lo0 - hi0, lo1 - hi1)


@njit(internal=True)
def snap_normal(n, Ra, kind_a, Rb, kind_b):
    """n (unit 3-tuple) made exactly parallel to a face normal it is within SNAP of, else
    exactly normal to the (at most two) edge directions it is nearly normal to: the frame
    axes of a box, the axis of a cylinder (a ball has none); R: row-major 9-tuples."""
    n0, n1, n2 = n
    # up to two directions n is nearly normal to, orthonormalised
    m = 0
    b00 = b01 = b02 = b10 = b11 = b12 = 0.0
    for side in range(2):
        R = Ra if side == 0 else Rb
        kd = kind_a if side == 0 else kind_b
        if kd == BALL:
            continue
        for k in range(3):
            if kd == CYLINDER and k < 2:
                continue
            e0, e1, e2 = R[k], R[3 + k], R[6 + k]
            c = n0 * e0 + n1 * e1 + n2 * e2
            if abs(c) > 1.0 - 0.5 * SNAP * SNAP and kd == BOX:
                sg = 1.0 if c > 0.0 else -1.0
                return sg * e0, sg * e1, sg * e2
            if abs(c) < SNAP and m < 2:
                if m == 1:
                    p = e0 * b00 + e1 * b01 + e2 * b02
                    e0, e1, e2 = e0 - p * b00, e1 - p * b01, e2 - p * b02
                r = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                if r < SNAP:
                    continue                       # parallel to the first: nothing new
                if m == 0:
                    b00, b01, b02 = e0 / r, e1 / r, e2 / r
                else:
                    b10, b11, b12 = e0 / r, e1 / r, e2 / r
                m += 1
    if m == 0:
        return n0, n1, n2
    c = n0 * b00 + n1 * b01 + n2 * b02
    n0, n1, n2 = n0 - c * b00, n1 - c * b01, n2 - c * b02
    if m == 2:
        c = n0 * b10 + n1 * b11 + n2 * b12
        n0, n1, n2 = n0 - c * b10, n1 - c * b11, n2 - c * b12
    r = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    return n0 / r, n1 / r, n2 / r


@njit(internal=True)
def pair_bound(nrm, ca, Ra, va, wa, kind_a, ha, cb, Rb, vb, wb, kind_b, hb, acc, enough):
    """(gap now, lower bound along the path) of primitive a against primitive b (centres,
    rotations, velocities, half sizes: tuples; ``acc``: both sides' acceleration bounds
    summed) along the unit normal ``nrm`` and, unless that bound is already ``enough``,
    along that normal snapped to the faces and edges it nearly is (the better of the two):
    the witness normal is certified less well than the distance (by about sqrt(gap / d)),
    and a face or an edge turns that error into a loss of the gap."""
    now, sep = sweep_gap(nrm, ca, va, wa, Ra, kind_a, ha, cb, vb, wb, Rb, kind_b, hb)
    if sep - 0.5 * acc >= enough:
        return now, sep - 0.5 * acc
    snapped = snap_normal(nrm, Ra, kind_a, Rb, kind_b)
    if snapped[0] != nrm[0] or snapped[1] != nrm[1] or snapped[2] != nrm[2]:
        now2, sep2 = sweep_gap(snapped, ca, va, wa, Ra, kind_a, ha, cb, vb, wb, Rb, kind_b,
                                hb)
        now, sep = max(now, now2), max(sep, sep2)
    return now, sep - 0.5 * acc


@njit(internal=True)
def apart_bound(mu2, ca, ra, cb, rb):
    """A lower bound of the distance of a pair the broad phase pruned: its AABBs were at
    least mu apart (``mu2`` = mu^2), and the balls of radii ra, rb about its centres ca, cb
    (3-tuples) that hold each primitive are as far apart as they are."""
    e0 = ca[0] - cb[0]
    e1 = ca[1] - cb[1]
    e2 = ca[2] - cb[2]
    return max(math.sqrt(mu2), math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) - ra - rb)


@njit(internal=True)
def ball_radius(kind, h0, h1, h2):
    """Radius of a ball about a primitive's centre that holds it (packed half sizes h)."""
    if kind == BOX:
        return math.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
    if kind == CYLINDER:
        return math.sqrt(h0 * h0 + h2 * h2)
    if kind == CAPSULE:
        return h0 + h2
    return h0


@njit(internal=True)
def max_of(x):
    """The largest entry of x (k,), 0 if none is larger."""
    out = 0.0
    for v in x:
        if v > out:
            out = v
    return out


@njit(internal=True)
def enough_bound(d_safe, d_ref, slack, path_slack):
    """A bound that certifies a pair's path at once (:func:`path_target` without the bound
    of a recovering pair, which needs both normals: inf)."""
    target = check_target(d_safe, d_ref, slack)
    return np.inf if target < d_safe - slack else target - path_slack


@njit(internal=True)
def path_target(d_safe, d_ref, slack, path_slack, now):
    """What a pair's bound along a path must keep: its step's target (:func:`check_target`)
    less ``path_slack``; a pair already closer than d_safe - slack where the step starts
    keeps at least its own bound ``now`` at the path's start (an overlap's depth is an
    estimate: its bound along one direction may be lower)."""
    target = check_target(d_safe, d_ref, slack)
    if target < d_safe - slack:
        target = min(target, now)
    return target - path_slack
