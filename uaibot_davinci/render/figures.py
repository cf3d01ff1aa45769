"""plotly figures of a control run, as the thesis draws them, and offline HTML for them.

:func:`result_figures` reads the fields of a control result that are present (a figure whose
fields are missing or None is skipped):

- ``t`` (T,) s; without it the x axis is the step number;
- ``r`` (T, 6) task error (3.1): position p_e - p_tg (m), then 1 - x_tg.x_e, 1 - y_tg.y_e,
  1 - z_tg.z_e; with several tasks, ``task_errors`` (``"<task>:<error>"`` -> (T,)) instead,
  lengths and angles on their own axes;
- ``q``, ``qdot`` (T, n) joint positions and velocities: revolute joints in rad (or degrees
  with ``degrees=True``), prismatic ones in m, each kind on its own axis (its joint type from
  ``arm.joint_types``);
- ``min_dist_external``, ``min_dist_self`` (and ``min_dist_chest``, and any other family of
  ``min_dist_by_family``) (T,) m, *signed*: a penetration is drawn below 0, with a 0 line and
  a ``d_safe`` line when present (inf, nothing within range, leaves a gap);
- ``n_rows`` (T,) constraint rows per step (the thesis reports min 22, max 144, mean 121);
- ``build_time``, ``solve_time`` (T,) s per step (Table 2: building costs ~150x the solve).

:func:`save_figures` writes them to one HTML file with plotly.js embedded once (opens offline).

:func:`notebook_figures` makes a notebook's plotly figures survive sharing: every figure's
output then carries, besides plotly's own mimetype (what JupyterLab draws), an HTML version
that ``jupyter nbconvert --to html`` keeps and that runs with no network, no require.js and no
MathJax; plotly.js is embedded once per notebook, in the first figure's output.
"""

from __future__ import annotations

import html as _html
import sys
import uuid
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from ..validation import as_flag

__all__ = ["Figures", "result_figures", "save_figures", "notebook_figures", "NOTEBOOK_RENDERER"]

_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b",
           "#e377c2", "#7f7f7f", "#bcbd22")


class Figures(dict):
    """The figures of a run: an ordered dict name -> plotly Figure (``figs["distances"]``),
    with a one-line repr (a dict's would print every figure's JSON) and, as the last line of
    a notebook cell, every figure shown in turn."""

    def __repr__(self) -> str:
        return f"Figures({len(self)} plotly figures: {', '.join(self)})"

    def __missing__(self, key: Any) -> Any:
        raise KeyError(f"no figure {key!r}; this run's figures are {', '.join(self) or '(none)'}")

    def _ipython_display_(self) -> None:
        from IPython.display import display

        if not self:
            print(repr(self))
        for fig in self.values():
            display(fig)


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


def _joint_kinds(res: Any, n: int, degrees: bool) -> tuple[np.ndarray, tuple[str, ...] | None]:
    """(n,) True for a prismatic joint, and the joint roles (None when unknown), from
    ``res.arm``; without an arm every joint counts as revolute (rad), unless ``degrees``
    asks for a conversion that cannot be done safely without knowing the types."""
    arm = getattr(res, "arm", None)
    types = getattr(arm, "joint_types", None)
    if types is None or len(types) != n:
        if degrees:
            raise ValueError("degrees=True needs res.arm.joint_types (one per joint of res.q) "
                             "to tell the revolute joints (converted) from the prismatic ones (m)")
        return np.zeros(n, dtype=bool), None
    roles = getattr(arm, "joint_roles", None)
    roles = tuple(str(r) for r in roles) if roles is not None and len(roles) == n else None
    return np.asarray(types, dtype=int) == 1, roles


