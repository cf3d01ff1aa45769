"""Compiled per-step kernels of a chain: frames, primitive world poses, point-Jacobian rows.

Plain loops over joints and primitives (see ``_numba``); the public methods of
:class:`~.chain.DHChain` and :class:`~.manipulator.Manipulator` check their input and call these.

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

from .._numba import njit
from ..collision.kernels import aabb_extent, pair_distance, pair_distance_at, support
from ..collision.types import BALL, BOX, CYLINDER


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
    ``local[p]``) written to row o of ``rot``, ``pos``, ``lo``, ``hi``; ``ext`` (3,) work."""
    W = F[link[p] + 1]
    L = local[p]
    for r in range(3):
        for c in range(3):
            rot[o, r, c] = W[r, 0] * L[0, c] + W[r, 1] * L[1, c] + W[r, 2] * L[2, c]
        pos[o, r] = W[r, 0] * L[0, 3] + W[r, 1] * L[1, 3] + W[r, 2] * L[2, 3] + W[r, 3]
    aabb_extent(kind[p], half[p], rot[o], ext)
    for r in range(3):
        lo[o, r] = pos[o, r] - ext[r]
        hi[o, r] = pos[o, r] + ext[r]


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


#: A pair counts as violated (and gets the recovery speed) below d_safe - this, m.
RECOVERY_BAND = 1e-4


@njit
def collision_bound(gain, d_safe, dist, v_min, v_max):
    """Right-hand side h of the collision row -J qdot <= h of a pair at ``dist`` (signed,
    m): the thesis's damper h = gain (dist - d_safe) (3.8)-(3.9) while the pair keeps
    d_safe; for a violated pair (dist < d_safe - RECOVERY_BAND: too close, or inside) the
    row demands recovery, dist' >= gain (d_safe - dist) clipped to [v_min, v_max] m/s, so an
    arm that starts inside an obstacle, or was pushed in, gets out in finite time and at a
    bounded speed."""
    h = gain * (dist - d_safe)
    if dist < d_safe - RECOVERY_BAND:
        h = -min(max(-h, v_min), v_max)
    return h


@njit
def collision_bounds(gain, d_safe, dist, v_min, v_max, out):
    """:func:`collision_bound` of every distance of ``dist`` (k,) into ``out`` (k,)."""
    for i in range(dist.shape[0]):
        out[i] = collision_bound(gain, d_safe, dist[i], v_min, v_max)


@njit
def check_target(d_safe, d_ref, slack):
    """The distance a pair must keep at the end of a step: d_safe - slack, or, for a pair
    already closer than that where the step starts (``d_ref``), d_ref itself (no worse; a
    fixed floor, so that no pair can creep down by slack step after step). The check
    compares it as :func:`check_margin` says."""
    floor = d_safe - slack
    return floor if d_ref >= floor else d_ref


@njit(inline="always")
def check_margin(dist, gap, d_safe, d_ref, slack):
    """How far a pair at ``dist`` (certified to ``gap``) ends above its step's target
    (:func:`check_target`). Against the floor d_safe - slack the certified lower bound dist -
    gap counts, so that a clear pair's true distance never ends a step below the floor and
    the floor cannot creep down by the distances' tolerance step after step; a pair already
    closer where the step starts (``d_ref``) must end no worse than it was measured there,
    and is compared as it was measured."""
    target = check_target(d_safe, d_ref, slack)
    if target < d_safe - slack or not gap < np.inf:
        return dist - target
    return dist - gap - target


@njit
def check_targets(d_safe, d_ref, slack, out):
    """:func:`check_target` of every pair: d_safe (k,), d_ref (k,) into ``out`` (k,)."""
    for i in range(d_safe.shape[0]):
        out[i] = check_target(d_safe[i], d_ref[i], slack)


#: Columns of a distance row in the per-step output (``fout``): distance, certified gap, the
#: witness point on the arm, on the other side, the normal, then the arm's Jacobian row (n)
#: and the other arm's block (n_other).
COL_DIST, COL_GAP, COL_POINT_A, COL_POINT_B, COL_NORMAL, COL_JAC = 0, 1, 2, 5, 8, 11
#: Columns of the integer output (``iout``): candidate index, iterations, converged, intersecting.
ICOL_CAND, ICOL_ITER, ICOL_CONV, ICOL_INTER = 0, 1, 2, 3
#: ... then the pair's labels: the arm's link and primitive index, the other side's link and
#: index (``cand_labels``).
ICOL_LABELS = 4


@njit(inline="always")
def aabb_gap2(lo, hi, a, b):
    """Squared distance between the AABBs of pool rows a and b (0 when they overlap): the
    broad phase's lower bound of the pair's distance."""
    g2 = 0.0
    for r in range(3):
        g = max(lo[a, r] - hi[b, r], lo[b, r] - hi[a, r], 0.0)
        g2 += g * g
    return g2


@njit(inline="always")
def body_bounds(lo, hi, body, p0, p1, body_lo, body_hi, b0, b1):
    """The AABB of bodies b0 .. b1 (``body_lo``, ``body_hi`` rows): the union of the AABBs
    of pool rows p0 .. p1 (row p belongs to body ``body[p]``)."""
    for b in range(b0, b1):
        for r in range(3):
            body_lo[b, r] = np.inf
            body_hi[b, r] = -np.inf
    for p in range(p0, p1):
        b = body[p]
        for r in range(3):
            if lo[p, r] < body_lo[b, r]:
                body_lo[b, r] = lo[p, r]
            if hi[p, r] > body_hi[b, r]:
                body_hi[b, r] = hi[p, r]


@njit(inline="always")
def prune_group(g, grp_start, warm_ran, d_cand):
    """Every candidate of group g pruned: no warm start next time, distance inf."""
    for c in range(grp_start[g], grp_start[g + 1]):
        warm_ran[c] = False
        d_cand[c] = np.inf


