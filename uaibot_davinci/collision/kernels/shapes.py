"""The primitive types in the kernels: each type's formulas and the dispatch on its code.

Per primitive type (codes in ``collision/types.py``), in its local frame, with the packed
``half`` (3,) (box (w/2, d/2, h/2), cylinder (r, r, h/2), ball (r, r, r), capsule
(r, r, h/2)), these functions
sit together: its Euclidean projection, the Jacobian of that projection, its (centred)
support function ``h(n) = max_{x in P} n . x``, a support point and its Jacobian, the signed
distance of a point and its exact world AABB half extents. The dispatchers ``project``,
``project_jac``, ``support``, ``support_point``, ``support_jac``, ``signed_distance`` and
``extent`` select them by type code; the rest of the kernels call only those.
"""

# CHECKLIST: to add a primitive type, touch every one of these places (the capsule did):
#   1. collision/types.py: its row in PRIMITIVE_TYPES (code = the next integer, shape_name,
#      class name, the meaning of its packed half (3,)) and a code constant (CAPSULE = 3).
#   2. collision/primitives.py: its class, a subclass of Primitive with ``kind`` and
#      ``shape_name`` (checked against the registry when defined), a constructor that
#      validates its sizes and sets ``_half``, its size properties, ``from_packed``,
#      ``bounding_radii``, ``moved`` and ``_size_text``. pack(), to_objects(),
#      PrimitiveArrays.bounding_radii(), _checks.py and every isinstance(x, Primitive) take
#      it from there.
#   3. this file: _NAME_project, _NAME_project_jac, _NAME_support, _NAME_support_point,
#      _NAME_support_jac, _NAME_signed_distance, _NAME_extent (next to the other types, same
#      signatures: tuples in, tuples out), and a branch for its code in each dispatcher:
#      project, project_jac, support, support_point, support_jac, signed_distance, extent,
#      has_kink, is_polytope, bounding_radius (a code without a branch raises ValueError).
#   4. kernels/penetration.py: nothing, unless the type's faces are not normal to its frame
#      axes (a prism, say: add its face normals to _sat_candidate) or it has a closed-form
#      depth worth a branch in penetration (the ball has one).
#   5. collision/__init__.py and uaibot_davinci/__init__.py: export the class.
#   6. robots/kernels/motion.py: ball_radius (a bounding ball per type; shapes.bounding_radius
#      is the same) and snap_normal (the axes a witness normal may be snapped to: a box's
#      three, a cylinder's own; a type left out is not snapped, which is safe);
#      robots/engine_tables.py: ball_radii (numpy; PrimitiveArrays.bounding_radii is the
#      same); robots/manipulator.py: primitive_from_dict (the model files' "type" names);
#      planning/kernels.py: _point_gap (the overlap pre-check's point distance).
#   7. render/shapes.py: one register_shape(ShapeDrawing(...)) entry keyed on shape_name
#      (the page's scale and its three.js geometry).
#   8. interop.py: the conversion to and from UAIBot's objects (a type UAIBot lacks:
#      refuse it, or approximate it, with a message).
#   9. tests: tests/collision/test_primitive_registry.py runs over every registered type by itself;
#      accuracy tests of its formulas against an independent truth (a closed-form
#      projection, brute-force or SOCP distances, witnesses on the surfaces, depth never
#      optimistic, AABB holds it: tests/collision/test_capsule.py for the capsule).

from __future__ import annotations

import math

from ..._numba import njit
from ..types import BALL, BOX, CAPSULE, CYLINDER
from .algebra import TINY, sign

#: The message of a dispatcher given a code no type has (never a silent fallback).
UNKNOWN = "unknown primitive type code"


# --- box: clip each local coordinate to [-half, half] -----------------------------------------

@njit(internal=True)
def _box_project(h, x):
    """Closest point of the box to local ``x`` (tuples of 3)."""
    return (min(max(x[0], -h[0]), h[0]), min(max(x[1], -h[1]), h[1]),
            min(max(x[2], -h[2]), h[2]))


@njit(internal=True)
def _box_project_jac(h, x):
    """:func:`_box_project` and its Jacobian ``J[3 i + j] = d out_i / d x_j`` (diagonal: 1
    on the coordinates strictly inside their slab, 0 on the clipped ones)."""
    d0 = 1.0 if -h[0] < x[0] < h[0] else 0.0
    d1 = 1.0 if -h[1] < x[1] < h[1] else 0.0
    d2 = 1.0 if -h[2] < x[2] < h[2] else 0.0
    return _box_project(h, x), (d0, 0.0, 0.0, 0.0, d1, 0.0, 0.0, 0.0, d2)


