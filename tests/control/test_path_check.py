"""The whole step guarded (issue 19): the path check's bound and the tunnelling it prevents.

The controller integrates q <- q + dt qdot, so the arm moves along the straight joint path
between two configurations. ``DistanceEngine.sweep_margin`` bounds every pair's distance
along such a path from below (conservative advancement); ``control.guarantee.certify_path``
uses it to certify a step, or shortens it. References, independent of the bound: distances
measured at densely sampled points of the path (``ud.distance`` with a tight tolerance on
the primitives ``arm.primitives(q)`` gives, an upper bound of each pair's distance: a
lower bound that exceeded it would be wrong).
"""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.control.guarantee import PATH_SLACK, SLACK, certify_path
from uaibot_davinci.robots.distance_rows import DistanceEngine, SelfPairs, StaticObstacles

D_SAFE = 0.01


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


def _engine(arm, obstacles, mu=0.5, mu_self=0.25, self_pairs=True):
    fams = [StaticObstacles(obstacles, mu, name="external")]
    if self_pairs:
        fams.append(SelfPairs(mu_self))
    eng = DistanceEngine(arm, fams, tol=1e-9)
    for f in fams:
        eng.set_row_gains(f, 0.5, D_SAFE)
    return eng


def _true_min(arm, obstacles, Q, self_pairs=True):
    """Smallest distance of every controlled pair over configurations Q (B, n), measured pair
    by pair with ud.distance (tol 1e-10): arm against obstacles, and links i, j >= i + 2."""
    best = np.inf
    links = arm.primitive_link
    excl = {tuple(sorted(p)) for p in arm.self_excluded_pairs}
    for q in Q:
        prims = [p for link in arm.primitives(q) for p in link]
        for i, a in enumerate(prims):
            for o in obstacles:
                best = min(best, ud.distance(a, o, tol=1e-10).distance)
            if not self_pairs:
                continue
            for j in range(i + 1, len(prims)):
                li, lj = int(links[i]), int(links[j])
                if lj - li >= 2 and (li, lj) not in excl:
                    best = min(best, ud.distance(a, prims[j], tol=1e-10).distance)
    return best


def _obstacles(rng, centre):
    out = []
    for _ in range(3):
        H = ud.trn(centre + rng.uniform(-0.25, 0.25, 3)) @ ud.rotx(rng.uniform(-1, 1)) \
            @ ud.roty(rng.uniform(-1, 1))
        k = rng.integers(3)
        if k == 0:
            out.append(ud.Box(H, *rng.uniform(0.02, 0.2, 3)))
        elif k == 1:
            out.append(ud.Cylinder(H, rng.uniform(0.01, 0.08), rng.uniform(0.05, 0.3)))
        else:
            out.append(ud.Ball(H, rng.uniform(0.01, 0.08)))
    return out


def test_sweep_bound_is_below_the_distance_along_the_path(scene):
    """For random configurations, motions and obstacles, the certified bound (targets 0, so
    the margin is the bound itself) never exceeds the distance measured at any of 21 points
    of the path, and with no motion it is the distance at the start."""
    arm = scene.arm
    rng = np.random.default_rng(7)
    lo, hi = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    checked = 0
    for trial in range(24):
        q0 = np.clip(scene.q_start + rng.uniform(-0.4, 0.4, arm.n), lo, hi)
        tip = arm.fkm(q0)[:3, 3]
        obst = _obstacles(rng, tip)
        eng = DistanceEngine(arm, [StaticObstacles(obst, 0.3, name="external"),
                                   SelfPairs(0.25)], tol=1e-9)
        for f in eng.families:
            # a target of 1 m for every pair: no pair is certified early, and the margin is
            # the bound less 1 m
            eng.set_row_gains(f, 0.5, 1.0)
        dist0, F0 = eng.compute_q(q0)
        if any(d < 1e-3 for d in dist0.min_dist.values()):
            continue                                  # overlaps: depths are estimates
        d_ref = np.full(eng.n_candidates, np.inf)
        still, _ = eng.sweep_margin(q0, F0, dist0, np.zeros(arm.n), d_ref, 0.0, 0.0)
        measured = min(dist0.min_dist.values())
        assert still + 1.0 == pytest.approx(measured, abs=1e-6)
        dq = rng.normal(size=arm.n) * rng.uniform(0.02, 0.25)
        bound, _ = eng.sweep_margin(q0, F0, dist0, dq, d_ref, 0.0, 0.0)
        bound += 1.0
        Q = q0 + np.linspace(0.0, 1.0, 21)[:, None] * dq
        truth = _true_min(arm, obst, Q)
        assert bound <= truth + 1e-9, (trial, bound, truth)
        checked += 1
    assert checked >= 8


