"""STL meshes: the Python reader used for embedding, the viewer's parser (headless chromium),
and the dVRK ECM's mesh data.

The truth is a box written here as STL, binary and ASCII: its 12 triangles from its 8 corners,
each wound counter-clockwise seen from outside, with its outward facet normal; the binary
header begins with ``solid`` as the dVRK's binary files do (so the reader cannot tell the
format by the header). The expected vertices are the corners, the expected triangles the
written ones (compared as corner coordinates, so vertex numbering is free), the expected
winding the written normals. trimesh reading the same bytes is a second, independent reader.
The dVRK's own ECM files are not on a test machine (the library links them by URL):
``tools/check_ecm_meshes.py --ros <dvrk-ros git dir>`` checks them against the fitted boxes.
"""

from __future__ import annotations

import base64
import io
import json
import re
import struct
from pathlib import Path

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.render import Simulation
from uaibot_davinci.render._meshes import load_mesh, mesh_file_name, read_stl
from uaibot_davinci.robots.body import RigidBody
from uaibot_davinci.robots.dvrk import load_dvrk_data
from uaibot_davinci.robots.mesh import MeshRef
from test_render_browser import assert_clean, run_browser, url

CENTRE = np.array([0.1, -0.2, 0.3])
HALF = np.array([0.05, 0.02, 0.1])


def box_triangles(centre=CENTRE, half=HALF) -> tuple[np.ndarray, np.ndarray]:
    """(12, 3, 3) corners and (12, 3) outward unit normals of an axis-aligned box: per face
    (axis k, side s) two triangles, wound so that (b - a) x (c - a) points along s * e_k."""
    tris, normals = [], []
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3           # e_i x e_j = e_k
        for s in (-1.0, 1.0):
            def p(u, v):
                x = np.zeros(3)
                x[k], x[i], x[j] = s, u, v
                return centre + half * x
            quad = [p(-1, -1), p(1, -1), p(1, 1), p(-1, 1)]
            if s < 0:
                quad = quad[::-1]
            for t in ((0, 1, 2), (0, 2, 3)):
                tris.append([quad[m] for m in t])
                n = np.zeros(3)
                n[k] = s
                normals.append(n)
    return np.asarray(tris), np.asarray(normals)


def binary_stl(tris: np.ndarray, normals: np.ndarray, header: bytes = b"solid box") -> bytes:
    out = header.ljust(80, b" ") + struct.pack("<I", len(tris))
    for t, n in zip(tris, normals):
        out += struct.pack("<12fH", *n, *t.ravel(), 0)
    return out


def ascii_stl(tris: np.ndarray, normals: np.ndarray) -> bytes:
    lines = ["solid box"]
    for t, n in zip(tris, normals):
        lines += [f"  facet normal {n[0]:.9g} {n[1]:.9g} {n[2]:.9g}", "    outer loop"]
        lines += [f"      vertex {x:.9g} {y:.9g} {z:.9g}" for x, y, z in t]
        lines += ["    endloop", "  endfacet"]
    return ("\n".join(lines + ["endsolid box"]) + "\n").encode()


def corners(centre=CENTRE, half=HALF) -> np.ndarray:
    return np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half + centre


def check_box(v: np.ndarray, f: np.ndarray, atol: float = 1e-7) -> None:
    tris, normals = box_triangles()
    assert v.shape == (8, 3) and f.shape == (12, 3)
    np.testing.assert_allclose(np.sort(v, axis=0), np.sort(corners(), axis=0), atol=atol)
    np.testing.assert_allclose(v[f], tris, atol=atol)          # file order and corner order kept
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    np.testing.assert_allclose(n / np.linalg.norm(n, axis=1, keepdims=True), normals, atol=1e-6)


def test_the_box_truth_is_closed_and_outward():
    """The truth itself: every edge is shared by exactly two triangles in opposite directions
    (a closed, consistently wound surface), each normal points away from the centre, and the
    divergence theorem gives the box's volume."""
    tris, normals = box_triangles()
    edges = {}
    for t in tris.round(9):
        for a, b in ((0, 1), (1, 2), (2, 0)):
            key = (tuple(t[a]), tuple(t[b]))
            edges[key] = edges.get(key, 0) + 1
    assert all(edges.get((b, a)) == 1 for a, b in edges) and set(edges.values()) == {1}
    mid = tris.mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", mid - CENTRE, normals) > 0)
    vol = np.einsum("ij,ij->i", tris[:, 0], np.cross(tris[:, 1], tris[:, 2])).sum() / 6
    assert np.isclose(vol, np.prod(2 * HALF))


@pytest.mark.parametrize("kind", ["binary", "ascii"])
def test_read_stl_python(kind, tmp_path):
    tris, normals = box_triangles()
    data = (binary_stl if kind == "binary" else ascii_stl)(tris, normals)
    v, f = read_stl(data)
    check_box(v, f)
    import trimesh                                             # an independent reader
    mesh = trimesh.load(io.BytesIO(data), file_type="stl", process=False)
    np.testing.assert_allclose(v[f], mesh.triangles, atol=1e-7)
    (tmp_path / "BOX.STL").write_bytes(data)                   # the embedding path, by extension
    v2, f2 = load_mesh(tmp_path / "BOX.STL")
    check_box(v2, f2)


