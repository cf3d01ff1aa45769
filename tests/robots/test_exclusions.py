"""Exclusions by construction only (issue 19, item 3): every pair the model data leave without
a row keeps its distance whatever the configuration (or, for the columns of neighbouring
arms, is a shared part that touches by design and only slides away from it), over random
configurations across every joint's whole range; every other pair has a row, the pair that
moved (arm 0's link 1 box against the tower) among them; and the four arms take the cart's
own exclusions by default.

Distances here are fresh ``collision.distance_pairs`` calls on each pair's two primitives,
placed from the arms' forward kinematics: not the controllers' engines."""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci import (CollisionRows, CouplingRows, JointLimitRows, SelfPairs,
                            StaticObstacles, VelocityLimits)
from uaibot_davinci.collision import distance_pairs

D_SAFE = 0.01
N_SAMPLES = 400
#: what the model data excluded before (issue 19): (link, primitive or None) against the
#: whole chest; arm 0 had link 1's primitive 1 too; and links 0 of any two arms
OLD_CHEST = {0: [(0, None), (1, 1), (1, 2)], 1: [(0, None), (1, 2)], 2: [(0, None), (1, 2)],
             3: [(0, None), (1, 2)]}


@pytest.fixture(scope="module")
def cart():
    return ud.create_davinci()


def samples(arm, rng, n=N_SAMPLES):
    """Configurations (n, arm.n) uniform over every joint's range (setup joints included), and
    the corners of the first two joints' ranges (the joints the excluded parts ride)."""
    lim = arm.joint_limits
    Q = rng.uniform(lim[:, 0], lim[:, 1], (n, arm.n))
    Q[0] = arm.q0
    for k, (i, j) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        Q[1 + k, 0], Q[1 + k, 1] = lim[0, i], lim[1, j]
    return Q


def placed(arm, q, link, prim):
    """The packed primitive ``prim`` of ``link`` at q."""
    P = arm.primitive_arrays(q)
    idx = np.flatnonzero((np.asarray(arm.primitive_link) == link)
                         & (np.asarray(arm.primitive_index_in_link) == prim))
    assert idx.size == 1
    return P.take(idx)


def expand(arm, link, prim):
    """Primitive indices within ``link`` an entry names (None: all of them)."""
    count = int(np.count_nonzero(np.asarray(arm.primitive_link) == link))
    return range(count) if prim is None else [prim]


def test_every_chest_exclusion_keeps_a_constant_distance(cart):
    """Each (link, primitive, chest primitive) of every arm's ``chest_excluded``: over 400
    random configurations plus the corners of joints 0 and 1 the signed distance changes by
    less than 1e-9 m. (Link 0 rides only joint 0, which slides it along the tower's faces, and
    stays within the tower's height; arm 0's link 1 primitive 1 is a cylinder on joint 1's
    axis, which only turns it about itself.)"""
    rng = np.random.default_rng(19)
    chest = cart.chest.primitive_arrays()
    assert all(a.chest_excluded for a in cart.arms)
    for k, arm in enumerate(cart.arms):
        Q = samples(arm, rng)
        for link, prim, obst in arm.chest_excluded:
            assert obst is not None                 # never the whole chest (the feet move)
            for p in expand(arm, link, prim):
                d = np.array([distance_pairs(placed(arm, q, link, p), chest.take([obst]),
                                             tol=1e-12).dist[0] for q in Q])
                assert np.ptp(d) < 1e-9, (k, link, p, obst, d.min(), d.max())


def test_arm_0_link_1_cylinder_is_on_joint_1s_axis(cart):
    """Why arm 0's (link 1, primitive 1) may be excluded: the cylinder's axis is joint 1's
    axis, so turning joint 1 turns it about itself (its centre and axis do not move)."""
    arm = cart.arms[0]
    rng = np.random.default_rng(1)
    q = arm.q0.copy()
    ref = placed(arm, q, 1, 1)
    for t in rng.uniform(*arm.joint_limits[1], 50):
        q[1] = t
        P = placed(arm, q, 1, 1)
        np.testing.assert_allclose(P.pos, ref.pos, atol=1e-12)
        assert abs(abs(P.rot[0, :, 2] @ ref.rot[0, :, 2]) - 1.0) < 1e-12
    assert np.abs(placed(arm, np.r_[0.0, 1.0, arm.q0[2:]], 1, 2).pos - placed(
        arm, arm.q0, 1, 2).pos).max() > 0.1          # while its link's box swings round


