"""Penetration depths of overlapping primitives against independent truths (issue 19).

The depth of an overlap is the shortest translation of A that separates it from B,
``min over unit u of t(u)``, ``t(u) = max_B u.b - min_A u.a`` (the support function of the
Minkowski difference K = B - A). The truths here share no code with the kernels:

- pairs with a ball, in closed form: a ball of radius r and centre o clears a convex set C
  exactly when the distance of o to C reaches r, so the depth is ``r - sd_C(o)``, with the
  signed distance sd_C of a box or a cylinder written here from its definition;
- pairs with a cylinder, a certified bracket [lower, upper] of the minimum by branch and
  bound over directions (:func:`depth_bracket`): cells of a cube map of the sphere, each
  bounded below by convexity (t is a support function, convex on R^3, and a support point of
  K is a subgradient), split until the bracket closes;
- and, when the optional ``coal`` package is installed, its signed distance (whose EPA errs
  near contact: where it disagrees with the library, the bracket decides).
"""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.collision import Ball, Box, Cylinder

from _references import coal_geometry, random_pose, random_primitive


# --- independent truths -----------------------------------------------------------------------

def _local_support_point(prim, m):
    """(k, 3) points of ``prim`` (its own frame) maximising m . x for local directions m."""
    if isinstance(prim, Box):
        return np.sign(m) * (np.array([prim.width, prim.depth, prim.height]) / 2)
    if isinstance(prim, Cylinder):
        rho = np.hypot(m[:, 0], m[:, 1])
        s = np.where(rho > 0, prim.radius / np.where(rho > 0, rho, 1.0), 0.0)
        return np.column_stack([m[:, 0] * s, m[:, 1] * s, prim.height / 2 * np.sign(m[:, 2])])
    return m * (prim.radius / np.linalg.norm(m, axis=1))[:, None]


def translation(pa, pb, u):
    """(t (k,), x (k, 3)) for world unit directions u (k, 3): how far A must move along u to
    clear B, ``t(u) = max_B u.b - min_A u.a``, and a point x = b* - a* of K where it is
    reached (a subgradient of t)."""
    ra, ca = pa.htm[:3, :3], pa.htm[:3, 3]
    rb, cb = pb.htm[:3, :3], pb.htm[:3, 3]
    xb = cb + _local_support_point(pb, u @ rb) @ rb.T
    xa = ca - _local_support_point(pa, u @ ra) @ ra.T          # argmin over A (A symmetric)
    x = xb - xa
    return np.einsum("ij,ij->i", u, x), x


def depth_bracket(pa, pb, hint=None, target=1e-10, n0=16, max_cells=300_000):
    """(lower, upper) of the penetration depth of an overlapping pair, lower certified.

    Cube-map cells of the sphere: a cell of centre p_c (on the cube) and half-diagonal delta
    holds the unit directions u with |u - u_c| <= delta (p -> p/|p| is 1-Lipschitz outside
    the unit ball), and since t is convex with subgradient x at u_c and u . w = -|w|^2 / 2
    for unit u, u_c (w = u - u_c): ``t(u) >= t(u_c) - |x_tangent| delta - t(u_c) delta^2 / 2``.
    Cells whose bound exceeds the best value seen are dropped, the others split in four,
    until the bracket is below ``target`` or the cell budget is spent. ``hint``: directions
    whose t may tighten the upper value (pruning faster); the lower bound stays certified."""
    g = (np.arange(n0) + 0.5) / n0 * 2 - 1
    a, b = (x.ravel() for x in np.meshgrid(g, g, indexing="ij"))
    P, E1, E2 = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            p = np.zeros((a.size, 3))
            p[:, axis] = sign
            p[:, (axis + 1) % 3], p[:, (axis + 2) % 3] = a, b
            e1, e2 = np.zeros_like(p), np.zeros_like(p)
            e1[:, (axis + 1) % 3], e2[:, (axis + 2) % 3] = 1.0, 1.0
            P.append(p), E1.append(e1), E2.append(e2)
    P, E1, E2 = np.vstack(P), np.vstack(E1), np.vstack(E2)
    w = np.full(len(P), 1.0 / n0)
    upper = np.inf if hint is None else translation(pa, pb, np.atleast_2d(hint))[0].min()
    while True:
        u = P / np.linalg.norm(P, axis=1, keepdims=True)
        t, x = translation(pa, pb, u)
        upper = min(upper, t.min())
        delta = w * np.sqrt(2.0)
        tang = np.linalg.norm(x - t[:, None] * u, axis=1)
        low = t - tang * delta - np.maximum(t, 0.0) * delta ** 2 / 2
        lower = low.min()
        keep = low <= upper
        if upper - lower <= target or 4 * keep.sum() > max_cells:
            return lower, upper
        P, E1, E2, hw = P[keep], E1[keep], E2[keep], w[keep] / 2
        P = np.vstack([P + (s1 * E1 + s2 * E2) * hw[:, None] for s1 in (-1, 1) for s2 in (-1, 1)])
        E1, E2, w = np.tile(E1, (4, 1)), np.tile(E2, (4, 1)), np.tile(hw, 4)


