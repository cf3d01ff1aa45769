"""Several arms, one QP: the patient-side cart moving together (issue 12, first part).

Each step stacks, over the joints of all arms (qdot = [qdot_0; qdot_1; ...]):

- per arm, what :class:`~.controller.QPController` builds for it alone: its task's objective
  block, its joint and speed limits (bounds), coupling and setup rows, and its collision rows
  against the walls, the chest and itself (its own compiled engine writes them);
- per pair of arms (i < j), computed once: the arm-to-arm rows (3.9) with both arms'
  Jacobian blocks, -(J_i qdot_i + J_j qdot_j) <= eta_auto (d - d_safe) (a violated pair:
  the recovery row of ``robots.kernels.collision_bound``), leaving out the pairs that overlap
  by design (``DaVinci.arm_pairs_excluded``: the first links on the shared column).

The step's result is checked against the true distances of every controlled pair at
q + dt qdot (all arms moved), and shortened (bisection) where a pair would end below its
target (d_safe, or no worse for a pair already closer); an infeasible QP is solved again with
a slack on each collision row. Targets may be fixed, given per step or callables (moving
targets, tracked with their velocity as feedforward); an arm without a target only avoids.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .._lazy import LazyModule
from ..robots.distance_rows import DistanceEngine, OtherArm
from ..robots.manipulator import Manipulator, RigidBody
from ..validation import as_gain
from .controller import QPController, RunResult
from .guarantee import BISECTIONS, SLACK
from .qp import QPSolution, solve_daqp, solve_qp
from .tasks import PoseTask, Task

__all__ = ["MultiArmController", "MultiRunResult", "NoTask"]

kernels = LazyModule("uaibot_davinci.control.kernels")
robot_kernels = LazyModule("uaibot_davinci.robots.kernels")


class NoTask(Task):
    """No task: the arm stays where it is unless its rows move it (it still avoids)."""

    dim = 0

    def evaluate(self, arm: Manipulator, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(0), np.zeros((0, arm.n))

    def converged(self, r: np.ndarray) -> bool:
        return True


@dataclass
class MultiRunResult:
    """A run of several arms: ``status`` and ``end_reason`` for the whole cart (as for one
    arm), ``runs[i]`` a :class:`RunResult` per arm (figures and summaries work on it), the
    closest distance of every pair of arms per step (``min_dist_arms[(i, j)]``, (T,)), and
    the step's rows and times (shared by the arms)."""

    status: str
    end_reason: str
    runs: list[RunResult]
    t: np.ndarray
    min_dist_arms: dict[tuple[int, int], np.ndarray]
    n_rows: np.ndarray
    build_time: np.ndarray
    solve_time: np.ndarray
    check_time: np.ndarray
    step_fraction: np.ndarray
    softened: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def steps(self) -> int:
        """Number of steps taken."""
        return int(self.t.shape[0])

    def summary(self) -> dict[str, Any]:
        """Plain numbers: status, steps, per arm its summary, closest distance per arm pair."""
        def mn(x: np.ndarray) -> float | None:
            v = float(np.min(x)) if x.size else float("inf")
            return v if np.isfinite(v) else None
        return {"status": self.status, "end_reason": self.end_reason, "steps": self.steps,
                "arms": [r.summary() for r in self.runs],
                "min_dist_arms_m": {f"{i}-{j}": mn(v) for (i, j), v in self.min_dist_arms.items()},
                "shortened_steps": int(np.sum(self.step_fraction < 1.0)),
                "softened_steps": int(np.sum(self.softened))}

    def __repr__(self) -> str:
        d = {k: (round(v, 4) if v is not None else None)
             for k, v in self.summary()["min_dist_arms_m"].items()}
        return f"MultiRunResult(status={self.status!r}, steps={self.steps}, min_dist_arms={d})"


