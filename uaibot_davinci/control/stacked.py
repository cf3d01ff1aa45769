"""One QP stacked from several sources of rows, solved with only the rows that can matter.

A multi-arm step has several hundred collision rows (every pair within its mu), and the
solver's setup costs in proportion to them although a few dozen are ever active. So the
rows are gathered lazily, and the answer is still the full problem's:

1. gather the equalities and every inequality row that the predicted step ``x_pred`` (the
   previous step's answer) brings close to its bound (``G x_pred >= SCALE h - MARGIN``);
2. solve the QP with those rows only;
3. gather every row the solution violates (by more than ``VIOLATION``) and solve again;
   stop when none is.

The final x satisfies every row and is optimal for a relaxation of the full problem, hence
optimal for the full problem (it is strictly convex: one optimum). An infeasible relaxation
means an infeasible full problem.

A source is one block of rows: ``C`` (m, n_a) on the columns ``col:col + n_a`` of the
stacked x; rows with another arm also have that arm's block (in ``C2``, on that arm's
columns), and the rows' bounds ``bu``, ``bl``, ``sense`` lie at ``off + i`` (the source's own
arrays start with its simple bounds: ``off`` entries).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._lazy import LazyModule
from .qp import QPSolution, solve_daqp

kernels = LazyModule("uaibot_davinci.control.kernels")

__all__ = ["RowSource", "StackedQP"]

#: First gather: rows whose value at the predicted step reaches SCALE of their bound, less
#: MARGIN (m/s or rad/s); a guess (the result does not depend on it, its cost does).
SCALE = 0.6
MARGIN = 1e-4
#: A row the solution violates by more than this is gathered and the QP solved again.
VIOLATION = 1e-9
@dataclass
class RowSource:
    """One block of rows (see the module): arrays, where its rows' bounds start (``off``),
    how many rows it holds now (``m``), its columns (``col``), the other arms' blocks
    (``C2`` (m, n_other), ``row_other`` (m,): which other arm, -1 none; ``other_col``,
    ``other_n``: that arm's first column and joints), and whether its inequality rows are
    collision rows (``soft``: given a slack when the step is infeasible)."""

    C: np.ndarray
    bu: np.ndarray
    bl: np.ndarray
    sense: np.ndarray
    off: int
    m: int
    col: int
    C2: np.ndarray
    row_other: np.ndarray
    other_col: np.ndarray
    other_n: np.ndarray
    soft: bool = False


_NO_BLOCK = np.zeros((1, 0))
_NO_ROW = np.full(1, -1, dtype=np.int64)
_NO_COL = np.zeros(1, dtype=np.int64)


class StackedQP:
    """The stacked arrays of a QP over N variables and the lazy solve over row sources."""

    def __init__(self, N: int, capacity: int = 64, blocks: Any = None) -> None:
        self.N = int(N)
        #: the blocks of H (offsets, e.g. one per arm): solved in u = T^-1 x with T^T H T = I
        #: (each block's Cholesky factor), which spares daqp factoring H (N^3) every step
        self.blocks = None if blocks is None else np.ascontiguousarray(blocks, dtype=np.int64)
        self._alloc(max(int(capacity), 1))
        self.H = np.zeros((self.N, self.N))
        self.f = np.zeros(self.N)
        self._T = np.zeros((self.N, self.N))
        self._I = np.eye(self.N)
        self._ft = np.zeros(self.N)
        #: rows gathered by the last solve, and solves it took
        self.rows = 0
        self.solves = 0

    def _alloc(self, M: int) -> None:
        N = self.N
        self.C = np.zeros((M, N))
        self.bu = np.zeros(N + M)
        self.bl = np.zeros(N + M)
        self.sense = np.zeros(N + M, dtype=np.int32)
        # the same problem in u (see ``blocks``): the bounds of x become rows
        self._Ct = np.zeros((N + M, N))
        self._bt = np.zeros(N + M)
        self._blt = np.zeros(N + M)
        self._st = np.zeros(N + M, dtype=np.int32)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(bl, bu) (N,) views: the simple bounds to fill before solving."""
        return self.bl[:self.N], self.bu[:self.N]

    def _ensure(self, total: int) -> None:
        if total > self.C.shape[0]:
            N = self.N
            keep = (self.bl[:N].copy(), self.bu[:N].copy(), self.sense[:N].copy())
            self._alloc(2 * total)
            self.bl[:N], self.bu[:N], self.sense[:N] = keep

    @staticmethod
    def source(C: np.ndarray, bu: np.ndarray, bl: np.ndarray, sense: np.ndarray, off: int,
               m: int, col: int, blocks: tuple | None = None, soft: bool = False) -> RowSource:
        """A :class:`RowSource`; ``blocks``: (C2, row_other, other_col, other_n), or None for
        rows on the source's own columns only."""
        if blocks is None:
            return RowSource(C, bu, bl, sense, int(off), int(m), int(col), _NO_BLOCK, _NO_ROW,
                             _NO_COL, _NO_COL, soft)
        C2, row_other, other_col, other_n = blocks
        return RowSource(C, bu, bl, sense, int(off), int(m), int(col), C2, row_other,
                         other_col, other_n, soft)

    def _gather(self, sources: list[RowSource], taken: list[np.ndarray], x: np.ndarray,
                scale: float, margin: float, force: bool, row: int) -> int:
        for s, tk in zip(sources, taken):
            if s.m:
                row = kernels.gather_rows(s.C, s.C2, s.row_other, s.other_col, s.other_n,
                                          s.bu, s.bl, s.sense, s.off, s.m, s.col, x, scale,
                                          margin, force, tk, self.C, self.bu, self.bl,
                                          self.sense, row)
        return row

    def solve(self, sources: list[RowSource], x_pred: np.ndarray,
              options: dict | None = None) -> QPSolution:
        """The full problem's solution with daqp, gathering rows lazily (see the module)."""
        self._ensure(sum(s.m for s in sources))
        taken = [np.zeros(s.m, dtype=np.bool_) for s in sources]
        row = self._gather(sources, taken, x_pred, SCALE, MARGIN, False, 0)
        opts = options or {}
        N = self.N
        self.solves = 0
        unit = self.blocks is not None and kernels.unit_hessian(self.H, self.blocks, self._T)
        while True:
            if unit:
                sol = self._solve_unit(row, opts)
            else:
                sol = solve_daqp(self.H, self.f, self.C[:row], self.bu[:N + row],
                                 self.bl[:N + row], self.sense[:N + row], opts)
            self.solves += 1
            if not sol.found:
                self.rows = row
                return sol
            before = row
            row = self._gather(sources, taken, sol.x, 1.0, -VIOLATION, False, row)
            if row == before:
                self.rows = row
                return sol

    def _solve_unit(self, row: int, opts: dict) -> QPSolution:
        """daqp on the problem in u = T^-1 x (H = I: nothing to factor; the bounds of x are
        rows), its answer mapped back to x."""
        N, T, off = self.N, self._T, self.blocks
        kernels.unit_problem(T, off, self.f, self.C, row, self.bu, self.bl, self.sense,
                             self._Ct, self._ft, self._bt, self._blt, self._st)
        m = N + row
        sol = solve_daqp(self._I, self._ft, self._Ct[:m], self._bt[:m], self._blt[:m],
                         self._st[:m], opts)
        if not sol.found:
            return sol
        x = np.empty(N)
        kernels.from_unit(T, off, sol.x, x)
        return QPSolution(x, True, sol.status)

    def gather_all(self, sources: list[RowSource]) -> tuple[int, np.ndarray]:
        """Stack every row (for another backend, or the softened problem); returns the row
        count and the indices of the rows of ``soft`` sources that are inequalities."""
        self._ensure(sum(s.m for s in sources))
        taken = [np.zeros(s.m, dtype=np.bool_) for s in sources]
        row, soft = 0, []
        for s, tk in zip(sources, taken):
            start = row
            row = self._gather([s], [tk], self.f, 1.0, 0.0, True, row)
            if s.soft:
                idx = np.arange(start, row)
                soft.append(idx[self.sense[self.N + idx] != kernels.EQUALITY])
        self.rows = row
        return row, (np.concatenate(soft) if soft else np.zeros(0, dtype=np.int64))
