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

A pair's target is d_safe - SLACK (1e-5 m), or its current distance when it is already
closer than that (recovering pairs must not get worse). With a clear start and any dt, every
step therefore ends with every controlled pair at >= d_safe - 1e-5 m, to within the
distances' tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .._lazy import LazyModule

__all__ = ["GuaranteeReport", "enforce"]

#: the compiled row kernels, imported on first use
robot_kernels = LazyModule("uaibot_davinci.robots.kernels")

#: Margin the added rows aim above a pair's target, m (absorbs their own linearisation).
MARGIN = 2e-5
#: How far below d_safe a step may end a pair, m (rounding and the distances' tolerance).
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


def enforce(engine: Any, q: np.ndarray, dt: float, x: np.ndarray, step_dist: Any,
            add_rows: Callable[[np.ndarray, np.ndarray], Any], passes: int, qp: Any = None
            ) -> tuple[np.ndarray, GuaranteeReport, tuple]:
    """Check and, where needed, correct the step x (n,) = qdot from q (n,) over dt.

    ``engine``: the controller's DistanceEngine (its families with rows are checked);
    ``step_dist``: the step's own StepDistances (the pairs' distances at q);
    ``add_rows(G, h)``: appends rows G qdot <= h to the step's QP, re-solves and returns the
    new solution (``found``, ``x``); ``qp``: spare solver arrays the checks write their
    collision rows into. Returns the commanded qdot, a report, and the last check
    ``(q_next, StepDistances, rows written, frames at q_next)``: the next step's distances,
    rows and frames when it starts from q_next = q + dt qdot exactly.
    """
    check = (step_dist.d_cand, SLACK)             # targets min(d_safe, distance at q)
    added = 0
    n_pass = 0
    for n_pass in range(passes + 1):
        q_next = q + x * dt
        dist, F = engine.compute_q(q_next, qp, check)
        if not dist.short:
            return x, GuaranteeReport(n_pass, added, 1.0, dist.worst), \
                (q_next, dist, engine.n_rows_written, F)
        if n_pass == passes:
            break
        c, d_next, jac = _short_rows(engine, dist, step_dist.d_cand)
        G = -jac
        h = (d_next - (_targets(engine, c, step_dist.d_cand) + MARGIN)) / dt + G @ x
        sol = add_rows(G, h)
        added += len(h)
        if not sol.found:
            break
        x = sol.x
    # still short: keep the largest safe fraction of the step
    lo, hi = 0.0, 1.0
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        if engine.compute_q(q + mid * dt * x, qp, check)[0].short:
            hi = mid
        else:
            lo = mid
    x = lo * x
    q_next = q + x * dt
    dist, F = engine.compute_q(q_next, qp, check)
    return x, GuaranteeReport(n_pass, added, lo, dist.worst), (q_next, dist,
                                                                engine.n_rows_written, F)


def _targets(engine: Any, cand: np.ndarray, d_ref: np.ndarray) -> np.ndarray:
    """The targets of candidates ``cand``, as the kernel's check computes them
    (``robots.kernels.check_target``: d_safe - SLACK, or the distance at q where that is
    already smaller)."""
    out = np.empty(len(cand))
    robot_kernels.check_targets(np.ascontiguousarray(engine.candidate_d_safe()[cand]),
                                np.ascontiguousarray(d_ref[cand]), SLACK, out)
    return out


def short_index(engine: Any, dist: Any, d_ref: np.ndarray) -> np.ndarray:
    """Indices among the rows of ``dist`` (a check's StepDistances) of every pair that ends
    below its target (the rows the kernel counted as short); ``d_ref``: the distances where
    the step starts."""
    cand, d = dist.candidates()
    checked = np.isfinite(engine.candidate_d_safe()[cand])     # families with rows, as the
    return np.flatnonzero(checked & (d < _targets(engine, cand, d_ref)))   # kernel gates it


def added_row_bounds(engine: Any, dist: Any, d_ref: np.ndarray, idx: np.ndarray,
                     dt: float) -> np.ndarray:
    """The first term of the added rows' bounds, (d(q+) - (target + MARGIN)) / dt, of rows
    ``idx`` of a check (see :func:`enforce`; the caller adds G qdot)."""
    cand, d = dist.candidates()
    return (d[idx] - (_targets(engine, cand[idx], d_ref) + MARGIN)) / dt


def _short_rows(engine: Any, dist: Any, d_ref: np.ndarray):
    """(candidate, distance, Jacobian row) at the checked configuration of every pair that
    ends below its target (the rows the kernel counted as short)."""
    cand, d = dist.candidates()
    short = short_index(engine, dist, d_ref)
    return cand[short], d[short], dist.jacobians()[short]
