"""The planner core (issue 21): certified edges, goal configurations, RRT-Connect.

References independent of what they test: the distances of every controlled pair measured
at densely sampled points of a path with the library's narrow phase on primitives placed at
the arm's frames (``ud.distance_pairs`` on ``arm.primitive_arrays(q)``: no distance engine,
no broad phase, no path bound), at a spacing where no point of the arm moves more than
a quarter of the thinnest plate's thickness between samples; forward kinematics
(``arm.fkm``) for the goal configurations.
"""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.planning import PathChecker, goal_configurations, plan
from uaibot_davinci.planning.checker import PATH_SLACK, SLACK
from uaibot_davinci.planning.goals import pose_error

D_SAFE = 0.01
#: a bound on how far any point of the arm is from any joint's axis, m (the arm is about
#: 1.3 m long from its column to the tool tip)
REACH = 2.5


@pytest.fixture(scope="module")
def thesis():
    return ud.scenes.thesis()


def _plate_scene(thesis, at=0.5):
    """A 2 mm plate across the tool's path when joint 4 turns by 0.6 rad from the thesis
    start: (arm, plate, q_a, q_b), the plate where the tip is at the fraction ``at``."""
    arm = thesis.arm
    qa = thesis.q_start.copy()
    qb = qa.copy()
    qb[4] += 0.6
    qm = qa + at * (qb - qa)
    pa, pb = arm.fkm(qa)[:3, 3], arm.fkm(qb)[:3, 3]
    Tm = arm.fkm(qm)
    z = (pb - pa) / np.linalg.norm(pb - pa)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    H = np.eye(4)
    H[:3, 0], H[:3, 1], H[:3, 2] = x, np.cross(z, x), z
    H[:3, 3] = Tm[:3, 3] - 0.03 * Tm[:3, 2]
    return arm, ud.Box(H, 0.08, 0.08, 0.002), qa, qb


class TruePairs:
    """Every pair the controller keeps apart (obstacles, chest without ``chest_excluded``,
    links j >= i + 2), measured with ``ud.distance_pairs`` (tol 1e-9)."""

    def __init__(self, arm, obstacles, chest):
        self.arm = arm
        obst = list(obstacles) + (list(chest.primitives) if chest is not None else [])
        self.others = ud.pack(obst)
        n_wall = len(obstacles)
        link, idx = arm.primitive_link, arm.primitive_index_in_link
        excl = set()
        for e in (arm.chest_excluded if chest is not None else ()):
            excl.add((int(e[0]), e[1], e[2] if len(e) > 2 else None))
        ia, ib = [], []
        for p in range(arm.n_primitives):
            for o in range(len(obst)):
                if o >= n_wall and any(l == link[p] and (pr is None or pr == idx[p])
                                       and (ob is None or ob == o - n_wall)
                                       for l, pr, ob in excl):
                    continue
                ia.append(p)
                ib.append(o)
        self.ia, self.ib = np.array(ia), np.array(ib)
        sa, sb = np.triu_indices(arm.n_primitives, 1)
        keep = link[sb] - link[sa] >= 2
        self.sa, self.sb = sa[keep], sb[keep]

    def minimum_static(self, q):
        """Smallest distance of the arm to the obstacles and the chest alone."""
        P = self.arm.primitive_arrays(q)
        return float(ud.distance_pairs(P.take(self.ia), self.others.take(self.ib),
                                       tol=1e-9).dist.min())

    def minimum(self, q):
        P = self.arm.primitive_arrays(q)
        d1 = ud.distance_pairs(P.take(self.ia), self.others.take(self.ib), tol=1e-9).dist
        d2 = ud.distance_pairs(P.take(self.sa), P.take(self.sb), tol=1e-9).dist
        return float(min(d1.min(), d2.min()))

    def along(self, qa, qb, spacing):
        """Smallest distance at points of the straight path qa -> qb spaced so that no
        point of the arm moves more than ``spacing`` m between two of them."""
        dq = np.abs(np.asarray(qb) - np.asarray(qa))
        rev = np.asarray(self.arm.kernel_arrays.revolute, dtype=bool)
        speed = float(np.sum(np.where(rev, REACH * dq, dq)))
        m = max(2, int(np.ceil(speed / spacing)) + 1)
        return min(self.minimum(qa + t * (qb - qa)) for t in np.linspace(0.0, 1.0, m))


