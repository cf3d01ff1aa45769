"""A configuration-space map (:class:`CSpaceMap`) and its plotly figures: one map as a heat
map, several sharing one colour scale (:func:`maps_figure`, the thesis's Figure 28), with a
run's trajectory and planned joint paths (an escape's, ``paths=``) drawn across them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..render.style import ESCAPE_COLOR
from ..validation import as_gain
from .grid import grid_configurations

__all__ = ["CSpaceMap", "maps_figure", "color_top", "axis_range", "map_traces", "as_paths",
           "path_samples"]

COLLISION_COLOR = "#d62728"
PATH_COLOR = "#ff7f0e"
DSAFE_COLOR = "#00d5ff"
#: planned joint paths (an escape's): the viewer's colour for them
PLANNED_COLOR = ESCAPE_COLOR
#: samples per segment of a planned path drawn on a map (its wrap breaks fall right)
PATH_SAMPLES = 24


@dataclass(frozen=True)
class CSpaceMap:
    """Minimum arm-obstacle distance over a grid of two joints, the others fixed at ``q``.

    Attributes:
        joints: (i, j), 0-based joint indices: rows of ``dist`` follow joint i, columns joint j.
        values_i: (n_i,) values of joint i, rad (revolute) or m (prismatic).
        values_j: (n_j,) values of joint j.
        dist: (n_i, n_j) minimum distance, m, over every pair (arm primitive, obstacle);
            0 where they overlap (a collision); inf where no pair's AABBs come within
            ``max_dist``.
        q: (n,) the configuration of the other joints (and the marked point of the figure).
        revolute: (2,) whether joints i and j are revolute.
        max_dist: the pruning distance used, m (inf: every pair counts).
        arm_name: the arm's name.
        follow_couplings: coupled joints followed their leader (see
            :func:`cspace_distance_map`).
        exact_pairs: number of exact pair distances computed; candidate_pairs: pairs a
            brute-force map would compute (configurations x primitive-obstacle pairs).
        couplings: the arm's couplings that were followed (empty unless follow_couplings).
    """

    joints: tuple[int, int]
    values_i: np.ndarray
    values_j: np.ndarray
    dist: np.ndarray
    q: np.ndarray
    revolute: tuple[bool, bool]
    max_dist: float
    arm_name: str = ""
    follow_couplings: bool = False
    exact_pairs: int = 0
    candidate_pairs: int = 0
    couplings: tuple = field(default=(), repr=False)

    @property
    def shape(self) -> tuple[int, int]:
        """(n_i, n_j)."""
        return self.dist.shape  # type: ignore[return-value]

    @property
    def collision_fraction(self) -> float:
        """Share of grid cells in collision (signed dist <= 0), in [0, 1]."""
        return float(np.mean(self.dist <= 0.0))

    def argmin(self) -> tuple[int, int]:
        """Grid index (a, b) of the smallest distance (the first one on ties)."""
        a, b = np.unravel_index(int(np.argmin(self.dist)), self.dist.shape)
        return int(a), int(b)

    def axis_values(self, which: int) -> np.ndarray:
        """Plot values of axis ``which`` (0: joint i, 1: joint j): degrees if revolute, else m."""
        v = self.values_i if which == 0 else self.values_j
        return np.degrees(v) if self.revolute[which] else v

    def axis_title(self, which: int) -> str:
        """Axis label, e.g. ``"q2 (deg)"`` (1-based joint number, as in the thesis)."""
        unit = "deg" if self.revolute[which] else "m"
        return f"q{self.joints[which] + 1} ({unit})"

    def to_plot(self, Q: Any) -> tuple[np.ndarray, np.ndarray]:
        """Plot coordinates (x = joint j, y = joint i) of configurations Q (T, n) or (n,).

        Revolute values in degrees; a revolute joint whose map spans a full turn is wrapped
        into it (q and q + 2 pi are the same pose). The map is a slice with the other joints
        fixed at ``q``: a trajectory that moves other joints leaves the slice (its points show
        where the two mapped joints went, not a distance).
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=np.float64))
        i, j = self.joints
        if Q.ndim != 2 or Q.shape[1] <= max(i, j):
            raise ValueError(f"Q must have shape (T, n) with n > {max(i, j)}, got {Q.shape}")
        out = []
        for which, col in ((1, j), (0, i)):
            v = Q[:, col]
            vals = self.values_i if which == 0 else self.values_j
            if self.revolute[which] and vals[-1] - vals[0] >= 2 * np.pi - 1e-9:
                v = vals[0] + np.mod(v - vals[0], 2 * np.pi)
            out.append(np.degrees(v) if self.revolute[which] else v)
        return out[0], out[1]

    def configurations(self) -> np.ndarray:
        """(n_i, n_j, n) the configuration of every cell (couplings applied if they were)."""
        return grid_configurations(self.q, self.joints, self.values_i, self.values_j,
                                    self.couplings)

    def figure(self, trajectory: Any = None, d_safe: float | None = None, zmax: float | None = None,
               title: str | None = None, mark_q: bool = True, paths: Any = None) -> Any:
        """plotly heat map of the distance over the two joints.

        Args:
            trajectory: optional (T, n) configurations (e.g. ``res.q``) drawn as a line of the
                two mapped joints (see :meth:`to_plot` for what it means).
            d_safe: draw the contour dist = d_safe (m), e.g. the controller's 0.01.
            zmax: top of the colour scale, m (default: the largest finite distance).
            title: figure title (default: arm, joints and the fixed configuration's role).
            mark_q: mark the configuration ``q`` (a star).
            paths: planned joint paths drawn across the map (e.g. an escape's ``path``, or
                ``[e.path for e in res.escapes if e.success]``): one (m, n) array, a list of
                them, or a dict label -> (m, n). Each is drawn as the straight joint-space
                segments between its waypoints (what the controller follows) projected on
                the two mapped joints, its waypoints marked (see :func:`as_paths`).

        Returns:
            ``plotly.graph_objects.Figure``: x is joint j, y is joint i; collision cells
            (dist = 0) are drawn in solid red on top of the colour scale.
        """
        import plotly.graph_objects as go

        fig = go.Figure()
        zmax = color_top([self]) if zmax is None else float(zmax)
        for tr in map_traces(self, trajectory, d_safe, zmax, coloraxis=None, legend=True,
                              mark_q=mark_q, paths=as_paths(paths, self)):
            fig.add_trace(tr)
        # the width follows the page (no fixed width: no half-empty page); the legend sits
        # in the figure's bottom strip (container coordinates), below the x axis's tick
        # labels and title, which automargin keeps inside the figure
        fig.update_layout(
            title=dict(text=title or self._title(), x=0.01), template="plotly_white",
            height=600, margin=dict(l=70, r=20, t=60, b=LEGEND_STRIP + 20),
            legend=bottom_legend())
        fig.update_xaxes(title_text=self.axis_title(1), range=axis_range(self, 1),
                         automargin=True, title_standoff=6)
        fig.update_yaxes(title_text=self.axis_title(0), range=axis_range(self, 0),
                         automargin=True)
        return fig

    def _title(self) -> str:
        name = f"{self.arm_name}: " if self.arm_name else ""
        return (f"{name}min distance to the obstacles over (q{self.joints[0] + 1}, "
                f"q{self.joints[1] + 1}), other joints fixed "
                f"({100 * self.collision_fraction:.0f}% in collision)")


