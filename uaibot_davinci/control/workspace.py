"""The QP workspace of one arm's step, and the per-arm block a step's assembly returns.

:class:`QPWorkspace` holds the solver's arrays in daqp's layout (see ``control.kernels``):
the objective ``H`` (n, n), ``f`` (n,); the rows ``C`` (M, n); their bounds ``bl`` <= ``C
qdot`` <= ``bu`` after the n simple bounds of qdot (``bl``, ``bu``, ``sense`` (n + M,),
``sense`` 5 (``kernels.EQUALITY``) on an equality). The first ``n_eq`` rows are the
equalities of the compiled families (coupling); the distance kernel writes its collision
rows from there (``views``).

There are two sets of row arrays: the step's, and a spare one that the guarantee's check
fills at the next configuration (a re-solve after the check still needs this step's rows).
When the step is taken as checked the next step starts from the spare set (:meth:`swap`).

:class:`ArmBlock` is one arm's part of a step's QP: the rows written in its workspace, its
tasks' value r, the rows per family and the distances they came from. Both controllers use
it (``QPController.assemble``; ``MultiArmController`` stacks the arms' blocks).
"""

from __future__ import annotations

from typing import Any, NamedTuple, Sequence

import numpy as np

from .._lazy import LazyModule
from .qp import QPSolution, solve_daqp, solve_qp
from .results import QPProblem

#: the compiled kernels, imported on first use (numba loads then)
kernels = LazyModule("uaibot_davinci.control.kernels")

__all__ = ["ArmBlock", "QPWorkspace"]


class ArmBlock(NamedTuple):
    """One arm's part of a step's QP (see the module).

    Attributes:
        m: rows written in the arm's workspace (after its n simple bounds; 0 when another
            writer put them elsewhere, e.g. a cart's fused build).
        r: (dim,) the tasks' value, stacked in the controller's task order.
        counts: rows per constraint family name.
        distances: the step's :class:`~uaibot_davinci.robots.distance_rows.StepDistances`.
    """

    m: int
    r: np.ndarray
    counts: dict
    distances: Any


