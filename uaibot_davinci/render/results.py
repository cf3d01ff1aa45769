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

Several arms: an object with ``runs`` (a sequence of one-arm runs) and optionally
``min_dist_arms`` (a mapping whose keys are pairs (i, j) of indices into ``runs``).
"""

from __future__ import annotations

from typing import Any, Protocol, Sequence, runtime_checkable

import numpy as np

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


def pose_errors(task_errors: dict) -> tuple[Any, Any]:
    """The first pose-like task's errors among ``task_errors`` (``"<task>:<error>"`` -> a
    value or a (T,) array): its ``position_m``, and its ``x/y/z_axis_deg`` stacked on the
    last axis ((3,) or (T, 3)); None for what no task reports."""
    pos = next((v for k, v in task_errors.items() if k.endswith(":position_m")), None)
    task = next((k.split(":")[0] for k in task_errors if k.endswith(":x_axis_deg")), None)
    axes = None if task is None else np.stack(
        [np.asarray(task_errors[f"{task}:{a}_axis_deg"], dtype=float) for a in "xyz"], axis=-1)
    return pos, axes


def pose_error_series(res: Any) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(T,) position error (m) and largest axis angle (deg) of a run's first pose-like task:
    from its recorded ``task_errors`` (:func:`pose_errors`), or, for a result without them,
    from its r laid out as the thesis's pose task (3.1: position rows, then 1 - cos of the
    three axis angles); None for what the run has not."""
    errs = getattr(res, "task_errors", None) or {}
    if errs:
        pos, axes = pose_errors(errs)
        return (None if pos is None else np.asarray(pos, dtype=float)), \
            (None if axes is None else axes.max(axis=-1))
    r = getattr(res, "r", None)
    r = None if r is None else np.asarray(r, dtype=float)
    if r is None or r.ndim != 2 or r.shape[1] < 3:
        return None, None
    ang = np.degrees(np.arccos(np.clip(1.0 - r[:, 3:6], -1.0, 1.0))).max(axis=1) \
        if r.shape[1] >= 6 else None
    return np.linalg.norm(r[:, :3], axis=1), ang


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