def test_every_arm_pair_exclusion_is_a_column_that_only_slides_past_its_neighbour(cart):
    """Each (arm, link, primitive, other arm, link, primitive) of ``arm_pairs_excluded``: both
    primitives ride link 0, moved only by their arm's joint 0, a prismatic joint along the
    world vertical; over random configurations of both arms (every joint, their columns at
    independent heights over the whole range) their relative orientation and horizontal offset
    stay the same to 1e-9 (only the height changes), their distance never drops below its
    value at q0, and at q0 it is below d_safe (a row would make every step infeasible): shared
    parts that touch or overlap by design."""
    rng = np.random.default_rng(7)
    arms = list(cart.arms)
    assert cart.arm_pairs_excluded
    for i, li, pi, j, lj, pj in cart.arm_pairs_excluded:
        a, b = arms[i], arms[j]
        assert li == lj == 0
        for arm in (a, b):
            assert int(arm.joint_types[0]) == ud.robots.PRISMATIC
            np.testing.assert_allclose(arm.frames(arm.q0)[0][:3, 2], [0, 0, 1], atol=1e-12)
        QA, QB = samples(a, rng), samples(b, rng)
        QB[5:] = QB[5:][rng.permutation(len(QB) - 5)]             # heights independent
        d0 = distance_pairs(placed(a, a.q0, li, pi), placed(b, b.q0, lj, pj), tol=1e-12).dist[0]
        assert d0 < D_SAFE
        ref = None
        for qa, qb in zip(QA, QB):
            pa, pb = placed(a, qa, li, pi), placed(b, qb, lj, pj)
            rel_r = pa.rot[0].T @ pb.rot[0]
            off = (pb.pos - pa.pos)[0, :2]
            if ref is None:
                ref = (rel_r, off)
            np.testing.assert_allclose(rel_r, ref[0], atol=1e-9)
            np.testing.assert_allclose(off, ref[1], atol=1e-9)
            d = distance_pairs(pa, pb, tol=1e-12).dist[0]
            assert d >= d0 - 1e-9, (i, j, d, d0)


def test_every_other_pair_has_a_row(cart):
    """With no pruning (max_dist inf) the chest, self and arm-to-arm families give a row to
    every pair but the excluded ones, counted independently: the chest's old whole-link
    exclusions now cover one chest primitive each; self pairs: links two or more apart (the
    model excludes none); the columns of arms 1-2 and 0-3 (138 and 108 mm apart, moving) and
    every other first-link pair have rows; an exclusion applies either way round."""
    arms = list(cart.arms)
    chest = cart.chest
    for arm in arms:
        m = arm.n_primitives
        excluded = sum(len(expand(arm, l, p)) * (1 if o is not None else len(chest.primitives))
                       for l, p, o in arm.chest_excluded)
        rows = arm.compute_dist_chest(chest, arm.q0)
        assert len(rows) == m * len(chest.primitives) - excluded
        pairs = {(int(l), int(p), int(o)) for l, p, o in zip(rows.link, rows.primitive,
                                                           rows.obstacle)}
        for l, p, o in arm.chest_excluded:
            assert (l, p, o) not in pairs
        assert (1, 2, 4) in pairs or arm is not arms[0]          # the pair that moved
        assert arm.self_excluded_pairs == ()
        link = np.asarray(arm.primitive_link)
        gap2 = int(np.count_nonzero(np.abs(link[:, None] - link[None, :]) >= 2)) // 2
        assert len(arm.compute_dist_auto(arm.q0)) == gap2
    for i in range(4):
        for j in range(4):
            if i == j:
                continue
            a, b = arms[i], arms[j]
            rows = a.compute_dist_arm(b, a.q0, b.q0, exclude=cart.arm_pairs_excluded)
            near = frozenset({i, j}) in ({0, 1}, {0, 2}, {1, 3}, {2, 3})
            assert len(rows) == a.n_primitives * b.n_primitives - near
            col = (rows.link == 0) & (rows.primitive == 0) & (rows.obstacle_link == 0) \
                & (rows.obstacle == 0)
            assert col.any() != near
            assert cart.arm_pair_exclusions(i, j) == (((0, 0, 0, 0),) if near else ())