@njit
def distance_rows_step(cand_a, cand_b, cand_mu2, cand_fam, cand_self_link, cand_other,
                       cand_other_link, cand_labels, body, body_lo, body_hi, grp_start, grp_a,
                       grp_b, grp_mu2, arm_link, arm_local, kind, half, rot, pos, lo, hi, F,
                       revolute, F_others, rev_others, warm_last, warm_next, warm_ran, tol,
                       max_iter, fout, iout, fam_count, fam_min, fam_rows, fam_gain, fam_dsafe,
                       fam_vrec, C, bu, bl, sense, d_cand, d_ref, cand_dsafe, slack):
    """Broad phase, narrow phase and distance rows of one step; returns ``(k, rows, worst,
    short)``: the pairs measured, the constraint rows written, and the check below.

    Candidates c (P of them, stored family by family) pair the arm's primitive
    ``cand_a[c]`` with the pool primitive ``cand_b[c]`` (pool: ``kind``, ``half``, ``rot``,
    ``pos``, AABBs ``lo``/``hi``; the arm's own primitives first, placed here from F:
    primitive p rides on link ``arm_link[p]`` at pose ``arm_local[p]``). They come in groups
    g (candidates ``grp_start[g] .. grp_start[g + 1]``, one family) of one pair of bodies
    ``grp_a[g]``, ``grp_b[g]`` (pool row p belongs to body ``body[p]``: a link, or a static
    primitive; ``body_lo``, ``body_hi`` receive the bodies' AABBs): a group whose bodies'
    AABBs are ``grp_mu2`` = mu^2 apart is pruned whole, exactly as its pairs would be. For
    every candidate whose AABBs are closer than its family's mu (``cand_mu2`` = mu^2):

    1. alternating projections, warm-started from the pair's witness point of the last step
       predicted with its last change (``warm_*``, kept in the arm primitive's own frame);
    2. its row n^T (J_xa - J_xb), n the unit vector from the other witness point to the
       arm's (3.4): J_xb is the arm's own for a self pair (``cand_self_link`` >= 0), zero for
       a static obstacle; for another arm (``cand_other`` >= 0) -n^T J_xb goes to that arm's
       block.

    Row i is written to ``fout[i]`` = [dist, gap, point_a (3), point_b (3), normal (3),
    jac (n), jac_other (n_other)] and ``iout[i]`` = [candidate, iterations, converged,
    intersecting, its four labels ``cand_labels[:, c]``] (columns ``COL_*``, ``ICOL_*``); ``fam_count`` and ``fam_min`` receive rows and closest distance per family.

    For a family f with ``fam_rows[f]`` the pair's collision row (3.8)-(3.9) is also written
    straight into the QP's arrays: ``C[j] = -jac`` and ``bu[n + j]`` = :func:`collision_bound`
    of the family's gain, d_safe and recovery speeds ``fam_vrec[f]`` = (v_min, v_max), ``bl[n + j] = -1e30`` (no lower bound), ``sense[n + j] = 0`` (an
    inequality), j = 0, 1, ... (the first n entries
    of ``bu``, ``bl`` are the simple bounds; the other arms are held still: a cart's arms
    moving together are :func:`cart_rows_step`'s).

    ``d_cand`` (P,) receives every candidate's distance (inf where pruned). The check of the
    guarantee (``control.guarantee``): a candidate with a finite ``cand_dsafe`` has the target
    :func:`check_target` (``d_ref``: its distance where the step starts); ``worst`` is the
    smallest distance - target, ``short`` how many are below their target.
    """
    n = revolute.shape[0]
    n_other = rev_others.shape[1]
    # the arm's own primitives at F (pool rows 0 .. m; kind and half are the pool's)
    place_primitives(F, arm_link, arm_local, kind, half, rot, pos, lo, hi, 0)
    body_bounds(lo, hi, body, 0, body.shape[0], body_lo, body_hi, 0, body_lo.shape[0])
    fam_count[:] = 0
    fam_min[:] = np.inf
    k = 0
    nr = 0
    worst = np.inf
    short = 0
    for g in range(grp_a.shape[0]):
        if aabb_gap2(body_lo, body_hi, grp_a[g], grp_b[g]) >= grp_mu2[g]:
            prune_group(g, grp_start, warm_ran, d_cand)
            continue
        for c in range(grp_start[g], grp_start[g + 1]):
            a = cand_a[c]
            b = cand_b[c]
            if aabb_gap2(lo, hi, a, b) >= cand_mu2[c]:
                warm_ran[c] = False
                d_cand[c] = np.inf
                continue
            # the pair's distance, its outputs and its row n^T (J_xa - J_xb) (3.4), written
            # out here and in cart_rows_step: an inlined helper taking these arrays costs
            # reference counting per pair (measured: 20 % of this kernel)
            f = cand_fam[c]
            dist, gap, it, conv, inter, pa, pb, nrm, ua = pair_distance_at(
                kind, half, rot, pos, a, b, warm_next, c, warm_ran[c], tol, max_iter)
            for r in range(3):
                step = ua[r] - warm_last[c, r] if warm_ran[c] else 0.0
                warm_last[c, r] = ua[r]
                warm_next[c, r] = ua[r] + step
            warm_ran[c] = True
            d_cand[c] = dist
            if cand_dsafe[c] < np.inf:
                margin = check_margin(dist, gap, cand_dsafe[c], d_ref[c], slack)
                if margin < worst:
                    worst = margin
                if margin < 0.0:
                    short += 1
            fout[k, COL_DIST] = dist
            fout[k, COL_GAP] = gap
            for r in range(3):
                fout[k, COL_POINT_A + r] = pa[r]
                fout[k, COL_POINT_B + r] = pb[r]
                fout[k, COL_NORMAL + r] = nrm[r]
            for j in range(n + n_other):
                fout[k, COL_JAC + j] = 0.0
            add_normal_row(F, revolute, arm_link[a], pa, nrm, 1.0, fout, k, COL_JAC)
            if cand_self_link[c] >= 0:
                add_normal_row(F, revolute, cand_self_link[c], pb, nrm, -1.0, fout, k, COL_JAC)
            iout[k, ICOL_CAND] = c
            iout[k, ICOL_ITER] = it
            iout[k, ICOL_CONV] = 1 if conv else 0
            iout[k, ICOL_INTER] = 1 if inter else 0
            for r in range(4):
                iout[k, ICOL_LABELS + r] = cand_labels[r, c]
            fam_count[f] += 1
            if dist < fam_min[f]:
                fam_min[f] = dist
            o = cand_other[c]
            if o >= 0:       # the other arm's block
                add_normal_row(F_others[o], rev_others[o], cand_other_link[c], pb, nrm, -1.0,
                               fout, k, COL_JAC + n)
            if fam_rows[f]:
                for j in range(n):
                    C[nr, j] = -fout[k, COL_JAC + j]
                bu[n + nr] = collision_bound(fam_gain[f], fam_dsafe[f], dist, fam_vrec[f, 0],
                                             fam_vrec[f, 1])
                bl[n + nr] = -1e30
                sense[n + nr] = 0
                nr += 1
            k += 1
    return k, nr, worst, short


