"""The dVRK model's self-collision exclusions (issue 19, item 3): each one has a reason.

A self pair of ``create_davinci(model="dvrk")`` (links i, j >= i + 2) is left without rows
only with a reason the data state (``load_dvrk_data()["arms"][k]["self_exclusions"]``),
proved here against the kinematics and exact distances, over random configurations of
EVERY joint over its whole range (followers from their leaders). Whole link pairs
(``Manipulator.self_excluded_pairs``):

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
- "open": NOT by construction, each named with its reason: the Classic meshes the boxes
  are fitted to intersect or come closer than d_safe over the Si's pitch range, at the
  steep pitches a port placement uses (a row would forbid the placement; for the ECM's yaw
  link and bar only the coarse boxes do); the set is pinned down here so that it cannot
  grow unseen, and each is shown to be neither constant nor clear.

Single primitive pairs (``Manipulator.self_excluded_primitives``, the entry's "primitives";
the link pair's other primitive pairs keep their rows):

- "constant": the ECM's rod and endoscope (cylinders on the roll axis) in the front link's
  guide: the joints between slide along and turn about that axis, so the distance is the
  box's distance to the infinite cylinder (a lower bound, the same at every slide), met at
  every point of a grid of the slide, and within step / 2 of it in between.

Every other primitive pair of links two or more apart gets rows and starts clear of d_safe
at q0.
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
        "ECM": {("yaw", "pitch_bar"), ("pitch_bar", "insertion")}}


def test_every_exclusion_has_a_reason(cart, proofs):
    """The data's reasons are exactly the arm's exclusions (whole link pairs and single
    primitive pairs), every pair in the arm's own mechanism (last setup link on); per PSM
    two pinned pivots, the bars in contact, the shaft clear (whole pairs) and the named
    open pairs; the ECM three constant primitive pairs of its rod and endoscope in the
    front link and its two named open pairs; the arm-to-arm rules unchanged."""
    names = {a["name"]: a["joint_names"] for a in load_dvrk_data()["arms"]}
    for arm in cart.arms:
        got = proofs[arm.name]
        whole = [tuple(e["links"]) for e in got if "primitives" not in e]
        single = [(e["links"][0], e["primitives"][0], e["links"][1], e["primitives"][1])
                  for e in got if "primitives" in e]
        assert whole == list(arm.self_excluded_pairs)
        assert single == list(arm.self_excluded_primitives)
        s = int(arm.setup_joints.max())
        jn = ["setup" if k == s else n for k, n in enumerate(names[arm.name])]
        for e in got:
            i, j = e["links"]
            assert s <= i and j >= i + 2 and j < arm.n
            assert e["kind"] in ("pinned", "contact", "clear", "constant", "open")
        is_psm = arm.name != "ECM"
        opened = {(jn[e["links"][0]], jn[e["links"][1]]) for e in got if e["kind"] == "open"}
        assert opened == OPEN["PSM" if is_psm else "ECM"], (arm.name, opened)
        assert all(isinstance(e.get("reason"), str) and e["reason"] and "primitives" not in e
                   for e in got if e["kind"] == "open")
        kinds = sorted((e["kind"], "primitives" in e) for e in got if e["kind"] != "open")
        by_name = {(jn[e["links"][0]], jn[e["links"][1]], e["kind"]) for e in got
                   if e["kind"] != "open"}
        if is_psm:
            assert kinds == [("clear", False), ("contact", False), ("pinned", False),
                             ("pinned", False)], kinds
            assert by_name == {("yaw", "pitch_back", "pinned"),
                               ("pitch_bottom", "pitch_insertion_link", "pinned"),
                               ("pitch_bottom", "pitch_top", "contact"),
                               ("pitch_insertion_link", "roll", "clear")}, by_name
        else:
            assert kinds == [("constant", True)] * 3, kinds
            assert by_name == {("pitch_front", "roll", "constant")}, by_name
    assert cart.arm_pairs_excluded == ()


def test_single_primitive_exclusions_leave_the_other_pairs_their_rows(cart):
    """SelfPairs leaves out exactly the excluded primitive pairs (the arm's and given ones,
    either way round) and keeps the rest of their links' pairs; the (link, link) form still
    removes a whole pair; bad entries are refused naming the argument."""
    from uaibot_davinci.robots.families import SelfPairs
    arm = cart.arms[3]                                  # the ECM: single pairs in its data
    L, K = np.asarray(arm.primitive_link), np.asarray(arm.primitive_index_in_link)
    ia, ib = SelfPairs().candidates(arm)
    got = {(int(L[a]), int(K[a]), int(L[b]), int(K[b])) for a, b in zip(ia, ib)}
    want = {(int(L[a]), int(K[a]), int(L[b]), int(K[b])) for a in range(len(L))
            for b in range(a + 1, len(L)) if L[b] - L[a] >= 2
            and (int(L[a]), int(L[b])) not in set(arm.self_excluded_pairs)
            and (int(L[a]), int(K[a]), int(L[b]), int(K[b])) not in set(arm.self_excluded_primitives)}
    assert got == want
    i, pi, j, pj = arm.self_excluded_primitives[0]
    assert any((x[0], x[2]) == (i, j) for x in got)            # the pair's others: rows
    extra = next(x for x in sorted(got) if (x[0], x[2]) == (i, j))
    ia, ib = SelfPairs(excluded=[(extra[2], extra[3], extra[0], extra[1])]).candidates(arm)
    assert {(int(L[a]), int(K[a]), int(L[b]), int(K[b])) for a, b in zip(ia, ib)} \
        == got - {extra}
    ia, ib = SelfPairs(excluded=[(i, j)]).candidates(arm)
    assert {(int(L[a]), int(K[a]), int(L[b]), int(K[b])) for a, b in zip(ia, ib)} \
        == {x for x in got if (x[0], x[2]) != (i, j)}
    for bad in ([(1, 2, 3)], [(1, -1, 3, 0)], [(1, 0.5, 3, 0)], [(1, None, 3, True)]):
        with pytest.raises(ValueError, match=r"^excluded .* excluded\[0\]"):
            SelfPairs(excluded=bad)
    with pytest.raises(ValueError, match="^excluded"):
        SelfPairs(excluded=[(i, 99, j, 0)]).candidates(arm)


def _pair_index(arm, i, ki, j, kj):
    L = np.asarray(arm.primitive_link)
    K = np.asarray(arm.primitive_index_in_link)
    return (int(np.flatnonzero((L == i) & (K == ki))[0]),
            int(np.flatnonzero((L == j) & (K == kj))[0]))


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
            gi, gj = _pair_index(arm, i, e["pinned"][0], j, e["pinned"][1])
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


def box_to_line(arrays, k, p, u):
    """Distance (m) of box k of ``arrays`` to the line p + t u (u a unit vector): the
    distance of a point to the box (closed form) is convex along the line, minimised by
    golden-section search over |t| <= 2 m (independent of the library's distances)."""
    def f(t):
        loc = arrays.rot[k].T @ (p + t * u - arrays.pos[k])
        return np.linalg.norm(np.maximum(np.abs(loc) - arrays.half[k], 0.0))
    lo, hi, g = -2.0, 2.0, (np.sqrt(5) - 1) / 2
    for _ in range(200):
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        lo, hi = (lo, b) if f(a) < f(b) else (a, hi)
    return f((lo + hi) / 2)


def test_constant_primitive_pairs(cart, proofs):
    """The rod and the endoscope in the ECM's front link: the link-j primitive is a
    cylinder on the roll axis and every joint between slides along or turns about that
    axis, so the turn changes nothing (random whole-range configurations give the distance
    of their slide alone, 1e-9) and the axis moves along itself: the box's distance c to
    the infinite cylinder (box-to-axis distance, independent, minus the radius) is the same
    at every slide and a lower bound (the cylinder lies inside the infinite one). On a grid
    of the slide's whole range the library's distance equals c (1e-6), and a slide by s
    moves every point by s, so in between it is within [c, c + step / 2]: constant to
    0.125 mm, and below d_safe (a row could never be met) or beyond it (never acts) with
    that margin. The data's distance is c."""
    rng = np.random.default_rng(193)
    n = 0
    for arm in cart.arms:
        for e in proofs[arm.name]:
            if e["kind"] != "constant":
                continue
            assert "primitives" in e
            n += 1
            i, j = e["links"]
            ga, gb = _pair_index(arm, i, e["primitives"][0], j, e["primitives"][1])
            F, P0 = arm.frames(arm.q0), arm.primitive_arrays(arm.q0)
            p, u = F[j + 1][:3, 3], F[j + 1][:3, 2]                  # the roll axis
            for r in range(i + 1, j + 1):                            # joints on the axis
                w = F[r][:3, 3] - p
                assert abs(abs(F[r][:3, 2] @ u) - 1) < 1e-12
                assert np.linalg.norm(w - (w @ u) * u) < 1e-9
            assert P0.kind[ga] == BOX and P0.kind[gb] == CYLINDER
            w = P0.pos[gb] - p
            assert abs(abs(P0.rot[gb][:, 2] @ u) - 1) < 1e-12
            assert np.linalg.norm(w - (w @ u) * u) < 1e-9
            k = [m for m in range(i + 1, j + 1) if arm.joint_types[m] == PRISMATIC]
            assert len(k) == 1
            k = k[0]
            c = box_to_line(P0, ga, p, u) - P0.half[gb][0]
            for q in whole_range(arm, rng, 100):                     # the turn is invisible
                q1 = arm.q0.copy()
                q1[k] = q[k]
                d, d1 = (distance_pairs(arm.primitive_arrays(x).take([ga]),
                                        arm.primitive_arrays(x).take([gb]), tol=1e-12).dist[0]
                         for x in (q, q1))
                assert abs(d - d1) < 1e-9
            lo, hi = arm.joint_limits[k]
            grid = np.linspace(lo, hi, int(np.ceil((hi - lo) / 2.5e-4)) + 1)
            h = grid[1] - grid[0]
            for x in grid:
                q = arm.q0.copy()
                q[k] = x
                P = arm.primitive_arrays(q)
                d = distance_pairs(P.take([ga]), P.take([gb]), tol=1e-12).dist[0]
                assert abs(d - c) < 1e-6, (arm.name, e["primitives"], x, d, c)
            assert c > 0 and (c + h / 2 < D_SAFE or c >= D_SAFE)
            assert abs(c - e["distance_m"]) < 1e-6
    assert n == 3


def test_open_pairs_are_neither_constant_nor_clear(cart, proofs):
    """Every "open" pair (whole link pairs, named with their reason) does change its
    distance and comes below d_safe over 300 random whole-range configurations: no proof,
    pinned down by name in test_every_exclusion_has_a_reason so the set cannot grow."""
    rng = np.random.default_rng(193)
    for arm in cart.arms:
        for e in proofs[arm.name]:
            if e["kind"] != "open":
                continue
            ia, ib = link_pairs(arm, *e["links"])
            D = np.array([distance_pairs(arm.primitive_arrays(q).take(ia),
                                         arm.primitive_arrays(q).take(ib), tol=1e-12).dist
                          for q in whole_range(arm, rng)])
            assert D.min() < D_SAFE and np.ptp(D, axis=0).max() > 1e-3


def test_every_other_pair_has_rows_and_starts_clear(cart):
    """Self rows at q0 (no pruning): exactly the primitive pairs of links two or more apart
    that are neither in an excluded link pair nor an excluded primitive pair (counted
    here), each >= d_safe."""
    for arm in cart.arms:
        L = np.asarray(arm.primitive_link)
        K = np.asarray(arm.primitive_index_in_link)
        excl = set(arm.self_excluded_pairs)
        single = set(arm.self_excluded_primitives)
        want = {(a, b) for a in range(len(L)) for b in range(a + 1, len(L))
                if L[b] - L[a] >= 2 and (int(L[a]), int(L[b])) not in excl
                and (int(L[a]), int(K[a]), int(L[b]), int(K[b])) not in single}
        rows = arm.compute_dist_auto(arm.q0)
        assert len(rows) == len(want), (arm.name, len(rows), len(want))
        assert float(np.min(rows.dist)) >= D_SAFE, (arm.name, float(np.min(rows.dist)))
