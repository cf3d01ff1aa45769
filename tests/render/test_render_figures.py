"""plotly figures of a control result: which figures, from which fields, and the offline file."""

import re
from types import SimpleNamespace

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.render import result_figures, save_figures


def full_result(n_steps=40, n=9):
    """A tiny stand-in for a control result with every field the figures read."""
    t = np.arange(n_steps) * 0.03
    decay = np.exp(-2.0 * t)[:, None]
    return SimpleNamespace(
        arm=ud.create_davinci().arms[1], t=t,
        r=decay * np.array([0.1, -0.05, 0.2, 0.3, 0.1, 0.2]),
        q=np.tile(np.linspace(-1, 1, n), (n_steps, 1)) * (1 - decay),
        qdot=-2.0 * decay * np.ones((1, n)),
        min_dist_external=0.05 + 0.1 * t, min_dist_self=0.2 + 0.0 * t,
        n_rows=np.linspace(22, 144, n_steps).round(),
        build_time=np.full(n_steps, 0.32), solve_time=np.full(n_steps, 0.002), d_safe=0.01)


def test_all_figures_from_a_full_result():
    res = full_result()
    figs = result_figures(res)
    assert list(figs) == ["task_error", "distances", "joint_positions", "joint_velocities",
                          "rows", "timing"]
    assert len(figs["task_error"].data) == 6
    np.testing.assert_allclose(figs["task_error"].data[2].y, res.r[:, 2])
    np.testing.assert_allclose(figs["task_error"].data[0].x, res.t)
    assert len(figs["joint_positions"].data) == 9 and len(figs["joint_velocities"].data) == 9
    # each joint's unit follows its type: prismatic m (m/s), revolute rad (rad/s)
    kinds = [("m" if int(t) == 1 else "rad") for t in res.arm.joint_types]
    assert kinds[0] == kinds[-1] == "m" and "rad" in kinds     # both kinds are exercised
    for i, unit in enumerate(kinds):
        role = res.arm.joint_roles[i]
        assert figs["joint_positions"].data[i].name == f"q{i + 1} ({unit}, {role})"
        assert figs["joint_velocities"].data[i].name == f"q{i + 1}dot ({unit}/s, {role})"
    assert len(figs["distances"].data) == 2
    ys = [s.y0 for s in figs["distances"].layout.shapes]
    assert 0.01 in ys  # the d_safe line
    np.testing.assert_allclose(figs["rows"].data[0].y, res.n_rows)
    assert "min 22" in figs["rows"].layout.title.text and "max 144" in figs["rows"].layout.title.text
    assert figs["timing"].layout.yaxis.type == "log"
    assert [d.name.split(":")[0] for d in figs["timing"].data] == ["build", "solve"]


def test_missing_fields_skip_their_figures():
    res = SimpleNamespace(t=np.arange(5) * 0.1, q=np.zeros((5, 3)), r=None)
    assert list(result_figures(res)) == ["joint_positions"]
    res = SimpleNamespace(t=np.arange(5) * 0.1, min_dist_self=np.ones(5))
    figs = result_figures(res)
    assert list(figs) == ["distances"] and len(figs["distances"].layout.shapes) == 1  # no d_safe
    # without t the x axis is the step number
    figs = result_figures(SimpleNamespace(n_rows=np.array([22, 30, 40])))
    np.testing.assert_array_equal(figs["rows"].data[0].x, [1, 2, 3])


def test_other_task_sizes_and_infinite_distances():
    res = full_result()
    res.r = res.r[:, :3]
    res.min_dist_self = np.full(res.t.shape, np.inf)  # nothing within range
    figs = result_figures(res)
    assert len(figs["task_error"].data) == 3
    assert np.all(np.isnan(np.asarray(figs["distances"].data[1].y, dtype=float)))


def test_wrong_shapes_are_named():
    res = full_result()
    res.r = res.r[:-1]
    with pytest.raises(ValueError, match=r"res\.r"):
        result_figures(res)
    res = full_result()
    res.min_dist_external = res.min_dist_external[:-1]
    with pytest.raises(ValueError, match="min_dist_external"):
        result_figures(res)


