"""A batch of configurations with warm starts (``compute_dist*(..., Q, warm_start=True)``)
against single calls and against independent truths: coal's distances, the witness points'
signed distances to their primitives (textbook formulas, written here), the separating-axis
depth of two overlapping boxes. The cold batch's bit-for-bit equality with single calls is
tested in ``test_distance_engine.py``."""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.collision import DEFAULT_TOL, Ball, Box, Capsule, Cylinder

from _references import coal_geometry, sat_depth

#: the batch's accuracy (the narrow phase's certificate) and the rounding on top of it
TOL = DEFAULT_TOL
ROUND = 1e-12


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


@pytest.fixture(scope="module")
def batches(scene):
    """A random batch about the start (independent neighbours; some pairs overlap, boxes
    and cylinders) and a straight joint-space path (close neighbours: what warm starts
    are for)."""
    rng = np.random.default_rng(20)
    n = scene.arm.n
    rand = scene.q_start + rng.normal(scale=0.1, size=(60, n))
    path = scene.q_start + np.linspace(0.0, 1.0, 80)[:, None] * rng.normal(scale=0.3, size=n)
    return {"random": rand, "path": path}


def families(scene):
    """(name, call(Q or q, **kw), the other side's primitive of a row at q) per family."""
    arm, walls, chest, other = scene.arm, scene.walls, scene.chest, scene.davinci.arms[2]
    q_o = other.q0

    def own(q, r, j):
        return arm.primitives(q)[int(r.link[j])][int(r.primitive[j])]

    # small boxes at the centres of an arm box and an arm cylinder at the start: pairs
    # that overlap along the batches, box-box (exact depth) and box-cylinder (a bound)
    prims = [p for link in arm.primitives(scene.q_start) for p in link]
    inside = [ud.Box(ud.trn(next(p for p in prims if isinstance(p, t)).htm[:3, 3]), 0.04,
                     0.05, 0.06) for t in (Box, Cylinder)]

    return [
        ("walls", lambda x, **kw: arm.compute_dist(walls, x, **kw),
         lambda q, r, j: walls[int(r.obstacle[j])]),
        ("walls 0.3 m", lambda x, **kw: arm.compute_dist(walls, x, max_dist=0.3, **kw),
         lambda q, r, j: walls[int(r.obstacle[j])]),
        ("inside", lambda x, **kw: arm.compute_dist(inside, x, **kw),
         lambda q, r, j: inside[int(r.obstacle[j])]),
        ("chest", lambda x, **kw: arm.compute_dist_chest(chest, x, **kw),
         lambda q, r, j: chest.primitives[int(r.obstacle[j])]),
        ("self", lambda x, **kw: arm.compute_dist_auto(x, max_dist=0.25, **kw),
         lambda q, r, j: arm.primitives(q)[int(r.obstacle_link[j])][int(r.obstacle[j])]),
        ("arm", lambda x, **kw: arm.compute_dist_arm(other, x, q_o, **kw),
         lambda q, r, j: other.primitives(q_o)[int(r.obstacle_link[j])][int(r.obstacle[j])]),
    ], own


def signed_distance_to(prim, x):
    """Signed distance of the world point x to a primitive (negative inside): per axis
    q = |y| - half (box), (rho - r, |z| - h/2) (cylinder), sd = |max(q, 0)| + min(max q, 0);
    |y| - r (ball); the distance to the axis segment minus r (capsule)."""
    y = prim.htm[:3, :3].T @ (np.asarray(x, float) - prim.htm[:3, 3])
    if isinstance(prim, Box):
        q = np.abs(y) - np.array([prim.width, prim.depth, prim.height]) / 2
    elif isinstance(prim, Cylinder):
        q = np.array([np.hypot(y[0], y[1]) - prim.radius, abs(y[2]) - prim.height / 2])
    elif isinstance(prim, Ball):
        return float(np.linalg.norm(y) - prim.radius)
    elif isinstance(prim, Capsule):
        z = np.clip(y[2], -prim.height / 2, prim.height / 2)
        return float(np.hypot(np.hypot(y[0], y[1]), y[2] - z) - prim.radius)
    return float(np.linalg.norm(np.maximum(q, 0.0)) + min(q.max(), 0.0))


