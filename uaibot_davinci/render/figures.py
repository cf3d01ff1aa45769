"""plotly figures of a control run, as the thesis draws them, and one offline HTML for them.

:func:`result_figures` reads the fields of a control result that are present (a figure whose
fields are missing or None is skipped):

- ``t`` (T,) s; without it the x axis is the step number;
- ``r`` (T, 6) task error (3.1): position p_e - p_tg (m), then 1 - x_tg.x_e, 1 - y_tg.y_e,
  1 - z_tg.z_e;
- ``q``, ``qdot`` (T, n) joint positions and velocities (rad or m, per joint type of ``arm``);
- ``min_dist_external``, ``min_dist_self`` (and ``min_dist_chest``) (T,) m, with a ``d_safe``
  line when present (inf, nothing within range, leaves a gap);
- ``n_rows`` (T,) constraint rows per step (the thesis reports min 22, max 144, mean 121);
- ``build_time``, ``solve_time`` (T,) s per step (Table 2: building costs ~150x the solve).

:func:`save_figures` writes them to one HTML file with plotly.js embedded (opens offline).
"""

from __future__ import annotations

import html as _html
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

__all__ = ["result_figures", "save_figures"]

_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b",
           "#e377c2", "#7f7f7f", "#bcbd22")


def _field(res: Any, name: str, n_steps: int | None, ndim: int, width: int | None = None) -> np.ndarray | None:
    value = getattr(res, name, None)
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != ndim or (n_steps is not None and arr.shape[0] != n_steps) or \
            (width is not None and arr.shape[1] != width):
        want = "(T,)" if ndim == 1 else f"(T, {width if width is not None else 'n'})"
        raise ValueError(f"res.{name} must have shape {want} with T = {n_steps}, got {arr.shape}")
    return arr


def _layout(fig: Any, title: str, xtitle: str | None, ytitle: str | None = None) -> None:
    fig.update_layout(title=dict(text=title, x=0.01), template="plotly_white", height=420,
                      margin=dict(l=60, r=20, t=50, b=50),
                      legend=dict(orientation="v", yanchor="top", y=1.0, xanchor="left", x=1.02))
    fig.update_xaxes(showgrid=True)
    if xtitle is not None:
        fig.update_xaxes(title_text=xtitle)
    if ytitle is not None:
        fig.update_yaxes(title_text=ytitle)


def _joint_label(res: Any, i: int, velocity: bool) -> str:
    arm = getattr(res, "arm", None)
    unit = "rad"
    role = ""
    if arm is not None and hasattr(arm, "joint_types") and i < len(arm.joint_types):
        unit = "m" if int(arm.joint_types[i]) == 1 else "rad"
        roles = getattr(arm, "joint_roles", None)
        role = f", {roles[i]}" if roles is not None and i < len(roles) else ""
    unit = unit + "/s" if velocity else unit
    return f"q{i + 1}{'dot' if velocity else ''} ({unit}{role})"


