"""Pictures of an escape from a local minimum (issue 21, item 6) and the generic overlays.

Independent truth: forward kinematics written here from the arm's published DH table
(:func:`dh_tip`, no library kernel), the escape records of a real run (a hard scene of
``benchmarks/bench_escape.py``, as ``tests/control/test_escape.py`` builds it), and for the
page, headless chromium (the helpers of ``test_render_browser``): the page's own state on
``<html>`` (``data-ud-overlays``, ``data-ud-escapes``, ``data-ud-escaping``) and its pixels.
"""

import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from test_render_browser import (assert_clean, framed, html_attrs, patch, read_png, run_browser,
                                 scene_region, url)

import uaibot_davinci as ud
from uaibot_davinci.render import Simulation, body_poses, load_scene_data
from uaibot_davinci.render.overlays import TIP_SPACING, tool_path
from uaibot_davinci.render.style import ESCAPE_COLOR

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_escape import hard_scene  # noqa: E402


def dh_tip(arm, q):
    """The tool tip (3,) at q (n,) from the arm's DH table, written out here:
    htm @ htm_base_0 @ prod_i Rz(theta_i) Tz(d_i) Rx(alpha_i) Tx(a_i) @ htm_n_eef."""
    T = arm.htm @ arm.htm_base_0
    for i in range(arm.n):
        th, d = arm.theta[i], arm.d[i]
        if arm.joint_types[i] == 0:
            th = th + q[i]
        else:
            d = d + q[i]
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(arm.alpha[i]), np.sin(arm.alpha[i])
        A = np.array([[ct, -st * ca, st * sa, arm.a[i] * ct],
                      [st, ct * ca, -ct * sa, arm.a[i] * st],
                      [0.0, sa, ca, d],
                      [0.0, 0.0, 0.0, 1.0]])
        T = T @ A
    return (T @ arm.htm_n_eef)[:3, 3]


def dense_tips(arm, path, per_segment=1500):
    """(k, 3) the tip along the straight joint segments of path (m, n), finely sampled."""
    out = [dh_tip(arm, path[0])]
    for a, b in zip(path[:-1], path[1:]):
        out += [dh_tip(arm, a + s * (b - a)) for s in np.linspace(0, 1, per_segment)[1:]]
    return np.array(out)


def assert_polyline_is_the_tip_path(arm, points, path):
    """points (k, 3): the tip at every waypoint in order (first and last exact), at most
    TIP_SPACING between neighbours, and within TIP_SPACING of the true curve both ways."""
    tips = np.array([dh_tip(arm, q) for q in path])
    np.testing.assert_allclose(points[0], tips[0], atol=1e-5)
    np.testing.assert_allclose(points[-1], tips[-1], atol=1e-5)
    where = [int(np.argmin(np.linalg.norm(points - t, axis=1))) for t in tips]
    assert all(np.linalg.norm(points[w] - t) < 1e-5 for w, t in zip(where, tips))
    assert where == sorted(where)
    assert np.max(np.linalg.norm(np.diff(points, axis=0), axis=1)) <= TIP_SPACING + 1e-5
    truth = dense_tips(arm, path)
    assert to_polyline(points, truth).max() < 1e-4        # every drawn point is on the curve
    assert to_polyline(truth, points).max() <= TIP_SPACING  # and the curve near the polyline


