"""The dVRK model (issue 22): ``create_davinci(model="dvrk")`` against independent truth.

- forward kinematics against a plain modified-DH (Craig) evaluation written here from the
  dVRK's published numbers (the table below, copied as numbers from PSM_Si.json, ECM_Si.json,
  LARGE_NEEDLE_DRIVER_420006.json and suj-si-jhu.json; CI has no mirror of them);
- the remote centre by construction: over 10,000 random active configurations per arm the
  shaft lines pass through ``arm.rcm`` (batch frames), which the active joints do not move;
- couplings, limits, exclusions, a finite-difference Jacobian, and 6-D reach with the setup
  joints locked.
"""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.collision import distance_pairs
from uaibot_davinci.robots.davinci import create_davinci

# --------------------------------------------------------------- the published numbers
# modified DH rows: (alpha, A, theta, D, type, offset); the joint value plus offset is added
# to theta (R) or D (P); T = Rx(alpha) Tx(A) Rz(theta) Tz(D)
PSM = [(1.5708, 0, 0, 0, "R", 1.5708), (-1.5708, 0, 0, 0, "R", -1.5708),
       (1.5708, 0, 0, 0, "P", -0.4826)]
TOOL = [(0, 0, 0, 0.467, "R", 0), (-1.5708, 0, 0, 0, "R", -1.5708),
        (-1.5708, 0.0091, 0, 0, "R", -1.5708)]
TOOLTIP = [[0, -1, 0, 0], [0, 0, 1, 0], [-1, 0, 0, 0], [0, 0, 0, 1]]
ECM = [(1.5708, 0, 0, 0, "R", 1.5708), (-1.5708, 0, 0, 0, "R", -1.5708),
       (1.5708, 0, 0, 0, "P", -0.3822), (0, 0, 0, 0.3829, "R", 0)]
# setup joints: rows (alpha, A, theta, D, type, active?), world_origin_to_SUJ (translation,
# rotation about z in quarter turns), SUJ_tip_to_tool_origin is the same for every arm
SUJ_PSM12 = [(0, 0, 0, 0.1471, "P", 1), (0, 0, 0, 0.6654, "R", 1), (0, 0.4572, 0, 0.1397, "R", 1),
             (0, 0.4572, 0, -0.1301, "R", 1), (1.5708, 0.049, -0.7854, 0, "R", 0),
             (-1.5708, 0, 0, 0, "R", 0)]
SUJ = {
    "PSM1": (SUJ_PSM12, [-0.2019, -0.0757, 0], 2),
    "PSM2": (SUJ_PSM12, [0.2019, -0.0757, 0], 0),
    "PSM3": ([(0, 0, 0, 0.0455, "P", 1), (0, 0, 0, 0.5887, "R", 1), (0, 0.3429, 0, -0.2667, "R", 1),
              (0, 0.4572, 0, 0.1397, "R", 1), (0, 0.4572, 0, -0.1864, "R", 1),
              (1.5708, 0.0483, -0.2618, 0, "R", 0), (-1.5708, 0, 0, 0, "R", 0)],
             [0, -0.2776, 0], -1),
    "ECM": ([(0, 0, 0, 0.1471, "P", 1), (0, 0, 0, 0.5861, "R", 1), (0, 0.3302, 0, 0.1397, "R", 1),
             (0, 0.3302, 0, 0.0549, "R", 1), (1.5708, 0.1352, -1.2217, 0, "R", 0),
             (-1.5708, 0, 0, 0, "R", 0)], [0, 0.1262, 0], 1),
}
TIP_TO_TOOL = ([0.8343, 0, 0], -1)
LIMITS = {"PSM": [(-2.964, 2.964), (-1.265, 1.301), (0.0, 0.29), (-4.53786, 4.53786),
                  (-1.39626, 1.39626), (-1.39626, 1.39626)],
          "ECM": [(-2.964, 2.964), (-1.1, 1.04), (0.001, 0.259), (-1.54, 1.54)]}
JAW = (-0.349066, 1.39626)


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _t(v):
    T = np.eye(4)
    T[:3, 3] = v
    return T


def _mdh(alpha, A, theta, D, kind, q):
    if kind == "R":
        theta = theta + q
    else:
        D = D + q
    return _rx(alpha) @ _t([A, 0, 0]) @ _rz(theta) @ _t([0, 0, D])


