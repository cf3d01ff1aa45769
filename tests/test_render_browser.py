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

chromium is required: install it with ``apt-get install -y chromium`` (``.ci/run`` does).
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

import uaibot_davinci as ud
from uaibot_davinci.render import Frame, Simulation, result_figures, save_figures

WIDTH, HEIGHT = 640, 480
BACKGROUND = np.array([0xF4, 0xF5, 0xF7])
BROWSER_INTERNAL = "not an origin"


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    pytest.fail("chromium not found: the browser tests need it (apt-get install -y chromium; "
                ".ci/run installs it)")


def run_browser(url: str, work: Path, *, screenshot: Path | None = None) -> SimpleNamespace:
    """One headless chromium run with the network blocked; returns dom, stderr, page requests."""
    work.mkdir(parents=True, exist_ok=True)
    profile = Path(tempfile.mkdtemp(prefix="profile-", dir=work))
    netlog = work / f"net-{len(list(work.glob('net-*.json')))}.json"
    args = [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader", "--no-first-run", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--disable-extensions",
            "--proxy-server=127.0.0.1:9", "--proxy-bypass-list=<-loopback>",
            f"--user-data-dir={profile}", f"--window-size={WIDTH},{HEIGHT}",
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