def maps_figure(maps: Sequence[CSpaceMap], cols: int | None = None, trajectory: Any = None,
                d_safe: float | None = None, zmax: float | None = None,
                title: str = "Obstacle in configuration space: min distance over joint pairs",
                paths: Any = None) -> Any:
    """Several maps as subplots sharing one colour scale (the thesis's Figure 28).

    Args:
        maps: the :class:`CSpaceMap` list (e.g. from :func:`cspace_distance_maps`).
        cols: subplots per row (default: up to 3).
        trajectory: optional (T, n) configurations drawn on every map (see
            :meth:`CSpaceMap.to_plot`).
        d_safe: draw the contour dist = d_safe (m) on every map.
        zmax: top of the shared colour scale, m (default: the largest finite distance).
        title: figure title.
        paths: planned joint paths drawn on every map (see :meth:`CSpaceMap.figure`).

    Returns:
        ``plotly.graph_objects.Figure``.
    """
    from plotly.subplots import make_subplots

    if isinstance(maps, CSpaceMap):
        maps = [maps]
    elif not hasattr(maps, "__iter__") or isinstance(maps, (str, bytes)):
        raise TypeError(f"maps must be a list of CSpaceMap, got {type(maps).__name__}")
    maps = list(maps)
    if not maps or not all(isinstance(m, CSpaceMap) for m in maps):
        raise ValueError("maps must be a non-empty list of CSpaceMap")
    cols = min(3, len(maps)) if cols is None else int(cols)
    if cols < 1:
        raise ValueError(f"cols must be >= 1, got {cols}")
    rows = -(-len(maps) // cols)
    fig = make_subplots(rows=rows, cols=cols, horizontal_spacing=0.08, vertical_spacing=0.1,
                        subplot_titles=[f"q{m.joints[0] + 1} vs q{m.joints[1] + 1}" for m in maps])
    zmax = color_top(maps) if zmax is None else float(zmax)
    planned = [as_paths(paths, m) for m in maps]
    for k, m in enumerate(maps):
        r, c = k // cols + 1, k % cols + 1
        for tr in map_traces(m, trajectory, d_safe, zmax, coloraxis="coloraxis",
                              legend=(k == 0), mark_q=True, paths=planned[k]):
            fig.add_trace(tr, row=r, col=c)
        fig.update_xaxes(title_text=m.axis_title(1), range=axis_range(m, 1), row=r, col=c)
        fig.update_yaxes(title_text=m.axis_title(0), range=axis_range(m, 0), row=r, col=c)
    fig.update_xaxes(automargin=True, title_standoff=4)
    fig.update_yaxes(automargin=True)
    fig.update_layout(
        title=dict(text=title, x=0.01), template="plotly_white",
        height=330 * rows + 80 + LEGEND_STRIP,
        coloraxis=dict(colorscale="Viridis", cmin=0.0, cmax=zmax,
                       colorbar=dict(title=dict(text="distance (m)", side="right"))),
        legend=bottom_legend(), margin=dict(l=60, r=20, t=80, b=LEGEND_STRIP + 30))
    return fig


#: px kept at the bottom of a map figure for its legend (up to three rows of entries)
LEGEND_STRIP = 70


def bottom_legend() -> dict[str, Any]:
    """The maps' legend: horizontal, in the figure's bottom strip (container coordinates: it
    never overlaps the axes, their tick labels or titles, whatever the figure's size)."""
    return dict(orientation="h", yref="container", yanchor="bottom", y=0.0, x=0.0,
                xanchor="left", font=dict(size=12))


def color_top(maps: Sequence[CSpaceMap]) -> float:
    """Top of the colour scale, m: the largest finite distance of the maps (1 if none)."""
    finite = [m.dist[np.isfinite(m.dist)] for m in maps]
    vals = np.concatenate(finite) if finite else np.zeros(0)
    top = float(vals.max()) if vals.size else 1.0
    return top if top > 0 else 1.0


def axis_range(m: CSpaceMap, which: int) -> list[float]:
    """Plot range of axis ``which`` (0: joint i, 1: joint j): the values and half a cell."""
    v = m.axis_values(which)
    h = 0.5 * (v[1] - v[0])
    return [float(v[0] - h), float(v[-1] + h)]


def as_paths(paths: Any, m: CSpaceMap) -> list[tuple[str, np.ndarray]]:
    """[(label, (m, n) path)] from ``paths``: None (none), one (m, n) array, a list of them
    or a dict label -> (m, n); each finite, m >= 1, with a column for both of ``m``'s joints.
    Labels: "planned path" (one), "planned path 1", ... (several), or the dict's keys.

    Raises:
        TypeError / ValueError naming ``paths``."""
    if paths is None:
        return []
    if isinstance(paths, dict):
        items = [(str(k), v) for k, v in paths.items()]
    elif isinstance(paths, np.ndarray) and paths.ndim == 2:
        items = [("planned path", paths)]
    elif isinstance(paths, (list, tuple)):
        items = [(f"planned path {i + 1}" if len(paths) > 1 else "planned path", v)
                 for i, v in enumerate(paths)]
    else:
        raise TypeError("paths must be None, an (m, n) array, a list of them or a dict "
                        f"label -> (m, n), got {type(paths).__name__}")
    need = max(m.joints) + 1
    out = []
    for label, v in items:
        try:
            P = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"paths: {label!r} must be an (m, n) array of configurations") from None
        if P.ndim != 2 or P.shape[0] < 1 or P.shape[1] < need:
            raise ValueError(f"paths: {label!r} must have shape (m, n) with m >= 1 and n >= "
                             f"{need} (the map's joints q{m.joints[0] + 1}, q{m.joints[1] + 1}), "
                             f"got {P.shape}")
        if not np.all(np.isfinite(P)):
            raise ValueError(f"paths: {label!r} must be finite")
        out.append((label, P))
    return out


