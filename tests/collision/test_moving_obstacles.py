"""Moving obstacles (issue 19): ``ud.MovingObstacle`` wherever an obstacle goes.

References, independent of the controller's engine: each arm primitive against the obstacle
placed at its pose at the step's time, measured with ``ud.distance`` at a tight tolerance
(the truth a reported distance is compared with; a reported distance above it would be
stale or wrong).
"""

import numpy as np
import pytest

import uaibot_davinci as ud

D_SAFE = 0.01


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


def _approaching(arm, q, speed, stop=3.0, away=0.08):
    """A 4 cm cube ``away`` m from the tool's tip, moving towards it at ``speed`` m/s until
    ``stop`` s, then still."""
    tip = arm.fkm(q)[:3, 3]
    start = tip + np.array([0.0, -away, 0.0])
    u = np.array([0.0, 1.0, 0.0])
    cube = ud.Box(ud.trn(start), 0.04, 0.04, 0.04)
    return ud.MovingObstacle(cube, lambda t: ud.trn(start + speed * min(t, stop) * u),
                             name="cube")


def _true_min(arm, q, obstacle, t, dt):
    o = obstacle.primitive_at(t, dt)
    return min(ud.distance(p, o, tol=1e-10).distance for link in arm.primitives(q)
               for p in link)


@pytest.mark.parametrize("speed", [0.02, 0.05])
def test_a_holding_arm_keeps_d_safe_from_a_box_coming_at_it(scene, speed):
    arm, q0 = scene.arm, scene.q_start
    cube = _approaching(arm, q0, speed)
    dt = 0.1
    ctrl = ud.QPController(arm, target=arm.fkm(q0), obstacles=[cube], chest=scene.chest)
    res = ctrl.run(q0, dt=dt, max_steps=60)
    assert res.steps == 60                  # it holds on while the cube moves (no early end)
    Q = np.vstack([res.q, res.q_final[None]])
    truth = np.array([_true_min(arm, q, cube, k * dt, dt) for k, q in enumerate(Q)])
    assert truth.min() >= D_SAFE - 1e-4
    assert truth.min() < D_SAFE + 2e-3      # the cube did push it (the rows were active)
    reported = res.min_dist_external
    finite = np.isfinite(reported)
    assert finite.all()
    assert np.max(reported - truth[:-1]) <= 1e-6        # never stale
    # along every step's path too: the arm moves while the cube moves (5 points a step)
    s = np.linspace(0.0, 1.0, 5)
    along = min(_true_min(arm, Q[k] + si * (Q[k + 1] - Q[k]), cube, (k + si) * dt, dt)
                for k in range(0, len(Q) - 1, 3) for si in s)
    assert along >= D_SAFE - 1e-4


def test_an_obstacle_faster_than_the_arm_is_reported(scene):
    """A cube at 3 m/s: no speed the arm may take gets it away; the step is softened and
    names the cube's pair."""
    arm, q0 = scene.arm, scene.q_start
    cube = _approaching(arm, q0, 3.0)
    ctrl = ud.QPController(arm, target=arm.fkm(q0), obstacles=[cube])
    res = ctrl.step(q0, dt=0.1, t=0.0)
    assert res.softened
    assert any(v["family"] == "external" and v["obstacle"] == 0 for v in res.violations)


def test_a_pose_table_is_the_same_obstacle_as_its_function(scene):
    arm, q0 = scene.arm, scene.q_start
    cube = _approaching(arm, q0, 0.05)
    dt = 0.1
    table = ud.MovingObstacle(cube.primitive, np.stack([cube.htm_at(k * dt, dt)
                                                        for k in range(40)]))
    runs = [ud.QPController(arm, target=arm.fkm(q0), obstacles=[o]).run(q0, dt=dt,
                                                                        max_steps=40)
            for o in (cube, table)]
    # (the table's pose k + 1 is pose((k + 1) dt), the function's pose(k dt + dt): they
    # differ in the last bit, which a long run amplifies)
    np.testing.assert_allclose(runs[0].q[:6], runs[1].q[:6], atol=1e-9)
    np.testing.assert_allclose(runs[0].q, runs[1].q, atol=1e-3)
    for k in range(40):
        np.testing.assert_array_equal(table.htm_at(k * dt, dt), cube.htm_at(k * dt, dt))
    # past the table's end its last pose holds
    np.testing.assert_array_equal(table.htm_at(100.0, dt), cube.htm_at(39 * dt, dt))