def _plate_across(arm, q0, dq, s=0.5, size=0.03):
    """A 2 mm plate across the path of the instrument's tip at fraction s of the motion
    q0 + t dq, facing the tip's velocity there."""
    p = arm.fkm(q0 + s * dq)[:3, 3]
    v = (arm.fkm(q0 + (s + 1e-4) * dq)[:3, 3] - arm.fkm(q0 + (s - 1e-4) * dq)[:3, 3])
    z = v / np.linalg.norm(v)
    x = np.cross(z, [0.3, 0.5, 0.8])
    x /= np.linalg.norm(x)
    H = np.eye(4)
    H[:3, 0], H[:3, 1], H[:3, 2], H[:3, 3] = x, np.cross(z, x), z, p
    return ud.Box(H, size, size, 0.002)


def test_a_step_through_a_thin_plate_is_cut_before_it(scene):
    """Both ends of a step are clear of a 2 mm plate that the straight path crosses: the
    path check certifies only the part before the plate, and that part keeps every pair at
    its target - PATH_SLACK at every point (41 samples)."""
    arm = scene.arm
    q0 = scene.q_start
    dq = np.zeros(arm.n)
    dq[arm.active_joints[0]] = 0.8                    # the instrument swings through it
    plate = _plate_across(arm, q0, dq)
    eng = _engine(arm, [plate], self_pairs=False)
    dist0, F0 = eng.compute_q(q0)
    check = (dist0.d_cand, SLACK)
    dist1, F1 = eng.compute_q(q0 + dq, None, check, (-dq, PATH_SLACK, -1.0))
    ends = _true_min(arm, [plate], np.array([q0, q0 + dq]), self_pairs=False)
    middle = _true_min(arm, [plate], (q0 + 0.5 * dq)[None], self_pairs=False)
    assert ends > 0.02 and middle < 0.0          # the set-up: clear ends, a crossing
    assert dist1.sweep_short > 0
    s, meas = certify_path(eng, q0, 1.0, dq, (dist0, F0), (dist1, F1), dist0.d_cand)
    assert 0.0 < s < 0.5
    assert meas is not None and np.array_equal(meas[0], q0 + (s * dq) * 1.0)
    Q = q0 + np.linspace(0.0, s, 41)[:, None] * dq
    assert _true_min(arm, [plate], Q, self_pairs=False) >= D_SAFE - SLACK - PATH_SLACK - 1e-7


def test_a_clear_step_is_certified_whole_without_measuring(scene):
    """The thesis's first step: far from everything, certified from its end alone."""
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest)
    res = ctrl.step(scene.q_start)
    assert res.guarantee.alpha == 1.0


@pytest.mark.parametrize("dt", [0.5, 1.0])
def test_runs_at_large_steps_never_cross_a_thin_plate(scene, dt):
    """A run whose arm would cross a 2 mm plate inside a step (the plate put across the
    tip's path of a step of the unguarded run): with the path check, every step's straight
    path keeps d_safe - 0.1 mm (11 samples per step)."""
    arm = scene.arm
    free = ud.QPController(arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest).run(scene.q_start, dt=dt, max_steps=6)
    k = int(np.argmax(np.linalg.norm(np.diff(free.q, axis=0), axis=1)))
    plate = _plate_across(arm, free.q[k], free.q[k + 1] - free.q[k], size=0.06)
    walls = list(scene.walls) + [plate]
    res = ud.QPController(arm, target=scene.target, obstacles=walls,
                          chest=scene.chest).run(scene.q_start, dt=dt, max_steps=40)
    Q = np.vstack([res.q, res.q_final[None]])
    s = np.linspace(0.0, 1.0, 11)[:, None]
    worst = min(_true_min(arm, [plate], Q[i] + s * (Q[i + 1] - Q[i]), self_pairs=False)
                for i in range(len(Q) - 1))
    assert worst >= D_SAFE - 1e-4


