"""UAIBot users at home: uaibot 1.2.7 objects in, and a run handed back to a uaibot Simulation.

Needs the ``upstream`` extra (``pip install ".[upstream]"``: uaibot==1.2.7), as CI installs.
"""

import subprocess
import sys

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci import interop

ub = pytest.importorskip("uaibot")
pytestmark = pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")  # uaibot: np.matrix


def uaibot_objects():
    """One uaibot object of each convertible kind, posed off the axes, with colours."""
    pose = ub.Utils.trn([0.1, 0.2, 0.3]) * ub.Utils.rotx(0.4) * ub.Utils.rotz(0.3)
    return [ub.Box(htm=pose, name="box1", width=0.1, depth=0.2, height=0.3, color="blue",
                   opacity=0.5),
            ub.Cylinder(htm=pose, name="cyl1", radius=0.1, height=0.5, color="#00ff00"),
            ub.Ball(htm=pose, name="ball1", radius=0.12, color="yellow", opacity=0.25)]


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


@pytest.fixture(scope="module")
def short_run(scene):
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest)
    return ctrl.run(scene.q_start, max_steps=30)


def test_the_library_never_imports_uaibot_by_itself():
    code = (
        "import sys, numpy as np\n"
        "import uaibot_davinci as ud\n"
        "from uaibot_davinci import interop\n"
        "s = ud.scenes.thesis()\n"
        "assert interop.accept_uaibot(s.walls) is s.walls\n"
        "assert not interop.is_uaibot_object(s.walls[0])\n"
        "sim = ud.Simulation([s.davinci, *s.walls, ud.Frame(s.target)])\n"
        "ud.QPController(s.arm, target=s.target, obstacles=s.walls).step(s.q_start)\n"
        "assert 'uaibot' not in sys.modules, 'uaibot was imported'\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_uaibot_objects_are_recognised_by_their_module():
    box, cyl, ball = uaibot_objects()
    assert all(interop.is_uaibot_object(o) for o in (box, cyl, ball))
    # the objects inside uaibot's own robots come from its folder on sys.path ("simobjects.box")
    inner = ub.Robot.create_davinci().list_of_objects[1].links[0].col_objects[0][0]
    assert type(inner).__module__ == "simobjects.box" and interop.is_uaibot_object(inner)
    assert isinstance(interop.from_uaibot(inner), ud.Box)
    assert not interop.is_uaibot_object(ud.Box(width=1.0, depth=1.0, height=1.0)) and not interop.is_uaibot_object(np.eye(4))


def test_from_uaibot_keeps_pose_sizes_colours_and_projects_like_uaibot(rng):
    for obj in uaibot_objects():
        ours = interop.from_uaibot(obj)
        assert type(ours).__name__ == type(obj).__name__ and ours.name == obj.name
        assert type(ours.htm) is np.ndarray and ours.htm.dtype == np.float64
        np.testing.assert_array_equal(ours.htm, np.asarray(obj.htm))
        assert ours.color == obj.color and ours.opacity == obj.mesh_material.opacity
        # same sizes on the same axes: our projection is uaibot's own
        pts = rng.normal(scale=0.3, size=(25, 3))
        theirs = np.array([np.asarray(obj.projection(p.tolist(), mode="python")[0]).ravel()
                           for p in pts])
        np.testing.assert_allclose(ours.project(pts), theirs, atol=1e-12)
    box = interop.from_uaibot(uaibot_objects()[0])
    assert (box.width, box.depth, box.height) == (0.1, 0.2, 0.3)


def test_from_uaibot_names_what_it_cannot_convert():
    with pytest.raises(TypeError, match=r"obstacles\[1\] must be a uaibot Box.*uaibot.Frame"):
        interop.from_uaibot(ub.Frame(), "obstacles[1]")
    with pytest.raises(TypeError, match="obj must be a uaibot Box"):
        interop.from_uaibot(ud.Box(width=1.0, depth=1.0, height=1.0))


def test_accept_uaibot_converts_only_uaibot_primitives(scene):
    box, cyl, ball = uaibot_objects()
    mixed = interop.accept_uaibot([box, scene.walls[0], cyl, ball])
    assert [type(o).__name__ for o in mixed] == ["Box", "Box", "Cylinder", "Ball"]
    assert mixed[1] is scene.walls[0] and all(isinstance(o, (ud.Box, ud.Cylinder, ud.Ball))
                                               for o in mixed)
    assert isinstance(interop.accept_uaibot(box), ud.Box)
    assert interop.accept_uaibot(None) is None and interop.accept_uaibot(5) == 5


def test_uaibot_obstacles_give_the_same_distance_rows(scene):
    """uaibot walls built as a uaibot user would, converted at the boundary: same rows."""
    ub_walls = [ub.Box(htm=ub.Utils.trn(list(c)) * ub.Utils.roty(-np.pi / 2), name=n, width=w,
                       depth=d, height=h) for n, c, w, d, h in ud.scenes.THESIS_WALLS]
    ours = scene.arm.compute_dist(scene.walls, scene.q_start, max_dist=0.5)
    theirs = scene.arm.compute_dist(interop.accept_uaibot(ub_walls), scene.q_start, max_dist=0.5)
    np.testing.assert_allclose(theirs.dist, ours.dist, atol=1e-12)
    np.testing.assert_allclose(theirs.jac, ours.jac, atol=1e-12)


def test_uaibot_obstacles_are_accepted_directly(scene):
    ub_walls = [ub.Box(htm=np.matrix(w.htm), name=w.name, width=w.width, depth=w.depth,
                       height=w.height) for w in scene.walls]
    rows = scene.arm.compute_dist(ub_walls, scene.q_start, max_dist=0.5)
    assert len(rows) > 0
    ud.QPController(scene.arm, target=scene.target, obstacles=ub_walls).step(scene.q_start)


def test_uaibot_pose_as_target_and_column_matrix_q(scene):
    target = ub.Utils.trn([-0.5, 0.7, 0.7]) * ub.Utils.rotx(np.deg2rad(130)) \
        * ub.Utils.rotz(np.deg2rad(-100)) * ub.Utils.rotz(np.deg2rad(-12))
    assert isinstance(target, np.matrix)
    T = ud.as_htm(target, "target")
    assert type(T) is np.ndarray
    np.testing.assert_allclose(T, scene.target, atol=1e-12)
    q_col = np.matrix(scene.q_start).T                     # (9, 1), as uaibot keeps q
    np.testing.assert_allclose(scene.arm.fkm(q_col), scene.arm.fkm(scene.q_start), atol=0)
    a = ud.QPController(scene.arm, target=target, obstacles=scene.walls).step(q_col)
    b = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls).step(scene.q_start)
    np.testing.assert_allclose(a.qdot, b.qdot, atol=1e-9)