@njit(internal=True)
def _box_support(h, n):
    """``max_{x in box} n . x = sum_i half_i |n_i|``."""
    return h[0] * abs(n[0]) + h[1] * abs(n[1]) + h[2] * abs(n[2])


@njit(internal=True)
def _box_support_point(h, n):
    """A point of the box where ``n . x`` is largest: ``half_i sign(n_i)`` (the centre of
    the face or edge where n has zero components)."""
    return (h[0] * sign(n[0]), h[1] * sign(n[1]), h[2] * sign(n[2]))


@njit(internal=True)
def _box_support_jac(h, n):
    """Jacobian of :func:`_box_support_point` in n: zero (the point is piecewise constant;
    its jumps, where some n_i = 0, are the support function's kinks)."""
    return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@njit(internal=True)
def _box_signed_distance(h, x):
    """Signed distance of the local point ``x`` to the box (negative inside) and the outward
    unit normal at the box's nearest boundary point. Outside: ``|x - P(x)|``; inside: minus
    the smallest margin ``half_i - |x_i|`` (the nearest face), exact."""
    p = _box_project(h, x)
    d = (x[0] - p[0], x[1] - p[1], x[2] - p[2])
    length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if length > 0.0:
        return length, (d[0] / length, d[1] / length, d[2] / length)
    i = 0
    margin = h[0] - abs(x[0])
    for k in (1, 2):
        if h[k] - abs(x[k]) < margin:
            i, margin = k, h[k] - abs(x[k])
    s = -1.0 if x[i] < 0.0 else 1.0
    return -margin, (s if i == 0 else 0.0, s if i == 1 else 0.0, s if i == 2 else 0.0)


@njit(internal=True)
def _box_extent(h, R):
    """World AABB half extents of the box with world rotation ``R`` (9-tuple): along world
    axis i the support function in the local direction R^T e_i (row i of R)."""
    return (h[0] * abs(R[0]) + h[1] * abs(R[1]) + h[2] * abs(R[2]),
            h[0] * abs(R[3]) + h[1] * abs(R[4]) + h[2] * abs(R[5]),
            h[0] * abs(R[6]) + h[1] * abs(R[7]) + h[2] * abs(R[8]))


# --- cylinder (axis local z): scale the radial part to the radius, clip z --------------------

@njit(internal=True)
def _cylinder_project(h, x):
    """Closest point of the cylinder to local ``x``. A point on the axis has a zero radial
    part and keeps it (no 0/0)."""
    r = h[0]
    rho2 = x[0] * x[0] + x[1] * x[1]
    s = r / math.sqrt(rho2) if rho2 > r * r else 1.0
    return x[0] * s, x[1] * s, min(max(x[2], -h[2]), h[2])


@njit(internal=True)
def _cylinder_project_jac(h, x):
    """:func:`_cylinder_project` and its Jacobian: radially ``(r / rho)(I - x x^T / rho^2)``
    outside the radius, I inside; 1 or 0 along z."""
    r = h[0]
    rho2 = x[0] * x[0] + x[1] * x[1]
    z = min(max(x[2], -h[2]), h[2])
    dz = 1.0 if -h[2] < x[2] < h[2] else 0.0
    if rho2 > r * r:
        s = r / math.sqrt(rho2)
        j01 = -s * x[0] * x[1] / rho2
        j10 = -s * x[1] * x[0] / rho2
        return ((x[0] * s, x[1] * s, z),
                (-s * x[0] * x[0] / rho2 + s, j01, 0.0,
                 j10, -s * x[1] * x[1] / rho2 + s, 0.0,
                 0.0, 0.0, dz))
    return (x[0], x[1], z), (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, dz)


@njit(internal=True)
def _cylinder_support(h, n):
    """``r ||(n_x, n_y)|| + (h/2) |n_z|``."""
    return h[0] * math.sqrt(n[0] * n[0] + n[1] * n[1]) + h[2] * abs(n[2])


@njit(internal=True)
def _cylinder_support_point(h, n):
    """A point of the cylinder where ``n . x`` is largest: the rim point along the radial
    part of n (the axis when n has none), on the cap n points to (mid-height if n_z = 0)."""
    rho = math.sqrt(n[0] * n[0] + n[1] * n[1])
    s = h[0] / rho if rho > 0.0 else 0.0
    return (n[0] * s, n[1] * s, h[2] * sign(n[2]))


