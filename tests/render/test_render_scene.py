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


# --------------------------------------------------------------- what the page explains
from uaibot_davinci.render._encoding import unb64  # noqa: E402


def analysis_of(data):
    """The page's distance data decoded: dist (F, nfam), closest (F, A, 2, 3), closest_d
    (F, A), err (F, A, 2), and per frame {body: level}."""
    an = data["analysis"]
    nf, A = data["nFrames"], len(an["arms"])
    off, code = unb64(an["hl"]["off"], "u4"), unb64(an["hl"]["code"], "u4")
    lit = [{int(c) >> 2: int(c) & 3 for c in code[off[k]:off[k + 1]]} for k in range(nf)]
    return SimpleNamespace(
        families=an["families"], d_safe=an["dSafe"],
        dist=unb64(an["dist"], "f4").reshape(nf, -1),
        closest=unb64(an["closest"], "f4").reshape(nf, A, 2, 3),
        closest_d=unb64(an["closest_d"], "f4").reshape(nf, A),
        err=unb64(an["err"], "f4").reshape(nf, A, 2), lit=lit)


@pytest.fixture(scope="module")
def thesis_runs():
    """The thesis experiment without collision rows (inside a wall from 0.48 s to 1.92 s)."""
    from uaibot_davinci.control import QPController
    from uaibot_davinci.scenes import thesis

    scene = thesis()
    ctrl = QPController(scene.arm, target=scene.target, obstacles=scene.walls, chest=scene.chest,
                        external=False, chest_rows=False, self_collision=False)
    res = ctrl.run(scene.q_start, max_steps=790)
    return scene, res


def test_highlights_follow_the_recorded_distances(thesis_runs):
    """The controller's own record (min_dist_by_family, from its engine) is the truth: the
    readout's closest distance per family equals it, a wall body is red exactly in the frames
    where the recorded wall distance is negative, and red bodies are the arm's and a wall's."""
    scene, res = thesis_runs
    sim = Simulation([scene.davinci, *scene.walls, Frame(scene.target, name="target")])
    sim.record(res)
    data = load_scene_data(sim.to_html())
    an = analysis_of(data)
    assert data["nFrames"] == res.steps and an.d_safe == res.d_safe == 0.01
    assert an.families == ["external", "chest", "self"]
    for i, fam in enumerate(an.families):
        rec = res.min_dist_by_family[fam]
        fin = np.isfinite(rec)              # the controller prunes beyond its mu
        assert fin.sum() > 0.5 * res.steps
        np.testing.assert_allclose(an.dist[fin, i], rec[fin], atol=1e-5)
    bodies = data["bodies"]
    walls = {i for i, b in enumerate(bodies) if b["r"] == "obst"}
    inside = res.min_dist_external < 0
    assert 40 < inside.sum() < res.steps and not inside[0]
    for k in range(res.steps):
        red = {b for b, lv in an.lit[k].items() if lv == 2}
        assert bool(red & walls) == bool(inside[k]), k
        assert all(bodies[b]["own"] in ("arm1", *(w.name for w in scene.walls)) for b in red)
        amber = {b for b, lv in an.lit[k].items() if lv == 1}
        near = min(res.min_dist_by_family[f][k] for f in an.families)
        assert bool(amber | red) == bool(near < res.d_safe), k
    # the closest pair: its witness points are |d| apart and lie on an arm primitive
    k = int(np.argmin(res.min_dist_external))
    d = an.closest_d[k, 0]
    np.testing.assert_allclose(d, res.min_dist_external[k], atol=1e-5)
    pa, pb = an.closest[k, 0].astype(float)
    np.testing.assert_allclose(np.linalg.norm(pa - pb), abs(d), atol=1e-5)
    prims = [p for link in scene.arm.primitives(res.q[k]) for p in link]
    assert min(np.linalg.norm(p.project(pa) - pa) for p in prims) < 1e-5   # in the arm
    # in penetration: pb is on the surface of a wall (inside it, and just past it outside)
    n = (pb - pa) / np.linalg.norm(pb - pa)
    assert any(np.linalg.norm(w.project(pb) - pb) < 1e-5 and
               np.linalg.norm(w.project(pb + 1e-4 * n) - (pb + 1e-4 * n)) > 5e-5
               for w in scene.walls)
    # task error: the recorded r (pose task: position error m, axis error deg)
    np.testing.assert_allclose(an.err[:, 0, 0], np.linalg.norm(res.r[:, :3], axis=1), rtol=1e-6)
    ang = np.degrees(np.arccos(np.clip(1 - res.r[:, 3:], -1, 1))).max(axis=1)
    np.testing.assert_allclose(an.err[:, 0, 1], ang, rtol=1e-5, atol=1e-4)