def signed_distance_to(prim, x):
    """Signed distance of the world point x to a box, cylinder or ball (negative inside),
    the textbook formulas: q = |y| - half per axis (box), (rho - r, |z| - h/2) (cylinder);
    sd = |max(q, 0)| + min(max_i q_i, 0)."""
    y = prim.htm[:3, :3].T @ (np.asarray(x, float) - prim.htm[:3, 3])
    if isinstance(prim, Box):
        q = np.abs(y) - np.array([prim.width, prim.depth, prim.height]) / 2
    elif isinstance(prim, Cylinder):
        q = np.array([np.hypot(y[0], y[1]) - prim.radius, abs(y[2]) - prim.height / 2])
    else:
        return float(np.linalg.norm(y) - prim.radius)
    return float(np.linalg.norm(np.maximum(q, 0.0)) + min(q.max(), 0.0))


def ball_depth(pa, pb):
    """Closed-form depth of a pair with a ball: its radius minus the signed distance of its
    centre to the other primitive."""
    if isinstance(pa, Ball):
        return pa.radius - signed_distance_to(pb, pa.htm[:3, 3])
    return pb.radius - signed_distance_to(pa, pb.htm[:3, 3])


# --- random pairs -----------------------------------------------------------------------------

def _trn(v):
    T = np.eye(4)
    T[:3, 3] = v
    return T


def shallow_pair(ka, kb, rng, overlap):
    """A random pair moved into contact along its distance normal, then ``overlap`` further
    (its depth is then at most ``overlap``)."""
    a = random_primitive(ka, rng, random_pose(rng, np.zeros(3)))
    v = rng.standard_normal(3)
    b = random_primitive(kb, rng, random_pose(rng, v / np.linalg.norm(v)))
    r = ud.distance(a, b, tol=1e-12, max_iter=100_000)
    return a, b.moved(_trn((r.distance + overlap) * r.normal))


def deep_pair(ka, kb, rng):
    """A random pair whose centres are at most 0.15 m apart per axis, overlapping."""
    while True:
        a = random_primitive(ka, rng, random_pose(rng, np.zeros(3)))
        b = random_primitive(kb, rng, random_pose(rng, rng.uniform(-0.15, 0.15, 3)))
        if ud.distance(a, b).intersecting:
            return a, b


def _check_sound(a, b, r):
    """The reported depth is a translation that separates the pair: t along the normal,
    with this file's support functions, equals it; and the witness points are depth apart."""
    depth = -r.distance
    assert r.intersecting and depth >= 0.0
    assert translation(a, b, r.normal[None])[0][0] == pytest.approx(depth, abs=1e-12)
    assert r.normal @ (r.point_b - r.point_a) == pytest.approx(depth, abs=1e-12)
    return depth


