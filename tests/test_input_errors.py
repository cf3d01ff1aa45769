"""A newcomer's rough edges (issue 14): wrong input is refused with the argument's name, and
the conveniences the command has (folders created for you) hold for the API too."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.cli import json_ready
from uaibot_davinci.validation import as_count, as_finite_array, as_positive, as_vector


pytestmark = pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")  # np.matrix


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


# ------------------------------------------------------------------ numbers
@pytest.mark.parametrize("value, what", [
    (None, "got None"), ("0.1", "text"), (["1", "2", "3"], "text"), ([True, False, True], "booleans"),
    (np.array([1 + 2j, 0, 0]), "complex"), (True, "bool")])
def test_what_is_not_real_numbers_is_a_type_error(value, what):
    with pytest.raises(TypeError, match=rf"^p must be an array of real numbers, .*{what}"):
        as_finite_array(value, "p")
    with pytest.raises(TypeError, match="^p must"):
        ud.trn(value)


def test_numbers_that_are_fine_still_are():
    np.testing.assert_array_equal(as_finite_array(np.matrix([[1, 2, 3]]), "p"), [[1, 2, 3]])
    assert as_finite_array([np.float32(1), 2, np.int64(3)], "p").dtype == np.float64
    np.testing.assert_array_equal(as_vector(np.ones((1, 4)), "q", 4), np.ones(4))
    np.testing.assert_array_equal(as_vector(np.ones((4, 1)), "q", 4), np.ones(4))
    with pytest.raises(ValueError, match="finite"):
        as_finite_array([1.0, np.nan], "p")
    with pytest.raises(ValueError, match="real numbers"):
        as_finite_array([[1, 2], [3]], "p")


def test_as_positive_and_as_count_name_the_argument():
    assert as_positive(np.float32(0.5), "width") == 0.5 and as_positive(np.array(2), "w") == 2.0
    for bad, err in (("0.1", TypeError), (True, TypeError), (None, TypeError), (1j, TypeError),
                     (0, ValueError), (-1.0, ValueError), (np.inf, ValueError),
                     (np.nan, ValueError), ([1.0, 2.0], ValueError)):
        with pytest.raises(err, match="^width"):
            as_positive(bad, "width")
    assert as_count(np.int64(3), "max_steps", 1) == 3
    for bad, err in ((2.0, TypeError), (True, TypeError), ("3", TypeError), (0, ValueError)):
        with pytest.raises(err, match="^max_steps"):
            as_count(bad, "max_steps", 1)


@pytest.mark.parametrize("kind, sizes", [(ud.Box, ("width", "depth", "height")),
                                         (ud.Cylinder, ("radius", "height")),
                                         (ud.Ball, ("radius",))])
def test_primitive_sizes_are_checked_and_named(kind, sizes):
    full = {s: 0.5 for s in sizes}
    for size in sizes:
        with pytest.raises(TypeError, match=f"^{size} must be given"):   # no silent 1 m default
            kind(**{s: v for s, v in full.items() if s != size})
        for bad, err in (("0.1", TypeError), (True, TypeError), (None, TypeError),
                         (0.0, ValueError), (-0.1, ValueError), (np.nan, ValueError),
                         ([0.1, 0.2], ValueError)):
            with pytest.raises(err, match=f"^{size} must"):
                kind(**{**full, size: bad})
        prim = kind(**{**full, size: 0.25})
        assert getattr(prim, size) == 0.25 and type(getattr(prim, size)) is float
        with pytest.raises(TypeError, match=f"^{size} must"):
            setattr(prim, size, "1")                     # the setters check the same way
        assert getattr(prim, size) == 0.25
    with pytest.raises(ValueError, match="htm"):
        kind(htm=np.diag([2.0, 1, 1, 1]), **full)


# ------------------------------------------------------------------ spatial
def test_angles_and_transforms_blame_the_right_thing():
    with pytest.raises(TypeError, match="^theta must"):
        ud.rotx(None)
    with pytest.raises(TypeError, match="^theta must"):
        ud.roty(True)
    with pytest.raises(ValueError, match="^theta must be a single angle"):
        ud.rotz([0.1, 0.2])
    with pytest.raises(ValueError, match="^htm is not a rigid transform"):
        ud.inv_htm(np.diag([2.0, 1, 1, 1]))
    with pytest.raises(ValueError, match="^htm is not a rigid transform"):
        ud.inv_htm(np.stack([np.eye(4), np.diag([1.0, 1, 1, 2])]))
    assert not ud.is_htm("not a matrix") and not ud.is_htm(None) and ud.is_htm(np.matrix(np.eye(4)))


def test_axis_angle_error(rng):
    T = ud.trn([0.1, 0.2, 0.3]) @ ud.rotz(0.4)
    np.testing.assert_allclose(ud.axis_angle_error(T, T), 0, atol=1e-7)
    # a rotation by a about x: x stays, y and z turn by a
    np.testing.assert_allclose(ud.axis_angle_error(T, T @ ud.rotx(0.3)), [0, 0.3, 0.3], atol=1e-12)
    np.testing.assert_allclose(ud.axis_angle_error(T, T @ ud.rotz(np.pi)), [np.pi, np.pi, 0],
                               atol=1e-7)
    # it is the arccos of the pose task's orientation rows (r_i = 1 - x_tg . x_e, thesis 3.1)
    scene = ud.scenes.thesis()
    task = ud.PoseTask(scene.target)
    q = scene.q_start + rng.normal(scale=0.3, size=scene.arm.n)
    r = task.value(scene.arm, q)
    np.testing.assert_allclose(np.cos(ud.axis_angle_error(scene.arm.fkm(q), scene.target)),
                               1 - r[3:6], atol=1e-12)
    with pytest.raises(ValueError, match="htm_a"):
        ud.axis_angle_error(np.eye(3), np.eye(4))
    with pytest.raises(ValueError, match="htm_b"):
        ud.axis_angle_error(np.eye(4), np.diag([1.0, 1, 2, 1]))


# --------------------------------------------------------------- rendering
def test_keyframes_must_not_go_back_in_time(scene):
    sim = ud.Simulation([scene.davinci])
    arm = scene.arm
    sim.add_frame(0.0, arm, arm.q0)
    sim.add_frame(0.5, arm, arm.q0)
    sim.add_frame(0.5, arm, scene.q_start)                     # an equal time replaces
    with pytest.raises(ValueError, match=r"^t = 0.2 s goes back in time: arm 'arm1'.*0.5 s"):
        sim.add_frame(0.2, arm, arm.q0)
    with pytest.raises(TypeError, match="^t must be a time"):
        sim.add_frame("1", arm, arm.q0)
    sim.add_frame(0.1, scene.davinci.arms[2], scene.davinci.arms[2].q0)   # other arms: own clock
    np.testing.assert_array_equal(sim.configurations()["arm1"][-1], scene.q_start)
    res = SimpleNamespace(arm=arm, t=np.array([0.0, 0.2, 0.1]), q=np.tile(arm.q0, (3, 1)))
    with pytest.raises(ValueError, match=r"res.t must not go backwards: res.t\[2\]"):
        sim.record(res, t_offset=1.0)
    res.t = np.array([0.0, 0.1, 0.2])
    with pytest.raises(ValueError, match="goes back in time"):
        sim.record(res)
    sim.record(res, t_offset=1.0)
    assert sim.times[-1] == pytest.approx(1.2)


def test_pages_go_into_folders_that_do_not_exist_yet(scene, tmp_path):
    sim = ud.Simulation([scene.davinci, *scene.walls])
    page = sim.save(tmp_path / "a" / "b" / "reach.html")
    assert page.is_file() and page.stat().st_size > 10_000
    res = SimpleNamespace(t=np.arange(5) * 0.1, q=np.zeros((5, 3)))
    plots = ud.save_figures(ud.result_figures(res), tmp_path / "c" / "d" / "plots.html")
    assert plots.is_file() and 'class="ud-fig"' in plots.read_text()


def test_save_figures_says_what_to_pass(scene, tmp_path):
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls)
    res = ctrl.run(scene.q_start, max_steps=3)
    with pytest.raises(TypeError, match=r"pass res.figures\(\)"):
        ud.save_figures(res, tmp_path / "plots.html")
    assert not (tmp_path / "plots.html").exists()
    with pytest.raises(TypeError, match="^figs must be"):
        ud.save_figures(5, tmp_path / "plots.html")
    one = ud.save_figures(res.figures()["rows"], tmp_path / "one.html")   # a single Figure
    assert one.read_text().count('class="ud-fig"') == 1


def test_a_run_of_zero_steps_renders_and_summarises(scene, tmp_path):
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest)
    res = ctrl.run(scene.q_start, max_steps=0)
    assert res.steps == 0
    sim = ud.Simulation([scene.davinci, *scene.walls])
    sim.record(res)
    assert sim.n_frames == 1
    assert sim.save(tmp_path / "zero.html").stat().st_size > 10_000
    assert res.figures() == {}
    ud.save_figures(res.figures(), tmp_path / "zero_plots.html")
    text = json.dumps(json_ready(res.summary()), allow_nan=False)   # the command's JSON
    assert json.loads(text)["steps"] == 0
def test_a_start_in_degrees_is_refused_at_once_naming_the_joint_and_the_units():
    """A start far outside the joint limits (degrees given for radians) is a ValueError that
    says which joint, by how much and that angles are in radians; a start a little outside
    its limits is still accepted (the joint-limit rows bring it back in)."""
    scene = ud.scenes.thesis()
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls)
    q_deg = np.rad2deg(scene.q_start)
    lo, hi = scene.arm.joint_limits.T
    bad = int(np.flatnonzero(np.maximum(lo - q_deg, q_deg - hi) > hi - lo)[0])
    with pytest.raises(ValueError, match=rf"q0\[{bad}\] = .* outside joint {bad}'s limits.*radians"):
        ctrl.run(q_deg)
    near = scene.q_start.copy()
    i = int(np.flatnonzero(scene.arm.revolute)[-1])
    near[i] = hi[i] + 0.01
    assert ctrl.run(near, max_steps=2).steps == 2
    four = ud.scenes.four_arms()
    multi = ud.MultiArmController(four.davinci.arms, four.targets, obstacles=four.obstacles,
                                  chest=four.chest)
    qs = [q.copy() for q in four.q_start]
    j = int(np.flatnonzero(four.davinci.arms[0].revolute)[0])
    qs[0][j] += 166.0                            # a joint 166 rad off, as a typo gives
    with pytest.raises(ValueError, match=rf"q0\[0\]\[{j}\] = .*radians"):
        multi.run(qs)


def test_a_page_is_saved_as_html_only(scene, tmp_path):
    """``sim.save("x.png")`` used to write HTML into a .png (and a folder gave an OS error):
    the path's suffix is checked and named, and nothing is written."""
    sim = ud.Simulation([scene.davinci])
    for bad in ("reach.png", "reach", "pages/"):
        with pytest.raises(ValueError, match=r"^Simulation.save writes one HTML page: path must "
                                             r"end in .html"):
            sim.save(tmp_path / bad)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(TypeError, match="^path must be a file name"):
        sim.save(3)
    assert sim.save(tmp_path / "reach.HTM").is_file()


