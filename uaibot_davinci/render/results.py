"""What the viewer reads from a control result: a written protocol, read by duck typing.

The rendering layer does not import :mod:`uaibot_davinci.control` (the controller's results
offer ``figures()`` and would otherwise import rendering back). Any object with these
attributes can be drawn or plotted; ``RunResult`` and ``MultiRunResult`` are two of them.

One arm's run (:meth:`~.scene.Simulation.record`, :func:`~.figures.result_figures`):

- ``arm``: the :class:`~uaibot_davinci.robots.manipulator.Manipulator` that moved;
- ``t`` (T,) times, s; ``q`` (T, n) configurations (rad or m);
- optional: ``r`` (T, dim) the task error vector; ``task_errors`` a dict
  ``"<task>:<error>"`` -> (T,) (a pose task reports ``position_m`` and ``x_axis_deg``,
  ``y_axis_deg``, ``z_axis_deg``); ``d_safe`` m; ``witness`` T pairs (pa (k, 3), pb (k, 3)).
- optional ``escapes``: the run's escapes from local minima, in order, each with ``t`` (s,
  when it started, in the run's time), ``success`` (a path was found), ``path`` (m, n) the
  planned joint path, ``end_step`` (the step it handed back after, -1: none), ``reached``,
  ``followed``, ``why``, ``reason``, ``plan_time`` (s) and ``nodes``
  (:class:`~uaibot_davinci.control.results.EscapeRecord` has them); ``dt`` s.

Several arms: an object with ``runs`` (a sequence of one-arm runs) and optionally
``min_dist_arms`` (a mapping whose keys are pairs (i, j) of indices into ``runs``).
"""

from __future__ import annotations

from typing import Any, Protocol, Sequence, runtime_checkable

import numpy as np

from ..pose_errors import pose_error_series, pose_errors

__all__ = ["ArmRun", "MultiRun", "pose_errors", "pose_error_series", "task_error"]


@runtime_checkable
class ArmRun(Protocol):
    """One arm's run, as the viewer reads it (see the module docstring for the optional
    fields)."""

    arm: Any
    t: Any
    q: Any


@runtime_checkable
class MultiRun(Protocol):
    """Several arms' runs (``runs``), as the viewer reads them."""

    runs: Sequence[Any]


def task_error(res: Any, steps: int) -> tuple[np.ndarray, bool]:
    """(T, 2) from a result: the first pose task's position error (m) and largest axis error
    (deg) (:func:`pose_error_series`); for another task |r| and NaN; NaN where there is no
    task. And whether it was a pose task (both columns)."""
    out = np.full((steps, 2), np.nan)
    pos, ang = pose_error_series(res)
    ok = lambda v: v is not None and v.shape == (steps,) and np.all(np.isfinite(v))
    if ok(pos):
        out[:, 0] = pos
        if ok(ang):
            out[:, 1] = ang
            return out, True
        return out, False
    r = getattr(res, "r", None)
    r = None if r is None else np.asarray(r, dtype=np.float64)
    if r is not None and r.ndim == 2 and r.shape[0] == steps and r.shape[1] and \
            np.all(np.isfinite(r)):
        out[:, 0] = np.linalg.norm(r, axis=1)
    return out, False
