"""The dVRK model's self-collision exclusions (issue 19, item 3): each one has a reason.

A self pair (link i, link j >= i + 2) of ``create_davinci(model="dvrk")`` is left without
rows only with a reason the data state (``load_dvrk_data()["arms"][k]["self_exclusions"]``),
proved here against the kinematics and exact distances, over random configurations of
EVERY joint over its whole range (followers from their leaders):

- "pinned": a point fixed in both links' frames (on the axis of a joint of the closed loop
  that the serial walk does not take) lies at least 1 mm inside a primitive of each, so the
  two links touch at every configuration and a row could never be met;
- "contact": the links' relative pose is a pure translation driven by one joint (the
  parallelogram's top and bottom bars); on a grid over that joint's whole range their
  deepest overlap is >= depth, and since a signed distance between convex bodies changes by
  at most the relative translation, which moves at most speed x step between grid points,
  depth > speed x step / 2 proves the overlap everywhere in between;
- "clear": the shaft in the insertion link: the joints between are the slide and a turn
  about the shaft's own axis (invisible to the distance), so the distance is a function of
  the slide; on a grid over its range it stays >= d_safe + step / 2, so never below d_safe
  and a row could never act;
- "constant": every primitive pair keeps its signed distance (ptp < 1e-9 m);
- "open": NOT by construction, each named with its reason (the Classic meshes the boxes are
  fitted to come closer than d_safe over the Si's pitch range at the pitches a port
  placement uses; the ECM's rod 1.1-4.5 mm from its guide): the set is pinned down here so
  that it cannot grow unseen, and each is shown to be neither constant nor clear.

Every other pair of links two or more apart gets rows and starts clear of d_safe at q0.
"""

import numpy as np
import pytest

from uaibot_davinci.collision import BOX, CYLINDER, Ball, distance_pairs, pack
from uaibot_davinci.robots.chain import PRISMATIC
from uaibot_davinci.robots.davinci import create_davinci
from uaibot_davinci.robots.dvrk import load_dvrk_data

MARGIN = 1e-3            # a pinned point lies at least this deep inside both primitives
D_SAFE = 0.01


@pytest.fixture(scope="module")
def cart():
    return create_davinci(model="dvrk")


@pytest.fixture(scope="module")
def proofs():
    return {a["name"]: a["self_exclusions"] for a in load_dvrk_data()["arms"]}


def coupled(arm, Q):
    Q = np.array(Q, dtype=float)
    for c in arm.couplings:
        Q[..., c.follower] = c.ratio * Q[..., c.leader]
    return Q


def whole_range(arm, rng, B=300):
    lim = arm.joint_limits
    Q = coupled(arm, rng.uniform(lim[:, 0], lim[:, 1], (B, arm.n)))
    Q[0], Q[1] = coupled(arm, lim[:, 0]), coupled(arm, lim[:, 1])   # ends (after coupling)
    return Q


def link_pairs(arm, i, j):
    L = np.asarray(arm.primitive_link)
    return ([a for a in range(len(L)) for b in range(len(L)) if L[a] == i and L[b] == j],
            [b for a in range(len(L)) for b in range(len(L)) if L[a] == i and L[b] == j])


def signed_distance(arrays, k, p):
    """Signed distance of the world point p (3,) to primitive k of ``arrays`` (closed form:
    box or cylinder)."""
    loc = arrays.rot[k].T @ (p - arrays.pos[k])
    h = arrays.half[k]
    assert arrays.kind[k] in (BOX, CYLINDER)
    if arrays.kind[k] == BOX:
        e = np.abs(loc) - h
    else:                                            # cylinder: half = (r, r, h/2)
        e = np.array([np.hypot(loc[0], loc[1]) - h[0], abs(loc[2]) - h[2]])
    return np.linalg.norm(np.maximum(e, 0.0)) + min(e.max(), 0.0)


#: the open pairs, by the joint names of their links ("setup": the last setup link)
OPEN = {"PSM": {("setup", "pitch_bottom"), ("setup", "pitch_back"), ("setup", "pitch_top"),
                ("yaw", "pitch_bottom"), ("yaw", "pitch_top"), ("pitch_front", "pitch_back")},
        "ECM": {("yaw", "pitch_bar"), ("pitch_bar", "insertion"), ("pitch_front", "roll")}}