def test_save_figures_is_one_offline_file(tmp_path):
    path = save_figures(result_figures(full_result()), tmp_path / "plots.html")
    page = path.read_text()
    assert re.search(r"<script[^>]+src=", page) is None
    assert page.count('class="ud-fig"') == 6
    assert "Plotly.newPlot" in page and len(page) > 1_000_000  # plotly.js embedded
    with pytest.raises(TypeError, match="plotly Figure"):
        save_figures({"x": object()}, tmp_path / "bad.html")


# ------------------------------------------------------------------ the thesis runs
@pytest.fixture(scope="module")
def thesis_runs():
    """The thesis run with every family and the one without collision rows (about 2 s)."""
    scene = ud.scenes.thesis()
    kw = dict(target=scene.target, obstacles=scene.walls, chest=scene.chest)
    full = ud.QPController(scene.arm, **kw).run(scene.q_start)
    free = ud.QPController(scene.arm, external=False, chest_rows=False, self_collision=False,
                           **kw).run(scene.q_start)
    return SimpleNamespace(scene=scene, full=full, free=free)


def _depth_in_box(box, points):
    """(k,) how deep each point (k, 3) is inside the box, m (< 0: outside), from the box's
    frame and half sizes alone."""
    local = (np.asarray(points) - box.htm[:3, 3]) @ box.htm[:3, :3]
    return np.min(np.asarray(box.half) - np.abs(local), axis=1)


def test_signed_distances_show_the_penetration_of_the_no_collision_run(thesis_runs):
    free, walls = thesis_runs.free, thesis_runs.scene.walls
    fig = free.figures()["distances"]
    ext = next(d for d in fig.data if d.name == "closest external distance")
    y = np.asarray(ext.y, dtype=float)
    np.testing.assert_array_equal(y, free.min_dist_external)      # drawn as recorded, signed
    k = int(np.argmin(y))
    assert y[k] < -0.05                                           # drawn below 0, not clipped
    # independent truth: at that step points of the arm's primitives (sampled on each
    # cylinder's axis) lie inside a wall; a penetration depth is at least any point's depth
    arm = thesis_runs.scene.arm
    axis = np.linspace(-0.5, 0.5, 201)
    deepest = max(
        float(_depth_in_box(w, c.htm[:3, 3] + np.outer(axis * c.height, c.htm[:3, 2])).max())
        for link in arm.primitives(free.q[k]) for c in link if isinstance(c, ud.Cylinder)
        for w in walls)
    assert deepest > 0.02 and -y[k] >= deepest - 1e-6    # (the walls are 0.05 m thick)
    lines = {round(float(s.y0), 6) for s in fig.layout.shapes if s.type == "line"}
    assert {0.0, 0.01} <= lines                                   # the 0 line and d_safe
    shaded = [s for s in fig.layout.shapes if s.type == "rect"]
    assert len(shaded) == 1 and shaded[0].y1 == 0 and shaded[0].y0 <= y.min()
    # the run with every family stays clear: nothing below 0, so no shading
    full = thesis_runs.full.figures()["distances"]
    assert not [s for s in full.layout.shapes if s.type == "rect"]
    assert np.nanmin(np.asarray(full.data[0].y, dtype=float)) >= 0.01 - 1e-3


def test_each_joint_axis_has_one_unit(thesis_runs):
    res = thesis_runs.full
    prismatic = np.asarray(res.arm.joint_types) == 1
    for key, per_s in (("joint_positions", ""), ("joint_velocities", "/s")):
        fig = res.figures()[key]
        lay = fig.layout
        assert "rad" in lay.yaxis.title.text and lay.yaxis.title.text.endswith(f"(rad{per_s})")
        assert lay.yaxis2.title.text.endswith(f"(m{per_s})")
        for i, tr in enumerate(fig.data):
            # prismatic joints on the second (m) axis, revolute on the first (rad)
            assert (tr.yaxis == "y2") == bool(prismatic[i]), (key, i, tr.yaxis)
            np.testing.assert_array_equal(tr.y, (res.q if not per_s else res.qdot)[:, i])
    text = " ".join(f.to_json() for f in res.figures().values())
    assert "rad or m" not in text and "rad/s or m/s" not in text