@njit
def frames_rows_step(theta, d, cos_alpha, sin_alpha, a, base, q, cand_a, cand_b, cand_mu2,
                     cand_fam, cand_self_link, cand_other, cand_other_link, cand_labels, body,
                     body_lo, body_hi, grp_start, grp_a, grp_b, grp_mu2, arm_link, arm_local,
                     kind, half, rot, pos, lo, hi, F, revolute, F_others,
                     rev_others, warm_last, warm_next, warm_ran, tol, max_iter, fout, iout,
                     fam_count, fam_min, fam_rows, fam_gain, fam_dsafe, fam_vrec, C, bu, bl,
                     sense, d_cand, d_ref, cand_dsafe, slack, sweep_dq, arm_radius, pool_v,
                     pool_w, pool_acc, pool_reach, pool_radius, pool_scale, path_slack,
                     row_of):
    """:func:`dh_frames` of q into F, then :func:`distance_rows_step` there (the guarantee's
    check at the step's end: its kinematics and distances in one call); returns its
    ``(k, rows, worst, short)`` and then, when ``sweep_dq`` (n,) is given (else (0,)), the
    :func:`sweep_margin` ``(worst, short)`` of the path q + t sweep_dq from the pairs just
    measured (the step's path, walked backwards from its end), else ``(inf, 0)``."""
    dh_frames(theta, d, cos_alpha, sin_alpha, a, revolute, base, q, F)
    k, nr, worst, short = distance_rows_step(
        cand_a, cand_b, cand_mu2, cand_fam, cand_self_link, cand_other, cand_other_link,
        cand_labels, body, body_lo, body_hi, grp_start, grp_a, grp_b, grp_mu2, arm_link,
        arm_local, kind, half, rot, pos, lo, hi, F, revolute, F_others, rev_others, warm_last,
        warm_next, warm_ran, tol, max_iter, fout, iout, fam_count, fam_min, fam_rows, fam_gain,
        fam_dsafe, fam_vrec, C, bu, bl, sense, d_cand, d_ref, cand_dsafe, slack)
    sw_worst, sw_short = np.inf, 0
    if sweep_dq.shape[0] > 0:
        sw_worst, sw_short = sweep_margin(
            q, sweep_dq, d, a, revolute, F, arm_link, arm_local, arm_radius, kind, half, rot,
            pos, pool_v, pool_w, pool_acc, pool_reach, pool_radius, pool_scale, cand_a, cand_b,
            cand_self_link,
            cand_mu2, cand_dsafe, d_ref, slack, path_slack, d_cand, iout[:k, ICOL_CAND],
            fout[:k, COL_NORMAL:COL_NORMAL + 3], fout[:k, COL_GAP], row_of)
    return k, nr, worst, short, sw_worst, sw_short


@njit
def cart_rows_step(theta, d, cos_alpha, sin_alpha, a, revolute, base, q, n_joints, arm_link,
                   arm_local, n_prims, pool_start, kind, half, rot, pos, lo, hi, copy_dst,
                   copy_src, copy_len, body, body_lo, body_hi, grp_range, grp_start, grp_a,
                   grp_b, grp_mu2, cand_start, cand_a, cand_b, cand_mu2, cand_fam,
                   cand_self_link, cand_other_arm, cand_other_link, cand_labels, warm_last,
                   warm_next, warm_ran, tol, max_iter, F, fout, iout, fam_count, fam_min,
                   fam_rows, fam_gain, fam_dsafe, fam_vrec, C, C_other, row_arm, row_other,
                   row_key, bu, bl, sense, d_cand, d_ref, cand_dsafe, slack, measured, rows,
                   worst, short):
    """:func:`distance_rows_step` of K arms at once (a cart), each with its own engine, in
    one call: every arm's frames and primitives once, each engine's candidates, and the
    collision rows of all arms in one stacked block with both arms' columns.

    Per arm k (arrays padded to the largest arm): DH tables ``theta`` ... ``revolute``
    (K, n_max), ``base`` (K, 4, 4), configuration ``q`` (K, n_max) of ``n_joints[k]``
    joints, its primitives ``arm_link``, ``arm_local`` (K, m_max, ...) of ``n_prims[k]``.
    ``F`` (K, n_max + 1, 4, 4) receives the frames. The pool holds each engine's own pool
    from ``pool_start[k]`` (its arm's primitives first, as for one engine); the other arms'
    primitives in it are copied from their own engines' rows (``copy_src`` -> ``copy_dst``,
    ``copy_len`` rows each), so every arm is placed once. Bodies and groups as for one
    engine, numbered over the cart (engine k's groups: ``grp_range[k] .. grp_range[k + 1]``).

    Candidates ``cand_start[k] .. cand_start[k + 1]`` are engine k's, with pool rows and
    families numbered over the cart; ``cand_other_arm`` is the other arm (-1 none). Row i of
    ``fout`` / ``iout`` (P, ...) is engine k's row i - cand_start[k] (``iout``'s candidate
    index is the engine's own), the other arm's block from column ``COL_JAC + n_k``.
    Collision rows go, engine after engine, to ``C`` (rows, n_max): -J of the row's arm
    (``row_arm``, its first n_k columns), ``C_other`` (rows, n_max): the other arm's block
    (arm ``row_other``, -1 none), ``row_key``: its candidate (the same pair from step to
    step), and ``bu``, ``bl``, ``sense`` (rows,) (a source of rows of
    several arms: ``control.stacked``). Per arm: ``measured`` pairs, ``rows`` written, the
    check's ``worst`` and ``short`` (see :func:`distance_rows_step`).
    """
    K = n_joints.shape[0]
    for k in range(K):
        nk = n_joints[k]
        p0 = pool_start[k]
        dh_frames(theta[k, :nk], d[k, :nk], cos_alpha[k, :nk], sin_alpha[k, :nk], a[k, :nk],
                  revolute[k, :nk], base[k], q[k, :nk], F[k])
        place_primitives(F[k], arm_link[k, :n_prims[k]], arm_local[k], kind[p0:], half[p0:],
                         rot, pos, lo, hi, p0)
    for s in range(copy_dst.shape[0]):
        for i in range(copy_len[s]):
            dst = copy_dst[s] + i
            src = copy_src[s] + i
            for r in range(3):
                pos[dst, r] = pos[src, r]
                lo[dst, r] = lo[src, r]
                hi[dst, r] = hi[src, r]
                for c in range(3):
                    rot[dst, r, c] = rot[src, r, c]
    body_bounds(lo, hi, body, 0, body.shape[0], body_lo, body_hi, 0, body_lo.shape[0])
    fam_count[:] = 0
    fam_min[:] = np.inf
    nr = 0
    for k in range(K):
        nk = n_joints[k]
        p0 = pool_start[k]
        c0 = cand_start[k]
        Fk = F[k]
        rev = revolute[k, :nk]
        row = c0
        rows_before = nr
        wk = np.inf
        sk = 0
        # the other arm of the group's family, and its views (made when it changes, never
        # per pair: each view costs reference counting)
        o_cur = -1
        Fo = F[0]
        rev_o = revolute[0, :n_joints[0]]
        for g in range(grp_range[k], grp_range[k + 1]):
            if aabb_gap2(body_lo, body_hi, grp_a[g], grp_b[g]) >= grp_mu2[g]:
                prune_group(g, grp_start, warm_ran, d_cand)
                continue
            for c in range(grp_start[g], grp_start[g + 1]):
                pa_ = cand_a[c]
                pb_ = cand_b[c]
                if aabb_gap2(lo, hi, pa_, pb_) >= cand_mu2[c]:
                    warm_ran[c] = False
                    d_cand[c] = np.inf
                    continue
                # as in distance_rows_step (written out: see there)
                f = cand_fam[c]
                dist, gap, it, conv, inter, pa, pb, nrm, ua = pair_distance_at(
                    kind, half, rot, pos, pa_, pb_, warm_next, c, warm_ran[c], tol, max_iter)
                for r in range(3):
                    step = ua[r] - warm_last[c, r] if warm_ran[c] else 0.0
                    warm_last[c, r] = ua[r]
                    warm_next[c, r] = ua[r] + step
                warm_ran[c] = True
                d_cand[c] = dist
                margin = np.inf
                if cand_dsafe[c] < np.inf:
                    margin = check_margin(dist, gap, cand_dsafe[c], d_ref[c], slack)
                fout[row, COL_DIST] = dist
                fout[row, COL_GAP] = gap
                for r in range(3):
                    fout[row, COL_POINT_A + r] = pa[r]
                    fout[row, COL_POINT_B + r] = pb[r]
                    fout[row, COL_NORMAL + r] = nrm[r]
                for j in range(fout.shape[1] - COL_JAC):
                    fout[row, COL_JAC + j] = 0.0
                add_normal_row(Fk, rev, arm_link[k, pa_ - p0], pa, nrm, 1.0, fout, row, COL_JAC)
                if cand_self_link[c] >= 0:
                    add_normal_row(Fk, rev, cand_self_link[c], pb, nrm, -1.0, fout, row, COL_JAC)
                iout[row, ICOL_CAND] = c - c0
                iout[row, ICOL_ITER] = it
                iout[row, ICOL_CONV] = 1 if conv else 0
                iout[row, ICOL_INTER] = 1 if inter else 0
                for r in range(4):
                    iout[row, ICOL_LABELS + r] = cand_labels[r, c]
                fam_count[f] += 1
                if dist < fam_min[f]:
                    fam_min[f] = dist
                if margin < wk:
                    wk = margin
                if margin < 0.0:
                    sk += 1
                o = cand_other_arm[c]
                if o >= 0:       # the other arm's block
                    if o != o_cur:
                        o_cur = o
                        Fo = F[o]
                        rev_o = revolute[o, :n_joints[o]]
                    add_normal_row(Fo, rev_o, cand_other_link[c], pb, nrm, -1.0, fout, row,
                                   COL_JAC + nk)
                if fam_rows[f]:
                    for j in range(nk):
                        C[nr, j] = -fout[row, COL_JAC + j]
                    row_arm[nr] = k
                    row_other[nr] = o
                    row_key[nr] = c
                    if o >= 0:
                        for j in range(n_joints[o]):
                            C_other[nr, j] = -fout[row, COL_JAC + nk + j]
                    bu[nr] = collision_bound(fam_gain[f], fam_dsafe[f], dist, fam_vrec[f, 0],
                                             fam_vrec[f, 1])
                    bl[nr] = -1e30
                    sense[nr] = 0
                    nr += 1
                row += 1
        measured[k] = row - c0
        rows[k] = nr - rows_before
        worst[k] = wk
        short[k] = sk


