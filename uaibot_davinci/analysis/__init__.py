"""Analysis tools: configuration-space distance maps (thesis Figure 28) and run comparisons.

Configuration-space maps. The thesis closes (section 5, Figure 28) by asking why the QP
controller can stall in a local minimum: it fixes all joints but two and draws, as a 2-D heat
map over those two joints, the minimum distance between the arm's collision primitives and the
obstacles. :func:`cspace_distance_map` computes such a map in batches over configurations:

    grid of configurations (N, n) -> batched frames (N, n+1, 4, 4) -> world primitives
      (N, m, 4, 4) -> AABBs -> per configuration, a lower bound (AABB distance) of every
      primitive-obstacle pair -> exact distances (alternating projections,
      ``collision.distance_pairs``) only for the pairs whose lower bound is below the best
      exact distance found so far for their configuration -> min over pairs -> (n_i, n_j).

Pairs are tried in order of their lower bound (the first round computes one pair per
configuration, the next ones the remaining candidates in growing blocks), so most pairs are
never computed exactly; the answer is still the exact minimum over *all* pairs (a pair that
is skipped has a lower bound, hence a distance, above the minimum already found). A primitive
on link l moves only with joints 0..l, so primitives that ride before both mapped joints are
measured once, and those between the two mapped joints once per value of the first one.

Run comparison (thesis section 4, Table 2 and Figures 15-27): :func:`comparison_rows`,
:func:`comparison_table` and :func:`comparison_figures` put two or more
:class:`~uaibot_davinci.control.controller.RunResult` side by side.

Modules: :mod:`.grid` (the map's joints, ranges and cells, checked), :mod:`.maps` (the
:class:`CSpaceMap` result and its figures), :mod:`.cspace` (the computation),
:mod:`.comparison` (runs side by side).

All distances are in metres, joint values in rad (revolute) or m (prismatic), world frame.
Figures show revolute joints in degrees.
"""

from .comparison import comparison_figures, comparison_rows, comparison_table
from .cspace import cspace_distance_map, cspace_distance_maps, min_distance
from .cspace import robot_kernels  # noqa: F401  (analysis.robot_kernels, as before)
from .grid import default_joint_range
from .maps import CSpaceMap, maps_figure

__all__ = [
    "CSpaceMap",
    "cspace_distance_map",
    "cspace_distance_maps",
    "maps_figure",
    "min_distance",
    "default_joint_range",
    "comparison_rows",
    "comparison_table",
    "comparison_figures",
]
