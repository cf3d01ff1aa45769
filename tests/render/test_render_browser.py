"""The saved pages in a real browser: Debian's headless chromium with all network blocked.

How it works (no browser-automation package needed):

- every run gets a fresh ``--user-data-dir``, ``--proxy-server=127.0.0.1:9`` (nothing listens
  there: any http(s) request fails) and ``--log-net-log``; a request the *page* made shows up
  in the net log with the page's origin as initiator (``"null"`` for a file), while the
  browser's own background calls (update / time / account checks) carry the initiator
  ``"not an origin"`` and are ignored. Any page request other than file: / data: / blob: is a
  failure; ``test_url_meshes_fall_back_offline`` checks that the detector does see requests.
- ``--dump-dom --virtual-time-budget=5000`` runs the scripts and prints the DOM: the page
  records every script error (window.onerror, unhandled rejections, console.error) in
  ``data-ud-errors`` on ``<html>``, its state in ``data-ud-status`` and the number of
  resource-timing entries in ``data-ud-resources``; chromium's stderr (``--enable-logging``)
  must not hold an "Uncaught" console line either.
- ``--screenshot`` of ``page.html#frame=N`` (the page shows frame N, paused) gives PNGs,
  decoded here with zlib + numpy, to check that the picture is not blank, that the first and
  last frames differ, and that embedded meshes change the picture.
- the pages the CLI writes (``uaibot-davinci thesis`` and ``four-arms``): at the frame where
  the run without collision rows is deepest in a wall (found from the distances the
  controller recorded, not from the page) red is on screen, at frame 0 none is; the pixel
  under the closest pair's witness point (projected to the screen by the page's own camera,
  ``data-ud-closest``) is red, or amber for a pair just closer than d_safe; the readout
  prints the closest distance; at 460 x 400 the control bar is one row on screen and the
  robot is not covered; every button, key and layer switch does what it says.
- pixel positions: ``--dump-dom`` lays a page out at a smaller window than ``--screenshot``
  shows it (chromium's headless window), so the tests that compare a projected point with a
  pixel show the page in a fixed-size iframe (:func:`framed`) in both runs.

chromium is required (the tests are skipped without it, and fail in CI): install it with
``apt-get install -y chromium`` (``.ci/run`` does).
"""

import json
import re
import shutil
import struct
import subprocess
import tempfile
import zlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from _requirements import missing

import uaibot_davinci as ud
from uaibot_davinci.render import Frame, Simulation, result_figures, save_figures
from uaibot_davinci.render._encoding import unb64

WIDTH, HEIGHT = 640, 480
BACKGROUND = np.array([0xF4, 0xF5, 0xF7])
BROWSER_INTERNAL = "not an origin"


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    missing("chromium not found: the browser tests need it (apt-get install -y chromium; "
            ".ci/run installs it)")


def run_browser(url: str, work: Path, *, screenshot: Path | None = None,
                size: tuple[int, int] = (WIDTH, HEIGHT)) -> SimpleNamespace:
    """One headless chromium run with the network blocked; returns dom, stderr, page requests."""
    work.mkdir(parents=True, exist_ok=True)
    profile = Path(tempfile.mkdtemp(prefix="profile-", dir=work))
    netlog = work / f"net-{len(list(work.glob('net-*.json')))}.json"
    args = [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader", "--no-first-run", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--disable-extensions",
            "--proxy-server=127.0.0.1:9", "--proxy-bypass-list=<-loopback>",
            f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
            "--hide-scrollbars", "--virtual-time-budget=5000", f"--log-net-log={netlog}",
            "--enable-logging=stderr", "--v=0"]
    args += [f"--screenshot={screenshot}"] if screenshot is not None else ["--dump-dom"]
    proc = subprocess.run(args + [url], capture_output=True, text=True, timeout=90)
    shutil.rmtree(profile, ignore_errors=True)
    assert proc.returncode == 0, f"chromium failed ({proc.returncode}): {proc.stderr[-2000:]}"
    if screenshot is not None:
        assert screenshot.is_file(), f"no screenshot written: {proc.stderr[-2000:]}"
    return SimpleNamespace(dom=proc.stdout, stderr=proc.stderr, requests=page_requests(netlog),
                           console=[line for line in proc.stderr.splitlines() if ":CONSOLE" in line])


def page_requests(netlog: Path) -> list[tuple[str, str]]:
    """(initiator, url) of every URL request the page started (browser-internal ones left out)."""
    log = json.loads(netlog.read_text())
    start = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    out = []
    for e in log["events"]:
        p = e.get("params") or {}
        if e["type"] == start and "url" in p and p.get("initiator") != BROWSER_INTERNAL:
            out.append((p.get("initiator", ""), p["url"]))
    return out


def html_attrs(dom: str) -> dict[str, str]:
    m = re.search(r"<html([^>]*)>", dom)
    assert m is not None, f"no <html> element in the dumped DOM: {dom[:300]!r}"
    return {k: v.replace("&quot;", '"').replace("&amp;", "&")
            for k, v in re.findall(r'([\w-]+)="([^"]*)"', m.group(1))}


