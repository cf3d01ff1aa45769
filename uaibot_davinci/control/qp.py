"""The QP of one step (thesis 2.2) and its solution: daqp directly, or any qpsolvers backend.

minimise ||J_r qdot + K_r r||^2  s.t.  G qdot <= h, A qdot = b, lb <= qdot <= ub, in solver
form H = 2 J_r^T J_r + damping I, f = 2 K_r J_r^T r (the thesis's damping is 0.001). The
joint limits (3.11) are simple bounds lb, ub: exactly the rows xi (q_min - q) <= qdot <=
xi (q_max - q), which daqp handles as bounds (cheaper than rows).

The default backend, daqp, is called directly (its Python entry on our arrays: no problem
object, no conversion); every other backend goes through qpsolvers, which is imported only
then. A failed or infeasible solve never raises: :func:`solve_qp` reports it, and the
controller commands zero velocity for that step.
"""

from __future__ import annotations

import importlib.util
import math
from typing import Any, NamedTuple

import numpy as np

__all__ = ["QPSolution", "objective", "solve_qp", "solve_daqp", "default_solver", "available_solvers",
           "daqp_installed", "SOLVER_PREFERENCE"]

#: Fastest first, as measured on this controller's QPs (n = 9, 70-135 rows): daqp called
#: directly ~15 us, through qpsolvers 40-70 us; quadprog 45-60 us; cvxopt 1.0-1.3 ms.
SOLVER_PREFERENCE = ("daqp", "quadprog", "proxqp", "osqp", "cvxopt")
#: builds a named tuple from its fields without the generated __new__ (the hot path's)
_new_tuple = tuple.__new__
#: What daqp takes as "no bound".
_DAQP_INF = 1e30
#: daqp's exit flags: 1 optimal, 2 soft optimal; below 1 a failure.
_DAQP_STATUS = {1: "optimal", 2: "soft optimal", -1: "infeasible", -2: "cycling",
                -3: "unbounded", -4: "iteration limit", -5: "nonconvex", -6: "initial point infeasible"}


def daqp_installed() -> bool:
    """Whether daqp is installed (the default backend, called directly)."""
    return importlib.util.find_spec("daqp") is not None


def available_solvers() -> list[str]:
    """Installed backends: daqp (direct) and qpsolvers' list (imports qpsolvers)."""
    import qpsolvers
    names = list(qpsolvers.available_solvers)
    if daqp_installed() and "daqp" not in names:
        names.insert(0, "daqp")
    return names


def default_solver() -> str:
    """The fastest installed backend of :data:`SOLVER_PREFERENCE` (daqp after ``pip install``)."""
    if daqp_installed():
        return "daqp"
    names = available_solvers()
    for name in SOLVER_PREFERENCE:
        if name in names:
            return name
    if names:
        return str(names[0])
    raise RuntimeError("no QP solver is installed (pip install daqp or cvxopt)")


class QPSolution(NamedTuple):
    """Outcome of one solve: ``x`` (n,) (zeros when not found), ``found``, and ``status``: the
    backend's own status string when it reports one, else "found" / "not found"; ``duals``:
    daqp's multiplier of each bound and row (0: inactive, < 0: at its lower bound), when the
    backend gives them. (Immutable; a named tuple, built once per solve: 0.2 us where a frozen
    dataclass took 1.2.)"""

    x: np.ndarray
    found: bool
    status: str
    duals: np.ndarray | None = None


def objective(Jr: np.ndarray, r: np.ndarray, K: float, damping: float) -> tuple[np.ndarray, np.ndarray]:
    """H (n, n) and f (n,) of the thesis objective (2.2)."""
    H = 2.0 * Jr.T @ Jr
    H.flat[:: H.shape[0] + 1] += damping
    f = 2.0 * K * (Jr.T @ r)
    return H, f