@pytest.mark.parametrize("at", [0.5, 0.3])
def test_edge_through_a_thin_plate_is_refused(thesis, at):
    """Both ends clear, the straight path through a 2 mm plate (the dense reference finds a
    point inside it): the certified edge check refuses it, wherever the plate is."""
    arm, plate, qa, qb = _plate_scene(thesis, at)
    truth = TruePairs(arm, [plate], thesis.chest)
    assert truth.minimum(qa) >= D_SAFE and truth.minimum(qb) >= D_SAFE
    assert truth.along(qa, qb, 5e-4) < 0.0                  # the path goes through it
    ch = PathChecker(arm, [plate], chest=thesis.chest, d_safe=D_SAFE)
    sp = ch.reset(qa)
    xa, xb = sp.reduce(qa), sp.reduce(qb)
    assert ch.state_valid(xa) and ch.state_valid(xb)
    assert not ch.edge_valid(xa, xb)
    assert not ch.edge_valid(xb, xa)


def test_short_clear_edges_are_certified_and_truly_clear(thesis):
    """Edges the checker certifies keep every pair at >= d_safe - SLACK - PATH_SLACK at
    every densely sampled point; and a short edge well clear of everything is certified."""
    arm, plate, qa, _ = _plate_scene(thesis)
    truth = TruePairs(arm, [plate], thesis.chest)
    ch = PathChecker(arm, [plate], chest=thesis.chest, d_safe=D_SAFE)
    sp = ch.reset(qa)
    x0 = sp.reduce(qa)
    rng = np.random.default_rng(3)
    certified = 0
    for _ in range(12):
        x1 = np.clip(x0 + rng.normal(0.0, 0.08, sp.k) / sp.weights, sp.lo, sp.hi)
        if ch.edge_valid(x0, x1):
            certified += 1
            assert truth.along(sp.full(x0), sp.full(x1), 1e-3) >= D_SAFE - SLACK - PATH_SLACK
    assert certified >= 6
    tiny = x0.copy()
    tiny[0] += 1e-3                                          # the column up by 1 mm
    assert ch.edge_valid(x0, tiny)


@pytest.mark.parametrize("lazy", [False, True])
def test_planned_path_goes_around_the_plate_and_every_edge_is_clear(thesis, lazy):
    """The planner finds a way around the plate (eager, and lazy: edges certified once the
    trees meet); every edge of its path, sampled so that no point moves more than 0.5 mm (a
    quarter of the plate) between samples, keeps every pair at >= d_safe - 0.1 mm; the path
    honours the coupling and starts and ends where asked."""
    arm, plate, qa, qb = _plate_scene(thesis)
    ch = PathChecker(arm, [plate], chest=thesis.chest, d_safe=D_SAFE)
    res = plan(ch, qa, goals=[qb], seed=1, time_budget=10.0, lazy=lazy)
    assert res.success, res.reason
    assert np.allclose(res.path[0], qa) and np.allclose(res.path[-1], qb)
    assert len(res.path) >= 3                         # not the straight edge
    truth = TruePairs(arm, [plate], thesis.chest)
    for q0, q1 in zip(res.path[:-1], res.path[1:]):
        assert truth.along(q0, q1, 5e-4) >= D_SAFE - 1e-4
    for q in res.path:                                # joints 6 and 7 follow joint 5
        assert q[6] - q[5] == pytest.approx(qa[6] - qa[5], abs=1e-12)
        assert q[7] - q[5] == pytest.approx(qa[7] - qa[5], abs=1e-12)
        assert arm.within_limits(q)
    assert res.length <= res.length_raw + 1e-12
    assert ch.path_valid(res.x)


def test_plan_is_deterministic_for_a_seed(thesis):
    arm, plate, qa, qb = _plate_scene(thesis)
    out = []
    for _ in range(2):
        ch = PathChecker(arm, [plate], chest=thesis.chest, d_safe=D_SAFE)
        out.append(plan(ch, qa, goals=[qb], seed=5, time_budget=30.0))
    assert out[0].success and out[1].success
    assert out[0].nodes == out[1].nodes
    assert np.array_equal(out[0].path, out[1].path)


def test_goal_configurations_reach_the_pose_and_are_valid(thesis):
    """The thesis target: every goal configuration puts the tool on the pose (forward
    kinematics) and keeps every pair clear (the dense reference at the configuration)."""
    arm = thesis.arm
    ch = PathChecker(arm, thesis.walls, chest=thesis.chest, d_safe=D_SAFE)
    ch.reset(thesis.q_start)
    gs = goal_configurations(ch, thesis.target, seeds=32, n_goals=3, rng=0)
    assert gs.found and gs.reason == ""
    truth = TruePairs(arm, thesis.walls, thesis.chest)
    for q in gs.configs:
        e = pose_error(arm.fkm(q), thesis.target)
        assert np.linalg.norm(e[:3]) < 1e-4 and np.linalg.norm(e[3:]) < 1e-3
        assert truth.minimum(q) >= D_SAFE - SLACK
        assert arm.within_limits(q)
        assert q[6] - q[5] == pytest.approx(thesis.q_start[6] - thesis.q_start[5], abs=1e-12)