def read_png(path: Path) -> np.ndarray:
    """(h, w, 3) uint8 from an 8-bit RGB / RGBA non-interlaced PNG (what chromium writes)."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat = 8, b""
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        if kind == b"IHDR":
            w, h, depth, color, _, _, interlace = struct.unpack(">IIBBBBB", data[pos + 8:pos + 21])
        elif kind == b"IDAT":
            idat += data[pos + 8:pos + 8 + n]
        pos += 12 + n
    assert depth == 8 and color in (2, 6) and interlace == 0, "unsupported PNG layout"
    bpp = 3 if color == 2 else 4
    stride = w * bpp
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, stride + 1)
    img = np.zeros((h, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.int32)
    for y in range(h):
        f, line = raw[y, 0], raw[y, 1:].astype(np.int32)
        if f == 0:
            cur = line
        elif f == 1:  # sub: running sum per channel
            cur = np.cumsum(line.reshape(w, bpp), axis=0).reshape(-1) % 256
        elif f == 2:  # up
            cur = (line + prev) % 256
        else:  # average / paeth: sequential along the row
            cur = line.copy()
            for x in range(stride):
                a = int(cur[x - bpp]) if x >= bpp else 0
                b = int(prev[x])
                if f == 3:
                    cur[x] = (cur[x] + (a + b) // 2) % 256
                else:
                    c = int(prev[x - bpp]) if x >= bpp else 0
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                    cur[x] = (cur[x] + pred) % 256
        img[y] = cur
        prev = cur
    return img.reshape(h, w, bpp)[:, :, :3]


def scene_region(img: np.ndarray) -> np.ndarray:
    """The 3-D view without the title line and the control bar (which shows the time)."""
    h = img.shape[0]
    return img[int(0.08 * h):int(0.78 * h)].astype(np.int32)


def changed_fraction(a: np.ndarray, b: np.ndarray, tol: int = 24) -> float:
    return float(np.mean(np.abs(scene_region(a) - scene_region(b)).sum(axis=2) > tol))


def assert_clean(run: SimpleNamespace, *, allow_requests: bool = False) -> dict[str, str]:
    uncaught = [c for c in run.console if "Uncaught" in c]
    assert not uncaught, f"uncaught JavaScript errors: {uncaught}"
    if not allow_requests:
        bad = [(i, u) for i, u in run.requests if not u.startswith(("file:", "data:", "blob:"))]
        assert not bad, f"the page attempted network requests: {bad[:5]}"
    if not run.dom:
        return {}
    attrs = html_attrs(run.dom)
    assert json.loads(attrs.get("data-ud-errors", "null")) == [], attrs.get("data-ud-errors")
    assert attrs.get("data-ud-status") == "ready", attrs
    return attrs


# ------------------------------------------------------------------------- pages
@pytest.fixture(scope="module")
def pages(tmp_path_factory, mesh_dir):
    """The thesis-sized case (790 frames, four arms, one moving) as primitives, embedded meshes
    and URL meshes, plus the figures file."""
    out = tmp_path_factory.mktemp("render_browser")
    davinci = ud.create_davinci()
    arm = davinci.arms[1]
    n_steps = 790
    q = np.tile(arm.q0, (n_steps, 1))
    act = arm.active_joints
    s = np.linspace(0.0, 1.0, n_steps)[:, None]
    goal = np.clip(arm.q0[act] + 0.7, arm.joint_limits[act, 0], arm.joint_limits[act, 1])
    q[:, act] = (1 - s) * arm.q0[act] + s * goal
    res = SimpleNamespace(arm=arm, t=np.arange(n_steps) * 0.03, q=q)
    r = ud.roty(-np.pi / 2)
    walls = [ud.Box(ud.trn([-0.3, 0.5, 0.8]) @ r, 0.05, 0.2, 1.4),
             ud.Box(ud.trn([-0.9, 0.75, 0.8]) @ r, 0.05, 0.6, 0.2)]
    target = Frame(ud.trn([-0.5, 0.7, 0.7]) @ ud.rotx(np.deg2rad(130)), name="target")
    witness = [(arm.fkm(qk)[:3, 3][None], np.array([[-0.3, 0.5, 0.8]])) for qk in q]
    paths = {}
    for name, kw in (("prims", {}), ("meshes", {"meshes": mesh_dir}), ("url", {"meshes": "url"})):
        sim = Simulation([davinci, *walls, target], autoplay=True, **kw)
        sim.record(res, witness=witness if name == "prims" else None)
        paths[name] = sim.save(out / f"{name}.html")
    t = res.t
    fake = SimpleNamespace(arm=arm, t=t, q=q, qdot=np.gradient(q, t, axis=0),
                           r=np.exp(-t)[:, None] * np.ones((1, 6)) * 0.1,
                           min_dist_external=0.02 + 0.01 * t, min_dist_self=0.3 + 0 * t,
                           d_safe=0.01, n_rows=np.full(n_steps, 121),
                           build_time=np.full(n_steps, 0.3), solve_time=np.full(n_steps, 0.002))
    paths["figures"] = save_figures(result_figures(fake), out / "plots.html")
    paths["work"] = out / "runs"
    return paths


def url(path: Path, frag: str = "") -> str:
    return path.resolve().as_uri() + frag


def test_viewer_runs_offline_without_errors(pages):
    run = run_browser(url(pages["prims"], "#frame=0"), pages["work"])
    attrs = assert_clean(run)
    assert attrs["data-ud-resources"] == "0"   # the page itself saw no resource loads
    assert attrs["data-ud-frame"] == "0" and attrs["data-ud-rendered"] == "0"
    assert int(attrs["data-ud-bodies"]) > 120


def test_picture_not_blank_and_changes_between_first_and_last_frame(pages):
    work = pages["work"]
    first = run_browser(url(pages["prims"], "#frame=0"), work, screenshot=work / "first.png")
    last = run_browser(url(pages["prims"], "#frame=last"), work, screenshot=work / "last.png")
    assert_clean(first)
    assert_clean(last)
    a, b = read_png(work / "first.png"), read_png(work / "last.png")
    assert a.shape == (HEIGHT, WIDTH, 3)
    view = scene_region(a)
    not_background = np.abs(view - BACKGROUND).sum(axis=2) > 40
    assert not_background.mean() > 0.03, f"the 3-D view looks blank ({not_background.mean():.4f})"
    assert len(np.unique(view.reshape(-1, 3), axis=0)) > 50  # shaded bodies, not a flat fill
    frac = changed_fraction(a, b)
    assert frac > 0.002, f"first and last frame look the same ({frac:.5f} of pixels changed)"


def test_embedded_meshes_change_the_picture(pages):
    work = pages["work"]
    dom = run_browser(url(pages["meshes"], "#frame=0"), work)
    attrs = assert_clean(dom)
    assert attrs["data-ud-meshes"] == "45/0/45"
    assert attrs["data-ud-resources"] == "0"
    shot = run_browser(url(pages["meshes"], "#frame=0"), work, screenshot=work / "meshes.png")
    assert_clean(shot)
    prims = work / "first.png"
    if not prims.exists():
        assert_clean(run_browser(url(pages["prims"], "#frame=0"), work, screenshot=prims))
    frac = changed_fraction(read_png(prims), read_png(work / "meshes.png"))
    assert frac > 0.01, f"meshes and primitives look the same ({frac:.5f} of pixels changed)"


def test_url_meshes_fall_back_offline(pages):
    """Online meshes: offline every fetch fails, the page keeps the primitives, no error.
    This is also the positive control of the request detector used by the other tests."""
    run = run_browser(url(pages["url"], "#frame=0"), pages["work"])
    attrs = assert_clean(run, allow_requests=True)
    assert attrs["data-ud-meshes"] == "0/45/45"
    # and the page says so, visibly (not only in the console)
    assert "45 of 45 meshes could not be loaded from their URLs" in attrs["data-ud-note"]
    note = re.search(r'<div id="ud-note"[^>]*>', run.dom).group(0)
    assert "display: block" in note, note
    fetched = {u for _, u in run.requests}
    assert len(fetched) == 45 and all(u.startswith("https://") and u.endswith(".obj") for u in fetched)


def test_figures_page_runs_offline(pages):
    run = run_browser(url(pages["figures"]), pages["work"])
    attrs = assert_clean(run)
    assert attrs["data-ud-figures"] == "6"
    assert attrs["data-ud-resources"] == "0"
    assert "main-svg" in run.dom  # plotly drew its SVG


def test_jupyter_iframe_srcdoc_renders(pages, tmp_path):
    """What a notebook shows: the _repr_html_ iframe (srcdoc) inside a host page."""
    davinci = ud.create_davinci()
    sim = Simulation([davinci], autoplay=False, height=HEIGHT - 20)
    host = tmp_path / "notebook.html"
    host.write_text("<!DOCTYPE html><html><body style='margin:0;background:#fff'>"
                    + sim._repr_html_() + "</body></html>")
    shot = tmp_path / "notebook.png"
    run = run_browser(url(host), pages["work"], screenshot=shot)
    assert_clean(run)
    view = scene_region(read_png(shot))
    assert (np.abs(view - BACKGROUND).sum(axis=2) > 40).mean() > 0.03, "the iframe shows nothing"



# ------------------------------------------------------------ what the pages explain
def is_red(img: np.ndarray) -> np.ndarray:
    """Pixels of the penetration red (#e0101a, shaded or blended over the background)."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return (r > 150) & (g < 90) & (b < 90) & (r - g > 100)


def is_amber(img: np.ndarray) -> np.ndarray:
    """Pixels of the d_safe amber (#ffb000, shaded)."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return (r > 180) & (g > 110) & (g < 215) & (b < 70) & (r - g > 30)


def closest_px(attrs: dict[str, str]) -> list[tuple[float, float, float]]:
    """data-ud-closest: per recorded arm (distance m, x px, y px) of the robot-side point."""
    out = []
    for part in attrs["data-ud-closest"].split(";"):
        d, xy = part.split("@")
        x, y = xy.split(",")
        out.append((float(d), float(x), float(y)))
    return out


def patch(img: np.ndarray, x: float, y: float, r: int = 2) -> np.ndarray:
    xi, yi = int(round(x)), int(round(y))
    return img[max(0, yi - r):yi + r + 1, max(0, xi - r):xi + r + 1]


def framed(page: Path, size: tuple[int, int], *, frame: int | None = None,
           view: str | None = None, script: str = "") -> Path:
    """A host page showing ``page`` in an iframe of exactly ``size`` CSS px at the top left.

    Headless chromium lays a page out at its own window size first (``--dump-dom``: 640 x 337
    for 640 x 480, at least 500 px wide) and resizes only for ``--screenshot``; inside a
    fixed-size iframe the viewer sees the same viewport in both runs, so that a point it
    projects (``data-ud-closest``) lands on the same pixel of the screenshot. The iframe's
    attributes (state, errors, layout) are copied to the host's ``<html>`` once it is ready;
    ``frame`` / ``view`` are set through the viewer's hooks (what ``#frame=`` / ``#view=`` do);
    ``script`` runs next, with ``v`` (the viewer's hooks), ``doc`` (the iframe's document) and
    ``win`` (its window) defined.
    """
    import html as html_lib

    w, h = size
    host = page.with_name(f"{page.stem}-{w}x{h}-{frame}-{view}-{abs(hash(script))}.html")
    steps = (f"v.showFrame({frame}); v.pause();" if frame is not None else "") + \
        (f"v.view({json.dumps(view)});" if view else "") + \
        "var doc = f.contentDocument, win = f.contentWindow;" + script
    host.write_text(
        "<!DOCTYPE html><html><body style='margin:0;overflow:hidden;background:#fff'>"
        f"<iframe id='f' style='position:absolute;left:0;top:0;width:{w}px;height:{h}px;border:0' "
        f"srcdoc=\"{html_lib.escape(page.read_text(encoding='utf-8'), quote=True)}\"></iframe>"
        "<script>var f = document.getElementById('f');"
        "function copy() { var d = f.contentDocument && f.contentDocument.documentElement;"
        " if (!d || d.getAttribute('data-ud-status') !== 'ready') return setTimeout(copy, 50);"
        f" var v = f.contentWindow.udViewer; {steps}"
        " setTimeout(function () { for (var i = 0; i < d.attributes.length; i++)"
        "  document.documentElement.setAttribute(d.attributes[i].name, d.attributes[i].value); }, 300); }"
        "copy();</script></body></html>", encoding="utf-8")
    return host


@pytest.fixture(scope="module")
def cli_pages(tmp_path_factory):
    """The pages of 'uaibot-davinci thesis' (both runs) and of a short 'four-arms' run."""
    from uaibot_davinci.cli import main

    out = tmp_path_factory.mktemp("cli_pages")
    assert main(["thesis", "--out", str(out / "thesis"), "--quiet"]) == 0
    assert main(["four-arms", "--out", str(out / "four"), "--max-steps", "40"]) == 0
    return out


def recorded_wall_distance() -> np.ndarray:
    """The truth for the no-collision-rows page: the controller's recorded wall distance."""
    from uaibot_davinci.control import QPController
    from uaibot_davinci.scenes import thesis

    scene = thesis()
    res = QPController(scene.arm, target=scene.target, obstacles=scene.walls, chest=scene.chest,
                       external=False, chest_rows=False, self_collision=False
                       ).run(scene.q_start, max_steps=790)
    return res.min_dist_external


def test_cli_pages_offline_paused_at_step_0(cli_pages):
    for page in ("thesis/all_rows", "thesis/no_collision_rows", "four/arm_rows", "four/no_arm_rows"):
        run = run_browser(url(cli_pages / page / "animation.html"), cli_pages / "runs")
        attrs = assert_clean(run)                     # no request, no script error
        assert attrs["data-ud-resources"] == "0"
        assert attrs["data-ud-frame"] == "0" and attrs["data-ud-playing"] == "0", page
        assert attrs["data-ud-red"] == "0", page      # nothing in penetration at the start
        assert "closest:" in run.dom and "task error:" in run.dom
        title = re.search(r"<title>(.*?)</title>", run.dom).group(1)
        assert page.split("/")[1] in title, title     # each run its own title


def test_penetration_is_red_where_the_distance_says(cli_pages):
    """The run without collision rows, deepest in a wall: red around the witness point, the
    readout's closest wall distance is the recorded one; frame 0: no red anywhere."""
    page = cli_pages / "thesis" / "no_collision_rows" / "animation.html"
    work = cli_pages / "runs"
    wall = recorded_wall_distance()
    inside = np.flatnonzero(wall < 0)
    assert 0.4 < 0.03 * inside[0] < 0.5 and 1.85 < 0.03 * inside[-1] < 1.95   # 0.48 .. 1.92 s
    k = int(np.argmin(wall))
    host = framed(page, (WIDTH, HEIGHT), frame=k)
    attrs = assert_clean(run_browser(url(host), work))
    assert attrs["data-ud-frame"] == str(k) and int(attrs["data-ud-red"]) >= 2
    assert f"obstacles {1000 * wall[k]:.1f} mm" in attrs["data-ud-readout"]   # "-115.0 mm"
    (d, x, y), = closest_px(attrs)
    assert abs(d - wall[k]) < 1e-4
    shot = run_browser(url(host), work, screenshot=work / "inside.png")
    assert_clean(shot)
    img = read_png(work / "inside.png")
    view = scene_region(img)
    assert is_red(view).mean() > 0.005, f"too little red on screen ({is_red(view).mean():.4f})"
    assert 0 <= x < WIDTH and 0 <= y < HEIGHT
    assert is_red(patch(img, x, y)).mean() > 0.5, patch(img, x, y)
    # a frame in the wall near its start (about 0.5 s) is red too; frame 0 is not
    k0 = int(inside[2])
    for frame, expect in ((k0, True), (0, False)):
        run_browser(url(page, f"#frame={frame}"), work, screenshot=work / f"f{frame}.png")
        red = is_red(read_png(work / f"f{frame}.png")).sum()
        assert (red > 300) == expect and (expect or red < 10), (frame, red)


def test_pair_closer_than_d_safe_is_amber(tmp_path, pages):
    """A ball 4 mm from the resting arm's tool (bisection on the true distance): the pixel
    under the closest pair's witness point is amber, and nothing is red."""
    davinci = ud.create_davinci()
    arm = davinci.arms[1]
    c = arm.primitives(arm.q0)[-1][-1].center
    u = np.array([0.6, -0.3, -0.74]) / np.linalg.norm([0.6, -0.3, -0.74])
    a, b = 0.0, 0.5
    for _ in range(50):
        m = (a + b) / 2
        near = arm.compute_dist([ud.Ball(ud.trn(c + m * u), 0.02)], arm.q0).min_dist < 0.004
        a, b = (m, b) if near else (a, m)
    ball = ud.Ball(ud.trn(c + b * u), 0.02, name="ball")
    sim = Simulation([davinci, ball], d_safe=0.01, camera=(c + np.array([0.5, -0.6, 0.35]), c))
    sim.add_frame(0.0, arm, arm.q0)
    host = framed(sim.save(tmp_path / "amber.html"), (WIDTH, HEIGHT))
    attrs = assert_clean(run_browser(url(host), pages["work"]))
    assert attrs["data-ud-red"] == "0" and int(attrs["data-ud-amber"]) >= 2
    (d, x, y), = closest_px(attrs)
    assert abs(d - 0.004) < 1e-5
    run_browser(url(host), pages["work"], screenshot=tmp_path / "amber.png")
    img = read_png(tmp_path / "amber.png")
    assert is_amber(patch(img, x, y)).mean() > 0.5, patch(img, x, y)
    assert is_amber(scene_region(img)).mean() > 0.002
    assert is_red(scene_region(img)).sum() < 40


def test_four_arms_page_highlights_arm_pairs(cli_pages):
    from uaibot_davinci.render import load_scene_data

    page = cli_pages / "four" / "no_arm_rows" / "animation.html"
    summary = json.loads((cli_pages / "four" / "no_arm_rows" / "summary.json").read_text())
    data = load_scene_data(page)
    assert [a["controlled"] for a in data["arms"]] == [True] * 4
    assert len({a["color"] for a in data["arms"]}) == 4
    assert summary["min_dist_arms_m"]["0-1"] < 0                    # two arms collide
    nf = data["nFrames"]
    arms = unb64(data["analysis"]["dist"], "f4").reshape(nf, -1)[:, -1]
    k = int(np.argmin(arms))
    assert abs(arms[k] - min(v for v in summary["min_dist_arms_m"].values())) < 1e-5
    work = cli_pages / "runs"
    attrs = assert_clean(run_browser(url(page, f"#frame={k}"), work))
    assert int(attrs["data-ud-red"]) >= 2
    run_browser(url(page, f"#frame={k}"), work, screenshot=work / "four.png")
    assert is_red(scene_region(read_png(work / "four.png"))).mean() > 0.002


def test_usable_at_460_by_400(cli_pages):
    """A notebook's output cell: the control bar is one row inside the window, the readout
    and the legend leave the robot visible, the help text is not drawn over the geometry."""
    page = cli_pages / "thesis" / "no_collision_rows" / "animation.html"
    work = cli_pages / "runs"
    w, h = 460, 400
    attrs = assert_clean(run_browser(url(framed(page, (w, h), frame=40)), work))
    lay = json.loads(attrs["data-ud-layout"])
    assert lay["window"] == [w, h]
    left, top, right, bottom = lay["bar"]
    assert bottom == h and bottom - top <= 40 and lay["barScroll"][0] <= lay["barScroll"][1]
    for c in lay["controls"]:                 # one row, every control inside the window
        assert 0 <= c[0] and c[2] <= w and top <= c[1] and c[3] <= bottom, (c, lay)
        assert c[2] - c[0] >= 24 or c == lay["controls"][4], c   # big enough to hit
    assert lay["help"] == "none" and attrs["data-ud-legend"] == "closed"
    assert lay["top"][3] < 0.35 * h                   # the readout leaves the view open
    assert lay["legend"][1] > 0.75 * h                # the closed legend sits above the bar
    # the page itself in a 460 x 400 window (laid out wider first, then resized: it re-frames)
    run_browser(url(page, "#frame=40"), work, screenshot=work / "narrow.png", size=(w, h))
    img = read_png(work / "narrow.png")
    assert img.shape == (h, w, 3)
    middle = img[lay["top"][3]:top].astype(int)
    assert (np.abs(middle - BACKGROUND).sum(axis=2) > 40).mean() > 0.1   # the robot is there
    assert is_red(middle).sum() > 200                                    # and the penetration
    bar = img[top + 3:bottom - 3].astype(int)
    assert (bar.min(axis=2) > 200).mean() > 0.6       # the bar is a light strip, readable


def pinhole(p: np.ndarray, eye: np.ndarray, target: np.ndarray, size: tuple[int, int],
            shift: float, fov_deg: float = 40.0) -> tuple[float, float]:
    """CSS pixel of world point p for a camera at eye looking at target, z up, vertical field
    of view fov_deg, the picture moved up by ``shift`` px (the viewer centres it above its
    control bar): the reference the page's camera is checked against."""
    w, h = size
    f = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, f)
    v = p - eye
    t = np.tan(np.radians(fov_deg) / 2)
    nx = (v @ right) / ((v @ f) * t * w / h)
    ny = (v @ up) / ((v @ f) * t)
    return (nx + 1) / 2 * w, (1 - ny) / 2 * h - min(h / 4, shift)