def test_a_pose_set_between_steps_is_measured_fresh(scene):
    """A user's loop that moves a still obstacle between step() calls: each step's reported
    distance is the new pose's, not the last step's check."""
    arm, q0 = scene.arm, scene.q_start
    tip = arm.fkm(q0)[:3, 3]
    wall = ud.Box(ud.trn(tip + [0.0, -0.1, 0.0]), 0.2, 0.02, 0.2)
    ctrl = ud.QPController(arm, target=arm.fkm(q0), obstacles=[wall])
    fam = ctrl.distances.families[0]
    q = q0.copy()
    for k in range(8):
        moved = wall.moved(ud.trn([0.0, 0.01 * k, 0.0]))
        ctrl.distances.update_static(fam, [moved])
        res = ctrl.step(q, dt=0.1)
        truth = min(ud.distance(p, moved, tol=1e-10).distance
                    for link in arm.primitives(q) for p in link)
        assert res.min_dist["external"] == pytest.approx(truth, abs=1e-6)
        q = q + 0.1 * res.qdot


def test_four_arms_take_moving_obstacles():
    sc = ud.scenes.four_arms()
    cart = sc.davinci
    arm = cart.arms[1]
    cube = _approaching(arm, sc.q_start[1], 0.05, away=0.12)
    assert _true_min(arm, sc.q_start[1], cube, 0.0, 0.1) > 0.03
    targets = [arm_.fkm(q) for arm_, q in zip(cart.arms, sc.q_start)]
    ctrl = ud.MultiArmController(cart.arms, targets, obstacles=list(sc.obstacles) + [cube],
                                 chest=sc.chest)
    dt = 0.1
    res = ctrl.run(sc.q_start, dt=dt, max_steps=40)
    run = res.runs[1]
    Q = np.vstack([run.q, run.q_final[None]])
    truth = np.array([_true_min(arm, q, cube, k * dt, dt) for k, q in enumerate(Q)])
    assert truth.min() >= D_SAFE - 1e-4
    rep = run.min_dist_external
    assert np.max(rep - np.minimum(truth[:-1], rep)) <= 1e-6
    # the reported closest obstacle is the cube whenever it is the closest
    near = truth[:-1] < 0.05
    assert near.any()
    np.testing.assert_allclose(rep[near], truth[:-1][near], atol=1e-6)


def test_moving_obstacle_arguments_are_checked():
    box = ud.Box(np.eye(4), 0.1, 0.1, 0.1)
    with pytest.raises(TypeError, match="primitive"):
        ud.MovingObstacle("box", lambda t: np.eye(4))
    with pytest.raises(ValueError, match=r"\(T, 4, 4\)"):
        ud.MovingObstacle(box, np.zeros(4))
    with pytest.raises(ValueError, match="pose"):                # one pose: a (4, 4) one
        ud.MovingObstacle(box, np.eye(3))
    with pytest.raises(ValueError, match="rigid"):
        ud.MovingObstacle(box, np.full((3, 4, 4), 2.0))
    with pytest.raises(ValueError, match="pose"):
        ud.MovingObstacle(box, lambda t: np.zeros((3, 3)))
    with pytest.raises(ValueError, match="raised"):
        ud.MovingObstacle(box, lambda t: 1 / 0)