def test_newly_controlled_pairs_start_clear(cart):
    """The pairs the model no longer excludes are at >= d_safe at every arm's q0 and at the
    four-arm start (the closest: arm 1's column cylinder, 10.85 mm from the tower, and arm 0's
    link 1 box, 14.9 mm after the four-arm start's turn of its joint 1), and the four-arm
    start is clear of every controlled pair."""
    sc = ud.scenes.four_arms()
    chest = sc.chest.primitive_arrays()
    closest = np.inf
    for k, arm in enumerate(sc.davinci.arms):
        new = [(l, p, o) for l, p0 in OLD_CHEST[k] for p in expand(arm, l, p0)
               for o in range(len(chest)) if (l, p, o) not in arm.chest_excluded]
        assert new
        for q in (arm.q0, sc.q_start[k]):
            for l, p, o in new:
                d = distance_pairs(placed(arm, q, l, p), chest.take([o]), tol=1e-12).dist[0]
                assert d >= D_SAFE, (k, l, p, o, d)
                closest = min(closest, d)
    assert closest == pytest.approx(0.01085, abs=5e-5)
    clear = ud.scenes.four_arm_clearance(sc.davinci, sc.q_start, sc.obstacles, sc.chest)
    assert min(clear.values()) >= D_SAFE


def _chest_clearance(arm, Q, chest):
    """Per configuration, the smallest signed distance of every arm primitive to every chest
    primitive, leaving out only the model's exclusions (constant: checked above)."""
    C = chest.primitive_arrays()
    m = arm.n_primitives
    ia, ib = np.meshgrid(np.arange(m), np.arange(len(C)), indexing="ij")
    ia, ib = ia.ravel(), ib.ravel()
    keep = np.ones(ia.size, dtype=bool)
    link, index = np.asarray(arm.primitive_link), np.asarray(arm.primitive_index_in_link)
    for l, p, o in arm.chest_excluded:
        keep &= ~((link[ia] == l) & (index[ia] == p) & (ib == o))
    ia, ib = ia[keep], ib[keep]
    return np.array([distance_pairs(arm.primitive_arrays(q).take(ia), C.take(ib),
                                    tol=1e-10).dist.min() for q in Q])


def test_turning_arm_0s_setup_joint_1_towards_the_tower_keeps_the_chest_clear(cart):
    """The issue's reproduction: arm 0 sent to where its setup joint 1 turns link 1's box
    deep into the tower (-160 mm there) from the four-arm start. With the chest rows on, every
    configuration of the run keeps every arm primitive at >= d_safe - 1e-4 m from every chest
    primitive (fresh distances, all pairs but the constant ones); the box comes up to the
    tower and is held there."""
    arm = cart.arms[0]
    sc = ud.scenes.four_arms()
    q_start = sc.q_start[0].copy()
    tower = cart.chest.primitive_arrays().take([4])
    turns = np.linspace(*arm.joint_limits[1], 721)

    def box_to_tower(t):
        q = q_start.copy()
        q[1] = t
        return distance_pairs(placed(arm, q, 1, 2), tower, tol=1e-10).dist[0]

    d_box = np.array([box_to_tower(t) for t in turns])
    deep = turns[np.argmin(d_box)]
    assert d_box.min() < -0.15 and box_to_tower(q_start[1]) > D_SAFE
    q_goal = q_start.copy()
    q_goal[1] = deep
    ctrl = ud.QPController(arm, target=arm.fkm(q_goal), chest=cart.chest)
    res = ctrl.run(q_start, max_steps=400)
    Q = np.vstack([res.q, res.q_final])
    low = _chest_clearance(arm, Q, cart.chest)
    assert low.min() >= D_SAFE - 1e-4, low.min()
    box = np.array([distance_pairs(placed(arm, q, 1, 2), tower, tol=1e-10).dist[0] for q in Q])
    assert box.min() < 0.011                 # it came up to the tower: the row held it
    # the same rows with the old exclusions (the box without a row): driven into the tower
    old = [CollisionRows(StaticObstacles(cart.chest, 0.5, exclude=OLD_CHEST[0], name="chest"),
                         0.5, D_SAFE), CollisionRows(SelfPairs(0.25), 0.5, D_SAFE),
           JointLimitRows(1.0), VelocityLimits(), CouplingRows(0.2)]
    before = ud.QPController(arm, tasks=[ud.PoseTask(arm.fkm(q_goal))], constraints=old)
    Q_old = before.run(q_start, max_steps=400).q
    assert min(distance_pairs(placed(arm, q, 1, 2), tower, tol=1e-10).dist[0]
               for q in Q_old) < -0.05


