"""The written interface between a distance engine and a cart's one-call measurement.

A :class:`~.distance_rows.DistanceEngine` keeps, for its compiled call, a pool of primitives
and tables about its candidate pairs. :class:`~.cart_rows.CartRows` measures several engines
in one call: it reads those tables once (:class:`EngineTables`, from
``DistanceEngine.tables()``) and then has every engine work on views of its own arrays
(:class:`EngineState`, handed over with ``DistanceEngine.share_state``), so that what an
engine resets or moves (warm starts, obstacles, row gains) is what the cart measures.

Both are plain records of numpy arrays: P candidate pairs, N pool rows (the arm's primitives,
then each static family's, then each other arm's), G groups of candidates (one pair of
bodies of one family each), B bodies, F families, m the arm's primitives.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..collision.types import BOX, CAPSULE, CYLINDER

__all__ = ["EngineState", "EngineTables", "STATE_FIELDS", "ball_radii", "check_arguments"]


@dataclass(frozen=True, slots=True)
class EngineState:
    """What a measurement reads and writes and the engine changes between calls.

    Pool (N rows): ``kind`` (N,) int64 type codes, ``half`` (N, 3) half sizes, ``rot``
    (N, 3, 3) and ``pos`` (N, 3) world poses, ``lo``, ``hi`` (N, 3) AABBs; the moving
    obstacles' step: ``pool_v``, ``pool_w`` (N, 3) centre shift and turn, ``pool_acc``,
    ``pool_reach`` (N,) bounds on the acceleration and travel of their points, and
    ``pool_radius`` (N,) a ball about each row's centre that holds it. Warm starts (P pairs):
    ``warm_last``, ``warm_next`` (P, 3), ``warm_ran`` (P,) bool. Per family (F):
    ``fam_rows`` (F,) bool (writes collision rows), ``fam_gain``, ``fam_dsafe`` (F,),
    ``fam_vrec`` (F, 2) recovery speeds.
    """

    kind: np.ndarray
    half: np.ndarray
    rot: np.ndarray
    pos: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    pool_v: np.ndarray
    pool_w: np.ndarray
    pool_acc: np.ndarray
    pool_reach: np.ndarray
    pool_radius: np.ndarray
    warm_last: np.ndarray
    warm_next: np.ndarray
    warm_ran: np.ndarray
    fam_rows: np.ndarray
    fam_gain: np.ndarray
    fam_dsafe: np.ndarray
    fam_vrec: np.ndarray

    def check_like(self, other: "EngineState", name: str = "state") -> None:
        """ValueError naming ``name`` unless every array has ``other``'s shape and dtype."""
        for f in STATE_FIELDS:
            a, b = getattr(self, f), getattr(other, f)
            if not isinstance(a, np.ndarray) or a.shape != b.shape or a.dtype != b.dtype:
                raise ValueError(f"{name}.{f} must be an array of shape {b.shape} and dtype "
                                 f"{b.dtype}, got {getattr(a, 'shape', type(a).__name__)}")


#: The names of :class:`EngineState`'s arrays, in order.
STATE_FIELDS = tuple(f.name for f in fields(EngineState))


@dataclass(frozen=True, slots=True)
class EngineTables:
    """An engine's tables, as a cart copies them (read-only by contract: never modified).

    ``state``: the :class:`EngineState`. Candidates (P, stored family by family and within a
    family by group): ``cand_a`` (P,) the arm's pool row, ``cand_b`` (P,) the other side's,
    ``mu2`` (P,) the family's mu^2, ``fam`` (P,) its family, ``self_link`` (P,) the other
    side's link for a self pair (-1 else), ``other`` (P,) which other arm (index into
    ``other_slots``, -1 none), ``other_link`` (P,) the other arm's link (-1 none), ``labels``
    (4, P) [link, index in link] of both sides. Broad phase: ``body`` (N,) the body of every
    pool row, ``n_bodies`` (B), groups ``grp_start`` (G + 1,) (group g: candidates
    ``grp_start[g] .. grp_start[g + 1]``), ``grp_a``, ``grp_b`` (G,) its bodies, ``grp_mu2``
    (G,). ``other_slots``: (OtherArm family, its first pool row) per other arm;
    ``arm_radius`` (m,) each arm primitive's reach from its link frame; ``width``: columns
    of a row of the kernel's float output.
    """

    state: EngineState
    cand_a: np.ndarray
    cand_b: np.ndarray
    mu2: np.ndarray
    fam: np.ndarray
    self_link: np.ndarray
    other: np.ndarray
    other_link: np.ndarray
    labels: np.ndarray
    body: np.ndarray
    n_bodies: int
    grp_start: np.ndarray
    grp_a: np.ndarray
    grp_b: np.ndarray
    grp_mu2: np.ndarray
    other_slots: tuple
    arm_radius: np.ndarray
    width: int

    @property
    def n_candidates(self) -> int:
        """P, the candidate pairs."""
        return int(self.cand_a.shape[0])

    @property
    def n_pool(self) -> int:
        """N, the pool rows."""
        return int(self.state.kind.shape[0])


def ball_radii(kind: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(k,) radius of a ball about each primitive's centre that holds it (packed form)."""
    box = np.sqrt((half * half).sum(axis=1))
    cyl = np.sqrt(half[:, 0] ** 2 + half[:, 2] ** 2)
    cap = half[:, 0] + half[:, 2]
    return np.where(kind == BOX, box, np.where(kind == CYLINDER, cyl,
                                               np.where(kind == CAPSULE, cap, half[:, 0])))


def check_arguments(check: Any, d_cand: np.ndarray, no_check: np.ndarray,
                    cand_dsafe: np.ndarray) -> tuple:
    """The row kernels' check arguments (d_ref, candidates' d_safe, slack) for ``check`` =
    ``(d_ref, slack)``, or for none (no candidate has a target: ``no_check``, all inf)."""
    if check is None:
        return d_cand, no_check, 0.0
    d_ref, slack = check
    return d_ref, cand_dsafe, slack