def test_blocked_target_is_reported(thesis):
    """A box around the target's tool tip: the pose is reachable but blocked; the plan
    fails with that reason and says how close the best attempt came (inside: < 0)."""
    arm = thesis.arm
    block = ud.Box(ud.trn(thesis.target[:3, 3]), 0.1, 0.1, 0.1)
    ch = PathChecker(arm, [block], chest=thesis.chest, d_safe=D_SAFE)
    res = plan(ch, thesis.q_start, thesis.target, seed=0, time_budget=5.0)
    assert not res.success
    assert res.reason == "target pose is blocked"
    assert res.goals.converged > 0
    assert res.goals.best_clearance is not None and res.goals.best_clearance < 0.0
    assert "blocked" in repr(res)


def test_lock_setup_plans_only_the_active_joints(thesis):
    arm = thesis.arm
    ch = PathChecker(arm, thesis.walls, chest=thesis.chest)
    sp = ch.reset(thesis.q_start, lock_setup=True)
    assert list(sp.joints) == [4, 5, 8]
    q = sp.full(sp.reduce(thesis.q_start) + 0.1)
    assert np.array_equal(q[arm.setup_joints], thesis.q_start[arm.setup_joints])
    qb = thesis.q_start.copy()
    qb[4] += 0.2
    res = plan(ch, thesis.q_start, goals=[qb], lock_setup=True, seed=0)
    assert res.success
    assert np.all(res.path[:, arm.setup_joints] == thesis.q_start[arm.setup_joints])


def test_arguments_are_checked(thesis):
    arm = thesis.arm
    with pytest.raises(ValueError, match="mu"):
        PathChecker(arm, thesis.walls, mu=0.005)
    with pytest.raises(ValueError, match="margin"):
        PathChecker(arm, thesis.walls, margin=-1.0)
    ch = PathChecker(arm, thesis.walls)
    with pytest.raises(RuntimeError, match="reset"):
        ch.state_valid(np.zeros(7))
    with pytest.raises(TypeError, match="target"):
        plan(ch, thesis.q_start)
    with pytest.raises(ValueError, match="max_nodes"):
        plan(ch, thesis.q_start, thesis.target, max_nodes=0)
    with pytest.raises(ValueError, match="time_budget"):
        plan(ch, thesis.q_start, thesis.target, time_budget=-1.0)


def test_start_stalled_against_a_wall(thesis):
    """A start 5 um inside d_safe (where a stalled run stands: the controller's floor is
    d_safe - 1e-5 m): the start is valid, the plan leaves it, and every edge keeps every
    pair at >= d_safe - 0.1 mm (dense reference)."""
    arm, plate, qa, qb = _plate_scene(thesis)
    prims = [p for link in arm.primitives(qa) for p in link]
    for _ in range(4):           # move the plate along the closest pair's normal
        res = min((ud.distance(p, plate, tol=1e-10) for p in prims), key=lambda r: r.distance)
        u = (res.point_a - res.point_b) / res.distance
        H = plate.htm.copy()
        H[:3, 3] += (res.distance - (D_SAFE - 5e-6)) * u
        plate = ud.Box(H, 0.08, 0.08, 0.002)
    d = min(ud.distance(p, plate, tol=1e-10).distance for p in prims)
    assert d == pytest.approx(D_SAFE - 5e-6, abs=2e-7)
    ch = PathChecker(arm, [plate], chest=thesis.chest, d_safe=D_SAFE)
    sp = ch.reset(qa)
    assert ch.state_valid(sp.reduce(qa))
    res = plan(ch, qa, goals=[qb], seed=2, time_budget=10.0)
    assert res.success, res.reason
    truth = TruePairs(arm, [plate], thesis.chest)
    for q0, q1 in zip(res.path[:-1], res.path[1:]):
        assert truth.along(q0, q1, 5e-4) >= D_SAFE - 1e-4