def test_degrees_convert_the_revolute_joints_only(thesis_runs):
    res = thesis_runs.full
    rad, deg = res.figures(), res.figures(degrees=True)
    prismatic = np.asarray(res.arm.joint_types) == 1
    for key, data in (("joint_positions", res.q), ("joint_velocities", res.qdot)):
        for i, (a, b) in enumerate(zip(rad[key].data, deg[key].data)):
            want = data[:, i] * (180.0 / np.pi) if not prismatic[i] else data[:, i]
            np.testing.assert_allclose(np.asarray(b.y, dtype=float), want, rtol=1e-12)
            np.testing.assert_allclose(np.asarray(a.y, dtype=float), data[:, i], rtol=1e-12)
            assert ("(m" in b.name) == bool(prismatic[i]) and ("(deg" in b.name) != bool(prismatic[i])
        assert deg[key].layout.yaxis.title.text.endswith("(deg)" if key == "joint_positions"
                                                         else "(deg/s)")
    with pytest.raises(TypeError, match="degrees"):
        res.figures(degrees="yes")
    bare = SimpleNamespace(t=np.arange(3.0), q=np.zeros((3, 2)))   # no arm: types unknown
    with pytest.raises(ValueError, match="joint_types"):   # which joints are angles?
        result_figures(bare, degrees=True)
    title = result_figures(bare)["joint_positions"].layout.yaxis.title.text
    assert title == "angle (rad) - no res.arm: all joints taken as revolute"


def test_labels_prefix_every_title(thesis_runs):
    figs = thesis_runs.free.figures(label="no_collision_rows")
    assert all(f.layout.title.text.startswith("no_collision_rows: ") for f in figs.values())
    with pytest.raises(TypeError, match="label"):
        result_figures(thesis_runs.free, label=3)


def test_timing_log_axis_has_few_labels_covering_the_data(thesis_runs):
    for res in (thesis_runs.full, thesis_runs.free):
        fig = res.figures()["timing"]
        ax = fig.layout.yaxis
        assert ax.type == "log" and ax.title.text == "time per step (ms, log scale)"
        vals = np.asarray(ax.tickvals, dtype=float)
        assert 2 <= len(vals) <= 10 and np.all(np.diff(vals) > 0)
        ms = 1e3 * np.concatenate([res.build_time, res.solve_time])
        lo, hi = ax.range
        assert lo <= np.log10(ms.min()) and hi >= np.log10(ms.max())   # nothing cut off
        assert np.isclose(10 ** lo, vals[0]) and np.isclose(10 ** hi, vals[-1])
        mantissa = vals / 10.0 ** np.floor(np.log10(vals) + 1e-9)
        assert set(np.round(mantissa, 6)) <= {1.0, 2.0, 5.0}
        np.testing.assert_allclose(fig.data[0].y, 1e3 * res.build_time)  # ms, as titled
        assert f"median {1e3 * np.median(res.build_time):.3g} ms" in fig.data[0].name


def test_cli_pages_have_per_run_titles_and_plotlyjs_once(tmp_path):
    from plotly.offline import get_plotlyjs

    from uaibot_davinci.cli import main

    assert main(["thesis", "--out", str(tmp_path), "--max-steps", "30", "--quiet"]) == 0
    lib = get_plotlyjs()
    titles = set()
    for run in ("all_rows", "no_collision_rows"):
        page = (tmp_path / run / "plots.html").read_text(encoding="utf-8")
        title = re.search(r"<title>(.*?)</title>", page).group(1)
        assert run in title and title != "uaibot_davinci results"
        titles.add(title)
        assert page.count(lib) == 1 and page.count("* plotly.js v") == 1   # embedded once
        assert page.count('class="ud-fig"') == 6 and page.count("Plotly.newPlot") == 6
        assert len(page) < len(lib) + 600_000                  # the figures are the rest
        assert f"{run}: Closest distances" in page              # figure titles name the run
        assert re.search(r'<p class="ud-desc">\w+ after 30 steps</p>', page)
    assert len(titles) == 2


def test_save_figures_validates_title(tmp_path):
    figs = result_figures(full_result())
    with pytest.raises(ValueError, match="title"):
        save_figures(figs, tmp_path / "p.html", title=" ")
    with pytest.raises(TypeError, match="description"):
        save_figures(figs, tmp_path / "p.html", description=3)


