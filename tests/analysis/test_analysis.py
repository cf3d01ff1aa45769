"""analysis: configuration-space distance maps against the per-configuration distance, argument
checks, the figures, and the run-comparison helpers.

The independent truth is ``arm.compute_dist(obstacles, q)`` (every pair, no pruning, one
configuration at a time) and ``arm.compute_dist_chest``: a different code path from the map's
batched, pruned engine.
"""

import json
from types import SimpleNamespace

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci import analysis


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


def direct(arm, obstacles, q, max_dist=np.inf):
    return arm.compute_dist(obstacles, q, max_dist=max_dist).min_dist


def sampled_cells(m, rng, k):
    a = rng.integers(0, m.dist.shape[0], k)
    b = rng.integers(0, m.dist.shape[1], k)
    # always include the closest cell and one in collision when there is one
    a0, b0 = m.argmin()
    return np.concatenate([[a0], a]), np.concatenate([[b0], b])


@pytest.mark.parametrize("joints", [(1, 2), (4, 5), (5, 2), (0, 4), (3, 8)])
def test_map_equals_per_configuration_distance(scene, rng, joints):
    arm, q = scene.arm, scene.q_start
    m = analysis.cspace_distance_map(arm, scene.walls, q, joints, grid=(17, 13))
    assert m.dist.shape == (17, 13) and m.values_i.shape == (17,) and m.values_j.shape == (13,)
    assert m.joints == joints
    Q = m.configurations()
    # only the mapped joints change over the grid, to the grid values
    others = [k for k in range(arm.n) if k not in joints]
    np.testing.assert_array_equal(Q[..., others], np.broadcast_to(q[others], Q[..., others].shape))
    np.testing.assert_array_equal(Q[:, 0, joints[0]], m.values_i)
    np.testing.assert_array_equal(Q[0, :, joints[1]], m.values_j)
    for a, b in zip(*sampled_cells(m, rng, 12)):
        assert abs(m.dist[a, b] - direct(arm, scene.walls, Q[a, b])) < 1e-6


def test_map_finds_collisions_and_free_cells(scene, rng):
    """Joints q5, q6 of the start pose: the walls are hit somewhere, not everywhere."""
    m = analysis.cspace_distance_map(scene.arm, scene.walls, scene.q_start, (4, 5), grid=25)
    assert 0.0 < m.collision_fraction < 0.5
    Q = m.configurations()
    hit = np.argwhere(m.dist <= 0.0)
    for a, b in hit[rng.choice(len(hit), 5, replace=False)]:
        assert direct(scene.arm, scene.walls, Q[a, b]) == pytest.approx(m.dist[a, b], abs=1e-6)
        assert m.dist[a, b] < 0.0                      # signed: the penetration depth
    # the map prunes: far fewer exact distances than a brute-force map would compute
    assert m.exact_pairs < 0.2 * m.candidate_pairs


def test_map_with_chest_and_mixed_primitives(scene, rng):
    arm, q = scene.arm, scene.q_start
    extra = [ud.Ball(ud.trn([0.6, 0.2, 1.2]), 0.15), ud.Cylinder(ud.trn([1.2, -0.6, 0.9]), 0.1, 0.6)]
    obstacles = list(scene.walls) + extra
    m = analysis.cspace_distance_map(arm, obstacles, q, (2, 4), grid=(11, 9), chest=scene.chest)
    Q = m.configurations()
    for a, b in zip(*sampled_cells(m, rng, 10)):
        truth = min(direct(arm, obstacles, Q[a, b]),
                    arm.compute_dist_chest(scene.chest, Q[a, b]).min_dist)
        assert abs(m.dist[a, b] - truth) < 1e-6
    # the chest alone: the model's excluded pairs stay out (at q, link 0 overlaps the tower)
    only = analysis.cspace_distance_map(arm, (), q, (1, 2), grid=(7, 6), chest=scene.chest)
    Q = only.configurations()
    for a, b in zip(*sampled_cells(only, rng, 6)):
        assert abs(only.dist[a, b] - arm.compute_dist_chest(scene.chest, Q[a, b]).min_dist) < 1e-6
    assert analysis.min_distance(arm, scene.chest, q) < 0.0           # as a plain RigidBody
    # with the exclusions (the tower pairs whose distance is constant): the closest
    # controlled pair, arm 1's column cylinder 10.85 mm from the tower
    low = analysis.min_distance(arm, (), q, chest=scene.chest)
    assert low == pytest.approx(arm.compute_dist_chest(scene.chest, q).min_dist, abs=1e-6)
    assert low > 0.01


