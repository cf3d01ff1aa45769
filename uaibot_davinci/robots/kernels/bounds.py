"""Per-pair numbers the row kernels share: the collision row's bound, the guarantee's check
target and margin, the output columns, and the broad phase's AABB tests."""

from __future__ import annotations

import numpy as np

from ..._numba import njit

#: A pair counts as violated (and gets the recovery speed) below d_safe - this, m.
RECOVERY_BAND = 1e-4


@njit(internal=True)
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


@njit(internal=True)
def check_target(d_safe, d_ref, slack):
    """The distance a pair must keep at the end of a step: d_safe - slack, or, for a pair
    already closer than that where the step starts (``d_ref``), d_ref itself (no worse; a
    fixed floor, so that no pair can creep down by slack step after step). The check
    compares it as :func:`check_margin` says."""
    floor = d_safe - slack
    return floor if d_ref >= floor else d_ref


@njit(internal=True)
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


@njit(internal=True)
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