@njit(inline="always")
def _measure(c, K, prims, kind, half, rot, pos, o_kind, o_half, o_rot, o_pos, warm, has_warm,
             tol, max_iter, pa, pb, nrm, ua):
    """Distance of candidate c (arm primitive c // K against obstacle c % K) of
    :func:`min_distance_batch`, warm-started from and updating its witness point."""
    i = c // K
    j = c - i * K
    pr = prims[i]
    dist, gap, it, conv, inter = pair_distance(
        kind[pr], half[pr], rot[i], pos[i], o_kind[j], o_half[j], o_rot[j], o_pos[j], warm[c],
        has_warm[c], tol, max_iter, pa, pb, nrm, ua)
    for r in range(3):
        warm[c, r] = ua[r]
    has_warm[c] = True
    return dist


@njit
def min_distance_batch(Q, theta, d, cos_alpha, sin_alpha, a, revolute, base, link, local, kind,
                       half, prims, o_kind, o_half, o_rot, o_pos, o_lo, o_hi, allowed, max_dist,
                       tol, max_iter, best, exact):
    """Minimum distance between the arm primitives ``prims`` (p,) and the obstacles (K, packed
    ``o_*`` with AABBs ``o_lo``/``o_hi``) for every configuration Q (B, n), written to
    ``best`` (B,) (inf where no allowed pair's AABBs come within ``max_dist``).

    Branch and bound per configuration: the AABB distance is a lower bound of each pair's
    distance, so the exact (alternating projections) distance is computed only for pairs
    whose bound is below the best distance so far, starting from the pair that was closest
    in the previous configuration (or the one with the smallest bound); every pair whose
    AABBs overlap is measured (its signed distance can be negative). A pair is warm-started from its witness point in the previous configuration (the
    grid moves little from cell to cell). ``exact`` (1,) counts the exact distances.
    """
    B = Q.shape[0]
    n = Q.shape[1]
    p = prims.shape[0]
    K = o_kind.shape[0]
    F = np.empty((n + 1, 4, 4))
    rot = np.empty((p, 3, 3))
    pos = np.empty((p, 3))
    lo = np.empty((p, 3))
    hi = np.empty((p, 3))
    ext = np.empty(3)
    lb = np.empty(p * K)
    warm = np.zeros((p * K, 3))
    has_warm = np.zeros(p * K, dtype=np.bool_)
    pa = np.empty(3)
    pb = np.empty(3)
    nrm = np.empty(3)
    ua = np.empty(3)
    md2 = max_dist * max_dist
    last_best = -1
    for bq in range(B):
        dh_frames(theta, d, cos_alpha, sin_alpha, a, revolute, base, Q[bq], F)
        for i in range(p):
            place_one(F, link, local, kind, half, prims[i], rot, pos, lo, hi, i, ext)
        # lower bounds of every allowed pair (inf: pruned)
        for i in range(p):
            for j in range(K):
                g2 = np.inf
                if allowed[i, j]:
                    g2 = 0.0
                    for r in range(3):
                        g = max(lo[i, r] - o_hi[j, r], o_lo[j, r] - hi[i, r], 0.0)
                        g2 += g * g
                    if g2 >= md2:
                        g2 = np.inf
                lb[i * K + j] = g2
        # start from the pair that was closest in the previous configuration (the grid
        # moves little from cell to cell), then measure only the pairs that can beat it
        b = np.inf
        first = last_best
        if first < 0 or lb[first] == np.inf:
            first = -1
            for c in range(p * K):
                if lb[c] < np.inf and (first < 0 or lb[c] < lb[first]):
                    first = c
        if first >= 0:
            b = _measure(first, K, prims, kind, half, rot, pos, o_kind, o_half, o_rot, o_pos,
                         warm, has_warm, tol, max_iter, pa, pb, nrm, ua)
            exact[0] += 1
            last_best = first
            for c in range(p * K):
                # the AABB distance bounds a pair's distance from below, but an overlap's
                # signed distance is negative: pairs whose AABBs overlap are all measured
                if c == first or lb[c] == np.inf or (lb[c] > 0.0 and math.sqrt(lb[c]) >= b):
                    continue
                dc = _measure(c, K, prims, kind, half, rot, pos, o_kind, o_half, o_rot, o_pos,
                              warm, has_warm, tol, max_iter, pa, pb, nrm, ua)
                exact[0] += 1
                if dc < b:
                    b = dc
                    last_best = c
        best[bq] = b


