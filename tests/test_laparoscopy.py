"""scenes.laparoscopy(): each arm's remote centre at its port (residuals), a body closed but
for the ports, and runs that keep every promise at every recorded step: each shaft within
eps + 0.1 mm of its port (a point-to-line distance computed here from the frames), the body
entered only through the ports (every arm primitive against every body part by brute force,
``ud.distance``; only the instrument shaft inside the body's box), no pair of arms below
d_safe - 0.1 mm; the moving targets tracked. And the CLI's ``laparoscopy`` command."""

import json

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.cli import main
from uaibot_davinci.collision.primitives import Ball
from uaibot_davinci.port_placement import NOMINAL_STANDOFF as STANDOFF

TOL = 1e-4          # the promises' 0.1 mm


def line_distance(arm, q, port):
    """Port to the line through the shaft link's origin and the tool tip (thesis model)."""
    a = arm.frames(q)[arm.instrument.shaft_link + 1][:3, 3]
    u = arm.fkm(q)[:3, 3] - a
    return float(np.linalg.norm(np.cross(np.asarray(port) - a, u)) / np.linalg.norm(u))


def signed(res):
    return -abs(res.distance) if res.intersecting else res.distance


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.laparoscopy()


def body_violations(sc, k, q):
    """(smallest primitive-to-part distance, links of the primitives that meet the cavity)."""
    arm = sc.cart.arms[k]
    worst, inside = np.inf, set()
    cavity = sc.body.cavity
    for link, prims in enumerate(arm.primitives(q)):
        for p in prims:
            if signed(ud.distance(p, cavity)) <= 0.0:
                inside.add(link)
            for part in sc.obstacles:
                worst = min(worst, signed(ud.distance(p, part)))
    return worst, inside


def test_each_remote_centre_is_placed_at_its_port(scene):
    sc = scene
    assert sc.model == "thesis" and sc.port_arms == (0, 1, 3) and not sc.lock_setup
    for k in sc.port_arms:
        arm, q, P = sc.cart.arms[k], sc.q0[k], sc.ports[k]
        rp, ru, clear = sc.setup[k]
        assert rp < 1e-9 and ru < 1e-9 and clear >= sc.d_safe
        # independently: the shaft line through the port, along the port frame's z
        assert line_distance(arm, q, P[:3, 3]) < 1e-9
        tip = arm.fkm(q)[:3, 3]
        a = arm.frames(q)[arm.instrument.shaft_link + 1][:3, 3]
        np.testing.assert_allclose((tip - a) / np.linalg.norm(tip - a), P[:3, 2], atol=1e-9)
        # the nominal centre (the retracted tip) stands off outside, the tip is inside
        np.testing.assert_allclose(arm.rcm(q)[:3, 3], P[:3, 3] - STANDOFF * P[:3, 2], atol=1e-9)
        assert sc.body.inside(tip[None])[0]
        worst, inside = body_violations(sc, k, q)
        assert worst >= sc.d_safe and inside == {arm.instrument.shaft_link}
        assert arm.within_limits(q)


def test_the_body_is_closed_but_for_a_hole_at_each_port(scene):
    sc = scene
    T, wall = sc.body.htm, sc.body.wall
    for k in sc.port_arms:
        ball = Ball(ud.spatial.trn(sc.ports[k][:3, 3]), 1e-4)
        assert min(signed(ud.distance(ball, p)) for p in sc.obstacles) >= sc.body.hole_half - 1e-3
    # points of the wall's mid-plane away from every hole are inside a part
    rng = np.random.default_rng(0)
    half = sc.body.cavity_half + wall
    hits = 0
    for _ in range(200):
        xy = rng.uniform(-half[:2], half[:2])
        if min(np.abs(xy - p).max() for p in sc.body.ports_xy) < sc.body.hole_half + 1e-3:
            continue
        point = T[:3, :3] @ [xy[0], xy[1], -0.5 * wall] + T[:3, 3]
        ball = Ball(ud.spatial.trn(point), 1e-4)
        assert min(signed(ud.distance(ball, p)) for p in sc.obstacles) <= 0.0
        hits += 1
    assert hits > 100