def published_fk(name, q_setup, q_arm):
    """The dVRK's composition: world_origin_to_SUJ, the SUJ rows (passive rows at 0),
    SUJ_tip_to_tool_origin, the arm's rows (q + offset), the tooltip offset."""
    rows, xyz, quarter = SUJ[name]
    T = _t(xyz) @ _rz(quarter * np.pi / 2)
    qs = iter(q_setup)
    for alpha, A, theta, D, kind, active in rows:
        T = T @ _mdh(alpha, A, theta, D, kind, next(qs) if active else 0.0)
    T = T @ _t(TIP_TO_TOOL[0]) @ _rz(TIP_TO_TOOL[1] * np.pi / 2)
    arm_rows = ECM if name == "ECM" else PSM + TOOL
    for (alpha, A, theta, D, kind, off), q in zip(arm_rows, q_arm):
        T = T @ _mdh(alpha, A, theta, D, kind, q + off)
    return T if name == "ECM" else T @ np.array(TOOLTIP, dtype=float)


# --------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def cart():
    return create_davinci(model="dvrk")


def coupled(arm, Q):
    """Q (B, n) with every follower set from its leader (the parallelogram's cables)."""
    Q = np.array(Q, dtype=float)
    for c in arm.couplings:
        Q[..., c.follower] = c.ratio * Q[..., c.leader]
    return Q


def random_active(arm, rng, B, scale=1.0):
    """(B, n): setup joints at q0, active joints uniform over (a share of) their range."""
    lim = arm.joint_limits
    act = arm.active_joints
    mid, half = lim[act].mean(1), (lim[act, 1] - lim[act, 0]) / 2 * scale
    Q = np.tile(arm.q0, (B, 1))
    Q[:, act] = rng.uniform(mid - half, mid + half, (B, act.size))
    return coupled(arm, Q)


# ----------------------------------------------------------------------------- tests
def test_model_keyword(cart):
    assert [a.name for a in cart.arms] == ["PSM1", "PSM2", "PSM3", "ECM"]
    assert [a.n for a in cart.arms] == [14, 14, 15, 10]
    assert [a.n for a in create_davinci().arms] == [10, 9, 9, 9]      # thesis stays default
    assert [a.n for a in ud.create_davinci(model="thesis").arms] == [10, 9, 9, 9]
    for bad in ("DVRK", "", None, 3):
        with pytest.raises(ValueError, match="model"):
            create_davinci(model=bad)
    assert all(a.has_rcm for a in cart.arms)
    assert not any(a.has_rcm for a in create_davinci().arms)
    data = ud.robots.dvrk.load_dvrk_data()["arms"]              # the data's meshes arrive
    for arm, d in zip(cart.arms, data):
        assert [len(g.meshes) for g in arm.links] == [len(x["meshes"]) for x in d["links"]]
    assert all(sum(len(g.meshes) for g in a.links) > 0 for a in cart.arms[:3])   # PSMs: .dae
    assert f"{sum(len(g.meshes) for g in cart.arms[0].links)} meshes" in repr(cart.arms[0])


def test_forward_kinematics_equal_the_published_dh(cart):
    """Random configurations of each arm (setup joints too, followers from the pitch): the
    end frame equals the plain modified-DH evaluation of the published numbers to 1e-9."""
    rng = np.random.default_rng(22)
    htm = ud.trn([0.3, -0.2, 0.1]) @ ud.rotz(0.7)
    moved = create_davinci(htm, model="dvrk")
    for arm, arm_moved in zip(cart.arms, moved.arms):
        lim = np.clip(arm.joint_limits, -3, 3)
        Q = coupled(arm, rng.uniform(lim[:, 0], lim[:, 1], (40, arm.n)))
        T = arm.fkm(Q)
        Tm = arm_moved.fkm(Q)
        for q, t, tm in zip(Q, T, Tm):
            ref = published_fk(arm.name, q[arm.setup_joints], q[arm.active_joints])
            assert np.abs(t - ref).max() < 1e-9
            assert np.abs(tm - htm @ ref).max() < 1e-9


def test_shaft_pivots_about_the_rcm(cart):
    """10,000 random active configurations per arm (setup joints still): every shaft line
    passes within 1e-9 m of ``arm.rcm``, the same point at every configuration."""
    rng = np.random.default_rng(7)
    for arm in cart.arms:
        Q = random_active(arm, rng, 10_000)
        ins = arm.instrument
        F = arm.frames(Q)[:, ins.shaft_link + 1]
        p = F[:, :3, :3] @ ins.shaft_point + F[:, :3, 3]
        u = F[:, :3, :3] @ ins.shaft_axis
        c = arm.rcm(arm.q0)[:3, 3]
        w = c - p
        miss = np.linalg.norm(w - (w * u).sum(1)[:, None] * u, axis=1)
        assert miss.max() <= 1e-9, (arm.name, miss.max())
        for q in Q[:20]:
            assert np.abs(arm.rcm(q) - arm.rcm(arm.q0)).max() < 1e-12
            pt, d = arm.shaft_line(q)
            assert np.linalg.norm(np.cross(c - pt, d)) < 1e-9
        # the tool tip is on the shaft line beyond the RCM by (insertion - 15.6 mm) for a PSM
        if arm.name != "ECM":
            k = arm.active_joints[2]
            tip_wrist = arm.frames(Q[:50])[:, arm.active_joints[3] + 1, :3, 3]
            dist = np.linalg.norm(tip_wrist - c, axis=1)
            assert np.allclose(dist, np.abs(Q[:50, k] - 0.4826 + 0.467), atol=1e-9)