@njit
def sweep_margin(q, dq, dh_d, dh_a, revolute, F, arm_link, arm_local, arm_radius, kind, half,
                 rot, pos, pool_v, pool_w, pool_acc, pool_reach, pool_radius, pool_scale,
                 cand_a, cand_b, cand_self_link, cand_mu2, cand_dsafe, d_ref, slack,
                 path_slack, d_cand, row_cand, row_normal, row_gap, row_of):
    """Certified lower bound of every checked pair's distance along a straight joint path,
    minus its target: returns ``(worst, short)``, the smallest margin of the pairs it had to
    bound closely (inf: every pair cleared at once) and how many pairs may come below their
    target somewhere on the path (conservative advancement, docs/method.md).

    The path starts at q (n,), where the arm's frames are F (n + 1, 4, 4) and the pairs were
    measured (``d_cand`` (P,) per candidate, inf where pruned; rows ``row_cand`` (k,) with
    unit normals ``row_normal`` (k, 3) from the other side to the arm and certified gaps
    ``row_gap`` (k,)), and moves the joints
    by ``dq`` (n,) (q + t dq, t in [0, 1]). The other side of a pair that is not the arm's
    own is pool row ``cand_b``: it moves by ``pool_scale`` times ``pool_v`` (N, 3) and turns
    by ``pool_scale`` times ``pool_w`` (N, 3) (rad) over the path, its points accelerating
    by at most ``pool_scale^2 pool_acc`` (N,) and moving at most ``|pool_scale| pool_reach``
    (N,) (all zero for a still obstacle; the scale: the path's share of the obstacle's
    step, negative when the path runs back in time); ``pool_radius`` (N,): a ball about
    each pool row's centre that holds it. A pair with a finite
    ``cand_dsafe`` (P,) must keep its step's target :func:`check_target` (``d_ref`` (P,): its
    distance where the step starts; a pair already closer than that keeps at least its own
    bound here, and one more than RECOVERY_BAND closer, recovering from an overlap, is held
    to "no worse" at the step's ends only) less ``path_slack``; the others are not checked.

    For a point a of an arm primitive on link L the path's velocity is
    a' = sum_j dq_j z_j x (a - o_j) (revolute; z_j for prismatic) and, with
    W_j = sum_{revolute k < j} |dq_k| and rho_j >= |a - o_j| along the path,
    |a''| <= A = sum_{revolute j} |dq_j| (2 W_j rho_j + V_j) + sum_{prismatic j} |dq_j| W_j,
    V_j = sum_{k >= j} |dq_k| (rho_k or 1) (so |a'| <= V_0). A measured pair with normal n
    then keeps, for every t, d(t) >= sep_n(t) >= min(sep_n^lin(0), sep_n^lin(1)) - (A_a +
    A_b) / 2: sep_n is the support-function gap of both primitives along n, which bounds
    the signed distance from below for any unit n, and sep_n^lin, the gap of the primitives
    moved to first order (concave in t: a minimum of affine functions), lies above its chord.
    A pruned pair's AABBs were at least mu apart, and the balls that hold its primitives as
    far as they are: d(t) >= max(mu, ball gap) - V_a - V_b.
    """
    n = q.shape[0]
    m = arm_link.shape[0]
    P = cand_a.shape[0]
    c_arm = np.empty((m, 3))
    r_arm = np.empty((m, 3, 3))
    v_arm = np.empty((m, n + 1, 3))
    w_arm = np.empty((m, n + 1, 3))
    acc = np.empty((m, n + 1))
    reach = np.empty((m, n + 1))
    rad = np.empty(m)
    chain_motion(q, dq, dh_d, dh_a, revolute, F, arm_link, arm_local, arm_radius, kind[:m],
                 half[:m], c_arm, r_arm, v_arm, w_arm, acc, reach, rad)
    for c in range(P):
        row_of[c] = -1
    for i in range(row_cand.shape[0]):
        row_of[row_cand[i]] = i
    # how far any point of either side of any pair can move: a pruned pair farther apart
    # than that needs no more
    far = 0.0
    for p in range(m):
        far = max(far, reach[p, 0])
    far = 2.0 * far + abs(pool_scale) * _max_of(pool_reach)
    worst = np.inf
    short = 0
    # (no array is passed to a helper in this loop: tuples and numbers only)
    for c in range(P):
        if cand_dsafe[c] == np.inf or d_ref[c] < cand_dsafe[c] - slack - RECOVERY_BAND:
            continue          # not checked; or recovering from deep, held at the ends only
        if d_cand[c] == np.inf:
            need = _path_target(cand_dsafe[c], d_ref[c], slack, path_slack, np.inf) + far
            if need <= 0.0 or need * need <= cand_mu2[c]:
                continue
        a = cand_a[c]
        b = cand_b[c]
        own = cand_self_link[c] >= 0          # the other side is the arm's primitive b
        # which motion each side makes: a self pair is seen from its lower link (the joints
        # up to it move both sides alike, and a distance does not change with a rigid
        # motion of both): the other side moves by the joints after it (index i), n: still
        ia, ib = 0, n
        if own:
            if arm_link[a] <= cand_self_link[c]:
                ia, ib = n, arm_link[a] + 1
            else:
                ia, ib = cand_self_link[c] + 1, n
        ca = (c_arm[a, 0], c_arm[a, 1], c_arm[a, 2])
        if own:
            cb = (c_arm[b, 0], c_arm[b, 1], c_arm[b, 2])
        else:
            cb = (pos[b, 0], pos[b, 1], pos[b, 2])
        now = np.inf
        if d_cand[c] == np.inf:
            moves = reach[a, ia] + (reach[b, ib] if own else abs(pool_scale) * pool_reach[b])
            need = _path_target(cand_dsafe[c], d_ref[c], slack, path_slack, now) + moves
            if need <= 0.0 or need * need <= cand_mu2[c]:
                continue                      # mu apart, and neither side moves that far
            lb = _apart(cand_mu2[c], ca, rad[a], cb, rad[b] if own else pool_radius[b]) \
                - moves
        else:
            i = row_of[c]
            # no point moves farther than the two sides' reach: a pair that far clear of
            # its target needs no more (a gap of inf: an overlap's estimate, measured on)
            moves = reach[a, ia] + (reach[b, ib] if own else abs(pool_scale) * pool_reach[b])
            if d_cand[c] - row_gap[i] - moves >= _enough(cand_dsafe[c], d_ref[c], slack,
                                                          path_slack):
                continue
            nrm = (row_normal[i, 0], row_normal[i, 1], row_normal[i, 2])
            Ra = (r_arm[a, 0, 0], r_arm[a, 0, 1], r_arm[a, 0, 2], r_arm[a, 1, 0],
                  r_arm[a, 1, 1], r_arm[a, 1, 2], r_arm[a, 2, 0], r_arm[a, 2, 1],
                  r_arm[a, 2, 2])
            va = (v_arm[a, ia, 0], v_arm[a, ia, 1], v_arm[a, ia, 2])
            wa = (w_arm[a, ia, 0], w_arm[a, ia, 1], w_arm[a, ia, 2])
            ha = (half[a, 0], half[a, 1], half[a, 2])
            hb = (half[b, 0], half[b, 1], half[b, 2])
            if own:
                Rb = (r_arm[b, 0, 0], r_arm[b, 0, 1], r_arm[b, 0, 2], r_arm[b, 1, 0],
                      r_arm[b, 1, 1], r_arm[b, 1, 2], r_arm[b, 2, 0], r_arm[b, 2, 1],
                      r_arm[b, 2, 2])
                vb = (v_arm[b, ib, 0], v_arm[b, ib, 1], v_arm[b, ib, 2])
                wb = (w_arm[b, ib, 0], w_arm[b, ib, 1], w_arm[b, ib, 2])
                acc_b = acc[b, ib]
            else:
                Rb = (rot[b, 0, 0], rot[b, 0, 1], rot[b, 0, 2], rot[b, 1, 0], rot[b, 1, 1],
                      rot[b, 1, 2], rot[b, 2, 0], rot[b, 2, 1], rot[b, 2, 2])
                vb = (pool_scale * pool_v[b, 0], pool_scale * pool_v[b, 1],
                      pool_scale * pool_v[b, 2])
                wb = (pool_scale * pool_w[b, 0], pool_scale * pool_w[b, 1],
                      pool_scale * pool_w[b, 2])
                acc_b = pool_scale * pool_scale * pool_acc[b]
            now, lb = _pair_bound(nrm, ca, Ra, va, wa, kind[a], ha, cb, Rb, vb, wb, kind[b],
                                  hb, acc[a, ia] + acc_b,
                                  _enough(cand_dsafe[c], d_ref[c], slack, path_slack))
        margin = lb - _path_target(cand_dsafe[c], d_ref[c], slack, path_slack, now)
        if margin < worst:
            worst = margin
        if margin < 0.0:
            short += 1
    return worst, short