def test_the_page_draws_it_where_it_is(scene):
    arm, q0 = scene.arm, scene.q_start
    cube = _approaching(arm, q0, 0.05)
    res = ud.QPController(arm, target=arm.fkm(q0), obstacles=[cube]).run(q0, dt=0.1,
                                                                         max_steps=10)
    sim = ud.Simulation([scene.davinci, cube])
    sim.record(res)
    data = sim.scene_data()
    mine = [b for b in data["bodies"] if b.get("own") == "cube"]
    assert len(mine) == 1 and mine[0]["p"][0] == 1           # a moving body
    from uaibot_davinci.render import load_scene_data
    loaded = load_scene_data(sim.to_html())
    poses = loaded["moving"][:, mine[0]["p"][1]]            # (F, 3, 4)
    for k, t in enumerate(sim.times):
        np.testing.assert_allclose(poses[k], cube.htm_at(t, 0.1)[:3], atol=1e-6)


def _outrun_scene():
    """Arm 3 of the cart holding its pose, a cylinder coming at it at 9.3 cm/s for 3 s (the
    held-out case where cutting steps toward standing still let it in 60 mm)."""
    cart = ud.create_davinci()
    arm = cart.arms[3]
    R0 = np.array([[-0.45641971406307413, 0.35826006861622595, 0.8144512065493419],
                   [-0.19286342637843523, 0.8537588312301921, -0.4836316334381222],
                   [-0.8686108123781051, -0.3778168621588419, -0.32057709726101]])
    start = np.array([1.1466215774931658, 0.23661190571320107, 1.3669668829353432])
    u = np.array([-0.9742193840328037, -0.22533583160668663, -0.010970632108834779])

    def pose(t):
        H = np.eye(4)
        H[:3, :3] = R0
        H[:3, 3] = start - 0.0928 * min(max(t, 0.0), 2.96) * u
        return H

    cyl = ud.MovingObstacle(ud.Cylinder(np.eye(4), 0.0295, 0.0737), pose, name="cyl")
    return cart, arm, cyl


def test_an_obstacle_the_arm_cannot_outrun_is_reported_and_never_met_standing_still():
    """Among moving obstacles a step whose end misses its target is not cut toward
    standing still (no safer: the obstacle keeps coming): every step that ends below
    d_safe - 0.1 mm against the true distance (and below where it started) is reported
    softened, naming the obstacle's
    family; no step is cut to nothing while the obstacle moves; and the run stays farther from the obstacle than an
    arm standing still would (the truth: ud.distance on the placed primitives)."""
    cart, arm, cyl = _outrun_scene()
    dt = 0.2
    res = ud.QPController(arm, target=arm.fkm(arm.q0), obstacles=[cyl],
                          chest=cart.chest).run(arm.q0, dt=dt, max_steps=25)
    Q = np.vstack([res.q, res.q_final[None]])
    T = np.append(res.t, res.t[-1] + dt)
    true = np.array([_true_min(arm, q, cyl, t, dt) for q, t in zip(Q, T)])
    still = np.array([_true_min(arm, arm.q0, cyl, t, dt) for t in T])
    assert still.min() < -0.02                       # the obstacle does reach a still arm
    assert true.min() > still.min() + 0.02
    moves = np.asarray(res.t) + dt <= 2.96
    assert not np.any(np.asarray(res.step_fraction)[moves] == 0.0)
    # (a pair already closer where a step starts is held to no worse: that step meets it)
    for k in np.flatnonzero(true[1:] < np.minimum(D_SAFE - 1e-4, true[:-1] - 1e-6)):
        assert res.softened[k], k
        assert any(s == k and v["family"] == "external" for s, v in res.violations), k