def test_every_exclusion_has_a_reason(cart, proofs):
    """The data's reasons are exactly the arm's exclusions, every pair in the arm's own
    mechanism (last setup link on); per PSM two pinned pivots, the bars in contact, the
    shaft clear, and the named open pairs; the ECM only its named open pairs; the chest's
    and the arm-to-arm rules unchanged."""
    names = {a["name"]: a["joint_names"] for a in load_dvrk_data()["arms"]}
    for arm in cart.arms:
        got = proofs[arm.name]
        assert [tuple(e["links"]) for e in got] == list(arm.self_excluded_pairs)
        s = int(arm.setup_joints.max())
        jn = ["setup" if k == s else n for k, n in enumerate(names[arm.name])]
        for e in got:
            i, j = e["links"]
            assert s <= i and j >= i + 2 and j < arm.n
            assert e["kind"] in ("pinned", "contact", "clear", "constant", "open")
        is_psm = arm.name != "ECM"
        opened = {(jn[e["links"][0]], jn[e["links"][1]]) for e in got if e["kind"] == "open"}
        assert opened == OPEN["PSM" if is_psm else "ECM"], (arm.name, opened)
        assert all(isinstance(e.get("reason"), str) and e["reason"] for e in got
                   if e["kind"] == "open")
        proved = sorted(e["kind"] for e in got if e["kind"] != "open")
        assert proved == (["clear", "contact", "pinned", "pinned"] if is_psm else []), proved
        if is_psm:
            pins = {(jn[e["links"][0]], jn[e["links"][1]]) for e in got if e["kind"] == "pinned"}
            assert pins == {("yaw", "pitch_back"), ("pitch_bottom", "pitch_insertion_link")}
    assert cart.arm_pairs_excluded == ()


def test_pinned_pairs_touch_at_every_configuration(cart, proofs):
    """The recorded point is the same world point seen from both links at 300 random
    configurations of the whole range (fixed in both frames), and lies >= 1 mm inside the
    named primitive of each (closed form, and the library's exact ball-box distance of a
    1 mm ball there: fully inside both)."""
    rng = np.random.default_rng(191)
    n_pinned = 0
    for arm in cart.arms:
        for e in proofs[arm.name]:
            if e["kind"] != "pinned":
                continue
            n_pinned += 1
            i, j = e["links"]
            ki, kj = e["primitives"]
            L = np.asarray(arm.primitive_link)
            K = np.asarray(arm.primitive_index_in_link)
            gi = int(np.flatnonzero((L == i) & (K == ki))[0])
            gj = int(np.flatnonzero((L == j) & (K == kj))[0])
            a, b = np.r_[e["point"], 1.0], np.r_[e["point_other"], 1.0]
            Q = whole_range(arm, rng)
            F = arm.frames(Q)
            pa, pb = (F[:, i + 1] @ a)[:, :3], (F[:, j + 1] @ b)[:, :3]
            assert np.abs(pa - pb).max() < 1e-9, (arm.name, i, j, np.abs(pa - pb).max())
            assert np.ptp(pa, axis=0).max() > 1e-3            # it does move in the world
            for q, p in zip(Q[:40], pa[:40]):
                P = arm.primitive_arrays(q)
                assert signed_distance(P, gi, p) <= -MARGIN
                assert signed_distance(P, gj, p) <= -MARGIN
                T = np.eye(4)
                T[:3, 3] = p
                balls = pack([Ball(T, MARGIN), Ball(T, MARGIN)])
                d = distance_pairs(balls, P.take([gi, gj]), tol=1e-12).dist
                assert np.all(d <= -2 * MARGIN + 1e-9), (arm.name, i, j, d)
    assert n_pinned == 6


def test_contact_pairs_overlap_over_the_whole_range(cart, proofs):
    """The bars' relative pose depends on the pitch only (random whole-range configurations
    give the pose of the pitch alone) and is a pure translation; on a 1 mrad grid over the
    pitch's whole range the deepest overlap is >= 2 mm (box pairs: exact depths), more than
    the most the translation can change it between grid points."""
    rng = np.random.default_rng(192)
    n = 0
    for arm in cart.arms:
        for e in proofs[arm.name]:
            if e["kind"] != "contact":
                continue
            n += 1
            i, j = e["links"]
            k = int(e["leader"])
            assert {c.leader for c in arm.couplings if i < c.follower <= j} == {k}
            assert all(any(c.follower == m for c in arm.couplings) for m in range(i + 1, j + 1))
            Q = whole_range(arm, rng, 100)
            F = arm.frames(Q)
            rel = np.linalg.inv(F[:, i + 1]) @ F[:, j + 1]
            Q1 = coupled(arm, np.where(np.arange(arm.n) == k, Q[:, [k]], 0.0))
            F1 = arm.frames(Q1)
            assert np.abs(np.linalg.inv(F1[:, i + 1]) @ F1[:, j + 1] - rel).max() < 1e-12
            assert np.abs(rel[:, :3, :3] - rel[0, :3, :3]).max() < 1e-12      # translation
            lo, hi = arm.joint_limits[k]
            grid = np.linspace(lo, hi, int(np.ceil((hi - lo) / 1e-3)) + 1)
            h = grid[1] - grid[0]
            G = coupled(arm, np.where(np.arange(arm.n) == k, grid[:, None], arm.q0))
            FG = arm.frames(G)
            t = (np.linalg.inv(FG[:, i + 1]) @ FG[:, j + 1])[:, :3, 3]
            speed = 1.01 * np.linalg.norm(np.diff(t, axis=0), axis=1).max() / h
            ia, ib = link_pairs(arm, i, j)
            worst = -np.inf
            for q in G:
                P = arm.primitive_arrays(q)
                r = distance_pairs(P.take(ia), P.take(ib), tol=1e-12)
                m = int(np.argmin(r.dist))
                assert r.gap[m] == 0.0                             # an exact depth
                worst = max(worst, r.dist[m])
            assert -worst >= 0.002 and -worst > speed * h / 2, (arm.name, worst, speed)
    assert n == 3