def test_a_simulation_of_one_object_and_a_record_of_the_wrong_thing(scene):
    """``Simulation(davinci)`` (no list) draws the cart, as ``Simulation([davinci])`` does; a
    string is refused naming ``objects``; ``record`` of a step or a summary names ``res``."""
    one, listed = ud.Simulation(scene.davinci), ud.Simulation([scene.davinci])
    assert repr(one) == repr(listed) and "arm3" in repr(one)
    assert "items=1" in repr(ud.Simulation(scene.walls[0]))
    with pytest.raises(TypeError, match="^objects must be a list"):
        ud.Simulation("davinci")
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls)
    for bad in (ctrl.step(scene.q_start, 0.03), {"steps": 3}):
        with pytest.raises(TypeError, match=rf"^res must be a run's result .*got "
                                            rf"{type(bad).__name__}; .*add_frame"):
            one.record(bad)
    assert one.n_frames == 1


def test_the_cart_for_an_arm_a_text_offset_and_a_figure_name_that_does_not_exist(scene):
    """``sim.add_frame(t, davinci, q)`` said the 'arm DaVinci' was not part of the
    Simulation; ``record(res, t_offset="1")`` was taken as 1 s; ``figs["distance"]`` (for
    "distances") was a bare KeyError: each now names the argument (or the figures there are)."""
    sim = ud.Simulation([scene.davinci])
    with pytest.raises(TypeError, match=r"^arm must be one arm \(a Manipulator, e.g. "
                                        r"davinci.arms\[1\]\), got the cart DaVinci"):
        sim.add_frame(0.0, scene.davinci, scene.q_start)
    res = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls).run(
        scene.q_start, max_steps=2)
    with pytest.raises(TypeError, match="^arm must be one arm"):
        sim.record(res, arm=scene.davinci)
    with pytest.raises(TypeError, match="^t_offset must be an array of real numbers"):
        sim.record(res, t_offset="1")
    with pytest.raises(ValueError, match="^t_offset must be a single time"):
        sim.record(res, t_offset=[1.0, 2.0])
    assert sim.n_frames == 1                       # nothing recorded by the refused calls
    figs = res.figures()
    with pytest.raises(KeyError, match=r"no figure 'distance'; this run's figures are "
                                       r"task_error, distances, "):
        figs["distance"]
    assert figs.get("distance") is None and "distances" in figs