def _joint_figure(go: Any, make_subplots: Any, x: np.ndarray, xtitle: str, arr: np.ndarray,
                  prismatic: np.ndarray, roles: tuple[str, ...] | None, title: str,
                  velocity: bool, degrees: bool) -> Any:
    """One joint figure: the revolute joints (rad or deg) and the prismatic ones (m) each on
    their own y axis, so that every axis has one unit."""
    ang = "deg" if degrees else "rad"
    per_s = "/s" if velocity else ""
    kinds = [k for k, sel in ((False, ~prismatic), (True, prismatic)) if sel.any()]
    fig = make_subplots(rows=len(kinds), cols=1, shared_xaxes=True, vertical_spacing=0.1,
                        subplot_titles=[("prismatic joints (m" + per_s + ")") if k else
                                        ("revolute joints (" + ang + per_s + ")") for k in kinds]
                        ) if len(kinds) > 1 else go.Figure()
    for i in range(arr.shape[1]):
        unit = ("m" if prismatic[i] else ang) + per_s
        y = np.rad2deg(arr[:, i]) if degrees and not prismatic[i] else arr[:, i]
        role = f", {roles[i]}" if roles is not None else ""
        trace = go.Scatter(x=x, y=y, name=f"q{i + 1}{'dot' if velocity else ''} ({unit}{role})",
                           mode="lines", line=dict(color=_COLORS[i % len(_COLORS)]))
        if len(kinds) > 1:
            fig.add_trace(trace, row=kinds.index(bool(prismatic[i])) + 1, col=1)
        else:
            fig.add_trace(trace)
    quantity = "speed" if velocity else "position"
    _layout(fig, title, None)
    for row, k in enumerate(kinds, start=1):
        ytitle = f"{quantity} (m{per_s})" if k else f"angle{' rate' if velocity else ''} ({ang}{per_s})"
        if len(kinds) > 1:
            fig.update_yaxes(title_text=ytitle, row=row, col=1)
        else:
            fig.update_yaxes(title_text=ytitle)
    if len(kinds) > 1:
        fig.update_layout(height=620)
        fig.update_xaxes(title_text=xtitle, row=len(kinds), col=1)
    else:
        fig.update_xaxes(title_text=xtitle)
    return fig


def _log_ticks(arrays: list[np.ndarray]) -> tuple[list[float], list[str], list[float]]:
    """Labelled ticks of a log axis covering the (positive) data: 1-2-5 per decade when the
    data spans at most two decades, else one per decade; and the axis range (log10) from
    the tick below the data to the tick above, so that labels are few and never crowded."""
    lo = min(float(a.min()) for a in arrays)
    hi = max(float(a.max()) for a in arrays)
    k0, k1 = int(np.floor(np.log10(lo))), int(np.ceil(np.log10(hi)))
    steps = (1.0, 2.0, 5.0) if k1 - k0 <= 2 else (1.0,)
    ticks = [m * 10.0 ** k for k in range(k0, k1 + 1) for m in steps]
    below = [v for v in ticks if v <= lo * (1 + 1e-12)]
    above = [v for v in ticks if v >= hi * (1 - 1e-12)]
    first, last = (below[-1] if below else ticks[0]), (above[0] if above else ticks[-1])
    vals = [v for v in ticks if first <= v <= last]
    return vals, [f"{v:g}" for v in vals], [float(np.log10(first)), float(np.log10(last))]


def _task_error_figure(go: Any, make_subplots: Any, res: Any, x: np.ndarray, xtitle: str,
                       n_steps: int, prefix: str) -> Any:
    """The task error: each task's own errors (several tasks), r's components (another task
    than the thesis's pose task) or the pose task's position and orientation rows; None when
    the run records none."""
    r = _field(res, "r", n_steps, 2)
    errs = getattr(res, "task_errors", None) or {}
    if len({k.split(":")[0] for k in errs}) > 1:
        # several tasks: r is their values stacked; plot each task's own errors instead,
        # lengths (m) and angles (deg) on their own axes
        groups = [("m", [k for k in errs if k.endswith("_m")]),
                  ("deg", [k for k in errs if k.endswith("_deg")])]
        groups.append(("-", [k for k in errs if not k.endswith(("_m", "_deg"))]))
        groups = [(u, ks) for u, ks in groups if ks]
        fig = make_subplots(rows=len(groups), cols=1, shared_xaxes=True, vertical_spacing=0.08)
        for row, (unit, keys) in enumerate(groups, start=1):
            for i, k in enumerate(keys):
                y = np.asarray(errs[k], dtype=float)
                if y.shape != (n_steps,):
                    raise ValueError(f"res.task_errors[{k!r}] must have shape ({n_steps},), "
                                     f"got {y.shape}")
                fig.add_trace(go.Scatter(x=x, y=y, name=f"{k} ({unit})", mode="lines",
                                         line=dict(color=_COLORS[i % len(_COLORS)])),
                              row=row, col=1)
            fig.update_yaxes(title_text=unit, row=row, col=1)
        _layout(fig, prefix + "Task errors", None)
        fig.update_xaxes(title_text=xtitle, row=len(groups), col=1)
        return fig
    elif r is not None and r.shape[1] != 6:  # another task: its components on one plot
        fig = go.Figure()
        for i in range(r.shape[1]):
            fig.add_trace(go.Scatter(x=x, y=r[:, i], name=f"r{i + 1}", mode="lines",
                                     line=dict(color=_COLORS[i % len(_COLORS)])))
        _layout(fig, prefix + "Task error", xtitle, "r")
        return fig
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
        _layout(fig, prefix + "Task error", None)
        fig.update_layout(height=560)
        fig.update_xaxes(title_text=xtitle, row=2, col=1)
        fig.update_yaxes(title_text="m", row=1, col=1)
        fig.update_yaxes(title_text="-", row=2, col=1)
        return fig

    return None