def test_the_check_compares_the_certified_lower_bound(scene):
    """A pair whose measured distance d meets its target while d - gap (its certified lower
    bound) does not counts as short: the true distance never ends a step below the floor,
    however loose the distances' tolerance (no creep step after step)."""
    arm, q = scene.arm, scene.q_start
    fam = StaticObstacles(scene.walls, 0.5, name="external")
    eng = DistanceEngine(arm, [fam], tol=1e-4, max_iter=3)
    eng.set_row_gains(fam, 0.5, D_SAFE)
    dist, _ = eng.compute_q(q)
    cand, d = dist.candidates()
    gap = dist.gaps()
    k = int(np.argmin(d))                          # the closest pair: no other is short
    assert 0.0 < gap[k] < np.inf and np.sort(d)[1] > d[k] + gap[k]
    # a d_safe whose floor lies between the pair's lower bound and its measured distance
    eng.set_row_gains(fam, 0.5, d[k] - 0.5 * gap[k] + SLACK)
    d_ref = np.full(eng.n_candidates, np.inf)
    check, _ = eng.compute_q(q, None, (d_ref, SLACK))
    assert check.short == 1
    assert check.worst == pytest.approx(-0.5 * gap[k], rel=1e-3)


def test_cart_sweep_bound_is_below_the_distance_along_both_paths():
    """Two arms moving together (a cart's step): the certified bound of every controlled
    pair, arm-to-arm pairs with both arms moving, never exceeds the distance measured at 11
    points of the paths (``compute_dist_arm`` at a tight tolerance: the pair's upper bound)."""
    from uaibot_davinci.robots.cart_rows import CartRows
    cart = ud.create_davinci()
    a1, a2 = cart.arms[1], cart.arms[3]
    fam = ud.OtherArm(a2, 0.3)
    e1 = DistanceEngine(a1, [fam], tol=1e-9)       # the pairs of arms only
    e2 = DistanceEngine(a2, [SelfPairs(0.25)], tol=1e-9)
    for e in (e1, e2):
        for f in e.families:
            e.set_row_gains(f, 0.5, 1.0)     # targets of 1 m: no pair certified early
    rows_cart = CartRows([e1, e2], [0, a1.n])
    M, n_max = rows_cart.n_candidates, rows_cart.max_joints
    rows = (np.zeros((M, n_max)), np.zeros((M, n_max)), np.zeros(M, dtype=np.int64),
            np.full(M, -1, dtype=np.int64), np.zeros(M, dtype=np.int64), np.zeros(M),
            np.zeros(M), np.zeros(M, dtype=np.int32))
    rng = np.random.default_rng(3)
    checked = 0
    for trial in range(20):
        q1 = a1.q0 + rng.uniform(-0.3, 0.3, a1.n) * (a1.joint_limits[:, 1] > a1.joint_limits[:, 0])
        q2 = a2.q0 + rng.uniform(-0.3, 0.3, a2.n)
        q1 = np.clip(q1, a1.joint_limits[:, 0], a1.joint_limits[:, 1])
        q2 = np.clip(q2, a2.joint_limits[:, 0], a2.joint_limits[:, 1])
        d_ref = np.full(rows_cart.n_candidates, np.inf)
        step = rows_cart.compute([q1, q2], rows, (d_ref, 0.0))
        ref = a1.compute_dist_arm(a2, q1, q2, tol=1e-10)
        if ref.dist.min() < 1e-3:
            continue                                  # overlaps: depths are estimates
        dq1 = rng.normal(size=a1.n) * 0.05
        dq2 = rng.normal(size=a2.n) * 0.05
        dqs = np.zeros((2, n_max))
        dqs[0, :a1.n], dqs[1, :a2.n] = dq1, dq2
        worst, _ = rows_cart.sweep(step, dqs, d_ref, 0.0, 0.0, 1.0)
        truth, own = np.inf, np.inf
        for s in np.linspace(0.0, 1.0, 11):
            p1, p2 = q1 + s * dq1, q2 + s * dq2
            truth = min(truth, a1.compute_dist_arm(a2, p1, p2, tol=1e-10).dist.min())
            own = min(own, a2.compute_dist_auto(p2, tol=1e-10).dist.min())
        assert worst[0] + 1.0 <= truth + 1e-9, (trial, worst, truth)
        assert worst[1] + 1.0 <= own + 1e-9, (trial, worst, own)      # arm 2's self pairs
        checked += 1
    assert checked >= 5
