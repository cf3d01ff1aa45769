"""The step's lean constructors and caches give what the plain forms give.

StepResult.of and GuaranteeReport.of against their dataclass constructors; the loop's next
configuration against q + qdot dt; the counts per family against the families' own counts;
the workspace's first-rows views against fresh slices; the speed limits' shape check after a
cached array is replaced.
"""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.control.guarantee import GuaranteeReport
from uaibot_davinci.control.results import StepResult
from uaibot_davinci.control.workspace import QPWorkspace


def _controller():
    scene = ud.scenes.thesis()
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest)
    return scene, ctrl


def test_step_result_of_is_the_dataclass():
    names = [f.name for f in dataclasses.fields(StepResult)]
    assert list(inspect.signature(StepResult.of).parameters) == names
    values = [np.arange(3.0), np.ones(6), True, True, "optimal", 7, {"a": 1}, {"b": 0.1},
              1e-6, 2e-6, 3e-6, None, False, (), {}]
    a, b = StepResult.of(*values), StepResult(*values)
    assert a == b and repr(a) == repr(b)
    for name, v in zip(names, values):
        assert getattr(a, name) is v
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.found = False
    assert dataclasses.replace(a, n_rows=8).n_rows == 8


def test_guarantee_report_of_is_the_dataclass():
    a, b = GuaranteeReport.of(1, 4, 0.5, 1e-3), GuaranteeReport(1, 4, 0.5, 1e-3)
    assert a == b and a.path is True and repr(a) == repr(b)
    assert GuaranteeReport.of(0, 0, 1.0, 0.0, False) == GuaranteeReport(0, 0, 1.0, 0.0, False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.alpha = 1.0
    assert dataclasses.replace(a, alpha=0.25).alpha == 0.25


def test_next_configuration_is_q_plus_qdot_dt():
    scene, ctrl = _controller()
    q = scene.q_start.astype(float).copy()
    ctrl.reset(q)
    for _ in range(5):
        res = ctrl.step_from(q, 0.03, 0.0)
        q_next = ctrl.next_configuration(q, res.qdot, 0.03)
        assert q_next.tolist() == (q + res.qdot * 0.03).tolist()      # bit for bit
        # another step, dt or array than the one taken: computed, not the check's
        other = ctrl.next_configuration(q, res.qdot.copy(), 0.03)
        assert other.tolist() == q_next.tolist() and other is not q_next
        assert ctrl.next_configuration(q, res.qdot, 0.02).tolist() == \
            (q + res.qdot * 0.02).tolist()
        q = q_next


def test_row_counts_are_the_families_counts():
    scene, ctrl = _controller()
    q = scene.q_start.astype(float)
    ctrl.reset(q)
    res = ctrl.step(q)
    # each fixed family counts the rows its own Constraint.rows gives (independent of the
    # compiled path that writes them as bounds)
    state = ctrl.build(q, 0.03).state
    for c in ctrl.fast.fixed:
        if c is not None:
            assert res.rows[c.name] == len(c.rows(state)), c.name
    dist = res.distances
    for c in ctrl.fast.collision:
        assert res.rows[c.name] == dist.counts.get(c.name, 0)
    assert res.n_rows == sum(res.rows.values())
    assert list(res.rows) == [c.name for c in ctrl.fast.fixed if c is not None] + \
        [c.name for c in ctrl.fast.collision]
    block = ctrl.assemble(q)
    assert block.counts == ctrl.row_counts(block.distances)
    assert sum(block.counts[c.name] for c in ctrl.fast.collision) == \
        ctrl.row_ranges()["collision rows"][1] - ctrl.row_ranges()["collision rows"][0]


def test_first_rows_are_the_slices_of_the_current_arrays():
    ws = QPWorkspace(3, 1, 4)
    ws.C[:] = np.arange(12.0).reshape(4, 3)
    ws.bu[:] = np.arange(7.0)
    C, bu, bl, sense = ws.first_rows(2)
    assert C.shape == (2, 3) and bu.shape == (5,) and bl.shape == (5,) and sense.shape == (5,)
    assert np.shares_memory(C, ws.C) and C.tolist() == ws.C[:2].tolist()
    ws.swap()                                    # the other set's views
    C2, bu2, _, _ = ws.first_rows(2)
    assert np.shares_memory(C2, ws.C) and not np.shares_memory(C2, C)
    ws.swap()
    assert ws.first_rows(2)[0] is C
    ws.resize(8)                                 # new arrays: new views
    C3 = ws.first_rows(2)[0]
    assert np.shares_memory(C3, ws.C) and not np.shares_memory(C3, C)
    m = ws.append_rows(0, np.ones((20, 3)), np.zeros(20))     # grows
    assert np.shares_memory(ws.first_rows(m)[0], ws.C) and ws.first_rows(m)[0].shape == (20, 3)


def test_speed_limits_checked_again_for_a_new_array():
    scene, _ = _controller()
    arm = scene.arm
    fam = ud.control.VelocityLimits(np.full(arm.n, 2.0))
    assert fam.speeds(arm) is fam.speeds(arm)
    fam.limits = np.full(arm.n + 1, 2.0)         # a new array, of the wrong shape
    with pytest.raises(ValueError, match="velocity_limits"):
        fam.speeds(arm)


def test_run_records_match_the_steps():
    scene, ctrl = _controller()
    seen = []
    res = ctrl.run(scene.q_start, max_steps=25, progress=lambda k, r: seen.append(r))
    for name in ctrl.distances.family_names:
        assert res.min_dist_by_family[name].tolist() == [s.min_dist[name] for s in seen]
    for c in ctrl.constraints:
        assert res.rows_by_family[c.name].tolist() == [s.rows.get(c.name, 0) for s in seen]
    assert res.q[1:].tolist() == [(q + s.qdot * 0.03).tolist()
                                  for q, s in zip(res.q[:-1], seen[:-1])]


def test_step_measures_again_after_next_configuration_is_modified():
    scene, ctrl = _controller()
    q = scene.q_start.astype(float).copy()
    ctrl.reset(q)
    res = ctrl.step_from(q, 0.03, 0.0)
    q_next = ctrl.next_configuration(q, res.qdot, 0.03)
    q_orig = q_next.copy()
    q_next[1] += 0.05                            # written in place (the docs say: don't)
    out = ctrl.step(q_next)
    fresh = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                            chest=scene.chest)
    fresh.reset(q)
    truth = fresh.distances.compute(q_next)
    for name, d in truth.min_dist.items():
        assert out.min_dist[name] == pytest.approx(d, abs=1e-7), name
    # (the distances at the configuration before the change, which the check had measured,
    # differ: a step that took them would fail the comparison above)
    stale = fresh.distances.compute(q_orig).min_dist
    assert any(abs(truth.min_dist[k] - stale[k]) > 1e-6 for k in stale)
