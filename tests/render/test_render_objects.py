"""What the viewer accepts: a cart by what it has (arms and a chest), not by its class."""

from types import SimpleNamespace as NS

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.render import Simulation, load_scene_data
from uaibot_davinci.render._encoding import unb64
from uaibot_davinci.render.scene import is_cart


@pytest.fixture(scope="module")
def davinci():
    return ud.create_davinci()


def still_runs(arms):
    """Every arm standing at q0 for three steps, all arm pairs measured."""
    runs = [NS(arm=a, t=np.arange(3) * 0.1, q=np.tile(a.q0, (3, 1))) for a in arms]
    n = len(arms)
    return NS(runs=runs, min_dist_arms={(i, j): None for i in range(n) for j in range(i + 1, n)})


def arm_pair_distance(obj, arms):
    sim = Simulation([obj])
    sim.record(still_runs(arms))
    data = load_scene_data(sim.to_html())
    an = data["analysis"]
    assert an["families"][-1] == "arms"
    return data, float(unb64(an["dist"], "f4").reshape(3, -1)[0, -1])


def test_any_object_with_arms_and_chest_is_drawn_as_the_cart(davinci):
    duck = NS(arms=list(davinci.arms), chest=davinci.chest,
              arm_pairs_excluded=davinci.arm_pairs_excluded)
    assert is_cart(davinci) and is_cart(duck)
    real, d_real = arm_pair_distance(davinci, davinci.arms)
    same, d_same = arm_pair_distance(duck, davinci.arms)
    assert real["bodies"] == same["bodies"] and real["static"].tobytes() == same["static"].tobytes()
    assert d_same == d_real
    # the excluded pairs (arm bases that touch by design) are what keeps the arms apart: a
    # cart without them measures those pairs too, and they overlap
    _, d_all = arm_pair_distance(NS(arms=list(davinci.arms), chest=davinci.chest), davinci.arms)
    assert d_all < 0 < d_real


def test_what_is_not_a_cart(davinci):
    arm = davinci.arms[0]
    assert not is_cart(arm) and not is_cart(davinci.chest)
    assert not is_cart(NS(arms=[], chest=davinci.chest))
    assert not is_cart(NS(arms=[arm, "not an arm"], chest=davinci.chest))
    assert not is_cart(NS(arms=[arm], chest=ud.Box(width=1.0, depth=1.0, height=1.0)))
    assert not is_cart(NS(arms=5, chest=davinci.chest))
    with pytest.raises(TypeError, match="cart"):
        Simulation([NS(arms=[arm], chest=None)])
