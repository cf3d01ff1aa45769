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
   q + alpha dt qdot, and command alpha qdot. Among moving obstacles standing still is no
   safer (the obstacle keeps coming): when even alpha = 0 falls short, no fraction can be
   relied on, the fraction whose worst pair ends best is kept, and the report names the
   pairs that miss their targets (the step is reported softened: an obstacle faster than
   the arm can get away).

A pair's target is d_safe - SLACK (1e-5 m), or its current distance when it is already
closer than that (recovering pairs must not get worse, as measured); a clear pair meets the
floor with its certified lower bound (distance - gap). With a clear start and any dt, every
step therefore ends with every controlled pair's true distance at >= d_safe - 1e-5 m: a
fixed floor, which no run creeps below however long it presses against a wall.

4. then the whole step, not only its end: :func:`certify_path` proves that along the straight
   joint path q + s dt qdot, s in [0, 1], no pair comes below its target - PATH_SLACK
   (conservative advancement: lower bounds from the distances measured at points of the
   path and a bound on how far and how fast any point can move between them,
   ``robots.kernels.engine_sweep``), measuring more points where it must, and shortens the
   step to the part it certified otherwise. A thin plate cannot be crossed inside a step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .._lazy import LazyModule

__all__ = ["GuaranteeReport", "enforce", "enforce_measured", "measured_targets", "certify_path",
           "best_fraction", "kept_fraction", "missed_pairs"]

#: the compiled row kernels, imported on first use
robot_kernels = LazyModule("uaibot_davinci.robots.kernels")

#: Margin the added rows aim above a pair's target, m (absorbs their own linearisation).
MARGIN = 2e-5
#: How far below d_safe a step may end a pair, m (rounding and the distances' tolerance).
SLACK = 1e-5
#: Bisection steps of the step shortening (alpha to within 2^-12).
BISECTIONS = 12
#: How far below its end-of-step target a pair may come inside a step, m (what the path
#: check certifies: the promise d_safe - 0.1 mm holds along the whole path).
PATH_SLACK = 5e-5
#: The shortest piece of a step the path check measures, as a fraction of the step: where
#: even that cannot be certified the step ends at the part certified so far.
PATH_MIN_PIECE = 1.0 / 64


@dataclass(frozen=True)
class GuaranteeReport:
    """What the check did in one step: ``passes`` re-solves with added rows, ``added`` rows
    in all, ``alpha`` the fraction of the step kept (1: none shortened), ``worst`` the
    smallest (true distance - target) at the commanded step's end, m (inf: no pair);
    ``path``: the step's whole straight path was certified (False only among moving
    obstacles, where the step is kept rather than cut: see :func:`certify_path`);
    ``missed``: the pairs that end the step below their targets (only among moving
    obstacles, when no fraction of the step meets them), each a dict as a softened step's
    ``violations`` (family, link, primitive, obstacle, obstacle_link, distance (m), excess:
    the shortfall per second of the step, m/s)."""

    passes: int
    added: int
    alpha: float
    worst: float
    path: bool = True
    missed: tuple = ()

    @classmethod
    def of(cls, passes: int, added: int, alpha: float, worst: float,
           path: bool = True) -> "GuaranteeReport":
        """The same report without the generated ``__init__`` (a frozen dataclass's assigns
        field by field): the check's per-step constructor."""
        obj = _new_object(cls)
        _set_attribute(obj, "__dict__", {"passes": passes, "added": added, "alpha": alpha,
                                         "worst": worst, "path": path})
        return obj