def test_couplings_and_limits(cart):
    for arm in cart.arms:
        psm = arm.name != "ECM"
        act = arm.active_joints
        assert len(act) == (6 if psm else 4)
        assert np.allclose(arm.joint_limits[act], LIMITS["PSM" if psm else "ECM"])
        leader = act[1]                                # the pitch drives the parallelogram
        assert sorted(c.follower for c in arm.couplings) == list(arm.coupled_joints)
        assert [c.ratio for c in arm.couplings] == ([-1.0, 1.0, -1.0, 1.0] if psm
                                                    else [-1.0, 1.0])
        for c in arm.couplings:
            assert c.leader == leader
            assert np.allclose(sorted(c.ratio * arm.joint_limits[leader]),
                               arm.joint_limits[c.follower])
            assert arm.velocity_limits[c.follower] == arm.velocity_limits[leader]
            assert arm.q0[c.follower] == c.ratio * arm.q0[leader]
        assert arm.within_limits(arm.q0)
        assert np.all(np.isfinite(arm.velocity_limits)) and np.all(arm.velocity_limits > 0)
        assert arm.q0[act[2]] > arm.joint_limits[act[2], 0]          # the tool is inserted
        if psm:
            assert np.allclose(arm.instrument.jaw_limits, JAW)
        else:
            assert arm.instrument.jaw_limits is None
        # a coupling broken: the shaft leaves the RCM (the followers matter)
        q = arm.q0.copy()
        q[act[1]] = 0.3
        q = coupled(arm, q)
        q[arm.couplings[0].follower] += 0.05
        pt, d = arm.shaft_line(q)
        assert np.linalg.norm(np.cross(arm.rcm(q)[:3, 3] - pt, d)) > 1e-4


def _placed(arm, q, link, prim):
    idx = np.flatnonzero((np.asarray(arm.primitive_link) == link)
                         & (np.asarray(arm.primitive_index_in_link) == prim))
    return arm.primitive_arrays(q).take(idx)


def test_chest_exclusions_keep_a_constant_distance(cart):
    """Each (link, primitive, chest primitive) left out of the chest rows keeps its signed
    distance (1e-9 m) over random configurations of EVERY joint over its whole range (the
    carriage slides along the column's face; the post turns about its own axis)."""
    rng = np.random.default_rng(3)
    chest = cart.chest.primitive_arrays()
    for arm in cart.arms:
        assert arm.chest_excluded
        lim = arm.joint_limits
        Q = coupled(arm, rng.uniform(lim[:, 0], lim[:, 1], (300, arm.n)))
        Q[:2, 0] = lim[0]                                  # the column's two ends
        for link, prim, obst in arm.chest_excluded:
            assert obst is not None
            d = [distance_pairs(_placed(arm, q, link, prim), chest.take([obst]), tol=1e-12).dist[0]
                 for q in Q]
            assert np.ptp(d) < 1e-9, (arm.name, link, prim, min(d), max(d))


def test_self_exclusions_are_inside_the_arm_mechanism(cart):
    """The self pairs left out are pairs of the arm's own closed mechanism (the last setup
    link onward: base, yaw link, parallelogram, insertion stage, instrument; each with its
    reason, proved in test_dvrk_exclusions.py); every pair with a setup link below the
    base, and every arm-to-arm pair, keeps its rows."""
    for arm in cart.arms:
        s = int(arm.setup_joints.max())
        for i, j in arm.self_excluded_pairs:
            assert s <= i < j < arm.n
        for i, _, j, _ in getattr(arm, "self_excluded_primitives", ()):
            assert s <= i < j < arm.n
    assert cart.arm_pairs_excluded == ()