def test_read_stl_refuses_bad_files():
    tris, normals = box_triangles()
    with pytest.raises(TypeError, match="bytes"):
        read_stl(ascii_stl(tris, normals).decode())
    with pytest.raises(ValueError, match="neither binary"):
        read_stl(b"v 0 0 0\nf 1 1 1\n")
    with pytest.raises(ValueError, match="neither binary"):
        read_stl(binary_stl(tris, normals)[:-7])              # truncated: not 84 + 50 n
    with pytest.raises(ValueError, match="no triangles"):
        read_stl(binary_stl(tris[:0], normals[:0]))
    with pytest.raises(ValueError, match="three numbers"):
        read_stl(ascii_stl(tris, normals).replace(b"vertex 0.05", b"vertex x.05", 1))


# ------------------------------------------------------------------- the viewer
HARNESS = """
<script>
(function () {{
  var root = document.documentElement;
  function bytes(b64) {{
    var s = atob(b64), u = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return u.buffer;
  }}
  var parsed = {{
    binary: udViewer.meshArrays(bytes("{binary}"), "https://x/box.STL"),
    binaryByContent: udViewer.meshArrays(bytes("{binary}"), "data:"),
    ascii: udViewer.meshArrays(atob("{ascii}"), "https://x/box.stl"),
    asciiByContent: udViewer.meshArrays(bytes("{ascii}"), "")
  }};
  root.setAttribute("data-t-parsed", JSON.stringify(parsed));
  function poll() {{
    var m = (root.getAttribute("data-ud-meshes") || "").split("/");
    if (m.length === 3 && +m[0] + +m[1] === +m[2]) {{
      var got = udViewer.bodies.filter(function (e) {{ return e.b.r === "mesh"; }}).map(function (e) {{
        var p = e.obj.geometry.getAttribute("position"), out = [];
        if (!p) return {{ l: e.b.l, j: e.b.j, visible: e.obj.visible, world: null }};
        var w = new THREE.Vector3();
        for (var i = 0; i < p.count; i++) {{
          w.fromBufferAttribute(p, i).applyMatrix4(e.obj.matrix); out.push(w.x, w.y, w.z);
        }}
        return {{ l: e.b.l, j: e.b.j, visible: e.obj.visible, world: out }};
      }});
      root.setAttribute("data-t-drawn", JSON.stringify(got));
    }} else setTimeout(poll, 20);
  }}
  poll();
}})();
</script>
"""


def with_harness(page: Path) -> Path:
    tris, normals = box_triangles()
    enc = {k: base64.b64encode(f(tris, normals)).decode() for k, f in
           (("binary", binary_stl), ("ascii", ascii_stl))}
    page.write_text(page.read_text().replace("</body>", HARNESS.format(**enc) + "</body>"))
    return page


def box_page(tmp_path: Path, mesh_urls: list[str], meshes) -> Path:
    """A page of one box body per URL (each its own link group), with the harness."""
    bodies = [RigidBody(f"box{k}", np.eye(4), primitives=[ud.Box(ud.trn(CENTRE), *(2 * HALF))],
                        meshes=[MeshRef(url=u, htm=np.eye(4))]) for k, u in enumerate(mesh_urls)]
    n = len(list(tmp_path.glob("*.html")))
    return with_harness(Simulation(bodies, meshes=meshes).save(tmp_path / f"page-{n}.html"))


def test_viewer_parses_stl_and_fetches_it_by_data_url(tmp_path):
    """The page's parser on the box, binary and ASCII, by extension and by content (the same
    numbers as the Python reader); a binary STL whose URL is a data: URL (offline-safe)
    fetched, parsed and drawn where the truth says, and a truncated one beside it counted as
    failed (its body keeps its primitive)."""
    tris, normals = box_triangles()
    good = binary_stl(tris, normals)
    urls = ["data:model/stl;base64," + base64.b64encode(b).decode() for b in (good, good[:-7])]
    run = run_browser(url(box_page(tmp_path, urls, "url"), "#frame=0"), tmp_path / "work")
    attrs = assert_clean(run)
    v_py, f_py = read_stl(binary_stl(tris, normals))
    for key, a in json.loads(attrs["data-t-parsed"]).items():
        v, f = np.reshape(a["pos"], (-1, 3)), np.reshape(a["idx"], (-1, 3))
        check_box(v, f)
        if key.startswith("binary"):                          # the same vertices, same order
            np.testing.assert_array_equal(v, v_py)
            np.testing.assert_array_equal(f, f_py)
    assert attrs["data-ud-meshes"] == "1/1/2"
    drawn = json.loads(attrs["data-t-drawn"])
    assert len(drawn) == 2 and drawn[0]["visible"] and not drawn[1]["visible"]
    np.testing.assert_allclose(np.reshape(drawn[0]["world"], (-1, 3)), v_py, atol=1e-6)