def test_one_arm_tracks_a_surgeons_hand_through_its_port(scene):
    """Arm 1 alone (the others held), its target moving as the surgeon's hand for 12 s."""
    sc, k = scene, 1
    arm = sc.cart.arms[k]
    res = sc.controller(k).run(sc.q0[k], max_steps=400)
    assert res.status == "max_steps" and res.steps == 400
    port = sc.ports[k][:3, 3]
    d = [line_distance(arm, q, port) for q in res.q]
    assert max(d) <= sc.eps + TOL
    for q in res.q[::8]:
        worst, inside = body_violations(sc, k, q)
        assert worst >= sc.d_safe - TOL
        assert inside <= {arm.instrument.shaft_link}
    err = [np.linalg.norm(arm.fkm(q)[:3, 3] - sc.targets[k](t)) for q, t in zip(res.q, res.t)
           if t >= 5.0]
    assert max(err) < 5e-3 and np.median(err) < 1e-3
    tips = np.array([arm.fkm(q)[:3, 3] for q in res.q])
    assert np.ptp(tips, axis=0).max() > 0.01              # the tip moved over a centimetre


def _apart(sc, i, qi, j, qj):
    """The smallest distance between arms i and j by brute force over their primitives,
    without the cart's by-design exclusions."""
    a, b = sc.cart.arms[i], sc.cart.arms[j]
    skip = sc.cart.arm_pair_exclusions(a, b)
    worst = np.inf
    for la, pa in enumerate(a.primitives(qi)):
        for ia, p in enumerate(pa):
            for lb, pb in enumerate(b.primitives(qj)):
                for ib, r in enumerate(pb):
                    if any(la == e[0] and (e[1] is None or e[1] == ia) and lb == e[2]
                           and (e[3] is None or e[3] == ib) for e in skip):
                        continue
                    worst = min(worst, signed(ud.distance(p, r)))
    return worst


def assert_cart_keeps_its_promises(sc, res, every, pair_every, check_arm):
    """Every promise on a run of the whole cart, for either model: ``check_arm(sc, k, run,
    every)`` on each ported arm (its shaft on its port at every step, the body entered
    through its port only every ``every`` steps), every arm pair's recorded distance and,
    by brute force every ``pair_every`` steps, every pair of arms at least d_safe - 0.1 mm
    apart. Returns what check_arm returns, per ported arm."""
    out = {k: check_arm(sc, k, res.runs[k], every) for k in sc.port_arms}
    for pair, d in res.min_dist_arms.items():
        assert d.min() >= sc.d_safe - TOL, pair
    n = len(sc.cart.arms)
    for step in range(0, res.steps, pair_every):
        qs = [r.q[step] for r in res.runs]
        for i in range(n):
            for j in range(i + 1, n):
                assert _apart(sc, i, qs[i], j, qs[j]) >= sc.d_safe - TOL, (step, i, j)
    return out


def check_thesis_run(sc, k, run, every):
    """Arm k's shaft within eps + 0.1 mm of its port at every step (the line through the
    shaft link's origin and the tip), the body entered through the port only."""
    arm = sc.cart.arms[k]
    assert max(line_distance(arm, q, sc.ports[k][:3, 3]) for q in run.q) <= sc.eps + TOL
    for q in run.q[::every]:
        worst, inside = body_violations(sc, k, q)
        assert worst >= sc.d_safe - TOL and inside <= {arm.instrument.shaft_link}


def test_the_whole_cart_keeps_every_promise(scene):
    sc = scene
    res = sc.multi_controller().run(sc.q0, max_steps=300)
    assert res.steps == 300 and not res.softened.any()
    assert_cart_keeps_its_promises(sc, res, 25, 60, check_thesis_run)