def test_amber_pair_closer_than_d_safe(davinci):
    """A ball placed 4 mm from the tool tip's primitive (found by bisection on the true
    distance) is amber with that primitive, and not red; at 20 mm nothing is lit."""
    arm = davinci.arms[1]
    last = arm.primitives(arm.q0)[-1][-1]
    lo_c = last.center
    direction = np.array([0.3, -0.2, -1.0]) / np.linalg.norm([0.3, -0.2, -1.0])

    def ball_at(gap):
        a, b = 0.0, 0.5
        for _ in range(60):
            m = (a + b) / 2
            ball = ud.Ball(ud.trn(lo_c + m * direction), 0.02)
            (a, b) = (m, b) if arm.compute_dist([ball], arm.q0).min_dist < gap else (a, m)
        return ud.Ball(ud.trn(lo_c + b * direction), 0.02, name="ball")

    for gap, expect in ((0.004, 1), (0.02, 0)):
        ball = ball_at(gap)
        sim = Simulation([davinci, ball], d_safe=0.01)
        sim.add_frame(0.0, arm, arm.q0)
        data = load_scene_data(sim.to_html())
        an = analysis_of(data)
        np.testing.assert_allclose(an.dist[0, 0], gap, atol=1e-6)
        lit = an.lit[0]
        (ib,), = [[i for i, b in enumerate(data["bodies"]) if b["own"] == "ball"]]
        assert lit.get(ib, 0) == expect
        assert max(lit.values(), default=0) <= 1


def test_multi_run_draws_each_arm_and_arm_pairs():
    from uaibot_davinci.control import MultiArmController
    from uaibot_davinci.scenes import four_arms

    scene = four_arms()
    cart = scene.davinci
    ctrl = MultiArmController(cart.arms, scene.targets, obstacles=scene.obstacles,
                              chest=scene.chest, arm_rows=False,
                              arm_pairs_excluded=cart.arm_pairs_excluded)
    res = ctrl.run(scene.q_start, max_steps=40)
    sim = Simulation([cart, *scene.obstacles])
    sim.record(res)
    data = load_scene_data(sim.to_html())
    an = analysis_of(data)
    assert an.families[-1] == "arms" and data["analysis"]["arms"] == [a.name for a in cart.arms]
    colors = [a["color"] for a in data["arms"]]
    assert all(a["controlled"] for a in data["arms"]) and len(set(colors)) == 4
    for arm, color in zip(cart.arms, colors):   # every primitive of an arm in its own hue
        own = {b["c"] for b in data["bodies"] if b["own"] == arm.name and b["r"] == "prim"}
        assert color in own and not own & set(colors[:0] + [c for c in colors if c != color])
    truth = np.min(np.stack(list(res.min_dist_arms.values())), axis=0)
    fin = np.isfinite(truth)
    np.testing.assert_allclose(an.dist[fin, -1], truth[fin], atol=1e-5)
    red_frames = [k for k in range(res.steps) if 2 in an.lit[k].values()]
    assert red_frames and red_frames[0] == int(np.flatnonzero(truth < 0)[0])
    k = red_frames[0]
    owners = {data["bodies"][b]["own"] for b, lv in an.lit[k].items() if lv == 2}
    (i, j), = [p for p, v in res.min_dist_arms.items() if v[k] < 0][:1] or [(None, None)]
    assert {cart.arms[i].name, cart.arms[j].name} <= owners