@njit(inline="always")
def chain_motion(q, dq, dh_d, dh_a, revolute, F, arm_link, arm_local, arm_radius, kind, half,
                 c_arm, r_arm, v_arm, w_arm, acc, reach, radius):
    """How each of an arm's m primitives moves along the joint path q + t dq, t in [0, 1],
    seen from the frames F at q (:func:`sweep_margin`): its centre ``c_arm`` (m, 3) and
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
    w_pre = np.zeros(n + 1)
    seg = np.empty(n)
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
        r_p = _radius(kind[p], half[p, 0], half[p, 1], half[p, 2])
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
#: normal to it, is also tried snapped onto it (``sweep_margin``).
SNAP = 1e-2


@njit(inline="always")
def _world_support(kind, h, R, u0, u1, u2):
    """max over the centred primitive (type ``kind``, half sizes h, world rotation R, a
    row-major 9-tuple) of u . x for the world direction u: its local support at R^T u."""
    return support(kind, h, (R[0] * u0 + R[3] * u1 + R[6] * u2,
                             R[1] * u0 + R[4] * u1 + R[7] * u2,
                             R[2] * u0 + R[5] * u1 + R[8] * u2))


@njit(inline="always")
def _sweep_gap(n, ca, va, wa, Ra, kind_a, ha, cb, vb, wb, Rb, kind_b, hb):
    """(sep(0), min(sep(0), sep(1))) along the unit direction n of two primitives (centres
    c, rotations R, half sizes h, moved by v and turned by w to first order over the path;
    all tuples): sep(t) = min of n . x over side a - max of n . x over side b, the
    primitives moved to first order (:func:`sweep_margin`)."""
    n0, n1, n2 = n
    lo0 = n0 * ca[0] + n1 * ca[1] + n2 * ca[2]
    lo1 = lo0 + n0 * va[0] + n1 * va[1] + n2 * va[2]
    lo0 -= _world_support(kind_a, ha, Ra, -n0, -n1, -n2)
    lo1 -= _world_support(kind_a, ha, Ra, -(n0 + n1 * wa[2] - n2 * wa[1]),
                          -(n1 + n2 * wa[0] - n0 * wa[2]), -(n2 + n0 * wa[1] - n1 * wa[0]))
    hi0 = n0 * cb[0] + n1 * cb[1] + n2 * cb[2]
    hi1 = hi0 + n0 * vb[0] + n1 * vb[1] + n2 * vb[2]
    hi0 += _world_support(kind_b, hb, Rb, n0, n1, n2)
    hi1 += _world_support(kind_b, hb, Rb, n0 + n1 * wb[2] - n2 * wb[1],
                          n1 + n2 * wb[0] - n0 * wb[2], n2 + n0 * wb[1] - n1 * wb[0])
    return lo0 - hi0, min(lo0 - hi0, lo1 - hi1)


@njit(inline="always")
def _snap_normal(n, Ra, kind_a, Rb, kind_b):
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


@njit(inline="always")
def _pair_bound(nrm, ca, Ra, va, wa, kind_a, ha, cb, Rb, vb, wb, kind_b, hb, acc, enough):
    """(gap now, lower bound along the path) of primitive a against primitive b (centres,
    rotations, velocities, half sizes: tuples; ``acc``: both sides' acceleration bounds
    summed) along the unit normal ``nrm`` and, unless that bound is already ``enough``,
    along that normal snapped to the faces and edges it nearly is (the better of the two):
    the witness normal is certified less well than the distance (by about sqrt(gap / d)),
    and a face or an edge turns that error into a loss of the gap."""
    now, sep = _sweep_gap(nrm, ca, va, wa, Ra, kind_a, ha, cb, vb, wb, Rb, kind_b, hb)
    if sep - 0.5 * acc >= enough:
        return now, sep - 0.5 * acc
    snapped = _snap_normal(nrm, Ra, kind_a, Rb, kind_b)
    if snapped[0] != nrm[0] or snapped[1] != nrm[1] or snapped[2] != nrm[2]:
        now2, sep2 = _sweep_gap(snapped, ca, va, wa, Ra, kind_a, ha, cb, vb, wb, Rb, kind_b,
                                hb)
        now, sep = max(now, now2), max(sep, sep2)
    return now, sep - 0.5 * acc


@njit(inline="always")
def _apart(mu2, ca, ra, cb, rb):
    """A lower bound of the distance of a pair the broad phase pruned: its AABBs were at
    least mu apart (``mu2`` = mu^2), and the balls of radii ra, rb about its centres ca, cb
    (3-tuples) that hold each primitive are as far apart as they are."""
    e0 = ca[0] - cb[0]
    e1 = ca[1] - cb[1]
    e2 = ca[2] - cb[2]
    return max(math.sqrt(mu2), math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) - ra - rb)


@njit(inline="always")
def _radius(kind, h0, h1, h2):
    """Radius of a ball about a primitive's centre that holds it (packed half sizes h)."""
    if kind == BOX:
        return math.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
    if kind == CYLINDER:
        return math.sqrt(h0 * h0 + h2 * h2)
    return h0


