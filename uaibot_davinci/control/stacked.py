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
means an infeasible full problem. In the H = I form (see ``StackedQP.blocks``) the simple
bounds of x are rows too, gathered the same way (a locked joint's, an equality, always).

Rows with a key (a source's ``keys``: the same constraint from step to step, e.g. a pair of
primitives) warm-start daqp: the rows active in the last solve start in its working set.
daqp's active-set method still ends at the optimum from any working set; a good one only
saves it the iterations of finding the set again.

A source is one block of rows: ``C`` (m, n_a) on the columns ``col:col + n_a`` of the
stacked x (or, for rows of several arms, each row on its own arm's columns); rows with
another arm also have that arm's block (in ``C2``, on that arm's columns), and the rows'
bounds ``bu``, ``bl``, ``sense`` lie at ``off + i`` (the source's own arrays start with its
simple bounds: ``off`` entries).
"""

from __future__ import annotations

from dataclasses import dataclass, field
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
    ``other_n``: that arm's first column and joints; ``row_arm`` (m,), when not empty: the
    arm (in the same tables) whose columns row i's ``C`` lies on), whether its inequality
    rows are collision rows (``soft``: given a slack when the step is infeasible), and the
    rows' keys (see the module)."""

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
    row_arm: np.ndarray = field(default_factory=lambda: _NO_ARM)
    #: each row's key (empty: no keys), added to ``key_base``; keys lie below
    #: ``key_base + key_space``
    keys: np.ndarray = field(default_factory=lambda: _NO_ARM)
    key_base: int = 0
    key_space: int = 0


_NO_BLOCK = np.zeros((1, 0))
_NO_ROW = np.full(1, -1, dtype=np.int64)
_NO_COL = np.zeros(1, dtype=np.int64)
_NO_ARM = np.zeros(0, dtype=np.int64)
_NO_LAM = np.zeros(0)
_NO_DENSE = (0, np.zeros((0, 1)), np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int32))


def _cart_pair(a: RowSource, b: RowSource) -> bool:
    """Whether a, b are a cart's equalities and collision rows (:meth:`StackedQP.solve_cart`):
    both rows of several arms on the same arms' columns, bounds from 0; a without keys or
    other arms' blocks."""
    return not (a.keys.shape[0] or a.C2.shape[1] or a.off or b.off) and \
        a.row_arm.shape[0] > 0 and b.row_arm.shape[0] > 0 and \
        a.other_col is b.other_col and a.other_n is b.other_n