def to_polyline(points, line):
    """(k,) distance of each of points (k, 3) to the polyline line (j, 3)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    s = np.einsum("kjc,jc->kj", points[:, None, :] - a[None], ab) / np.maximum(
        np.einsum("jc,jc->j", ab, ab), 1e-300)
    foot = a[None] + np.clip(s, 0, 1)[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - foot, axis=2).min(axis=1)


# --------------------------------------------------------------------------- tool path
def test_tool_path_is_the_tip_along_the_planned_joint_path():
    arm = ud.create_davinci().arms[1]
    q0 = arm.q0.copy()
    q1, q2 = q0.copy(), q0.copy()
    q1[4] -= 1.2
    q1[5:8] += 0.3                     # the coupled joints follow their leader
    q2[[2, 3]] += [0.4, -0.8]
    path = np.array([q0, q1, q2])
    points, Q = tool_path(arm, path)
    np.testing.assert_allclose(points, [dh_tip(arm, q) for q in Q], atol=1e-9)
    assert_polyline_is_the_tip_path(arm, points, path)
    # the sampled configurations lie on the segments, waypoints included
    for q in path:
        assert np.isclose(Q, q, atol=1e-12).all(axis=1).any()
    # one waypoint: one point
    p1, _ = tool_path(arm, path[:1])
    np.testing.assert_allclose(p1, [dh_tip(arm, q0)], atol=1e-9)
    with pytest.raises(ValueError, match="path"):
        tool_path(arm, np.zeros((3, arm.n + 1)))
    with pytest.raises(ValueError, match="spacing"):
        tool_path(arm, path, spacing=0.0)


# ------------------------------------------------------------------ a real escape
@pytest.fixture(scope="module")
def escaped(tmp_path_factory):
    """A hard scene where the bare controller stalls (bench_escape's seed 2) run with the
    escape on, and its page (recorded with and without the escapes drawn)."""
    scene, q_goal = hard_scene(2)
    target = scene.arm.fkm(q_goal)
    res = ud.QPController(scene.arm, target=target, obstacles=scene.walls,
                          chest=scene.chest).run(scene.q_start)
    assert res.status == "converged" and any(e.success for e in res.escapes), repr(res)
    out = tmp_path_factory.mktemp("escape_pages")
    pages = {}
    for name, draw in (("escape", True), ("plain", False)):
        sim = Simulation([scene.davinci, *scene.walls, ud.Frame(target, name="target")],
                         title=name)
        sim.record(res, escapes=draw)
        pages[name] = sim.save(out / f"{name}.html")
    return SimpleNamespace(scene=scene, res=res, pages=pages, work=out / "runs")


def test_recorded_escape_draws_the_planned_tool_tip_path(escaped):
    arm, res = escaped.scene.arm, escaped.res
    data = load_scene_data(escaped.pages["escape"])
    ov = data["overlays"]
    found = [e for e in res.escapes if e.success]
    paths = [p for p in ov["paths"] if p["kind"] == "escape"]
    assert len(paths) == len(found)
    for p, e in zip(paths, found):
        assert p["color"] == ESCAPE_COLOR and p["n"] == len(p["points"])
        assert_polyline_is_the_tip_path(arm, p["points"].astype(np.float64), e.path)
    waypoints = [p for p in ov["points"] if p["kind"] == "waypoints"]
    for w, e in zip(waypoints, found):
        np.testing.assert_allclose(w["points"], [dh_tip(arm, q) for q in e.path], atol=1e-5)
    # the marks: from the escape's start to its hand-back, in page frames
    t = data["t"]
    assert len(ov["escapes"]) == len(res.escapes)
    for mark, e in zip(ov["escapes"], res.escapes):
        assert mark["success"] == e.success and mark["reached"] == e.reached
        assert mark["t0"] == pytest.approx(e.t) and t[mark["f0"]] == pytest.approx(e.t)
        if e.success and e.end_step >= 0:
            assert mark["t1"] == pytest.approx(res.t[e.end_step] + res.dt)
            assert mark["f0"] < mark["f1"]
        assert ("goal reached" in mark["text"]) == e.reached
    assert ov["escapes"][-1]["reached"]
    # recorded with escapes=False: no overlays at all
    assert load_scene_data(escaped.pages["plain"])["overlays"] is None


def test_escape_page_in_the_browser(escaped):
    """The page draws the path (a hairline and a tube), marks each escape under the slider
    (its span in the slider's pixels, in order), and the readout says "escaping" inside the
    span and not before it; the cyan of the path is on screen, and absent without it."""
    data = load_scene_data(escaped.pages["escape"])
    marks = data["overlays"]["escapes"]
    inside = next(m for m in marks if m["success"])
    mid = (inside["f0"] + inside["f1"]) // 2
    work = escaped.work
    run = run_browser(url(escaped.pages["escape"], f"#frame={mid}"), work)
    attrs = assert_clean(run)
    ov = json.loads(attrs["data-ud-overlays"])
    drawn = [p for p in ov["paths"] if p["kind"] == "escape"]
    assert drawn and all(p["meshes"] == 2 and p["n"] >= 2 for p in drawn)
    bars = json.loads(attrs["data-ud-escapes"])
    assert [(b["f0"], b["f1"]) for b in bars] == [(m["f0"], m["f1"]) for m in marks]
    assert all(b["x0"] < b["x1"] and b["shown"] for b in bars)
    assert [b["x0"] for b in bars] == sorted(b["x0"] for b in bars)
    assert attrs["data-ud-escaping"] == str(inside["index"])
    assert "escaping" in attrs["data-ud-readout"]
    before = html_attrs(run_browser(url(escaped.pages["escape"], "#frame=0"), work).dom)
    assert before["data-ud-escaping"] == "" and "escaping" not in before["data-ud-readout"]
    assert "escapes: 1" in before["data-ud-readout"] or "escapes:" in before["data-ud-readout"]
    plain = html_attrs(run_browser(url(escaped.pages["plain"], f"#frame={mid}"), work).dom)
    assert "data-ud-overlays" not in plain and "data-ud-escapes" not in plain
    # pixels: the path's flat cyan in the 3-D view (legend closed at this size, bar cut off)
    cyan = np.array([int(ESCAPE_COLOR[i:i + 2], 16) for i in (1, 3, 5)])
    counts = {}
    for name in ("escape", "plain"):
        shot = work / f"{name}.png"
        assert_clean(run_browser(url(escaped.pages[name], f"#frame={mid}"), work, screenshot=shot))
        view = scene_region(read_png(shot))
        counts[name] = int((np.abs(view - cyan).sum(axis=2) < 30).sum())
    assert counts["escape"] > 20 and counts["plain"] < 3, counts


def test_escape_bars_click_and_hide(escaped):
    """In an 800 x 560 view: each bar lies over the slider's track, in proportion to its
    frames; a click on a bar goes to its escape's start; the layer switch hides the path
    and the bars."""
    marks = load_scene_data(escaped.pages["escape"])["overlays"]["escapes"]
    script = """
      function note(name, value) { doc.documentElement.setAttribute('data-t-' + name, String(value)); }
      var html = doc.documentElement;
      note('bars', html.getAttribute('data-ud-escapes'));
      var bars = doc.querySelectorAll('.ud-esc');
      bars[bars.length - 1].click(); note('after-click', html.getAttribute('data-ud-frame'));
      doc.getElementById('ud-show-overlays').click();
      note('hidden', html.getAttribute('data-ud-escapes'));
      note('visible', v.overlays.visible);
    """
    host = framed(escaped.pages["escape"], (800, 560), frame=0, script=script)
    attrs = assert_clean(run_browser(url(host), escaped.work))
    bars = json.loads(attrs["data-t-bars"])
    slider = json.loads(attrs["data-ud-layout"])["controls"][3]     # play, prev, next, slider
    n = len(load_scene_data(escaped.pages["escape"])["t"])
    for b in bars:
        assert slider[0] <= b["x0"] <= b["x1"] <= slider[2] + 4
        frac = (b["x0"] - slider[0] - 8) / (slider[2] - slider[0] - 16)
        assert frac == pytest.approx(b["f0"] / (n - 1), abs=0.01)
    assert attrs["data-t-after-click"] == str(marks[-1]["f0"])
    assert not any(b["shown"] for b in json.loads(attrs["data-t-hidden"]))
    assert attrs["data-t-visible"] == "false"


def test_escape_records_read_by_their_fields():
    """Any object with the fields draws: a failed escape is a mark of no length and no path;
    one still running when the run ended spans to the run's end; the readout's text says so."""
    arm = ud.create_davinci().arms[1]
    T = 50
    q = np.tile(arm.q0, (T, 1))
    q[:, 4] += np.linspace(0, 0.5, T)
    path = np.array([q[30], q[30] + 0.1])
    path[:, [0, 8]] = q[30, [0, 8]]
    fail = SimpleNamespace(t=0.3, why="still", success=False, reason="no path within budget",
                           plan_time=0.25, nodes=400, path=np.zeros((0, arm.n)), end_step=-1,
                           followed=False, reached=False)
    run = SimpleNamespace(t=0.93, why="still", success=True, reason="", plan_time=0.01, nodes=7,
                          path=path, end_step=-1, followed=False, reached=False)
    res = SimpleNamespace(arm=arm, t=np.arange(T) * 0.03, q=q, dt=0.03, escapes=[fail, run])
    sim = Simulation([arm])
    sim.record(res, t_offset=1.0)
    ov = load_scene_data(sim.to_html())["overlays"]
    a, b = ov["escapes"]
    assert not a["success"] and a["t1"] == a["t0"] == pytest.approx(1.3) and a["path"] == -1
    assert "no path" in a["text"] and "400 nodes" in a["text"]
    assert b["t0"] == pytest.approx(1.93) and b["t1"] == pytest.approx(1.0 + res.t[-1])
    assert b["path"] == 0 and "goal not reached" in b["text"]
    assert [p["kind"] for p in ov["paths"]] == ["escape"]
    with pytest.raises(TypeError, match="escapes"):
        sim.record(res, escapes="yes")
    # several arms (a MultiRunResult's runs): each arm's escapes under its own label
    davinci = ud.create_davinci()
    a0, a1 = davinci.arms[0], davinci.arms[1]
    runs = [SimpleNamespace(arm=a0, t=res.t, q=np.tile(a0.q0, (T, 1)), dt=0.03, escapes=[fail]),
            SimpleNamespace(arm=a1, t=res.t, q=q, dt=0.03, escapes=[run])]
    cart = Simulation([davinci], highlight=False)
    cart.record(SimpleNamespace(runs=runs, min_dist_arms={}))
    marks = load_scene_data(cart.to_html())["overlays"]["escapes"]
    assert [(m["arm"], m["success"]) for m in marks] == [(a0.name, False), (a1.name, True)]
    assert marks[1]["text"].startswith(f"escape 1 of {a1.name}")


# ------------------------------------------------------------------ add_path / add_points
def test_add_path_and_points_round_trip_and_are_validated():
    arm = ud.create_davinci().arms[1]
    sim = Simulation([arm])
    line = np.array([[0.0, 0.0, 1.0], [0.1, 0.2, 1.1], [0.3, 0.1, 1.2]])
    assert sim.add_path(line, "#ff00aa", width=0.01, name="measured") is sim
    sim.add_path(line[:2], width=0, name="hairline")
    sim.add_points([0.5, 0.5, 0.9], "steelblue", 0.03, name="port")
    sim.add_points(line, size=0.01)
    ov = load_scene_data(sim.to_html())["overlays"]
    np.testing.assert_allclose(ov["paths"][0]["points"], line, atol=1e-6)
    assert (ov["paths"][0]["color"], ov["paths"][0]["width"], ov["paths"][0]["name"]) == \
        ("#ff00aa", 0.01, "measured")
    assert ov["paths"][1]["width"] == 0.0 and ov["paths"][1]["color"] == ESCAPE_COLOR
    np.testing.assert_allclose(ov["points"][0]["points"], [[0.5, 0.5, 0.9]], atol=1e-6)
    assert ov["points"][0]["size"] == 0.03 and ov["points"][0]["color"] == "steelblue"
    assert ov["points"][1]["n"] == 3 and ov["escapes"] == []
    bad = [
        (lambda: sim.add_path(line[:1]), ValueError, "points"),          # a path needs 2
        (lambda: sim.add_path(line[:, :2]), ValueError, "points"),
        (lambda: sim.add_path([[0, 0, np.nan], [1, 1, 1]]), ValueError, "points"),
        (lambda: sim.add_path("abc"), (TypeError, ValueError), "points"),
        (lambda: sim.add_path(line, 5), TypeError, "color"),
        (lambda: sim.add_path(line, "notacolour"), ValueError, "color"),
        (lambda: sim.add_path(line, width=-0.01), ValueError, "width"),
        (lambda: sim.add_path(line, width="1"), TypeError, "width"),
        (lambda: sim.add_path(line, width=False), TypeError, "width"),
        (lambda: sim.add_path(line, name=3), TypeError, "name"),
        (lambda: sim.add_points(np.zeros((2, 4))), ValueError, "points"),
        (lambda: sim.add_points(np.zeros((0, 3))), ValueError, "points"),
        (lambda: sim.add_points(line, size=0), ValueError, "size"),
        (lambda: sim.add_points(line, size=np.inf), ValueError, "size"),
        (lambda: sim.add_points(line, size=True), TypeError, "size"),
    ]
    for call, exc, word in bad:
        with pytest.raises(exc, match=word):
            call()
    assert len(load_scene_data(sim.to_html())["overlays"]["paths"]) == 2   # nothing half-added


def test_added_overlays_in_the_browser(tmp_path):
    """Markers and a user path on the page: listed with their names and sizes, and their
    colours in the view."""
    davinci = ud.create_davinci()
    sim = Simulation([davinci], highlight=False)
    tip = davinci.arms[1].fkm(davinci.arms[1].q0)[:3, 3]
    sim.add_points(tip + np.array([[0.15, 0, 0], [0, 0.15, 0]]), "#ff00ff", 0.06, name="ports")
    sim.add_path(tip + np.array([[0, 0, 0], [0.3, 0.3, 0.0]]), "#00ff00", width=0.02, name="line")
    page = sim.save(tmp_path / "ov.html")
    run = run_browser(url(page), tmp_path / "runs")
    ov = json.loads(assert_clean(run)["data-ud-overlays"])
    assert [(p["name"], p["n"]) for p in ov["points"]] == [("ports", 2)]
    assert [(p["name"], p["n"], p["meshes"]) for p in ov["paths"]] == [("line", 2, 2)]
    shot = tmp_path / "ov.png"
    assert_clean(run_browser(url(page), tmp_path / "runs", screenshot=shot))
    view = scene_region(read_png(shot))
    green = (view[..., 1] > 200) & (view[..., 0] < 60) & (view[..., 2] < 60)
    magenta = (view[..., 0] > 150) & (view[..., 2] > 150) & (view[..., 1] < 90)
    assert green.sum() > 30 and magenta.sum() > 30, (green.sum(), magenta.sum())


# ------------------------------------------------------------------ show_rcm
def test_show_rcm_moves_with_each_arm():
    """The remote centre ball is at arm.rcm(q) in every frame (moving with the recorded
    arm, still for the others); the shaft body lies along arm.shaft_line(q) and ends at the
    tip's point of the line; the legend's names say the thesis model's centre is nominal."""
    davinci = ud.create_davinci()
    arm = davinci.arms[1]
    T = 12
    q = np.tile(arm.q0, (T, 1))
    q[:, 4] += np.linspace(0, 0.6, T)
    q[:, 8] += np.linspace(0, 0.05, T)          # insertion: the tip slides along the shaft
    sim = Simulation([davinci], show_rcm=True, highlight=False)
    sim.record(SimpleNamespace(arm=arm, t=np.arange(T) * 0.1, q=q))
    data = load_scene_data(sim.to_html())
    rcm = [i for i, b in enumerate(data["bodies"]) if b["r"] == "rcm"]
    shaft = [i for i, b in enumerate(data["bodies"]) if b["r"] == "shaft"]
    assert len(rcm) == len(shaft) == len(davinci.arms)
    own = {data["bodies"][i]["own"]: i for i in rcm}
    P = body_poses(data, own[arm.name])
    np.testing.assert_allclose(P[:, :3, 3], [arm.rcm(qk)[:3, 3] for qk in q], atol=1e-6)
    assert np.ptp(P[:, :3, 3], axis=0).max() > 0.01
    other = davinci.arms[0]
    Po = body_poses(data, own[other.name])
    np.testing.assert_allclose(Po[:, :3, 3], np.tile(other.rcm(other.q0)[:3, 3], (T, 1)), atol=1e-6)
    assert all("nominal" in data["bodies"][i]["n"] for i in rcm)     # no thesis arm has an RCM
    (s,) = [i for i in shaft if data["bodies"][i]["own"] == arm.name]
    S, length = body_poses(data, s), data["bodies"][s]["s"][2]
    for k in range(T):
        p, d = arm.shaft_line(q[k])
        z, c = S[k, :3, 2], S[k, :3, 3]
        assert abs(abs(z @ d) - 1.0) < 1e-6                           # along the shaft
        off = (c - p) - ((c - p) @ d) * d
        assert np.linalg.norm(off) < 1e-5                              # on its line
        tip = arm.fkm(q[k])[:3, 3]
        np.testing.assert_allclose(c + 0.5 * length * z, p + ((tip - p) @ d) * d, atol=1e-5)
    with pytest.raises(TypeError, match="show_rcm"):
        Simulation([davinci], show_rcm="yes")


def test_remote_centre_on_screen(tmp_path):
    """In the browser, the pixels where the page's own camera projects arm.rcm(q) are the
    white of the remote-centre ball (drawn on top of the links), and not without show_rcm."""
    davinci = ud.create_davinci()
    arm = davinci.arms[1]
    q = arm.q0.copy()
    q[8] += 0.08
    r = arm.rcm(q)[:3, 3]
    script = f"doc.documentElement.setAttribute('data-t-px', JSON.stringify(v.project({r.tolist()})));"
    shots = {}
    for show in (True, False):
        sim = Simulation([davinci], show_rcm=show, highlight=False,
                         camera=(r + np.array([0.35, -0.4, 0.25]), r))
        sim.add_frame(0.0, arm, q)
        host = framed(sim.save(tmp_path / f"rcm-{show}.html"), (640, 480), script=script)
        attrs = assert_clean(run_browser(url(host), tmp_path / "runs"))
        x, y = json.loads(attrs["data-t-px"])
        shot = tmp_path / f"rcm-{show}.png"
        run_browser(url(host), tmp_path / "runs", screenshot=shot)
        shots[show] = patch(read_png(shot), x, y, r=1).astype(int)
    assert (shots[True] > 235).all(), shots[True]
    assert not (shots[False] > 235).all(), shots[False]