def test_simulation_draws_uaibot_objects_with_their_colours(scene):
    box, cyl, ball = uaibot_objects()
    sim = ud.Simulation([scene.davinci, box, cyl, ball, ub.Frame(htm=np.matrix(scene.target),
                                                                 name="tg", size=0.2)])
    meta = {b["own"]: b for b in sim.scene_data()["bodies"] if b["r"] in ("obst", "frame")}
    assert (meta["box1"]["c"], meta["box1"]["o"]) == ("blue", 0.5)
    assert (meta["cyl1"]["c"], meta["cyl1"]["o"]) == ("#00ff00", 1)
    assert (meta["ball1"]["c"], meta["ball1"]["o"]) == ("yellow", 0.25)
    assert meta["tg"]["s"] == [0.2] * 3
    # an explicit colour still wins
    sim = ud.Simulation().add(box, color="#123456")
    assert sim.scene_data()["bodies"][0]["c"] == "#123456"


def test_to_uaibot_round_trip(scene):
    for prim in (scene.walls[0], ud.Cylinder(ud.trn([1, 2, 3]), radius=0.2, height=0.4, name="c"),
                 ud.Ball(ud.rotx(0.3), radius=0.3, name="3rd ball")):
        theirs = interop.to_uaibot(prim, color="purple", opacity=0.3)
        assert interop.is_uaibot_object(theirs) and isinstance(theirs.htm, np.matrix)
        back = interop.from_uaibot(theirs)
        np.testing.assert_allclose(back.htm, prim.htm, atol=1e-15)
        np.testing.assert_array_equal(back.half, prim.half)
        assert (back.color, back.opacity) == ("purple", 0.3)
    assert interop.to_uaibot(ud.Ball(radius=1.0, name="3rd ball")).name == "_3rd_ball"  # a valid uaibot name


def test_our_arm_i_is_uaibots_arm_i(rng):
    """Our arms[i] and uaibot's create_davinci().list_of_objects[i]: same joints, same poses."""
    ours, theirs = ud.create_davinci(), ub.Robot.create_davinci()
    for i, arm in enumerate(ours.arms):
        robot = theirs.list_of_objects[i]
        assert len(robot.links) == arm.n
        np.testing.assert_array_equal(np.asarray(robot.joint_limit), arm.joint_limits)
        for q in rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1], (5, arm.n)):
            np.testing.assert_allclose(np.asarray(robot.fkm(np.matrix(q).T)), arm.fkm(q),
                                       atol=1e-5)  # uaibot rounds to float32 in places


