"""The viewer's shape registry: every primitive drawn by its shape_name, a capsule included.

The viewer reads only what the registry names (``htm``, ``radius``, ``height``,
``shape_name``): a stand-in with those attributes is drawn as the real ``ud.Capsule`` is.
"""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.render import Simulation, body_poses, load_scene_data
from uaibot_davinci.render._threejs import threejs_source
from uaibot_davinci.render.shapes import SHAPES, ShapeDrawing, register_shape, shape_entry, \
    shapes_js


class StandInCapsule:
    """What the viewer reads of a capsule: the points within radius of a segment of length
    height along local z, centred on htm."""

    shape_name = "capsule"

    def __init__(self, htm, radius, height):
        self.htm, self.radius, self.height = np.asarray(htm, dtype=float), radius, height


def test_unit_shapes_are_scaled_to_the_primitive():
    box = ud.Box(np.eye(4), 0.1, 0.2, 0.3)
    cyl = ud.Cylinder(np.eye(4), 0.05, 0.4)
    ball = ud.Ball(np.eye(4), 0.07)
    assert shape_entry(box) == {"k": "box", "s": [0.1, 0.2, 0.3]}
    assert shape_entry(cyl) == {"k": "cylinder", "s": [0.05, 0.05, 0.4]}
    assert shape_entry(ball) == {"k": "ball", "s": [0.07, 0.07, 0.07]}
    # the same sizes as the packed half sizes the distance kernels use
    for p, s in ((box, 2 * box.half), (cyl, [cyl.half[0], cyl.half[1], 2 * cyl.half[2]]),
                 (ball, ball.half)):
        np.testing.assert_array_equal(shape_entry(p)["s"], s)


def test_capsule_has_its_own_geometry_per_size():
    cap = StandInCapsule(ud.trn([0.1, 0.2, 0.3]), 0.02, 0.25)
    assert shape_entry(cap) == {"k": "capsule", "s": [1.0, 1.0, 1.0], "d": [0.02, 0.25]}
    js = shapes_js()
    assert '"capsule": {geom: function (d) { return new THREE.CapsuleGeometry(d[0], d[1]' in js
    # the bundled three.js (r140) has the geometry the registry asks for
    assert "CapsuleGeometry" in threejs_source()


def test_unknown_or_missing_shape_is_a_type_error():
    class Odd:
        shape_name = "torus"

    with pytest.raises(TypeError, match="shape_name 'torus'.*knows ball, box, capsule"):
        shape_entry(Odd())
    with pytest.raises(TypeError, match="no shape_name"):
        shape_entry(object())
    odd = ud.Ball(np.eye(4), 0.1)
    odd.shape_name = "torus"
    with pytest.raises(TypeError, match="torus"):
        Simulation([odd]).scene_data()


def test_register_shape_checks_its_argument():
    with pytest.raises(TypeError, match="drawing"):
        register_shape("capsule")
    with pytest.raises(ValueError, match="identifier"):
        register_shape(ShapeDrawing("two words", lambda p: [1, 1, 1], "return null;"))
    with pytest.raises(ValueError, match="kept"):
        register_shape(ShapeDrawing("mesh", lambda p: [1, 1, 1], "return null;"))
    with pytest.raises(TypeError, match="scale"):
        register_shape(ShapeDrawing("blob", [1, 1, 1], "return null;"))
    with pytest.raises(TypeError, match="geometry_js"):
        register_shape(ShapeDrawing("blob", lambda p: [1, 1, 1], None))
    with pytest.raises(ValueError, match="edges"):
        register_shape(ShapeDrawing("blob", lambda p: [1, 1, 1], "return null;", edges=0))
    assert "blob" not in SHAPES
    assert set(SHAPES) >= {"box", "cylinder", "ball", "capsule"}


def test_capsule_on_the_page(tmp_path):
    htm = ud.trn([0.3, -0.2, 0.5]) @ ud.rotx(0.4)
    cap = ud.Capsule(htm, 0.03, 0.2, color="#ff00ff")
    data = load_scene_data(Simulation([cap, ud.Box(np.eye(4), 0.1, 0.1, 0.1)]).to_html())
    (i, body), = [(i, b) for i, b in enumerate(data["bodies"]) if b["k"] == "capsule"]
    assert body["s"] == [1.0, 1.0, 1.0] and body["d"] == [0.03, 0.2] and body["c"] == "#ff00ff"
    np.testing.assert_allclose(body_poses(data, i)[0], htm, atol=2e-6)


def test_a_registered_shape_reaches_the_page():
    class Torus:
        shape_name = "torus"

        def __init__(self):
            self.htm, self.r_major, self.r_minor = np.eye(4), 0.2, 0.03

    try:
        register_shape(ShapeDrawing(
            "torus", lambda p: [1.0, 1.0, 1.0],
            "return new THREE.TorusGeometry(d[0], d[1], 12, 32);",
            params=lambda p: [p.r_major, p.r_minor]))
        assert shape_entry(Torus()) == {"k": "torus", "s": [1.0, 1.0, 1.0], "d": [0.2, 0.03]}
        page = Simulation([ud.Ball(np.eye(4), 0.1)]).to_html()
        assert '"torus": {geom: function (d) { return new THREE.TorusGeometry(d[0], d[1]' in page
    finally:
        SHAPES.pop("torus", None)
    registry = Simulation([ud.Ball(np.eye(4), 0.1)]).to_html().split("var SHAPES = ", 1)[1][:2000]
    assert '"capsule"' in registry and "TorusGeometry" not in registry