def test_max_dist_prunes_like_compute_dist(scene, rng):
    arm, q = scene.arm, scene.q_start
    m = analysis.cspace_distance_map(arm, scene.walls, q, (1, 4), grid=(12, 12), max_dist=0.15)
    assert np.isinf(m.dist).any() and np.isfinite(m.dist).any()
    Q = m.configurations()
    for a, b in zip(*sampled_cells(m, rng, 15)):
        assert m.dist[a, b] == pytest.approx(direct(arm, scene.walls, Q[a, b], 0.15), abs=1e-6)


def test_min_distance_of_a_batch(scene, rng):
    arm = scene.arm
    lo, hi = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    Q = rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi), (40, arm.n))
    d = analysis.min_distance(arm, scene.walls, Q)
    assert d.shape == (40,)
    np.testing.assert_allclose(d, [direct(arm, scene.walls, qk) for qk in Q], atol=1e-6)
    assert isinstance(analysis.min_distance(arm, scene.walls, Q[0]), float)


def test_follow_couplings_moves_the_followers(scene, rng):
    arm, q = scene.arm, scene.q_start
    m = analysis.cspace_distance_map(arm, scene.walls, q, (3, 5), grid=(9, 10),
                                     follow_couplings=True)
    Q = m.configurations()
    for c in arm.couplings:          # q_f - ratio q_l stays what it was at q
        np.testing.assert_allclose(Q[..., c.follower] - c.ratio * Q[..., c.leader],
                                   q[c.follower] - c.ratio * q[c.leader], atol=1e-12)
    for a, b in zip(*sampled_cells(m, rng, 8)):
        assert abs(m.dist[a, b] - direct(arm, scene.walls, Q[a, b])) < 1e-6
    follower = arm.couplings[0].follower
    with pytest.raises(ValueError, match="joints"):
        analysis.cspace_distance_map(arm, scene.walls, q, (1, follower), grid=4,
                                     follow_couplings=True)


def test_default_ranges(scene):
    arm = scene.arm
    m = analysis.cspace_distance_map(arm, scene.walls, scene.q_start, (1, 0), grid=(5, 4))
    # joint 1 is revolute with limits (-4 pi, 4 pi): clipped to one turn
    assert m.values_i[0] == -np.pi and m.values_i[-1] == np.pi
    np.testing.assert_allclose(m.values_j[[0, -1]], arm.joint_limits[0])   # prismatic: limits
    assert m.revolute == (True, False)
    assert analysis.default_joint_range(arm, 2) == tuple(arm.joint_limits[2])  # within a turn
    m = analysis.cspace_distance_map(arm, scene.walls, scene.q_start, (1, 2), grid=3,
                                     ranges=((-0.5, 0.5), None))
    np.testing.assert_allclose(m.values_i, [-0.5, 0.0, 0.5])
    np.testing.assert_allclose(m.values_j[[0, -1]], arm.joint_limits[2])


