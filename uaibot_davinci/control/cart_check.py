"""The rows a cart's step-end check adds, over the stacked joints of all its arms.

A :class:`~.multi.MultiArmController` step is checked at its end as one arm's is
(``control.guarantee``), over qdot = [qdot_0; qdot_1; ...] (N = sum n_k, arm k's joints in
the columns ``off[k]:off[k + 1]``):

- :func:`collision_rows`: the built-in collision families' pairs that a check found short
  get the row linearised at the step's end, both arms' blocks on a pair of arms;
- :class:`CartMeasured`: the constraint families that measure their own distances
  (``checks_distance``, a ``constraints.DistanceConstraint`` such as
  ``port.PortConstraint``), each given to an arm's controller (``extra_constraints``), are
  checked with ``guarantee.enforce_measured`` on the stacked q: every arm's families
  measured at q_k + dt qdot_k, a short distance's row on its own arm's columns, the QP
  solved again (at most ``guarantee_passes`` times), then the step shortened for all arms
  together. So their bound holds beyond first order in a cart as for one arm: a step that
  starts at or above a distance's target ends there (target: d_safe - 1e-5 m, or the
  distance at the start when it is already smaller).
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from .constraints import StepState
from .guarantee import added_row_bounds, enforce_measured, measured_targets, short_index

__all__ = ["CartMeasured", "MeasuredStep", "collision_rows"]


def collision_rows(controllers: Sequence[Any], off: np.ndarray, x: np.ndarray, dt: float,
                   parts: Sequence[Any], check: Any) -> tuple[np.ndarray, np.ndarray]:
    """The guarantee's rows (see ``control.guarantee``) for every pair a cart's check
    (``robots.cart_rows.CartStep``) found short: -J(q+) qdot' <= (d(q+) - target -
    MARGIN)/dt - J(q+) qdot, with both arms' blocks for a pair of arms (arm k's engine
    measures the arms after it). ``controllers``: one per arm (their ``distances``);
    ``off`` (K + 1,): each arm's first column, then N; ``x`` (N,): the step checked;
    ``parts``: per arm the step's ArmBlock (its distances, the targets' reference).
    Returns G (rows, N), h (rows,)."""
    N = int(off[-1])
    Gs, hs = [], []
    for k, (c, part, d) in enumerate(zip(controllers, parts, check.distances)):
        if not d.short:
            continue
        eng = c.distances
        idx = short_index(eng, d, part[3].d_cand)
        G = np.zeros((len(idx), N))
        G[:, off[k]:off[k + 1]] = -d.jacobians()[idx]
        slots = eng.other_slot(d.candidates()[0][idx])
        jo = d.jacobians_other()[idx]
        for o, j in enumerate(range(k + 1, len(controllers))):   # the rows with arm j
            rows = slots == o
            G[rows, off[j]:off[j + 1]] = -jo[rows, :controllers[j].arm.n]
        Gs.append(G)
        hs.append(added_row_bounds(eng, d, part[3].d_cand, idx, dt) + G @ x)
    return np.vstack(Gs), np.concatenate(hs)


class CartMeasured:
    """Per arm of a cart, the families whose own distances each step's end is checked
    against (see the module).

    Build it with :meth:`make` (None when no arm has such a family: the step then pays
    nothing); :meth:`at` gives the check of one step.

    Args:
        controllers: one ``QPController`` per arm, in the cart's order (their ``arm``,
            ``q_ref`` and compiled-family split ``fast``: the families written in Python
            that declare ``checks_distance``, as one arm's controller checks).
        off: (K + 1,) each arm's first column in the stacked qdot, then N.
    """

    def __init__(self, controllers: Sequence[Any], off: Sequence[int]) -> None:
        off = np.asarray(off, dtype=np.int64).reshape(-1)
        controllers = list(controllers)
        if len(off) != len(controllers) + 1:
            raise ValueError(f"off must hold one column per arm and N ({len(controllers) + 1}"
                             f" entries), got {len(off)}")
        sizes = [c.arm.n for c in controllers]
        if off[0] != 0 or np.diff(off).tolist() != sizes:
            raise ValueError(f"off must be 0 then the running sum of the arms' joints {sizes}, "
                             f"got {off.tolist()}")
        self.controllers = controllers
        self.off = off
        self.N = int(off[-1])
        #: (arm index, its families) for every arm with at least one (a family that says
        #: it writes no rows for an arm, ``applies_to(arm)`` False, is not measured there)
        self.arms = []
        for k, c in enumerate(controllers):
            fams = [f for f in c.fast.python if f.checks_distance and _applies(f, c.arm)]
            if fams:
                self.arms.append((k, fams))

    @classmethod
    def make(cls, controllers: Sequence[Any], off: Sequence[int]) -> "CartMeasured | None":
        """A :class:`CartMeasured`, or None when no arm has a family to check."""
        out = cls(controllers, off)
        return out if out.arms else None

    def at(self, qs: Sequence[np.ndarray], frames: Sequence[np.ndarray], t: float,
           dt: float) -> "MeasuredStep":
        """The check of the step from ``qs`` (one (n_k,) per arm; ``frames``: each arm's
        (n_k + 1, 4, 4) there, as its rows were built) at time t (s), dt s long."""
        return MeasuredStep(self, qs, frames, t, dt)

    def _state(self, k: int, q: np.ndarray, F: np.ndarray | None, t: float, dt: float
               ) -> StepState:
        c = self.controllers[k]
        return StepState(c.arm, q, c.arm.frames(q) if F is None else F, c.q_ref, {}, dt, t)

    def distances(self, qs: Sequence[np.ndarray], t: float, dt: float,
                  frames: Sequence[np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Every checked family's distances at ``qs`` (time t, s) stacked arm by arm (m,),
        and their gradients (m, N), each on its own arm's columns (zero elsewhere);
        ``frames``: the arms' frames there when known (else computed)."""
        ds, gs = [], []
        for k, fams in self.arms:
            a, b = int(self.off[k]), int(self.off[k + 1])
            state = self._state(k, qs[k], None if frames is None else frames[k], t, dt)
            for f in fams:
                d, g = f.distance(state)
                d = np.asarray(d, dtype=np.float64).reshape(-1)
                g = np.asarray(g, dtype=np.float64)
                if g.size != len(d) * (b - a):
                    raise ValueError(f"constraint {f.name!r}: distance() gave {len(d)} "
                                     f"distances and gradients of shape {g.shape}, not "
                                     f"({len(d)}, {b - a})")
                G = np.zeros((len(d), self.N))
                G[:, a:b] = g.reshape(len(d), b - a)
                ds.append(d)
                gs.append(G)
        return np.concatenate(ds), np.vstack(gs)

    def targets(self, qs: Sequence[np.ndarray], frames: Sequence[np.ndarray], t: float,
                dt: float) -> np.ndarray:
        """The targets (m,) of the distances at the step's start (``guarantee
        .measured_targets``: d_safe - 1e-5 m, or the distance itself where smaller)."""
        out = []
        for k, fams in self.arms:
            state = self._state(k, qs[k], frames[k], t, dt)
            out += [measured_targets(np.asarray(f.distance(state)[0], float).reshape(-1),
                                     f.d_safe) for f in fams]
        return np.concatenate(out)