def solve_qp(H: np.ndarray, f: np.ndarray, G: np.ndarray | None, h: np.ndarray | None,
             A: np.ndarray | None, b: np.ndarray | None, solver: str,
             lb: np.ndarray | None = None, ub: np.ndarray | None = None,
             **options: Any) -> QPSolution:
    """Solve one QP with the named backend; never raises on solver failure.

    H (n, n), f (n,); G (m, n), h (m,); A (p, n), b (p,); lb, ub (n,) (infinite entries:
    no bound). ``options`` go to the backend.
    """
    n = f.shape[0]
    try:
        if solver == "daqp":
            return _solve_daqp(H, f, G, h, A, b, lb, ub, options)
        import qpsolvers
        problem = qpsolvers.Problem(H, f, G, h, A, b, lb, ub)
        sol = qpsolvers.solve_problem(problem, solver=solver, **options)
    except Exception as exc:  # noqa: BLE001 - any backend error becomes a reported failure
        return QPSolution(np.zeros(n), False, f"error: {type(exc).__name__}: {exc}")
    status = _status(sol)
    x = sol.x
    if not sol.found or x is None or not np.all(np.isfinite(x)):
        return QPSolution(np.zeros(n), False, status if status != "found" else "not found")
    return QPSolution(np.asarray(x, dtype=np.float64), True, status)


def _solve_daqp(H, f, G, h, A, b, lb, ub, options) -> QPSolution:
    """daqp on stacked arrays: the n simple bounds first, then G rows, then A rows (equal
    upper and lower bounds, sense 5)."""
    n = f.shape[0]
    mg = 0 if G is None else G.shape[0]
    me = 0 if A is None else A.shape[0]
    C = np.empty((mg + me, n))
    bu = np.empty(n + mg + me)
    bl = np.empty(n + mg + me)
    sense = np.zeros(n + mg + me, dtype=np.int32)
    if ub is None:
        bu[:n] = _DAQP_INF
    else:
        np.minimum(ub, _DAQP_INF, out=bu[:n])
    if lb is None:
        bl[:n] = -_DAQP_INF
    else:
        np.maximum(lb, -_DAQP_INF, out=bl[:n])
    if mg:
        C[:mg] = G
        bu[n:n + mg] = h
        bl[n:n + mg] = -_DAQP_INF
    if me:
        C[mg:] = A
        bu[n + mg:] = b
        bl[n + mg:] = b
        sense[n + mg:] = 5
    return solve_daqp(H, f, C, bu, bl, sense, options)


def solve_daqp(H: np.ndarray, f: np.ndarray, C: np.ndarray, bu: np.ndarray, bl: np.ndarray,
               sense: np.ndarray, options: dict) -> QPSolution:
    """daqp on arrays already in its layout: ``bl <= (x, C x) <= bu`` (the first n entries
    the simple bounds, infinite at +-1e30), ``sense`` 5 on equality rows."""
    solve = _daqp_solve if _daqp_solve is not None else _load_daqp()
    try:
        # (no keyword arguments unless there are options: daqp's keyword path costs ~5 us)
        x, fval, flag, info = solve(H, f, C, bu, bl, sense, **options) if options \
            else solve(H, f, C, bu, bl, sense)
    except Exception as exc:  # noqa: BLE001 - any backend error becomes a reported failure
        return QPSolution(np.zeros(f.shape[0]), False, f"error: {type(exc).__name__}: {exc}")
    # the objective 1/2 x'Hx + f'x is finite exactly when x is (H, f are): one float to test
    if flag == 1 and math.isfinite(fval):
        return _new_tuple(QPSolution, (x, True, "optimal", info.get("lam")))   # the hot path
    status = _DAQP_STATUS.get(flag, f"exitflag {flag}")
    if flag < 1 or not math.isfinite(fval):
        return QPSolution(np.zeros(f.shape[0]), False, status)
    return QPSolution(x, True, status, info.get("lam"))


def _load_daqp() -> Any:
    """daqp.solve, imported on the first solve."""
    global _daqp_solve
    import daqp
    _daqp_solve = daqp.solve
    return _daqp_solve


#: daqp.solve, imported on the first solve
_daqp_solve: Any = None


def _status(sol: Any) -> str:
    """The backend's own status when it gives one (cvxopt: "optimal", "unknown", ...), else
    qpsolvers' verdict: "found" / "not found" (daqp and quadprog report no status string)."""
    extras = getattr(sol, "extras", None) or {}
    for key in ("status", "exitflag", "info"):
        if key in extras:
            val = extras[key]
            return str(val) if not isinstance(val, dict) else str(val.get("status", val))
    return "found" if getattr(sol, "found", False) else "not found"