@pytest.mark.parametrize("kwargs, name", [
    (dict(joints=(1, 9)), "joints"),
    (dict(joints=(-1, 2)), "joints"),
    (dict(joints=(2, 2)), "joints"),
    (dict(joints=(1,)), "joints"),
    (dict(joints=(1, 2.0)), "joints"),
    (dict(joints=(1, 2), grid=1), "grid"),
    (dict(joints=(1, 2), grid=(10,)), "grid"),
    (dict(joints=(1, 2), grid=(10, 2.5)), "grid"),
    (dict(joints=(1, 2), grid=(10, 0)), "grid"),
    (dict(joints=(1, 2), grid=(3, 3, 3)), "grid"),
    (dict(joints=(1, 2), ranges=((1.0, 0.0), None)), "ranges"),
    (dict(joints=(1, 2), ranges=((0.0, np.inf), None)), "ranges"),
    (dict(joints=(1, 2), ranges=(0.0, 1.0)), "ranges"),
    (dict(joints=(1, 2), max_dist=0.0), "max_dist"),
    (dict(joints=(1, 2), max_dist=-1.0), "max_dist"),
    (dict(joints=(1, 2), q=np.zeros(5)), "q"),
    (dict(joints=(1, 2), obstacles=()), "obstacles"),
    (dict(joints=(1, 2), obstacles=["wall"]), "obstacles"),
    (dict(joints=(1, 2), obstacles=(), chest="chest"), "chest"),
])
def test_bad_arguments_raise_value_error_naming_them(scene, kwargs, name):
    args = dict(arm=scene.arm, obstacles=scene.walls, q=scene.q_start, grid=4)
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        analysis.cspace_distance_map(**args)


def test_bad_arguments_of_the_helpers(scene):
    with pytest.raises(ValueError, match="joint"):
        analysis.default_joint_range(scene.arm, 12)
    with pytest.raises(ValueError, match="joints"):
        analysis.cspace_distance_maps(scene.arm, scene.walls, scene.q_start, joints=[3])
    with pytest.raises(ValueError, match="maps"):
        analysis.maps_figure([])
    with pytest.raises(TypeError, match="arm"):
        analysis.cspace_distance_map("arm", scene.walls, scene.q_start, (1, 2))


def test_figure(scene):
    m = analysis.cspace_distance_map(scene.arm, scene.walls, scene.q_start, (4, 0), grid=(21, 8))
    traj = np.tile(scene.q_start, (5, 1))
    traj[:, 4] = np.deg2rad([-90, -150, -200, -250, -300])    # wraps past -180 deg
    fig = m.figure(trajectory=traj, d_safe=0.01)
    heat = [t for t in fig.data if t.type == "heatmap"]
    assert np.asarray(heat[0].z).shape == (21, 8)
    np.testing.assert_allclose(heat[0].y, np.degrees(m.values_i))      # revolute: degrees
    np.testing.assert_allclose(heat[0].x, m.values_j)                  # prismatic: metres
    assert len(heat) == 2                                              # + collision overlay
    np.testing.assert_array_equal(np.isfinite(np.asarray(heat[1].z, dtype=float)), m.dist <= 0)
    names = [t.name for t in fig.data]
    star = fig.data[names.index("q (other joints fixed here)")]
    assert star.y[0] == pytest.approx(np.degrees(scene.q_start[4]))
    assert star.x[0] == pytest.approx(scene.q_start[0])
    path = fig.data[names.index("trajectory (other joints move too)")]
    y = np.asarray(path.y, dtype=float)
    assert np.nanmin(y) >= -180 - 1e-9 and np.nanmax(y) <= 180 + 1e-9   # wrapped into the map
    assert np.isnan(y).sum() == 1                                       # broken at the wrap
    assert "q5" in fig.layout.yaxis.title.text and "deg" in fig.layout.yaxis.title.text


def test_several_maps_and_their_figure(scene):
    maps = analysis.cspace_distance_maps(scene.arm, scene.walls, scene.q_start, joints=[1, 2, 4],
                                         grid=6, ranges={2: (-1.0, 1.0)})
    assert [m.joints for m in maps] == [(1, 2), (1, 4), (2, 4)]
    assert maps[0].values_j[0] == -1.0 and maps[2].values_i[-1] == 1.0
    maps2 = analysis.cspace_distance_maps(scene.arm, scene.walls, scene.q_start,
                                          joints=[(4, 5)], grid=5)
    assert [m.joints for m in maps2] == [(4, 5)]
    fig = analysis.maps_figure(maps, trajectory=np.tile(scene.q_start, (3, 1)))
    heat = [t for t in fig.data if t.type == "heatmap" and t.name == "distance"]
    assert len(heat) == 3 and all(h.coloraxis == "coloraxis" for h in heat)