def test_a_warm_batch_is_certified_as_single_calls_are(scene, batches):
    """Every family, both batches: the same pairs as single calls (the same pruning), each
    distance within tol of the single call's, every apart pair converged with its gap <=
    tol, and every overlapping pair's values those of the single call (a depth that is
    only an upper bound is measured again cold; an exact one does not depend on the
    start)."""
    fams, _ = families(scene)
    worst = 0.0
    for name, call, _ in fams:
        for label, Q in batches.items():
            warm = call(Q, warm_start=True)
            singles = [call(q) for q in Q]
            flat = {f: np.concatenate([getattr(s, f) for s in singles])
                    for f in ("dist", "link", "primitive", "obstacle", "obstacle_link",
                              "intersecting", "point_robot", "point_obstacle", "normal")}
            np.testing.assert_array_equal(warm.offsets[1:], np.cumsum([len(s) for s in singles]))
            for f in ("link", "primitive", "obstacle", "obstacle_link", "intersecting"):
                np.testing.assert_array_equal(getattr(warm.rows, f), flat[f], err_msg=(name, f))
            r = warm.rows
            apart = ~r.intersecting
            assert r.converged.all() and (r.gap[apart] <= TOL).all(), (name, label)
            err = np.abs(r.dist - flat["dist"])
            assert (err <= TOL + ROUND).all(), (name, label, err.max())
            worst = max(worst, float(err.max(initial=0.0)))
            for f in ("dist", "point_robot", "point_obstacle", "normal"):
                np.testing.assert_array_equal(getattr(r, f)[~apart], flat[f][~apart],
                                              err_msg=(name, label, f))
    assert worst > 0.0          # the warm starts did change results (within tol)


def test_a_warm_batch_agrees_with_coal_and_its_witnesses_lie_on_the_primitives(scene,
                                                                               batches):
    """Against independent truths, row by row (a subsample): the distance within tol of
    coal's (GJK to 1e-12; a distance is an upper bound, so it may exceed the truth by the
    certificate's tol only), both witness points on their primitives' surfaces, their
    distance the row's distance along the row's normal; overlapping boxes: minus the
    separating-axis depth."""
    coal = pytest.importorskip("coal")
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-12
    fams, own = families(scene)
    rng = np.random.default_rng(3)
    checked = overlaps = 0
    for name, call, theirs in fams:
        for Q in batches.values():
            warm = call(Q, warm_start=True)
            r, cfg = warm.rows, warm.config
            for j in np.flatnonzero(r.intersecting):            # every overlap
                q = Q[cfg[j]]
                a, b = own(q, r, j), theirs(q, r, j)
                if isinstance(a, Box) and isinstance(b, Box):
                    assert r.dist[j] == pytest.approx(-sat_depth(a, b), abs=1e-9)
                    overlaps += 1
            apart = np.flatnonzero(~r.intersecting)
            for j in rng.choice(apart, size=min(len(apart), 40), replace=False):
                q = Q[cfg[j]]
                a, b = own(q, r, j), theirs(q, r, j)
                d = r.dist[j]
                tf = [coal.Transform3s(p.htm[:3, :3].copy(), p.htm[:3, 3].copy())
                      for p in (a, b)]
                truth = coal.distance(coal_geometry(coal, a), tf[0], coal_geometry(coal, b),
                                      tf[1], req, coal.DistanceResult())
                assert truth - 1e-9 <= d <= truth + TOL + 1e-9, (name, j, d, truth)
                pa, pb, nrm = r.point_robot[j], r.point_obstacle[j], r.normal[j]
                assert abs(signed_distance_to(a, pa)) <= 1e-9
                assert abs(signed_distance_to(b, pb)) <= 1e-9
                np.testing.assert_allclose(pa - pb, d * nrm, atol=1e-12)
                checked += 1
    assert checked > 300 and overlaps > 10