# ------------------------------------------------------------------ the dVRK data
RAW = re.compile(r"^https://raw\.githubusercontent\.com/jhu-dvrk/dvrk-ros/([0-9a-f]{40})/"
                 r"dvrk_model/meshes/(psm|ecm)/[A-Za-z0-9_]+\.(dae|STL)$")


def fitted(link: dict) -> list[dict]:
    """The boxes of a link fitted to a published mesh (named ``<urdf link>_<k>``)."""
    return [p for p in link["primitives"] if re.search(r"_\d+$", p["name"])]


def test_ecm_links_fitted_to_a_mesh_have_its_stl_url():
    """Every ECM link whose boxes were fitted to a published mesh has that one STL mesh, by a
    raw URL pinned to the commit the PSMs' COLLADA meshes use; its pose is rigid and (STL has
    no up axis or node map, and the boxes were fitted in the URDF visual frame) has the
    orientation of each box fitted to it; the links without fitted boxes have none."""
    data = load_dvrk_data()
    commits, n = {}, 0
    for arm in data["arms"]:
        for link in arm["links"]:
            for m in link["meshes"]:
                match = RAW.match(m["url"])
                assert match, m["url"]
                commits.setdefault(match.group(2), set()).add(match.group(1))
    ecm = next(a for a in data["arms"] if a["name"] == "ECM")
    for i, link in enumerate(ecm["links"]):
        boxes = fitted(link)
        if not boxes:
            assert link["meshes"] == [], i
            continue
        assert len(link["meshes"]) == 1, i
        m = link["meshes"][0]
        assert m["url"].endswith(".STL") and m["scale"] == 1.0
        T = np.asarray(m["htm"])
        assert T.shape == (4, 4) and np.array_equal(T[3], [0, 0, 0, 1])
        assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(T[:3, :3]), 1.0, atol=1e-12)
        for B in boxes:
            np.testing.assert_allclose(np.asarray(B["htm"])[:3, :3], T[:3, :3], atol=1e-12)
        n += 1
    assert n == 6
    assert commits["ecm"] == commits["psm"] and len(commits["ecm"]) == 1


def ecm_arm():
    return next(a for a in ud.create_davinci(model="dvrk").arms if a.name == "ECM")


def ecm_page(tmp_path: Path, meshes) -> Path:
    n = len(list(tmp_path.glob("*.html")))
    return with_harness(Simulation([ecm_arm()], meshes=meshes).save(tmp_path / f"ecm-{n}.html"))


def check_drawn_ecm(attrs: dict, arm, folder: Path) -> None:
    """Every ECM mesh drawn, visible, where the library puts it at q0 (float32 on the page)."""
    assert attrs["data-ud-meshes"] == "6/0/6"
    drawn = json.loads(attrs["data-t-drawn"])
    assert len(drawn) == 6
    F = arm.frames(arm.q0[None])[0]
    for d in drawn:
        ref = arm.links[d["l"]].meshes[d["j"]]
        v, _ = read_stl((folder / mesh_file_name(ref.url)).read_bytes())
        T = F[d["l"] + 1] @ ref.htm
        assert d["visible"]
        np.testing.assert_allclose(np.reshape(d["world"], (-1, 3)), v @ T[:3, :3].T + T[:3, 3],
                                   atol=2e-6)


def test_viewer_draws_the_ecm_meshes_from_a_folder(tmp_path):
    """The ECM's six STL meshes embedded from a local folder (stand-ins: a box per file, named
    as the URLs name them, of a different size each) are drawn where the library places them
    (the dVRK's own files: ``tools/check_ecm_meshes.py``)."""
    arm = ecm_arm()
    folder = tmp_path / "stand-ins"
    folder.mkdir()
    for k, name in enumerate(sorted({mesh_file_name(r.url) for g in arm.links for r in g.meshes})):
        (folder / name).write_bytes(binary_stl(*box_triangles(CENTRE * k, HALF * (1 + k / 4))))
    run = run_browser(url(ecm_page(tmp_path, folder), "#frame=0"), tmp_path / "work")
    check_drawn_ecm(assert_clean(run), arm, folder)


def test_ecm_url_meshes_fall_back_offline(tmp_path):
    """By URL and offline, the six STL fetches fail and the ECM keeps its primitives."""
    run = run_browser(url(ecm_page(tmp_path, "url"), "#frame=0"), tmp_path / "work")
    attrs = assert_clean(run, allow_requests=True)
    assert attrs["data-ud-meshes"] == "0/6/6"
    assert "6 of 6 meshes could not be loaded from their URLs" in attrs["data-ud-note"]
    assert {u for _, u in run.requests} == {r.url for g in ecm_arm().links for r in g.meshes}