def path_samples(path: np.ndarray, per_segment: int = PATH_SAMPLES) -> np.ndarray:
    """(k, n) the straight joint-space segments between the waypoints of ``path`` (m, n),
    ``per_segment`` samples each (the waypoints included, each once)."""
    if len(path) < 2:
        return path.copy()
    s = np.arange(per_segment) / per_segment
    dense = (path[:-1, None, :] + s[None, :, None] * np.diff(path, axis=0)[:, None, :])
    return np.concatenate([dense.reshape(-1, path.shape[1]), path[-1:]])


def _plot_line(m: CSpaceMap, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                       np.ndarray]:
    """(x, y with NaN where a wrapped revolute joint jumps across the map, x, y unbroken)."""
    x, y = m.axis_values(1), m.axis_values(0)
    tx, ty = m.to_plot(Q)
    span = [abs(x[-1] - x[0]), abs(y[-1] - y[0])]
    jump = np.flatnonzero((np.abs(np.diff(tx)) > 0.5 * span[0]) |
                          (np.abs(np.diff(ty)) > 0.5 * span[1])) + 1
    return np.insert(tx, jump, np.nan), np.insert(ty, jump, np.nan), tx, ty


def _path_traces(m: CSpaceMap, paths: list[tuple[str, np.ndarray]], legend: bool) -> list[Any]:
    """Each planned path: its segments (a solid line) and waypoints (circles, the last a
    diamond), in :data:`PLANNED_COLOR`."""
    import plotly.graph_objects as go

    out = []
    for k, (label, P) in enumerate(paths):
        lx, ly, _, _ = _plot_line(m, path_samples(P))
        wx, wy = m.to_plot(P)
        group = f"planned{k}"
        out.append(go.Scatter(x=lx, y=ly, mode="lines", name=label, legendgroup=group,
                              line=dict(color=PLANNED_COLOR, width=3), showlegend=legend,
                              hoverinfo="skip"))
        sym = ["circle"] * (len(P) - 1) + ["diamond"]
        out.append(go.Scatter(x=wx, y=wy, mode="markers", name=f"{label}: waypoints",
                              legendgroup=group, showlegend=False,
                              text=[f"{label}: waypoint {i + 1} of {len(P)}" for i in range(len(P))],
                              hovertemplate="%{text}<extra></extra>",
                              marker=dict(symbol=sym, size=[8] * (len(P) - 1) + [12],
                                          color=PLANNED_COLOR,
                                          line=dict(color="white", width=1))))
    return out