def result_figures(res: Any) -> dict[str, Any]:
    """plotly figures of a control result (see the module docstring for the fields used).

    Returns:
        An ordered dict name -> ``plotly.graph_objects.Figure`` with the keys that apply of
        ``task_error``, ``distances``, ``joint_positions``, ``joint_velocities``, ``rows``,
        ``timing`` (empty for a run of 0 steps).
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    t = _field(res, "t", None, 1)
    sizes = [np.shape(getattr(res, f))[0] for f in ("r", "q", "qdot", "min_dist_external",
                                                     "min_dist_self", "n_rows", "build_time",
                                                     "solve_time")
             if getattr(res, f, None) is not None and np.ndim(getattr(res, f)) >= 1]
    n_steps = t.shape[0] if t is not None else (sizes[0] if sizes else None)
    if t is None and n_steps is not None:
        x, xtitle = np.arange(1, n_steps + 1, dtype=np.float64), "step"
    else:
        x, xtitle = t, "t (s)"
    steps = None if n_steps is None else np.arange(1, n_steps + 1)
    figs: dict[str, Any] = {}
    if n_steps == 0:  # a run of 0 steps has nothing to plot
        return figs

    r = _field(res, "r", n_steps, 2)
    if r is not None and r.shape[1] != 6:  # another task: its components on one plot
        fig = go.Figure()
        for i in range(r.shape[1]):
            fig.add_trace(go.Scatter(x=x, y=r[:, i], name=f"r{i + 1}", mode="lines",
                                     line=dict(color=_COLORS[i % len(_COLORS)])))
        _layout(fig, "Task error", xtitle, "r")
        figs["task_error"] = fig
    elif r is not None:
        fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08,
                            subplot_titles=("position error p_e - p_tg (m)",
                                            "orientation error 1 - cos (axis angles)"))
        for i, name in enumerate(("x", "y", "z")):
            fig.add_trace(go.Scatter(x=x, y=r[:, i], name=f"r{i + 1} ({name}, m)", mode="lines",
                                     line=dict(color=_COLORS[i])), row=1, col=1)
        for i, name in enumerate(("1 - x_tg.x_e", "1 - y_tg.y_e", "1 - z_tg.z_e")):
            fig.add_trace(go.Scatter(x=x, y=r[:, 3 + i], name=f"r{4 + i} ({name})", mode="lines",
                                     line=dict(color=_COLORS[i], dash="dash")), row=2, col=1)
        _layout(fig, "Task error", None)
        fig.update_layout(height=560)
        fig.update_xaxes(title_text=xtitle, row=2, col=1)
        fig.update_yaxes(title_text="m", row=1, col=1)
        fig.update_yaxes(title_text="-", row=2, col=1)
        figs["task_error"] = fig

    dists = [(name, label, color, _field(res, name, n_steps, 1)) for name, label, color in (
        ("min_dist_external", "closest external distance", _COLORS[0]),
        ("min_dist_chest", "closest chest distance", _COLORS[2]),
        ("min_dist_self", "closest self distance", _COLORS[3]))]
    if any(d is not None for *_, d in dists):
        fig = go.Figure()
        for _, label, color, d in dists:
            if d is not None:  # inf (nothing within range) leaves a gap
                fig.add_trace(go.Scatter(x=x, y=np.where(np.isfinite(d), d, np.nan), name=label,
                                         mode="lines", line=dict(color=color)))
        d_safe = getattr(res, "d_safe", None)
        if d_safe is not None:
            fig.add_hline(y=float(d_safe), line=dict(color="#d62728", dash="dash"),
                          annotation_text=f"d_safe = {float(d_safe):g} m", annotation_position="top left")
        fig.add_hline(y=0.0, line=dict(color="#555", width=1))
        _layout(fig, "Closest distances", xtitle, "distance (m)")
        figs["distances"] = fig

    for key, field, title, vel in (("joint_positions", "q", "Joint positions", False),
                                   ("joint_velocities", "qdot", "Joint velocities", True)):
        arr = _field(res, field, n_steps, 2)
        if arr is None:
            continue
        fig = go.Figure()
        for i in range(arr.shape[1]):
            fig.add_trace(go.Scatter(x=x, y=arr[:, i], name=_joint_label(res, i, vel), mode="lines",
                                     line=dict(color=_COLORS[i % len(_COLORS)])))
        _layout(fig, title, xtitle, "rad/s or m/s" if vel else "rad or m")
        figs[key] = fig

    rows = _field(res, "n_rows", n_steps, 1)
    if rows is not None:
        fig = go.Figure(go.Scatter(x=steps, y=rows, mode="lines", line=dict(color=_COLORS[0], shape="hv"),
                                   name="constraint rows"))
        _layout(fig, f"Constraint rows per step (min {rows.min():.0f}, max {rows.max():.0f}, "
                     f"mean {rows.mean():.0f})", "step", "rows")
        figs["rows"] = fig

    build = _field(res, "build_time", n_steps, 1)
    solve = _field(res, "solve_time", n_steps, 1)
    if build is not None or solve is not None:
        fig = go.Figure()
        for arr, name, color in ((build, "build", _COLORS[4]), (solve, "solve", _COLORS[0])):
            if arr is not None:
                fig.add_trace(go.Scatter(x=steps, y=arr, mode="lines", line=dict(color=color),
                                         name=f"{name}: mean {arr.mean():.5f} s (std {arr.std():.5f})"))
        _layout(fig, "Time per step: building the QP vs solving it", "step", "time (s)")
        if all(a is None or np.all(a > 0) for a in (build, solve)):
            fig.update_yaxes(type="log")
        figs["timing"] = fig
    return figs


_HOOK = """<script>
(function () {
  var root = document.documentElement, errors = [];
  root.setAttribute("data-ud-errors", "[]");
  function note(m) { errors.push(String(m)); root.setAttribute("data-ud-errors", JSON.stringify(errors)); }
  window.addEventListener("error", function (e) { note(e.message || "error"); });
  window.addEventListener("unhandledrejection", function (e) { note("unhandled rejection: " + e.reason); });
  var orig = console.error;
  console.error = function () { note(Array.prototype.map.call(arguments, String).join(" ")); return orig.apply(console, arguments); };
  window.addEventListener("load", function () {
    var res = (performance.getEntriesByType && performance.getEntriesByType("resource")) || [];
    root.setAttribute("data-ud-resources", String(res.length));
    root.setAttribute("data-ud-figures", String(document.querySelectorAll(".js-plotly-plot").length));
    root.setAttribute("data-ud-status", "ready");
  });
})();
</script>"""


def save_figures(figs: Mapping[str, Any] | Iterable[Any], path: str | Path,
                 title: str = "uaibot_davinci results") -> Path:
    """Write figures (a dict name -> Figure, a list, or one Figure) to one HTML file with
    plotly.js inlined.

    The file opens with no network; missing parent folders are created. Returns the path.
    A control result is not figures: pass ``res.figures()`` (``TypeError`` says so).
    """
    import plotly.io as pio
    from plotly.offline import get_plotlyjs

    if hasattr(figs, "to_plotly_json"):
        figs = [figs]
    if not isinstance(figs, Mapping) and hasattr(figs, "figures") and hasattr(figs, "t"):
        raise TypeError(f"save_figures takes figures, got a {type(figs).__name__}: pass "
                        "res.figures() (or result_figures(res))")
    if isinstance(figs, (str, bytes)) or not isinstance(figs, (Mapping, Iterable)):
        raise TypeError("figs must be a dict name -> plotly Figure, a list of Figures or one "
                        f"Figure, got {type(figs).__name__}")
    items = list(figs.items()) if isinstance(figs, Mapping) else \
        [(f"figure{i}", f) for i, f in enumerate(figs)]
    body = []
    for name, fig in items:
        if not hasattr(fig, "to_plotly_json"):
            raise TypeError(f"figure {name!r} must be a plotly Figure, got {type(fig).__name__}")
        div = pio.to_html(fig, full_html=False, include_plotlyjs=False, include_mathjax=False,
                          div_id=f"ud-fig-{name}", config={"displaylogo": False, "responsive": True})
        body.append(f'<section class="ud-fig" data-name="{_html.escape(name)}">{div}</section>')
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_html.escape(title)}</title>{_HOOK}"
            "<style>body{margin:16px;font:14px system-ui,sans-serif;background:#fff}"
            ".ud-fig{max-width:1100px;margin:0 auto 18px}h1{font-size:18px;max-width:1100px;"
            "margin:0 auto 12px}</style>"
            f"<script>{get_plotlyjs()}</script></head><body><h1>{_html.escape(title)}</h1>"
            + "\n".join(body) + "</body></html>")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path
