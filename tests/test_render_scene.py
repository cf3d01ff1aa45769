"""The HTML animation's data: poses from our kinematics, meshes, keyframes, size and speed.

No browser here (see test_render_browser.py): the page's data block is decoded in Python and
compared with the kinematics.
"""

import html
import re
import time
from types import SimpleNamespace

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.render import Frame, Simulation, body_poses, load_scene_data
from uaibot_davinci.render._meshes import cluster_vertices, load_mesh

F32_ATOL = 2e-6  # float32 of world coordinates of a few metres


def walls():
    r = ud.roty(-np.pi / 2)
    return [ud.Box(ud.trn([-0.3, 0.5, 0.8]) @ r, 0.05, 0.2, 1.4),
            ud.Box(ud.trn([-0.3, 1.1, 0.8]) @ r, 0.05, 0.2, 1.4),
            ud.Box(ud.trn([0.5, 0.8, 0.8]) @ r, 0.05, 0.8, 0.2)]


def fake_result(arm, n_steps, rng, dt=0.03):
    """A control-result-like object: the active joints sweep smoothly from q0."""
    q = np.tile(arm.q0, (n_steps, 1))
    act = arm.active_joints
    lo, hi = arm.joint_limits[act, 0], arm.joint_limits[act, 1]
    goal = np.clip(arm.q0[act] + rng.uniform(-0.6, 0.6, act.shape[0]), lo, hi)
    s = np.linspace(0.0, 1.0, n_steps)[:, None]
    q[:, act] = (1 - s) * arm.q0[act] + s * goal
    return SimpleNamespace(arm=arm, t=np.arange(n_steps) * dt, q=q)


@pytest.fixture(scope="module")
def davinci():
    return ud.create_davinci()


def bodies_of(data, owner, role):
    return [(i, b) for i, b in enumerate(data["bodies"]) if b.get("own") == owner and b["r"] == role]


def test_poses_in_page_equal_kinematics(davinci, rng):
    arm = davinci.arms[1]
    res = fake_result(arm, 60, rng)
    target = ud.trn([-0.5, 0.7, 0.7]) @ ud.rotx(np.deg2rad(130))
    sim = Simulation([davinci, *walls(), Frame(target, name="target")])
    sim.record(res)
    q_other = davinci.arms[0].q0 + 0.2
    sim.add_frame(0.5, davinci.arms[0], q_other)
    data = load_scene_data(sim.to_html())
    assert data["nFrames"] == 61  # 60 steps + the extra keyframe time 0.5 s
    np.testing.assert_array_equal(data["t"], sim.times)
    configs = sim.configurations()
    for k in (0, 17, 30, 45, data["nFrames"] - 1):
        for a in davinci.arms:
            q = configs[a.name][k]
            expect = a.primitive_arrays(q).htm
            prims = bodies_of(data, a.name, "prim")
            assert len(prims) == a.n_primitives
            for i, b in prims:
                j = [jj for jj in range(a.n_primitives)
                     if a.primitive_link[jj] == b["l"] and a.primitive_index_in_link[jj] == b["j"]][0]
                np.testing.assert_allclose(body_poses(data, i)[k], expect[j], atol=F32_ATOL)
        (i_eef, _), = bodies_of(data, arm.name, "eef")
        np.testing.assert_allclose(body_poses(data, i_eef)[k], arm.fkm(configs[arm.name][k]),
                                   atol=F32_ATOL)
    # the arm that was never moved and the chest are stored once; the target frame too
    assert all(b["p"][0] == 0 for _, b in bodies_of(data, davinci.arms[3].name, "prim"))
    assert all(b["p"][0] == 0 for _, b in bodies_of(data, davinci.chest.name, "prim"))
    (i_t, _), = bodies_of(data, "target", "frame")
    np.testing.assert_allclose(body_poses(data, i_t)[0], target, atol=F32_ATOL)
    chest = bodies_of(data, davinci.chest.name, "prim")
    assert len(chest) == len(davinci.chest.primitives) == 5
    for (i, b), p in zip(chest, davinci.chest.primitives):
        np.testing.assert_allclose(body_poses(data, i)[0], p.htm, atol=F32_ATOL)
    assert len([b for b in data["bodies"] if b["r"] == "obst"]) == 3


