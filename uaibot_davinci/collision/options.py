"""The one set of narrow-phase options: default accuracy and iteration budget, and their check.

Every distance function of the collision layer (and the robots layer above it) takes
``tol`` and ``max_iter`` with these defaults:

- ``tol``: certified accuracy in metres. A pair stops when the gap between its upper bound
  (the distance of its current feasible pair of points) and its dual lower bound is
  ``<= tol``. The lower bound carries a rounding margin of about ``4 eps S^2 / dist`` (S: the
  pair's size plus the distance of its centres, eps the float64 machine epsilon), so a tol
  below :data:`TOL_FLOOR` cannot be certified for metre-sized pairs and is refused. A tol
  above :data:`TOL_CEIL` (1 mm) is refused too: the reported distance may exceed the exact
  one by up to tol and a pair closer than tol counts as touching, so with ``tol=10`` two
  primitives 0.5 m apart would be reported intersecting; an accuracy coarser than a
  millimetre is no distance for the links of a robot kept 1 cm apart.
- ``max_iter``: at most this many alternating-projection iterations per pair, an integer in
  [1, :data:`MAX_ITER_CEIL`]; a pair not certified by then returns its best (upper-bound)
  answer with ``converged = False``. (A pair needs a few to a few hundred iterations: a
  larger budget would only let one that never certifies spin for minutes.)
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["DEFAULT_TOL", "DEFAULT_MAX_ITER", "TOL_FLOOR", "TOL_CEIL", "MAX_ITER_CEIL",
           "check_options"]

#: Default certified accuracy of a distance, m.
DEFAULT_TOL = 1e-7
#: Default iteration budget per pair (the hardest test pairs need a few tens).
DEFAULT_MAX_ITER = 200
#: Smallest accepted tol, m: below it the rounding margin of the certificate dominates for
#: metre-sized pairs (4 eps S^2 / dist ~ 1e-12 m for S = 1 m, dist = 1 mm).
TOL_FLOOR = 1e-12
#: Largest accepted tol, m (see the module docstring).
TOL_CEIL = 1e-3
#: Largest accepted max_iter (see the module docstring).
MAX_ITER_CEIL = 10_000_000


def check_options(tol: Any, max_iter: Any) -> tuple[float, int]:
    """``(tol, max_iter)`` as ``(float, int)``: tol a number of metres in
    [TOL_FLOOR, TOL_CEIL], max_iter an integer in [1, MAX_ITER_CEIL]; ``ValueError`` naming
    the bad argument otherwise."""
    if isinstance(tol, (bool, str, bytes)):
        raise ValueError(f"tol must be a positive number (of metres, not text), got {tol!r}")
    try:
        tol_f = float(tol)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"tol must be a positive number, got {tol!r}") from exc
    if not math.isfinite(tol_f) or tol_f <= 0.0:
        raise ValueError(f"tol must be a positive finite number, got {tol!r}")
    if tol_f < TOL_FLOOR:
        raise ValueError(f"tol must be >= {TOL_FLOOR:g} m (a tighter bound cannot be certified "
                         f"in float64 for metre-sized pairs), got {tol!r}")
    if tol_f > TOL_CEIL:
        raise ValueError(f"tol must be <= {TOL_CEIL:g} m: it is the accuracy of a distance "
                         f"(a pair closer than tol counts as touching), got {tol!r}")
    if isinstance(max_iter, bool) or not hasattr(max_iter, "__index__"):
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    n = max_iter.__index__()
    if n < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if n > MAX_ITER_CEIL:
        raise ValueError(f"max_iter must be <= {MAX_ITER_CEIL:,} (a pair certifies within a "
                         f"few hundred iterations), got {max_iter!r}")
    return tol_f, int(n)
