"""Distance rows of the arms: upstream vectors, finite-difference Jacobians, pruning, warm start."""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci import scenes
from uaibot_davinci.robots.distance_rows import ArmDistances


@pytest.fixture(scope="module")
def scene():
    return scenes.thesis()


TIGHT = dict(tol=1e-12, max_iter=20000)   # finite differences need distances far below h


def smooth_fd(fun, q, h=1e-6):
    """Central differences, and a mask of the rows where the distance is differentiable:
    forward and backward differences agree (they differ at a kink, e.g. parallel faces whose
    witness points are not unique)."""
    d0 = fun(q)
    plus = np.stack([fun(q + h * e) for e in np.eye(len(q))], -1)
    minus = np.stack([fun(q - h * e) for e in np.eye(len(q))], -1)
    fwd, bwd = (plus - d0[:, None]) / h, (d0[:, None] - minus) / h
    return (plus - minus) / (2 * h), np.all(np.abs(fwd - bwd) < 1e-4, axis=1)


def test_rows_reproduce_upstream_vectors(scene, ref):
    tv = ref["distance_test_vectors_arm1_cpp_gjk"]
    walls = {w.name: w for w in scene.walls}
    n_checked = agree = 0
    for case in tv["cases"]:
        arm = scene.davinci.arms[case["arm_index"]]
        q = np.array(case["q"])
        for wall_name, entries in case["per_wall"].items():
            rows = arm.compute_dist([walls[wall_name]], q)          # max_dist = inf: every primitive
            assert len(rows) == arm.n_primitives
            for e in entries:
                i = np.flatnonzero((rows.link == e["link"]) & (rows.primitive == e["prim"]))
                assert len(i) == 1
                i = i[0]
                assert abs(rows.dist[i] - e["distance"]) <= 1e-5
                # witness points: ours where they are unique; where faces are parallel (not
                # unique) upstream's pair must still lie on the same primitives (float32:
                # 1e-5) and realise the same distance
                prim = arm.primitives(q)[e["link"]][e["prim"]]
                pa, pb = np.array(e["point_link"]), np.array(e["point_object"])
                np.testing.assert_allclose(prim.project(pa), pa, atol=1e-5)
                np.testing.assert_allclose(walls[wall_name].project(pb), pb, atol=1e-5)
                assert abs(np.linalg.norm(pa - pb) - rows.dist[i]) <= 2e-5
                assert abs(np.linalg.norm(rows.point_robot[i] - rows.point_obstacle[i])
                           - rows.dist[i]) <= 1e-9
                agree += np.allclose(rows.point_robot[i], pa, atol=1e-4) and \
                    np.allclose(rows.point_obstacle[i], pb, atol=1e-4)
                n_checked += 1
    assert n_checked == sum(len(v) for c in tv["cases"] for v in c["per_wall"].values())
    assert agree / n_checked > 0.9        # the rest: parallel faces, several witness pairs


def test_external_and_chest_jacobians_equal_finite_differences(scene, rng):
    arm = scene.arm
    key = lambda r: list(zip(r.link.tolist(), r.primitive.tolist(), r.obstacle.tolist()))
    for q in [scene.q_start, scene.q_start + rng.normal(scale=0.1, size=arm.n)]:
        for fun in (lambda x, mu: arm.compute_dist(scene.walls, x, max_dist=mu, **TIGHT),
                    lambda x, mu: arm.compute_dist_chest(scene.chest, x, max_dist=mu, **TIGHT)):
            rows = fun(q, 0.5)
            # the pair set must stay the same under the perturbations of the finite
            # differences: differentiate over all pairs (max_dist = inf), then take the pruned
            # rows' pairs out of them
            full = fun(q, np.inf)
            where = {k: i for i, k in enumerate(key(full))}
            idx = np.array([where[k] for k in key(rows)])
            assert len(full) > len(rows) > 0
            np.testing.assert_allclose(rows.dist, full.dist[idx], atol=1e-12)
            fd, smooth = smooth_fd(lambda x: fun(x, np.inf).dist, q)
            fd, smooth = fd[idx], smooth[idx]
            assert smooth.sum() >= 2
            np.testing.assert_allclose(rows.jac[smooth], fd[smooth], atol=1e-5)