def test_a_scene_with_the_ports_elsewhere_keeps_every_promise():
    """The patient 14 cm away (another body centre) and another draw of the placement
    search: every arm through its port, the promises as above on a run of the cart."""
    sc = ud.scenes.laparoscopy(body_centre=(1.1, -0.3, 0.5), seed=1, period=12.0)
    for k in sc.port_arms:
        assert sc.setup[k][0] < 1e-9 and sc.setup[k][2] >= sc.d_safe
    res = sc.multi_controller().run(sc.q0, max_steps=250)
    for k in sc.port_arms:
        check_thesis_run(sc, k, res.runs[k], 50)
    assert min(d.min() for d in res.min_dist_arms.values()) >= sc.d_safe - TOL


# ---------------------------------------------------------------- the dVRK cart
def roll_axis_distance(arm, q, port):
    """Port to the instrument's roll axis (the shaft's own axis: the roll joint turns the
    shaft about it), from the frames: the z axis of the frame the roll joint turns about
    (standard DH), checked against the insertion's slide axis, which is the same line."""
    F = arm.frames(q)
    s = arm.instrument.shaft_link
    a, u = F[s][:3, 3], F[s][:3, 2]
    assert int(arm.joint_types[s]) == 0 and int(arm.joint_types[s - 1]) == 1
    b, w = F[s - 1][:3, 3], F[s - 1][:3, 2]
    assert np.linalg.norm(np.cross(u, w)) < 1e-9 and np.linalg.norm(np.cross(b - a, u)) < 1e-9
    return float(np.linalg.norm(np.cross(np.asarray(port) - a, u)))


def instrument_links(arm):
    """The links that may enter the body: the shaft and what it carries (wrist, jaws)."""
    return set(range(arm.instrument.shaft_link, arm.n))


def angle(Ra, Rb):
    return float(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1.0) / 2.0, -1.0, 1.0)))


@pytest.fixture(scope="module")
def dvrk():
    return ud.scenes.laparoscopy(model="dvrk")


def test_dvrk_every_remote_centre_sits_at_its_port(dvrk):
    sc = dvrk
    assert sc.model == "dvrk" and sc.port_arms == (0, 1, 2, 3) and sc.lock_setup
    for k in sc.port_arms:
        arm, q, P = sc.cart.arms[k], sc.q0[k], sc.ports[k]
        rp, ru, clear = sc.setup[k]
        assert arm.has_rcm and rp < 1e-9 and ru < 1e-9 and clear >= sc.d_safe
        assert np.linalg.norm(arm.rcm(q)[:3, 3] - P[:3, 3]) < 1e-9      # the RCM at the port
        assert roll_axis_distance(arm, q, P[:3, 3]) < 1e-9
        tip = arm.fkm(q)[:3, 3]
        assert sc.body.inside(tip[None])[0]
        worst, inside = body_violations(sc, k, q)
        assert worst >= sc.d_safe and inside and inside <= instrument_links(arm)
        assert arm.within_limits(q)
    # the PSMs get the tip's pose (their wrist), the endoscope its tip's position
    # (the pose as a rotation vector: AxisAnglePoseTask, a PoseTask whose orientation rows
    # are linear in the angle)
    assert [type(sc.tasks[k][0]).__name__ for k in sc.port_arms] == \
        ["AxisAnglePoseTask"] * 3 + ["PortTipTask"]
    assert all(isinstance(sc.tasks[k][0], ud.PoseTask) for k in sc.port_arms[:3])