def test_a_warm_batch_does_not_depend_on_its_order_beyond_tol(scene, batches):
    """The path forwards, backwards and with every configuration twice: each
    configuration's distances agree within tol, whichever configuration came before it."""
    arm, walls = scene.arm, scene.walls
    Q = batches["path"]
    fwd = arm.compute_dist(walls, Q, warm_start=True)
    bwd = arm.compute_dist(walls, Q[::-1], warm_start=True)
    twice = arm.compute_dist(walls, np.repeat(Q, 2, axis=0), warm_start=True)
    for b in range(len(Q)):
        d = fwd[b].dist
        assert np.abs(bwd[len(Q) - 1 - b].dist - d).max() <= TOL + ROUND
        assert np.abs(twice[2 * b].dist - d).max() <= TOL + ROUND
        assert np.abs(twice[2 * b + 1].dist - d).max() <= TOL + ROUND


def test_warm_starts_save_sweeps_on_a_path_and_start_cold(scene, batches):
    """On a path a pair starts next to its witness point: about one alternating-projection
    sweep per pair instead of 1.3; the first configuration is measured cold (a single
    call's rows, bit for bit), and a single configuration ignores the flag."""
    arm, walls = scene.arm, scene.walls
    Q = batches["path"]
    cold = arm.compute_dist(walls, Q)
    warm = arm.compute_dist(walls, Q, warm_start=True)
    assert warm.rows.iterations.mean() < 1.05 < 1.2 < cold.rows.iterations.mean()
    first, single = warm[0], arm.compute_dist(walls, Q[0])
    for f in ("dist", "jac", "point_robot", "point_obstacle", "iterations", "gap"):
        np.testing.assert_array_equal(getattr(first, f), getattr(single, f))
    one = arm.compute_dist(walls, Q[5], warm_start=True)
    np.testing.assert_array_equal(one.dist, arm.compute_dist(walls, Q[5]).dist)


def test_warm_start_is_checked(scene):
    arm = scene.arm
    for call in (lambda **kw: arm.compute_dist(scene.walls, scene.q_start, **kw),
                 lambda **kw: arm.compute_dist_chest(scene.chest, scene.q_start, **kw),
                 lambda **kw: arm.compute_dist_auto(scene.q_start, **kw),
                 lambda **kw: arm.compute_dist_arm(scene.davinci.arms[2], scene.q_start,
                                                   scene.davinci.arms[2].q0, **kw)):
        with pytest.raises(TypeError, match="warm_start"):
            call(warm_start="yes")


def test_a_warm_pair_that_is_not_certified_is_measured_again_cold(scene, batches):
    """With one sweep allowed many pairs stop uncertified: those of a warm batch are
    measured again cold, so each such row is the single call's, bit for bit; a certified
    one is within tol of the truth, which a single call's (an upper bound) is not below."""
    arm, walls = scene.arm, scene.walls
    Q = batches["path"]
    warm = arm.compute_dist(walls, Q, max_iter=1, warm_start=True)
    singles = [arm.compute_dist(walls, q, max_iter=1) for q in Q]
    r = warm.rows
    loose = ~r.converged
    assert loose.sum() > 100
    for f in ("dist", "gap", "point_robot", "point_obstacle", "normal", "jac", "iterations"):
        flat = np.concatenate([getattr(s, f) for s in singles])
        np.testing.assert_array_equal(getattr(r, f)[loose], flat[loose], err_msg=f)
    flat = np.concatenate([s.dist for s in singles])
    assert (r.dist[~loose] <= flat[~loose] + TOL + ROUND).all()