def test_self_and_arm_to_arm_jacobians_equal_finite_differences(scene, rng):
    arm, other = scene.davinci.arms[1], scene.davinci.arms[2]
    q = scene.q_start
    rows = arm.compute_dist_auto(q, **TIGHT)
    fd, smooth = smooth_fd(lambda x: arm.compute_dist_auto(x, **TIGHT).dist, q)
    assert smooth.sum() > 10
    np.testing.assert_allclose(rows.jac[smooth], fd[smooth], atol=1e-5)
    # both links move: at least some rows have non-zero entries beyond the first link's joints
    q_o = other.q0 + rng.normal(scale=0.2, size=other.n)
    rows = arm.compute_dist_arm(other, q, q_o, **TIGHT)
    assert len(rows) == arm.n_primitives * other.n_primitives and rows.jac_other.shape == (len(rows), other.n)
    fd, smooth = smooth_fd(lambda x: arm.compute_dist_arm(other, x, q_o, **TIGHT).dist, q)
    np.testing.assert_allclose(rows.jac[smooth], fd[smooth], atol=1e-5)
    fdo, smooth_o = smooth_fd(lambda x: arm.compute_dist_arm(other, q, x, **TIGHT).dist, q_o)
    np.testing.assert_allclose(rows.jac_other[smooth_o], fdo[smooth_o], atol=1e-5)
    assert np.abs(rows.jac_other).max() > 0.1


def test_pruning_keeps_exactly_the_near_pairs(scene):
    arm, q = scene.arm, scene.q_start
    everything = arm.compute_dist(scene.walls, q)
    near = arm.compute_dist(scene.walls, q, max_dist=0.5)
    key = lambda r: set(zip(r.link.tolist(), r.primitive.tolist(), r.obstacle.tolist()))
    assert key(near) <= key(everything)
    # every pair truly closer than mu has a row (AABB distance <= true distance)
    close = {k for k, d in zip(zip(everything.link.tolist(), everything.primitive.tolist(),
                                   everything.obstacle.tolist()), everything.dist) if d < 0.5}
    assert close <= key(near)
    assert 0 < len(near) < len(everything)


def test_self_pairs_and_exclusions(scene):
    arm = scene.arm
    rows = arm.compute_dist_auto(scene.q_start)
    assert np.all(rows.obstacle_link - rows.link >= 2)
    m = arm.primitive_link
    expected = sum(1 for a in range(arm.n_primitives) for b in range(a + 1, arm.n_primitives)
                   if m[b] - m[a] >= 2)
    assert len(rows) == expected
    fewer = arm.compute_dist_auto(scene.q_start, exclude_pairs=[(3, 8)])
    assert not np.any((fewer.link == 3) & (fewer.obstacle_link == 8))
    assert len(fewer) == expected - np.sum((m == 3)) * np.sum(m == 8)


def test_chest_rows_leave_out_the_models_exclusions(scene):
    """Arm 1 leaves out only its column box against the tower (chest primitive 4): a pair
    whose distance cannot change (tests/robots/test_exclusions.py); every other pair has a row,
    the column's other primitive and link 1's primitive 2 against the tower among them."""
    arm = scene.arm
    assert arm.chest_excluded == ((0, 0, 4),)
    rows = arm.compute_dist_chest(scene.chest, scene.q_start)
    box_tower = (rows.link == 0) & (rows.primitive == 0) & (rows.obstacle == 4)
    assert not np.any(box_tower)
    assert np.any((rows.link == 0) & (rows.primitive == 0))          # the box and the feet
    assert np.any((rows.link == 1) & (rows.primitive == 2) & (rows.obstacle == 4))
    assert len(rows) == arm.n_primitives * 5 - 1


