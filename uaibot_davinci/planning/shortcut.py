"""Shortcutting a planned path: stretches replaced by single certified edges.

A sampling planner's path zigzags. Each round picks two waypoints i < j - 1 (a seeded
Generator, so the same path and seed give the same result) and, when the straight edge
between them is certified by the :class:`~.checker.PathChecker` (the same motion check as
every edge of the search), drops the waypoints between them. A first greedy pass joins each
waypoint to the farthest later one it can reach directly. Only certified edges are ever
added, so the shortened path is as safe as the one it replaces.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

__all__ = ["shortcut", "path_length"]


def path_length(X: np.ndarray, weights: np.ndarray) -> float:
    """Length of the polyline X (m, k) in the weighted Euclidean metric."""
    X = np.asarray(X, dtype=np.float64)
    if len(X) < 2:
        return 0.0
    d = np.diff(X, axis=0) * weights
    return float(np.sqrt((d * d).sum(axis=1)).sum())


#: Later waypoints the greedy pass tries from each kept one (the farthest first).
GREEDY_TRIES = 3


def _greedy(checker: Any, X: list, deadline: float, budget: int | None) -> list:
    """From the start, join each kept waypoint to the farthest later one reachable by one
    certified edge (tries the GREEDY_TRIES farthest, else the next waypoint; ``budget``:
    the most points measured between the ends of one try)."""
    out = [X[0]]
    i = 0
    while i < len(X) - 1 and time.perf_counter() < deadline:
        j = len(X) - 1
        tries = 0
        while j > i + 1 and not checker.edge_valid(X[i], X[j], budget):
            j -= 1
            tries += 1
            if tries >= GREEDY_TRIES or time.perf_counter() >= deadline:
                j = i + 1
        out.append(X[j])
        i = j
    if i < len(X) - 1:
        out.extend(X[i + 1:])
    return out


def shortcut(checker: Any, X: np.ndarray, rng: Any, rounds: int = 16,
             deadline: float = float("inf"), budget: int | None = None) -> np.ndarray:
    """The path X (m, k) (planned joints, every edge certified) shortened: a greedy pass,
    then ``rounds`` random attempts (``rng``: a numpy Generator), each kept only when its
    edge is certified; stops at ``deadline`` (a time.perf_counter() value). ``budget``:
    the most points an attempt measures between its ends (``PathChecker.edge_valid``): an
    attempt that needs more is given up, the stretch kept (None: no limit). Returns
    (m', k), m' <= m, with the same ends."""
    P = [np.asarray(x, dtype=np.float64) for x in X]
    if len(P) <= 2:
        return np.array(P)
    P = _greedy(checker, P, deadline, budget)
    for _ in range(int(rounds)):
        if len(P) <= 2 or time.perf_counter() >= deadline:
            break
        i, j = sorted(rng.choice(len(P), 2, replace=False))
        if j - i < 2:
            continue
        if checker.edge_valid(P[i], P[j], budget):
            P = P[:i + 1] + P[j:]
    return np.array(P)
