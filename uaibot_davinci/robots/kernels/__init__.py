"""Compiled per-step kernels of the robots layer (numba, see ``_numba``), by job:

- ``kinematics``: a chain's frames, its primitives' world poses, point-Jacobian rows, the
  pose task;
- ``bounds``: the collision row's bound, the guarantee's check target and margin, the
  row kernels' output columns (``COL_*``, ``ICOL_*``) and the broad phase's AABB tests;
- ``rows``: one arm's distance rows of a step; ``cart``: a cart's, all arms in one call;
- ``motion`` and ``sweep``: the path check (conservative advancement along q + t dq);
- ``batch``: many configurations at once (C-space maps, batched distance rows).

The public methods of :class:`~..chain.DHChain`, :class:`~..manipulator.Manipulator`, the
distance engine and the controllers check their input and call these; every name is
re-exported here (``robots.kernels.<name>``).
"""

from .batch import distance_rows_batch, measure_candidate, min_distance_batch
from .bounds import (COL_DIST, COL_GAP, COL_JAC, COL_NORMAL, COL_POINT_A, COL_POINT_B,
                     ICOL_CAND, ICOL_CONV, ICOL_INTER, ICOL_ITER, ICOL_LABELS, RECOVERY_BAND,
                     aabb_gap2, body_bounds, check_margin, check_target, check_targets,
                     collision_bound, collision_bounds, prune_group)
from .cart import cart_rows_step, place_cart
from .kinematics import (add_normal_row, dh_frames, dh_frames_batch, eef_jacobian,
                         place_one, place_primitives, pose_task)
from .motion import (SNAP, apart_bound, ball_radius, chain_motion, enough_bound, max_of,
                     pair_bound, path_target, snap_normal, sweep_gap, world_support)
from .rows import distance_rows_step, engine_sweep, frames_rows_step
from .tables import CART, ENGINE_CONST, ENGINE_STATE, v1, v2, v3, v4
from .sweep import cart_sweep_margin

__all__ = ['CART', 'ENGINE_CONST', 'ENGINE_STATE', 'place_cart', 'engine_sweep',
           'v1', 'v2', 'v3', 'v4', 'distance_rows_batch', 'measure_candidate',
           'min_distance_batch', 'COL_DIST',
           'COL_GAP', 'COL_JAC',
           'COL_NORMAL', 'COL_POINT_A', 'COL_POINT_B', 'ICOL_CAND', 'ICOL_CONV', 'ICOL_INTER',
           'ICOL_ITER', 'ICOL_LABELS', 'RECOVERY_BAND', 'aabb_gap2', 'body_bounds',
           'check_margin', 'check_target', 'check_targets', 'collision_bound',
           'collision_bounds', 'prune_group', 'cart_rows_step',
           'add_normal_row', 'dh_frames', 'dh_frames_batch', 'eef_jacobian', 'place_one',
           'place_primitives', 'pose_task', 'SNAP', 'apart_bound', 'ball_radius',
           'chain_motion', 'enough_bound', 'max_of', 'pair_bound', 'path_target',
           'snap_normal', 'sweep_gap', 'world_support', 'distance_rows_step',
           'frames_rows_step', 'cart_sweep_margin']