def test_warm_start_gives_the_same_rows_with_fewer_iterations(scene, rng):
    # a tight tolerance, so that both answers are the exact rows (a certified distance does
    # not certify the witness direction to better than about sqrt(2 tol / dist))
    arm = scene.arm
    tight = dict(obstacles=scene.walls, chest=scene.chest, self_collision=True, tol=1e-12,
                 max_iter=5000)
    eng, cold = ArmDistances(arm, **tight), ArmDistances(arm, **tight)
    q = scene.q_start.copy()
    eng.compute(q)
    dq = rng.normal(scale=1e-3, size=arm.n)
    warm_rows = eng.compute(q + dq)
    cold_rows = cold.compute(q + dq)
    for name in warm_rows:
        np.testing.assert_allclose(warm_rows[name].dist, cold_rows[name].dist, atol=1e-11)
        np.testing.assert_allclose(warm_rows[name].jac, cold_rows[name].jac, atol=1e-5)
        assert warm_rows[name].converged.all() and cold_rows[name].converged.all()
    # every pair takes at least its first sweep; the warm start must save most of the rest
    # (the work a cold start spends beyond that sweep)
    pairs = sum(len(r) for r in cold_rows.values())
    extra = {k: sum(int(r.iterations.sum()) for r in rows.values()) - pairs
             for k, rows in (("warm", warm_rows), ("cold", cold_rows))}
    assert extra["cold"] > 0 and extra["warm"] < 0.7 * extra["cold"]


def test_distances_follow_the_cart(scene):
    cart = ud.trn([0.3, -0.2, 0.1]) @ ud.rotz(0.4)
    moved = ud.create_davinci(htm=cart)
    walls = [w.moved(cart) for w in scene.walls]
    a = scene.arm.compute_dist(scene.walls, scene.q_start)
    b = moved.arms[1].compute_dist(walls, scene.q_start)
    np.testing.assert_allclose(a.dist, b.dist, atol=1e-7)
    c = moved.arms[1].compute_dist_chest(moved.chest, scene.q_start)
    d = scene.arm.compute_dist_chest(scene.chest, scene.q_start)
    np.testing.assert_allclose(c.dist, d.dist, atol=1e-7)


def test_bad_input(scene):
    with pytest.raises(TypeError, match="obstacles"):
        scene.arm.compute_dist(["wall"], scene.q_start)
    with pytest.raises(ValueError, match="q must have shape"):
        scene.arm.compute_dist(scene.walls, np.zeros(4))
    with pytest.raises(ValueError, match="max_dist"):
        scene.arm.compute_dist(scene.walls, scene.q_start, max_dist=-1)
    with pytest.raises(ValueError, match="links must lie in"):
        scene.arm.compute_dist_auto(scene.q_start, exclude_pairs=[(3, 42)])
    with pytest.raises(ValueError, match="pairs of ints"):
        scene.arm.compute_dist_auto(scene.q_start, exclude_pairs=[(3,)])


def test_engine_names_its_families_and_packs_round_trip(scene):
    eng = ArmDistances(scene.arm, obstacles=scene.walls, chest=scene.chest, self_collision=True,
                       other_arms=[scene.davinci.arms[2]])
    assert eng.family_names == ["external", "chest", "self", "arm:arm2"]
    assert list(eng.compute(scene.q_start)) == eng.family_names
    prims = scene.arm.primitive_arrays(scene.q_start)
    back = ud.pack(prims.to_objects())
    for a, b in ((back.kind, prims.kind), (back.rot, prims.rot), (back.pos, prims.pos),
                 (back.half, prims.half)):
        np.testing.assert_allclose(a, b, atol=1e-15)


def test_warm_starts_after_large_jumps_never_certify_a_wrong_distance(scene):
    # a random walk with jumps of 0.5 rad: the predicted witness of a pair can land inside
    # the other primitive, where one of the sweep's two normals is rounding noise; every
    # certified distance must still be within tol of the exact one (here: cold starts at a
    # tight tolerance, which never start inside the other primitive)
    arm = scene.arm
    rng = np.random.default_rng(5)
    lo, hi = np.maximum(arm.joint_limits[:, 0], -3), np.minimum(arm.joint_limits[:, 1], 3)
    fams = dict(obstacles=scene.walls, chest=scene.chest, self_collision=True)
    eng = ArmDistances(arm, tol=1e-6, max_iter=100, **fams)
    ref = ArmDistances(arm, tol=1e-11, max_iter=2000, **fams)
    q = scene.q_start.copy()
    worst = 0.0
    for i in range(100):
        q = np.clip(q + rng.normal(scale=0.05 if i % 20 else 0.5, size=arm.n), lo, hi)
        ref.reset_warm_start()
        got, exact = eng.compute(q), ref.compute(q)
        for name in got:
            assert np.array_equal(got[name].intersecting, exact[name].intersecting), (i, name)
            sep = got[name].converged & ~exact[name].intersecting
            err = np.abs(got[name].dist - exact[name].dist)[sep]
            worst = max(worst, float(err.max(initial=0.0)))
    assert worst <= 1e-6