_new_object = object.__new__
_set_attribute = object.__setattr__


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
        q_next, dist, F = _check_step(engine, q, x, dt, qp, check)
        if not dist.short:
            return x, GuaranteeReport.of(n_pass, added, 1.0, dist.worst), \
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
    # still short: keep the largest safe fraction of the step (among moving obstacles, when
    # standing still falls short too, the fraction that ends the worst pair best)
    lo = kept_fraction(lambda s: engine.compute_q(q + s * dt * x, qp, check)[0],
                       engine.has_moving)
    x = lo * x
    q_next, dist, F = _check_step(engine, q, x, dt, qp, check)
    missed = missed_pairs(engine, dist, step_dist.d_cand, dt) if dist.short else ()
    return x, GuaranteeReport(n_pass, added, lo, dist.worst, missed=missed), \
        (q_next, dist, engine.n_rows_written, F)


def _check_step(engine: Any, q: np.ndarray, x: np.ndarray, dt: float, qp: Any,
                check: tuple) -> tuple:
    """The check of the step x from q over dt: the distances at q + x dt with ``check``, and
    the sweep of the path walked back from there; returns (q + x dt, distances, frames)."""
    dq = x * -dt                     # -dt x (two numpy operations, not three: 1 us)
    q_next = q - dq                  # q + x dt, bit for bit (IEEE: -(a b) = (-a) b exactly)
    dist, F = engine.compute_q(q_next, qp, check, (dq, PATH_SLACK, -1.0))
    return q_next, dist, F


def safe_fraction(short_at: Callable[[float], bool]) -> float:
    """A safe fraction s in [0, 1] of a step that falls short at s = 1: bisection
    (BISECTIONS halvings) on ``short_at(s)``, True where the step shortened to s still falls
    short; the largest one only where safety is monotone along the step."""
    lo, hi = 0.0, 1.0
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        if short_at(mid):
            hi = mid
        else:
            lo = mid
    return lo


#: The fractions of a step :func:`best_fraction` compares (the longest first).
FRACTIONS = tuple(k / 8.0 for k in range(8, -1, -1))


def best_fraction(worst_at: Callable[[float], float]) -> float:
    """The fraction s of a step among :data:`FRACTIONS` whose end leaves the worst pair
    best (``worst_at(s)``: the smallest distance - target there): where no fraction meets
    every target (an obstacle coming faster than the arm can leave), the step that loses
    least rather than standing still."""
    best, s_best = -np.inf, 1.0
    for s in FRACTIONS:
        w = worst_at(s)
        if w > best:
            best, s_best = w, s
    return s_best


def kept_fraction(at: Callable[[float], Any], moving: bool) -> float:
    """The fraction of a step whose end falls short to keep (``at(s)``: the check at the
    fraction s, its ``short`` and ``worst``): the largest safe one (:func:`safe_fraction`),
    or, among moving obstacles (``moving``) when standing still falls short too, the one
    whose worst pair ends best (:func:`best_fraction`)."""
    if moving and at(0.0).short:
        return best_fraction(lambda s: at(s).worst)
    return safe_fraction(lambda s: at(s).short)


def missed_pairs(engine: Any, dist: Any, d_ref: np.ndarray, dt: float) -> tuple:
    """The pairs of a check ``dist`` that end below their targets (``d_ref``: the
    distances where the step starts), each a dict (family, link, primitive, obstacle,
    obstacle_link, distance (m), excess: the shortfall / dt, m/s), as a softened step's
    violations."""
    cand, d, target = _compared(engine, dist, d_ref)
    return tuple({**engine.describe(int(cand[j])), "distance": float(d[j]),
                  "excess": float((target[j] - d[j]) / dt)}
                 for j in short_index(engine, dist, d_ref).tolist())


def _targets(engine: Any, cand: np.ndarray, d_ref: np.ndarray) -> np.ndarray:
    """The targets of candidates ``cand``, as the kernel's check computes them
    (``robots.kernels.check_target``: d_safe - SLACK, or the distance at q where that is
    already smaller)."""
    out = np.empty(len(cand))
    robot_kernels.check_targets(np.ascontiguousarray(engine.candidate_d_safe()[cand]),
                                np.ascontiguousarray(d_ref[cand]), SLACK, out)
    return out


