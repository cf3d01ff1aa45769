"""RRT-Connect (bidirectional) in the planned joints, every edge certified, then shortcut.

Kuffner and LaValle's RRT-Connect: one tree grows from the start, one from the goal
configurations (several roots); each round draws a configuration in the sampling box, extends
one tree a step towards it, and then extends the other tree towards the new node as far as it
can; the trees swap roles each round. Every edge a tree gets is certified by the
:class:`~.checker.PathChecker` (the controller's motion check: no pair of the arm comes below
its target anywhere on the straight joint path), so the path returned is safe between its
nodes, not only at them. Draws come from a ``numpy.random.Generator`` seeded by ``seed``:
the same problem and seed give the same path (unless the time budget ends the search: the
node budget is deterministic).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..validation import as_gain
from .goals import GoalSet, goal_configurations
from .shortcut import path_length, shortcut

__all__ = ["PlanResult", "plan", "rrt_connect"]

#: Reasons a plan fails.
NO_PATH = "no path within budget"
START_INVALID = "start configuration is not valid"
GOALS_INVALID = "no goal configuration is valid"


@dataclass
class PlanResult:
    """The answer of :func:`plan`.

    Attributes:
        success: a certified path from the start to a goal configuration was found.
        path: (m, n) whole configurations (couplings exact), start first; (0, n) on failure.
        x: (m, k) the same path in the planned joints.
        reason: "" on success, else "target pose is blocked", "target pose is
            unreachable", "no path within budget", "start configuration is not valid" or
            "no goal configuration is valid" (given ``goals=``: each must keep every pair's
            target and honour the start's coupling offsets and locked joints).
        time: seconds in all (goals, search, shortcut); ``time_goals``, ``time_search``,
            ``time_shortcut`` its parts.
        nodes: nodes of both trees.
        length: the path's length in the planner's metric (rad, prismatic joints weighted).
        length_raw: the search's path length before shortcutting.
        goals: the :class:`GoalSet` (None when goal configurations were given).
        checks: the checker's counters (measurements, path bounds, states refused by its
            pre-check) of this plan.
    """

    success: bool
    path: np.ndarray
    x: np.ndarray
    reason: str
    time: float
    nodes: int
    length: float
    length_raw: float = float("nan")
    time_goals: float = 0.0
    time_search: float = 0.0
    time_shortcut: float = 0.0
    goals: GoalSet | None = None
    checks: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        if not self.success:
            return (f"PlanResult(failed: {self.reason}; {self.nodes} nodes, "
                    f"{1e3 * self.time:.1f} ms)")
        return (f"PlanResult({len(self.path)} waypoints, length {self.length:.3g} (raw "
                f"{self.length_raw:.3g}), {self.nodes} nodes, {1e3 * self.time:.1f} ms)")


class _Tree:
    """Nodes (cap, k) with their parents, grown in place."""

    def __init__(self, roots: np.ndarray, weights: np.ndarray, cap: int) -> None:
        k = roots.shape[1]
        self.X = np.empty((cap, k))
        self.parent = np.full(cap, -1, dtype=np.int64)
        self.n = len(roots)
        self.X[:self.n] = roots
        self.w2 = weights * weights

    def nearest(self, x: np.ndarray) -> int:
        d = self.X[:self.n] - x
        return int(np.argmin((d * d) @ self.w2))

    def add(self, x: np.ndarray, parent: int) -> int:
        i = self.n
        self.X[i] = x
        self.parent[i] = parent
        self.n += 1
        return i

    def branch(self, i: int) -> list[np.ndarray]:
        """The nodes from node i to its root."""
        out = []
        while i >= 0:
            out.append(self.X[i])
            i = int(self.parent[i])
        return out


def _steer(xa: np.ndarray, xb: np.ndarray, step: float, w: np.ndarray) -> np.ndarray:
    d = xb - xa
    n = float(np.sqrt(((d * w) ** 2).sum()))
    return xb.copy() if n <= step else xa + d * (step / n)


def rrt_connect(checker: Any, x_start: np.ndarray, x_goals: np.ndarray, rng: Any,
                step: float, max_nodes: int, deadline: float
                ) -> tuple[np.ndarray | None, int]:
    """The search: (path (m, k) from x_start to one of x_goals (g, k), or None; nodes).
    ``deadline``: a time.perf_counter() value."""
    space = checker.space
    w = space.weights
    lo, hi = space.sampling_box(np.vstack([x_start[None], x_goals]))
    cap = max_nodes + len(x_goals) + 2
    ta, tb = _Tree(x_start[None], w, cap), _Tree(x_goals, w, cap)
    a_is_start = True
    while ta.n + tb.n < max_nodes and time.perf_counter() < deadline:
        x_rand = rng.uniform(lo, hi)
        i = ta.nearest(x_rand)
        x_new = _steer(ta.X[i], x_rand, step, w)
        if checker.edge_valid(ta.X[i], x_new):
            i_new = ta.add(x_new, i)
            # connect: extend the other tree towards x_new while it can
            j = tb.nearest(x_new)
            while ta.n + tb.n < max_nodes:
                x_next = _steer(tb.X[j], x_new, step, w)
                if not checker.edge_valid(tb.X[j], x_next):
                    break
                reached = np.array_equal(x_next, x_new)
                j = tb.add(x_next, j) if not reached else j
                if reached:
                    pa, pb = ta.branch(i_new), tb.branch(j)
                    if not a_is_start:
                        pa, pb = pb, pa
                    return np.array(pa[::-1] + pb), ta.n + tb.n
        ta, tb = tb, ta
        a_is_start = not a_is_start
    return None, ta.n + tb.n


def _cut(tree: _Tree, i: int) -> None:
    """Drop node i and every node below it (their coordinates become inf: never nearest;
    children come after their parents)."""
    dead = np.zeros(tree.n, dtype=bool)
    dead[i] = True
    for j in range(i + 1, tree.n):
        p = tree.parent[j]
        if p >= 0 and dead[p]:
            dead[j] = True
    tree.X[:tree.n][dead] = np.inf


def _certify_branch(checker: Any, tree: _Tree, i: int, ok: np.ndarray) -> bool:
    """Certify the edges from node i to its root (``ok``: the node's edge to its parent is
    certified already); the first that fails is cut from the tree with what hangs on it."""
    while tree.parent[i] >= 0:
        p = int(tree.parent[i])
        if not ok[i]:
            if not checker.edge_valid(tree.X[p], tree.X[i]):
                _cut(tree, i)
                return False
            ok[i] = True
        i = p
    return True


def rrt_connect_lazy(checker: Any, x_start: np.ndarray, x_goals: np.ndarray, rng: Any,
                     step: float, max_nodes: int, deadline: float
                     ) -> tuple[np.ndarray | None, int]:
    """RRT-Connect that checks only the states while the trees grow, and certifies the
    edges of a path once the trees meet (lazy collision checking): an edge that fails is
    cut from its tree with what hangs on it, and the search goes on. The path returned has
    every edge certified, as :func:`rrt_connect`'s."""
    space = checker.space
    w = space.weights
    lo, hi = space.sampling_box(np.vstack([x_start[None], x_goals]))
    cap = max_nodes + len(x_goals) + 2
    ta, tb = _Tree(x_start[None], w, cap), _Tree(x_goals, w, cap)
    oka, okb = np.zeros(cap, dtype=bool), np.zeros(cap, dtype=bool)
    a_is_start = True
    while ta.n + tb.n < max_nodes and time.perf_counter() < deadline:
        x_rand = rng.uniform(lo, hi)
        i = ta.nearest(x_rand)
        x_new = _steer(ta.X[i], x_rand, step, w)
        if np.isfinite(ta.X[i, 0]) and checker.state_valid(x_new):
            i_new = ta.add(x_new, i)
            j = tb.nearest(x_new)
            while ta.n + tb.n < max_nodes and np.isfinite(tb.X[j, 0]):
                x_next = _steer(tb.X[j], x_new, step, w)
                if not checker.state_valid(x_next):
                    break
                reached = np.array_equal(x_next, x_new)
                if not reached:
                    j = tb.add(x_next, j)
                    continue
                if not (_certify_branch(checker, ta, i_new, oka)
                        and _certify_branch(checker, tb, j, okb)):
                    break
                if not checker.edge_valid(tb.X[j], x_new):
                    break
                pa, pb = ta.branch(i_new), tb.branch(j)
                if not a_is_start:
                    pa, pb = pb, pa
                return np.array(pa[::-1] + pb), ta.n + tb.n
        ta, tb = tb, ta
        oka, okb = okb, oka
        a_is_start = not a_is_start
    return None, ta.n + tb.n