def test_repeated_calls_follow_obstacles_that_change_between_them(scene):
    """compute_dist in a user's loop reuses its engine while the obstacles are the same
    objects; a wall moved through its setter, a list changed in place, a new list and a
    resized box must each give the rows of a fresh engine over the new obstacles."""
    arm, q = scene.arm, scene.q_start
    walls = [w.moved(np.eye(4)) for w in scene.walls]

    def fresh():
        eng = ArmDistances(arm, obstacles=list(walls), max_dist=0.5)
        return eng.compute(q)["external"]

    def same(a, b):
        assert len(a) == len(b)
        np.testing.assert_allclose(np.sort(a.dist), np.sort(b.dist), atol=1e-9)

    same(arm.compute_dist(walls, q, 0.5), fresh())
    same(arm.compute_dist(walls, q, 0.5), fresh())            # cached path
    before = arm.compute_dist(walls, q, 0.5).min_dist
    T = walls[0].htm.copy()
    T[:3, 3] += np.array([0.05, -0.03, 0.02])
    walls[0].htm = T                                          # moved through the setter
    same(arm.compute_dist(walls, q, 0.5), fresh())
    walls[1] = walls[1].moved(ud.spatial.trn([0.1, 0.0, 0.0]))  # replaced in the same list
    same(arm.compute_dist(walls, q, 0.5), fresh())
    closest = int(np.argmin([arm.compute_dist([w], q, 0.5).min_dist for w in walls]))
    walls[closest] = walls[closest].moved(ud.spatial.trn([0.0, 0.0, 0.3]))
    after = arm.compute_dist(walls, q, 0.5)
    same(after, fresh())
    assert after.min_dist != before                           # the change is seen
    walls = walls[:-1]                                        # a new, shorter list
    same(arm.compute_dist(walls, q, 0.5), fresh())


def test_arm_to_arm_rows_leave_out_the_given_pairs(scene):
    """compute_dist_arm(exclude=...) gives the rows of the call without it, minus exactly the
    rows matching an excluded (link, primitive or None, other link, primitive or None)."""
    cart = scene.davinci
    a, b = cart.arms[0], cart.arms[1]
    full = a.compute_dist_arm(b, a.q0, b.q0)
    ex = [(0, None, 0, None), (7, 5, 8, 0)]
    part = a.compute_dist_arm(b, a.q0, b.q0, exclude=ex)
    hit = ((full.link == 0) & (full.obstacle_link == 0)) | (
        (full.link == 7) & (full.primitive == 5) & (full.obstacle_link == 8) & (full.obstacle == 0))
    assert hit.sum() > 1 and len(part) == len(full) - hit.sum()
    np.testing.assert_allclose(np.sort(part.dist), np.sort(full.dist[~hit]), atol=1e-9)
    with pytest.raises(ValueError, match="exclude"):
        a.compute_dist_arm(b, a.q0, b.q0, exclude=[(0, 1)])


def _engine_for(arms, k, sc):
    return ArmDistances(arms[k], sc.obstacles, sc.chest, self_collision=True,
                        other_arms=arms[k + 1:])


