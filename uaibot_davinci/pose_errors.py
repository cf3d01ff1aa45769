"""A run's pose errors, read from its recorded fields: one reading for every layer.

The controller's results (their summaries and reprs), the viewer's readout and the run
comparisons all report a run's position error and largest axis angle; they read them here,
from the result's fields (duck typing: ``task_errors``, or ``r`` laid out as the thesis's pose
task), so that neither the controller nor the viewer imports the other.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["pose_errors", "pose_error_series"]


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
    """(T,) position error (m) and largest axis angle (deg) of a run's first pose-like task
    (for a task that reports the whole rotation's ``angle_deg`` instead, e.g.
    :class:`~.control.tasks.AxisAnglePoseTask`, that angle: no axis turns by more):
    from its recorded ``task_errors`` (:func:`pose_errors`), or, for a result without them,
    from its r laid out as the thesis's pose task (3.1: position rows, then 1 - cos of the
    three axis angles); None for what the run has not."""
    errs = getattr(res, "task_errors", None) or {}
    if errs:
        pos, axes = pose_errors(errs)
        if axes is not None:
            ang = axes.max(axis=-1)
        else:                    # a rotation-vector task reports the whole rotation's angle
            ang = next((np.asarray(v, dtype=float) for k, v in errs.items()
                        if k.endswith(":angle_deg")), None)
        return (None if pos is None else np.asarray(pos, dtype=float)), ang
    r = getattr(res, "r", None)
    r = None if r is None else np.asarray(r, dtype=float)
    if r is None or r.ndim != 2 or r.shape[1] < 3:
        return None, None
    ang = np.degrees(np.arccos(np.clip(1.0 - r[:, 3:6], -1.0, 1.0))).max(axis=1) \
        if r.shape[1] >= 6 else None
    return np.linalg.norm(r[:, :3], axis=1), ang