def test_jacobian_against_finite_differences(cart):
    rng = np.random.default_rng(5)
    h = 1e-6
    for arm in cart.arms:
        q = random_active(arm, rng, 1, 0.5)[0]
        J = arm.jac_geo(q)
        for j in range(arm.n):
            dq = np.zeros(arm.n)
            dq[j] = h
            Tp, Tm = arm.fkm(q + dq), arm.fkm(q - dq)
            v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ arm.fkm(q)[:3, :3].T
            w = np.array([W[2, 1], W[0, 2], W[1, 0]])
            assert np.abs(J[:3, j] - v).max() < 1e-7
            assert np.abs(J[3:, j] - w).max() < 1e-7


def test_six_d_reach_with_the_setup_locked(cart):
    """Random reachable 6-D targets (the pose at random active configurations near q0) with
    the setup joints locked: the PSM's 6 active joints (the wrist) reach them; the fraction
    over a larger sample is measured by benchmarks/dvrk_reach.py."""
    rng = np.random.default_rng(11)
    done = total = 0
    for arm in cart.arms[:3]:
        for q in random_active(arm, rng, 4, 0.25):
            ctrl = ud.QPController(arm, target=arm.fkm(q), lock_setup=True, chest=cart.chest)
            res = ctrl.run(arm.q0, max_steps=400)
            total += 1
            done += res.status == "converged"
            assert np.abs(res.q_final[arm.setup_joints] - arm.q0[arm.setup_joints]).max() < 1e-9
    assert done >= 0.9 * total, (done, total)


def test_the_cart_in_the_multi_arm_controller(cart):
    """All four arms together (arm-to-arm rows, chest, setup locked): a few steps run, the
    couplings hold and the RCMs stay put."""
    rng = np.random.default_rng(2)
    targets = [arm.fkm(random_active(arm, rng, 1, 0.1)[0]) for arm in cart.arms]
    ctrl = ud.MultiArmController(cart.arms, targets, chest=cart.chest, lock_setup=True)
    res = ctrl.run([a.q0 for a in cart.arms], max_steps=15)
    assert len(res.t) >= 10
    for arm, run in zip(cart.arms, res.runs):
        qf = run.q_final
        assert np.abs(arm.rcm(qf) - arm.rcm(arm.q0)).max() < 1e-9
        pt, d = arm.shaft_line(qf)
        assert np.linalg.norm(np.cross(arm.rcm(qf)[:3, 3] - pt, d)) < 1e-7


def test_the_cart_starts_clear(cart):
    """At q0 (independent pairwise distances): every arm-to-arm pair >= 40 mm apart, every
    self pair that has rows and every chest pair that has rows >= d_safe (0.01 m)."""
    arms = list(cart.arms)
    P = [a.primitive_arrays(a.q0) for a in arms]
    for i in range(len(arms)):
        for j in range(i + 1, len(arms)):
            d = min(distance_pairs(P[i].take([a]), P[j].take([b]), tol=1e-9).dist[0]
                    for a in range(len(P[i].kind)) for b in range(len(P[j].kind)))
            assert d >= 0.04, (arms[i].name, arms[j].name, d)
    chest = cart.chest.primitive_arrays()
    for arm, Pa in zip(arms, P):
        L = np.asarray(arm.primitive_link)
        k = np.asarray(arm.primitive_index_in_link)
        excl = set(map(tuple, arm.self_excluded_pairs))
        single = set(map(tuple, getattr(arm, "self_excluded_primitives", ())))
        for a in range(len(L)):
            for b in range(len(L)):
                if L[b] >= L[a] + 2 and (L[a], L[b]) not in excl \
                        and (L[a], k[a], L[b], k[b]) not in single:
                    assert distance_pairs(Pa.take([a]), Pa.take([b]), tol=1e-9).dist[0] >= 0.01
            for o in range(len(chest.kind)):
                if (L[a], k[a], o) not in arm.chest_excluded:
                    assert distance_pairs(Pa.take([a]), chest.take([o]), tol=1e-9).dist[0] >= 0.01


def test_instrument_jaw_limits_are_checked():
    from uaibot_davinci.robots.instrument import Instrument
    ins = Instrument(0, np.zeros(3), [0, 0, 1.0], jaw_limits=[-0.3, 1.2])
    assert np.allclose(ins.jaw_limits, [-0.3, 1.2]) and not ins.jaw_limits.flags.writeable
    for bad in ([1.0, 0.0], [0.0, 1.0, 2.0], [0.0, np.nan]):
        with pytest.raises(ValueError, match="jaw_limits"):
            Instrument(0, np.zeros(3), [0, 0, 1.0], jaw_limits=bad)
    assert Instrument(0, np.zeros(3), [0, 0, 1.0]).jaw_limits is None