def test_a_list_in_the_list_distances_in_mm_and_a_frame_named_by_a_number(scene):
    """``Simulation([davinci, walls])`` (no star) says to unpack; ``near_band=20`` or
    ``d_safe=10`` (mm for m) are refused past the 0.3 m the page measures; a Frame's name
    must be text."""
    with pytest.raises(TypeError, match=r"a list inside the list: unpack it, e.g. "
                                        r"Simulation\(\[davinci, \*walls\]\)"):
        ud.Simulation([scene.davinci, scene.walls])
    for what in ("near_band", "d_safe"):
        with pytest.raises(ValueError, match=rf"^{what} must be at most 0.3 m .*in metres\), "
                                             rf"got 20$"):
            ud.Simulation([scene.davinci], **{what: 20})
    assert ud.Simulation([scene.davinci], d_safe=0.3, near_band=0.3).near_band == 0.3
    with pytest.raises(TypeError, match="^name must be a string, got int"):
        ud.Frame(scene.target, name=3)


def test_pages_saved_to_a_home_path_and_mesh_decimate_as_text(scene, tmp_path, monkeypatch):
    """``sim.save("~/reach.html")`` made a folder named '~' in the current folder: both
    savers expand it as a shell would; ``mesh_decimate="0.004"`` was taken as a number."""
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.chdir(tmp_path)
    sim = ud.Simulation([scene.davinci])
    assert sim.save("~/reach.html") == tmp_path / "home" / "reach.html"
    res = SimpleNamespace(t=np.arange(5) * 0.1, q=np.zeros((5, 3)))
    assert ud.save_figures(ud.result_figures(res), "~/plots.html") == tmp_path / "home" / "plots.html"
    assert not (tmp_path / "~").exists()
    with pytest.raises(TypeError, match="^mesh_decimate must be a positive real number, got str"):
        ud.Simulation([scene.davinci], mesh_decimate="0.004")
    for bad in (0.0, -0.004, np.nan):
        with pytest.raises(ValueError, match="^mesh_decimate must"):
            ud.Simulation([scene.davinci], mesh_decimate=bad)


