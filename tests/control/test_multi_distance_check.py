"""A user family that measures a distance (``DistanceConstraint``, ``checks_distance``) given
to an arm of a MultiArmController is checked at every step's end, as one arm's controller
checks it (``control.cart_check``): its bound holds at every recorded step, measured here
independently (the tip's distance to a ball's centre from the forward kinematics; the port
to the line through the shaft link's origin and the tool tip, from the arm's frames), where
its first-order rows alone (the cart before the check: ``measured = None``) let long steps
cross it. A family given to one arm writes and measures nothing for the others."""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.control.cart_check import CartMeasured
from uaibot_davinci.control.constraints import DistanceConstraint
from uaibot_davinci.control.port import PortConstraint, PortTipTask
from uaibot_davinci.control.tasks import PositionTask

EPS = 0.001          # the port's bound, m (tight: the linearisation's error is mm at 0.2 s)


class _TipInsideBall(DistanceConstraint):
    """One arm's tool tip kept inside a ball (concave: its linearised row lets a long step
    cross it at second order): d = R - |p - c|; nothing for another arm."""

    def __init__(self, arm, centre, radius, **kw):
        super().__init__(**kw)
        self.arm, self.centre, self.radius = arm, np.asarray(centre, float), float(radius)

    def distance(self, state):
        if state.arm is not self.arm:
            return np.zeros(0), np.zeros((0, state.arm.n))
        T, J = state.arm.eef_jacobian_from_frames(state.F)
        v = T[:3, 3] - self.centre
        n = np.linalg.norm(v)
        return np.array([self.radius - n]), (-(v / n) @ J[:3])[None, :]


def line_distance(arm, q, port):
    """Port to the line through the shaft link's origin and the tool tip (thesis model)."""
    a = arm.frames(q)[arm.instrument.shaft_link + 1][:3, 3]
    u = arm.fkm(q)[:3, 3] - a
    return float(np.linalg.norm(np.cross(np.asarray(port) - a, u)) / np.linalg.norm(u))


@pytest.fixture(scope="module")
def cart():
    return ud.create_davinci()


def _configs(res, k):
    r = res.runs[k]
    return np.vstack([r.q, r.q_final])


