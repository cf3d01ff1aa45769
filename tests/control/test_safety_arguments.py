"""Arguments that would silently switch collision avoidance off, or make a distance
meaningless, are refused with an error that names them (issue 19, item 4 and "Smaller")."""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.analysis import min_distance
from uaibot_davinci.collision import Ball, Box, distance_pairs, pack
from uaibot_davinci.collision.options import MAX_ITER_CEIL, TOL_CEIL
from uaibot_davinci.control.constraints import (BAND_SPEED, CollisionRows, CouplingRows,
                                                JointLimitRows, VelocityLimits)
from uaibot_davinci.control.tasks import PoseTask


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


def _composed(scene, *collision):
    return ud.QPController(scene.arm, tasks=[PoseTask(scene.target)], obstacles=scene.walls,
                           chest=scene.chest,
                           constraints=[*collision, JointLimitRows(), VelocityLimits(),
                                        CouplingRows()])


# --- family names -----------------------------------------------------------------------------

def test_a_misspelled_family_is_refused_and_the_known_names_listed(scene):
    with pytest.raises(ValueError) as e:
        _composed(scene, CollisionRows("externl", 0.5, 0.01))
    msg = str(e.value)
    assert "'externl'" in msg
    for known in ("'external'", "'chest'", "'self'"):
        assert known in msg
    # the same in the keyword form's extra constraints
    with pytest.raises(ValueError, match="'chst'"):
        ud.QPController(scene.arm, target=scene.target, chest=scene.chest,
                        extra_constraints=[CollisionRows("chst", 0.5, 0.01)])


def test_a_correctly_named_family_writes_its_rows(scene):
    # what the refusal protects: by name, the composed form's rows are the family's pairs
    ctrl = _composed(scene, CollisionRows("external", 0.5, 0.01))
    res = ctrl.step(scene.q_start, dt=0.03)
    assert res.rows["external"] == res.distances["external"].dist.size > 0


def test_a_family_the_engine_does_not_measure_is_refused(scene):
    walls = ud.StaticObstacles(scene.walls, 0.5, name="walls")
    with pytest.raises(ValueError, match="'walls'"):
        ud.QPController(scene.arm, target=scene.target,
                        extra_constraints=[CollisionRows(walls, 0.5, 0.01)])
    # in constraints=[...] the controller measures it: accepted, and its rows are written
    ctrl = _composed(scene, CollisionRows(walls, 0.5, 0.01))
    assert ctrl.step(scene.q_start, dt=0.03).rows["walls"] > 0


# --- mu against d_safe ------------------------------------------------------------------------

@pytest.mark.parametrize("kw,name", [(dict(mu=0.005), "mu"), (dict(mu=0.01), "mu"),
                                     (dict(mu_auto=0.004), "mu_auto"),
                                     (dict(d_safe=0.3), "mu_auto")])
def test_mu_not_above_d_safe_is_refused(scene, kw, name):
    with pytest.raises(ValueError) as e:
        ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                        chest=scene.chest, **kw)
    msg = str(e.value)
    assert msg.startswith(name + " ") and "d_safe" in msg and "no row" in msg


def test_mu_above_d_safe_and_inf_are_accepted(scene):
    for kw in (dict(mu=0.011, mu_auto=0.011), dict(mu=np.inf, mu_auto=np.inf),
               dict(mu=0.005, d_safe=0.004, mu_auto=0.005)):
        ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                        chest=scene.chest, **kw)


def test_a_composed_family_with_mu_below_its_rows_d_safe_is_refused(scene):
    near = ud.StaticObstacles(scene.walls, 0.005, name="external")
    with pytest.raises(ValueError, match=r"mu of family 'external' \(0.005 m\).*d_safe"):
        _composed(scene, CollisionRows(near, 0.5, 0.01))
    _composed(scene, CollisionRows(near, 0.5, 0.004))           # a smaller d_safe: fine


def test_the_multi_arm_controller_refuses_mu_below_d_safe():
    cart = ud.create_davinci()
    arms = cart.arms[1:3]
    with pytest.raises(ValueError, match="^mu_auto "):
        ud.MultiArmController(arms, [a.fkm(a.q0) for a in arms], chest=cart.chest,
                              mu_auto=0.005)
    with pytest.raises(ValueError, match="^mu "):
        ud.MultiArmController(arms, [a.fkm(a.q0) for a in arms], chest=cart.chest, mu=0.01)


# --- tol and max_iter -------------------------------------------------------------------------

def test_a_coarse_tol_is_refused_everywhere(scene):
    a, b = Box(np.eye(4), 0.1, 0.1, 0.1), Ball(np.eye(4), 0.05).moved(
        np.array([[1, 0, 0, 0.6], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]))
    # the case: tol=10 read this pair, 0.5 m apart, as intersecting
    assert ud.distance(a, b, tol=TOL_CEIL).distance == pytest.approx(0.5, abs=1e-3)
    arm, q = scene.arm, scene.q_start
    calls = [lambda t: ud.distance(a, b, tol=t),
             lambda t: distance_pairs(pack([a]), pack([b]), tol=t),
             lambda t: ud.DistanceEngine(arm, [ud.SelfPairs()], tol=t),
             lambda t: arm.compute_dist(scene.walls, q, 0.5, tol=t),
             lambda t: ud.QPController(arm, target=scene.target, tol=t),
             lambda t: min_distance(arm, scene.walls, q[None], tol=t)]
    for call in calls:
        for bad in (10.0, 2e-3):
            with pytest.raises(ValueError, match="^tol must be <= 0.001 m"):
                call(bad)
    assert ud.distance(a, b, tol=TOL_CEIL).intersecting is False