def _compared(engine: Any, dist: Any, d_ref: np.ndarray) -> tuple:
    """(candidate (k,), distance the check compares (k,), target (k,)) of every row of a
    check, as ``robots.kernels.check_margin`` compares them: the certified lower bound
    against the floor, the measured distance against a recovering pair's own."""
    cand, d = dist.candidates()
    gap = dist.gaps()
    target = _targets(engine, cand, d_ref)
    floor = engine.candidate_d_safe()[cand] - SLACK
    lower = np.isfinite(gap) & (target >= floor)
    return cand, np.where(lower, d - gap, d), target


def short_index(engine: Any, dist: Any, d_ref: np.ndarray) -> np.ndarray:
    """Indices among the rows of ``dist`` (a check's StepDistances) of every pair that ends
    below its target (the rows the kernel counted as short); ``d_ref``: the distances where
    the step starts."""
    cand, d, target = _compared(engine, dist, d_ref)
    checked = np.isfinite(engine.candidate_d_safe()[cand])     # families with rows, as the
    return np.flatnonzero(checked & (d < target))              # kernel gates it


def added_row_bounds(engine: Any, dist: Any, d_ref: np.ndarray, idx: np.ndarray,
                     dt: float) -> np.ndarray:
    """The first term of the added rows' bounds, (d(q+) - (target + MARGIN)) / dt, of rows
    ``idx`` of a check (see :func:`enforce`; the caller adds G qdot)."""
    _, d, target = _compared(engine, dist, d_ref)
    return (d[idx] - (target[idx] + MARGIN)) / dt


def _short_rows(engine: Any, dist: Any, d_ref: np.ndarray):
    """(candidate, distance, Jacobian row) at the checked configuration of every pair that
    ends below its target (the rows the kernel counted as short)."""
    cand, d, _ = _compared(engine, dist, d_ref)
    short = short_index(engine, dist, d_ref)
    return cand[short], d[short], dist.jacobians()[short]


def march(start: Any, end: Any, measure: Callable[[float], Any],
          certified: Callable[[Any, float, float], bool]) -> tuple[float, Any, bool]:
    """Conservative advancement over one step, whatever measures it (one arm or a cart):
    the largest s* in [0, 1] such that the path is certified on [0, s*] (the caller has
    tried the whole step from its end first: the check's own sweep).

    ``start``, ``end``: the measurements at s = 0 and s = 1; ``measure(s)``: a measurement
    at s, or None when it misses its targets there; ``certified(m, s, h)``: the path from
    the measurement m at s over the signed share h of the step is certified. A piece
    [s, s + h] is certified in two halves, the first from s and the second, backwards, from
    s + h; pieces halve (to :data:`PATH_MIN_PIECE`) and grow again. Returns (s*, the
    measurement at s*, whether anything was measured)."""
    if certified(start, 0.0, 0.5) and certified(end, 1.0, -0.5):
        return 1.0, end, False
    s, h = 0.0, 0.5
    cur = start
    while s < 1.0:
        h = min(h, 1.0 - s)
        if certified(cur, s, 0.5 * h):
            last = s + h >= 1.0
            nxt = end if last else measure(s + h)
            if nxt is not None and certified(nxt, 1.0 if last else s + h, -0.5 * h):
                s = 1.0 if last else s + h
                cur = nxt
                h *= 2.0
                continue
        h *= 0.5
        if h < PATH_MIN_PIECE:
            break
    return s, cur, True