def test_camera_parameter_and_preset_views(tmp_path, pages):
    davinci = ud.create_davinci()
    arm = davinci.arms[1]
    eye, target = np.array([1.2, 2.5, 1.6]), np.array([-0.3, 0.6, 0.8])
    marker = target + np.array([0.15, -0.1, 0.12])
    sim = Simulation([davinci, Frame(ud.trn(marker), size=0.2, color="cyan")], camera=(eye, target))
    sim.add_frame(0.0, arm, arm.q0)
    page = sim.save(tmp_path / "camera.html")
    host = framed(page, (WIDTH, HEIGHT))
    attrs = assert_clean(run_browser(url(host), pages["work"]))
    cam = json.loads(attrs["data-ud-camera"])
    np.testing.assert_allclose(cam["eye"], eye, atol=1e-5)
    np.testing.assert_allclose(cam["target"], target, atol=1e-5)
    # and the picture is that camera's: a marker lands where a pinhole camera puts it
    bar = json.loads(attrs["data-ud-layout"])["bar"]
    x, y = pinhole(marker, eye, target, (WIDTH, HEIGHT), shift=(bar[3] - bar[1]) / 2)
    run_browser(url(host), pages["work"], screenshot=tmp_path / "marker.png")
    px = patch(read_png(tmp_path / "marker.png"), x, y, 1).astype(int)
    cyan = (px[..., 1] > 120) & (px[..., 2] > 120) & (px[..., 0] < 110)
    assert cyan[1, 1] and cyan.sum() >= 5, px        # the cyan origin ball is where it must be
    top = json.loads(assert_clean(run_browser(url(page, "#view=top"), pages["work"]))["data-ud-camera"])
    d = np.array(top["eye"]) - np.array(top["target"])
    assert d[2] > 0.99 * np.linalg.norm(d)          # looking straight down
    side = json.loads(assert_clean(run_browser(url(page, "#view=side"), pages["work"]))["data-ud-camera"])
    d = np.array(side["eye"]) - np.array(side["target"])
    assert abs(d[2]) < 0.3 * np.linalg.norm(d)      # from the side, nearly level