def test_camera_and_playback_options(davinci):
    eye, target = np.array([2.0, 1.0, 1.5]), np.array([0.0, 0.5, 0.8])
    data = load_scene_data(Simulation([davinci], camera=(eye, target)).to_html())
    assert data["options"]["camera"] == {"eye": eye.tolist(), "target": target.tolist()}
    assert data["options"]["autoplay"] is False          # paused at step 0 by default
    assert load_scene_data(Simulation([davinci], camera="top", autoplay=True).to_html()
                           )["options"]["camera"] == {"view": "top"}
    for bad, err in (("diagonal", ValueError), (np.zeros(3), TypeError),
                     ((np.zeros(3), np.zeros(3)), ValueError), (([0, 0, np.nan], [1, 1, 1]), ValueError),
                     ((np.zeros(2), np.ones(3)), ValueError)):
        with pytest.raises(err, match="camera"):
            Simulation([davinci], camera=bad)
    with pytest.raises(TypeError, match="autoplay"):
        Simulation([davinci], autoplay="yes")
    with pytest.raises(ValueError, match="d_safe"):
        Simulation([davinci], d_safe=-0.01)
    with pytest.raises(ValueError, match="height"):
        Simulation([davinci], height=0)
    with pytest.raises(ValueError, match="color"):
        Simulation([davinci]).add(ud.Ball(np.eye(4), 0.1), color="not-a-colour")
    with pytest.raises(ValueError, match="opacity"):
        Simulation([davinci]).add(ud.Ball(np.eye(4), 0.1), opacity=1.5)


def test_view_is_framed_on_the_moving_arm_and_target(davinci, rng):
    arm = davinci.arms[1]
    res = fake_result(arm, 30, rng)
    target = ud.trn([-0.5, 0.7, 0.7])
    sim = Simulation([davinci, Frame(target)])
    sim.record(res)
    view = load_scene_data(sim.to_html())["options"]["view"]
    c, r = np.array(view["center"]), view["radius"]
    assert np.linalg.norm(target[:3, 3] - c) <= r            # the target is in the frame
    tips = arm.fkm(res.q)[:, :3, 3]
    assert np.all(np.linalg.norm(tips - c, axis=1) <= r)    # so is the tool's path
    whole = np.concatenate([a.frames(a.q0)[:, :3, 3] for a in davinci.arms])
    assert r < 0.45 * np.linalg.norm(np.ptp(whole, axis=0))  # tighter than the whole cart
    # with nothing recorded the page frames everything (no work to frame on)
    assert load_scene_data(Simulation([davinci]).to_html())["options"]["view"] is None


def test_primitive_color_opacity_and_repr():
    box = ud.Box(ud.trn([0.1, -0.2, 0.3]) @ ud.roty(-np.pi / 2), 0.05, 0.2, 1.4, name="wall",
                 color="SteelBlue", opacity=0.4)
    assert (box.color, box.opacity) == ("steelblue", 0.4)
    moved = box.moved(ud.trn([1, 0, 0]))
    assert (moved.color, moved.opacity) == ("steelblue", 0.4)
    text = repr(box)
    assert "\n" not in text and len(text) < 120
    for part in ("Box('wall'", "0.05 x 0.2 x 1.4 m", "at [0.1, -0.2, 0.3] m",
                 "rpy [0, -90, 0] deg", "color steelblue", "opacity 0.4"):
        assert part in text, (part, text)
    # rpy read back: R = rotz(yaw) roty(pitch) rotx(roll)
    R = ud.rotz(0.4) @ ud.roty(0.3) @ ud.rotx(-1.1)
    m = re.search(r"rpy \[([^\]]*)\]", repr(ud.Ball(R, 0.1)))
    np.testing.assert_allclose([float(x) for x in m.group(1).split(",")],
                               np.degrees([-1.1, 0.3, 0.4]), atol=0.01)
    assert repr(ud.Cylinder(np.eye(4), 0.1, 0.3)).startswith("Cylinder(r 0.1 m, h 0.3 m, at [0, 0, 0] m")
    for bad, err, name in ((dict(color=3), TypeError, "color"), (dict(color="#12"), ValueError, "color"),
                           (dict(opacity=-0.1), ValueError, "opacity"),
                           (dict(opacity=float("inf")), ValueError, "opacity"),
                           (dict(opacity="0.5"), TypeError, "opacity")):
        with pytest.raises(err, match=name):
            ud.Ball(np.eye(4), 0.1, **bad)
    with pytest.raises(ValueError, match="opacity"):
        box.opacity = 2
    # the page uses them
    data = load_scene_data(Simulation([box]).to_html())
    (b,) = [b for b in data["bodies"] if b["r"] == "obst"]
    assert (b["c"], b["o"]) == ("steelblue", 0.4)