def test_grouped_broad_phase_measures_exactly_the_pairs_whose_aabbs_are_within_mu():
    """The broad phase tests pairs of bodies (links, static primitives) before their pairs
    of primitives; a pair must be measured exactly when its two primitives' world AABBs
    (``collision.aabb`` of the placed primitives, an independent placement) are closer than
    its family's mu: four arms, random configurations."""
    from uaibot_davinci.collision.aabb import aabb, aabb_distance_matrix
    sc = scenes.four_arms()
    arms = list(sc.davinci.arms)
    rng = np.random.default_rng(3)
    for trial in range(4):
        qs = [q + rng.normal(scale=0.15, size=q.shape) for q in sc.q_start]
        boxes = [aabb(a.primitive_arrays_from_frames(a.frames(q))) for a, q in zip(arms, qs)]
        for k in range(len(arms)):
            eng = _engine_for(arms, k, sc)
            res = eng.compute(qs[k], qs[k + 1:])
            arm = arms[k]
            for f in eng.families:
                ia, ib = f.candidates(arm)
                if hasattr(f, "other"):
                    j = arms.index(f.other)
                    other_box, other = boxes[j], f.other
                elif hasattr(f, "primitives"):
                    other_box, other = aabb(f.primitives), None
                else:
                    other_box, other = boxes[k], arm
                D = aabb_distance_matrix(boxes[k][0], boxes[k][1], other_box[0], other_box[1])
                near = D[ia, ib] < f.mu
                lab = lambda p, on: ((on.primitive_link[p], on.primitive_index_in_link[p])
                                     if on is not None else (-1, p))
                want = {(int(arm.primitive_link[a]), int(arm.primitive_index_in_link[a]))
                        + tuple(int(v) for v in lab(b, other))
                        for a, b in zip(ia[near], ib[near])}
                r = res[f.name]
                got = set(zip(r.link.tolist(), r.primitive.tolist(), r.obstacle_link.tolist(),
                              r.obstacle.tolist()))
                assert got == want, (trial, k, f.name)


def test_a_carts_one_call_gives_each_engines_own_rows():
    """robots.cart_rows measures every arm's engine in one compiled call; each engine's
    rows must be exactly what the engine gives on its own (distances, Jacobians of both
    arms, labels), and the cart's stacked rows must be -J on the arm's columns and -J_other
    on the other arm's."""
    from uaibot_davinci.robots.cart_rows import CartRows
    sc = scenes.four_arms()
    arms = list(sc.davinci.arms)
    engines = [_engine_for(arms, k, sc) for k in range(len(arms))]
    alone = [_engine_for(arms, k, sc) for k in range(len(arms))]
    for eng in engines:
        for f in eng.families:
            eng.set_row_gains(f, 0.5, 0.01)
    off = np.cumsum([0] + [a.n for a in arms])
    cart = CartRows(engines, off[:-1])
    M, n_max = cart.n_candidates, max(a.n for a in arms)
    rows = (np.zeros((M, n_max)), np.zeros((M, n_max)), np.zeros(M, dtype=np.int64),
            np.full(M, -1, dtype=np.int64), np.zeros(M, dtype=np.int64), np.zeros(M),
            np.zeros(M), np.zeros(M, dtype=np.int32))
    rng = np.random.default_rng(5)
    for trial in range(3):
        qs = [q + rng.normal(scale=0.1, size=q.shape) for q in sc.q_start]
        step = cart.compute(qs, rows)
        start = 0
        for k, eng in enumerate(alone):
            ref = eng.compute(qs[k], qs[k + 1:])
            got = step.distances[k]
            np.testing.assert_allclose(step.frames[k], arms[k].frames(qs[k]), atol=1e-14)
            for name in eng.family_names:
                a, b = ref[name], got[name]
                np.testing.assert_array_equal(a.dist, b.dist)
                np.testing.assert_array_equal(a.jac, b.jac)
                np.testing.assert_array_equal(a.obstacle, b.obstacle)
                if a.jac_other is not None:
                    np.testing.assert_array_equal(a.jac_other, b.jac_other)
            # the stacked rows, family by family in the engine's order; each row's key is its
            # candidate, numbered over the cart
            n = arms[k].n
            first = start
            np.testing.assert_array_equal(rows[4][first:first + len(got.candidates()[0])],
                                          cart._cand_start[k] + got.candidates()[0])
            for name in eng.family_names:
                r = got[name]
                sl = slice(start, start + len(r.dist))
                np.testing.assert_array_equal(rows[2][sl], k)
                np.testing.assert_array_equal(rows[0][sl, :n], -r.jac)
                if r.jac_other is not None:
                    j = arms.index(eng.families[eng.family_names.index(name)].other)
                    np.testing.assert_array_equal(rows[3][sl], j)
                    np.testing.assert_array_equal(rows[1][sl, :arms[j].n], -r.jac_other)
                else:
                    np.testing.assert_array_equal(rows[3][sl], -1)
                start += len(r.dist)
            assert step.rows[k] == sum(len(got[nm].dist) for nm in eng.family_names)
        assert step.n_rows == start