def _fake_run(arm, build, solve, rows, dmin, steps):
    T = len(build)
    return SimpleNamespace(
        arm=arm, status="converged", steps=steps, t=np.arange(T) * 0.03, q=np.tile(arm.q0, (T, 1)),
        q_final=arm.q0.copy(), r=np.zeros((T, 6)), build_time=np.array(build),
        solve_time=np.array(solve), n_rows=np.array(rows), min_dist_external=np.array(dmin),
        min_dist_self=np.full(T, np.inf), d_safe=0.01)


def test_comparison_helpers(scene):
    arm = scene.arm
    runs = {"all": _fake_run(arm, [0.3, 0.5], [0.002, 0.004], [22, 144], [0.2, 0.05], 2),
            "free": _fake_run(arm, [0.0002, 0.0002], [0.001, 0.001], [20, 20],
                              [np.inf, np.inf], 2)}
    rows = analysis.comparison_rows(runs, obstacles=scene.walls)
    assert rows[0]["build_mean_s"] == pytest.approx(0.4)
    assert rows[0]["build_std_s"] == pytest.approx(0.1)
    assert rows[0]["solve_mean_s"] == pytest.approx(0.003)
    assert (rows[0]["rows_min"], rows[0]["rows_mean"], rows[0]["rows_max"]) == (22, 83.0, 144)
    assert rows[0]["min_wall_dist_m"] == pytest.approx(0.05)
    assert rows[1]["min_wall_dist_m"] is None
    assert rows[0]["min_wall_dist_true_m"] == pytest.approx(direct(arm, scene.walls, arm.q0))
    table = analysis.comparison_table(runs, timing="mean")
    lines = table.splitlines()
    assert len(lines) == 4 and lines[2].startswith("| all | converged | 2 | 0.40000 (0.10000)")
    assert "22 / 83.0 / 144" in lines[2] and "| - |" in lines[3]
    default = analysis.comparison_table(runs).splitlines()      # medians unless asked
    assert "median" in default[0] and default[1:] != lines[1:]
    figs = analysis.comparison_figures(runs)
    assert set(figs) == {"distances", "task_error", "rows", "timing"}
    assert len(figs["distances"].data) == 4


# ------------------------------------------------------------ the maps' layout, as drawn
BOXES_JS = """<script>
window.addEventListener('load', function () { setTimeout(function () {
  function box(el) { var r = el.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; }
  function all(sel) { return Array.prototype.map.call(document.querySelectorAll(sel), box); }
  document.documentElement.setAttribute('data-t-boxes', JSON.stringify({
    svg: all('.main-svg')[0], legend: all('.legend .bg'), legendItems: all('.legend .traces'),
    titles: all('.g-xtitle text, .g-ytitle text, [class*="xtitle"], [class*="ytitle"]'),
    ticks: all('.xtick text, .ytick text'), colorbar: all('.colorbar'),
    plots: all('.cartesianlayer .subplot .bg, .nsewdrag')}));
}, 300); });
</script>"""


def drawn_boxes(fig, work, width):
    """Boxes (CSS px: left, top, right, bottom) of what plotly drew for ``fig`` in headless
    chromium, the page ``width`` px wide, offline."""
    import plotly.io as pio
    from test_render_browser import html_attrs, run_browser

    page = work / f"fig-{width}.html"
    page.write_text(pio.to_html(fig, full_html=True, include_plotlyjs=True)
                    .replace("</body>", BOXES_JS + "</body>"), encoding="utf-8")
    run = run_browser(page.resolve().as_uri(), work, size=(width, 1400))
    return json.loads(html_attrs(run.dom)["data-t-boxes"])


def overlap(a, b, tol=0.5):
    return a[0] < b[2] - tol and b[0] < a[2] - tol and a[1] < b[3] - tol and b[1] < a[3] - tol