def _distances_figure(go: Any, res: Any, x: np.ndarray, xtitle: str, n_steps: int,
                      prefix: str) -> Any:
    """The closest signed distance of each family over the run, with d_safe and the
    penetrations shaded; None when the run records none."""
    fams = [("min_dist_external", "closest external distance"),
            ("min_dist_chest", "closest chest distance"),
            ("min_dist_self", "closest self distance")]
    known = {"external", "chest", "self"}
    by_family = getattr(res, "min_dist_by_family", None) or {}
    dists = [(label_, _field(res, name, n_steps, 1)) for name, label_ in fams]
    for name in by_family:                          # arm-to-arm and user families
        if name not in known:
            arr = np.asarray(by_family[name], dtype=np.float64)
            if arr.shape != (n_steps,):
                raise ValueError(f"res.min_dist_by_family[{name!r}] must have shape (T,) with "
                                 f"T = {n_steps}, got {arr.shape}")
            dists.append((f"closest {name} distance", arr))
    if any(d is not None for _, d in dists):
        fig = go.Figure()
        lows = [0.0]
        for k, (name, d) in enumerate(dists):
            if d is None:
                continue
            y = np.where(np.isfinite(d), d, np.nan)  # inf (nothing within range) leaves a gap
            if np.isfinite(y).any():
                lows.append(float(np.nanmin(y)))
            fig.add_trace(go.Scatter(x=x, y=y, name=name, mode="lines",
                                     line=dict(color=_COLORS[(0, 2, 3, 4, 5, 6, 7)[k % 7]])))
        if min(lows) < 0:  # shade the penetrations: signed distances, never clipped to 0
            fig.add_hrect(y0=min(lows) * 1.05, y1=0.0, fillcolor="#d62728", opacity=0.08,
                          line_width=0, annotation_text="penetration (< 0)",
                          annotation_position="bottom left")
        d_safe = getattr(res, "d_safe", None)
        if d_safe is not None:
            fig.add_hline(y=float(d_safe), line=dict(color="#d62728", dash="dash"),
                          annotation_text=f"d_safe = {float(d_safe):g} m", annotation_position="top left")
        fig.add_hline(y=0.0, line=dict(color="#555", width=1), annotation_text="0 (contact)",
                      annotation_position="bottom right")
        _layout(fig, prefix + "Closest distances (signed: below 0 is a penetration)", xtitle,
                "distance (m)")
        return fig

    return None


def _rows_figure(go: Any, res: Any, steps: np.ndarray, n_steps: int, prefix: str) -> Any:
    """The number of constraint rows per step; None when the run records none."""
    rows = _field(res, "n_rows", n_steps, 1)
    if rows is not None:
        fig = go.Figure(go.Scatter(x=steps, y=rows, mode="lines", line=dict(color=_COLORS[0], shape="hv"),
                                   name="constraint rows"))
        _layout(fig, f"{prefix}Constraint rows per step (min {rows.min():.0f}, max {rows.max():.0f}, "
                     f"mean {rows.mean():.0f})", "step", "rows")
        return fig

    return None