def test_autoplay_option(tmp_path, pages):
    davinci = ud.create_davinci()
    arm = davinci.arms[1]
    res = SimpleNamespace(arm=arm, t=np.arange(200) * 0.03, q=np.tile(arm.q0, (200, 1)))
    for autoplay in (False, True):
        sim = Simulation([davinci], autoplay=autoplay)
        sim.record(res)
        attrs = assert_clean(run_browser(url(sim.save(tmp_path / f"a{autoplay}.html")), pages["work"]))
        assert (int(attrs["data-ud-frame"]) > 0) == autoplay, attrs["data-ud-frame"]



def test_every_control_works_without_errors(cli_pages):
    """Click, type and toggle everything in the bar and the menu (what a user does first),
    then check the state each step should have left and that no script error happened."""
    page = cli_pages / "thesis" / "no_collision_rows" / "animation.html"
    script = """
      function el(id) { return doc.getElementById(id); }
      function click(id) { el(id).click(); }
      function key(k) { win.dispatchEvent(new win.KeyboardEvent('keydown', {key: k})); }
      function note(name, value) { doc.documentElement.setAttribute('data-t-' + name, String(value)); }
      var html = doc.documentElement;
      click('ud-next'); click('ud-next'); click('ud-prev'); note('after-steps', html.getAttribute('data-ud-frame'));
      var s = el('ud-slider'); s.value = '40'; s.dispatchEvent(new win.Event('input'));
      note('after-slider', html.getAttribute('data-ud-frame') + '/' + html.getAttribute('data-ud-red'));
      key('ArrowRight'); note('after-key', html.getAttribute('data-ud-frame'));
      var start = html.getAttribute('data-ud-camera');
      var sel = el('ud-views'); sel.value = 'top'; sel.dispatchEvent(new win.Event('change'));
      note('top', html.getAttribute('data-ud-camera'));
      click('ud-reset'); note('reset-same', html.getAttribute('data-ud-camera') === start);
      sel.value = 'side'; sel.dispatchEvent(new win.Event('change')); key('r');
      note('key-reset-same', html.getAttribute('data-ud-camera') === start);
      click('ud-more'); note('menu', el('ud-menu').classList.contains('open'));
      ['ud-show-prims', 'ud-show-highlight', 'ud-show-paths', 'ud-show-frames', 'ud-show-grid',
       'ud-show-legend', 'ud-loop'].forEach(function (id) { el(id).click(); });
      note('red-off', html.getAttribute('data-ud-red'));
      ['ud-show-prims', 'ud-show-highlight', 'ud-show-paths', 'ud-show-frames', 'ud-show-grid',
       'ud-show-legend', 'ud-loop'].forEach(function (id) { el(id).click(); });
      note('red-on', html.getAttribute('data-ud-red'));
      el('ud-speed').value = '4'; el('ud-speed').dispatchEvent(new win.Event('change'));
      el('ud-legend-head').click(); note('legend', html.getAttribute('data-ud-legend'));
      click('ud-play'); note('playing', html.getAttribute('data-ud-playing'));
      key(' '); note('paused', html.getAttribute('data-ud-playing'));
      click('ud-note-close');
    """
    host = framed(page, (800, 560), script=script)
    attrs = assert_clean(run_browser(url(host), cli_pages / "runs"))
    assert attrs["data-t-after-steps"] == "1" and attrs["data-t-after-key"] == "41"
    frame, red = attrs["data-t-after-slider"].split("/")
    assert frame == "40" and int(red) >= 2          # 1.2 s: inside the wall
    top = json.loads(attrs["data-t-top"])
    d = np.array(top["eye"]) - np.array(top["target"])
    assert d[2] > 0.99 * np.linalg.norm(d)
    assert attrs["data-t-reset-same"] == "true" and attrs["data-t-key-reset-same"] == "true"
    assert attrs["data-t-menu"] == "true"
    assert attrs["data-t-red-off"] == "0" and int(attrs["data-t-red-on"]) >= 2   # the layer switch
    assert attrs["data-t-legend"] == "closed"       # 800 x 560 opens it; the click closed it
    assert attrs["data-t-playing"] == "1" and attrs["data-t-paused"] == "0"


