"""The QP of one step (thesis 2.2) and its solution through qpsolvers.

minimise ||J_r qdot + K_r r||^2  s.t.  G qdot <= h, A qdot = b, in solver form
H = 2 J_r^T J_r + damping I, f = 2 K_r J_r^T r (the thesis's damping is 0.001).

A failed or infeasible solve never raises: :func:`solve_qp` reports it, and the controller
commands zero velocity for that step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers

__all__ = ["QPSolution", "objective", "solve_qp", "default_solver", "SOLVER_PREFERENCE"]

#: Fastest first, as measured through qpsolvers on dense QPs of this size (n = 10,
#: m = 100-200): daqp 37-52 us, quadprog 52-70 us, cvxopt 1.0-1.3 ms per solve.
SOLVER_PREFERENCE = ("daqp", "quadprog", "proxqp", "osqp", "cvxopt")


def default_solver() -> str:
    """The fastest installed backend of :data:`SOLVER_PREFERENCE`."""
    for name in SOLVER_PREFERENCE:
        if name in qpsolvers.available_solvers:
            return name
    if qpsolvers.available_solvers:
        return str(qpsolvers.available_solvers[0])
    raise RuntimeError("no QP solver is installed (pip install cvxopt or daqp)")


@dataclass(frozen=True)
class QPSolution:
    """Outcome of one solve: ``x`` (n,) (zeros when not found), ``found``, and ``status``: the
    backend's own status string when it reports one, else "found" / "not found"."""

    x: np.ndarray
    found: bool
    status: str


def objective(Jr: np.ndarray, r: np.ndarray, K: float, damping: float) -> tuple[np.ndarray, np.ndarray]:
    """H (n, n) and f (n,) of the thesis objective (2.2)."""
    H = 2.0 * Jr.T @ Jr
    H.flat[:: H.shape[0] + 1] += damping
    f = 2.0 * K * (Jr.T @ r)
    return H, f


def solve_qp(H: np.ndarray, f: np.ndarray, G: np.ndarray | None, h: np.ndarray | None,
             A: np.ndarray | None, b: np.ndarray | None, solver: str, **options: Any) -> QPSolution:
    """Solve one QP with the named qpsolvers backend; never raises on solver failure."""
    n = f.shape[0]
    try:
        problem = qpsolvers.Problem(H, f, G, h, A, b)
        sol = qpsolvers.solve_problem(problem, solver=solver, **options)
    except Exception as exc:  # noqa: BLE001 - any backend error becomes a reported failure
        return QPSolution(np.zeros(n), False, f"error: {type(exc).__name__}: {exc}")
    status = _status(sol)
    x = sol.x
    if not sol.found or x is None or not np.all(np.isfinite(x)):
        return QPSolution(np.zeros(n), False, status if status != "found" else "not found")
    return QPSolution(np.asarray(x, dtype=np.float64), True, status)


def _status(sol: Any) -> str:
    """The backend's own status when it gives one (cvxopt: "optimal", "unknown", ...), else
    qpsolvers' verdict: "found" / "not found" (daqp and quadprog report no status string)."""
    extras = getattr(sol, "extras", None) or {}
    for key in ("status", "exitflag", "info"):
        if key in extras:
            val = extras[key]
            return str(val) if not isinstance(val, dict) else str(val.get("status", val))
    return "found" if getattr(sol, "found", False) else "not found"