class MultiArmController:
    """One collision-avoiding QP over the joints of several arms.

    Args:
        arms: the arms to drive together (Manipulators, e.g. ``cart.arms``).
        targets: one per arm: a pose (4, 4), a pose per step (T, 4, 4), a callable t -> (4, 4),
            a :class:`Task`, or None (no task: the arm only avoids).
        obstacles, chest: as for :class:`QPController` (every arm avoids them).
        arm_rows: add the arm-to-arm rows (False: each arm ignores the others).
        arm_pairs_excluded: (link, primitive or None, link, primitive or None) pairs of any
            two arms without rows; default: none (pass ``cart.arm_pairs_excluded``).
        guarantee: check each step against the true distances and shorten it where needed.
        **kwargs: gains and switches of :class:`QPController` (K, eta, eta_auto, d_safe, mu,
            mu_auto, xi, sigma, damping, velocity_limits, self_collision, lock_setup, solver,
            tol, max_iter, ...), the same for every arm.
    """

    def __init__(self, arms: Sequence[Manipulator], targets: Sequence[Any],
                 obstacles: Any = (), chest: RigidBody | None = None, arm_rows: bool = True,
                 arm_pairs_excluded: Sequence[tuple] = (), guarantee: bool = True,
                 **kwargs: Any) -> None:
        arms = list(arms)
        if not arms:
            raise ValueError("arms must hold at least one Manipulator")
        for i, a in enumerate(arms):
            if not isinstance(a, Manipulator):
                raise TypeError(f"arms[{i}] must be a Manipulator, got {type(a).__name__}")
            if any(a is b for b in arms[:i]):
                raise ValueError(f"arms[{i}] appears twice")
        targets = list(targets)
        if len(targets) != len(arms):
            raise ValueError(f"targets must hold one entry per arm ({len(arms)}), got "
                             f"{len(targets)}")
        for bad in ("other_arms", "q_others", "task", "target", "guarantee"):
            if bad in kwargs:
                raise TypeError(f"MultiArmController does not take {bad!r}")
        self.arms = arms
        self.controllers = []
        for i, (arm, tg) in enumerate(zip(arms, targets)):
            task = tg if isinstance(tg, Task) else (NoTask() if tg is None else PoseTask(tg))
            self.controllers.append(QPController(arm, task=task, obstacles=obstacles,
                                                 chest=chest, guarantee=False, **kwargs))
        c0 = self.controllers[0]
        self.solver = c0.solver
        self.d_safe = c0.d_safe
        eta_auto = as_gain(kwargs.get("eta_auto", 0.5), "eta_auto")
        mu_auto = kwargs.get("mu_auto", 0.25)
        self.arm_rows = bool(arm_rows)
        self.guarantee = bool(guarantee)
        self.eta_auto = eta_auto
        self.recovery = (0.01, 0.05)
        # one engine per pair of arms (i < j): arm i against arm j, rows with both blocks
        self.pairs: list[tuple[int, int, DistanceEngine, OtherArm]] = []
        for i in range(len(arms)):
            for j in range(i + 1, len(arms)):
                fam = OtherArm(arms[j], mu_auto, name=f"arm{i}-arm{j}",
                               exclude=arm_pairs_excluded)
                eng = DistanceEngine(arms[i], [fam], c0.distances.tol, c0.distances.max_iter)
                eng.set_row_gains(fam, eta_auto, self.d_safe, self.recovery)
                self.pairs.append((i, j, eng, fam))
        self._off = np.cumsum([0] + [a.n for a in arms])

    @property
    def n(self) -> int:
        """Joints of all arms together."""
        return int(self._off[-1])

    def __repr__(self) -> str:
        return (f"MultiArmController(arms={[a.name for a in self.arms]}, solver={self.solver!r}, "
                f"arm_rows={self.arm_rows}, guarantee={self.guarantee})")

    # ------------------------------------------------------------------ one step
    def _reset(self, qs: list[np.ndarray]) -> None:
        for c, q in zip(self.controllers, qs):
            c.reset(q)
        for _, _, eng, _ in self.pairs:
            eng.reset_warm_start()

    def _pair_distances(self, qs: list[np.ndarray], frames: list[np.ndarray],
                        check: Any = None) -> list:
        """Every pair of arms' distances at qs (``frames``: each arm's frames there)."""
        out = []
        for p, (i, j, eng, fam) in enumerate(self.pairs):
            eng.set_others([qs[j]])
            ck = None if check is None else (check[p], SLACK)
            out.append(eng.compute_frames(frames[i], None, ck))
        return out

    def _assemble(self, qs: list[np.ndarray]) -> tuple:
        """The stacked QP of one step: (H, f, C, bu, bl, sense, soft rows, per-arm parts,
        pair distances)."""
        N = self.n
        parts = [c._assemble(q) for c, q in zip(self.controllers, qs)]   # (m, r, counts, dist)
        pair_dist = self._pair_distances(qs, [a.frames(q) for a, q in zip(self.arms, qs)])
        blocks, rows_u, rows_l, senses, soft = [], [], [], [], []
        H = np.zeros((N, N))
        f = np.zeros(N)
        bl_x, bu_x = np.empty(N), np.empty(N)
        row = 0
        for k, (c, (m, r, counts, dist)) in enumerate(zip(self.controllers, parts)):
            a, b = self._off[k], self._off[k + 1]
            n = b - a
            H[a:b, a:b] = c._H
            f[a:b] = c._f
            bl_x[a:b], bu_x[a:b] = c._bl[:n], c._bu[:n]
            Ck = np.zeros((m, N))
            Ck[:, a:b] = c._C[:m]
            blocks.append(Ck)
            rows_u.append(c._bu[n:n + m])
            rows_l.append(c._bl[n:n + m])
            senses.append(c._sense[n:n + m])
            soft.append(row + c._n_eq + np.arange(c._rows_written))
            row += m
        if self.arm_rows:
            for (i, j, eng, fam), d in zip(self.pairs, pair_dist):
                rw = d[fam]
                k = len(rw)
                if not k:
                    continue
                G = np.zeros((k, N))
                G[:, self._off[i]:self._off[i + 1]] = -rw.jac
                G[:, self._off[j]:self._off[j + 1]] = -rw.jac_other
                h = np.empty(k)
                robot_kernels.collision_bounds(self.eta_auto, self.d_safe,
                                               np.ascontiguousarray(rw.dist), *self.recovery, h)
                blocks.append(G)
                rows_u.append(h)
                rows_l.append(np.full(k, -kernels.INF))
                senses.append(np.zeros(k, dtype=np.int32))
                soft.append(row + np.arange(k))
                row += k
        C = np.vstack(blocks) if blocks else np.zeros((0, N))
        bu = np.concatenate([bu_x] + rows_u)
        bl = np.concatenate([bl_x] + rows_l)
        sense = np.concatenate([np.zeros(N, dtype=np.int32)] + senses).astype(np.int32)
        return H, f, C, bu, bl, sense, np.concatenate(soft).astype(np.int64), parts, pair_dist

    def _solve(self, H, f, C, bu, bl, sense) -> QPSolution:
        if self.solver == "daqp":
            return solve_daqp(H, f, np.ascontiguousarray(C), bu, bl, sense, {})
        N = self.n
        eq = sense[N:] == kernels.EQUALITY
        lb = np.where(bl[:N] <= -kernels.INF, -np.inf, bl[:N])
        ub = np.where(bu[:N] >= kernels.INF, np.inf, bu[:N])
        G = C[~eq] if (~eq).any() else None
        h = bu[N:][~eq] if (~eq).any() else None
        A = C[eq] if eq.any() else None
        b = bu[N:][eq] if eq.any() else None
        return solve_qp(H, f, G, h, A, b, self.solver, lb, ub)

    def _softened(self, H, f, C, bu, bl, sense, soft) -> QPSolution:
        """The QP with a slack s_i >= 0 on each collision row (weight 1e6)."""
        N, k = self.n, len(soft)
        Hs = np.zeros((N + k, N + k))
        Hs[:N, :N] = H
        Hs[N:, N:] = 1e6 * np.eye(k)
        Cs = np.hstack([C, np.zeros((C.shape[0], k))])
        Cs[soft, N + np.arange(k)] = -1.0
        bus = np.concatenate([bu[:N], np.full(k, kernels.INF), bu[N:]])
        bls = np.concatenate([bl[:N], np.zeros(k), bl[N:]])
        ses = np.concatenate([sense[:N], np.zeros(k, dtype=np.int32), sense[N:]]).astype(np.int32)
        sol = solve_daqp(Hs, np.concatenate([f, np.zeros(k)]), Cs, bus, bls, ses, {})
        if not sol.found:
            return QPSolution(np.zeros(N), False, f"softened: {sol.status}")
        return QPSolution(sol.x[:N], True, f"softened: {sol.status}")

    def _short(self, qs: list[np.ndarray], parts: list, pair_dist: list) -> int:
        """Controlled pairs that would end below their target at configurations qs."""
        frames = [a.frames(q) for a, q in zip(self.arms, qs)]
        short = 0
        for c, F, part in zip(self.controllers, frames, parts):
            if c._collision_on:
                short += c.distances.compute_frames(F, None, (part[3].d_cand, SLACK)).short
        if self.arm_rows:
            refs = [d.d_cand for d in pair_dist]
            short += sum(d.short for d in self._pair_distances(qs, frames, refs))
        return short

    def step(self, qs: Sequence[Any], dt: float = 0.03, t: float = 0.0) -> dict[str, Any]:
        """One step from configurations ``qs`` (one (n_i,) per arm); returns a dict with
        ``qdot`` (list per arm), ``found``, ``status``, ``alpha`` (step fraction kept),
        ``softened``, ``r`` (list), ``converged``, ``n_rows``, ``pair_min`` (per arm pair),
        the times, and the per-arm distances."""
        qs = [c._check_one(q, f"qs[{k}]") for k, (c, q) in enumerate(zip(self.controllers, qs))]
        if any(c.q_ref is None for c in self.controllers):
            self._reset(qs)
        return self._step(qs, dt, t)

    def _step(self, qs: list[np.ndarray], dt: float, t: float) -> dict[str, Any]:
        for c in self.controllers:
            c.task.at(t, dt)
        t0 = time.perf_counter()
        H, f, C, bu, bl, sense, soft, parts, pair_dist = self._assemble(qs)
        t1 = time.perf_counter()
        sol = self._solve(H, f, C, bu, bl, sense)
        softened = False
        if not sol.found and not sol.status.startswith("error") and len(soft):
            sol = self._softened(H, f, C, bu, bl, sense, soft)
            softened = sol.found
        t2 = time.perf_counter()
        x, alpha = sol.x, 1.0
        if self.guarantee and sol.found:
            split = lambda v: [v[self._off[k]:self._off[k + 1]] for k in range(len(self.arms))]
            if self._short([q + dt * v for q, v in zip(qs, split(x))], parts, pair_dist):
                lo, hi = 0.0, 1.0
                for _ in range(BISECTIONS):
                    mid = 0.5 * (lo + hi)
                    if self._short([q + mid * dt * v for q, v in zip(qs, split(x))], parts,
                                   pair_dist):
                        hi = mid
                    else:
                        lo = mid
                x, alpha = lo * x, lo
        t3 = time.perf_counter()
        xs = [x[self._off[k]:self._off[k + 1]] for k in range(len(self.arms))]
        rs = [p[1] for p in parts]
        conv = all(c.task.converged(r) and c.task.target_done()
                   for c, r in zip(self.controllers, rs))
        return {"qdot": xs, "found": sol.found, "status": sol.status, "alpha": alpha,
                "softened": softened, "r": rs, "converged": conv,
                "n_rows": sum(sum(p[2].values()) for p in parts) + sum(
                    len(d[fam]) for (_, _, _, fam), d in zip(self.pairs, pair_dist))
                if self.arm_rows else sum(sum(p[2].values()) for p in parts),
                "pair_min": [d.min_dist[fam.name] for (_, _, _, fam), d in zip(self.pairs, pair_dist)],
                "build": t1 - t0, "solve": t2 - t1, "check": t3 - t2, "parts": parts}

    # ------------------------------------------------------------------ the loop
    def run(self, q0: Sequence[Any], dt: float = 0.03, max_steps: int = 790,
            progress_window: float = 2.0, progress_tol: float = 1e-3) -> MultiRunResult:
        """Simulate all arms from ``q0`` (one start configuration per arm) with explicit
        Euler; statuses as :meth:`QPController.run` for the whole cart (converged: every arm
        with a task has reached it; local_minimum: the summed task error stopped improving)."""
        qs = [c._check_one(q, f"q0[{k}]").astype(np.float64).copy()
              for k, (c, q) in enumerate(zip(self.controllers, q0))]
        if len(qs) != len(self.arms):
            raise ValueError(f"q0 must hold one configuration per arm ({len(self.arms)})")
        dt = as_gain(dt, "dt")
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) \
                or max_steps < 0:
            raise ValueError(f"max_steps must be an integer >= 0, got {max_steps!r}")
        window = max(1, int(round(as_gain(progress_window, "progress_window") / dt)))
        progress_tol = as_gain(progress_tol, "progress_tol")
        self._reset(qs)
        K = len(self.arms)
        rec: dict[str, list] = {k: [] for k in ("build", "solve", "check", "alpha", "soft",
                                                 "rows")}
        per = [{k: [] for k in ("q", "qdot", "r", "status", "dist")} for _ in range(K)]
        pair_min: dict[tuple[int, int], list] = {(i, j): [] for i, j, _, _ in self.pairs}
        status, reason, best = "max_steps", "", []
        for step in range(int(max_steps)):
            res = self._step(qs, dt, step * dt)
            for k in range(K):
                per[k]["q"].append(qs[k].copy())
                per[k]["qdot"].append(res["qdot"][k])
                per[k]["r"].append(res["r"][k])
                per[k]["status"].append(res["status"])
                per[k]["dist"].append(res["parts"][k][3].min_dist)
            for (i, j, _, _), v in zip(self.pairs, res["pair_min"]):
                pair_min[(i, j)].append(v)
            for key, v in (("build", res["build"]), ("solve", res["solve"]),
                           ("check", res["check"]), ("alpha", res["alpha"]),
                           ("soft", res["softened"]), ("rows", res["n_rows"])):
                rec[key].append(v)
            if res["converged"]:
                status = "converged"
                break
            if not res["found"]:
                status, reason = "solver_failed", res["status"]
                break
            qs = [q + v * dt for q, v in zip(qs, res["qdot"])]
            if all(c.task.target_done() for c in self.controllers):
                err = float(sum(np.sqrt(r @ r) for r in res["r"]))
                best.append(min(err, best[-1]) if best else err)
                if len(best) > window and best[-1 - window] - best[-1] <= progress_tol * best[-1 - window]:
                    status, reason = "local_minimum", "no progress"
                    break
        T = len(rec["build"])
        t = np.arange(T) * dt
        runs = []
        for k, c in enumerate(self.controllers):
            names = c.distances.family_names
            dists = {nm: np.array([d.get(nm, np.inf) for d in per[k]["dist"]], dtype=float)
                     for nm in names}
            for (i, j), v in pair_min.items():
                if k in (i, j):
                    other = self.arms[j if k == i else i].name
                    dists[f"arm:{other}"] = np.array(v, dtype=float)
            inf = np.full(T, np.inf)
            q_arr = np.array(per[k]["q"]).reshape(T, c.arm.n)
            runs.append(RunResult(
                status=status, arm=c.arm, dt=float(dt), d_safe=self.d_safe, t=t, q=q_arr,
                qdot=np.array(per[k]["qdot"]).reshape(T, c.arm.n),
                r=np.array(per[k]["r"]).reshape(T, c.task.dim), q_final=qs[k],
                min_dist_external=dists.get("external", inf), min_dist_chest=dists.get("chest", inf),
                min_dist_self=dists.get("self", inf), n_rows=np.array(rec["rows"], dtype=int),
                rows_by_family={}, build_time=np.array(rec["build"]),
                solve_time=np.array(rec["solve"]), solver_status=per[k]["status"],
                coupling_error=c.arm.coupling_error(q_arr, c.q_ref) if c.arm.couplings
                else np.zeros((T, 0)), solver=self.solver, end_reason=reason,
                min_dist_by_family=dists, check_time=np.array(rec["check"]),
                step_fraction=np.array(rec["alpha"]),
                softened=np.array(rec["soft"], dtype=bool)))
        return MultiRunResult(status=status, end_reason=reason, runs=runs, t=t,
                              min_dist_arms={k: np.array(v, dtype=float)
                                             for k, v in pair_min.items()},
                              n_rows=np.array(rec["rows"], dtype=int),
                              build_time=np.array(rec["build"]),
                              solve_time=np.array(rec["solve"]),
                              check_time=np.array(rec["check"]),
                              step_fraction=np.array(rec["alpha"]),
                              softened=np.array(rec["soft"], dtype=bool))
