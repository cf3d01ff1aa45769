"""The distance rows of several arms in one compiled call: a cart's step.

A multi-arm step needs, for every arm, what its :class:`~.distance_rows.DistanceEngine`
measures (its walls, the chest, itself, the arms after it). Calling the engines one by one
costs each call its own entry into compiled code and each arm its placement once per engine
that sees it. :class:`CartRows` runs all the engines' candidates in one call
(``robots.kernels.cart_rows_step``): every arm's frames and primitives once, then each
engine's pairs, exactly as the engine's own kernel measures them (the same compiled pair
loop, ``robots.kernels.pairs.pair_rows``, in both kernels), and the collision rows of
all arms written into one block of rows, each on its arm's columns and, with another arm,
on that arm's too.

The engines stay what the rest of the code reads (families, labels, ``StepDistances``); their
warm starts and primitive pool become views of the cart's arrays, so that what an engine
resets or moves (``reset_warm_start``, ``update_static``) is what the cart measures.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .._lazy import LazyModule
from .engine import DistanceEngine
from .step_rows import StepDistances
from .engine_tables import STATE_FIELDS, EngineState
from .packing import Packed

kernels = LazyModule("uaibot_davinci.robots.kernels")

__all__ = ["CartRows", "CartStep"]

#: the row kernel's ``dqs`` when a measurement checks no path, and its step when it measures
#: where it is
_NO_SWEEP = np.zeros((0, 0))
_NO_STEP = np.zeros(0)


class CartStep:
    """One measurement of the cart: per arm its ``distances`` (a StepDistances), its
    :attr:`frames` (n_k+1, 4, 4) and the collision ``rows`` it wrote (in arm order, from
    row 0 of the stacked block: arm k's rows start at ``sum(rows[:k])``); ``n_rows`` in
    all, ``d_cand`` (P,) every candidate's distance (the next check's reference), the
    check's ``short`` pairs in all (0 without a check), the configurations measured and all
    the frames, padded (``F`` (K, n_max + 1, 4, 4): ``frames[k]`` is ``F[k, :n_k + 1]``,
    ``n_frames`` (K,) those counts); the kernel's outputs ``fout``, ``iout`` (P, ...) and the
    pairs ``measured`` per arm (K,), which :meth:`CartRows.sweep` reads; ``sweep_short``
    (K,): per arm, the pairs whose path the check asked of it could not certify (None: not
    asked), ``n_sweep_short`` their sum (-1: not asked), ``sweep_worst`` (K,) per arm the
    smallest margin it bounded closely (inf: none); ``family_counts``: per arm the
    rows of each family of its engine (in the engine's order); ``q_all`` (N,): the
    configurations measured, one arm after the other.

    Made by :meth:`CartRows.compute` from what its kernel counted (two lists of numbers)
    and the measurement's own arrays; the per-arm objects (``distances``, ``rows``,
    ``family_counts``, ``measured``, ``sweep_short``) are built when first read (a step's
    check is read for its sums only, unless it becomes the next step's measurement)."""

    __slots__ = ("_cut", "_ints", "_floats", "n_rows", "d_cand", "short", "_qs", "F", "fout",
                 "iout", "q_all", "n_sweep_short", "sweep_worst", "_distances")

    def __init__(self, cut: "_Cut", ints: list, floats: list, d_cand: np.ndarray,
                 qs: list | None,
                 F: np.ndarray, fout: np.ndarray, iout: np.ndarray, q_all: np.ndarray,
                 sweep_worst: np.ndarray | None) -> None:
        self._cut, self._ints, self._floats = cut, ints, floats
        self.d_cand, self._qs, self.F, self.fout, self.iout, self.q_all = (d_cand, qs, F,
                                                                           fout, iout, q_all)
        self.n_rows = sum(ints[cut.rows])
        self.short = sum(ints[cut.short])
        self.n_sweep_short = -1 if sweep_worst is None else sum(ints[cut.swept])
        self.sweep_worst = sweep_worst
        self._distances: list | None = None

    @property
    def qs(self) -> list[np.ndarray]:
        """Per arm its configuration (n_k,) (views of :attr:`q_all` when the kernel wrote
        them)."""
        if self._qs is None:
            self._qs = [self.q_all[a:b] for a, b in self._cut.columns]
        return self._qs

    @property
    def n_frames(self) -> list[int]:
        """(K,) each arm's frames (n_k + 1)."""
        return self._cut.n_frames

    @property
    def rows(self) -> list[int]:
        """(K,) the collision rows each arm's engine wrote."""
        return self._ints[self._cut.rows]

    @property
    def measured(self) -> np.ndarray:
        """(K,) int64: the pairs each arm's engine measured (rows of ``fout`` from its
        first candidate on)."""
        return np.array(self._ints[self._cut.measured], dtype=np.int64)

    @property
    def sweep_short(self) -> np.ndarray | None:
        """(K,) int64 per arm the pairs the asked path check could not certify (None: not
        asked)."""
        if self.sweep_worst is None:
            return None
        return np.array(self._ints[self._cut.swept], dtype=np.int64)

    @property
    def family_counts(self) -> list[list[int]]:
        """Per arm the rows of each family of its engine, in the engine's order."""
        counts = self._ints
        return [counts[f0:f1] for f0, f1 in self._cut.families]

    @property
    def worst(self) -> float:
        """The smallest (distance - target) of the check over every arm, m (inf: none)."""
        return min((d.worst for d in self.distances), default=np.inf)

    @property
    def distances(self) -> list:
        """Per arm its :class:`~.step_rows.StepDistances` (views of this measurement's
        arrays; made on first read)."""
        if self._distances is None:
            self._distances = self._cut.distances(self)
        return self._distances

    @property
    def frames(self) -> list[np.ndarray]:
        """Per arm its frames (n_k + 1, 4, 4): views of :attr:`F` (made when asked: most
        steps read the padded array only)."""
        return [self.F[k, :n] for k, n in enumerate(self._cut.n_frames)]


class _Cut:
    """How a :class:`CartStep` cuts the kernel's counts and outputs per engine (made once
    per :class:`CartRows`): slices of the counted integers (``counts``, ``measured``,
    ``rows``, ``short``, ``sweep_short``, end to end) and floats (``mins``, ``worst``),
    and per engine its candidates, families and output width."""

    __slots__ = ("engines", "n_frames", "columns", "families", "measured", "rows", "short",
                 "swept", "per_engine")

    def __init__(self, engines: list, cand_start: list, fam_start: list, widths: list,
                 n_frames: list) -> None:
        K, nf = len(engines), fam_start[-1]
        self.engines = engines
        self.n_frames = n_frames
        ends = np.cumsum([n - 1 for n in n_frames]).tolist()
        self.columns = list(zip([0] + ends[:-1], ends))
        self.families = [(fam_start[k], fam_start[k + 1]) for k in range(K)]
        self.measured = slice(nf, nf + K)
        self.rows = slice(nf + K, nf + 2 * K)
        self.short = slice(nf + 2 * K, nf + 3 * K)
        self.swept = slice(nf + 3 * K, nf + 4 * K)
        self.per_engine = [(e, cand_start[k], cand_start[k + 1], fam_start[k],
                            fam_start[k + 1], widths[k], nf + k, nf + 2 * K + k)
                           for k, e in enumerate(engines)]

    def distances(self, step: CartStep) -> list:
        """Per engine the :class:`StepDistances` of ``step``."""
        ints, floats, nf = step._ints, step._floats, self.families[-1][1]
        fout, iout, d_cand = step.fout, step.iout, step.d_cand
        out = []
        for k, (e, c0, c1, f0, f1, w, im, ish) in enumerate(self.per_engine):
            m = ints[im]
            out.append(StepDistances(e, fout[c0:c0 + m, :w], iout[c0:c0 + m], ints[f0:f1],
                                     floats[f0:f1], d_cand[c0:c1], floats[nf + k], ints[ish]))
        return out


class CartRows:
    """The engines of a cart's arms, measured together.

    Args:
        engines: one DistanceEngine per arm; an engine's :class:`~.distance_rows.OtherArm`
            families must be against arms of the other engines.
        columns: (K,) the first column of each arm's joints in the stacked qdot.
    """

    def __init__(self, engines: Sequence[DistanceEngine], columns: Sequence[int]) -> None:
        engines = list(engines)
        if not engines or not all(isinstance(e, DistanceEngine) for e in engines):
            raise TypeError("engines must be a non-empty sequence of DistanceEngine")
        K = len(engines)
        self.engines = engines
        self.arms = [e.arm for e in engines]
        self.columns = np.ascontiguousarray(columns, dtype=np.int64)
        if self.columns.shape != (K,):
            raise ValueError(f"columns must hold one offset per engine ({K})")
        self.tol = min(e.tol for e in engines)
        self.max_iter = max(e.max_iter for e in engines)
        if any(e.tol != self.tol or e.max_iter != self.max_iter for e in engines):
            raise ValueError("the engines must share tol and max_iter")
        self.N = int(self.columns[-1] + self.arms[-1].n)
        tabs = [e.tables() for e in engines]
        self._arm_tables()
        self._pool_tables(tabs)
        self._candidate_tables(tabs)
        self._outputs(tabs)
        self._pack()
        self._share()

    def _arm_tables(self) -> None:
        """The arms' DH and primitive tables, padded to the largest arm."""
        K = len(self.arms)
        n = np.array([a.n for a in self.arms], dtype=np.int64)
        m = np.array([a.n_primitives for a in self.arms], dtype=np.int64)
        self._n, self._m = n, m
        n_max, m_max = int(n.max()), int(max(m.max(), 1))
        self._m_max = m_max
        # (refreshed when an arm's DH changes)
        self._theta = np.zeros((K, n_max))
        self._d = np.zeros((K, n_max))
        self._ca = np.zeros((K, n_max))
        self._sa = np.zeros((K, n_max))
        self._a = np.zeros((K, n_max))
        self._rev = np.zeros((K, n_max), dtype=np.bool_)
        self._base = np.zeros((K, 4, 4))
        self._dh_seen: list[Any] = [None] * K
        self._link = np.zeros((K, m_max), dtype=np.int64)
        self._local = np.zeros((K, m_max, 4, 4))
        for k, arm in enumerate(self.arms):
            ka = arm.kernel_arrays
            self._link[k, :m[k]] = ka.link
            self._local[k, :m[k]] = ka.local
        self._refresh_dh()
        self._q = np.zeros((K, n_max))
        #: where each entry of the arms' vectors, one after the other, lies in a padded
        #: (K, n_max) table (flat); and each column of the stacked qdot (``columns``)
        rows = [k * n_max + np.arange(nk) for k, nk in enumerate(n.tolist())]
        self._arm_index = np.concatenate(rows)
        self._column_index = np.empty(self.N, dtype=np.int64)
        for k, r in enumerate(rows):
            self._column_index[self.columns[k]:self.columns[k] + len(r)] = r
        self._n_frames = n_max + 1
        self._frames_shape = (K, self._n_frames, 4, 4)

    def _pool_tables(self, tabs: list) -> None:
        """One pool: each engine's own, one after the other; which rows of it are copies of
        another arm's primitives."""
        arm_index = {id(a): k for k, a in enumerate(self.arms)}
        sizes = [t.n_pool for t in tabs]
        self._pool_sizes = sizes
        self._pool_start = np.cumsum([0] + sizes[:-1]).astype(np.int64)
        st = EngineState(*(np.concatenate([getattr(t.state, f) for t in tabs])
                           for f in STATE_FIELDS))
        self._kind, self._half, self._rot, self._pos = st.kind, st.half, st.rot, st.pos
        self._lo, self._hi = st.lo, st.hi
        self._pool_v, self._pool_w, self._pool_acc = st.pool_v, st.pool_w, st.pool_acc
        self._pool_reach, self._pool_radius = st.pool_reach, st.pool_radius
        self._warm_last, self._warm_next, self._warm_ran = (st.warm_last, st.warm_next,
                                                            st.warm_ran)
        self._fam_rows, self._fam_gain = st.fam_rows, st.fam_gain
        self._fam_dsafe, self._fam_vrec = st.fam_dsafe, st.fam_vrec
        dst, src, ln = [], [], []
        other_arm, other_prim = [], []
        for k, t in enumerate(tabs):
            glob = []
            op = np.full(t.n_candidates, -1, dtype=np.int64)
            for i, (f, off) in enumerate(t.other_slots):
                j = arm_index.get(id(f.other))
                if j is None:
                    raise ValueError(f"engine {k}'s family {f.name!r} is against an arm that "
                                     "has no engine here")
                dst.append(self._pool_start[k] + off)
                src.append(self._pool_start[j])
                ln.append(f.other.n_primitives)
                glob.append(j)
                hit = t.other == i
                op[hit] = t.cand_b[hit] - off
            glob = np.array(glob + [-1], dtype=np.int64)
            other_arm.append(glob[t.other])          # -1 (no other arm) reads the last
            other_prim.append(op)
        self._copy = tuple(np.array(v, dtype=np.int64) for v in (dst, src, ln))
        # per candidate: the cart's number of its other arm, and the other side's primitive
        # within that arm (the path check; -1: none)
        self._other_arm = np.concatenate(other_arm)
        self._other_prim = np.concatenate(other_prim)
        self._radius = np.zeros((len(tabs), self._m_max))
        for k, t in enumerate(tabs):
            self._radius[k, :self._m[k]] = t.arm_radius

    def _candidate_tables(self, tabs: list) -> None:
        """Candidates, engine after engine, in the cart's pool rows and family numbers;
        bodies and groups of pairs of bodies (see the engine), numbered over the cart."""
        cat = np.concatenate
        P = [t.n_candidates for t in tabs]
        self._cand_start = np.cumsum([0] + P).astype(np.int64)
        nf = [len(t.state.fam_rows) for t in tabs]
        fam_start = np.cumsum([0] + nf[:-1])
        self._fam_start = np.cumsum([0] + nf).astype(np.int64)
        nb = [t.n_bodies for t in tabs]
        body_start = np.cumsum([0] + nb[:-1])
        self._body = cat([t.body + s for t, s in zip(tabs, body_start)])
        self._body_lo, self._body_hi = np.zeros((sum(nb), 3)), np.zeros((sum(nb), 3))
        ng = [len(t.grp_a) for t in tabs]
        self._grp_range = np.cumsum([0] + ng).astype(np.int64)
        self._grp_start = np.append(cat([t.grp_start[:-1] + s for t, s in
                                         zip(tabs, self._cand_start)]),
                                    self._cand_start[-1]).astype(np.int64)
        self._grp_a = cat([t.grp_a + s for t, s in zip(tabs, body_start)])
        self._grp_b = cat([t.grp_b + s for t, s in zip(tabs, body_start)])
        self._grp_mu2 = cat([t.grp_mu2 for t in tabs])
        self._cand_a = cat([t.cand_a + s for t, s in zip(tabs, self._pool_start)])
        self._cand_b = cat([t.cand_b + s for t, s in zip(tabs, self._pool_start)])
        self._mu2 = cat([t.mu2 for t in tabs])
        self._fam = cat([t.fam + s for t, s in zip(tabs, fam_start)]).astype(np.int64)
        self._self_link = cat([t.self_link for t in tabs])
        self._other_link = cat([t.other_link for t in tabs])
        self._labels = np.ascontiguousarray(cat([t.labels for t in tabs], axis=1))
        self._cand_dsafe = cat([e.candidate_d_safe() for e in self.engines])
        self._no_check = np.full(len(self._cand_a), np.inf)
        self._row_of = np.empty(len(self._cand_a), dtype=np.int64)
        # every per-candidate table in 64-bit integers, the types of an engine's own
        # tables: the one-arm and the cart's pair loop (``kernels.pairs``) and path check
        # are then one compiled kernel each (with int32 ones numba compiled a second copy
        # of each: several seconds of a first run's CPU)
        for name in ("_body", "_fam", "_other_link", "_labels", "_grp_start", "_grp_a",
                     "_grp_b", "_cand_a", "_cand_b", "_self_link", "_other_arm", "_other_prim"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name), dtype=np.int64))

    def _share(self) -> None:
        """The engines keep reading and writing what the cart measures: each works on its
        block of the cart's pool, warm starts and family gains, in the cart's buffers."""
        for k, e in enumerate(self.engines):
            p = (int(self._pool_start[k]), self._pool_sizes[k])
            c = (int(self._cand_start[k]), int(self._cand_start[k + 1] - self._cand_start[k]))
            f = (int(self._fam_start[k]), int(self._fam_start[k + 1] - self._fam_start[k]))
            rows = {name: c if name.startswith("warm") else f if name.startswith("fam") else p
                    for name in STATE_FIELDS}
            e.share_state(self._packed.buffers, self._packed.sub_layout(STATE_FIELDS, rows))

    def _pack(self) -> None:
        """Lay every table in a few buffers (``robots.packing``, slots ``tables.CART``: a
        call hands numba five arrays for them, not sixty), the cart's arrays views of them."""
        attr = {"cos_alpha": "_ca", "sin_alpha": "_sa", "copy_dst": None, "copy_src": None,
                "copy_len": None}
        copies = dict(zip(("copy_dst", "copy_src", "copy_len"), self._copy))
        arrays = {name: copies[name] if name in copies else
                  getattr(self, attr.get(name) or "_" + name) for name in kernels.CART}
        packed = self._packed = Packed(kernels.CART, arrays)
        for name in kernels.CART:
            if name not in copies:
                setattr(self, attr.get(name) or "_" + name, packed.view(name))
        #: the path check's steps (K, n_max) of a ``compute(step=)`` (its padding stays 0)
        self._dqs = np.zeros(self._q.shape)
        tf, t8, t4, tb = packed.buffers
        self._bufs = (tf, t8, t4, tb, packed.layout)
        #: the kernel's counts, in one view each of the slots that lie end to end
        self._int_span = _span(packed, ("counts", "measured", "rows", "short", "sweep_short"))
        self._float_span = _span(packed, ("mins", "worst"))

    def _outputs(self, tabs: list) -> None:
        """The kernel's outputs, and how the result is cut per engine."""
        K = len(self.engines)
        self._width = max(t.width for t in tabs)
        self._counts = np.zeros(int(self._fam_start[-1]), dtype=np.int64)
        self._mins = np.zeros(int(self._fam_start[-1]))
        self._measured = np.zeros(K, dtype=np.int64)
        self._rows = np.zeros(K, dtype=np.int64)
        self._worst = np.zeros(K)
        self._short = np.zeros(K, dtype=np.int64)
        self._sweep_worst = np.zeros(K)
        self._sweep_short = np.zeros(K, dtype=np.int64)
        self._last: CartStep | None = None
        cs, fs = self._cand_start.tolist(), self._fam_start.tolist()
        #: how a measurement is cut per engine (its candidates, families, fout width)
        self._cut = _Cut(self.engines, cs, fs, [t.width for t in tabs],
                         [a.n + 1 for a in self.arms])
        P = int(self._cand_start[-1])
        self._fout_shape = (P, self._width)
        self._iout_shape = (P, kernels.ICOL_LABELS + 4)

    @property
    def revolute(self) -> np.ndarray:
        """(K, n_max) bool: each arm's revolute joints, padded with False (the kernels'
        table; never to be modified)."""
        return self._rev

    def scatter(self, x: np.ndarray, out: np.ndarray) -> None:
        """The stacked vector x (N,) (arm k's entries from column ``columns[k]``) into
        ``out`` (K, n_max) (C-contiguous), row k holding arm k's (the padding is left
        alone)."""
        if not out.flags.c_contiguous or out.shape != self._q.shape:
            raise ValueError(f"out must be a C-contiguous {self._q.shape} array")
        out.reshape(-1)[self._column_index] = x

    @property
    def max_joints(self) -> int:
        """The largest arm's joints (the padded tables' width)."""
        return int(self._q.shape[1])

    @property
    def n_candidates(self) -> int:
        """Candidate pairs of all engines: the most rows one measurement can write."""
        return int(self._cand_a.shape[0])

    def _refresh_dh(self) -> None:
        """Copy an arm's DH tables and base again when they changed (``set_dh`` makes new
        tables, a new ``htm`` a new base: compared by identity, once per call)."""
        for k, arm in enumerate(self.arms):
            dh = arm.kernel_dh
            if dh is self._dh_seen[k]:
                continue
            nk = arm.n
            theta, d, ca, sa, a, rev, base = dh
            self._theta[k, :nk], self._d[k, :nk] = theta, d
            self._ca[k, :nk], self._sa[k, :nk], self._a[k, :nk] = ca, sa, a
            self._rev[k, :nk], self._base[k] = rev, base
            self._dh_seen[k] = dh

    def compute(self, qs: Sequence[np.ndarray], rows: tuple, check: tuple | None = None,
                sweep: tuple | None = None, q_all: np.ndarray | None = None,
                step: tuple | None = None) -> CartStep:
        """Measure every engine at configurations ``qs`` (one checked (n_k,) per arm).

        ``rows``: (C (M, n_max), C_other (M, n_max), row_arm, row_other, row_key, bu, bl,
        sense (M,)) that receive the collision rows of the families with rows (the arm's
        block, the other arm's, which arms, which candidate: see
        ``robots.kernels.cart_rows_step``), M >=
        :attr:`n_candidates`, n_max the largest arm's joints; ``check``: ``(d_ref (P,),
        slack)``, the guarantee's check against the distances ``d_ref`` where the step
        starts (see ``robots.kernels.distance_rows_step``); ``sweep``: ``(dqs (K, n_max),
        path_slack, obstacle_share)`` with a check: also check the arms' paths from what was
        just measured, as :meth:`sweep` does (the result's ``sweep_short``); ``q_all`` (N,):
        the same configurations one arm after the other, when the caller has them (not
        checked: the caller's promise).

        ``step`` = (x (N,), dt): qs is where the step x over dt s ends, and a sweep's dqs
        is None: the path back, -dt x, written by the kernel (the same numbers as
        ``-dt * x``)."""
        if q_all is None:
            q_all = np.concatenate(qs)
        if sweep is None:
            dqs, path_slack, share = _NO_SWEEP, 0.0, 0.0
        elif check is None:
            raise ValueError("sweep needs a check (its targets are the check's)")
        else:
            dqs, path_slack, share = sweep
        x, dt = (_NO_STEP, 0.0) if step is None else step
        if dqs is None:
            if step is None:
                raise ValueError("a sweep's dqs may be None only with a step")
            dqs = self._dqs
        return self._run(q_all, x, float(dt), list(qs), rows, check, dqs, path_slack, share)

    def _run(self, q_all: np.ndarray, x: np.ndarray, dt: float, qs: list, rows: tuple,
             check: tuple | None, dqs: np.ndarray, path_slack: float, share: float) -> CartStep:
        """One call of the row kernel (see :meth:`compute`)."""
        self._refresh_dh()
        F = np.empty(self._frames_shape)
        fout = np.empty(self._fout_shape)
        iout = np.empty(self._iout_shape, dtype=np.int64)
        d_cand = np.empty(self._fout_shape[0])
        if check is None:
            d_ref, cand_dsafe, slack = d_cand, self._no_check, 0.0
        else:
            d_ref, slack = check
            cand_dsafe = self._cand_dsafe
        kernels.cart_rows_step(*self._bufs, q_all, self._arm_index, x, dt, F, fout, iout,
                               *rows, d_cand, d_ref, cand_dsafe, slack, self.tol,
                               self.max_iter, dqs, path_slack, float(share))
        # (what the kernel counted, in two reads: the slots lie end to end in their buffer;
        # the per-arm objects are cut from them when read)
        step = CartStep(self._cut, self._int_span.tolist(), self._float_span.tolist(), d_cand,
                        qs, F, fout, iout, q_all,
                        None if dqs.shape[0] == 0 else self._sweep_worst.copy())
        self._last = step                   # (its bodies' AABBs are the ones the pool holds)
        return step

    def sweep(self, step: CartStep, dqs: np.ndarray, d_ref: np.ndarray, slack: float,
              path_slack: float, obstacle_share: float) -> tuple[np.ndarray, np.ndarray]:
        """The path check of the whole cart (``robots.kernels.cart_sweep_margin``): every arm
        k along ``step.qs[k] + t dqs[k]`` (dqs (K, n_max), padded), t in [0, 1], from the
        measurement ``step``; targets as the check's (``d_ref`` (P,), ``slack``) less
        ``path_slack``; the moving obstacles make ``obstacle_share`` of their step. Returns
        per arm (worst margin (K,), pairs not certified (K,))."""
        Q = np.zeros_like(self._q)
        for k, q in enumerate(step.qs):
            Q[k, :q.shape[0]] = q
        self._sweep_core(Q, dqs, step.F, step.d_cand, step.fout, step.iout, step.measured,
                         d_ref, slack, path_slack, obstacle_share, step is self._last)
        return self._sweep_worst.copy(), self._sweep_short.copy()

    def _sweep_core(self, Q: np.ndarray, dqs: np.ndarray, F: np.ndarray, d_cand: np.ndarray,
                    fout: np.ndarray, iout: np.ndarray, measured: np.ndarray,
                    d_ref: np.ndarray, slack: float, path_slack: float, share: float,
                    fresh: bool) -> None:
        """``robots.kernels.cart_sweep_margin`` on the cart's tables (views of its buffers,
        handed one by one) for a measurement given here (:meth:`sweep`: the march's pieces,
        from any earlier measurement; the check's own sweep runs inside the row kernel's
        call, ``robots.kernels.cart.sweep_packed``, measured as fast: 19.0 against 19.5 us)."""
        kernels.cart_sweep_margin(
            Q, dqs, self._n, self._d, self._a, self._rev, F, self._link, self._local, self._m,
            self._radius, self._pool_start, self._kind, self._half, self._rot, self._pos,
            self._pool_v, self._pool_w, self._pool_acc, self._pool_reach, self._pool_radius,
            float(share), self._cand_start, self._cand_a, self._cand_b, self._self_link,
            self._other_arm, self._other_prim, self._mu2, self._cand_dsafe, d_ref, slack,
            path_slack, d_cand, fout, iout, measured, self._grp_range, self._grp_start,
            self._grp_a, self._grp_b, self._grp_mu2, self._body_lo, self._body_hi, fresh,
            self._row_of, self._sweep_worst, self._sweep_short)

    def reset_warm_start(self) -> None:
        """Forget every engine's previous witness points."""
        self._warm_ran[:] = False


def _span(packed: Packed, names: Sequence[str]) -> np.ndarray:
    """One 1-D view of the slots ``names`` of ``packed``, which must lie end to end in one
    buffer in that order (``tables.CART`` lists them so): read in one ``tolist``."""
    views = [packed.view(n) for n in names]
    base = views[0].__array_interface__["data"][0]
    at = base
    for v in views:
        if v.__array_interface__["data"][0] != at or v.dtype != views[0].dtype:
            raise ValueError(f"slots {names} must lie end to end in one buffer")
        at += v.nbytes
    buf = next(b for b in packed.buffers if b.dtype == views[0].dtype)
    first = (base - buf.__array_interface__["data"][0]) // buf.itemsize
    return buf[first:first + (at - base) // buf.itemsize]