def test_cli_pages_embed_meshes_on_request(tmp_path, mesh_dir, capsys):
    """'--meshes DIR' embeds the OBJ files in the CLI's animation (titled per run); a folder
    that does not exist is a usage error (exit status 2) naming the option."""
    from uaibot_davinci.cli import main

    assert main(["thesis", "--out", str(tmp_path), "--quiet", "--max-steps", "5",
                 "--meshes", str(mesh_dir)]) == 0
    for run in ("all_rows", "no_collision_rows"):
        data = load_scene_data(tmp_path / run / "animation.html")
        assert data["options"]["meshMode"] == "embedded"
        assert len(data["meshes"]) == 45 and all("v" in m for m in data["meshes"])
        assert run in data["title"] and data["options"]["autoplay"] is False
        assert data["analysis"] is not None and [f["label"] for f in data["frames"]] == ["target"]
    with pytest.raises(SystemExit) as exc:
        main(["thesis", "--out", str(tmp_path), "--meshes", str(tmp_path / "nope")])
    assert exc.value.code == 2 and "--meshes" in capsys.readouterr().err


def test_frame_options():
    f = Frame(np.eye(4), name="target", color="#0a0")
    assert (f.size, f.color) == (0.15, "#0a0")
    with pytest.raises(ValueError, match="color"):
        Frame(np.eye(4), color="bright")
    with pytest.raises(TypeError, match="size"):
        Frame(np.eye(4), size="big")


# ------------------------------------------------------------ the near band, per family
def family_segments(data):
    """famClosest (F, nfam, 2, 3) and the near-band-only bodies per frame, decoded."""
    an = data["analysis"]
    nf = data["nFrames"]
    off, body = unb64(an["hlNear"]["off"], "u4"), unb64(an["hlNear"]["body"], "u4")
    return (unb64(an["famClosest"], "f4").reshape(nf, len(an["families"]), 2, 3),
            [set(body[off[k]:off[k + 1]].tolist()) for k in range(nf)])


@pytest.fixture(scope="module")
def avoiding_run():
    """The thesis experiment with every constraint family (it keeps every pair beyond d_safe)."""
    from uaibot_davinci.control import QPController
    from uaibot_davinci.scenes import thesis

    scene = thesis()
    res = QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                       chest=scene.chest).run(scene.q_start)
    return scene, res


def test_near_band_and_closest_pair_per_family(avoiding_run):
    """The collision-avoiding run: nothing is closer than d_safe (the controller's record),
    but the pairs in the near band (2 d_safe by default) are lit, exactly in the frames where
    the recorded closest distance is in [d_safe, 2 d_safe); every family's witness segment is
    |d| long, starts on the arm and (for the walls) ends on a wall's surface; the run's
    closest approach per family is the recorded minimum."""
    scene, res = avoiding_run
    sim = Simulation([scene.davinci, *scene.walls, Frame(scene.target, name="target")])
    sim.record(res)
    data = load_scene_data(sim.to_html())
    an, base = data["analysis"], analysis_of(data)
    seg, band = family_segments(data)
    assert an["nearBand"] == pytest.approx(2 * res.d_safe) and an["dSafe"] == res.d_safe
    rec = {f: res.min_dist_by_family[f] for f in base.families}
    near = np.min(np.stack(list(rec.values())), axis=0)
    assert np.all(near >= res.d_safe - 1e-3)                    # the controller kept d_safe
    in_band = near < 2 * res.d_safe
    assert in_band.any()
    for k in range(res.steps):
        assert bool(band[k]) == bool(in_band[k]), k
        assert not band[k] & set(base.lit[k]), k                 # a body is listed once
    walls = {i for i, b in enumerate(data["bodies"]) if b["r"] == "obst"}
    assert all(data["bodies"][b]["own"] in ("arm1", "chest") or b in walls
               for k in range(res.steps) for b in band[k])
    for fi, fam in enumerate(base.families):
        fin = np.isfinite(rec[fam]) & (rec[fam] < 0.2)   # both measure pairs this close
        assert fin.sum() > 0.3 * res.steps
        np.testing.assert_allclose(base.dist[fin, fi], rec[fam][fin], atol=1e-5)
        for k in np.flatnonzero(fin)[::25]:
            pa, pb = seg[k, fi].astype(float)
            np.testing.assert_allclose(np.linalg.norm(pb - pa), abs(rec[fam][k]), atol=1e-5)
            prims = [p for link in scene.arm.primitives(res.q[k]) for p in link]
            assert min(np.linalg.norm(p.project(pa) - pa) for p in prims) < 1e-5
            if fam == "external":
                assert min(np.linalg.norm(w.project(pb) - pb) for w in scene.walls) < 1e-5
    (ext,) = [r for r in an["runClosest"] if r["family"] == "external"]
    assert ext["d"] == pytest.approx(np.nanmin(rec["external"]), abs=1e-6)
    assert base.dist[ext["frame"], 0] == pytest.approx(ext["d"], abs=1e-6)
    assert {r["family"] for r in an["runClosest"]} == set(base.families)
    # the wall segment is drawn even though a self pair inside the instrument is closer
    k = ext["frame"]
    assert base.closest_d[k, 0] < base.dist[k, 0] and np.isfinite(seg[k, 0]).all()


