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
