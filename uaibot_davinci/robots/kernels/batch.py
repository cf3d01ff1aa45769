"""Kernels over many configurations at once: the branch-and-bound minimum distance of a
C-space map (:func:`min_distance_batch`), and an engine's rows at every configuration of a
batch (:func:`distance_rows_batch`, ``Manipulator.compute_dist`` of a (B, n) batch)."""

from __future__ import annotations

import math

import numpy as np

from ..._numba import njit
from ...collision.kernels import pair_distance
from .bounds import COL_DIST, COL_GAP, ICOL_CAND, ICOL_CONV, body_bounds
from .kinematics import dh_frames, place_one, place_primitives
from .pairs import pair_rows
from .rows import (EC_A, EC_ARM_LINK, EC_ARM_LOCAL, EC_BASE, EC_BODY, EC_BODY_HI, EC_BODY_LO,
                   EC_CAND_A, EC_CAND_B, EC_COS_ALPHA, EC_COUNTS, EC_D, EC_F_OTHERS, EC_FAM,
                   EC_GRP_A, EC_GRP_B, EC_GRP_MU2, EC_GRP_START, EC_LABELS, EC_MINS, EC_MU2,
                   EC_NO_CHECK, EC_OTHER, EC_OTHER_LINK, EC_REV_OTHERS, EC_REVOLUTE,
                   EC_ROWS_OFF, EC_SELF_LINK, EC_SIN_ALPHA, EC_THETA, ES_FAM_DSAFE,
                   ES_FAM_GAIN, ES_FAM_VREC, ES_HALF, ES_HI, ES_KIND, ES_LO, ES_POS, ES_ROT,
                   ES_WARM_LAST, ES_WARM_NEXT, ES_WARM_RAN)
from .tables import v1, v2, v3, v4