def test_overlap_precheck_only_refuses_overlaps(thesis):
    """The compiled pre-check refuses a state only when some controlled pair truly overlaps
    (the dense reference's signed distance < 0), and it does refuse some random states."""
    from uaibot_davinci.planning import kernels
    from uaibot_davinci.planning.checker import _overlap_tables

    arm = thesis.arm
    ch = PathChecker(arm, thesis.walls, chest=thesis.chest)
    sp = ch.reset(thesis.q_start)
    kind, rot, pos, half, allowed = _overlap_tables(arm, ch.engine.families)
    truth = TruePairs(arm, thesis.walls, thesis.chest)
    ka = arm.kernel_arrays
    rng = np.random.default_rng(11)
    lo, hi = sp.sampling_box(sp.reduce(thesis.q_start)[None])
    refused = 0
    for _ in range(150):
        q = sp.full(rng.uniform(lo, hi))
        if kernels.overlap_pairs(arm.frames(q), ka.link, ka.local, ka.kind, ka.half, kind, rot,
                                 pos, half, allowed, allowed, False):
            refused += 1
            assert truth.minimum_static(q) < 0.0
    assert refused >= 10


def test_other_arm_held_still_is_an_obstacle():
    """Four arms at the cart's start: arm 1's checker sees arm 0 where it is placed (clear);
    with arm 0 back at its q0 (its link 7 then 6 mm from arm 1's link 8) arm 1's clearance
    over d_safe becomes negative."""
    sc = ud.scenes.four_arms()
    arms = sc.davinci.arms
    ch = PathChecker(arms[1], other_arms=[arms[0]], q_others=[sc.q_start[0]],
                     self_collision=False)
    sp = ch.reset(sc.q_start[1])
    assert ch.state_valid(sp.reduce(sc.q_start[1]))
    far = ch.clearance(sp.reduce(sc.q_start[1]))
    assert far > 0.0
    q0 = sc.q_start[0].copy()
    q0[1] -= 0.05                                   # arm 0 back to its q0: 6 mm from arm 1
    ch.place_others([q0])
    sp = ch.reset(sc.q_start[1])
    assert ch.clearance(sp.reduce(sc.q_start[1])) < 0.0


def test_invalid_goal_configurations_are_refused(thesis):
    """A goal that breaks the start's coupling offsets is dropped; with none left the plan
    says so."""
    arm = thesis.arm
    ch = PathChecker(arm, thesis.walls, chest=thesis.chest)
    bad = thesis.q_start.copy()
    bad[6] += 0.3                                  # joint 6 no longer follows joint 5
    res = plan(ch, thesis.q_start, goals=[bad], seed=0)
    assert not res.success and res.reason == "no goal configuration is valid"


def test_path_reference_moves_along_the_path_within_the_speed_limits(thesis):
    from uaibot_davinci.planning import PathReference

    arm = thesis.arm
    rng = np.random.default_rng(4)
    P = thesis.q_start + np.cumsum(rng.normal(0.0, 0.2, (5, arm.n)), axis=0)
    v = arm.velocity_limits
    ref = PathReference(P, v, speed=0.5, t0=2.0)
    assert ref.times[0] == 2.0 and np.all(np.diff(ref.times) > 0)
    for i, t in enumerate(ref.times):                      # at the waypoints
        assert np.allclose(ref.at(t)[0], P[i], atol=1e-12)
    h = 1e-6
    for t in np.linspace(1.0, ref.times[-1] + 1.0, 97):
        q, qd = ref.at(t)
        assert np.all(np.abs(qd) <= 0.5 * v + 1e-12)       # within half the limits
        k = int(np.clip(np.searchsorted(ref.times, t) - 1, 0, len(P) - 2))
        a, b = P[k], P[k + 1]                              # on the segment it is in
        s = np.dot(q - a, b - a) / np.dot(b - a, b - a)
        assert np.allclose(q, a + np.clip(s, 0, 1) * (b - a), atol=1e-9)
        if ref.times[0] < t - h and t + h < ref.times[-1] and \
                not np.any(np.abs(ref.times - t) < 2 * h):
            fd = (ref.at(t + h)[0] - ref.at(t - h)[0]) / (2 * h)
            assert np.allclose(fd, qd, atol=1e-6)           # qdot_ref is dq_ref/dt
    assert np.array_equal(ref.at(0.0)[1], np.zeros(arm.n))
    assert np.allclose(ref.at(1e9)[0], P[-1])
    with pytest.raises(ValueError, match="speed"):
        PathReference(P, v, speed=1.5)
    with pytest.raises(ValueError, match="velocity_limits"):
        PathReference(P, v[:3])