class MeasuredStep:
    """One step's check of a cart's measured families (:meth:`CartMeasured.at`): the
    targets set where it starts, then :meth:`check` on each candidate qdot."""

    def __init__(self, cart: CartMeasured, qs: Sequence[np.ndarray],
                 frames: Sequence[np.ndarray], t: float, dt: float) -> None:
        self.cart = cart
        self.qs = list(qs)
        self.q = np.concatenate(self.qs)
        self.t, self.dt = float(t), float(dt)
        self.targets = cart.targets(self.qs, frames, t, dt)
        self._last: tuple | None = None          # (q, its measurement): see measure()

    def measure(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The distances (m,) and gradients (m, N) at the stacked q (N,), at the step's end
        time. The step's last check asks again where the first ended when nothing changed
        the step in between: the last measurement is kept (keyed by q's values)."""
        last = self._last
        if last is not None and np.array_equal(last[0], q):
            return last[1]
        off = self.cart.off
        qs = [q[int(a):int(b)] for a, b in zip(off[:-1], off[1:])]
        out = self.cart.distances(qs, self.t + self.dt, self.dt)
        if len(out[0]) != len(self.targets):
            names = [f.name for _, fams in self.cart.arms for f in fams]
            raise ValueError(f"constraint families {names} gave {len(self.targets)} distances "
                             f"where the step starts and {len(out[0])} at its end: distance() "
                             "must give the same number at every q")
        self._last = (q.copy(), out)
        return out

    def check(self, x: np.ndarray, solve: Callable[[np.ndarray, np.ndarray], Any] | None,
              passes: int, rows: tuple | None = None) -> tuple:
        """The step x (N,) checked (``guarantee.enforce_measured``): a short distance's row
        added to ``rows`` ((G, h) already added, or None) and ``solve(G, h)`` (the step's QP
        with the rows G qdot <= h too: a ``QPSolution``) at most ``passes`` times, then the
        step shortened. Returns (qdot (N,), the rows (G, h) added in all or None, rows added
        now, the fraction of the step kept)."""
        held = [rows]

        def add_rows(G: np.ndarray, h: np.ndarray) -> Any:
            old = held[0]
            held[0] = (G, h) if old is None else (np.vstack([old[0], G]),
                                                  np.concatenate([old[1], h]))
            return solve(*held[0])

        x, added, frac = enforce_measured(self.measure, self.q, self.dt, x, self.targets,
                                          add_rows, passes if solve is not None else 0)
        return x, held[0], added, frac


def _applies(family: Any, arm: Any) -> bool:
    """Whether ``family`` measures anything for ``arm``: its ``applies_to(arm)`` where it
    has one (``port.PortConstraint``: its own arm only), else True."""
    applies = getattr(family, "applies_to", None)
    return True if applies is None else bool(applies(arm))