@njit(internal=True)
def _cylinder_support_jac(h, n):
    """Jacobian of :func:`_cylinder_support_point` in n: the rim point turns with the radial
    part m = n_xy / |n_xy|, ``(r / |n_xy|) (I - m m^T)`` on the local xy block, zero along
    z (the cap it is on changes only at n_z = 0, a kink); zero on the axis (a kink)."""
    rho = math.sqrt(n[0] * n[0] + n[1] * n[1])
    if rho <= TINY:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    s = h[0] / rho
    m0, m1 = n[0] / rho, n[1] / rho
    return (s * (1.0 - m0 * m0), -s * m0 * m1, 0.0,
            -s * m0 * m1, s * (1.0 - m1 * m1), 0.0,
            0.0, 0.0, 0.0)


@njit(internal=True)
def _cylinder_signed_distance(h, x):
    """Signed distance of the local point ``x`` to the cylinder (negative inside) and the
    outward unit normal at its nearest boundary point. Outside: ``|x - P(x)|``; inside:
    minus the smaller of the margins to the side, ``r - |x_xy|``, and to the nearer cap,
    ``h/2 - |x_z|``, exact (a point on the axis leaves the side along local x)."""
    p = _cylinder_project(h, x)
    d = (x[0] - p[0], x[1] - p[1], x[2] - p[2])
    length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if length > 0.0:
        return length, (d[0] / length, d[1] / length, d[2] / length)
    rho = math.sqrt(x[0] * x[0] + x[1] * x[1])
    side, cap = h[0] - rho, h[2] - abs(x[2])
    if side < cap:
        if rho > 0.0:
            return -side, (x[0] / rho, x[1] / rho, 0.0)
        return -side, (1.0, 0.0, 0.0)
    return -cap, (0.0, 0.0, -1.0 if x[2] < 0.0 else 1.0)


@njit(internal=True)
def _cylinder_extent(h, R):
    """World AABB half extents: ``r sqrt(R_i0^2 + R_i1^2) + (h/2) |R_i2|`` along axis i."""
    return (h[0] * math.sqrt(R[0] * R[0] + R[1] * R[1]) + h[2] * abs(R[2]),
            h[0] * math.sqrt(R[3] * R[3] + R[4] * R[4]) + h[2] * abs(R[5]),
            h[0] * math.sqrt(R[6] * R[6] + R[7] * R[7]) + h[2] * abs(R[8]))


# --- ball: scale the centre-to-point vector to the radius ------------------------------------

@njit(internal=True)
def _ball_project(h, x):
    """Closest point of the ball to local ``x`` (the centre projects to itself)."""
    r = h[0]
    rho2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    s = r / math.sqrt(rho2) if rho2 > r * r else 1.0
    return x[0] * s, x[1] * s, x[2] * s


@njit(internal=True)
def _ball_project_jac(h, x):
    """:func:`_ball_project` and its Jacobian ``(r / rho)(I - x x^T / rho^2)`` outside, I
    inside."""
    r = h[0]
    rho2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    if rho2 > r * r:
        s = r / math.sqrt(rho2)
        a0, a1, a2 = -s * x[0], -s * x[1], -s * x[2]
        return ((x[0] * s, x[1] * s, x[2] * s),
                (a0 * x[0] / rho2 + s, a0 * x[1] / rho2, a0 * x[2] / rho2,
                 a1 * x[0] / rho2, a1 * x[1] / rho2 + s, a1 * x[2] / rho2,
                 a2 * x[0] / rho2, a2 * x[1] / rho2, a2 * x[2] / rho2 + s))
    return (x[0], x[1], x[2]), (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@njit(internal=True)
def _ball_support(h, n):
    """``r ||n||``."""
    return h[0] * math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])


@njit(internal=True)
def _ball_support_point(h, n):
    """The point of the ball where ``n . x`` is largest: ``r n / |n|``."""
    rho = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    s = h[0] / rho if rho > 0.0 else 0.0
    return (n[0] * s, n[1] * s, n[2] * s)


@njit(internal=True)
def _ball_support_jac(h, n):
    """Jacobian of :func:`_ball_support_point` in n: ``(r / |n|) (I - m m^T)``, m = n / |n|."""
    rho = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    if rho <= TINY:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    s = h[0] / rho
    m0, m1, m2 = n[0] / rho, n[1] / rho, n[2] / rho
    return (s * (1.0 - m0 * m0), -s * m0 * m1, -s * m0 * m2,
            -s * m1 * m0, s * (1.0 - m1 * m1), -s * m1 * m2,
            -s * m2 * m0, -s * m2 * m1, s * (1.0 - m2 * m2))