def test_keyframes_hold_other_arms(davinci):
    a0, a1 = davinci.arms[0], davinci.arms[1]
    sim = Simulation([davinci])
    qa = a0.q0 + 0.1
    sim.add_frame(0.0, a1, a1.q0)
    sim.add_frame(1.0, a1, a1.q0 + 0.05)
    sim.add_frame(0.5, a0, qa)
    sim.add_frame(1.0, a1, a1.q0 + 0.07)   # same time again: the later call wins
    np.testing.assert_array_equal(sim.times, [0.0, 0.5, 1.0])
    c = sim.configurations()
    np.testing.assert_array_equal(c[a0.name], [a0.q0, qa, qa])
    np.testing.assert_array_equal(c[a1.name], [a1.q0, a1.q0, a1.q0 + 0.07])
    np.testing.assert_array_equal(c[davinci.arms[2].name], np.tile(davinci.arms[2].q0, (3, 1)))


def test_witness_segments_per_frame(davinci):
    arm = davinci.arms[1]
    sim = Simulation([davinci])
    pa = np.array([[0.0, 0.1, 0.2], [1.0, 1.1, 1.2]])
    pb = pa + 0.05
    sim.add_frame(0.0, arm, arm.q0, witness=(pa, pb))
    sim.add_frame(0.1, arm, arm.q0)
    sim.add_frame(0.2, arm, arm.q0, witness=(pa[:1], pb[:1]))
    w = load_scene_data(sim.to_html())["witness"]
    assert [len(x) for x in w] == [2, 0, 1]
    np.testing.assert_allclose(w[0][:, 0], pa, atol=1e-6)
    np.testing.assert_allclose(w[0][:, 1], pb, atol=1e-6)


def test_record_with_witness_from_result(davinci, rng):
    arm = davinci.arms[1]
    res = fake_result(arm, 5, rng)
    res.witness = [(np.zeros((k, 3)), np.ones((k, 3))) for k in range(5)]
    sim = Simulation([davinci])
    sim.record(res)
    assert [len(x) for x in load_scene_data(sim.to_html())["witness"]] == [0, 1, 2, 3, 4]


def test_embedded_meshes_follow_the_links(davinci, mesh_dir, rng):
    arm = davinci.arms[1]
    res = fake_result(arm, 20, rng)
    sim = Simulation([davinci], meshes=mesh_dir)
    sim.record(res)
    data = load_scene_data(sim.to_html())
    assert data["options"]["meshMode"] == "embedded"
    assert all("v" in m for m in data["meshes"])
    names = {m["name"]: m for m in data["meshes"]}
    meshes = bodies_of(data, arm.name, "mesh")
    assert len(meshes) == sum(len(g.meshes) for g in arm.links)
    for k in (0, 9, 19):
        F = arm.fkm(res.q[k], axis="dh")  # F[link] = world_T_dh[link]
        for i, b in meshes:
            ref = arm.links[b["l"]].meshes[b["j"]]
            np.testing.assert_allclose(body_poses(data, i)[k], F[b["l"]] @ ref.htm, atol=F32_ATOL)
            assert b["s"] == [ref.scale] * 3
    # vertices as read from the file (trimesh) and, independently, the raw "v" lines' bounds
    for i, b in meshes[:4]:
        name = arm.links[b["l"]].meshes[b["j"]].url.rsplit("/", 1)[-1]
        m = names[name]
        v, f = load_mesh(mesh_dir / name)
        np.testing.assert_allclose(m["vertices"], v, atol=1e-6)
        np.testing.assert_array_equal(m["faces"], f)
        raw = np.array([line.split()[1:4] for line in (mesh_dir / name).read_text().splitlines()
                        if line.startswith("v ")], dtype=float)
        np.testing.assert_allclose(m["vertices"].min(0), raw.min(0), atol=1e-6)
        np.testing.assert_allclose(m["vertices"].max(0), raw.max(0), atol=1e-6)
    # the chest's meshes sit on the chest pose
    chest = [(i, b) for i, b in enumerate(data["bodies"]) if b["r"] == "mesh" and b["l"] == -1]
    for (i, b), pose in zip(chest, davinci.chest.mesh_poses()):
        np.testing.assert_allclose(body_poses(data, i)[0], pose, atol=F32_ATOL)