def _counts(checker: Any, base: dict) -> dict:
    """The checker's counters since ``base`` (its stats() when the plan began)."""
    return {k: v - base.get(k, 0) for k, v in checker.stats().items()}


def _count(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    return int(v)


def plan(checker: Any, q_start: Any, target: Any = None, goals: Any = None,
         lock_setup: bool = False, seed: Any = 0, time_budget: float = 1.0,
         max_nodes: int = 4000, step: float = 0.8, shortcut_rounds: int = 16,
         position_only: bool = False, goal_seeds: int = 32, n_goals: int = 3,
         lazy: bool = False) -> PlanResult:
    """A certified path for the checker's arm from ``q_start`` (n,) to the target pose.

    Args:
        checker: a :class:`~.checker.PathChecker` (it is ``reset`` at q_start here).
        q_start: (n,) the start (the couplings' offsets and locked joints are taken there).
        target: (4, 4) target pose of the tool: goal configurations from
            :func:`goal_configurations`; or ``goals``: (g, n) goal configurations (each
            checked; invalid ones dropped).
        lock_setup: hold the setup joints still.
        seed: the Generator's seed (or a Generator).
        time_budget: seconds for goals, search and shortcut together.
        max_nodes: the trees' node budget.
        step: the longest edge a tree grows, in the planner's metric.
        shortcut_rounds: attempts at replacing a stretch of the path by one certified edge.
        position_only, goal_seeds, n_goals: passed to :func:`goal_configurations`.
        lazy: grow the trees checking states only and certify the edges of a path when the
            trees meet (:func:`rrt_connect_lazy`); either way every edge of the path
            returned is certified.
    """
    t0 = time.perf_counter()
    if not (hasattr(checker, "reset") and hasattr(checker, "edge_valid")):
        hint = (" (from a controller: PathChecker.from_controller(ctrl))"
                if hasattr(checker, "step") else "")
        raise TypeError(f"checker must be a PathChecker{hint}, got {type(checker).__name__}")
    time_budget = as_gain(time_budget, "time_budget")
    step = as_gain(step, "step")
    max_nodes = _count("max_nodes", max_nodes)
    if isinstance(shortcut_rounds, bool) or not isinstance(shortcut_rounds, (int, np.integer)) \
            or shortcut_rounds < 0:
        raise ValueError(f"shortcut_rounds must be an integer >= 0, got {shortcut_rounds!r}")
    if (target is None) == (goals is None):
        raise TypeError("give either a target pose or goal configurations (goals=)")
    rng = np.random.default_rng(seed)
    deadline = t0 + time_budget
    base = checker.stats()
    space = checker.reset(q_start, lock_setup)
    n, k = space.n, space.k
    x0 = space.reduce(space.q_ref)
    empty = PlanResult(False, np.zeros((0, n)), np.zeros((0, k)), "", 0.0, 0, float("nan"))
    goal_set = None
    if target is not None:
        goal_set = goal_configurations(checker, target, goal_seeds, n_goals, rng,
                                       position_only)
        xg = goal_set.x
        reason = goal_set.reason
    else:
        G = np.atleast_2d(space.arm.check_q(goals, "goals"))
        xg = np.array([space.reduce(g) for g in G if checker.q_valid(g)]).reshape(-1, k)
        reason = "" if len(xg) else GOALS_INVALID
    t1 = time.perf_counter()
    empty.goals, empty.time_goals = goal_set, t1 - t0
    if not len(xg):
        empty.reason, empty.time, empty.checks = reason, t1 - t0, _counts(checker, base)
        return empty
    if not checker.state_valid(x0):
        empty.reason, empty.time, empty.checks = START_INVALID, t1 - t0, _counts(checker, base)
        return empty
    X, nodes = None, 1 + len(xg)
    for g in xg:                                       # the straight way first
        if checker.edge_valid(x0, g):
            X = np.array([x0, g])
            break
    if X is None:
        search = rrt_connect_lazy if lazy else rrt_connect
        X, nodes = search(checker, x0, xg, rng, step, max_nodes, deadline)
    t2 = time.perf_counter()
    empty.time_search = t2 - t1
    if X is None:
        empty.reason, empty.nodes = NO_PATH, nodes
        empty.time, empty.checks = t2 - t0, _counts(checker, base)
        return empty
    raw = path_length(X, space.weights)
    X = shortcut(checker, X, rng, shortcut_rounds, deadline)
    t3 = time.perf_counter()
    return PlanResult(True, space.full(X), X, "", t3 - t0, nodes, path_length(X, space.weights),
                      raw, t1 - t0, t2 - t1, t3 - t2, goal_set, _counts(checker, base))