# --- pairs with a ball: exact ---------------------------------------------------------------

BALL_KINDS = [("ball", "ball"), ("ball", "box"), ("box", "ball"), ("ball", "cyl"), ("cyl", "ball")]


@pytest.mark.parametrize("ka,kb", BALL_KINDS)
def test_ball_pairs_have_the_closed_form_depth(ka, kb):
    rng = np.random.default_rng(19)
    for i in range(30):
        if i < 20:
            a, b = shallow_pair(ka, kb, rng, 10 ** rng.uniform(-9, -2))
        else:
            a, b = deep_pair(ka, kb, rng)
        r = ud.distance(a, b)
        depth = _check_sound(a, b, r)
        truth = ball_depth(a, b)
        assert depth == pytest.approx(truth, abs=1e-12 + 1e-12 * truth), (i, depth, truth)
        assert r.gap == 0.0                                  # exact, and says so


def test_ball_5_8_um_over_a_box_edge_or_vertex_is_exact():
    """The issue's case: a ball 5.8 um over a box's edge read 1.52 mm (2.3 mm here before);
    both frames turned at random, the ball over an edge or a vertex of the box."""
    rng = np.random.default_rng(0)
    half = np.array([0.0155, 0.0287, 0.1228])
    for k in range(40):
        box = Box(random_pose(rng, rng.uniform(-0.1, 0.1, 3)), *(2 * half))
        s = rng.choice([-1.0, 1.0], 3)
        out = np.abs(rng.standard_normal(3)) * s          # into the vertex's octant
        corner = half * s
        if k % 2:                                         # over the edge along local z
            out[2], corner[2] = 0.0, rng.uniform(-half[2], half[2])
        out /= np.linalg.norm(out)
        H = random_pose(rng, box.htm[:3, :3] @ (corner + (0.0175 - 5.8e-6) * out) + box.htm[:3, 3])
        ball = Ball(H, 0.0175)
        for a, b in ((box, ball), (ball, box)):
            r = ud.distance(a, b)
            assert -r.distance == pytest.approx(5.8e-6, abs=1e-12), (k, -r.distance)
            assert abs(r.normal @ (box.htm[:3, :3] @ out)) == pytest.approx(1.0, abs=1e-9)


def test_ball_inside_a_cylinder_leaves_through_the_nearer_surface():
    cyl = Cylinder(np.eye(4), 0.1, 0.4)
    near_side = Ball(_trn([0.07, 0.0, 0.05]), 0.02)          # 3 cm from the side, 15 from a cap
    r = ud.distance(cyl, near_side)
    assert -r.distance == pytest.approx(0.02 + 0.03, abs=1e-12)
    assert np.allclose(r.normal, [-1.0, 0.0, 0.0], atol=1e-12)   # the cylinder moves away
    near_cap = Ball(_trn([0.0, 0.02, 0.18]), 0.01)           # 2 cm below the top cap
    r = ud.distance(near_cap, cyl)
    assert -r.distance == pytest.approx(0.01 + 0.02, abs=1e-12)
    assert np.allclose(r.normal, [0.0, 0.0, 1.0], atol=1e-12)


# --- pairs with a cylinder: a certified bracket ---------------------------------------------

CURVED_KINDS = [("cyl", "box"), ("box", "cyl"), ("cyl", "cyl")]


@pytest.mark.parametrize("ka,kb", CURVED_KINDS)
def test_shallow_curved_overlaps_are_accurate_and_never_optimistic(ka, kb):
    """Overlaps of 1 nm to 1 mm: the depth lies in the certified bracket, within 1 % or
    1 um of its lower end (before: up to 0.87 mm off for a 50 nm overlap)."""
    rng = np.random.default_rng(191)
    for i in range(14):
        overlap = 10 ** rng.uniform(-9, -3)
        a, b = shallow_pair(ka, kb, rng, overlap)
        r = ud.distance(a, b)
        depth = _check_sound(a, b, r)
        lower, upper = depth_bracket(a, b, hint=r.normal)
        assert depth >= lower - 1e-12, (i, depth, lower)      # never optimistic
        assert depth - lower <= 0.01 * depth + 1e-6, (i, depth, lower, upper, overlap)
        assert depth <= overlap + 1e-9                        # the construction's own bound


