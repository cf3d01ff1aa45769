"""Run comparison (thesis section 4, Table 2 and Figures 15-27): two or more control results
side by side, as rows, a Markdown table and overlaid figures.

A run is read by its fields (``status``, ``steps``, ``t``, ``q``, ``q_final``, ``arm``,
``build_time``, ``solve_time``, ``n_rows``, ``min_dist_external``, ``min_dist_self``, the task
error as :mod:`uaibot_davinci.render.results` reads it), as a
:class:`~uaibot_davinci.control.controller.RunResult` has them.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..render.results import pose_error_series
from .cspace import min_distance

__all__ = ["comparison_rows", "comparison_table", "comparison_figures"]


def _stat(x: np.ndarray) -> tuple[float, float]:
    x = np.asarray(x, dtype=float)
    return (float(x.mean()), float(x.std())) if x.size else (float("nan"), float("nan"))


def _median(x: Any) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.median(x)) if x.size else float("nan")


def _final_position_error(res: Any) -> float | None:
    pos, _ = pose_error_series(res)
    return float(pos[-1]) if pos is not None and len(pos) else None


def comparison_rows(runs: Mapping[str, Any], obstacles: Any = None) -> list[dict[str, Any]]:
    """One dict per run (thesis Table 2 and the numbers of section 4).

    Args:
        runs: {label: RunResult}, e.g. ``{"all": res_all, "joint limits + passive only": res_free}``.
        obstacles: optional walls: ``min_wall_dist_true_m`` is then the unpruned minimum over
            every step and the final configuration (:func:`min_distance`), independent of the
            controller's recorded distances.

    Returns:
        dicts with label, status, steps, build/solve mean, std and median (s per step; the
        median is what a step costs, the mean carries the first steps' cache loads), min wall
        distance recorded by the controller (m, None if nothing was within mu), rows
        min/mean/max, final position error (m).
    """
    if not isinstance(runs, Mapping):
        raise TypeError("runs must be a dict {label: RunResult}, e.g. {'all': res}, got "
                        f"{type(runs).__name__}")
    out = []
    for label, res in runs.items():
        if not hasattr(res, "build_time"):
            raise TypeError(f"runs[{label!r}] must be a RunResult, got {type(res).__name__}")
        bm, bs = _stat(res.build_time)
        sm, ss = _stat(res.solve_time)
        ext = np.asarray(res.min_dist_external, dtype=float)
        row = {
            "label": str(label), "status": res.status, "steps": int(res.steps),
            "build_mean_s": bm, "build_std_s": bs, "solve_mean_s": sm, "solve_std_s": ss,
            "build_median_s": _median(res.build_time), "solve_median_s": _median(res.solve_time),
            "min_wall_dist_m": float(ext.min()) if ext.size and np.isfinite(ext.min()) else None,
            "rows_min": int(res.n_rows.min()), "rows_mean": float(res.n_rows.mean()),
            "rows_max": int(res.n_rows.max()),
            "final_position_error_m": _final_position_error(res),
        }
        if obstacles is not None:
            Q = np.vstack([res.q, res.q_final[None, :]])
            row["min_wall_dist_true_m"] = float(np.min(min_distance(res.arm, obstacles, Q)))
        out.append(row)
    return out


def comparison_table(runs: Mapping[str, Any], obstacles: Any = None,
                     timing: str = "median") -> str:
    """The comparison as a Markdown table (prints readably as plain text too).

    Columns: constraints, status, steps, build and solve time per step, their ratio, min wall
    distance (m), rows min / mean / max. ``timing="median"`` (default): the medians per step
    in ms (what a step costs: the first steps load caches and weigh on a mean), the ratio of
    the medians; ``"mean"``: mean (std) in s as the thesis's Table 2 prints them, the ratio of
    the means.
    Other args as :func:`comparison_rows`.
    """
    if timing not in ("mean", "median"):
        raise ValueError(f"timing must be 'mean' or 'median', got {timing!r}")
    rows = comparison_rows(runs, obstacles)
    wall_key = "min_wall_dist_true_m" if obstacles is not None else "min_wall_dist_m"
    if timing == "median":
        head = ["constraints", "status", "steps", "build (ms/step, median)",
                "solve (ms/step, median)", "build/solve (medians)"]
    else:
        head = ["constraints", "status", "steps", "build (s/step)", "solve (s/step)",
                "build/solve"]
    head += ["min wall dist (m)", "rows min/mean/max"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(" --- " for _ in head) + "|"]
    for r in rows:
        wall = r.get(wall_key)
        if timing == "median":
            b, sv = r["build_median_s"], r["solve_median_s"]
            times = [f"{1e3 * b:.4f}", f"{1e3 * sv:.4f}"]
        else:
            b, sv = r["build_mean_s"], r["solve_mean_s"]
            times = [f"{b:.5f} ({r['build_std_s']:.5f})", f"{sv:.5f} ({r['solve_std_s']:.5f})"]
        cells = [r["label"], r["status"], str(r["steps"]), *times,
                 f"{b / sv:.2f}" if sv > 0 else "-",
                 "-" if wall is None else f"{wall:.4f}",
                 f"{r['rows_min']} / {r['rows_mean']:.1f} / {r['rows_max']}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def comparison_figures(runs: Mapping[str, Any], obstacles: Any = None) -> dict[str, Any]:
    """plotly figures that overlay the runs (thesis Figures 15-16 and 22-23, 19, 20 and 27).

    Args:
        runs: {label: RunResult}.
        obstacles: optional walls; then ``distances`` draws the unpruned minimum distance
            (:func:`min_distance`) of every step, else the controller's recorded one (which
            is inf, a gap, while nothing is within mu).

    Returns:
        {"distances": wall (and self) distance over time, m; "task_error": position error
        norm and largest axis angle over time; "rows": constraint rows per step; "timing":
        build and solve time per step, s (log scale)}, each a plotly Figure.
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    colors = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e")
    figs: dict[str, Any] = {}
    layout = dict(template="plotly_white", height=420, margin=dict(l=60, r=20, t=50, b=50))

    fig = go.Figure()
    d_safe = None
    for k, (label, res) in enumerate(runs.items()):
        c = colors[k % len(colors)]
        d = min_distance(res.arm, obstacles, res.q) if obstacles is not None else \
            np.asarray(res.min_dist_external, dtype=float)
        fig.add_trace(go.Scatter(x=res.t, y=np.where(np.isfinite(d), d, np.nan), mode="lines",
                                 name=f"{label}: walls", line=dict(color=c)))
        ds = np.asarray(res.min_dist_self, dtype=float)
        fig.add_trace(go.Scatter(x=res.t, y=np.where(np.isfinite(ds), ds, np.nan), mode="lines",
                                 name=f"{label}: self", line=dict(color=c, dash="dot")))
        d_safe = getattr(res, "d_safe", d_safe)
    if d_safe is not None:
        fig.add_hline(y=float(d_safe), line=dict(color="#555", dash="dash"),
                      annotation_text=f"d_safe = {float(d_safe):g} m", annotation_position="top left")
    fig.update_layout(title="Closest distance over time (0 = collision)", **layout)
    fig.update_xaxes(title_text="t (s)")
    fig.update_yaxes(title_text="distance (m)")
    figs["distances"] = fig

    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.1,
                        subplot_titles=("position error |p_e - p_tg| (m)",
                                        "largest axis misalignment (deg)"))
    for k, (label, res) in enumerate(runs.items()):
        c = colors[k % len(colors)]
        pos, ang = pose_error_series(res)
        if pos is None:
            continue
        fig.add_trace(go.Scatter(x=res.t, y=pos, mode="lines",
                                 name=label, line=dict(color=c), legendgroup=label), row=1, col=1)
        if ang is None:
            continue
        fig.add_trace(go.Scatter(x=res.t, y=ang, mode="lines", name=label, showlegend=False,
                                 line=dict(color=c), legendgroup=label), row=2, col=1)
    fig.update_layout(title="Task error over time", **{**layout, "height": 560})
    fig.update_xaxes(title_text="t (s)", row=2, col=1)
    figs["task_error"] = fig

    fig = go.Figure()
    for k, (label, res) in enumerate(runs.items()):
        fig.add_trace(go.Scatter(x=np.arange(1, res.steps + 1), y=res.n_rows, mode="lines",
                                 line=dict(color=colors[k % len(colors)], shape="hv"),
                                 name=f"{label} (min {res.n_rows.min()}, mean "
                                      f"{res.n_rows.mean():.0f}, max {res.n_rows.max()})"))
    fig.update_layout(title="Constraint rows per step", **layout)
    fig.update_xaxes(title_text="step")
    fig.update_yaxes(title_text="rows")
    figs["rows"] = fig

    fig = go.Figure()
    for k, (label, res) in enumerate(runs.items()):
        c = colors[k % len(colors)]
        fig.add_trace(go.Scatter(x=np.arange(1, res.steps + 1), y=res.build_time, mode="lines",
                                 line=dict(color=c), name=f"{label}: build"))
        fig.add_trace(go.Scatter(x=np.arange(1, res.steps + 1), y=res.solve_time, mode="lines",
                                 line=dict(color=c, dash="dot"), name=f"{label}: solve"))
    fig.update_layout(title="Time per step: building the QP vs solving it", **layout)
    fig.update_xaxes(title_text="step")
    fig.update_yaxes(title_text="time (s)", type="log")
    figs["timing"] = fig
    return figs