def _port_case(cart):
    """Arm 1's port on its shaft line at q0 (the line's distance is not differentiable
    there: its row alone does not hold it), the tip sent 3 cm across; arm 2 reaches a point
    of its own."""
    a1, a2 = cart.arms[1], cart.arms[2]
    p, u = a1.shaft_line(a1.q0)
    side = np.cross(u, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    port = a1.rcm(a1.q0)[:3, 3] + 0.05 * u
    tip = a1.fkm(a1.q0)[:3, 3]
    return port, tip + 0.03 * side + 0.02 * u, a2.fkm(a2.q0)[:3, 3] + [0.0, 0.03, -0.03]


@pytest.mark.parametrize("dt", [0.3, 0.5])
def test_a_user_distance_family_on_one_arm_is_checked_at_the_carts_step_end(cart, dt):
    """Arm 1 presses its tip against the inside of a ball while arm 2 moves too: with the
    check every recorded configuration keeps d >= d_safe - 1e-5 m (one arm's floor); with
    the rows alone the long steps leave the ball."""
    a1, a2 = cart.arms[1], cart.arms[2]
    p0, p2 = a1.fkm(a1.q0)[:3, 3], a2.fkm(a2.q0)[:3, 3]
    centre, R = p0 + [0.01, 0.0, 0.0], 0.06
    mins = {}
    for checked in (True, False):
        fam = _TipInsideBall(a1, centre, R, eta=2.0, d_safe=0.01)
        ctrl = ud.MultiArmController(
            [a1, a2], [PositionTask(p0 + [0.2, 0.0, 0.05]), PositionTask(p2 + [0.0, 0.03, -0.03])],
            chest=cart.chest, arm_pairs_excluded=cart.arm_pairs_excluded,
            extra_constraints=[fam])
        assert ctrl.measured is not None
        if not checked:
            ctrl.measured = None                 # the cart before: first order only
        res = ctrl.run([a1.q0, a2.q0], dt=dt, max_steps=40)
        mins[checked] = min(R - np.linalg.norm(a1.fkm(q)[:3, 3] - centre)
                            for q in _configs(res, 0))
        assert res.runs[0].rows_by_family["distance"].max() == 1
        assert res.runs[1].rows_by_family["distance"].max() == 0
        assert np.abs(res.runs[1].qdot).max() > 1e-3          # (arm 2 moved as well)
    assert mins[True] >= 0.01 - 1e-5
    assert mins[False] < 0.0                                  # (what the check prevents)


def test_a_port_on_one_arm_keeps_its_shaft_within_eps_in_a_cart(cart):
    """A port constraint with a tight eps (1 mm) at 0.2 s steps: the shaft never passes
    farther than eps + 1e-5 m from the port at any recorded step (the check's floor) while
    the tip goes 3.6 cm across and the run converges; the rows alone let it 10 mm out."""
    a1, a2 = cart.arms[1], cart.arms[2]
    port, tip_goal, goal2 = _port_case(cart)
    worst = {}
    for checked in (True, False):
        ctrl = ud.MultiArmController(
            [a1, a2], [PortTipTask(tip_goal), PositionTask(goal2)], chest=cart.chest,
            arm_pairs_excluded=cart.arm_pairs_excluded,
            extra_constraints=[PortConstraint(port, eps=EPS, arm=a1)])
        if not checked:
            ctrl.measured = None
        res = ctrl.run([a1.q0, a2.q0], dt=0.2, max_steps=100)
        worst[checked] = max(line_distance(a1, q, port) for q in _configs(res, 0))
        if checked:
            assert res.status == "converged"
            assert np.linalg.norm(a1.fkm(res.runs[0].q_final)[:3, 3] - tip_goal) < 1e-3
            assert res.step_fraction.min() < 1.0           # (it had to shorten a step)
    assert worst[True] <= EPS + 1e-4
    assert worst[True] <= EPS + 2e-5
    assert worst[False] > 3 * EPS


@pytest.mark.parametrize("dt", [0.1, 0.2])
def test_one_arm_in_the_cart_takes_the_single_controllers_checked_steps(cart, dt):
    """The same promise by the same mechanism: one arm with a port in a MultiArmController
    takes QPController's steps, its added rows and shortened steps included."""
    a1 = cart.arms[1]
    port, tip_goal, _ = _port_case(cart)
    single = ud.QPController(a1, tasks=[PortTipTask(tip_goal)], chest=cart.chest,
                             extra_constraints=[PortConstraint(port, eps=EPS, arm=a1)]
                             ).run(a1.q0, dt=dt, max_steps=100)
    multi = ud.MultiArmController([a1], [PortTipTask(tip_goal)], chest=cart.chest,
                                  extra_constraints=[PortConstraint(port, eps=EPS, arm=a1)]
                                  ).run([a1.q0], dt=dt, max_steps=100)
    assert multi.steps == single.steps and multi.status == single.status
    np.testing.assert_allclose(multi.runs[0].q, single.q, atol=1e-9)
    np.testing.assert_allclose(multi.step_fraction, single.step_fraction, atol=1e-12)


def test_a_family_given_to_one_arm_does_not_affect_the_others(cart):
    """PortConstraint(arm=a1) in the list every arm gets: only arm 1 is measured and gets a
    row; with no arm-to-arm rows (each arm's QP its own) and no step shortened (a shortened
    step is shortened for every arm together, as the collision check's), arm 2 takes the
    steps it takes without the family, while arm 1's check adds rows."""
    a1, a2 = cart.arms[1], cart.arms[2]
    port, tip_goal, goal2 = _port_case(cart)
    runs, added = {}, []
    for with_port in (True, False):
        fam = PortConstraint(port, eps=EPS, arm=a1)
        ctrl = ud.MultiArmController(
            [a1, a2], [PortTipTask(tip_goal), PositionTask(goal2)], chest=cart.chest,
            arm_rows=False, extra_constraints=[fam] if with_port else [])
        if with_port:
            assert [(k, fams) for k, fams in ctrl.measured.arms] == [(0, [fam])]
        else:
            assert ctrl.measured is None
        runs[with_port] = ctrl.run([a1.q0, a2.q0], dt=0.1, max_steps=100,
                                   progress=lambda i, s: added.append(s.added))
    res, free = runs[True], runs[False]
    assert res.step_fraction.min() == 1.0
    assert sum(added) > 0                                   # (the check acted on arm 1)
    assert res.runs[0].rows_by_family["port"].min() == 1
    assert res.runs[1].rows_by_family["port"].max() == 0
    n = min(res.steps, free.steps)
    np.testing.assert_allclose(res.runs[1].q[:n], free.runs[1].q[:n], atol=1e-12)
    assert np.abs(res.runs[0].q[:n] - free.runs[0].q[:n]).max() > 1e-3
    assert max(line_distance(a1, q, port) for q in _configs(res, 0)) <= EPS + 2e-5


def test_a_cart_without_such_a_family_has_no_check_and_arguments_are_checked(cart):
    scene = ud.scenes.four_arms()
    ctrl = ud.MultiArmController(scene.davinci.arms, scene.targets, obstacles=scene.obstacles,
                                 chest=scene.chest)
    assert ctrl.measured is None                     # (the step pays nothing for it)
    assert CartMeasured.make(ctrl.controllers, np.cumsum([0] + [a.n for a in ctrl.arms])) \
        is None
    with pytest.raises(ValueError, match="off"):
        CartMeasured(ctrl.controllers, [0, 9])
    with pytest.raises(ValueError, match="off"):
        CartMeasured(ctrl.controllers, np.arange(5) * 3)


class _Bad(DistanceConstraint):
    """A family whose gradient has the wrong width, or whose count changes with q."""

    def __init__(self, width=None, grow=False):
        super().__init__(name="bad")
        self.width, self.grow = width, grow

    def distance(self, state):
        m = 2 if self.grow and state.t > 0.0 else 1
        return np.ones(m), np.zeros((m, self.width or state.arm.n))


@pytest.mark.parametrize("kw, word", [(dict(width=2), "bad.*shape"),
                                      (dict(grow=True), "same number")])
def test_a_family_that_breaks_its_shapes_is_named(cart, kw, word):
    a1 = cart.arms[1]
    ctrl = ud.MultiArmController([a1], [None], chest=cart.chest, extra_constraints=[_Bad(**kw)])
    with pytest.raises(ValueError, match=word):
        ctrl.measured.at([a1.q0], [a1.frames(a1.q0)], 0.0, 0.1).measure(a1.q0)