class QPWorkspace:
    """The solver arrays of one arm (see the module).

    Args:
        n: the arm's joints. n_eq: the equality rows of the compiled families, first.
        m: the rows to hold at first (the arrays grow when rows are appended).
    """

    def __init__(self, n: int, n_eq: int, m: int) -> None:
        self.n = int(n)
        self.n_eq = int(n_eq)
        self.resize(m)
        #: the other set of row arrays (C, bu, bl, sense, views): see :meth:`swap`
        self.spare = self.buffers()
        self._spare_firsts = self._firsts
        self.resize(m)
        #: the objective 1/2 x^T H x + f^T x; views into a stacked QP when several arms share
        #: one (:meth:`use_objective`)
        self.H = np.empty((self.n, self.n))
        self.f = np.empty(self.n)

    def use_objective(self, H: np.ndarray, f: np.ndarray) -> None:
        """Write the objective into ``H`` (n, n) and ``f`` (n,) from now on (views of a larger
        QP's, e.g. this arm's diagonal block of a cart's)."""
        if H.shape != (self.n, self.n) or f.shape != (self.n,):
            raise ValueError(f"H must have shape ({self.n}, {self.n}) and f ({self.n},), got "
                             f"{H.shape} and {f.shape}")
        self.H, self.f = H, f

    @property
    def simple_bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(bl, bu, sense) (n,) views: the bounds of qdot itself (sense 5: a locked joint,
        lb = ub)."""
        n = self.n
        return self.bl[:n], self.bu[:n], self.sense[:n]

    def buffers(self) -> tuple:
        """The current row arrays as one tuple (C, bu, bl, sense, views)."""
        return self.C, self.bu, self.bl, self.sense, self.views

    def swap(self) -> None:
        """Exchange the current row arrays with the spare set."""
        current = self.buffers()
        self.C, self.bu, self.bl, self.sense, self.views = self.spare
        self.spare = current
        self._firsts, self._spare_firsts = self._spare_firsts, self._firsts

    def first_rows(self, m: int) -> tuple:
        """(C[:m], bu[:n + m], bl[:n + m], sense[:n + m]): the solver's view of the first m
        rows of the current arrays (made once per row count: four slices cost 0.5 us)."""
        views = self._firsts.get(m)
        if views is None:
            k = self.n + m
            views = self._firsts[m] = (self.C[:m], self.bu[:k], self.bl[:k], self.sense[:k])
        return views

    def resize(self, m: int) -> None:
        """New current row arrays for up to m rows (what they held is dropped)."""
        n = self.n
        m = max(int(m), 1)
        self.C = np.zeros((m, n))
        self.bu = np.zeros(n + m)
        self.bl = np.zeros(n + m)
        self.sense = np.zeros(n + m, dtype=np.int32)
        self._firsts: dict[int, tuple] = {}       # first_rows, per row count
        e = self.n_eq
        #: (C, bu, bl, sense) from the first row after the equalities (the distance kernel's)
        self.views = (self.C[e:], self.bu[e:], self.bl[e:], self.sense[e:])

    def append_rows(self, m: int, G: np.ndarray, h: np.ndarray, equality: bool = False) -> int:
        """Add rows G qdot <= h (or = h), G (k, n), h (k,), after row m, growing the arrays if
        needed (what is written is kept); returns the new row count."""
        n = self.n
        k = len(h)
        if m + k > self.C.shape[0]:
            old = (self.C[:m].copy(), self.bu[:n + m].copy(), self.bl[:n + m].copy(),
                   self.sense[:n + m].copy())
            self.resize(2 * (m + k))
            self.C[:m], self.bu[:n + m], self.bl[:n + m], self.sense[:n + m] = old
        self.C[m:m + k] = G
        self.bu[n + m:n + m + k] = h
        self.bl[n + m:n + m + k] = h if equality else -kernels.INF
        self.sense[n + m:n + m + k] = kernels.EQUALITY if equality else 0
        return m + k

    def equalities(self, m: int) -> np.ndarray:
        """(m,) which of the first m rows are equalities."""
        return self.sense[self.n:self.n + m] == kernels.EQUALITY

    def problem(self, m: int, r: np.ndarray, state: Any = None,
                bound_families: Sequence = ()) -> QPProblem:
        """The QP held in the arrays (m rows) in qpsolvers' form (copies); r: the task value
        it was built from. With ``state`` (a StepState), ``G``, ``h`` (and ``A``, ``b``) end
        with the rows each of ``bound_families`` (the families written as simple bounds)
        gives there (its own ``rows``), and the problem keeps the state."""
        qp = self._problem(m, r)
        if state is None:
            return qp
        Gs, hs = [] if qp.G is None else [qp.G], [] if qp.h is None else [qp.h]
        As, bs = [] if qp.A is None else [qp.A], [] if qp.b is None else [qp.b]
        for c in bound_families:
            rw = c.rows(state)
            (As if rw.equality else Gs).append(rw.G)
            (bs if rw.equality else hs).append(rw.h)
        return QPProblem(qp.H, qp.f, np.vstack(Gs) if Gs else None,
                         np.concatenate(hs) if hs else None, np.vstack(As) if As else None,
                         np.concatenate(bs) if bs else None, qp.r, qp.lb, qp.ub, state)

    def _problem(self, m: int, r: np.ndarray) -> QPProblem:
        """:meth:`problem` of the arrays alone."""
        n = self.n
        eq = self.equalities(m)
        ineq = ~eq
        C, bu = self.C[:m], self.bu[n:n + m]
        G = C[ineq].copy() if ineq.any() else None
        h = bu[ineq].copy() if ineq.any() else None
        A = C[eq].copy() if eq.any() else None
        b = bu[eq].copy() if eq.any() else None
        lb = np.where(self.bl[:n] <= -kernels.INF, -np.inf, self.bl[:n])
        ub = np.where(self.bu[:n] >= kernels.INF, np.inf, self.bu[:n])
        bounded = bool(np.isfinite(lb).any() or np.isfinite(ub).any())
        return QPProblem(self.H.copy(), self.f.copy(), G, h, A, b, r,
                         lb if bounded else None, ub if bounded else None)

    def solve(self, m: int, r: np.ndarray, solver: str, options: dict) -> QPSolution:
        """Solve the QP held in the arrays (m rows) with backend ``solver`` (daqp: its own
        layout, no copies; any other: :meth:`problem` through qpsolvers)."""
        if solver == "daqp":
            return solve_daqp(self.H, self.f, *self.first_rows(m), options)
        qp = self.problem(m, r)
        return solve_qp(qp.H, qp.f, qp.G, qp.h, qp.A, qp.b, solver, qp.lb, qp.ub, **options)