@njit
def _max_of(x):
    """The largest entry of x (k,), 0 if none is larger."""
    out = 0.0
    for v in x:
        if v > out:
            out = v
    return out


@njit(inline="always")
def _enough(d_safe, d_ref, slack, path_slack):
    """A bound that certifies a pair's path at once (:func:`_path_target` without the bound
    of a recovering pair, which needs both normals: inf)."""
    target = check_target(d_safe, d_ref, slack)
    return np.inf if target < d_safe - slack else target - path_slack


@njit(inline="always")
def _path_target(d_safe, d_ref, slack, path_slack, now):
    """What a pair's bound along a path must keep: its step's target (:func:`check_target`)
    less ``path_slack``; a pair already closer than d_safe - slack where the step starts
    keeps at least its own bound ``now`` at the path's start (an overlap's depth is an
    estimate: its bound along one direction may be lower)."""
    target = check_target(d_safe, d_ref, slack)
    if target < d_safe - slack:
        target = min(target, now)
    return target - path_slack


@njit
def cart_sweep_margin(q, dq, n_joints, dh_d, dh_a, revolute, F, arm_link, arm_local, n_prims,
                      arm_radius, pool_start, kind, half, rot, pos, pool_v, pool_w, pool_acc,
                      pool_reach, pool_radius, pool_scale, cand_start, cand_a, cand_b,
                      cand_self_link, cand_other_arm, cand_other_prim, cand_mu2, cand_dsafe,
                      d_ref, slack, path_slack, d_cand, fout, iout, measured, grp_range,
                      grp_start, grp_a, grp_b, grp_mu2, body_lo, body_hi, fresh, row_of,
                      worst, short):
    """:func:`sweep_margin` of K arms moving together (a cart, as :func:`cart_rows_step`
    measured them): arm k along q[k] + t dq[k] (padded (K, n_max) tables, frames F (K,
    n_max + 1, 4, 4)), every engine's candidates against the pairs just measured (engine
    k's rows ``cand_start[k] ..`` of ``fout`` / ``iout``, ``measured[k]`` of them). A pair
    with another arm (``cand_other_arm``) has that arm's primitive ``cand_other_prim`` move
    along that arm's own path. With ``fresh`` (the measurement is the cart's last: its
    bodies' AABBs ``body_lo``, ``body_hi`` are still there) a group of candidates pruned whole
    (``grp_*``, as :func:`cart_rows_step` has them) is certified in one test. Per arm:
    ``worst`` margin and ``short`` pairs not certified."""
    K = n_joints.shape[0]
    m_max = arm_link.shape[1]
    n_max = q.shape[1]
    # (entries past an arm's joints and primitives are never read)
    c_arm = np.empty((K, m_max, 3))
    r_arm = np.empty((K, m_max, 3, 3))
    v_arm = np.empty((K, m_max, n_max + 1, 3))
    w_arm = np.empty((K, m_max, n_max + 1, 3))
    acc = np.empty((K, m_max, n_max + 1))
    reach = np.empty((K, m_max, n_max + 1))
    rad = np.empty((K, m_max))
    far = 0.0
    for k in range(K):
        nk = n_joints[k]
        mk = n_prims[k]
        p0 = pool_start[k]
        chain_motion(q[k, :nk], dq[k, :nk], dh_d[k, :nk], dh_a[k, :nk], revolute[k, :nk], F[k],
                     arm_link[k, :mk], arm_local[k, :mk], arm_radius[k, :mk],
                     kind[p0:p0 + mk], half[p0:p0 + mk], c_arm[k], r_arm[k], v_arm[k],
                     w_arm[k], acc[k], reach[k], rad[k])
        for p in range(mk):
            far = max(far, reach[k, p, 0])
    far = 2.0 * far + abs(pool_scale) * _max_of(pool_reach)
    for k in range(K):
        nk = n_joints[k]
        c0 = cand_start[k]
        p0 = pool_start[k]
        for i in range(c0, c0 + measured[k]):      # (read only for measured candidates)
            row_of[c0 + iout[i, ICOL_CAND]] = i
        wk = np.inf
        sk = 0
        # (no array is passed to a helper in this loop: tuples and numbers only)
        for g in range(grp_range[k], grp_range[k + 1]):
            ds = cand_dsafe[grp_start[g]]           # (one family per group)
            if ds == np.inf:
                continue
            if fresh:
                # every pair of the group is at least its bodies' AABB gap apart, and no
                # point moves farther than far: a group that far clear needs no more (the
                # squared gap summed axis by axis, as aabb_gap2, stopping once it is enough)
                need = ds - slack - path_slack + far
                if need <= 0.0:
                    continue
                ga, gb = grp_a[g], grp_b[g]
                need2 = need * need
                gap2 = 0.0
                for r in range(3):
                    gr = max(body_lo[ga, r] - body_hi[gb, r], body_lo[gb, r] - body_hi[ga, r],
                             0.0)
                    gap2 += gr * gr
                    if need2 <= gap2:
                        break
                if need2 <= gap2:
                    continue
            for c in range(grp_start[g], grp_start[g + 1]):
                if cand_dsafe[c] == np.inf or d_ref[c] < cand_dsafe[c] - slack - RECOVERY_BAND:
                    continue
                if d_cand[c] == np.inf:
                    need = _path_target(cand_dsafe[c], d_ref[c], slack, path_slack, np.inf) + far
                    if need <= 0.0 or need * need <= cand_mu2[c]:
                        continue
                a = cand_a[c] - p0                  # arm k's primitive
                b = cand_b[c]                       # pool row of the other side
                o = cand_other_arm[c]
                # the other side: arm k's own primitive, another arm's, or a pool row; which
                # motion each side makes (index i of chain_motion's tables; n_k: still): a
                # self pair is seen from its lower link, as in sweep_margin
                ia, ib = 0, 0
                if cand_self_link[c] >= 0:
                    ob, jb, sc = k, b - p0, 1.0
                    if arm_link[k, a] <= cand_self_link[c]:
                        ia, ib = nk, arm_link[k, a] + 1
                    else:
                        ia, ib = cand_self_link[c] + 1, nk
                elif o >= 0:
                    ob, jb, sc = o, cand_other_prim[c], 1.0
                else:
                    ob, jb, sc = -1, b, pool_scale
                ca = (c_arm[k, a, 0], c_arm[k, a, 1], c_arm[k, a, 2])
                if ob >= 0:
                    cb = (c_arm[ob, jb, 0], c_arm[ob, jb, 1], c_arm[ob, jb, 2])
                    rb, hb_, ab = rad[ob, jb], reach[ob, jb, ib], acc[ob, jb, ib]
                else:
                    cb = (pos[b, 0], pos[b, 1], pos[b, 2])
                    rb, hb_, ab = pool_radius[b], abs(sc) * pool_reach[b], sc * sc * pool_acc[b]
                now = np.inf
                if d_cand[c] == np.inf:
                    moves = reach[k, a, ia] + hb_
                    need = _path_target(cand_dsafe[c], d_ref[c], slack, path_slack, now) + moves
                    if need <= 0.0 or need * need <= cand_mu2[c]:
                        continue                  # mu apart, and neither side moves that far
                    lb = _apart(cand_mu2[c], ca, rad[k, a], cb, rb) - moves
                else:
                    i = row_of[c]
                    # as in sweep_margin: far enough clear of its target for its reach
                    if d_cand[c] - fout[i, COL_GAP] - reach[k, a, ia] - hb_ >= _enough(
                            cand_dsafe[c], d_ref[c], slack, path_slack):
                        continue
                    nrm = (fout[i, COL_NORMAL], fout[i, COL_NORMAL + 1], fout[i, COL_NORMAL + 2])
                    Ra = (r_arm[k, a, 0, 0], r_arm[k, a, 0, 1], r_arm[k, a, 0, 2],
                          r_arm[k, a, 1, 0], r_arm[k, a, 1, 1], r_arm[k, a, 1, 2],
                          r_arm[k, a, 2, 0], r_arm[k, a, 2, 1], r_arm[k, a, 2, 2])
                    va = (v_arm[k, a, ia, 0], v_arm[k, a, ia, 1], v_arm[k, a, ia, 2])
                    wa = (w_arm[k, a, ia, 0], w_arm[k, a, ia, 1], w_arm[k, a, ia, 2])
                    pa = a + p0
                    ha = (half[pa, 0], half[pa, 1], half[pa, 2])
                    hb = (half[b, 0], half[b, 1], half[b, 2])
                    if ob >= 0:
                        Rb = (r_arm[ob, jb, 0, 0], r_arm[ob, jb, 0, 1], r_arm[ob, jb, 0, 2],
                              r_arm[ob, jb, 1, 0], r_arm[ob, jb, 1, 1], r_arm[ob, jb, 1, 2],
                              r_arm[ob, jb, 2, 0], r_arm[ob, jb, 2, 1], r_arm[ob, jb, 2, 2])
                        vb = (v_arm[ob, jb, ib, 0], v_arm[ob, jb, ib, 1], v_arm[ob, jb, ib, 2])
                        wb = (w_arm[ob, jb, ib, 0], w_arm[ob, jb, ib, 1], w_arm[ob, jb, ib, 2])
                    else:
                        Rb = (rot[b, 0, 0], rot[b, 0, 1], rot[b, 0, 2], rot[b, 1, 0],
                              rot[b, 1, 1], rot[b, 1, 2], rot[b, 2, 0], rot[b, 2, 1],
                              rot[b, 2, 2])
                        vb = (sc * pool_v[b, 0], sc * pool_v[b, 1], sc * pool_v[b, 2])
                        wb = (sc * pool_w[b, 0], sc * pool_w[b, 1], sc * pool_w[b, 2])
                    now, lb = _pair_bound(nrm, ca, Ra, va, wa, kind[pa], ha, cb, Rb, vb, wb,
                                          kind[b], hb, acc[k, a, ia] + ab,
                                          _enough(cand_dsafe[c], d_ref[c], slack, path_slack))
                margin = lb - _path_target(cand_dsafe[c], d_ref[c], slack, path_slack, now)
                if margin < wk:
                    wk = margin
                if margin < 0.0:
                    sk += 1
        worst[k] = wk
        short[k] = sk


