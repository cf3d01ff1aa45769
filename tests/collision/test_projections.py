"""Projections and bounding boxes of collision primitives, against cvxopt as independent truth.

The projection of p onto a primitive is ``argmin ||x - p||^2`` s.t. x in the primitive: a QP
with linear constraints for a box and with second-order-cone constraints for a cylinder or a
ball, solved here by cvxopt's interior-point ``coneqp``. The extreme point of a primitive
along a world axis (for the AABB tightness) is an LP/SOCP solved with ``conelp``.
"""

import numpy as np
import pytest
from _geometry import rand_rot

from cvxopt import matrix, solvers

from uaibot_davinci.collision import (
    BALL, BOX, CYLINDER, Ball, Box, Cylinder, PrimitiveArrays, aabb, aabb_distance,
    aabb_distance_matrix, distance_pairs, pack, project)

def solve(fn, *args):
    """cvxopt call with the tightest tolerance that converges (interior-point methods can
    stall or break down numerically when asked for more than the arithmetic allows)."""
    for tol in (1e-11, 1e-10, 1e-9, 1e-8):
        opts = dict(show_progress=False, abstol=tol, reltol=tol, feastol=tol, maxiters=200)
        try:
            sol = fn(*args, options=opts)
        except (ValueError, ArithmeticError):
            continue
        if sol["status"] == "optimal":
            return np.array(sol["x"]).ravel()
    raise AssertionError("cvxopt did not converge")


def htm(rot, pos):
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = pos
    return out


def rand_prim(rng, kind=None):
    kind = rng.integers(3) if kind is None else kind
    t = htm(rand_rot(rng), rng.uniform(-1, 1, 3))
    if kind == BOX:
        return Box(t, *rng.uniform(0.02, 0.5, 3))
    if kind == CYLINDER:
        return Cylinder(t, rng.uniform(0.01, 0.3), rng.uniform(0.02, 0.6))
    return Ball(t, rng.uniform(0.01, 0.3))


def cone_constraints(prim):
    """cvxopt (G, h, dims) with ``h - G x`` in the cone  <=>  x in ``prim`` (world x)."""
    rot, c = prim.htm[:3, :3], prim.htm[:3, 3]
    if isinstance(prim, Box):
        g = np.vstack((rot.T, -rot.T))
        h = np.concatenate((prim.half + rot.T @ c, prim.half - rot.T @ c))
        return g, h, {"l": 6, "q": [], "s": []}
    if isinstance(prim, Cylinder):
        hz = prim.height / 2
        gl = np.vstack((rot.T[2:3], -rot.T[2:3]))
        hl = np.array([hz + rot.T[2] @ c, hz - rot.T[2] @ c])
        gq = np.vstack((np.zeros((1, 3)), -rot.T[:2]))          # (r, R01^T (x - c)) in SOC
        hq = np.concatenate(([prim.radius], -rot.T[:2] @ c))
        return np.vstack((gl, gq)), np.concatenate((hl, hq)), {"l": 2, "q": [3], "s": []}
    gq = np.vstack((np.zeros((1, 3)), -np.eye(3)))
    hq = np.concatenate(([prim.radius], -c))
    return gq, hq, {"l": 0, "q": [4], "s": []}


def cvx_project(prim, p):
    g, h, dims = cone_constraints(prim)
    return solve(solvers.coneqp, matrix(2.0 * np.eye(3)), matrix(-2.0 * p), matrix(g),
                 matrix(h), dims)


def cvx_extreme(prim, direction):
    """max direction . x over prim (an LP / SOCP)."""
    g, h, dims = cone_constraints(prim)
    x = solve(solvers.conelp, matrix(-np.asarray(direction, float)), matrix(g), matrix(h), dims)
    return float(direction @ x)


