"""Distance rows of an arm: pair distances turned into Jacobian rows (thesis 3.4-3.5, 3.8-3.9).

A *pair family* says which primitive pairs one kind of constraint needs, and its pruning
distance mu:

- :class:`StaticObstacles`: the arm against fixed primitives (the walls; the chest, leaving out
  the model's ``chest_excluded``);
- :class:`SelfPairs`: the arm against itself, links j >= i + ``min_link_gap``;
- :class:`OtherArm`: the arm against another arm, which moves with its own q.

One :class:`DistanceEngine` runs every family of one arm in one compiled call per step:

    frames -> world primitives and AABBs -> prune each candidate pair by its family's mu
      -> alternating projections, warm-started from the last step's witness points
      -> rows d, J = n^T (J_xa - J_xb)

n being the unit vector from the other witness point to the arm's (the gradient of the
distance, 3.4). J_xb is zero for a static obstacle, the arm's own for a self pair, and the
other arm's block (``jac_other``) for an arm-to-arm pair.
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

from ..collision.options import DEFAULT_MAX_ITER, DEFAULT_TOL
from ..validation import as_mu
from .body import RigidBody
from .engine import DistanceEngine
from .engine_tables import ball_radii, check_arguments
from .families import (OtherArm, PairFamily, SelfPairs, StaticObstacles, as_obstacle_arrays,
                       check_arm, moving_obstacles, other_arm_families)
from .step_rows import DistanceRows, StepDistances

__all__ = ["DistanceRows", "PairFamily", "StaticObstacles", "SelfPairs", "OtherArm",
           "DistanceEngine", "ArmDistances", "StepDistances", "as_obstacle_arrays",
           "other_arm_families", "moving_obstacles", "check_arguments", "ball_radii"]


class ArmDistances(DistanceEngine):
    """A :class:`DistanceEngine` with the controller's families, by keyword.

    Args:
        arm: the controlled arm.
        obstacles: static obstacles (walls): family ``"external"`` (omitted when empty).
        chest: the cart's chest (a RigidBody): family ``"chest"``, leaving out
            ``arm.chest_excluded``.
        self_collision: family ``"self"`` (links j >= i + ``min_link_gap``, leaving out
            ``arm.self_excluded_pairs`` and ``exclude_self_pairs``).
        other_arms: one family ``"arm:<name>"`` each.
        max_dist: mu of the obstacles and the chest, m. max_dist_self: mu_auto, m.
        tol, max_iter: the stopping rule of the alternating projections.
    """

    def __init__(self, arm: Any, obstacles: Any = (), chest: RigidBody | None = None,
                 self_collision: bool = False, other_arms: Sequence[Any] = (),
                 max_dist: float = 0.5, max_dist_self: float = 0.25, min_link_gap: int = 2,
                 exclude_self_pairs: Iterable[tuple[int, int]] = (), tol: float = DEFAULT_TOL,
                 max_iter: int = DEFAULT_MAX_ITER) -> None:
        check_arm(arm)
        max_dist = as_mu(max_dist, "max_dist")
        max_dist_self = as_mu(max_dist_self, "max_dist_self")
        fams: list[PairFamily] = []
        obst = StaticObstacles(obstacles, max_dist, name="external")
        if len(obst.primitives):
            fams.append(obst)
        if chest is not None:
            if not isinstance(chest, RigidBody):
                raise TypeError(f"chest must be a RigidBody, got {type(chest).__name__}")
            fams.append(StaticObstacles(chest, max_dist, exclude=arm.chest_excluded, name="chest"))
        if self_collision:
            fams.append(SelfPairs(max_dist_self, min_link_gap, exclude_self_pairs))
        fams += other_arm_families(arm, other_arms, max_dist_self)
        super().__init__(arm, fams, tol, max_iter)