@pytest.mark.parametrize("ka,kb", CURVED_KINDS)
def test_deep_curved_overlaps_match_an_independent_search(ka, kb):
    """Deep overlaps: never optimistic, and no worse than the bracket's own search finds
    (no hint: its upper value is an independent search)."""
    rng = np.random.default_rng(192)
    for i in range(8):
        a, b = deep_pair(ka, kb, rng)
        r = ud.distance(a, b)
        depth = _check_sound(a, b, r)
        lower, upper = depth_bracket(a, b, target=1e-9)
        assert depth >= lower - 1e-12, (i, depth, lower)
        assert depth <= upper + 1e-9, (i, depth, upper)


@pytest.mark.parametrize("ka,kb", CURVED_KINDS)
def test_50_nm_curved_overlaps(ka, kb):
    """The issue's case: a cylinder pair overlapping by 50 nm read -1.544 mm (up to 0.36 mm
    here before). Pairs moved 50 nm past contact along their normal: that move back clears
    them, so the depth is at most 50 nm, and at least the certified lower bound."""
    rng = np.random.default_rng(50)
    for i in range(30):
        a, b = shallow_pair(ka, kb, rng, 5e-8)
        depth = _check_sound(a, b, ud.distance(a, b))
        assert depth <= 5e-8 + 2e-12, (i, depth)
        if i < 5:
            assert depth >= depth_bracket(a, b, hint=ud.distance(a, b).normal)[0] - 1e-12


def test_parallel_cylinders_50_nm_deep():
    """The issue's case: a cylinder pair overlapping by 50 nm read -1.544 mm. Side by side
    and offset along their axes, they leave sideways by exactly the overlap."""
    c1 = Cylinder(np.eye(4), 0.05, 0.4)
    c2 = Cylinder(_trn([0.09 - 5e-8, 0.0, 0.1]), 0.04, 0.3)
    for a, b, sign in ((c1, c2, -1.0), (c2, c1, 1.0)):
        r = ud.distance(a, b)
        assert -r.distance == pytest.approx(5e-8, abs=1e-12)
        assert np.allclose(r.normal, [sign, 0.0, 0.0], atol=1e-6)


# --- coal, where installed ----------------------------------------------------------------------

def test_agrees_with_coal_or_the_bracket_proves_coal_wrong():
    coal = pytest.importorskip("coal")

    def coal_depth(a, b):
        req = coal.DistanceRequest()
        req.enable_signed_distance = True
        req.gjk_tolerance = req.epa_tolerance = 1e-12
        tf = [coal.Transform3s(p.htm[:3, :3].copy(), p.htm[:3, 3].copy()) for p in (a, b)]
        return -coal.distance(coal_geometry(coal, a), tf[0], coal_geometry(coal, b), tf[1],
                              req, coal.DistanceResult())

    rng = np.random.default_rng(193)
    disagree = 0
    for ka, kb in BALL_KINDS[1:4] + CURVED_KINDS + [("box", "box")]:
        for i in range(10):
            a, b = shallow_pair(ka, kb, rng, 10 ** rng.uniform(-8, -3))
            depth = -ud.distance(a, b).distance
            theirs = coal_depth(a, b)
            if abs(depth - theirs) <= 1e-9:
                continue
            # they disagree: the certified bracket must side with the library
            assert (ka, kb) in CURVED_KINDS, (ka, kb, depth, theirs)
            lower, upper = depth_bracket(a, b, hint=ud.distance(a, b).normal)
            assert lower - 1e-12 <= depth <= lower + 1e-6
            assert theirs < lower - 1e-12 or theirs > depth, (ka, kb, depth, theirs, lower)
            disagree += 1
    assert disagree < 20