def check_dvrk_run(sc, k, run, every):
    """Every promise on arm k's run: the shaft on its port, the RCM still, the body entered
    through the port only; returns the 6-D tracking errors after 5 s (m, rad)."""
    arm, port = sc.cart.arms[k], sc.ports[k][:3, 3]
    rcm0 = arm.rcm(run.q[0])[:3, 3]
    assert max(roll_axis_distance(arm, q, port) for q in run.q) <= sc.eps + TOL
    assert max(np.linalg.norm(arm.rcm(q)[:3, 3] - rcm0) for q in run.q) < 1e-9
    assert np.abs(run.q[:, arm.setup_joints] - run.q[0, arm.setup_joints]).max() < 1e-12
    for q in run.q[::every]:
        worst, inside = body_violations(sc, k, q)
        assert worst >= sc.d_safe - TOL and inside <= instrument_links(arm)
    pos, ori = [], []
    for q, t in zip(run.q, run.t):
        if t >= 5.0:
            T, G = arm.fkm(q), np.asarray(sc.targets[k](t))
            if G.shape == (4, 4):
                pos.append(np.linalg.norm(T[:3, 3] - G[:3, 3]))
                ori.append(angle(T[:3, :3], G[:3, :3]))
            else:
                pos.append(np.linalg.norm(T[:3, 3] - G))
    return np.array(pos), np.array(ori)


def test_dvrk_one_psm_tracks_a_surgeons_hand_pivoting_at_its_port(dvrk):
    """PSM2 alone (the others held), a 6-D target moving as the surgeon's hand for 10 s."""
    sc, k = dvrk, 1
    arm = sc.cart.arms[k]
    res = sc.controller(k).run(sc.q0[k], max_steps=340)
    assert res.status == "max_steps" and res.steps == 340
    pos, ori = check_dvrk_run(sc, k, res, 10)
    # the thesis's pose residual is flat at zero orientation error: a lag of about 1.5 deg
    # while the shaft pivots; with the rotation vector the wrist keeps the orientation
    assert pos.max() < 3e-3 and np.median(pos) < 1.5e-3
    assert ori.max() < np.deg2rad(3.0) and np.median(ori) < np.deg2rad(2.0)
    assert ori.max() < np.deg2rad(0.05)
    tips = np.array([arm.fkm(q)[:3, 3] for q in res.q])
    assert np.ptp(tips, axis=0).max() > 0.01              # the tip moved over a centimetre
    for j in (0, 2, 3):                                   # the held arms, by brute force
        for q in res.q[::40]:
            assert _apart(sc, k, q, j, sc.q0[j]) >= sc.d_safe - TOL, j


def test_dvrk_a_scene_with_the_ports_elsewhere_keeps_every_promise(dvrk):
    """The patient 5 cm further from the cart and another draw of the placement search:
    every RCM on its port, and the promises on a short run of the whole cart."""
    centre = dvrk.body.htm[:3, 3] + [0.0, 0.05, 0.0]
    sc = ud.scenes.laparoscopy(model="dvrk", body_centre=centre, seed=1)
    for k in sc.port_arms:
        arm = sc.cart.arms[k]
        assert np.linalg.norm(arm.rcm(sc.q0[k])[:3, 3] - sc.ports[k][:3, 3]) < 1e-9
        assert sc.setup[k][2] >= sc.d_safe
    res = sc.multi_controller().run(sc.q0, max_steps=120)
    for k in sc.port_arms:
        check_dvrk_run(sc, k, res.runs[k], 60)
    assert min(d.min() for d in res.min_dist_arms.values()) >= sc.d_safe - TOL
    qs = [r.q[-1] for r in res.runs]
    assert min(_apart(sc, i, qs[i], j, qs[j]) for i in range(4)
               for j in range(i + 1, 4)) >= sc.d_safe - TOL


def test_dvrk_the_whole_cart_keeps_every_promise(dvrk):
    sc = dvrk
    res = sc.multi_controller().run(sc.q0, max_steps=250)
    assert res.steps == 250 and not res.softened.any()
    errs = assert_cart_keeps_its_promises(sc, res, 25, 50, check_dvrk_run)
    for pos, ori in errs.values():
        assert pos.max() < 3e-3 and (not len(ori) or ori.max() < np.deg2rad(3.0))
    ecm = res.runs[3]                                     # the endoscope, held at its site
    assert np.ptp(ecm.q[-50:, ecm.arm.active_joints], axis=0).max() < 1e-3


@pytest.fixture(scope="module")
def dvrk_012():
    """PSM1, PSM2 and PSM3 through ports, the endoscope (ECM) without one: at its q0 it
    stands over the patient between the PSMs' ports, so it is parked out of the way."""
    return ud.scenes.laparoscopy(model="dvrk", arms=[0, 1, 2])