def test_capsule_silhouette_is_a_capsules(tmp_path):
    """A capsule (``ud.Capsule``, drawn with the registry's own three.js geometry) seen from
    the side covers the pixels a pinhole camera puts between
    its two tips (height + 2 radius) and across its width (2 radius)."""
    c, radius, height = np.array([0.0, 0.0, 0.5]), 0.04, 0.3
    cap = ud.Capsule(ud.trn(c), radius, height, color="#ff00ff")
    eye = c + np.array([1.2, 0.0, 0.0])
    page = Simulation([cap], camera=(eye, c)).save(tmp_path / "capsule.html")
    host = framed(page, (WIDTH, HEIGHT))
    attrs = assert_clean(run_browser(url(host), tmp_path))
    bar = json.loads(attrs["data-ud-layout"])["bar"]
    shift = (bar[3] - bar[1]) / 2
    run_browser(url(host), tmp_path, screenshot=tmp_path / "capsule.png")
    img = read_png(tmp_path / "capsule.png").astype(int)
    # magenta, lit or in shade (the lower end faces away from the lights)
    magenta = (img[..., 0] - img[..., 1] > 20) & (img[..., 2] - img[..., 1] > 20)
    ys, xs = np.nonzero(magenta)
    assert ys.size > 200, "no capsule on screen"
    tip = lambda s: pinhole(c + s * np.array([0, 0, height / 2 + radius]), eye, c,
                            (WIDTH, HEIGHT), shift)
    side = lambda s: pinhole(c + s * np.array([0, radius, 0]), eye, c, (WIDTH, HEIGHT), shift)
    (_, y_top), (_, y_bot) = tip(1), tip(-1)
    (x_a, _), (x_b, _) = side(1), side(-1)
    # the silhouette of a ball / cylinder edge seen from 1.2 m is a little wider than its
    # projected radius (the tangent rays): a pixel or two at this size
    assert abs(ys.min() - y_top) <= 3 and abs(ys.max() - y_bot) <= 3, (ys.min(), ys.max(), y_top, y_bot)
    assert abs(xs.min() - min(x_a, x_b)) <= 3 and abs(xs.max() - max(x_a, x_b)) <= 3
    # rounded ends: the top row is much narrower than the middle (a cylinder's would not be)
    top_row = xs[ys == ys.min() + 1]
    mid_row = xs[ys == int(round((y_top + y_bot) / 2))]
    assert np.ptp(top_row) < 0.6 * np.ptp(mid_row)