def _timing_figure(go: Any, res: Any, steps: np.ndarray, n_steps: int, prefix: str) -> Any:
    """Time per step building the QP and solving it (ms, log scale, medians dotted); None
    when the run records neither."""
    build = _field(res, "build_time", n_steps, 1)
    solve = _field(res, "solve_time", n_steps, 1)
    if build is not None or solve is not None:
        fig = go.Figure()
        present = [a for a in (build, solve) if a is not None]
        for arr, name, color in ((build, "build", _COLORS[4]), (solve, "solve", _COLORS[0])):
            if arr is not None:  # drawn in ms; the dotted line is the median (the first
                # steps, compiling or warming caches, can weigh on the mean)
                med = float(np.median(arr))
                fig.add_trace(go.Scatter(x=steps, y=1e3 * arr, mode="lines",
                                         line=dict(color=color, width=1),
                                         name=f"{name}: median {1e3 * med:.3g} ms, mean "
                                              f"{1e3 * arr.mean():.3g} ms (std "
                                              f"{1e3 * arr.std():.3g} ms)"))
                fig.add_hline(y=1e3 * med, line=dict(color=color, dash="dot", width=1))
        ratio = ""
        if build is not None and solve is not None and np.median(solve) > 0:
            ratio = f" (medians: building costs {np.median(build) / np.median(solve):.2g}x the solve)"
        _layout(fig, prefix + "Time per step: building the QP vs solving it" + ratio, "step",
                "time per step (ms, log scale)")
        if all(np.all(a > 0) for a in present):
            vals, text, yrange = _log_ticks([1e3 * a for a in present])
            # few labelled ticks (1-2-5 or decades), a grid line at each and no others
            fig.update_yaxes(type="log", tickvals=vals, ticktext=text, range=yrange)
        return fig
    return None