def test_near_band_option(avoiding_run, davinci):
    scene, res = avoiding_run
    sim = Simulation([scene.davinci, *scene.walls], near_band=0.01)   # = d_safe: no band
    sim.record(res)
    _, band = family_segments(load_scene_data(sim.to_html()))
    assert not any(band)
    sim = Simulation([scene.davinci, *scene.walls], near_band=0.05)
    sim.record(res)
    data = load_scene_data(sim.to_html())
    _, wide = family_segments(data)
    assert data["analysis"]["nearBand"] == 0.05
    assert sum(map(len, wide)) > 0
    for bad, err in (("2 cm", TypeError), (-0.01, ValueError), (np.inf, ValueError)):
        with pytest.raises(err, match="near_band"):
            Simulation([davinci], near_band=bad)
    with pytest.raises(ValueError, match="near_band"):
        Simulation([davinci], d_safe=0.02, near_band=0.01)
    sim = Simulation([scene.davinci], near_band=0.005)     # below the result's d_safe (0.01)
    sim.record(res)
    with pytest.raises(ValueError, match="near_band"):
        sim.scene_data()


def test_frame_rides_on_the_arm(davinci):
    """Frame(arm=, link=): drawn at the arm's DH frame (fkm(q, axis="dh")[link], our own
    kinematics' independent entry point) times its relative pose, in every frame; link -1
    is the base; an arm that is not in the Simulation, a bad link or half the pair are refused."""
    arm = davinci.arms[1]
    offset = ud.trn([0.0, 0.0, 0.05])
    sim = Simulation([davinci], eef_axes=False)
    sim.add(Frame(offset, arm=arm, link=4, size=0.1, name="f5"))
    sim.add(Frame(arm=arm, link=-1, name="base"))
    qs = [arm.q0.copy() for _ in range(5)]
    for k, qk in enumerate(qs):
        qk[4] += 0.3 * k
        sim.add_frame(0.1 * k, arm, qk)
    data = load_scene_data(sim.to_html())
    (f5,), (base,) = ([i for i, b in enumerate(data["bodies"]) if b.get("n") == n]
                      for n in ("f5", "base"))
    P = body_poses(data, f5)
    for k, qk in enumerate(qs):
        np.testing.assert_allclose(P[k], arm.fkm(qk, axis="dh")[4] @ offset, atol=1e-5)
    assert np.ptp(P[:, :3, 3], axis=0).max() > 0.01                 # it moves with the arm
    np.testing.assert_allclose(body_poses(data, base)[0], arm.frames(arm.q0[None])[0, 0], atol=1e-5)
    assert "arm=" in repr(Frame(arm=arm, link=2))
    with pytest.raises(ValueError, match="not part of this Simulation"):
        Simulation([]).add(Frame(arm=arm, link=0))
    with pytest.raises(ValueError, match="link"):
        Frame(arm=arm, link=arm.n)
    with pytest.raises(ValueError, match="arm and link"):
        Frame(np.eye(4), link=1)
    with pytest.raises(TypeError, match="arm"):
        Frame(np.eye(4), arm="arm1", link=1)
    with pytest.raises(TypeError, match="htm"):
        Frame()


def test_top_view_frames_the_chest(davinci):
    """The top view's framing holds the whole chest (its primitives' bounding boxes, from
    their own aabb) as well as the work."""
    arm = davinci.arms[1]
    sim = Simulation([davinci])
    sim.add_frame(0.0, arm, arm.q0)
    sim.add_frame(1.0, arm, arm.q0 + 0.2)
    view = load_scene_data(sim.to_html())["options"]["view"]
    c, r = np.array(view["top"]["center"]), view["top"]["radius"]
    for p in davinci.chest.primitives:
        lo, hi = p.aabb()
        for x in (lo[0], hi[0]):
            for y in (lo[1], hi[1]):
                assert np.hypot(x - c[0], y - c[1]) <= r + 1e-9