def test_dvrk_a_subset_of_the_arms_is_placed_the_idle_endoscope_parked(dvrk_012):
    sc = dvrk_012
    assert sc.port_arms == (0, 1, 2) and sc.lock_setup
    for k in sc.port_arms:
        arm = sc.cart.arms[k]
        assert np.linalg.norm(arm.rcm(sc.q0[k])[:3, 3] - sc.ports[k][:3, 3]) < 1e-9
        assert roll_axis_distance(arm, sc.q0[k], sc.ports[k][:3, 3]) < 1e-9
        assert sc.setup[k][2] >= sc.d_safe
    ecm, q = sc.cart.arms[3], sc.q0[3]
    assert np.abs(q - ecm.q0).max() > 0.1 and ecm.within_limits(q)       # parked
    worst, inside = body_violations(sc, 3, q)
    assert worst >= sc.d_safe and not inside
    # at its q0 the endoscope would stand within d_safe of PSM1 placed at its port
    assert _apart(sc, 0, sc.q0[0], 3, ecm.q0) < sc.d_safe
    res = sc.multi_controller().run(sc.q0, max_steps=60)
    assert_cart_keeps_its_promises(sc, res, 20, 30, check_dvrk_run)
    assert np.abs(res.runs[3].q - q).max() < 1e-3             # the parked arm stays parked


def test_a_thesis_subset_keeps_its_arms_slots_in_the_row():
    """Arms 1 and 3 alone: their ports where they are in the full row (squeezed together,
    arm 3's port would be out of its reach), every promise on a short run."""
    sc = ud.scenes.laparoscopy(arms=[1, 3])
    np.testing.assert_allclose(sc.body.ports_xy, [[0.0, 0.0], [0.0, 0.11]], atol=1e-12)
    for k in sc.port_arms:
        assert sc.setup[k][0] < 1e-9 and sc.setup[k][2] >= sc.d_safe
    res = sc.multi_controller().run(sc.q0, max_steps=40)
    assert_cart_keeps_its_promises(sc, res, 20, 20, check_thesis_run)


#: Layouts drawn by benchmarks/bench_laparoscopy.py (the patient moved and rescaled, the
#: ports moved on the wall); every promise checked on a short run.
LAYOUTS = {
    "dvrk_123": dict(model="dvrk", arms=[1, 2, 3], body_centre=[0.099, 0.877, 0.357],
                     cavity_half=[0.227, 0.219, 0.117], moving=True, seed=17,
                     ports_xy=[[-0.054, 0.02], [-0.033, 0.159], [-0.029, -0.106]]),
    "thesis_01": dict(model="thesis", arms=[0, 1], body_centre=[0.971, -0.377, 0.503],
                      cavity_half=[0.207, 0.182, 0.125], moving=True, seed=3,
                      ports_xy=[[-0.036, -0.09], [-0.038, 0.021]]),
}


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_a_random_layout_keeps_every_promise(name):
    kw = LAYOUTS[name]
    sc = ud.scenes.laparoscopy(**kw)
    np.testing.assert_allclose(sc.body.ports_xy, kw["ports_xy"])
    np.testing.assert_allclose(sc.body.cavity_half, kw["cavity_half"])
    for i, k in enumerate(sc.port_arms):
        T = sc.body.htm
        want = T[:3, :3] @ [*kw["ports_xy"][i], -0.5 * sc.body.wall] + T[:3, 3]
        np.testing.assert_allclose(sc.ports[k][:3, 3], want, atol=1e-12)
        assert sc.setup[k][0] < 1e-9 and sc.setup[k][2] >= sc.d_safe
    res = sc.multi_controller().run(sc.q0, max_steps=60)
    check = check_dvrk_run if sc.model == "dvrk" else check_thesis_run
    assert_cart_keeps_its_promises(sc, res, 20, 30, check)