# --------------------------------------------------------------- notebook renderer
@pytest.fixture
def renderer():
    """notebook_figures() on, plotly's default renderer restored afterwards."""
    import plotly.io as pio

    from uaibot_davinci.render.figures import NOTEBOOK_RENDERER, notebook_figures

    before = pio.renderers.default
    assert notebook_figures() == NOTEBOOK_RENDERER == pio.renderers.default
    yield notebook_figures
    pio.renderers.default = before


def test_notebook_figures_carry_html_with_plotlyjs_once(renderer):
    import plotly.graph_objects as go
    from plotly.offline import get_plotlyjs

    lib = get_plotlyjs()
    figs = list(result_figures(full_result()).values())
    bundles = [f._repr_mimebundle_() for f in figs]
    for b, f in zip(bundles, figs):
        assert set(b) == {"application/vnd.plotly.v1+json", "text/html"}
        spec = b["application/vnd.plotly.v1+json"]
        assert len(spec["data"]) == len(f.data)                   # plotly's own mimetype kept
        html = b["text/html"].replace(lib, "")                    # the page's own code
        assert "require(" not in html and "MathJax.Hub" not in html and "<script src" not in html
        assert "Plotly.newPlot" in html and 'class="plotly-graph-div"' in html
    assert [b["text/html"].count(lib) for b in bundles] == [1] + [0] * (len(figs) - 1)
    # calling it again (a notebook run from the top) embeds plotly.js in the next figure again
    renderer()
    fig = go.Figure(go.Scatter(x=[0, 1], y=[1, 0]))
    assert [fig._repr_mimebundle_()["text/html"].count(lib) for _ in range(2)] == [1, 0]
    with pytest.raises(TypeError, match="enable"):
        renderer("yes")
    assert renderer(False) == "plotly_mimetype"
    assert "text/html" not in fig._repr_mimebundle_()


def test_rerunning_the_cell_holding_plotlyjs_embeds_it_again(renderer, monkeypatch):
    import plotly.graph_objects as go
    from plotly.offline import get_plotlyjs

    from uaibot_davinci.render import figures as figures_module

    lib, fig = get_plotlyjs(), go.Figure(go.Scatter(x=[0, 1], y=[1, 0]))
    def shown_in(cell, count, deleted=()):
        monkeypatch.setattr(figures_module, "_cell_key", lambda: (cell, count, deleted))
        return fig._repr_mimebundle_()["text/html"].count(lib)
    assert shown_in("a", 1) == 1     # first figure of the notebook
    assert shown_in("a", 1) == 0     # a second figure in the same cell
    assert shown_in("b", 2) == 0     # another cell
    assert shown_in("a", 3) == 1     # cell "a" ran again: its old output (and plotly.js) is gone
    assert shown_in("b", 4) == 0
    assert shown_in("c", 5, deleted=("x",)) == 0
    assert shown_in("c", 6, deleted=("a",)) == 1   # the cell holding plotly.js was deleted
    assert shown_in("d", 7) == 0
    # a front end without cell ids (nbclient): once per kernel
    assert shown_in(None, 8) == 0 and shown_in(None, 9) == 0


def test_figures_mapping_repr_and_display():
    """res.figures() as a cell's last line: a one-line repr (not every figure's JSON) and, in
    IPython, each figure displayed in turn."""
    from unittest import mock

    from uaibot_davinci.render.figures import Figures

    figs = result_figures(full_result())
    assert isinstance(figs, Figures) and isinstance(figs, dict)
    text = repr(figs)
    assert "\n" not in text and len(text) < 200 and all(k in text for k in figs)
    shown = []
    with mock.patch("IPython.display.display", side_effect=shown.append):
        figs._ipython_display_()
    assert shown == list(figs.values())


def test_save_figures_refuses_a_picture_suffix(tmp_path):
    figs = result_figures(full_result())
    for name in ("x.png", "x.svg", "plots", "x.PDF"):
        with pytest.raises(ValueError, match="suffix"):
            save_figures(figs, tmp_path / name)
        assert not (tmp_path / name).exists()
    assert save_figures(figs, tmp_path / "x.HTM").is_file()
    with pytest.raises(TypeError, match="path"):
        save_figures(figs, 3)


def test_timing_legend_in_one_unit():
    fig = result_figures(full_result())["timing"]
    for tr in fig.data:
        units = re.findall(r"\d\s*(ms|s|us)\b", tr.name)
        assert units and set(units) == {"ms"}, tr.name
