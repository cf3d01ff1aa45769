"""The primitive-type registry: one list of the types, classes that match it, kernels that
refuse a code no type has (never a silent fallback to some type)."""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.collision import kernels, primitive_class
from uaibot_davinci.collision.types import N_TYPES, PRIMITIVE_TYPES, SHAPE_NAMES, TYPE_NAMES


def _example(code):
    cls = primitive_class(code)
    rng = np.random.default_rng(code)
    half = rng.uniform(0.05, 0.3, 3)
    # a packed half that the class itself produces (its own constructor's invariants)
    obj = cls.from_packed(np.eye(4), half)
    return cls.from_packed(ud.spatial.trn([0.1, -0.2, 0.3]) @ ud.spatial.rotx(0.4), obj.half)


def test_every_registered_type_has_its_class():
    assert N_TYPES == len(PRIMITIVE_TYPES) == len(TYPE_NAMES) == len(SHAPE_NAMES)
    for t in PRIMITIVE_TYPES:
        cls = primitive_class(t.code)
        assert cls.__name__ == t.class_name and cls.shape_name == t.shape_name
        assert cls.kind == t.code and issubclass(cls, ud.Primitive)
        assert getattr(ud, t.class_name) is cls          # exported at the top level
    with pytest.raises(ValueError, match="code"):
        primitive_class(N_TYPES)


def test_packing_round_trips_through_the_registry():
    objs = [_example(c) for c in range(N_TYPES)]
    assert all(isinstance(o, ud.Primitive) for o in objs)
    arr = ud.pack(objs)
    back = arr.to_objects()
    assert [type(o) for o in back] == [type(o) for o in objs]
    for a, b in zip(objs, back):
        np.testing.assert_allclose(a.half, b.half, atol=1e-15)
        np.testing.assert_allclose(a.htm, b.htm, atol=1e-15)
    with pytest.raises(TypeError, match="Primitive"):
        ud.pack([objs[0], "box"])


def test_bounding_radii_hold_the_primitive():
    # the farthest point of a primitive from its centre: project far points from many
    # directions (a convex set's farthest point is where some far point projects)
    rng = np.random.default_rng(3)
    dirs = rng.standard_normal((4000, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    for code in range(N_TYPES):
        obj = _example(code)
        r = ud.pack([obj]).bounding_radii()[0]
        far = obj.project(obj.center + 1e3 * dirs)
        reach = np.linalg.norm(far - obj.center, axis=1).max()
        assert reach <= r + 1e-12 and reach >= r * (1 - 1e-3)
        # the kernels' own (for the compiled broad phase) is the same radius
        assert kernels.bounding_radius(code, tuple(obj.half)) == pytest.approx(r, abs=1e-15)


@pytest.mark.parametrize("code", [-1, N_TYPES, 99])
def test_kernels_refuse_an_unknown_type_code(code):
    half, x, out = np.full(3, 0.1), np.ones(3), np.empty(3)
    with pytest.raises(ValueError, match="unknown primitive type code"):
        kernels.project_local(code, half, x, out)
    with pytest.raises(ValueError, match="unknown primitive type code"):
        kernels.project_local_jac(code, half, x, out, np.empty((3, 3)))
    with pytest.raises(ValueError, match="unknown primitive type code"):
        kernels.support_local(code, half, x)
    with pytest.raises(ValueError, match="unknown primitive type code"):
        kernels.aabb_extent(code, half, np.eye(3), out)
    with pytest.raises(ValueError, match="unknown primitive type code"):
        kernels.bounding_radius(code, (0.1, 0.1, 0.1))
    with pytest.raises(ValueError, match="unknown primitive type code"):
        kernels.pair_distance(code, half, np.eye(3), np.zeros(3), 0, half, np.eye(3),
                              np.ones(3), np.zeros(3), False, 1e-9, 50, out, out.copy(),
                              out.copy(), out.copy())