def test_max_iter_has_a_ceiling():
    a, b = pack([Box(width=1.0, depth=1.0, height=1.0)]), pack([Ball(np.eye(4), 0.1).moved(np.diag([1.0, 1, 1, 1]))])
    with pytest.raises(ValueError, match="^max_iter must be <="):
        distance_pairs(a, b, max_iter=MAX_ITER_CEIL + 1)
    with pytest.raises(ValueError, match="^max_iter must be <="):
        ud.distance(Box(width=1.0, depth=1.0, height=1.0), Ball(radius=1.0), max_iter=10 ** 12)
    assert distance_pairs(a, b, max_iter=MAX_ITER_CEIL).intersecting[0]


# --- exclusion arguments and family names -----------------------------------------------------

def test_self_pairs_excluded_is_checked_at_construction(scene):
    for bad, err, where in (("x", TypeError, r"^excluded must be a sequence"),
                            ([(1,)], ValueError, r"^excluded .* excluded\[0\]"),
                            ([(1, 2), 3], ValueError, r"^excluded .* excluded\[1\]"),
                            ([(1, -2)], ValueError, r"^excluded .* excluded\[0\]"),
                            ([(1.5, 4)], ValueError, r"^excluded .* excluded\[0\]"),
                            ([(True, 4)], ValueError, r"^excluded .* excluded\[0\]")):
        with pytest.raises(err, match=where):
            ud.SelfPairs(excluded=bad)
    # a good list removes exactly those link pairs
    arm = scene.arm
    ia, ib = ud.SelfPairs(excluded=[(6, 2)]).candidates(arm)
    ja, jb = ud.SelfPairs().candidates(arm)
    links = {(int(arm.primitive_link[i]), int(arm.primitive_link[j])) for i, j in zip(ia, ib)}
    assert (2, 6) not in links and len(ja) > len(ia)
    gone = {(int(arm.primitive_link[i]), int(arm.primitive_link[j])) for i, j in zip(ja, jb)}
    assert gone - links == {(2, 6)}


def test_exclusion_arguments_name_themselves(scene):
    cart = ud.create_davinci()
    with pytest.raises(TypeError, match="^exclude"):
        ud.StaticObstacles(scene.walls, exclude="x")
    with pytest.raises(TypeError, match="^exclude"):
        ud.OtherArm(cart.arms[2], exclude="x")
    with pytest.raises(ValueError, match="^exclude"):
        ud.OtherArm(cart.arms[2], exclude=[(0, None, 0)])


def test_family_names_must_be_strings():
    cart = ud.create_davinci()
    for make in (lambda n: ud.StaticObstacles([], name=n), lambda n: ud.SelfPairs(name=n),
                 lambda n: ud.OtherArm(cart.arms[2], name=n)):
        with pytest.raises(TypeError, match="^name must be a string"):
            make(3)
        with pytest.raises(ValueError, match="^name must be a non-empty"):
            make("")
        assert make("walls").name == "walls"


# --- switches ---------------------------------------------------------------------------------

@pytest.mark.parametrize("flag", ["external", "chest_rows", "self_collision", "arm_rows",
                                  "joint_limits", "coupling", "lock_setup", "guarantee"])
def test_switches_must_be_booleans(scene, flag):
    with pytest.raises(TypeError, match=f"^{flag} must be True or False"):
        ud.QPController(scene.arm, target=scene.target, **{flag: "no"})
    ud.QPController(scene.arm, target=scene.target, **{flag: np.bool_(False)})


@pytest.mark.parametrize("mu,dt", [(0.0101, 0.1), (0.012, 0.1), (0.0101, 0.03), (0.0135, 0.1)])
def test_a_mu_band_too_thin_for_the_step_is_refused_when_the_step_is_known(scene, mu, dt):
    """mu just above d_safe leaves a band a step cannot fit in (a pruned pair is certified
    only through it: every step was cut to nothing, the arm frozen, silently): refused at
    the first step of that dt, naming mu and what it needs; d_safe + BAND_SPEED x dt passes."""
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest, mu=mu)
    with pytest.raises(ValueError, match=r"^mu \(.*band.*dt = "):
        ctrl.step(scene.q_start, dt=dt)
    ok = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                         chest=scene.chest, mu=0.01 + BAND_SPEED * dt + 1e-9)
    assert ok.step(scene.q_start, dt=dt).found


def test_a_text_tol_and_bad_velocity_limits_are_refused_by_name():
    a, b = Box(np.eye(4), 0.1, 0.1, 0.1), Ball(np.eye(4), 0.05).moved(ud.trn([0.3, 0.0, 0.0]))
    with pytest.raises(ValueError, match="^tol .*text"):
        ud.distance(a, b, tol="1e-7")
    with pytest.raises(ValueError, match=r"^velocity_limits \(VelocityLimits' limits\)"):
        ud.VelocityLimits([1.0, -1.0])


def test_an_arm_pair_exclusion_naming_what_the_cart_lacks_is_refused():
    """A 6-tuple exclusion naming an arm the cart does not have, or a primitive its link
    lacks, is refused by name even where it would not apply (a typo would leave the pair it
    meant with rows it was to be spared, or the reverse, silently)."""
    cart = ud.create_davinci()
    arms = cart.arms
    with pytest.raises(ValueError, match=r"arm_pairs_excluded\[0\].*names arm 7.*4 arms"):
        ud.MultiArmController(arms, [a.fkm(a.q0) for a in arms], chest=cart.chest,
                              arm_pairs_excluded=[(0, 1, 0, 7, 1, 0)])
    with pytest.raises(ValueError, match=r"arm_pairs_excluded\[0\].*primitive 99"):
        ud.QPController(arms[1], target=arms[1].fkm(arms[1].q0), other_arms=[arms[2]],
                        arm_pairs_excluded=[(0, 0, 0, 1, 0, 99)])