def test_clear_pairs_stay_beyond_d_safe(cart, proofs):
    """The shaft (cylinders on the roll axis, which the slide moves along) against the
    insertion link: the turn does not change the distance (random whole-range
    configurations give the distance of their slide alone, 1e-9); on a grid over the
    slide's whole range the distance stays >= d_safe + step / 2 (a slide by s moves every
    point by s), so it is never below d_safe."""
    rng = np.random.default_rng(194)
    n = 0
    for arm in cart.arms:
        for e in proofs[arm.name]:
            if e["kind"] != "clear":
                continue
            n += 1
            i, j = e["links"]
            k = int(e["joint"])
            ia, ib = link_pairs(arm, i, j)
            assert [m for m in range(i + 1, j + 1) if arm.joint_types[m] == PRISMATIC] == [k]
            F = arm.frames(arm.q0)
            P0 = arm.primitive_arrays(arm.q0)
            p, u = F[k][:3, 3], F[k][:3, 2]
            for r in range(i + 1, j + 1):                  # every joint between: on the line
                w = F[r][:3, 3] - p
                assert abs(abs(F[r][:3, 2] @ u) - 1) < 1e-12
                assert np.linalg.norm(w - (w @ u) * u) < 1e-9
            for b in set(ib):                              # link j: cylinders on the line
                w = P0.pos[b] - p
                assert P0.kind[b] == CYLINDER and abs(abs(P0.rot[b][:, 2] @ u) - 1) < 1e-12
                assert np.linalg.norm(w - (w @ u) * u) < 1e-9
            for q in whole_range(arm, rng, 100):
                q1 = arm.q0.copy()
                q1[k] = q[k]
                d = distance_pairs(arm.primitive_arrays(q).take(ia),
                                   arm.primitive_arrays(q).take(ib), tol=1e-12).dist
                d1 = distance_pairs(arm.primitive_arrays(q1).take(ia),
                                    arm.primitive_arrays(q1).take(ib), tol=1e-12).dist
                assert np.abs(d - d1).max() < 1e-9
            lo, hi = arm.joint_limits[k]
            grid = np.linspace(lo, hi, int(np.ceil((hi - lo) / 2.5e-4)) + 1)
            h = grid[1] - grid[0]
            low = np.inf
            for x in grid:
                q = arm.q0.copy()
                q[k] = x
                P = arm.primitive_arrays(q)
                low = min(low, distance_pairs(P.take(ia), P.take(ib), tol=1e-12).dist.min())
            assert low >= D_SAFE + h / 2, (arm.name, low)
    assert n == 3


def test_constant_and_open_pairs(cart, proofs):
    """A "constant" pair (none in this model today) keeps every primitive pair's distance to
    1e-9 over 300 random whole-range configurations; every "open" pair does change its
    distance and comes below d_safe (so it is neither constant nor clear: no proof, only
    its named reason)."""
    rng = np.random.default_rng(193)
    for arm in cart.arms:
        for e in proofs[arm.name]:
            if e["kind"] not in ("constant", "open"):
                continue
            ia, ib = link_pairs(arm, *e["links"])
            D = np.array([distance_pairs(arm.primitive_arrays(q).take(ia),
                                         arm.primitive_arrays(q).take(ib), tol=1e-12).dist
                          for q in whole_range(arm, rng)])
            if e["kind"] == "constant":
                assert np.ptp(D, axis=0).max() < 1e-9
            else:
                assert D.min() < D_SAFE and np.ptp(D, axis=0).max() > 1e-3


def test_every_other_pair_has_rows_and_starts_clear(cart):
    """Self rows at q0 (no pruning): exactly the primitive pairs of links two or more apart
    that are not in an excluded link pair (counted here), each >= d_safe."""
    for arm in cart.arms:
        L = np.asarray(arm.primitive_link)
        excl = set(arm.self_excluded_pairs)
        want = {(a, b) for a in range(len(L)) for b in range(a + 1, len(L))
                if L[b] - L[a] >= 2 and (int(L[a]), int(L[b])) not in excl}
        rows = arm.compute_dist_auto(arm.q0)
        assert len(rows) == len(want), (arm.name, len(rows), len(want))
        assert float(np.min(rows.dist)) >= D_SAFE, (arm.name, float(np.min(rows.dist)))