def _dense(c: RowSource) -> bool:
    """Whether c is a source of rows over every column (:meth:`StackedQP.rows_source`)."""
    return not (c.keys.shape[0] or c.C2.shape[1] or c.off or c.col or c.row_arm.shape[0])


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
        self._bounds_source: RowSource | None = None
        #: the warm start: per key, the side it was active on in the last solve (0: not);
        #: the keys recorded then
        self._side = np.zeros(0, dtype=np.int8)
        self._last = np.zeros(0, dtype=np.int64)
        self._n_last = 0
        #: :meth:`solve_cart`'s arrays per collision source (by id), and the allocation they
        #: belong to (bumped when the stacked arrays or the warm start's grow)
        self._cart_fixed: dict[int, tuple] = {}
        #: rows of the sources gathered by the last solve, simple bounds gathered as rows
        #: (H = I form), and solves it took
        self.rows = 0
        self.bound_rows = 0
        self.solves = 0

    def _alloc(self, M: int) -> None:
        N = self.N
        self._gen = getattr(self, "_gen", 0) + 1       # (solve_cart's arrays are stale)
        self.C = np.zeros((M, N))
        self.bu = np.zeros(N + M)
        self.bl = np.zeros(N + M)
        self.sense = np.zeros(N + M, dtype=np.int32)
        # the same problem in u (see ``blocks``): the bounds of x become rows
        self._Ct = np.zeros((N + M, N))
        self._bt = np.zeros(N + M)
        self._blt = np.zeros(N + M)
        self._st = np.zeros(N + M, dtype=np.int32)
        self._origin = np.full(N + M, -1, dtype=np.int64)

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
               m: int, col: int, blocks: tuple | None = None, soft: bool = False,
               row_arm: np.ndarray | None = None, keys: tuple | None = None) -> RowSource:
        """A :class:`RowSource`; ``blocks``: (C2, row_other, other_col, other_n), or None for
        rows on the source's own columns only (C2 and row_other None: no row has another
        arm's block, the tables serve ``row_arm``); ``row_arm``: each row's arm in those
        tables (rows of several arms; ``col`` is then unused); ``keys``: (keys (m,),
        key_base, key_space) for the warm start."""
        arm = _NO_ARM if row_arm is None else row_arm
        k, base, space = (_NO_ARM, 0, 0) if keys is None else keys
        if blocks is None:
            return RowSource(C, bu, bl, sense, int(off), int(m), int(col), _NO_BLOCK, _NO_ROW,
                             _NO_COL, _NO_COL, soft, arm, k, int(base), int(space))
        C2, row_other, other_col, other_n = blocks
        if C2 is None:
            C2, row_other = _NO_BLOCK, _NO_ROW
        return RowSource(C, bu, bl, sense, int(off), int(m), int(col), C2, row_other,
                         other_col, other_n, soft, arm, k, int(base), int(space))

    @staticmethod
    def rows_source(G: np.ndarray, h: np.ndarray) -> RowSource:
        """A :class:`RowSource` of inequality rows G x <= h (G (k, N) over every column, h
        (k,)): rows a step's check adds."""
        k = len(h)
        return StackedQP.source(np.ascontiguousarray(G, dtype=np.float64),
                                np.ascontiguousarray(h, dtype=np.float64),
                                np.full(k, -kernels.INF), np.zeros(k, dtype=np.int32), 0, k, 0)

    def _gather(self, sources: list[RowSource], taken: list[np.ndarray], left: list[int],
                x: np.ndarray, scale: float, margin: float, row: int, force: bool = False
                ) -> int:
        """Gather the rows of ``sources`` that x brings to ``scale`` of their bound less
        ``margin`` (every row with ``force``) and are not ``taken`` yet (``left[i]``: how many
        of source i are not; a source with none left is skipped)."""
        for i, (s, tk) in enumerate(zip(sources, taken)):
            if left[i]:
                start = row
                row = kernels.gather_rows(s.C, s.C2, s.row_other, s.row_arm, s.other_col,
                                          s.other_n, s.bu, s.bl, s.sense, s.off, s.m, s.col,
                                          x, scale, margin, force, tk, self.C, self.bu,
                                          self.bl, self.sense, row, s.keys, s.key_base,
                                          self._origin)
                left[i] -= row - start
        return row

    def _bounds(self) -> RowSource:
        """The simple bounds of x as a source of rows (the identity's), for the H = I form."""
        src = self._bounds_source
        if src is None or src.bu is not self.bu:
            src = self._bounds_source = self.source(
                self._I, self.bu, self.bl, self.sense, 0, self.N, 0,
                keys=(np.arange(self.N, dtype=np.int64), 0, self.N))
        return src

    def solve(self, sources: list[RowSource], x_pred: np.ndarray,
              options: dict | None = None) -> QPSolution:
        """The full problem's solution with daqp, gathering rows lazily (see the module)."""
        N = self.N
        self._ensure(sum(s.m for s in sources) + N)
        unit = self.blocks is not None and kernels.unit_hessian(self.H, self.blocks, self._T)
        if unit:
            sources = [self._bounds()] + sources
            space = max(s.key_base + s.key_space for s in sources)
            if space > self._side.shape[0]:          # (a larger key space: start afresh)
                self._side = np.zeros(space, dtype=np.int8)
                self._last = np.zeros(space, dtype=np.int64)
                self._n_last = 0
                self._gen += 1
        taken = [np.zeros(s.m, dtype=np.bool_) for s in sources]
        left = [s.m for s in sources]            # rows of each source not gathered yet
        row = self._gather(sources, taken, left, x_pred, SCALE, MARGIN, 0)
        opts = options or {}
        self.solves = 0
        while True:
            if unit:
                sol = self._solve_unit(row, opts)
            else:
                sol = solve_daqp(self.H, self.f, self.C[:row], self.bu[:N + row],
                                 self.bl[:N + row], self.sense[:N + row], opts)
            self.solves += 1
            before = row
            if sol.found:
                row = self._gather(sources, taken, left, sol.x, 1.0, -VIOLATION, row)
            if not sol.found or row == before:
                self.bound_rows = int(np.count_nonzero(taken[0])) if unit else 0
                self.rows = row - self.bound_rows
                return sol

    def solve_cart(self, sources: list[RowSource], x_pred: np.ndarray,
                   options: dict | None = None) -> QPSolution:
        """:meth:`solve` for a cart's sources: [its equalities, its collision rows] and
        perhaps a source of rows over every column (a check's, :meth:`rows_source`), in
        one compiled call per round (``kernels.cart_round``: the calls :meth:`solve` makes,
        in the same order) instead of one per source and stage: the same solution to the
        last bit. Other sources, or an H that is not block-diagonal positive definite,
        take :meth:`solve`."""
        n_src = len(sources)
        if n_src not in (2, 3):
            return self.solve(sources, x_pred, options)
        a, b = sources[0], sources[1]
        # (the arrays of the call that stay from step to step, checked and gathered once per
        # pair of sources and allocation: a cart's collision rows alternate between two)
        fixed = self._cart_fixed.get(id(b))
        if fixed is None or fixed[0] is not a or fixed[1] is not b or fixed[2] != self._gen:
            if self.blocks is None or not _cart_pair(a, b):
                return self.solve(sources, x_pred, options)
            fixed = self._cart_fixed[id(b)] = (a, b, self._gen, self._cart_arrays(a, b))
        if n_src == 3:
            c = sources[2]
            if not _dense(c):
                return self.solve(sources, x_pred, options)
            dense = (c.m, c.C, c.bu, c.bl, c.sense)
        else:
            dense = _NO_DENSE
        N = self.N
        m1, m2 = a.m, b.m
        total = N + m1 + m2 + dense[0]
        if total > self.C.shape[0] or b.key_base + b.key_space > self._side.shape[0]:
            self._ensure(total)
            space = max(N, b.key_base + b.key_space)
            if space > self._side.shape[0]:      # (a larger key space: start afresh)
                self._side = np.zeros(space, dtype=np.int8)
                self._last = np.zeros(space, dtype=np.int64)
                self._n_last = 0
            self._gen += 1
            return self.solve_cart(sources, x_pred, options)
        arrays = fixed[3]
        taken = np.zeros(total, dtype=np.bool_)
        cart_round = kernels.cart_round
        row, _ = cart_round(True, _NO_LAM, False, x_pred, x_pred, taken, self._n_last, 0,
                            SCALE, MARGIN, m1, m2, *dense, *arrays)
        if row < 0:
            return self.solve(sources, x_pred, options)
        opts = options or {}
        Ct, bt, blt, st = self._Ct, self._bt, self._blt, self._st
        self.solves = 0
        while True:
            sol = solve_daqp(self._I, self._ft, Ct[:row], bt[:row], blt[:row], st[:row], opts)
            self.solves += 1
            if not sol.found:
                break
            lam = sol.duals
            x = np.empty(N)
            before = row
            row, self._n_last = cart_round(False, _NO_LAM if lam is None else lam,
                                           lam is not None, sol.x, x, taken, self._n_last, row,
                                           1.0, -VIOLATION, m1, m2, *dense, *arrays)
            sol = QPSolution(x, True, sol.status)
            if row == before:
                break
        self.bound_rows = int(np.count_nonzero(taken[:N]))
        self.rows = row - self.bound_rows
        return sol

    def _cart_arrays(self, a: RowSource, b: RowSource) -> tuple:
        """The arrays of ``kernels.cart_round`` that stay from step to step: the stacked
        problem's, then the sources' (see :meth:`solve_cart`)."""
        return (self.H, self.blocks, self._T, self.f, self._I, self._bounds().keys, self.C,
                self.bu, self.bl, self.sense, self._origin, self._Ct, self._ft, self._bt,
                self._blt, self._st, self._side, self._last, a.C, a.row_arm, a.other_col,
                a.other_n, a.bu, a.bl, a.sense, b.C, b.C2, b.row_other, b.row_arm, b.bu, b.bl,
                b.sense, b.keys, b.key_base)

    def _solve_unit(self, row: int, opts: dict) -> QPSolution:
        """daqp on the problem in u = T^-1 x (H = I: nothing to factor; the gathered bounds
        of x are among the rows), its answer mapped back to x."""
        N, T, off = self.N, self._T, self.blocks
        kernels.unit_problem(T, off, self.f, self.C, row, self.bu, self.bl, self.sense,
                             self._Ct, self._ft, self._bt, self._blt, self._st)
        kernels.warm_start(self._origin, row, self._side, self._st)
        sol = solve_daqp(self._I, self._ft, self._Ct[:row], self._bt[:row], self._blt[:row],
                         self._st[:row], opts)
        if sol.found and sol.duals is not None:
            self._n_last = kernels.remember_active(self._origin, row, sol.duals, self._st,
                                                   self._side, self._last, self._n_last)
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
            row = self._gather([s], [tk], [s.m], self.f, 1.0, 0.0, row, force=True)
            if s.soft:
                idx = np.arange(start, row)
                soft.append(idx[self.sense[self.N + idx] != kernels.EQUALITY])
        self.rows = row
        return row, (np.concatenate(soft) if soft else np.zeros(0, dtype=np.int64))