@njit
def cart_rows_sweep_step(theta, d, cos_alpha, sin_alpha, a, revolute, base, q, n_joints,
                         arm_link, arm_local, n_prims, pool_start, kind, half, rot, pos, lo,
                         hi, copy_dst, copy_src, copy_len, body, body_lo, body_hi, grp_range,
                         grp_start, grp_a, grp_b, grp_mu2, cand_start, cand_a, cand_b,
                         cand_mu2, cand_fam, cand_self_link, cand_other_arm, cand_other_link,
                         cand_labels, warm_last, warm_next, warm_ran, tol, max_iter, F, fout,
                         iout, fam_count, fam_min, fam_rows, fam_gain, fam_dsafe, fam_vrec, C,
                         C_other, row_arm, row_other, row_key, bu, bl, sense, d_cand, d_ref,
                         cand_dsafe, slack, measured, rows, worst, short, sweep_dq,
                         arm_radius, pool_v, pool_w, pool_acc, pool_reach, pool_radius,
                         pool_scale, cand_other_prim, path_slack, row_of, sweep_worst,
                         sweep_short):
    """:func:`cart_rows_step` (the guarantee's check of a cart's step at its end), then
    :func:`cart_sweep_margin` of the arms' paths q[k] + t sweep_dq[k] from the pairs just
    measured (the step walked back from its end), in one call."""
    cart_rows_step(theta, d, cos_alpha, sin_alpha, a, revolute, base, q, n_joints, arm_link,
                   arm_local, n_prims, pool_start, kind, half, rot, pos, lo, hi, copy_dst,
                   copy_src, copy_len, body, body_lo, body_hi, grp_range, grp_start, grp_a,
                   grp_b, grp_mu2, cand_start, cand_a, cand_b, cand_mu2, cand_fam,
                   cand_self_link, cand_other_arm, cand_other_link, cand_labels, warm_last,
                   warm_next, warm_ran, tol, max_iter, F, fout, iout, fam_count, fam_min,
                   fam_rows, fam_gain, fam_dsafe, fam_vrec, C, C_other, row_arm, row_other,
                   row_key, bu, bl, sense, d_cand, d_ref, cand_dsafe, slack, measured, rows,
                   worst, short)
    cart_sweep_margin(q, sweep_dq, n_joints, d, a, revolute, F, arm_link, arm_local, n_prims,
                      arm_radius, pool_start, kind, half, rot, pos, pool_v, pool_w, pool_acc,
                      pool_reach, pool_radius, pool_scale, cand_start, cand_a, cand_b,
                      cand_self_link, cand_other_arm, cand_other_prim, cand_mu2, cand_dsafe,
                      d_ref, slack, path_slack, d_cand, fout, iout, measured, grp_range,
                      grp_start, grp_a, grp_b, grp_mu2, body_lo, body_hi, True, row_of,
                      sweep_worst, sweep_short)