def test_a_port_out_of_reach_is_a_value_error_naming_it_and_by_how_much():
    """The thesis model's arm 0 reaches its port only with the body's wall below about
    0.55 m: 12 cm higher, its nominal centre falls short, and the error says by how much."""
    with pytest.raises(ValueError, match=r"port of arm 0 at \[.*\] m is out of reach of arm "
                                         r"'arm0'.* [0-9.]+ mm from"):
        ud.scenes.laparoscopy(body_centre=(1.0, -0.4, 0.62), arms=[0, 1])


@pytest.mark.parametrize("kw, err, word", [
    (dict(model="xyz"), ValueError, "model"), (dict(model=3), TypeError, "model"),
    (dict(arms=[7]), ValueError, "arms"), (dict(arms="01"), TypeError, "arms"),
    (dict(arms=[1, 1]), ValueError, "arms"), (dict(arms=[]), ValueError, "arms"),
    (dict(eps=0.0), ValueError, "eps"), (dict(moving="yes"), TypeError, "moving"),
    (dict(period=0.0), ValueError, "period"), (dict(seed=-1), ValueError, "seed"),
    (dict(body_centre=[0.0, 1.0]), ValueError, "body_centre"),
    (dict(order=[0, 1]), ValueError, "order"),
    (dict(cavity_half=[0.2, 0.1]), ValueError, "cavity_half"),
    (dict(cavity_half=[0.2, -0.1, 0.1]), ValueError, "cavity_half"),
    (dict(ports_xy=[[0.0, 0.0]]), ValueError, "ports_xy"),
    (dict(ports_xy=[[0.0, 0.0], [0.0, 0.05], [0.0, 0.12]]), ValueError, "overlap"),
    (dict(ports_xy=[[0.0, 0.0], [0.0, 0.12], [0.0, 0.3]], cavity_half=[0.2, 0.2, 0.1]),
     ValueError, "inside the wall"),
    (dict(ports_xy=[[0.0, -0.1], [0.0, 0.0], [0.0, 0.1]], order=[0, 1, 3]), ValueError,
     "order or ports_xy"),
])
def test_the_scenes_arguments_are_checked(kw, err, word):
    with pytest.raises(err, match=word):
        ud.scenes.laparoscopy(**kw)


@pytest.mark.parametrize("kw, err, word", [
    (dict(port=[0.0, 0.0]), ValueError, "port"), (dict(direction=[0.0, 0.0, 0.0]), ValueError,
                                                  "direction"),
    (dict(weight=0.0), ValueError, "weight"), (dict(iters=0), ValueError, "iters"),
    (dict(iters=2.5), TypeError, "iters"), (dict(joints=[0, 0]), ValueError, "joints"),
    (dict(joints=[99]), ValueError, "joints"), (dict(tol=-1.0), ValueError, "tol"),
])
def test_port_iks_arguments_are_checked(kw, err, word):
    from uaibot_davinci.port_placement import port_ik

    arm = ud.create_davinci().arms[1]
    args = {"port": [1.0, -0.4, 0.5], "direction": [0.0, 0.0, -1.0], **kw}
    with pytest.raises(err, match=word):
        port_ik(arm, arm.q0, args.pop("port"), **args)


def test_port_ik_reaches_a_reachable_goal():
    """A goal made from a known configuration: the remote centre and shaft direction of the
    arm at q*, solved for from q0 over the setup and aiming joints."""
    from uaibot_davinci.port_placement import port_ik

    arm = ud.create_davinci().arms[1]
    q_star = arm.q0.copy()
    q_star[[1, 2, 4, 5]] += [0.2, -0.15, 0.1, 0.05]
    q_star[[6, 7]] += 0.05                             # the followers copy the leader (q6)
    goal, u = arm.rcm(q_star)[:3, 3], arm.shaft_line(q_star)[1]
    q, rp, ru = port_ik(arm, arm.q0, goal, u)
    assert rp < 1e-9 and ru < 1e-9
    assert np.linalg.norm(arm.rcm(q)[:3, 3] - goal) < 1e-9
    assert np.linalg.norm(arm.shaft_line(q)[1] - u) < 1e-9


