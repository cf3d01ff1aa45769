"""The Capsule primitive against independent truths written here from its definition.

A capsule of radius r and height h is the set of points within r of its axis segment
``{s e_z : |s| <= h/2}`` (local frame). Hence, sharing no code with the kernels:

- its projection: the closest point of the segment (z clipped), then the ball about it;
- its distance to a convex set X: ``dist(segment, X) - r``, with ``dist(p(s), X)`` convex in
  the segment parameter s (p affine, the distance to a convex set convex), minimised here by
  a golden-section search over s on the closed-form point distances of a box, cylinder, ball
  or capsule;
- the depth of an overlap whose axis segment stays outside X: ``r - dist(segment, X)``
  exactly (the capsule's support function is the segment's plus r, so the smallest
  separating translation is r more than the segment's, which is minus its distance);
- and, when the optional ``coal`` package is installed, its distances (coal's capsule is
  along z with halfLength = height/2).
"""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.collision import Ball, Box, Capsule, Cylinder, aabb, pack, project

from _references import coal_geometry, random_pose, random_primitive


# --- independent truths -----------------------------------------------------------------------

def capsule_projection(cap, x):
    """Closest point of the capsule to the world point x: segment point, then ball."""
    R, c = cap.htm[:3, :3], cap.htm[:3, 3]
    y = R.T @ (np.asarray(x, float) - c)
    s = np.array([0.0, 0.0, np.clip(y[2], -cap.height / 2, cap.height / 2)])
    d = y - s
    n = np.linalg.norm(d)
    if n > cap.radius:
        d = d * (cap.radius / n)
    return c + R @ (s + d)


def point_distance(prim, x):
    """Distance (>= 0) of the world point x to a box, cylinder, ball or capsule, textbook
    formulas in the primitive's frame."""
    y = prim.htm[:3, :3].T @ (np.asarray(x, float) - prim.htm[:3, 3])
    if isinstance(prim, Box):
        q = np.abs(y) - np.array([prim.width, prim.depth, prim.height]) / 2
        return float(np.linalg.norm(np.maximum(q, 0.0)))
    if isinstance(prim, Cylinder):
        q = np.array([np.hypot(y[0], y[1]) - prim.radius, abs(y[2]) - prim.height / 2])
        return float(np.linalg.norm(np.maximum(q, 0.0)))
    if isinstance(prim, Ball):
        return max(float(np.linalg.norm(y)) - prim.radius, 0.0)
    z = np.clip(y[2], -prim.height / 2, prim.height / 2)
    return max(float(np.linalg.norm(y - [0.0, 0.0, z])) - prim.radius, 0.0)