def test_four_arms_take_the_carts_exclusions_by_default(cart):
    """``MultiArmController(cart.arms, targets, obstacles=, chest=)`` without
    ``arm_pairs_excluded``: no step is softened, the closest pair of arms is >= d_safe, and the
    run is the one with ``arm_pairs_excluded=cart.arm_pairs_excluded``; ``()`` gives the
    by-design overlaps rows, and every step is then softened."""
    sc = ud.scenes.four_arms()
    arms = sc.davinci.arms
    kw = dict(obstacles=sc.obstacles, chest=sc.chest)
    default = ud.MultiArmController(arms, sc.targets, **kw).run(sc.q_start, max_steps=40)
    assert not default.softened.any()
    assert min(v.min() for v in default.min_dist_arms.values()) >= D_SAFE - 1e-4
    given = ud.MultiArmController(arms, sc.targets, arm_pairs_excluded=sc.davinci.arm_pairs_excluded,
                                  **kw).run(sc.q_start, max_steps=40)
    for r, g in zip(default.runs, given.runs):
        np.testing.assert_array_equal(r.q, g.q)
    none = ud.MultiArmController(arms, sc.targets, arm_pairs_excluded=(), **kw)
    out = none.step(sc.q_start, dt=0.03)
    assert out.softened and min(out.pair_min.values()) < 0.0
    # two arms of two carts: the model's exclusions name arms of one cart; none apply
    other = ud.create_davinci()
    ctrl = ud.QPController(arms[0], target=arms[0].fkm(arms[0].q0), other_arms=[other.arms[1]])
    fam = [f for f in ctrl.distances.families if isinstance(f, ud.OtherArm)][0]
    assert len(fam.candidates(arms[0])[0]) == arms[0].n_primitives * other.arms[1].n_primitives


@pytest.mark.parametrize("bad, err, what", [
    ("x", TypeError, "arm_pairs_excluded"),
    ([(0, None, 0)], ValueError, r"arm_pairs_excluded\[0\]"),
    ([(0, None, 99, None)], ValueError, "link 99"),
    ([(0, 7, 0, None)], ValueError, "primitive"),
    ([(0, 0, 0, 0, 0, 0)], ValueError, "twice"),
    ([(0, "a", 0, None)], TypeError, "primitive"),
    ([(True, None, 0, None)], TypeError, "link"),
    ([(-1, None, 0, None)], ValueError, ">= 0"),
])
def test_arm_pairs_excluded_is_checked_with_errors_that_name_it(cart, bad, err, what):
    arms = cart.arms
    with pytest.raises(err, match=what) as e:
        ud.MultiArmController(arms, [None] * 4, arm_pairs_excluded=bad)
    assert "arm_pairs_excluded" in str(e.value)
    with pytest.raises(err, match=what) as e:
        ud.QPController(arms[0], target=arms[0].fkm(arms[0].q0), other_arms=[arms[1]],
                        arm_pairs_excluded=bad)
    assert "arm_pairs_excluded" in str(e.value)


def test_chest_exclusions_are_checked(cart):
    arm = cart.arms[0]
    with pytest.raises(ValueError, match="obstacle 9"):
        ud.StaticObstacles(cart.chest, exclude=[(0, 0, 9)]).candidates(arm)
    with pytest.raises(ValueError, match="exclude"):
        ud.StaticObstacles(cart.chest, exclude=[(0, 0, 1, 2)])
    with pytest.raises(TypeError, match="exclude"):
        ud.StaticObstacles(cart.chest, exclude="tower")
    with pytest.raises(ValueError, match="link 12"):
        ud.StaticObstacles(cart.chest, exclude=[(12, None)]).candidates(arm)
    # the two-entry form still means every obstacle primitive
    two = ud.StaticObstacles(cart.chest, exclude=[(0, None)]).candidates(arm)
    three = ud.StaticObstacles(cart.chest, exclude=[(0, None, None)]).candidates(arm)
    for x, y in zip(two, three):
        np.testing.assert_array_equal(x, y)
    assert len(two[0]) == (arm.n_primitives - 2) * 5