def test_the_cli_command_writes_both_runs(tmp_path, capsys):
    assert main(["laparoscopy", "--out", str(tmp_path), "--max-steps", "20", "--no-html"]) == 0
    out, err = capsys.readouterr()
    lines = out.strip().splitlines()
    assert [ln.split("]")[0] for ln in lines] == ["[ports", "[no_ports"]
    assert "thesis model, every arm" in err
    s = json.loads((tmp_path / "ports" / "summary.json").read_text())
    assert s["steps"] == 20 and set(s["ports"]) == {"0", "1", "3"}
    for v in s["ports"].values():
        assert v["max_shaft_to_port_m"] <= v["eps_m"] + TOL
    assert "farthest shaft from its port" in lines[0]


def test_the_cli_command_writes_the_same_files_for_the_dvrk_model(tmp_path, capsys):
    for model, steps in (("dvrk", "180"), ("thesis", "20")):     # the dVRK run past 5 s
        argv = ["laparoscopy", "--model", model, "--out", str(tmp_path / model),
                "--max-steps", steps, "--no-html"]
        assert main(argv) == 0
    out, err = capsys.readouterr()
    assert "dvrk model, every arm" in err
    assert [ln.split("]")[0] for ln in out.strip().splitlines()] == ["[ports", "[no_ports"] * 2
    files = {m: sorted(p.relative_to(tmp_path / m).as_posix()
                       for p in (tmp_path / m).rglob("*") if p.is_file())
             for m in ("dvrk", "thesis")}
    assert files["dvrk"] == files["thesis"] == ["no_ports/summary.json", "ports/summary.json"]
    s = json.loads((tmp_path / "dvrk" / "ports" / "summary.json").read_text())
    t = json.loads((tmp_path / "thesis" / "ports" / "summary.json").read_text())
    assert s["steps"] == 180 and s["model"] == "dvrk" and set(s["ports"]) == {"0", "1", "2", "3"}
    assert set(t) <= set(s)                              # every key the thesis run writes
    for k, v in s["ports"].items():
        assert v["max_shaft_to_port_m"] <= 1e-9           # exact RCMs, locked setup
        assert ("max_tip_angle_error_after_5s_rad" in v) == (k != "3")   # PSMs: 6-D
        assert v["max_tip_error_after_5s_m"] < 3e-3
        assert k == "3" or v["max_tip_angle_error_after_5s_rad"] < np.deg2rad(3.0)


@pytest.mark.parametrize("argv, word", [
    (["--model", "nope"], "--model"), (["--arm", "2"], "--arm"), (["--arm", "x"], "--arm"),
])
def test_the_cli_refuses_in_one_line(tmp_path, capsys, argv, word):
    with pytest.raises(SystemExit) as exc:
        main(["laparoscopy", "--out", str(tmp_path), *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("uaibot-davinci laparoscopy: error: argument " + word)


def test_a_layout_without_a_clear_placement_is_a_value_error():
    """Ports where the arms cannot be placed clear of each other (the held-out dVRK layout,
    seed 7000 of the tester's): refused with a ValueError that says what to move (also a
    RuntimeError, as it was)."""
    rng = np.random.default_rng(7000)
    base = (np.arange(4) - 1.5) * 0.13
    ports_xy = np.column_stack([rng.uniform(-0.04, 0.04, 4), base + rng.uniform(-0.02, 0.02, 4)])
    cavity = np.array([0.2, 0.17, 0.11]) * rng.uniform(0.85, 1.2, 3)
    cavity[1] = max(cavity[1], abs(ports_xy[:, 1]).max() + 0.06)
    with pytest.raises(ValueError, match="laparoscopy: .*move") as e:
        ud.scenes.laparoscopy(model="dvrk", ports_xy=ports_xy, cavity_half=cavity, seed=7000)
    assert isinstance(e.value, RuntimeError)