@njit(internal=True)
def _ball_signed_distance(h, x):
    """Signed distance of the local point ``x`` to the ball, ``|x| - r``, and the outward
    unit normal ``x / |x|`` (local z for the centre)."""
    rho = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    if rho > 0.0:
        return rho - h[0], (x[0] / rho, x[1] / rho, x[2] / rho)
    return -h[0], (0.0, 0.0, 1.0)


@njit(internal=True)
def _ball_extent(h, R):
    """World AABB half extents: the radius along every axis."""
    return h[0], h[0], h[0]


# --- capsule (axis local z): the points within r of the segment z in [-h/2, h/2] -------------

@njit(internal=True)
def _capsule_project(h, x):
    """Closest point of the capsule to local ``x``: the closest point s of the segment (z
    clipped to [-h/2, h/2]), then the ball of radius r about s (a point within r of the
    segment projects to itself)."""
    r = h[0]
    s = min(max(x[2], -h[2]), h[2])
    d0, d1, d2 = x[0], x[1], x[2] - s
    rho2 = d0 * d0 + d1 * d1 + d2 * d2
    if rho2 > r * r:
        k = r / math.sqrt(rho2)
        return d0 * k, d1 * k, s + d2 * k
    return x[0], x[1], x[2]


@njit(internal=True)
def _capsule_project_jac(h, x):
    """:func:`_capsule_project` and its Jacobian: with d = x - s e_z (s the clipped z, ds/dz
    = 1 inside the segment's span, else 0), ``J = dz e_z e_z^T + B (I - dz e_z e_z^T)``,
    B = (r / rho)(I - d d^T / rho^2) the ball's; I within r of the segment."""
    r = h[0]
    s = min(max(x[2], -h[2]), h[2])
    dz = 1.0 if -h[2] < x[2] < h[2] else 0.0
    d0, d1, d2 = x[0], x[1], x[2] - s
    rho2 = d0 * d0 + d1 * d1 + d2 * d2
    if rho2 > r * r:
        k = r / math.sqrt(rho2)
        a0, a1, a2 = -k * d0 / rho2, -k * d1 / rho2, -k * d2 / rho2
        c = 1.0 - dz                              # column 2 of B survives off the span only
        return ((d0 * k, d1 * k, s + d2 * k),
                (a0 * d0 + k, a0 * d1, c * a0 * d2,
                 a1 * d0, a1 * d1 + k, c * a1 * d2,
                 a2 * d0, a2 * d1, c * (a2 * d2 + k) + dz))
    return (x[0], x[1], x[2]), (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@njit(internal=True)
def _capsule_support(h, n):
    """``r ||n|| + (h/2) |n_z|`` (the segment's support plus the ball's)."""
    return h[0] * math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) + h[2] * abs(n[2])


@njit(internal=True)
def _capsule_support_point(h, n):
    """A point of the capsule where ``n . x`` is largest: ``r n / |n|`` on the end sphere n
    points to (the segment's middle if n_z = 0)."""
    rho = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    s = h[0] / rho if rho > 0.0 else 0.0
    return (n[0] * s, n[1] * s, n[2] * s + h[2] * sign(n[2]))


@njit(internal=True)
def _capsule_support_jac(h, n):
    """Jacobian of :func:`_capsule_support_point` in n: the ball's, ``(r / |n|)(I - m m^T)``
    (the end it is on changes only at n_z = 0, a kink)."""
    return _ball_support_jac(h, n)


@njit(internal=True)
def _capsule_signed_distance(h, x):
    """Signed distance of the local point ``x`` to the capsule, ``|x - s| - r`` with s the
    closest point of its segment, and the outward unit normal ``(x - s) / |x - s|`` (local x
    for a point on the segment), exact."""
    s = min(max(x[2], -h[2]), h[2])
    d0, d1, d2 = x[0], x[1], x[2] - s
    rho = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if rho > 0.0:
        return rho - h[0], (d0 / rho, d1 / rho, d2 / rho)
    return -h[0], (1.0, 0.0, 0.0)


@njit(internal=True)
def _capsule_extent(h, R):
    """World AABB half extents: ``r + (h/2) |R_i2|`` along axis i (the segment's extent plus
    the radius)."""
    return h[0] + h[2] * abs(R[2]), h[0] + h[2] * abs(R[5]), h[0] + h[2] * abs(R[8])


# --- dispatch on the type code ----------------------------------------------------------------

@njit
def project(kind, h, x):
    """Closest point of primitive (``kind``, ``h``) to the local point ``x`` (tuples)."""
    if kind == BOX:
        return _box_project(h, x)
    if kind == CYLINDER:
        return _cylinder_project(h, x)
    if kind == BALL:
        return _ball_project(h, x)
    if kind == CAPSULE:
        return _capsule_project(h, x)
    raise ValueError(UNKNOWN)