@njit(inline="always")
def measure_candidate(c, K, prims, kind, half, rot, pos, o_kind, o_half, o_rot, o_pos, warm, has_warm,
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
    AABBs overlap is measured (its signed distance can be negative). A pair is warm-started
    from its witness point in the previous configuration (the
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
            b = measure_candidate(first, K, prims, kind, half, rot, pos, o_kind, o_half, o_rot, o_pos,
                         warm, has_warm, tol, max_iter, pa, pb, nrm, ua)
            exact[0] += 1
            last_best = first
            for c in range(p * K):
                # the AABB distance bounds a pair's distance from below, but an overlap's
                # signed distance is negative: pairs whose AABBs overlap are all measured
                if c == first or lb[c] == np.inf or (lb[c] > 0.0 and math.sqrt(lb[c]) >= b):
                    continue
                dc = measure_candidate(c, K, prims, kind, half, rot, pos, o_kind, o_half, o_rot, o_pos,
                              warm, has_warm, tol, max_iter, pa, pb, nrm, ua)
                exact[0] += 1
                if dc < b:
                    b = dc
                    last_best = c
        best[bq] = b



@njit
def distance_rows_batch(cf, ci, cb, clay, sf, si, sb, slay, Q, fout, iout, fam_count, fam_min,
                        counts, C, bu, bl, sense, d_cand, tol, max_iter, warm=False):
    """:func:`~.rows.distance_rows_step` of an engine (its packed tables, as there) at every
    configuration Q (B, n) in one call: configuration b's rows go to ``fout`` / ``iout`` (at
    least B P rows) after those of the configurations before it; ``counts`` (B,) receives
    how many, ``fam_count``, ``fam_min`` (B, F) its rows and closest distance per family. No
    collision rows are written and no check is made (every candidate's d_safe inf);
    ``d_cand`` (P,): scratch (each candidate's distance at the last configuration). Returns
    the rows in all.

    The tables' views, the frames' array and the pair loop's constant arguments are made
    once for the batch and the pair loop (``pairs.pair_rows``) is called directly, not
    through the step's entry per configuration (measured: 0.7 us less per configuration,
    and the path check's code is not linked into this kernel).

    Configuration 0 is measured cold, as a single call. Then, with ``warm`` False, every
    configuration is too: its rows are those of a single call at Q[b], bit for bit. With
    ``warm`` True a pair measured at Q[b - 1] starts from its witness point there (in its
    own frame, no extrapolation: a grid's or a random batch's neighbours are not a
    trajectory's): on a path about one sweep per pair where a cold start takes 1.3 (a
    random batch gains little: 1.27). Its distance is certified to ``tol`` as a cold one's
    is (so within ``tol`` of it); a pair whose warm result is not certified (not converged,
    or overlapping with a depth that is only an upper bound, which the start seeds) is
    measured again cold (:func:`uncertified_groups`): its values are a single call's."""
    revolute = v1(cb, clay, EC_REVOLUTE)
    theta, d, a = v1(cf, clay, EC_THETA), v1(cf, clay, EC_D), v1(cf, clay, EC_A)
    cos_alpha, sin_alpha = v1(cf, clay, EC_COS_ALPHA), v1(cf, clay, EC_SIN_ALPHA)
    base = v2(cf, clay, EC_BASE)
    cand_a, cand_b = v1(ci, clay, EC_CAND_A), v1(ci, clay, EC_CAND_B)
    cand_mu2, cand_fam = v1(cf, clay, EC_MU2), v1(ci, clay, EC_FAM)
    cand_self_link, cand_other = v1(ci, clay, EC_SELF_LINK), v1(ci, clay, EC_OTHER)
    cand_other_link, cand_labels = v1(ci, clay, EC_OTHER_LINK), v2(ci, clay, EC_LABELS)
    body, body_lo, body_hi = (v1(ci, clay, EC_BODY), v2(cf, clay, EC_BODY_LO),
                              v2(cf, clay, EC_BODY_HI))
    grp_start, grp_a, grp_b = (v1(ci, clay, EC_GRP_START), v1(ci, clay, EC_GRP_A),
                               v1(ci, clay, EC_GRP_B))
    grp_mu2, arm_link, arm_local = (v1(cf, clay, EC_GRP_MU2), v1(ci, clay, EC_ARM_LINK),
                                    v3(cf, clay, EC_ARM_LOCAL))
    F_others, rev_others = v4(cf, clay, EC_F_OTHERS), v2(cb, clay, EC_REV_OTHERS)
    no_check, rows_off = v1(cf, clay, EC_NO_CHECK), v1(cb, clay, EC_ROWS_OFF)
    kind, half, rot = v1(si, slay, ES_KIND), v2(sf, slay, ES_HALF), v3(sf, slay, ES_ROT)
    pos, lo, hi = v2(sf, slay, ES_POS), v2(sf, slay, ES_LO), v2(sf, slay, ES_HI)
    warm_last, warm_next = v2(sf, slay, ES_WARM_LAST), v2(sf, slay, ES_WARM_NEXT)
    warm_ran = v1(sb, slay, ES_WARM_RAN)
    fam_gain, fam_dsafe = v1(sf, slay, ES_FAM_GAIN), v1(sf, slay, ES_FAM_DSAFE)
    fam_vrec = v2(sf, slay, ES_FAM_VREC)
    fc, fm = v1(ci, clay, EC_COUNTS), v1(cf, clay, EC_MINS)
    n = revolute.shape[0]
    n_other = rev_others.shape[1]
    n_others = np.full(F_others.shape[0], n_other, dtype=np.int64)
    no_rows = np.empty(0, dtype=np.int64)
    F = np.empty((n + 1, 4, 4))
    P = cand_a.shape[0]
    started = np.zeros(P, dtype=np.bool_)        # the pair started warm (warm only)
    redo_grp = np.empty(grp_a.shape[0], dtype=np.int64)   # groups measured again cold
    redo_row = np.empty(grp_a.shape[0], dtype=np.int64)   # and their first rows
    off = 0
    for b in range(Q.shape[0]):
        dh_frames(theta, d, cos_alpha, sin_alpha, a, revolute, base, Q[b], F)
        for c in range(P):
            # (an overlap at Q[b - 1] starts cold: its depth's search would need a cold
            # pass again if it still overlaps)
            if warm and b > 0 and warm_ran[c] and d_cand[c] > tol:
                started[c] = True
                for r in range(3):               # the witness at Q[b - 1], not predicted
                    warm_next[c, r] = warm_last[c, r]
            else:
                started[c] = False
                warm_ran[c] = False
        place_primitives(F, arm_link, arm_local, kind, half, rot, pos, lo, hi, 0)
        body_bounds(lo, hi, body, 0, body.shape[0], body_lo, body_hi, 0, body_lo.shape[0])
        fc[:] = 0
        fm[:] = np.inf
        # pass -1 measures every group; passes 0 .. n_redo - 1 one uncertified group each,
        # cold, into its own rows again (one call site of the pair loop: each one is
        # another copy for LLVM to optimise, 1.4 s of the batch's first compile)
        n_redo = 0
        k = -1
        end = off
        while k < n_redo:
            g0, g1, row = 0, grp_a.shape[0], off
            if k >= 0:
                g0, g1, row = redo_grp[k], redo_grp[k] + 1, redo_row[k]
                for c in range(grp_start[g0], grp_start[g1]):
                    warm_ran[c] = False
            r, _, _, _ = pair_rows(
                g0, g1, 0, row, 0, n, n + n_other, F, revolute, arm_link, 0, F_others,
                rev_others, n_others, kind, half, rot, pos, lo, hi, body_lo, body_hi,
                grp_start, grp_a, grp_b, grp_mu2, cand_a, cand_b, cand_mu2, cand_fam,
                cand_self_link, cand_other, cand_other_link, cand_labels, warm_last,
                warm_next, warm_ran, rows_off, fam_gain, fam_dsafe, fam_vrec, fc, fm, fout,
                iout, C, False, C, no_rows, no_rows, no_rows, 0, bu, bl, sense, d_cand,
                no_check, no_check, 0.0, tol, max_iter)
            if k < 0:
                end = r
                if warm and b > 0:
                    n_redo = uncertified_groups(off, end, started, grp_start, fout, iout,
                                                redo_grp, redo_row)
            k += 1
        if n_redo > 0:
            count_families(off, end, cand_fam, fout, iout, fc, fm)
        for f in range(fc.shape[0]):
            fam_count[b, f] = fc[f]
            fam_min[b, f] = fm[f]
        counts[b] = end - off
        off = end
    return off


@njit(internal=True)
def uncertified_groups(r0, r1, started, grp_start, fout, iout, redo_grp, redo_row):
    """The groups of rows ``r0 .. r1`` (one configuration of :func:`distance_rows_batch`;
    the pair loop writes candidates in group order, so a group's rows are contiguous) with
    a warm-started pair whose result is not certified: not converged, or overlapping with
    an inexact depth (gap inf: an upper bound found by a search that the start seeds).
    Writes each one and its first row to ``redo_grp``, ``redo_row``; returns how many."""
    k = 0
    g = 0
    row = r0
    while row < r1:
        c = iout[row, ICOL_CAND]
        while grp_start[g + 1] <= c:             # the group of candidate c
            g += 1
        first = row
        redo = False
        while row < r1 and iout[row, ICOL_CAND] < grp_start[g + 1]:
            if started[iout[row, ICOL_CAND]] and (iout[row, ICOL_CONV] == 0
                                                  or not fout[row, COL_GAP] < np.inf):
                redo = True
            row += 1
        if redo:
            redo_grp[k] = g
            redo_row[k] = first
            k += 1
    return k


@njit(internal=True)
def count_families(r0, r1, cand_fam, fout, iout, fc, fm):
    """Rows ``fc`` and closest distance ``fm`` per family of rows ``r0 .. r1``, counted
    again (after a group was measured twice)."""
    fc[:] = 0
    fm[:] = np.inf
    for row in range(r0, r1):
        f = cand_fam[iout[row, ICOL_CAND]]
        fc[f] += 1
        if fout[row, COL_DIST] < fm[f]:
            fm[f] = fout[row, COL_DIST]