def map_traces(m: CSpaceMap, trajectory: Any, d_safe: float | None, zmax: float,
                coloraxis: str | None, legend: bool, mark_q: bool,
                paths: list[tuple[str, np.ndarray]] | None = None) -> list[Any]:
    """Heat map, collision overlay, optional d_safe contour, q marker, trajectory and
    planned paths (``paths`` from :func:`as_paths`)."""
    import plotly.graph_objects as go

    if d_safe is not None:
        d_safe = as_gain(d_safe, "d_safe")
    x, y = m.axis_values(1), m.axis_values(0)
    ux, uy = ("deg" if m.revolute[1] else "m"), ("deg" if m.revolute[0] else "m")
    z = np.where(np.isfinite(m.dist), m.dist, zmax)        # beyond max_dist: top colour
    hover = (f"q{m.joints[1] + 1} = %{{x:.4g}} {ux}<br>q{m.joints[0] + 1} = %{{y:.4g}} {uy}"
             "<br>distance %{z:.4f} m<extra></extra>")
    heat = dict(x=x, y=y, z=z, hovertemplate=hover, name="distance")
    if coloraxis is None:
        heat.update(colorscale="Viridis", zmin=0.0, zmax=zmax, colorbar=dict(title="distance (m)"))
    else:
        heat.update(coloraxis=coloraxis)
    traces = [go.Heatmap(**heat)]
    hit = np.where(m.dist <= 0.0, 1.0, np.nan)
    if np.isfinite(hit).any():
        traces.append(go.Heatmap(x=x, y=y, z=hit, showscale=False, hoverinfo="skip",
                                 colorscale=[[0, COLLISION_COLOR], [1, COLLISION_COLOR]],
                                 zmin=0, zmax=1, name="collision"))
    # legend entry for the collision colour (heat maps have no legend symbol of their own)
    traces.append(go.Scatter(x=[None], y=[None], mode="markers", name="collision (d <= 0)",
                             marker=dict(symbol="square", size=12, color=COLLISION_COLOR),
                             showlegend=legend, legendgroup="collision"))
    if d_safe is not None and np.nanmin(m.dist) < float(d_safe) < np.nanmax(z):
        traces.append(go.Contour(x=x, y=y, z=z, showscale=False, hoverinfo="skip",
                                 contours=dict(coloring="none", start=float(d_safe),
                                               end=float(d_safe), size=1.0),
                                 line=dict(color=DSAFE_COLOR, width=2, dash="dot"),
                                 name=f"d = d_safe ({float(d_safe):g} m)", showlegend=legend,
                                 legendgroup="dsafe"))
    if trajectory is not None:
        # broken where a wrapped revolute joint jumps across the map
        lx, ly, tx, ty = _plot_line(m, np.atleast_2d(np.asarray(trajectory, dtype=np.float64)))
        traces.append(go.Scatter(x=lx, y=ly, mode="lines", line=dict(color=PATH_COLOR, width=3),
                                 name="trajectory (other joints move too)", showlegend=legend,
                                 legendgroup="traj"))
        traces.append(go.Scatter(x=tx[-1:], y=ty[-1:], mode="markers", showlegend=legend,
                                 marker=dict(symbol="x", size=11, color=PATH_COLOR,
                                             line=dict(color="black", width=1)),
                                 name="trajectory end", legendgroup="trajend"))
    traces += _path_traces(m, paths or [], legend)
    if mark_q:
        qx, qy = m.to_plot(m.q)
        traces.append(go.Scatter(x=qx, y=qy, mode="markers", name="q (other joints fixed here)",
                                 marker=dict(symbol="star", size=15, color="white",
                                             line=dict(color="black", width=1.5)),
                                 showlegend=legend, legendgroup="q"))
    return traces