def local_points(rng, prim, n):
    """Test points in the primitive's local frame: inside, outside, on the surface, on the
    cylinder axis, at the centre, far away."""
    h = prim.half
    pts = [rng.uniform(-3, 3, (n, 3)) * h,                 # mixed inside / outside
           rng.uniform(-0.9, 0.9, (n // 4, 3)) * h * (0.5 if not isinstance(prim, Box) else 1),
           rng.standard_normal((n // 4, 3)) * 5.0,         # far away
           np.zeros((1, 3))]                               # the centre
    if isinstance(prim, Cylinder):
        z = rng.uniform(-3, 3, (n // 4, 1)) * h[2]
        pts.append(np.hstack((np.zeros_like(z), np.zeros_like(z), z)))   # on the axis
    return np.vstack(pts)


@pytest.mark.parametrize("kind", [BOX, CYLINDER, BALL])
def test_project_matches_convex_program(kind):
    rng = np.random.default_rng(100 + kind)
    worst = 0.0
    for _ in range(6):
        prim = rand_prim(rng, kind)
        loc = local_points(rng, prim, 24)
        pts = prim.htm[:3, 3] + loc @ prim.htm[:3, :3].T
        arr = pack([prim] * len(pts))
        got = project(arr, pts)
        assert got.shape == pts.shape and np.all(np.isfinite(got))
        for p, x in zip(pts, got):
            worst = max(worst, np.linalg.norm(x - cvx_project(prim, p)))
        # the user method gives the same answer, and keeps the (3,) shape
        assert np.allclose(prim.project(pts), got, atol=1e-15)
        assert prim.project(pts[0]).shape == (3,)
    assert worst < 1e-7


def test_project_mixed_types_row_wise():
    rng = np.random.default_rng(7)
    prims = [rand_prim(rng, i % 3) for i in range(30)]
    pts = np.array([p.htm[:3, 3] + rng.uniform(-0.6, 0.6, 3) for p in prims])
    got = project(pack(prims), pts)
    for prim, p, x in zip(prims, pts, got):
        assert np.allclose(x, cvx_project(prim, p), atol=1e-7)


def test_inside_points_project_to_themselves():
    rng = np.random.default_rng(3)
    for kind in (BOX, CYLINDER, BALL):
        prim = rand_prim(rng, kind)
        h = prim.half
        loc = rng.uniform(-1, 1, (200, 3)) * h
        if kind == CYLINDER:
            loc = loc[np.hypot(loc[:, 0], loc[:, 1]) <= h[0]]
        if kind == BALL:
            loc = loc[np.linalg.norm(loc, axis=1) <= h[0]]
        pts = prim.htm[:3, 3] + loc @ prim.htm[:3, :3].T
        assert np.allclose(prim.project(pts), pts, atol=1e-14)


def test_cylinder_axis_points_are_finite_and_exact():
    cyl = Cylinder(htm(np.eye(3), [0.1, 0.2, 0.3]), radius=0.05, height=0.4)
    pts = np.array([[0.1, 0.2, 0.3], [0.1, 0.2, 0.9], [0.1, 0.2, -1.0], [0.1, 0.2, 0.45]])
    got = cyl.project(pts)
    assert np.all(np.isfinite(got))
    assert np.allclose(got, [[0.1, 0.2, 0.3], [0.1, 0.2, 0.5], [0.1, 0.2, 0.1], [0.1, 0.2, 0.45]])
    # the ball's centre too
    ball = Ball(htm(np.eye(3), [1.0, 0.0, 0.0]), 0.2)
    assert np.allclose(ball.project([1.0, 0.0, 0.0]), [1.0, 0.0, 0.0])


def test_project_validates_inputs():
    arr = pack([Box(width=1.0, depth=1.0, height=1.0), Ball(radius=1.0)])
    with pytest.raises(ValueError, match=r"points must have shape \(2, 3\)"):
        project(arr, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        project(arr, np.full((2, 3), np.nan))
    with pytest.raises(TypeError, match="PrimitiveArrays"):
        project([Box(width=1.0, depth=1.0, height=1.0), Ball(radius=1.0)], np.zeros((2, 3)))
    bad = PrimitiveArrays(np.array([5]), np.eye(3)[None], np.zeros((1, 3)), np.ones((1, 3)))
    with pytest.raises(ValueError, match="type codes"):
        project(bad, np.zeros((1, 3)))
    bad = PrimitiveArrays(np.array([0]), np.eye(3), np.zeros((1, 3)), np.ones((1, 3)))
    with pytest.raises(ValueError, match=r"rot must have shape \(1, 3, 3\)"):
        project(bad, np.zeros((1, 3)))
    with pytest.raises(ValueError, match="points"):
        Box(width=1.0, depth=1.0, height=1.0).project(np.zeros((2, 2)))


# --- axis-aligned bounding boxes ---------------------------------------------------------------

def surface_samples(rng, prim, n):
    """Points on / in the primitive, world frame (local samples mapped by htm)."""
    h = prim.half
    if isinstance(prim, Box):
        loc = rng.uniform(-1, 1, (n, 3)) * h
        ax = rng.integers(3, size=n)
        loc[np.arange(n), ax] = np.sign(rng.standard_normal(n)) * h[ax]
    elif isinstance(prim, Cylinder):
        a = rng.uniform(0, 2 * np.pi, n)
        rad = h[0] * np.sqrt(rng.uniform(0, 1, n))
        rad[: n // 2] = h[0]
        z = rng.uniform(-1, 1, n) * h[2]
        z[n // 2:] = np.sign(z[n // 2:]) * h[2]
        loc = np.stack((rad * np.cos(a), rad * np.sin(a), z), axis=1)
    else:
        v = rng.standard_normal((n, 3))
        loc = v / np.linalg.norm(v, axis=1, keepdims=True) * h[0]
    return prim.htm[:3, 3] + loc @ prim.htm[:3, :3].T


def test_aabb_contains_samples_and_is_tight():
    rng = np.random.default_rng(11)
    prims = [rand_prim(rng, i % 3) for i in range(24)]
    lo, hi = aabb(pack(prims))
    assert lo.shape == hi.shape == (24, 3)
    for i, prim in enumerate(prims):
        pts = surface_samples(rng, prim, 2000)
        assert np.all(pts >= lo[i] - 1e-12) and np.all(pts <= hi[i] + 1e-12)
        # tight: the exact extreme points along +-x, +-y, +-z (convex programs) touch it
        for ax in range(3):
            e = np.eye(3)[ax]
            assert cvx_extreme(prim, e) == pytest.approx(hi[i, ax], abs=1e-7)
            assert -cvx_extreme(prim, -e) == pytest.approx(lo[i, ax], abs=1e-7)
        plo, phi = prim.aabb()
        assert np.allclose(plo, lo[i]) and np.allclose(phi, hi[i])


def test_aabb_cylinder_formula():
    rng = np.random.default_rng(5)
    cyl = Cylinder(htm(rand_rot(rng), [0.3, -0.2, 0.1]), radius=0.07, height=0.5)
    rot = cyl.htm[:3, :3]
    ext = 0.07 * np.sqrt(1 - rot[:, 2] ** 2) + 0.25 * np.abs(rot[:, 2])
    lo, hi = cyl.aabb()
    assert np.allclose(hi - cyl.center, ext) and np.allclose(cyl.center - lo, ext)


def test_aabb_distance_is_a_lower_bound_and_matrix_agrees():
    rng = np.random.default_rng(21)
    pa = [rand_prim(rng) for _ in range(40)]
    pb = [rand_prim(rng) for _ in range(40)]
    a, b = pack(pa), pack(pb)
    lo_a, hi_a = aabb(a)
    lo_b, hi_b = aabb(b)
    d_box = aabb_distance(lo_a, hi_a, lo_b, hi_b)
    exact = distance_pairs(a, b).dist
    assert np.all(d_box <= exact + 1e-9)
    assert np.any(d_box > 0)
    mat = aabb_distance_matrix(lo_a, hi_a, lo_b, hi_b)
    assert mat.shape == (40, 40)
    assert np.allclose(np.diag(mat), d_box)
    i, j = 3, 17
    assert mat[i, j] == pytest.approx(aabb_distance(lo_a[i], hi_a[i], lo_b[j], hi_b[j])[0])


def test_aabb_distance_simple_cases():
    lo = np.zeros((1, 3))
    hi = np.ones((1, 3))
    assert aabb_distance(lo, hi, lo + 0.5, hi + 0.5)[0] == 0.0                  # overlap
    assert aabb_distance(lo, hi, lo + [3, 0, 0], hi + [3, 0, 0])[0] == pytest.approx(2.0)
    assert aabb_distance(lo, hi, lo + [2, 3, 0], hi + [2, 3, 0])[0] == pytest.approx(np.sqrt(5))
    with pytest.raises(ValueError, match="hi_a"):
        aabb_distance(lo, hi[:, :2], lo, hi)
    with pytest.raises(ValueError, match=">="):
        aabb_distance(hi, lo, lo, hi)
