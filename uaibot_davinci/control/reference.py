"""The QP of one step, written out plainly: the reference the compiled path is tested against.

:func:`build_qp` is the method of ``docs/method.md`` in numpy, nothing fused and nothing
cached: the objective sum_i w_i ||J_i qdot + K_i r_i||^2 + damping ||qdot||^2 (2.2), in solver
form H = 2 sum_i w_i J_i^T J_i + damping I, f = 2 sum_i w_i K_i J_i^T r_i (a moving target's
feedforward added to r_i as r_t / K_i), and every constraint family's own rows (3.18)
stacked in order: inequalities G qdot <= h, equalities A qdot = b. The controller writes the
same problem with compiled kernels (its joint and speed limits and setup lock as simple
bounds, its collision rows from the distance kernel); ``tests/control/test_reference_assembly.py`` checks
them equal family by family.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .constraints import Constraint, StepState
from .results import QPProblem
from .tasks import Task

__all__ = ["build_qp"]


def build_qp(state: StepState, tasks: Sequence[Task], constraints: Sequence[Constraint],
             K: float = 2.0, damping: float = 1e-3) -> QPProblem:
    """The step's QP at ``state`` (q, frames, distances, dt: a :class:`StepState`) from
    ``tasks`` (each with its gain, default ``K``, and weight) and ``constraints`` (their
    :meth:`~.constraints.Constraint.rows`, as rows: no simple bounds). Returns H (n, n),
    f (n,), G (m, n), h (m,), A (p, n), b (p,) (None when empty) and r, the tasks' values."""
    n = state.arm.n
    H, f, rs = damping * np.eye(n), np.zeros(n), []
    for task in tasks:                                   # objective (2.2), summed
        r, J = task.evaluate_state(state)
        k = K if task.gain is None else task.gain
        e = r + task.feedforward() / k if task.moving else r
        H += 2.0 * task.weight * J.T @ J
        f += 2.0 * task.weight * k * J.T @ e
        rs.append(r)
    ineq, eq = [], []
    for c in constraints:                                # rows (3.18), stacked
        rows = c.rows(state)
        (eq if rows.equality else ineq).append(rows)
    G, h = (np.vstack([w.G for w in ineq]), np.concatenate([w.h for w in ineq])) if ineq \
        else (None, None)
    A, b = (np.vstack([w.G for w in eq]), np.concatenate([w.h for w in eq])) if eq \
        else (None, None)
    return QPProblem(H, f, G, h, A, b, np.concatenate(rs) if rs else np.zeros(0))
