"""The collision promise checked on the step's result, not only on its linearisation.

Each collision row (3.8)-(3.9) is linear in qdot: it promises d(q + dt qdot) >= d_safe only to
first order. When a witness point slides along a face or jumps to another feature (the
instrument shaft along a wall: its closest point moves from the tip to the middle), the true
distance after the step can drop a few millimetres below that. So, after each solve:

1. measure the true distances at the predicted configuration q+ = q + dt qdot (the same
   engine, every pair of the controlled families within its mu);
2. for every pair that would end below its target, add the row linearised *at q+*:
   d(q+) + J(q+) dt (qdot' - qdot) >= target, i.e. -J(q+) qdot' <= (d(q+) - target)/dt -
   J(q+) qdot, and solve again (at most ``passes`` times);
3. if pairs still fall short (or the re-solve fails), shorten the step: the largest
   alpha in [0, 1] (bisection on true distances) with every pair at its target at
   q + alpha dt qdot, and command alpha qdot.

A pair's target is d_safe, or its current distance when it is already closer than d_safe
(recovering pairs must not get worse). With a clear start and any dt, every step therefore
ends with every controlled pair at >= d_safe, up to ``slack`` (1e-5 m) and the distances'
tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

__all__ = ["GuaranteeReport", "enforce"]

#: Margin the added rows aim above a pair's target, m (absorbs their own linearisation).
MARGIN = 2e-5
#: A pair counts as short when it ends below its target by more than this, m.
SLACK = 1e-5
#: Bisection steps of the step shortening (alpha to within 2^-12).
BISECTIONS = 12


@dataclass(frozen=True, slots=True)
class GuaranteeReport:
    """What the check did in one step: ``passes`` re-solves with added rows, ``added`` rows
    in all, ``alpha`` the fraction of the step kept (1: none shortened), ``worst`` the
    smallest (true distance - target) at the commanded step's end, m (inf: no pair)."""

    passes: int
    added: int
    alpha: float
    worst: float


def enforce(engine: Any, arm: Any, q: np.ndarray, dt: float, x: np.ndarray, step_dist: Any,
            add_rows: Callable[[np.ndarray, np.ndarray], Any], passes: int
            ) -> tuple[np.ndarray, GuaranteeReport]:
    """Check and, where needed, correct the step x (n,) = qdot from q (n,) over dt.

    ``engine``: the controller's DistanceEngine (its families with rows are checked);
    ``step_dist``: the step's own StepDistances (the pairs' current distances);
    ``add_rows(G, h)``: appends rows G qdot <= h to the step's QP, re-solves and returns the
    new solution (``found``, ``x``). Returns the commanded qdot and a report.
    """
    P = engine.n_candidates
    target = engine.candidate_d_safe()             # (P,) d_safe, inf for unchecked families
    now = np.full(P, np.inf)
    cand, d_now = step_dist.candidates()
    now[cand] = d_now
    # pairs already short: no worse; families without rows keep target inf (not checked)
    target = np.where(np.isfinite(target), np.minimum(target, now), np.inf)
    added = 0
    n_pass = 0
    worst = np.inf
    for n_pass in range(passes + 1):
        short, worst, rows = _short_pairs(engine, arm, q + dt * x, target)
        if not short.size:
            return x, GuaranteeReport(n_pass, added, 1.0, worst)
        if n_pass == passes:
            break
        c, d_next, jac = rows
        G = -jac
        h = (d_next - (target[c] + MARGIN)) / dt + G @ x
        sol = add_rows(G, h)
        added += len(h)
        if not sol.found:
            break
        x = sol.x
    # still short: keep the largest safe fraction of the step
    lo, hi = 0.0, 1.0
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        if _short_pairs(engine, arm, q + mid * dt * x, target)[0].size:
            hi = mid
        else:
            lo = mid
    worst = _short_pairs(engine, arm, q + lo * dt * x, target)[1]
    return lo * x, GuaranteeReport(n_pass, added, lo, worst)


def _short_pairs(engine: Any, arm: Any, q_next: np.ndarray, target: np.ndarray):
    """Candidates that end below their target at q_next; the smallest margin; and their
    (candidate, distance, Jacobian) rows at q_next."""
    dist = engine.compute_frames(arm.frames(q_next))
    cand, d = dist.candidates()
    t = target[cand]
    checked = np.isfinite(t)
    cand, d = cand[checked], d[checked]
    gap = d - t[checked]
    worst = float(gap.min()) if gap.size else np.inf
    short = np.flatnonzero(gap < -SLACK)
    if not short.size:
        return short, worst, None
    jac = dist.jacobians()[checked][short]
    return short, worst, (cand[short], d[short], jac)