def test_the_newcomers_last_traps_name_their_argument(scene):
    """A text target, one constraint family without a list, progress="yes", arm_rows="yes",
    the controller where a path checker goes, a list of runs for the comparison table, one map or a number for
    maps_figure, a text d_safe on a map, and a task error that is not recorded: each fails at
    once naming what to pass (or, for one family, works as one task does)."""
    from uaibot_davinci.analysis import comparison_table, cspace_distance_maps, maps_figure

    arm = scene.arm
    with pytest.raises(TypeError, match="^target must be an array of real numbers"):
        ud.QPController(arm, target="target")
    one = ud.QPController(arm, target=scene.target, constraints=ud.JointLimitRows())
    assert [type(c).__name__ for c in one.constraints] == ["JointLimitRows"]
    with pytest.raises(TypeError, match="^constraints must be a Constraint or a sequence"):
        ud.QPController(arm, target=scene.target, constraints=3)
    ctrl = ud.QPController(arm, target=scene.target)
    with pytest.raises(TypeError, match=r"^progress must be True, False or a callable"):
        ctrl.run(scene.q_start, max_steps=2, progress="yes")
    with pytest.raises(TypeError, match=r"^checker must be a PathChecker \(from a controller: "
                                        r"PathChecker.from_controller\(ctrl\)\)"):
        ud.plan(ctrl, scene.q_start, target=scene.target)
    res = ctrl.run(scene.q_start, max_steps=3)
    with pytest.raises(TypeError, match=r"^runs must be a dict \{label: RunResult\}"):
        comparison_table([res])
    with pytest.raises(TypeError, match=r"^runs\['a'\] must be a RunResult, got int"):
        comparison_table({"a": 1})
    with pytest.raises(KeyError, match=r"'position': not a recorded series; this run has "
                                       r"\['pose:position_m'"):
        res.task_errors["position"]
    cart = ud.create_davinci()
    with pytest.raises(TypeError, match="^arm_rows must be True or False, got str"):
        ud.MultiArmController(cart.arms, [a.fkm(a.q0) for a in cart.arms], arm_rows="yes")
    m = cspace_distance_maps(arm, scene.walls, scene.q_start, joints=[(0, 1)], grid=(3, 3))[0]
    assert len(maps_figure(m).data) >= 1                         # one map alone is drawn
    with pytest.raises(TypeError, match="^maps must be a list of CSpaceMap, got int"):
        maps_figure(5)
    with pytest.raises(TypeError, match="^d_safe must be"):
        m.figure(d_safe="0.01")