def test_closer_than_precheck_refuses_only_states_truly_below_their_requirement(thesis):
    """The pre-check with the states' requirement (d_safe + margin, or less for a pair
    that starts closer) refuses a random state only when the dense reference finds a static
    pair closer than that (and the engine's own clearance agrees that the state lacks the
    margin); with the pairs' targets only when one is closer than d_safe - SLACK; it
    refuses more states than the overlap test alone, and some of them at all."""
    from uaibot_davinci.planning import kernels
    from uaibot_davinci.planning.checker import PRECHECK_TOL, _overlap_tables

    arm = thesis.arm
    margin = 0.002
    ch = PathChecker(arm, thesis.walls, chest=thesis.chest, d_safe=D_SAFE, margin=margin)
    sp = ch.reset(thesis.q_start)
    kind, rot, pos, half, allowed = _overlap_tables(arm, ch.engine.families)
    truth = TruePairs(arm, thesis.walls, thesis.chest)
    ka = arm.kernel_arrays
    rng = np.random.default_rng(5)
    lo, hi = sp.sampling_box(sp.reduce(thesis.q_start)[None])
    near = below_target = overlaps = 0
    for _ in range(120):
        x = rng.uniform(lo, hi)
        q = sp.full(x)
        F = arm.frames(q)
        args = (F, ka.link, ka.local, ka.kind, ka.half, kind, rot, pos, half)
        if kernels.overlap_pairs(*args, allowed, allowed, False):
            overlaps += 1
        if kernels.closer_than(*args, ch._below_req):
            near += 1
            assert truth.minimum_static(q) < D_SAFE + margin - PRECHECK_TOL
            assert ch.clearance(x) < margin
        if kernels.closer_than(*args, ch._below_target):
            below_target += 1
            assert truth.minimum_static(q) < D_SAFE - SLACK - PRECHECK_TOL
    assert near > overlaps >= 10 and near >= below_target >= overlaps


def test_budgeted_edge_check_honours_its_budget_and_stays_certified(thesis):
    """A clear edge that needs some middles measured: with no budget it is certified (and
    the dense reference keeps d_safe - 0.1 mm along it); a budget smaller than what it
    needs refuses it after at most that many middles (plus its far end); no budget ever
    certifies the edge through the 2 mm plate, whose states at 0, 0.6 and 1 of the way are
    valid: a check sampled at that resolution would pass it."""
    arm, plate, qa, qb = _plate_scene(thesis, 0.4)
    truth = TruePairs(arm, [plate], thesis.chest)
    assert truth.along(qa, qb, 5e-4) < 0.0
    ch = PathChecker(arm, [plate], chest=thesis.chest, d_safe=D_SAFE)
    sp = ch.reset(qa)
    xa, xb = sp.reduce(qa), sp.reduce(qb)
    assert all(ch.state_valid(xa + s * (xb - xa)) for s in (0.0, 0.6, 1.0))
    for budget in (0, 1, 3, 100, None):
        assert not ch.edge_valid(xa, xb, budget)
    # a clear edge: planned joint 1 turns by 0.5 rad (some middles needed)
    xc = xa.copy()
    xc[1] += 0.5
    m0 = ch.n_measured
    assert ch.edge_valid(xa, xc)
    needed = ch.n_measured - m0 - 1              # less its far end
    assert needed >= 2
    assert truth.along(qa, sp.full(xc), 1e-3) >= D_SAFE - 1e-4
    for budget in range(needed):
        ch.reset(qa)
        assert ch.state_valid(xa)
        m0 = ch.n_measured
        assert not ch.edge_valid(xa, xc, budget)
        assert ch.n_measured - m0 <= budget + 1
    ch.reset(qa)
    assert ch.edge_valid(xa, xc, needed)
    with pytest.raises(ValueError, match="budget"):
        ch.edge_valid(xa, xc, -1)
    with pytest.raises(ValueError, match="budget"):
        ch.edge_valid(xa, xc, 1.5)


def test_plan_counts_its_own_measurements_and_repeats_them(thesis):
    """Two plans of one problem and seed on the same checker: the same path, and the same
    counts of measurements (each plan's own, not the checker's since it was built)."""
    arm, plate, qa, qb = _plate_scene(thesis)
    ch = PathChecker(arm, [plate], chest=thesis.chest, d_safe=D_SAFE)
    a = plan(ch, qa, goals=[qb], seed=3, time_budget=30.0)
    b = plan(ch, qa, goals=[qb], seed=3, time_budget=30.0)
    assert a.success and b.success
    assert np.array_equal(a.path, b.path)
    assert a.checks == b.checks and a.checks["measured"] > 0
    assert ch.stats()["measured"] == 2 * a.checks["measured"]
