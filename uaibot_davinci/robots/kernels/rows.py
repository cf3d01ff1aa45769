"""The row kernel of one arm: broad phase, narrow phase and distance rows of one step
(:func:`distance_rows_step`), and the same after the arm's kinematics (:func:`frames_rows_step`)."""

from __future__ import annotations

import numpy as np

from ..._numba import njit
from ...collision.kernels import pair_distance_at
from .bounds import (COL_DIST, COL_GAP, COL_JAC, COL_NORMAL, COL_POINT_A, COL_POINT_B, ICOL_CAND,
                     ICOL_CONV, ICOL_INTER, ICOL_ITER, ICOL_LABELS, aabb_gap2, body_bounds,
                     check_margin, collision_bound, prune_group)
from .kinematics import add_normal_row, dh_frames, place_primitives
from .sweep import sweep_margin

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
            cand_self_link, cand_mu2, cand_dsafe, d_ref, slack, path_slack, d_cand, fout, iout,
            k, grp_start, row_of)
    return k, nr, worst, short, sw_worst, sw_short