def certify_path(engine: Any, q: np.ndarray, dt: float, x: np.ndarray, start: tuple,
                 end: tuple, d_ref: np.ndarray, qp: Any = None) -> tuple[float, tuple | None]:
    """The part of the step x (n,) = qdot from q (n,) over dt that is certified: every pair
    of the checked families keeps its target - :data:`PATH_SLACK` at every point of the
    straight joint path q + s dt x for s in [0, s*]; returns (s*, the measurement at its end).

    ``start``: ``(StepDistances, frames)`` at q; ``end``: ``(StepDistances, frames)`` at
    q + dt x (the step's check, which met its targets, and walked the step back from there:
    its ``sweep_short``); ``d_ref`` (P,): the distances where the step starts (the targets'
    reference); pieces as :func:`march` makes them (``DistanceEngine.sweep_margin``), each
    end measured with ``qp`` as the check's arrays. The measurement returned is ``(q_s,
    StepDistances, rows written, frames)`` at the certified end, as :func:`enforce` returns
    its check, when the pieces measured anything (None: the check stands). The moving
    obstacles are back where the check saw them (s = 1) when it returns.
    """
    if end[0].sweep_short == 0:
        return 1.0, None                 # walked back from its end by the check: certified
    dx = x * dt
    moving = engine.has_moving
    check = (d_ref, SLACK)

    def at(s: float) -> np.ndarray:
        return q if s == 0.0 else (q + dx if s == 1.0 else q + (s * x) * dt)

    def measure(s: float) -> tuple | None:
        qs = at(s)                                   # as the loop will integrate it
        if moving:
            engine.place_moving(s)
        dist, F = engine.compute_q(qs, qp, check)
        return None if dist.short else (qs, dist, engine.n_rows_written, F)

    def certified(m: tuple, s: float, h: float) -> bool:
        if moving:
            engine.place_moving(s)                   # (the obstacles where m saw them)
        return engine.sweep_margin(m[0], m[3], m[1], h * dx, d_ref, SLACK, PATH_SLACK,
                                   h)[1] == 0

    first = (q, start[0], 0, start[1])
    last = (q + dx, end[0], 0, end[1])
    frac, meas, measured = march(first, last, measure, certified)
    if moving:
        engine.place_moving(1.0)
    if not measured:
        return 1.0, None
    if frac >= 1.0:
        # the pieces' measurements overwrote the check's arrays: measure its end again
        dist, F = engine.compute_q(q + dx, qp, check)
        return 1.0, (q + dx, dist, engine.n_rows_written, F)
    return frac, (meas if frac > 0.0 else None)


def measured_targets(d: np.ndarray, d_safe: float) -> np.ndarray:
    """The targets (m,) of distances ``d`` (m,) at the step's start, as the kernel's check
    sets them: d_safe - SLACK, or the distance itself where it is already smaller (a
    recovering pair must not get worse)."""
    return np.minimum(d_safe - SLACK, d)


def enforce_measured(measure: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                     q: np.ndarray, dt: float, x: np.ndarray, targets: np.ndarray,
                     add_rows: Callable[[np.ndarray, np.ndarray], Any], passes: int
                     ) -> tuple[np.ndarray, int, float]:
    """:func:`enforce` for distances a constraint family measures itself
    (``constraints.DistanceConstraint``): ``measure(q)`` -> (d (m,), grad (m, n)) at q;
    every distance must end the step x (n,) from q over dt at or above its target
    (``targets`` (m,): :func:`measured_targets`). Short ones get the row linearised at the
    step's end, -grad(q+) qdot' <= (d(q+) - target - MARGIN)/dt - grad(q+) qdot
    (``add_rows(G, h)`` appends and re-solves, at most ``passes`` times); if still short, the
    step is shortened by bisection. Returns (qdot, rows added, fraction kept)."""
    added = 0
    for n_pass in range(passes + 1):
        d, grad = measure(q + dt * x)
        short = d < targets
        if not short.any():
            return x, added, 1.0
        if n_pass == passes:
            break
        G = -grad[short]
        h = (d[short] - (targets[short] + MARGIN)) / dt + G @ x
        sol = add_rows(G, h)
        added += len(h)
        if not sol.found:
            break
        x = sol.x
    lo = safe_fraction(lambda s: bool((measure(q + s * dt * x)[0] < targets).any()))
    return lo * x, added, lo
