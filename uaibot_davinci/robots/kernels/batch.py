"""Kernels over many configurations at once: the branch-and-bound minimum distance of a
C-space map (:func:`min_distance_batch`), and an engine's rows at every configuration of a
batch (:func:`distance_rows_batch`, ``Manipulator.compute_dist`` of a (B, n) batch)."""

from __future__ import annotations

import math

import numpy as np

from ..._numba import njit
from ...collision.kernels import pair_distance
from .kinematics import dh_frames, place_one
from .rows import (EC_A, EC_BASE, EC_COS_ALPHA, EC_COUNTS, EC_D, EC_MINS, EC_NO_CHECK,
                   EC_REVOLUTE, EC_SIN_ALPHA, EC_THETA, ES_WARM_RAN, frames_rows_step)
from .tables import v1, v2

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
                        counts, C, bu, bl, sense, d_cand, tol, max_iter):
    """:func:`~.rows.distance_rows_step` of an engine (its packed tables, as there) at every
    configuration Q (B, n) in one call, each as if alone (frames
    :func:`~.kinematics.dh_frames` of Q[b], no warm start: the rows a single call at Q[b]
    gives, bit for bit). Configuration b's rows go to ``fout`` / ``iout`` (at least B P
    rows) after those of the configurations before it; ``counts`` (B,) receives how many,
    ``fam_count``, ``fam_min`` (B, F) its rows and closest distance per family. No collision
    rows are written and no check is made (every candidate's d_safe inf). Returns the rows
    in all."""
    revolute = v1(cb, clay, EC_REVOLUTE)
    theta, d, a = v1(cf, clay, EC_THETA), v1(cf, clay, EC_D), v1(cf, clay, EC_A)
    cos_alpha, sin_alpha = v1(cf, clay, EC_COS_ALPHA), v1(cf, clay, EC_SIN_ALPHA)
    base = v2(cf, clay, EC_BASE)
    warm_ran = v1(sb, slay, ES_WARM_RAN)
    counts_e, mins_e = v1(ci, clay, EC_COUNTS), v1(cf, clay, EC_MINS)
    no_check = v1(cf, clay, EC_NO_CHECK)
    n = revolute.shape[0]
    F = np.empty((n + 1, 4, 4))
    none = np.empty(0)
    off = 0
    for b in range(Q.shape[0]):
        dh_frames(theta, d, cos_alpha, sin_alpha, a, revolute, base, Q[b], F)
        for c in range(warm_ran.shape[0]):
            warm_ran[c] = False
        # (the engine's step entry with F as it is and no path check: compiled once)
        k, _, _, _, _, _ = frames_rows_step(cf, ci, cb, clay, sf, si, sb, slay, none, F,
                                            fout[off:], iout[off:], False, C, bu, bl, sense,
                                            d_cand, d_cand, no_check, 0.0, tol, max_iter, none,
                                            1.0, 0.0)
        for f in range(counts_e.shape[0]):
            fam_count[b, f] = counts_e[f]
            fam_min[b, f] = mins_e[f]
        counts[b] = k
        off += k
    return off