def test_quantized_and_decimated_meshes(davinci, mesh_dir):
    full = load_scene_data(Simulation([davinci], meshes=mesh_dir).to_html())
    small = load_scene_data(Simulation([davinci], meshes=mesh_dir, mesh_quantize=True,
                                       mesh_decimate=0.005).to_html())
    nf_full = sum(m["nf"] for m in full["meshes"])
    nf_small = sum(m["nf"] for m in small["meshes"])
    assert nf_small < 0.8 * nf_full
    q = load_scene_data(Simulation([davinci], meshes=mesh_dir, mesh_quantize=True).to_html())
    for a, b in zip(full["meshes"], q["meshes"]):
        ext = np.ptp(a["vertices"], axis=0).max()
        np.testing.assert_allclose(a["vertices"], b["vertices"], atol=ext / 65535 + 1e-9)
    v, f = load_mesh(mesh_dir / "58.obj")
    v2, f2 = cluster_vertices(v, f, 0.01)
    assert len(v2) < len(v) and f2.max() < len(v2) and f2.min() >= 0


def test_missing_mesh_file_warns_and_keeps_primitives(davinci, tmp_path, mesh_dir):
    (tmp_path / "58.obj").write_text((mesh_dir / "58.obj").read_text())
    with pytest.warns(UserWarning, match="not found"):
        data = load_scene_data(Simulation([davinci], meshes=tmp_path).to_html())
    assert sum("v" in m for m in data["meshes"]) == 1
    assert sum("missing" in m for m in data["meshes"]) == len(data["meshes"]) - 1


def test_page_is_self_contained(davinci):
    page = Simulation([davinci]).to_html()
    assert re.search(r"<script[^>]+src=", page) is None
    assert re.search(r"<link[^>]+href=", page) is None
    assert 'const e="140"' in page and "t.REVISION=e" in page  # three.js r140, inlined
    assert "THREE.WebGLRenderer" in page


def test_repr_html_is_an_iframe_with_srcdoc(davinci):
    sim = Simulation([davinci], height=400)
    out = sim._repr_html_()
    m = re.fullmatch(r'<iframe srcdoc="([^"]*)" style="width:100%;height:400px;border:0" allowfullscreen></iframe>',
                     out, re.S)
    assert m is not None
    assert html.unescape(m.group(1)) == sim.to_html()


def test_790_frames_save_fast_and_small(davinci, tmp_path, rng):
    arm = davinci.arms[1]
    res = fake_result(arm, 790, rng)
    sim = Simulation([davinci, *walls(), Frame(np.eye(4))])
    sim.record(res)
    sim.save(tmp_path / "warm.html")  # first call reads three.js from trimesh (cached)
    t0 = time.perf_counter()
    path = sim.save(tmp_path / "reach.html")
    elapsed = time.perf_counter() - t0
    size = path.stat().st_size
    assert size < 5e6, f"{size / 1e6:.2f} MB"
    assert elapsed < 1.0, f"save took {elapsed:.2f} s"


def test_input_errors(davinci, rng):
    other = ud.create_davinci()
    sim = Simulation([davinci])
    with pytest.raises(ValueError, match="not part of this Simulation"):
        sim.add_frame(0.0, other.arms[1], other.arms[1].q0)
    with pytest.raises(ValueError, match="q"):
        sim.add_frame(0.0, davinci.arms[1], np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        sim.add_frame(float("nan"), davinci.arms[1], davinci.arms[1].q0)
    bad = fake_result(davinci.arms[1], 4, rng)
    bad.t = bad.t[:3]
    with pytest.raises(ValueError, match=r"res.t"):
        sim.record(bad)
    with pytest.raises(ValueError, match="meshes"):
        Simulation([davinci], meshes="/no/such/folder")
    with pytest.raises(TypeError, match="Simulation objects"):
        Simulation([object()])
    with pytest.raises(ValueError, match="pair"):
        sim.add_frame(0.0, davinci.arms[1], davinci.arms[1].q0, witness=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="size"):
        Frame(np.eye(4), size=-1)