@pytest.mark.parametrize("width", [1100, 640])
def test_map_figures_layout_as_drawn(scene, tmp_path, width):
    """As drawn by plotly.js: the legend covers no axis title and no tick label, every tick
    label and title lies inside the figure, and the map uses the width it is given."""
    m = analysis.cspace_distance_map(scene.arm, scene.walls, scene.q_start, (4, 5), grid=(12, 12))
    traj = np.tile(scene.q_start, (4, 1))
    maps = analysis.cspace_distance_maps(scene.arm, scene.walls, scene.q_start,
                                         joints=[1, 2, 4, 5], grid=6)
    for fig in (m.figure(trajectory=traj, d_safe=0.01), analysis.maps_figure(maps, trajectory=traj)):
        b = drawn_boxes(fig, tmp_path, width)
        svg = b["svg"]
        assert svg[2] - svg[0] > 0.9 * (width - 20)               # no half-empty page
        assert b["legend"] and b["titles"] and b["ticks"]
        (legend,) = b["legend"]
        for box in b["titles"] + b["ticks"]:
            assert not overlap(box, legend), (box, legend)
            assert svg[0] - 0.5 <= box[0] and box[2] <= svg[2] + 0.5, (box, svg)   # not clipped
            assert svg[1] - 0.5 <= box[1] and box[3] <= svg[3] + 0.5, (box, svg)
        assert svg[1] <= legend[1] and legend[3] <= svg[3] + 0.5


def test_map_draws_planned_paths(scene):
    """``paths=``: each planned joint path's straight segments projected on the map's two
    joints (checked against the segments evaluated here, wrap breaks included) and its
    waypoints marked; labels from a dict; every subplot of maps_figure gets them; bad paths
    are refused naming ``paths``."""
    arm = scene.arm
    m = analysis.cspace_distance_map(arm, scene.walls, scene.q_start, (3, 4), grid=(9, 9))
    qa = scene.q_start.copy()
    qb, qc = qa.copy(), qa.copy()
    qb[3], qb[4] = 2.8, -1.0
    qc[3], qc[4] = 3.6, -2.0                  # past +180 deg: wraps to the map's bottom
    path = np.array([qa, qb, qc])
    fig = m.figure(paths=[path])
    names = [t.name for t in fig.data]
    line = fig.data[names.index("planned path")]
    marks = fig.data[names.index("planned path: waypoints")]
    # the waypoints, in degrees, q5 on x and q4 on y, wrapped into [-180, 180)
    wrap = lambda v: (np.degrees(v) + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(marks.x, wrap(path[:, 4]))
    np.testing.assert_allclose(marks.y, wrap(path[:, 3]))
    assert list(marks.marker.symbol) == ["circle", "circle", "diamond"]
    # the line: every point on one of the straight segments (after unwrapping), one break
    x, y = np.asarray(line.x, dtype=float), np.asarray(line.y, dtype=float)
    assert np.isnan(y).sum() == 1 and np.nanmax(y) <= 180 and np.nanmin(y) >= -180
    ok = np.isfinite(x)
    pts = np.stack([x[ok], y[ok]], axis=1)
    segs = [(np.degrees(path[i, [4, 3]]), np.degrees(path[i + 1, [4, 3]])) for i in range(2)]
    for p in pts:
        best = np.inf
        for a, b in segs:
            for shift in (0.0, 360.0, -360.0):
                q = p + [0.0, shift]
                s = np.clip((q - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
                best = min(best, np.linalg.norm(q - (a + s * (b - a))))
        assert best < 1e-9
    assert len(pts) >= 2 * analysis.maps.PATH_SAMPLES
    # a dict names them; maps_figure draws them on every map
    fig2 = m.figure(paths={"escape 1": path, "escape 2": path[:2]})
    assert {"escape 1", "escape 2"} <= {t.name for t in fig2.data}
    maps = analysis.cspace_distance_maps(arm, scene.walls, scene.q_start, joints=[2, 3, 4], grid=5)
    fig3 = analysis.maps_figure(maps, paths=path)
    assert sum(t.name == "planned path" for t in fig3.data) == len(maps)
    assert sum(t.name == "planned path" and t.showlegend for t in fig3.data) == 1
    for bad, exc in ((np.zeros((3, 4)), ValueError), ("path", TypeError),
                     ([np.full((2, arm.n), np.nan)], ValueError), ([np.zeros((0, arm.n))], ValueError),
                     ([["a"] * arm.n], TypeError)):
        with pytest.raises(exc, match="paths"):
            m.figure(paths=bad)
        with pytest.raises(exc, match="paths"):
            analysis.maps_figure(maps, paths=bad)