def family_px(attrs: dict[str, str]) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """data-ud-family: per family (distance m, robot-side end px, other end px)."""
    out = {}
    for part in attrs["data-ud-family"].split(";"):
        fam, rest = part.split(":")
        if rest == "none":
            continue
        d, xy = rest.split("@")
        v = np.array([float(x) for x in xy.split(",")])
        out[fam] = (float(d), v[:2], v[2:])
    return out


def test_near_miss_visible_on_the_avoiding_thesis_run(cli_pages):
    """'uaibot-davinci thesis', every constraint family: at the frame of the run's closest
    wall approach (the controller's recorded minimum) the wall's witness segment is on screen
    (dark pixels between its projected ends, which are |d| apart on the arm and the wall) with
    its distance, the near band (2 d_safe) lights bodies amber although nothing is closer than
    d_safe, and the slider's mark for the walls sits at that frame and takes the page there."""
    from uaibot_davinci.render import load_scene_data

    folder = cli_pages / "thesis" / "all_rows"
    summary = json.loads((folder / "summary.json").read_text())
    page = folder / "animation.html"
    data = load_scene_data(page)
    an = data["analysis"]
    (ext,) = [r for r in an["runClosest"] if r["family"] == "external"]
    assert abs(ext["d"] - summary["min_dist_external_m"]) < 1e-5
    assert an["nearBand"] == 2 * an["dSafe"] == 0.02
    chest = summary["min_dist_chest_m"]
    assert an["dSafe"] <= chest < an["nearBand"]          # the near miss: the chest, 10.8 mm
    k = ext["frame"]
    script = """
      var m = doc.querySelectorAll('.ud-mark');
      doc.documentElement.setAttribute('data-t-marks', String(m.length));
      doc.documentElement.setAttribute('data-t-frame-before', doc.documentElement.getAttribute('data-ud-frame'));
      m[0].click();
      doc.documentElement.setAttribute('data-t-frame-after', doc.documentElement.getAttribute('data-ud-frame'));
      v.showFrame(%d);
    """ % k
    host = framed(page, (WIDTH, HEIGHT), frame=k, script=script)
    work = cli_pages / "runs"
    attrs = assert_clean(run_browser(url(host), work))
    assert attrs["data-ud-frame"] == str(k) and attrs["data-ud-red"] == "0"
    assert int(attrs["data-ud-near"]) >= 2 and int(attrs["data-ud-amber"]) >= 2
    fams = family_px(attrs)
    d, pa, pb = fams["external"]
    assert abs(d - summary["min_dist_external_m"]) < 1e-4
    assert "obstacles 41.3 mm" in attrs["data-ud-readout"]
    marks = json.loads(attrs["data-ud-marks"])
    assert [m["family"] for m in marks] == an["families"]
    lay = json.loads(attrs["data-ud-layout"])
    slider = lay["controls"][3]
    for m in marks:
        expect = slider[0] + 8 + (slider[2] - slider[0] - 16) * m["frame"] / (data["nFrames"] - 1)
        assert abs(m["x"] - expect) < 2 and slider[0] <= m["x"] <= slider[2], (m, slider)
    assert int(attrs["data-t-marks"]) == len(marks)
    assert attrs["data-t-frame-after"] == str(marks[0]["frame"])   # a mark takes the page there
    shot = work / "near-miss.png"
    run_browser(url(host), work, screenshot=shot)
    img = read_png(shot).astype(int)
    assert 0 <= min(pa[0], pb[0]) and max(pa[0], pb[0]) < WIDTH
    dark = lambda px: px.max(axis=-1) < 80
    samples = [patch(img, *(pa + s * (pb - pa)), r=1) for s in np.linspace(0.0, 1.0, 7)]
    assert all(dark(s).any() for s in samples), [s.max(axis=-1).min() for s in samples]
    assert is_amber(scene_region(img)).mean() > 0.003, "the near band is not on screen"
    assert is_red(scene_region(img)).sum() < 40