def test_a_run_handed_back_to_uaibot(scene, short_run, monkeypatch):
    sim = interop.to_uaibot_simulation(short_run, scene.davinci, scene.walls, scene.target)
    assert type(sim).__name__ == "Simulation" and interop.is_uaibot_object(sim)
    group = next(o for o in sim.list_of_objects if type(o).__name__ == "Group")
    robots = group.list_of_objects[:4]
    robot = robots[scene.arm_index]
    frames = robot._frames[-(short_run.steps + 1):]            # after uaibot's initial frame
    t_expect = np.append(short_run.t, short_run.t[-1] + short_run.dt)
    q_expect = np.vstack([short_run.q, short_run.q_final])
    np.testing.assert_allclose([f[0] for f in frames], t_expect, atol=1e-12)
    np.testing.assert_allclose([f[-1] for f in frames], q_expect, atol=1e-12)
    for k in (0, 10, short_run.steps):                         # uaibot's pose = ours
        np.testing.assert_allclose(np.asarray(robot.fkm(np.matrix(q_expect[k]).T)),
                                   scene.arm.fkm(q_expect[k]), atol=1e-5)
    for i, other in enumerate(robots):                         # the other arms at their q0
        if i != scene.arm_index:
            np.testing.assert_array_equal(other._frames[-1][-1], scene.davinci.arms[i].q0)
    names = {o.name: o for o in sim.list_of_objects}
    for wall in scene.walls:
        w = names[wall.name]
        assert (w.width, w.depth, w.height) == (wall.width, wall.depth, wall.height)
        np.testing.assert_array_equal(np.asarray(w.htm), wall.htm)
    np.testing.assert_allclose(np.asarray(names["target"].htm), scene.target)
    # the page itself (uaibot checks every mesh URL while writing it: no network here)
    utils = sys.modules["utils"].Utils
    monkeypatch.setattr(utils, "is_url_available", staticmethod(lambda url, types: "ok!"))
    page = sim.gen_code()
    assert all(w.name in page for w in scene.walls) and "target" in page


def test_a_placed_cart_is_placed_in_uaibot_too():
    cart = ud.trn([1.0, -0.5, 0.0]) @ ud.rotz(0.7)
    davinci = ud.create_davinci(htm=cart)
    arm = davinci.arms[2]
    ctrl = ud.QPController(arm, target=arm.fkm(arm.q0) @ ud.trn([0.0, 0.0, 0.02]),
                           self_collision=False)
    res = ctrl.run(arm.q0, max_steps=5)
    sim = interop.to_uaibot_simulation(res, davinci, include_final=False)
    group = next(o for o in sim.list_of_objects if type(o).__name__ == "Group")
    robot = group.list_of_objects[2]
    q = res.q[-1]
    np.testing.assert_allclose(np.asarray(robot.fkm(np.matrix(q).T)), arm.fkm(q), atol=1e-5)
    np.testing.assert_allclose(np.asarray(group.list_of_objects[4].htm), davinci.chest.htm,
                               atol=1e-12)


def test_to_uaibot_simulation_names_bad_input(scene, short_run):
    with pytest.raises(TypeError, match="result must be a run"):
        interop.to_uaibot_simulation(object())
    with pytest.raises(ValueError, match="not one of davinci.arms"):
        interop.to_uaibot_simulation(short_run, ud.create_davinci())
    with pytest.raises(TypeError, match=r"obstacles\[0\]"):
        interop.to_uaibot_simulation(short_run, scene.davinci, obstacles=[5])
    with pytest.raises(ValueError, match="q_others"):
        interop.to_uaibot_simulation(short_run, scene.davinci, q_others=[None])


def test_uaibots_default_red_is_not_carried_over():
    """uaibot colours every object red unless told otherwise; red marks penetration in our
    pages, so an object left at uaibot's default comes over without a colour (a chosen one
    is kept, see above)."""
    import uaibot as ub
    plain = interop.from_uaibot(ub.Box(htm=np.eye(4), width=0.1, depth=0.1, height=0.1))
    assert plain.color is None
    chosen = interop.from_uaibot(ub.Box(htm=np.eye(4), width=0.1, depth=0.1, height=0.1,
                                        color="blue"))
    assert chosen.color == "blue"


def test_distance_takes_uaibot_primitives_as_the_controllers_do():
    """ud.distance converts UAIBot's primitives at its edge (as QPController, compute_dist and
    Simulation do): the same distance and witnesses as our own copies of them."""
    box, cyl, ball = uaibot_objects()
    for a, b in ((box, cyl), (cyl, ball), (ball, box)):
        theirs = ud.distance(a, b)
        ours = ud.distance(interop.from_uaibot(a), interop.from_uaibot(b))
        assert theirs.distance == ours.distance
        np.testing.assert_array_equal(theirs.point_a, ours.point_a)
    with pytest.raises(TypeError, match="prim_b"):
        ud.distance(interop.from_uaibot(box), ub.Frame(htm=np.matrix(np.eye(4))))