def result_figures(res: Any, degrees: bool = False, label: str | None = None) -> "Figures":
    """plotly figures of a control result (see the module docstring for the fields used).

    Args:
        res: a control result (``RunResult``, one of ``MultiRunResult.runs``, or any object
            with those fields).
        degrees: draw the revolute joints in degrees (deg, deg/s) instead of rad; prismatic
            joints stay in m. The data is converted with ``np.rad2deg``; needs
            ``res.arm.joint_types``.
        label: prefix of every figure title (e.g. the run's name), so that figures of two
            runs are told apart when shared.

    Returns:
        :class:`Figures`, an ordered dict name -> ``plotly.graph_objects.Figure`` with the
        keys that apply of ``task_error``, ``distances``, ``joint_positions``,
        ``joint_velocities``, ``rows``, ``timing`` (empty for a run of 0 steps).
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    degrees = as_flag(degrees, "degrees")
    if label is not None and not isinstance(label, str):
        raise TypeError(f"label must be a str or None, got {type(label).__name__}")
    prefix = f"{label}: " if label else ""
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
    figs = Figures()
    if n_steps == 0:  # a run of 0 steps has nothing to plot
        return figs

    for key, fig in (("task_error", _task_error_figure(go, make_subplots, res, x, xtitle,
                                                        n_steps, prefix)),
                     ("distances", _distances_figure(go, res, x, xtitle, n_steps, prefix))):
        if fig is not None:
            figs[key] = fig
    prismatic = roles = None
    for key, field, title, vel in (("joint_positions", "q", "Joint positions", False),
                                   ("joint_velocities", "qdot", "Joint velocities", True)):
        arr = _field(res, field, n_steps, 2)
        if arr is None:
            continue
        if prismatic is None or len(prismatic) != arr.shape[1]:
            prismatic, roles = _joint_kinds(res, arr.shape[1], degrees)
        figs[key] = _joint_figure(go, make_subplots, x, xtitle, arr, prismatic, roles,
                                  prefix + title, vel, degrees)
        if roles is None and getattr(getattr(res, "arm", None), "joint_types", None) is None:
            # no arm: the types are unknown, so the unit is an assumption and says so
            figs[key].update_yaxes(title_text=figs[key].layout.yaxis.title.text
                                   + " - no res.arm: all joints taken as revolute")

    for key, fig in (("rows", _rows_figure(go, res, steps, n_steps, prefix)),
                     ("timing", _timing_figure(go, res, steps, n_steps, prefix))):
        if fig is not None:
            figs[key] = fig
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
                 title: str = "uaibot_davinci results", description: str | None = None) -> Path:
    """Write figures (a dict name -> Figure, a list, or one Figure) to one HTML file with
    plotly.js inlined once for all of them.

    ``title`` names the page (its ``<title>`` and heading: give each run its own, e.g. the
    run's name, so that two runs' pages are told apart); ``description``, when given, is a
    line under the heading (e.g. the run's status). The file opens with no network; missing
    parent folders are created. Returns the path. A control result is not figures: pass
    ``res.figures()`` (``TypeError`` says so); ``path`` must end in ``.html`` or ``.htm``
    (``ValueError`` naming the suffix otherwise: this writes no picture).
    """
    import plotly.io as pio
    from plotly.offline import get_plotlyjs

    if not isinstance(path, (str, Path)):
        raise TypeError(f"path must be a str or Path, got {type(path).__name__}")
    suffix = Path(path).suffix.lower()
    if suffix not in (".html", ".htm"):
        raise ValueError(f"save_figures writes one HTML page: path must end in .html (or .htm), "
                         f"got the suffix {Path(path).suffix or '(none)'!r} in {str(path)!r}; "
                         "for a picture, write one figure with fig.write_image (needs kaleido)")
    if not isinstance(title, str) or not title.strip():
        raise ValueError(f"title must be a non-empty str, got {title!r}")
    if description is not None and not isinstance(description, str):
        raise TypeError(f"description must be a str or None, got {type(description).__name__}")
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
    sub = "" if description is None else f'<p class="ud-desc">{_html.escape(description)}</p>'
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_html.escape(title)}</title>{_HOOK}"
            "<style>body{margin:16px;font:14px system-ui,sans-serif;background:#fff}"
            ".ud-fig{max-width:1100px;margin:0 auto 18px}h1,.ud-desc{max-width:1100px;"
            "margin:0 auto 12px}h1{font-size:18px}.ud-desc{color:#444}</style>"
            f"<script>{get_plotlyjs()}</script></head><body><h1>{_html.escape(title)}</h1>{sub}"
            + "\n".join(body) + "</body></html>")
    path = Path(path).expanduser()          # "~/plots.html" as a shell would read it
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path


# ------------------------------------------------------------------ notebook figures
#: The name of the plotly renderer :func:`notebook_figures` registers and makes the default.
NOTEBOOK_RENDERER = "uaibot_davinci"

# before plotly.js: plotly leaves the page's MathJax (if any) alone, and an AMD loader (the
# require.js of nbconvert's template, when it loads) is hidden so that plotly.js sets
# window.Plotly instead of registering an anonymous module (older plotly.js bundles do)
_PLOTLY_CONFIG = ("<script>window.PlotlyConfig = {MathJaxConfig: 'local'};"
                  " window.udSavedDefine = window.define; window.define = undefined;</script>")
# after plotly.js: the loader back, and the figures whose output came first drawn
_FLUSH = ("<script>(function () { window.define = window.udSavedDefine;"
          " var q = window.udPlotlyQueue || []; window.udPlotlyQueue = [];"
          " q.forEach(function (f) { f(); }); })();</script>")
# shown until the figure is drawn: where scripts do not run (a sanitizing viewer), or when the
# output holding plotly.js was cleared
_NOTE = ("Interactive plotly figure: it draws where the page's scripts run (JupyterLab, "
         "nbconvert HTML, a browser), with plotly.js from the notebook's first figure output "
         "(cleared? run the notebook from the top).")


def _figure_html(fig_json: str, div_id: str, height: int, plotlyjs: str | None) -> str:
    """The text/html version of one figure: a div, plotly.js (when given) and a script that
    draws the figure as soon as ``window.Plotly`` exists, with no require.js and no MathJax."""
    safe = fig_json.replace("</", "<\\/")           # no "</script>" inside the JSON
    lib = "" if plotlyjs is None else f"{_PLOTLY_CONFIG}<script>{plotlyjs}</script>{_FLUSH}"
    return (f'<div class="ud-nb-figure"><div id="{div_id}-note" style="font:13px sans-serif;'
            f'color:#777">{_html.escape(_NOTE)}</div>'
            f'<div id="{div_id}" class="plotly-graph-div" style="height:{height}px;width:100%">'
            f"</div></div>{lib}<script>(function () {{\n"
            f"var fig = {safe};\n"
            f"function draw() {{ var gd = document.getElementById('{div_id}');\n"
            "  if (!gd || !window.Plotly || gd.getAttribute('data-ud-drawn')) return;\n"
            "  gd.setAttribute('data-ud-drawn', '1');\n"
            f"  var note = document.getElementById('{div_id}-note'); if (note) note.remove();\n"
            "  window.Plotly.newPlot(gd, fig.data, fig.layout || {}, fig.config || {}); }\n"
            "if (window.Plotly) draw(); else {\n"
            "  (window.udPlotlyQueue = window.udPlotlyQueue || []).push(draw);\n"
            "  window.addEventListener('load', draw); }\n"
            "})();</script>")


def _cell_key() -> tuple[Any, Any, tuple]:
    """(cell id, execution count, ids of the cells deleted since the last request) of the
    running notebook cell; None / () where the front end does not say (JupyterLab and
    Notebook 7 send cell ids, nbclient does not)."""
    try:
        from IPython import get_ipython
    except ImportError:  # pragma: no cover - plotly's renderers need IPython anyway
        return None, None, ()
    ip = get_ipython()
    if ip is None:
        return None, None, ()
    meta: dict = {}
    try:
        parent = ip.kernel.get_parent("shell") if hasattr(ip, "kernel") else {}
        meta = (parent or {}).get("metadata") or {}
    except Exception:  # noqa: BLE001 - older kernels: no cell ids, once per kernel then
        meta = {}
    return meta.get("cellId"), getattr(ip, "execution_count", None), \
        tuple(meta.get("deletedCells") or ())


def _make_renderer() -> Any:
    """The renderer class, made when plotly is imported (plotly is imported lazily)."""
    from plotly.io import to_json
    from plotly.io._base_renderers import MimetypeRenderer, PlotlyRenderer

    class ShareableRenderer(MimetypeRenderer):
        """plotly's own mimetype (drawn by JupyterLab, VS Code, nteract) plus a text/html
        version (kept by nbconvert) that embeds plotly.js in the first output only."""

        def __init__(self) -> None:
            self.config = {"displaylogo": False, "responsive": True}
            # (cell, count) of the output holding plotly.js; in a dict because plotly renders
            # with a shallow copy of the renderer, which shares it
            self.state: dict[str, Any] = {"carrier": None}

        def reset(self) -> None:
            """The next figure embeds plotly.js again."""
            self.state["carrier"] = None

        def _needs_plotlyjs(self) -> bool:
            cell, count, deleted = _cell_key()
            carrier = self.state["carrier"]
            # first figure; or the cell that held plotly.js ran again (its output, plotly.js
            # with it, is replaced) or was deleted
            if carrier is None or (carrier[0] is not None and carrier[0] in deleted) or (
                    cell is not None and cell == carrier[0] and count != carrier[1]):
                self.state["carrier"] = (cell, count)
                return True
            return False

        def to_mimebundle(self, fig_dict: dict) -> dict:
            from plotly.offline import get_plotlyjs

            bundle = PlotlyRenderer(config=self.config).to_mimebundle(dict(fig_dict))
            spec = dict(bundle["application/vnd.plotly.v1+json"])
            height = (spec.get("layout") or {}).get("height") or 450
            div_id = f"ud-nb-{uuid.uuid4().hex[:12]}"
            fig_json = to_json({"data": spec.get("data", []), "layout": spec.get("layout", {}),
                                "config": spec.get("config", self.config)}, validate=False)
            lib = get_plotlyjs() if self._needs_plotlyjs() else None
            bundle["text/html"] = _figure_html(fig_json, div_id, int(height), lib)
            return bundle

    return ShareableRenderer()


def notebook_figures(enable: bool = True) -> str:
    """Make the plotly figures of this notebook survive sharing (nbconvert HTML, offline).

    Registers the plotly renderer :data:`NOTEBOOK_RENDERER` and makes it the default: every
    figure displayed afterwards (a cell's last line, ``display(fig)``, ``fig.show()``) gets
    an output with plotly's own mimetype (what JupyterLab draws) *and* a ``text/html``
    version that ``jupyter nbconvert --to html`` keeps. That version needs no network, no
    require.js and no MathJax: plotly.js (about 5 MB) is embedded once, in the first
    figure's output, and the later figures wait for it. Call it at the top of the notebook;
    calling it again (or re-running the cell that holds plotly.js) embeds plotly.js in the
    next figure again. On Colab, whose outputs are separate frames, nothing is changed.

    Args:
        enable: False restores plotly's own default (``plotly_mimetype`` in Jupyter).

    Returns:
        The name of the default renderer now in force.
    """
    enable = as_flag(enable, "enable")
    import plotly.io as pio

    if "google.colab" in sys.modules:  # every output is its own frame: keep plotly's colab
        return str(pio.renderers.default)
    if not enable:
        if pio.renderers.default == NOTEBOOK_RENDERER:
            pio.renderers.default = "plotly_mimetype"
        return str(pio.renderers.default)
    if NOTEBOOK_RENDERER not in pio.renderers:
        pio.renderers[NOTEBOOK_RENDERER] = _make_renderer()
    pio.renderers[NOTEBOOK_RENDERER].reset()
    pio.renderers.default = NOTEBOOK_RENDERER
    return NOTEBOOK_RENDERER