@njit(inline="always")
def project_jac(kind, h, x):
    """:func:`project` and its Jacobian (9-tuple, ``J[3 i + j] = d out_i / d x_j``)."""
    if kind == BOX:
        return _box_project_jac(h, x)
    if kind == CYLINDER:
        return _cylinder_project_jac(h, x)
    if kind == BALL:
        return _ball_project_jac(h, x)
    if kind == CAPSULE:
        return _capsule_project_jac(h, x)
    raise ValueError(UNKNOWN)


@njit(internal=True)
def support(kind, h, n):
    """Centred support function ``max_{x in P} n . x`` for a local direction ``n``."""
    if kind == BOX:
        return _box_support(h, n)
    if kind == CYLINDER:
        return _cylinder_support(h, n)
    if kind == BALL:
        return _ball_support(h, n)
    if kind == CAPSULE:
        return _capsule_support(h, n)
    raise ValueError(UNKNOWN)


@njit(inline="always")
def support_point(kind, h, n):
    """A point of primitive (``kind``, ``h``) where ``n . x`` is largest (local, tuples)."""
    if kind == BOX:
        return _box_support_point(h, n)
    if kind == CYLINDER:
        return _cylinder_support_point(h, n)
    if kind == BALL:
        return _ball_support_point(h, n)
    if kind == CAPSULE:
        return _capsule_support_point(h, n)
    raise ValueError(UNKNOWN)


@njit(internal=True)
def support_jac(kind, h, n):
    """Jacobian (9-tuple) of :func:`support_point` in the local direction ``n``: the
    Hessian of the support function, where it is smooth."""
    if kind == BOX:
        return _box_support_jac(h, n)
    if kind == CYLINDER:
        return _cylinder_support_jac(h, n)
    if kind == BALL:
        return _ball_support_jac(h, n)
    if kind == CAPSULE:
        return _capsule_support_jac(h, n)
    raise ValueError(UNKNOWN)


@njit
def signed_distance(kind, h, x):
    """Signed distance (negative inside) of the local point ``x`` to primitive (``kind``,
    ``h``) and the outward unit normal at its nearest boundary point, both exact."""
    if kind == BOX:
        return _box_signed_distance(h, x)
    if kind == CYLINDER:
        return _cylinder_signed_distance(h, x)
    if kind == BALL:
        return _ball_signed_distance(h, x)
    if kind == CAPSULE:
        return _capsule_signed_distance(h, x)
    raise ValueError(UNKNOWN)


@njit(internal=True)
def extent(kind, h, R):
    """Exact world AABB half extents of a primitive with world rotation ``R`` (9-tuple)."""
    if kind == BOX:
        return _box_extent(h, R)
    if kind == CYLINDER:
        return _cylinder_extent(h, R)
    if kind == BALL:
        return _ball_extent(h, R)
    if kind == CAPSULE:
        return _capsule_extent(h, R)
    raise ValueError(UNKNOWN)


# --- per-type properties the other kernels read -----------------------------------------------

@njit(inline="always")
def has_kink(kind, ax):
    """True when the support function of the type ``kind`` has a kink on the great circle of
    the directions orthogonal to its local axis ``ax`` (0, 1, 2): there its support point
    jumps (a box's faces normal to each axis, a cylinder's caps, a capsule's end spheres).
    The penetration search follows those circles (``penetration.py``)."""
    if kind == BOX:
        return True
    if kind == CYLINDER:
        return ax == 2
    if kind == CAPSULE:
        return ax == 2
    if kind == BALL:
        return False
    raise ValueError(UNKNOWN)


@njit(inline="always")
def is_polytope(kind):
    """True for a type whose faces are normal to its frame axes (a box): for two of them the
    separating-axis candidates (the axes and their cross products) give the exact depth."""
    if kind == BOX:
        return True
    if kind == CYLINDER or kind == BALL or kind == CAPSULE:
        return False
    raise ValueError(UNKNOWN)


@njit
def bounding_radius(kind, h):
    """Radius of the ball about a primitive's centre that holds it (packed half sizes h)."""
    if kind == BOX:
        return math.sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2])
    if kind == CYLINDER:
        return math.sqrt(h[0] * h[0] + h[2] * h[2])
    if kind == BALL:
        return h[0]
    if kind == CAPSULE:
        return h[0] + h[2]
    raise ValueError(UNKNOWN)