def segment_distance(cap, other):
    """(distance, s) of the capsule's axis segment to ``other`` (golden section on the
    convex function s -> dist(p(s), other))."""
    R, c = cap.htm[:3, :3], cap.htm[:3, 3]

    def f(s):
        return point_distance(other, c + s * R[:, 2])

    lo, hi = -cap.height / 2, cap.height / 2
    g = (np.sqrt(5.0) - 1) / 2
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = f(a), f(b)
    for _ in range(120):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - g * (hi - lo)
            fa = f(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + g * (hi - lo)
            fb = f(b)
    best = min((f(lo), lo), (f(hi), hi), (fa, a), (fb, b))
    return best


def axis_distance(cap, x):
    """Distance of the world point x to the capsule's axis segment."""
    y = cap.htm[:3, :3].T @ (np.asarray(x, float) - cap.htm[:3, 3])
    return float(np.linalg.norm(y - [0.0, 0.0, np.clip(y[2], -cap.height / 2, cap.height / 2)]))


def capsule_distance(cap, other):
    """Distance of a capsule to a primitive (0 when they overlap)."""
    return max(segment_distance(cap, other)[0] - cap.radius, 0.0)


def surface_points(prim, rng, k=2000):
    """k points on the surface of a capsule: projections of far points."""
    u = rng.standard_normal((k, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    return np.array([capsule_projection(prim, prim.htm[:3, 3] + 10.0 * v) for v in u])


# --- the primitive itself -------------------------------------------------------------------

def test_capsule_is_a_registered_primitive():
    cap = Capsule(ud.trn([0.1, 0.2, 0.3]), radius=0.05, height=0.4, name="shaft",
                  color="steelblue", opacity=0.5)
    assert isinstance(cap, ud.Primitive) and ud.Capsule is Capsule
    assert cap.shape_name == "capsule" and cap.kind == ud.collision.CAPSULE
    np.testing.assert_array_equal(cap.half, [0.05, 0.05, 0.2])
    moved = cap.moved(ud.trn([1.0, 0.0, 0.0]))
    assert (moved.radius, moved.height, moved.name, moved.color) == (0.05, 0.4, "shaft",
                                                                     "steelblue")
    np.testing.assert_allclose(moved.center, [1.1, 0.2, 0.3])
    assert "Capsule('shaft', r 0.05 m, h 0.4 m" in repr(cap)
    (back,) = pack([cap]).to_objects()
    assert isinstance(back, Capsule) and (back.radius, back.height) == (0.05, 0.4)
    with pytest.raises(ValueError, match="radius"):
        Capsule(radius=-1.0, height=0.4)
    with pytest.raises(ValueError, match="height"):
        Capsule(radius=0.05, height=float("nan"))
    with pytest.raises(TypeError, match="radius"):
        Capsule(radius="thin")


def test_projection_matches_the_closed_form():
    rng = np.random.default_rng(1)
    for _ in range(20):
        cap = random_primitive("capsule", rng, random_pose(rng, rng.uniform(-0.2, 0.2, 3)))
        pts = cap.htm[:3, 3] + rng.normal(scale=0.3, size=(200, 3))
        truth = np.array([capsule_projection(cap, p) for p in pts])
        np.testing.assert_allclose(cap.project(pts), truth, atol=1e-14)
        np.testing.assert_allclose(project(pack([cap] * len(pts)), pts), truth, atol=1e-14)


def test_projection_jacobian_equals_finite_differences():
    from uaibot_davinci.collision import kernels
    rng = np.random.default_rng(2)
    half = np.array([0.1, 0.1, 0.2])
    code = ud.collision.CAPSULE
    h = 1e-7
    checked = 0
    for x in rng.normal(scale=0.3, size=(300, 3)):
        y, J = np.empty(3), np.empty((3, 3))
        kernels.project_local_jac(code, half, x.copy(), y, J)

        def p(v):
            out = np.empty(3)
            kernels.project_local(code, half, np.ascontiguousarray(v), out)
            return out

        fd = np.column_stack([(p(x + h * e) - p(x - h * e)) / (2 * h) for e in np.eye(3)])
        fwd = np.column_stack([(p(x + h * e) - y) / h for e in np.eye(3)])
        if np.abs(fwd - fd).max() < 1e-4:                 # not across a kink
            np.testing.assert_allclose(J, fd, atol=1e-6)
            checked += 1
    assert checked > 250


def test_aabb_holds_the_capsule_and_touches_it():
    rng = np.random.default_rng(3)
    for _ in range(20):
        cap = random_primitive("capsule", rng, random_pose(rng, rng.uniform(-1, 1, 3)))
        lo, hi = cap.aabb()
        lo2, hi2 = aabb(pack([cap]))
        np.testing.assert_array_equal(lo, lo2[0])
        np.testing.assert_array_equal(hi, hi2[0])
        pts = surface_points(cap, rng)
        assert np.all(pts >= lo - 1e-12) and np.all(pts <= hi + 1e-12)
        # tight: the two end points of the axis plus/minus r along each world axis
        ends = cap.htm[:3, 3] + np.outer([-0.5, 0.5], cap.height * cap.htm[:3, 2])
        np.testing.assert_allclose(lo, ends.min(0) - cap.radius, atol=1e-14)
        np.testing.assert_allclose(hi, ends.max(0) + cap.radius, atol=1e-14)
    assert pack([cap]).bounding_radii()[0] == pytest.approx(cap.radius + cap.height / 2)


def test_support_function_is_the_extreme_point():
    from uaibot_davinci.collision import kernels
    rng = np.random.default_rng(4)
    cap = Capsule(np.eye(4), 0.1, 0.3)
    for n in rng.standard_normal((100, 3)):
        n /= np.linalg.norm(n)
        far = capsule_projection(cap, 1e6 * n)
        assert kernels.support_local(ud.collision.CAPSULE, cap.half, n) == \
            pytest.approx(n @ far, abs=1e-6)


# --- distances ----------------------------------------------------------------------------------

KINDS = ["box", "cylinder", "ball", "capsule"]


def separated_pair(kind, rng):
    while True:
        a = random_primitive("capsule", rng, random_pose(rng, np.zeros(3)))
        b = random_primitive(kind, rng, random_pose(rng, rng.uniform(-0.5, 0.5, 3)))
        d = capsule_distance(a, b)
        if d > 1e-4:
            return a, b, d


@pytest.mark.parametrize("kind", KINDS)
def test_distances_match_the_segment_search(kind):
    rng = np.random.default_rng(10 + KINDS.index(kind))
    for _ in range(40):
        a, b, truth = separated_pair(kind, rng)
        for pa, pb in ((a, b), (b, a)):
            r = ud.distance(pa, pb)                     # default tol: its certificate holds
            assert r.converged and not r.intersecting
            assert truth - 1e-12 <= r.distance <= truth + r.gap + 1e-12
            r = ud.distance(pa, pb, tol=1e-10, max_iter=10_000)
            assert r.converged and r.distance == pytest.approx(truth, abs=1e-9)
            # witnesses on the surfaces, distance apart, normal from b to a
            assert point_distance(pa, r.point_a) <= 1e-12
            assert point_distance(pb, r.point_b) <= 1e-12
            if isinstance(pa, Capsule):
                assert np.linalg.norm(capsule_projection(pa, r.point_a) - r.point_a) <= 1e-12
                # on the surface, not inside: r from the axis
                assert axis_distance(pa, r.point_a) == pytest.approx(pa.radius, abs=1e-9)
            assert np.linalg.norm(r.point_a - r.point_b) == pytest.approx(r.distance, abs=1e-12)
            assert np.linalg.norm(r.normal) == pytest.approx(1.0, abs=1e-12)


def test_batched_distances_equal_single_calls():
    rng = np.random.default_rng(20)
    pairs = [separated_pair(k, rng)[:2] for k in KINDS for _ in range(5)]
    res = ud.distance_pairs(pack([a for a, _ in pairs]), pack([b for _, b in pairs]))
    for i, (a, b) in enumerate(pairs):
        assert res.dist[i] == ud.distance(a, b).distance


def test_distances_match_coal():
    coal = pytest.importorskip("coal")

    rng = np.random.default_rng(30)
    for kind in KINDS:
        for _ in range(20):
            a, b, _ = separated_pair(kind, rng)
            req = coal.DistanceRequest()
            req.gjk_tolerance = 1e-12
            tf = [coal.Transform3s(p.htm[:3, :3].copy(), p.htm[:3, 3].copy()) for p in (a, b)]
            theirs = coal.distance(coal_geometry(coal, a), tf[0], coal_geometry(coal, b), tf[1],
                                   req, coal.DistanceResult())
            assert ud.distance(a, b).distance == pytest.approx(theirs, abs=1e-6)


# --- overlaps -----------------------------------------------------------------------------------

def overlapping_pair(kind, rng):
    """A capsule overlapping ``kind`` with its axis segment outside it: the depth is then
    exactly r - dist(segment, other)."""
    while True:
        a = random_primitive("capsule", rng, random_pose(rng, np.zeros(3)))
        b = random_primitive(kind, rng, random_pose(rng, rng.uniform(-0.3, 0.3, 3)))
        seg = segment_distance(a, b)[0]
        if 1e-3 < seg < a.radius - 1e-4:
            return a, b, a.radius - seg


@pytest.mark.parametrize("kind", KINDS)
def test_overlap_depth_is_never_optimistic_and_accurate(kind):
    rng = np.random.default_rng(40 + KINDS.index(kind))
    worst = 0.0
    for _ in range(30):
        a, b, depth = overlapping_pair(kind, rng)
        for r, (pa, pb) in ((ud.distance(a, b), (a, b)), (ud.distance(b, a), (b, a))):
            assert r.intersecting and r.distance < 0.0
            ours = -r.distance
            assert ours >= depth - 1e-12                  # never optimistic
            worst = max(worst, ours - depth)
            # the reported translation does separate the pair: moving A by ours along the
            # normal leaves them touching (distance ~ 0), a little further apart
            shifted = pa.moved(ud.trn((ours + 1e-6) * r.normal))
            assert ud.distance(shifted, pb).distance == pytest.approx(1e-6, abs=1e-7)
            assert r.normal @ (r.point_b - r.point_a) == pytest.approx(ours, abs=1e-12)
    tol = 1e-12 if kind == "ball" else 1e-6
    assert worst <= tol, worst


def test_capsule_inside_a_box_leaves_through_the_nearer_face():
    box = Box(np.eye(4), 1.0, 1.0, 1.0)
    cap = Capsule(ud.trn([0.3, 0.0, 0.0]), radius=0.05, height=0.2)
    r = ud.distance(cap, box)
    # its near side, x = 0.25, must reach the +x face at 0.5 (the others are farther)
    assert r.distance == pytest.approx(-(0.5 - 0.25), abs=1e-9)
    np.testing.assert_allclose(r.normal, [1.0, 0.0, 0.0], atol=1e-6)


def test_a_capsule_obstacle_keeps_the_controlled_arm_at_d_safe():
    """A capsule across the thesis arm's way to its target: the controller's rows, its
    broad phase (bounding radius r + h/2) and its step check all see it; every recorded
    configuration, measured with ud.distance between each link primitive and the capsule,
    stays >= d_safe - 0.1 mm; the capsule is really in the way (the run that does not know
    it goes through it)."""
    scene = ud.scenes.thesis()
    arm = scene.arm
    free = ud.QPController(arm, target=scene.target).run(scene.q_start, max_steps=300)
    k = len(free.q) // 2                   # put it where the tool tip goes half way
    mid = arm.fkm(free.q[k])[:3, 3]
    axis = np.cross(arm.fkm(free.q[k + 1])[:3, 3] - arm.fkm(free.q[k - 1])[:3, 3],
                    [0.0, 0.0, 1.0])
    axis /= np.linalg.norm(axis)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, axis)
    R = np.eye(3) + ud.S(v) + ud.S(v) @ ud.S(v) / (1.0 + z @ axis)   # z onto axis
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, mid
    cap = ud.Capsule(T, radius=0.02, height=0.3)
    res = ud.QPController(arm, target=scene.target, obstacles=[cap]).run(scene.q_start,
                                                                          max_steps=300)
    def closest(Q):
        return min(ud.distance(prim, cap).distance for q in Q for links in arm.primitives(q)
                   for prim in links)

    assert closest(free.q) < 0.0           # without it in the model, the arm goes through it
    assert closest(res.q) >= 0.01 - 1e-4