def test_a_pose_the_user_sets_between_steps_carries_its_velocity(scene):
    """A cube a user moves between steps (``MovingObstacle(box, pose0)`` then ``set_pose``,
    as a tracker would) comes at the holding arm at 5 cm/s, dt 0.1: the rows take it to go on
    with the twist between the last two poses the steps saw, so the arm keeps d_safe - 0.1 mm
    against the true distance (ud.distance at the pose it really reaches), which a still
    estimate does not (the held-out case: -17.5 mm)."""
    arm, q = scene.arm, scene.q_start.copy()
    tip = arm.fkm(q)[:3, 3]
    start, u, speed, dt = tip + np.array([0.0, -0.08, 0.0]), np.array([0.0, 1.0, 0.0]), 0.05, 0.1
    box = ud.MovingObstacle(ud.Box(np.eye(4), 0.04, 0.04, 0.04), ud.trn(start), name="cube")
    ctrl = ud.QPController(arm, target=arm.fkm(q), obstacles=list(scene.walls) + [box],
                           chest=scene.chest)
    worst = np.inf
    for k in range(50):
        box.set_pose(ud.trn(start + speed * min(k * dt, 3.0) * u))
        res = ctrl.step(q, dt, k * dt)
        q = q + dt * res.qdot
        reached = box.primitive.moved(ud.trn(start + speed * min((k + 1) * dt, 3.0) * u))
        worst = min(worst, min(ud.distance(p, reached, tol=1e-10).distance
                               for link in arm.primitives(q) for p in link))
    assert worst >= D_SAFE - 1e-4
    assert np.allclose(box.htm_at(2.0, dt)[:3, 3], start + speed * 2.0 * u)   # what step 20 saw


def test_a_set_pose_goes_on_with_its_last_twist():
    """The motion over a step of an obstacle moved by the user: from the last pose the steps
    saw, on with the twist between the last two (closed form: centre on a line at the same
    speed, the same turn per second); one pose: still; a pose(t) obstacle has no set_pose."""
    H0 = ud.trn([0.1, 0.2, 0.3])
    ob = ud.MovingObstacle(ud.Ball(np.eye(4), 0.02), H0)
    a, b = ob.motion(0.0, 0.1)
    assert np.array_equal(a, H0) and np.array_equal(b, H0)
    H1 = np.eye(4)
    c, s_ = np.cos(0.2), np.sin(0.2)
    H1[:3, :3] = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    H1[:3, 3] = [0.13, 0.2, 0.3]
    ob.set_pose(H1)
    a, b = ob.motion(0.5, 0.25)            # seen at t 0 and 0.5: 0.06 m/s, 0.4 rad/s
    assert np.array_equal(a, H1)
    assert np.allclose(b[:3, 3], [0.145, 0.2, 0.3], atol=1e-12)
    c, s_ = np.cos(0.3), np.sin(0.3)
    assert np.allclose(b[:3, :3], [[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]], atol=1e-12)
    a2, b2 = ob.motion(0.5, 0.25)          # the same step asked again: the same motion
    assert np.array_equal(a2, a) and np.array_equal(b2, b)
    with pytest.raises(TypeError, match="set_pose"):
        ud.MovingObstacle(ud.Ball(np.eye(4), 0.02), lambda t: H0).set_pose(H0)


def test_a_run_inside_d_safe_is_not_converged(scene):
    """An arm whose tool starts 5 mm from a ball (inside d_safe) at its own target pose: its
    pose task is done at once, but the run does not end converged while the pair is inside
    d_safe (it recovers first, or ends otherwise); the truth is ud.distance at the run's
    configurations."""
    arm, q = scene.arm, scene.q_start
    T = arm.fkm(q)
    prims = [p for link in arm.primitives(q) for p in link]
    lo, hi = 0.0, 0.2                      # the ball ahead of the tool's tip: 5 mm away
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        ball = ud.Ball(ud.trn(T[:3, 3] + mid * T[:3, 2]), 0.02)
        lo, hi = (mid, hi) if min(ud.distance(p, ball).distance for p in prims) < 0.005 \
            else (lo, mid)
    res = ud.QPController(arm, target=arm.fkm(q), obstacles=[ball]).run(q, max_steps=200)
    d = [min(ud.distance(p, ball).distance for link in arm.primitives(qk) for p in link)
         for qk in (res.q[0], res.q_final)]
    assert abs(d[0] - 0.005) < 1e-6
    assert len(res.q) > 1
    if res.status == "converged":
        assert d[1] >= D_SAFE - 1e-4