def test_framing_keeps_arms_and_chest_clear_of_the_panels(cli_pages):
    """At 460 x 400 the first view puts every primitive of the moving arm below the readout
    panel and above the bar (projected by the page's own camera); the top view shows the
    whole chest tower (every corner of its bodies' boxes inside that band)."""
    page = cli_pages / "thesis" / "all_rows" / "animation.html"
    script = """
      var T = win.THREE, out = {arm: [], chest: []};
      function corners(o) {
        var b = new T.Box3().setFromObject(o), c = [];
        [b.min.x, b.max.x].forEach(function (x) { [b.min.y, b.max.y].forEach(function (y) {
          [b.min.z, b.max.z].forEach(function (z) { c.push(v.project([x, y, z])); }); }); });
        return c;
      }
      function collect(key) {
        var pts = [];
        v.bodies.forEach(function (e) {
          var own = e.b.own || '';
          if (e.b.r !== 'prim') return;
          if ((key === 'arm' && own === 'arm1') || (key === 'chest' && own === 'chest'))
            pts = pts.concat(corners(e.obj));
        });
        return pts;
      }
      out.arm = collect('arm');
      v.view('top');
      out.chest = collect('chest');
      out.topTop = doc.getElementById('ud-top').getBoundingClientRect().bottom;
      doc.documentElement.setAttribute('data-t-points', JSON.stringify(out));
    """
    w, h = 460, 400
    attrs = assert_clean(run_browser(url(framed(page, (w, h), frame=40, script=script)),
                                     cli_pages / "runs"))
    pts = json.loads(attrs["data-t-points"])
    bar_top = json.loads(attrs["data-ud-layout"])["bar"][1]
    arm = np.array(pts["arm"])
    assert arm.shape[0] >= 8 * 20
    assert arm[:, 1].min() > pts["topTop"], (arm[:, 1].min(), pts["topTop"])   # the arm's top
    assert arm[:, 1].max() < bar_top
    chest = np.array(pts["chest"])
    assert chest[:, 1].min() > pts["topTop"] - 1 and chest[:, 1].max() < bar_top + 1
    assert chest[:, 0].min() >= 0 and chest[:, 0].max() <= w
